"""Every bad input of the docs' table: the library names the field and the accepted values, the CLI the flag."""

from __future__ import annotations

from pathlib import Path

import pytest

from iiwa_mj.cli.main import main
from iiwa_mj.cli.options import FIELD_FLAGS
from iiwa_mj.errors import InvalidInputError
from tests.cli import bad_input_cases as bad_inputs

LIBRARY_CASES = [c for c in bad_inputs.CASES if c.call is not None]
CLI_CASES = [c for c in bad_inputs.CASES if c.cli is not None]


@pytest.mark.parametrize("case", LIBRARY_CASES, ids=[c.what for c in LIBRARY_CASES])
def test_library_refuses_bad_input_naming_field_and_accepted_values(case) -> None:
    """The library call raises InvalidInputError whose field is the input's and whose detail says what is accepted."""
    with pytest.raises(InvalidInputError) as info:
        case.call()
    err = info.value
    assert err.field == case.field
    assert str(err) == f"{err.field}: {err.detail}"
    assert "accepted:" in err.detail


@pytest.mark.parametrize("case", CLI_CASES, ids=[c.what for c in CLI_CASES])
def test_cli_refuses_bad_input_with_one_line_naming_the_flag(case, tmp_path: Path) -> None:
    """The CLI exits 2, prints nothing on stdout, one stderr line naming the flag, and creates no --out folder."""
    out = tmp_path / "never"
    args = case.cli if "--out" in case.cli else [*case.cli, "--out", str(out)]
    status, stdout, stderr = bad_inputs.cli_result(args, tmp_path)
    lines = stderr.strip().splitlines()
    assert status == 2
    assert stdout == ""
    assert len(lines) == 1
    assert lines[0].startswith("iiwa-mj")
    assert f"error: {case.flag}" in lines[0]
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "runs"]
    earlier = sorted(str(p.relative_to(tmp_path)) for p in (tmp_path / "runs").rglob("*"))
    assert earlier == [
        "runs/A-close",
        "runs/A-close/record.npz",
        "runs/A-close/summary.json",
        "runs/media-run",
        "runs/media-run/motion.gif",
        "runs/media-run/record.npz",
        "runs/media-run/summary.json",
    ]
    assert all(p.read_text() == "an earlier run\n" for p in (tmp_path / "runs").rglob("*") if p.is_file())


@pytest.mark.parametrize("case", bad_inputs.ACCEPTED, ids=[c.what for c in bad_inputs.ACCEPTED])
def test_inputs_that_once_failed_now_run(case, tmp_path: Path) -> None:
    """A tip at the flange, a goal merely out of reach and --overwrite run: exit 0, a summary, nothing on stderr."""
    status, stdout, stderr = bad_inputs.cli_result(case.cli, tmp_path)
    assert status == 0, stderr
    assert stdout.splitlines()[0].split()[0] == "status"
    assert stderr == ""


def test_every_cli_field_error_names_a_flag_the_cli_has(capsys: pytest.CaptureFixture[str]) -> None:
    """Each library field the CLI maps is shown as an option that `iiwa-mj run --help` (or bench's, render's) lists."""
    helps = []
    for command in ("run", "bench", "render", "sweep"):
        assert main([command, "--help"]) == 0
        helps.append(capsys.readouterr().out)
    for flag in FIELD_FLAGS.values():
        option = flag.split()[0]
        assert any(option in text for text in helps), option


def test_the_bad_input_table_has_a_row_per_case_and_no_failure() -> None:
    """The table scripts/docs/bad_inputs.py prints: its header, one row per case, and every case refused as it must."""
    rows, failures = bad_inputs.table()
    assert failures == 0
    assert rows[0].startswith("| bad input |")
    assert len(rows) == 2 + len(bad_inputs.CASES) + len(bad_inputs.ACCEPTED)
    assert not any("NOT REFUSED" in row for row in rows)
