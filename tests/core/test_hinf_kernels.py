"""The compiled Hinf kernels (lpv_model_server._hinf_kernels) against their NumPy twins in norms.py.

Each kernel must compute what the NumPy code computes (which is itself checked against slycot's
ab13dd, dense eigensolvers and closed forms in test_norms.py); the driver must hand every unusual
case (ill-conditioned eigenvectors, early invariant subspaces, lost structure, further
Bruinsma-Steinbuch steps) to the general code and still give ab13dd's value.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg
from threadpoolctl import ThreadpoolController

from lpv_model_server import norms, sigma_hinf_norm

k = norms._kernels()


def test_kernels_are_available_in_the_tested_setup() -> None:
    # numba is pinned in requirements/core.txt: the compiled path is the one under test here.
    assert k is not None


def _system(seed: int, n: int, nu: int, ny: int, *, feedthrough: bool = True):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((n, n)) / np.sqrt(n)
    a -= (np.max(np.linalg.eigvals(a).real) + 0.1) * np.eye(n)
    d = 0.2 * rng.standard_normal((ny, nu)) if feedthrough else np.zeros((ny, nu))
    return a, rng.standard_normal((n, nu)), rng.standard_normal((ny, n)), d


def _ab13dd(a, b, c, d) -> float:
    # Reference: slycot's ab13dd through python-control.
    return float(control.linfnorm(control.ss(a, b, c, d), tol=1e-12)[0])


SHAPES = [(2, 1, 1), (7, 2, 5), (16, 3, 22), (40, 3, 22), (33, 6, 2), (61, 4, 4)]


def _pair(seed: int, shape: tuple[int, int, int], feedthrough: bool = True):
    n, nu, ny = shape
    a, b, c, d = _system(seed, n, nu, ny, feedthrough=feedthrough)
    eig = norms._eig_lr(a)
    py = norms._FrequencyResponse(a, b, c, d, eig)
    modal = k.modal_setup(*eig, b, c, d)
    cr = norms._CompiledResponse(k, (a, b, c, d), modal)
    return a, b, c, d, py, cr


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("feedthrough", [False, True])
def test_frequency_response_kernels_match_numpy(shape: tuple[int, int, int], feedthrough: bool) -> None:
    a, b, c, d, py, cr = _pair(11 + shape[0], shape, feedthrough)
    assert cr.modal and py.modal
    np.testing.assert_array_equal(cr.lam, py.lam)
    omega = np.concatenate([[0.0], np.abs(py.lam.imag), np.geomspace(1e-3, 1e3, 41)])
    np.testing.assert_allclose(cr.fast(omega), py.fast(omega), rtol=1e-9)
    # fast() against a dense evaluation of G(j w) (independent of the modal form)
    for w in (0.0, 0.37, 2.9):
        g = c @ np.linalg.solve(1j * w * np.eye(a.shape[0]) - a, b) + d
        assert cr.fast(np.array([w]))[0] == pytest.approx(np.linalg.svd(g, compute_uv=False)[0], rel=1e-9)
        assert cr.exact(w) == pytest.approx(py.exact(w), rel=1e-13)
    centres = np.array([np.abs(py.lam.imag).max() * 0.5, 0.1])
    steps = np.array([0.3, 0.05])
    w_k, v_k = cr.peaks(centres, steps, 1e-10)
    w_p, v_p = py.peaks(centres, steps, 1e-10)
    np.testing.assert_allclose(v_k, v_p, rtol=1e-9)
    np.testing.assert_allclose(w_k, w_p, rtol=1e-6, atol=1e-9)
    out_k, out_p = np.empty((2 * a.shape[0],) * 2), np.empty((2 * a.shape[0],) * 2)
    g = 1.7 * float(np.max(py.fast(omega)))
    np.testing.assert_allclose(cr.hamiltonian(g, out_k), py.hamiltonian(g, out_p), rtol=1e-12, atol=1e-12)
    # the initial peak: the same frequency as the NumPy search (both refine to the same maximum)
    w0 = norms._initial_peak(py, 1e-10)
    w1 = k.initial_peak(cr.lam, cr.pmat, cr.rows, cr.cols, cr.dd, cr.has_d, 1e-10)
    assert py.exact(w1) == pytest.approx(py.exact(w0), rel=1e-9)


@pytest.mark.parametrize("n", [16, 40, 90])
@pytest.mark.parametrize("factor", [0.5, 1.0 + 2e-10, 3.0])
def test_square_reduced_kernel_matches_numpy_and_dense(n: int, factor: float) -> None:
    a, b, c, d = _system(100 + n, n, 3, 22)
    py = norms._FrequencyResponse(a, b, c, d)
    g = factor * _ab13dd(a, b, c, d)
    h = py.hamiltonian(g, np.empty((2 * n, 2 * n)))
    w_mat, nnorm, status = k.square_reduced(h, norms._start_vector(2 * n, 0.0), True, norms._ISOTROPY_TOL)
    assert status == k.SQUARE_OK
    mu = np.linalg.eigvals(w_mat)
    # Reference: the squares of the dense eigenvalues of H (each twice, from +-lambda): the same
    # set, both ways.
    ref = np.linalg.eigvals(h) ** 2
    dist = np.abs(mu[:, None] - ref[None, :])
    assert np.max(dist.min(axis=1)) <= 1e-10 * nnorm and np.max(dist.min(axis=0)) <= 1e-10 * nnorm
    mu_py, nnorm_py = norms._square_reduced_eigenvalues(h)
    if 2 * n <= norms._SQUARE_EXPLICIT_MAX:  # (above, the NumPy code scales by ||H||_F^2, not ||H^2||_F)
        assert nnorm == pytest.approx(nnorm_py, rel=1e-14)
    np.testing.assert_allclose(norms._axis_frequencies_of_square(mu, nnorm),
                               norms._axis_frequencies_of_square(mu_py, nnorm_py), rtol=1e-8)
    # applying H twice instead of forming H^2: the same eigenvalues
    w2, _, status2 = k.square_reduced(h, norms._start_vector(2 * n, 0.0), False, norms._ISOTROPY_TOL)
    assert status2 == k.SQUARE_OK
    assert np.max(np.abs(np.linalg.eigvals(w2)[:, None] - mu[None, :]).min(axis=1)) <= 1e-10 * nnorm
    if factor < 1:  # level crossings exist below the norm
        assert norms._axis_frequencies_of_square(mu, nnorm).size > 0
    if factor > 1:  # no true crossings; a reported frequency (the test errs on the wide side) is below g
        assert all(py.exact(w) < g for w in norms._axis_frequencies_of_square(mu, nnorm))


def test_square_reduced_kernel_reports_its_special_cases() -> None:
    n = 12
    start = norms._start_vector(2 * n, 0.0)
    assert k.square_reduced(np.zeros((2 * n, 2 * n)), start, True, 1e-11)[2] == k.SQUARE_ZERO
    bad = np.eye(2 * n)
    bad[3, 4] = np.nan
    assert k.square_reduced(bad, start, True, 1e-11)[2] == k.SQUARE_LOST
    # H = diag(F, -F') with F = diag(-1, ..., -n): e_1 is an eigenvector of H^2, so the Krylov
    # space started there closes after one step (the NumPy code then restarts the process).
    f = -np.diag(np.arange(1.0, n + 1))
    h = scipy.linalg.block_diag(f, -f.T)
    e1 = np.zeros(2 * n)
    e1[0] = 1.0
    assert k.square_reduced(h, e1, True, 1e-11)[2] == k.SQUARE_RESTART
    assert k.square_reduced(h, start, True, 1e-11)[2] == k.SQUARE_OK


def test_first_pass_declines_an_ill_conditioned_eigenvector_basis() -> None:
    # A Jordan block: no eigenvector basis, so no modal form; the driver then uses the NumPy class.
    n = 20
    rng = np.random.default_rng(8)
    a = -0.7 * np.eye(n) + np.diag(np.ones(n - 1), 1)
    b, c, d = rng.standard_normal((n, 3)), rng.standard_normal((4, n)), np.zeros((4, 3))
    eig = norms._eig_lr(a)
    out = k.first_pass(*eig, a, b, c, d, 0.0, 1e-10, norms._start_vector(2 * n, 0.0), True, 1e-11)
    assert out[1] >= 1e8 and out[6] == -1.0
    assert sigma_hinf_norm(a, b, c, d) == pytest.approx(_ab13dd(a, b, c, d), rel=1e-8)


@pytest.mark.parametrize("shape", SHAPES)
def test_compiled_and_numpy_paths_give_the_same_norm(shape: tuple[int, int, int],
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    n, nu, ny = shape
    for seed in range(3):
        a, b, c, d = _system(300 + seed, n, nu, ny, feedthrough=bool(seed % 2))
        compiled = sigma_hinf_norm(a, b, c, d, sigma=0.05)
        with monkeypatch.context() as m:
            m.setenv(norms.JIT_ENV, "0")
            plain = sigma_hinf_norm(a, b, c, d, sigma=0.05)
        # Both are certified to (1 + 2 tol) of the true norm (tol = 1e-10).
        assert compiled == pytest.approx(plain, rel=3e-10)
        assert compiled == pytest.approx(_ab13dd(a - 0.05 * np.eye(n), b, c, d), rel=1e-9)


def test_driver_continues_with_bruinsma_steinbuch_steps_after_the_first_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    # Make the compiled first pass start from a low bound (0.6 of its own), so that its Hamiltonian
    # has level crossings: the loop must then take Bruinsma-Steinbuch steps on the compiled
    # frequency response and still reach ab13dd's value.
    real_first_pass = k.first_pass
    calls = {"first": 0, "more": 0}

    def low_first_pass(wr, wi, vl, vr, a, b, c, d, dnorm, tol, start, explicit, iso_tol):  # type: ignore[no-untyped-def]
        calls["first"] += 1
        *modal, lb, _, _, _ = real_first_pass(wr, wi, vl, vr, a, b, c, d, dnorm, tol, start, explicit, iso_tol)
        low = 0.6 * lb
        h = k.hamiltonian(a, b, c, d, (1.0 + 2.0 * tol) * low, np.empty((2 * a.shape[0],) * 2))
        return (*modal, low, *k.square_reduced(h, start, explicit, iso_tol))

    real_axis = norms._hamiltonian_axis_frequencies

    def counting_axis(h, kernels=None):  # type: ignore[no-untyped-def]
        calls["more"] += 1
        assert kernels is k
        return real_axis(h, kernels)

    monkeypatch.setattr(k, "first_pass", low_first_pass)
    monkeypatch.setattr(norms, "_hamiltonian_axis_frequencies", counting_axis)
    for seed in range(3):
        a, b, c, d = _system(400 + seed, 24, 2, 3)
        assert sigma_hinf_norm(a, b, c, d) == pytest.approx(_ab13dd(a, b, c, d), rel=1e-9)
    assert calls["first"] == 3 and calls["more"] >= 3


def test_one_blas_thread_for_large_systems_and_restored_after(monkeypatch: pytest.MonkeyPatch) -> None:
    seen: list[int] = []
    real = norms._hinf_shifted

    def spy(*args):  # type: ignore[no-untyped-def]
        # the BLAS libraries the norm limits (numpy's and scipy's), as they are during the call
        seen.append(max(p["num_threads"] for p in norms._THREADPOOLS[0].info()))
        return real(*args)

    monkeypatch.setattr(norms, "_hinf_shifted", spy)
    before = ThreadpoolController().info()
    a, b, c, d = _system(5, norms._ONE_THREAD_MIN_N, 3, 4)
    assert sigma_hinf_norm(a, b, c, d) == pytest.approx(_ab13dd(a, b, c, d), rel=1e-9)
    assert seen == [1]
    assert [p["num_threads"] for p in ThreadpoolController().info()] == [p["num_threads"] for p in before]
    a, b, c, d = _system(5, 10, 3, 4)
    sigma_hinf_norm(a, b, c, d)
    # small systems leave the pools alone
    assert seen[1] == max(p["num_threads"] for p in norms._THREADPOOLS[0].info())


def test_jit_can_be_turned_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(norms.JIT_ENV, "0")
    assert norms._kernels() is None
    monkeypatch.setenv(norms.JIT_ENV, "1")
    assert norms._kernels() is k


def test_modal_setup_orientation_for_more_inputs_than_outputs() -> None:
    # nu > ny: the residues are stored transposed (Gram matrices on the smaller, output side).
    a, b, c, d, _, cr = _pair(21, (9, 5, 2))
    assert (cr.rows, cr.cols) == (5, 2)
    g = c @ np.linalg.solve(0.8j * np.eye(9) - a, b) + d
    assert cr.fast(np.array([0.8]))[0] == pytest.approx(scipy.linalg.svdvals(g)[0], rel=1e-10)


@pytest.mark.parametrize("shape", [(6, 1, 1), (9, 2, 3)])
def test_frequency_responses_with_a_unit_feedthrough(shape: tuple[int, int, int]) -> None:
    # D = 1 (every entry exactly one, e.g. a unit direct path of a SISO filter): both classes' fast()
    # include it.  Reference: a dense evaluation of C (j w I - A)^-1 B + D and its SVD by numpy.
    n, nu, ny = shape
    a, b, c, _ = _system(31 + n, n, nu, ny, feedthrough=False)
    d = np.ones((ny, nu))
    eig = norms._eig_lr(a)
    cr = norms._CompiledResponse(k, (a, b, c, d), k.modal_setup(*eig, b, c, d))
    py = norms._FrequencyResponse(a, b, c, d, eig)
    omega = np.array([0.0, 0.4, 1.3, 7.0])
    ref = [scipy.linalg.svdvals(c @ np.linalg.solve(1j * w * np.eye(n) - a, b) + d)[0] for w in omega]
    np.testing.assert_allclose(cr.fast(omega), ref, rtol=1e-10)
    np.testing.assert_allclose(py.fast(omega), ref, rtol=1e-10)


def test_a_budget_of_one_hamiltonian_problem_is_the_compiled_first_pass(monkeypatch: pytest.MonkeyPatch) -> None:
    # max_iter = 1: the compiled first pass (modal form, peak search, Hamiltonian, square-reduced Arnoldi) is
    # that one problem; when it certifies its bound, the norm is returned without the NumPy search.
    # Reference: slycot's ab13dd.
    real_first_pass = k.first_pass
    calls: list[float] = []

    def counting_first_pass(*args):  # type: ignore[no-untyped-def]
        out = real_first_pass(*args)
        calls.append(float(out[-4]))
        return out

    monkeypatch.setattr(k, "first_pass", counting_first_pass)
    a, b, c, d = _system(41, 16, 3, 22)
    assert sigma_hinf_norm(a, b, c, d, max_iter=1) == pytest.approx(_ab13dd(a, b, c, d), rel=1e-9)
    assert len(calls) == 1 and calls[0] > 0
