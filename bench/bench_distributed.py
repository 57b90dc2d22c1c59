"""Benchmark: a 1000-point build in process (named baseline) against the same build on ``--workers 2``.

The set: the gtm-like preset on ``--p`` Mach numbers evenly spaced in 0.5..0.88 (n = 42 states; with
``--n``, ``n = 2 + 2 m`` with m structural modes and ``max(30, m)`` beam elements, as bench_build.py),
built with the demo's settings (``--norm h2 --delta 20 --criterion optimal --modes 6``; another
criterion with ``--criterion``).  Each
mode runs in a child process of its own (so that its peak RSS is its own):

* ``in-process``: generation, the set written to a model-set file and read back (as ``lpv-grid
  build`` reads it), then the calls ``build_grid`` makes, in its order, on the in-process
  executor; then the grid file is written;
* ``workers``: the same on a local cluster of ``--workers`` worker processes (``open_executor``;
  the workers read the models from the file), the cluster start-up timed apart.

Every ``executor.map`` is timed (the independent work: per point, neighbour pair, or a stage of
the grid-reduction search's spans, which in process runs on the client and has no maps); the rest
of a step runs on the client.  The workers' compute seconds per task kind come from Dask's task
stream.  Printed: the time of each stage and each task kind in both modes, the serial fraction
``s = S / (S + W)`` of the run on workers (``S`` the client's own seconds there, ``W`` the
workers' compute seconds), the scheduler's per-task overhead ``o`` (wall time per task of a map of
a no-op function over ``--noop`` items on the same cluster), the client's peak RSS, the objects
scattered from the client, the speed-up, and an Amdahl projection from these figures:

    T(N) = S + W / N + K(N) o

with ``K(N)`` the number of tasks on ``N`` workers (each map of ``L`` units cut into batches of
``ceil(L / (4 N))``; the search's stages as measured) and ``o`` the measured overhead per task
(the scheduler handles tasks one after another, so ``K o`` does not shrink with ``N``; transfers
are not modelled).  ``T(2)`` is printed next to the measured two-worker time.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_distributed.py [--p 1000] [--workers 2] [--noop 2000]
     [--criterion optimal] [--n 42]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lpv_model_server.alignment import align_modes
from lpv_model_server.distributed import TASKS_PER_WORKER, Executor, open_executor
from lpv_model_server.gridding import agssd
from lpv_model_server.io import load_model_set, save_grid, save_model_set
from lpv_model_server.modal import modal_form_set
from lpv_model_server.model import ModelSet
from lpv_model_server.physics import generate_model_set, load_wing
from lpv_model_server.reduction import cmca

DELTA, N_MODES = 20.0, 6
STEPS = ("generation", "write models", "read models", "modal form", "alignment", "grid reduction", "CMCA", "write")
PROJECT = (8, 32, 128)


class Timed:
    """An executor that records each ``map``: its task kind, units (calls; spans of the search), tasks, wall time."""

    def __init__(self, inner: Executor) -> None:
        self.inner = inner
        self.remote = inner.remote
        self.maps: list[tuple[str, int, int, float]] = []

    def parts(self, total: int) -> list[slice]:
        return self.inner.parts(total)

    def read_models(self, models: ModelSet, path: str) -> bool:
        return self.inner.read_models(models, path)

    def map(self, fn: Callable[..., Any], over: Mapping[str, Sequence[Any]], *, stage: str,
            **constants: Any) -> list[Any]:
        t0 = time.perf_counter()
        out = self.inner.map(fn, over, stage=stage, **constants)
        units = sum(len(part) for part in over["spans"]) if "spans" in over else len(out)
        self.maps.append((fn.__name__, units, len(out), time.perf_counter() - t0))
        return out


def _noop(x: int) -> int:
    return x


def run_build(p: int, n: int, criterion: str, ex: Executor, folder: Path) -> dict[str, Any]:
    """The build's steps on ``ex``; per step its wall time and its maps."""
    timed = Timed(ex)
    steps: dict[str, dict[str, Any]] = {}

    def step(name: str, fn: Callable[[], Any]) -> Any:
        before = len(timed.maps)
        t0 = time.perf_counter()
        out = fn()
        prev = steps.get(name, {"wall": 0.0, "maps": []})
        steps[name] = {"wall": prev["wall"] + time.perf_counter() - t0, "maps": prev["maps"] + timed.maps[before:]}
        return out

    cfg = load_wing("gtm-like")
    m = (n - 2) // 2
    if m != cfg.n_modes:
        cfg = cfg.with_changes(n_modes=m, n_elements=max(cfg.n_elements, m))
    generated = step("generation", lambda: generate_model_set(cfg, mach=tuple(np.linspace(0.5, 0.88, p)),
                                                              executor=timed))
    path = folder / "models.npz"
    step("write models", lambda: save_model_set(generated, path))
    ms = step("read models", lambda: load_model_set(path))
    # As lpv-grid build: the workers read their points from the file when they can.
    step("read models", lambda: timed.read_models(ms, str(path)))
    modal = step("modal form", lambda: modal_form_set(ms, executor=timed))
    aligned = step("alignment", lambda: align_modes(modal, metric="h2", executor=timed))
    red = step("grid reduction", lambda: agssd(aligned, delta=DELTA, metric="h2", criterion=criterion,
                                               executor=timed))
    costs = step("CMCA", lambda: cmca(aligned, n_modes=N_MODES, executor=timed))
    step("write", lambda: save_grid(costs.grid(red.retained), folder / "grid.npz"))
    return {"steps": steps, "retained": list(red.retained), "modes": list(costs.retained),
            "grid_id": save_grid(costs.grid(red.retained), folder / "again.npz")}


