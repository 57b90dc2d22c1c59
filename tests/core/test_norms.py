"""Sigma-shifted norms against independent implementations and closed forms."""

from __future__ import annotations

import control
import numpy as np
import pytest
import scipy.linalg

from lpv_model_server import (
    ConvergenceError,
    InvalidValueError,
    StateSpaceModel,
    modal_distances,
    modal_form,
    norms,
    sigma_h2_norm,
    sigma_hinf_norm,
)


@pytest.fixture(params=["compiled", "numpy"])
def hinf_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Run a test on both implementations of sigma_hinf_norm: the compiled kernels (numba, part of
    the tested set-up, so they must load) and the NumPy code (LPV_MODEL_SERVER_JIT=0)."""
    if request.param == "numpy":
        monkeypatch.setenv(norms.JIT_ENV, "0")
        assert norms._kernels() is None
    else:
        monkeypatch.delenv(norms.JIT_ENV, raising=False)
        assert norms._kernels() is not None
    return str(request.param)


def random_system(rng: np.random.Generator, n: int, *, unstable: bool = False):
    """Seeded random real system; with ``unstable`` some eigenvalues have positive real parts."""
    a = rng.standard_normal((n, n)) / np.sqrt(n)
    lam = np.linalg.eigvals(a)
    a = a - (np.max(lam.real) + 0.3) * np.eye(n)
    if unstable:
        a = a + 0.5 * np.eye(n)
    b = rng.standard_normal((n, 3))
    c = rng.standard_normal((4, n))
    d = 0.1 * rng.standard_normal((4, 3))
    return a, b, c, d


@pytest.mark.parametrize("n", [2, 5, 13, 30, 60])
@pytest.mark.parametrize("unstable", [False, True])
def test_h2_matches_scipy_lyapunov(n: int, unstable: bool) -> None:
    rng = np.random.default_rng(100 + n)
    a, b, c, _ = random_system(rng, n, unstable=unstable)
    sigma = float(np.max(np.linalg.eigvals(a).real)) + 0.7 if unstable else 0.0
    ash = a - sigma * np.eye(n)
    # Reference: controllability Gramian of eq. (9) by scipy's Bartels-Stewart solver.
    p = scipy.linalg.solve_continuous_lyapunov(ash, -b @ b.T)
    ref = np.sqrt(np.trace(c @ p @ c.T))
    assert sigma_h2_norm(a, b, c, sigma=sigma) == pytest.approx(ref, rel=1e-9)
    # And python-control's H2 norm of the shifted system.
    assert sigma_h2_norm(a, b, c, sigma=sigma) == pytest.approx(control.norm(control.ss(ash, b, c, 0), 2), rel=1e-8)


@pytest.mark.parametrize("n", [2, 6, 17, 40, 60])
@pytest.mark.parametrize("unstable", [False, True])
def test_hinf_matches_slycot_ab13dd(n: int, unstable: bool, hinf_path: str) -> None:
    rng = np.random.default_rng(200 + n)
    a, b, c, d = random_system(rng, n, unstable=unstable)
    sigma = float(np.max(np.linalg.eigvals(a).real)) + 0.4 if unstable else 0.0
    # Reference: slycot's ab13dd through python-control's linfnorm, on the shifted system.
    ref, _ = control.linfnorm(control.ss(a - sigma * np.eye(n), b, c, d), tol=1e-12)
    assert sigma_hinf_norm(a, b, c, d, sigma=sigma) == pytest.approx(ref, rel=1e-6)


def test_plain_norms_of_unstable_system_are_infinite(hinf_path: str) -> None:
    a = np.array([[0.5, 1.0], [0.0, -1.0]])
    b, c = np.ones((2, 1)), np.ones((1, 2))
    assert sigma_h2_norm(a, b, c) == np.inf
    assert sigma_hinf_norm(a, b, c) == np.inf
    assert np.isfinite(sigma_h2_norm(a, b, c, sigma=0.6))
    assert np.isfinite(sigma_hinf_norm(a, b, c, sigma=0.6))


def test_h2_with_feedthrough_is_infinite() -> None:
    a, b, c = -np.eye(1), np.ones((1, 1)), np.ones((1, 1))
    assert sigma_h2_norm(a, b, c, np.ones((1, 1))) == np.inf


def test_closed_form_second_order_mode() -> None:
    # G(s) = (s - a) / ((s - a)^2 + b^2) from the 2x2 block [[a, b], [-b, a]], B = e1, C = e1'.
    # H2^2 = (b1^2 a0 + b0^2) / (2 a0 a1) for (b1 s + b0) / (s^2 + a1 s + a0)  (standard result,
    # e.g. Astrom & Murray, Feedback Systems, table of H2 norms of second-order systems).
    a_, b_ = -0.7, 9.0
    sigma = 0.3
    aa = np.array([[a_, b_], [-b_, a_]])
    bb, cc = np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]])
    ae = a_ - sigma
    a1, a0, b1, b0 = -2 * ae, ae**2 + b_**2, 1.0, -ae
    ref = np.sqrt((b1**2 * a0 + b0**2) / (2 * a0 * a1))
    assert sigma_h2_norm(aa, bb, cc, sigma=sigma) == pytest.approx(ref, rel=1e-12)


def test_closed_form_resonance_peak(hinf_path: str) -> None:
    # |G| peak of w^2 / (s^2 + 2 z w s + w^2) is 1 / (2 z sqrt(1 - z^2)) for z < 1/sqrt(2).
    w, z = 12.0, 0.05
    a = np.array([[0.0, 1.0], [-(w**2), -2 * z * w]])
    b, c = np.array([[0.0], [w**2]]), np.array([[1.0, 0.0]])
    assert sigma_hinf_norm(a, b, c) == pytest.approx(1 / (2 * z * np.sqrt(1 - z**2)), rel=1e-9)
    # A real mode c b / (s - lam): peak |c b| / |lam - sigma| at omega = 0.
    assert sigma_hinf_norm(-3.0 * np.eye(1), 2 * np.eye(1), 1.5 * np.eye(1), sigma=0.5) == pytest.approx(3.0 / 3.5)


def test_norms_invariant_under_similarity_and_accept_models(hinf_path: str) -> None:
    rng = np.random.default_rng(7)
    a, b, c, d = random_system(rng, 9)
    t = rng.standard_normal((9, 9)) + 3 * np.eye(9)
    ti = np.linalg.inv(t)
    model = StateSpaceModel(ti @ a @ t, ti @ b, c @ t, d)
    assert sigma_hinf_norm(model, sigma=0.1) == pytest.approx(sigma_hinf_norm(a, b, c, d, sigma=0.1), rel=1e-8)
    assert sigma_h2_norm(model.with_arrays(d=np.zeros_like(d))) == pytest.approx(sigma_h2_norm(a, b, c), rel=1e-9)
    assert sigma_hinf_norm(control.ss(a, b, c, d)) == pytest.approx(sigma_hinf_norm(a, b, c, d), rel=1e-9)


def test_hinf_raises_on_non_convergence(hinf_path: str) -> None:
    rng = np.random.default_rng(3)
    a, b, c, d = random_system(rng, 20)
    with pytest.raises(ConvergenceError, match="did not converge"):
        sigma_hinf_norm(a, b, c, d, max_iter=0, tol=1e-10)


def test_bad_inputs_are_reported() -> None:
    with pytest.raises(InvalidValueError, match="sigma"):
        sigma_h2_norm(-np.eye(2), np.ones((2, 1)), np.ones((1, 2)), sigma=np.nan)
    with pytest.raises(ValueError, match="shape"):
        sigma_h2_norm(-np.eye(2), np.ones((3, 1)), np.ones((1, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        sigma_hinf_norm(np.array([[np.inf]]), np.ones((1, 1)), np.ones((1, 1)))


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_batched_modal_distances_match_python_control_loop(metric: str) -> None:
    rng = np.random.default_rng(11)
    a1, b1, c1, _ = random_system(rng, 8, unstable=True)
    a2 = a1 + 0.05 * rng.standard_normal((8, 8))
    m1 = modal_form(StateSpaceModel(a1, b1, c1))
    m2 = modal_form(StateSpaceModel(a2, b1, c1))
    sigma = max(float(np.max(m.eigenvalues.real)) for m in (m1, m2)) + 0.5
    _assert_pair_distances(modal_distances(m1, m2, metric=metric, sigma=sigma), m1, m2, metric, sigma)


def _assert_pair_distances(dist: np.ndarray, m1, m2, metric: str, sigma: float, inputs: str = "control") -> None:
    """Every entry of ``dist`` against python-control's norm of the shifted error system (``inputs`` to y)."""
    def drive(mm):
        m = mm.model
        return {"control": m.b, "disturbance": m.e, "all": np.hstack([m.b, m.e])}[inputs]

    for j in range(m1.n_modes):
        for k in range(m2.n_modes):
            if m1.block_sizes[j] != m2.block_sizes[k]:
                assert dist[j, k] == np.inf
                continue
            sj, sk = m1.block(j), m2.block(k)
            # Error system G_j - G_k of eq. (12), shifted: built and measured by python-control.
            aerr = scipy.linalg.block_diag(m1.model.a[sj, sj], m2.model.a[sk, sk]) - sigma * np.eye(
                m1.block_sizes[j] + m2.block_sizes[k])
            berr = np.vstack([drive(m1)[sj], drive(m2)[sk]])
            cerr = np.hstack([m1.model.c[:, sj], -m2.model.c[:, sk]])
            sys = control.ss(aerr, berr, cerr, 0)
            ref = control.norm(sys, 2) if metric == "h2" else control.linfnorm(sys, tol=1e-12)[0]
            assert dist[j, k] == pytest.approx(ref, rel=1e-6 if metric == "hinf" else 1e-9)


