"""Modal blocks' complex form (eq. 3): the two conversions are inverse, and messages print complex
eigenvalues in full."""

from __future__ import annotations

import numpy as np
import pytest

from lpv_model_server import InvalidValueError, ModalFormError, StateSpaceModel, modal_form
from lpv_model_server.modal import block_to_complex, complex_to_block


@pytest.mark.parametrize("size", [1, 2])
def test_block_and_complex_forms_are_inverse(size: int) -> None:
    rng = np.random.default_rng(5)
    bj, cj = rng.standard_normal((size, 3)), rng.standard_normal((4, size))
    beta, gamma = block_to_complex(bj, cj)
    assert beta.dtype == gamma.dtype == np.complex128
    back_b, back_c = complex_to_block(beta, gamma, size)
    np.testing.assert_allclose(back_b, bj, rtol=1e-14)
    np.testing.assert_allclose(back_c, cj, rtol=1e-14)


def test_complex_form_reproduces_the_block_transfer_function() -> None:
    # A 2x2 block [[a, b], [-b, a]]: C (sI - A)^-1 B = gamma beta / (s - lam) + conj (eq. 3), lam = a + jb.
    lam = complex(-0.3, 4.0)
    a = np.array([[lam.real, lam.imag], [-lam.imag, lam.real]])
    bj, cj = complex_to_block(np.array([0.5 - 1.5j, 2.0 + 0.25j]), np.array([1.0 - 2.0j]), 2)
    beta, gamma = block_to_complex(bj, cj)
    s = 1.7j
    direct = cj @ np.linalg.solve(s * np.eye(2) - a, bj)
    pr = np.outer(gamma, beta) / (s - lam) + np.outer(gamma.conj(), beta.conj()) / (s - lam.conjugate())
    np.testing.assert_allclose(direct, pr, rtol=1e-13)
    # A real mode's vectors carry 1/sqrt 2 each, so that the same two-term formula holds.
    b1, c1 = complex_to_block(np.array([1.0 + 0j]), np.array([3.0 + 0j]), 1)
    np.testing.assert_allclose([b1[0, 0], c1[0, 0]], [np.sqrt(2.0), 3.0 * np.sqrt(2.0)], rtol=1e-15)


def test_repeated_complex_eigenvalue_is_named_in_full() -> None:
    blk = np.array([[-0.5, 3.0], [-3.0, -0.5]])
    a = np.block([[blk, np.zeros((2, 2))], [np.zeros((2, 2)), blk]])
    m = StateSpaceModel(a, np.ones((4, 1)), np.ones((1, 4)))
    with pytest.raises(ModalFormError, match=r"eigenvalue -0\.5[+-]3j is repeated"):
        modal_form(m)


def test_aeroelastic_partition_keeps_d_and_every_name() -> None:
    rng = np.random.default_rng(12)
    a = np.diag([-1.0, -2.0, -3.0, -4.0]) + 0.1 * np.triu(rng.standard_normal((4, 4)), 1)
    m = StateSpaceModel(a, rng.standard_normal((4, 2)), rng.standard_normal((3, 4)), rng.standard_normal((3, 2)),
                        rng.standard_normal((4, 1)), state_names=["alpha", "q", "x1", "x2"],
                        input_names=["elevator", "aileron"], disturbance_names=["gust"],
                        output_names=["tip", "root", "nz"])
    mm = modal_form(m, rigid_states=(0, 1))
    ae = mm.aeroelastic()
    nr = mm.n_rigid
    np.testing.assert_array_equal(ae.d, m.d)
    np.testing.assert_array_equal(ae.a, mm.model.a[nr:, nr:])
    np.testing.assert_array_equal(ae.e, mm.model.e[nr:])
    assert ae.state_names == mm.model.state_names[nr:]
    assert (ae.input_names, ae.disturbance_names, ae.output_names) == (
        ("elevator", "aileron"), ("gust",), ("tip", "root", "nz"))


