"""``write_report``: the figures, tables and index page of one pipeline build."""

from __future__ import annotations

import html
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..io.modelset_files import FlutterPoint
from ..norms import Metric
from ..pipeline import BuildResult, summary
from . import envelope as E
from . import figures as F
from ._common import comparison_points, excitation, pitch_rate_channel, save_figure, tip_channels
from .tables import default_deltas, run_sweep, write_cost_table, write_sweep_csv

__all__ = ["write_report"]

Progress = Callable[[str, int, int], None]

#: Largest number of aeroelastic modes for which the default sweep includes the sigma-Hinf norm.
HINF_SWEEP_MAX_MODES = 10


@dataclass
class _Item:
    """One figure of the report: its file, caption and builder (which may write CSV files alongside)."""

    name: str
    caption: str
    build: Callable[[], Figure]
    tables: list[Path]


def _fmt_points(result: BuildResult, points: Sequence[int]) -> str:
    par = result.models.parameter
    return ", ".join(f"{i} ({par[i]:.4g})" for i in points)


def _dropped_examples(result: BuildResult, count: int = 2) -> list[int]:
    """The dropped grid points with the largest interpolation errors (the worst cases), in grid order."""
    dropped = result.reduction.dropped_errors
    worst = sorted(dropped, key=lambda j: (-dropped[j], j))[:count]
    return sorted(worst)


def _plan_envelope(result: BuildResult, out: Path, flutter: Mapping[float, FlutterPoint]) -> list[_Item]:
    """The figures of a build on several axes: flutter boundary, retained sub-grid, error map, modal costs."""
    red, cm = result.reduction, result.cmca
    g = result.models.grid
    axes = " x ".join(g.names)
    t3 = out / "table03_costs_sigma.csv"

    def build_sigma() -> Figure:
        write_cost_table(result, cm.composite_sigma, t3)
        return F.fig_modal_costs(result, cm.costs_sigma, cm.composite_sigma,
                                 f"σ-shifted modal costs of all aeroelastic modes (σ = {cm.sigma:.4g}), all "
                                 f"{len(result.models)} points")

    return [
        _Item("env01_flutter_boundary.png",
              f"Least damping ratio of the aligned aeroelastic modes over {axes}; the black line is its zero contour, "
              "the flutter boundary of the state-space models (right of it a mode is unstable)"
              + ("; the crosses are the onset from the models' eigenvalues refined between the grid points, the "
                 "green line the p-k solver's flutter Mach at each altitude (both computed by lpv-grid generate "
                 "and stored in the model-set file)" if flutter else "") + ".",
              lambda: E.fig_flutter_boundary(result, flutter), []),
        _Item("env02_retained_subgrid.png",
              f"The retained tensor sub-grid ({' x '.join(str(len(r)) for r in red.retained_axes)} = "
              f"{len(red.retained)} of {len(result.models)} points) over the full grid.",
              lambda: E.fig_retained_subgrid(result), []),
        _Item("env03_interpolation_error.png",
              "Interpolation error at every dropped point: the σ-shifted norm of the aligned model minus the "
              f"multilinear interpolant of its cell's retained corners (δ = {red.delta:g}; largest "
              f"{red.max_error:.4g}).",
              lambda: E.fig_error_map(result), []),
        _Item("fig15_modal_costs_sigma.png",
              "σ-shifted modal costs at every grid point (flat order) and composite costs M_j over the whole "
              "envelope (eq. 21 summed over every point); ranking in table03_costs_sigma.csv.", build_sigma, [t3]),
    ]


