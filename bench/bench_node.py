"""Benchmark: the model-server node end to end over loopback DDS, against a bare rclpy echo node.

Three kinds of process on one machine, all in a ROS domain of this run's own (loopback discovery):

* a publisher process sends std_msgs/Float64 Mach values at a fixed rate (open loop: it does not wait
  for answers), serialised beforehand and published raw, and records the send time of each value
  just before its publish, twice: ``time.monotonic_ns`` (CLOCK_MONOTONIC, common to all processes of
  one machine) and ``time.time_ns`` (the system clock, the one DDS stamps receptions with); every
  value of one measurement is distinct;
* the process under test: the node (``python -m lpv_model_server.ros.node`` on the default grid,
  ``deadband:=0.0`` so that every input yields one model, all other parameters at their defaults), or
  the baseline;
* a subscriber process records, for each StateSpaceModel, the start of its callback (monotonic) and
  the sample's ``received_timestamp`` from the callback's MessageInfo (the system-clock time at
  which rmw_fastrtps's reader got the sample, before this process's executor ran), and the ``mach``
  it carries (raw subscription, ``mach`` read from the CDR bytes, so the instrument does not pay
  for deserialising 10 kB messages).

Latency of one update, joined on the Mach value (the node's header stamp is its own clock at
publication, so it is not used):

* to the callback = callback start - send time (monotonic): what a Python subscriber sees; it
  includes the wake-up of the subscriber's own rclpy executor (0.1-0.5 ms here);
* to the reader = received_timestamp - send time (system clock): when the model has reached the
  subscriber process, whatever runs its callbacks (a C++ controller's executor, say).

Baseline (named, the floor): a bare rclpy echo node (``rclpy.spin`` like the node, same QoS) that
does the least an rclpy node can per update: raw subscription (the Float64 read from its CDR),
one StateSpaceModel of the node's sizes (same grid, names and modes) serialised once, and per
input ``mach`` and the stamp written into those bytes and the bytes published.  Node and echo both
run for the whole benchmark on their own topics; each measurement runs on one while the other
idles, node and echo alternating, so both see the same machine load.

Measured:

* latency p50/p99 at 100 Hz input (to the callback, and to the reader), and the CPU time of the
  process under test over the window (every thread's time on a CPU, /proc/<pid>/task/*/schedstat), as
  a share of one core and per input sent (ms): the per-input cost, which a loaded machine inflates far
  less than it does latencies (compare node and echo of one run);
* the highest input rate held for a whole window (``--window``; 30 s, 3 s with ``--quick``) from the
  steps of ``--rates``: held when the publisher achieved >= 97 % of the rate, >= 99 % of the
  inputs came back as models (the node's input is keep-last 10, so an overloaded node skips inputs
  rather than queueing them: a backlog shows as lost inputs), and the median latency of the last
  fifth of the window exceeds that of the first fifth by less than max(0.5 ms, the first fifth's
  median) (no growing backlog); a target stops stepping up at its first rate not held;
* VmRSS (/proc/<pid>/status) before and after ``--updates`` updates (100,000; 10,000 with
  ``--quick``) at ``--rss-rate`` Hz (capped at the highest rate the node held);
* compute per update, in this process on the same grid: ``ModelServer.update`` + ``mode_summary`` +
  ``ModelSerializer.encode`` (what the node does beyond the echo), and the node's whole Mach callback
  (``ModelServerNode._on_mach_raw``, including the publish, with no subscriber matched), back to back
  and with 10 ms of idle time before each call (as at 100 Hz input: on a shared machine the caches
  and predictors of an idle core go cold, and the same code takes several times longer).

Goals (from the issues): p99 < 2 ms at 100 Hz (judged on both latencies); compute per update < 10 %
of the latency (p50 of compute vs p50 of latency, both at 100 Hz); RSS growth < 2 MB over the updates;
the p99 to the reader at 100 Hz within 1.6x the echo's of the same run, and the 1 kHz hold (issue 13,
on the Mach x altitude grid too: ``--grid-2d``).

``--spin busy`` runs node and echo with polling executors (the node's ``spin_mode`` parameter:
``spin_once(timeout_sec=0)`` in a loop, never blocking in the middleware's wait): their cores never
idle, so no wake-up and no cold caches, at the price of a whole core each; the target not being
measured is stopped (SIGSTOP) meanwhile, so that it does not take a core from the other.

``--cpu-latency-us 0`` measures the machine as a latency-critical target is set up: a PM QoS
CPU-latency request (what cyclictest and tuned's latency-performance profile do) keeps idle cores
out of deep idle states, which on these VMs (cpuidle haltpoll) is what makes code run several times
slower after 10 ms of idle.  It costs CPU (idle cores poll) and applies to the whole machine.

Run (2 free cores make the figures meaningful; they are noisy on a shared machine):
    source scripts/ros_env.sh && .venv/bin/python bench/bench_node.py --quick     # 2-3 minutes
    source scripts/ros_env.sh && .venv/bin/python bench/bench_node.py             # 10-25 minutes
(the full run's RSS phase alone is 2 x 100,000 updates at the rate held: 200 s at 1000 Hz, 1000 s at 200 Hz).
``--grid FILE`` reuses a grid (default: built like scripts/demo.sh into a temporary folder);
``--baseline-src DIR`` also measures the node of another checkout (before/after a change, in one run);
``--domain-id N`` picks the ROS domain (default: one claimed through tests/ros/rosenv.py);
``--node-param NAME:=VALUE`` (repeatable) gives the node (not the --baseline-src node) one more ROS
parameter: with ``--baseline-src .`` the same code with and without it in one run, e.g.
``response_rate_hz:=0.1`` (the wing-tip response thread nearly idle: what it costs the inputs).
``--rates 100,1000 --every-rate`` measures just the two rates of the issue-13 goals.
"""

