"""Modal alignment, Algorithm 1 / eq. (12): recovery of a known permutation (the paper's Fig. 4 experiment)."""

from __future__ import annotations

import numpy as np
import pytest

from lpv_model_server import AlignmentError, InvalidValueError, align_modes, modal_form_set
from lpv_model_server.alignment import permute_modes


def _true_order(eigs: np.ndarray) -> np.ndarray:
    return eigs[:, np.argsort(np.abs(eigs[0]))]


@pytest.mark.parametrize("metric", ["h2", "hinf"])
@pytest.mark.parametrize("strategy", ["assignment", "greedy"])
def test_recovers_scrambled_modes_through_a_crossing(smooth_set, metric: str, strategy: str) -> None:
    ms, eigs = smooth_set(p=14, m=8, crossing=True, unstable_mode=True)
    modal = modal_form_set(ms)
    # The crossing really scrambles the frequency order along the grid.
    freq_sorted = np.stack([mm.eigenvalues for mm in modal])
    truth = _true_order(eigs)
    assert not np.allclose(freq_sorted, truth)
    rng = np.random.default_rng(4)
    scrambled = [modal[0]] + [permute_modes(mm, rng.permutation(mm.n_modes).tolist()) for mm in modal[1:]]
    res = align_modes(scrambled, metric=metric, strategy=strategy)
    np.testing.assert_allclose(res.eigenvalues, truth, rtol=1e-9)
    assert res.sigma > float(np.max(eigs.real)) > 0 and res.sigma_auto
    assert res.metric == metric and res.strategy == strategy
    # The permutation recorded maps each aligned mode to the scrambled input's index.
    for i in range(ms.parameter.size):
        np.testing.assert_allclose(scrambled[i].eigenvalues[res.permutations[i]], truth[i], rtol=1e-9)
    assert np.all(res.costs[0] == 0) and np.all(res.costs[1:] > 0)


def test_aligned_matrices_vary_smoothly(smooth_set) -> None:
    ms, _ = smooth_set(p=20, m=6, crossing=True)
    res = align_modes(ms)
    b = np.stack([mm.model.b for mm in res.models])
    c = np.stack([mm.model.c for mm in res.models])
    # Second differences small compared with the values: no sign flips or rotations between neighbours.
    for arr in (b, c):
        d2 = np.abs(arr[2:] - 2 * arr[1:-1] + arr[:-2]).max()
        assert d2 < 0.05 * np.abs(arr).max()


def test_given_sigma_must_exceed_every_real_part(smooth_set) -> None:
    ms, eigs = smooth_set(p=6, m=4, unstable_mode=True)
    with pytest.raises(InvalidValueError, match="does not exceed"):
        align_modes(ms, sigma=0.5 * float(np.max(eigs.real)))
    res = align_modes(ms, sigma=10.0)
    assert res.sigma == 10.0 and not res.sigma_auto


def test_mode_veering_is_refused(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=3, real_modes=2)
    ms2, _ = smooth_set(p=3, m=4, real_modes=0)
    modal = list(modal_form_set(ms)) + list(modal_form_set(ms2))[:1]
    with pytest.raises(AlignmentError, match="mode veering"):
        align_modes(modal)


def test_ambiguity_flag_and_margins(smooth_set) -> None:
    ms, _ = smooth_set(p=8, m=5, crossing=False, seed=3)
    res = align_modes(ms, ambiguity_ratio=1e9)
    assert np.all(res.ambiguous[1:]) and not np.any(res.ambiguous[0])
    res = align_modes(ms, ambiguity_ratio=1.0 + 1e-12)
    assert np.all(res.margins[1:] >= 1.0) == (not np.any(res.ambiguous[1:]))


def test_unknown_strategy_is_refused(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=2)
    with pytest.raises(InvalidValueError, match="strategy"):
        align_modes(ms, strategy="best")  # type: ignore[arg-type]
