"""Modal alignment over the grid: Algorithm 1 and eq. (12) of Al-Jiboory et al. (2017).

Point 0 keeps its modes in natural-frequency order.  Walking along the grid,
the modes of point ``i + 1`` are matched to the already aligned modes of
point ``i`` by the sigma-shifted H2 or Hinf distance of eq. (12), permuted
accordingly, and each block's remaining basis freedom (a scaled rotation of a
complex pair, the sign of a real mode) is matched to its neighbour's, so that
the aligned matrices vary smoothly and can be interpolated elementwise.

Two matching strategies:

``"assignment"`` (default)
    The one-to-one assignment minimising the sum of distances
    (``scipy.optimize.linear_sum_assignment``, the Hungarian method).
``"greedy"``
    The paper's sequential matching: mode ``j = 0, 1, ...`` of point ``i``
    takes the nearest mode of point ``i + 1`` not yet taken.  (Algorithm 1 is
    only a figure in the paper; a pure row-wise arg-min could assign one
    mode twice, so each match removes the chosen mode.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.optimize
from numpy.typing import NDArray

from .errors import AlignmentError, InvalidValueError
from .modal import ModalModel, block_to_complex, complex_to_block, modal_form_set
from .model import ModelSet, StateSpaceModel
from .norms import Metric, modal_distances

__all__ = ["AlignmentResult", "align_modes", "auto_sigma", "permute_modes"]

FloatArray = NDArray[np.float64]
Strategy = Literal["assignment", "greedy"]

#: A match is flagged ambiguous when the second-best distance is below this multiple of the best.
AMBIGUITY_RATIO = 1.5


@dataclass(frozen=True, eq=False)
class AlignmentResult:
    """Result of :func:`align_modes`.

    Attributes
    ----------
    models : tuple of ModalModel
        Aligned modal models, one per grid point.
    parameter : ndarray (p,)
    permutations : ndarray of int, shape (p, m)
        ``permutations[i, j]`` is the index (in point ``i``'s own frequency
        order) of the mode that became aligned mode ``j``.
    eigenvalues : ndarray of complex, shape (p, m)
        Aligned eigenvalues (``Im >= 0``), rad/s.
    costs : ndarray, shape (p, m)
        Distance eq. (12) of each aligned mode to its match at the previous
        point (0 at point 0).
    margins : ndarray, shape (p, m)
        Second-best over best distance of that match (``inf`` at point 0).
    ambiguous : ndarray of bool, shape (p, m)
        ``margins < ambiguity_ratio``.
    metric : str
    sigma : float
        The shift used (rad/s).
    sigma_auto : bool
        Whether ``sigma`` was chosen automatically.
    strategy : str
    """

    models: tuple[ModalModel, ...]
    parameter: FloatArray
    permutations: NDArray[np.intp]
    eigenvalues: NDArray[np.complex128]
    costs: FloatArray
    margins: FloatArray
    ambiguous: NDArray[np.bool_]
    metric: str
    sigma: float
    sigma_auto: bool
    strategy: str

    @property
    def n_modes(self) -> int:
        """Number of aeroelastic modes ``m``."""
        return int(self.permutations.shape[1])


def aligned_models(aligned: AlignmentResult | Sequence[ModalModel],
                   sigma: float | None) -> tuple[tuple[ModalModel, ...], float]:
    """The aligned models and the shift to use: the given ``sigma``, else the alignment's (0 for bare models)."""
    if isinstance(aligned, AlignmentResult):
        return aligned.models, aligned.sigma if sigma is None else float(sigma)
    return tuple(aligned), 0.0 if sigma is None else float(sigma)


def auto_sigma(models: Sequence[ModalModel]) -> float:
    """Shift strictly greater than the largest positive modal real part over the set.

    ``sigma = 1.25 max(Re lambda)`` when some aeroelastic eigenvalue has a
    positive real part, else ``0`` (every mode is stable and the plain norms
    are defined).  The factor keeps the most unstable mode's shifted H2 norm
    finite and well conditioned.
    """
    top = max((float(np.max(m.eigenvalues.real)) for m in models if m.n_modes), default=0.0)
    return 1.25 * top if top > 0 else 0.0


