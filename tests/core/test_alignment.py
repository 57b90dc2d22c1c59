"""Modal alignment, Algorithm 1 / eq. (12): recovery of a known permutation (the paper's Fig. 4 experiment)."""

from __future__ import annotations

import numpy as np
import pytest

from lpv_model_server import AlignmentError, InvalidValueError, align_modes, modal_distances, modal_form_set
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


def _freq_response(model, w: float) -> np.ndarray:
    n = model.n_states
    bw = np.hstack([model.b, model.e])
    return model.c @ np.linalg.solve(1j * w * np.eye(n) - model.a, bw)


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_costs_match_python_control_norms_of_matched_modes(smooth_set, metric: str) -> None:
    import control
    import scipy.linalg

    ms, _ = smooth_set(p=6, m=5, real_modes=2, crossing=True, unstable_mode=True, seed=2)
    modal = modal_form_set(ms)
    res = align_modes(modal, metric=metric)
    sig = res.sigma
    for i in range(1, len(modal)):
        prev, cur = res.models[i - 1], modal[i]
        for j in range(res.n_modes):
            k = int(res.permutations[i, j])
            sj, sk = prev.block(j), cur.block(k)
            nj, nk = prev.block_sizes[j], cur.block_sizes[k]
            a = scipy.linalg.block_diag(prev.model.a[sj, sj], cur.model.a[sk, sk]) - sig * np.eye(nj + nk)
            b = np.vstack([np.hstack([prev.model.b, prev.model.e])[sj], np.hstack([cur.model.b, cur.model.e])[sk]])
            c = np.hstack([prev.model.c[:, sj], -cur.model.c[:, sk]])
            err = control.ss(a, b, c, 0)
            ref = control.system_norm(err, 2) if metric == "h2" else control.linfnorm(err, tol=1e-12)[0]
            assert res.costs[i, j] == pytest.approx(ref, rel=1e-9 if metric == "h2" else 1e-6)


def test_aligned_models_are_the_input_models_in_new_coordinates(smooth_set) -> None:
    from lpv_model_server.norms import modal_poles_residues, pole_residue_h2

    ms, _ = smooth_set(p=7, m=5, real_modes=2, crossing=True, seed=4)
    modal = modal_form_set(ms)
    rng = np.random.default_rng(1)
    scrambled = [modal[0]] + [permute_modes(mm, rng.permutation(mm.n_modes).tolist()) for mm in modal[1:]]
    res = align_modes(scrambled)
    for i, (src, out) in enumerate(zip(scrambled, res.models, strict=True)):
        # Same transfer function (the basis matching is a block-diagonal similarity) ...
        for w in (0.0, 3.0, 25.0):
            np.testing.assert_allclose(_freq_response(out.model, w), _freq_response(src.model, w),
                                       rtol=1e-9, atol=1e-12 * np.abs(_freq_response(src.model, w)).max())
        # ... mode by mode: aligned mode j is mode permutations[i, j] of the input, rotated.
        # (the closed-form H2 distance of equal modes is at the rounding level sqrt(eps) ||G_j||)
        d = modal_distances(out, src, sigma=res.sigma, inputs="all")
        own = d[np.arange(out.n_modes), res.permutations[i]]
        norms = [pole_residue_h2(*modal_poles_residues(out, inputs="all", blocks=slice(j, j + 1))[:3],
                                 sigma=res.sigma) for j in range(out.n_modes)]
        assert np.all(own <= 1e-6 * np.asarray(norms))
        assert out.block_sizes == tuple(src.block_sizes[int(k)] for k in res.permutations[i])
        np.testing.assert_array_equal(out.eigenvalues, src.eigenvalues[res.permutations[i]])
        for j in range(out.n_modes):
            s = out.block(j)
            lam = out.eigenvalues[j]
            blk = out.model.a[s, s]
            expect = [[lam.real, lam.imag], [-lam.imag, lam.real]] if out.block_sizes[j] == 2 else [[lam.real]]
            np.testing.assert_array_equal(blk, expect)


