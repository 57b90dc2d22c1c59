"""Sigma-shifted H2 and Hinf norms, eq. (7)-(11), and batched modal distances, eq. (12).

``||G||_{sigma-2} = ||G(s + sigma)||_2`` and ``||G||_{sigma-inf} = ||G(s + sigma)||_inf``
with ``G(s + sigma) = C((s + sigma) I - A)^{-1} B + D``: the plain norms of the
system with ``A - sigma I``.

Edge cases (decided once, as MATLAB's ``norm`` does): the H2 norm is ``inf``
when ``D != 0`` or when ``A - sigma I`` is not Hurwitz; the Hinf norm is
``inf`` when ``A - sigma I`` is not Hurwitz (an unstable system is not in
Hinf; choose ``sigma`` above the largest real part to measure it).

The Hinf norm is computed by the quadratically convergent Hamiltonian method
of Bruinsma & Steinbuch, "A fast algorithm to compute the Hinf-norm of a
transfer function matrix", Systems & Control Letters 14 (1990) 287-293,
using the Hamiltonian of Boyd, Balakrishnan & Kabamba, Math. Control Signals
Systems 2 (1989) 207-219.  Our lower bound starts from a cheap pole-residue
frequency search, so that usually one Hamiltonian eigenvalue problem certifies
the result; the iteration raises :class:`ConvergenceError` when it does not
converge within ``max_iter`` steps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.optimize
from numpy.typing import ArrayLike, NDArray

from .errors import ConvergenceError, InvalidValueError
from .modal import ModalModel, block_to_complex
from .model import StateSpaceModel, as_matrix

__all__ = [
    "Metric",
    "modal_distances",
    "modal_poles_residues",
    "pole_residue_h2",
    "pole_residue_hinf",
    "sigma_h2_norm",
    "sigma_hinf_norm",
]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]
Metric = Literal["h2", "hinf"]

#: Relative real-part threshold below which a Hamiltonian eigenvalue counts as imaginary.
_AXIS_TOL = 1e-7


def _system(a: Any, b: Any, c: Any, d: Any) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Accept (A, B, C, D) arrays, a StateSpaceModel (u -> y) or a control.StateSpace."""
    if isinstance(a, StateSpaceModel):
        if b is not None or c is not None or d is not None:
            raise InvalidValueError("give either a model or matrices A, B, C[, D], not both")
        return a.a, a.b, a.c, a.d
    if hasattr(a, "A") and hasattr(a, "B") and hasattr(a, "C"):
        if getattr(a, "dt", 0) not in (0, None):
            raise InvalidValueError(f"system is discrete-time (dt={a.dt}); the norms here are continuous-time")
        return _system(np.asarray(a.A), np.asarray(a.B), np.asarray(a.C), np.asarray(a.D))
    if b is None or c is None:
        raise InvalidValueError("matrices B and C are required with A")
    am = as_matrix(a, "A", (None, None))
    n = am.shape[0]
    if am.shape[1] != n:
        raise InvalidValueError(f"matrix A has shape {am.shape} but should be square")
    bm = as_matrix(b, "B", (n, None))
    cm = as_matrix(c, "C", (None, n))
    dm = as_matrix(np.zeros((cm.shape[0], bm.shape[1])) if d is None else d, "D", (cm.shape[0], bm.shape[1]))
    return am, bm, cm, dm


def _sigma(sigma: float) -> float:
    s = float(sigma)
    if not np.isfinite(s):
        raise InvalidValueError(f"sigma = {sigma} is not finite")
    return s


