"""The bad-input table of docs/errors.md: every bad input, what the library raises and what the CLI prints.

The cases live in ``tests/cli/bad_input_cases.py`` (``tests/cli/test_bad_input.py``
checks each); this prints them as a Markdown table from real output. Run from
the repository root (the cases' model paths are shown relative to it):

    python scripts/docs/bad_inputs.py

Exits 1 if a case was not refused (or an accepted input did not run) as it must.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # the repository root: the cases are in tests/

from tests.cli.bad_input_cases import table  # noqa: E402


def main() -> int:
    """Prints the table; returns 1 if a case did not fail as it must."""
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    lines, failures = table()
    print("\n".join(lines))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