def _blocks_model(seed: int = 0) -> tuple[StateSpaceModel, np.ndarray]:
    """Three modes in a random basis: a complex pair with input and output, a complex pair without input
    (zero rows of [B E] in the block basis) and a real mode without output (zero column of C)."""
    rng = np.random.default_rng(seed)
    a = np.zeros((5, 5))
    a[0:2, 0:2] = [[-0.5, 4.0], [-4.0, -0.5]]
    a[2:4, 2:4] = [[-0.3, 9.0], [-9.0, -0.3]]
    a[4, 4] = -20.0
    bw = rng.normal(size=(5, 3))
    bw[2:4] = 0.0
    c = rng.normal(size=(4, 5))
    c[:, 4] = 0.0
    t = np.eye(5) + 0.3 * rng.normal(size=(5, 5))
    ti = np.linalg.inv(t)
    return StateSpaceModel(t @ a @ ti, t @ bw[:, :2], c @ ti, None, t @ bw[:, 2:]), t


def _phased_by_itself(v: np.ndarray, *, circular: bool = False) -> None:
    """The module's phase of a mode without input or output: unit norm, sum(v^2) real positive (Re v orthogonal
    to Im v and the longer of the two; zero for a circular mode, whose phase is then free), the
    largest-magnitude entry of Re v positive."""
    assert np.linalg.norm(v) == pytest.approx(1.0, rel=1e-12)
    s2 = np.sum(v * v)
    assert abs(s2.imag) <= 1e-12 and (abs(s2.real) <= 1e-12 if circular else s2.real > 1e-3)
    assert v.real[np.argmax(np.abs(v.real))] > 0


@pytest.mark.filterwarnings("error")  # a zero output column must not be divided by (RuntimeWarning)
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_modes_without_input_or_output_get_unit_eigenvectors(seed: int) -> None:
    # The module's rules: a mode with input and output is balanced, ||[B_j E_j]||_F = ||C_j||_F; a mode with no
    # input or no output gets a unit-norm eigenvector v (x = v zeta + conj: the block's columns of T are
    # Re v, Im v), phased by itself (its input row or output column is zero or rounding noise).  Four random
    # bases, so that the phase rule meets eigenvectors whose signs and largest entries differ.
    model, _ = _blocks_model(seed)
    mm = modal_form(model)
    assert mm.block_sizes == (2, 2, 1)
    np.testing.assert_allclose(mm.eigenvalues, [-0.5 + 4.0j, -0.3 + 9.0j, -20.0], rtol=1e-12)
    t, ti = mm.transform, np.linalg.inv(mm.transform)
    bw = np.hstack([mm.model.b, mm.model.e])
    s0 = mm.block(0)
    assert np.linalg.norm(bw[s0]) == pytest.approx(np.linalg.norm(mm.model.c[:, s0]), rel=1e-10)
    # mode 1: no input; a unit eigenvector phased by itself (its input row is rounding noise)
    o = mm.block(1).start
    v = t[:, o] + 1j * t[:, o + 1]
    _phased_by_itself(v)
    np.testing.assert_allclose(bw[mm.block(1)], 0.0, atol=1e-12)
    w = (ti[o] - 1j * ti[o + 1]) / 2.0  # the dual row: z = T^-1 x holds 2 Re(w x) and -2 Im(w x)
    np.testing.assert_allclose(w @ v, 1.0, rtol=1e-10)
    # mode 2: real, no output; unit eigenvector, its largest entry positive
    o = mm.block(2).start
    _phased_by_itself(t[:, o] + 0j)
    np.testing.assert_allclose(mm.model.c[:, o], 0.0, atol=1e-12)
    # the modal form is a similarity of the model
    for s in (0.0, 5.0j, 9.0j):
        g = model.c @ np.linalg.solve(s * np.eye(5) - model.a, model.b)
        gm = mm.model.c @ np.linalg.solve(s * np.eye(5) - mm.model.a, mm.model.b)
        np.testing.assert_allclose(gm, g, rtol=1e-9, atol=1e-12)