def sigma_h2_norm(a: ArrayLike | StateSpaceModel | Any, b: ArrayLike | None = None, c: ArrayLike | None = None,
                  d: ArrayLike | None = None, *, sigma: float = 0.0) -> float:
    """Sigma-shifted H2 norm ``||G(s + sigma)||_2``, eq. (8)-(9).

    Parameters
    ----------
    a : array_like (n, n), StateSpaceModel or control.StateSpace
        State matrix, or a whole model (its control input ``u`` to ``y``).
    b, c, d : array_like, optional
        ``B (n, nu)``, ``C (ny, n)``, ``D (ny, nu)`` when ``a`` is a matrix.
    sigma : float, keyword-only
        Shift of the imaginary axis (rad/s), eq. (7).

    Returns
    -------
    float
        ``sqrt(trace(B' Q B))`` with ``(A - sigma I)' Q + Q (A - sigma I) + C' C = 0``
        (the observability Gramian; the controllability form of eq. (9) is used
        when ``ny < nu``); ``inf`` if ``D != 0`` or ``A - sigma I`` is not Hurwitz.
    """
    am, bm, cm, dm = _system(a, b, c, d)
    s = _sigma(sigma)
    n = am.shape[0]
    if np.any(dm != 0):
        return float("inf")
    if n == 0 or bm.size == 0 or cm.size == 0:
        return 0.0
    ash = am - s * np.eye(n)
    if np.max(np.linalg.eigvals(ash).real) >= 0:
        return float("inf")
    if cm.shape[0] < bm.shape[1]:
        p = scipy.linalg.solve_continuous_lyapunov(ash, -bm @ bm.T)
        val = float(np.trace(cm @ p @ cm.T))
    else:
        q = scipy.linalg.solve_continuous_lyapunov(ash.T, -cm.T @ cm)
        val = float(np.trace(bm.T @ q @ bm))
    return float(np.sqrt(max(val, 0.0)))


# ---------------------------------------------------------------------------
# Pole-residue representation: G(s) = sum_t gamma_t beta_t / (s - p_t) (+ D)
# ---------------------------------------------------------------------------

def modal_poles_residues(mm: ModalModel, *, inputs: Literal["control", "disturbance", "all"] = "control",
                         blocks: slice | None = None) -> tuple[ComplexArray, ComplexArray, ComplexArray,
                                                               NDArray[np.intp]]:
    """Pole-residue terms of the aeroelastic blocks of a modal model.

    Each mode contributes two terms ``(lambda, gamma, beta)`` and their conjugates
    (a real mode uses its ``1/sqrt 2``-scaled vectors twice), so that
    ``G_j(s) = sum_terms gamma beta / (s - p)`` exactly (see :func:`.block_to_complex`).

    Returns
    -------
    poles : (2m,) complex
    gammas : (2m, ny) complex
    betas : (2m, k) complex
    owner : (2m,) int
        Mode index of each term.
    """
    model = mm.model
    bsel = {"control": model.b, "disturbance": model.e, "all": np.hstack([model.b, model.e])}[inputs]
    js = range(mm.n_modes)[blocks] if blocks is not None else range(mm.n_modes)
    poles, gams, bets, own = [], [], [], []
    for j in js:
        s = mm.block(j)
        beta, gamma = block_to_complex(bsel[s], model.c[:, s])
        lam = complex(mm.eigenvalues[j])
        poles += [lam, lam.conjugate()]
        gams += [gamma, gamma.conj()]
        bets += [beta, beta.conj()]
        own += [j, j]
    ny, k = model.n_outputs, bsel.shape[1]
    return (np.array(poles, dtype=complex), np.array(gams, dtype=complex).reshape(-1, ny),
            np.array(bets, dtype=complex).reshape(-1, k), np.array(own, dtype=np.intp))


def _gram_terms(p1: ComplexArray, g1: ComplexArray, b1: ComplexArray,
                p2: ComplexArray, g2: ComplexArray, b2: ComplexArray, sigma: float) -> ComplexArray:
    """Inner products <F_a, G_b> of single-pole terms, shifted by sigma.

    ``<g1 b1/(s-p1), g2 b2/(s-p2)>`` over ``s = sigma + j omega`` equals
    ``-(g1^H g2)(b1^H b2) / (conj(p1) + p2 - 2 sigma)`` (residue theorem).
    Batched over leading axes: ``p (..., T)``, ``g (..., T, ny)``, ``b (..., T, k)``.
    """
    gg = np.einsum("...ti,...ui->...tu", g1.conj(), g2)
    bb = np.einsum("...ti,...ui->...tu", b1.conj(), b2)
    den = p1.conj()[..., :, None] + p2[..., None, :] - 2.0 * sigma
    return np.asarray(-(gg * bb) / den)


