"""Grid reduction on N-D grids: tensor sub-grids, the certified error at every dropped point, and
``optimal`` against brute force.

Independent reference: the sigma-shifted H2 norm of the error system ``G^j - G_interp`` from
its state-space realisation, ``trace(C_e P C_e')`` with ``(A_e - sigma I) P + P (A_e - sigma I)' +
B_e B_e' = 0`` solved by ``scipy.linalg.solve_continuous_lyapunov`` (no code shared with the
production pole-residue norms), where ``G_interp`` is the transfer function of the multilinearly
interpolated aligned matrices of the cell's retained corners (``scipy.interpolate``'s
``RegularGridInterpolator`` on the retained sub-grid).
"""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest
import scipy.linalg
from nd_sets import modal_set
from scipy.interpolate import RegularGridInterpolator

from lpv_model_server import GridError, agssd, align_modes
from lpv_model_server.alignment import AlignmentResult

AXES = {"mach": np.linspace(0.5, 0.9, 5), "altitude": np.linspace(0.0, 9000.0, 4)}


@pytest.fixture(scope="module")
def aligned() -> AlignmentResult:
    return align_modes(modal_set(AXES))


def _h2(a: np.ndarray, b: np.ndarray, c: np.ndarray, sigma: float) -> float:
    shifted = a - sigma * np.eye(a.shape[0])
    p = scipy.linalg.solve_continuous_lyapunov(shifted, -b @ b.T)
    return float(np.sqrt(max(np.trace(c @ p @ c.T), 0.0)))


def _reference_errors(al: AlignmentResult, retained: list[list[int]]) -> dict[int, float]:
    """Independent errors at every dropped point of the tensor sub-grid (aeroelastic part, u -> y)."""
    g = al.grid
    nu = al.models[0].model.n_inputs
    s = al.models[0].aero_slice
    stacks = {k: np.stack([getattr(mm.model, k) for mm in al.models]).reshape(*g.shape, *getattr(
        al.models[0].model, k).shape) for k in ("a", "b", "c")}
    axes = [v[r] for v, r in zip(g.values, retained, strict=True)]
    interp = {k: RegularGridInterpolator(axes, v[np.ix_(*retained)], method="linear") for k, v in stacks.items()}
    kept = set(int(i) for i in np.ravel_multi_index(np.meshgrid(*retained, indexing="ij"), g.shape).reshape(-1))
    out = {}
    for j in range(g.size):
        if j in kept:
            continue
        x = np.array(g.point(j))
        mj = al.models[j].model
        at = interp["a"](x)[0][s, s]
        bt = interp["b"](x)[0][s, :nu]
        ct = interp["c"](x)[0][:, s]
        n = at.shape[0]
        a_e = np.block([[mj.a[s, s], np.zeros((n, n))], [np.zeros((n, n)), at]])
        out[j] = _h2(a_e, np.vstack([mj.b[s, :nu], bt]), np.hstack([mj.c[:, s], -ct]), al.sigma)
    return out


@pytest.mark.parametrize("criterion", ["agssd", "interpolation", "optimal"])
@pytest.mark.parametrize("delta", [0.02, 0.08, 0.3])
def test_every_dropped_point_is_certified_against_the_reference(aligned: AlignmentResult, criterion: str,
                                                                delta: float) -> None:
    red = agssd(aligned, delta=delta, criterion=criterion)
    kept = [list(r) for r in red.retained_axes]
    for a, r in enumerate(kept):
        assert r[0] == 0 and r[-1] == aligned.grid.shape[a] - 1  # both ends of every axis
    _, flat = aligned.grid.subgrid(kept)
    assert tuple(int(i) for i in flat) == red.retained
    ref = _reference_errors(aligned, kept)
    assert set(ref) == set(red.dropped_errors)
    for j, e in ref.items():
        assert red.dropped_errors[j] == pytest.approx(e, rel=1e-7, abs=1e-12)
    if ref:
        assert red.max_error == pytest.approx(max(ref.values()), rel=1e-7)
        assert ref[red.max_error_point] == pytest.approx(max(ref.values()), rel=1e-7)
    if criterion != "agssd":
        assert red.certified and max(ref.values(), default=0.0) <= delta * (1 + 1e-9)


