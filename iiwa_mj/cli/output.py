"""What the ``iiwa-mj`` commands print besides their own lines: JSON without NaN, lengths in millimetres, and the
progress of media on stderr."""

from __future__ import annotations

import math
import sys


class ProgressBar:
    """Progress on stderr: a redrawn bar on a terminal, else one line per stage."""

    def __init__(self) -> None:
        self._tty = sys.stderr.isatty()
        self._stage = ""

    def __call__(self, done: int, total: int, what: str) -> None:
        if self._tty:
            filled = int(30 * done / max(total, 1))
            sys.stderr.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {done:>4}/{total} {what:<30.30}")
            if done >= total:
                sys.stderr.write("\n")
            sys.stderr.flush()
        elif what != self._stage:
            self._stage = what
            print(f"{what} ({done}/{total})", file=sys.stderr, flush=True)


def fmt_mm(value: float | None, digits: int = 4) -> str:
    """A length [m] in millimetres with ``digits`` decimals, or a dash where there is none."""
    return "-" if value is None else f"{value * 1e3:.{digits}f}"


def json_ready(obj: object) -> object:
    """Replaces non-finite floats (not valid JSON) with None."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_ready(v) for v in obj]
    return obj
