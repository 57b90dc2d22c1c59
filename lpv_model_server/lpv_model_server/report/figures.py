"""The report's figures (types of Figs. 4-20 of Al-Jiboory et al. 2017), each built on its own Agg figure.

Every function returns a :class:`matplotlib.figure.Figure`; nothing touches pyplot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from numpy.typing import NDArray

from ..gridding import interpolate_modal
from ..model import StateSpaceModel
from ..pipeline import BuildResult
from ..simulate import frequency_response
from ._common import (
    ComplexArray,
    FloatArray,
    bending_channel,
    excitation,
    label,
    magnitude,
    mark_unstable,
    new_figure,
    omega_grid,
    pitch_rate_channel,
    time_response,
    time_setup,
    unit,
)


def gain_label(out: str, src: str) -> str:
    """``|out / src| (unit per unit input)``, without a unit when it is unknown."""
    u = unit(out)
    return f"|{out} / {src}|" + ("" if u == "-" else f" ({u} per unit {src})")


_MODE_COLORS = colormaps["tab20"]
_MACH_CMAP = colormaps["viridis"]


def _mode_color(j: int) -> tuple[float, float, float, float]:
    r, g, b, a = _MODE_COLORS(j % 20)
    return (float(r), float(g), float(b), float(a))


def _mach_colorbar(fig: Figure, ax: Axes | Sequence[Axes], mach: FloatArray, name: str) -> Normalize:
    norm = Normalize(float(mach[0]), float(mach[-1]) if mach[-1] > mach[0] else float(mach[0]) + 1e-9)
    sm = ScalarMappable(norm=norm, cmap=_MACH_CMAP)
    fig.colorbar(sm, ax=ax, label=name.capitalize() if name.lower() != "mach" else "Mach")
    return norm


def _pname(result: BuildResult) -> str:
    name = result.models.parameter_name
    return "Mach" if name.lower() == "mach" else name


# ----------------------------------------------------------------------------------------------- Fig. 4


def scrambled_frequencies(result: BuildResult) -> FloatArray:
    """``|lambda|`` in each point's own (frequency-sorted modal-form) order, shape (p, m)."""
    al = result.alignment
    freq = np.abs(al.eigenvalues)
    out = np.empty_like(freq)
    out[np.arange(freq.shape[0])[:, None], al.permutations] = freq
    return np.asarray(out, dtype=np.float64)


