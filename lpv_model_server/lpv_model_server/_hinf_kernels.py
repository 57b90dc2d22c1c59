"""Compiled (numba) kernels of the single-system sigma-Hinf norm, :func:`norms.sigma_hinf_norm`.

For systems of a few dozen states the NumPy implementation in :mod:`lpv_model_server.norms`
spends most of its time in the interpreter (hundreds of small array operations per norm), not
in LAPACK.  These kernels compute the same quantities without it:

* :func:`modal_setup`: the pole-residue form ``G(s) = sum_i P_i / (s - lambda_i) + D`` from the
  LAPACK eigenvectors of ``A`` (as ``norms._FrequencyResponse``), with the eigenvector condition
  number that decides whether it may be used;
* :func:`fast_modal`: ``sigma_max(G(j omega))`` at many frequencies (peak location);
* :func:`local_peaks` and :func:`initial_peak`: the peak search of ``norms._local_peaks`` and
  ``norms._initial_peak``;
* :func:`exact_dense`: ``sigma_max(G(j omega))`` at one frequency from an LU solve (the accurate
  value that every returned bound comes from);
* :func:`hamiltonian`: ``H(gamma)`` of Boyd, Balakrishnan & Kabamba (1989);
* :func:`square_reduced`: the isotropic Arnoldi process on ``H^2`` of Van Loan's square-reduced
  method (see ``norms._square_reduced_eigenvalues``), returning ``W`` whose eigenvalues are
  those of ``H^2``.

Each kernel follows its NumPy counterpart step by step (the tests compare the two); anything
unusual (an ill-conditioned eigenvector matrix, an early invariant subspace in the Arnoldi
process, lost structure) is reported back and handled by the NumPy code.  Imported only when
the norm is first computed and numba is installed (``pip install lpv_model_server[jit]``);
compiled once per machine (numba's on-disk cache).

Small products are written as ``(m x k) @ (k x 1)`` matrix products: OpenBLAS hands a
matrix-vector product of ``m k >= 9216`` to its thread pool but keeps such a product on the
calling thread (see ``norms._GEMV_ONE_THREAD``).
"""

from __future__ import annotations

import math

import numba
import numpy as np

#: IEEE arithmetic as in NumPy (x / 0 gives inf or nan, no exception); compiled once, cached on disk.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")

#: Status codes of :func:`square_reduced`.
SQUARE_OK = 0
SQUARE_LOST = 1  # non-finite input or lost isotropy: use a dense eigensolver
SQUARE_ZERO = 2  # H^2 = 0
SQUARE_RESTART = 3  # an invariant subspace was found early: the NumPy code restarts the process


@_jit
def _mv(m, x):
    """``m @ x`` for a vector ``x``, as a one-column matrix product (stays single-threaded)."""
    return np.dot(m, x.reshape((x.size, 1))).reshape(m.shape[0])


@_jit
def _vm(x, m):
    """``x @ m`` for a vector ``x``, as a one-row matrix product."""
    return np.dot(x.reshape((1, x.size)), m).reshape(m.shape[1])