def test_permute_modes_with_mixed_block_sizes(smooth_set) -> None:
    ms, _ = smooth_set(p=2, m=3, real_modes=2, crossing=False)
    mm = modal_form_set(ms)[1]
    order = [4, 0, 3, 2, 1]
    out = permute_modes(mm, order)
    assert out.block_sizes == tuple(mm.block_sizes[k] for k in order)
    names = list(mm.model.state_names[: mm.n_rigid])
    for k, size in enumerate(out.block_sizes):
        names += [f"mode{k}_re", f"mode{k}_im"] if size == 2 else [f"mode{k}"]
    assert out.model.state_names == tuple(names)
    for j, k in enumerate(order):
        sj, sk = out.block(j), mm.block(k)
        np.testing.assert_array_equal(out.model.a[sj, sj], mm.model.a[sk, sk])
        np.testing.assert_array_equal(out.model.b[sj], mm.model.b[sk])
        np.testing.assert_array_equal(out.model.e[sj], mm.model.e[sk])
        np.testing.assert_array_equal(out.model.c[:, sj], mm.model.c[:, sk])
    np.testing.assert_allclose(_freq_response(out.model, 2.0), _freq_response(mm.model, 2.0), rtol=1e-12)
    assert not out.model.a.flags.writeable and not out.model.b.flags.writeable


def test_vectorised_block_vectors_equal_block_to_complex(smooth_set) -> None:
    from lpv_model_server.modal import block_to_complex
    from lpv_model_server.norms import modal_block_vectors

    ms, _ = smooth_set(p=2, m=4, real_modes=3)
    mm = modal_form_set(ms)[0]
    betas, gammas = modal_block_vectors(mm)
    bw = np.hstack([mm.model.b, mm.model.e])
    for j in range(mm.n_modes):
        s = mm.block(j)
        beta, gamma = block_to_complex(bw[s], mm.model.c[:, s])
        np.testing.assert_array_equal(betas[j], beta)
        np.testing.assert_array_equal(gammas[j], gamma)


def test_aligned_models_and_their_shift(smooth_set) -> None:
    from lpv_model_server.alignment import aligned_models

    ms, _ = smooth_set(p=4, m=3, seed=2, unstable_mode=True)
    modal = modal_form_set(ms)
    res = align_modes(modal)
    assert res.sigma > 0
    # an alignment brings its own shift, unless one is given
    assert aligned_models(res, None) == (res.models, res.sigma)
    assert aligned_models(res, 3) == (res.models, 3.0)
    # bare modal models: no shift (the plain norms) unless one is given
    models, sigma = aligned_models(list(modal), None)
    assert models == modal and sigma == 0.0 and isinstance(sigma, float)
    models, sigma = aligned_models(list(modal), 2)
    assert models == modal and sigma == 2.0 and isinstance(sigma, float)


def test_auto_sigma_without_aeroelastic_modes_is_zero() -> None:
    from lpv_model_server import StateSpaceModel, auto_sigma, modal_form

    # A rigid-body-only model (one integrator, its state declared rigid) has no modes to shift.
    rigid = modal_form(StateSpaceModel([[0.0]], [[1.0]], [[1.0]]), rigid_states=[0])
    assert rigid.n_modes == 0
    assert auto_sigma([rigid, rigid]) == 0.0
    assert auto_sigma([]) == 0.0


def _block_cost(out, ref, j: int, rot: np.ndarray) -> float:
    """``||R [B E]_j - [B E]_j,ref||_F^2 + ||C_j R^T - C_j,ref||_F^2`` for a state change ``R`` of block ``j``."""
    s, sr = out.block(j), ref.block(j)
    bw = np.hstack([out.model.b, out.model.e])[s]
    bw_ref = np.hstack([ref.model.b, ref.model.e])[sr]
    return float(np.sum((rot @ bw - bw_ref) ** 2) + np.sum((out.model.c[:, s] @ rot.T - ref.model.c[:, sr]) ** 2))