@pytest.mark.parametrize("delta", [0.01, 0.03, 0.08, 0.2])
def test_optimal_is_the_fewest_points_by_brute_force(aligned: AlignmentResult, delta: float) -> None:
    g = aligned.grid
    best = None
    inner = [list(range(1, n - 1)) for n in g.shape]
    options = [[[0, *c, n - 1] for size in range(len(ix) + 1) for c in itertools.combinations(ix, size)]
               for ix, n in zip(inner, g.shape, strict=True)]
    for kept in itertools.product(*options):
        ref = _reference_errors(aligned, [list(r) for r in kept])
        if max(ref.values(), default=0.0) <= delta:
            count = int(np.prod([len(r) for r in kept]))
            if best is None or count < best:
                best = count
    red = agssd(aligned, delta=delta, criterion="optimal")
    assert len(red.retained) == best
    inter = agssd(aligned, delta=delta, criterion="interpolation")
    assert len(inter.retained) >= best


def test_agssd_holds_eq14_on_every_line(aligned: AlignmentResult) -> None:
    from lpv_model_server import modal_difference_norm

    delta = 0.4
    red = agssd(aligned, delta=delta, criterion="agssd")
    g = aligned.grid
    idx = np.arange(g.size).reshape(g.shape)
    for a, kept in enumerate(red.retained_axes):
        lines = np.moveaxis(idx, a, -1).reshape(-1, g.shape[a])
        for i, k in itertools.pairwise(kept):
            if k > i + 1:  # a dropped run: the first retained and the last dropped point within delta on every line
                worst = max(modal_difference_norm(aligned.models[int(ln[i])], aligned.models[int(ln[k - 1])],
                                                  metric="h2", sigma=aligned.sigma) for ln in lines)
                assert worst <= delta


def test_optimal_refuses_an_enumeration_beyond_its_limit(aligned: AlignmentResult) -> None:
    with pytest.raises(GridError, match=r"would enumerate .* sub-grids .* use criterion 'interpolation'"):
        agssd(aligned, delta=0.3, criterion="optimal", max_enumeration=1)


def test_optimal_enumerates_up_to_its_limit_inclusive(aligned: AlignmentResult) -> None:
    # The refusal names the grid and the count of sub-grids it would enumerate; a limit equal to that count is
    # allowed (the limit is inclusive) and gives the optimum found without a limit.
    with pytest.raises(GridError, match=r"on this 5 x 4 grid would enumerate (\d+) sub-grids") as info:
        agssd(aligned, delta=0.3, criterion="optimal", max_enumeration=1)
    match = re.search(r"enumerate (\d+) sub-grids", str(info.value))
    assert match is not None
    n = int(match.group(1))
    assert n > 1
    at_limit = agssd(aligned, delta=0.3, criterion="optimal", max_enumeration=n)
    assert at_limit.retained_axes == agssd(aligned, delta=0.3, criterion="optimal").retained_axes
    with pytest.raises(GridError, match=f"would enumerate {n} sub-grids"):
        agssd(aligned, delta=0.3, criterion="optimal", max_enumeration=n - 1)


@pytest.mark.parametrize("criterion", ["agssd", "interpolation", "optimal"])
def test_an_axis_of_two_values_keeps_both(criterion: str) -> None:
    # Both ends of every axis are always retained: an axis of two values keeps both, however large delta is.
    al = align_modes(modal_set({"mach": np.linspace(0.5, 0.9, 5), "altitude": [0.0, 9000.0]}))
    red = agssd(al, delta=1e6, criterion=criterion)
    assert red.retained_axes == ((0, 4), (0, 1))


def test_optimal_below_every_error_keeps_the_whole_grid(aligned: AlignmentResult) -> None:
    # With delta below the smallest interpolation error of any point, no point can be dropped: the optimum is
    # the whole grid, with no dropped point (largest error 0, at no point).
    red = agssd(aligned, delta=1e-14, criterion="optimal")
    assert red.retained_axes == ((0, 1, 2, 3, 4), (0, 1, 2, 3))
    assert red.dropped_errors == {} and red.max_error == 0.0 and red.max_error_point == -1


def test_three_axes(aligned: AlignmentResult) -> None:
    axes = {"mach": np.linspace(0.5, 0.9, 4), "altitude": [0.0, 4500.0, 9000.0], "mass": [40e3, 50e3, 60e3]}
    al = align_modes(modal_set(axes))
    for criterion in ("interpolation", "optimal"):
        red = agssd(al, delta=0.1, criterion=criterion)
        ref = _reference_errors(al, [list(r) for r in red.retained_axes])
        assert max(ref.values(), default=0.0) <= 0.1 * (1 + 1e-9)
        for j, e in ref.items():
            assert red.dropped_errors[j] == pytest.approx(e, rel=1e-7, abs=1e-12)