def pole_residue_h2(poles: ComplexArray, gammas: ComplexArray, betas: ComplexArray, *, sigma: float) -> float:
    """H2 norm of ``sum_t gamma_t beta_t / (s + sigma - p_t)`` in closed form (all ``Re p < sigma``)."""
    if np.any(poles.real >= sigma):
        return float("inf")
    val = float(np.sum(_gram_terms(poles, gammas, betas, poles, gammas, betas, sigma)).real)
    return float(np.sqrt(max(val, 0.0)))


def _check_shift(eigs: ComplexArray, sigma: float, what: str) -> None:
    if eigs.size and float(np.max(eigs.real)) >= sigma:
        raise InvalidValueError(
            f"{what}: largest modal real part {float(np.max(eigs.real)):.6g} is not below sigma = {sigma:.6g}; "
            "the sigma-shifted norm is not defined")


def modal_distances(first: ModalModel, second: ModalModel, *, metric: Metric = "h2", sigma: float = 0.0,
                    inputs: Literal["control", "disturbance", "all"] = "control",
                    tol: float = 1e-10) -> FloatArray:
    """All mode-to-mode distances of eq. (12) between two modal models at once.

    ``D[j, k] = ||G_j^first - G_k^second||_{sigma-2 or sigma-inf}`` for every
    aeroelastic mode ``j`` of ``first`` and ``k`` of ``second``; the H2 values
    in closed form, the Hinf values by one batched Bruinsma-Steinbuch
    iteration over all pairs of (at most) 4-state error systems.  Pairs of
    blocks of different sizes (a complex pair vs a real mode) get ``inf``.

    Parameters
    ----------
    first, second : ModalModel
    metric : {"h2", "hinf"}, keyword-only
    sigma : float, keyword-only
        Must exceed the largest real part of every mode involved.
    inputs : {"control", "disturbance", "all"}, keyword-only
        Which input matrix forms the modal transfer functions (``B``, ``E`` or both).
    tol : float, keyword-only
        Relative tolerance of the Hinf values.

    Returns
    -------
    ndarray, shape (m1, m2)
    """
    s = _sigma(sigma)
    _check_shift(first.eigenvalues, s, "first model")
    _check_shift(second.eigenvalues, s, "second model")
    p1, g1, b1, o1 = modal_poles_residues(first, inputs=inputs)
    p2, g2, b2, o2 = modal_poles_residues(second, inputs=inputs)
    m1, m2 = first.n_modes, second.n_modes
    sz1 = np.array(first.block_sizes)
    sz2 = np.array(second.block_sizes)
    if metric == "h2":
        k11 = _gram_terms(p1, g1, b1, p1, g1, b1, s)
        k22 = _gram_terms(p2, g2, b2, p2, g2, b2, s)
        k12 = _gram_terms(p1, g1, b1, p2, g2, b2, s)
        s1 = np.zeros((m1, p1.size))
        s1[o1, np.arange(p1.size)] = 1.0
        s2 = np.zeros((m2, p2.size))
        s2[o2, np.arange(p2.size)] = 1.0
        n1 = np.einsum("jt,tu,ju->j", s1, k11.real, s1)
        n2 = np.einsum("kt,tu,ku->k", s2, k22.real, s2)
        cross = s1 @ k12.real @ s2.T
        dist = np.sqrt(np.maximum(n1[:, None] + n2[None, :] - 2.0 * cross, 0.0))
    elif metric == "hinf":
        # Error system of pair (j, k): terms of mode j and the negated terms of mode k.
        t1 = p1.reshape(m1, 2)
        t2 = p2.reshape(m2, 2)
        poles = np.concatenate([np.repeat(t1[:, None, :], m2, 1), np.repeat(t2[None, :, :], m1, 0)], axis=2)
        gam = np.concatenate([np.repeat(g1.reshape(m1, 1, 2, -1), m2, 1),
                              -np.repeat(g2.reshape(1, m2, 2, -1), m1, 0)], axis=2)
        bet = np.concatenate([np.repeat(b1.reshape(m1, 1, 2, -1), m2, 1),
                              np.repeat(b2.reshape(1, m2, 2, -1), m1, 0)], axis=2)
        flat = pole_residue_hinf(poles.reshape(m1 * m2, 4), gam.reshape(m1 * m2, 4, -1),
                                 bet.reshape(m1 * m2, 4, -1), sigma=s, tol=tol)
        dist = flat.reshape(m1, m2)
    else:
        raise InvalidValueError(f"metric={metric!r}; expected 'h2' or 'hinf'")
    dist[sz1[:, None] != sz2[None, :]] = np.inf
    return np.asarray(dist)


