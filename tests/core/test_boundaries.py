"""Boundaries that bite: each criterion's comparison tested with delta equal to an error known in closed form.

The models are one complex mode with the fixed, unstable eigenvalue ``lambda = 1/2 + j/2`` and output
gain ``g`` (``G_g(s) = g / (s - lambda) + g / (s - conj lambda)``: the 2x2 block ``[[a, b], [-b, a]]``
with input rows ``[2; 0]`` and output columns ``[g, 0]``, eq. 3), so that with ``sigma = 1`` the shifted
pole is ``q = -1/2 + j/2`` and every error is a multiple of one closed form (residue theorem,
``||sum_t r_t / (s - q_t)||_2^2 = -sum_ab conj(r_a) r_b / (conj(q_a) + q_b)``)::

    ||G_g(s + 1) - G_h(s + 1)||_2^2 = (g - h)^2 (1 + 1 + (1 - j)/2 + (1 + j)/2) = 3 (g - h)^2.

With integer gains every term of that sum is exact in binary floating point, and ``sqrt`` is correctly
rounded, so ``np.sqrt(3 (g - h)^2)`` is the very float the norm must return: a ``<=`` turned into ``<``
(or the norm compared squared) changes the retained points.  The Hinf counterpart has the closed form
``max_w |2 (jw + 1/2) / ((jw)^2 + jw + 1/2)| = sqrt(2 (1 + sqrt 5))`` (at ``w^2 = (sqrt 5 - 1) / 4``),
exact to the iteration's tolerance only, so its boundaries are tested with a relative margin of 1e-6.
"""

from __future__ import annotations

import numpy as np
import pytest
from independent import h2_shifted, hinf_shifted

from lpv_model_server import InvalidValueError, ModalModel, StateSpaceModel, agssd, align_modes, cmca
from lpv_model_server.gridding import interpolation_errors

SIGMA = 1.0
LAM = complex(0.5, 0.5)
#: sqrt(2 (1 + sqrt 5)): peak gain of G_1(s + 1) (closed form above).
HINF_UNIT = float(np.sqrt(2.0 * (1.0 + np.sqrt(5.0))))


def gain_models(gains: list[float]) -> list[ModalModel]:
    """One fluttering mode ``lambda = 1/2 + j/2`` with output gains ``g_i`` at Mach 0.5, 0.75, 1.0, ..."""
    a = np.array([[LAM.real, LAM.imag], [-LAM.imag, LAM.real]])
    return [ModalModel(StateSpaceModel(a, np.array([[2.0], [0.0]]), np.array([[g, 0.0]])), 0, (2,),
                       np.array([LAM]), np.zeros(0, complex), np.eye(2), 0.5 + 0.25 * i)
            for i, g in enumerate(gains)]


def h2_closed_form(dg: float) -> float:
    """``||G_g - G_h||_{sigma-2}`` with ``dg = g - h`` (module docstring)."""
    return float(np.sqrt(3.0 * dg * dg))


def below(x: float) -> float:
    """The largest float below ``x``."""
    return float(np.nextafter(x, 0.0))


def test_the_closed_forms_agree_with_the_independent_references() -> None:
    m = gain_models([0.0, 1.0])[1]
    sys = (m.model.a, m.model.b, m.model.c)
    assert h2_shifted(sys, SIGMA) == pytest.approx(h2_closed_form(1.0), rel=1e-13)
    assert hinf_shifted(sys, SIGMA) == pytest.approx(HINF_UNIT, rel=1e-9)


def test_eq14_keeps_equality_within_the_bound() -> None:
    # Pair errors from point 0: 2 sqrt 3, 4 sqrt 3, 10 sqrt 3; from 1: 2 sqrt 3, 8 sqrt 3; from 2: 6 sqrt 3.
    ms = gain_models([0.0, 2.0, 4.0, 10.0])
    delta = h2_closed_form(4.0)
    red = agssd(ms, delta=delta, sigma=SIGMA, criterion="agssd")
    assert red.evaluated[(0, 2)] == delta  # the norm computes the closed form exactly
    # ||G^0 - G^2|| = delta drops point 1 (eq. 14's "<="); 10 sqrt 3 > delta retains 2, 6 sqrt 3 retains 3.
    assert red.retained == (0, 2, 3)
    # One float less and point 2 no longer passes from 0: 1 is retained, then 2 (8 sqrt 3 fails from 1).
    assert agssd(ms, delta=below(delta), sigma=SIGMA, criterion="agssd").retained == (0, 1, 2, 3)