def _plan(result: BuildResult, out: Path, deltas: Sequence[float] | None, norms: Sequence[Metric],
          flutter: Mapping[float, FlutterPoint]) -> list[_Item]:
    if result.models.grid.ndim > 1:
        return _plan_envelope(result, out, flutter)
    al, red, cm = result.alignment, result.reduction, result.cmca
    par = result.models.parameter
    pname = "Mach" if result.models.parameter_name.lower() == "mach" else result.models.parameter_name
    names = result.models[0].output_names
    tip = tip_channels(names)
    exc = excitation(result.models[0]).describe
    items: list[_Item] = []

    items.append(_Item(
        "fig04_alignment.png",
        "Modal frequencies |λ| over the grid before (left: each point's own frequency-sorted modal-form order, the "
        "order a naive interpolation would pair) and after alignment (right: Algorithm 1, "
        f"{al.metric} metric, '{al.strategy}' matching). Paper Fig. 4.",
        lambda: F.fig_alignment(result), []))

    mode = F.most_reordered_mode(result)
    n_changes = int(F.order_changes(result)[mode]) if al.n_modes else 0
    why = (f"the mode whose place in the frequency order changes most along the grid ({n_changes} times)"
           if n_changes else "no mode changes its place in the frequency order on this grid, so before and after "
           "coincide; shown is the mode with the largest frequency variation")
    items.append(_Item(
        "fig05_mode_frequency_response.png",
        f"Frequency response (peak gain of the modal transfer function, all inputs) of aligned mode #{mode} — "
        f"{why} — at every grid point, before vs after alignment. Paper Fig. 5.",
        lambda: F.fig_mode_frequency_response(result, mode), []))

    sweep_csv = out / "fig06_sweep.csv"

    def build_sweep() -> Figure:
        ds = [float(d) for d in default_deltas(result)] if deltas is None else deltas
        sw = run_sweep(result, ds, norms)
        write_sweep_csv(sw, sweep_csv)
        return F.fig_retained_vs_delta(result, sw)

    items.append(_Item(
        "fig06_retained_vs_delta.png",
        f"Number of retained grid points vs error bound δ for the σ-shifted norms {', '.join(norms)} "
        f"(AGSSD with criterion '{red.criterion}' on the same alignment, σ = {al.sigma:.4g}); the square marks "
        "this build. Table: fig06_sweep.csv. Paper Fig. 6."
        + ("" if "hinf" in norms else " The σ-H∞ sweep was not run (pass sweep_norms=('h2', 'hinf'); it needs a "
           "Hamiltonian iteration per error and takes minutes on large sets)."),
        build_sweep, [sweep_csv]))

    time_out = tip[:2]
    for j in _dropped_examples(result):
        i, k = F.bracket(red.retained, j)
        where = (f"dropped grid point {j} ({pname} {par[j]:.4g}), interpolated between retained points {i} and {k}; "
                 f"interpolation error {red.dropped_errors[j]:.4g} ({red.metric}, δ = {red.delta:g})")
        items.append(_Item(
            f"fig07_interp_time_p{j:02d}.png",
            f"Time responses at the {where}: actual full-order model vs the linearly interpolated full-order "
            "aligned model and the interpolated reduced grid (the LPV model served online). Paper Figs. 7, 9, 11-13.",
            partial(F.fig_interp_time, result, j, time_out), []))
        items.append(_Item(
            f"fig08_interp_freq_p{j:02d}.png",
            f"Frequency responses at the {where}. Paper Figs. 8, 10.",
            partial(F.fig_interp_freq, result, j, time_out), []))

    t2, t3 = out / "table02_costs_stable.csv", out / "table03_costs_sigma.csv"
    omitted = [int(j) for j in np.flatnonzero(~np.isfinite(cm.composite_stable))]

    def build_stable() -> Figure:
        write_cost_table(result, cm.composite_stable, t2)
        return F.fig_modal_costs(result, cm.costs_stable, cm.composite_stable,
                                 "modal costs of the stable aeroelastic modes (plain MCA)")

    def build_sigma() -> Figure:
        write_cost_table(result, cm.composite_sigma, t3)
        return F.fig_modal_costs(result, cm.costs_sigma, cm.composite_sigma,
                                 f"σ-shifted modal costs of all aeroelastic modes (σ = {cm.sigma:.4g})")

    items.append(_Item(
        "fig14_modal_costs_stable.png",
        "Modal costs v_j^i of the modes stable at every grid point and their composite costs M_j (eq. 21)"
        + (f"; unstable modes {omitted} omitted" if omitted else "") + ". Paper Fig. 14; ranking in "
        "table02_costs_stable.csv (paper Table 2).",
        build_stable, [t2]))
    items.append(_Item(
        "fig15_modal_costs_sigma.png",
        f"σ-shifted modal costs of all aeroelastic modes (σ = {cm.sigma:.4g}) and composite costs. Paper Fig. 15; "
        "ranking in table03_costs_sigma.csv (paper Table 3).",
        build_sigma, [t3]))

    items.append(_Item(
        "fig16_root_locus.png",
        f"Poles of the full-order models ({result.models[0].n_states} states, circles) and of the reduced-order "
        f"models ({cm.reduced[0].model.n_states} states, crosses) at every grid point, coloured by {pname}; "
        "the shaded half-plane is unstable. Paper Fig. 16.",
        lambda: F.fig_root_locus(result), []))

    compare = comparison_points(par)
    q = pitch_rate_channel(names)
    outs17 = [*tip, q] if q is not None and q not in tip else tip
    for i in compare:
        items.append(_Item(
            f"fig17_tip_time_p{i:02d}.png",
            f"Full- vs reduced-order time responses of {', '.join(names[o] for o in outs17)} at grid point {i} "
            f"({pname} {par[i]:.4g}); input: {exc}. Paper Figs. 17-18.",
            partial(F.fig_tip_time, result, i, outs17), []))
    outs = F.freq_outputs(names)
    for i in compare:
        items.append(_Item(
            f"fig19_tip_freq_p{i:02d}.png",
            f"Full- vs reduced-order frequency responses from {exc} to {' and '.join(names[o] for o in outs)} at "
            f"grid point {i} ({pname} {par[i]:.4g}). Paper Figs. 19-20.",
            partial(F.fig_tip_freq, result, i), []))
    return items