def test_cmca_sums_eq21_over_every_point_of_the_grid(aligned: AlignmentResult) -> None:
    # eq. (21): M_j = sum over all p1 x p2 points of v_j^i, each v_j^i from its own Lyapunov solution (scipy).
    from lpv_model_server import cmca

    res = cmca(aligned, n_modes=3)
    assert res.costs_sigma.shape == (aligned.grid.size, aligned.n_modes)
    ref = np.zeros(aligned.n_modes)
    for mm in aligned.models:
        s = mm.aero_slice
        a = mm.model.a[s, s] - aligned.sigma * np.eye(s.stop - s.start)
        e = mm.model.e[s]
        p = scipy.linalg.solve_continuous_lyapunov(a, -e @ e.T)
        c = mm.model.c[:, s]
        contrib = np.einsum("rk,kl,rl->k", c, p, c)
        ref += [contrib[mm.block(j).start - s.start:mm.block(j).stop - s.start].sum() for j in range(mm.n_modes)]
    np.testing.assert_allclose(res.composite_sigma, ref, rtol=1e-9)
    # the reduced grid on the retained sub-grid keeps the N-D axes
    red = agssd(aligned, delta=0.08, criterion="optimal")
    sub = aligned.grid.subgrid(red.retained_axes)[0]
    grid = res.grid(red.retained, axes=sub)
    assert grid.grid == sub and grid.models[0].n_states == 2 * len(res.retained)


@pytest.mark.parametrize(("shape", "delta"), [((7, 5), 0.0075), ((7, 5), 0.02), ((9, 5), 0.01), ((9, 5), 0.02),
                                               ((7, 4), 0.01), ((8, 5), 0.015)])
def test_interpolation_refines_at_the_worst_point_on_its_widest_cell_axis(shape: tuple[int, int],
                                                                          delta: float) -> None:
    # The documented criterion, replayed with the independent errors: on each axis the 1-D interpolation
    # criterion (greedy farthest spans) with every span checked on every line along that axis; then add the
    # index of the worst dropped point (ties: the lower point) on the axis, among those where it is dropped,
    # whose retained cell around it spans the most grid values (ties: the first axis), until every dropped
    # point is within delta.  (These bounds need refining: the per-axis selection alone exceeds them.)
    from independent import aero_system, difference, greedy_spans, h2_shifted, lerp_system

    al = align_modes(modal_set({"mach": np.linspace(0.5, 0.9, shape[0]), "altitude": np.linspace(0.0, 9000.0,
                                                                                                  shape[1])}))
    g = al.grid
    idx = np.arange(g.size).reshape(g.shape)

    def line_worst(axis: int, i: int, k: int) -> float:
        v = g.values[axis]
        worst = 0.0
        for ln in np.moveaxis(idx, axis, -1).reshape(-1, g.shape[axis]):
            ends = aero_system(al.models[int(ln[i])]), aero_system(al.models[int(ln[k])])
            for j in range(i + 1, k):
                lerp = lerp_system(*ends, (v[j] - v[i]) / (v[k] - v[i]))
                worst = max(worst, h2_shifted(difference(aero_system(al.models[int(ln[j])]), lerp), al.sigma))
        return worst

    kept = [greedy_spans(n, delta, lambda i, k, a=a: line_worst(a, i, k)) for a, n in enumerate(g.shape)]
    errs = _reference_errors(al, kept)
    assert max(errs.values()) > delta
    while errs and max(errs.values()) > delta:
        j = min(errs, key=lambda q: (-errs[q], q))
        multi = g.multi_index(j)
        best, width = -1, -1
        for a, r in enumerate(kept):
            if multi[a] not in r:
                pos = int(np.searchsorted(r, multi[a]))
                if r[pos] - r[pos - 1] > width:
                    best, width = a, r[pos] - r[pos - 1]
        kept[best] = sorted([*kept[best], multi[best]])
        errs = _reference_errors(al, kept)
    red = agssd(al, delta=delta, criterion="interpolation")
    assert [list(r) for r in red.retained_axes] == kept


