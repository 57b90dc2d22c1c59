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
Systems 2 (1989) 207-219.  Our lower bound starts from a cheap frequency
search (the poles' frequencies, refined locally, on the modal form of ``A``),
so that usually one Hamiltonian eigenvalue problem certifies the result; for
larger systems that problem is solved in the square-reduced form of Van Loan,
"A symplectic method for approximating all the eigenvalues of a Hamiltonian
matrix", Linear Algebra Appl. 61 (1984) 233-251 (eigenvalues of ``H^2`` from
an ``n x n`` matrix).  The iteration raises :class:`ConvergenceError` when it
does not converge within ``max_iter`` steps.  When numba is installed the usual course of
the single-system norm runs in compiled kernels (:mod:`._hinf_kernels`, step by step the
NumPy code here, which serves otherwise or with ``LPV_MODEL_SERVER_JIT=0``).

The mode-to-mode distances of eq. (12) work on per-mode arrays (eigenvalue,
input row, output column of every block), vectorised over all mode pairs.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from collections.abc import Callable
from contextlib import AbstractContextManager
from types import ModuleType
from typing import Any, Literal

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
from numpy.typing import ArrayLike, NDArray

from . import _blas
from .errors import ConvergenceError, InvalidValueError
from .modal import ModalModel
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

Inputs = Literal["control", "disturbance", "all"]

_SQRT_HALF = float(np.sqrt(0.5))


def block_offsets(mm: ModalModel) -> NDArray[np.intp]:
    """First state index of every aeroelastic block (vectorised :attr:`.ModalModel.block_offsets`)."""
    sizes = np.asarray(mm.block_sizes, dtype=np.intp)
    offs = np.empty(sizes.size, dtype=np.intp)
    if sizes.size:
        offs[0] = mm.n_rigid
        np.cumsum(sizes[:-1], out=offs[1:])
        offs[1:] += mm.n_rigid
    return offs


def input_columns(mm: ModalModel, inputs: Inputs) -> slice:
    """Columns of ``[B E]`` forming the modal transfer functions of ``inputs``."""
    nu, nw = mm.model.n_inputs, mm.model.n_disturbances
    if inputs == "control":
        return slice(0, nu)
    if inputs == "disturbance":
        return slice(nu, nu + nw)
    if inputs == "all":
        return slice(0, nu + nw)
    raise InvalidValueError(f"inputs={inputs!r}; expected 'control', 'disturbance' or 'all'")


def modal_block_vectors(mm: ModalModel) -> tuple[ComplexArray, ComplexArray]:
    """:func:`.block_to_complex` of every aeroelastic block at once, for all inputs ``[B E]``.

    Returns
    -------
    betas : (m, nu + nw) complex
        Input row of each block (its columns ``:nu`` belong to ``B``, the rest to ``E``).
    gammas : (m, ny) complex
        Output column of each block.
    """
    model = mm.model
    offs = block_offsets(mm)
    two = np.asarray(mm.block_sizes, dtype=np.intp) == 2
    second = offs + two  # the block's second state; the first again for a real mode
    bw = np.hstack([model.b, model.e]) if model.n_disturbances else model.b
    b0, b1 = bw[offs], bw[second]
    c0, c1 = model.c[:, offs].T, model.c[:, second].T
    betas = np.where(two[:, None], (b0 - 1j * b1) / 2.0, b0 * _SQRT_HALF)
    gammas = np.where(two[:, None], c0 + 1j * c1, c0 * _SQRT_HALF)
    return np.asarray(betas, dtype=complex), np.asarray(gammas, dtype=complex)