@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_modal_distances_with_more_inputs_and_outputs_than_error_terms_and_the_default_shift(metric: str) -> None:
    # Six inputs and six outputs: more than the four pole terms of a pair's error system, so the Hinf
    # path reduces both sides by QR (the same singular values); a stable pair, so the default sigma = 0.
    rng = np.random.default_rng(21)
    n = 6
    a1 = rng.standard_normal((n, n)) / np.sqrt(n)
    a1 -= (np.max(np.linalg.eigvals(a1).real) + 0.4) * np.eye(n)
    b, c = rng.standard_normal((n, 6)), rng.standard_normal((6, n))
    m1 = modal_form(StateSpaceModel(a1, b, c))
    m2 = modal_form(StateSpaceModel(a1 + 0.05 * rng.standard_normal((n, n)), b, c))
    _assert_pair_distances(modal_distances(m1, m2, metric=metric), m1, m2, metric, 0.0)  # type: ignore[arg-type]


def test_h2_controllability_form_empty_and_one_state_systems() -> None:
    # Fewer outputs than inputs: the controllability Gramian of eq. (9) is used; reference the
    # observability Gramian by scipy (the dual form) and python-control.
    rng = np.random.default_rng(8)
    n = 7
    a = rng.standard_normal((n, n)) / np.sqrt(n)
    a -= (np.max(np.linalg.eigvals(a).real) - 0.2) * np.eye(n)  # one eigenvalue at +0.2: unstable
    b, c = rng.standard_normal((n, 4)), rng.standard_normal((2, n))
    sigma = 0.9
    ash = a - sigma * np.eye(n)
    q = scipy.linalg.solve_continuous_lyapunov(ash.T, -c.T @ c)
    assert sigma_h2_norm(a, b, c, sigma=sigma) == pytest.approx(np.sqrt(np.trace(b.T @ q @ b)), rel=1e-9)
    assert sigma_h2_norm(a, b, c, sigma=sigma) == pytest.approx(control.norm(control.ss(ash, b, c, 0), 2), rel=1e-8)
    # No state, no input or no output: G = 0.
    assert sigma_h2_norm(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((3, 0))) == 0.0
    assert sigma_h2_norm(-np.eye(2), np.zeros((2, 0)), np.ones((3, 2))) == 0.0
    assert sigma_h2_norm(np.eye(2), np.zeros((2, 0)), np.ones((3, 2))) == 0.0  # unstable, but G = 0
    assert sigma_h2_norm(-np.eye(2), np.ones((2, 2)), np.zeros((0, 2))) == 0.0
    # One state, closed form: ||b c / (s + 2)||_2 = |b c| / sqrt(2 * 2).
    assert sigma_h2_norm([[-2.0]], [[3.0]], [[1.0]]) == pytest.approx(1.5, rel=1e-14)
    # A - sigma I with an eigenvalue exactly on the axis (1 - 1 = 0): not Hurwitz, the norm is inf.
    assert sigma_h2_norm([[1.0]], [[1.0]], [[1.0]], sigma=1.0) == np.inf


