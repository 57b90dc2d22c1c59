"""Where the independent work of an offline build runs: in this process, or on a Dask cluster.

The library's per-point and per-pair functions (generation, modal form, mode-distance matrices,
interpolation errors, modal costs) are plain functions on plain values.  The call sites that apply
them to every grid point go through an :class:`Executor`:

* :data:`IN_PROCESS` (the default) is a plain loop in this process, exactly the computation of a
  build without an executor;
* :class:`DaskExecutor` runs the same function calls as tasks on a ``dask.distributed`` cluster,
  a few tasks per worker, each a batch of consecutive calls.  Every argument object is scattered
  to the cluster once per build and tasks get references to it; a result object stays on the
  worker that computed it and is passed by reference to the tasks that use it later (the client
  gets a copy too: the sequential steps of the build run here), unless only the client reads it
  (:meth:`Executor.read`).  Models loaded from a model-set
  file that every worker reads too are not scattered: the tasks name the file, its hash and the
  point (:meth:`DaskExecutor.read_models`; a task on a worker that cannot read the file is sent
  again with its models).  The client scatters to and gathers from the workers directly when it
  reaches them, not through the scheduler.  So each call computes on the same inputs as in
  process, and with the same BLAS the values are bitwise the same.

Faults.  A task whose worker dies is run again by the scheduler.  An input that was only on that
worker is scattered again from the client's copy and the task resubmitted (at most
:data:`MAX_RESUBMITS` times).  An exception raised by the function itself is re-raised here as it is.

:func:`open_executor` connects to a running scheduler (``scheduler="tcp://host:port"``) or
starts a local cluster of worker processes (``workers=N``), checks that every worker runs the
same versions of this package and its numerical dependencies as the client (a worker missing
one, or with another version, raises :class:`ClusterError` naming the worker and the package;
every task checks its worker again, so a worker that joins later is named too), and closes what
it started.  ``dask`` and ``distributed`` are imported only there: they are the
optional ``dask`` extra of the package.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import itertools
import logging
import os
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

from .errors import LpvError

if TYPE_CHECKING:
    from .model import ModelSet, StateSpaceModel

__all__ = ["CONNECT_TIMEOUT_S", "IN_PROCESS", "ClusterError", "DaskExecutor", "Executor", "open_executor",
           "task_count", "worker_versions"]

R = TypeVar("R")
Progress = Callable[[str, int, int], None]

#: Seconds to wait for a scheduler to answer (and, on a scheduler without workers, for the first worker).
CONNECT_TIMEOUT_S = 10.0
#: Tasks per worker of one map (batches of consecutive calls): load balance against per-task cost.
TASKS_PER_WORKER = 4


def task_count(total: int, workers: int, least: int = 1) -> int:
    """Parts of ``total`` units of work on ``workers`` workers (:meth:`DaskExecutor.parts`):
    :data:`TASKS_PER_WORKER` per worker, fewer where they would hold less than ``least`` units each
    (on many workers tasks not much dearer than the scheduler's cost of a task would cost more than they
    spread), one at least."""
    return min(total, TASKS_PER_WORKER * workers, max(1, total // max(1, least)))


#: MALLOC_TRIM_THRESHOLD_ of the workers of a local cluster (bytes; see :func:`open_executor`).
MALLOC_TRIM_BYTES = 1 << 27
#: MALLOC_MMAP_THRESHOLD_ of the workers of a local cluster (bytes): glibc's largest (32 MiB on 64 bits).
MALLOC_MMAP_BYTES = 1 << 25
#: How many times a task whose inputs were lost with a dead worker is resubmitted.
MAX_RESUBMITS = 3
#: The distributions a worker must have in the client's versions (import name, distribution name).
CHECKED_PACKAGES = (("lpv_model_server", "lpv_model_server"), ("numpy", "numpy"), ("scipy", "scipy"),
                    ("control", "control"), ("yaml", "PyYAML"), ("threadpoolctl", "threadpoolctl"),
                    ("dask", "dask"), ("distributed", "distributed"))


class ClusterError(LpvError, RuntimeError):
    """The Dask cluster cannot run the build: unreachable, no workers, or workers that differ from the client."""


class ModelFileUnreadable(ClusterError):
    """Raised by a task on a worker that cannot read the model-set file the others read (one that joined
    after :meth:`DaskExecutor.read_models`): the client then sends that task's models itself.

    Parameters
    ----------
    worker : str
        The worker's address.
    why : str
        Why it cannot (a sentence naming the file).
    """

    def __init__(self, worker: str, why: str) -> None:
        super().__init__(worker, why)  # the arguments rebuild it where it is unpickled
        self.worker = worker

    def __str__(self) -> str:
        return f"worker {self.args[0]} (joined after the build started) {self.args[1]}"


def _noop(_stage: str, _done: int, _total: int) -> None:
    return None


class Executor:
    """In-process execution: ``fn`` applied to each item in turn, in this process.

    Parameters
    ----------
    progress : callable, optional
        ``progress(stage, done, total)`` after each call.
    """

    #: Whether calls run in other processes (a search then computes ahead in batches: see gridding.py).
    remote = False

    def __init__(self, progress: Progress = _noop) -> None:
        self.progress = progress

    def read_models(self, models: ModelSet, path: str) -> bool:
        """Let the workers read ``models`` (loaded from the file ``path``) from that file: no-op in process."""
        return False

    def parts(self, total: int, least: int = 1) -> list[slice]:
        """How to cut ``total`` vectorised evaluations into calls of :meth:`map` (on a cluster parts of at
        least ``least`` evaluations where there are enough): here one call for all."""
        return [slice(0, total)] if total else []

    def map(self, fn: Callable[..., R], over: Mapping[str, Sequence[Any]], *, stage: str,
            **constants: Any) -> list[R]:
        """``[fn(**{name: seq[i] for name, seq in over.items()}, **constants) for i in range(len)]``.

        Parameters
        ----------
        fn : callable
            A module-level function of plain values (it is sent to the workers by reference).
        over : mapping of str to sequence
            Keyword arguments that vary per call, all of one length ``L``.  A value may be a list of
            objects (each is then shared on its own).
        stage : str, keyword-only
            Name of the work, for the progress bar.
        **constants
            Keyword arguments of every call.

        Returns
        -------
        list
            The ``L`` results, in order.
        """
        names = list(over)
        total = _length(over)
        out: list[R] = []
        for n in range(total):
            out.append(fn(**{name: over[name][n] for name in names}, **constants))
            self.progress(stage, n + 1, total)
        return out

    def read(self, fn: Callable[..., R], over: Mapping[str, Sequence[Any]], *, stage: str,
             **constants: Any) -> list[R]:
        """:meth:`map` of results that only the client reads (on a cluster they are not kept on the workers
        for later tasks, and released once the client has them)."""
        return self.map(fn, over, stage=stage, **constants)


def _length(over: Mapping[str, Sequence[Any]]) -> int:
    lengths = {len(seq) for seq in over.values()}
    if len(lengths) != 1:
        raise ValueError(f"the per-call arguments {sorted(over)} have different lengths {sorted(lengths)}")
    return lengths.pop()


#: The default executor: a plain loop in this process, no progress output.
IN_PROCESS = Executor()

_PLAIN = (int, float, complex, str, bool, slice, type(None))


def _objects(calls: Sequence[Mapping[str, Any]]) -> list[Any]:
    """The argument objects of ``calls``, elements of list arguments one by one."""
    return [v for call in calls for a in call.values() for v in (a if isinstance(a, list) else [a])]


def _decode(arg: Sequence[Any]) -> Any:
    """An argument of :func:`_run_batch`: ``["v", value]``, ``["r", [container, index]]``, ``["l", [args]]``
    or ``["f", [path, digest, point]]`` (a model of the model-set file ``path``, :func:`_file_model`)."""
    tag, body = arg
    if tag == "r":
        return body[0][body[1]]
    if tag == "l":
        return [_decode(a) for a in body]
    if tag == "f":
        return _file_model(*body)
    return body


#: Model sets this worker read from files: (path, digest) -> the set.  One entry per build input.
_FILES: dict[tuple[str, str], ModelSet] = {}


def _read_set(path: str, digest: str) -> ModelSet | str:
    """The model set in ``path`` if its :func:`~.io.model_set_hash` is ``digest``, else why not (a sentence)."""
    from .errors import ModelFileError
    from .io import load_model_set, model_set_hash

    if (path, digest) not in _FILES:
        try:
            ms = load_model_set(path)
        except (ModelFileError, OSError) as exc:
            return f"cannot read {path}: {str(exc).splitlines()[0]}"
        theirs = model_set_hash(ms)
        if theirs != digest:
            return f"{path} holds another model set than the client's (hash {theirs[:12]}, client {digest[:12]})"
        _FILES.clear()  # the previous build's input
        _FILES[(path, digest)] = ms
    return _FILES[(path, digest)]


def _probe_file(path: str, digest: str) -> str:
    """Run on every worker by :meth:`DaskExecutor.read_models`: ``""`` when it can read the set, else why not."""
    found = _read_set(path, digest)
    return found if isinstance(found, str) else ""


def _file_model(path: str, digest: str, point: int) -> StateSpaceModel:
    """Model ``point`` of the model-set file ``path`` as this worker reads it (once per file)."""
    found = _read_set(path, digest)
    if isinstance(found, str):
        from distributed import get_worker

        raise ModelFileUnreadable(get_worker().address, found)
    return found.models[point]


def _run_batch(fn: Callable[..., R], calls: Sequence[Mapping[str, Sequence[Any]]],
               constants: Mapping[str, Any], versions: Mapping[str, str]) -> list[R]:
    """The body of one task: ``fn`` on each call of a batch (arguments as :func:`_decode` reads them).

    First the worker's package versions are compared with the client's ``versions`` (a worker that
    joined after the check of :func:`open_executor`): a difference raises :class:`ClusterError`.
    """
    problems = _differences(_own_versions(), versions)
    if problems:
        from distributed import get_worker

        raise ClusterError(f"worker {get_worker().address} (joined after the build started) has "
                           f"{'; '.join(problems)}; every worker needs the client's versions")
    return [fn(**{name: _decode(arg) for name, arg in call.items()}, **constants) for call in calls]


class DaskExecutor(Executor):
    """Execution as tasks on a ``dask.distributed`` cluster (see the module docstring).

    Each :meth:`map` is cut into about :data:`TASKS_PER_WORKER` tasks per worker, each a batch of
    consecutive calls (so that the scheduler's cost per task is paid a few times per worker, not
    once per grid point).  New argument objects are scattered in batches of the same size, and each
    is then referred to as (its batch's future, its position); a result likewise as (its task's
    future, its position).

    Parameters
    ----------
    client : distributed.Client
        A connected client; it stays open (the caller closes it).
    progress : callable, optional
        ``progress(stage, done, total)`` as tasks finish (``total`` tasks of the stage).
    """

    remote = True

    def __init__(self, client: Any, progress: Progress = _noop) -> None:
        super().__init__(progress)
        self.client = client
        # id(object) -> (object, future of a list holding it, position): the object is held so that
        # its id stays unique while the executor lives.
        self._refs: dict[int, tuple[Any, Any, int]] = {}
        self._constants: dict[int, tuple[Any, Any]] = {}
        #: Tasks submitted (one per batch of calls), and of them those submitted again because their
        #: inputs were lost with a worker or their worker could not read the model-set file.
        self.submitted = 0
        self.resubmitted = 0
        #: Argument objects scattered from the client (not read by the workers from a file).
        self.scattered = 0
        # What every task checks its worker against (workers may join at any time).
        self._versions = _own_versions()
        # id(model) -> (model, [path, digest, point]): models the workers read from a file.
        self._files: dict[int, tuple[Any, list[Any]]] = {}
        #: Why the workers do not read the models from the file (:meth:`read_models`), one line per worker.
        self.file_problems: list[str] = []
        #: Workers that joined later and could not read the file (their tasks got the models from here).
        self.unreadable: set[str] = set()

    def read_models(self, models: ModelSet, path: str) -> bool:
        """Let the workers read ``models`` from the model-set file ``path`` (their ``load_model_set``).

        Every worker must read a set with the client's :func:`~.io.model_set_hash` there (checked now,
        on each worker).  Then a task gets ``(path, hash, point)`` instead of the model; each worker reads
        the file once.  Returns whether that is so; otherwise the models are scattered from here.  A
        worker that joins later and cannot read the set there raises :class:`ModelFileUnreadable` in its
        task, and the task is sent again with its models scattered from here (:attr:`unreadable`).
        """
        from .io import model_set_hash

        digest = model_set_hash(models)
        where = os.path.abspath(path)
        answers: dict[str, str] = self.client.run(_probe_file, where, digest)
        self.file_problems = sorted(f"worker {addr}: {why}" for addr, why in answers.items() if why)
        if self.file_problems:
            return False
        for n, model in enumerate(models.models):
            self._files[id(model)] = (model, [where, digest, n])
        return True

    @staticmethod
    def _is_shared(value: Any) -> bool:
        if isinstance(value, tuple):
            return not all(isinstance(v, _PLAIN) for v in value)
        return not isinstance(value, _PLAIN)

    def _share(self, values: Sequence[Any], size: int) -> None:
        """Scatter the objects of ``values`` the cluster does not hold yet, ``size`` to a list."""
        new: dict[int, Any] = {}
        for v in values:
            if self._is_shared(v) and id(v) not in self._refs and id(v) not in self._files:
                new[id(v)] = v
        objs = list(new.values())
        self.scattered += len(objs)
        batches = [objs[lo:lo + size] for lo in range(0, len(objs), size)]
        if not batches:
            return
        for batch, fut in zip(batches, self.client.scatter(batches, hash=False), strict=True):
            for pos, v in enumerate(batch):
                self._refs[id(v)] = (v, fut, pos)

    def _constant(self, value: Any) -> Any:
        """A keyword argument of every call: a plain value, or the future of its copy on every worker."""
        if not self._is_shared(value):
            return value
        if id(value) not in self._constants:
            self._constants[id(value)] = (value, self.client.scatter(value, hash=False, broadcast=True))
        return self._constants[id(value)][1]

    def _encode(self, value: Any) -> list[Any]:
        if isinstance(value, list):
            return ["l", [self._encode(v) for v in value]]
        if id(value) in self._files:
            return ["f", self._files[id(value)][1]]
        if self._is_shared(value):
            _, fut, pos = self._refs[id(value)]
            return ["r", [fut, pos]]
        return ["v", value]

    def _workers(self) -> int:
        return max(1, len(self.client.scheduler_info()["workers"]))

    def parts(self, total: int, least: int = 1) -> list[slice]:
        """``total`` vectorised evaluations cut into :data:`TASKS_PER_WORKER` parts per worker, or fewer of at
        least ``least`` evaluations each (:func:`task_count`)."""
        n = task_count(total, self._workers(), least)
        bounds = [total * q // n for q in range(n + 1)] if n else []
        return [slice(lo, hi) for lo, hi in itertools.pairwise(bounds)]

    def map(self, fn: Callable[..., R], over: Mapping[str, Sequence[Any]], *, stage: str,
            **constants: Any) -> list[R]:
        return self._map(fn, over, stage, constants, keep=True)

    def read(self, fn: Callable[..., R], over: Mapping[str, Sequence[Any]], *, stage: str,
             **constants: Any) -> list[R]:
        return self._map(fn, over, stage, constants, keep=False)

    def _map(self, fn: Callable[..., R], over: Mapping[str, Sequence[Any]], stage: str,
             constants: Mapping[str, Any], *, keep: bool) -> list[R]:
        """:meth:`map` (``keep``: each result is referred to by later tasks that take it) or :meth:`read`."""
        from distributed import KilledWorker, as_completed

        names = list(over)
        total = _length(over)
        calls = [{name: over[name][n] for name in names} for n in range(total)]
        size = max(1, -(-total // (TASKS_PER_WORKER * self._workers())))
        batches = [range(lo, min(lo + size, total)) for lo in range(0, total, size)]
        self._share(_objects(calls), size)
        consts = {name: self._constant(v) for name, v in constants.items()}
        results: list[Any] = [None] * total
        tag = f"{getattr(fn, '__name__', 'task')}-{uuid.uuid4().hex[:8]}"
        index: dict[str, tuple[int, int]] = {}

        def submit(b: int, attempt: int) -> Any:
            encoded = [{name: self._encode(v) for name, v in calls[n].items()} for n in batches[b]]
            fut = self.client.submit(_run_batch, fn, encoded, consts, self._versions, key=f"{tag}-{b}-{attempt}",
                                     pure=False)
            index[fut.key] = (b, attempt)
            self.submitted += 1
            return fut

        with self.client.as_current():
            # Each result comes to the client as its task finishes (a later loss of the worker then
            # loses nothing the client needs).
            pending = as_completed([submit(b, 0) for b in range(len(batches))], with_results=True,
                                   raise_errors=False)
        done = 0
        for fut, value in pending:
            b, attempt = index.pop(fut.key)
            if fut.status == "finished":
                for pos, (n, v) in enumerate(zip(batches[b], value, strict=True)):
                    results[n] = v
                    if keep and self._is_shared(v):
                        self._refs[id(v)] = (v, fut, pos)
                done += 1
                self.progress(stage, done, len(batches))
                continue
            if fut.status == "error":  # value: (type, exception, traceback)
                exc = value[1]
                if isinstance(exc, KilledWorker):
                    raise ClusterError(f"{stage}: task {b} of {len(batches)} was running on workers that died "
                                       f"({exc})") from None
                if not isinstance(exc, ModelFileUnreadable):
                    raise exc.with_traceback(value[2])  # the function's own exception, as it is
                # A worker that cannot read the model-set file: this task's models are sent from here
                # (and every later task's that names them).
                lost = [v for v in _objects([calls[n] for n in batches[b]]) if self._files.pop(id(v), None)]
                self.unreadable.add(exc.worker)
            else:
                # Cancelled: an input of the task was lost with a worker.
                if attempt >= MAX_RESUBMITS:
                    raise ClusterError(f"{stage}: task {b} of {len(batches)} lost its inputs {attempt + 1} times "
                                       "(workers leaving the cluster)")
                lost = [v for v in _objects([calls[n] for n in batches[b]])
                        if self._is_shared(v) and id(v) not in self._files]
                for v in lost:
                    self._refs.pop(id(v), None)
            self._share(lost, size)
            pending.add(submit(b, attempt + 1))
            self.resubmitted += 1
        return results


def worker_versions() -> dict[str, str]:
    """Versions of the packages a build needs, in this process: ``{name: version or 'missing: ...'}``."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str] = {}
    for module, dist in CHECKED_PACKAGES:
        try:
            mod = importlib.import_module(module)
        except ImportError as exc:
            out[dist] = f"missing ({exc})"
            continue
        found = getattr(mod, "__version__", None)
        if found is None:
            try:
                found = version(dist)
            except PackageNotFoundError:
                found = "unknown"
        out[dist] = str(found)
    return out


