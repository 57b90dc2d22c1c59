"""N-D value types: ParameterGrid, ModelSet on a grid, LpvGrid's multilinear schedule.

References: scipy.interpolate.RegularGridInterpolator (method "linear", an independent
implementation of multilinear interpolation on a rectilinear grid) and central finite
differences of it for the partial slopes.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from lpv_model_server import EnvelopeError, GridError, InvalidValueError, LpvGrid, ModeDescriptor, ModelSet
from lpv_model_server.errors import DimensionError
from lpv_model_server.parameter_grid import ParameterGrid, corner_weights

AXES = {"mach": [0.5, 0.6, 0.75, 0.8], "altitude": [0.0, 2000.0, 5000.0], "mass": [40e3, 55e3]}


def _grid_set(axes: dict[str, list[float]], seed: int = 3) -> tuple[LpvGrid, dict[str, np.ndarray]]:
    rng = np.random.default_rng(seed)
    shape = tuple(len(v) for v in axes.values())
    arr = {"a": rng.normal(size=(*shape, 4, 4)), "b": rng.normal(size=(*shape, 4, 2)),
           "c": rng.normal(size=(*shape, 3, 4)), "d": rng.normal(size=(*shape, 3, 2)),
           "e": rng.normal(size=(*shape, 4, 1))}
    ms = ModelSet.from_grid_arrays(axes, arr["a"], arr["b"], arr["c"], arr["d"], arr["e"])
    return LpvGrid(ms, (ModeDescriptor("m0", 0, 2), ModeDescriptor("m1", 1, 2))), arr


def test_numbering_is_c_order_and_neighbours_differ_by_one_step() -> None:
    g = ParameterGrid(AXES)
    assert g.shape == (4, 3, 2) and g.size == 24 and g.ndim == 3
    for i in range(g.size):
        assert g.flat_index(g.multi_index(i)) == i
        assert g.point(i) == tuple(float(AXES[n][j]) for n, j in zip(g.names, g.multi_index(i), strict=True))
    np.testing.assert_array_equal(g.points[5], g.point(5))
    edges = g.edges()
    # 3*3*2 + 4*2*2 + 4*3*1 edges; each joins multi-indices one step apart on its axis
    assert len(edges) == 18 + 16 + 12
    for i, j, a in edges:
        d = np.subtract(g.multi_index(int(j)), g.multi_index(int(i)))
        assert d[a] == 1 and np.count_nonzero(d) == 1
    faces = list(g.faces())
    assert len(faces) == 3 * 2 * 2 + 3 * 1 * 3 + 2 * 1 * 4
    for (r, s), (c00, c10, c11, c01) in faces:
        m = [np.array(g.multi_index(c)) for c in (c00, c10, c11, c01)]
        assert (m[1] - m[0])[r] == 1 and (m[3] - m[0])[s] == 1 and np.array_equal(m[2] - m[0], m[1] + m[3] - 2 * m[0])


def test_one_axis_grid_is_a_path_without_faces() -> None:
    g = ParameterGrid({"mach": [0.1, 0.2, 0.3]})
    np.testing.assert_array_equal(g.edges(), [[0, 1, 0], [1, 2, 0]])
    assert list(g.faces()) == []


@pytest.mark.parametrize(("axes", "exc", "text"), [
    ({}, GridError, "at least one axis"),
    ({"mach": []}, GridError, "axis 'mach' has no values"),
    ({"mach": [0.5, 0.5]}, GridError, "axis 'mach' must be strictly increasing: index 1"),
    ({"mach": [0.5, 0.6], "altitude": [3.0, 1.0]}, GridError, "axis 'altitude' must be strictly increasing"),
    ({"mach": [0.5, float("nan")]}, InvalidValueError, "axis 'mach': value nan at index 1"),
    ({"": [1.0]}, InvalidValueError, "non-empty text"),
])
def test_bad_axes(axes: dict[str, list[float]], exc: type[Exception], text: str) -> None:
    with pytest.raises(exc, match=text.replace("(", r"\(")):
        ParameterGrid(axes)


def test_corner_weights_sum_to_one_and_match_products() -> None:
    rng = np.random.default_rng(0)
    t = rng.uniform(size=(5, 3))
    w = corner_weights(t)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, rtol=0, atol=1e-15)
    # corner 0b101: upper on axes 0 and 2, lower on axis 1
    np.testing.assert_allclose(w[:, 5], t[:, 0] * (1 - t[:, 1]) * t[:, 2], rtol=1e-15)


def test_corner_and_cell_weights_of_one_point() -> None:
    # Closed forms for t = (0.3, 0.5) with the corners in C order (axis 0 the leading bit): the products
    # (1 - t0 or t0)(1 - t1 or t1), and width_a times their derivative along axis a, zero on a one-value axis
    # (width 0), whose corners are the same point.
    from lpv_model_server.parameter_grid import cell_weights

    want = [0.7 * 0.5, 0.7 * 0.5, 0.3 * 0.5, 0.3 * 0.5]
    w = corner_weights(np.array([0.3, 0.5]))  # one point: shape (k,) -> (2^k,)
    assert w.shape == (4,)
    np.testing.assert_allclose(w, want, rtol=1e-15)
    corner, slopes = cell_weights([0.3, 0.5], [2.0, 0.0])
    np.testing.assert_allclose(corner, want, rtol=1e-15)
    np.testing.assert_array_equal(slopes, [[-0.5, -0.5, 0.5, 0.5], [0.0, 0.0, 0.0, 0.0]])


def test_a_grid_copied_through_its_reduction_is_equal() -> None:
    # A grid travels to Dask workers as its axes (__reduce__); copy.deepcopy goes through the same reduction.
    import copy

    grid = ParameterGrid(AXES)
    clone = copy.deepcopy(grid)
    assert clone == grid and clone is not grid and clone.describe(7) == grid.describe(7)


def test_modelset_on_grid_and_one_axis_accessors() -> None:
    grid, arr = _grid_set(AXES)
    ms = grid.models
    assert ms.shape == (4, 3, 2) and ms.parameter_names == ("mach", "altitude", "mass")
    np.testing.assert_array_equal(ms.stacked("a"), arr["a"])
    np.testing.assert_array_equal(ms[7].a, arr["a"][np.unravel_index(7, ms.shape)])
    with pytest.raises(GridError, match="parameter is defined for a 1-D set only"):
        _ = ms.parameter
    with pytest.raises(GridError, match="parameter_name is defined for a 1-D set only"):
        _ = ms.parameter_name
    with pytest.raises(GridError, match="1-D"):
        _ = grid.envelope
    with pytest.raises(DimensionError, match=r"should be \(4, 3, 2, rows, cols\)"):
        ModelSet.from_grid_arrays(AXES, arr["a"][:3], arr["b"], arr["c"])
    with pytest.raises(DimensionError, match="23 models for a grid of 4 x 3 x 2 = 24 points"):
        ModelSet.on_grid(AXES, ms.models[:23])
    sub = ms.subgrid([[0, 3], [0, 1, 2], [1]])
    assert sub.shape == (2, 3, 1)
    np.testing.assert_array_equal(sub.stacked("a"), arr["a"][[0, 3]][:, :, [1]])


def test_evaluate_exact_at_nodes() -> None:
    grid, arr = _grid_set(AXES)
    g = grid.grid
    for i in range(g.size):
        s = grid.evaluate(g.point(i))
        idx = np.unravel_index(i, g.shape)
        for k in "abcde":
            np.testing.assert_array_equal(getattr(s.model, k), arr[k][idx])


def test_evaluate_equals_regular_grid_interpolator_and_slopes_equal_central_differences() -> None:
    grid, arr = _grid_set(AXES)
    axes = tuple(np.asarray(v) for v in AXES.values())
    rng = np.random.default_rng(11)
    lo = np.array([v[0] for v in axes])
    hi = np.array([v[-1] for v in axes])
    for x in rng.uniform(lo, hi, size=(25, 3)):
        s = grid.evaluate(dict(zip(AXES, x, strict=True)))
        assert s.point == tuple(x) and not s.clamped and s.clamped_axes == ()
        for k in "abcde":
            ref = RegularGridInterpolator(axes, arr[k], method="linear")
            np.testing.assert_allclose(getattr(s.model, k), ref(x)[0], rtol=0, atol=1e-13)
            for a, name in enumerate(AXES):
                h = 1e-7 * (hi[a] - lo[a])
                xp, xm = x.copy(), x.copy()
                xp[a] += h
                xm[a] -= h
                fd = (ref(xp)[0] - ref(xm)[0]) / (2 * h)
                np.testing.assert_allclose(s.partials[name][k], fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def test_point_forms_and_per_axis_clamping() -> None:
    grid, _ = _grid_set(AXES)
    x = (0.7, 1000.0, 50e3)
    by_seq = grid.evaluate(x)
    by_map = grid.evaluate({"mass": 50e3, "mach": 0.7, "altitude": 1000.0})
    np.testing.assert_array_equal(by_seq.model.a, by_map.model.a)
    s = grid.evaluate((0.9, 1000.0, 10e3), out_of_envelope="clamp")
    assert s.clamped and s.clamped_axes == ("mach", "mass") and s.point == (0.8, 1000.0, 40e3)
    assert s.requested_point == (0.9, 1000.0, 10e3)
    np.testing.assert_array_equal(s.model.a, grid.evaluate((0.8, 1000.0, 40e3)).model.a)
    with pytest.raises(EnvelopeError, match="axis 'altitude'"):
        grid.evaluate((0.7, 6000.0, 50e3))
    with pytest.raises(InvalidValueError, match="missing"):
        grid.evaluate({"mach": 0.7, "altitude": 1.0})
    with pytest.raises(InvalidValueError, match="unknown"):
        grid.evaluate({"mach": 0.7, "altitude": 1.0, "mass": 5e4, "fuel": 1.0})
    with pytest.raises(InvalidValueError, match="has 2 values but the grid has 3 axes"):
        grid.evaluate((0.7, 1.0))
    with pytest.raises(InvalidValueError, match="a single number"):
        grid.evaluate(0.7)
    with pytest.raises(InvalidValueError, match="not finite"):
        grid.evaluate((0.7, float("inf"), 5e4))


def test_one_axis_fast_path_equals_the_general_cell_code() -> None:
    # The 1-D hot path (slopes precomputed per interval) against the k-axis code on the same grid.
    axes = {"mach": AXES["mach"]}
    grid, _ = _grid_set(axes)
    for m in np.linspace(0.5, 0.8, 31):
        fast = grid.evaluate(float(m))
        general = grid._evaluate_cell((float(m),), clamp=False)
        assert (fast.lower, fast.upper) == general.cells[0] and fast.weight == general.weights[0]
        for k in "abcde":
            np.testing.assert_array_equal(getattr(fast.model, k), getattr(general.model, k))
            np.testing.assert_array_equal(fast.slopes[k], general.partials["mach"][k])
            assert fast.partials["mach"][k] is fast.slopes[k]


def test_single_value_axis_has_zero_slope() -> None:
    grid, arr = _grid_set({"mach": [0.5, 0.7], "altitude": [3000.0]})
    s = grid.evaluate((0.6, 3000.0))
    np.testing.assert_array_equal(s.partials["altitude"]["a"], np.zeros((4, 4)))
    np.testing.assert_allclose(s.model.a, 0.5 * (arr["a"][0, 0] + arr["a"][1, 0]), rtol=0, atol=1e-15)


def test_equality_hash_repr_and_plain_forms() -> None:
    g = ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 9000.0]})
    same = ParameterGrid({"mach": np.array([0.5, 0.7]), "altitude": [0.0, 9000.0]})
    assert g == same and hash(g) == hash(same) and {g: 1}[same] == 1
    # any of names, shape or values differing makes another grid
    assert g != ParameterGrid({"mach": [0.5, 0.8], "altitude": [0.0, 9000.0]})              # values
    assert g != ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 4500.0, 9000.0]})      # shape
    assert g != ParameterGrid({"mach": [0.5, 0.7], "height": [0.0, 9000.0]})                # names
    assert g != ParameterGrid({"altitude": [0.5, 0.7], "mach": [0.0, 9000.0]})              # order of names
    assert g.__eq__("grid") is NotImplemented
    assert repr(g) == "ParameterGrid(mach: 2 from 0.5 to 0.7, altitude: 2 from 0 to 9000)"
    assert repr(ParameterGrid({"mach": [0.5, 0.6, 0.8]})) == "ParameterGrid(mach: 3 from 0.5 to 0.8)"
    assert g.as_dict() == {"mach": [0.5, 0.7], "altitude": [0.0, 9000.0]}
    assert all(type(x) is float for v in g.as_dict().values() for x in v)
    assert g.describe(3) == "grid point 3 (mach 0.7, altitude 9000)"
    assert g.axis("mach") == 0 and g.axis("altitude") == 1
    with pytest.raises(InvalidValueError, match=r"^no axis 'mass': the grid's axes are \['mach', 'altitude'\]$"):
        g.axis("mass")


def test_indices_outside_the_grid_are_named() -> None:
    g = ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 4500.0, 9000.0]})
    assert g.flat_index((1, 2)) == 5 and g.multi_index(5) == (1, 2)
    with pytest.raises(InvalidValueError, match=r"^index 2 on axis 'mach' is outside 0\.\.1$"):
        g.flat_index((2, 0))
    with pytest.raises(InvalidValueError, match=r"^index 3 on axis 'altitude' is outside 0\.\.2$"):
        g.flat_index((0, 3))
    with pytest.raises(InvalidValueError, match=r"^index -1 on axis 'mach' is outside 0\.\.1$"):
        g.flat_index((-1, 0))
    with pytest.raises(DimensionError, match=r"^multi-index \(1,\) has 1 entries but the grid has 2 axes$"):
        g.flat_index((1,))
    with pytest.raises(InvalidValueError, match=r"^point 6 is outside 0\.\.5$"):
        g.multi_index(6)
    with pytest.raises(InvalidValueError, match=r"^point -1 is outside 0\.\.5$"):
        g.point(-1)


def test_point_coercion_forms_and_messages() -> None:
    g = ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 9000.0]})
    assert g.coerce(np.array([0.6, 3000.0])) == (0.6, 3000.0)
    assert g.coerce([0.6, 3000]) == (0.6, 3000.0) and g.coerce({"altitude": 1.0, "mach": 0.6}) == (0.6, 1.0)
    with pytest.raises(InvalidValueError, match=r"^a single number 0\.7 was given but the grid has 2 axes"):
        g.coerce(0.7)
    with pytest.raises(InvalidValueError, match=r"^point \{'mach': 0\.6\} should give exactly the axes "
                       r"\['mach', 'altitude'\]; missing \['altitude'\]$"):
        g.coerce({"mach": 0.6})
    with pytest.raises(InvalidValueError, match=r"^point \{'mach': 0\.6, 'altitude': 1\.0, 'fuel': 2\.0\} should give "
                       r"exactly the axes \['mach', 'altitude'\]; unknown \['fuel'\]$"):
        g.coerce({"mach": 0.6, "altitude": 1.0, "fuel": 2.0})
    with pytest.raises(InvalidValueError, match=r"^parameter 'fast' is not a number$"):
        g.coerce("fast")
    with pytest.raises(InvalidValueError, match=r"^parameter 'x' is not a number \(axis 'altitude'\)$"):
        g.coerce([0.6, "x"])
    one = ParameterGrid({"mach": [0.5, 0.7]})
    assert one.coerce(0.6) == (0.6,) and one.coerce(np.float32(0.5)) == (0.5,) and one.coerce([0.6]) == (0.6,)
    with pytest.raises(InvalidValueError, match=r"^parameter inf is not finite$"):
        one.coerce(float("inf"))


@pytest.mark.parametrize(("indices", "text"), [
    ([[0, 1], []], r"indices \[\] on axis 'altitude'"),
    ([[0, 0], [0]], r"indices \[0, 0\] on axis 'mach'"),        # repeated: not increasing
    ([[1, 0], [0]], r"indices \[1, 0\] on axis 'mach'"),
    ([[-1, 1], [0]], r"indices \[-1, 1\] on axis 'mach'"),
    ([[0, 1], [0, 3]], r"indices \[0, 3\] on axis 'altitude'"),  # one past the end
])
def test_bad_subgrid_indices_are_named(indices: list[list[int]], text: str) -> None:
    g = ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 4500.0, 9000.0]})
    top = 1 if "mach" in text else 2
    with pytest.raises(GridError, match=f"^{text} must be increasing, within 0\\.\\.{top}, and at least one$"):
        g.subgrid(indices)


def test_subgrid_numbers_are_integer_flat_numbers() -> None:
    g = ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 4500.0, 9000.0]})
    sub, flat = g.subgrid([[0, 1], [0, 2]])
    assert sub == ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 9000.0]})
    assert flat.dtype == np.intp and flat.tolist() == [0, 2, 3, 5]
    with pytest.raises(DimensionError, match=r"^1 index lists for a grid of 2 axes$"):
        g.subgrid([[0, 1]])


def test_axis_values_are_read_only_float_vectors() -> None:
    g = ParameterGrid({"mach": [1, 2], "mass": 5.0})  # integers become floats, a number is a one-value axis
    assert g.shape == (2, 1) and all(v.dtype == np.float64 for v in g.values)
    assert g.values[1].tolist() == [5.0]
    with pytest.raises(ValueError, match="read-only"):
        g.values[0][0] = 3.0


_F = r"(np\.float64\()?"  # NumPy 2 prints a float64's repr so


class _RepeatingAxes(dict):  # a mapping whose iteration yields one name twice
    def items(self):  # type: ignore[override]
        return [("mach", [0.5]), ("mach", [0.6])]


@pytest.mark.parametrize(("axes", "exc", "text"), [
    ({}, GridError, r"^a parameter grid needs at least one axis$"),
    ([("mach", [0.5])], InvalidValueError, r"^axes should be a mapping of axis name to values, got list$"),
    (_RepeatingAxes(x=1), InvalidValueError, r"^axis name 'mach' repeats$"),
    ({"mach": ["fast"]}, InvalidValueError, r"^values of axis 'mach' are not numeric: "),
    ({"mach": [0.5, 0.6, 0.9, 0.7]}, GridError,
     rf"^axis 'mach' must be strictly increasing: index 3 \({_F}0\.7\)?\) does not exceed index 2 \({_F}0\.9\)?\)$"),
    ({"mach": [0.5, 0.6, 0.6]}, GridError,
     rf"^axis 'mach' must be strictly increasing: index 2 \({_F}0\.6\)?\) does not exceed index 1 \({_F}0\.6\)?\)$"),
])
def test_bad_axes_messages(axes: object, exc: type[Exception], text: str) -> None:
    with pytest.raises(exc, match=text):
        ParameterGrid(axes)  # type: ignore[arg-type]


def test_points_outside_the_envelope_are_named() -> None:
    one = ParameterGrid({"mach": [0.5, 0.7]})
    with pytest.raises(EnvelopeError, match=r"^mach = 0\.9 lies outside the envelope \[0\.5, 0\.7\]$"):
        one.cell((0.9,), clamp=False)
    two = ParameterGrid({"mach": [0.5, 0.7], "altitude": [0.0, 9000.0]})
    with pytest.raises(EnvelopeError, match=r"^axis 'altitude': altitude = -1\.0 lies outside the envelope "
                       r"\[0\.0, 9000\.0\]$"):
        two.cell((0.6, -1.0), clamp=False)
    assert two.cell((0.6, -1.0), clamp=True)[:3] == ((0.6, 0.0), ("altitude",), ((0, 1), (0, 1)))
