"""The checks of an output folder (``--out``) before any work: it can be a folder, it can be written, and it
holds no earlier output that would be replaced unasked.

One checker for every command that writes a folder: a run, the scenarios, a demo's and a render's media
(:func:`check_out_dir` with the files that make their output), and a sweep, whose folder is its own again
when it is resumed (:func:`~iiwa_mj.sweep.journal.check_sweep_dir` adds the sweep's rule). Nothing is left
behind by a check.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence
from pathlib import Path

from iiwa_mj.errors import InvalidInputError


def check_out_dir(
    out: Path | None,
    *,
    overwrite: bool = False,
    holds: Sequence[str] = (),
    subfolders: Sequence[str] = ("",),
    what: str = "",
    accepted: str = "new or existing",
    probe: bool = True,
) -> None:
    """Refuses an ``--out`` that cannot become a folder, or that holds earlier output, before any work.

    Args:
        out: The folder, or None (nothing to check).
        overwrite: ``--overwrite``: earlier output may be replaced (once the new output is complete).
        holds: The files that make earlier output (none: nothing is looked for).
        subfolders: Where under ``out`` to look for them (the scenarios' folders, say).
        what: What they are, for the message.
        accepted: The folders accepted, for the message of a path through a file.
        probe: Also make sure the folder can be made and written (:func:`probe_folder`).

    Raises:
        InvalidInputError: Naming 'out', the folder and the way out. Nothing is created here.
    """
    if out is None:
        return
    out = Path(out)
    for path in (out, *out.parents):
        if path.exists():
            if not path.is_dir():
                raise InvalidInputError("out", f"{path} is a file; accepted: a folder path ({accepted})")
            break
    if probe:
        probe_folder(out, "out")
    if overwrite:
        return
    for sub in subfolders:
        folder = out / sub if sub else out
        found = [name for name in holds if (folder / name).exists()]
        if found:
            raise InvalidInputError(
                "out",
                f"{folder} already holds {what} ({', '.join(found)}); accepted: another folder, or --overwrite "
                "to replace it once the new one is complete",
            )


def probe_folder(folder: Path, field: str) -> None:
    """Refuses a folder that cannot be made or written, before any work; leaves nothing behind.

    Raises:
        InvalidInputError: Naming ``field``, the folder and the system's reason.
    """
    folder = Path(folder)
    made: list[Path] = []
    try:
        for path in reversed([folder, *folder.parents]):
            if not path.exists():
                path.mkdir()
                made.append(path)
        probe = folder / f".iiwa-mj-probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise InvalidInputError(
            field, f"{folder} cannot be written ({err.strerror or err}); accepted: a folder you may write"
        ) from err
    finally:
        for path in reversed(made):
            with contextlib.suppress(OSError):
                path.rmdir()