from __future__ import annotations

import argparse
import os
import queue
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "ros"))

import rosenv  # noqa: E402

PYTHON = str(rosenv.VENV_PYTHON)
TOPICS = {"node": ("mach", "lpv/model"), "echo": ("bench_echo/mach", "bench_echo/model"),
          "base": ("bench_base/mach", "bench_base/lpv/model")}
BASE_NS = "/bench_base"  # the namespace of the --baseline-src node
ALTITUDE = {"node": "altitude", "base": "bench_base/altitude"}  # the nodes' altitude topics (2-D grids)
NODE_QOS_DEPTH = 10  # the node's qos_depth default; the echo uses the same
INSTRUMENT_DEPTH = 1000  # publisher and subscriber of the benchmark: deep enough never to drop
STARTUP_TIMEOUT = 60.0
CLK_TCK = os.sysconf("SC_CLK_TCK")
RESPONSE_KEY = "wing-tip response (its own thread)"


# --- helper processes -----------------------------------------------------------------------------

def _qos(depth: int) -> Any:
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def _template_model(grid_file: str) -> Any:
    """A StateSpaceModel message of the node's sizes, built once from the grid at mid-envelope."""
    from lpv_model_server.io import grid_id, load_grid
    from lpv_model_server.ros.convert import model_to_msg
    from lpv_model_server.serving import mode_summary

    grid = load_grid(grid_file)
    sched = grid.evaluate(tuple(0.5 * (lo + hi) for lo, hi in grid.bounds))
    return model_to_msg(sched, status=0, grid_id=grid_id(grid), modes=mode_summary(grid, sched),
                        parameter_names=grid.parameter_names)