@_jit
def modal_setup(wr, wi, vl, vr, b, c, d):
    """Pole-residue data of ``(A, B, C, D)`` from LAPACK ``dgeev`` output of ``A``.

    Returns ``(lam, cond, pmat, rows, cols, dd)``: the eigenvalues, the Frobenius condition
    number of the eigenvector matrix ``V`` (``sqrt(n sum 1/s_k^2)``, ``s_k = |u_k^H v_k|``), the
    rank-one residues ``P_i`` as rows of ``pmat (n, rows cols)`` (oriented so that ``cols =
    min(nu, ny)``) and ``D`` in the same orientation.  ``pmat`` is empty when ``cond >= 1e8``.
    """
    n = wr.size
    lam = np.empty(n, dtype=np.complex128)
    dk = np.empty(n, dtype=np.complex128)
    for k in range(n):
        lam[k] = complex(wr[k], wi[k])
        s = 0.0
        for i in range(n):
            s += vl[i, k] * vr[i, k]
        dk[k] = s
    # A complex pair is stored as columns (Re v, Im v), the + sign first: u^H v of the pair.
    k = 0
    while k < n:
        if wi[k] > 0 and k + 1 < n:
            cross = 0.0
            for i in range(n):
                cross += vl[i, k] * vr[i, k + 1] - vl[i, k + 1] * vr[i, k]
            val = complex(dk[k].real + dk[k + 1].real, cross)
            dk[k] = val
            dk[k + 1] = val.conjugate()
            k += 2
        else:
            k += 1
    total = 0.0
    for k in range(n):
        mag = abs(dk[k])
        total += (1.0 / mag) ** 2  # inf for a zero (or underflowing) u^H v: not modal
    cond = math.sqrt(n * total)
    nu, ny = b.shape[1], c.shape[0]
    transposed = nu > ny
    rows, cols = (nu, ny) if transposed else (ny, nu)
    if not cond < 1e8:
        return lam, cond, np.zeros((0, rows * cols), dtype=np.complex128), rows, cols, \
            np.zeros((rows, cols), dtype=np.complex128)
    s_mat = np.dot(np.ascontiguousarray(vl.T), b)  # U^T B (real)
    xc = np.dot(c, vr)
    vib = np.empty((n, nu), dtype=np.complex128)  # V^-1 B = diag(1 / u_k^H v_k) U^H B
    cv = np.empty((ny, n), dtype=np.complex128)  # C V
    k = 0
    while k < n:
        if wi[k] > 0 and k + 1 < n:
            for j in range(nu):
                vib[k, j] = complex(s_mat[k, j], -s_mat[k + 1, j]) / dk[k]
                vib[k + 1, j] = complex(s_mat[k, j], s_mat[k + 1, j]) / dk[k + 1]
            for r in range(ny):
                cv[r, k] = complex(xc[r, k], xc[r, k + 1])
                cv[r, k + 1] = complex(xc[r, k], -xc[r, k + 1])
            k += 2
        else:
            for j in range(nu):
                vib[k, j] = s_mat[k, j] / dk[k]
            for r in range(ny):
                cv[r, k] = xc[r, k]
            k += 1
    pmat = np.empty((n, rows * cols), dtype=np.complex128)
    dd = np.empty((rows, cols), dtype=np.complex128)
    for r in range(rows):
        for s in range(cols):
            dd[r, s] = d[s, r] if transposed else d[r, s]
    for i in range(n):
        for r in range(rows):
            for s in range(cols):
                pmat[i, r * cols + s] = vib[i, r] * cv[s, i] if transposed else cv[r, i] * vib[i, s]
    return lam, cond, pmat, rows, cols, dd


@_jit
def _top_eigenvalue(gram):
    """Largest eigenvalue of a small Hermitian positive semi-definite matrix (as norms._sqrt_lambda_max)."""
    size = gram.shape[0]
    if size == 1:
        return gram[0, 0].real
    if size == 2:
        d0, d1 = gram[0, 0].real, gram[1, 1].real
        e01 = gram[0, 1]
        half = 0.5 * (d0 - d1)
        return 0.5 * (d0 + d1) + math.sqrt(half * half + (e01.real ** 2 + e01.imag ** 2))
    if size == 3:
        # The trigonometric solution of the characteristic cubic.
        d0, d1, d2 = gram[0, 0].real, gram[1, 1].real, gram[2, 2].real
        e01, e02, e12 = gram[0, 1], gram[0, 2], gram[1, 2]
        s01 = e01.real ** 2 + e01.imag ** 2
        s02 = e02.real ** 2 + e02.imag ** 2
        s12 = e12.real ** 2 + e12.imag ** 2
        q = (d0 + d1 + d2) / 3.0
        a0, a1, a2 = d0 - q, d1 - q, d2 - q
        p2 = (a0 * a0 + a1 * a1 + a2 * a2 + 2.0 * (s01 + s02 + s12)) / 6.0
        if not p2 > 0.0:
            return q
        p = math.sqrt(p2)
        det = a0 * a1 * a2 + 2.0 * (e01 * e12 * e02.conjugate()).real - a0 * s12 - a1 * s02 - a2 * s01
        r = min(1.0, max(-1.0, det / (2.0 * p2 * p)))
        return q + 2.0 * p * math.cos(math.acos(r) / 3.0)
    return np.linalg.eigvalsh(gram)[-1]


@_jit
def fast_modal(omega, lam, pmat, rows, cols, dd, has_d):
    """``sigma_max(G(j omega))`` for a vector of frequencies from the pole-residue data."""
    k_count, n = omega.size, lam.size
    res = np.empty((k_count, n), dtype=np.complex128)
    for k in range(k_count):
        jw = 1j * omega[k]
        for i in range(n):
            res[k, i] = 1.0 / (jw - lam[i])
    flat = np.dot(res, pmat)  # row k: M_k = sum_i res_ki P_i
    out = np.empty(k_count)
    gram = np.empty((cols, cols), dtype=np.complex128)
    for k in range(k_count):
        m = flat[k].reshape((rows, cols))
        if has_d:
            m = m + dd
        # M^T conj(M) = conj(M^H M): the same eigenvalues.
        for p in range(cols):
            for q in range(p, cols):
                acc = 0j
                for r in range(rows):
                    acc += m[r, p] * m[r, q].conjugate()
                gram[p, q] = acc
                gram[q, p] = acc.conjugate()
        out[k] = math.sqrt(max(_top_eigenvalue(gram), 0.0))
    return out