def test_eq14_starts_every_search_at_the_next_point() -> None:
    # Errors need not grow with distance: ||G^0 - G^1|| = 4 sqrt 3 fails although ||G^0 - G^2|| = 0 would
    # pass; Algorithm 2 stops at the first failing k = 1 and retains point 1.
    ms = gain_models([0.0, 4.0, 0.0])
    assert agssd(ms, delta=h2_closed_form(2.0), sigma=SIGMA, criterion="agssd").retained == (0, 1, 2)


def test_eq14_from_an_interior_point_to_the_end() -> None:
    # Point 1 is retained (10 sqrt 3 from 0); from there every later point is within delta (0 error):
    # the search reaches the last point and retains it, dropping 2.
    ms = gain_models([0.0, 10.0, 10.0, 10.0])
    red = agssd(ms, delta=h2_closed_form(1.0), sigma=SIGMA, criterion="agssd")
    assert red.retained == (0, 1, 3)
    assert red.evaluated == {(0, 1): h2_closed_form(10.0), (1, 2): 0.0, (1, 3): 0.0}


def test_eq14_compares_the_norm_not_its_square() -> None:
    # The algorithm box of the paper compares delta with the squared norm; eq. (14) with the norm.
    ms = gain_models([0.0, 1.0, 2.0])
    delta = h2_closed_form(2.0)  # 3.46...; the squared error 12 is above it
    assert agssd(ms, delta=delta, sigma=SIGMA, criterion="agssd").retained == (0, 2)


@pytest.mark.parametrize("criterion", ["interpolation", "optimal"])
def test_interpolation_bound_keeps_equality(criterion: str) -> None:
    # The interpolant between g = 0 and g = 0 at the midpoint is G_0: the error there is ||G_2||.
    ms = gain_models([0.0, 2.0, 0.0])
    delta = h2_closed_form(2.0)
    assert interpolation_errors(ms, 0, 2, metric="h2", sigma=SIGMA) == {1: delta}
    red = agssd(ms, delta=delta, sigma=SIGMA, criterion=criterion)  # type: ignore[arg-type]
    assert red.retained == (0, 2) and red.dropped_errors == {1: delta}
    assert red.evaluated == {(0, 2): delta}  # the span of one dropped point is recorded, with its error
    assert agssd(ms, delta=below(delta), sigma=SIGMA, criterion=criterion).retained == (0, 1, 2)  # type: ignore[arg-type]


@pytest.mark.parametrize("criterion", ["agssd", "interpolation", "optimal"])
def test_hinf_bounds_at_the_closed_form(criterion: str) -> None:
    ms = gain_models([0.0, 2.0, 0.0] if criterion != "agssd" else [0.0, 1.0, 2.0])
    err = 2.0 * HINF_UNIT  # |dg| = 2 (interpolation at the midpoint; the pair (0, 2) for AGSSD)
    keep = agssd(ms, delta=err * (1 + 1e-6), metric="hinf", sigma=SIGMA, criterion=criterion)  # type: ignore[arg-type]
    assert keep.retained == (0, 2)
    assert agssd(ms, delta=err * (1 - 1e-6), metric="hinf", sigma=SIGMA,
                 criterion=criterion).retained == (0, 1, 2)  # type: ignore[arg-type]
    if criterion != "agssd":
        assert keep.dropped_errors[1] == pytest.approx(err, rel=1e-7)


def test_optimal_ties_go_to_the_smaller_worst_error_then_the_earlier_point() -> None:
    # Gains (0, a, b, 0), equally spaced: {0, 3} fails; {0, 1, 3} has worst |b - a/2| sqrt 3 (at 2),
    # {0, 2, 3} has |a - b/2| sqrt 3 (at 1).
    delta = h2_closed_form(2.5)
    smaller = agssd(gain_models([0.0, 2.0, 3.0, 0.0]), delta=delta, sigma=SIGMA, criterion="optimal")
    assert smaller.retained == (0, 2, 3) and smaller.dropped_errors == {1: h2_closed_form(0.5)}
    # Equal worst errors (a = b = 2: sqrt 3 both; {0, 3} has 2 sqrt 3): the earlier predecessor of the
    # last point wins.
    equal = agssd(gain_models([0.0, 2.0, 2.0, 0.0]), delta=h2_closed_form(1.5), sigma=SIGMA, criterion="optimal")
    assert equal.retained == (0, 1, 3) and equal.dropped_errors == {2: h2_closed_form(1.0)}


