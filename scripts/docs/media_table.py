"""The table of the committed media in docs/media.md: per scenario, ticks, final error, isotropy and condition number.

Reads the runs ``iiwa-mj demo`` saved (``media/<name>/record.npz``) and
prints, for the linear (Jp) and angular (Jr) Jacobians, the isotropy and
condition number at the start, their worst over the run and at the end.
Run: ``python scripts/docs/media_table.py [MEDIA_DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from iiwa_mj.sim.record import RunRecord
from iiwa_mj.sim.scenarios import SCENARIOS
from iiwa_mj.view.metrics import run_metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("media", nargs="?", type=Path, default=Path("media"), help="the media folder (default media)")
    media = parser.parse_args().media
    print(
        "| scenario | ticks | sim [s] | final [mm] | tilt [deg] | isotropy Jp start / worst / end "
        "| condition Jp start / worst / end | isotropy Jr start / worst / end | condition Jr start / worst / end |"
    )
    print("|---|---:|---:|---:|---:|---|---|---|---|")
    for s in SCENARIOS:
        rec = RunRecord.load_npz(media / s.name / "record.npz")
        m = run_metrics(rec)
        cells = []
        for series in (m.linear, m.angular):
            for values in (series.isotropy, series.condition_number):
                cells.append(f"{values[0]:.2f} / {np.max(values):.2f} / {values[-1]:.2f}")
        axes = np.vstack([rec.tool_axis[:1], rec.final_tool_axis[None]])
        tilt = np.degrees(np.arccos(np.clip(axes[0] @ axes[1], -1, 1)))
        print(
            f"| {s.name} | {rec.ticks} | {rec.final_t:.3f} | {1e3 * rec.final_error:.4f} | {tilt:.2f} | "
            + " | ".join(cells)
            + " |"
        )


if __name__ == "__main__":
    main()
