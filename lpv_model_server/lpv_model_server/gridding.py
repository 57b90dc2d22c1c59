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
    worst error, then by the earlier predecessor).

N-D grids
---------
On ``k > 1`` axes the retained points form a tensor sub-grid: a subset of each axis' values with
both ends kept, so that multilinear interpolation between them (:mod:`.schedule`) stays defined.
A *line* is the sequence of points along one axis with the other indices fixed.

``"agssd"``
    Algorithm 2 on every axis, eq. (14) holding on every line along it (the largest distance
    over the lines is compared with ``delta``).
``"interpolation"``
    On every axis the greedy extension above, a span admissible when it is on every line along
    the axis; then, since interior points of a cell are interpolated from ``2^k`` corners, the
    sub-grid is refined until the multilinear error at every dropped point is within ``delta``
    (the worst point's index is added on the axis where its cell is widest).
``"optimal"``
    The fewest retained points of any tensor sub-grid meeting the bound at every dropped point,
    exactly: the longest axis by the dynamic programme above for every choice of the other
    axes' index sets, enumerated by increasing size from the lower bounds given by the lines
    through the grid's corners, until no larger choice can win (at most ``max_enumeration``
    choices, else :class:`~lpv_model_server.errors.GridError`).

Whatever the criterion, the result holds the true interpolation error at every dropped point
(the norm of the aligned model minus the multilinear interpolant of its cell's retained corners)
and the largest one and where it is; ``"interpolation"`` and ``"optimal"`` guarantee it is within
``delta``, AGSSD (a bound on neighbour distances, not on interpolation) reports it
(:attr:`GridReduction.certified`).  On one axis all of this is the 1-D algorithm above.

Cost
----
The interpolation error at a dropped point ``j`` of a span ``(i, k)`` is one
norm of a ``4m``-term pole-residue system (``m`` aeroelastic modes).  The
poles and residues of every grid point are computed once; the interpolant's
are their linear interpolation (exactly the terms of :func:`interpolate_modal`,
without building a model), and the norms are evaluated in batches over many
``(i, j, k)`` at once.  A span is admissible only if every dropped point meets
the bound, so its points are checked middle first (where the interpolation
error tends to peak) in growing batches, and the span is rejected at the first
batch with an error above ``delta``.  ``"interpolation"`` evaluates only the
spans of its greedy extension; ``"optimal"`` visits the predecessors ``i`` of
each ``k`` level by level (by their number of retained points) and stops at
the first level with an admissible span, so most spans cost a single norm and
only admissible ones cost ``k - i - 1``: about ``O(p^2 + p L^2)`` norms for
admissible spans of length up to ``L``, instead of ``C(p, 3)``.  The reported
errors at the dropped points are evaluated in full on the final grid.

On a cluster (an executor of :mod:`.distributed`) the searches stay here and their norms run as
tasks, computed ahead in stages (:class:`_Ahead`): the greedy extension's and AGSSD's next spans
or distances from the current point; for ``"optimal"`` the middle point of every span the
programme is about to ask about, which rejects most of them, the rest being checked here.  A
span's record (its *profile*) is computed at ``delta`` and read at the bound the search asks, so
the search takes the same decisions and reports the same errors as in process (to rounding: the
first points of many spans are screened in one batch).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from ._blas import single_blas_thread
from .alignment import AlignmentResult, aligned_models
from .distributed import IN_PROCESS, Executor
from .errors import GridError, InvalidValueError
from .modal import ModalModel
from .model import StateSpaceModel
from .norms import (
    _SQRT_HALF,
    Metric,
    _gram_terms,
    block_offsets,
    modal_poles_residues,
    pole_residue_h2,
    pole_residue_hinf,
)
from .parameter_grid import ParameterGrid, corner_weights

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


@single_blas_thread
def modal_difference_norm(first: ModalModel, second: ModalModel, *, metric: Metric, sigma: float,
                          tol: float = 1e-8) -> float:
    """``||G_first - G_second||`` of the aeroelastic parts (u -> y), eq. (13)/(15)."""
    return _difference_norm(modal_poles_residues(first)[:3], modal_poles_residues(second)[:3], metric=metric,
                            sigma=sigma, tol=tol)


def _difference_norm(first: tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]],
                     second: tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]], *,
                     metric: Metric, sigma: float, tol: float) -> float:
    """``||G_1 - G_2||`` from the poles ``(T,)``, output ``(T, ny)`` and input ``(T, nu)`` residues of each."""
    p1, g1, b1 = first
    p2, g2, b2 = second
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
        for AGSSD, ``(i, k) -> worst interpolation error on (i, k)`` otherwise.  Spans
        that were rejected as soon as the search knew it would not use them (an error above
        ``delta``, or for ``"optimal"`` above a span already found) carry the largest error
        evaluated on them, a lower bound of their worst error (H2: screened values, accurate
        to rounding); spans the search did not need to look at are absent.  Empty on N-D grids.
    retained_axes : tuple of tuple of int
        The retained indices of each axis (the tensor sub-grid); ``(retained,)`` on a 1-D grid.
    max_error : float
        The largest interpolation error over the dropped points (0 when none is dropped).
    max_error_point : int
        Where it is (flat point number; -1 when none is dropped).
    """

    retained: tuple[int, ...]
    criterion: str
    metric: str
    delta: float
    sigma: float
    dropped_errors: dict[int, float] = field(default_factory=dict)
    evaluated: dict[tuple[int, int], float] = field(default_factory=dict)
    retained_axes: tuple[tuple[int, ...], ...] = ()
    max_error: float = 0.0
    max_error_point: int = -1

    @property
    def certified(self) -> bool:
        """Whether the interpolation error at every dropped point is within ``delta``."""
        return not self.max_error > self.delta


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


#: Largest number of pole-residue terms (systems x terms^2) handled in one batched H2 evaluation.
_BATCH_TERMS = 1 << 20
#: Safety factor of the rounding bound of screened H2 errors (multiples of eps times the terms' moduli).
_ROUNDING_SLACK = 16.0


def _middle_first(i: int, k: int) -> NDArray[np.intp]:
    """The dropped points ``i < j < k`` of a span, the middle first (where the error peaks, usually)."""
    j = np.arange(i + 1, k, dtype=np.intp)
    return j[np.argsort(np.abs(2 * j - (i + k)), kind="stable")]


#: A span's record from which the admissibility at a bound is decided (see :meth:`_Interpolant.profiles`).
Profile = tuple[Any, ...]
#: An answer ``(admissible, error)``, or ``None``: the profile (cut at a depth) does not decide it.
Answer = tuple[bool, float] | None


def _screened_answer(profile: Profile, bound: float) -> Answer:
    """``(admissible, error)`` of a screened profile ``(lower bounds, values, exact worst)`` at ``bound``
    (``None`` when not rejected by its batches and without the exact worst: a profile cut short)."""
    tests, values, worst = profile
    d2 = float(bound) ** 2
    for r, test in enumerate(tests):
        if test > d2:
            # (the first batch alone without NumPy: a search reads hundreds of thousands of such answers)
            shown = values[0] if r == 0 else float(np.max(values[:r + 1]))
            return False, math.sqrt(max(shown, 0.0))
    return None if worst is None else (not worst > bound, worst)


def _cumulative_answer(profile: Profile, bound: float) -> Answer:
    """``(admissible, error)`` of a profile ``(start, batch maxima, complete)`` at ``bound``: rejected at the
    first batch that brings the running maximum above ``bound``, with that maximum; else its final value
    (``None`` if the batches were cut short)."""
    worst, maxima, complete = profile
    for m in maxima:
        worst = max(worst, m)
        if worst > bound:
            return False, worst
    return (True, worst) if complete else None


class _Checker(Protocol):
    """What the 1-D criteria call: :meth:`_Spans.admissible` (in process) or :meth:`_Ahead.admissible`."""

    def admissible(self, spans: Sequence[tuple[int, int]],
                   delta: float) -> dict[tuple[int, int], tuple[bool, float]]: ...  # pragma: no cover


class _Spans:
    """What the 1-D criteria ask of the spans ``(i, k)`` of a line, a family of lines or a tensor axis."""

    def profiles(self, spans: Sequence[tuple[int, int]], bound: float,
                 depth: int | None = None) -> list[Profile]:  # pragma: no cover
        raise NotImplementedError

    def answer(self, profile: Profile, bound: float) -> Answer:  # pragma: no cover
        raise NotImplementedError

    def admissible(self, spans: Sequence[tuple[int, int]], delta: float) -> dict[tuple[int, int], tuple[bool, float]]:
        """Which spans have every point they answer for within ``delta``, with their worst error (admissible
        ones; 0 without dropped points) or the largest error evaluated on them (rejected ones)."""
        out = {}
        for s, pr in zip(spans, self.profiles(spans, delta), strict=True):
            ans = self.answer(pr, delta)
            assert ans is not None  # a whole profile decides at its own bound
            out[s] = ans
        return out


class _Interpolant(_Spans):
    """Interpolation errors ``||G^j - G_interp(M_j)||`` of aligned models, batched over ``(i, j, k)``.

    The poles and residues of every grid point are computed once (on first use).  Those of
    the interpolant between ``i`` and ``k`` are their elementwise linear interpolation, which
    are exactly the terms :func:`modal_poles_residues` gives for :func:`interpolate_modal`
    (the residues are linear in ``B``, ``C`` and the poles are the interpolated eigenvalues;
    a real mode's ``1/sqrt 2`` scaling is applied after interpolating, as there).  The exact
    evaluation (:meth:`__call__`) forms the same error system as :func:`modal_difference_norm`;
    :meth:`_fast` screens H2 errors to within a rounding bound.
    """

    def __init__(self, models: Sequence[ModalModel], *, metric: Metric, sigma: float, tol: float,
                 par: NDArray[np.float64] | None = None) -> None:
        self.models = models
        self.metric = metric
        self.sigma = sigma
        self.tol = tol
        self.par = np.array([m.parameter for m in models], dtype=float) if par is None else np.asarray(par, float)
        self._terms: tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]] | None = None
        self._self: tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64]] | None = None
        self._raw: tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.bool_]] | None = None

    def terms(self) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128]]:
        """Stacked poles ``(p, T)``, output ``(p, T, ny)`` and input ``(p, T, nu)`` residues."""
        if self._terms is None:
            first = self.models[0]
            for m in self.models:
                if m.block_sizes != first.block_sizes or m.n_rigid != first.n_rigid:
                    raise InvalidValueError("models to interpolate have different block structures (not aligned)")
            prs = [modal_poles_residues(m)[:3] for m in self.models]
            self._terms = (np.stack([x[0] for x in prs]), np.stack([x[1] for x in prs]),
                           np.stack([x[2] for x in prs]))
            # A real mode's residues are its B row and C column scaled by 1/sqrt 2; the interpolant's
            # are those of the interpolated B and C, so interpolate them unscaled (bit for bit).
            real = np.repeat(np.asarray(first.block_sizes, dtype=np.intp) == 1, 2)
            gam_raw, bet_raw = self._terms[1].copy(), self._terms[2].copy()
            if np.any(real):
                for n, m in enumerate(self.models):
                    offs = np.repeat(block_offsets(m), 2)[real]
                    gam_raw[n, real] = m.model.c[:, offs].T
                    bet_raw[n, real] = m.model.b[offs]
            self._raw = (gam_raw, bet_raw, real)
        return self._terms

    def line(self, points: NDArray[np.intp], par: NDArray[np.float64]) -> _Interpolant:
        """The interpolant of the points ``points`` (a line of the grid) at parameter values ``par``,
        sharing this one's per-point terms."""
        sub = self.rows(points)
        sub.models = [self.models[int(i)] for i in points]
        sub.par = np.asarray(par, dtype=float)
        return sub

    def rows(self, points: NDArray[np.intp]) -> _Interpolant:
        """The per-point terms of ``points`` only, without the models (what :meth:`cell_errors` reads)."""
        poles, gam, bet = self.terms()
        assert self._raw is not None
        sub = _Interpolant((), metric=self.metric, sigma=self.sigma, tol=self.tol, par=self.par[points])
        sub._terms = (poles[points], gam[points], bet[points])
        sub._raw = (self._raw[0][points], self._raw[1][points], self._raw[2])
        return sub

    def __call__(self, i: NDArray[np.intp], j: NDArray[np.intp], k: NDArray[np.intp]) -> NDArray[np.float64]:
        """Errors at points ``j`` of the interpolation between ``i`` and ``k`` (equal-length index arrays)."""
        if i.size == 0:
            return np.empty(0)
        par = self.par
        t = (par[j] - par[i]) / (par[k] - par[i])
        return self.cell_errors(j, np.stack([i, k], axis=1), np.stack([1.0 - t, t], axis=1))

    def cell_errors(self, j: NDArray[np.intp], corners: NDArray[np.intp],
                    weights: NDArray[np.float64]) -> NDArray[np.float64]:
        """Errors ``||G^j - sum_c w_c G^(corner c)||`` at points ``j`` of interpolants with the given
        corners ``(J, C)`` and weights ``(J, C)`` (the multilinear interpolant of a cell of any number of
        axes; two corners ``(i, k)`` with weights ``(1 - t, t)`` on a line)."""
        out = np.empty(j.size)
        if j.size == 0:
            return out
        if self.metric not in ("h2", "hinf"):
            raise InvalidValueError(f"metric={self.metric!r}; expected 'h2' or 'hinf'")
        poles, gam, bet = self.terms()
        nt = poles.shape[1]
        step = max(1, _BATCH_TERMS // max(1, 4 * nt * nt)) if self.metric == "h2" else j.size
        for lo in range(0, j.size, step):
            sl = slice(lo, lo + step)
            out[sl] = self._errors(j[sl], corners[sl], weights[sl], poles, gam, bet)
        return out

    def _errors(self, j: NDArray[np.intp], corners: NDArray[np.intp], weights: NDArray[np.float64],
                poles: NDArray[np.complex128], gam: NDArray[np.complex128],
                bet: NDArray[np.complex128]) -> NDArray[np.float64]:
        assert self._raw is not None
        gam_raw, bet_raw, real = self._raw
        # sum_c w_c X_c, corner by corner: on a line exactly (1 - t) X_i + t X_k.
        w0, c0 = weights[:, 0], corners[:, 0]
        p_t = w0[:, None] * poles[c0]
        g_t = w0[:, None, None] * gam_raw[c0]
        b_t = w0[:, None, None] * bet_raw[c0]
        for c in range(1, corners.shape[1]):
            wc, cc = weights[:, c], corners[:, c]
            p_t = p_t + wc[:, None] * poles[cc]
            g_t = g_t + wc[:, None, None] * gam_raw[cc]
            b_t = b_t + wc[:, None, None] * bet_raw[cc]
        if np.any(real):
            g_t[:, real] *= _SQRT_HALF
            b_t[:, real] *= _SQRT_HALF
        # The error system G^j - G_interp, term for term as in modal_difference_norm(models[j], interpolant).
        pe = np.concatenate([poles[j], p_t], axis=1)
        ge = np.concatenate([gam[j], -g_t], axis=1)
        be = np.concatenate([bet[j], b_t], axis=1)
        if self.metric == "hinf":
            return np.asarray(pole_residue_hinf(pe, ge, be, sigma=self.sigma, tol=self.tol), dtype=float)
        unstable = np.any(pe.real >= self.sigma, axis=1)
        val = np.sum(_gram_terms(pe, ge, be, pe, ge, be, self.sigma), axis=(1, 2)).real
        err = np.sqrt(np.maximum(val, 0.0))
        err[unstable] = np.inf
        return np.asarray(err)

    def span(self, i: int, k: int) -> dict[int, float]:
        """All errors on the span ``(i, k)``."""
        j = np.arange(i + 1, k, dtype=np.intp)
        e = self(np.full(j.size, i, dtype=np.intp), j, np.full(j.size, k, dtype=np.intp))
        return {int(a): float(b) for a, b in zip(j, e, strict=True)}

    def portable(self) -> _Interpolant:
        """The same interpolant without the models (what a task on a worker needs: the per-point terms)."""
        return self.rows(np.arange(self.par.size, dtype=np.intp))

    def pair(self, i: int, k: int) -> float:
        """``||G^i - G^k||`` (eq. 13 / 15) from the per-point terms: :func:`modal_difference_norm`'s value."""
        poles, gam, bet = self.terms()
        return _difference_norm((poles[i], gam[i], bet[i]), (poles[k], gam[k], bet[k]), metric=self.metric,
                                sigma=self.sigma, tol=self.tol)

    def profiles(self, spans: Sequence[tuple[int, int]], bound: float, depth: int | None = None) -> list[Profile]:
        """What :meth:`answer` needs to give :meth:`admissible`'s result at any bound up to ``bound``.

        H2 (screened by :meth:`_fast`): per span the largest screened lower bound and value of each
        batch of points, and the exact worst error unless the span was rejected; Hinf: the largest
        exact error of each batch (:func:`_cumulative_answer`).  Batches end at the first rejection
        at ``bound`` (a smaller bound rejects at that batch or before), or after ``depth`` batches
        (then :meth:`answer` decides only the rejections they show).
        """
        if self.metric == "h2":
            return self._screened_profiles(spans, bound, depth)
        return self._exact_profiles(spans, bound, depth)

    def answer(self, profile: Profile, bound: float) -> Answer:
        """:meth:`admissible`'s ``(admissible, error)`` of a span at ``bound`` from its :meth:`profiles` entry."""
        return _screened_answer(profile, bound) if self.metric == "h2" else _cumulative_answer(profile, bound)

    def _self_terms(self) -> tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.float64]]:
        """Per point: output Grams ``g^H g`` of the terms, squared H2 norms, and ``|g_a| |b_a| / sqrt(r_a)``.

        ``r_a = sigma - Re p_a`` (positive for a stable term; ``inf`` weights otherwise).
        """
        if self._self is None:
            poles, gam, bet = self.terms()
            ggp = np.matmul(gam.conj(), gam.transpose(0, 2, 1))
            bbp = np.matmul(bet.conj(), bet.transpose(0, 2, 1))
            den = poles.conj()[:, :, None] + poles[:, None, :] - 2.0 * self.sigma
            with np.errstate(divide="ignore", invalid="ignore"):
                nsq = np.sum(-(ggp * bbp) / den, axis=(1, 2)).real
            self._self = (ggp, np.asarray(nsq, dtype=float), self._weights(poles, gam, bet))
        return self._self

    def _weights(self, poles: NDArray[np.complex128], gam: NDArray[np.complex128],
                 bet: NDArray[np.complex128]) -> NDArray[np.float64]:
        """``|g_a| |b_a| / sqrt(sigma - Re p_a)`` of every term (``inf`` when not stable)."""
        r = self.sigma - poles.real
        w = np.full(r.shape, np.inf)
        ok = r > 0
        w[ok] = (np.linalg.norm(gam, axis=-1) * np.linalg.norm(bet, axis=-1))[ok] / np.sqrt(r[ok])
        return w

    def _fast(self, i: int | NDArray[np.intp], k: int | NDArray[np.intp],
              js: NDArray[np.intp]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Squared H2 errors at the points ``js`` of span ``(i, k)``, with a bound on their rounding error.

        ``i`` and ``k`` may also be arrays of the length of ``js``: a span per point (the first points
        of many spans at once; the products then per point, the same values to rounding).

        ``||G^j - G_t||^2 = ||G^j||^2 + ||G_t||^2 - 2 Re <G^j, G_t>``, the output Grams of the
        interpolant and the cross terms formed from products of the point residues (a few matrix
        products per span instead of one Gram per point), and only the first term of each
        conjugate pair on the left (the sum of a pair's contributions is twice the real part).
        The rounding bound is a generous multiple of ``eps`` times
        ``sum_ab |g_a| |g_b| |b_a| |b_b| / |den_ab| <= (sum_a |g_a| |b_a| / sqrt(r_a))^2 / 2``
        (``|den_ab| >= r_a + r_b >= 2 sqrt(r_a r_b)``), over all terms of the error system.
        Systems with a pole at or right of ``sigma`` get ``inf`` (with zero slack).
        """
        poles, gam, bet = self.terms()
        ggp, nsq, wts = self._self_terms()
        par, sig = self.par, self.sigma
        nt, ny = gam.shape[1], gam.shape[2]
        half = slice(0, nt, 2)  # the first term of each conjugate pair
        t = (par[js] - par[i]) / (par[k] - par[i])
        s = 1.0 - t
        s3, t3 = s[:, None, None], t[:, None, None]
        p_t = s[:, None] * poles[i] + t[:, None] * poles[k]
        b_t = s3 * bet[i] + t3 * bet[k]
        many = np.ndim(i) > 0
        gam_k_t = np.swapaxes(gam[k], -1, -2)
        gik = gam[i].conj() @ gam_k_t
        gik_sym = (gik + np.swapaxes(gik.conj(), -1, -2))[..., half, :]
        gg_tt = ((s3 * s3) * ggp[i][..., half, :] + (s3 * t3) * gik_sym + (t3 * t3) * ggp[k][..., half, :])
        bh = b_t[:, half].conj()
        bb_tt = bh[:, :, None, 0] * b_t[:, None, :, 0]
        for c in range(1, b_t.shape[2]):
            bb_tt += bh[:, :, None, c] * b_t[:, None, :, c]
        den_tt = p_t[:, half].conj()[:, :, None] + (p_t[:, None, :] - 2.0 * sig)
        nh = (nt + 1) // 2
        if many:
            gj3 = gam[js][:, half].conj()
            gg_jt = s3 * (gj3 @ np.swapaxes(gam[i], -1, -2)) + t3 * (gj3 @ gam_k_t)
        else:
            gj = gam[js][:, half].conj().reshape(-1, ny)
            gg_jt = s3 * (gj @ gam[i].T).reshape(js.size, nh, nt) + t3 * (gj @ gam_k_t).reshape(js.size, nh, nt)
        bj = bet[js][:, half].conj()
        bb_jt = bj[:, :, None, 0] * b_t[:, None, :, 0]
        for c in range(1, b_t.shape[2]):
            bb_jt += bj[:, :, None, c] * b_t[:, None, :, c]
        den_jt = poles[js][:, half].conj()[:, :, None] + (p_t[:, None, :] - 2.0 * sig)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            k_tt = np.sum((gg_tt * bb_tt) / den_tt, axis=(1, 2)).real
            k_jt = np.sum((gg_jt * bb_jt) / den_jt, axis=(1, 2)).real
            e2 = nsq[js] - 2.0 * k_tt + 4.0 * k_jt
            # |g_t| <= s |g_i| + t |g_k| term by term.
            ng_t = s[:, None] * np.linalg.norm(gam[i], axis=-1) + t[:, None] * np.linalg.norm(gam[k], axis=-1)
            r_t = sig - p_t.real
            w_t = ng_t * np.linalg.norm(b_t, axis=-1) / np.sqrt(np.maximum(r_t, 0.0))
            total = np.sum(wts[js], axis=1) + np.sum(w_t, axis=1)
            slack = _ROUNDING_SLACK * (ny + bet.shape[2] + 2 * nt) * np.finfo(float).eps * 0.5 * total * total
        unstable = ~np.isfinite(slack) | np.any(r_t <= 0, axis=1)
        e2[unstable] = np.inf
        slack[unstable] = 0.0
        return np.asarray(e2, dtype=float), np.asarray(slack, dtype=float)

    def _screened_profiles(self, spans: Sequence[tuple[int, int]], bound: float,
                           depth: int | None) -> list[Profile]:
        """:meth:`profiles` with :meth:`_fast` screening, middle first in batches of 1, 2, 4, ... points.

        A span is rejected once a screened error is certainly above ``bound``.  When all its points
        are screened, the points whose error might exceed ``bound`` or might be the largest are
        evaluated exactly (the largest is among them whatever the bound), so the decision and the
        worst error are those of exact evaluation.
        """
        if depth == 1:
            return self._first_points(spans)
        out: list[Profile] = []
        d2 = float(bound) ** 2
        todo: list[tuple[int, int, int, NDArray[np.intp], NDArray[np.float64], NDArray[np.float64]]] = []
        for i, k in spans:
            if k <= i + 1:
                out.append(((), (), 0.0))
                continue
            order = _middle_first(i, k)
            lo, size = 0, 1
            e2s: list[NDArray[np.float64]] = []
            sls: list[NDArray[np.float64]] = []
            tests: list[float] = []
            while lo < order.size and (depth is None or len(tests) < depth):
                e2, sl = self._fast(i, k, order[lo:lo + size])
                e2s.append(e2)
                sls.append(sl)
                tests.append(float(np.fmax.reduce(e2 - sl)))  # NaN-blind, as np.any(e2 - sl > d2)
                if tests[-1] > d2:
                    break
                lo += size
                size *= 2
            out.append((tuple(tests), tuple(float(np.max(e)) for e in e2s), None))
            if not tests[-1] > d2 and lo >= order.size:
                todo.append((len(out) - 1, i, k, order, np.concatenate(e2s), np.concatenate(sls)))
        if todo:
            # Exact values where they decide: possibly above the bound, or possibly the largest.
            err, own = self._batched([(i, k, order[(e2 + sl > d2) | (e2 + sl >= np.max(e2 - sl))])
                                      for _, i, k, order, e2, sl in todo])
            for n, (pos, *_rest) in enumerate(todo):
                out[pos] = (*out[pos][:2], float(np.max(err[own == n])))
        return out

    def _first_points(self, spans: Sequence[tuple[int, int]]) -> list[Profile]:
        """Screened profiles cut at one batch (the middle point of each span), for many spans at once."""
        ii = np.array([i for i, _ in spans], dtype=np.intp).reshape(-1)
        kk = np.array([k for _, k in spans], dtype=np.intp).reshape(-1)
        long = kk > ii + 1
        e2 = np.zeros(ii.size)
        sl = np.zeros(ii.size)
        sel = np.flatnonzero(long)
        nt = self.terms()[0].shape[1]
        step = max(1, _BATCH_TERMS // max(1, 2 * nt * nt))
        for lo in range(0, sel.size, step):
            q = sel[lo:lo + step]
            e2[q], sl[q] = self._fast(ii[q], kk[q], (ii[q] + kk[q]) // 2)  # the first of _middle_first
        return [((float(e2[n] - sl[n]),), (float(e2[n]),), None) if long[n] else ((), (), 0.0)
                for n in range(ii.size)]

    def _batched(self, requests: Sequence[tuple[int, int, NDArray[np.intp]]]
                 ) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """Exact errors of several spans' points in one call: ``requests`` are ``(i, k, points)``.

        Returns the errors, concatenated in request order, and for each the index of its request.
        """
        sizes = [pts.size for _, _, pts in requests]
        ii = np.repeat(np.array([i for i, _, _ in requests], dtype=np.intp), sizes)
        kk = np.repeat(np.array([k for _, k, _ in requests], dtype=np.intp), sizes)
        jj = np.concatenate([pts for _, _, pts in requests]).astype(np.intp, copy=False)
        own = np.repeat(np.arange(len(requests), dtype=np.intp), sizes)
        return self(ii, jj, kk), own

    def _exact_profiles(self, spans: Sequence[tuple[int, int]], bound: float, depth: int | None) -> list[Profile]:
        """:meth:`profiles` by exact evaluations only.

        Spans are checked together, their points middle first in batches of 1, 2, 4, ... per span;
        a span's batches end after the first one with an error above ``bound`` (or after ``depth``).
        """
        maxima: list[list[float]] = [[] for _ in spans]
        alive = [(n, i, k, _middle_first(i, k)) for n, (i, k) in enumerate(spans) if k > i + 1]
        complete = [True] * len(spans)
        lo, size = 0, 1
        while alive:
            if depth is not None and len(maxima[alive[0][0]]) >= depth:
                for n, *_rest in alive:
                    complete[n] = False
                break
            err, own = self._batched([(i, k, order[lo:lo + size]) for _, i, k, order in alive])
            for m, (n, _i, _k, _order) in enumerate(alive):
                maxima[n].append(float(np.max(err[own == m])))
            alive = [(n, i, k, order) for n, i, k, order in alive
                     if not max(maxima[n]) > bound and lo + size < order.size]
            lo += size
            size *= 2
        return [(-np.inf, tuple(m), c) if k > i + 1 else (0.0, (), True)
                for (i, k), m, c in zip(spans, maxima, complete, strict=True)]


@single_blas_thread
def interpolation_errors(models: Sequence[ModalModel], i: int, k: int, *, metric: Metric, sigma: float,
                         tol: float = 1e-8) -> dict[int, float]:
    """Error of the linear interpolation between retained ``i`` and ``k`` at each ``j`` in ``(i, k)``."""
    if k <= i + 1:
        return {}
    return _Interpolant(models, metric=metric, sigma=sigma, tol=tol).span(i, k)


def _optimal(p: int, delta: float, interp: _Checker, evaluated: dict[tuple[int, int], float]) -> list[int] | None:
    """Fewest retained points (shortest path over admissible spans), ties by the smaller worst error.

    Same result as relaxing ``best[k]`` over every ``i < k`` in increasing order with the
    lexicographic key ``(count, worst)``: the predecessors are visited by increasing count, and
    the first level with an admissible span decides ``best[k]``: the smallest ``(worst, i)`` of its
    admissible spans (a strict comparison in increasing ``i`` keeps the first of equal keys).
    """
    count = [1] + [p + 1] * (p - 1)
    worst = [0.0] + [float("inf")] * (p - 1)
    pred = [-1] * p
    if isinstance(interp, _Ahead):
        interp.count = count  # what it computes ahead follows the counts found so far
    for k in range(1, p):
        levels: dict[int, list[int]] = {}
        for i in range(k):
            if count[i] <= p:  # reachable (always on a line; N-D spans may leave a point unreachable)
                levels.setdefault(count[i], []).append(i)
        for c in sorted(levels):
            # Within a level the winner is the smallest (max(worst[i], e), i).  Candidates are tried
            # in order of their worst[i], a few at a time; once one is admissible with key X, the
            # others are rejected as soon as an error exceeds X (they cannot win).
            cands = sorted(levels[c], key=lambda i: (worst[i], i))
            # The previous point's predecessor is usually a good candidate: try it first, so that
            # the bound is tight early (the order only affects the cost, not the result).
            if pred[k - 1] in levels[c]:
                cands.remove(pred[k - 1])
                cands.insert(0, pred[k - 1])
            best: tuple[float, int] | None = None
            pos = 0
            while pos < len(cands):
                chunk = [i for i in cands[pos:pos + 8]
                         if best is None or (worst[i], i) < best]
                pos += 8
                if not chunk:
                    break
                bound = delta if best is None else min(delta, best[0])
                res = interp.admissible([(i, k) for i in chunk], bound)
                for i in chunk:
                    ok, e = res[(i, k)]
                    if k > i + 1:
                        evaluated[(i, k)] = e
                    if not ok:
                        continue
                    key = (max(worst[i], e), i)
                    if best is None or key < best:
                        best = key
            if best is not None:
                count[k], worst[k], pred[k] = c + 1, best[0], best[1]
                break
    if count[p - 1] > p:
        return None
    retained, k = [], p - 1
    while k >= 0:
        retained.append(k)
        k = pred[k]
    retained.reverse()
    return retained


# ------------------------------------------------------------------------------------- N-D grids
class _LineFamily(_Spans):
    """Spans along one axis of an N-D grid, admissible when they are on every line of the family.

    A line is the sequence of points along the axis with the other indices fixed; the family holds
    every such line (the other axes at full resolution, or at given values).  The interface is the
    part of :class:`_Interpolant` that the 1-D criteria use, so that they run unchanged on it.
    """

    def __init__(self, lines: Sequence[_Interpolant]) -> None:
        self.lines = lines

    def portable(self) -> _LineFamily:
        """The same lines without their models (see :meth:`_Interpolant.portable`)."""
        return _LineFamily([line.portable() for line in self.lines])

    def profiles(self, spans: Sequence[tuple[int, int]], bound: float, depth: int | None = None) -> list[Profile]:
        """Per span the profiles of its lines in order, up to the first line that rejects it at ``bound``
        (or that its profile, cut at ``depth``, does not decide)."""
        out: dict[tuple[int, int], list[Profile]] = {s: [] for s in spans}
        todo = list(spans)
        for line in self.lines:
            if not todo:
                break
            for s, pr in zip(todo, line.profiles(todo, bound, depth), strict=True):
                out[s].append(pr)
            todo = [s for s in todo if (line.answer(out[s][-1], bound) or (False, 0.0))[0]]
        return [tuple(out[s]) for s in spans]

    def answer(self, profile: Profile, bound: float) -> Answer:
        """Admissible on every line, with the largest error over the lines checked (up to the first rejection)."""
        ok, worst = True, 0.0
        for line, pr in zip(self.lines, profile, strict=False):
            ans = line.answer(pr, bound)
            if ans is None:
                return None
            ok, worst = ok and ans[0], max(worst, ans[1])
            if not ans[0]:
                break
        return ok, worst

    def pair(self, i: int, k: int) -> float:
        """``max`` over the lines of ``||G^i - G^k||`` (eq. 13 / 15 on every line)."""
        return max(line.pair(i, k) for line in self.lines)


def _lines(interp: _Interpolant, grid: ParameterGrid, axis: int,
           others: Sequence[Sequence[int]] | None = None) -> _LineFamily:
    """The lines of the grid along ``axis``; ``others`` restricts the other axes' indices (default: all)."""
    idx = np.arange(grid.size, dtype=np.intp).reshape(grid.shape)
    sel = [np.arange(n) if others is None else np.asarray(others[a]) for a, n in enumerate(grid.shape)]
    sel[axis] = np.arange(grid.shape[axis])
    block = np.moveaxis(idx[np.ix_(*sel)], axis, -1).reshape(-1, grid.shape[axis])
    return _LineFamily([interp.line(row, grid.values[axis]) for row in block])


def _axis_criterion(family: _LineFamily, p: int, delta: float, criterion: str, executor: Executor) -> list[int]:
    """The 1-D criterion ``"agssd"`` or ``"interpolation"`` on one axis, every span checked on every line of
    ``family`` (ahead on a cluster; ``"optimal"`` on several axes is :func:`_optimal_tensor`)."""
    if p == 1:
        return [0]
    checker = _ahead(family, delta, executor, p, criterion)
    if criterion == "agssd":
        return _agssd_published(p, delta, checker.pair)
    return _greedy(p, delta, checker, {})


def _greedy(p: int, delta: float, interp: _Checker, evaluated: dict[tuple[int, int], float]) -> list[int]:
    """The ``"interpolation"`` criterion: from each retained point, the farthest admissible span."""
    retained = [0]
    i = 0
    while i < p - 1:
        k = i + 1
        while k + 1 <= p - 1:
            ok, e = interp.admissible([(i, k + 1)], delta)[(i, k + 1)]
            evaluated[(i, k + 1)] = e
            if not ok:
                break
            k += 1
        retained.append(k)
        i = k
    return retained


def _cells(grid: ParameterGrid, retained: Sequence[Sequence[int]], points: NDArray[np.intp]
           ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Corners ``(J, 2^k)`` and weights ``(J, 2^k)`` of the multilinear interpolant of the tensor
    sub-grid ``retained`` at the given points (a retained index on an axis: a degenerate cell, t = 0)."""
    multi = np.stack(np.unravel_index(points, grid.shape), axis=1)
    lo = np.empty_like(multi)
    hi = np.empty_like(multi)
    t = np.zeros(multi.shape)
    for a, keep in enumerate(retained):
        keep_arr = np.asarray(keep, dtype=np.intp)
        pos = np.clip(np.searchsorted(keep_arr, multi[:, a], side="right") - 1, 0, keep_arr.size - 1)
        lo[:, a] = keep_arr[pos]
        on = lo[:, a] == multi[:, a]
        hi[:, a] = np.where(on, lo[:, a], keep_arr[np.minimum(pos + 1, keep_arr.size - 1)])
        vals = grid.values[a]
        span = vals[hi[:, a]] - vals[lo[:, a]]
        t[:, a] = np.where(on, 0.0, (vals[multi[:, a]] - vals[lo[:, a]]) / np.where(on, 1.0, span))
    k = grid.ndim
    corners = np.zeros((points.size, 1 << k), dtype=np.intp)
    strides = np.array([int(np.prod(grid.shape[a + 1:])) for a in range(k)], dtype=np.intp)
    for c in range(1 << k):
        for a in range(k):
            upper = (c >> (k - 1 - a)) & 1
            corners[:, c] += np.where(upper, hi[:, a], lo[:, a]) * strides[a]
    return corners, corner_weights(t)


def _dropped(grid: ParameterGrid, retained: Sequence[Sequence[int]]) -> NDArray[np.intp]:
    """Flat numbers of the points outside the tensor sub-grid ``retained``."""
    mask = np.ones(grid.shape, dtype=bool)
    mask[np.ix_(*[np.asarray(r, dtype=np.intp) for r in retained])] = False
    return np.flatnonzero(mask.reshape(-1)).astype(np.intp)


def _part_errors(interp: _Interpolant, j: NDArray[np.intp], corners: NDArray[np.intp],
                 weights: NDArray[np.float64]) -> NDArray[np.float64]:
    """One task of :func:`_errors_at`: :meth:`_Interpolant.cell_errors` on a part of the points."""
    return interp.cell_errors(j, corners, weights)


def _errors_at(interp: _Interpolant, j: NDArray[np.intp], corners: NDArray[np.intp], weights: NDArray[np.float64],
               executor: Executor) -> dict[int, float]:
    """``{j: error}`` of :meth:`_Interpolant.cell_errors`, the points cut into the executor's parts; each
    part carries the terms of only the points it reads (its cells' points and corners)."""
    parts = executor.parts(j.size)
    subs, js, cs = [], [], []
    for s in parts:
        rows, local = np.unique(np.concatenate([j[s], corners[s].ravel()]), return_inverse=True)
        subs.append(interp.rows(rows))
        js.append(local[:j[s].size].astype(np.intp))
        cs.append(local[j[s].size:].reshape(corners[s].shape).astype(np.intp))
    errs = executor.map(_part_errors, {"interp": subs, "j": js, "corners": cs, "weights": [weights[s] for s in parts]},
                        stage="interpolation errors")
    return {int(a): float(b) for a, b in zip(j, np.concatenate([np.empty(0), *errs]), strict=True)}


def _tensor_errors(interp: _Interpolant, grid: ParameterGrid, retained: Sequence[Sequence[int]],
                   executor: Executor) -> dict[int, float]:
    """The interpolation error at every dropped point of the tensor sub-grid ``retained`` (per cell on ``executor``)."""
    pts = _dropped(grid, retained)
    corners, weights = _cells(grid, retained, pts)
    return _errors_at(interp, pts, corners, weights, executor)


class _TensorSpans(_Spans):
    """Spans along the axis ``big`` of a tensor sub-grid whose other axes keep ``others``.

    Span ``(i, k)`` is admissible when every point with its ``big`` index strictly between ``i``
    and ``k`` (any other index) and every point with ``big`` index ``k`` outside the other axes'
    retained values meets the bound: together with the same condition at index 0, the spans of a
    retained set cover each dropped point once, so the dynamic programme of :func:`_optimal` finds
    the fewest ``big`` indices for these ``others``, exactly.
    """

    def __init__(self, interp: _Interpolant, grid: ParameterGrid, big: int, others: Sequence[Sequence[int]]) -> None:
        self.interp, self.grid, self.big = interp, grid, big
        self.others = [list(o) for o in others]
        idx = np.arange(grid.size, dtype=np.intp).reshape(grid.shape)
        self.slices = np.moveaxis(idx, big, 0).reshape(grid.shape[big], -1)  # points by big index
        kept = np.zeros(grid.shape, dtype=bool)
        sel = [np.asarray(o) for o in self.others]
        sel[big] = np.arange(grid.shape[big])
        kept[np.ix_(*sel)] = True
        self.kept = np.moveaxis(kept, big, 0).reshape(grid.shape[big], -1)

    def _retained(self, i: int, k: int) -> list[list[int]]:
        ret = [list(o) for o in self.others]
        ret[self.big] = [i, k] if i != k else [i]
        return ret

    def _points(self, i: int, k: int) -> NDArray[np.intp]:
        """The points span ``(i, k)`` answers for, middle first along ``big``."""
        rows = [self.slices[j] for j in _middle_first(i, k)]
        rows.append(self.slices[k][~self.kept[k]])
        return np.concatenate(rows)

    def node_ok(self, i: int, delta: float) -> bool:
        """Whether the points of ``big`` index ``i`` outside the other axes' retained values meet the bound."""
        pts = self.slices[i][~self.kept[i]]
        if pts.size == 0:
            return True
        corners, weights = _cells(self.grid, self._retained(i, i), pts)
        return bool(np.all(self.interp.cell_errors(pts, corners, weights) <= delta))

    def profiles(self, spans: Sequence[tuple[int, int]], bound: float, depth: int | None = None) -> list[Profile]:
        """Per span the largest error of its middle slice and of the rest (the rest only when the middle
        slice is within ``bound`` and ``depth`` is not 1): most inadmissible spans are rejected by the first part."""
        out: list[Profile] = []
        for i, k in spans:
            pts = self._points(i, k)
            maxima: list[float] = []
            first = self.slices.shape[1] if k > i + 1 else pts.size
            parts = [part for part in (pts[:first], pts[first:]) if part.size]
            for part in parts:
                if depth is not None and len(maxima) >= depth:
                    break
                corners, weights = _cells(self.grid, self._retained(i, k), part)
                maxima.append(float(np.max(self.interp.cell_errors(part, corners, weights))))
                if max(0.0, *maxima) > bound:
                    break
            out.append((0.0, tuple(maxima), len(maxima) == len(parts)))
        return out

    def answer(self, profile: Profile, bound: float) -> Answer:
        """``(admissible, error)`` at ``bound`` (:func:`_cumulative_answer`)."""
        return _cumulative_answer(profile, bound)


def _span_profiles(checker: _Spans, spans: Sequence[tuple[int, int]], bound: float,
                   depth: int | None) -> list[Profile]:
    """One task of :class:`_Ahead`: the profiles of a part of the spans."""
    return checker.profiles(spans, bound, depth)


def _tensor_profiles(interp: _Interpolant, grid: ParameterGrid, big: int, others: Sequence[Sequence[int]],
                     spans: Sequence[tuple[int, int]], bound: float, depth: int | None) -> list[Profile]:
    """One task of :class:`_Ahead` on a tensor axis (the spans object built on the worker from shared parts)."""
    return _TensorSpans(interp, grid, big, others).profiles(spans, bound, depth)


def _pair_norms(checker: _Interpolant | _LineFamily, spans: Sequence[tuple[int, int]]) -> list[float]:
    """One task of :class:`_Ahead` for AGSSD: ``checker.pair(i, k)`` of a part of the pairs."""
    return [checker.pair(i, k) for i, k in spans]


#: Spans per stage of the ``"optimal"`` search on a cluster (a stage's tasks share them), and the
#: number of end points ``k`` a stage covers at most (``max(STAGE_POINTS, p // STAGE_POINTS)``; the
#: counts of the programme are known before them).
SPANS_PER_STAGE = 1 << 14
STAGE_POINTS = 24
#: Batches of points per span that a stage of the ``"optimal"`` search evaluates: the middle point (on a line
#: all spans' at once; the bulk of the spans the search asks about are rejected by it).
OPTIMAL_DEPTH = 1
#: Fewest points a task of a search's stage evaluates (where a stage has enough): about 0.1 to 0.4 ms each.
TASK_POINTS = 256


class _Ahead:
    """A span checker whose work runs ahead of the sequential search, in stages of tasks on a cluster.

    When the search asks about a span not computed yet, a stage computes it together with those the
    search will ask about next (``plan``):

    * ``"all-before"``: the ``"optimal"`` dynamic programme asks, at each ``k``, about spans
      ``(i, k)`` for most ``i < k``, nearly all of them rejected by their first points, at bounds
      below ``delta`` once it has found one span.  A stage: every ``(i, k')``, ``i < k'``, for the
      next ``k'`` up to :data:`SPANS_PER_STAGE` spans, each only to :data:`OPTIMAL_DEPTH` batches of
      points; the spans these do not decide at the bound asked (the few that may win) are checked
      here, as in process.
    * ``"extend"``: the greedy extension and AGSSD ask about ``(i, k)``, ``(i, k + 1)``, ... from one
      ``i``, at ``delta``.  A stage: ``(i, k)`` to ``(i, k + w - 1)`` whole, ``w`` twice the longest
      span asked about so far (at least two per part).

    Profiles are computed at ``delta``, the largest bound the search uses, and the checker's
    ``answer`` gives from them exactly what it computes at the bound asked, so the search decides as
    in process (it computes some spans it does not ask about).  :meth:`pair` gives AGSSD's
    distances instead (``task`` :func:`_pair_norms`).

    Parameters
    ----------
    checker : _Spans
        The client's checker (its ``answer`` decides; it checks what the profiles leave open).
    delta : float
        The criterion's bound.
    executor : Executor
        Where the stages run (a stage is dealt out to as many tasks as ``executor.parts`` gives parts).
    p : int
        Number of indices on the axis.
    plan : {"all-before", "extend"}
    task : callable
        :func:`_span_profiles`, :func:`_tensor_profiles` or :func:`_pair_norms`, called with ``spans``
        (a part), ``bound`` and ``depth`` (not for pairs) and ``shared``.
    shared : dict
        The task's other keyword arguments (the checker without its models, ...): sent to every
        worker once.
    """

    def __init__(self, checker: _Spans, delta: float, executor: Executor, p: int, plan: str,
                 task: Callable[..., list[Any]], shared: dict[str, Any]) -> None:
        self.checker, self.delta, self.executor, self.p, self.plan = checker, float(delta), executor, p, plan
        self.task, self.shared = task, shared
        self.longest = 1
        #: The dynamic programme's counts of retained points (its own list, set by :func:`_optimal`).
        self.count: list[int] = []
        self.cache: dict[tuple[int, int], Any] = {}

    def _keys(self, asked: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
        i, k = asked[0]
        if self.plan == "extend":
            self.longest = max(self.longest, k - i)
            w = max(2 * self.longest, 2 * len(self.executor.parts(self.p)))
            keys = [(i, q) for q in range(k, min(self.p, k + w))]
        else:
            # The programme asks at k' about the i whose count is below count[k'] (up to the level
            # that has an admissible span).  Expect count[k'] = count[k - 1] (the points of a run of
            # equal counts are many, its ends few): the i < k of count[k - 1] are left out unless
            # asked about now (then the run has ended at k).
            if self.count and k > 0:
                known = np.asarray(self.count[:k])
                level = max(int(known[-1]) - 1, *(self.count[a] for a, _ in asked))
                near = np.flatnonzero(known <= level)
            else:
                near = np.arange(k)
            keys = []
            for q in range(k, min(self.p, k + max(STAGE_POINTS, self.p // STAGE_POINTS))):
                keys += [(int(a), q) for a in near] + [(a, q) for a in range(k, q)]
                if len(keys) >= SPANS_PER_STAGE:
                    break
        return keys + [s for s in asked if s not in set(keys)]

    def _get(self, asked: Sequence[tuple[int, int]]) -> list[Any]:
        if any(s not in self.cache for s in asked):
            keys = self._keys(asked)
            # Spans dealt out to the parts in turn: a stage's spans grow longer (and dearer: an
            # admissible span costs its length) from first to last, so consecutive slices would
            # leave one task with most of the work.
            # Parts of at least TASK_POINTS points (a whole span's are its dropped points), so that on many workers
            # a stage is not cut into tasks not much dearer than the scheduler's cost of one.
            points = len(keys) if self.plan == "all-before" or self.task is _pair_norms else sum(k - i for i, k in keys)
            n = min(len(keys), len(self.executor.parts(points, TASK_POINTS)))  # (whole spans: no empty group)
            groups = [keys[q::n] for q in range(n)]
            how = {} if self.task is _pair_norms else {
                "bound": self.delta, "depth": OPTIMAL_DEPTH if self.plan == "all-before" else None}
            res = self.executor.read(self.task, {"spans": groups}, stage="grid reduction", **how, **self.shared)
            self.cache = {s: pr for group, got in zip(groups, res, strict=True)
                          for s, pr in zip(group, got, strict=True)}
        return [self.cache[s] for s in asked]

    def admissible(self, spans: Sequence[tuple[int, int]], delta: float) -> dict[tuple[int, int], tuple[bool, float]]:
        """:meth:`_Spans.admissible` of the checker at ``delta`` (at most the criterion's bound)."""
        if delta > self.delta:
            raise ValueError(f"bound {delta} above the profiles' {self.delta}")
        out: dict[tuple[int, int], tuple[bool, float]] = {}
        open_: list[tuple[int, int]] = []
        for s, pr in zip(spans, self._get(spans), strict=True):
            ans = self.checker.answer(pr, delta)
            if ans is None:
                open_.append(s)
            else:
                out[s] = ans
        if open_:
            out.update(self.checker.admissible(open_, delta))
        return {s: out[s] for s in spans}

    def pair(self, i: int, k: int) -> float:
        """AGSSD's distance ``||G^i - G^k||`` (with ``task`` :func:`_pair_norms`)."""
        return float(self._get([(i, k)])[0])


def _ahead(checker: _Interpolant | _LineFamily, delta: float, executor: Executor, p: int,
           criterion: str) -> _Interpolant | _LineFamily | _Ahead:
    """``checker`` itself in process; on a cluster an :class:`_Ahead` for the criterion's search."""
    if not executor.remote:
        return checker
    task = _pair_norms if criterion == "agssd" else _span_profiles
    return _Ahead(checker, delta, executor, p, "all-before" if criterion == "optimal" else "extend", task,
                  {"checker": checker.portable()})


#: Largest number of sub-grids of the smaller axes that ``"optimal"`` enumerates on an N-D grid.
MAX_ENUMERATION = 4096


def _subsets(p: int, least: int) -> list[list[int]]:
    """Index sets of an axis of ``p`` values that keep both ends and at least ``least`` values, smallest first."""
    if p == 1:
        return [[0]]
    inner = range(1, p - 1)
    out = []
    for size in range(max(least, 2), p + 1):
        out += [[0, *c, p - 1] for c in itertools.combinations(inner, size - 2)]
    return out


def _optimal_tensor(interp: _Interpolant, grid: ParameterGrid, delta: float,
                    max_enumeration: int, executor: Executor) -> list[list[int]]:
    """The fewest retained points of a tensor sub-grid meeting the bound at every dropped point, exactly.

    The longest axis is decided by the dynamic programme for each choice of the other axes'
    index sets (:class:`_TensorSpans`); those choices are enumerated by increasing size, with the
    lower bounds that the lines through the grid's corners give (both ends of every axis are always
    kept, so those lines are always retained and each axis needs at least their optimum), and the
    enumeration stops once no larger choice can beat the best found.  Ties in the count are broken
    by the smaller worst error, then by the first found.
    """
    shape = grid.shape
    big = int(np.argmax(shape))
    ends = [[0, n - 1] if n > 1 else [0] for n in shape]
    lower = []
    for a in range(grid.ndim):
        corner_lines = _ahead(_lines(interp, grid, a, ends), delta, executor, shape[a], "optimal")
        scratch: dict[tuple[int, int], float] = {}
        best_line = _optimal(shape[a], delta, corner_lines, scratch) if shape[a] > 1 else [0]
        assert best_line is not None
        lower.append(len(best_line))
    choices = [list(c) for c in itertools.product(*[_subsets(n, lower[a]) if a != big else [[0]]
                                                   for a, n in enumerate(shape)])]
    if len(choices) > max_enumeration:
        raise GridError(f"criterion 'optimal' on this {' x '.join(map(str, shape))} grid would enumerate "
                        f"{len(choices)} sub-grids of the axes other than {grid.names[big]!r} (limit "
                        f"{max_enumeration}); use criterion 'interpolation', or a larger max_enumeration")
    choices.sort(key=lambda c: math.prod(len(s) for a, s in enumerate(c) if a != big))
    best: tuple[int, float, list[list[int]]] | None = None
    shared = {"interp": interp.portable(), "grid": grid, "big": big} if executor.remote else {}
    for others in choices:
        size = math.prod(len(s) for a, s in enumerate(others) if a != big)
        if best is not None and lower[big] * size > best[0]:
            break
        spans = _TensorSpans(interp, grid, big, others)
        if not spans.node_ok(0, delta):
            continue
        scratch = {}
        checker: _Checker = _Ahead(spans, delta, executor, shape[big], "all-before", _tensor_profiles,
                                 {**shared, "others": others}) if executor.remote else spans
        path = _optimal(shape[big], delta, checker, scratch)
        if path is None:
            continue
        retained = [list(o) for o in others]
        retained[big] = path
        count = len(path) * size
        if best is not None and count > best[0]:
            continue
        errs = _tensor_errors(interp, grid, retained, executor)
        worst = max(errs.values(), default=0.0)
        if best is None or (count, worst) < (best[0], best[1]):
            best = (count, worst, retained)
    if best is None:  # pragma: no cover - the full grid is always admissible
        raise GridError("no tensor sub-grid meets the bound")
    return best[2]


def _refine(interp: _Interpolant, grid: ParameterGrid, retained: list[list[int]], delta: float,
            executor: Executor) -> tuple[list[list[int]], dict[int, float]]:
    """Add grid values until the multilinear interpolation error at every dropped point is within ``delta``.

    The worst point's index is added on the axis (among those where it is dropped) whose cell
    around it spans the most grid values.  Ends at the full grid at the latest.
    """
    errs = _tensor_errors(interp, grid, retained, executor)
    while errs and max(errs.values()) > delta:
        j = max(errs, key=lambda q: (errs[q], -q))
        multi = grid.multi_index(j)
        best_axis, width = -1, -1
        for a, keep in enumerate(retained):
            if multi[a] in keep:
                continue
            pos = int(np.searchsorted(keep, multi[a]))
            w = keep[pos] - keep[pos - 1]
            if w > width:
                best_axis, width = a, w
        retained[best_axis] = sorted([*retained[best_axis], multi[best_axis]])
        errs = _tensor_errors(interp, grid, retained, executor)
    return retained, errs


def _reduce_tensor(models: Sequence[ModalModel], grid: ParameterGrid, *, delta: float, metric: Metric, sigma: float,
                   criterion: str, tol: float, max_enumeration: int,
                   executor: Executor) -> tuple[list[list[int]], dict[int, float]]:
    """Retained indices per axis and the errors at the dropped points, for a grid of several axes."""
    interp = _Interpolant(models, metric=metric, sigma=sigma, tol=tol, par=np.zeros(len(models)))
    if criterion == "optimal":
        retained = _optimal_tensor(interp, grid, float(delta), max_enumeration, executor)
        return retained, _tensor_errors(interp, grid, retained, executor)
    retained = [_axis_criterion(_lines(interp, grid, a), n, float(delta), criterion, executor)
                for a, n in enumerate(grid.shape)]
    if criterion == "interpolation":
        return _refine(interp, grid, retained, float(delta), executor)
    return retained, _tensor_errors(interp, grid, retained, executor)


@single_blas_thread
def agssd(aligned: AlignmentResult | Sequence[ModalModel], *, delta: float, metric: Metric = "h2",
          sigma: float | None = None, criterion: Criterion = "agssd", tol: float = 1e-8,
          grid: ParameterGrid | None = None, max_enumeration: int = MAX_ENUMERATION,
          executor: Executor = IN_PROCESS) -> GridReduction:
    """Drop redundant grid points: Algorithm 2 (AGSSD) or the interpolation / optimal criteria.

    On a grid of several axes the retained points form a tensor sub-grid (a subset of each axis'
    values, both ends kept), so that multilinear interpolation stays defined (see the module
    documentation, *N-D grids*).

    Parameters
    ----------
    aligned : AlignmentResult or sequence of ModalModel
        Aligned modal models in flat grid order (a sequence: with their ``parameter`` set, 1-D).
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
    grid : ParameterGrid, optional, keyword-only
        The grid of a sequence of modal models (default: the alignment's; a 1-D sequence otherwise).
    max_enumeration : int, keyword-only
        ``"optimal"`` on several axes: the largest number of index sets of the shorter axes it
        enumerates before it refuses (GridError) rather than take longer.
    executor : Executor, keyword-only
        Where the search's span checks or distances (see *Cost* in the module documentation), the
        interpolation errors at the dropped points of a candidate sub-grid (N-D: per cell) and of the
        result are computed, in parts (:mod:`.distributed`; in process by default).

    Returns
    -------
    GridReduction
    """
    models, sig = aligned_models(aligned, sigma)
    if not models:
        raise GridError("no grid points to reduce")
    if not (np.isfinite(delta) and delta > 0):
        raise InvalidValueError(f"delta = {delta} must be a positive finite number")
    if criterion not in ("agssd", "interpolation", "optimal"):
        raise InvalidValueError(f"criterion={criterion!r}; expected 'agssd', 'interpolation' or 'optimal'")
    pg = aligned.grid if grid is None and isinstance(aligned, AlignmentResult) else grid
    if pg is not None and pg.ndim > 1:
        if pg.size != len(models):
            raise GridError(f"the grid has {pg.size} points but {len(models)} aligned models were given")
        kept, errs = _reduce_tensor(models, pg, delta=delta, metric=metric, sigma=sig, criterion=criterion, tol=tol,
                                    max_enumeration=max_enumeration, executor=executor)
        _, flat = pg.subgrid(kept)
        return _result(tuple(int(i) for i in flat), criterion, metric, float(delta), sig, errs, {},
                       tuple(tuple(k) for k in kept))
    par = np.array([m.parameter for m in models])
    if not np.all(np.isfinite(par)) or np.any(np.diff(par) <= 0):
        raise GridError("aligned models must carry strictly increasing, finite parameter values")
    p = len(models)
    evaluated: dict[tuple[int, int], float] = {}
    interp = _Interpolant(models, metric=metric, sigma=sig, tol=tol)

    checker = _ahead(interp, delta, executor, p, criterion)
    if p == 1:
        retained = [0]
    elif criterion == "agssd":
        def pair(i: int, k: int) -> float:
            if (i, k) not in evaluated:
                evaluated[(i, k)] = checker.pair(i, k)
            return evaluated[(i, k)]
        retained = _agssd_published(p, float(delta), pair)
    elif criterion == "interpolation":
        retained = _greedy(p, delta, checker, evaluated)
    else:
        path = _optimal(p, delta, checker, evaluated)
        assert path is not None  # a span of two neighbours drops nothing: every point is reachable
        retained = path
    spans = [(i, k) for i, k in itertools.pairwise(retained) if k > i + 1]
    j = np.concatenate([np.arange(i + 1, k, dtype=np.intp) for i, k in spans]) if spans else np.zeros(0, np.intp)
    ends = np.concatenate([np.full((k - i - 1, 2), (i, k), dtype=np.intp) for i, k in spans]) if spans \
        else np.zeros((0, 2), np.intp)
    t = (par[j] - par[ends[:, 0]]) / (par[ends[:, 1]] - par[ends[:, 0]])
    dropped = _errors_at(interp, j, ends, np.stack([1.0 - t, t], axis=1), executor)
    return _result(tuple(retained), criterion, metric, float(delta), sig, dropped, evaluated, (tuple(retained),))


def _result(retained: tuple[int, ...], criterion: str, metric: str, delta: float, sigma: float,
            dropped: dict[int, float], evaluated: dict[tuple[int, int], float],
            retained_axes: tuple[tuple[int, ...], ...]) -> GridReduction:
    worst = max(dropped, key=lambda j: (dropped[j], -j)) if dropped else -1
    return GridReduction(retained, criterion, metric, delta, sigma, dropped, evaluated, retained_axes,
                         dropped[worst] if dropped else 0.0, worst)
