"""The one output-folder checker: each caller's message, earlier output refused unless --overwrite, nothing made."""

from __future__ import annotations

from pathlib import Path

import pytest

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.out_dir import check_out_dir
from iiwa_mj.sweep.journal import JOURNAL_FILE, check_sweep_dir
from iiwa_mj.sweep.options import SweepOptions, build_spec

SPEC = build_spec(SweepOptions(goal=[[-0.5, 0.0, 0.3]]))


def test_a_path_through_a_file_names_what_each_caller_accepts(tmp_path: Path) -> None:
    """A folder path through a file is refused naming 'out': a run's folder may exist, a sweep's be its own."""
    (tmp_path / "a-file").write_text("x\n")
    target = tmp_path / "a-file" / "sub"
    with pytest.raises(InvalidInputError) as run_error:
        check_out_dir(target)
    with pytest.raises(InvalidInputError) as sweep_error:
        check_sweep_dir(target, SPEC)
    assert run_error.value.field == sweep_error.value.field == "out"
    assert run_error.value.detail.endswith("is a file; accepted: a folder path (new or existing)")
    assert sweep_error.value.detail.endswith("is a file; accepted: a folder path (new, or this sweep's)")


def test_earlier_output_is_refused_unless_overwrite_and_nothing_is_made(tmp_path: Path) -> None:
    """A folder holding one of the named files is refused (in any subfolder asked), accepted with overwrite;
    a new folder is probed and left uncreated."""
    (tmp_path / "runs" / "A-far").mkdir(parents=True)
    (tmp_path / "runs" / "A-far" / "record.npz").write_text("")
    holds = ("record.npz", "summary.json")
    with pytest.raises(InvalidInputError, match=r"A-far already holds a run \(record.npz\)") as info:
        check_out_dir(tmp_path / "runs", holds=holds, subfolders=["A-close", "A-far"], what="a run")
    assert "--overwrite" in info.value.detail
    check_out_dir(tmp_path / "runs", overwrite=True, holds=holds, subfolders=["A-close", "A-far"], what="a run")
    check_out_dir(tmp_path / "new" / "deeper", holds=holds, what="a run")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]


def test_a_sweep_folder_with_a_journal_of_no_known_sweep_is_refused(tmp_path: Path) -> None:
    """A journal without sweep.json is not resumed as this sweep: refused naming 'out'."""
    (tmp_path / JOURNAL_FILE).write_text("")
    with pytest.raises(InvalidInputError, match="holds a journal of no known sweep") as info:
        check_sweep_dir(tmp_path, SPEC)
    assert info.value.field == "out"
