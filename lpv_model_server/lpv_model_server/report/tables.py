"""The report's computed tables: the error-bound sweep (Fig. 6) and the composite modal costs (Tables 2-3)."""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ..errors import ConvergenceError
from ..gridding import agssd, interpolation_errors, modal_difference_norm
from ..norms import Metric
from ..pipeline import BuildResult
from ._common import FloatArray
from .figures import Sweep, ranking

#: Relative accuracy of the sigma-Hinf norms in the sweep (ample for counting retained points).
HINF_TOL = 1e-3


def default_deltas(result: BuildResult, count: int = 10) -> FloatArray:
    """Log-spaced error bounds spanning the data's error scale (sigma-H2).

    From half the smallest error of the criterion at its finest step (interpolating
    each interior point from its neighbours, or the neighbour pair error for
    ``"agssd"``) to twice the coarsest (the whole envelope in one step), widened
    to include the build's ``delta`` and its dropped-point errors.
    """
    al, red = result.alignment, result.reduction
    models, sig, p = al.models, al.sigma, len(al.models)
    errs: list[float] = [red.delta, *red.dropped_errors.values()]
    if p >= 2 and red.criterion == "agssd":
        errs += [modal_difference_norm(models[j], models[j + 1], metric="h2", sigma=sig) for j in range(p - 1)]
        errs.append(modal_difference_norm(models[0], models[-1], metric="h2", sigma=sig))
    elif p >= 3:
        for j in range(1, p - 1):
            errs += interpolation_errors(models, j - 1, j + 1, metric="h2", sigma=sig).values()
        errs += interpolation_errors(models, 0, p - 1, metric="h2", sigma=sig).values()
    pos = np.array([e for e in errs if np.isfinite(e) and e > 0])
    lo, hi = (float(pos.min()) * 0.5, float(pos.max()) * 2.0) if pos.size else (red.delta / 10, red.delta * 10)
    if hi <= lo * 1.01:
        lo, hi = lo / 10.0, hi * 10.0
    return np.asarray(np.geomspace(lo, hi, count), dtype=np.float64)


def run_sweep(result: BuildResult, deltas: Sequence[float], norms: Sequence[Metric] = ("h2", "hinf"),
              step: Callable[[str, int, int], None] | None = None) -> Sweep:
    """Retained-point counts of :func:`.agssd` (the build's alignment and criterion) for each bound and norm."""
    ds = np.sort(np.asarray([float(d) for d in deltas], dtype=np.float64))
    out: dict[str, FloatArray] = {}
    crit = result.reduction.criterion
    total = len(norms) * ds.size
    done = 0
    for metric in norms:
        counts = np.full(ds.size, np.nan)
        tol = HINF_TOL if metric == "hinf" else 1e-8
        for k, d in enumerate(ds):
            try:
                red = agssd(result.alignment, delta=float(d), metric=metric, criterion=crit,  # type: ignore[arg-type]
                            tol=tol)
                counts[k] = len(red.retained)
            except ConvergenceError:
                counts[k] = np.nan
            done += 1
            if step is not None:
                step(metric, done, total)
        out[metric] = counts
    return Sweep(ds, out, crit)


def write_sweep_csv(sweep: Sweep, path: Path) -> Path:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        metrics = list(sweep.retained)
        w.writerow(["delta", *[f"retained_{m}" for m in metrics]])
        for k, d in enumerate(sweep.deltas):
            row: list[str] = [f"{d:.10g}"]
            for m in metrics:
                c = sweep.retained[m][k]
                row.append("" if not np.isfinite(c) else str(int(c)))
            w.writerow(row)
    return path


def write_cost_table(result: BuildResult, composite: FloatArray, path: Path) -> Path:
    """Composite modal costs by decreasing ``|M_j|`` (omitted modes, NaN, absent), as Tables 2-3.

    Columns: ``rank`` (1-based), ``mode`` (aligned index, 0-based), ``total_cost``,
    ``share`` and ``cumulative_share`` of ``sum |M_j|``, ``retained`` and
    ``unstable`` flags (0/1), ``name`` (the mode's name, :attr:`.BuildResult.mode_names`).
    """
    order = ranking(composite)
    total = float(np.sum(np.abs(composite[order]))) if order else 0.0
    cm = result.cmca
    acc = 0.0
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["rank", "mode", "total_cost", "share", "cumulative_share", "retained", "unstable", "name"])
        for r, j in enumerate(order, start=1):
            v = float(composite[j])
            share = abs(v) / total if total > 0 else 0.0
            acc += share
            w.writerow([r, j, f"{v:.10g}", f"{share:.6f}", f"{acc:.6f}", int(j in cm.retained),
                        int(bool(cm.unstable[j])), result.mode_names[j]])
    return path
