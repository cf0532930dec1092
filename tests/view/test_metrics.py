"""Manipulability metrics against hand-computed cases."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from iiwa_mj.sim.scenarios import scenario
from iiwa_mj.sim.simulate import simulate
from iiwa_mj.view.metrics import manipulability, manipulability_series, run_metrics


def _padded(block: np.ndarray, n: int = 7) -> np.ndarray:
    """A 3 x n Jacobian whose first columns are ``block`` and the rest zero."""
    jac = np.zeros((3, n))
    jac[:, : block.shape[1]] = block
    return jac


def _rotation(angles_rad: tuple[float, float, float]) -> np.ndarray:
    ax, ay, az = angles_rad
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _assert_same_axis(actual: np.ndarray, expected: np.ndarray) -> None:
    """Equal up to sign: an ellipsoid axis has no direction."""
    assert abs(abs(float(actual @ expected)) - 1.0) < 1e-12


def test_diagonal_jacobian_gives_its_entries_as_semi_axes_along_the_world_axes() -> None:
    """J = [diag(0.5, 2, 1) | 0]: semi-axes 2, 1, 0.5 along y, z, x; cond 16, isotropy 4, volume 1."""
    m = manipulability(_padded(np.diag([0.5, 2.0, 1.0])))
    np.testing.assert_allclose(m.semi_axes, [2.0, 1.0, 0.5], rtol=1e-14)
    assert m.condition_number == pytest.approx(16.0, rel=1e-14)
    assert m.isotropy == pytest.approx(4.0, rel=1e-14)
    assert m.volume == pytest.approx(1.0, rel=1e-14)
    for k, world_axis in enumerate(([0, 1, 0], [0, 0, 1], [1, 0, 0])):
        _assert_same_axis(m.axes[:, k], np.array(world_axis, dtype=float))


def test_isotropic_jacobian_has_condition_number_and_isotropy_one() -> None:
    """J = [0.3 I | 0]: a sphere of radius 0.3, cond = isotropy = 1, volume 0.027."""
    m = manipulability(_padded(0.3 * np.eye(3)))
    assert m.condition_number == pytest.approx(1.0, abs=1e-12)
    assert m.isotropy == pytest.approx(1.0, abs=1e-12)
    assert m.volume == pytest.approx(0.027, rel=1e-12)
    np.testing.assert_allclose(m.semi_axes, [0.3, 0.3, 0.3], rtol=1e-12)


def test_coupled_jacobian_matches_its_hand_computed_eigenvalues() -> None:
    """J = [[1,1,0],[0,1,0],[0,0,2]]: A has eigenvalues 4 and (3 +- sqrt 5)/2, so cond = 8/(3 - sqrt 5), volume 2."""
    m = manipulability(_padded(np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]])))
    lam = np.array([4.0, (3 + math.sqrt(5)) / 2, (3 - math.sqrt(5)) / 2])
    np.testing.assert_allclose(m.semi_axes, np.sqrt(lam), rtol=1e-13)
    assert m.condition_number == pytest.approx(8.0 / (3.0 - math.sqrt(5.0)), rel=1e-13)
    assert m.isotropy == pytest.approx(math.sqrt(8.0 / (3.0 - math.sqrt(5.0))), rel=1e-13)
    assert m.volume == pytest.approx(2.0, rel=1e-13)
    _assert_same_axis(m.axes[:, 0], np.array([0.0, 0.0, 1.0]))
    # The major axis of the 2 x 2 block [[2, 1], [1, 1]]: (1, (sqrt 5 - 1) / 2), normalised.
    major = np.array([1.0, (math.sqrt(5.0) - 1.0) / 2.0, 0.0])
    _assert_same_axis(m.axes[:, 1], major / np.linalg.norm(major))


def test_rotated_diagonal_jacobian_keeps_its_lengths_and_turns_its_axes() -> None:
    """J = R [diag(3, 2, 1) | 0]: the same semi-axes and figures, along the columns of R."""
    rotation = _rotation((0.4, -0.7, 1.1))
    m = manipulability(rotation @ _padded(np.diag([3.0, 2.0, 1.0])))
    np.testing.assert_allclose(m.semi_axes, [3.0, 2.0, 1.0], rtol=1e-13)
    assert m.condition_number == pytest.approx(9.0, rel=1e-12)
    assert m.isotropy == pytest.approx(3.0, rel=1e-12)
    assert m.volume == pytest.approx(6.0, rel=1e-12)
    for k in range(3):
        _assert_same_axis(m.axes[:, k], rotation[:, k])


def test_joint_space_rotation_does_not_change_the_ellipsoid() -> None:
    """J Q for an orthogonal 7 x 7 Q has the same J J^T, hence the same figures."""
    rng = np.random.default_rng(7)
    jac = rng.normal(size=(3, 7))
    q, _ = np.linalg.qr(rng.normal(size=(7, 7)))
    a, b = manipulability(jac), manipulability(jac @ q)
    np.testing.assert_allclose(b.semi_axes, a.semi_axes, rtol=1e-12)
    assert b.condition_number == pytest.approx(a.condition_number, rel=1e-10)
    assert b.volume == pytest.approx(a.volume, rel=1e-12)


def test_axes_form_a_right_handed_orthonormal_frame() -> None:
    """For random Jacobians the axes matrix is a rotation: orthonormal with determinant +1."""
    rng = np.random.default_rng(3)
    series = manipulability_series(rng.normal(size=(50, 3, 7)))
    for axes in series.axes:
        np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-12)
        assert np.linalg.det(axes) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize(
    "jac",
    [
        _padded(np.diag([1.0, 2.0, 0.0])),
        _padded(np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 2.0], [1.5, 1.0, 5.0]])),  # row 3 = row 1 + row 2
        np.zeros((3, 7)),
    ],
    ids=["zero-row", "dependent-rows", "zero"],
)
def test_rank_deficient_jacobian_gives_infinite_condition_number_without_warnings(jac: np.ndarray) -> None:
    """A singular J J^T gives cond = isotropy = inf and volume 0, with no numpy warning or error."""
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        m = manipulability(jac)
        series = manipulability_series(np.stack([jac, _padded(np.eye(3))]))
    assert m.condition_number == math.inf
    assert m.isotropy == math.inf
    assert m.volume == 0.0
    assert m.semi_axes[-1] == 0.0
    assert series.condition_number[0] == math.inf
    assert series.condition_number[1] == pytest.approx(1.0)


def test_series_rows_equal_the_single_jacobian_figures() -> None:
    """The batched computation gives, row by row, what the one-Jacobian function gives."""
    rng = np.random.default_rng(11)
    stack = rng.normal(size=(20, 3, 7))
    series = manipulability_series(stack)
    for k, jac in enumerate(stack):
        one = manipulability(jac)
        assert series.condition_number[k] == pytest.approx(one.condition_number, rel=1e-12)
        assert series.isotropy[k] == pytest.approx(one.isotropy, rel=1e-12)
        assert series.volume[k] == pytest.approx(one.volume, rel=1e-12)
        np.testing.assert_allclose(series.at(k).semi_axes, one.semi_axes, rtol=1e-12)


def test_run_metrics_uses_the_linear_and_angular_jacobians_of_every_tick() -> None:
    """run_metrics(record) has one row a tick: linear from jac_pos, angular from jac_rot."""
    record = simulate(scenario("A-close").config(max_time_s=0.05)).record
    metrics = run_metrics(record)
    assert len(metrics.linear) == len(metrics.angular) == record.ticks
    for k in (0, record.ticks - 1):
        assert metrics.linear.condition_number[k] == pytest.approx(
            manipulability(record.jac_pos[k]).condition_number, rel=1e-12
        )
        assert metrics.angular.volume[k] == pytest.approx(manipulability(record.jac_rot[k]).volume, rel=1e-12)
    # Jp is in m/rad and the arm is about a metre long; Jr's columns are unit joint axes.
    assert 0.05 < metrics.linear.semi_axes[0, 0] < 2.0
    assert metrics.angular.semi_axes[0, 0] <= math.sqrt(7.0) + 1e-9


@pytest.mark.parametrize(
    "bad", [np.zeros((2, 7)), np.zeros((4, 2, 7)), np.zeros((2, 2, 3, 7)), np.full((3, 7), np.nan)]
)
def test_malformed_jacobian_raises_value_error(bad: np.ndarray) -> None:
    """A Jacobian that is not 3 x n, or not finite, is refused with a ValueError."""
    with pytest.raises(ValueError):
        manipulability_series(bad)
