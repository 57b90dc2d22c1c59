"""Builds on a real Dask cluster on loopback: ``dask scheduler`` and ``dask worker`` processes started from
their command-line entry points, and ``--workers N`` local clusters.

Each build on a cluster is compared with the in-process build of the same set: the summary JSON
(retained points, modes, permutations, costs, errors) equal, and the grid files equal byte for byte
(hence the same grid id).  The workers run the client's NumPy / SciPy / OpenBLAS on this machine,
so the values are bitwise the same.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import distributed
import numpy as np
import pytest
from nd_sets import modal_set
from threadpoolctl import threadpool_limits

from lpv_model_server import ModelSet, align_modes
from lpv_model_server.alignment import AlignmentResult
from lpv_model_server.cli.grid import main
from lpv_model_server.distributed import (
    IN_PROCESS,
    TASKS_PER_WORKER,
    ClusterError,
    DaskExecutor,
    Executor,
    open_executor,
    task_count,
)
from lpv_model_server.gridding import GridReduction, agssd
from lpv_model_server.io import load_model_set, save_grid, save_model_set
from lpv_model_server.physics import generate_model_set, load_wing
from lpv_model_server.pipeline import BuildResult, build_grid, summary

DASK = str(Path(sys.executable).with_name("dask"))
#: Seconds to wait for cluster processes to come up (a loaded 2-core machine: imports take a few s).
START_TIMEOUT_S = 90.0


@dataclass
class Cluster:
    """A scheduler and its workers, each a process started here."""

    address: str
    scheduler_file: Path
    procs: list[subprocess.Popen[bytes]] = field(default_factory=list)

    def add_worker(self, name: str, env: dict[str, str] | None = None, *extra: str) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen([DASK, "worker", "--scheduler-file", str(self.scheduler_file), "--name", name,
                                 "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1", *extra],
                                env={**os.environ, "OPENBLAS_NUM_THREADS": "1", **(env or {})},
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.procs.append(proc)
        return proc

    def wait_for_workers(self, n: int) -> None:
        with distributed.Client(self.address, timeout=START_TIMEOUT_S, set_as_default=False) as client:
            client.wait_for_workers(n, timeout=START_TIMEOUT_S)

    def stop(self) -> None:
        """Workers first, then the scheduler (a worker whose scheduler left first waits for it)."""
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def _start_scheduler(tmp: Path) -> Cluster:
    sfile = tmp / "scheduler.json"
    proc = subprocess.Popen([DASK, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                             "--scheduler-file", str(sfile)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    listening = threading.Event()
    address: list[str] = []

    def drain() -> None:
        # The scheduler logs "Scheduler at: tcp://host:port" once it listens (the workers wait for its
        # scheduler file themselves); the rest of its log is read and dropped so that the pipe never fills.
        assert proc.stderr is not None
        for line in proc.stderr:
            if "Scheduler at:" in line and not address:
                address.append(line.split("Scheduler at:", 1)[1].strip())
                listening.set()
        listening.set()  # the process ended: wake the waiter, which then sees it

    threading.Thread(target=drain, daemon=True).start()
    if not listening.wait(START_TIMEOUT_S) or not address:
        proc.kill()
        raise RuntimeError(f"dask scheduler did not start (exit code {proc.poll()})")
    return Cluster(address[0], sfile, [proc])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    """``dask scheduler`` + two ``dask worker`` processes on loopback."""
    cl = _start_scheduler(tmp_path_factory.mktemp("dask"))
    try:
        cl.add_worker("w1")
        cl.add_worker("w2")
        cl.wait_for_workers(2)
        yield cl
    finally:
        cl.stop()


@pytest.fixture(scope="module")
def gtm(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ModelSet]:
    path = tmp_path_factory.mktemp("models") / "gtm.npz"
    assert main(["generate", "-o", str(path), "--quiet"]) == 0
    return path, load_model_set(path)


#: The demo's build settings (scripts/demo.sh).
BUILD = ["--norm", "h2", "--delta", "20", "--criterion", "optimal", "--modes", "6"]


def _build_files(models: Path, out: Path, *extra: str) -> tuple[bytes, dict[str, object]]:
    grid, js = out / "grid.npz", out / "summary.json"
    out.mkdir()
    assert main(["build", str(models), *BUILD, "-o", str(grid), "--json", str(js), "--quiet", *extra]) == 0
    return grid.read_bytes(), json.loads(js.read_text())


def _in_process(*args: Any, **kwargs: Any) -> Any:
    """A library call in this process with one BLAS thread, as the workers have (the same BLAS
    computes the same bits then; with two threads some LAPACK results differ in the last bits)."""
    with threadpool_limits(1):
        return args[0](*args[1:], **kwargs)


def _same_build(a: BuildResult, b: BuildResult, tmp: Path) -> None:
    assert summary(a) == summary(b)
    ga, gb = save_grid(a.grid, tmp / "a.npz"), save_grid(b.grid, tmp / "b.npz")
    assert ga == gb
    assert (tmp / "a.npz").read_bytes() == (tmp / "b.npz").read_bytes()


def test_build_through_scheduler_equals_in_process(cluster: Cluster, gtm: tuple[Path, ModelSet], tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    models, _ = gtm
    grid_local, summary_local = _in_process(_build_files, models, tmp_path / "local")
    capsys.readouterr()
    grid_dask, summary_dask = _build_files(models, tmp_path / "dask", "--scheduler", cluster.address)
    assert capsys.readouterr().err == ""  # --quiet: no bar, no note
    assert summary_dask == summary_local
    assert summary_dask["grid_id"] is not None
    assert grid_dask == grid_local


def test_generate_through_scheduler_equals_in_process(cluster: Cluster, gtm: tuple[Path, ModelSet],
                                                      tmp_path: Path) -> None:
    out = tmp_path / "models.npz"
    assert main(["generate", "-o", str(out), "--quiet", "--scheduler", cluster.address]) == 0
    ref, got = _in_process(generate_model_set, load_wing("gtm-like")), load_model_set(out)
    assert np.array_equal(got.parameter, ref.parameter)
    for a, b in zip(got.models, ref.models, strict=True):
        for name in "abcde":
            assert np.array_equal(getattr(a, name), getattr(b, name))


def test_progress_counts_the_tasks(cluster: Cluster, gtm: tuple[Path, ModelSet]) -> None:
    ms = gtm[1]
    calls: list[tuple[str, int, int]] = []
    build_grid(ms, delta=20, criterion="optimal", n_modes=6, scheduler=cluster.address,
               progress=lambda stage, done, total: calls.append((stage, done, total)))
    # Two workers, TASKS_PER_WORKER tasks each: batches of ceil(p / 8) calls.
    p = len(ms)
    for stage, n in (("modal form", p), ("mode distances", p - 1), ("modal costs", p)):
        size = -(-n // (TASKS_PER_WORKER * 2))
        tasks = -(-n // size)
        assert [(d, t) for s, d, t in calls if s == stage] == [(d, tasks) for d in range(1, tasks + 1)]


def test_sigkilled_worker_does_not_fail_the_build(cluster: Cluster, tmp_path: Path) -> None:
    # 60 Mach numbers: enough tasks that the third worker holds models and results when it is killed.
    ms = generate_model_set(load_wing("gtm-like"), mach=tuple(np.linspace(0.5, 0.88, 60)))
    ref = _in_process(build_grid, ms, delta=20, criterion="interpolation", n_modes=6)
    victim = cluster.add_worker("victim")
    cluster.wait_for_workers(3)
    killed: list[tuple[str, int, int]] = []

    def kill_once(stage: str, done: int, total: int) -> None:
        if not killed and stage == "modal form":
            victim.send_signal(signal.SIGKILL)
            victim.wait(timeout=10)
            killed.append((stage, done, total))

    got = build_grid(ms, delta=20, criterion="interpolation", n_modes=6, scheduler=cluster.address,
                     progress=kill_once)
    assert killed == [("modal form", 1, 12)]  # killed after the first of 12 tasks (3 workers x 4)
    assert victim.returncode == -signal.SIGKILL
    _same_build(got, ref, tmp_path)


def test_local_workers_equal_in_process(smooth_set, tmp_path: Path) -> None:
    ms, _ = smooth_set(p=12, m=5, unstable_mode=True)
    ref = _in_process(build_grid, ms, norm="hinf", delta=0.3, criterion="interpolation", energy=0.9)
    got = build_grid(ms, norm="hinf", delta=0.3, criterion="interpolation", energy=0.9, workers=2)
    _same_build(got, ref, tmp_path)


def test_nd_edges_and_cells_on_local_workers_equal_in_process() -> None:
    # A 5 x 4 x 3 grid: 133 edges' distance matrices and the per-cell errors of every candidate sub-grid.
    ms = modal_set({"mach": [0.5, 0.6, 0.7, 0.8, 0.9], "alt": [0.0, 3e3, 6e3, 9e3], "mass": [0.0, 0.5, 1.0]})

    def reduce(ex: Executor) -> tuple[AlignmentResult, GridReduction]:
        aligned = align_modes(ms, metric="h2", executor=ex)
        return aligned, agssd(aligned, delta=0.05, criterion="interpolation", executor=ex)

    ref_al, ref_red = _in_process(reduce, IN_PROCESS)
    with open_executor(workers=2) as ex:
        al, red = reduce(ex)
    assert np.array_equal(al.permutations, ref_al.permutations) and np.array_equal(al.parents, ref_al.parents)
    assert np.array_equal(al.costs, ref_al.costs) and np.array_equal(al.eigenvalues, ref_al.eigenvalues)
    for a, b in zip(al.models, ref_al.models, strict=True):
        assert all(np.array_equal(getattr(a.model, x), getattr(b.model, x)) for x in "abcde")
    assert red.retained == ref_red.retained and red.retained_axes == ref_red.retained_axes
    assert red.dropped_errors == ref_red.dropped_errors and len(red.dropped_errors) > 0


def test_unreachable_scheduler_is_one_error_line_within_the_timeout(gtm: tuple[Path, ModelSet], tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))  # bound, never listening: connections are refused
        address = f"tcp://127.0.0.1:{sock.getsockname()[1]}"
        start = time.monotonic()
        code = main(["build", str(gtm[0]), *BUILD, "-o", str(tmp_path / "g.npz"), "--scheduler", address,
                     "--connect-timeout", "2"])
        elapsed = time.monotonic() - start
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and err[0].startswith("ERROR: ") and address in err[0] and "2 s" in err[0]
    assert elapsed < 2 + 3
    assert not (tmp_path / "g.npz").exists()
    assert main(["build", str(gtm[0]), *BUILD, "-o", str(tmp_path / "g.npz"), "--scheduler", "tpc://127.0.0.1:1"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ERROR: Dask scheduler address 'tpc://127.0.0.1:1': unknown")


def _old_checkout(tmp_path: Path) -> tuple[dict[str, str], str]:
    """A worker's environment and preload option: an older checkout of the package (a copy of its source with
    another version number), in which control is not importable (blocked in the worker's interpreter)."""
    import lpv_model_server

    src = Path(lpv_model_server.__file__).parent
    old = tmp_path / "old"
    shutil.copytree(src, old / "lpv_model_server", ignore=shutil.ignore_patterns("__pycache__"))
    (old / "lpv_model_server" / "_version.py").write_text('__version__ = "0.0.1"\n')
    block = tmp_path / "no_control.py"
    block.write_text("import sys\n\nsys.modules['control'] = None  # import control raises ImportError\n")
    return {"PYTHONPATH": str(old)}, str(block)


def test_worker_with_other_versions_is_named(tmp_path: Path, smooth_set) -> None:
    import lpv_model_server

    env, block = _old_checkout(tmp_path)
    cl = _start_scheduler(tmp_path)
    try:
        cl.add_worker("old", env, "--preload", block)
        cl.wait_for_workers(1)
        ms, _ = smooth_set(p=6, m=3)
        with pytest.raises(ClusterError) as err:
            build_grid(ms, delta=0.5, n_modes=2, scheduler=cl.address)
    finally:
        cl.stop()
    msg = str(err.value)
    assert f"lpv_model_server 0.0.1 (client {lpv_model_server.__version__})" in msg
    assert "control missing" in msg and "worker tcp://127.0.0.1:" in msg and "\n" not in msg


@pytest.fixture(scope="module")
def local_pair() -> Iterator[tuple[Executor, list[tuple[str, int, int]]]]:
    """A local cluster of two worker processes, and the progress calls of its executor."""
    calls: list[tuple[str, int, int]] = []
    with open_executor(workers=2, progress=lambda stage, done, total: calls.append((stage, done, total))) as ex:
        yield ex, calls


def _same_reduction(got: GridReduction, ref: GridReduction) -> None:
    assert got.retained == ref.retained and got.retained_axes == ref.retained_axes
    assert got.max_error_point == ref.max_error_point
    for a, b in ((got.dropped_errors, ref.dropped_errors), (got.evaluated, ref.evaluated)):
        assert a.keys() == b.keys()
        assert all(a[key] == pytest.approx(b[key], rel=1e-12, abs=0) for key in b)


@pytest.mark.parametrize("criterion", ["agssd", "interpolation", "optimal"])
@pytest.mark.parametrize("metric", ["h2", "hinf"])
def test_grid_reduction_search_on_workers_equals_in_process(local_pair: tuple[Executor, list[tuple[str, int, int]]],
                                                            criterion: str, metric: str, smooth_set,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    # The search's span profiles (or AGSSD's distances) run as tasks, in stages small enough here that the
    # optimal search needs several; the client's search must decide exactly as in process.
    from lpv_model_server import gridding

    monkeypatch.setattr(gridding, "SPANS_PER_STAGE", 60)
    ex, calls = local_pair
    ms, _ = smooth_set(p=40, m=4, unstable_mode=True)
    aligned = _in_process(align_modes, ms, metric=metric)
    delta = {("h2", "agssd"): 2.0, ("hinf", "agssd"): 1.0}.get((metric, criterion), 0.1)  # 25, 31 or 6 points
    ref = _in_process(agssd, aligned, delta=delta, metric=metric, criterion=criterion)
    calls.clear()
    got = agssd(aligned, delta=delta, metric=metric, criterion=criterion, executor=ex)
    _same_reduction(got, ref)
    assert 2 < len(ref.retained) < len(ms) - 5 and ref.evaluated  # a search that had something to decide
    stages = [total for stage, done, total in calls if stage == "grid reduction" and done == total]
    assert len(stages) >= (3 if criterion == "optimal" else 2)  # several stages of tasks, not one


@pytest.mark.parametrize("criterion", ["agssd", "interpolation", "optimal"])
def test_nd_grid_reduction_search_on_workers_equals_in_process(
        local_pair: tuple[Executor, list[tuple[str, int, int]]], criterion: str) -> None:
    # 2-D: the per-line criteria on both axes, the refinement's cells, the optimal tensor search's spans.
    ms = modal_set({"mach": np.linspace(0.5, 0.9, 9).tolist(), "alt": [0.0, 2e3, 4e3, 6e3, 8e3]})
    ex, calls = local_pair
    aligned = _in_process(align_modes, ms, metric="h2")
    delta = 4.0 if criterion == "agssd" else 0.02  # a neighbour distance, an interpolation error
    ref = _in_process(agssd, aligned, delta=delta, criterion=criterion)
    calls.clear()
    got = agssd(aligned, delta=delta, criterion=criterion, executor=ex)
    _same_reduction(got, ref)
    assert any(len(r) < n for r, n in zip(ref.retained_axes, ms.grid.shape, strict=True)) and ref.dropped_errors
    assert any(stage == "grid reduction" for stage, _, _ in calls)


def test_results_the_client_only_reads_are_not_kept(local_pair: tuple[Executor, list[tuple[str, int, int]]]) -> None:
    # A result stays on its worker (and the client keeps a reference to it) for later tasks that take it as an
    # argument; one of read() (the grid-reduction search's profiles, read only here) is released.
    ex, _ = local_pair
    assert isinstance(ex, DaskExecutor)
    before = len(ex._refs)
    kept = ex.map(np.ones, {"shape": [3, 4]}, stage="kept")
    assert len(ex._refs) == before + 2 and all(id(a) in ex._refs for a in kept)
    read = ex.read(np.ones, {"shape": [5, 6]}, stage="read")
    assert [a.size for a in read] == [5, 6] and len(ex._refs) == before + 2


def test_worker_joining_with_other_versions_during_a_build_is_named(tmp_path: Path) -> None:
    # The start-up check sees one good worker; then a worker of the old checkout joins and the good one
    # leaves, so the next tasks run on the newcomer: each task checks its worker's versions first.
    import lpv_model_server

    env, block = _old_checkout(tmp_path)
    cl = _start_scheduler(tmp_path)
    try:
        good = cl.add_worker("good")
        cl.wait_for_workers(1)
        with open_executor(scheduler=cl.address) as ex:
            assert ex.map(str, {"object": [1, 2, 3]}, stage="before") == ["1", "2", "3"]
            with pytest.raises(TypeError, match="keyword"):  # the function's own exception, as it is
                ex.map(abs, {"x": [-1]}, stage="abs(x=-1)")
            cl.add_worker("late", env, "--preload", block)
            cl.wait_for_workers(2)
            good.terminate()
            good.wait(timeout=30)
            with pytest.raises(ClusterError) as err:
                ex.map(str, {"object": [1, 2, 3]}, stage="after")
    finally:
        cl.stop()
    msg = str(err.value)
    assert "worker tcp://127.0.0.1:" in msg and "joined after the build started" in msg
    assert f"lpv_model_server 0.0.1 (client {lpv_model_server.__version__})" in msg and "control missing" in msg


def test_workers_read_the_models_from_the_file(cluster: Cluster, gtm: tuple[Path, ModelSet], tmp_path: Path) -> None:
    # The workers share this machine's file system: each reads the model-set file once, and tasks get
    # (file, hash, point) instead of models; a file with another set is refused and the models are scattered.
    from lpv_model_server.modal import modal_form_set

    path, ms = gtm
    ref = _in_process(modal_form_set, ms)
    other = tmp_path / "other.npz"
    save_model_set(generate_model_set(load_wing("gtm-like"), mach=(0.5, 0.6, 0.7)), other)
    with open_executor(scheduler=cluster.address) as ex:
        assert isinstance(ex, DaskExecutor)
        assert ex.read_models(ms, str(path)) and ex.file_problems == []
        got = modal_form_set(ms, executor=ex)
        assert ex.scattered == 0
    with open_executor(scheduler=cluster.address) as ex2:
        assert isinstance(ex2, DaskExecutor)
        assert not ex2.read_models(ms, str(other))
        assert len(ex2.file_problems) == 2 and all("holds another model set" in why for why in ex2.file_problems)
        again = modal_form_set(ms, executor=ex2)
        assert ex2.scattered == len(ms)
    for a, b, c in zip(got, again, ref, strict=True):
        for x in "abcde":
            assert np.array_equal(getattr(a.model, x), getattr(c.model, x))
            assert np.array_equal(getattr(b.model, x), getattr(c.model, x))


def test_worker_joining_without_the_model_file_gets_the_models(tmp_path: Path) -> None:
    # The start-up probe sees one worker that reads the model-set file; then the file goes (as on a disk the
    # next worker does not share), a worker joins and the first leaves.  The newcomer's tasks cannot read
    # the file: they are sent again with the models scattered from the client, and compute the same bits.
    from lpv_model_server.modal import modal_form_set

    path = tmp_path / "models.npz"
    save_model_set(generate_model_set(load_wing("gtm-like"), mach=(0.5, 0.6, 0.7, 0.8)), path)
    ms = load_model_set(path)
    ref = _in_process(modal_form_set, ms)
    cl = _start_scheduler(tmp_path)
    try:
        first = cl.add_worker("reads")
        cl.wait_for_workers(1)
        with open_executor(scheduler=cl.address) as ex:
            assert isinstance(ex, DaskExecutor) and ex.read_models(ms, str(path))
            path.rename(tmp_path / "elsewhere.npz")
            cl.add_worker("late")
            cl.wait_for_workers(2)
            first.terminate()
            first.wait(timeout=30)
            got = modal_form_set(ms, executor=ex)
            assert len(ex.unreadable) == 1 and ex.scattered == len(ms)
    finally:
        cl.stop()
    for a, c in zip(got, ref, strict=True):
        for x in "abcde":
            assert np.array_equal(getattr(a.model, x), getattr(c.model, x))

def test_local_workers_keep_freed_memory(local_pair: tuple[Executor, list[tuple[str, int, int]]]) -> None:
    # Dask's nannies start workers with MALLOC_TRIM_THRESHOLD_=65536, which made the search's span profiles
    # 3 to 4 times slower than in process (page faults on every large temporary); a local cluster raises it.
    from lpv_model_server.distributed import MALLOC_TRIM_BYTES

    ex, _ = local_pair
    assert isinstance(ex, DaskExecutor)
    found = ex.client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_")
    assert len(found) == 2 and set(found.values()) == {str(MALLOC_TRIM_BYTES)}


def test_local_workers_take_large_temporaries_from_the_heap(
        local_pair: tuple[Executor, list[tuple[str, int, int]]]) -> None:
    # A trim threshold set at all (as Dask's nannies do) fixes glibc's mmap threshold at 128 KiB: each
    # 1 MiB temporary is then a fresh mapping whose 256 pages fault in (200 of them: about 51,000
    # faults).  The local cluster's workers raise the mmap threshold too, so freed blocks are reused.
    def faults_of_temporaries(count: int, size: int) -> int:
        """Minor page faults of this process while it allocates and frees ``count`` arrays of ``size`` bytes
        (a local function: sent to the workers by value)."""
        import resource

        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(count):
            np.ones(size // 8).sum()
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before

    ex, _ = local_pair
    assert isinstance(ex, DaskExecutor)
    ex.client.run(faults_of_temporaries, 5, 1 << 20)  # the heap grows once
    faults = ex.client.run(faults_of_temporaries, 200, 1 << 20)
    assert len(faults) == 2 and all(n < 5000 for n in faults.values()), faults


def test_task_count_follows_the_workers_and_the_least_work_per_task() -> None:
    # TASKS_PER_WORKER per worker, capped by the units of work and by the parts of at least `least` units (closed
    # form of the rule in DaskExecutor.parts' docstring).
    assert task_count(1000, 2) == 2 * TASKS_PER_WORKER
    assert task_count(5, 2) == 5  # never more parts than units
    assert task_count(1000, 128, least=256) == 3  # 1000 // 256 parts of at least 256
    assert task_count(1000, 1, least=256) == min(TASKS_PER_WORKER, 3)
    assert task_count(100, 128, least=256) == 1  # one part, even below `least`
    assert task_count(0, 2) == 0