def _spin(node: Any, busy: bool = False) -> int:
    """Spin a child process's node until SIGINT or shutdown (polling with ``busy``), then clean up."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from lpv_model_server.ros.node import _spin_busy

    try:
        if busy:
            _spin_busy(node)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def role_echo(grid_file: str, busy: bool) -> int:
    """The baseline: Float64 in (raw), the StateSpaceModel serialised once out, with mach and stamp written."""
    import rclpy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from lpv_msgs.msg import StateSpaceModel

    buf = bytearray(serialize_message(_template_model(grid_file)))
    fmt = "<" if buf[1] & 1 else ">"
    (n,) = struct.unpack_from(fmt + "I", buf, 12)  # as _cdr_mach: mach after the stamp and frame_id
    off = 12 + n
    off = 4 + off + (-off % 8)
    pack_stamp, pack_mach = struct.Struct(fmt + "iI").pack_into, struct.Struct(fmt + "d").pack_into
    rclpy.init()
    node = rclpy.create_node("bench_echo")
    topic_in, topic_out = TOPICS["echo"]
    pub = node.create_publisher(StateSpaceModel, topic_out, _qos(NODE_QOS_DEPTH))
    clock = node.get_clock()

    def on_mach(data: bytes) -> None:
        pack_mach(buf, off, struct.unpack_from("<d" if data[1] & 1 else ">d", data, 4)[0])
        pack_stamp(buf, 4, *divmod(clock.now().nanoseconds, 1_000_000_000))
        pub.publish(bytes(buf))

    node.create_subscription(Float64, topic_in, on_mach, _qos(NODE_QOS_DEPTH), raw=True)
    return _spin(node, busy)


def _wait_matched(counts: list[Any], what: str) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not all(c() > 0 for c in counts):
        if time.monotonic() > deadline:
            raise SystemExit(f"bench: timed out waiting for {what}")
        time.sleep(0.02)


def role_pub(altitude: float | None, targets: list[str]) -> int:
    """Publisher: on ``run TARGET RATE N LO HI PATH`` sends N distinct Mach values in (LO, HI) at RATE Hz.

    With ``altitude`` (a Mach x altitude grid), it first sends that altitude on the node's
    ``altitude`` topic, ten times over 0.5 s, which the nodes subscribe reliably for the benchmark
    (best effort, all ten were lost on a loaded machine whenever the node's side matched late, and
    the node then served nothing); without a Mach value yet the node serves nothing for them.
    """
    import rclpy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    rclpy.init()
    node = rclpy.create_node("bench_pub")
    pubs = {t: node.create_publisher(Float64, TOPICS[t][0], _qos(INSTRUMENT_DEPTH)) for t in targets}
    _wait_matched([p.get_subscription_count for p in pubs.values()], "the targets' subscriptions")
    if altitude is not None:
        alts = [node.create_publisher(Float64, ALTITUDE[t], _qos(INSTRUMENT_DEPTH)) for t in targets if t in ALTITUDE]
        _wait_matched([alt.get_subscription_count for alt in alts], "the nodes' altitude subscriptions")
        for _ in range(10):
            for alt in alts:
                alt.publish(Float64(data=altitude))
            time.sleep(0.05)
    print("ready", flush=True)
    for line in sys.stdin:
        words = line.split()
        if not words or words[0] != "run":
            break
        target, rate, n, lo, hi, path = words[1], float(words[2]), int(words[3]), float(words[4]), float(words[5]), \
            words[6]
        pub = pubs[target]
        values = lo + (hi - lo) * (np.arange(n) + 1.0) / (n + 1.0)
        # Serialised beforehand and published raw: the instrument's own publish is as short as it gets.
        msgs = [serialize_message(Float64(data=float(v))) for v in values]
        sent = np.zeros(n, dtype=np.int64)
        sent_wall = np.zeros(n, dtype=np.int64)
        period = int(1e9 / rate)
        print("start", flush=True)
        t0 = time.monotonic_ns() + 1_000_000
        for i, data in enumerate(msgs):
            due = t0 + i * period
            now = time.monotonic_ns()
            if now < due:
                time.sleep((due - now) * 1e-9)
            sent_wall[i] = time.time_ns()
            sent[i] = time.monotonic_ns()
            pub.publish(data)
        elapsed = (sent[-1] - sent[0]) * 1e-9 if n > 1 else 0.0
        np.savez(path, mach=values, sent=sent, sent_wall=sent_wall)
        print(f"sent {n} {elapsed:.6f}", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _cdr_mach(data: bytes) -> float:
    """The ``mach`` field of a serialised StateSpaceModel: after header.stamp (8 bytes) and header.frame_id."""
    fmt = "<" if data[1] & 1 else ">"
    (n,) = struct.unpack_from(fmt + "I", data, 12)  # frame_id length (with its NUL), after the 4-byte encapsulation
    off = 12 + n
    off += -off % 8  # float64 aligned to 8 from the start of the payload
    return float(struct.unpack_from(fmt + "d", data, 4 + off)[0])


def role_sub(targets: list[str]) -> int:
    """Subscriber: records (receive time, mach) per model; ``count T`` / ``dump T PATH`` on stdin."""
    import rclpy

    from lpv_msgs.msg import StateSpaceModel

    rclpy.init()
    node = rclpy.create_node("bench_sub")
    received: dict[str, list[tuple[int, int, float]]] = {t: [] for t in targets}
    subs = []
    for target in targets:
        topic_out = TOPICS[target][1]
        def on_model(data: bytes, info: dict[str, int], target: str = target) -> None:
            # info: the MessageInfo; received_timestamp is the system-clock time at which the
            # sample reached this process's DDS reader (rmw_fastrtps: the sample's reception time).
            received[target].append((time.monotonic_ns(), info["received_timestamp"], _cdr_mach(data)))

        subs.append(node.create_subscription(StateSpaceModel, topic_out, on_model, _qos(INSTRUMENT_DEPTH), raw=True))
    _wait_matched([s.get_publisher_count for s in subs], "the targets' publishers")

    def commands() -> None:
        for line in sys.stdin:
            words = line.split()
            if words and words[0] == "count":
                print(len(received[words[1]]), flush=True)
            elif words and words[0] == "dump":
                rows, received[words[1]] = received[words[1]], []
                np.savez(words[2], recv=np.array([r[0] for r in rows], dtype=np.int64),
                         reader=np.array([r[1] for r in rows], dtype=np.int64),
                         mach=np.array([r[2] for r in rows], dtype=np.float64))
                print(len(rows), flush=True)
            else:
                break
        rclpy.try_shutdown()

    threading.Thread(target=commands, daemon=True).start()
    print("ready", flush=True)
    return _spin(node)


# --- the orchestrator -----------------------------------------------------------------------------

class Child:
    """A helper process with line-based stdin/stdout and a deadline on every answer."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path, pipes: bool) -> None:
        self.log = log.open("w")
        self.proc = subprocess.Popen(args, env=env, text=True, stdin=subprocess.PIPE if pipes else subprocess.DEVNULL,
                                     stdout=subprocess.PIPE if pipes else self.log, stderr=self.log, bufsize=1)
        self.lines: queue.Queue[str] = queue.Queue()
        if pipes:
            threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.strip())
        self.lines.put("")

    def send(self, line: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def expect(self, timeout: float) -> str:
        try:
            line = self.lines.get(timeout=timeout)
        except queue.Empty:
            raise SystemExit(f"bench: no answer from {self.proc.args[:4]} within {timeout} s (log: {self.log.name})")\
                from None
        if not line:
            raise SystemExit(f"bench: {self.proc.args[:4]} exited (log: {self.log.name})")
        return line

    def stop(self) -> None:
        if self.proc.poll() is None:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


def cpu_seconds(pid: int) -> float:
    """CPU time of a process, all its threads, in seconds: the sum of the threads' time on a CPU
    (/proc/<pid>/task/*/schedstat, nanoseconds), or utime + stime (clock ticks) without schedstat."""
    total = 0
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            try:
                total += int((task / "schedstat").read_text().split()[0])
            except FileNotFoundError:  # a thread that ended meanwhile
                continue
        return total * 1e-9
    except FileNotFoundError:
        stat = Path(f"/proc/{pid}/stat").read_text()
        fields = stat[stat.rindex(")") + 2:].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK


def vm_rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for pid {pid}")


@dataclass
class Phase:
    target: str
    rate: float
    n: int
    send_rate: float
    received: int
    latency_ms: np.ndarray  # per input in send order, NaN where no model came back: to the callback
    reader_ms: np.ndarray  # the same, to the subscriber's DDS reader (system clock)
    cpu_pct: float
    cpu_s: float  # CPU time of the process under test over the window (all threads)
    rss_before: float
    rss_after: float
    held: bool = field(init=False)
    growth_ms: float = field(init=False)

    def __post_init__(self) -> None:
        lat = self.latency_ms
        k = max(1, self.n // 5)
        with warnings.catch_warnings():  # a fifth with no model back has no median: NaN, not held
            warnings.simplefilter("ignore", RuntimeWarning)
            first, last = np.nanmedian(lat[:k]), np.nanmedian(lat[-k:])
        self.growth_ms = float(last - first)
        self.held = bool(self.send_rate >= 0.97 * self.rate and self.received >= 0.99 * self.n
                         and self.growth_ms < max(0.5, float(first)))

    @property
    def cpu_ms_per_input(self) -> float:
        """CPU time of the process under test per input sent (ms): what one input costs it, all threads
        (executor, DDS, the response thread), much less sensitive to the machine's load than latency."""
        return 1e3 * self.cpu_s / self.n

    @property
    def missed_pct(self) -> float:
        """Missed deadlines: the share (%) of inputs whose model did not reach the subscriber's callback
        within one input period of the send (the model of the previous input still the newest), or never."""
        with np.errstate(invalid="ignore"):
            return float(100.0 * np.mean(~(self.latency_ms <= 1e3 / self.rate)))

    def pct(self, q: float, *, reader: bool = False) -> float:
        if not self.received:
            return float("nan")
        return float(np.nanpercentile(self.reader_ms if reader else self.latency_ms, q))


class Bench:
    def __init__(self, grid: Path, env: dict[str, str], tmp: Path, spin: str, baseline_src: Path | None = None,
                 node_params: Sequence[str] = ()) -> None:
        from lpv_model_server.io import load_grid

        loaded = load_grid(grid)
        (self.lo, self.hi), *others = loaded.bounds
        altitude = ["--altitude", repr(0.5 * sum(others[0]))] if others else []
        self.tmp = tmp
        me = str(Path(__file__).resolve())

        def node(ns: str, node_env: dict[str, str], log: str, params: Sequence[str]) -> Child:
            # lpv/model keeps only the latest model (keep-last 1) by default, so a subscriber that
            # falls behind at kHz rates loses models by design; the bench counts models back, so it
            # gives the history the node had before (10), as the echo has.
            return Child([PYTHON, "-m", "lpv_model_server.ros.node", "--ros-args", "-p", f"grid_file:={grid}",
                          "-p", "deadband:=0.0", "-p", f"spin_mode:={spin}",
                          "-p", f"qos_overrides.{ns}/lpv/model.publisher.depth:=10",
                          "-p", f"qos_overrides.{ns}/altitude.subscription.reliability:=reliable",
                          *(arg for param in params for arg in ("-p", param)),
                          *(["-r", f"__ns:={ns}"] if ns else [])],
                         node_env, tmp / log, pipes=False)

        self.targets = {
            "node": node("", env, "node.log", node_params),
            "echo": Child([PYTHON, me, "--role", "echo", "--grid", str(grid), "--spin", spin], env,
                          tmp / "echo.log", pipes=False),
        }
        if baseline_src is not None:
            # The node of another source tree (its package first on the path), in a namespace of its own.
            path = os.pathsep.join([str(baseline_src / "lpv_model_server"), env.get("PYTHONPATH", "")]).rstrip(":")
            self.targets["base"] = node(BASE_NS, {**env, "PYTHONPATH": path}, "base.log", ())
        names = ["--targets", ",".join(self.targets)]
        self.sub = Child([PYTHON, me, "--role", "sub", *names], env, tmp / "sub.log", pipes=True)
        self.pub = Child([PYTHON, me, "--role", "pub", *altitude, *names], env, tmp / "pub.log", pipes=True)
        for child in (self.sub, self.pub):
            if child.expect(STARTUP_TIMEOUT) != "ready":
                raise SystemExit(f"bench: {child.proc.args} did not come up")
        self.k = 0
        # Polling targets would take a core each even while not measured: the one not measured is
        # stopped (SIGSTOP) meanwhile, so that each is measured on the machine the other had.
        self.pause_idle = spin == "busy"

    def _only(self, target: str) -> None:
        for name, child in self.targets.items():
            if child.proc.poll() is None:
                child.proc.send_signal(signal.SIGCONT if name == target else signal.SIGSTOP)

    def run(self, target: str, rate: float, n: int) -> Phase:
        pid = self.targets[target].proc.pid
        if self.pause_idle:
            self._only(target)
        self.k += 1
        sent_file, recv_file = self.tmp / f"sent{self.k}.npz", self.tmp / f"recv{self.k}.npz"
        rss0 = vm_rss_mb(pid)
        self.pub.send(f"run {target} {rate} {n} {self.lo!r} {self.hi!r} {sent_file}")
        self.pub.expect(30)
        cpu0, w0 = cpu_seconds(pid), time.monotonic()
        words = self.pub.expect(n / rate * 3 + 60).split()
        cpu1, w1 = cpu_seconds(pid), time.monotonic()
        elapsed = float(words[2])
        # Drain: until every model is in, or none arrived for a second.
        last, still = -1, time.monotonic()
        while True:
            self.sub.send(f"count {target}")
            got = int(self.sub.expect(30))
            if got >= n:
                break
            if got != last:
                last, still = got, time.monotonic()
            elif time.monotonic() - still > 1.0:
                break
            time.sleep(0.05)
        self.sub.send(f"dump {target} {recv_file}")
        self.sub.expect(60)
        rss1 = vm_rss_mb(pid)
        with np.load(sent_file) as s, np.load(recv_file) as r:
            values, sent, mach, recv = s["mach"], s["sent"], r["mach"], r["recv"]
            sent_wall, reader = s["sent_wall"], r["reader"]
        idx = np.clip(np.searchsorted(values, mach), 0, n - 1)
        ok = values[idx] == mach
        lat = np.full(n, np.nan)
        lat[idx[ok]] = (recv[ok] - sent[idx[ok]]) * 1e-6
        lat_reader = np.full(n, np.nan)
        lat_reader[idx[ok]] = (reader[ok] - sent_wall[idx[ok]]) * 1e-6
        sent_file.unlink()
        recv_file.unlink()
        return Phase(target, rate, n, (n - 1) / elapsed if elapsed > 0 else float("inf"), int(np.sum(ok)), lat,
                     lat_reader, 100.0 * (cpu1 - cpu0) / (w1 - w0), cpu1 - cpu0, rss0, rss1)

    def stop(self) -> None:
        for child in self.targets.values():
            if child.proc.poll() is None:
                child.proc.send_signal(signal.SIGCONT)
        for child in (self.pub, self.sub, *self.targets.values()):
            child.stop()


def measure_compute(grid_file: Path, domain_id: int, n: int) -> dict[str, np.ndarray]:
    """Per-update times (ms) in this process: the library work of one update, and the node's whole callback."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from lpv_model_server.ros.node import ModelServerNode, _build_response, _ResponseJob, _start
    from lpv_model_server.serving import mode_summary

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = ModelServerNode(context=ctx, parameter_overrides=[Parameter("grid_file", value=str(grid_file)),
                                                             Parameter("deadband", value=0.0)])
    try:
        _start(node)
        assert node.serving is not None
        wire, grid, server = node.serving.wire, node.serving.loaded.grid, node.serving.server
        if wire is None:
            raise SystemExit("bench: the node did not take the pre-serialised path (see its log)")
        (lo, hi), *others = grid.bounds
        fixed = tuple(0.5 * (a + b) for a, b in others)  # the other axes (altitude) at mid-envelope
        if others:
            node.axis_callbacks["altitude"](serialize_message(Float64(data=fixed[0])),
                                            {"received_timestamp": time.time_ns()})
        values = lo + (hi - lo) * (np.arange(2 * n) + 1.0) / (2 * n + 1.0)
        inputs = [serialize_message(Float64(data=float(v))) for v in values[1::2]]
        out = {k: np.empty(n) for k in ("update", "mode_summary", "encode", "compute", "callback")}
        pc = time.perf_counter_ns
        for i in range(n):  # the two measurements interleaved, on distinct Mach values
            t0 = pc()
            served = server.update((float(values[2 * i]), *fixed))
            t1 = pc()
            assert served.scheduled is not None
            modes = mode_summary(grid, served.scheduled)
            t2 = pc()
            wire.encode(served.scheduled, modes, served.status, node.get_clock().now().nanoseconds)
            t3 = pc()
            node._on_mach_raw(inputs[i])
            t4 = pc()
            out["update"][i], out["mode_summary"][i], out["encode"][i] = t1 - t0, t2 - t1, t3 - t2
            out["compute"][i], out["callback"][i] = t3 - t0, t4 - t3
        # The same callback with 10 ms of idle time before each call, as between inputs at 100 Hz:
        # what an idle gap costs on this machine (caches and predictors of a shared core go cold).
        reps = min(n, 300)
        out["callback, 10 ms idle before each"] = np.empty(reps)
        for i in range(reps):
            time.sleep(0.01)
            t0 = pc()
            node._on_mach_raw(inputs[i])
            out["callback, 10 ms idle before each"][i] = pc() - t0
        # The node's timers share its one thread with the input callbacks: an input that arrives while one
        # runs waits for it.  Each timer callback timed as the executor would call it (with no response
        # submitted meanwhile); the wing-tip response, which the node computes in a thread of its own
        # (off the input path), timed on its own.
        node.response_pending = True
        reps = max(1, n // 20)
        for timer in node.timers:
            key = f"timer {timer.callback.__name__} ({1e9 / timer.timer_period_ns:g} Hz)"
            out[key] = np.empty(reps)
            for i in range(reps):
                t0 = pc()
                timer.callback()
                out[key][i] = pc() - t0
        job = _ResponseJob(node.response_epoch, node.serving, served.scheduled, 0, "gust", 2.0, 0.01)
        out[RESPONSE_KEY] = np.empty(reps)
        for i in range(reps):
            t0 = pc()
            _build_response(job)
            out[RESPONSE_KEY][i] = pc() - t0
        return {k: v * 1e-6 for k, v in out.items()}
    finally:
        node.destroy_node()
        ctx.try_shutdown()


def build_grid(tmp: Path, preset: str = "gtm-like") -> Path:
    """The grid of scripts/demo.sh's settings from ``preset`` (gtm-like-envelope: Mach x altitude)."""
    lpv = str(ROOT / ".venv" / "bin" / "lpv-grid")
    models, grid = tmp / "models.npz", tmp / "grid.npz"
    for cmd in (["generate", "--preset", preset, "-o", str(models)],
                ["build", str(models), "--norm", "h2", "--delta", "20", "--criterion", "optimal", "--modes", "6",
                 "-o", str(grid)]):
        subprocess.run([lpv, *cmd], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return grid


def hold_cpu_latency(us: int) -> int:
    """Open /dev/cpu_dma_latency and write ``us``: the kernel keeps the request while the fd stays open."""
    if us < 0:
        raise SystemExit(f"bench: --cpu-latency-us {us} must be >= 0")
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
        os.write(fd, struct.pack("i", us))
    except OSError as exc:
        raise SystemExit(f"bench: cannot hold a CPU-latency request ({exc}); it needs root") from None
    return fd


def verdict(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def report(sweep: dict[str, list[Phase]], rss: dict[str, Phase], comp: dict[str, np.ndarray], window: float,
           rss_rate: float, baseline: str = "") -> None:
    print(f"\nrate sweep (each window {window:g} s; held = rate achieved, >= 99 % back, no latency growth):")
    print(f"{'target':6} {'rate Hz':>8} {'sent Hz':>8} {'back %':>7} {'miss %':>7} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'max ms':>7} {'growth':>7} {'CPU %':>6} {'CPU/in':>7}  held   (miss: no model within one input period; "
          "CPU/in: ms of CPU per input)")
    for rate in sorted({p.rate for ps in sweep.values() for p in ps}):
        for target in sweep:
            for p in sweep[target]:
                if p.rate == rate:
                    print(f"{target:6} {rate:8.0f} {p.send_rate:8.1f} {100 * p.received / p.n:7.2f} "
                          f"{p.missed_pct:7.2f} {p.pct(50):7.3f} "
                          f"{p.pct(99):7.3f} {np.nanmax(p.latency_ms):7.2f} {p.growth_ms:+7.3f} "
                          f"{p.cpu_pct:6.1f} {p.cpu_ms_per_input:7.3f}  "
                          f"{'yes' if p.held else 'NO'}")

    def at100(target: str) -> Phase:
        return next(p for p in sweep[target] if p.rate == 100)

    def highest(target: str) -> float:
        best = 0.0
        for p in sorted(sweep[target], key=lambda p: p.rate):
            if not p.held:
                break
            best = p.rate
        return best

    node, echo = at100("node"), at100("echo")
    c50 = float(np.median(comp["compute"]))
    rows: list[tuple[str, float, float, str, str]] = [
        ("latency p50 @100 Hz (ms)", node.pct(50), echo.pct(50), "", ""),
        ("latency p99 @100 Hz (ms)", node.pct(99), echo.pct(99), "< 2 ms", verdict(node.pct(99) < 2.0)),
        ("  to the reader: p50 (ms)", node.pct(50, reader=True), echo.pct(50, reader=True), "", ""),
        ("  to the reader: p99 (ms)", node.pct(99, reader=True), echo.pct(99, reader=True), "< 2 ms",
         verdict(node.pct(99, reader=True) < 2.0)),
        ("highest rate held (Hz)", highest("node"), highest("echo"), "", ""),
        ("CPU share @100 Hz (% core)", node.cpu_pct, echo.cpu_pct, "", ""),
        ("CPU per input @100 Hz (ms)", node.cpu_ms_per_input, echo.cpu_ms_per_input, "", ""),
        ("RSS before (MB)", rss["node"].rss_before, rss["echo"].rss_before, "", ""),
        (f"RSS after {rss['node'].n} updates (MB)", rss["node"].rss_after, rss["echo"].rss_after, "", ""),
        ("RSS growth (MB)", rss["node"].rss_after - rss["node"].rss_before,
         rss["echo"].rss_after - rss["echo"].rss_before, "< 2 MB",
         verdict(rss["node"].rss_after - rss["node"].rss_before < 2.0)),
    ]
    print(f"\nnode vs echo (the floor); RSS over {rss['node'].n} updates at {rss_rate:.0f} Hz "
          f"(node got {100 * rss['node'].received / rss['node'].n:.2f} % back, "
          f"echo {100 * rss['echo'].received / rss['echo'].n:.2f} %)")
    print(f"{'':34} {'node':>9} {'echo':>9} {'node/echo':>9}  {'goal':10} result")
    for name, a, b, goal, res in rows:
        ratio = f"{a / b:9.2f}" if b else f"{'-':>9}"
        print(f"{name:34} {a:9.3f} {b:9.3f} {ratio}  {goal:10} {res}")
    print(f"\ncompute per update, in-process on the same grid ({comp['compute'].size} updates), ms:")
    for key, label in (("update", "ModelServer.update"), ("mode_summary", "mode_summary"),
                       ("encode", "ModelSerializer.encode"), ("compute", "compute = sum of the three"),
                       ("callback", "node._on_mach_raw (whole callback)"),
                       ("callback, 10 ms idle before each", "  the same, 10 ms idle before each"),
                       *((k, k) for k in comp if k.startswith("timer ")), (RESPONSE_KEY, RESPONSE_KEY)):
        print(f"  {label:34} p50 {np.median(comp[key]):7.4f}   p99 {np.percentile(comp[key], 99):7.4f}")
    held_1k = {t: next((p for p in sweep[t] if p.rate == 1000), None) for t in sweep}
    if any(p is not None for p in held_1k.values()):
        print("\n1 kHz hold (a whole window at 1000 Hz input): " + ", ".join(
            f"{t} {'held' if p.held else 'NOT held'} ({100 * p.received / p.n:.2f} % back, {p.missed_pct:.2f} % "
            f"missed deadlines, sent {p.send_rate:.0f} Hz, p99 {p.pct(99):.2f} ms)" if p is not None
            else f"{t} not measured (a lower rate not held)" for t, p in held_1k.items()))
    if "base" in sweep:
        base = at100("base")
        print(f"\nnode vs base (the node of {baseline}, same windows, alternating):")
        print(f"{'':34} {'node':>9} {'base':>9} {'node/base':>9}")
        for name, a, b in (("latency p50 @100 Hz (ms)", node.pct(50), base.pct(50)),
                           ("latency p99 @100 Hz (ms)", node.pct(99), base.pct(99)),
                           ("  to the reader: p50 (ms)", node.pct(50, reader=True), base.pct(50, reader=True)),
                           ("  to the reader: p99 (ms)", node.pct(99, reader=True), base.pct(99, reader=True)),
                           ("CPU share @100 Hz (% core)", node.cpu_pct, base.cpu_pct),
                           ("CPU per input @100 Hz (ms)", node.cpu_ms_per_input, base.cpu_ms_per_input),
                           ("highest rate held (Hz)", highest("node"), highest("base"))):
            print(f"{name:34} {a:9.3f} {b:9.3f} {a / b if b else float('nan'):9.2f}")
    floor = node.pct(99, reader=True) / echo.pct(99, reader=True)
    print(f"  p99 to the reader @100 Hz, node / echo = {floor:.2f}   (goal <= 1.6)  {verdict(floor <= 1.6)}")
    share = c50 / node.pct(50)
    print(f"  compute p50 / node latency p50 @100 Hz = {100 * share:.1f} %   (goal < 10 %)  {verdict(share < 0.1)}")
    print(f"  node p50 - echo p50 @100 Hz = {node.pct(50) - echo.pct(50):.3f} ms (the node's added latency)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--role", choices=("echo", "pub", "sub"), help=argparse.SUPPRESS)
    ap.add_argument("--targets", default="node,echo", help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true", help="3 s windows, 10,000 updates for RSS")
    ap.add_argument("--grid", type=Path, help="grid file (default: built like scripts/demo.sh)")
    ap.add_argument("--grid-2d", action="store_true", help="the default grid's settings on the Mach x altitude "
                    "preset gtm-like-envelope (altitude held at mid-envelope, Mach swept)")
    ap.add_argument("--altitude", type=float, help=argparse.SUPPRESS)
    ap.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID (default: claimed via tests/ros/rosenv.py)")
    ap.add_argument("--rates", default="100,200,500,1000,2000,5000", help="input rates of the sweep (Hz)")
    ap.add_argument("--every-rate", action="store_true",
                    help="measure every rate of --rates for every target, also above a rate not held (on a loaded "
                         "machine a stall in one window need not mean that a higher rate is not held)")
    ap.add_argument("--window", type=float, help="seconds per rate (default 30, 3 with --quick)")
    ap.add_argument("--updates", type=int, help="updates for the RSS figure (default 100000, 10000 with --quick)")
    ap.add_argument("--rss-rate", type=float, default=1000.0, help="input rate of the RSS run (Hz)")
    ap.add_argument("--cpu-latency-us", type=int, metavar="US",
                    help="hold a PM QoS CPU-latency request of US microseconds (/dev/cpu_dma_latency, needs root) "
                         "for the whole run: idle cores then stay in shallow idle states, as on a tuned real-time "
                         "target; applies to every process of the machine, node and echo alike")
    ap.add_argument("--baseline-src", type=Path, metavar="DIR",
                    help="also measure the node of the source tree DIR (a checkout of this repository, e.g. `git "
                         "worktree add /tmp/main main`: its lpv_model_server package first on the path) in the same "
                         "windows, alternating with node and echo: before/after figures of one run")
    ap.add_argument("--spin", choices=("wait", "busy"), default="wait",
                    help="executor mode of node and echo alike (the node's spin_mode parameter): wait blocks "
                         "in the middleware between inputs, busy polls (a whole core each)")
    ap.add_argument("--node-param", action="append", default=[], metavar="NAME:=VALUE",
                    help="one more ROS parameter of the node (not of the --baseline-src node), e.g. "
                         "response_rate_hz:=0.1 with --baseline-src . to see what the wing-tip responses cost "
                         "the inputs (the same code with and without, in one run); repeatable")
    args = ap.parse_args()
    if args.role == "echo":
        return role_echo(str(args.grid), args.spin == "busy")
    if args.role == "pub":
        return role_pub(args.altitude, args.targets.split(","))
    if args.role == "sub":
        return role_sub(args.targets.split(","))
    problems = rosenv.missing()
    if problems:
        print("bench: run it after `source scripts/ros_env.sh`: " + "; ".join(problems), file=sys.stderr)
        return 2
    window = args.window or (3.0 if args.quick else 30.0)
    updates = args.updates or (10_000 if args.quick else 100_000)
    rates = [float(r) for r in args.rates.split(",")]
    if 100.0 not in rates:
        rates.insert(0, 100.0)
    domain = args.domain_id if args.domain_id is not None else rosenv.claim_domain_id()
    env = rosenv.ros_env(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    qos_fd = hold_cpu_latency(args.cpu_latency_us) if args.cpu_latency_us is not None else None
    with tempfile.TemporaryDirectory(prefix="bench_node_") as tmpdir:
        tmp = Path(tmpdir)
        grid = args.grid or build_grid(tmp, "gtm-like-envelope" if args.grid_2d else "gtm-like")
        print(f"grid {grid}, ROS_DOMAIN_ID {domain}, windows {window:g} s, {updates} updates for RSS, "
              f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, PM QoS CPU latency "
              f"{'not requested' if qos_fd is None else f'{args.cpu_latency_us} us (held)'}, "
              f"spin {args.spin} (node and echo)", flush=True)
        comp = measure_compute(grid, domain, 2000 if args.quick else 20000)
        bench = Bench(grid, env, tmp, args.spin, args.baseline_src, args.node_param)
        try:
            names = list(bench.targets)
            for target in names:  # warm-up (first messages allocate, JIT-free but cache-cold)
                bench.run(target, 100.0, 200)
            sweep: dict[str, list[Phase]] = {t: [] for t in names}
            for k, rate in enumerate(sorted(rates)):
                order = names[k % len(names):] + names[:k % len(names)]  # each target first in turn
                for target in order:
                    if sweep[target] and not sweep[target][-1].held and not args.every_rate:
                        continue
                    p = bench.run(target, rate, max(1, int(rate * window)))
                    sweep[target].append(p)
                    print(f"  {target} {rate:6.0f} Hz: p50 {p.pct(50):.3f} ms, p99 {p.pct(99):.3f} ms, "
                          f"{p.received}/{p.n} back, CPU {p.cpu_pct:.1f} % ({p.cpu_ms_per_input:.3f} ms per input), "
                          f"held {p.held}", flush=True)
            held = [p.rate for p in sweep["node"] if p.held]
            rss_rate = min(args.rss_rate, max(held) if held else 100.0)
            rss = {}
            for target in ("echo", "node"):
                rss[target] = bench.run(target, rss_rate, updates)
                p = rss[target]
                print(f"  {target} RSS: {p.rss_before:.2f} -> {p.rss_after:.2f} MB over {p.n} updates "
                      f"({p.received} back)", flush=True)
        finally:
            bench.stop()
        report(sweep, rss, comp, window, rss_rate, str(args.baseline_src or ""))
    print(f"load average at the end: {' '.join(f'{x:.2f}' for x in os.getloadavg())} ({os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
