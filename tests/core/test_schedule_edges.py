"""The online schedule at its edges: one- and two-point grids, nodes, read-only results, bad input messages."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lpv_model_server import (
    DimensionError,
    InvalidValueError,
    LpvGrid,
    ModeDescriptor,
    ModelSet,
    ParameterGrid,
    align_modes,
    cmca,
)


@pytest.fixture
def reduced(smooth_set):
    ms, _ = smooth_set(p=5, m=3, seed=8)
    return cmca(align_modes(ms), n_modes=2)


def test_single_point_grid_is_constant_with_zero_slopes(reduced) -> None:
    grid = reduced.grid([2])
    assert grid.envelope == (grid.parameter[0], grid.parameter[0])
    got = grid.evaluate(float(grid.parameter[0]))
    assert (got.lower, got.upper, got.weight, got.clamped) == (0, 0, 0.0, False)
    for k in ("a", "b", "c", "d", "e"):
        np.testing.assert_array_equal(getattr(got.model, k), getattr(grid.models[0], k))
        assert got.slopes[k].shape == getattr(grid.models[0], k).shape
        assert not np.any(got.slopes[k])
    assert got.model.state_names == grid.models[0].state_names
    clamped = grid.evaluate(5.0, out_of_envelope="clamp")
    assert clamped.clamped and clamped.parameter == grid.parameter[0]


def test_two_point_grid_slopes_are_the_difference_quotient(reduced) -> None:
    grid = reduced.grid([0, 4])
    m0, m1 = (float(x) for x in grid.parameter)
    got = grid.evaluate(0.25 * m0 + 0.75 * m1)
    assert (got.lower, got.upper) == (0, 1) and got.weight == pytest.approx(0.75)
    for k in ("a", "b", "c", "e"):
        dq = (getattr(grid.models[1], k) - getattr(grid.models[0], k)) / (m1 - m0)
        np.testing.assert_allclose(got.slopes[k], dq, rtol=1e-12, atol=1e-12 * np.abs(dq).max())
        assert np.any(got.slopes[k])


def test_at_an_interior_node_the_bracket_is_the_interval_to_the_right(reduced) -> None:
    grid = reduced.grid([0, 2, 4])
    m = [float(x) for x in grid.parameter]
    got = grid.evaluate(m[1])
    assert (got.lower, got.upper, got.weight) == (1, 2, 0.0)
    right = (grid.models[2].a - grid.models[1].a) / (m[2] - m[1])
    np.testing.assert_allclose(got.slopes["a"], right, rtol=1e-12, atol=1e-12 * np.abs(right).max())
    # The last node belongs to the last interval (weight 1).
    end = grid.evaluate(m[2])
    assert (end.lower, end.upper, end.weight) == (1, 2, 1.0)


def test_grid_freezes_what_it_was_given(reduced) -> None:
    prov = {"norm": "h2"}
    grid = reduced.grid([0, 2, 4], provenance=prov)
    prov["norm"] = "changed"
    assert grid.provenance == {"norm": "h2"}
    again = LpvGrid(grid.models, list(grid.modes), grid.provenance)
    assert isinstance(again.modes, tuple) and again.modes == grid.modes


def test_errors_say_what_is_wrong(reduced) -> None:
    grid = reduced.grid([0, 2, 4])
    with pytest.raises(InvalidValueError, match=r"parameter 'fast' is not a number"):
        grid.evaluate("fast")  # type: ignore[arg-type]
    with pytest.raises(InvalidValueError, match=r"parameter nan is not finite"):
        grid.evaluate(float("nan"))
    with pytest.raises(InvalidValueError, match=r"out_of_envelope='wrap'; expected 'error' or 'clamp'"):
        grid.evaluate(0.6, out_of_envelope="wrap")  # type: ignore[arg-type]
    n = grid.models[0].n_states
    with pytest.raises(DimensionError, match=rf"mode blocks add up to {n - 2} states but the models have {n}"):
        LpvGrid(grid.models, grid.modes[:-1])


def test_from_arrays_builds_the_same_grid(reduced) -> None:
    grid = reduced.grid([0, 2, 4], provenance={"norm": "h2"})
    ms = grid.models
    again = LpvGrid.from_arrays(ms.parameter, ms.a, ms.b, ms.c, ms.d, ms.e, modes=grid.modes,
                                provenance={"norm": "h2"}, parameter_name=ms.parameter_name)
    assert again.modes == grid.modes and again.provenance == grid.provenance
    for x in (0.55, 0.7, 0.8):
        np.testing.assert_array_equal(again.evaluate(x).model.a, grid.evaluate(x).model.a)
    assert LpvGrid.from_arrays(ms.parameter, ms.a, ms.b, ms.c, None, None,
                               modes=(ModeDescriptor("all", -1, ms[0].n_states, False),)).provenance == {}


def _two_axis_grid(reduced) -> LpvGrid:
    """The reduced models of the first four points placed on a 2 x 2 (Mach, altitude) grid."""
    one = reduced.grid([0, 1, 2, 3])
    pg = ParameterGrid({"mach": [0.5, 0.6], "altitude": [0.0, 5000.0]})
    return LpvGrid(ModelSet.on_grid(pg, one.models.models, rigid_states=one.models.rigid_states), one.modes)


def test_one_axis_result_fills_its_per_axis_fields(reduced) -> None:
    grid = reduced.grid([0, 2, 4])
    lo, hi = grid.envelope
    x = 0.3 * lo + 0.7 * hi
    got = grid.evaluate(x)
    assert got.requested_point == (x,) and got.point == (x,)
    assert got.weights == (got.weight,) and got.cells == ((got.lower, got.upper),) and got.clamped_axes == ()
    out = grid.evaluate(hi + 1.0, out_of_envelope="clamp")
    assert out.clamped_axes == ("mach",) and out.requested_point == (hi + 1.0,) and out.point == (hi,)


def test_several_axes_result_has_nan_one_axis_fields_and_per_axis_cells(reduced) -> None:
    grid = _two_axis_grid(reduced)
    got = grid.evaluate({"mach": 0.55, "altitude": 1000.0})
    assert np.isnan(got.parameter) and np.isnan(got.requested) and np.isnan(got.weight)
    assert (got.lower, got.upper, got.slopes, got.clamped) == (-1, -1, {}, False)
    assert got.cells == ((0, 1), (0, 1)) and got.weights == pytest.approx((0.5, 0.2), abs=1e-12)


def test_results_on_one_and_several_axes_are_read_only(reduced) -> None:
    # The node hands these arrays out and caches them: nobody may write into the grid's results.
    one = reduced.grid([0, 2, 4]).evaluate(0.6)
    nd = _two_axis_grid(reduced).evaluate((0.55, 1000.0))
    for got in (one, nd):
        for k in ("a", "b", "c", "d", "e"):
            assert not getattr(got.model, k).flags.writeable
            for partial in got.partials.values():
                assert not partial[k].flags.writeable


def test_mode_names_are_checked_counted_and_kept(reduced) -> None:
    grid = reduced.grid([0, 2, 4])  # the rigid block and two aeroelastic modes
    named = LpvGrid(grid.models, grid.modes, {}, ["bending 1", "torsion 1"])  # type: ignore[arg-type]
    assert named.mode_names == ("bending 1", "torsion 1")
    assert named.mode_labels == ("rigid", "bending 1", "torsion 1")
    with pytest.raises(DimensionError, match=r"^3 mode names for 2 aeroelastic modes$"):
        LpvGrid(grid.models, grid.modes, {}, ("a", "b", "c"))
    with pytest.raises(InvalidValueError, match=r"^the grid's mode names: mode names must be non-empty, distinct"):
        LpvGrid(grid.models, grid.modes, {}, ("a", "a"))
    ms = grid.models
    again = LpvGrid.from_arrays(ms.parameter, ms.a, ms.b, ms.c, ms.d, ms.e, modes=grid.modes,
                                mode_names=["bending 1", "torsion 1"])
    assert again.mode_names == ("bending 1", "torsion 1")


def test_one_point_grid_with_wrong_blocks_and_slopes_that_overflow(reduced) -> None:
    one = reduced.grid([1])
    n = one.models[0].n_states
    with pytest.raises(DimensionError, match=rf"^mode blocks add up to {n - 2} states but the models have {n}$"):
        LpvGrid(one.models, one.modes[:-1])
    # Finite entries whose difference quotient overflows give infinite slopes (reported by the server's
    # check of the file), without a warning.
    a = np.array([[[1e308]], [[-1e308]]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        huge = LpvGrid.from_arrays([0.0, 1.0], a, np.ones((2, 1, 1)), np.ones((2, 1, 1)), None, None,
                                   modes=(ModeDescriptor("x", 0, 1),))
    assert huge.evaluate(0.5).slopes["a"][0, 0] == -np.inf