def test_pole_residue_h2_is_infinite_unless_every_pole_lies_left_of_the_shift() -> None:
    # G(s) = 1 / (s - p): ||G(s + sigma)||_2 = 1 / sqrt(2 (sigma - p)) for p < sigma (closed form).
    one = np.ones((1, 1, 1), dtype=complex)
    assert norms.pole_residue_h2(np.array([-1.5 + 0j]), one[0], one[0], sigma=0.5) == pytest.approx(0.5, rel=1e-14)
    for p in (0.5, 0.7):  # on the shifted axis, and right of it
        assert norms.pole_residue_h2(np.array([p + 0j]), one[0], one[0], sigma=0.5) == np.inf


def test_modal_distances_name_the_model_whose_mode_reaches_the_shift() -> None:
    # Modes -1 +- 2j and 0.5 +- 3j (exact in modal form): sigma = 0.5 equals the top real part.
    a = np.array([[0.5, 3.0, 0, 0], [-3.0, 0.5, 0, 0], [0, 0, -1.0, 2.0], [0, 0, -2.0, -1.0]])
    rng = np.random.default_rng(2)
    b, c = rng.standard_normal((4, 2)), rng.standard_normal((3, 4))
    unstable = modal_form(StateSpaceModel(a, b, c))
    stable = modal_form(StateSpaceModel(a - np.eye(4), b, c))
    message = (r"^{}: largest modal real part 0\.5 is not below sigma = 0\.5; "
               r"the sigma-shifted norm is not defined$")
    with pytest.raises(InvalidValueError, match=message.format("first model")):
        modal_distances(unstable, stable, sigma=0.5)
    with pytest.raises(InvalidValueError, match=message.format("second model")):
        modal_distances(stable, unstable, sigma=0.5)
    assert np.all(np.isfinite(modal_distances(stable, unstable, sigma=0.5 + 1e-9)))
    with pytest.raises(InvalidValueError, match=r"^metric='h3'; expected 'h2' or 'hinf'$"):
        modal_distances(stable, stable, metric="h3")  # type: ignore[arg-type]
    with pytest.raises(InvalidValueError, match=r"^inputs='both'; expected 'control', 'disturbance' or 'all'$"):
        modal_distances(stable, stable, inputs="both")  # type: ignore[arg-type]
    p, g, bv = stable.eigenvalues, *norms.modal_block_vectors(stable)[::-1]
    sizes = np.asarray(stable.block_sizes)
    with pytest.raises(InvalidValueError, match=r"^metric='h3'; expected 'h2' or 'hinf'$"):
        norms.mode_distance_matrix(p, g, bv, sizes, p, g, bv, sizes, metric="h3", sigma=0.0,  # type: ignore[arg-type]
                                   tol=1e-10)


