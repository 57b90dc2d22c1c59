"""Benchmark: wall time of generate + build on the default preset, and how build time grows with p and n.

Part 1 -- the demo (goal: generate + build under 5 s on the 2-core machine).  The settings of
scripts/demo.sh: ``lpv-grid generate --preset gtm-like`` then ``lpv-grid build --norm h2 --delta 20
--criterion optimal --modes 6 --json ...``, measured two ways in the same run:

* in-process (named baseline): the library calls the two CLI verbs make, in the same order
  (``load_wing``, ``assemble``, ``generate_model_set``, ``point_mode_names``, ``save_model_set``;
  ``load_model_set``, ``load_point_mode_names``, ``model_set_hash``, ``build_grid``, ``save_grid``,
  ``summary`` +
  ``write_json``);
* end to end: the two ``lpv-grid`` commands as subprocesses (interpreter start-up and imports
  included).

Best of ``--repeat`` runs each (the machine is shared: the minimum is the least disturbed run).
The ratio end-to-end / in-process is the cost of the two process start-ups; PASS/FAIL compares
the end-to-end time with 5 s.  Then where the time goes, in-process (best of each step over
``--repeat`` runs): generation split into the wing assembly (beam modes and the minimum-state lag
fit), the models, the mode names and the file, and the build split into the steps of
``build_grid``; and the same build steps with the lag states' rows and columns of the set cut
off (the 42-state structural model the lags were added to; aligned and reduced like the full
set), the named baseline of the lags' cost.

Part 2 -- scaling.  Build time per step (modal form, alignment, grid reduction, CMCA with the
reduced grid, write = grid file + JSON summary) with the demo settings

* vs p: the physics model set of the preset generated on p Mach numbers evenly spaced in
  0.5..0.88 (``generate_model_set(cfg, mach=...)``), n = 50 states;
* vs n = 2 + 2 m + 8 states (m structural modes, ``n_elements = max(30, m)`` beam elements, the
  preset's 8 minimum-state lag states), on the 18 Mach numbers of the preset,

with the generation time alongside and, per step and for the total, the growth exponent fitted
on the measured sizes (least-squares slope of log t vs log p or log n).  The steps are the calls
``build_grid`` makes, in its order and with its arguments (checked once against ``build_grid``
on the demo set).  Capping: before each step its time is extrapolated from the sizes measured so
far (power law fitted on all of them, exponent clipped to [0, 4]; exponent 3 for the optimal
grid reduction and 1 for the rest while only one size is known); a step predicted above
``--cap`` seconds is not run and is printed as ``>X`` (the prediction).  When the grid reduction
is capped, the CMCA grid and the write use 4 evenly spaced points (the demo retains 4 of 18).

BLAS threads: numpy/scipy use OpenBLAS with one thread per core by default.  On the shared 2-core
machine, with other processes running, the small multithreaded LAPACK calls (42- to 400-state
eigenproblems, Lyapunov solves, 42x42 LU solves) then wait for each other's time slices and run
up to 30x slower and very noisy; ``OPENBLAS_NUM_THREADS=1`` avoids that.  The header prints the
setting in force.

Run: .venv/bin/python bench/bench_build.py [--quick] [--repeat R] [--cap SECONDS] [--criterion C]
     [--p P ...] [--n N ...] [--skip-demo]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lpv_model_server.alignment import AlignmentResult, align_modes, with_mode_names
from lpv_model_server.cli.common import write_json
from lpv_model_server.errors import LpvError
from lpv_model_server.gridding import Criterion, GridReduction, agssd
from lpv_model_server.io import load_model_set, load_point_mode_names, model_set_hash, save_grid, save_model_set
from lpv_model_server.modal import ModalModel, modal_form_set
from lpv_model_server.model import ModelSet
from lpv_model_server.physics import (
    WingConfig,
    assemble,
    generate_model_set,
    load_wing,
    point_mode_names,
    station_positions,
)
from lpv_model_server.pipeline import BuildResult, build_grid, summary
from lpv_model_server.reduction import CmcaResult, cmca

#: Goal of the issue for generate + build on the default preset.
GOAL_S = 5.0
PRESET = "gtm-like"
#: The demo's build settings (scripts/demo.sh): --norm h2 --delta 20 --criterion optimal --modes 6.
DELTA = 20.0
N_MODES = 6
STEPS = ("modal form", "alignment", "grid reduction", "CMCA", "write")
FULL_P = (18, 50, 100, 250, 500, 1000)
FULL_N = (40, 100, 200, 400)
QUICK_P = (18, 50, 100)
QUICK_N = (40, 100)


# ----------------------------------------------------------------------------- part 1: the demo


def demo_in_process(folder: Path) -> dict[str, float]:
    """The library calls of ``lpv-grid generate`` and ``lpv-grid build`` (demo settings); times in s."""
    models, grid, js = folder / "models.npz", folder / "grid.npz", folder / "summary.json"
    t0 = time.perf_counter()
    cfg = load_wing(PRESET)
    asm = assemble(cfg)
    ms = generate_model_set(asm)
    names = point_mode_names(asm, ms.models)
    save_model_set(ms, models, stations=station_positions(cfg), mode_names=names[0], point_mode_names=names)
    t1 = time.perf_counter()
    ms2 = load_model_set(models)
    result = build_grid(ms2, norm="h2", delta=DELTA, criterion="optimal", n_modes=N_MODES,
                        source_hash=model_set_hash(ms2), mode_names=load_point_mode_names(models))
    gid = save_grid(result.grid, grid)
    write_json(js, summary(result, grid_id=gid))
    t2 = time.perf_counter()
    return {"generate": t1 - t0, "build": t2 - t1, "total": t2 - t0}


def _cli() -> list[str]:
    exe = Path(sys.executable).with_name("lpv-grid")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("lpv-grid")
    if found:
        return [found]
    return [sys.executable, "-c", "import sys; from lpv_model_server.cli.grid import main; sys.exit(main())"]


def demo_cli(folder: Path) -> dict[str, float]:
    """The two CLI commands of the demo as subprocesses; times in s."""
    cli = _cli()
    models, grid, js = folder / "models.npz", folder / "grid.npz", folder / "summary.json"
    gen = [*cli, "generate", "--preset", PRESET, "-o", str(models), "--quiet"]
    bld = [*cli, "build", str(models), "--norm", "h2", "--delta", f"{DELTA:g}", "--criterion", "optimal",
           "--modes", str(N_MODES), "-o", str(grid), "--json", str(js), "--quiet"]
    t0 = time.perf_counter()
    subprocess.run(gen, check=True)
    t1 = time.perf_counter()
    subprocess.run(bld, check=True)
    t2 = time.perf_counter()
    return {"generate": t1 - t0, "build": t2 - t1, "total": t2 - t0}


def startup_floor() -> float:
    """Wall time of ``lpv-grid --help`` (interpreter start-up and the CLI's imports, no work), s."""
    t0 = time.perf_counter()
    subprocess.run([*_cli(), "--help"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def part1(repeat: int) -> None:
    print(f"== Part 1: demo generate + build ({PRESET}, --norm h2 --delta {DELTA:g} --criterion optimal "
          f"--modes {N_MODES}), best of {repeat}")
    lib: list[dict[str, float]] = []
    cli: list[dict[str, float]] = []
    floor: list[float] = []
    with tempfile.TemporaryDirectory(prefix="bench_build_") as tmp:
        demo_in_process(Path(tmp))  # warm-up: imports, file-system caches
        for _ in range(repeat):  # interleaved, so that load from other processes affects both alike
            lib.append(demo_in_process(Path(tmp)))
            cli.append(demo_cli(Path(tmp)))
            floor.append(startup_floor())

    def best(runs: list[dict[str, float]], key: str) -> float:
        return min(r[key] for r in runs)

    key_total = "total"
    print(f"{'':34}{'generate':>10}{'build':>10}{'total':>10}   (all totals)")
    for name, runs in (("in-process library (baseline)", lib), ("CLI end to end (2 subprocesses)", cli)):
        print(f"{name:34}{best(runs, 'generate'):10.3f}{best(runs, 'build'):10.3f}{best(runs, 'total'):10.3f}   "
              f"({', '.join(f'{r[key_total]:.2f}' for r in runs)}) s")
    ratio = best(cli, "total") / best(lib, "total")
    print(f"ratio CLI end-to-end / in-process library (best/best): {ratio:.2f}x "
          f"(the difference, {best(cli, 'total') - best(lib, 'total'):.2f} s, is interpreter start-up and imports)")
    print(f"start-up floor: 2 x lpv-grid --help = {2 * min(floor):.2f} s (best of {repeat}) of the "
          f"{best(cli, 'total'):.2f} s end to end")
    t_cli = best(cli, "total")
    print(f"{'PASS' if t_cli < GOAL_S else 'FAIL'}: generate + build end to end {t_cli:.2f} s (goal < {GOAL_S:g} s); "
          f"in-process {best(lib, 'total'):.2f} s")
    where_time_goes(repeat)


def _generation_steps(cfg: WingConfig, folder: Path) -> tuple[ModelSet, dict[str, float]]:
    """``lpv-grid generate`` in its parts; times in s."""
    asm, t_asm = _timed(lambda: assemble(cfg))
    ms, t_models = _timed(lambda: generate_model_set(asm))
    names, t_names = _timed(lambda: point_mode_names(asm, ms.models))
    _, t_save = _timed(lambda: save_model_set(ms, folder / "models.npz", stations=station_positions(cfg),
                                              mode_names=names[0], point_mode_names=names))
    return ms, {"assembly (beam, lag fit)": t_asm, "models": t_models, "mode names": t_names, "file": t_save}


def _without_lags(ms: ModelSet) -> ModelSet:
    """The set with its lag states cut off (states after ``alpha, q, eta, eta'``)."""
    keep = [k for k, name in enumerate(ms[0].state_names) if not name.startswith("lag")]
    m0 = ms[0]
    return ModelSet.from_arrays(ms.parameter, ms.a[:, keep][:, :, keep], ms.b[:, keep], ms.c[:, :, keep], ms.d,
                                ms.e[:, keep], rigid_states=ms.rigid_states,
                                state_names=[m0.state_names[k] for k in keep], input_names=m0.input_names,
                                disturbance_names=m0.disturbance_names, output_names=m0.output_names)


def where_time_goes(repeat: int) -> None:
    """Per-step times (best of ``repeat``) of generate + build, with and without the lag states."""
    cfg = load_wing(PRESET)
    print("\nwhere the time goes (in-process, best of each step over the runs), seconds")
    best: dict[str, dict[str, float]] = {"with lags": {}, "lags cut off (baseline)": {}}
    states: dict[str, int] = {}
    with tempfile.TemporaryDirectory(prefix="bench_build_") as tmp:
        for _ in range(repeat):
            ms, gen = _generation_steps(cfg, Path(tmp))
            for label, models, extra in (("with lags", ms, gen), ("lags cut off (baseline)", _without_lags(ms), {})):
                states[label] = models[0].n_states
                steps, _, _ = build_steps(models, Path(tmp), float("inf"), {s: Predictor(1.0) for s in STEPS}, 1.0)
                for key, t in [*extra.items(), *((k, v) for k, v in steps.items() if v is not None)]:
                    best[label][key] = min(best[label].get(key, float("inf")), t)
    for label, times in best.items():
        cells = ", ".join(f"{k} {v:.3f}" for k, v in times.items())
        print(f"  {label}: {states[label]} states; {cells}; sum {sum(times.values()):.3f}")
    build = {label: sum(times[s] for s in STEPS) for label, times in best.items()}
    print(f"ratio build with lags / lags cut off: {build['with lags'] / build['lags cut off (baseline)']:.2f}x")


# ----------------------------------------------------------------------------- part 2: scaling


class Predictor:
    """Power-law prediction of a step's time from the sizes measured so far."""

    def __init__(self, first_exponent: float) -> None:
        self.first_exponent = first_exponent
        self.sizes: list[float] = []
        self.times: list[float] = []

    def add(self, size: float, t: float) -> None:
        self.sizes.append(size)
        self.times.append(max(t, 1e-6))

    def predict(self, size: float) -> float:
        """Time at ``size`` from the largest measured one, with the exponent fitted on all measured sizes.

        The fitted exponent is clipped to [0, 4]: on this shared machine a single disturbed
        measurement would otherwise extrapolate to absurd times.
        """
        if not self.sizes:
            return 0.0
        if len(self.sizes) == 1:
            b = self.first_exponent
        else:
            b = float(np.polyfit(np.log(self.sizes), np.log(self.times), 1)[0])
            b = min(max(b, 0.0), 4.0)
        return float(self.times[-1] * (size / self.sizes[-1]) ** b)


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def build_steps(ms: ModelSet, folder: Path, cap: float, pred: dict[str, Predictor], size: float,
                criterion: Criterion = "optimal") -> tuple[dict[str, float | None], dict[str, float], int]:
    """Run the steps of ``build_grid`` (demo settings) with per-step times; capped steps give ``None``.

    Returns the times, the predictions of the capped steps and the number of retained points.
    """
    times: dict[str, float | None] = {}
    capped: dict[str, float] = {}

    def run(step: str, fn: Callable[[], Any]) -> Any:
        guess = pred[step].predict(size)
        if guess > cap:
            times[step] = None
            capped[step] = guess
            return None
        out, t = _timed(fn)
        times[step] = t
        pred[step].add(size, t)
        return out

    modal: tuple[ModalModel, ...] | None = run("modal form", lambda: modal_form_set(ms))
    if modal is None:
        return {s: times.get(s) for s in STEPS}, capped, 0
    aligned: AlignmentResult | None = run("alignment", lambda: with_mode_names(align_modes(modal, metric="h2")))
    if aligned is None:
        return {s: times.get(s) for s in STEPS}, capped, 0
    red: GridReduction | None = run("grid reduction", lambda: agssd(aligned, delta=DELTA, metric="h2",
                                                                      criterion=criterion))
    p = len(ms)
    retained = red.retained if red is not None else tuple(int(i) for i in np.unique(np.linspace(0, p - 1, 4).round()))

    def do_cmca() -> CmcaResult:
        return cmca(aligned, n_modes=N_MODES, variant="sigma")

    costs: CmcaResult | None = run("CMCA", do_cmca)
    if costs is None:
        return {s: times.get(s) for s in STEPS}, capped, len(retained)
    grid_t0 = time.perf_counter()
    grid = costs.grid(retained, parameter_name=ms.parameter_name, provenance={"bench": True})
    times["CMCA"] = float(times["CMCA"] or 0.0) + time.perf_counter() - grid_t0
    if red is None:
        red = GridReduction(retained, criterion, "h2", DELTA, aligned.sigma)
    result = BuildResult(ms, aligned, red, costs, grid)

    def write() -> None:
        gid = save_grid(grid, folder / "grid.npz")
        write_json(folder / "summary.json", summary(result, grid_id=gid))

    run("write", write)
    return {s: times.get(s) for s in STEPS}, capped, len(retained)


def check_steps_match_pipeline() -> None:
    """The steps above reproduce ``build_grid`` on the demo set (same retained points and modes, same grid)."""
    ms = generate_model_set(load_wing(PRESET))
    ref = build_grid(ms, norm="h2", delta=DELTA, criterion="optimal", n_modes=N_MODES)
    aligned = align_modes(modal_form_set(ms), metric="h2")
    red = agssd(aligned, delta=DELTA, metric="h2", criterion="optimal")
    costs = cmca(aligned, n_modes=N_MODES, variant="sigma")
    grid = costs.grid(red.retained, parameter_name=ms.parameter_name, provenance={})
    same = (red.retained == ref.reduction.retained and costs.retained == ref.cmca.retained
            and all(np.array_equal(a.a, b.a) and np.array_equal(a.c, b.c)
                    for a, b in zip(grid.models.models, ref.grid.models.models, strict=True)))
    print(f"steps reproduce build_grid on the demo set (retained points {list(red.retained)}, modes "
          f"{list(costs.retained)}): {same}")
    if not same:
        raise SystemExit("the per-step replica of build_grid disagrees with build_grid")


def _fmt(t: float | None, capped: float | None) -> str:
    if t is None:
        return f">{capped:.0f}" if capped is not None else "-"
    return f"{t:.3f}" if t < 100 else f"{t:.0f}"


def slope(sizes: Sequence[float], times: Sequence[float | None]) -> str:
    pts = [(s, t) for s, t in zip(sizes, times, strict=True) if t is not None and t > 0]
    if len(pts) < 2:
        return "-"
    x = np.log([s for s, _ in pts])
    y = np.log([t for _, t in pts])
    return f"{float(np.polyfit(x, y, 1)[0]):.2f}"


def sweep(kind: str, sizes: Sequence[int], cap: float, criterion: Criterion) -> None:
    cfg0 = load_wing(PRESET)
    label = "p" if kind == "p" else "n"
    n0 = 2 + 2 * cfg0.n_modes + cfg0.lag_states
    print(f"\n== Part 2{'a' if kind == 'p' else 'b'}: build time vs {label} "
          + (f"(Mach points evenly spaced in 0.5..0.88, n = {n0} states)" if kind == "p" else
             f"(n = 2 + 2 m + {cfg0.lag_states} states, n_elements = max(30, m), p = {len(cfg0.mach)} Mach points)")
          + f", criterion {criterion}, seconds; cap {cap:g} s per step")
    head = f"{label:>5} {'states':>6} {'points':>6} {'generate':>9}" + "".join(f"{s:>15}" for s in STEPS)
    print(head + f"{'build total':>12} {'retained':>8}")
    first = {"optimal": 3.0, "interpolation": 2.0, "agssd": 1.0}[criterion]
    pred = {s: Predictor(first if s == "grid reduction" else 1.0) for s in STEPS}
    rows: list[tuple[int, list[float | None], float | None, float]] = []
    with tempfile.TemporaryDirectory(prefix="bench_build_") as tmp:
        for size in sizes:
            if kind == "p":
                cfg, mach = cfg0, tuple(float(x) for x in np.linspace(0.5, 0.88, size))
            else:
                m = (size - 2 - cfg0.lag_states) // 2
                cfg, mach = cfg0.with_changes(n_modes=m, n_elements=max(cfg0.n_elements, m)), cfg0.mach
            t0 = time.perf_counter()
            ms = generate_model_set(cfg, mach=mach)
            t_gen = time.perf_counter() - t0
            try:
                times, capped, n_ret = build_steps(ms, Path(tmp), cap, pred, float(size), criterion)
            except LpvError as exc:
                print(f"{size:>5} {ms[0].n_states:>6} {len(ms):>6} {t_gen:9.3f}  ERROR: {exc}")
                continue
            vals = [times[s] for s in STEPS]
            total = None if any(v is None for v in vals) else float(sum(v for v in vals if v is not None))
            cells = "".join(f"{_fmt(times[s], capped.get(s)):>15}" for s in STEPS)
            tot = _fmt(total, sum(capped.values()) + sum(v for v in vals if v is not None) if capped else None)
            print(f"{size:>5} {ms[0].n_states:>6} {len(ms):>6} {t_gen:9.3f}{cells}{tot:>12} {n_ret:>8}", flush=True)
            rows.append((size, vals, total, t_gen))
    xs = [float(r[0]) for r in rows]
    expo = "".join(f"{slope(xs, [r[1][k] for r in rows]):>15}" for k in range(len(STEPS)))
    print(f"{'exponent':>19} {slope(xs, [r[3] for r in rows]):>9}{expo}{slope(xs, [r[2] for r in rows]):>12}"
          f"   (log-log slope: t ~ {label}^exponent, measured sizes only)")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true",
                        help=f"reduced table: p in {QUICK_P}, n in {QUICK_N}, one demo repetition")
    parser.add_argument("--repeat", type=int, default=None, help="demo repetitions (default 3, 1 with --quick)")
    parser.add_argument("--cap", type=float, default=180.0, help="skip a step predicted to take longer (s)")
    parser.add_argument("--skip-demo", action="store_true", help="only the scaling tables")
    parser.add_argument("--criterion", choices=["optimal", "interpolation", "agssd"], default="optimal",
                        help="grid-reduction criterion of the scaling tables (default optimal, as the demo)")
    parser.add_argument("--p", type=int, nargs="+", default=None, help="p values of the table (override)")
    parser.add_argument("--n", type=int, nargs="+", default=None, help="n values of the table (override)")
    args = parser.parse_args(argv)
    repeat = args.repeat if args.repeat is not None else (1 if args.quick else 3)
    threads = {k: os.environ[k] for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
               if k in os.environ}
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, {os.cpu_count()} CPUs, "
          f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}, BLAS threads "
          f"{threads or 'default (one per core)'}")
    if not args.skip_demo:
        part1(repeat)
    print()
    check_steps_match_pipeline()
    sweep("p", args.p or (QUICK_P if args.quick else FULL_P), args.cap, args.criterion)
    sweep("n", args.n or (QUICK_N if args.quick else FULL_N), args.cap, args.criterion)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
