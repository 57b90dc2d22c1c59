"""Grid reduction: AGSSD (Algorithm 2, eq. 13-15 of Al-Jiboory et al. 2017) and two better criteria.

All errors are sigma-shifted norms of differences of the aeroelastic transfer
functions from the control input ``u`` to ``y`` (the sum of the aligned modal
transfer functions, eq. (5); the rigid partition and ``D`` are not part of
it), computed in closed form (H2) or by the Hamiltonian method (Hinf) from
the aligned modal blocks.

Criteria
--------
``"agssd"``
    Algorithm 2 as published: from retained point ``i``, points are dropped
    while ``||G^i - G^(i+k)||_sigma <= delta`` (eq. 14).  The algorithm box
    compares ``delta`` with the *squared* norm while eq. (14) compares it with
    the norm; we follow eq. (14).  The box also uses a strict ``delta > e``
    where eq. (14) has ``e <= delta``; we follow eq. (14).  For ``p <= 2`` the
    box would never retain the last point; we always retain it so that the
    envelope is covered.
``"interpolation"``
    The error that matters: from retained ``i``, extend to the farthest
    ``i + k`` such that at every dropped ``j`` in between the error of the
    linear interpolation of the aligned models, ``||G^j - G_interp(M_j)||``,
    is at most ``delta``.
``"optimal"``
    The minimum number of retained points such that every dropped point meets
    the interpolation bound, by dynamic programming over the ordered grid
    (shortest path in the DAG of admissible spans; ties broken by the smaller
    worst error).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .alignment import AlignmentResult, aligned_models
from .errors import GridError, InvalidValueError
from .modal import ModalModel
from .model import StateSpaceModel
from .norms import Metric, modal_poles_residues, pole_residue_h2, pole_residue_hinf

__all__ = ["GridReduction", "agssd", "interpolate_modal", "interpolation_errors", "modal_difference_norm"]

Criterion = Literal["agssd", "interpolation", "optimal"]


def interpolate_modal(first: ModalModel, second: ModalModel, t: float, *,
                      parameter: float = float("nan")) -> ModalModel:
    """Elementwise linear interpolation ``(1 - t) first + t second`` of two aligned modal models.

    The block structure ``[[a, b], [-b, a]]`` is preserved, so the eigenvalues
    of the result are the interpolated eigenvalues.
    """
    if first.block_sizes != second.block_sizes or first.n_rigid != second.n_rigid:
        raise InvalidValueError("models to interpolate have different block structures (not aligned)")
    f, s = first.model, second.model

    def lerp(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray((1.0 - t) * x + t * y)

    model = StateSpaceModel(lerp(f.a, s.a), lerp(f.b, s.b), lerp(f.c, s.c), lerp(f.d, s.d), lerp(f.e, s.e),
                            state_names=f.state_names, input_names=f.input_names,
                            disturbance_names=f.disturbance_names, output_names=f.output_names)
    eig = (1.0 - t) * first.eigenvalues + t * second.eigenvalues
    nr = first.n_rigid
    rig = np.linalg.eigvals(model.a[:nr, :nr]).astype(np.complex128) if nr else first.rigid_eigenvalues
    return ModalModel(model, first.n_rigid, first.block_sizes, eig, rig, first.transform, parameter)


def modal_difference_norm(first: ModalModel, second: ModalModel, *, metric: Metric, sigma: float,
                          tol: float = 1e-8) -> float:
    """``||G_first - G_second||`` of the aeroelastic parts (u -> y), eq. (13)/(15)."""
    p1, g1, b1, _ = modal_poles_residues(first)
    p2, g2, b2, _ = modal_poles_residues(second)
    poles = np.concatenate([p1, p2])
    gam = np.concatenate([g1, -g2])
    bet = np.concatenate([b1, b2])
    if metric == "h2":
        return pole_residue_h2(poles, gam, bet, sigma=sigma)
    if metric == "hinf":
        return float(pole_residue_hinf(poles[None], gam[None], bet[None], sigma=sigma, tol=tol)[0])
    raise InvalidValueError(f"metric={metric!r}; expected 'h2' or 'hinf'")


@dataclass(frozen=True)
class GridReduction:
    """Result of :func:`agssd`.

    Attributes
    ----------
    retained : tuple of int
        Retained grid indices (0-based, increasing, first and last included).
    criterion, metric : str
    delta, sigma : float
    dropped_errors : dict of int to float
        Interpolation error ``||G^j - G_interp(M_j)||`` at every dropped point ``j``
        (for every criterion, so that criteria can be compared).
    evaluated : dict of (int, int) to float
        Every error evaluated by the criterion: ``(i, i + k) -> ||G^i - G^(i+k)||``
        for AGSSD, ``(i, k) -> worst interpolation error on (i, k)`` otherwise.
    """

    retained: tuple[int, ...]
    criterion: str
    metric: str
    delta: float
    sigma: float
    dropped_errors: dict[int, float] = field(default_factory=dict)
    evaluated: dict[tuple[int, int], float] = field(default_factory=dict)


def _agssd_published(p: int, delta: float, error: Callable[[int, int], float]) -> list[int]:
    """Algorithm 2, transcribed with 0-based indices (the paper's i = 1 is our 0)."""
    ind = [0]
    i = 0
    k = 1
    last = p - 1
    while i < last - 1:
        k = 1
        while k <= last:
            if error(i, i + k) <= delta:  # eq. (14): ||G^i - G^(i+k)|| <= delta
                k += 1
            elif k == 1:
                ind.append(i + k)
                i += k
            else:
                ind.append(i + k - 1)
                i += k - 1
                k = 1
            if i == last - 1:
                ind.append(i + k)
                break
            if i + k > last:
                ind.append(i + k - 1)
                break
        if i + k > last:
            break
    if ind[-1] != last:
        ind.append(last)
    return sorted(set(ind))


def interpolation_errors(models: Sequence[ModalModel], i: int, k: int, *, metric: Metric, sigma: float,
                         tol: float = 1e-8) -> dict[int, float]:
    """Error of the linear interpolation between retained ``i`` and ``k`` at each ``j`` in ``(i, k)``."""
    mi, mk = models[i], models[k]
    span = mk.parameter - mi.parameter
    out = {}
    for j in range(i + 1, k):
        t = (models[j].parameter - mi.parameter) / span
        out[j] = modal_difference_norm(models[j], interpolate_modal(mi, mk, t), metric=metric, sigma=sigma, tol=tol)
    return out


def agssd(aligned: AlignmentResult | Sequence[ModalModel], *, delta: float, metric: Metric = "h2",
          sigma: float | None = None, criterion: Criterion = "agssd", tol: float = 1e-8) -> GridReduction:
    """Drop redundant grid points: Algorithm 2 (AGSSD) or the interpolation / optimal criteria.

    Parameters
    ----------
    aligned : AlignmentResult or sequence of ModalModel
        Aligned modal models in grid order (with their ``parameter`` set).
    delta : float, keyword-only
        Error bound (same units as the norm), ``delta > 0``.
    metric : {"h2", "hinf"}, keyword-only
        Eq. (13) (sigma-H2) or eq. (15) (sigma-Hinf).
    sigma : float, optional, keyword-only
        Shift; defaults to the alignment's.
    criterion : {"agssd", "interpolation", "optimal"}, keyword-only
        See the module docstring.
    tol : float, keyword-only
        Relative tolerance of Hinf evaluations.

    Returns
    -------
    GridReduction
    """
    models, sig = aligned_models(aligned, sigma)
    if not models:
        raise GridError("no grid points to reduce")
    if not (np.isfinite(delta) and delta > 0):
        raise InvalidValueError(f"delta = {delta} must be a positive finite number")
    par = np.array([m.parameter for m in models])
    if not np.all(np.isfinite(par)) or np.any(np.diff(par) <= 0):
        raise GridError("aligned models must carry strictly increasing, finite parameter values")
    p = len(models)
    evaluated: dict[tuple[int, int], float] = {}
    interp_cache: dict[tuple[int, int], dict[int, float]] = {}

    def interp(i: int, k: int) -> dict[int, float]:
        if (i, k) not in interp_cache:
            interp_cache[(i, k)] = interpolation_errors(models, i, k, metric=metric, sigma=sig, tol=tol)
        return interp_cache[(i, k)]

    def worst(i: int, k: int) -> float:
        e = max(interp(i, k).values(), default=0.0)
        evaluated[(i, k)] = e
        return e

    if p == 1:
        retained = [0]
    elif criterion == "agssd":
        def pair(i: int, k: int) -> float:
            if (i, k) not in evaluated:
                evaluated[(i, k)] = modal_difference_norm(models[i], models[k], metric=metric, sigma=sig, tol=tol)
            return evaluated[(i, k)]
        retained = _agssd_published(p, float(delta), pair)
    elif criterion == "interpolation":
        retained = [0]
        i = 0
        while i < p - 1:
            k = i + 1
            while k + 1 <= p - 1 and worst(i, k + 1) <= delta:
                k += 1
            retained.append(k)
            i = k
    elif criterion == "optimal":
        # best[k] = (number of retained points up to k, worst error so far, predecessor)
        best: list[tuple[int, float, int]] = [(1, 0.0, -1)] + [(p + 1, np.inf, -1)] * (p - 1)
        for k in range(1, p):
            for i in range(k):
                e = worst(i, k) if k > i + 1 else 0.0
                if e > delta:
                    continue
                cand = (best[i][0] + 1, max(best[i][1], e), i)
                if cand[:2] < best[k][:2]:
                    best[k] = cand
        retained, k = [], p - 1
        while k >= 0:
            retained.append(k)
            k = best[k][2]
        retained.reverse()
    else:
        raise InvalidValueError(f"criterion={criterion!r}; expected 'agssd', 'interpolation' or 'optimal'")
    dropped: dict[int, float] = {}
    for i, k in itertools.pairwise(retained):
        dropped.update(interp(i, k))
    return GridReduction(tuple(retained), criterion, metric, float(delta), sig, dropped, evaluated)
