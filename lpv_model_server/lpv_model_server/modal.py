"""Modal canonical form, eq. (2)-(3) of Al-Jiboory et al. (2017).

A model ``(A, B, E, C, D)`` is transformed by ``x = T z`` into

* a rigid-body partition (the states listed in ``rigid_states``), kept apart
  and expressed in physical coordinates: its basis is normalised so that the
  rigid states of ``x`` equal the rigid coordinates of ``z`` on that
  invariant subspace (``T[rigid, :n_rigid] = I``).  Its eigenvalues are the
  ``n_rigid`` eigenvalues with the largest participation (Perez-Arriaga
  participation factors ``p_sk = w_k[s] v_k[s]``) in the rigid states.
* aeroelastic blocks: ``[[a, b], [-b, a]]`` with ``b > 0`` for each complex
  pair ``a +- jb`` and ``[lambda]`` for each real eigenvalue, ordered by natural
  frequency ``|lambda|``.

Normalisation of the basis freedom
----------------------------------
A complex pair's real basis is fixed up to ``rho * R(theta)`` (the block
commutes with every scaled rotation); a real mode's up to a non-zero scalar.
With ``beta = w [B E]`` (left eigenvector row, ``w v = 1``) and
``gamma = C v`` the block's input rows are ``[2 Re beta; -2 Im beta]`` and its
output columns ``[Re gamma, Im gamma]``.  We fix

* the scale so that ``||[B_j E_j]||_F = ||C_j||_F`` (input/output balanced);
* the rotation so that the first input row carries the largest possible
  energy (``sum(beta_k^2)`` real positive), with the sign that makes the
  largest-magnitude entry of that row positive.

A real mode's scale is balanced the same way and its sign makes the
largest-magnitude input entry positive.  A mode with no input or no output
(``||beta|| ||gamma||`` negligible) gets a unit-norm eigenvector instead, phased by
itself: ``sum(v^2)`` real positive and the largest-magnitude entry of ``Re v``
positive (its input row or output column is zero or rounding noise, so it cannot
fix the phase; the mode is invisible in the transfer function either way).
Alignment (:mod:`.alignment`) then matches each block's rotation/sign to its
neighbour's so that elementwise interpolation is smooth.

Edge cases (decided once)
-------------------------
* Repeated eigenvalues (relative separation below ``repeat_tol``) and
  nearly defective ones (eigenvalue condition ``1/s_k`` above ``cond_limit``)
  raise :class:`ModalFormError` naming the grid point and the eigenvalue: the
  modal basis is then not unique and cannot be aligned.
* Real (non-oscillatory) modes are 1x1 blocks.  A mode that changes from
  complex to real along the grid is detected by the alignment, which raises.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from ._blas import single_blas_thread
from .distributed import IN_PROCESS, Executor
from .errors import ModalFormError
from .model import ModelSet, StateSpaceModel

__all__ = ["ModalModel", "block_to_complex", "complex_to_block", "modal_form", "modal_form_set"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


def block_to_complex(bj: FloatArray, cj: FloatArray) -> tuple[ComplexArray, ComplexArray]:
    """Complex input row ``beta`` and output column ``gamma`` of one modal block.

    For a 2x2 block ``[[a, b], [-b, a]]`` with input rows ``bj`` (2, k) and
    output columns ``cj`` (ny, 2), the transfer function is
    ``gamma beta / (s - lambda) + conj(...)`` with ``lambda = a + jb``.  For a
    1x1 block (real mode) the returned vectors are ``bj[0] / sqrt(2)`` and
    ``cj[:, 0] / sqrt(2)`` so that the same two-term formula holds.
    """
    if bj.shape[0] == 2:
        return (bj[0] - 1j * bj[1]) / 2.0, cj[:, 0] + 1j * cj[:, 1]
    s = np.sqrt(0.5)
    return bj[0].astype(complex) * s, cj[:, 0].astype(complex) * s


def complex_to_block(beta: ComplexArray, gamma: ComplexArray, size: int) -> tuple[FloatArray, FloatArray]:
    """Inverse of :func:`block_to_complex`: real input rows and output columns."""
    if size == 2:
        return np.vstack([2.0 * beta.real, -2.0 * beta.imag]), np.column_stack([gamma.real, gamma.imag])
    s = np.sqrt(2.0)
    return (beta.real * s)[None, :], (gamma.real * s)[:, None]


@dataclass(frozen=True, eq=False)
class ModalModel:
    """One model in modal canonical form, eq. (2)-(3).

    Attributes
    ----------
    model : StateSpaceModel
        The model in modal coordinates ``z``: the rigid partition first
        (``n_rigid`` states), then the aeroelastic blocks in order.
    n_rigid : int
        Number of rigid-body states (0 when none were given).
    block_sizes : tuple of int
        Size (2 or 1) of each aeroelastic block, in state order.
    eigenvalues : ndarray of complex, shape (m,)
        ``a + jb`` (``b > 0``) of each 2x2 block, ``lambda`` of each 1x1 block (rad/s).
    rigid_eigenvalues : ndarray of complex, shape (n_rigid,)
        Eigenvalues of the rigid partition.
    transform : ndarray, shape (n, n)
        ``T`` with ``x = T z``.
    parameter : float
        Scheduling parameter of the grid point of a 1-D set (NaN when unknown or on N-D sets).
    point : tuple of float
        Scheduling parameters of the grid point, one per axis (empty when unknown).
    """

    model: StateSpaceModel
    n_rigid: int
    block_sizes: tuple[int, ...]
    eigenvalues: ComplexArray
    rigid_eigenvalues: ComplexArray
    transform: FloatArray
    parameter: float = float("nan")
    point: tuple[float, ...] = ()

    @property
    def n_modes(self) -> int:
        """Number of aeroelastic modes ``m``."""
        return len(self.block_sizes)

    @property
    def block_offsets(self) -> tuple[int, ...]:
        """First state index of each aeroelastic block."""
        offs = np.cumsum((self.n_rigid, *self.block_sizes))[:-1]
        return tuple(int(o) for o in offs)

    def block(self, j: int) -> slice:
        """State slice of aeroelastic block ``j``."""
        o = self.block_offsets[j]
        return slice(o, o + self.block_sizes[j])

    @property
    def aero_slice(self) -> slice:
        """State slice of the whole aeroelastic partition."""
        return slice(self.n_rigid, self.model.n_states)

    def aeroelastic(self) -> StateSpaceModel:
        """The aeroelastic partition alone (rigid states removed), eq. (5)."""
        s = self.aero_slice
        m = self.model
        return StateSpaceModel(m.a[s, s], m.b[s], m.c[:, s], m.d, m.e[s],
                               state_names=m.state_names[s], input_names=m.input_names,
                               disturbance_names=m.disturbance_names, output_names=m.output_names)

    def with_model(self, model: StateSpaceModel, *, block_sizes: Sequence[int] | None = None,
                   eigenvalues: ComplexArray | None = None) -> ModalModel:
        """Copy with another modal-coordinate model (e.g. after permutation or truncation)."""
        return ModalModel(model, self.n_rigid, tuple(self.block_sizes if block_sizes is None else block_sizes),
                          self.eigenvalues if eigenvalues is None else eigenvalues,
                          self.rigid_eigenvalues, self.transform, self.parameter, self.point)


def _fmt(lam: complex) -> str:
    """An eigenvalue as text: ``-1`` or ``-0.5+9j`` (6 significant digits)."""
    z = complex(lam)
    return f"{z.real:.6g}" if z.imag == 0 else f"{z.real:.6g}{z.imag:+.6g}j"


def _check_spectrum(lam: ComplexArray, heads: NDArray[np.intp], s_h: FloatArray, where: str, repeat_tol: float,
                    cond_limit: float) -> None:
    """Refuse a nearly defective or repeated eigenvalue: ``lam`` (n,) every eigenvalue, ``heads`` (h,) the index
    of each real one and of each pair's upper member, ``s_h`` (h,) their reciprocal condition numbers.

    A pair's lower member has its upper member's condition and mirrored distances, and follows it in
    LAPACK's order, so testing the heads against the whole spectrum finds the first failing eigenvalue.
    """
    mag = np.abs(lam)
    lh = lam[heads]
    sep = np.abs(lh[:, None] - lam)
    sep[np.arange(heads.size), heads] = np.inf
    tol = repeat_tol * np.maximum(mag[heads], 1e-12 * max(float(mag.max()), 1e-300))
    bad = (s_h * cond_limit < 1.0) | (sep.min(axis=1) <= tol)
    if not bad.any():
        return
    k = int(np.argmax(bad))  # the first eigenvalue (in LAPACK's order) that fails either test is the one reported
    cond = 1.0 / max(float(s_h[k]), 1e-300)
    if cond > cond_limit:
        raise ModalFormError(
            f"{where}eigenvalue {_fmt(lh[k])} is nearly defective (condition {cond:.3g} "
            f"> {cond_limit:.3g}); the model cannot be block-diagonalised reliably")
    j = int(np.argmin(sep[k]))
    raise ModalFormError(
        f"{where}eigenvalue {_fmt(lh[k])} is repeated (also {_fmt(lam[j])}); a modal basis is not unique "
        "and cannot be aligned")


def _rigid_selection(pair: NDArray[np.bool_], part: FloatArray, n_rigid: int, where: str) -> NDArray[np.bool_]:
    """Pick real modes and whole pairs (``pair`` (h,) true for a pair), ``n_rigid`` states in all, in order of
    decreasing participation ``part`` (h,) in the rigid states; a mode that would overshoot is passed over."""
    chosen = np.zeros(pair.size, dtype=bool)
    count = 0
    for k in np.argsort(-part, kind="stable"):
        size = 2 if pair[k] else 1
        if count + size <= n_rigid:
            chosen[k] = True
            count += size
            if count == n_rigid:
                return chosen
    raise ModalFormError(f"{where}cannot pick {n_rigid} rigid-body eigenvalues without splitting a complex pair")


@functools.cache
def _lapack() -> Any:  # scipy has no type information
    """:mod:`scipy.linalg.lapack`, imported on first use: importing :mod:`scipy.linalg` costs about 0.25 s,
    which ``lpv-grid --help`` and the commands that never reach a modal form should not pay."""
    import scipy.linalg.lapack

    return scipy.linalg.lapack


@functools.lru_cache(maxsize=32)
def _workspace(n: int) -> int:
    """LAPACK workspace for :func:`_eigen` at order ``n``: the larger of dgeev's (right vectors) and dgetri's
    optimal sizes, by their own queries.  dgeev's blocked Hessenberg reduction makes it 1.3x faster at
    n = 408 than the wrapper's minimal default (bench/bench_modal.py)."""
    geev, info_geev = _lapack().dgeev_lwork(n, compute_vl=0, compute_vr=1)
    getri, info_getri = _lapack().dgetri_lwork(n)
    sizes = [int(np.real(x)) for x, info in ((geev, info_geev), (getri, info_getri)) if info == 0]
    return max(4 * n, 1, *sizes)