def test_with_model_replaces_the_model_and_keeps_the_rest() -> None:
    model, _ = _blocks_model(1)
    mm = modal_form(model, point=(0.7, 3000.0), parameter=0.7)
    other = StateSpaceModel(mm.model.a, 2.0 * mm.model.b, mm.model.c, None, mm.model.e)
    same = mm.with_model(other)
    assert same.model is other and same.block_sizes == mm.block_sizes and same.n_rigid == mm.n_rigid
    assert same.eigenvalues is mm.eigenvalues and same.rigid_eigenvalues is mm.rigid_eigenvalues
    assert same.transform is mm.transform and same.parameter == 0.7 and same.point == (0.7, 3000.0)
    eig = mm.eigenvalues[::-1]
    moved = mm.with_model(other, block_sizes=[1, 2, 2], eigenvalues=eig)
    assert moved.block_sizes == (1, 2, 2) and moved.eigenvalues is eig and moved.n_modes == 3
    assert [moved.block(j) for j in range(3)] == [slice(0, 1), slice(1, 3), slice(3, 5)]


def _s_k(a: np.ndarray) -> np.ndarray:
    """Reciprocal eigenvalue condition numbers |w v| / (|w| |v|) from scipy's left and right eigenvectors."""
    import scipy.linalg

    _lam, wl, vr = scipy.linalg.eig(a, left=True, right=True)
    return np.abs(np.sum(wl.conj() * vr, axis=0)) / (np.linalg.norm(wl, axis=0) * np.linalg.norm(vr, axis=0))


def test_the_condition_limit_is_one_over_s_k() -> None:
    # A non-normal 2 x 2 (eigenvalues -1 and -1.001, coupling 1e3): condition 1 / s_k from scipy's left and
    # right eigenvectors (independent of modal.py's dual rows); the limit just above it passes, just below refuses.
    a = np.array([[-1.0, 1e3], [0.0, -1.001]])
    cond = float(np.max(1.0 / _s_k(a)))
    assert 1e5 < cond < 1e7
    model = StateSpaceModel(a, [[0.0], [1.0]], [[1.0, 0.0]])
    modal_form(model, cond_limit=cond * 1.01)
    with pytest.raises(ModalFormError, match=r"nearly defective \(condition .* > .*\); the model cannot be "
                       r"block-diagonalised reliably$"):
        modal_form(model, cond_limit=cond * 0.99)


def test_repeated_means_relative_to_the_eigenvalue_with_a_floor_relative_to_the_largest() -> None:
    def diag(*lam: float) -> StateSpaceModel:
        n = len(lam)
        return StateSpaceModel(np.diag(lam), np.ones((n, 1)), np.ones((1, n)))

    # at |lambda| = 100 a separation of 5e-8 is 5e-10 relative: repeated (repeat_tol 1e-9); 5e-6 is not
    with pytest.raises(ModalFormError, match=r"eigenvalue -100 is repeated \(also -100\); a modal basis is not "
                       r"unique and cannot be aligned$"):
        modal_form(diag(-100.0, -100.0 - 5e-8, -1.0))
    modal_form(diag(-100.0, -100.0 - 5e-6, -1.0))
    # tiny eigenvalues are compared relative to themselves down to the floor 1e-12 max |lambda| ...
    modal_form(diag(-1e-8, -2e-8, -100.0))
    # ... below which they count as repeated
    with pytest.raises(ModalFormError, match="is repeated"):
        modal_form(diag(0.0, -1e-20, -100.0))
    # the floor is relative to the largest eigenvalue, whatever its size
    modal_form(diag(0.0, -1e-22, -1e-3))


