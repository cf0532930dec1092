"""A sweep's figures written as PNGs: :func:`plot_sweep` reads ``DIR/results.csv`` and writes every figure of
:func:`sweep_figures` into ``DIR/plots/``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from iiwa_mj.errors import InvalidInputError
from iiwa_mj.sweep.plots.charts import success_rate_figure, summary_figure
from iiwa_mj.sweep.plots.maps import workspace_figures
from iiwa_mj.sweep.plots.results import ACCEPTED, SweepResults, load_results
from iiwa_mj.sweep.plots.style import DPI

if TYPE_CHECKING:
    from matplotlib.figure import Figure

logger = logging.getLogger(__name__)


PLOTS_DIR = "plots"
"""Where :func:`plot_sweep` writes, inside the sweep's folder, unless told otherwise."""


def sweep_figures(results: SweepResults) -> Iterator[tuple[str, Figure]]:
    """Every figure of a sweep, in a fixed order: the workspace maps, success against each swept axis, the summary.

    Yields:
        ``(name, figure)``: ``workspace_status``, ``workspace_time``, ``workspace_tilt``,
        ``workspace_<column>`` per isotropy/condition column, ``success_<axis>`` per
        swept axis (:data:`AXES` order), then ``summary``.
    """
    yield from workspace_figures(results)
    for axis in results.swept:
        yield f"success_{axis}", success_rate_figure(results, axis)
    yield "summary", summary_figure(results)


def save_png(figure: Figure, path: Path) -> Path:
    """Writes ``figure`` as a PNG: to a temporary name first, then renamed, so no half-written file is ever seen."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.partial")
    try:
        figure.savefig(tmp, format="png", dpi=DPI)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    logger.debug("wrote %s", path)
    return path


def plot_sweep(sweep_dir: Path, out_dir: Path | None = None) -> list[Path]:
    """Writes the figures of a sweep's results.csv as PNGs.

    Args:
        sweep_dir: The sweep's folder (``iiwa-mj sweep --out DIR``), or its results.csv.
        out_dir: Where the PNGs go; ``sweep_dir/plots`` if None (created).

    Returns:
        The PNGs written, in :func:`sweep_figures` order.

    Raises:
        InvalidInputError: Naming 'sweep_dir' when results.csv is missing,
            unreadable or holds no rows; naming 'out' when ``out_dir`` cannot be a folder.
    """
    results = load_results(sweep_dir)
    if not len(results):
        raise InvalidInputError("sweep_dir", f"{results.path} holds no rows; {ACCEPTED} after at least one run")
    out_dir = Path(out_dir) if out_dir is not None else results.path.parent / PLOTS_DIR
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidInputError(
            "out", f"{out_dir}: cannot make the folder ({err.strerror}); accepted: a folder"
        ) from err
    raised = int(np.count_nonzero(results.outcomes == "error"))
    if raised == len(results):
        logger.warning("every run of %s raised (%d error rows): the figures show errors only", results.path, raised)
    elif raised:
        logger.info("%d of %d runs of %s raised", raised, len(results), results.path)
    written = []
    for name, figure in sweep_figures(results):
        written.append(save_png(figure, out_dir / f"{name}.png"))
    logger.info("wrote %d figures of %s into %s", len(written), results.path, out_dir)
    return written