def _inverse(m: FloatArray, lwork: int) -> FloatArray | None:
    """``m^-1`` by LAPACK's dgetrf and dgetri (``lwork`` dgetri's workspace; no wrapper checks, which cost
    more than the inverse of a small matrix), or ``None`` if ``m`` is exactly singular."""
    lu, piv, info = _lapack().dgetrf(m)
    if info != 0:
        return None
    inv, info = _lapack().dgetri(lu, piv, lwork=lwork)
    return inv if info == 0 else None


def _eigen(a: FloatArray, where: str) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Real and imaginary parts of the eigenvalues, the right eigenvectors ``P`` in LAPACK's real storage
    and ``Q = P^-1``.

    dgeev stores a conjugate pair ``(k, k + 1)`` (upper member first) as ``v_k = p_k + j p_(k+1)``,
    ``v_(k+1) = conj(v_k)``, so ``V = P M`` with ``M``'s pair block ``[[1, 1], [j, -j]]`` and the dual rows
    ``W = V^-1 = M^-1 Q``: ``w_k = (q_k - j q_(k+1)) / 2`` from the rows ``q`` of ``Q``, and ``w = q_k`` for a
    real mode.  These are the left eigenvectors scaled so that ``w_k v_k = 1``, which is the scaling every
    use here needs, from one real inverse instead of dgeev's own left vectors or a complex inverse.  ``a`` is
    a validated, finite float64 matrix, so scipy's wrapper checks are skipped.  A nearly defective matrix
    has a nearly singular ``P``; :func:`_check_spectrum` refuses it from the same numbers.
    """
    wr, wi, _vl, p, info = _lapack().dgeev(a, compute_vl=0, compute_vr=1, lwork=_workspace(a.shape[0]))
    if info != 0:
        raise ModalFormError(f"{where}the eigenvalue problem did not converge (LAPACK dgeev info = {info})")
    q = _inverse(p, _workspace(a.shape[0]))
    if q is None:
        raise ModalFormError(f"{where}the eigenvectors are linearly dependent (a defective eigenvalue); the model "
                             "cannot be block-diagonalised")
    return wr, wi, p, q


def _odd_factor(v: ComplexArray) -> complex:
    """The factor ``f`` of a mode with no input or no output, ``v`` its eigenvector from LAPACK (unit Euclidean
    norm, which ``v' = f v`` keeps): ``sum(v'^2)`` real positive and the largest-magnitude entry of ``Re v'``
    positive (a real mode: only the sign; a circular one, ``sum(v^2) = 0``, keeps LAPACK's phase)."""
    rot = complex(np.exp(-0.5j * np.angle(np.sum(v * v))))  # angle(0) = 0: no rotation when it is not defined
    ref = (v * rot).real
    return -rot if ref[int(np.argmax(np.abs(ref)))] < 0 else rot


class _Layout(NamedTuple):
    """Where the aeroelastic blocks of one sequence of block kinds go, after the rigid states (arrays read-only).

    A block's states are P's columns ``idx = repeat(k, size) + offset`` (a pair's ``k, k + 1``, a real mode's
    ``k``) and, swapped, ``idx_sw = repeat(k + pair, size) - offset``; :func:`modal_form` combines them with
    ``sign``.
    """

    size: NDArray[np.intp]    # (m,) 1 for a real mode, 2 for a pair
    offset: NDArray[np.intp]  # (n - n_rigid,) 0 on a block's first state, 1 on a pair's second
    sign: FloatArray          # (n - n_rigid,) -1 on a pair's first state, +1 on its second, 0 on a real mode
    pairs: NDArray[np.intp]   # the pairs among the m blocks
    diag: NDArray[np.intp]    # (n - n_rigid,) flat indices in the (n, n) state matrix of the blocks' diagonals
    upper: NDArray[np.intp]   # flat index of each pair's entry (first, second) ...
    lower: NDArray[np.intp]   # ... and (second, first)
    names: tuple[str, ...]    # modal state names, block after block: mode<j>, or mode<j>_re and mode<j>_im


@functools.lru_cache(maxsize=64)
def _layout(real_key: bytes, n_rigid: int) -> _Layout:
    """The :class:`_Layout` of the blocks whose kinds are ``real_key`` (``real.tobytes()``: one byte per block,
    1 for a real mode) after ``n_rigid`` rigid states.  Grid points share layouts, so this is cached."""
    real = np.frombuffer(real_key, dtype=np.bool_)
    size = np.where(real, 1, 2)
    first = np.cumsum(size) - size  # first state of each block, counted after the rigid ones
    offset = np.arange(int(size.sum())) - np.repeat(first, size)
    sign = (2.0 * offset - 1.0) * np.repeat(~real, size)
    n = n_rigid + offset.size
    pf = n_rigid + first[~real]
    names = tuple(name for j, r in enumerate(real.tolist())
                  for name in ((f"mode{j}",) if r else (f"mode{j}_re", f"mode{j}_im")))
    out = _Layout(size, offset, sign, np.flatnonzero(~real), np.arange(n_rigid, n) * (n + 1), pf * (n + 1) + 1,
                  pf * (n + 1) + n, names)
    for arr in out[:-1]:
        arr.setflags(write=False)
    return out


def _normalising_factors(xk: FloatArray, xm: FloatArray, out_sq: FloatArray) -> tuple[ComplexArray, NDArray[np.bool_]]:
    """The factor ``f_k`` of each mode's right eigenvector (``v' = f v``, ``w' = w / f``) that fixes its basis
    freedom per the module's normalisation, and the modes without input or output (``odd``), whose factor
    :func:`_odd_factor` gives instead.

    Before scaling (``f = 1``) a pair's input rows are ``[2 Re beta; -2 Im beta] = [xk; xm]``, the rows ``k`` and
    ``k + 1`` of ``Q [B E]``, and a real mode's is ``xk`` (its ``xm`` is zero): ``xk, xm`` (m, nu + nw).  ``out_sq``
    (m,) is the squared norm of its output columns.  Scaling by ``f`` divides the rows by ``|f|`` and multiplies
    the columns by it, so ``|f| = sqrt(|[xk; xm]| / |C_j|)`` balances them; with ``beta ~ xk - j xm``, the phase
    makes ``sum(beta'^2)`` real positive with the largest input entry positive.
    """
    kk, mm, km = (np.einsum("ij,ij->i", x, y) for x, y in ((xk, xk), (xm, xm), (xk, xm)))
    in_norm, ng = np.sqrt(kk + mm), np.sqrt(out_sq)
    odd = in_norm * ng <= 1e-14 * np.maximum(np.maximum(in_norm, ng), 1e-300) ** 2
    scale = np.sqrt(in_norm / np.where(odd, 1.0, ng))  # ng > 0 where not odd
    # sum(beta^2) ~ kk - mm - 2j km, so the rotation is exp(j half) with half its half angle; a real mode's
    # (km = mm = 0) is 1, its sign the only freedom.  Re(beta / rot) ~ xk cos(half) - xm sin(half).
    half = 0.5 * np.arctan2(-2.0 * km, kk - mm)
    cos, sin = np.cos(half), np.sin(half)
    ref = xk * cos[:, None] - xm * sin[:, None]
    top = ref[np.arange(ref.shape[0]), np.argmax(np.abs(ref), axis=1)]
    scale[top < 0] *= -1.0
    return (cos + 1j * sin) * scale, odd


@single_blas_thread
def modal_form(model: StateSpaceModel, *, rigid_states: Sequence[int] = (), parameter: float = float("nan"),
               point: Sequence[float] | None = None,
               where: str = "", repeat_tol: float = 1e-9, cond_limit: float = 1e10) -> ModalModel:
    """Transform one model into modal canonical form, eq. (2)-(3).

    Parameters
    ----------
    model : StateSpaceModel
        Model in physical coordinates.
    rigid_states : sequence of int, keyword-only
        Indices of rigid-body states kept apart from the aeroelastic modes.
    parameter : float, keyword-only
        Scheduling parameter of this point (1-D sets), recorded in the result.
    point : sequence of float, optional, keyword-only
        Scheduling parameters of this point, one per axis (default ``(parameter,)``).
    where : str, keyword-only
        Location prefix for error messages (``"grid point 3: "``).
    repeat_tol : float, keyword-only
        Relative eigenvalue separation below which eigenvalues count as repeated.
    cond_limit : float, keyword-only
        Largest accepted eigenvalue condition number ``1 / |w_k v_k|`` (unit vectors).

    Returns
    -------
    ModalModel

    Raises
    ------
    ModalFormError
        For repeated or nearly defective eigenvalues, or an unusable rigid partition.
    """
    a = model.a
    n = a.shape[0]
    rigid = list(rigid_states)
    nr = len(rigid)
    wr, wi, p, q = _eigen(a, where)
    lam = wr + 1j * wi
    # One head per real mode or conjugate pair (the pair's upper member k, stored first by LAPACK, with its
    # mate k + 1; a real mode is its own mate): v = p_k + j p_(k+1), w = (q_k - j q_(k+1)) / 2 (v = p_k, w = q_k
    # if real), see _eigen.  Everything below works on P and Q's columns and rows.
    heads = np.nonzero(wi >= 0)[0]
    pair = wi[heads] > 0
    mate = heads + pair
    half = np.where(pair, 0.5, 1.0)
    # s_k = |w_k v_k| / (|w_k| |v_k|) with w_k v_k = 1: the reciprocal of eigenvalue k's condition number.
    pn = np.einsum("ij,ij->j", p, p)
    qn = np.einsum("ij,ij->i", q, q)
    s_h = 1.0 / (half * np.sqrt((pn[heads] + pair * pn[mate]) * (qn[heads] + pair * qn[mate])))
    _check_spectrum(lam, heads, s_h, where, repeat_tol, cond_limit)
    if rigid:
        qs, ps = q[:, rigid], p[rigid].T  # (n, n_rigid): w_k and v_k on the rigid states
        w_r = half[:, None] * (qs[heads] - 1j * (qs[mate] * pair[:, None]))
        v_r = ps[heads] + 1j * (ps[mate] * pair[:, None])
        is_rigid = _rigid_selection(pair, np.abs(w_r * v_r).sum(axis=1), nr, where)
        cand = np.nonzero(~is_rigid)[0]
    else:
        cand = np.arange(heads.size)
    lc = lam[heads[cand]]
    aero = cand[np.lexsort((lc.imag, np.abs(lc)))]  # by |lambda|, then Im lambda
    ka, ma, has_mate = heads[aero], mate[aero], pair[aero]
    lay = _layout((~has_mate).tobytes(), nr)
    be = np.concatenate((model.b, model.e), axis=1)
    qb = q @ be  # (n, nu + nw): rows q_k [B E]
    pc = model.c @ p  # (ny, n): columns C p_k
    pcn = np.einsum("ij,ij->j", pc, pc)
    f, odd = _normalising_factors(qb[ka], qb[ma] * has_mate[:, None], pcn[ka] + has_mate * pcn[ma])
    for i in np.flatnonzero(odd):  # no input or no output through this mode: the rules' special case
        f[i] = _odd_factor(p[:, ka[i]] + 1j * p[:, ma[i]] * has_mate[i])
    # A pair's columns of T are Re(f v) = fr p_k - fi p_(k+1) and Im(f v) = fi p_k + fr p_(k+1), its rows of T^-1
    # their duals 2 Re(w / f) = gr q_k + gi q_(k+1) and -2 Im(w / f) = -gi q_k + gr q_(k+1) (g = 1 / f; f p_k and
    # g q_k for a real mode), since x = 2 Re(w x) Re v - 2 Im(w x) Im v on a pair's plane.  With idx (k, k + 1) and
    # idx_sw (k + 1, k) per pair: T's columns are fr P[:, idx] + sign fi P[:, idx_sw], T^-1's rows
    # gr Q[idx] - sign gi Q[idx_sw]; C T and T^-1 [B E] follow from C P and Q [B E] the same way.
    fc = np.repeat(f, lay.size)
    gc = 1.0 / fc
    fr, fi, gr, gi = fc.real, fc.imag * lay.sign, gc.real[:, None], (gc.imag * -lay.sign)[:, None]
    idx = np.repeat(ka, lay.size) + lay.offset
    idx_sw = np.repeat(ma, lay.size) - lay.offset
    t = np.empty((n, n))
    bw = np.empty_like(qb)
    cm = np.empty_like(pc)
    t[:, nr:] = p.take(idx, axis=1) * fr + p.take(idx_sw, axis=1) * fi
    bw[nr:] = gr * qb.take(idx, axis=0) + gi * qb.take(idx_sw, axis=0)
    cm[:, nr:] = pc.take(idx, axis=1) * fr + pc.take(idx_sw, axis=1) * fi
    am = np.zeros((n, n))
    am.flat[lay.diag] = np.repeat(wr[ka], lay.size)
    wp = wi[ka[lay.pairs]]
    am.flat[lay.upper] = wp
    am.flat[lay.lower] = -wp
    if rigid:
        # A real basis of the rigid invariant subspace: Re and Im of each chosen mode's eigenvector (P's columns
        # k and k + 1; a real one contributes p_k), whose dual rows are Q's rows k and k + 1, then normalised to
        # the identity on the rigid states: T_r = basis S^-1 with S = basis[rigid], its dual rows S Q[...].
        # T^-1 A T_r has no aeroelastic rows (the columns span an invariant subspace).
        sel = np.nonzero(is_rigid)[0]
        src_r = np.concatenate([heads[sel], mate[sel][pair[sel]]])
        sub = ps.T[:, src_r]
        sub_inv = _inverse(sub, max(nr, 1))
        # condition number in the 1-norm (within a factor n_rigid of the 2-norm one)
        if sub_inv is None or not np.abs(sub).sum(axis=0).max() * np.abs(sub_inv).sum(axis=0).max() <= cond_limit:
            raise ModalFormError(f"{where}the rigid states {tuple(rigid)} do not parametrise their invariant "
                                 "subspace (singular rigid basis)")
        t[:, :nr] = p[:, src_r] @ sub_inv
        rows = sub @ q[src_r]
        am[:nr, :nr] = rows @ (a @ t[:, :nr])
        bw[:nr] = rows @ be
        cm[:, :nr] = pc[:, src_r] @ sub_inv
        lr = lam[heads[sel]]
        rig_eigs = np.sort_complex(np.concatenate([lr, np.conj(lr[pair[sel]])]))
    else:
        rig_eigs = np.zeros(0, dtype=complex)
    nu = model.n_inputs
    bm, em = np.ascontiguousarray(bw[:, :nu]), np.ascontiguousarray(bw[:, nu:])
    names = tuple(model.state_names[k] for k in rigid) + lay.names
    if np.isfinite(bw).all() and np.isfinite(cm).all() and np.isfinite(am[:nr, :nr]).all():
        for arr in (am, bm, cm, em):
            arr.setflags(write=False)
        out = StateSpaceModel._trusted(am, bm, cm, model.d, em, model, state_names=names)
    else:  # overflow: the validating constructor names the matrix and the entry
        out = StateSpaceModel(am, bm, cm, model.d, em, state_names=names, input_names=model.input_names,
                              disturbance_names=model.disturbance_names, output_names=model.output_names,
                              where=where)
    pt = (float(parameter),) if point is None else tuple(float(x) for x in point)
    return ModalModel(out, nr, tuple(lay.size.tolist()), lam[ka], rig_eigs, t, float(parameter), pt)


@single_blas_thread
def modal_form_set(models: ModelSet, *, executor: Executor = IN_PROCESS, **options: float) -> tuple[ModalModel, ...]:
    """:func:`modal_form` at every grid point of a :class:`ModelSet` (one call per point on ``executor``)."""
    grid = models.grid
    points = [grid.point(i) for i in range(len(models))]
    over: dict[str, Sequence[object]] = {
        "model": list(models.models), "point": points, "where": [f"{grid.describe(i)}: " for i in range(len(models))],
        "parameter": [pt[0] if grid.ndim == 1 else float("nan") for pt in points]}
    return tuple(executor.map(modal_form, over, stage="modal form", rigid_states=models.rigid_states, **options))