@pytest.mark.parametrize("sign", [1.0, -1.0])
@pytest.mark.parametrize("scale", [1.0, 1e-9])
def test_every_driven_mode_is_balanced_with_a_positive_leading_input(scale: float, sign: float) -> None:
    # The module's rules for modes with input and output, complex pairs and real modes alike: the block's
    # input rows and output columns have equal Frobenius norms, and the largest-magnitude entry of its first
    # input row is positive.  The tiny scale (entries ~1e-9) must not make a driven mode count as "no input".
    # Both signs of [B E]: each mode's leading entry comes out negative before the sign rule in one of them.
    rng = np.random.default_rng(4)
    a = np.zeros((6, 6))
    a[0:2, 0:2] = [[-0.5, 4.0], [-4.0, -0.5]]
    a[2:4, 2:4] = [[-0.3, 9.0], [-9.0, -0.3]]
    a[4, 4], a[5, 5] = -2.0, -20.0
    t = np.eye(6) + 0.3 * rng.normal(size=(6, 6))
    ti = np.linalg.inv(t)
    bw = sign * scale * rng.normal(size=(6, 3))
    c = scale * rng.normal(size=(4, 6))
    mm = modal_form(StateSpaceModel(t @ a @ ti, t @ bw[:, :2], c @ ti, None, t @ bw[:, 2:]))
    assert sorted(mm.block_sizes) == [1, 1, 2, 2]
    out = np.hstack([mm.model.b, mm.model.e])
    for j in range(mm.n_modes):
        s = mm.block(j)
        assert np.linalg.norm(out[s]) == pytest.approx(np.linalg.norm(mm.model.c[:, s]), rel=1e-9), j
        row = out[s.start]
        assert row[np.argmax(np.abs(row))] > 0, j


def test_rigid_selection_takes_whole_pairs_in_participation_order() -> None:
    # States 0-1 carry a complex pair (-0.1 +- 1j) and state 2 a real mode (-0.05), weakly coupled to the
    # aeroelastic pair on states 3-4.  One rigid state (0) participates most in the pair, which cannot be split:
    # the real mode is taken if it is the rigid state; one rigid state among pairs only fails with the reason.
    a = np.zeros((5, 5))
    a[0:2, 0:2] = [[-0.1, 1.0], [-1.0, -0.1]]
    a[2, 2] = -0.05
    a[3:5, 3:5] = [[-0.5, 8.0], [-8.0, -0.5]]
    a[0, 3] = a[2, 4] = 0.01
    model = StateSpaceModel(a, np.ones((5, 1)), np.ones((1, 5)))
    mm = modal_form(model, rigid_states=[0, 1, 2])
    assert mm.n_rigid == 3 and mm.block_sizes == (2,)
    np.testing.assert_allclose(np.sort_complex(mm.rigid_eigenvalues), [-0.1 - 1j, -0.1 + 1j, -0.05], rtol=1e-9)
    real_only = modal_form(model, rigid_states=[2])
    assert real_only.n_rigid == 1 and real_only.block_sizes == (2, 2)
    np.testing.assert_allclose(real_only.rigid_eigenvalues, [-0.05], rtol=1e-9)
    # without a real mode there is no way to pick one rigid eigenvalue
    pairs = StateSpaceModel(np.delete(np.delete(a, 2, 0), 2, 1), np.ones((4, 1)), np.ones((1, 4)))
    with pytest.raises(ModalFormError, match=r"^cannot pick 1 rigid-body eigenvalues without splitting a complex "
                       r"pair$"):
        modal_form(pairs, rigid_states=[0])


def test_rigid_states_that_do_not_parametrise_their_subspace_are_refused() -> None:
    # Eigenvectors v_a = (1, 1, 0), v_b = (1, 1, 1), v_c = (1, -1, -2) (V invertible, condition 6.9) with
    # eigenvalues -1, -2, -3.  Participation in states 0-1 (|w_k[s] v_k[s]| summed, W = V^-1): 2, 2, 1, so
    # modes a and b are the rigid ones, but their rows 0-1 are [[1, 1], [1, 1]]: the rigid coordinates cannot
    # be those two states.  With v_b = (2, 1, 1) (participation 1.5, 1.5, 0.5) the same rows are invertible.
    lam = np.diag([-1.0, -2.0, -3.0])
    for v_b, ok in (((1.0, 1.0, 1.0), False), ((2.0, 1.0, 1.0), True)):
        v = np.column_stack([(1.0, 1.0, 0.0), v_b, (1.0, -1.0, -2.0)])
        model = StateSpaceModel(v @ lam @ np.linalg.inv(v), np.ones((3, 1)), np.ones((1, 3)))
        if ok:
            mm = modal_form(model, rigid_states=(0, 1))
            np.testing.assert_allclose(mm.transform[:2, :2], np.eye(2), atol=1e-12)  # T[rigid, :n_rigid] = I
            np.testing.assert_allclose(np.sort(mm.rigid_eigenvalues.real), [-2.0, -1.0], rtol=1e-12)
            continue
        with pytest.raises(ModalFormError, match=r"^grid point 2: the rigid states \(0, 1\) do not parametrise "
                           r"their invariant subspace \(singular rigid basis\)$"):
            modal_form(model, rigid_states=(0, 1), where="grid point 2: ")


