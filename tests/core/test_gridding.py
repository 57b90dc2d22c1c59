"""Grid reduction: AGSSD (Algorithm 2) on hand-computable cases, and the interpolation / optimal criteria."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from independent import ABS_TOL, all_interpolation_errors, assert_grid_promise, greedy_spans, midpoints, rel_tol

from lpv_model_server import GridError, InvalidValueError, ModalModel, StateSpaceModel, agssd, align_modes
from lpv_model_server.gridding import Criterion, interpolate_modal, modal_difference_norm
from lpv_model_server.norms import Metric

SetFactory = Callable[..., tuple[Any, np.ndarray]]


def real_mode_models(gains: list[float]) -> list[ModalModel]:
    """Aligned 1-mode models G^i(s) = g_i / (s + 1) at Mach 0.5, 0.51, ...

    ||G^i - G^k||_2 = |g_i - g_k| ||1/(s+1)||_2 = |g_i - g_k| / sqrt(2) (closed form).
    """
    out = []
    for i, g in enumerate(gains):
        mdl = StateSpaceModel(-np.eye(1), np.array([[1.0]]), np.array([[g]]))
        out.append(ModalModel(mdl, 0, (1,), np.array([-1.0 + 0j]), np.zeros(0, complex), np.eye(1), 0.5 + 0.01 * i))
    return out


def test_pair_norm_closed_form() -> None:
    ms = real_mode_models([0.0, 3.0])
    assert modal_difference_norm(ms[0], ms[1], metric="h2", sigma=0.0) == pytest.approx(3 / np.sqrt(2))
    # Hinf of 3/(s + 1): 3 at omega = 0; with sigma = 1: 3 / 2.
    assert modal_difference_norm(ms[0], ms[1], metric="hinf", sigma=1.0) == pytest.approx(1.5, rel=1e-8)


def test_agssd_hand_computed() -> None:
    # Errors from point 0: 1, 2, 3 (/sqrt 2); delta = 2.5/sqrt 2 stops at point 2; from 2: 1 ok, 8 fails;
    # from 3: 7 fails (k = 1) -> retain 4, then i = p - 2 retains the last point.  Result [0, 2, 3, 4, 5].
    ms = real_mode_models([0.0, 1.0, 2.0, 3.0, 10.0, 11.0])
    red = agssd(ms, delta=2.5 / np.sqrt(2), criterion="agssd")
    assert red.retained == (0, 2, 3, 4, 5)
    assert red.evaluated[(0, 3)] == pytest.approx(3 / np.sqrt(2))
    # Eq. (14) uses "<=": an error exactly equal to delta still drops the point.
    red = agssd(real_mode_models([0.0, 1.0, 2.0]), delta=2.0 / np.sqrt(2) * (1 + 1e-15), criterion="agssd")
    assert red.retained == (0, 2)


def test_agssd_evaluates_the_distances_of_algorithm_2_only() -> None:
    # The distances Algorithm 2 computes on the hand-computed example above: from 0 up to the first one
    # above delta (k = 3), from 2 (k = 1, 2), from 3 (k = 1); at i = p - 2 it retains the last point
    # without computing ||G^4 - G^5||.
    red = agssd(real_mode_models([0.0, 1.0, 2.0, 3.0, 10.0, 11.0]), delta=2.5 / np.sqrt(2), criterion="agssd")
    assert set(red.evaluated) == {(0, 1), (0, 2), (0, 3), (2, 3), (2, 4), (3, 4)}


def test_agssd_keeps_only_the_ends_when_every_distance_is_within_delta() -> None:
    # Every distance from point 0 is within delta (|g_0 - g_k| / sqrt 2 <= 3 / sqrt 2): Algorithm 2 extends
    # k up to the last point, which it retains; nothing else.
    ms = real_mode_models([0.0, 1.0, 2.0, 3.0])
    red = agssd(ms, delta=3.0 / np.sqrt(2) * (1 + 1e-12), criterion="agssd")
    assert red.retained == (0, 3)
    assert set(red.evaluated) == {(0, 1), (0, 2), (0, 3)}


def _kinked_gains(m: int, p: int) -> list[float]:
    """``0.003 i^2`` up to point ``m``, then rising by 0.6 a point: the closed-form errors of spans within
    either part are below 0.08 (0 after the kink), those of every span across point ``m`` above 0.18."""
    return [0.003 * i * i if i <= m else 0.003 * m * m + 0.6 * (i - m) for i in range(p)]


def _closed_form_error(ms: list[ModalModel], gains: list[float], i: int, j: int, k: int) -> float:
    """H2 interpolation error at ``j`` of the span ``(i, k)`` of :func:`real_mode_models`:
    ``|g_j - ((1 - t) g_i + t g_k)| ||1/(s+1)||_2`` with ``||1/(s+1)||_2 = 1/sqrt 2``."""
    par = [m.parameter for m in ms]
    t = (par[j] - par[i]) / (par[k] - par[i])
    return float(abs(gains[j] - ((1 - t) * gains[i] + t * gains[k])) / np.sqrt(2))


def _closed_form_worst(ms: list[ModalModel], gains: list[float], i: int, k: int) -> float:
    """Worst closed-form error of the span ``(i, k)`` (0 without dropped points)."""
    return max((_closed_form_error(ms, gains, i, j, k) for j in range(i + 1, k)), default=0.0)


@pytest.mark.parametrize("scale", [1.0, 50.0])
@pytest.mark.parametrize("m", [9, 12])
@pytest.mark.parametrize("criterion", ["interpolation", "optimal"])
def test_a_kink_is_retained_with_many_candidate_predecessors(m: int, criterion: Criterion, scale: float) -> None:
    # Gains quadratic up to point m, then linear with a kink at m (delta = 0.12 scale, between the parts' errors and
    # those across m): the only sub-grid of 3 points is (0, m, p - 1), and it is the fewest
    # (any span across m fails).  For "optimal", point m + 1 has m candidate predecessors of count 2, ordered by
    # their worst error (increasing with i here), so that m is in the second batch of 8 candidates: at m = 9 the
    # 9th, at m = 12 behind three that are tried and rejected again if the batch is repeated.  Errors scale
    # with the gains: at scale 50, delta = 6 > 2, and the admissible span (0, 12) has errors up to 3.8, above
    # sqrt(2 delta) (the screening compares squared errors with delta^2).
    p = m + 4
    gains = [scale * g for g in _kinked_gains(m, p)]
    ms = real_mode_models(gains)
    delta = 0.12 * scale
    red = agssd(ms, delta=delta, criterion=criterion)
    assert red.retained == (0, m, p - 1)
    # The promise, against the closed form; the H2 of a difference resolves errors down to about sqrt(eps) times
    # the models' norm (the gains, up to 3.2 scale), hence the absolute tolerance.
    atol = 3e-8 * max(gains)
    assert set(red.dropped_errors) == set(range(p)) - {0, m, p - 1}
    for j, e in red.dropped_errors.items():
        i, k = (0, m) if j < m else (m, p - 1)
        ref = _closed_form_error(ms, gains, i, j, k)
        assert e == pytest.approx(ref, rel=1e-9, abs=atol) and ref <= delta, (j, e, ref)
    # Every recorded span error is a lower bound of the span's worst error (its value for the spans used), and
    # a span the greedy criterion rejected carries an error above delta.
    for (i, k), e in red.evaluated.items():
        ref = _closed_form_worst(ms, gains, i, k)
        assert e <= ref * (1 + 1e-9) + atol, (i, k, e, ref)
        if criterion == "interpolation" and k > min(r for r in red.retained if r > i):
            assert e > delta, (i, k, e)


def test_agssd_covers_envelope_for_tiny_grids() -> None:
    assert agssd(real_mode_models([0.0, 5.0]), delta=1.0).retained == (0, 1)
    assert agssd(real_mode_models([0.0]), delta=1.0).retained == (0,)


def test_linear_models_need_only_the_endpoints() -> None:
    # Modal matrices exactly linear in Mach: linear interpolation has zero error at every dropped point.
    models = []
    for i in range(7):
        s = i / 6
        lam = complex(-0.5 - 0.2 * s, 10 + 4 * s)
        a = np.array([[lam.real, lam.imag], [-lam.imag, lam.real]])
        mdl = StateSpaceModel(a, np.array([[1 + s], [0.5 - s]]), np.array([[1.0, 2 * s]]))
        models.append(ModalModel(mdl, 0, (2,), np.array([lam]), np.zeros(0, complex), np.eye(2), 0.5 + 0.05 * i))
    # The closed-form H2 of a difference resolves errors down to ~sqrt(eps) of the models' norm (~1 here).
    for crit in ("interpolation", "optimal"):
        red = agssd(models, delta=1e-6, criterion=crit)
        assert red.retained == (0, 6)
        assert max(red.dropped_errors.values()) < 1e-6
        red = agssd(models, delta=1e-12, criterion=crit, metric="hinf")
        assert red.retained == (0, 6)
    # The published criterion compares end points, so it keeps more of them.
    assert len(agssd(models, delta=0.05, criterion="agssd").retained) > 2


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_optimal_is_minimal_and_meets_the_bound(smooth_set, metric: str) -> None:
    ms, _ = smooth_set(p=12, m=4, seed=5)
    res = align_modes(ms, metric=metric)
    errs = agssd(res, delta=1e9, criterion="interpolation", metric=metric)
    assert errs.retained == (0, 11)
    delta = 0.4 * max(errs.dropped_errors.values())
    greedy = agssd(res, delta=delta, criterion="interpolation", metric=metric)
    best = agssd(res, delta=delta, criterion="optimal", metric=metric)
    assert len(best.retained) <= len(greedy.retained)
    for red in (greedy, best):
        assert red.retained[0] == 0 and red.retained[-1] == 11
        assert all(e <= delta for e in red.dropped_errors.values())
        assert set(red.dropped_errors) == set(range(12)) - set(red.retained)
        assert_grid_promise(red, res.models)
    # Brute force over all subsets confirms minimality of the dynamic programme.
    from itertools import combinations

    from lpv_model_server.gridding import interpolation_errors

    def ok(keep: tuple[int, ...]) -> bool:
        return all(max(interpolation_errors(res.models, i, k, metric=metric, sigma=res.sigma).values(),
                       default=0.0) <= delta for i, k in itertools.pairwise(keep))

    fewer = len(best.retained) - 1
    inner = range(1, 11)
    assert not any(ok((0, *c, 11)) for c in combinations(inner, fewer - 2)) if fewer >= 2 else True


@pytest.mark.parametrize("metric", ["h2", "hinf"])
@pytest.mark.parametrize("criterion", ["interpolation", "optimal"])
def test_an_error_equal_to_delta_is_within_the_bound_on_one_axis(smooth_set, criterion: Criterion,
                                                                  metric: str) -> None:
    # The bound is inclusive (<=) on the 1-D path (screened H2 and exact Hinf profiles), with delta equal to the
    # very float the search compares: the worst error it recorded for a span it used.  w = the largest of those
    # (interpolation: every span it accepted; optimal: the spans of its result).  At delta = w each of them is
    # still admissible and the result is the same; one ulp below w, the span whose worst is w is not, and the
    # result changes.
    ms, _ = smooth_set(p=12, m=4, seed=5)
    res = align_modes(ms, metric=metric)
    d0 = 0.3 * agssd(res, delta=1e9, criterion="interpolation", metric=metric).max_error
    red = agssd(res, delta=d0, criterion=criterion, metric=metric)
    assert len(red.retained) > 2
    if criterion == "interpolation":
        nxt = dict(itertools.pairwise(red.retained))
        used = [(i, k) for i, k in red.evaluated if i in nxt and k <= nxt[i]]
    else:
        used = list(itertools.pairwise(red.retained))
    w = max(red.evaluated[s] for s in used if s[1] > s[0] + 1)
    assert w <= d0
    assert agssd(res, delta=w, criterion=criterion, metric=metric).retained == red.retained
    assert agssd(res, delta=float(np.nextafter(w, -np.inf)), criterion=criterion,
                 metric=metric).retained != red.retained


def test_interpolate_modal_exact_at_nodes(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=3)
    res = align_modes(ms)
    a, b = res.models[0], res.models[1]
    np.testing.assert_array_equal(interpolate_modal(a, b, 0.0).model.a, a.model.a)
    np.testing.assert_array_equal(interpolate_modal(a, b, 1.0).model.c, b.model.c)


def test_bad_arguments() -> None:
    ms = real_mode_models([0.0, 1.0, 2.0])
    with pytest.raises(InvalidValueError, match="delta"):
        agssd(ms, delta=-1.0)
    with pytest.raises(InvalidValueError, match="criterion"):
        agssd(ms, delta=1.0, criterion="fast")  # type: ignore[arg-type]
    with pytest.raises(GridError):
        agssd([], delta=1.0)
    with pytest.raises(GridError, match="increasing"):
        agssd(ms[::-1], delta=1.0)


def _brute_force(models: list[ModalModel], metric: Metric, sigma: float) -> dict[tuple[int, int, int], float]:
    """All C(p, 3) interpolation errors ``(i, j, k) -> ||G^j - G_interp(M_j)||``, from the independent
    references of tests/independent.py (scipy Lyapunov H2, slycot ab13dd Hinf; no code of the package)."""
    return all_interpolation_errors(models, metric, sigma)


def _reference(p: int, errs: dict[tuple[int, int, int], float], delta: float, criterion: Criterion) -> list[int]:
    """The criteria as originally written: worst error of every span, then greedy / full DP."""
    def worst(i: int, k: int) -> float:
        return max((errs[(i, j, k)] for j in range(i + 1, k)), default=0.0)

    if criterion == "interpolation":
        return greedy_spans(p, delta, worst)
    best: list[tuple[int, float, int]] = [(1, 0.0, -1)] + [(p + 1, np.inf, -1)] * (p - 1)
    for k in range(1, p):
        for i in range(k):
            e = worst(i, k)
            if e > delta:
                continue
            cand = (best[i][0] + 1, max(best[i][1], e), i)
            if cand[:2] < best[k][:2]:
                best[k] = cand
    out, k = [], p - 1
    while k >= 0:
        out.append(k)
        k = best[k][2]
    return out[::-1]


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_fast_search_matches_brute_force(smooth_set: SetFactory, metric: Metric) -> None:
    p = 11 if metric == "h2" else 9
    ms, _ = smooth_set(p=p, m=3, seed=11, real_modes=1)
    res = align_modes(ms, metric=metric)
    models = list(res.models)
    errs = _brute_force(models, metric, res.sigma)
    # Deltas away from every error: the reference and the package agree to rounding, not bit for bit.
    for delta in midpoints(list(errs.values()), (0.05, 0.2, 0.5, 0.8)):
        crits: tuple[Criterion, ...] = ("interpolation", "optimal")
        for crit in crits:
            red = agssd(res, delta=float(delta), criterion=crit, metric=metric)
            ref = _reference(p, errs, float(delta), crit)
            assert list(red.retained) == ref, (crit, delta)
            assert set(red.dropped_errors) == set(range(p)) - set(ref)
            for i, k in itertools.pairwise(ref):
                for j in range(i + 1, k):
                    assert red.dropped_errors[j] == pytest.approx(errs[(i, j, k)], rel=rel_tol(metric), abs=ABS_TOL)
            # Evaluated spans carry their worst error, or (rejected early) a lower bound of it (for H2
            # a screened value, accurate to rounding).
            for (i, k), e in red.evaluated.items():
                w = max(errs[(i, j, k)] for j in range(i + 1, k))
                assert e <= w * (1 + 1e-6)
                if e <= delta and (i, k) in itertools.pairwise(red.retained):
                    assert e == pytest.approx(w, rel=rel_tol(metric), abs=ABS_TOL)
            assert_grid_promise(red, models)


def test_screened_h2_errors_within_their_rounding_bound(smooth_set: SetFactory) -> None:
    from lpv_model_server.gridding import _Interpolant

    ms, _ = smooth_set(p=9, m=4, seed=3, real_modes=1)
    res = align_modes(ms)
    interp = _Interpolant(res.models, metric="h2", sigma=res.sigma, tol=1e-8)
    for i, k in [(0, 8), (1, 5), (2, 7)]:
        js = np.arange(i + 1, k, dtype=np.intp)
        e2, slack = interp._fast(i, k, js)
        exact = interp(np.full(js.size, i, dtype=np.intp), js, np.full(js.size, k, dtype=np.intp))
        assert np.all(np.abs(e2 - exact**2) <= slack)
        assert np.all(slack <= 1e-6 * exact**2)


def test_interpolate_modal_is_the_elementwise_lerp_with_its_eigenvalues(smooth_set) -> None:
    # Closed form: every matrix (D included) is (1 - t) X0 + t X1; the 2x2 blocks [[a, b], [-b, a]] stay
    # blocks, so the eigenvalues of the result are the interpolated ones and its rigid eigenvalues those of
    # its interpolated rigid partition; names and structure come from the first model.
    from lpv_model_server import ModelSet, modal_form_set

    ms, _ = smooth_set(p=3, m=3, real_modes=1, seed=3)
    d = np.arange(10.0).reshape(5, 2)
    named = tuple(StateSpaceModel(m.a, m.b, m.c, d + k, m.e, input_names=["u1", "u2"], disturbance_names=["gust"],
                                  output_names=[f"tip{j}" for j in range(5)]) for k, m in enumerate(ms.models))
    res = align_modes(modal_form_set(ModelSet(ms.parameter, named, ms.rigid_states)))
    a, b = res.models[0], res.models[2]
    t = 0.3
    out = interpolate_modal(a, b, t, parameter=0.61)
    for name in "abcde":
        x0, x1 = getattr(a.model, name), getattr(b.model, name)
        np.testing.assert_allclose(getattr(out.model, name), 0.7 * x0 + 0.3 * x1, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(out.model.d, d + 0.6, rtol=1e-15)
    assert (out.model.state_names, out.model.input_names, out.model.disturbance_names, out.model.output_names) == (
        a.model.state_names, ("u1", "u2"), ("gust",), tuple(f"tip{j}" for j in range(5)))
    assert out.n_rigid == 2 and out.block_sizes == a.block_sizes and out.parameter == 0.61
    np.testing.assert_allclose(out.eigenvalues, 0.7 * a.eigenvalues + 0.3 * b.eigenvalues, rtol=1e-14)
    aero = np.linalg.eigvals(out.model.a[2:, 2:])
    np.testing.assert_allclose(np.sort_complex(aero[aero.imag >= 0]), np.sort_complex(out.eigenvalues), rtol=1e-9)
    np.testing.assert_allclose(np.sort_complex(out.rigid_eigenvalues),
                               np.sort_complex(np.linalg.eigvals(out.model.a[:2, :2])), rtol=1e-12)
    # without rigid states the (empty) rigid eigenvalues are the first model's
    bare, _ = smooth_set(p=2, m=2, rigid=False, seed=3)
    al = align_modes(bare)
    mid = interpolate_modal(al.models[0], al.models[1], 0.5)
    assert mid.n_rigid == 0 and mid.rigid_eigenvalues.shape == (0,)
    # different structures (rigid partition or blocks) are refused
    with pytest.raises(InvalidValueError, match=r"^models to interpolate have different block structures \(not "
                       r"aligned\)$"):
        interpolate_modal(a, al.models[0], t)
    with pytest.raises(InvalidValueError, match="different block structures"):
        interpolate_modal(a, a.with_model(a.model, block_sizes=tuple(reversed(a.block_sizes))), t)


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_optimal_skips_candidates_that_cannot_win_and_prefers_the_smaller_worst(metric: Metric) -> None:
    # Gains g_i = i^2 on 11 points: on a span (i, k) of G^i = g_i / (s + 1) the chord misses j^2 by (j - i)(k - j)
    # (closed form), so the error at j is that times ||1/(s+1)|| (1/sqrt 2 in H2; 1 in Hinf, |1/(jw + 1)| peaking
    # at w = 0), largest at the middle.  With delta = 22 units, (0, 10) fails (25) and every (0, m, 10)
    # meets the bound, with worst max(m^2, (10 - m)^2) / 4: the fewest points are 3, and the smallest worst is
    # at m = 5 (6 units), not at the greedy criterion's m = 9 (20 units).  At k = 10 the optimal search has 9
    # candidate predecessors of count 2, ordered by their own worst (increasing with m); the first 8 give the
    # key 6, below the 9th's worst (20): its batch is empty and the search ends the level there.
    unit = 1 / np.sqrt(2) if metric == "h2" else 1.0
    ms = real_mode_models([float(i * i) for i in range(11)])
    delta = 22 * unit

    def worst(i: int, k: int) -> float:
        return max((j - i) * (k - j) for j in range(i + 1, k)) * unit if k > i + 1 else 0.0

    assert worst(0, 10) > delta and all(max(worst(0, m), worst(m, 10)) <= delta for m in range(1, 10))
    best = agssd(ms, delta=delta, criterion="optimal", metric=metric, sigma=0.0)
    assert best.retained == (0, 5, 10)
    assert best.max_error == pytest.approx(6 * unit, rel=1e-6)
    assert agssd(ms, delta=delta, criterion="interpolation", metric=metric, sigma=0.0).retained == (0, 9, 10)