@_jit
def local_peaks(lam, pmat, rows, cols, dd, has_d, center, step, tol, points, rounds):
    """Local maxima of ``sigma_max(G(j |omega|))`` near ``center``: ``norms._local_peaks`` on :func:`fast_modal`."""
    half = points // 2
    count = center.size
    cs, ss = center.copy(), step.copy()
    best_w, best_v = np.abs(center), np.full(count, -np.inf)
    active = np.ones(count, dtype=np.bool_)
    for it in range(rounds):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        grid = np.empty(idx.size * points)
        for row in range(idx.size):
            i = idx[row]
            for p in range(points):
                grid[row * points + p] = abs(cs[i] + ss[i] * (p - half))
        vals = fast_modal(grid, lam, pmat, rows, cols, dd, has_d)
        for row in range(idx.size):
            i = idx[row]
            off = row * points
            km = 0
            for p in range(1, points):
                if vals[off + p] > vals[off + km]:
                    km = p
            if vals[off + km] > best_v[i]:
                best_v[i], best_w[i] = vals[off + km], grid[off + km]
            x_k = cs[i] + (km - half) * ss[i]
            if 0 < km < points - 1:
                fm, f0, fp = vals[off + km - 1], vals[off + km], vals[off + km + 1]
                curv = fm - 2.0 * f0 + fp
                if curv < 0:
                    shift = 0.5 * (fm - fp) / curv
                    cs[i] = x_k + shift * ss[i]
                    ss[i] = 0.5 * max(abs(shift), 1.0 / points) * ss[i]
                    if it >= 1 and -0.125 * (fm - fp) ** 2 / curv <= 0.01 * tol * abs(f0):
                        active[i] = False  # done: the parabola promises no gain worth a round
                    continue
            cs[i] = x_k  # maximum at the window's edge (or flat): slide the window
    return best_w, best_v


@_jit
def initial_peak(lam, pmat, rows, cols, dd, has_d, tol):
    """A frequency at (or near) the largest peak: ``norms._initial_peak`` on the compiled search."""
    upper = np.flatnonzero(lam.imag >= 0)
    w0 = np.zeros(upper.size + 1)
    for k in range(upper.size):
        w0[k + 1] = lam[upper[k]].imag
    v0 = fast_modal(w0, lam, pmat, rows, cols, dd, has_d)
    k0 = int(np.argmax(v0))
    scale0 = np.min(np.abs(1j * w0[k0] - lam))
    k1 = -1
    for k in range(w0.size):
        if abs(w0[k] - w0[k0]) > 2.0 * scale0 and (k1 < 0 or v0[k] > v0[k1]):
            k1 = k
    picks = 2 if k1 >= 0 and v0[k1] >= 0.9 * v0[k0] else 1
    wc = np.empty(picks)
    wc[0] = w0[k0]
    if picks == 2:
        wc[1] = w0[k1]
    steps = np.empty(picks)
    for p in range(picks):
        steps[p] = max(0.25 * np.min(np.abs(1j * wc[p] - lam)), 1e-300)
    w, v = local_peaks(lam, pmat, rows, cols, dd, has_d, wc, steps, tol, 9, 8)
    k = int(np.argmax(v))
    return w[k] if v[k] >= v0[k0] else w0[k0]


@_jit
def exact_dense(omega, a, b, c, d):
    """``sigma_max(C (j omega I - A)^-1 B + D)`` from an LU solve and a singular value decomposition."""
    n = a.shape[0]
    m = np.empty((n, n), dtype=np.complex128)
    for i in range(n):
        for j in range(n):
            m[i, j] = -a[i, j]
        m[i, i] += 1j * omega
    x = np.linalg.solve(m, b.astype(np.complex128))
    g = np.dot(c, np.ascontiguousarray(x.real)) + d + 1j * np.dot(c, np.ascontiguousarray(x.imag))
    if g.size == 0:
        return 0.0
    return np.linalg.svd(g, full_matrices=False)[1][0]


@_jit
def hamiltonian(ash, bm, cm, dm, g, out):
    """``H(g)`` into ``out (2n, 2n)``, as the closure in ``norms.sigma_hinf_norm``.

    With ``R = D'D - g^2 I``: ``[[A - B R^-1 D'C, -g B R^-1 B'], [(C'D R^-1 D'C - C'C) / g, -(...)']]``.
    """
    n, nu = ash.shape[0], bm.shape[1]
    dt = np.ascontiguousarray(dm.T)
    r = np.dot(dt, dm)
    for i in range(nu):
        r[i, i] -= g * g
    rhs = np.empty((nu, 2 * n))
    rhs[:, :n] = np.dot(dt, cm)
    rhs[:, n:] = bm.T
    e = np.linalg.solve(r, rhs)
    e_dc = np.ascontiguousarray(e[:, :n])
    e_b = np.ascontiguousarray(e[:, n:])
    h11 = ash - np.dot(bm, e_dc)
    ct = np.ascontiguousarray(cm.T)
    out[:n, :n] = h11
    out[:n, n:] = (-g) * np.dot(bm, e_b)
    out[n:, :n] = (np.dot(np.dot(ct, dm), e_dc) - np.dot(ct, cm)) / g
    out[n:, n:] = -h11.T
    return out


