"""The report's figures of a build on several axes (a Mach x altitude envelope, ...).

Drawn over the first two axes; with more axes each map shows the worst case over the others
(the least damping, the largest error) and the retained values of the first two axes.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from matplotlib import colormaps
from matplotlib.colors import LogNorm, TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..io.modelset_files import FlutterPoint
from ..pipeline import BuildResult
from ._common import FloatArray, new_figure

__all__ = ["damping_map", "fig_error_map", "fig_flutter_boundary", "fig_retained_subgrid", "unstable_mode_names"]


def _label(name: str) -> str:
    return {"mach": "Mach", "altitude": "altitude (m)"}.get(name, name)


def damping_map(result: BuildResult) -> FloatArray:
    """Least damping ratio ``zeta = -Re(lambda) / |lambda|`` over the aeroelastic modes at every point,
    shape ``(p1, p2)`` (the minimum over further axes)."""
    eig = result.alignment.eigenvalues
    zeta = np.min(-eig.real / np.maximum(np.abs(eig), 1e-300), axis=1)
    full = zeta.reshape(result.models.grid.shape)
    return np.asarray(full.reshape(*full.shape[:2], -1).min(axis=2), dtype=float)


def unstable_mode_names(result: BuildResult) -> list[str]:
    """Names of the aligned modes unstable at some grid point (the flutter modes), by aligned index."""
    eig = result.alignment.eigenvalues
    return [result.mode_names[int(j)] for j in np.flatnonzero((eig.real > 0).any(axis=0))]


def fig_flutter_boundary(result: BuildResult, flutter: Mapping[float, FlutterPoint] | None = None) -> Figure:
    """The least damping ratio over the first two axes, its zero contour (the flutter boundary) drawn.

    Parameters
    ----------
    result : BuildResult
    flutter : mapping of float to FlutterPoint, optional
        Altitude (m) -> the flutter onsets there, as :func:`~lpv_model_server.io.load_flutter_points`
        reads them from the model-set file.  On a Mach x altitude grid they are drawn too: the p-k
        solver's flutter Mach per altitude (the second boundary) and the state-space models' onset
        from their eigenvalues, refined between the grid points (which the contour, linear in the
        damping ratio between them, only approximates where the grid is coarse).
    """
    g = result.models.grid
    x, y = g.values[0], g.values[1]
    z = damping_map(result)
    fig = new_figure(9.0, 5.5)
    ax = fig.subplots()
    lim = float(np.max(np.abs(z))) or 1.0
    norm = TwoSlopeNorm(vcenter=0.0, vmin=min(float(z.min()), -1e-6 * lim), vmax=max(float(z.max()), 1e-6 * lim))
    mesh = ax.pcolormesh(x, y, z.T, shading="nearest", cmap=colormaps["RdBu"], norm=norm)
    fig.colorbar(mesh, ax=ax, label="least aeroelastic damping ratio ζ")
    handles: list[Line2D] = []
    if z.min() < 0 < z.max() and x.size > 1 and y.size > 1:
        ax.contour(x, y, z.T, levels=[0.0], colors="k", linewidths=2.0)
        # a contour set has no legend entry of its own: a proxy line says what it is (an inline label
        # would cut the line where it is placed)
        handles.append(Line2D([], [], color="k", lw=2.0, label="state-space models on the grid, ζ = 0: "
                              + ", ".join(unstable_mode_names(result))))
    if flutter and g.names[:2] == ("mach", "altitude"):
        alts = sorted(flutter)
        ss = [(h, m) for h in alts if (m := flutter[h].state_space_mach) is not None]
        pk = [(h, m) for h in alts if (m := flutter[h].pk_mach) is not None]
        (ss_line,) = ax.plot([m for _h, m in ss], [h for h, _m in ss], "x", color="k", ms=8, mew=2,
                             label="state-space models: onset from the eigenvalues")
        (pk_line,) = ax.plot([m for _h, m in pk], [h for h, _m in pk], "o--", color="tab:green", lw=2.0, ms=6,
                             label="p-k solver (Theodorsen): flutter Mach per altitude")
        handles += [ss_line, pk_line]
    xx, yy = np.meshgrid(x, y, indexing="ij")
    ax.plot(xx.ravel(), yy.ravel(), ".", color="0.3", ms=3)
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=8)  # the stable (low Mach) side
    ax.set_xlabel(_label(g.names[0]))
    ax.set_ylabel(_label(g.names[1]))
    more = "" if g.ndim == 2 else f" (least over {', '.join(g.names[2:])})"
    ax.set_title(f"flutter boundary: least damping ratio of the aligned aeroelastic modes{more}")
    return fig


def fig_retained_subgrid(result: BuildResult) -> Figure:
    """The full grid and the retained tensor sub-grid over the first two axes."""
    g = result.models.grid
    red = result.reduction
    x, y = g.values[0], g.values[1]
    fig = new_figure(9.0, 5.5)
    ax = fig.subplots()
    xx, yy = np.meshgrid(x, y, indexing="ij")
    ax.plot(xx.ravel(), yy.ravel(), "o", mfc="none", color="0.6", label=f"full grid ({g.size} points)")
    rx, ry = np.meshgrid(x[list(red.retained_axes[0])], y[list(red.retained_axes[1])], indexing="ij")
    ax.plot(rx.ravel(), ry.ravel(), "s", color="tab:blue", label=f"retained ({len(red.retained)} points)")
    for v in x[list(red.retained_axes[0])]:
        ax.axvline(float(v), color="tab:blue", alpha=0.15)
    for v in y[list(red.retained_axes[1])]:
        ax.axhline(float(v), color="tab:blue", alpha=0.15)
    ax.set_xlabel(_label(g.names[0]))
    ax.set_ylabel(_label(g.names[1]))
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"retained tensor sub-grid, criterion '{red.criterion}', δ = {red.delta:g} ({red.metric})")
    return fig


def fig_error_map(result: BuildResult) -> Figure:
    """The interpolation error at every dropped point (multilinear interpolant of its cell) as a map."""
    g = result.models.grid
    red = result.reduction
    fig = new_figure(9.0, 5.5)
    ax = fig.subplots()
    x, y = g.values[0], g.values[1]
    err = np.full(g.size, np.nan)
    for j, e in red.dropped_errors.items():
        err[j] = e
    shaped = err.reshape(*g.shape[:2], -1)
    # the largest over further axes; NaN (nothing dropped there) where every value is NaN
    worst = np.where(np.isfinite(shaped).any(axis=2), np.max(np.nan_to_num(shaped, nan=-np.inf), axis=2), np.nan)
    xx, yy = np.meshgrid(x, y, indexing="ij")
    rx, ry = np.meshgrid(x[list(red.retained_axes[0])], y[list(red.retained_axes[1])], indexing="ij")
    ax.plot(rx.ravel(), ry.ravel(), "s", color="k", ms=4, label="retained")
    ok = np.isfinite(worst)
    if np.any(ok):
        vals = worst[ok]
        norm = LogNorm(vmin=max(float(vals.min()), 1e-12 * float(vals.max())), vmax=max(float(vals.max()),
                                                                                     float(red.delta)))
        sc = ax.scatter(xx[ok], yy[ok], c=vals, cmap=colormaps["magma_r"], norm=norm, s=60, edgecolors="k",
                        label="dropped")
        fig.colorbar(sc, ax=ax, label=f"interpolation error ({red.metric}, σ-shifted)")
    if red.max_error_point >= 0:
        px, py = g.point(red.max_error_point)[:2]
        ax.annotate(f"max {red.max_error:.3g} (δ = {red.delta:g})", (px, py), xytext=(8, 8),
                    textcoords="offset points", fontsize=8)
    ax.set_xlabel(_label(g.names[0]))
    ax.set_ylabel(_label(g.names[1]))
    ax.legend(loc="upper left", fontsize=8)
    more = "" if g.ndim == 2 else f" (largest over {', '.join(g.names[2:])})"
    ax.set_title(f"interpolation error at the dropped points{more}")
    return fig
