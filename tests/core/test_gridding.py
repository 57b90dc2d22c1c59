"""Grid reduction: AGSSD (Algorithm 2) on hand-computable cases, and the interpolation / optimal criteria."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from lpv_model_server import GridError, InvalidValueError, ModalModel, StateSpaceModel, agssd, align_modes
from lpv_model_server.gridding import interpolate_modal, modal_difference_norm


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
    # Brute force over all subsets confirms minimality of the dynamic programme.
    from itertools import combinations

    from lpv_model_server.gridding import interpolation_errors

    def ok(keep: tuple[int, ...]) -> bool:
        return all(max(interpolation_errors(res.models, i, k, metric=metric, sigma=res.sigma).values(),
                       default=0.0) <= delta for i, k in itertools.pairwise(keep))

    fewer = len(best.retained) - 1
    inner = range(1, 11)
    assert not any(ok((0, *c, 11)) for c in combinations(inner, fewer - 2)) if fewer >= 2 else True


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
