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

    T(N) = S + sum over maps of w / min(N, K_map(N)) + K(N) o

with ``w`` a map's share of ``W`` (by its workers' CPU seconds), ``K(N)`` the number of tasks on ``N``
workers (a map of ``L`` calls cut into batches of ``ceil(L / (4 N))``; a map over the parts of
``parts(L, least)`` into :func:`~lpv_model_server.distributed.task_count` parts, printed next to the 4 N
parts per map of before) and ``o`` the measured overhead per task
(the scheduler handles tasks one after another, so ``K o`` does not shrink with ``N``; transfers
are not modelled).  ``T(2)`` is printed next to the measured two-worker time.  The machine is
shared, so the same projection is printed from CPU seconds too (the client's CPU outside maps, the
workers' CPU during the maps, against the in-process CPU): what the figures would be without other
load.  Also printed: CPU seconds per stage and task kind, the client's peak RSS after each stage,
and the load average before and after each run.

The default criterion is ``interpolation`` (the whole run takes about 2 minutes);
``--criterion optimal`` at p = 1000 takes several minutes in process alone.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/bench_distributed.py [--p 1000] [--workers 2] [--noop 2000]
     [--criterion interpolation] [--n 42]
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
from lpv_model_server.distributed import TASKS_PER_WORKER, Executor, open_executor, task_count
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
    """An executor that records each ``map`` (and ``read``): its task kind, units (calls; the evaluations of
    the parts a map over :meth:`parts` is cut into), the fewest units per task asked for (``parts``' ``least``;
    ``None``: a map of calls), tasks, wall time, and CPU seconds (of this process in process; of all the
    workers on a cluster)."""

    def __init__(self, inner: Executor) -> None:
        self.inner = inner
        self.remote = inner.remote
        self.maps: list[tuple[str, int, int | None, int, float, float, float]] = []
        self.cut: tuple[int, int] | None = None  # the last parts(total, least), taken by the next map
        client = getattr(inner, "client", None)
        self.cpu: Callable[[], float] = (lambda: sum(client.run(_cpu_seconds).values())) if client else _cpu_seconds

    def parts(self, total: int, least: int = 1) -> list[slice]:
        self.cut = (total, least)
        return self.inner.parts(total, least)

    def read_models(self, models: ModelSet, path: str) -> bool:
        return self.inner.read_models(models, path)

    def map(self, fn: Callable[..., Any], over: Mapping[str, Sequence[Any]], *, stage: str,
            **constants: Any) -> list[Any]:
        return self._timed(self.inner.map, fn, over, stage, constants)

    def read(self, fn: Callable[..., Any], over: Mapping[str, Sequence[Any]], *, stage: str,
             **constants: Any) -> list[Any]:
        return self._timed(self.inner.read, fn, over, stage, constants)

    def _timed(self, run: Callable[..., list[Any]], fn: Callable[..., Any], over: Mapping[str, Sequence[Any]],
               stage: str, constants: Mapping[str, Any]) -> list[Any]:
        before = getattr(self.inner, "submitted", 0)
        c0, own0 = self.cpu(), _cpu_seconds()
        t0 = time.perf_counter()
        out = run(fn, over, stage=stage, **constants)
        wall, own = time.perf_counter() - t0, _cpu_seconds() - own0
        # A map over the parts of parts(total, least) (one call per part), or a map of calls.
        units, least = self.cut if self.cut else (len(out), None)
        self.cut = None
        tasks = getattr(self.inner, "submitted", 0) - before  # 0 in process: calls, no tasks
        self.maps.append((fn.__name__, units, least, tasks, wall, self.cpu() - c0, own))
        return out


def _cpu_seconds() -> float:
    """User + system CPU seconds of this process so far (run on every worker)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _noop(x: int) -> int:
    return x


def run_build(p: int, n: int, criterion: str, ex: Executor, folder: Path) -> dict[str, Any]:
    """The build's steps on ``ex``; per step its wall time and its maps."""
    timed = Timed(ex)
    steps: dict[str, dict[str, Any]] = {}

    def step(name: str, fn: Callable[[], Any]) -> Any:
        before = len(timed.maps)
        t0, c0 = time.perf_counter(), _cpu_seconds()
        out = fn()
        prev = steps.get(name, {"wall": 0.0, "cpu": 0.0, "maps": []})
        steps[name] = {"wall": prev["wall"] + time.perf_counter() - t0, "cpu": prev["cpu"] + _cpu_seconds() - c0,
                       "maps": prev["maps"] + timed.maps[before:],
                       "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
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
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        if mode == "in-process":
            out = run_build(p, n, criterion, Executor(), Path(tmp))
        else:
            t0 = time.perf_counter()
            with open_executor(workers=workers) as ex:
                from distributed import get_task_stream

                start = time.perf_counter() - t0
                cpu0 = ex.client.run(_cpu_seconds)
                with get_task_stream(client=ex.client) as stream:
                    out = run_build(p, n, criterion, ex, Path(tmp))
                cpu1 = ex.client.run(_cpu_seconds)
                out["worker_cpu"] = sum(cpu1[w] - cpu0[w] for w in cpu1 if w in cpu0)
                out["direct"] = bool(ex.client.direct_to_workers)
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
    out["load"] = (load, os.getloadavg()[0])
    return out


def _spawn(mode: str, args: argparse.Namespace) -> dict[str, Any]:
    cmd = [sys.executable, __file__, "--child", mode, "--p", str(args.p), "--workers", str(args.workers),
           "--noop", str(args.noop), "--criterion", args.criterion, "--n", str(args.n)]
    res = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return dict(json.loads(res.stdout.strip().splitlines()[-1]))


def _split(result: dict[str, Any]) -> tuple[dict[str, tuple[float, float]], dict[str, list[float]]]:
    """Per step (total, map seconds); per task kind [units, tasks, map wall seconds, map CPU seconds]."""
    per_step: dict[str, tuple[float, float]] = {}
    kinds: dict[str, list[float]] = {}
    for name in STEPS:
        s = result["steps"][name]
        per_step[name] = (s["wall"], sum(t for *_, t, _, _ in s["maps"]))
        for kind, units, _, ntasks, t, cpu, _ in s["maps"]:
            row = kinds.setdefault(kind, [0, 0, 0.0, 0.0])
            row[0] += units
            row[1] += ntasks
            row[2] += t
            row[3] += cpu
    return per_step, kinds


def report(local: dict[str, Any], dist: dict[str, Any], workers: int) -> None:
    assert local["retained"] == dist["retained"] and local["modes"] == dist["modes"]
    same_id = local["grid_id"] == dist["grid_id"]
    ls, lk = _split(local)
    ds, dk = _split(dist)
    lsteps, dsteps = local["steps"], dist["steps"]
    print(f"{'':<16}{'---------- in process ----------':>34}{'------------- --workers ' + str(workers):>38}"
          f"{' -------------':<14}")
    print(f"{'stage':<16}{'wall s':>10}{'cpu s':>9}{'peak MB':>9}{'':>6}{'wall s':>10}{'in tasks s':>12}"
          f"{'client cpu s':>14}{'peak MB':>9}")
    for name in STEPS:
        print(f"{name:<16}{ls[name][0]:>10.2f}{lsteps[name]['cpu']:>9.2f}{lsteps[name]['rss_mb']:>9.0f}{'':>6}"
              f"{ds[name][0]:>10.2f}{ds[name][1]:>12.2f}{dsteps[name]['cpu']:>14.2f}{dsteps[name]['rss_mb']:>9.0f}")
    t_local = sum(v[0] for v in ls.values())
    t_dist = sum(v[0] for v in ds.values())
    cpu_local = sum(v["cpu"] for v in lsteps.values())
    cpu_client = sum(v["cpu"] for v in dsteps.values())
    serial_local = t_local - sum(v[1] for v in ls.values())
    serial = t_dist - sum(v[1] for v in ds.values())  # the client's own work in the run on workers
    print(f"{'total':<16}{t_local:>10.2f}{cpu_local:>9.2f}{local['peak_rss_mb']:>9.0f}{'':>6}{t_dist:>10.2f}"
          f"{t_dist - serial:>12.2f}{cpu_client:>14.2f}{dist['peak_rss_mb']:>9.0f}")
    busy = dist["busy"]
    w = sum(busy.values())  # worker compute seconds
    print(f"\n{'task kind':<16}{'units':>7}{'tasks':>6}{'in-process':>11}{'cpu s':>7}{'workers':>9}{'compute s':>10}"
          f"{'ms/unit':>8}{'ms/task':>8}{'worker cpu s':>13}")
    for kind, (units, ntasks, t, cpu) in dk.items():
        here = f"{lk[kind][2]:>11.2f}{lk[kind][3]:>7.2f}" if kind in lk else f"{'(client)':>11}{'':>7}"
        c = busy.get(kind, 0.0)
        print(f"{kind:<16}{units:>7}{ntasks:>6}{here}{t:>9.2f}{c:>10.2f}{1e3 * c / units:>8.2f}"
              f"{1e3 * c / max(ntasks, 1):>8.1f}{cpu:>13.2f}")
    print("(units: calls, or spans / pairs of the grid-reduction search, which runs on the client in process; "
          "seconds of wall time unless cpu; compute: the workers' seconds in the tasks, from Dask's task stream; "
          "worker cpu: the CPU seconds of all workers during the maps)")
    maps = [m for name in STEPS for m in dsteps[name]["maps"]]
    o = dist["overhead"]
    k = sum(int(row[1]) for row in dk.values())

    def map_tasks(units: int, least: int | None, n: int, fixed: bool) -> int:
        """Tasks of a map on n workers: a map of calls cut into batches of ceil(L / (4 n)) calls; a map over
        parts into task_count(L, n, least) parts (with ``fixed``: 4 n parts whatever their size, as before)."""
        if least is None:
            return -(-units // -(-units // (TASKS_PER_WORKER * n)))
        return min(units, TASKS_PER_WORKER * n) if fixed else task_count(units, n, least)

    def tasks(n: int, fixed: bool = False) -> int:
        return sum(map_tasks(m[1], m[2], n, fixed) for m in maps)

    print(f"\nwhere the time goes on {workers} workers: the client's own work (outside maps) S = {serial:.2f} s; in "
          f"maps {t_dist - serial:.2f} s wall for W = {w:.2f} s of task compute ({w / workers:.2f} s per worker), "
          f"the rest ({t_dist - serial - w / workers:.2f} s) waiting: imbalance, scheduling, transfers")
    print(f"CPU: in process {cpu_local:.2f} s; on workers the client {cpu_client:.2f} s (its scheduler included) and "
          f"the workers {dist['worker_cpu']:.2f} s ({dist['worker_cpu'] - w:.2f} s outside task compute), "
          f"{(cpu_client + dist['worker_cpu']) / cpu_local:.2f} times the in-process CPU")
    print(f"serial fraction of the run on workers s = S / (S + W) = {serial:.2f} / ({serial:.2f} + {w:.2f}) = "
          f"{serial / (serial + w):.3f}; in process the client-only part (no maps there) is {serial_local:.2f} / "
          f"{t_local:.2f} = {serial_local / t_local:.3f}")
    print(f"tasks K = {k} on {workers} workers ({sum(m[1] for m in maps)} units); scheduler overhead o = "
          f"{1e3 * o:.3f} ms per task (no-op map on the same cluster); {dist['scattered']} objects scattered from "
          f"the client (directly to the workers: {dist['direct']})")
    print(f"machine load average (1 min) before / after each run: in-process {local['load'][0]:.1f} / "
          f"{local['load'][1]:.1f}, workers {dist['load'][0]:.1f} / {dist['load'][1]:.1f} on {os.cpu_count()} cores")
    print(f"cluster start-up {dist['cluster_start']:.2f} s (not in the totals); client peak RSS: in-process "
          f"{local['peak_rss_mb']:.0f} MB, workers {dist['peak_rss_mb']:.0f} MB; same grid id: {same_id}")
    print(f"speed-up in-process / {workers} workers: {t_local / t_dist:.2f}x")
    # The same model from CPU seconds (what the run would take without other load on the machine): the
    # client's CPU outside maps, the workers' CPU in maps, against the in-process CPU.
    s_cpu = cpu_client - sum(m[6] for m in maps)
    w_cpu = sum(m[5] for m in maps)
    print("\nT(N) = S + sum over maps of w / min(N, K_map(N)) + K(N) o      workers N  tasks K   T(N) s  speed-up"
          "  from CPU s  speed-up   | 4 N parts per map: tasks K  T(N) s  speed-up")

    def model(n: int, serial: float, work: float, fixed: bool = False) -> float:
        # A map's share w of the work (by its workers' CPU seconds) spreads over at most its tasks.
        spread = sum(float(work * m[5] / w_cpu) / min(n, max(1, map_tasks(m[1], m[2], n, fixed))) for m in maps)
        return serial + spread + tasks(n, fixed) * o

    for n in (workers, *PROJECT):
        wall, cpu, old = model(n, serial, w), model(n, s_cpu, w_cpu), model(n, serial, w, fixed=True)
        print(f"{'':>60}{n:>11}{tasks(n):>9}{wall:>9.2f}{t_local / wall:>10.2f}{cpu:>12.2f}{cpu_local / cpu:>10.2f}"
              f"{'':>23}{tasks(n, True):>9}{old:>8.2f}{t_local / old:>10.2f}"
              + (f"   (measured {t_dist:.2f} s)" if n == workers else ""))
    print(f"(wall: S = {serial:.2f} s, W = {w:.2f} s, against the in-process {t_local:.2f} s; from CPU: S = "
          f"{s_cpu:.2f} s of the client outside maps, W = {w_cpu:.2f} s of the workers in maps, against the "
          f"in-process {cpu_local:.2f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--p", type=int, default=1000)
    ap.add_argument("--n", type=int, default=42, help="states n = 2 + 2 m (m structural modes)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--noop", type=int, default=2000)
    ap.add_argument("--criterion", choices=["agssd", "interpolation", "optimal"], default="interpolation")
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