def child(mode: str, p: int, n: int, criterion: str, workers: int, noop: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        if mode == "in-process":
            out = run_build(p, n, criterion, Executor(), Path(tmp))
        else:
            t0 = time.perf_counter()
            with open_executor(workers=workers) as ex:
                from distributed import get_task_stream

                start = time.perf_counter() - t0
                with get_task_stream(client=ex.client) as stream:
                    out = run_build(p, n, criterion, ex, Path(tmp))
                # Worker compute seconds per task kind (the key is "<function>-<tag>-<batch>-<attempt>").
                busy: dict[str, float] = {}
                for task in stream.data:
                    kind = task["key"].rsplit("-", 3)[0]
                    busy[kind] = busy.get(kind, 0.0) + sum(ss["stop"] - ss["start"] for ss in task["startstops"]
                                                           if ss["action"] == "compute")
                out["busy"] = busy
                out["scattered"] = ex.scattered
                # One task per call here (not batched): the cost of a task to the scheduler, client and worker.
                t1 = time.perf_counter()
                ex.client.gather(ex.client.map(_noop, range(noop), pure=False))
                out["overhead"] = (time.perf_counter() - t1) / noop
            out["cluster_start"] = start
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["load"] = os.getloadavg()[0]
    return out


def _spawn(mode: str, args: argparse.Namespace) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--child", mode, "--p", str(args.p), "--workers", str(args.workers),
           "--noop", str(args.noop), "--criterion", args.criterion, "--n", str(args.n)]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return dict(json.loads(res.stdout.strip().splitlines()[-1]))


def _split(result: dict[str, Any]) -> tuple[dict[str, tuple[float, float]], dict[str, list[float]]]:
    """Per step (total, map seconds); per task kind [units, tasks, map wall seconds]."""
    per_step: dict[str, tuple[float, float]] = {}
    kinds: dict[str, list[float]] = {}
    for name in STEPS:
        s = result["steps"][name]
        per_step[name] = (s["wall"], sum(t for *_, t in s["maps"]))
        for kind, units, ntasks, t in s["maps"]:
            row = kinds.setdefault(kind, [0, 0, 0.0])
            row[0] += units
            row[1] += ntasks
            row[2] += t
    return per_step, kinds