def test_modal_distances_reject_too_small_sigma() -> None:
    rng = np.random.default_rng(5)
    a, b, c, _ = random_system(rng, 6, unstable=True)
    m = modal_form(StateSpaceModel(a, b, c))
    with pytest.raises(InvalidValueError, match="not below sigma"):
        modal_distances(m, m, sigma=0.0)


# ---------------------------------------------------------------------------
# The fast paths of sigma_hinf_norm (square-reduced Hamiltonian eigensolver, modal frequency
# response, local peak search) against independent references.
# ---------------------------------------------------------------------------

def _linfnorm(a, b, c, d, sigma: float = 0.0) -> float:
    return float(control.linfnorm(control.ss(a - sigma * np.eye(a.shape[0]), b, c, d), tol=1e-12)[0])


def _modal_system(rng: np.random.Generator, k: int, ny: int, nu: int, zeta: tuple[float, float]):
    """Lightly damped modes in a random basis: sharp resonance peaks."""
    wn = np.sort(rng.uniform(0.5, 80.0, k))
    z = rng.uniform(*zeta, k)
    blocks = [np.array([[-zi * wi, wi * np.sqrt(1 - zi**2)], [-wi * np.sqrt(1 - zi**2), -zi * wi]])
              for wi, zi in zip(wn, z, strict=True)]
    t = rng.standard_normal((2 * k, 2 * k)) + 3 * np.eye(2 * k)
    a = np.linalg.solve(t, scipy.linalg.block_diag(*blocks) @ t)
    return a, rng.standard_normal((2 * k, nu)), rng.standard_normal((ny, 2 * k)), np.zeros((ny, nu))


@pytest.mark.parametrize("n", [16, 25, 40, 64, 80])
@pytest.mark.parametrize("gamma_factor", [1.0 + 2e-10, 0.999, 0.5, 3.0])
def test_square_reduced_eigenvalues_match_dense(n: int, gamma_factor: float) -> None:
    from lpv_model_server.norms import _square_reduced_eigenvalues

    rng = np.random.default_rng(300 + n)
    a, b, c, _ = random_system(rng, n)
    g = gamma_factor * _linfnorm(a, b, c, np.zeros((c.shape[0], b.shape[1])))
    h = np.block([[a, b @ b.T / g], [-c.T @ c / g, -a.T]])
    res = _square_reduced_eigenvalues(h)
    assert res is not None
    mu, _ = res
    lam2 = scipy.linalg.eigvals(h) ** 2
    scale = float(np.max(np.abs(lam2)))
    # Each mu is a squared eigenvalue of H (the pairs +-lambda give it once) ...
    for m_ in mu:
        assert float(np.min(np.abs(lam2 - m_))) <= 1e-9 * scale
    # ... and every squared eigenvalue is among them.
    for l2 in lam2:
        assert float(np.min(np.abs(mu - l2))) <= 1e-9 * scale


@pytest.mark.parametrize("n", [2, 9, 16, 30, 60])
def test_axis_frequencies_of_hamiltonian_are_the_level_crossings(n: int) -> None:
    from lpv_model_server.norms import _hamiltonian_axis_frequencies

    rng = np.random.default_rng(400 + n)
    a, b, c, _ = random_system(rng, n)
    g = 0.8 * _linfnorm(a, b, c, np.zeros((c.shape[0], b.shape[1])))
    h = np.block([[a, b @ b.T / g], [-c.T @ c / g, -a.T]])
    w = _hamiltonian_axis_frequencies(h)
    assert w.size > 0
    for wk in np.unique(np.round(w, 10)):
        # At each frequency some singular value of G(j w) equals the level g.
        sv = np.linalg.svd(c @ np.linalg.solve(1j * wk * np.eye(n) - a, b), compute_uv=False)
        assert float(np.min(np.abs(sv - g))) <= 1e-7 * g
    assert _hamiltonian_axis_frequencies(h * 0 + np.block([[a, b @ b.T / (3 * g)],
                                                           [-c.T @ c / (3 * g), -a.T]])).size == 0


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shape", [(22, 3), (3, 22), (1, 1), (2, 5)])
def test_hinf_of_lightly_damped_modes_matches_ab13dd(seed: int, shape: tuple[int, int], hinf_path: str) -> None:
    rng = np.random.default_rng(500 + seed)
    ny, nu = shape
    a, b, c, d = _modal_system(rng, 6 + 5 * seed, ny, nu, (1e-3, 0.05))
    if seed % 2:
        d = 0.3 * rng.standard_normal((ny, nu))
    assert sigma_hinf_norm(a, b, c, d) == pytest.approx(_linfnorm(a, b, c, d), rel=1e-9)