def _scaled_alignment(smooth_set, scale: float):
    """A set with real modes, its B, E and C scaled (``scale`` 0.01 makes ``|z| < 1`` in the basis matching's
    closed form), the scaled physical models and their alignment."""
    from lpv_model_server import ModelSet, StateSpaceModel

    ms, _ = smooth_set(p=6, m=4, real_modes=2, seed=5)
    scaled = tuple(StateSpaceModel(m.a, scale * m.b, scale * m.c, None, scale * m.e) for m in ms.models)
    return scaled, align_modes(ModelSet(ms.parameter, scaled, ms.rigid_states))


@pytest.mark.parametrize("scale", [1.0, 0.01])
def test_aligned_models_keep_the_physical_transfer_function_at_any_scale(smooth_set, scale: float) -> None:
    # The basis matching is a unit rotation of each block: the aligned model is a similarity of the physical one.
    physical, res = _scaled_alignment(smooth_set, scale)
    for src, out in zip(physical, res.models, strict=True):
        for w in (0.0, 9.0, 30.0):
            ref = _freq_response(src, w)
            np.testing.assert_allclose(_freq_response(out.model, w), ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("scale", [1.0, 0.01])
def test_real_mode_signs_are_the_least_squares_match_of_the_parents(smooth_set, scale: float) -> None:
    # A real mode's basis freedom is its sign: the aligned one is the nearer (Frobenius) of the two to the
    # parent's, and the set needs flips (the modal form's own signs are not the parent's).  The small scale
    # makes the closed form's inner products smaller than 1.
    from lpv_model_server import StateSpaceModel

    ms, _ = smooth_set(p=6, m=3, real_modes=3, seed=5)
    modal = modal_form_set(ms)
    rng = np.random.default_rng(5)
    flipped = []
    for mm in modal:  # random signs of the real modes' bases (a valid modal form too)
        t = np.ones(mm.model.n_states)
        for j, size in enumerate(mm.block_sizes):
            if size == 1:
                t[mm.block(j)] = scale * rng.choice([-1.0, 1.0])
        m = mm.model
        flipped.append(mm.with_model(StateSpaceModel(m.a, t[:, None] * m.b, m.c * t, m.d, t[:, None] * m.e,
                                                     state_names=m.state_names)))
    res = align_modes(flipped)
    gaps = []
    for i in range(1, len(res.models)):
        out, ref = res.models[i], res.models[i - 1]
        for j, size in enumerate(out.block_sizes):
            if size == 1:
                gaps.append(_block_cost(out, ref, j, -np.eye(1)) - _block_cost(out, ref, j, np.eye(1)))
    assert len(gaps) == 15 and min(gaps) > 0


@pytest.mark.parametrize("scale", [1.0, 0.01])
def test_block_bases_are_the_least_squares_match_of_the_parents(smooth_set, scale: float) -> None:
    # The basis freedom left by the modal form is a rotation of a complex pair's 2-D block (it commutes with the
    # block [[s, w], [-w, s]]).  Brute force over that freedom, independent of the closed form: the aligned
    # basis is the one nearest (Frobenius) to the parent's.
    _physical, res = _scaled_alignment(smooth_set, scale)
    thetas = np.linspace(0.0, 2.0 * np.pi, 3601)[:-1]
    for i in range(1, len(res.models)):
        out, ref = res.models[i], res.models[i - 1]
        for j, size in enumerate(out.block_sizes):
            if size == 2:
                costs = [_block_cost(out, ref, j, np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]))
                         for t in thetas]
                own = _block_cost(out, ref, j, np.eye(2))
                assert own <= min(costs) * (1.0 + 1e-9), (i, j)