def permute_modes(mm: ModalModel, order: Sequence[int]) -> ModalModel:
    """Reorder the aeroelastic blocks of a modal model (the rigid partition stays first)."""
    idx = list(range(mm.n_rigid))
    for j in order:
        s = mm.block(int(j))
        idx += list(range(s.start, s.stop))
    m = mm.model
    names = list(m.state_names[: mm.n_rigid])
    sizes = [mm.block_sizes[int(j)] for j in order]
    for k, size in enumerate(sizes):
        names += [f"mode{k}_re", f"mode{k}_im"] if size == 2 else [f"mode{k}"]
    new = StateSpaceModel(m.a[np.ix_(idx, idx)], m.b[idx], m.c[:, idx], m.d, m.e[idx], state_names=names,
                          input_names=m.input_names, disturbance_names=m.disturbance_names,
                          output_names=m.output_names)
    return mm.with_model(new, block_sizes=sizes, eigenvalues=mm.eigenvalues[list(order)])


def _match_basis(ref: ModalModel, cur: ModalModel) -> ModalModel:
    """Rotate (complex pair) or flip (real mode) each block of ``cur`` towards ``ref``'s.

    Minimises ``||[B_j E_j]' - [B_j E_j]_ref||_F^2 + ||C_j' - C_j,ref||_F^2`` over the
    block's rotation ``theta`` (closed form: ``e^{j theta} = z / |z|`` with
    ``z = 4 beta_ref^H beta + conj(gamma_ref^H gamma)``) or sign.  The block's
    scale stays as fixed by the modal-form normalisation.
    """
    m = cur.model
    b_all = np.hstack([m.b, m.e])
    rb_all = np.hstack([ref.model.b, ref.model.e])
    c_new = m.c.copy()
    b_new = b_all.copy()
    for j in range(cur.n_modes):
        s = cur.block(j)
        size = cur.block_sizes[j]
        beta, gamma = block_to_complex(b_all[s], m.c[:, s])
        rbeta, rgamma = block_to_complex(rb_all[s], ref.model.c[:, s])
        if size == 2:
            z = 4.0 * np.vdot(rbeta, beta) + np.conj(np.vdot(rgamma, gamma))
            rot = z / abs(z) if abs(z) > 0 else 1.0
            beta, gamma = beta * rot, gamma * np.conj(rot)
        elif (np.vdot(rbeta, beta) + np.vdot(rgamma, gamma)).real < 0:
            beta, gamma = -beta, -gamma
        b_new[s], c_new[:, s] = complex_to_block(beta, gamma, size)
    nu = m.n_inputs
    new = m.with_arrays(b=b_new[:, :nu], e=b_new[:, nu:], c=c_new)
    return cur.with_model(new)


def _assign(dist: FloatArray, strategy: Strategy, where: str) -> NDArray[np.intp]:
    m = dist.shape[0]
    if strategy == "assignment":
        finite = np.where(np.isfinite(dist), dist, 1e300)
        rows, cols = scipy.optimize.linear_sum_assignment(finite)
        perm = np.empty(m, dtype=np.intp)
        perm[rows] = cols
    elif strategy == "greedy":
        perm = np.empty(m, dtype=np.intp)
        free = np.ones(m, dtype=bool)
        for j in range(m):
            k = int(np.argmin(np.where(free, dist[j], np.inf)))
            perm[j] = k
            free[k] = False
    else:
        raise InvalidValueError(f"strategy={strategy!r}; expected 'assignment' or 'greedy'")
    bad = ~np.isfinite(dist[np.arange(m), perm])
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise AlignmentError(f"{where}aligned mode {j} has no mode of the same kind (complex pair / real) to "
                             "match: a mode changes between oscillatory and real (mode veering, not supported)")
    return perm