def test_hinf_large_lightly_damped_matches_ab13dd(hinf_path: str) -> None:
    # n = 120: the single-frequency evaluations use the modal form with iterative refinement.
    rng = np.random.default_rng(520)
    a, b, c, d = _modal_system(rng, 60, 6, 3, (1e-3, 0.05))
    assert sigma_hinf_norm(a, b, c, d) == pytest.approx(_linfnorm(a, b, c, d), rel=1e-9)


def test_hinf_bench_shapes_match_ab13dd(hinf_path: str) -> None:
    # The benchmark's systems (bench/bench_hinf.py: 40 and 200 states; 100 here to keep ab13dd quick),
    # 3 inputs, 22 outputs, sigma = 0.2.
    for n in (40, 100):
        rng = np.random.default_rng(n)
        a = rng.standard_normal((n, n)) / np.sqrt(n)
        a -= (np.max(np.linalg.eigvals(a).real) + 0.05) * np.eye(n)
        b, c, d = rng.standard_normal((n, 3)), rng.standard_normal((22, n)), 0.01 * rng.standard_normal((22, 3))
        ref = control.linfnorm(control.ss(a - 0.2 * np.eye(n), b, c, d), tol=1e-10)[0]
        assert sigma_hinf_norm(a, b, c, d, sigma=0.2) == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("tol", [1e-3, 1e-6, 1e-10])
def test_hinf_tolerance_semantics(tol: float, hinf_path: str) -> None:
    # h <= ||G||_inf <= (1 + 2 tol) h.  Reference: ab13dd's value or, when larger, a 1-D
    # maximisation of sigma_max(G(j w)) (dense solves) around its peak frequency (ab13dd's own
    # value can be ~1e-10 low on these sharp peaks).
    import scipy.optimize

    for seed in range(5):
        rng = np.random.default_rng(600 + seed)
        a, b, c, d = _modal_system(rng, 12, 4, 2, (0.005, 0.2))
        n = a.shape[0]
        ref, fpeak = control.linfnorm(control.ss(a, b, c, d), tol=1e-12)

        def neg_sv(w: float, a=a, b=b, c=c, d=d, n=n) -> float:
            return -float(np.linalg.svd(c @ np.linalg.solve(1j * w * np.eye(n) - a, b) + d, compute_uv=False)[0])

        grid = fpeak * (1 + np.linspace(-1e-3, 1e-3, 2001))
        w0 = grid[int(np.argmin([neg_sv(w) for w in grid]))]
        opt = scipy.optimize.minimize_scalar(neg_sv, bounds=(w0 - 1e-6 * fpeak, w0 + 1e-6 * fpeak),
                                             method="bounded", options={"xatol": 1e-13 * fpeak})
        true = max(float(ref), -float(opt.fun))
        h = sigma_hinf_norm(a, b, c, d, tol=tol)
        # (1e-10: the rounding level of sigma_max(G(j w)) itself at these peaks, e.g. 3600 at damping 0.005)
        assert h <= true * (1 + 1e-10)
        assert true <= (1 + 2 * tol) * h * (1 + 1e-10)


def test_hinf_with_repeated_eigenvalues_and_defective_a(hinf_path: str) -> None:
    # A = -I (n = 20): every Krylov space of H^2 closes early (restarts / dense fallback);
    # G(s) = C B / (s + 1), so the norm is ||C B||_2 at omega = 0.
    rng = np.random.default_rng(8)
    n = 20
    b, c = rng.standard_normal((n, 3)), rng.standard_normal((4, n))
    ref = float(np.linalg.svd(c @ b, compute_uv=False)[0])
    assert sigma_hinf_norm(-np.eye(n), b, c) == pytest.approx(ref, rel=1e-10)
    # A Jordan block (defective: no eigenvector basis, so no modal frequency response).
    a = -0.7 * np.eye(n) + np.diag(np.ones(n - 1), 1)
    assert sigma_hinf_norm(a, b, c) == pytest.approx(_linfnorm(a, b, c, np.zeros((4, 3))), rel=1e-8)


def test_hinf_with_peak_at_infinite_frequency(hinf_path: str) -> None:
    # A dominant feed-through: sup over omega approached as omega -> inf (||D||).
    rng = np.random.default_rng(9)
    n = 18
    a, b, c, _ = random_system(rng, n)
    d = 50.0 * rng.standard_normal((4, 3))
    val = sigma_hinf_norm(a, b, c, d)
    assert val == pytest.approx(_linfnorm(a, b, c, d), rel=1e-8)
    assert val >= np.linalg.svd(d, compute_uv=False)[0]


