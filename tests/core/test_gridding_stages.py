"""The grid search's cluster-side pieces, called directly in this process: the task functions a stage runs
on a worker (:func:`_span_profiles`, :func:`_tensor_profiles`, :func:`_pair_norms`), the model-free copies
they are sent (``portable()``), and the span profiles cut at a depth (what a stage of the ``"optimal"``
search computes), each against the in-process answer and the independent references of tests/independent.py
(scipy's Lyapunov solver for the sigma-shifted H2 norm, SLICOT's AB13DD for Hinf; no code of the package).

The model sets have a fluttering mode, so the shift sigma of the alignment is positive.  A profile cut at a
depth holds the batches of points of :func:`_middle_first`'s order (1, 2, 4, ... points, the middle first);
its answer decides a span only where those batches do: a rejection, or every point evaluated.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from independent import aero_system, difference, lerp_system, midpoints, pair_error, shifted_norm
from nd_sets import modal_set

from lpv_model_server import align_modes
from lpv_model_server.alignment import AlignmentResult
from lpv_model_server.gridding import (
    _Interpolant,
    _lines,
    _pair_norms,
    _span_profiles,
    _tensor_profiles,
    _TensorSpans,
)
from lpv_model_server.norms import Metric

SetFactory = Callable[..., tuple[Any, np.ndarray]]
#: Agreement of the package's norms with the independent ones (tests/independent.py's rel_tol and ABS_TOL).
REL = {"h2": 1e-7, "hinf": 1e-6}
ABS = 1e-9


@pytest.fixture(scope="module")
def fluttering() -> AlignmentResult:
    from synthetic import make_smooth_set

    ms, _ = make_smooth_set(p=9, m=3, seed=7, unstable_mode=True, real_modes=1)
    al = align_modes(ms)
    assert al.sigma > 0 and np.max(al.eigenvalues.real) > 0  # the shifted norms of a fluttering set
    return al


@pytest.fixture(scope="module")
def grid2d() -> AlignmentResult:
    return align_modes(modal_set({"mach": np.linspace(0.5, 0.9, 5), "altitude": np.linspace(0.0, 9000.0, 4)}))


def _order(i: int, k: int) -> list[int]:
    """The dropped points of span (i, k), the middle first (ties: the lower point), as documented."""
    return sorted(range(i + 1, k), key=lambda j: abs(2 * j - (i + k)))


def _line_error(al: AlignmentResult, row: np.ndarray, values: np.ndarray, i: int, j: int, k: int,
                metric: str) -> float:
    """Independent interpolation error at ``j`` of span ``(i, k)`` on the line of flat points ``row``."""
    t = (values[j] - values[i]) / (values[k] - values[i])
    interp = lerp_system(aero_system(al.models[int(row[i])]), aero_system(al.models[int(row[k])]), t)
    return shifted_norm(difference(aero_system(al.models[int(row[j])]), interp), metric, al.sigma)


def _errors(al: AlignmentResult, metric: str) -> dict[tuple[int, int, int], float]:
    row = np.arange(len(al.models))
    par = np.array([m.parameter for m in al.models])
    return {(i, j, k): _line_error(al, row, par, i, j, k, metric) for i, j, k in itertools.combinations(row, 3)}


def _bounds(errs: dict[Any, float]) -> list[float]:
    """Bounds half-way between errors far apart (rounding decides nothing), low to high."""
    return midpoints(list(errs.values()), (0.1, 0.4, 0.7))


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_pair_norms_task_gives_the_independent_distances(fluttering: AlignmentResult, metric: Metric) -> None:
    # AGSSD's distances as a worker computes them, from the model-free copy (eq. 13 / 15 by scipy / slycot).
    interp = _Interpolant(fluttering.models, metric=metric, sigma=fluttering.sigma, tol=1e-10)
    port = interp.portable()
    assert port.models == () and np.array_equal(port.par, interp.par)
    pairs = [(0, 1), (0, 8), (2, 5), (7, 8), (3, 6)]
    got = _pair_norms(port, pairs)
    assert len(got) == len(pairs)
    for (i, k), e in zip(pairs, got, strict=True):
        assert e == pytest.approx(pair_error(fluttering.models, i, k, metric, fluttering.sigma),
                                  rel=REL[metric], abs=ABS), (i, k)


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_span_profiles_task_answers_as_the_independent_errors(fluttering: AlignmentResult, metric: Metric) -> None:
    # Whole profiles (depth None) computed at delta by the task on the portable copy, read at bounds up to delta:
    # admissible exactly when the independent worst error is within the bound, with that worst error; a rejected
    # span carries an error above the bound and at most its worst (a lower bound).
    errs = _errors(fluttering, metric)
    bounds = _bounds(errs)
    delta = bounds[-1]
    interp = _Interpolant(fluttering.models, metric=metric, sigma=fluttering.sigma, tol=1e-10)
    spans = [(i, k) for i, k in itertools.combinations(range(9), 2)]
    profiles = _span_profiles(interp.portable(), spans, delta, None)
    assert len(profiles) == len(spans)
    rejected = 0
    for b in bounds:
        for (i, k), pr in zip(spans, profiles, strict=True):
            worst = max((errs[(i, j, k)] for j in range(i + 1, k)), default=0.0)
            ok, e = interp.answer(pr, b)
            assert ok == (worst <= b), (i, k, b)
            if ok:
                assert e == pytest.approx(worst, rel=REL[metric], abs=ABS), (i, k)
            else:
                rejected += 1
                assert b < e <= worst * (1 + REL[metric]) + ABS, (i, k, b, e, worst)
    assert 0 < rejected < len(spans) * len(bounds)


@pytest.mark.parametrize("metric", ["h2", "hinf"])
@pytest.mark.parametrize("depth", [1, 2])
def test_profiles_cut_at_a_depth_decide_only_what_their_batches_show(fluttering: AlignmentResult, metric: Metric,
                                                                     depth: int) -> None:
    # A profile cut at `depth` batches (1 point, then 2 more, middle first) rejects a span exactly when one of
    # those points' independent errors is above the bound (with the largest of them); a span whose points all fit
    # in those batches is decided in full; any other answer is "not decided" (None).  Spans without dropped
    # points are admissible with error 0.
    errs = _errors(fluttering, metric)
    interp = _Interpolant(fluttering.models, metric=metric, sigma=fluttering.sigma, tol=1e-10)
    spans = [(i, k) for i, k in itertools.combinations(range(9), 2)]
    seen = {"rejected": 0, "open": 0, "whole": 0}
    for b in _bounds(errs):
        profiles = _span_profiles(interp.portable(), spans, b, depth)
        for (i, k), pr in zip(spans, profiles, strict=True):
            order = _order(i, k)
            shown = order[:(1 << depth) - 1]
            # batch maxima: rejected at the first batch whose running maximum passes the bound
            batches = [order[:1], order[1:3]][:depth]
            running, reject = 0.0, None
            for batch in batches:
                if batch:
                    running = max(running, *(errs[(i, j, k)] for j in batch))
                    if running > b:
                        reject = running
                        break
            ans = interp.answer(pr, b)
            if reject is not None:
                seen["rejected"] += 1
                assert ans is not None and not ans[0], (i, k, b)
                assert ans[1] == pytest.approx(reject, rel=REL[metric], abs=ABS), (i, k)
            elif len(shown) == len(order) and not (metric == "h2" and depth == 1 and order):
                # every point shown (on the screened path one batch is the middle point's screen only)
                seen["whole"] += 1
                worst = max((errs[(i, j, k)] for j in order), default=0.0)
                assert ans is not None and ans[0], (i, k, b)
                assert ans[1] == pytest.approx(worst, rel=REL[metric], abs=ABS), (i, k)
            else:
                seen["open"] += 1
                assert ans is None, (i, k, b, ans)
    assert min(seen.values()) > 0, seen


def test_first_points_screen_many_spans_at_once(fluttering: AlignmentResult) -> None:
    # depth 1 on the screened H2 path: one screened value per span, that of its middle point, whose squared
    # independent error it matches within its rounding slack; spans of neighbours have no point.
    errs = _errors(fluttering, "h2")
    interp = _Interpolant(fluttering.models, metric="h2", sigma=fluttering.sigma, tol=1e-10)
    spans = [(i, k) for i, k in itertools.combinations(range(9), 2)]
    profiles = interp.profiles(spans, 1.0, depth=1)
    for (i, k), (tests, values, worst) in zip(spans, profiles, strict=True):
        if k == i + 1:
            assert (tests, values, worst) == ((), (), 0.0)
            continue
        ref = errs[(i, (i + k) // 2, k)] ** 2
        assert worst is None and len(tests) == len(values) == 1
        assert values[0] == pytest.approx(ref, rel=2 * REL["h2"], abs=ABS)
        assert tests[0] <= values[0] and tests[0] <= ref * (1 + 2 * REL["h2"]) + ABS


def test_screening_with_spans_given_per_point_matches_one_span_at_a_time(fluttering: AlignmentResult) -> None:
    # _fast with arrays of span ends (one span per point) gives each point's screened squared error and slack as
    # the scalar call on its own span does, to rounding, and both bracket the independent squared error.
    errs = _errors(fluttering, "h2")
    interp = _Interpolant(fluttering.models, metric="h2", sigma=fluttering.sigma, tol=1e-10)
    trip = [(0, 4, 8), (1, 2, 6), (3, 5, 7), (0, 1, 2), (2, 6, 8)]
    ii, jj, kk = (np.array(c, dtype=np.intp) for c in zip(*trip, strict=True))
    e2, sl = interp._fast(ii, kk, jj)
    for n, (i, j, k) in enumerate(trip):
        one, one_sl = interp._fast(i, k, np.array([j], dtype=np.intp))
        assert e2[n] == pytest.approx(one[0], rel=1e-12, abs=1e-13) and sl[n] == pytest.approx(one_sl[0], rel=1e-12)
        ref = errs[(i, j, k)] ** 2
        assert abs(e2[n] - ref) <= sl[n] + 2 * REL["h2"] * ref + ABS, (i, j, k)


@pytest.mark.parametrize("depth", [None, 1, 2])
def test_line_family_profiles_stop_at_the_first_line_that_decides_against(grid2d: AlignmentResult,
                                                                          depth: int | None) -> None:
    # A family of lines (the 4 Mach lines of a 5 x 4 grid) answers for a span on every line, from the model-free
    # copy: admissible when it is on all lines (worst error over them), rejected at the first line that rejects it;
    # cut at a depth, a line whose profile does not decide ends the record (the answer is then None).
    g = grid2d.grid
    interp = _Interpolant(grid2d.models, metric="h2", sigma=grid2d.sigma, tol=1e-10, par=np.zeros(g.size))
    family = _lines(interp, g, 0)
    rows = np.arange(g.size).reshape(g.shape).T  # the lines along Mach, by altitude index
    values = g.values[0]
    spans = [(i, k) for i, k in itertools.combinations(range(g.shape[0]), 2)]
    errs = {(n, i, j, k): _line_error(grid2d, rows[n], values, i, j, k, "h2")
            for n in range(rows.shape[0]) for i, k in spans for j in range(i + 1, k)}
    bound = _bounds(errs)[1]
    profiles = _span_profiles(family.portable(), spans, bound, depth)
    decided = {"rejected": 0, "admissible": 0, "open": 0}
    for (i, k), pr in zip(spans, profiles, strict=True):
        per_line = [max((errs[(n, i, j, k)] for j in range(i + 1, k)), default=0.0) for n in range(rows.shape[0])]
        ans = family.answer(pr, bound)
        first_bad = next((n for n, w in enumerate(per_line) if w > bound), None)
        points = k - i - 1
        whole = depth is None or (points <= (1 << depth) - 1 and depth > 1) or points == 0
        if whole and first_bad is None:
            decided["admissible"] += 1
            assert len(pr) == rows.shape[0] and ans is not None and ans[0]
            assert ans[1] == pytest.approx(max(per_line), rel=REL["h2"], abs=ABS)
        elif whole:
            decided["rejected"] += 1
            assert len(pr) == first_bad + 1 and ans is not None and not ans[0]
            assert bound < ans[1] <= per_line[first_bad] * (1 + REL["h2"]) + ABS
        elif ans is not None:
            # cut short but rejected on the first line by the points shown
            decided["rejected"] += 1
            assert not ans[0] and len(pr) == 1 and first_bad == 0
        else:
            decided["open"] += 1
            assert len(pr) == 1  # the first line did not decide: the others are not computed
    assert decided["admissible"] > 0 and decided["rejected"] > 0
    assert (decided["open"] > 0) == (depth == 1)  # (spans of up to 3 points are whole at depth 2)


@pytest.mark.parametrize("depth", [None, 1])
def test_tensor_profiles_task_answers_as_the_tensor_spans_in_process(grid2d: AlignmentResult,
                                                                     depth: int | None) -> None:
    # The task of the N-D "optimal" search builds the spans of the big axis on the worker from the model-free
    # interpolant and the other axes' retained values; whole, its answers are those of _TensorSpans in process
    # at every bound up to the one it computed at; cut at depth 1 (the middle slice), it decides the spans the
    # middle slice rejects, and spans of neighbours (no middle slice) in full.
    g = grid2d.grid
    interp = _Interpolant(grid2d.models, metric="h2", sigma=grid2d.sigma, tol=1e-10, par=np.zeros(g.size))
    for big, others in ((0, [[0], [0, 3]]), (0, [[0], [0, 1, 3]]), (1, [[0, 2, 4], [0]])):
        spans_obj = _TensorSpans(interp, g, big, others)
        spans = [(i, k) for i, k in itertools.combinations(range(g.shape[big]), 2)]
        whole = spans_obj.profiles(spans, 1e9)
        worst = {s: spans_obj.answer(pr, 1e9)[1] for s, pr in zip(spans, whole, strict=True)}  # type: ignore[index]
        top = float(np.median(list(worst.values())))
        profiles = _tensor_profiles(interp.portable(), g, big, others, spans, top, depth)
        assert len(profiles) == len(spans)
        for b in (top, 0.5 * top):
            ref = spans_obj.admissible(spans, b)
            for s, pr in zip(spans, profiles, strict=True):
                ans = spans_obj.answer(pr, b)
                if depth is None or s[1] == s[0] + 1:
                    assert ans is not None and ans[0] == ref[s][0] and ans[1] == pytest.approx(ref[s][1], rel=1e-12)
                elif ans is None:  # undecided: only the middle slice, within the bound
                    assert len(pr[1]) == 1 and pr[1][0] <= b and pr[2] is False
                else:
                    assert not ans[0] and not ref[s][0] and ans[1] <= ref[s][1]
