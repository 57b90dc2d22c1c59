"""``lpv-grid``: generate model sets, build reduced aligned grids, sweep, inspect, report, flutter.

Exit codes: 0 success, 1 bad input (one ``ERROR: ...`` line on stderr, a
traceback only with ``--debug``), 2 usage error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from .._version import __version__
from ..distributed import CONNECT_TIMEOUT_S
from ..errors import InvalidValueError
from .common import EXIT_OK, Progress, common_options, count_at_least, positive_number, run_tool, write_json

__all__ = ["build_parser", "main"]


def _fraction(text: str) -> float:
    val = positive_number(text)
    if val > 1:
        raise argparse.ArgumentTypeError(f"{text!r} must lie in (0, 1]")
    return val


def _cluster_options(parser: argparse.ArgumentParser) -> None:
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run the per-point work on this running Dask scheduler (tcp://host:port)")
    where.add_argument("--workers", type=count_at_least(1), metavar="N",
                       help="run the per-point work on a local Dask cluster of N worker processes")
    parser.add_argument("--connect-timeout", type=positive_number, default=CONNECT_TIMEOUT_S, metavar="SECONDS",
                        help="with --scheduler: seconds to wait for it and a first worker "
                        f"(default {CONNECT_TIMEOUT_S:g})")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``lpv-grid`` (all verbs)."""
    common = common_options()
    parser = argparse.ArgumentParser(
        prog="lpv-grid", description="LPV modelling of flexible-wing aircraft: modal alignment, adaptive "
        "gridding (AGSSD) and composite modal cost analysis (Al-Jiboory et al. 2017).")
    parser.add_argument("--version", action="version", version=f"lpv-grid {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")

    gen = sub.add_parser("generate", parents=[common], help="generate a physics-based model set",
                         description="Generate the model set of a wing preset or YAML file over its Mach list.")
    gen.add_argument("--preset", default="gtm-like",
                     help="preset name (gtm-like, gtm-like-envelope, goland) or a wing YAML file; a list of "
                     "altitudes under flight.altitude makes a Mach x altitude set")
    gen.add_argument("-o", "--output", required=True, help="model-set file to write (.npz, .mat)")
    gen.add_argument("--mat-version", choices=["5", "7.3"], default="5", help="MATLAB file version for .mat")
    _cluster_options(gen)

    b = sub.add_parser("build", parents=[common], help="build a reduced, aligned grid file",
                       description="Modal form, alignment (eq. 12), grid reduction (Algorithm 2 or better), "
                       "CMCA (eq. 16-22); writes the grid file and optionally a JSON summary.")
    b.add_argument("models", help="model-set file (.npz, .mat)")
    b.add_argument("--norm", choices=["h2", "hinf"], default="h2", help="sigma-shifted norm (default h2)")
    b.add_argument("--delta", type=positive_number, required=True, help="error bound of the grid reduction")
    b.add_argument("--criterion", choices=["agssd", "interpolation", "optimal"], default="interpolation",
                   help="grid-reduction criterion (default interpolation)")
    sel = b.add_mutually_exclusive_group(required=True)
    sel.add_argument("--modes", type=count_at_least(1), help="number of aeroelastic modes to retain")
    sel.add_argument("--energy", type=_fraction, help="cumulative modal-cost fraction to retain")
    b.add_argument("--sigma", type=float, default=None, help="shift (rad/s); automatic by default")
    b.add_argument("--strategy", choices=["assignment", "greedy"], default="assignment")
    b.add_argument("--real-modes", choices=["auto", "distance", "order"], default="auto",
                   help="match real (1x1) modes by eq. (12) distance or by eigenvalue order; auto: distance on "
                   "1-D grids, order on grids with faces (default)")
    b.add_argument("--cmca-variant", choices=["sigma", "stable"], default="sigma")
    b.add_argument("-o", "--output", required=True, help="grid file to write (.npz)")
    b.add_argument("--json", help="JSON summary to write")
    _cluster_options(b)
    b.add_argument("--allow-inconsistent", action="store_true",
                   help="build even when the alignment finds inconsistent faces of an N-D grid (they are listed "
                   "in the JSON summary)")

    sw = sub.add_parser("sweep", parents=[common], help="retained points vs error bound (Fig. 6)",
                        description="Number of retained grid points as a function of delta.")
    sw.add_argument("models", help="model-set file")
    sw.add_argument("--norm", choices=["h2", "hinf"], default="h2")
    sw.add_argument("--criterion", choices=["agssd", "interpolation", "optimal"], default="agssd")
    sw.add_argument("--deltas", type=positive_number, nargs="+", help="error bounds (default: 12 log-spaced values)")
    sw.add_argument("--json", help="write the table as JSON here (else printed)")

    fl = sub.add_parser("flutter", parents=[common], help="p-k flutter analysis of a wing",
                        description="Flutter speed, frequency and mode by the p-k method with Theodorsen's "
                        "function, and the onset from the eigenvalues of the generated models; for an envelope "
                        "also both at each of its altitudes.")
    fl.add_argument("--preset", default="goland", help="preset name or wing YAML file")
    fl.add_argument("--density", type=positive_number, default=None, help="air density (kg/m^3); default from altitude")
    fl.add_argument("--json", action="store_true", help="print JSON instead of text")

    ins = sub.add_parser("inspect", parents=[common], help="describe a grid file",
                         description="Verify a grid file (schema, checksum) and print what it holds.")
    ins.add_argument("grid", help="grid file")
    ins.add_argument("--json", action="store_true", help="print JSON instead of text")

    rep = sub.add_parser("report", parents=[common], help="write the report with figures",
                         description="Re-run the pipeline recorded in a grid file's provenance on its model set "
                         "and write PNG figures, CSV tables and index.html.")
    rep.add_argument("models", help="model-set file the grid was built from")
    rep.add_argument("grid", help="grid file")
    rep.add_argument("-o", "--output", required=True, help="report folder")
    return parser