@functools.cache
def _own_versions() -> dict[str, str]:
    """:func:`worker_versions` of this process, computed once (a task checks it)."""
    return worker_versions()


def _differences(theirs: Mapping[str, str], mine: Mapping[str, str]) -> list[str]:
    """``"<dist> <their version> (client <mine>)"`` for every package whose versions differ."""
    return [f"{dist} {theirs.get(dist, 'missing')} (client {want})" for dist, want in mine.items()
            if theirs.get(dist, "missing") != want]


def _check_workers(client: Any, where: str) -> None:
    """Raise :class:`ClusterError` listing every worker package that differs from the client's."""
    mine = _own_versions()
    theirs: dict[str, dict[str, str]] = client.run(worker_versions)
    problems = [f"worker {addr} has {diff}" for addr, vers in sorted(theirs.items())
                for diff in _differences(vers, mine)]
    if problems:
        raise ClusterError(f"{where}: {'; '.join(problems)}; every worker needs the client's versions")


def _go_direct(client: Any, timeout: float) -> None:
    """Let ``client`` scatter to and gather from the workers directly if it reaches every one of them.

    By default a Dask client sends scattered data and fetches results through the scheduler (one
    more copy of every array, and the scheduler's single event loop in the path), because a client
    outside the cluster's network may not reach the workers: if it cannot connect to one of them
    within ``timeout`` seconds, it keeps going through the scheduler.
    """
    from distributed.comm import connect

    async def probe(address: str) -> None:
        comm = await connect(address, timeout=timeout)
        await comm.close()

    try:
        for address in client.scheduler_info()["workers"]:
            client.sync(probe, address)
    except (OSError, TimeoutError):
        return
    client.direct_to_workers = True