def test_optimal_and_interpolation_differ_where_greedy_is_not_minimal() -> None:
    # Gains 0, 0, 0, 2, 2: the span (0, 4) has errors (1/2, 1, 1/2) sqrt 3 (the middle one exactly delta),
    # but greedy stops at (0, 2): the span (0, 3) has 4/3 sqrt 3 at point 2.  Greedy keeps 0, 2, 4.
    ms = gain_models([0.0, 0.0, 0.0, 2.0, 2.0])
    delta = h2_closed_form(1.0)
    assert agssd(ms, delta=delta, sigma=SIGMA, criterion="interpolation").retained == (0, 2, 4)
    best = agssd(ms, delta=delta, sigma=SIGMA, criterion="optimal")
    assert best.retained == (0, 4) and best.dropped_errors[2] == delta


def test_sigma_equal_to_the_largest_real_part_is_refused(smooth_set) -> None:
    ms, _ = smooth_set(p=4, m=3, unstable_mode=True)
    top = float(np.max(align_modes(ms).eigenvalues.real))
    with pytest.raises(InvalidValueError, match="does not exceed"):
        align_modes(ms, sigma=top)
    assert align_modes(ms, sigma=float(np.nextafter(top, np.inf))).sigma > top  # strictly above is enough
    res = align_modes(ms, sigma=top + 0.1)
    with pytest.raises(InvalidValueError, match="does not exceed"):
        cmca(res, n_modes=1, sigma=top)
    assert cmca(res, n_modes=1).sigma == res.sigma


def test_cmca_selection_bounds(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=4)
    res = align_modes(ms)
    assert len(cmca(res, n_modes=4).retained) == 4  # n_modes = m is allowed
    assert len(cmca(res, n_modes=1).retained) == 1
    for bad in (0, 5):
        with pytest.raises(InvalidValueError, match="n_modes"):
            cmca(res, n_modes=bad)
    assert len(cmca(res, energy=1.0).retained) == 4  # energy = 1 is allowed: every mode
    with pytest.raises(InvalidValueError, match="energy"):
        cmca(res, energy=0.0)


def test_energy_fraction_reached_exactly_stops_the_selection(smooth_set) -> None:
    # The top mode's share |M_top| / sum |M_j|, computed as the selection computes it: an energy equal to
    # it keeps that mode alone ("acc / total >= energy"); one float more needs the next mode too.
    ms, _ = smooth_set(p=3, m=4, seed=13)
    res = align_modes(ms)
    comp = cmca(res, n_modes=1).composite_sigma
    order = [int(j) for j in np.argsort(-np.abs(comp), kind="stable")]
    share = abs(float(comp[order[0]])) / float(np.sum(np.abs(comp[order])))
    assert cmca(res, energy=share).retained == (order[0],)
    assert cmca(res, energy=float(np.nextafter(share, 1.0))).retained == tuple(sorted(order[:2]))


def test_a_mode_on_the_imaginary_axis_counts_as_unstable() -> None:
    # Re(lambda) = 0 exactly: not asymptotically stable, so forced into the reduced model, omitted from the
    # stable variant, and sigma = 0 does not exceed it.
    def pair(lam: complex, par: float) -> ModalModel:
        a = np.zeros((4, 4))
        for o, z in ((0, lam), (2, complex(-1.0, 5.0))):
            a[o:o + 2, o:o + 2] = [[z.real, z.imag], [-z.imag, z.real]]
        mdl = StateSpaceModel(a, np.array([[2.0], [0.0], [2.0], [0.0]]), np.array([[1.0, 0.0, 1.0, 0.0]]))
        return ModalModel(mdl, 0, (2, 2), np.array([lam, complex(-1.0, 5.0)]), np.zeros(0, complex), np.eye(4), par)

    models = [pair(complex(0.0, 2.0), 0.5), pair(complex(-0.5, 2.0), 0.6)]
    out = cmca(models, n_modes=1, sigma=0.5, variant="stable")
    assert out.unstable.tolist() == [True, False] and out.forced == (0,) and out.retained == (0,)
    assert np.isnan(out.composite_stable[0]) and np.isfinite(out.composite_stable[1])
    with pytest.raises(InvalidValueError, match=r"^sigma = 0 does not exceed the largest modal real part 0$"):
        cmca(models, n_modes=1, sigma=0.0)