def test_hinf_badly_scaled_states(hinf_path: str) -> None:
    # A diagonal state scaling over 8 decades changes nothing but the conditioning.
    rng = np.random.default_rng(10)
    n = 24
    a, b, c, d = random_system(rng, n)
    s = np.logspace(-4, 4, n)
    a_s, b_s, c_s = a * s[None, :] / s[:, None], b / s[:, None], c * s[None, :]
    ref = _linfnorm(a, b, c, d)
    assert sigma_hinf_norm(a_s, b_s, c_s, d) == pytest.approx(ref, rel=1e-8)


def test_pole_residue_hinf_closed_form_zero_system_exact_tolerance_and_non_convergence() -> None:
    # G(s) = 1 / (s^2 + 2 zeta w s + w^2) as the terms r / (s - p) + conj(r) / (s - conj(p)),
    # r = 1 / (p - conj(p)); its peak is 1 / (2 zeta w^2 sqrt(1 - zeta^2)) (closed form, zeta < 1/sqrt 2).
    # The second system of the batch has zero residues: its norm is exactly 0.
    zeta, w = 0.05, 4.0
    p = -zeta * w + 1j * w * np.sqrt(1 - zeta**2)
    r = 1.0 / (p - np.conj(p))
    poles = np.array([[p, np.conj(p)], [p, np.conj(p)]])
    gammas = np.array([[[r], [np.conj(r)]], [[0.0], [0.0]]], dtype=complex)
    betas = np.ones((2, 2, 1), dtype=complex)
    peak = 1.0 / (2 * zeta * w**2 * np.sqrt(1 - zeta**2))
    out = norms.pole_residue_hinf(poles, gammas, betas, sigma=0.0)  # default tol 1e-10
    assert out[0] == pytest.approx(peak, rel=3e-10) and out[0] <= peak * (1 + 1e-13) and out[1] == 0.0
    # A tolerance of 0 (or below rounding) still terminates: the iteration stops when the bound
    # cannot improve, although rounding leaves eigenvalues of H(gamma) on the axis.
    for tol in (0.0, 1e-16):
        assert norms.pole_residue_hinf(poles, gammas, betas, sigma=0.0, tol=tol)[0] == pytest.approx(peak, rel=1e-12)
    with pytest.raises(ConvergenceError, match=r"^Hinf iteration \(Bruinsma-Steinbuch\) did not converge for 1 "
                                               r"system\(s\) in 0 iterations at tol=1e-10$"):
        norms.pole_residue_hinf(poles, gammas, betas, sigma=0.0, max_iter=0)


def test_pole_residue_hinf_of_batches_with_unstable_and_zero_systems() -> None:
    # Per system: inf when a pole lies at or right of sigma, 0 for zero residues, the closed form
    # 1 / |Re p| of one real pole p < 0 (G = 1 / (s - p), peak at w = 0) otherwise; 3 systems of 2 terms.
    poles = np.array([[-2.0, -3.0], [0.5, -1.0], [-1.0, -4.0]], dtype=complex)
    gammas = np.array([[[1.0], [0.0]], [[1.0], [1.0]], [[0.0], [0.0]]], dtype=complex)
    betas = np.ones((3, 2, 1), dtype=complex)
    out = norms.pole_residue_hinf(poles, gammas, betas, sigma=0.5)
    assert out[0] == pytest.approx(1.0 / 2.5, rel=1e-9) and out[1] == np.inf and out[2] == 0.0
    # Nothing to iterate on: every system unstable, or every one zero.
    assert norms.pole_residue_hinf(poles, gammas, betas, sigma=-2.0).tolist() == [np.inf] * 3
    assert norms.pole_residue_hinf(poles[2:], gammas[2:], betas[2:], sigma=0.0).tolist() == [0.0]


def test_modal_poles_residues_of_a_block_range_reproduce_its_transfer_functions() -> None:
    # Blocks 1..2 of a modal model: terms (lambda, conj lambda) per mode, owned by that mode, whose sum
    # gamma beta / (s - p) is C_j (s I - A_j)^-1 B_j of those blocks (the resolvent, by numpy), at s = 0.3 + 2j.
    rng = np.random.default_rng(4)
    a, b, c, _ = random_system(rng, 7)
    mm = modal_form(StateSpaceModel(a, b, c))
    poles, gammas, betas, owner = norms.modal_poles_residues(mm, blocks=slice(1, 3))
    lam = mm.eigenvalues[1:3]
    np.testing.assert_array_equal(poles, np.stack([lam, lam.conj()], axis=1).reshape(-1))
    np.testing.assert_array_equal(owner, [1, 1, 2, 2])
    s = 0.3 + 2.0j
    idx = np.r_[mm.block(1), mm.block(2)]
    m = mm.model
    ref = m.c[:, idx] @ np.linalg.solve(s * np.eye(idx.size) - m.a[np.ix_(idx, idx)], m.b[idx])
    got = np.einsum("tr,t,tk->rk", gammas, 1.0 / (s - poles), betas)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())