def align_modes(models: ModelSet | Sequence[ModalModel], *, metric: Metric = "h2", sigma: float | None = None,
                strategy: Strategy = "assignment", inputs: Literal["control", "disturbance", "all"] = "all",
                ambiguity_ratio: float = AMBIGUITY_RATIO, tol: float = 1e-8) -> AlignmentResult:
    """Align the aeroelastic modes of every grid point, Algorithm 1 / eq. (12).

    Parameters
    ----------
    models : ModelSet or sequence of ModalModel
        The set (brought into modal form first) or modal models in grid order.
    metric : {"h2", "hinf"}, keyword-only
        Distance of eq. (12): sigma-shifted H2 (eq. 8) or Hinf (eq. 10) norm.
    sigma : float, optional, keyword-only
        Shift (rad/s).  ``None`` chooses :func:`auto_sigma`; a given value must
        exceed every modal real part.
    strategy : {"assignment", "greedy"}, keyword-only
    inputs : {"control", "disturbance", "all"}, keyword-only
        Input channels of the modal transfer functions compared (default both
        ``u`` and ``w``).
    ambiguity_ratio : float, keyword-only
        Second-best / best distance ratio below which a match is flagged.
    tol : float, keyword-only
        Relative tolerance of the Hinf distances.

    Returns
    -------
    AlignmentResult

    Raises
    ------
    AlignmentError
        If the points have different numbers or kinds of modes.
    InvalidValueError
        If a given ``sigma`` does not exceed every modal real part.
    """
    modal = modal_form_set(models) if isinstance(models, ModelSet) else tuple(models)
    if not modal:
        raise AlignmentError("no grid points to align")
    m = modal[0].n_modes
    for i, mm in enumerate(modal):
        if mm.n_modes != m or sorted(mm.block_sizes) != sorted(modal[0].block_sizes):
            raise AlignmentError(
                f"grid point {i}: {mm.block_sizes.count(2)} complex pairs and {mm.block_sizes.count(1)} real modes "
                f"but grid point 0 has {modal[0].block_sizes.count(2)} and {modal[0].block_sizes.count(1)} "
                "(a mode changes between oscillatory and real: mode veering, not supported)")
    is_auto = sigma is None
    sig = auto_sigma(modal) if sigma is None else float(sigma)
    top = max(float(np.max(mm.eigenvalues.real)) if mm.n_modes else -np.inf for mm in modal)
    if _has_modes(modal) and not sig > top:
        raise InvalidValueError(f"sigma = {sig:g} does not exceed the largest modal real part {top:g} over the set")
    p = len(modal)
    perms = np.zeros((p, m), dtype=np.intp)
    perms[0] = np.arange(m)
    costs = np.zeros((p, m))
    margins = np.full((p, m), np.inf)
    aligned = [modal[0]]
    for i in range(1, p):
        where = f"grid point {i}: "
        dist = modal_distances(aligned[-1], modal[i], metric=metric, sigma=sig, inputs=inputs, tol=tol)
        perm = _assign(dist, strategy, where)
        perms[i] = perm
        rows = np.arange(m)
        best = dist[rows, perm]
        others = dist.copy()
        others[rows, perm] = np.inf
        second = np.minimum(others.min(axis=1), others.min(axis=0)[perm]) if m > 1 else np.full(m, np.inf)
        costs[i] = best
        with np.errstate(divide="ignore", invalid="ignore"):
            margins[i] = np.where(best > 0, second / best, np.inf)
        aligned.append(_match_basis(aligned[-1], permute_modes(modal[i], [int(k) for k in perm])))
    eig = np.stack([mm.eigenvalues for mm in aligned]) if m else np.zeros((p, 0), dtype=complex)
    param = np.array([mm.parameter for mm in aligned])
    return AlignmentResult(tuple(aligned), param, perms, eig, costs, margins, margins < ambiguity_ratio,
                           metric, sig, is_auto, strategy)


def _has_modes(modal: Sequence[ModalModel]) -> bool:
    """Whether any model of the sequence has an aeroelastic mode."""
    return any(mm.n_modes for mm in modal)