@pytest.mark.parametrize(("b_scale", "c_scale"), [(1e-15, 1e-9), (1e-4, 1e6)])
def test_no_input_is_relative_to_the_output_whatever_the_units(b_scale: float, c_scale: float) -> None:
    # A driven pair whose input is 1e-6 (or 1e-10) of its output: far above the 1e-14 relative threshold of
    # "no input or no output" (product of the norms against the square of the larger), so it is balanced, at
    # any common scale.  A threshold that is not scale-free would call one of these "no input".
    a = np.array([[-0.5, 4.0], [-4.0, -0.5]])
    b, c = b_scale * np.array([[1.0], [0.3]]), c_scale * np.array([[0.7, 1.1]])
    mm = modal_form(StateSpaceModel(a, b, c))
    # A is already in block form, so the identity is one real basis of the pair; any other is a scaled rotation
    # of it, which keeps ||B_j||_F ||C_j||_F: balanced, each is sqrt(||b|| ||c||) (closed form).
    expected = np.sqrt(np.linalg.norm(b) * np.linalg.norm(c))
    assert np.linalg.norm(mm.model.b) == pytest.approx(expected, rel=1e-9)
    assert np.linalg.norm(mm.model.c) == pytest.approx(expected, rel=1e-9)


@pytest.mark.filterwarnings("error")
def test_a_decoupled_mode_with_exactly_no_input_and_no_output() -> None:
    # Block-diagonal A: the second pair has zero rows of B and zero columns of C, so its input row and output
    # column are exactly zero (LAPACK keeps the structure); it gets a unit eigenvector, no NaN.  Its block is
    # normal, so its eigenvector (1, j) / sqrt 2 is circular (sum(v^2) = 0): only the sign rule applies.
    a = np.zeros((4, 4))
    a[:2, :2] = [[-0.5, 4.0], [-4.0, -0.5]]
    a[2:, 2:] = [[-0.3, 9.0], [-9.0, -0.3]]
    model = StateSpaceModel(a, [[1.0], [0.3], [0.0], [0.0]], [[0.7, 1.1, 0.0, 0.0]])
    mm = modal_form(model)
    o = mm.block(1).start
    np.testing.assert_array_equal(mm.model.b[o:o + 2], 0.0)
    np.testing.assert_array_equal(mm.model.c[:, o:o + 2], 0.0)
    _phased_by_itself(mm.transform[:, o] + 1j * mm.transform[:, o + 1], circular=True)


def _diag(*lam: float) -> StateSpaceModel:
    n = len(lam)
    return StateSpaceModel(np.diag(lam), np.ones((n, 1)), np.ones((1, n)))


def test_spectrum_limits_are_inclusive_and_exact() -> None:
    # A diagonal A: LAPACK's eigenvectors are the unit vectors, so every condition number is exactly 1 (closed
    # form) and the separations are exact.  Condition 1 at cond_limit 1 is not above the limit: accepted.
    mm = modal_form(_diag(-2.0, -1.0, -50.0), repeat_tol=0.49, cond_limit=1.0)
    np.testing.assert_array_equal(np.sort(mm.eigenvalues.real), [-50.0, -2.0, -1.0])
    # |-2 - (-1)| = 1 = 0.5 |-2|: at the limit counts as repeated (only -2 fails: 1 > 0.5 |-1|); at condition
    # exactly cond_limit the reason given is the repetition, not the conditioning.
    with pytest.raises(ModalFormError, match=r"^eigenvalue -2 is repeated \(also -1\); a modal basis is not unique "
                       r"and cannot be aligned$"):
        modal_form(_diag(-2.0, -1.0, -50.0), repeat_tol=0.5, cond_limit=1.0)