def _bilinear_errors(gains: np.ndarray, kept: tuple[list[int], list[int]]) -> dict[tuple[int, int], float]:
    """Closed-form errors sqrt 3 |g_interp - g| at the dropped points of a tensor sub-grid (equal steps)."""
    out = {}
    for i in range(gains.shape[0]):
        for j in range(gains.shape[1]):
            if i in kept[0] and j in kept[1]:
                continue
            ia = max(a for a in kept[0] if a <= i)
            ib = min(b for b in kept[0] if b >= i)
            ja = max(a for a in kept[1] if a <= j)
            jb = min(b for b in kept[1] if b >= j)
            u = 0.0 if ib == ia else (i - ia) / (ib - ia)
            v = 0.0 if jb == ja else (j - ja) / (jb - ja)
            g = ((1 - u) * (1 - v) * gains[ia, ja] + u * (1 - v) * gains[ib, ja] + (1 - u) * v * gains[ia, jb]
                 + u * v * gains[ib, jb])
            out[(i, j)] = h2_closed_form(g - gains[i, j])
    return out


@pytest.mark.parametrize(("altitudes", "bumps"), [(4, [(2, 1)]), (4, [(0, 1)]), (4, [(4, 2)]), (4, [(1, 0)]),
                                                  (4, [(0, 1), (0, 2)]), (2, [(2, 1)]), (1, [(2, 0)])])
def test_optimal_tensor_meets_the_bound_with_the_fewest_points(altitudes: int, bumps: list[tuple[int, int]]) -> None:
    # Gains g = i + j on a 5 x 4 grid (bilinear: interpolated gains are exact up to rounding) plus a bump of 1 at
    # a point, whose error when dropped is sqrt 3 > delta = 1.  Brute force over every tensor sub-grid with the
    # closed-form errors: the optimum has the fewest points that meet the bound.  The bumps sit on the first or
    # the last Mach slice (the dynamic programme checks those on their own) and inside; two bumps on the first
    # slice need every altitude; with two altitudes and one (a one-value axis) the other axis' index sets are
    # the trivial ones.
    import itertools

    from lpv_model_server.parameter_grid import ParameterGrid

    grid = ParameterGrid({"mach": [0.5, 0.6, 0.7, 0.8, 0.9], "altitude": np.linspace(0.0, 9000.0, altitudes)})
    gains = np.add.outer(np.arange(5.0), np.arange(float(altitudes)))
    for bump in bumps:
        gains[bump] += 1.0
    red = agssd(gain_models(gains.reshape(-1).tolist()), delta=1.0, criterion="optimal", grid=grid, sigma=SIGMA)
    best = None
    for mi in itertools.chain.from_iterable(itertools.combinations(range(1, 4), r) for r in range(4)):
        for ai in itertools.chain.from_iterable(itertools.combinations(range(1, altitudes - 1), r)
                                                for r in range(max(altitudes - 1, 1))):
            kept = ([0, *mi, 4], sorted({0, *ai, altitudes - 1}))
            if max(_bilinear_errors(gains, kept).values(), default=0.0) <= 1.0 + 1e-9:
                n = len(kept[0]) * len(kept[1])
                best = n if best is None else min(best, n)
    kept = tuple(list(r) for r in red.retained_axes)
    assert len(red.retained) == best
    assert max(_bilinear_errors(gains, kept).values(), default=0.0) <= 1.0 + 1e-9 and red.certified  # type: ignore[arg-type]


@pytest.mark.parametrize(("shape", "bumps"), [((4, 5), [((3, 4), 0.6), ((1, 3), 0.6)]),
                                              ((5, 3), [((1, 2), 1.0), ((2, 1), 0.8)]),
                                              ((5, 3), [((0, 0), 0.8), ((1, 1), 0.6), ((0, 1), 0.6)]),
                                              ((5, 3), [((4, 0), 0.6), ((0, 0), 0.6), ((1, 1), 0.6)]),
                                              ((5, 4), [((0, 2), 1.0), ((3, 3), 0.6), ((4, 1), 1.2)]),
                                              ((5, 4), [((3, 1), 0.6), ((4, 0), 1.0)])])
