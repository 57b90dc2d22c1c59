"""CMCA results at their edges: the reduced grid's mode table and options."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from lpv_model_server import (
    InvalidValueError,
    ModeDescriptor,
    ModelSet,
    ParameterGrid,
    StateSpaceModel,
    align_modes,
    cmca,
    modal_costs,
)
from lpv_model_server.reduction import reduce_modal


def test_grid_mode_table_names_and_indices(smooth_set) -> None:
    ms, _ = smooth_set(p=4, m=4, seed=6)
    out = cmca(align_modes(ms), n_modes=2)
    grid = out.grid([0, 3])
    keep = out.retained
    assert grid.modes == (ModeDescriptor("rigid", -1, 2, True),
                          *(ModeDescriptor(f"mode {j}", j, 2, False) for j in keep))
    assert grid.models.parameter_name == "mach" and grid.models.rigid_states == (0, 1)
    named = out.grid([0, 3], parameter_name="altitude", rigid_states=(1,))
    assert named.models.parameter_name == "altitude" and named.models.rigid_states == (1,)
    np.testing.assert_array_equal(named.models.a, grid.models.a)
    # Given axes (here one) are the grid's, whatever parameter_name says.
    on_axes = out.grid([0, 3], axes=ParameterGrid({"speed": [1.0, 2.0]}))
    assert on_axes.parameter_names == ("speed",) and on_axes.parameter.tolist() == [1.0, 2.0]
    np.testing.assert_array_equal(on_axes.models.a, grid.models.a)


def test_grid_without_rigid_partition(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=3, seed=6, rigid=False)
    out = cmca(align_modes(ms), n_modes=3)
    grid = out.grid([1])
    assert [m.rigid for m in grid.modes] == [False, False, False]
    assert grid.models.rigid_states == ()


def test_reduced_models_keep_d_names_and_label_their_states(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=3, seed=6, real_modes=1)
    named = ModelSet(ms.parameter, tuple(
        StateSpaceModel(m.a, m.b, m.c, np.full((5, 2), 0.25), m.e, input_names=["ail", "elev"],
                        disturbance_names=["gust"], output_names=[f"tip{k}" for k in range(5)]) for m in ms.models),
        ms.rigid_states)
    res = align_modes(named)
    real = res.models[0].block_sizes.index(1)
    mm = reduce_modal(res.models[0], [real, 0])
    m = mm.model
    assert m.state_names[2:] == (f"mode{real}", "mode0_re", "mode0_im")
    np.testing.assert_array_equal(m.d, np.full((5, 2), 0.25))
    assert (m.input_names, m.disturbance_names, m.output_names) == (("ail", "elev"), ("gust",),
                                                                   tuple(f"tip{k}" for k in range(5)))


def test_energy_selection_is_invariant_under_scaling_the_intensity(smooth_set) -> None:
    # Eq. (18) is linear in W, so W = 1e-6 I scales every M_j alike: the fractions, hence the selection,
    # do not change (costs far below 1 here).
    ms, _ = smooth_set(p=4, m=6, seed=2)
    res = align_modes(ms)
    for energy in (0.3, 0.6, 0.9):
        big = cmca(res, energy=energy)
        small = cmca(res, energy=energy, intensity=1e-6 * np.eye(1))
        assert np.max(np.abs(small.composite_sigma)) < 0.01
        assert small.retained == big.retained and 0 < len(big.retained) < 6


def test_one_grid_point_and_messages(smooth_set) -> None:
    ms, _ = smooth_set(p=2, m=3, seed=6)
    res = align_modes(ms)
    one = cmca(res.models[:1], n_modes=2, sigma=0.0)
    assert len(one.retained) == 2 and one.costs_sigma.shape == (1, 3)
    shifted = cmca(res, n_modes=2, sigma=0.7)
    assert shifted.sigma == 0.7
    np.testing.assert_allclose(shifted.costs_sigma[0], modal_costs(res.models[0], sigma=0.7), rtol=1e-12)
    with pytest.raises(InvalidValueError, match=r"^no grid points for the modal cost analysis$"):
        cmca([], n_modes=1)
    with pytest.raises(InvalidValueError, match=r"^give exactly one of n_modes and energy$"):
        cmca(res, n_modes=1, energy=0.5)


def test_modal_costs_edges(smooth_set) -> None:
    ms, _ = smooth_set(p=2, m=3, seed=6, nw=2)
    mm = align_modes(ms).models[0]
    assert np.all(np.isnan(modal_costs(mm, modes=[])))
    with pytest.raises(InvalidValueError, match=r"^intensity W has shape \(3, 3\) but should be \(2, 2\)$"):
        modal_costs(mm, intensity=np.eye(3))
    # Without disturbance inputs the control input drives eq. (18).
    no_w = mm.with_model(StateSpaceModel(mm.model.a, mm.model.b, mm.model.c))
    ae = no_w.aeroelastic()
    p = scipy.linalg.solve_continuous_lyapunov(ae.a, -ae.b @ ae.b.T)
    assert modal_costs(no_w).sum() == pytest.approx(np.trace(ae.c @ p @ ae.c.T), rel=1e-10)


def test_result_records_its_variant_and_instability(smooth_set) -> None:
    ms, _ = smooth_set(p=5, m=4, seed=3, unstable_mode=True)
    res = align_modes(ms)
    out = cmca(res, n_modes=2, variant="stable")
    assert out.variant == "stable" and out.sigma == res.sigma
    np.testing.assert_array_equal(out.unstable, np.any(res.eigenvalues.real >= 0, axis=0))
    with pytest.raises(InvalidValueError, match=r"^variant='both'; expected 'sigma' or 'stable'$"):
        cmca(res, n_modes=1, variant="both")  # type: ignore[arg-type]


def test_sets_without_modes_or_without_cost(smooth_set) -> None:
    # Only a rigid partition: nothing to rank or select, and no shift needed.
    rigid_only, _ = smooth_set(p=3, m=0)
    assert cmca(align_modes(rigid_only), energy=1.0).retained == ()
    # No output (C = 0): every cost is 0, so no fraction of the total can be reached: every mode is kept.
    ms, _ = smooth_set(p=3, m=3, seed=1)
    blind = ModelSet(ms.parameter, tuple(StateSpaceModel(m.a, m.b, 0 * m.c, None, m.e) for m in ms.models),
                     ms.rigid_states)
    out = cmca(align_modes(blind), energy=0.5)
    assert out.retained == (0, 1, 2) and not np.any(out.composite_sigma)


def test_omitted_modes_rank_last_whatever_the_scale_of_the_costs(smooth_set) -> None:
    ms, _ = smooth_set(p=5, m=4, seed=3, unstable_mode=True)
    res = align_modes(ms)
    flutter = int(np.flatnonzero(np.any(res.eigenvalues.real >= 0, axis=0))[0])
    for scale in (1e-6, 1.0, 1e6):
        out = cmca(res, n_modes=2, variant="stable", intensity=scale * np.eye(1))
        assert out.ranking[-1] == flutter, scale


def test_grid_on_two_axes_keeps_the_sub_grid_the_rigid_states_and_the_retained_mode_names(smooth_set) -> None:
    # Six models of a 1-D set placed on a 3 x 2 (Mach, altitude) grid; the grid of the corner
    # points (a 2 x 2 sub-grid) must hold the reduced models of exactly those points, on those axes.
    ms, _ = smooth_set(p=6, m=4, seed=6)
    full = ParameterGrid({"mach": [0.5, 0.6, 0.7], "altitude": [1000.0, 9000.0]})
    out = cmca(align_modes(ModelSet.on_grid(full, ms.models, rigid_states=(0, 1))), n_modes=2)
    sub = ParameterGrid({"mach": [0.5, 0.7], "altitude": [1000.0, 9000.0]})
    points = [0, 1, 4, 5]  # flat (C-order) numbers of the sub-grid's points in the full grid
    names = ["bending 1", "torsion 1", "bending 2", "torsion 2"]
    grid = out.grid(points, axes=sub, mode_names=names, rigid_states=(1,))
    assert grid.parameter_names == ("mach", "altitude")
    assert [v.tolist() for v in grid.grid.values] == [[0.5, 0.7], [1000.0, 9000.0]]
    assert grid.models.rigid_states == (1,)
    assert grid.mode_names == tuple(names[j] for j in out.retained) and len(grid.mode_names) == 2
    for k, i in enumerate(points):
        np.testing.assert_array_equal(grid.models[k].a, out.reduced[i].model.a)
    # At a node the schedule returns that point's reduced model.
    np.testing.assert_array_equal(grid.evaluate({"mach": 0.7, "altitude": 1000.0}).model.c,
                                  out.reduced[4].model.c)


def test_selection_breaks_ties_of_cost_by_aligned_index_as_the_ranking_does(smooth_set) -> None:
    # The even modes do not reach the output (their columns of C are 0 in modal coordinates), so
    # their costs v_j = trace(C_j P_(j,:) C') are exactly 0: four modes tie.  The four odd modes are
    # kept first, then the tied ones in aligned index order, as `ranking` lists them: n_modes = 5
    # keeps mode 0.  (NumPy's default sort is not stable on such arrays on x86.)
    ms, _ = smooth_set(p=2, m=8, seed=4, crossing=False)
    models = []
    for mm in align_modes(ms).models:
        c = mm.model.c.copy()
        for j in range(0, 8, 2):
            c[:, mm.block(j)] = 0.0
        models.append(mm.with_model(StateSpaceModel(mm.model.a, mm.model.b, c, None, mm.model.e)))
    out = cmca(models, n_modes=5)
    assert not np.any(out.composite_sigma[::2]) and np.all(out.composite_sigma[1::2] != 0)
    assert out.ranking[4:] == (0, 2, 4, 6)
    assert out.retained == tuple(sorted(out.ranking[:5])) == (0, 1, 3, 5, 7)