def test_imaginary_axis_test_is_relative_to_the_eigenvalue_plus_a_slack_of_the_hamiltonian_norm() -> None:
    # An eigenvalue counts as imaginary when |Re| <= 1e-7 |lambda| + 1e-12 ||H||_F (per matrix of the
    # batch); diagonal matrices, so the eigenvalues are the entries.
    batch = np.array([np.diag([5e-7 + 10j, 1e-3 + 10j]),  # 5e-7 <= 1e-6 + 1e-11: on; 1e-3 is off
                      np.diag([0.0, 1j]),                  # 0 <= 0 + 1e-12: on (frequency 0)
                      np.diag([1e-7, 1e6j])])              # 1e-7 <= 1e-14 + 1e-6: on (the slack)
    got = norms._imag_axis_frequencies(batch)
    np.testing.assert_array_equal(got, [[10.0, np.nan], [0.0, 1.0], [0.0, 1e6]])


@pytest.mark.parametrize("inputs", ["disturbance", "all"])
def test_modal_distances_of_the_disturbance_input_and_of_all_inputs(inputs: str) -> None:
    # Two control inputs and three disturbance inputs: G_j from E or from [B E] (eq. 12 with that input).
    rng = np.random.default_rng(13)
    a, b, c, _ = random_system(rng, 6)
    e = rng.standard_normal((6, 3))
    m1 = modal_form(StateSpaceModel(a, b[:, :2], c, None, e))
    m2 = modal_form(StateSpaceModel(a + 0.05 * rng.standard_normal((6, 6)), b[:, :2], c, None, e))
    for metric in ("h2", "hinf"):
        dist = modal_distances(m1, m2, metric=metric, inputs=inputs)  # type: ignore[arg-type]
        _assert_pair_distances(dist, m1, m2, metric, 0.0, inputs)


@pytest.mark.parametrize("size", [1, 2, 3, 4])
@pytest.mark.parametrize("count", [5, 30])
def test_sqrt_lambda_max_matches_lapack(size: int, count: int) -> None:
    # Closed forms (sizes 1, 2, and 3 for more than 24 matrices: the trigonometric cubic) against the
    # largest eigenvalue by LAPACK's Hermitian solver; random complex Gram matrices G^H G.
    rng = np.random.default_rng(size * 100 + count)
    g = rng.standard_normal((count, 5, size)) + 1j * rng.standard_normal((count, 5, size))
    gram = np.conj(np.swapaxes(g, -1, -2)) @ g
    ref = np.sqrt(np.linalg.eigvalsh(gram)[:, -1])
    np.testing.assert_allclose(norms._sqrt_lambda_max(gram), ref, rtol=1e-12)
    # Small entries (the cubic's p below 1) and multiples of the identity (p = 0: one triple eigenvalue).
    np.testing.assert_allclose(norms._sqrt_lambda_max(1e-6 * gram), 1e-3 * ref, rtol=1e-12)
    scalar = np.arange(1.0, count + 1)[:, None, None] * np.eye(size)
    np.testing.assert_allclose(norms._sqrt_lambda_max(scalar), np.sqrt(np.arange(1.0, count + 1)), rtol=1e-14)


def test_hamiltonian_with_feedthrough_has_its_axis_eigenvalues_at_the_level_crossings() -> None:
    # Boyd, Balakrishnan & Kabamba (1989): j w is an eigenvalue of H(g) iff g is a singular value of
    # G(j w) = C (j w I - A)^-1 B + D (for g not a singular value of D).  Checked with numpy's dense
    # eigenvalues and SVD, D != 0, at a level between ||D|| and the peak (python-control's linfnorm).
    rng = np.random.default_rng(77)
    n = 8
    a, b, c, d = random_system(rng, n)
    peak = _linfnorm(a, b, c, d)
    dnorm = float(np.linalg.norm(d, 2))
    g = dnorm + 0.7 * (peak - dnorm)
    h = norms._FrequencyResponse(a, b, c, d).hamiltonian(g, np.empty((2 * n, 2 * n)))
    ev = np.linalg.eigvals(h)
    w = np.abs(ev[np.abs(ev.real) <= 1e-8 * np.abs(ev)].imag)
    assert w.size >= 2
    for wk in w:
        sv = np.linalg.svd(c @ np.linalg.solve(1j * wk * np.eye(n) - a, b) + d, compute_uv=False)
        assert float(np.min(np.abs(sv - g))) <= 1e-7 * g