def modal_poles_residues(mm: ModalModel, *, inputs: Inputs = "control",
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
    cols = input_columns(mm, inputs)
    js = np.arange(mm.n_modes, dtype=np.intp)
    if blocks is not None:
        js = js[blocks]
    betas, gammas = modal_block_vectors(mm)
    lam = np.asarray(mm.eigenvalues, dtype=complex)[js]
    bet, gam = betas[js, cols], gammas[js]
    ny, k = gam.shape[1], bet.shape[1]
    return (np.stack([lam, lam.conj()], axis=1).reshape(-1),
            np.stack([gam, gam.conj()], axis=1).reshape(-1, ny),
            np.stack([bet, bet.conj()], axis=1).reshape(-1, k),
            np.repeat(js, 2))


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


def _mode_inner_products(p1: ComplexArray, g1: ComplexArray, b1: ComplexArray,
                         p2: ComplexArray, g2: ComplexArray, b2: ComplexArray, sigma: float) -> FloatArray:
    """``<G_j, G_k>`` of the sigma-shifted H2 inner product for all mode pairs, in closed form.

    ``G_j(s) = gamma_j beta_j / (s - p_j) + conj(...)`` (one term per mode given, its conjugate
    implied).  With ``K(a, b) = -(g_a^H g_b)(b_a^H b_b) / (conj(p_a) + p_b - 2 sigma)`` and
    ``K(conj a, conj b) = conj K(a, b)``, the four term pairs sum to
    ``2 Re[K(j, k) + K(j, conj k)]``.
    """
    g1h, b1h = g1.conj(), b1.conj()
    p1h = p1.conj()[:, None] - 2.0 * sigma
    direct = ((g1h @ g2.T) * (b1h @ b2.T)) / (p1h + p2[None, :])
    mirror = ((g1h @ g2.conj().T) * (b1h @ b2.conj().T)) / (p1h + p2.conj()[None, :])
    return np.asarray(-2.0 * (direct + mirror).real)


def _mode_sq_norms(p: ComplexArray, g: ComplexArray, b: ComplexArray, sigma: float) -> FloatArray:
    """``||G_j||^2`` (sigma-shifted H2) of every mode: the diagonal of :func:`_mode_inner_products`."""
    gg = np.einsum("ti,ti->t", g.conj(), g).real
    bb = np.einsum("ti,ti->t", b.conj(), b).real
    gs = np.einsum("ti,ti->t", g, g).conj()
    bs = np.einsum("ti,ti->t", b, b).conj()
    direct = gg * bb / (2.0 * p.real - 2.0 * sigma)
    mirror = gs * bs / (2.0 * p.conj() - 2.0 * sigma)
    return np.asarray(-2.0 * (direct + mirror.real))


def mode_distance_matrix(p1: ComplexArray, g1: ComplexArray, b1: ComplexArray, sizes1: NDArray[np.intp],
                         p2: ComplexArray, g2: ComplexArray, b2: ComplexArray, sizes2: NDArray[np.intp], *,
                         metric: Metric, sigma: float, tol: float) -> FloatArray:
    """Eq. (12) distances of all mode pairs from per-mode data (one term per mode, conjugate implied).

    ``p (m,)`` eigenvalues, ``g (m, ny)`` output and ``b (m, k)`` input vectors of
    :func:`modal_block_vectors`, ``sizes (m,)`` block sizes.  Internal engine of
    :func:`modal_distances` and :func:`.align_modes` (no validation of ``sigma``).
    """
    m1, m2 = p1.size, p2.size
    if metric == "h2":
        n1 = _mode_sq_norms(p1, g1, b1, sigma)
        n2 = _mode_sq_norms(p2, g2, b2, sigma)
        cross = _mode_inner_products(p1, g1, b1, p2, g2, b2, sigma)
        dist = np.sqrt(np.maximum(n1[:, None] + n2[None, :] - 2.0 * cross, 0.0))
    elif metric == "hinf":
        # Error system of pair (j, k): the two terms of mode j and the negated terms of mode k.
        t1 = np.stack([p1, p1.conj()], axis=1)
        t2 = np.stack([p2, p2.conj()], axis=1)
        q1 = np.stack([g1, g1.conj()], axis=1)
        q2 = np.stack([g2, g2.conj()], axis=1)
        r1 = np.stack([b1, b1.conj()], axis=1)
        r2 = np.stack([b2, b2.conj()], axis=1)
        poles = np.concatenate([np.broadcast_to(t1[:, None], (m1, m2, 2)),
                                np.broadcast_to(t2[None, :], (m1, m2, 2))], axis=2)
        gam = np.concatenate([np.broadcast_to(q1[:, None], (m1, m2, *q1.shape[1:])),
                              -np.broadcast_to(q2[None, :], (m1, m2, *q2.shape[1:]))], axis=2)
        bet = np.concatenate([np.broadcast_to(r1[:, None], (m1, m2, *r1.shape[1:])),
                              np.broadcast_to(r2[None, :], (m1, m2, *r2.shape[1:]))], axis=2)
        flat = pole_residue_hinf(poles.reshape(m1 * m2, 4), gam.reshape(m1 * m2, 4, -1),
                                 bet.reshape(m1 * m2, 4, -1), sigma=sigma, tol=tol)
        dist = flat.reshape(m1, m2)
    else:
        raise InvalidValueError(f"metric={metric!r}; expected 'h2' or 'hinf'")
    dist[sizes1[:, None] != sizes2[None, :]] = np.inf
    return np.asarray(dist)


def modal_distances(first: ModalModel, second: ModalModel, *, metric: Metric = "h2", sigma: float = 0.0,
                    inputs: Inputs = "control", tol: float = 1e-10) -> FloatArray:
    """All mode-to-mode distances of eq. (12) between two modal models at once.

    ``D[j, k] = ||G_j^first - G_k^second||_{sigma-2 or sigma-inf}`` for every
    aeroelastic mode ``j`` of ``first`` and ``k`` of ``second``; the H2 values
    in closed form (vectorised over all pairs), the Hinf values by one batched
    Bruinsma-Steinbuch iteration over all pairs of (at most) 4-state error
    systems.  Pairs of blocks of different sizes (a complex pair vs a real
    mode) get ``inf``.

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
    if metric not in ("h2", "hinf"):
        raise InvalidValueError(f"metric={metric!r}; expected 'h2' or 'hinf'")
    _check_shift(first.eigenvalues, s, "first model")
    _check_shift(second.eigenvalues, s, "second model")
    cols1, cols2 = input_columns(first, inputs), input_columns(second, inputs)
    b1, g1 = modal_block_vectors(first)
    b2, g2 = modal_block_vectors(second)
    return mode_distance_matrix(np.asarray(first.eigenvalues, dtype=complex), g1, b1[:, cols1],
                                np.asarray(first.block_sizes, dtype=np.intp),
                                np.asarray(second.eigenvalues, dtype=complex), g2, b2[:, cols2],
                                np.asarray(second.block_sizes, dtype=np.intp), metric=metric, sigma=s, tol=tol)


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

    An eigenvalue ``lambda`` of ``H`` counts as imaginary when ``|Re lambda| <= 1e-7 |lambda| +
    1e-12 ||H||_F``.  Returns an array (P, 2N) with NaN where an eigenvalue is not on the axis.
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


def pole_residue_hinf(poles: ComplexArray, gammas: ComplexArray, betas: ComplexArray, *, sigma: float,
                      tol: float = 1e-10, max_iter: int = 50) -> FloatArray:
    """Hinf norms of a batch of pole-residue systems ``sum_t gamma_t beta_t / (s + sigma - p_t)``.

    Each system is real: its terms come in conjugate pairs (or are real), so that ``|G(-j w)| =
    |G(j w)|`` and only frequencies ``w >= 0`` are searched.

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
    # The initial bound of the stable systems only: a pole on the shifted axis would divide by zero
    # at its own frequency (and the SVD of an infinite response fails); such a system is inf anyway.
    lb = np.zeros(poles.shape[0])
    left = ~unstable
    if np.any(left):
        lb[left] = _sv_max_diag(ps[left], cf[left], bf[left], _initial_frequencies(ps[left])).max(axis=1)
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


# ---------------------------------------------------------------------------
# Hinf of one state-space system
# ---------------------------------------------------------------------------

#: Smallest state dimension for which the square-reduced Hamiltonian eigensolver is used (a dense
#: eigenvalue problem of the 2n x 2n Hamiltonian is cheaper below).
_SQUARE_REDUCED_MIN_N = 16
#: Largest dropped (non-isotropic) Arnoldi component, relative to ||H^2||_F, before falling back
#: to the dense Hamiltonian eigensolver.
_ISOTROPY_TOL = 1e-11
#: Absolute slack, relative to ||H^2||_F, of the imaginary-axis test on the eigenvalues of H^2.
_SQUARE_ABS_TOL = 1e-12
#: Eigenvector matrices of A with a reciprocal condition number below this are not used.
_MODAL_RCOND = 1e-8
#: From this state dimension an accurate single-frequency evaluation uses the modal form with
#: iterative refinement instead of an LU solve.
_MODAL_EXACT_MIN_N = 96


#: OpenBLAS (the BLAS of the numpy and scipy wheels) runs a real gemm with ``m n k <= 65536 * 4``
#: on the calling thread and hands larger ones to its thread pool (a complex gemm from about a
#: quarter of that size, as measured); a gemv from ``m n >= 2304 * 4``.  The hand-off costs more
#: than the small products here, and on a loaded machine (workers waiting for a core) far more,
#: so small products are split or shaped to stay below these sizes.
_GEMM_ONE_THREAD = 262144
_ZGEMM_ONE_THREAD = 65536
_GEMV_ONE_THREAD = 9216
#: Largest Hamiltonian (2n) whose square is formed explicitly by the square-reduced method.
_SQUARE_EXPLICIT_MAX = 128


#: Environment variable that turns the compiled kernels of :mod:`._hinf_kernels` off (value ``0``).
JIT_ENV = "LPV_MODEL_SERVER_JIT"
_KERNELS: list[ModuleType | None] = []  # empty until the first attempt to import them


def _kernels() -> ModuleType | None:
    """The compiled Hinf kernels, or ``None`` (numba not installed, or turned off by ``JIT_ENV=0``)."""
    if os.environ.get(JIT_ENV, "1") == "0":
        return None
    if not _KERNELS:
        try:
            from . import _hinf_kernels
        except ImportError:  # numba missing or unusable with this numpy: the NumPy path serves
            _KERNELS.append(None)
        else:
            _KERNELS.append(_hinf_kernels)
    return _KERNELS[0]


#: From this state dimension the single-system Hinf norm runs with one BLAS thread.  LAPACK's
#: eigensolvers hand many small products to OpenBLAS's pool, and on two shared cores the hand-off
#: (and other processes' spinning pool threads) cost more than the parallel work saves: with
#: n = 96 (200) one thread took 9.9 (46) ms against 14.5 (50 to 127) ms (bench/bench_hinf.py
#: conditions).  Below it the products stay on the calling thread anyway.
_ONE_THREAD_MIN_N = 64
_THREADPOOLS: list[Any] = _blas._CONTROLLERS  # the library's ThreadpoolController, made at first use


def _one_blas_thread(n: int) -> AbstractContextManager[Any]:
    """A context that limits the BLAS libraries (numpy's and scipy's OpenBLAS) to one thread.

    Process-wide while it lasts (threadpoolctl), so another thread's BLAS calls meanwhile also
    run on one thread.
    """
    if n < _ONE_THREAD_MIN_N:
        return contextlib.nullcontext()
    return _blas.one_blas_thread()


def _product(x: FloatArray, y: FloatArray) -> FloatArray:
    """``x @ y``; in row blocks that stay single-threaded when that takes at most 8 blocks."""
    rows = max(1, _GEMM_ONE_THREAD // max(1, x.shape[1] * y.shape[1]))
    if rows >= x.shape[0] or x.shape[0] > 8 * rows:
        return np.asarray(x @ y)
    out = np.empty((x.shape[0], y.shape[1]))
    for i in range(0, x.shape[0], rows):
        np.matmul(x[i:i + rows], y, out=out[i:i + rows])
    return out


@functools.lru_cache(maxsize=64)
def _start_vector(size: int, salt: float) -> FloatArray:
    """A fixed, generic unit vector (deterministic: the results do not depend on a random state); read-only."""
    v: FloatArray = np.cos(np.arange(size) * (1.2345 + salt) + 0.3 + salt)
    v /= np.linalg.norm(v)
    v.setflags(write=False)
    return v


def _square_reduced_eigenvalues(h: FloatArray, kernels: ModuleType | None = None) -> tuple[ComplexArray, float] | None:
    """Eigenvalues ``mu`` of ``H^2`` (one per pair ``+-lambda`` of ``H``) of a real Hamiltonian ``H``.

    The square-reduced idea of Van Loan (1984): ``N = H^2`` is skew-Hamiltonian, every
    Krylov subspace of ``N`` is isotropic (``Q' J Q = 0``) and the one of dimension ``n``
    is invariant, so an ``n``-step Arnoldi process on ``N`` that orthogonalises against
    both ``Q`` and ``J Q`` (classical Gram-Schmidt, twice) yields an orthogonal
    symplectic ``[Q, J Q]`` with ``N Q = Q W``, ``W`` upper Hessenberg ``n x n``, and
    ``eig(H) = +- sqrt(eig(W))`` (the J-orthogonalisation is that of the isotropic Arnoldi
    process of Mehrmann & Watkins, SIAM J. Sci. Comput. 22 (2001) 1905-1925).  The ``J Q``
    components that isotropy makes zero in exact arithmetic are dropped; their size is the
    backward error.  Cost: ``n`` matrix-vector steps and one ``n x n`` Hessenberg eigenvalue
    problem instead of a ``2n x 2n`` one.  Squaring costs accuracy for eigenvalues much
    smaller than ``||H||`` (errors ``eps ||H||^2 / |lambda|``), which the caller's wide
    imaginary-axis test absorbs.

    Returns ``(mu, ||N||_F)``, or ``None`` when the structure was lost numerically (then
    the caller uses a dense eigensolver).  With ``kernels``, the process runs compiled
    (:func:`._hinf_kernels.square_reduced`); only a restart after an early invariant
    subspace is left to the code here.
    """
    n2 = h.shape[0]
    n = n2 // 2
    explicit = n2 <= _SQUARE_EXPLICIT_MAX
    if kernels is not None:
        # (Compiled, N is formed up to a larger size: the product runs on one thread, see _one_blas_thread.)
        w_mat, knorm, status = kernels.square_reduced(h, _start_vector(n2, 0.0), n2 <= 2 * _SQUARE_EXPLICIT_MAX,
                                                      _ISOTROPY_TOL)
        if status != kernels.SQUARE_RESTART:
            return _compiled_square_eigenvalues(kernels, w_mat, float(knorm), status, n)
    if explicit:
        nmat = _product(h, h)
        nnorm = float(np.linalg.norm(nmat))
    else:
        # Large: N q as H (H q), which avoids the multi-threaded 2n x 2n product; the scale
        # ||H||_F^2 >= ||N||_F makes the tolerances below (slightly) more lenient.
        nmat = h
        nnorm = float(np.linalg.norm(h)) ** 2
    if not np.isfinite(nnorm):
        return None
    if nnorm == 0.0:
        return np.zeros(n, dtype=complex), 0.0
    basis = np.zeros((n2, n2))  # rows q_0, J q_0, q_1, J q_1, ...  (J = [[0, I], [-I, 0]])
    # Column k: the coefficients of N q_k on the basis rows; its even rows form W, the odd rows
    # (the components along J Q) are the dropped ones.
    coef = np.zeros((n2, n))
    dot, neg, mul, add = np.dot, np.negative, np.multiply, np.add
    mv: Callable[[FloatArray, FloatArray], FloatArray] = np.dot  # matrix @ vector
    vm: Callable[[FloatArray, FloatArray], FloatArray] = np.dot  # vector @ matrix
    if n2 * n2 >= _GEMV_ONE_THREAD:
        # gemv would be multi-threaded from this size; as (1-column) gemm it stays on this thread.
        def mv(m: FloatArray, x: FloatArray) -> FloatArray:
            return np.asarray(np.matmul(m, x[:, None])[:, 0])

        def vm(x: FloatArray, m: FloatArray) -> FloatArray:
            return np.asarray(np.matmul(x[None, :], m)[0])

    basis[0] = _start_vector(n2, 0.0)
    restarts = 0
    for k in range(n):
        j = 2 * k
        q = basis[j]
        basis[j + 1, :n] = q[n:]
        neg(q[:n], out=basis[j + 1, n:])
        if k + 1 == n:
            # The last column: N q_{n-1} lies in span(Q) (its J Q part is the backward error).
            coef[:, k] = mv(basis, mv(nmat, q) if explicit else mv(h, mv(h, q)))
            break
        bk = basis[: j + 2]
        w = mv(nmat, q) if explicit else mv(h, mv(h, q))
        hc = mv(bk, w)
        w -= vm(hc, bk)
        h2 = mv(bk, w)
        w -= vm(h2, bk)
        add(hc, h2, out=coef[: j + 2, k])
        beta = math.sqrt(dot(w, w))
        if beta > 1e-14 * nnorm:
            coef[j + 2, k] = beta
            mul(w, 1.0 / beta, out=basis[j + 2])
            continue
        # Invariant subspace found early: go on from a new vector orthogonal to Q and J Q (the
        # orthogonal complement of J Q is N-invariant, so isotropy is kept); W[k + 1, k] = 0.
        restarts += 1
        w = _start_vector(n2, 0.1 * restarts).copy()
        for _ in range(2):
            w -= vm(mv(bk, w), bk)
        beta = math.sqrt(dot(w, w))
        if beta < 1e-6 or restarts > 3:
            return None
        mul(w, 1.0 / beta, out=basis[j + 2])
    if float(np.max(np.abs(coef[1::2]))) > _ISOTROPY_TOL * nnorm:
        return None
    w_mat = coef[0::2]
    mu = np.linalg.eigvals(w_mat)
    if not np.all(np.isfinite(mu)):
        return None
    return np.asarray(mu, dtype=complex), nnorm


def _compiled_square_eigenvalues(kernels: ModuleType, w_mat: FloatArray, nnorm: float, status: int,
                                 n: int) -> tuple[ComplexArray, float] | None:
    """``(mu, ||N||_F)`` from :func:`._hinf_kernels.square_reduced`'s ``(W, ||N||_F, status)``, or ``None``
    (lost structure, or an early invariant subspace: the caller takes another way)."""
    if status == kernels.SQUARE_ZERO:
        return np.zeros(n, dtype=complex), 0.0
    if status != kernels.SQUARE_OK:
        return None
    # (scipy's dgeev: the LAPACK the kernels use, rather than numpy's second copy of it)
    wr, wi, _, _, info = scipy.linalg.lapack.dgeev(w_mat, compute_vl=0, compute_vr=0)
    if info != 0 or not (np.all(np.isfinite(wr)) and np.all(np.isfinite(wi))):
        return None
    return wr + 1j * wi, nnorm


def _hamiltonian_axis_frequencies(h: FloatArray, kernels: ModuleType | None = None) -> FloatArray:
    """Sorted non-negative frequencies of the (numerically) imaginary eigenvalues of a real Hamiltonian.

    For ``n >= _SQUARE_REDUCED_MIN_N`` from the eigenvalues ``mu = lambda^2`` of the
    square-reduced method (an eigenvalue ``lambda = j omega`` gives a real ``mu = -omega^2``;
    the test is the one of the dense path, ``|Re lambda| <= _AXIS_TOL |lambda|``, i.e.
    ``|Im mu| <= 2 _AXIS_TOL |mu|``, widened by the method's absolute error
    ``_SQUARE_ABS_TOL ||H^2||``), else, or when that method reports a loss of structure,
    from a dense eigenvalue problem.  Spurious frequencies are harmless to the caller
    (they are only evaluated); missing ones are not, so the tests err on the wide side.
    """
    n = h.shape[0] // 2
    if n >= _SQUARE_REDUCED_MIN_N:
        res = _square_reduced_eigenvalues(h, kernels)
        if res is not None:
            return _axis_frequencies_of_square(*res)
    w = _imag_axis_frequencies(h[None])[0]
    return np.sort(w[np.isfinite(w)])


def _axis_frequencies_of_square(mu: ComplexArray, nnorm: float) -> FloatArray:
    """Sorted frequencies ``omega`` of the eigenvalues ``mu = -omega^2`` of ``H^2`` that count as real negative."""
    slack = _SQUARE_ABS_TOL * nnorm
    on_axis = (np.abs(mu.imag) <= 2.0 * _AXIS_TOL * np.abs(mu) + slack) & (mu.real <= slack)
    return np.sort(np.sqrt(np.maximum(-mu.real[on_axis], 0.0)))


def _sqrt_lambda_max(gram: ComplexArray) -> FloatArray:
    """Square root of the largest eigenvalue of a stack of Hermitian positive semi-definite matrices.

    Closed forms for sizes 1, 2 and (for many matrices) 3, the trigonometric solution of the
    characteristic cubic; ``eigvalsh`` otherwise.  Accurate to a few ulps of the largest
    eigenvalue except when the two largest nearly coincide (then to about ``sqrt(eps)``
    relative), which suffices to locate peaks.
    """
    size = gram.shape[-1]
    if size == 1:
        top = gram[:, 0, 0].real
    elif size == 2:
        d0, d1 = gram[:, 0, 0].real, gram[:, 1, 1].real
        e01 = gram[:, 0, 1]
        half = 0.5 * (d0 - d1)
        top = 0.5 * (d0 + d1) + np.sqrt(half * half + (e01.real ** 2 + e01.imag ** 2))
    elif size == 3 and gram.shape[0] > 24:  # (eigvalsh is cheaper for few matrices)
        d0, d1, d2 = gram[:, 0, 0].real, gram[:, 1, 1].real, gram[:, 2, 2].real
        e01, e02, e12 = gram[:, 0, 1], gram[:, 0, 2], gram[:, 1, 2]
        s01 = e01.real ** 2 + e01.imag ** 2
        s02 = e02.real ** 2 + e02.imag ** 2
        s12 = e12.real ** 2 + e12.imag ** 2
        q = (d0 + d1 + d2) / 3.0
        a0, a1, a2 = d0 - q, d1 - q, d2 - q
        p2 = (a0 * a0 + a1 * a1 + a2 * a2 + 2.0 * (s01 + s02 + s12)) / 6.0
        p = np.sqrt(p2)
        det = a0 * a1 * a2 + 2.0 * (e01 * e12 * np.conj(e02)).real - a0 * s12 - a1 * s02 - a2 * s01
        with np.errstate(invalid="ignore"):  # p = 0 (a multiple of I) only with det = 0: 0 / 0
            r = np.where(p > 0, det / (2.0 * p2 * p), 0.0)
        top = q + 2.0 * p * np.cos(np.arccos(np.clip(r, -1.0, 1.0)) / 3.0)
    else:
        top = np.asarray(np.linalg.eigvalsh(gram)[:, -1], dtype=float)
    return np.asarray(np.sqrt(np.maximum(top, 0.0)))


def _eig_lr(a: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """LAPACK ``dgeev`` of ``A``: ``(wr, wi, vl, vr)`` (pairs as columns ``(Re v, Im v)``, + sign first)."""
    wr, wi, vl, vr, info = scipy.linalg.lapack.dgeev(a, compute_vl=1, compute_vr=1)
    if info != 0:
        raise ConvergenceError(f"eigenvalue computation of A failed (LAPACK dgeev info={info})")
    return wr, wi, vl, vr


class _FrequencyResponse:
    """Largest singular value of ``G(j omega) = C (j omega I - A)^{-1} B + D`` of one system.

    ``fast`` evaluates many frequencies at once from the eigendecomposition ``A = V diag(lam) V^{-1}``
    (``O(n nu ny)`` per frequency) when ``V`` is well conditioned, else by batched dense solves;
    it locates peaks.  ``exact`` evaluates one frequency with the accuracy of a backward-stable
    solve with ``j omega I - A``; every value returned as a norm (lower) bound comes from it.
    """

    def __init__(self, a: FloatArray, b: FloatArray, c: FloatArray, d: FloatArray,
                 eig: tuple[FloatArray, FloatArray, FloatArray, FloatArray] | None = None) -> None:
        self.a, self.b, self.c, self.d = a, b, c, d
        self.n = a.shape[0]
        self.has_d = bool(np.any(d != 0))
        wr, wi, vl, vr = _eig_lr(a) if eig is None else eig
        self.lam: ComplexArray = wr + 1j * wi
        # LAPACK stores a complex pair of right (left) eigenvectors as the columns (Re v, Im v), the
        # + sign first; the complex vectors have unit norm.  V^-1 = diag(1 / u_k^H v_k) U^H, so no
        # factorisation is needed, and ||V^-1||_F^2 = sum 1 / s_k^2 with the eigenvalue condition
        # numbers s_k = |u_k^H v_k|: cond_F(V) = sqrt(n sum 1 / s_k^2).
        pos = np.flatnonzero(wi > 0)
        dk = np.einsum("ik,ik->k", vl, vr).astype(complex)
        cross = np.einsum("ik,ik->k", vl[:, pos], vr[:, pos + 1]) - np.einsum("ik,ik->k", vl[:, pos + 1], vr[:, pos])
        dk[pos] = dk[pos] + dk[pos + 1] + 1j * cross
        dk[pos + 1] = dk[pos].conj()
        with np.errstate(divide="ignore", over="ignore"):
            cond = float(np.sqrt(self.n * np.sum((1.0 / np.abs(dk)) ** 2)))
        self.modal = cond < 1.0 / _MODAL_RCOND
        if self.modal:
            self.vl, self.vr, self.pos, self.dk = vl, vr, pos, dk
            vib = self._v_inverse(b)
            xc = _product(c, vr)
            cv = xc.astype(complex)
            cv[:, pos] = xc[:, pos] + 1j * xc[:, pos + 1]
            cv[:, pos + 1] = cv[:, pos].conj()
            # G(j w) = sum_i P_i / (j w - lam_i) + D with the rank-one P_i = cv_i vib_i (transposed when
            # ny < nu, so that the Gram matrix is formed on the smaller side); rows of pmat: P_i.
            left, right, self.dd = (cv, vib, d) if b.shape[1] <= c.shape[0] else (vib.T, cv.T, d.T)
            self.rows, self.cols = left.shape[0], right.shape[1]
            self.pmat: ComplexArray = (left.T[:, :, None] * right[:, None, :]).reshape(self.n, -1)

    def hamiltonian(self, g: float, out: FloatArray) -> FloatArray:
        """``H(g)`` of Boyd, Balakrishnan & Kabamba (1989) into ``out (2n, 2n)``.

        With ``R = D'D - g^2 I`` and, using ``(D D' - g^2 I)^{-1} = (D R^{-1} D' - I) / g^2``, the
        lower-left block ``(C'D R^{-1} D'C - C'C) / g``.
        """
        a, b, c, d, n = self.a, self.b, self.c, self.d, self.n
        r = d.T @ d - g * g * np.eye(d.shape[1])
        e = np.linalg.solve(r, np.hstack([d.T @ c, b.T]))
        e_dc, e_b = e[:, :n], e[:, n:]
        h11 = a - b @ e_dc
        out[:n, :n] = h11
        out[:n, n:] = (-g) * (b @ e_b)
        out[n:, :n] = ((c.T @ d) @ e_dc - c.T @ c) / g
        out[n:, n:] = -h11.T
        return out

    def initial_peak(self, tol: float) -> float:
        """A frequency at (or near) the largest peak (:func:`_initial_peak`)."""
        return _initial_peak(self, tol)

    def peaks(self, center: FloatArray, step: FloatArray, tol: float) -> tuple[FloatArray, FloatArray]:
        """Local maxima near ``center`` (:func:`_local_peaks`)."""
        return _local_peaks(self.fast, center, step, tol=tol)

    def fast(self, omega: FloatArray) -> FloatArray:
        """``sigma_max(G(j omega))`` for a vector of frequencies (peak location only)."""
        k_count = omega.size
        if k_count == 0:
            return np.zeros(0)
        if not self.modal:
            # Dense solves, in chunks of frequencies of about 16 MB of matrices.
            eye = np.eye(self.n)
            bc = self.b.astype(complex)
            chunk = max(1, 2**20 // (self.n * self.n))
            out = np.empty(k_count)
            for i in range(0, k_count, chunk):
                x = np.linalg.solve(1j * omega[i:i + chunk, None, None] * eye - self.a, bc)
                g: ComplexArray = np.asarray(self.c @ x + self.d, dtype=complex)  # (K, ny, nu)
                gh = np.conj(np.swapaxes(g, -1, -2))
                out[i:i + chunk] = _sqrt_lambda_max(gh @ g if g.shape[-1] <= g.shape[-2] else g @ gh)
            return out
        res = 1.0 / (1j * omega[:, None] - self.lam[None, :])  # (K, n)
        # M_k = sum_i res_ki P_i (+ D): one product (K, n) @ (n, rows cols), as a stack of small
        # products when large (single-threaded BLAS; see _ZGEMM_ONE_THREAD).
        per = min(k_count, max(1, _ZGEMM_ONE_THREAD // max(1, self.pmat.size)))
        if per == k_count:
            flat = res @ self.pmat
        else:
            blocks = -(-k_count // per)
            if blocks * per != k_count:
                res = np.concatenate([res, np.zeros((blocks * per - k_count, self.n), dtype=complex)])
            flat = (res.reshape(blocks, per, self.n) @ self.pmat).reshape(blocks * per, -1)[:k_count]
        mk = flat.reshape(k_count, self.rows, self.cols)
        if self.has_d:
            mk = mk + self.dd
        # Gram matrix of the smaller side, M^T conj(M) = conj(M^H M): same eigenvalues.
        gram = np.swapaxes(mk, -1, -2) @ np.conj(mk)
        return _sqrt_lambda_max(gram)

    def _v_inverse(self, r: NDArray[Any]) -> ComplexArray:
        """``V^-1 r = diag(1 / u_k^H v_k) U^H r`` with real products only (single-threaded sizes)."""
        pos = self.pos
        if np.iscomplexobj(r):
            s = _product(self.vl.T, r.real) + 1j * _product(self.vl.T, r.imag)
        else:
            s = _product(self.vl.T, r).astype(complex)
        t = s.copy()
        t[pos] = s[pos] - 1j * s[pos + 1]
        t[pos + 1] = s[pos] + 1j * s[pos + 1]
        return np.asarray(t / self.dk[:, None])

    def _v_times(self, y: ComplexArray) -> ComplexArray:
        """``V y = X T y`` with real products only."""
        pos = self.pos
        z = y.copy()
        z[pos] = y[pos] + y[pos + 1]
        z[pos + 1] = 1j * (y[pos] - y[pos + 1])
        return np.asarray(_product(self.vr, z.real) + 1j * _product(self.vr, z.imag))

    def exact(self, omega: float) -> float:
        """``sigma_max(G(j omega))`` from an accurate solve of ``(j omega I - A) X = B`` (one frequency).

        An LU solve; for large ``n`` (where LAPACK's LU runs multi-threaded, slow on a loaded
        machine) with the modal form instead: ``X = V diag(1 / (j omega - lam)) V^-1 B`` followed
        by two steps of iterative refinement on the residual ``B - (j omega I - A) X`` (computed
        with ``A`` itself), which gives the backward accuracy of a direct solver.
        """
        if not self.modal or self.n < _MODAL_EXACT_MIN_N:
            m = (1j * omega) * np.eye(self.n) - self.a
            x = np.linalg.solve(m, self.b.astype(complex))
            g = self.c @ x + self.d
        else:
            res = (1.0 / (1j * omega - self.lam))[:, None]
            x = self._v_times(res * self._v_inverse(self.b))
            for _ in range(2):
                ax = _product(self.a, x.real) + 1j * _product(self.a, x.imag)
                x = x + self._v_times(res * self._v_inverse(self.b - (1j * omega) * x + ax))
            g = (_product(self.c, x.real) + self.d) + 1j * _product(self.c, x.imag)
        return float(np.linalg.svd(g, compute_uv=False)[0]) if g.size else 0.0


class _CompiledResponse:
    """:class:`_FrequencyResponse` on the compiled kernels (modal form, dense exact solves).

    Used for ``n < _MODAL_EXACT_MIN_N`` when the kernels are available and the eigenvector
    matrix of ``A`` is well conditioned (``modal``); otherwise the caller uses the NumPy class.
    """

    def __init__(self, kernels: ModuleType, system: tuple[FloatArray, ...], modal: tuple[Any, ...]) -> None:
        """``system``: C-ordered ``(A, B, C, D)``; ``modal``: ``(lam, cond, pmat, rows, cols, dd)`` of
        :func:`._hinf_kernels.modal_setup` for it."""
        self.k = kernels
        self.a, self.b, self.c, self.d = system
        self.n = self.a.shape[0]
        self.has_d = bool(np.any(self.d != 0))
        self.lam, cond, self.pmat, self.rows, self.cols, self.dd = modal
        self.modal = bool(cond < 1.0 / _MODAL_RCOND)

    def _data(self) -> tuple[Any, ...]:
        return self.lam, self.pmat, self.rows, self.cols, self.dd, self.has_d

    def peaks(self, center: FloatArray, step: FloatArray, tol: float) -> tuple[FloatArray, FloatArray]:
        w, v = self.k.local_peaks(*self._data(), np.asarray(center, dtype=float), np.asarray(step, dtype=float),
                                  tol, 9, 8)
        return np.asarray(w), np.asarray(v)

    def fast(self, omega: FloatArray) -> FloatArray:
        om = np.ascontiguousarray(omega, dtype=float)
        return np.asarray(self.k.fast_modal(om.reshape(-1), *self._data())).reshape(om.shape)

    def exact(self, omega: float) -> float:
        return float(self.k.exact_dense(float(omega), self.a, self.b, self.c, self.d))

    def hamiltonian(self, g: float, out: FloatArray) -> FloatArray:
        return np.asarray(self.k.hamiltonian(self.a, self.b, self.c, self.d, g, out))


def _local_peaks(f: Callable[[FloatArray], FloatArray], center: FloatArray, step: FloatArray, *, tol: float,
                 points: int = 9, rounds: int = 8) -> tuple[FloatArray, FloatArray]:
    """Local maxima of the even function ``f(|omega|)`` near ``center`` (batched over centres).

    Each round evaluates ``points`` frequencies ``c + k s`` (``|k| <= points // 2``) per centre.  An
    interior maximum gives a parabolic vertex: the next round is centred there with the step
    shrunk to about the vertex shift (superlinear convergence); a maximum at the window's edge
    slides the window.  A centre is done once the parabola predicts a gain below ``0.01 tol``
    (relative).  Returns the best frequency and value evaluated per centre.
    """
    half = points // 2
    offsets = np.arange(-half, half + 1, dtype=float)
    cs, ss = [float(x) for x in center], [float(x) for x in step]
    best_w, best_v = [abs(x) for x in cs], [-math.inf] * len(cs)
    active = list(range(len(cs)))
    for it in range(rounds):
        grid = np.abs(np.asarray([cs[i] for i in active])[:, None]
                      + np.asarray([ss[i] for i in active])[:, None] * offsets[None, :])
        allv = f(grid.ravel()).reshape(len(active), points).tolist()
        still = []
        for row, i in enumerate(active):
            vals = allv[row]
            km = max(range(points), key=vals.__getitem__)
            if vals[km] > best_v[i]:
                best_v[i], best_w[i] = vals[km], float(grid[row, km])
            x_k = cs[i] + (km - half) * ss[i]
            if 0 < km < points - 1:
                fm, f0, fp = vals[km - 1], vals[km], vals[km + 1]
                curv = fm - 2.0 * f0 + fp
                if curv < 0:
                    shift = 0.5 * (fm - fp) / curv
                    cs[i] = x_k + shift * ss[i]
                    ss[i] = 0.5 * max(abs(shift), 1.0 / points) * ss[i]
                    if it >= 1 and -0.125 * (fm - fp) ** 2 / curv <= 0.01 * tol * abs(f0):
                        continue  # done: the parabola promises no gain worth a round
                    still.append(i)
                    continue
            cs[i] = x_k  # maximum at the window's edge (or flat): slide the window
            still.append(i)
        active = still
        if not active:
            break
    return np.asarray(best_w), np.asarray(best_v)


def _initial_peak(fr: _FrequencyResponse, tol: float) -> float:
    """A frequency at (or near) the largest peak of ``sigma_max(G(j omega))``.

    Candidates: 0 and each ``Im lambda``.  The best one, and the best outside its neighbourhood
    when nearly as large, are refined by :func:`_local_peaks` on the scale of their distance to
    the nearest pole (which also covers peaks offset from a heavily damped pole).
    """
    lam = fr.lam[fr.lam.imag >= 0]
    w0 = np.concatenate([[0.0], lam.imag])
    v0 = fr.fast(w0)
    k0 = int(np.argmax(v0))
    scale0 = float(np.min(np.abs(1j * w0[k0] - fr.lam)))
    far = np.abs(w0 - w0[k0]) > 2.0 * scale0
    picks = [k0]
    if np.any(far):
        k1 = int(np.flatnonzero(far)[np.argmax(v0[far])])
        if v0[k1] >= 0.9 * v0[k0]:
            picks.append(k1)
    wc = w0[picks]
    scale = np.min(np.abs(1j * wc[:, None] - fr.lam[None, :]), axis=1)
    w, v = _local_peaks(fr.fast, wc, np.maximum(0.25 * scale, 1e-300), tol=tol)
    k = int(np.argmax(v))
    return float(w[k]) if v[k] >= v0[k0] else float(w0[k0])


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
        Budget of Hamiltonian eigenvalue problems (Bruinsma-Steinbuch iterations).

    Returns
    -------
    float
        ``inf`` when ``A - sigma I`` is not Hurwitz.

    Raises
    ------
    ConvergenceError
        If the iteration does not converge within ``max_iter`` steps.

    Notes
    -----
    The result is a value of ``sigma_max(G(j omega))`` at some frequency (a lower
    bound), certified by a Hamiltonian ``H((1 + 2 tol) h)`` without imaginary-axis
    eigenvalues.  The lower bound comes first from a search over the poles'
    frequencies with local refinement (using the eigendecomposition of ``A``), so that
    typically a single Hamiltonian eigenvalue problem is solved, by the square-reduced
    (structure-preserving) method for larger ``n``.  Otherwise each further step is a
    Bruinsma-Steinbuch step (midpoints of the imaginary-axis frequencies, which are
    guaranteed to raise the bound) followed by the same local refinement.
    """
    am, bm, cm, dm = _system(a, b, c, d)
    s = _sigma(sigma)
    if not 0 < tol < 1e-2:
        raise InvalidValueError(f"tol = {tol} must lie in (0, 0.01)")
    n = am.shape[0]
    dnorm = float(np.linalg.svd(dm, compute_uv=False)[0]) if dm.size else 0.0
    if n == 0 or bm.size == 0 or cm.size == 0:
        return dnorm
    ash = am - s * np.eye(n)
    # Balance the input and output sides (a symplectic state scaling: same norm and Hamiltonian spectrum).
    nb, nc = float(np.linalg.norm(bm)), float(np.linalg.norm(cm))
    if nb > 0 and nc > 0:
        scale = np.sqrt(nb / nc)
        bm, cm = bm / scale, cm * scale
    with _one_blas_thread(n):
        return _hinf_shifted(ash, bm, cm, dm, dnorm, tol, max_iter)


def _hinf_shifted(ash: FloatArray, bm: FloatArray, cm: FloatArray, dm: FloatArray, dnorm: float, tol: float,
                  max_iter: int) -> float:
    """The Hinf norm of ``(A - sigma I, B, C, D)`` (validated, non-trivial; ``dnorm = ||D||_2``)."""
    n = ash.shape[0]
    eig = _eig_lr(ash)
    if float(np.max(eig[0])) >= 0:
        return float("inf")
    kernels = _kernels()
    fr: _FrequencyResponse | _CompiledResponse | None = None
    w: FloatArray | None = None  # the axis frequencies of H((1 + 2 tol) lb) when already known
    if kernels is not None and n < _MODAL_EXACT_MIN_N and max_iter >= 1:
        # Compiled: the usual course up to the certificate in one call (modal form, peak search,
        # lower bound, Hamiltonian, square-reduced Arnoldi); then eig(W) here.  That is the first
        # Hamiltonian problem of the budget: the loop below starts from its frequencies.
        system = tuple(np.ascontiguousarray(x, dtype=float) for x in (ash, bm, cm, dm))
        *modal, lb_k, w_mat, nnorm, status = kernels.first_pass(
            *(np.ascontiguousarray(x, dtype=float) for x in eig), *system, dnorm, tol,
            _start_vector(2 * n, 0.0), 2 * n <= 2 * _SQUARE_EXPLICIT_MAX, _ISOTROPY_TOL)
        lb = float(lb_k)
        if lb >= 0.0:
            if lb == 0.0:
                return 0.0
            res = _compiled_square_eigenvalues(kernels, w_mat, float(nnorm), status, n)
            if res is not None:
                w = _axis_frequencies_of_square(*res)
                if w.size == 0:
                    return lb  # certified: H((1 + 2 tol) lb) has no imaginary-axis eigenvalue
            # (otherwise w stays None: the loop below takes the general path on the same H)
            fr = _CompiledResponse(kernels, system, tuple(modal))
    if fr is None:
        fr = _FrequencyResponse(ash, bm, cm, dm, eig)
        lb = max(fr.exact(fr.initial_peak(tol)), dnorm)
        if lb == 0.0:
            return 0.0
    ham = np.empty((2 * n, 2 * n))

    for _ in range(max_iter):
        gamma = (1.0 + 2.0 * tol) * lb
        if w is None:
            w = _hamiltonian_axis_frequencies(fr.hamiltonian(gamma, ham), kernels)
        if w.size == 0:
            return lb
        # Bruinsma-Steinbuch: sigma_max > gamma between consecutive crossing frequencies (the set is
        # symmetric about 0, so 0 is the midpoint of -w[0] and w[0]).
        edges = np.concatenate([[0.0], w])
        cand = np.concatenate([edges, 0.5 * (edges[:-1] + edges[1:])])
        vals = fr.fast(cand)
        k = int(np.argmax(vals))
        wk = float(cand[k])
        pos = int(np.searchsorted(edges, wk, side="right"))
        lo = float(edges[pos - 1])
        hi = float(edges[pos]) if pos < edges.size else 2.0 * wk + 1.0
        if not hi > lo:
            lo, hi = max(0.0, wk - 1e-6 * (1.0 + wk)), wk + 1e-6 * (1.0 + wk)
        wz, vz = fr.peaks(np.array([0.5 * (lo + hi)]), np.array([(hi - lo) / 8.0]), tol)
        w_new = float(wz[0]) if vz[0] >= vals[k] else wk
        v_new = fr.exact(w_new)
        if not v_new >= gamma and w_new != wk:
            v_new = max(v_new, fr.exact(wk))
        if not v_new >= gamma:
            # Between true crossings sigma_max exceeds gamma (Bruinsma-Steinbuch); the best interval's
            # local maximum does not, so the reported frequencies are those of a pair of eigenvalues
            # near, not on, the axis (a peak within the tolerance of lb): converged.
            return max(lb, v_new)
        lb, w = v_new, None
    raise ConvergenceError(
        f"Hinf iteration (Bruinsma-Steinbuch) did not converge in {max_iter} iterations at tol={tol:g}")
