"""Value types: validation at the boundary and conversion to and from python-control."""

from __future__ import annotations

import control
import numpy as np
import pytest

from lpv_model_server import DimensionError, GridError, InvalidValueError, ModelSet, StateSpaceModel


def test_shapes_and_defaults() -> None:
    m = StateSpaceModel(-np.eye(3), np.ones((3, 2)), np.ones((4, 3)))
    assert (m.n_states, m.n_inputs, m.n_disturbances, m.n_outputs) == (3, 2, 0, 4)
    assert m.d.shape == (4, 2) and not m.d.any()
    with pytest.raises(ValueError, match="read-only"):
        m.a[0, 0] = 1.0
    with pytest.raises(AttributeError, match="immutable"):
        m.a = np.eye(3)  # type: ignore[misc]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((np.ones((2, 3)), np.ones((2, 1)), np.ones((1, 2))), "square"),
        ((-np.eye(2), np.ones((3, 1)), np.ones((1, 2))), r"matrix B has shape \(3, 1\) but should be \(2, any\)"),
        ((-np.eye(2), np.ones((2, 1)), np.ones((1, 3))), "matrix C"),
        ((-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), np.ones((2, 2))), "matrix D"),
        ((-np.eye(2), np.ones(2), np.ones((1, 2))), "2-D"),
    ],
)
def test_bad_shapes(args: tuple, match: str) -> None:
    with pytest.raises(DimensionError, match=match):
        StateSpaceModel(*args)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_entries_are_located(bad: float) -> None:
    a = -np.eye(3)
    a[1, 2] = bad
    with pytest.raises(InvalidValueError, match=r"grid point 5: matrix A has a non-finite entry .* at \(1, 2\)"):
        StateSpaceModel(a, np.ones((3, 1)), np.ones((1, 3)), where="grid point 5: ")


def test_model_set_validation() -> None:
    m = StateSpaceModel(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)))
    with pytest.raises(GridError, match="empty"):
        ModelSet([], [])
    with pytest.raises(GridError, match="strictly increasing: point 2"):
        ModelSet([0.5, 0.6, 0.6], [m, m, m])
    with pytest.raises(DimensionError, match="3 parameter values but 2 models"):
        ModelSet([0.5, 0.6, 0.7], [m, m])
    other = StateSpaceModel(-np.eye(3), np.ones((3, 1)), np.ones((1, 3)))
    with pytest.raises(DimensionError, match="grid point 1"):
        ModelSet([0.5, 0.6], [m, other])
    with pytest.raises(InvalidValueError, match="rigid_states"):
        ModelSet([0.5], [m], rigid_states=(0, 5))
    with pytest.raises(InvalidValueError, match="grid point 1"):
        ModelSet([0.5, np.nan], [m, m])


def test_from_arrays_locates_bad_point() -> None:
    a = np.stack([-np.eye(2)] * 3)
    a[2, 0, 1] = np.nan
    with pytest.raises(InvalidValueError, match="grid point 2: matrix A"):
        ModelSet.from_arrays([0.5, 0.6, 0.7], a, np.ones((3, 2, 1)), np.ones((3, 1, 2)))


def test_control_round_trip() -> None:
    rng = np.random.default_rng(0)
    m = StateSpaceModel(-np.eye(3) + 0.1 * rng.standard_normal((3, 3)), rng.standard_normal((3, 2)),
                        rng.standard_normal((2, 3)), rng.standard_normal((2, 2)), rng.standard_normal((3, 1)),
                        input_names=["elevator", "flap"], disturbance_names=["gust"], output_names=["q", "alpha"])
    sys = m.to_control()
    assert sys.ninputs == 3 and list(sys.input_labels) == ["elevator", "flap", "gust"]
    back = StateSpaceModel.from_control(sys, n_disturbances=1)
    for k in ("a", "b", "c", "d", "e"):
        np.testing.assert_array_equal(getattr(back, k), getattr(m, k))
    assert back.disturbance_names == ("gust",) and back.output_names == ("q", "alpha")
    ms = ModelSet.from_control([0.5, 0.6], [sys, sys], n_disturbances=1)
    assert len(ms) == 2 and ms.e.shape == (2, 3, 1)
    with pytest.raises(InvalidValueError, match="discrete"):
        StateSpaceModel.from_control(control.ss(0.5, 1, 1, 0, dt=0.1))