@_jit
def square_reduced(h, start, explicit, iso_tol):
    """The isotropic Arnoldi process of ``norms._square_reduced_eigenvalues`` on ``N = H^2``.

    Returns ``(W, ||N||_F, status)`` (``W`` upper Hessenberg ``n x n`` with ``eig(W) = eig(H^2)``
    when ``status == SQUARE_OK``).  ``explicit``: form ``N``; otherwise apply ``H`` twice (then the
    scale is ``||H||_F^2 >= ||N||_F``).
    """
    n2 = h.shape[0]
    n = n2 // 2
    empty = np.zeros((0, 0))
    if explicit:
        nmat = np.dot(h, h)
        nnorm = np.sqrt(np.sum(nmat * nmat))
    else:
        nmat = h
        nnorm = np.sum(h * h)
    if not np.isfinite(nnorm):
        return empty, nnorm, SQUARE_LOST
    if nnorm == 0.0:
        return empty, nnorm, SQUARE_ZERO
    basis = np.zeros((n2, n2))  # rows q_0, J q_0, q_1, J q_1, ...  (J = [[0, I], [-I, 0]])
    coef = np.zeros((n2, n))  # column k: N q_k on the basis rows (odd rows: the dropped J Q parts)
    basis[0] = start
    for k in range(n):
        j = 2 * k
        q = basis[j]
        basis[j + 1, :n] = q[n:]
        basis[j + 1, n:] = -q[:n]
        w = _mv(nmat, q) if explicit else _mv(h, _mv(h, q))
        if k + 1 == n:
            coef[:, k] = _mv(basis, w)
            break
        bk = basis[: j + 2]
        hc = _mv(bk, w)  # classical Gram-Schmidt, twice
        w -= _vm(hc, bk)
        h2 = _mv(bk, w)
        w -= _vm(h2, bk)
        coef[: j + 2, k] = hc + h2
        beta = math.sqrt(np.dot(w, w))
        if not beta > 1e-14 * nnorm:
            return empty, nnorm, SQUARE_RESTART
        coef[j + 2, k] = beta
        basis[j + 2] = w / beta
    dropped = 0.0
    for i in range(1, n2, 2):
        for k in range(n):
            dropped = max(dropped, abs(coef[i, k]))
    if dropped > iso_tol * nnorm:
        return empty, nnorm, SQUARE_LOST
    w_mat = np.empty((n, n))
    for i in range(n):
        w_mat[i] = coef[2 * i]
    return w_mat, nnorm, SQUARE_OK


@_jit
def first_pass(wr, wi, vl, vr, a, b, c, d, dnorm, tol, start, explicit, iso_tol):
    """The usual course of ``norms._hinf_shifted`` up to the certificate, in one call.

    :func:`modal_setup`, :func:`initial_peak`, the lower bound ``lb = max(exact, ||D||)`` and
    :func:`square_reduced` on ``H((1 + 2 tol) lb)``.  Returns ``(lam, cond, pmat, rows, cols, dd,
    lb, W, ||N||, status)``; ``lb = -1`` when the modal form is not usable (then nothing else was
    done), ``status = -1`` when ``lb == 0``.
    """
    lam, cond, pmat, rows, cols, dd = modal_setup(wr, wi, vl, vr, b, c, d)
    empty = np.zeros((0, 0))
    if not cond < 1e8:
        return lam, cond, pmat, rows, cols, dd, -1.0, empty, 0.0, SQUARE_LOST
    has_d = False
    for x in d.ravel():
        if x != 0.0:
            has_d = True
    w_peak = initial_peak(lam, pmat, rows, cols, dd, has_d, tol)
    lb = max(exact_dense(w_peak, a, b, c, d), dnorm)
    if lb == 0.0:
        return lam, cond, pmat, rows, cols, dd, lb, empty, 0.0, -1
    n = a.shape[0]
    h = hamiltonian(a, b, c, d, (1.0 + 2.0 * tol) * lb, np.empty((2 * n, 2 * n)))
    w_mat, nnorm, status = square_reduced(h, start, explicit, iso_tol)
    return lam, cond, pmat, rows, cols, dd, lb, w_mat, nnorm, status