def _generate(args: argparse.Namespace) -> int:
    from ..distributed import open_executor
    from ..io import save_model_set
    from ..physics import (
        assemble,
        flutter_by_altitude,
        generate_model_set,
        load_wing,
        point_mode_names,
        station_positions,
    )

    prog = Progress(quiet=args.quiet)
    cfg = load_wing(args.preset)
    asm = assemble(cfg)
    with open_executor(scheduler=args.scheduler, workers=args.workers, progress=prog,
                       timeout=args.connect_timeout) as ex:
        ms = generate_model_set(asm, executor=ex)
        # The flutter points (p-k, eigenvalues) of every altitude of an envelope, for the report's boundaries.
        flutter = flutter_by_altitude(cfg, executor=ex) if len(cfg.altitudes) > 1 else None
    # The names depend on the beam's mode shapes only, the same at every altitude.  Every point's are
    # written when the points have equally many modes (else the set cannot be aligned anyway).
    names = point_mode_names(asm, ms.models)
    same = len({len(row) for row in names}) == 1
    save_model_set(ms, args.output, mat_version=args.mat_version, stations=station_positions(cfg),
                   mode_names=names[0], point_mode_names=names if same else (), flutter=flutter)
    prog.note(f"wrote {args.output}: {len(ms)} models, {ms[0].n_states} states, {_axes_text(ms.grid)}")
    return EXIT_OK


def _axes_text(grid: Any) -> str:
    """``mach 0.5..0.88`` or ``mach 0.5..0.88 (18) x altitude 9000..13000 (5)``."""
    if grid.ndim == 1:
        v = grid.values[0]
        return f"{grid.names[0]} {v[0]:g}..{v[-1]:g}"
    return " x ".join(f"{n} {v[0]:g}..{v[-1]:g} ({v.size})" for n, v in zip(grid.names, grid.values, strict=True))