def test_optimal_tensor_is_the_fewest_points_then_the_smallest_worst(
        shape: tuple[int, int], bumps: list[tuple[tuple[int, int], float]]) -> None:
    # Bilinear gains g = i + j with bumps of 0.6 to 1 (errors sqrt 3 |g_interp - g|, closed form), on grids whose
    # longer axis is either one: brute force over every tensor sub-grid gives the fewest points meeting delta = 1,
    # and among those the smallest worst error, which the result must have.  In the first four the lines through
    # the grid's corners need fewer values than the lines through the bumps (a lower bound taken from other lines
    # is too high); in the last two the sub-grids of the fewest points have different worst errors.
    import itertools

    from lpv_model_server.parameter_grid import ParameterGrid

    grid = ParameterGrid({"mach": np.linspace(0.5, 0.9, shape[0]), "altitude": np.linspace(0.0, 9000.0, shape[1])})
    gains = np.add.outer(np.arange(float(shape[0])), np.arange(float(shape[1])))
    for at, b in bumps:
        gains[at] += b

    def subsets(n: int) -> list[list[int]]:
        return [[0, *c, n - 1] for r in range(n - 1) for c in itertools.combinations(range(1, n - 1), r)]

    feasible = []
    for kept in itertools.product(subsets(shape[0]), subsets(shape[1])):
        worst = max(_bilinear_errors(gains, kept).values(), default=0.0)
        if worst <= 1.0 + 1e-9:
            feasible.append((len(kept[0]) * len(kept[1]), worst, kept))
    count, worst, _ = min(feasible, key=lambda f: f[:2])
    ties = [f for f in feasible if f[0] == count]
    red = agssd(gain_models(gains.reshape(-1).tolist()), delta=1.0, criterion="optimal", grid=grid, sigma=SIGMA)
    assert len(red.retained) == count and red.certified
    assert red.max_error == pytest.approx(worst, rel=1e-9)
    assert any(tuple(tuple(r) for r in f[2]) == red.retained_axes for f in ties if abs(f[1] - worst) <= 1e-9 * worst)


def test_optimal_tensor_keeps_an_error_equal_to_delta_at_a_node_point() -> None:
    # Bilinear gains g = i + j on a 5 x 4 grid with g lowered by 4 at (mach 0, altitude 2): keeping altitudes
    # (0, 2, 3), the point (0, 1) on the first Mach slice is the midpoint of (0, 0) and (0, 2), interpolated to
    # (0 + (2 - 4)) / 2 = -1 against g = 1: its error is 2 sqrt 3, exactly h2_closed_form(2) (integer and half
    # gains: exact).  With delta equal to it, that first slice is within the bound ("<="), and the fewest points
    # (brute force over every tensor sub-grid, closed-form errors) are 3 x 3; one float less, 3 x 4.
    import itertools

    from lpv_model_server.parameter_grid import ParameterGrid

    grid = ParameterGrid({"mach": [0.5, 0.6, 0.7, 0.8, 0.9], "altitude": np.linspace(0.0, 9000.0, 4)})
    gains = np.add.outer(np.arange(5.0), np.arange(4.0))
    gains[0, 2] -= 4.0
    delta = h2_closed_form(2.0)

    def fewest(bound: float) -> int:
        subsets = [[[0, *c, n - 1] for r in range(n - 1) for c in itertools.combinations(range(1, n - 1), r)]
                   for n in (5, 4)]
        return min(len(m) * len(a) for m, a in itertools.product(*subsets)
                   if max(_bilinear_errors(gains, (m, a)).values(), default=0.0) <= bound)

    models = gain_models(gains.reshape(-1).tolist())
    red = agssd(models, delta=delta, criterion="optimal", grid=grid, sigma=SIGMA)
    assert fewest(delta) == 9 and len(red.retained) == 9 and red.retained_axes[1] == (0, 2, 3)
    assert red.dropped_errors[1] == delta and red.max_error == delta and red.certified
    tighter = agssd(models, delta=below(delta), criterion="optimal", grid=grid, sigma=SIGMA)
    assert fewest(below(delta)) == 12 and len(tighter.retained) == 12
