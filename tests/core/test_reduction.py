"""Composite modal cost analysis, eq. (16)-(22)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from lpv_model_server import InvalidValueError, align_modes, cmca, modal_costs


def test_modal_costs_sum_to_output_covariance(smooth_set) -> None:
    ms, _ = smooth_set(p=4, m=6, real_modes=1)
    res = align_modes(ms)
    for mm in res.models:
        for sigma in (0.0, 0.8):
            v = modal_costs(mm, sigma=sigma)
            ae = mm.aeroelastic()
            a = ae.a - sigma * np.eye(ae.n_states)
            # Reference: eq. (17)-(18) for the whole aeroelastic partition, by scipy.
            p = scipy.linalg.solve_continuous_lyapunov(a, -ae.e @ ae.e.T)
            assert v.sum() == pytest.approx(np.trace(ae.c @ p @ ae.c.T), rel=1e-10)


def test_costs_invariant_under_permutation_of_blocks(smooth_set) -> None:
    from lpv_model_server.alignment import permute_modes

    ms, _ = smooth_set(p=2, m=5)
    mm = align_modes(ms).models[0]
    order = [3, 0, 4, 1, 2]
    np.testing.assert_allclose(modal_costs(permute_modes(mm, order)), modal_costs(mm)[order], rtol=1e-10)


def test_stable_only_omits_unstable_modes_and_keeps_them(smooth_set) -> None:
    ms, _eigs = smooth_set(p=10, m=6, unstable_mode=True)
    res = align_modes(ms)
    out = cmca(res, n_modes=3)
    unstable = np.flatnonzero(np.any(res.eigenvalues.real >= 0, axis=0))
    assert unstable.size == 1
    assert out.forced == tuple(unstable)
    assert set(out.forced) <= set(out.retained) and len(out.retained) == 3
    assert np.all(np.isnan(out.costs_stable[:, unstable]))
    assert np.all(np.isfinite(np.delete(out.costs_stable, unstable, axis=1)))
    np.testing.assert_allclose(out.composite_sigma, out.costs_sigma.sum(axis=0))
    # Ranking by |M_j| (eq. 22) of the chosen variant.
    ranked = np.abs(out.composite_sigma[list(out.ranking)])
    assert np.all(np.diff(ranked) <= 0)
    # Non-forced retained modes are the top-ranked ones.
    others = [j for j in out.ranking if j not in out.forced][: 3 - len(out.forced)]
    assert sorted(set(others) | set(out.forced)) == list(out.retained)
    # Reduced models: rigid partition + retained blocks.
    red = out.reduced[0]
    assert red.n_modes == 3 and red.model.n_states == 2 + 6
    np.testing.assert_array_equal(red.eigenvalues, res.models[0].eigenvalues[list(out.retained)])


def test_energy_selection_and_stable_variant(smooth_set) -> None:
    ms, _ = smooth_set(p=6, m=8)
    res = align_modes(ms)
    full = cmca(res, energy=1.0)
    assert len(full.retained) == 8
    part = cmca(res, energy=0.5, variant="stable")
    comp = np.abs(part.composite_stable)
    kept = comp[list(part.retained)].sum()
    assert kept >= 0.5 * comp.sum()
    # Dropping the smallest retained mode would fall short of the fraction.
    smallest = min(comp[list(part.retained)])
    assert kept - smallest < 0.5 * comp.sum()


def test_bad_selection_arguments(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=3)
    res = align_modes(ms)
    with pytest.raises(InvalidValueError, match="exactly one"):
        cmca(res)
    with pytest.raises(InvalidValueError, match="n_modes"):
        cmca(res, n_modes=7)
    with pytest.raises(InvalidValueError, match="energy"):
        cmca(res, energy=1.5)


def test_grid_of_reduced_models(smooth_set) -> None:
    ms, _ = smooth_set(p=5, m=4)
    out = cmca(align_modes(ms), n_modes=2)
    grid = out.grid([0, 2, 4], provenance={"norm": "h2"})
    assert grid.parameter.tolist() == ms.parameter[[0, 2, 4]].tolist()
    assert [m.size for m in grid.modes] == [2, 2, 2] and grid.modes[0].rigid
    assert grid.provenance == {"norm": "h2"}