def test_orthogonal_block_vectors_keep_their_basis() -> None:
    # One complex mode driven by input 0 and seen at output 0 at the first point, by input 1 and at output 1
    # at the second: every rotation is as near as any other (z = 0 in the closed form), and the aligned
    # second model must be the input model itself in the same modal basis (the same transfer function).
    from lpv_model_server import ModelSet, StateSpaceModel

    def pair(lam: complex, k: int) -> StateSpaceModel:
        a = [[lam.real, lam.imag], [-lam.imag, lam.real]]
        b = np.zeros((2, 2))
        b[0, k] = 1.0
        c = np.zeros((2, 2))
        c[k, 0] = 1.0
        return StateSpaceModel(a, b, c)

    ms = ModelSet([0.5, 0.6], (pair(-1.0 + 10.0j, 0), pair(-1.1 + 10.5j, 1)))
    modal = modal_form_set(ms)
    res = align_modes(ms)
    for w in (0.0, 10.0, 40.0):
        np.testing.assert_allclose(_freq_response(res.models[1].model, w), _freq_response(modal[1].model, w),
                                   rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(res.models[1].model.b, modal[1].model.b, rtol=1e-12, atol=1e-14)


def test_a_set_without_aeroelastic_modes_aligns_to_empty_arrays() -> None:
    # Rigid-body-only points (one integrator each, declared rigid): nothing to match, but the walk still
    # visits every point and the result has m = 0 columns.
    from lpv_model_server import ModelSet, StateSpaceModel

    ms = ModelSet([0.5, 0.6, 0.7], tuple(StateSpaceModel([[0.0]], [[1.0]], [[1.0]]) for _ in range(3)), (0,))
    res = align_modes(ms)
    assert res.n_modes == 0 and res.sigma == 0.0 and res.sigma_auto
    for arr in (res.permutations, res.costs, res.margins, res.ambiguous, res.eigenvalues):
        assert arr.shape == (3, 0)
    np.testing.assert_array_equal(res.parents, [-1, 0, 1])
    assert len(res.models) == 3 and all(mm.n_rigid == 1 for mm in res.models)


def test_aligned_models_keep_feedthrough_and_signal_names(smooth_set) -> None:
    # A feedthrough D and named signals pass through modal form, permutation and alignment unchanged; the
    # state names follow the aligned blocks (rigid names first, then mode<k>_re/_im or mode<k>), also where a
    # real mode and a complex pair change places (the names change) and where they do not.
    from lpv_model_server import ModelSet, StateSpaceModel

    ms, _ = smooth_set(p=5, m=3, real_modes=2, crossing=True, seed=6)
    rng = np.random.default_rng(2)
    d = rng.normal(size=(5, 2))
    names = {"state_names": [f"s{k}" for k in range(ms.models[0].n_states)], "input_names": ["elevator", "aileron"],
             "disturbance_names": ["gust"], "output_names": [f"acc{k}" for k in range(5)]}
    named = tuple(StateSpaceModel(m.a, m.b, m.c, d, m.e, **names) for m in ms.models)
    modal = modal_form_set(ModelSet(ms.parameter, named, ms.rigid_states))
    orders = [list(range(modal[0].n_modes)), list(range(modal[0].n_modes))[::-1]]
    scrambled = [permute_modes(mm, orders[i % 2]) for i, mm in enumerate(modal)]
    res = align_modes(scrambled)
    for out in [*scrambled, *res.models]:
        np.testing.assert_array_equal(out.model.d, d)
        assert out.model.input_names == ("elevator", "aileron") and out.model.disturbance_names == ("gust",)
        assert out.model.output_names == tuple(names["output_names"])
        expected = ["s0", "s1"]
        for k, size in enumerate(out.block_sizes):
            expected += [f"mode{k}_re", f"mode{k}_im"] if size == 2 else [f"mode{k}"]
        assert out.model.state_names == tuple(expected)
    # the reversal really moved the real modes among the complex pairs
    assert scrambled[1].block_sizes != modal[1].block_sizes


def _two_mode_pair(smooth_set):
    ms, _ = smooth_set(p=2, m=2, crossing=False, rigid=False, seed=7)
    return modal_form_set(ms)


def test_greedy_takes_each_mode_once_and_differs_from_the_assignment(smooth_set) -> None:
    # Given distances (closed form of both strategies): mode 0 of the first point is nearest to mode 1 of the
    # second (1 < 2), and so is mode 1 (1 < 3).  Greedy gives mode 0 its nearest (mode 1) and mode 1 what is
    # left (mode 0): total 1 + 3 = 4.  The assignment minimises the total: 2 + 1 = 3 with the identity.
    modal = _two_mode_pair(smooth_set)
    dist = [[[2.0, 1.0], [3.0, 1.0]]]
    greedy = align_modes(modal, sigma=0.0, strategy="greedy", distances=dist)
    np.testing.assert_array_equal(greedy.permutations, [[0, 1], [1, 0]])
    np.testing.assert_array_equal(greedy.costs[1], [1.0, 3.0])
    best = align_modes(modal, sigma=0.0, strategy="assignment", distances=dist)
    np.testing.assert_array_equal(best.permutations, [[0, 1], [0, 1]])
    np.testing.assert_array_equal(best.costs[1], [2.0, 1.0])


@pytest.mark.parametrize("strategy", ["assignment", "greedy"])
def test_a_mode_without_any_finite_distance_is_named(smooth_set, strategy: str) -> None:
    # Distances computed elsewhere may hold inf (no comparable mode): the error names the point and the mode.
    modal = _two_mode_pair(smooth_set)
    with pytest.raises(AlignmentError, match=r"^grid point 1 \(point 1\): aligned mode 1 has no mode of the same "
                       r"kind \(complex pair / real\) to match: a mode changes between oscillatory and real"):
        align_modes(modal, sigma=0.0, strategy=strategy, distances=[[[1.0, 2.0], [np.inf, np.inf]]])


def test_a_single_point_is_aligned_to_itself(smooth_set) -> None:
    ms, _ = smooth_set(p=1, m=3, seed=8)
    modal = modal_form_set(ms)
    res = align_modes(ms)
    np.testing.assert_array_equal(res.permutations, [[0, 1, 2]])
    np.testing.assert_array_equal(res.parents, [-1])
    assert res.inconsistent_faces == () and np.all(np.isinf(res.margins)) and not np.any(res.costs)
    np.testing.assert_array_equal(res.models[0].model.a, modal[0].model.a)


def test_margins_are_second_best_over_best_in_row_and_column(smooth_set) -> None:
    # Closed form of the margins with given distances (3 modes; identity matching): for aligned mode j, the
    # rivals are the other entries of its row (other modes of the second point) and of its column (other
    # modes of the first point that could have taken its match).
    ms, _ = smooth_set(p=2, m=3, crossing=False, rigid=False, seed=9)
    modal = modal_form_set(ms)
    dist = np.array([[2.0, 9.0, 7.0],
                     [8.0, 4.0, 5.0],
                     [3.0, 9.0, 6.0]])
    res = align_modes(modal, sigma=0.0, distances=[dist], ambiguity_ratio=1.4)
    np.testing.assert_array_equal(res.permutations[1], [0, 1, 2])
    np.testing.assert_array_equal(res.costs[1], [2.0, 4.0, 6.0])
    # row 0: min(9, 7) = 7, column 0: min(8, 3) = 3 -> 3 / 2; row 1: 5, column 1: 9 -> 5 / 4;
    # row 2: 3, column 2: 5 -> 3 / 6
    np.testing.assert_allclose(res.margins[1], [1.5, 1.25, 0.5], rtol=0, atol=0)
    np.testing.assert_array_equal(res.ambiguous[1], [False, True, True])
    assert np.all(np.isinf(res.margins[0])) and not np.any(res.ambiguous[0])


def test_margins_of_exactly_equal_modes(smooth_set) -> None:
    # A best distance of exactly 0 (the same mode twice): the margin is inf, with or without a rival at 0
    # too (no division warning, no NaN).
    ms, _ = smooth_set(p=2, m=2, crossing=False, rigid=False, seed=9)
    modal = modal_form_set(ms)
    res = align_modes(modal, sigma=0.0, distances=[[[0.0, 0.0], [3.0, 1.0]]])
    np.testing.assert_array_equal(res.permutations[1], [0, 1])
    np.testing.assert_array_equal(res.margins[1], [np.inf, 0.0])
    res = align_modes(modal, sigma=0.0, distances=[[[0.0, 5.0], [5.0, 1.0]]])
    np.testing.assert_array_equal(res.margins[1], [np.inf, 5.0])


def test_one_mode_has_no_rival(smooth_set) -> None:
    ms, _ = smooth_set(p=3, m=1, crossing=False, rigid=False, seed=9)
    res = align_modes(ms)
    assert res.n_modes == 1
    np.testing.assert_array_equal(res.permutations, [[0], [0], [0]])
    assert np.all(np.isinf(res.margins)) and not np.any(res.ambiguous) and np.all(res.costs[1:] > 0)


def test_with_mode_names_follows_the_permutations_and_the_grid(smooth_set) -> None:
    # Modal models given as a sequence and scrambled, so that the aligned order differs from each point's own order;
    # the expected names are read off the known scrambling, not from the alignment's permutations.
    import dataclasses

    from lpv_model_server.alignment import with_mode_names

    ms, eigs = smooth_set(p=5, m=4, crossing=False)
    modal = modal_form_set(ms)
    rng = np.random.default_rng(7)
    orders = [np.arange(4)] + [rng.permutation(4) for _ in range(4)]
    scrambled = [modal[0]] + [permute_modes(mm, o.tolist()) for mm, o in zip(modal[1:], orders[1:], strict=True)]
    res = align_modes(scrambled)
    assert res.naming is None
    # Mode identity k is at position argsort(order)[k] of point i's scrambled order; named "bending k" there.
    own = [[""] * 4 for _ in range(5)]
    for i, o in enumerate(orders):
        for pos, k in enumerate(o):
            own[i][pos] = f"bending {int(k) + 1}"
    named = with_mode_names(res, own).naming
    assert named.given and named.checked and named.changes == ()
    assert named.names == tuple(f"bending {k + 1}" for k in range(4))  # point 0 is in frequency order
    # Without names: "mode k (w rad/s)", w = |lambda| of the aligned mode at point 0 (three digits).
    fallback = with_mode_names(res).naming
    assert not fallback.given and fallback.names == tuple(f"mode {k + 1} ({abs(eigs[0, k]):.3g} rad/s)"
                                                          for k in range(4))
    # A character change at point 3 (the identity-2 mode called a torsion there) is found at that point.
    own[3][int(np.flatnonzero(orders[3] == 2)[0])] = "torsion 1"
    changes = with_mode_names(res, own).naming.changes
    assert [(c["mode"], c["points"], c["names"]) for c in changes] == [(2, [3], ["torsion 1"])]
    # A result without a grid (AlignmentResult's default, e.g. one made by hand) describes the points by their flat
    # number on a "point" axis; one with a grid, by its axes.
    own[4][0] = own[4][1]
    with pytest.raises(InvalidValueError, match=r"^grid point 4 \(point 4\): mode names must be"):
        with_mode_names(dataclasses.replace(res, grid=None), own)
    with pytest.raises(InvalidValueError, match=r"^grid point 4 \(mach 0\.88\): mode names must be"):
        with_mode_names(align_modes(ms), own)
