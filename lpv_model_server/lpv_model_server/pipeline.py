"""The offline pipeline in one call: modal form -> alignment -> grid reduction -> CMCA -> reduced grid.

This is what ``lpv-grid build`` runs; it is a library function so scripts and
tests get exactly the same result as the command line.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._blas import single_blas_thread
from ._version import __version__
from .alignment import AlignmentResult, RealModes, Strategy, align_modes, with_mode_names
from .distributed import CONNECT_TIMEOUT_S, open_executor
from .errors import AlignmentError, InvalidValueError
from .gridding import Criterion, GridReduction, agssd
from .modal import modal_form_set
from .mode_names import ModeNaming
from .model import ModelSet
from .norms import Metric
from .reduction import CmcaResult, Variant, cmca
from .schedule import LpvGrid

__all__ = ["BuildResult", "build_grid", "summary"]

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True, eq=False)
class BuildResult:
    """Everything the pipeline computed.

    Attributes
    ----------
    models : ModelSet
        The full-order input set.
    alignment : AlignmentResult
        Aligned full-order modal models at every grid point.
    reduction : GridReduction
        Retained grid points.
    cmca : CmcaResult
        Modal costs over every grid point and the retained modes.
    grid : LpvGrid
        Reduced aligned models at the retained points (the grid file's content).
    """

    models: ModelSet
    alignment: AlignmentResult
    reduction: GridReduction
    cmca: CmcaResult
    grid: LpvGrid

    @property
    def naming(self) -> ModeNaming:
        """The names of the aligned modes: :attr:`.AlignmentResult.naming` (set by :func:`build_grid`), or
        the fallback names for an alignment that was not named (:func:`.with_mode_names`)."""
        return self.alignment.naming or _fallback_naming(self.alignment)

    @property
    def mode_names(self) -> tuple[str, ...]:
        """The name of every aligned mode, by aligned index (:attr:`naming`)."""
        return self.naming.names


def _fallback_naming(alignment: AlignmentResult) -> ModeNaming:
    naming = with_mode_names(alignment).naming
    assert naming is not None
    return naming


def _noop(_stage: str, _done: int, _total: int) -> None:
    return None


@single_blas_thread
def build_grid(models: ModelSet, *, norm: Metric = "h2", delta: float, criterion: Criterion = "interpolation",
               n_modes: int | None = None, energy: float | None = None, sigma: float | None = None,
               strategy: Strategy = "assignment", variant: Variant = "sigma",
               source_hash: str | None = None, progress: Progress = _noop,
               allow_inconsistent: bool = False, scheduler: str | None = None, workers: int | None = None,
               connect_timeout: float = CONNECT_TIMEOUT_S, real_modes: RealModes = "auto",
               mode_names: Sequence[Sequence[str]] = (), source_file: str | None = None) -> BuildResult:
    """Run the whole offline pipeline on a model set.

    Parameters
    ----------
    models : ModelSet
        Full-order models on the parameter grid (with ``rigid_states`` if any).
    norm : {"h2", "hinf"}, keyword-only
        Metric for alignment (eq. 12) and grid reduction (eq. 13 / 15).
    delta : float, keyword-only
        Error bound of the grid reduction.
    criterion : {"agssd", "interpolation", "optimal"}, keyword-only
    n_modes, energy : keyword-only
        CMCA selection: number of aeroelastic modes, or cumulative cost fraction.
    sigma : float, optional, keyword-only
        Shift; automatic when omitted (see :func:`.auto_sigma`).
    strategy : {"assignment", "greedy"}, keyword-only
    variant : {"sigma", "stable"}, keyword-only
        CMCA costs used for the ranking.
    source_hash : str, optional, keyword-only
        Hash of the source file, recorded in the provenance.
    progress : callable, keyword-only
        ``progress(stage, done, total)`` after each stage and after each of its per-point / per-edge
        calls (or Dask tasks).
    allow_inconsistent : bool, keyword-only
        Go on when the alignment's face check finds inconsistent faces (N-D grids); by default
        that is an :class:`~lpv_model_server.errors.AlignmentError` naming them.
    scheduler : str, optional, keyword-only
        Run the independent work on the ``dask.distributed`` scheduler at this address.
    workers : int, optional, keyword-only
        Run it on a local Dask cluster of this many worker processes (started and closed here).
        With neither, everything runs in this process.  See :func:`.open_executor` (the errors it
        raises) and :mod:`.distributed`; the result is the same either way.
    connect_timeout : float, keyword-only
        With ``scheduler``: seconds to wait for it to answer and for a first worker.
    real_modes : {"auto", "distance", "order"}, keyword-only
        How alignment matches the real (1x1) modes (:mod:`.alignment`): on a 1-D grid ``"auto"``
        is the paper's eq. (12), on a grid with faces the order of the real eigenvalues.
    mode_names : sequence of sequence of str, keyword-only
        Names of the aeroelastic modes in each point's own modal-form order: one row per grid
        point (flat order; their character is then checked along the grid), one row for the first
        point, or none (``"mode k (w rad/s)"``); see :func:`.with_mode_names`.  The grid keeps
        the names of its modes when they were given.
    source_file : str, optional, keyword-only
        The model-set file ``models`` was loaded from.  On a cluster whose workers all read the same
        set there, they read their points from it instead of getting the models from here
        (:meth:`.DaskExecutor.read_models`).

    Returns
    -------
    BuildResult

    Raises
    ------
    AlignmentError
        If some elementary faces of the grid are inconsistent and ``allow_inconsistent`` is false.
    """
    if (n_modes is None) == (energy is None):
        raise InvalidValueError("give exactly one of n_modes and energy")
    with open_executor(scheduler=scheduler, workers=workers, progress=progress, timeout=connect_timeout) as ex:
        if source_file is not None:
            ex.read_models(models, source_file)
        modal = modal_form_set(models, executor=ex)
        aligned = with_mode_names(align_modes(modal, metric=norm, sigma=sigma, strategy=strategy, grid=models.grid,
                                              executor=ex, real_modes=real_modes), mode_names)
        if aligned.inconsistent_faces and not allow_inconsistent:
            raise AlignmentError(f"{len(aligned.inconsistent_faces)} elementary face(s) of the grid are inconsistent "
                                 "(the mode matchings around them do not compose to the identity): "
                                 + "; ".join(_face_text(f, models) for f in aligned.inconsistent_faces[:5])
                                 + (" ..." if len(aligned.inconsistent_faces) > 5 else "")
                                 + "; check those points, or build anyway with allow_inconsistent "
                                 "(--allow-inconsistent)")
        progress("grid reduction", 0, 1)
        red = agssd(aligned, delta=delta, metric=norm, criterion=criterion, executor=ex)
        costs = cmca(aligned, n_modes=n_modes, energy=energy, variant=variant, executor=ex)
    nd = models.grid.ndim > 1
    axes: dict[str, Any] = ({"parameter_names": list(models.grid.names), "source_axes": models.grid.as_dict(),
                             "retained_axes": {n: list(r) for n, r in zip(models.grid.names, red.retained_axes,
                                                                          strict=True)},
                             "inconsistent_faces": len(aligned.inconsistent_faces)} if nd else
                            {"parameter_name": models.parameter_name, "source_points": models.parameter.tolist()})
    provenance: dict[str, Any] = {
        "tool": "lpv_model_server",
        "tool_version": __version__,
        "source_hash": source_hash,
        **axes,
        "norm": norm,
        "delta": float(delta),
        "criterion": criterion,
        "sigma": float(aligned.sigma),
        "sigma_auto": bool(aligned.sigma_auto),
        "strategy": strategy,
        # 1-D grid files built by the paper's rule keep their bytes (and grid_id) of before this key.
        **({"real_modes": aligned.real_modes} if nd or aligned.real_modes != "distance" else {}),
        "cmca_variant": variant,
        "cmca_n_modes": n_modes,
        "cmca_energy": energy,
        "retained_points": list(red.retained),
        "retained_modes": list(costs.retained),
        "n_modes_full": aligned.n_modes,
    }
    sub = models.grid.subgrid(red.retained_axes)[0] if nd else None
    naming = aligned.naming
    assert naming is not None
    grid = costs.grid(red.retained, parameter_name=models.grid.names[0], provenance=provenance, axes=sub,
                      mode_names=naming.names if naming.given else ())
    return BuildResult(models, aligned, red, costs, grid)


def _face_text(face: dict[str, Any], models: ModelSet) -> str:
    axes = face["axes"]
    corner = models.grid.point(face["points"][0])
    where = ", ".join(f"{n} {v:g}" for n, v in zip(models.grid.names, corner, strict=True))
    return f"{axes[0]} x {axes[1]} face at ({where}), points {face['points']}, modes {face['modes']}"


def _nan_to_none(values: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(v) else float(v) for v in values]


def summary(result: BuildResult, *, grid_id: str | None = None) -> dict[str, Any]:
    """The JSON summary of ``lpv-grid build`` (plain Python types only).

    A 1-D build's keys are those of :func:`_summary_1d`; an N-D build has them too, where they apply
    (flat point numbers; ``parameter`` and ``retained_parameter`` replaced by ``axes``, ``retained``
    and ``retained_points_values``), plus ``aligned_eigenvalues`` of shape ``(p1, ..., pk, m, 2)``,
    ``alignment_parents``, ``real_modes``, ``inconsistent_faces``, ``twisted_faces`` and
    ``max_interpolation_error`` ``{value, point}``.
    """
    al, red = result.alignment, result.reduction
    eig = al.eigenvalues
    out = _summary_1d(result, grid_id)
    grid = result.models.grid
    if grid.ndim == 1:
        return out
    pairs = np.stack([eig.real, np.abs(eig.imag)], axis=-1).reshape(*grid.shape, eig.shape[1], 2)
    del out["parameter"], out["retained_parameter"]
    out.update({
        "axes": grid.as_dict(),
        "retained": {n: list(r) for n, r in zip(grid.names, red.retained_axes, strict=True)},
        "retained_points_values": [list(grid.point(i)) for i in red.retained],
        "aligned_eigenvalues": pairs.tolist(),
        "alignment_parents": [int(v) for v in (al.parents if al.parents is not None else [])],
        "real_modes": al.real_modes,
        "inconsistent_faces": [dict(f) for f in al.inconsistent_faces],
        "twisted_faces": [dict(f) for f in al.twisted_faces],
        "max_interpolation_error": {"value": float(red.max_error),
                                    "point": None if red.max_error_point < 0 else {
                                        "index": int(red.max_error_point),
                                        **dict(zip(grid.names, grid.point(red.max_error_point), strict=True))}},
    })
    return out


def _summary_1d(result: BuildResult, grid_id: str | None) -> dict[str, Any]:
    """The summary's keys of a 1-D build (on N-D, ``parameter`` and ``retained_parameter`` are then dropped)."""
    al, red, cm = result.alignment, result.reduction, result.cmca
    eig = al.eigenvalues
    first_axis = result.models.grid.points[:, 0]
    return {
        "grid_id": grid_id,
        "sigma": float(al.sigma),
        "sigma_auto": bool(al.sigma_auto),
        "norm": red.metric,
        "delta": red.delta,
        "criterion": red.criterion,
        "strategy": al.strategy,
        "parameter": first_axis.tolist(),
        "aligned_eigenvalues": [[[float(z.real), float(abs(z.imag))] for z in row] for row in eig],
        "permutations": al.permutations.tolist(),
        "alignment_costs": [[float(c) for c in row] for row in al.costs],
        "ambiguous_matches": [[int(i), int(j)] for i, j in np.argwhere(al.ambiguous)],
        "retained_points": list(red.retained),
        "retained_parameter": [float(first_axis[i]) for i in red.retained],
        "dropped_errors": {str(j): float(e) for j, e in sorted(red.dropped_errors.items())},
        "modal_costs": {
            "variant": cm.variant,
            "sigma_shifted": [float(v) for v in cm.composite_sigma],
            "stable_only": _nan_to_none(cm.composite_stable),
            "ranking": list(cm.ranking),
        },
        "unstable_modes": [int(j) for j in np.flatnonzero(cm.unstable)],
        "retained_modes": list(cm.retained),
        "n_states_full": int(result.models[0].n_states),
        "n_states_reduced": int(result.grid.models[0].n_states),
        **_names_summary(result),
    }


def _names_summary(result: BuildResult) -> dict[str, Any]:
    """``mode_names`` (every aligned mode), ``retained_mode_names``, ``mode_names_source`` and
    ``mode_name_warnings`` (the modes whose character changes along the grid)."""
    naming = result.naming
    source = ("the set, checked at every grid point" if naming.checked else "the set, first grid point only"
              if naming.given else "fallback: mode k (natural frequency at the first grid point), k 1-based")
    return {
        "mode_names": list(naming.names),
        "retained_mode_names": [naming.names[j] for j in result.cmca.retained],
        "mode_names_source": source,
        "mode_name_warnings": [dict(c) for c in naming.changes],
    }