def _check_address(address: str) -> None:
    """Raise :class:`ClusterError` for an address without a host or with a scheme Dask does not know."""
    from distributed.comm.addressing import parse_address
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address)
        get_backend(scheme)
    except ValueError as exc:
        raise ClusterError(f"Dask scheduler address {address!r}: {exc}") from None
    if not location.strip(":"):
        raise ClusterError(f"Dask scheduler address {address!r} has no host (expected tcp://host:port)")


@contextlib.contextmanager
def open_executor(*, scheduler: str | None = None, workers: int | None = None, progress: Progress = _noop,
                  timeout: float = CONNECT_TIMEOUT_S) -> Iterator[Executor]:
    """The executor of a build: in process, a running scheduler, or a local cluster of worker processes.

    Parameters
    ----------
    scheduler : str, optional, keyword-only
        Address of a running ``dask.distributed`` scheduler (``tcp://host:port``).
    workers : int, optional, keyword-only
        Start a local cluster of this many single-threaded worker processes (closed on exit).
    progress : callable, keyword-only
        ``progress(stage, done, total)`` as calls or tasks finish.
    timeout : float, keyword-only
        Seconds to wait for the scheduler to answer and for a first worker (default 10).

    Yields
    ------
    Executor
        :class:`Executor` (neither option), else a :class:`DaskExecutor`.

    Raises
    ------
    ClusterError
        Both options given; Dask not installed; the scheduler unreachable or without workers
        within ``timeout``; a worker lacking a package or with another version than the client.
    """
    if scheduler is not None and workers is not None:
        raise ClusterError("give at most one of scheduler and workers")
    if scheduler is None and workers is None:
        yield Executor(progress)
        return
    if workers is not None and workers < 1:
        raise ClusterError(f"workers = {workers} must be at least 1")
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ClusterError(f"a Dask cluster needs the packages dask and distributed ({exc}); install the "
                           "package's 'dask' extra") from None
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            where = f"Dask scheduler {scheduler}"
            _check_address(scheduler)
            try:
                client = stack.enter_context(Client(scheduler, timeout=timeout, set_as_default=False))
                client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"cannot use the {where} within {timeout:g} s: "
                                   f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None
        else:
            import dask

            where = f"local Dask cluster of {workers} workers"
            # Dask's nannies start workers with MALLOC_TRIM_THRESHOLD_=65536: glibc then returns every
            # freed block above 64 KiB to the system.  And a trim threshold set at all fixes glibc's mmap
            # threshold at 128 KiB (otherwise it grows to the largest block freed, up to 32 MiB, as in
            # this process), so every larger temporary is a fresh mapping that page-faults in.  The
            # search's MB-sized temporaries made span profiles 3 to 5 times slower on a worker than in
            # process (about 10^6 minor faults for 40 spans); with both thresholds raised they are not.
            environ = "distributed.nanny.pre-spawn-environ."
            with dask.config.set({f"{environ}MALLOC_TRIM_THRESHOLD_": MALLOC_TRIM_BYTES,
                                  f"{environ}MALLOC_MMAP_THRESHOLD_": MALLOC_MMAP_BYTES}):
                cluster = stack.enter_context(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                           dashboard_address=":0", silence_logs=logging.ERROR))
            client = stack.enter_context(Client(cluster, set_as_default=False))
        _check_workers(client, where)
        _go_direct(client, timeout)
        yield DaskExecutor(client, progress)