def report(local: dict[str, Any], dist: dict[str, Any], workers: int) -> None:
    assert local["retained"] == dist["retained"] and local["modes"] == dist["modes"]
    same_id = local["grid_id"] == dist["grid_id"]
    ls, lk = _split(local)
    ds, dk = _split(dist)
    print(f"{'stage':<16}{'in-process s':>14}{'of it maps s':>14}{'workers s':>11}{'of it maps s':>14}")
    for name in STEPS:
        print(f"{name:<16}{ls[name][0]:>14.2f}{ls[name][1]:>14.2f}{ds[name][0]:>11.2f}{ds[name][1]:>14.2f}")
    t_local = sum(v[0] for v in ls.values())
    t_dist = sum(v[0] for v in ds.values())
    serial_local = t_local - sum(v[1] for v in ls.values())
    serial = t_dist - sum(v[1] for v in ds.values())  # the client's own work in the run on workers
    busy = dist["busy"]
    w = sum(busy.values())  # worker compute seconds
    print(f"{'total':<16}{t_local:>14.2f}{t_local - serial_local:>14.2f}{t_dist:>11.2f}{t_dist - serial:>14.2f}")
    print(f"\n{'task kind':<18}{'units':>8}{'tasks':>7}{'in-process s':>14}{'workers wall s':>16}{'compute s':>11}"
          f"{'compute ms/unit':>17}{'ms/task':>9}")
    for kind, (units, ntasks, t) in dk.items():
        here = f"{lk[kind][2]:.2f}" if kind in lk else "(client)"
        print(f"{kind:<18}{units:>8}{ntasks:>7}{here:>14}{t:>16.2f}{busy.get(kind, 0.0):>11.2f}"
              f"{1e3 * busy.get(kind, 0.0) / units:>17.3f}{1e3 * busy.get(kind, 0.0) / ntasks:>9.1f}")
    print("(units: calls, or spans / pairs of the grid-reduction search, which runs on the client in process)")
    lengths = [units for name in STEPS for _, units, _, _ in dist["steps"][name]["maps"]]
    o = dist["overhead"]

    def tasks(n: int) -> int:
        """Tasks of the build on n workers: each map of L units cut into ceil(L / ceil(L / (4 n))) tasks."""
        return sum(-(-length // -(-length // (TASKS_PER_WORKER * n))) for length in lengths)

    k = tasks(workers)
    print(f"\nserial fraction of the run on workers s = S / (S + W) = {serial:.2f} / ({serial:.2f} + {w:.2f}) = "
          f"{serial / (serial + w):.3f} (S: the client's own seconds, W: the workers' compute seconds); "
          f"in process the client-only part is {serial_local:.2f} / {t_local:.2f} = {serial_local / t_local:.3f}")
    print(f"tasks K = {k} on {workers} workers ({sum(lengths)} units); scheduler overhead o = {1e3 * o:.3f} ms per "
          f"task (no-op map on the same cluster); {dist['scattered']} objects scattered from the client")
    print(f"machine load average (1 min) after each run: in-process {local['load']:.1f}, workers {dist['load']:.1f} "
          f"on {os.cpu_count()} cores")
    print(f"cluster start-up {dist['cluster_start']:.2f} s (not in the totals); client peak RSS: in-process "
          f"{local['peak_rss_mb']:.0f} MB, workers {dist['peak_rss_mb']:.0f} MB; same grid id: {same_id}")
    print(f"speed-up in-process / {workers} workers: {t_local / t_dist:.2f}x")
    print(f"\nT(N) = S + W / N + K(N) o{'':>6}{'workers N':>10}{'tasks K':>9}{'T(N) s':>10}{'speed-up':>10}")

    def model(n: int) -> float:
        return serial + w / n + tasks(n) * o

    print(f"{'':>30}{workers:>10}{k:>9}{model(workers):>10.2f}{t_local / model(workers):>10.2f}   "
          f"(measured {t_dist:.2f} s)")
    for n in PROJECT:
        print(f"{'':>30}{n:>10}{tasks(n):>9}{model(n):>10.2f}{t_local / model(n):>10.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--p", type=int, default=1000)
    ap.add_argument("--n", type=int, default=42, help="states n = 2 + 2 m (m structural modes)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--noop", type=int, default=2000)
    ap.add_argument("--criterion", choices=["agssd", "interpolation", "optimal"], default="optimal")
    ap.add_argument("--child", choices=["in-process", "workers"], help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.child, args.p, args.n, args.criterion, args.workers, args.noop)))
        return
    print(f"p = {args.p} Mach points, n = {args.n}, h2, delta {DELTA:g}, {args.criterion}, {N_MODES} modes; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; {os.cpu_count()} cores")
    local = _spawn("in-process", args)
    dist = _spawn("workers", args)
    report(local, dist, args.workers)


if __name__ == "__main__":
    main()