def _build(args: argparse.Namespace) -> int:
    from ..io import load_model_set, load_point_mode_names, load_stations, model_set_hash, save_grid
    from ..pipeline import build_grid, summary

    prog = Progress(quiet=args.quiet)
    ms = load_model_set(args.models)
    stations = load_stations(args.models)
    result = build_grid(ms, mode_names=load_point_mode_names(args.models), norm=args.norm, delta=args.delta,
                        criterion=args.criterion, n_modes=args.modes,
                        energy=args.energy, sigma=args.sigma, strategy=args.strategy, variant=args.cmca_variant,
                        source_hash=model_set_hash(ms), progress=prog, scheduler=args.scheduler,
                        workers=args.workers, connect_timeout=args.connect_timeout,
                        allow_inconsistent=args.allow_inconsistent, real_modes=args.real_modes,
                        source_file=args.models)
    grid = result.grid
    if stations:
        # Carried to the node, whose wing-tip responses give each station's position.
        grid = dataclasses.replace(grid, provenance={**grid.provenance, "station_positions": stations})
    gid = save_grid(grid, args.output)
    if args.json:
        write_json(args.json, summary(result, grid_id=gid))
    red = result.reduction
    changes = result.alignment.naming.changes if result.alignment.naming is not None else ()
    if changes:
        prog.note(f"WARNING: {len(changes)} aligned mode(s) change character along the grid (named after the first "
                  "point; mode_name_warnings in the JSON summary)")
    if result.alignment.inconsistent_faces:
        prog.note(f"WARNING: {len(result.alignment.inconsistent_faces)} inconsistent face(s) of the grid (built "
                  "with --allow-inconsistent; listed in the JSON summary)")
    for face in result.alignment.twisted_faces:
        points = cast(list[int], face["points"])
        corner = ", ".join(f"{n} {v:g}" for n, v in zip(ms.grid.names, ms.grid.point(points[0]), strict=True))
        modes = cast(list[int], face["modes"])
        which = f"mode {modes[0]}" if len(modes) == 1 else "modes " + ", ".join(str(k) for k in modes)
        prog.note(f"WARNING: the shape of {which} turns round inside the cell at ({corner}): "
                  "its interpolation there is unreliable (twisted_faces in the JSON summary)")
    shape = "" if ms.grid.ndim == 1 else f" ({' x '.join(str(len(r)) for r in red.retained_axes)})"
    prog.note(f"wrote {args.output} (grid id {gid[:12]}): {len(red.retained)}{shape} of {len(ms)} points, "
              f"{len(result.cmca.retained)} of {result.alignment.n_modes} modes, "
              f"{result.models[0].n_states} -> {result.grid.models[0].n_states} states, "
              f"sigma {result.alignment.sigma:g}")
    return EXIT_OK


def _default_deltas(result_errors: Sequence[float]) -> np.ndarray:
    vals = np.array([e for e in result_errors if np.isfinite(e) and e > 0])
    if vals.size == 0:
        return np.logspace(-3, 3, 12)
    return np.logspace(np.log10(vals.min()) - 0.3, np.log10(vals.max()) + 0.3, 12)


def _sweep(args: argparse.Namespace) -> int:
    from ..alignment import align_modes
    from ..gridding import agssd
    from ..io import load_model_set

    prog = Progress(quiet=args.quiet)
    ms = load_model_set(args.models)
    aligned = align_modes(ms, metric=args.norm)
    if args.deltas:
        deltas = np.array(sorted(args.deltas))
    else:
        probe = agssd(aligned, delta=1e300, metric=args.norm, criterion="interpolation")
        pairs = agssd(aligned, delta=1e-300, metric=args.norm, criterion="agssd")
        deltas = _default_deltas([*probe.dropped_errors.values(), *pairs.evaluated.values()])
    rows = []
    for k, d in enumerate(deltas):
        red = agssd(aligned, delta=float(d), metric=args.norm, criterion=args.criterion)
        rows.append({"delta": float(d), "retained": len(red.retained), "points": list(red.retained),
                     **({} if ms.grid.ndim == 1 else {"retained_axes": [list(r) for r in red.retained_axes]})})
        prog(f"delta {d:.3g}", k + 1, len(deltas))
    table = {"norm": args.norm, "criterion": args.criterion, "sigma": aligned.sigma, "rows": rows}
    if args.json:
        write_json(args.json, table)
    else:
        print(f"{'delta':>12}  retained")
        for r in rows:
            print(f"{r['delta']:12.5g}  {r['retained']:8d}")
    return EXIT_OK


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, complex):
        return [value.real, value.imag]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def _flutter(args: argparse.Namespace) -> int:
    from ..physics import assemble, flutter_analysis, flutter_by_altitude, load_wing, state_space_flutter

    cfg = load_wing(args.preset)
    asm = assemble(cfg)
    res = flutter_analysis(cfg, density=args.density)
    onset = state_space_flutter(asm, density=args.density)
    data = _plain(res)
    data["aerodynamics"] = cfg.aerodynamics
    data["state_space"] = _plain(onset)
    data["state_space"]["n_states"] = asm.n_states
    data["state_space"]["lag_fit_error"] = None if asm.lags is None else asm.lags.fit_error
    pk_mach, ss_mach = res.flutter_mach, onset.mach
    data["mach_difference"] = ss_mach - pk_mach if ss_mach is not None and pk_mach is not None else None
    if len(cfg.altitudes) > 1 and args.density is None:  # an envelope: both onsets at each of its altitudes
        data["altitudes"] = [{"altitude": h, "pk_flutter_mach": pt.pk_mach, "state_space_flutter_mach":
                              pt.state_space_mach} for h, pt in flutter_by_altitude(cfg).items()]
    if args.json:
        print(json.dumps(data, indent=2))
    else:
        # The scalar results, in this order; the sweep arrays are for --json.
        for key in ("flutter_speed", "flutter_frequency", "flutter_mach", "mode_index", "mode_label", "density",
                    "speed_of_sound", "aerodynamics"):
            if key in data:
                print(f"{key}: {data[key]}")
        for key in ("mach", "speed", "frequency", "n_states", "lag_fit_error"):
            print(f"state_space_flutter_{key}: {data['state_space'][key]}")
        print(f"mach_difference: {data['mach_difference']}")
        for row in data.get("altitudes", []):
            print(f"altitude {row['altitude']:g} m: pk_flutter_mach {row['pk_flutter_mach']}, "
                  f"state_space_flutter_mach {row['state_space_flutter_mach']}")
    return EXIT_OK