# ---------------------------------------------------------------------------
# Hinf: batched Bruinsma-Steinbuch
# ---------------------------------------------------------------------------

def _reduce_terms(gam: ComplexArray, bet: ComplexArray) -> tuple[ComplexArray, ComplexArray]:
    """Replace ``Gamma (P, T, ny)`` and ``Beta (P, T, k)`` by ``T``-column factors with the same
    singular values of ``Gamma^T diag(1/(s-p)) Beta`` (QR on each side)."""
    gt: ComplexArray = np.swapaxes(gam, -1, -2)  # (P, ny, T)
    if gt.shape[-2] > gt.shape[-1]:
        gt = np.asarray(np.linalg.qr(gt, mode="r"))
    bt: ComplexArray = np.swapaxes(bet, -1, -2)  # (P, k, T)
    if bt.shape[-2] > bt.shape[-1]:
        bt = np.asarray(np.linalg.qr(bt, mode="r"))
    return gt, np.swapaxes(bt, -1, -2)  # C-like (P, r, T), B-like (P, T, r')


def _sv_max_diag(poles: ComplexArray, cf: ComplexArray, bf: ComplexArray, omega: FloatArray) -> FloatArray:
    """Largest singular value of ``C diag(1/(j w - p)) B`` for omega (P, K); poles already shifted."""
    res = 1.0 / (1j * omega[:, :, None] - poles[:, None, :])  # (P, K, T)
    g = np.einsum("prt,pkt,pts->pkrs", cf, res, bf)
    return np.asarray(np.linalg.norm(g, ord=2, axis=(-2, -1)))


def _imag_axis_frequencies(ham: NDArray[Any]) -> FloatArray:
    """Non-negative frequencies of the (numerically) imaginary eigenvalues of a batch of Hamiltonians.

    Returns an array (P, 2N) with NaN where an eigenvalue is not on the axis.
    """
    ev = np.linalg.eigvals(ham) if ham.shape[0] > 1 else scipy.linalg.eigvals(ham[0], check_finite=False)[None]
    scale = np.linalg.norm(ham, ord="fro", axis=(-2, -1))[:, None]
    on_axis = np.abs(ev.real) <= _AXIS_TOL * np.abs(ev) + 1e-12 * scale
    return np.where(on_axis, np.abs(ev.imag), np.nan)


def _bs_iterate(lb: FloatArray, hamiltonian: Callable[[FloatArray, NDArray[np.bool_]], NDArray[Any]],
                svmax: Callable[[FloatArray, NDArray[np.bool_]], FloatArray], *, tol: float,
                max_iter: int) -> FloatArray:
    """Bruinsma-Steinbuch iteration (1990, Algorithm 1) on a batch of systems.

    ``hamiltonian(gamma, active)`` returns the Hamiltonians ``H(gamma)`` of the
    active systems; ``svmax(omega, active)`` the peak singular values at
    frequencies ``omega (P_active, K)`` (NaN entries ignored).  ``lb`` is a
    lower bound per system; the result lies within ``[lb, (1 + 2 tol) lb]``.
    """
    lb = lb.copy()
    active = lb > 0
    for _ in range(max_iter):
        if not np.any(active):
            return lb
        gamma = (1.0 + 2.0 * tol) * lb[active]
        w = np.sort(_imag_axis_frequencies(hamiltonian(gamma, active)), axis=1)  # NaNs last
        mids = 0.5 * (w[:, :-1] + w[:, 1:])
        cand = np.concatenate([w, mids], axis=1)
        found = np.any(np.isfinite(w), axis=1)
        peak = np.full(cand.shape[0], -np.inf)
        if np.any(found):
            vals = svmax(np.nan_to_num(cand, nan=0.0), active)
            vals = np.where(np.isfinite(cand), vals, -np.inf)
            peak = vals.max(axis=1)
        improved = peak > lb[active]
        idx = np.flatnonzero(active)
        lb[idx[improved]] = peak[improved]
        # Converged: no imaginary-axis eigenvalue, or no improvement of the bound possible.
        active[idx[~(found & improved)]] = False
    if np.any(active):
        raise ConvergenceError(
            f"Hinf iteration (Bruinsma-Steinbuch) did not converge for {int(active.sum())} system(s) "
            f"in {max_iter} iterations at tol={tol:g}")
    return lb