def _key_numbers(result: BuildResult) -> list[tuple[str, str]]:
    s = summary(result)
    red, cm = result.reduction, result.cmca
    unstable = s["unstable_modes"]
    if result.models.grid.ndim > 1:
        g = result.models.grid
        err = s["max_interpolation_error"]
        return [
            ("grid points", f"{g.size} = " + " x ".join(f"{n} {v[0]:.4g} … {v[-1]:.4g} ({v.size})"
                                                         for n, v in zip(g.names, g.values, strict=True))),
            ("σ (shift)", f"{s['sigma']:.6g} rad/s" + (" (automatic)" if s["sigma_auto"] else "")),
            ("norm, δ, criterion", f"σ-shifted {s['norm']}, {s['delta']:g}, {s['criterion']}"),
            ("retained (indices per axis)", "; ".join(f"{n}: {v}" for n, v in s["retained"].items())),
            ("largest dropped-point error", "—" if err["point"] is None else f"{err['value']:.4g} at {err['point']}"),
            ("inconsistent faces", str(len(s["inconsistent_faces"]))),
            ("twisted faces (mode shape turns round in the cell)",
             "; ".join(f"cell {f['cell']} modes {f['modes']}" for f in s["twisted_faces"]) or "none"),
            ("retained modes (aligned index)", ", ".join(str(j) for j in cm.retained)),
            ("unstable modes", ", ".join(str(j) for j in unstable) if unstable else "none"),
            *_name_rows(result, s),
            ("states full → reduced", f"{s['n_states_full']} → {s['n_states_reduced']}"),
        ]
    return [
        ("grid points", f"{len(result.models)} ({s['parameter'][0]:.4g} … {s['parameter'][-1]:.4g})"),
        ("σ (shift)", f"{s['sigma']:.6g} rad/s" + (" (automatic)" if s["sigma_auto"] else "")),
        ("norm", f"σ-shifted {s['norm']}"),
        ("δ (error bound)", f"{s['delta']:g}"),
        ("criterion", str(s["criterion"])),
        ("alignment strategy", str(s["strategy"])),
        ("retained points (index: Mach)", f"{len(red.retained)}: " + _fmt_points(result, red.retained)),
        ("worst dropped-point error", f"{max(red.dropped_errors.values()):.4g}" if red.dropped_errors else "—"),
        ("retained modes (aligned index)", ", ".join(str(j) for j in cm.retained)
         + (f" (forced, unstable somewhere: {', '.join(str(j) for j in cm.forced)})" if cm.forced else "")),
        ("unstable modes", ", ".join(str(j) for j in unstable) if unstable else "none"),
        *_name_rows(result, s),
        ("CMCA ranking variant", cm.variant),
        ("states full → reduced", f"{s['n_states_full']} → {s['n_states_reduced']}"),
    ]


