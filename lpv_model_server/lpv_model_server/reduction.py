"""Composite Modal Cost Analysis (CMCA), eq. (16)-(22) of Al-Jiboory et al. (2017).

At each grid point ``i`` the aeroelastic partition, driven by the disturbance
``w`` with intensity ``W`` (``E``; ``B`` when the model has no ``E``), has the
controllability Gramian ``P`` of eq. (18) and the output covariance
``Y = trace(C P C')`` of eq. (17).  The modal cost of block ``j`` is
``v_j = trace(C_j P_(j,:) C')`` (eq. 19 written with the rows of ``P`` that
belong to block ``j``), so that ``sum_j v_j = Y`` exactly and a ``v_j`` can be
negative, as the paper notes.  The composite cost is ``M_j = sum_i v_j^i``
(eq. 21) along the alignment, ranked by ``|M_j|`` (eq. 22).

Variants
--------
``"sigma"``
    All modes, with ``A - sigma I`` in eq. (18) (the paper's Table 3).
``"stable"``
    Modes that are unstable at any grid point are omitted everywhere and the
    plain Gramian of the remaining modes is used (the paper's Table 2).

Unstable modes (at any grid point) and the rigid partition are retained by
default.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from ._blas import single_blas_thread
from .alignment import AlignmentResult, aligned_models
from .distributed import IN_PROCESS, Executor
from .errors import InvalidValueError
from .modal import ModalModel
from .model import ModelSet, StateSpaceModel
from .parameter_grid import ParameterGrid
from .schedule import LpvGrid, ModeDescriptor

__all__ = ["CmcaResult", "cmca", "modal_costs", "reduce_modal"]

FloatArray = NDArray[np.float64]
Variant = Literal["sigma", "stable"]


@single_blas_thread
def modal_costs(mm: ModalModel, *, sigma: float = 0.0, modes: Sequence[int] | None = None,
                intensity: ArrayLike | None = None) -> FloatArray:
    """Modal costs ``v_j`` of eq. (19) of one aligned modal model.

    Parameters
    ----------
    mm : ModalModel
    sigma : float, keyword-only
        Shift applied to the aeroelastic state matrix in eq. (18).
    modes : sequence of int, optional, keyword-only
        Blocks forming the subsystem (default: all); costs of other blocks are NaN.
    intensity : array_like (nw, nw), optional, keyword-only
        Disturbance intensity ``W`` (identity by default).

    Returns
    -------
    ndarray, shape (m,)
        ``v_j``; ``sum(v_j)`` is the output covariance ``Y`` of the subsystem.

    Raises
    ------
    InvalidValueError
        If the (shifted) subsystem is not asymptotically stable.
    """
    sel = list(range(mm.n_modes)) if modes is None else [int(j) for j in modes]
    idx = np.concatenate([np.arange(mm.block(j).start, mm.block(j).stop) for j in sel]) if sel else np.zeros(0, int)
    m = mm.model
    drive = m.e if m.n_disturbances else m.b
    w = np.eye(drive.shape[1]) if intensity is None else np.asarray(intensity, dtype=float)
    if w.shape != (drive.shape[1],) * 2:
        raise InvalidValueError(f"intensity W has shape {w.shape} but should be {(drive.shape[1],) * 2}")
    out = np.full(mm.n_modes, np.nan)
    if not sel:
        return out
    a = m.a[np.ix_(idx, idx)] - sigma * np.eye(idx.size)
    top = float(np.max(np.linalg.eigvals(a).real))
    if top >= 0:
        raise InvalidValueError(f"at {mm.parameter:g}: the subsystem for the modal costs is not stable "
                                f"(largest real part {top + sigma:.6g} with sigma = {sigma:g})")
    ed = drive[idx]
    p = scipy.linalg.solve_continuous_lyapunov(a, -ed @ w @ ed.T)
    c = m.c[:, idx]
    # v_j = trace(C_j P_(j,:) C'): the contribution of block j's rows of P.
    contrib = np.einsum("rk,kl,rl->k", c, p, c)
    o = 0
    for j in sel:
        size = mm.block_sizes[j]
        out[j] = float(contrib[o:o + size].sum())
        o += size
    return out


@dataclass(frozen=True, eq=False)
class CmcaResult:
    """Result of :func:`cmca`.

    Attributes
    ----------
    costs_sigma : ndarray (p, m)
        Sigma-shifted modal costs ``v_j^i`` (all modes; Table 3 / Fig. 15).
    costs_stable : ndarray (p, m)
        Plain modal costs of the modes stable everywhere; NaN for omitted modes (Table 2 / Fig. 14).
    composite_sigma, composite_stable : ndarray (m,)
        ``M_j`` of eq. (21) per variant (NaN where omitted).
    variant : str
        The variant used for ranking and selection.
    ranking : tuple of int
        Aligned mode indices by decreasing ``|M_j|`` of ``variant`` (equal costs in aligned index
        order, omitted modes last); after the forced modes the selection takes them in this order.
    forced : tuple of int
        Modes kept regardless of cost (unstable somewhere).
    retained : tuple of int
        Retained aligned mode indices, increasing.
    unstable : ndarray of bool (m,)
        Whether each mode is unstable at some grid point.
    sigma : float
    reduced : tuple of ModalModel
        The reduced aligned models at every grid point of the input.
    """

    costs_sigma: FloatArray
    costs_stable: FloatArray
    composite_sigma: FloatArray
    composite_stable: FloatArray
    variant: str
    ranking: tuple[int, ...]
    forced: tuple[int, ...]
    retained: tuple[int, ...]
    unstable: NDArray[np.bool_]
    sigma: float
    reduced: tuple[ModalModel, ...]

    def grid(self, points: Sequence[int], *, parameter_name: str = "mach",
             rigid_states: Sequence[int] | None = None, provenance: dict[str, object] | None = None,
             axes: ParameterGrid | None = None, mode_names: Sequence[str] = ()) -> LpvGrid:
        """The :class:`LpvGrid` of the reduced models at the given (retained) grid points.

        ``axes``: the retained sub-grid, with any number of axes (``points`` are then its points'
        flat numbers in the full grid, in the sub-grid's order); without it, a 1-D grid of the
        models' parameters named ``parameter_name``.
        ``mode_names``: the names of all ``m`` aligned modes (by aligned index), if the set has
        them; the grid keeps those of the retained modes (:attr:`LpvGrid.mode_names`).
        """
        models = [self.reduced[i] for i in points]
        first = models[0]
        descr = []
        if first.n_rigid:
            descr.append(ModeDescriptor("rigid", -1, first.n_rigid, True))
        descr += [ModeDescriptor(f"mode {j}", j, first.block_sizes[k], False) for k, j in enumerate(self.retained)]
        nr = first.n_rigid
        rigid = tuple(range(nr)) if rigid_states is None else tuple(rigid_states)
        if axes is not None:
            ms = ModelSet.on_grid(axes, tuple(mm.model for mm in models), rigid_states=rigid)
        else:
            ms = ModelSet(np.array([mm.parameter for mm in models]), tuple(mm.model for mm in models), rigid,
                          parameter_name)
        kept = tuple(mode_names[j] for j in self.retained) if mode_names else ()
        return LpvGrid(ms, tuple(descr), provenance or {}, kept)


def reduce_modal(mm: ModalModel, keep: Sequence[int]) -> ModalModel:
    """Truncate an aligned modal model to the rigid partition plus the blocks ``keep`` (in that order)."""
    idx = list(range(mm.n_rigid))
    names = list(mm.model.state_names[: mm.n_rigid])
    for j in keep:
        s = mm.block(int(j))
        idx += list(range(s.start, s.stop))
        names += [f"mode{j}_re", f"mode{j}_im"] if mm.block_sizes[int(j)] == 2 else [f"mode{j}"]
    m = mm.model
    new = StateSpaceModel(m.a[np.ix_(idx, idx)], m.b[idx], m.c[:, idx], m.d, m.e[idx], state_names=names,
                          input_names=m.input_names, disturbance_names=m.disturbance_names,
                          output_names=m.output_names)
    return mm.with_model(new, block_sizes=[mm.block_sizes[int(j)] for j in keep],
                         eigenvalues=mm.eigenvalues[[int(j) for j in keep]])


def _select(composite: FloatArray, forced: Sequence[int], n_modes: int | None, energy: float | None) -> list[int]:
    order = [int(j) for j in np.argsort(-np.nan_to_num(np.abs(composite), nan=-1.0), kind="stable")]
    valid = [j for j in order if np.isfinite(composite[j])]
    keep = list(forced)
    if n_modes is not None:
        for j in valid:
            if len(keep) >= n_modes:
                break
            if j not in keep:
                keep.append(j)
    elif energy is not None:
        total = float(np.sum(np.abs(composite[valid])))
        acc = 0.0
        for j in valid:
            if total > 0 and acc / total >= energy:
                break
            acc += abs(float(composite[j]))
            if j not in keep:
                keep.append(j)
    return sorted(keep)


@single_blas_thread
def cmca(aligned: AlignmentResult | Sequence[ModalModel], *, n_modes: int | None = None,
         energy: float | None = None, variant: Variant = "sigma", sigma: float | None = None,
         intensity: ArrayLike | None = None, keep_unstable: bool = True,
         executor: Executor = IN_PROCESS) -> CmcaResult:
    """Composite modal cost analysis and modal truncation, eq. (16)-(22).

    Parameters
    ----------
    aligned : AlignmentResult or sequence of ModalModel
        Aligned modal models (all grid points of the set, as the paper's Tables 2-3).
    n_modes : int, optional, keyword-only
        Number of aeroelastic modes to retain (forced modes count towards it;
        all forced modes are kept even if they exceed it).
    energy : float, optional, keyword-only
        Alternatively the cumulative fraction of ``sum |M_j|`` to retain, in (0, 1].
    variant : {"sigma", "stable"}, keyword-only
        Costs used for ranking and selection (see the module docstring).
    sigma : float, optional, keyword-only
        Shift for the ``"sigma"`` variant (default: the alignment's).
    intensity : array_like (nw, nw), optional, keyword-only
        Disturbance intensity ``W``; identity by default.
    keep_unstable : bool, keyword-only
        Keep modes unstable at any grid point regardless of cost (default).
    executor : Executor, keyword-only
        Where the modal costs (Lyapunov solves) of each grid point are computed
        (:mod:`.distributed`; in process by default).

    Returns
    -------
    CmcaResult
    """
    models, sig = aligned_models(aligned, sigma)
    if not models:
        raise InvalidValueError("no grid points for the modal cost analysis")
    m = models[0].n_modes
    if (n_modes is None) == (energy is None):
        raise InvalidValueError("give exactly one of n_modes and energy")
    if n_modes is not None and not 1 <= n_modes <= m:
        raise InvalidValueError(f"n_modes = {n_modes} must lie in [1, {m}]")
    if energy is not None and not 0 < energy <= 1:
        raise InvalidValueError(f"energy = {energy} must lie in (0, 1]")
    if variant not in ("sigma", "stable"):
        raise InvalidValueError(f"variant={variant!r}; expected 'sigma' or 'stable'")
    unstable = np.any(np.stack([mm.eigenvalues.real >= 0 for mm in models]), axis=0)
    top = max(float(np.max(mm.eigenvalues.real)) for mm in models) if m else -np.inf
    if not sig > top and top >= 0:
        raise InvalidValueError(f"sigma = {sig:g} does not exceed the largest modal real part {top:g}")
    stable_modes = [j for j in range(m) if not unstable[j]]
    over = {"mm": list(models)}
    costs_sigma = np.stack(executor.map(modal_costs, over, stage="modal costs", sigma=sig, intensity=intensity))
    costs_stable = np.stack(executor.map(modal_costs, over, stage="modal costs (stable modes)",
                                         modes=stable_modes, intensity=intensity))
    comp_sigma = costs_sigma.sum(axis=0)
    comp_stable = costs_stable.sum(axis=0)
    composite = comp_sigma if variant == "sigma" else comp_stable
    ranking = tuple(int(j) for j in np.argsort(-np.nan_to_num(np.abs(composite), nan=-1.0), kind="stable"))
    forced = tuple(int(j) for j in np.flatnonzero(unstable)) if keep_unstable else ()
    keep = _select(composite, forced, n_modes, energy)
    reduced = tuple(reduce_modal(mm, keep) for mm in models)
    return CmcaResult(costs_sigma, costs_stable, comp_sigma, comp_stable, variant, ranking, forced,
                      tuple(keep), unstable, sig, reduced)