def fig_alignment(result: BuildResult) -> Figure:
    """Modal frequencies over the grid before (frequency order) and after alignment (Fig. 4)."""
    al = result.alignment
    mach = result.models.parameter
    aligned = np.abs(al.eigenvalues)
    scrambled = scrambled_frequencies(result)
    m = aligned.shape[1]
    fig = new_figure(12.0, 5.0)
    left, right = fig.subplots(1, 2, sharey=True)
    for k in range(m):
        left.plot(mach, scrambled[:, k], color="0.6", lw=0.8)
        right.plot(mach, aligned[:, k], color=_mode_color(k), lw=1.2, label=result.mode_names[k])
    # Markers carry the aligned identity: on the left the colours of a slot change where modes swap order.
    identity = np.argsort(al.permutations, axis=1)  # identity[i, k]: aligned mode in slot k of point i
    left.scatter(np.repeat(mach, m), scrambled.ravel(), s=16, zorder=3,
                 c=[_mode_color(int(j)) for j in identity.ravel()])
    right.scatter(np.repeat(mach, m), aligned.ravel(), s=10, zorder=3,
                  c=[_mode_color(j) for _ in range(mach.size) for j in range(m)])
    left.set_title("before alignment: each point's frequency order\n(lines: order slot; markers: aligned mode)")
    right.set_title("after alignment (Algorithm 1)")
    for ax in (left, right):
        ax.set_xlabel(_pname(result))
        ax.grid(True, alpha=0.3)
    left.set_ylabel("natural frequency |λ| (rad/s)")
    pos = aligned[aligned > 0]
    if pos.size and float(pos.max()) > 20.0 * float(pos.min()):
        left.set_yscale("log")
    if m <= 40:
        right.legend(fontsize="x-small", ncol=2 if m > 10 else 1, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


# ----------------------------------------------------------------------------------------------- Fig. 5


def order_changes(result: BuildResult) -> NDArray[np.intp]:
    """How often each aligned mode changes its place in the frequency order along the grid, shape (m,)."""
    perm = result.alignment.permutations
    if perm.shape[0] < 2:
        return np.zeros(perm.shape[1], dtype=np.intp)
    return np.asarray(np.count_nonzero(np.diff(perm, axis=0), axis=0), dtype=np.intp)


def most_reordered_mode(result: BuildResult) -> int:
    """Aligned mode whose position in the frequency order changes most along the grid.

    Ties (e.g. no mode ever changes place) go to the widest range of places, then the largest relative
    frequency variation, then the lowest index.
    """
    perm = result.alignment.permutations
    m = perm.shape[1]
    if m == 0:
        return 0
    changes = order_changes(result)
    span = np.ptp(perm, axis=0)
    freq = np.abs(result.alignment.eigenvalues)
    rel = np.ptp(freq, axis=0) / np.maximum(freq.mean(axis=0), 1e-300)
    keys = sorted(range(m), key=lambda j: (-int(changes[j]), -int(span[j]), -float(rel[j]), j))
    return keys[0]


def _block_gain(model: StateSpaceModel, block: slice, omega: FloatArray) -> FloatArray:
    """Peak singular value of one modal block's transfer function (all inputs ``[u, w]``) over ``omega``."""
    sub = StateSpaceModel(model.a[block, block], model.b[block], model.c[:, block], None, model.e[block])
    g = frequency_response(sub, omega, inputs="all")
    return np.asarray(np.linalg.norm(g, ord=2, axis=(1, 2)), dtype=np.float64)


def fig_mode_frequency_response(result: BuildResult, mode: int) -> Figure:
    """Frequency response of one mode at every grid point, before vs after alignment (Fig. 5)."""
    al = result.alignment
    mach = result.models.parameter
    perm = al.permutations
    slot = int(perm[0, mode])
    # Before alignment "mode #slot" at point i is the slot-th mode of that point's own frequency order.
    before = [int(np.flatnonzero(perm[i] == slot)[0]) for i in range(mach.size)]
    eig = al.eigenvalues
    involved = np.concatenate([eig[:, mode], eig[np.arange(mach.size), before]])
    omega = omega_grid(involved, 800, low=0.3, high=3.0)
    fig = new_figure(12.0, 4.8)
    axes = fig.subplots(1, 2, sharey=True)
    norm = _mach_colorbar(fig, list(axes), mach, _pname(result))
    for i, mm in enumerate(al.models):
        col = _MACH_CMAP(norm(mach[i]))
        axes[0].loglog(omega, _block_gain(mm.model, mm.block(before[i]), omega), color=col, lw=1.0)
        axes[1].loglog(omega, _block_gain(mm.model, mm.block(mode), omega), color=col, lw=1.0)
    axes[0].set_title(f"before alignment: mode #{slot} of each point's frequency order")
    axes[1].set_title(f"after alignment: aligned mode #{mode} ({result.mode_names[mode]})")
    axes[0].set_ylabel("peak gain σ_max of the modal transfer function")
    for ax in axes:
        ax.set_xlabel("frequency ω (rad/s)")
        ax.grid(True, which="both", alpha=0.3)
    return fig


# ----------------------------------------------------------------------------------------------- Fig. 6


@dataclass(frozen=True)
class Sweep:
    """Retained grid points against the error bound, per norm (NaN where a norm was not evaluated)."""

    deltas: FloatArray
    retained: dict[str, NDArray[np.float64]]
    criterion: str


def fig_retained_vs_delta(result: BuildResult, sweep: Sweep) -> Figure:
    """Number of retained grid points as a function of the error bound (Fig. 6)."""
    fig = new_figure(8.0, 4.8)
    ax = fig.subplots()
    styles = {"h2": ("*-", "σ-shifted H2 norm"), "hinf": ("o-", "σ-shifted H∞ norm")}
    for metric, counts in sweep.retained.items():
        style, text = styles.get(metric, (".-", metric))
        ok = np.isfinite(counts)
        ax.semilogx(sweep.deltas[ok], counts[ok], style, ms=8, mfc="none" if metric == "hinf" else None,
                    label=text)
    red = result.reduction
    ax.axvline(red.delta, color="k", ls=":", lw=1.0)
    ax.plot([red.delta], [len(red.retained)], "s", color="tab:red", ms=8,
            label=f"this build: δ = {red.delta:g} ({red.metric}), {len(red.retained)} points")
    ax.set_xlabel("error bound δ (norm units)")
    ax.set_ylabel("number of retained grid points")
    ax.set_title(f"retained points vs error bound (criterion '{sweep.criterion}', "
                 f"{len(result.models)} points in the set)")
    ax.set_ylim(0, len(result.models) + 1)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return fig


# ----------------------------------------------------------------------------------------------- Figs. 7-13


def bracket(retained: Sequence[int], j: int) -> tuple[int, int]:
    """The retained points on either side of grid point ``j``."""
    ret = sorted(retained)
    k = int(np.searchsorted(ret, j))
    return ret[k - 1], ret[k]


def interpolated_models(result: BuildResult, j: int) -> tuple[StateSpaceModel, StateSpaceModel]:
    """At dropped point ``j``: the interpolated full-order aligned model and the reduced-grid model."""
    al = result.alignment
    i, k = bracket(result.reduction.retained, j)
    par = result.models.parameter
    t = float((par[j] - par[i]) / (par[k] - par[i]))
    full = interpolate_modal(al.models[i], al.models[k], t).model
    reduced = result.grid.evaluate(float(par[j]), out_of_envelope="clamp").model
    return full, reduced


def _time_axes(fig: Figure, count: int) -> list[Axes]:
    cols = 1 if count == 1 else 2
    rows = (count + cols - 1) // cols
    grid = fig.subplots(rows, cols, squeeze=False)
    axes = [ax for row in grid for ax in row]
    for ax in axes[count:]:
        ax.set_visible(False)
    return axes[:count]


def fig_interp_time(result: BuildResult, j: int, outputs: Sequence[int]) -> Figure:
    """Time responses at a dropped point: actual vs interpolated full-order vs reduced grid (Figs. 7, 9, 11-13)."""
    actual = result.models[j]
    full, reduced = interpolated_models(result, j)
    exc = excitation(actual)
    setup = time_setup(actual, exc, result.alignment.eigenvalues[j])
    ys = [time_response(mdl, exc, setup) for mdl in (actual, full, reduced)]
    names = actual.output_names
    fig = new_figure(12.0, 3.6 * ((len(outputs) + 1) // 2))
    axes = _time_axes(fig, len(outputs))
    tags = ("actual full-order model", "interpolated full-order aligned model",
            f"interpolated reduced grid ({reduced.n_states} states)")
    for ax, o in zip(axes, outputs, strict=True):
        for y, tag, st in zip(ys, tags, ("-", "--", ":"), strict=True):
            ax.plot(setup.t, y[:, o], st, lw=1.3, label=tag)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label(names[o]))
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    i, k = bracket(result.reduction.retained, j)
    par = result.models.parameter
    fig.suptitle(f"grid point {j} ({_pname(result)} {par[j]:.3g}) interpolated between points {i} and {k} "
                 f"({par[i]:.3g}, {par[k]:.3g}): {setup.text}")
    return fig


def fig_interp_freq(result: BuildResult, j: int, outputs: Sequence[int]) -> Figure:
    """Frequency responses at a dropped point (Figs. 8, 10)."""
    actual = result.models[j]
    full, reduced = interpolated_models(result, j)
    exc = excitation(actual)
    omega = omega_grid(np.linalg.eigvals(actual.a).astype(np.complex128))
    mags = [magnitude(mdl, exc, omega, outputs) for mdl in (actual, full, reduced)]
    names = actual.output_names
    fig = new_figure(12.0, 3.6 * ((len(outputs) + 1) // 2))
    axes = _time_axes(fig, len(outputs))
    tags = ("actual full-order model", "interpolated full-order aligned model",
            f"interpolated reduced grid ({reduced.n_states} states)")
    for c, (ax, o) in enumerate(zip(axes, outputs, strict=True)):
        for mg, tag, st in zip(mags, tags, ("-", "--", ":"), strict=True):
            ax.loglog(omega, mg[:, c], st, lw=1.3, label=tag)
        ax.set_xlabel("frequency ω (rad/s)")
        ax.set_ylabel(gain_label(names[o], exc.name))
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"grid point {j} ({_pname(result)} {result.models.parameter[j]:.3g}): frequency responses "
                 f"from {exc.describe}")
    return fig


# ----------------------------------------------------------------------------------------------- Figs. 14-15


def ranking(composite: FloatArray) -> list[int]:
    """Mode indices of the finite entries by decreasing ``|cost|`` (ties by index), as :func:`.cmca`."""
    order = np.argsort(-np.nan_to_num(np.abs(composite), nan=-1.0), kind="stable")
    return [int(j) for j in order if np.isfinite(composite[j])]


def fig_modal_costs(result: BuildResult, costs: FloatArray, composite: FloatArray, title: str) -> Figure:
    """Modal costs ``v_j^i`` per grid point (image) and composite costs ``M_j`` ranked (bars) (Figs. 14-15)."""
    p, m = costs.shape
    fig = new_figure(13.0, 5.0)
    left, right = fig.subplots(1, 2, width_ratios=[1.1, 1.0])
    data = np.ma.masked_invalid(costs)
    cmap = colormaps["viridis"].with_extremes(bad="0.85")
    im = left.imshow(data, aspect="auto", origin="lower", cmap=cmap, interpolation="nearest",
                     extent=(-0.5, m - 0.5, -0.5, p - 0.5))
    fig.colorbar(im, ax=left, label="modal cost v_j^i")
    left.set_xlabel("aligned mode index j")
    step = max(1, p // 10)
    if result.models.grid.ndim == 1:
        mach = result.models.parameter
        left.set_ylabel(f"grid point ({_pname(result)})")
        left.set_yticks(range(0, p, step), [f"{mach[i]:.3g}" for i in range(0, p, step)])
    else:
        left.set_ylabel("grid point (flat index, " + " x ".join(result.models.grid.names) + ")")
    left.set_xticks(range(m))
    omitted = [j for j in range(m) if not np.isfinite(composite[j])]
    left.set_title("per grid point" + (f" (grey: omitted unstable modes {omitted})" if omitted else ""))
    order = ranking(composite)
    retained = set(result.cmca.retained)
    vals = [float(composite[j]) for j in order]
    colors = ["tab:blue" if j in retained else "0.6" for j in order]
    right.bar(range(len(order)), vals, color=colors)
    right.set_xticks(range(len(order)), [f"{j}: {result.mode_names[j]}" for j in order], rotation=90,
                     fontsize="x-small")
    right.set_xlabel("aligned mode (ranked)")
    right.set_ylabel("composite modal cost M_j")
    right.set_title("composite cost (blue: retained modes)")
    right.grid(True, axis="y", alpha=0.3)
    fig.suptitle(title)
    return fig


# ----------------------------------------------------------------------------------------------- Fig. 16


def _upper(eigs: ComplexArray) -> ComplexArray:
    return np.asarray(eigs[eigs.imag >= -1e-9], dtype=np.complex128)


def fig_root_locus(result: BuildResult) -> Figure:
    """Poles of the full- and reduced-order models at every grid point (Fig. 16)."""
    mach = result.models.parameter
    full = [_upper(np.linalg.eigvals(mdl.a).astype(np.complex128)) for mdl in result.models.models]
    red = [_upper(np.linalg.eigvals(mm.model.a).astype(np.complex128)) for mm in result.cmca.reduced]
    fig = new_figure(13.0, 5.2)
    axes = list(fig.subplots(1, 2))
    norm = _mach_colorbar(fig, axes, mach, _pname(result))
    n_full, n_red = result.models[0].n_states, result.cmca.reduced[0].model.n_states
    for ax in axes:
        for i in range(mach.size):
            col = _MACH_CMAP(norm(mach[i]))
            ax.plot(full[i].real, full[i].imag, "o", mfc="none", mec=col, ms=5,
                    label=f"full order ({n_full} states)" if i == 0 else None)
            ax.plot(red[i].real, red[i].imag, "x", color=col, ms=7, mew=1.5,
                    label=f"reduced order ({n_red} states)" if i == 0 else None)
        ax.set_xlabel("Re λ (1/s)")
        ax.set_ylabel("Im λ (rad/s)")
        ax.grid(True, alpha=0.3)
    allr = np.concatenate(red) if red else np.zeros(0, complex)
    if allr.size:
        re_lo, re_hi = float(allr.real.min()), float(allr.real.max())
        width = max(re_hi - re_lo, 1e-3)
        axes[1].set_xlim(re_lo - 0.15 * width, max(re_hi, 0.0) + 0.15 * width)
        axes[1].set_ylim(-0.02 * max(float(allr.imag.max()), 1.0), 1.1 * max(float(allr.imag.max()), 1e-3))
    axes[0].set_title("all poles (upper half-plane)")
    axes[1].set_title("zoom on the reduced-order poles")
    for ax in axes:
        mark_unstable(ax)
    axes[0].legend(fontsize="small", loc="best")
    return fig


# ----------------------------------------------------------------------------------------------- Figs. 17-20


def fig_tip_time(result: BuildResult, i: int, outputs: Sequence[int]) -> Figure:
    """Full- vs reduced-order time responses at grid point ``i`` (Figs. 17-18)."""
    full = result.models[i]
    reduced = result.cmca.reduced[i].model
    exc = excitation(full)
    setup = time_setup(full, exc, result.alignment.eigenvalues[i])
    yf, yr = time_response(full, exc, setup), time_response(reduced, exc, setup)
    names = full.output_names
    fig = new_figure(12.0, 3.3 * ((len(outputs) + 1) // 2))
    axes = _time_axes(fig, len(outputs))
    for ax, o in zip(axes, outputs, strict=True):
        ax.plot(setup.t, yf[:, o], "-", lw=1.3, label=f"full order ({full.n_states} states)")
        ax.plot(setup.t, yr[:, o], "--", lw=1.3, label=f"reduced order ({reduced.n_states} states)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel(label(names[o]))
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"grid point {i}, {_pname(result)} {result.models.parameter[i]:.3g}: {setup.text}")
    return fig


def freq_outputs(names: Sequence[str]) -> list[int]:
    """Tip bending and pitch rate (Figs. 19-20), falling back to the first two outputs."""
    bend = bending_channel(names)
    q = pitch_rate_channel(names)
    if q is None:
        q = next((k for k in range(len(names)) if k != bend), bend)
    return [bend] if q == bend else [bend, q]


def fig_tip_freq(result: BuildResult, i: int) -> Figure:
    """Full- vs reduced-order frequency responses to tip bending and pitch rate at grid point ``i`` (Figs. 19-20)."""
    full = result.models[i]
    reduced = result.cmca.reduced[i].model
    exc = excitation(full)
    outputs = freq_outputs(full.output_names)
    omega = omega_grid(np.linalg.eigvals(full.a).astype(np.complex128))
    mf, mr = magnitude(full, exc, omega, outputs), magnitude(reduced, exc, omega, outputs)
    names = full.output_names
    fig = new_figure(12.0, 4.4)
    axes = list(fig.subplots(1, len(outputs), squeeze=False)[0])
    for c, (ax, o) in enumerate(zip(axes, outputs, strict=True)):
        ax.loglog(omega, mf[:, c], "-", lw=1.3, label=f"full order ({full.n_states} states)")
        ax.loglog(omega, mr[:, c], "--", lw=1.3, label=f"reduced order ({reduced.n_states} states)")
        ax.set_xlabel("frequency ω (rad/s)")
        ax.set_ylabel(gain_label(names[o], exc.name))
        ax.set_title(f"{exc.name} → {names[o]}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle(f"grid point {i}, {_pname(result)} {result.models.parameter[i]:.3g}")
    return fig