def _name_rows(result: BuildResult, s: dict[str, Any]) -> list[tuple[str, str]]:
    """The key numbers' rows of the mode names: retained and unstable modes by name, and the warnings."""
    def named(modes: Sequence[int]) -> str:
        return ", ".join(f"{j}: {result.mode_names[j]}" for j in modes) or "none"

    warnings = "; ".join(w["message"] for w in s["mode_name_warnings"])
    return [("retained modes by name", named(result.cmca.retained)),
            ("unstable modes by name", named(s["unstable_modes"])),
            ("mode names", f"from {s['mode_names_source']}" + (f"; warnings: {warnings}" if warnings else ""))]


def _index_html(result: BuildResult, items: Sequence[_Item], extra: Sequence[Path]) -> str:
    esc = html.escape
    rows = "\n".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in _key_numbers(result))
    figs = []
    for it in items:
        links = "".join(f' <a href="{esc(t.name)}">{esc(t.name)}</a>' for t in it.tables)
        figs.append(f'<figure id="{esc(Path(it.name).stem)}">\n<img src="{esc(it.name)}" alt="{esc(it.name)}">\n'
                    f"<figcaption><b>{esc(it.name)}</b>: {esc(it.caption)}{links}</figcaption>\n</figure>")
    tables = "".join(f'<li><a href="{esc(p.name)}">{esc(p.name)}</a></li>' for p in extra)
    body = "\n".join(figs)
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>LPV grid report</title>
<style>
body {{ font-family: sans-serif; max-width: 1300px; margin: 1em auto; }}
table {{ border-collapse: collapse; }} th, td {{ border: 1px solid #ccc; padding: 3px 8px; text-align: left; }}
figure {{ margin: 2em 0; }} img {{ max-width: 100%; }} figcaption {{ font-size: 0.9em; }}
</style>
</head>
<body>
<h1>LPV grid report</h1>
<p>Modal alignment, adaptive gridding and composite modal cost analysis after Al-Jiboory et al. (2017).
Indices (grid points, aligned modes) are 0-based.</p>
<h2>Key numbers</h2>
<table>
{rows}
</table>
<h2>Tables</h2>
<ul>{tables}</ul>
<h2>Figures</h2>
{body}
</body>
</html>
"""


def write_report(result: BuildResult, out_dir: str | Path, *, sweep_deltas: Sequence[float] | None = None,
                 progress: Progress | None = None,
                 sweep_norms: Sequence[Metric] | None = None,
                 flutter: Mapping[float, FlutterPoint] | None = None) -> list[Path]:
    """Write the report of a build: PNG figures, CSV tables and ``index.html``.

    Parameters
    ----------
    result : BuildResult
        From :func:`lpv_model_server.pipeline.build_grid`.
    out_dir : str or Path
        Output directory (created; existing files are overwritten).
    sweep_deltas : sequence of float, optional, keyword-only
        Error bounds of the retained-points sweep (Fig. 6); by default ten
        log-spaced values spanning the data's error scale.
    progress : callable, optional, keyword-only
        ``progress(file_name, done, total)`` after each figure.
    sweep_norms : sequence of {"h2", "hinf"}, optional, keyword-only
        Norms of the sweep.  By default both when the set has at most
        ``HINF_SWEEP_MAX_MODES`` aeroelastic modes, else only ``"h2"``: each
        sigma-Hinf error is a Hamiltonian iteration on the difference system,
        and a sweep needs hundreds of them (minutes on a 20-mode set).
    flutter : mapping of float to FlutterPoint, optional, keyword-only
        Altitude (m) -> the flutter onsets (:func:`~lpv_model_server.io.load_flutter_points`): the
        envelope report's flutter boundary then shows the p-k solver's next to the state-space
        models' one.

    Returns
    -------
    list of Path
        Every file written: the figures in order, then the CSV tables, then ``index.html``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    default: tuple[Metric, ...] = ("h2", "hinf") if result.alignment.n_modes <= HINF_SWEEP_MAX_MODES else ("h2",)
    norms = default if sweep_norms is None else tuple(sweep_norms)
    items = _plan(result, out, sweep_deltas, norms, flutter or {})
    pngs: list[Path] = []
    for k, it in enumerate(items, start=1):
        fig = it.build()
        pngs.append(save_figure(fig, out / it.name))
        fig.clear()
        if progress is not None:
            progress(it.name, k, len(items))
    tables = [t for it in items for t in it.tables]
    index = out / "index.html"
    index.write_text(_index_html(result, items, tables), encoding="utf-8")
    return [*pngs, *tables, index]