@pytest.mark.parametrize(("n", "k"), [(9, 3), (100, 30)])
def test_modal_frequency_response_applies_v_inverse_and_v_to_complex_vectors(n: int, k: int) -> None:
    # V holds LAPACK's right eigenvectors (a complex pair stored as the columns Re v, Im v); V^-1 r for
    # a complex r (the residuals of the iterative refinement) against numpy's LU solve with V itself.
    # (100, 30): r's 30 columns (as many inputs) make _product split V^-1 r into row blocks of a real
    # output, so the real and imaginary parts must go through it separately.
    rng = np.random.default_rng(5)
    a, b, c, d = random_system(rng, n)
    fr = norms._FrequencyResponse(a, b, c, d)
    assert fr.modal and fr.pos.size > 0
    assert (norms._GEMM_ONE_THREAD // (n * k) < n) is (n == 100)
    v = fr.vr.astype(complex)
    v[:, fr.pos] = fr.vr[:, fr.pos] + 1j * fr.vr[:, fr.pos + 1]
    v[:, fr.pos + 1] = np.conj(v[:, fr.pos])
    r = rng.standard_normal((n, k)) + 1j * rng.standard_normal((n, k))
    np.testing.assert_allclose(fr._v_inverse(r), np.linalg.solve(v, r), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(fr._v_times(r), v @ r, rtol=1e-12, atol=1e-12)


def test_frequency_response_fast_values_on_the_modal_and_the_dense_path() -> None:
    # sigma_max(C (j w I - A)^-1 B + D) by numpy (solve and SVD) at none, one and several frequencies,
    # for a diagonalisable A (modal path) and a Jordan block (defective: batched dense solves).
    rng = np.random.default_rng(6)
    a, b, c, d = random_system(rng, 5)
    jordan = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    cases = [(a, b, c, d, True), (jordan, b[:3], c[:, :3], d, False)]
    for am, bm, cm, dm, modal in cases:
        fr = norms._FrequencyResponse(am, bm, cm, dm)
        assert fr.modal is modal
        assert fr.fast(np.zeros(0)).shape == (0,)
        for omega in (np.array([0.7]), np.array([0.0, 0.5, 2.0, 9.0])):
            ref = [np.linalg.svd(cm @ np.linalg.solve(1j * w * np.eye(am.shape[0]) - am, bm) + dm,
                                 compute_uv=False)[0] for w in omega]
            np.testing.assert_allclose(fr.fast(omega), ref, rtol=1e-9)


def test_hinf_is_infinite_with_an_eigenvalue_exactly_on_the_shifted_axis(hinf_path: str) -> None:
    # A - sigma I = [[0]]: not Hurwitz (an integrator), so the shifted Hinf norm is inf (eq. 10).
    assert sigma_hinf_norm([[1.0]], [[1.0]], [[1.0]], sigma=1.0) == np.inf


def test_sqrt_lambda_max_of_repeated_eigenvalues_stays_finite() -> None:
    # Unitary rotations of diag(2, 1, 1) and diag(2, 2, 1) (30 of each: the cubic's branch): the cubic's
    # r is exactly 1 or -1, which rounding pushes past +-1 in about half of them; the clip keeps arccos
    # defined.  Largest eigenvalue 2; for a double top eigenvalue the accuracy is about sqrt(eps).
    rng = np.random.default_rng(3)
    for diag in ([2.0, 1.0, 1.0], [2.0, 2.0, 1.0]):
        q, _ = np.linalg.qr(rng.standard_normal((30, 3, 3)) + 1j * rng.standard_normal((30, 3, 3)))
        gram = q @ np.diag(diag) @ np.conj(np.swapaxes(q, -1, -2))
        np.testing.assert_allclose(norms._sqrt_lambda_max(gram), np.sqrt(2.0), rtol=1e-8)


@pytest.mark.parametrize("defective", [False, True])
def test_exact_response_of_a_large_triangular_system_matches_back_substitution(defective: bool) -> None:
    # n = 100 (>= _MODAL_EXACT_MIN_N: exact() uses the modal form with iterative refinement when A has an
    # eigenvector basis).  A upper triangular (a Schur form) with non-normal coupling: its eigenvector
    # basis has a condition number of about 1e6, below the modal threshold (1e8), so the first modal solve
    # is off by about 1e-10 and only the refinement makes exact() as accurate as a backward-stable solve.
    # With pairs of equal eigenvalues (defective, no eigenvector basis) the LU path serves.  B's last row is
    # zero: the last state's mode is not driven (its modal input V^-1 B is exactly 0).
    # Reference: scipy's back substitution with the triangular j w I - A (componentwise backward stable,
    # Higham, Accuracy and Stability of Numerical Algorithms, 2nd ed., 2002, ch. 8), then numpy's SVD.
    rng = np.random.default_rng(2)
    n = 100
    lam = -np.linspace(0.5, 5.0, n)
    if defective:
        lam = np.repeat(lam[::2], 2)
    a = np.diag(lam) + 0.2 * np.triu(rng.standard_normal((n, n)), 1)
    b, c = rng.standard_normal((n, 3)), rng.standard_normal((4, n))
    b[-1] = 0.0
    d = np.zeros((4, 3))
    fr = norms._FrequencyResponse(a, b, c, d)
    assert n >= norms._MODAL_EXACT_MIN_N and fr.modal is not defective
    for w in (0.0, 1.0, 3.0):
        x = scipy.linalg.solve_triangular(1j * w * np.eye(n) - a, b.astype(complex))
        ref = np.linalg.svd(c @ x + d, compute_uv=False)[0]
        assert fr.exact(w) == pytest.approx(ref, rel=1e-14)