def test_a_pair_that_nearly_meets_its_conjugate_is_repeated() -> None:
    # -1 +- 1e-13j: the pair's members are 2e-13 apart, below 1e-9 |lambda|; the upper member is the one named,
    # its conjugate the other (the only failing eigenvalue tested: LAPACK stores the pair upper member first).
    model = StateSpaceModel([[-1.0, 1e-13], [-1e-13, -1.0]], np.ones((2, 1)), np.ones((1, 2)))
    with pytest.raises(ModalFormError, match=r"^eigenvalue -1\+1e-13j is repeated \(also -1-1e-13j\)"):
        modal_form(model)


def test_a_pair_that_would_overshoot_the_rigid_count_is_passed_over() -> None:
    # One rigid state (0): it participates most in the pair on states 0-1, which cannot be split, and also in
    # the real mode on state 2 (coupled into state 0): the pair is passed over and the real mode is the rigid one.
    a = np.zeros((5, 5))
    a[0:2, 0:2] = [[-0.1, 1.0], [-1.0, -0.1]]
    a[2, 2] = -0.05
    a[0, 2] = 0.02
    a[3:5, 3:5] = [[-0.5, 8.0], [-8.0, -0.5]]
    mm = modal_form(StateSpaceModel(a, np.ones((5, 1)), np.ones((1, 5))), rigid_states=[0])
    assert mm.n_rigid == 1 and mm.block_sizes == (2, 2)
    np.testing.assert_allclose(mm.rigid_eigenvalues, [-0.05], rtol=1e-12)
    np.testing.assert_allclose(mm.transform[0, 0], 1.0, rtol=1e-12)  # T[rigid, :n_rigid] = I


def test_a_modal_input_matrix_that_overflows_is_named_with_its_place() -> None:
    # Eigenvectors (1, 0) and (5, -1) / sqrt(26) of A = [[-1, 5], [0, -2]]: P^-1 = [[1, 5], [0, -sqrt(26)]], so
    # P^-1 B with B = 9e307 has entries of 5.4e308 and 4.6e308, beyond the largest double (1.8e308).  The modal
    # model is then refused as a model given with a non-finite B would be (overflow warnings silenced here).
    model = StateSpaceModel([[-1.0, 5.0], [0.0, -2.0]], [[9e307], [9e307]], [[1.0, 1.0]])
    with np.errstate(over="ignore", invalid="ignore"), pytest.raises(
            InvalidValueError, match=r"^grid point 7: matrix B has a non-finite entry nan at \(0, 0\)$"):
        modal_form(model, where="grid point 7: ")



def test_the_first_failing_eigenvalue_is_named_not_the_first_one() -> None:
    # diag(-1, -2, -2 (1 + 1e-12)): LAPACK keeps a diagonal matrix's order; -1 passes both tests, the other two
    # are repeated, and the first of them in that order is the one named.
    model = StateSpaceModel(np.diag([-1.0, -2.0, -2.0 * (1.0 + 1e-12)]), np.ones((3, 1)), np.ones((1, 3)))
    with pytest.raises(ModalFormError, match=r"^eigenvalue -2 is repeated \(also -2\)"):
        modal_form(model)


def test_a_pairs_sign_is_read_from_its_rotated_input_row() -> None:
    # A = [[-0.1, 2], [-2, -0.1]] is already a block; LAPACK's P = [[0, -1], [1, 0]] / sqrt 2 makes the rows of
    # P^-1 B (B below) x_k = sqrt 2 (-0.1, 0.01) and x_(k+1) = sqrt 2 (0, -1).  The rotation that gives the first
    # row the most energy turns by nearly 90 degrees (cos 0.01), so the unrotated row x_k, whose largest entry
    # is negative, would give the wrong sign: the rotated row's largest entry (the second) must be positive.
    model = StateSpaceModel([[-0.1, 2.0], [-2.0, -0.1]], [[0.0, 1.0], [-0.1, 0.01]], [[1.0, 1.0]])
    first = modal_form(model).model.b[0]
    assert np.argmax(np.abs(first)) == 1 and first[1] > 0
    assert np.linalg.norm(first) > np.linalg.norm(modal_form(model).model.b[1])  # the most energetic row first