@pytest.mark.parametrize("criterion", ["interpolation", "optimal"])
def test_an_error_equal_to_delta_is_within_the_bound(criterion: str) -> None:
    # The bound is inclusive (<=): with delta equal to the largest remaining error of its own reduction (the
    # very float the code computed; found by iterating delta <- max error to a fixed point), the reduction is
    # the same as with delta one ulp above it.
    al = align_modes(modal_set({"mach": np.linspace(0.5, 0.9, 7), "altitude": np.linspace(0.0, 9000.0, 5)}))
    for d in (0.01, 0.02):
        e = d
        for _ in range(10):
            red = agssd(al, delta=e, criterion=criterion)
            if red.max_error == e:
                break
            e = red.max_error
        assert red.max_error == e
        above = agssd(al, delta=float(np.nextafter(e, np.inf)), criterion=criterion)
        assert red.retained_axes == above.retained_axes


def test_agssd_hinf_holds_eq15_on_every_line_by_slicot(aligned: AlignmentResult) -> None:
    # Eq. (14) with the sigma-Hinf distance of eq. (15) on a 2-D grid: for every dropped run of every axis, the
    # first retained and the last dropped point are within delta on every line, by SLICOT AB13DD (slycot) on the
    # shifted difference system; and some run was dropped.
    from independent import aero_system, difference, hinf_shifted

    delta = 10.0  # the Hinf distances of this set are larger than its H2 ones
    red = agssd(aligned, delta=delta, criterion="agssd", metric="hinf", tol=1e-10)
    g = aligned.grid
    idx = np.arange(g.size).reshape(g.shape)
    runs = 0
    for a, kept in enumerate(red.retained_axes):
        lines = np.moveaxis(idx, a, -1).reshape(-1, g.shape[a])
        for i, k in itertools.pairwise(kept):
            if k > i + 1:
                runs += 1
                worst = max(hinf_shifted(difference(aero_system(aligned.models[int(ln[i])]),
                                                    aero_system(aligned.models[int(ln[k - 1])])), aligned.sigma)
                            for ln in lines)
                assert worst <= delta * (1 + 1e-8)
    assert runs > 0 and red.metric == "hinf"


def test_optimal_on_a_grid_whose_longer_axis_is_not_the_first() -> None:
    # The exact N-D optimum enumerates the shorter axes and runs the dynamic programme along the longest one;
    # here that is the second axis.  Brute force over every tensor sub-grid with the independent errors.
    al = align_modes(modal_set({"mach": [0.5, 0.7, 0.9], "altitude": np.linspace(0.0, 9000.0, 6)}))
    for delta in (0.02, 0.08):
        best = None
        for inner_m in ([], [1]):
            for size in range(5):
                for inner_h in itertools.combinations(range(1, 5), size):
                    kept = [[0, *inner_m, 2], [0, *inner_h, 5]]
                    if max(_reference_errors(al, kept).values(), default=0.0) <= delta:
                        count = len(kept[0]) * len(kept[1])
                        best = count if best is None else min(best, count)
        red = agssd(al, delta=delta, criterion="optimal")
        assert len(red.retained) == best and red.certified
    # The index sets enumerated are those of the shorter axis (Mach, 3 values: at most 2 sets), named in the refusal.
    with pytest.raises(GridError, match=r"would enumerate (\d) sub-grids of the axes other than 'altitude'") as info:
        agssd(al, delta=0.08, criterion="optimal", max_enumeration=0)
    match = re.search(r"enumerate (\d) sub-grids", str(info.value))
    assert match is not None and int(match.group(1)) <= 2
    assert agssd(al, delta=0.08, criterion="optimal", max_enumeration=2).retained == red.retained


@pytest.mark.parametrize("criterion", ["agssd", "interpolation", "optimal"])
def test_a_one_value_axis_keeps_its_value(criterion: str) -> None:
    # A 5 x 1 grid: the altitude axis has one value, always kept; the Mach axis is reduced as on a 1-D grid.
    al = align_modes(modal_set({"mach": np.linspace(0.5, 0.9, 5), "altitude": [3000.0]}))
    delta = 8.0 if criterion == "agssd" else 0.2  # eq. (14) bounds pair distances: much larger than the errors
    red = agssd(al, delta=delta, criterion=criterion)
    assert red.retained_axes[1] == (0,) and red.retained_axes[0][0] == 0 and red.retained_axes[0][-1] == 4
    assert len(red.retained_axes[0]) < 5
    ref = _reference_errors(al, [list(r) for r in red.retained_axes])
    if criterion != "agssd":
        assert max(ref.values()) <= delta * (1 + 1e-9)