def _inspect(args: argparse.Namespace) -> int:
    from ..io import grid_id, load_grid

    grid = load_grid(args.grid)
    first = grid.models[0]
    pg = grid.grid
    axes: dict[str, Any] = ({"parameter_name": grid.models.parameter_name, "retained_points": grid.parameter.tolist()}
                            if pg.ndim == 1 else {"axes": pg.as_dict()})
    info = {
        "file": str(args.grid),
        "grid_id": grid_id(grid),
        **axes,
        "n_states": first.n_states,
        "inputs": list(first.input_names),
        "disturbances": list(first.disturbance_names),
        "outputs": list(first.output_names),
        "modes": [{**dataclasses.asdict(m), "label": lab} for m, lab in zip(grid.modes, grid.mode_labels, strict=True)],
        "provenance": grid.provenance,
        "poles": [[[float(z.real), float(z.imag)] for z in m.poles if z.imag >= 0] for m in grid.models.models],
    }
    if args.json:
        print(json.dumps(info, indent=2))
        return EXIT_OK
    print(f"grid file {args.grid}  (id {info['grid_id']})")
    for name, vals in zip(pg.names, pg.values, strict=True):
        print(f"  {name}: {', '.join(f'{v:g}' for v in vals)}")
    print(f"  states {first.n_states}, inputs {list(first.input_names)}, disturbances {list(first.disturbance_names)}, "
          f"outputs {first.n_outputs}")
    print("  modes: " + ", ".join(f"{lab} ({m.size})" for m, lab in zip(grid.modes, grid.mode_labels, strict=True)))
    prov = grid.provenance
    for key in ("norm", "delta", "criterion", "sigma", "strategy", "real_modes", "source_hash", "tool_version"):
        if key in prov:
            print(f"  {key}: {prov[key]}")
    return EXIT_OK


def _report(args: argparse.Namespace) -> int:
    from ..io import load_flutter_points, load_grid, load_model_set, load_point_mode_names, model_set_hash
    from ..pipeline import build_grid
    from ..report import write_report

    prog = Progress(quiet=args.quiet)
    ms = load_model_set(args.models)
    grid = load_grid(args.grid)
    prov = grid.provenance
    src = model_set_hash(ms)
    if prov.get("source_hash") not in (None, src):
        raise InvalidValueError(f"{args.grid} was built from another model set (source hash "
                                f"{str(prov.get('source_hash'))[:12]}..., {args.models} has {src[:12]}...)")
    result = build_grid(ms, norm=prov["norm"], delta=prov["delta"], criterion=prov["criterion"],
                        n_modes=prov.get("cmca_n_modes"), energy=prov.get("cmca_energy"),
                        sigma=None if prov.get("sigma_auto", True) else prov["sigma"],
                        strategy=prov["strategy"], variant=prov.get("cmca_variant", "sigma"), source_hash=src,
                        progress=prog, allow_inconsistent=bool(prov.get("inconsistent_faces", 0)),
                        # Grid files from before the key matched every mode by distance.
                        real_modes=prov.get("real_modes", "distance"), mode_names=load_point_mode_names(args.models))
    if list(result.cmca.retained) != list(prov["retained_modes"]) or \
            list(result.reduction.retained) != list(prov["retained_points"]):
        raise InvalidValueError(f"re-running the pipeline recorded in {args.grid} does not reproduce its retained "
                                "points and modes")
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    files = write_report(result, out, progress=prog, flutter=load_flutter_points(args.models))
    prog.note(f"wrote {len(files)} files to {out} (open {out / 'index.html'})")
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``lpv-grid``."""
    handlers = {"generate": _generate, "build": _build, "sweep": _sweep, "flutter": _flutter,
                "inspect": _inspect, "report": _report}
    return run_tool(build_parser(), argv, handlers)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