def _initial_frequencies(poles: ComplexArray) -> FloatArray:
    """Candidate peak frequencies: 0, each |Im p| and |Im p| +- |Re p| (P, K)."""
    wi = np.abs(poles.imag)
    wr = np.abs(poles.real)
    return np.concatenate([np.zeros((poles.shape[0], 1)), wi, np.abs(wi - 0.5 * wr), wi + 0.5 * wr], axis=1)


def _refine(w0: float, half: float, f: Callable[[FloatArray], FloatArray], rounds: int = 4,
            points: int = 33) -> float:
    """Peak of ``f`` near ``w0`` by successive batched grid zooms over ``w0 +- 2 half`` (a lower bound)."""
    lo, hi = max(0.0, w0 - 2.0 * half), w0 + 2.0 * half
    best = -np.inf
    for _ in range(rounds):
        grid = np.linspace(lo, hi, points)
        vals = f(grid)
        k = int(np.argmax(vals))
        best = max(best, float(vals[k]))
        step = grid[1] - grid[0]
        lo, hi = max(0.0, grid[k] - step), grid[k] + step
    return best


def pole_residue_hinf(poles: ComplexArray, gammas: ComplexArray, betas: ComplexArray, *, sigma: float,
                      tol: float = 1e-10, max_iter: int = 50) -> FloatArray:
    """Hinf norms of a batch of pole-residue systems ``sum_t gamma_t beta_t / (s + sigma - p_t)``.

    Parameters
    ----------
    poles : (P, T) complex
    gammas : (P, T, ny) complex
    betas : (P, T, k) complex
    sigma : float, keyword-only
    tol : float, keyword-only
        Relative accuracy: each value ``h`` satisfies ``h <= ||G||_inf <= (1 + 2 tol) h``.
    max_iter : int, keyword-only

    Returns
    -------
    ndarray, shape (P,)
        ``inf`` for systems with a pole at or right of ``sigma``.
    """
    ps = poles - sigma
    unstable = np.any(ps.real >= 0, axis=1)
    cf, bf = _reduce_terms(gammas, betas)
    w0 = _initial_frequencies(ps)
    lb = _sv_max_diag(ps, cf, bf, w0).max(axis=1)
    stable = ~unstable & (lb > 0)

    def ham(gamma: FloatArray, active: NDArray[np.bool_]) -> NDArray[Any]:
        a = ps[active]
        c, b = cf[active], bf[active]
        nt = a.shape[1]
        h = np.zeros((a.shape[0], 2 * nt, 2 * nt), dtype=complex)
        h[:, :nt, :nt] = a[:, :, None] * np.eye(nt)
        h[:, :nt, nt:] = np.einsum("pts,pus->ptu", b, b.conj()) / gamma[:, None, None]
        h[:, nt:, :nt] = -np.einsum("prt,pru->ptu", c.conj(), c) / gamma[:, None, None]
        h[:, nt:, nt:] = -np.conj(a)[:, :, None] * np.eye(nt)
        return h

    def sv(omega: FloatArray, active: NDArray[np.bool_]) -> FloatArray:
        return _sv_max_diag(ps[active], cf[active], bf[active], omega)

    out = np.zeros(poles.shape[0])
    if np.any(stable):
        full_lb = np.where(stable, lb, 0.0)
        out = _bs_iterate(full_lb, ham, sv, tol=tol, max_iter=max_iter)
    out[unstable] = np.inf
    return out


