"""The figures' axes: the log error axis labelled in plain numbers, decades or, within one, minor ticks."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.figure import Figure

from iiwa_mj.arm.model import ArmModel
from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.view.metrics import run_metrics
from iiwa_mj.view.plots import metrics_figure, minor_log_label


def test_error_axis_is_labelled_in_plain_decades(arm: ArmModel) -> None:
    """A whole run's log error axis carries plain-number labels (no mathtext), one per decade, each its tick's value."""
    record = simulate(scenario("A-close").config(), arm).record
    figure = metrics_figure(record, run_metrics(record))
    figure.canvas.draw()
    axis = figure.axes[0]
    low, high = axis.get_ylim()
    ticks = axis.yaxis.get_major_ticks() + axis.yaxis.get_minor_ticks()
    shown = [(t.get_loc(), t.label1.get_text()) for t in ticks if low <= t.get_loc() <= high and t.label1.get_text()]
    assert len(shown) >= 3
    for where, text in shown:
        assert float(text) == pytest.approx(where)
        assert np.log10(where) == pytest.approx(round(np.log10(where)))


def test_minor_error_ticks_are_labelled_only_within_a_decade() -> None:
    """Spanning less than a decade (say 1.5 to 6 mm) the minor ticks carry the labels; over more, only decades do."""
    figure = Figure()
    axis = figure.add_subplot()
    axis.set_yscale("log")
    axis.set_ylim(1.5, 6.0)
    assert minor_log_label(axis, 2.0) == "2" and minor_log_label(axis, 5.0) == "5"
    axis.set_ylim(0.1, 600.0)
    assert minor_log_label(axis, 2.0) == ""