def sigma_hinf_norm(a: ArrayLike | StateSpaceModel | Any, b: ArrayLike | None = None, c: ArrayLike | None = None,
                    d: ArrayLike | None = None, *, sigma: float = 0.0, tol: float = 1e-10,
                    max_iter: int = 50) -> float:
    """Sigma-shifted Hinf norm ``||G(s + sigma)||_inf``, eq. (10)-(11).

    Parameters
    ----------
    a : array_like (n, n), StateSpaceModel or control.StateSpace
        State matrix, or a whole model (its control input ``u`` to ``y``).
    b, c, d : array_like, optional
        ``B (n, nu)``, ``C (ny, n)``, ``D (ny, nu)`` when ``a`` is a matrix.
    sigma : float, keyword-only
        Shift of the imaginary axis (rad/s).
    tol : float, keyword-only
        Relative accuracy: the result ``h`` satisfies ``h <= ||G||_inf <= (1 + 2 tol) h``.
    max_iter : int, keyword-only
        Iteration budget of the Bruinsma-Steinbuch iteration.

    Returns
    -------
    float
        ``inf`` when ``A - sigma I`` is not Hurwitz.

    Raises
    ------
    ConvergenceError
        If the iteration does not converge within ``max_iter`` steps.
    """
    am, bm, cm, dm = _system(a, b, c, d)
    s = _sigma(sigma)
    if not 0 < tol < 1e-2:
        raise InvalidValueError(f"tol = {tol} must lie in (0, 0.01)")
    n = am.shape[0]
    dnorm = float(np.linalg.norm(dm, 2)) if dm.size else 0.0
    if n == 0 or bm.size == 0 or cm.size == 0:
        return dnorm
    ash = am - s * np.eye(n)
    lam, v = scipy.linalg.eig(ash, check_finite=False)
    if np.max(lam.real) >= 0:
        return float("inf")
    diag = bool(np.linalg.cond(v) < 1e8)
    if diag:
        cv = cm @ v
        vib = np.linalg.solve(v, bm)

    def svmax_at(omega: FloatArray) -> FloatArray:
        if diag:
            g = (cv[None, :, :] / (1j * omega[:, None, None] - lam[None, None, :])) @ vib
        else:
            g = np.stack([cm @ np.linalg.solve(1j * w * np.eye(n) - ash, bm) for w in omega])
        return np.asarray(np.linalg.norm(g + dm[None], ord=2, axis=(-2, -1)))

    w0 = np.concatenate([[0.0], np.abs(lam.imag), np.abs(np.abs(lam.imag) - 0.5 * np.abs(lam.real)),
                         np.abs(lam.imag) + 0.5 * np.abs(lam.real)])
    vals = svmax_at(w0)
    lb0 = max(float(vals.max()), dnorm)
    best = float(w0[int(vals.argmax())])
    near = int(np.argmin(np.abs(np.abs(lam.imag) - best)))
    lb = np.array([max(lb0, _refine(best, float(abs(lam[near].real)), svmax_at))])
    if lb[0] == 0.0:
        return 0.0
    dtd = dm.T @ dm
    ddt = dm @ dm.T
    eye_u, eye_y = np.eye(dm.shape[1]), np.eye(dm.shape[0])

    def ham(gamma: FloatArray, _active: NDArray[np.bool_]) -> NDArray[Any]:
        g = float(gamma[0])
        r = dtd - g * g * eye_u
        sm = ddt - g * g * eye_y
        rinv_dtc = np.linalg.solve(r, dm.T @ cm)
        rinv_bt = np.linalg.solve(r, bm.T)
        h = np.block([[ash - bm @ rinv_dtc, -g * bm @ rinv_bt],
                      [g * cm.T @ np.linalg.solve(sm, cm), -ash.T + cm.T @ dm @ rinv_bt]])
        return h[None]

    out = _bs_iterate(lb, ham, lambda om, _a: svmax_at(om[0])[None, :], tol=tol, max_iter=max_iter)
    return float(out[0])
