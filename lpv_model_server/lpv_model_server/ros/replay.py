"""Replay a recorded flight through the model server and record what it publishes.

:func:`replay` starts the node (``python -m lpv_model_server.ros.node``) on a grid file, records
its outputs and the inputs into a new bag (:func:`lpv_model_server.ros.bag_tools.record`, in this
process), plays the input topics of the bag into it (``lpv-bag play`` as a separate process,
waiting until the node and the recorder have both subscribed to each, and for the acknowledgement
of every message), and stops once the node has taken every input and said so: the event diagnostic
that reports the input as stale with ``inputs_received`` equal to the number of messages played.
That diagnostic is the last message of a replay, so the output bag holds everything the node
published for the input.

The input topics are those of the bag with a type the node takes (std_msgs/Float64 per axis,
lpv_msgs/SchedulingInput), or the ones named.  A Float64 topic whose last name is ``mach`` (or the
only Float64 topic) is the node's ``mach_topic``; any other Float64 topic ``.../<axis>`` feeds the
axis of its last name (the node's ``<axis>`` topic, remapped to it); a SchedulingInput topic is the
node's ``input_topic``.

The process calling it needs the ROS environment (``source scripts/ros_env.sh``); the node and
the player inherit it, including ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import LpvError
from .bag_tools import RecordResult, record
from .bagio import bag_info, topic_name
from .typestore import lpv_typestore

__all__ = ["INPUT_TYPES", "OUTPUT_TOPICS", "REPLAY_PARAMS", "ReplayResult", "input_arguments", "replay"]

#: What a replay records besides the inputs: everything the node publishes.
OUTPUT_TOPICS = ("/lpv/model", "/lpv/wing_tip_response", "/diagnostics", "/lpv/grid_info")
#: The message types the node takes as input (per-axis values; every axis by name, stamped).
FLOAT64, STAMPED = "std_msgs/msg/Float64", "lpv_msgs/msg/SchedulingInput"
INPUT_TYPES = (FLOAT64, STAMPED)

#: The node's parameters in a replay (``node_params`` go on top): every input served in turn (no
#: batching of a backlog), the input taken reliably into a deep queue and the models kept (reliable,
#: deep history), so that a replay on a loaded machine gives the outputs of the input sequence, not of
#: its timing.  (The input topics' reliability overrides are added for the topics played.)  With the
#: default input depth of 10, ``lpv-bag replay`` of cruise_m055 took 997 of its 1000 inputs once in
#: 32 runs at load 6 to 7 (2026-12-18); the replay tests have always used 1000.
REPLAY_PARAMS = {"input_batching": False, "qos_depth": 1000, "qos_overrides./lpv/model.publisher.depth": 1000}


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay` did: the output bag, its message counts, and the node's log (stderr)."""

    output: Path
    inputs: int
    recorded: dict[str, int]
    node_log: str
    wall_time: float


class _Lines:
    """Collects a process's stderr lines in a thread (so a full pipe never blocks it)."""

    def __init__(self, stream: Any) -> None:
        self.lines: list[str] = []
        self.ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self._thread.start()

    def _run(self, stream: Any) -> None:
        for line in stream:
            self.lines.append(line.rstrip("\n"))
            if "serving grid" in line:
                self.ready.set()

    def text(self) -> str:
        self._thread.join(timeout=5.0)
        return "\n".join(self.lines)


def _param_args(params: Mapping[str, Any]) -> list[str]:
    out: list[str] = []
    for key, value in params.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        else:
            text = str(value)
        out += ["-p", f"{key}:={text}"]
    return out


def _stop(proc: subprocess.Popen[str], timeout: float) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def input_arguments(topics: Mapping[str, str]) -> tuple[dict[str, Any], list[str], list[str]]:
    """The node's parameters (with the reliability overrides) and remapping arguments that connect it
    to the input ``topics`` (absolute name -> message type; see the module docstring), and the keys
    of its diagnostic ``input_publishers`` they feed (an axis, or ``input`` for the stamped input).

    Raises
    ------
    LpvError
        For a topic of another type, or two topics for one axis (or two stamped-input topics).
    """
    floats = [name for name, msgtype in topics.items() if msgtype == FLOAT64]
    params: dict[str, Any] = {}
    remaps: list[str] = []
    axes: dict[str, str] = {}
    for name, msgtype in topics.items():
        base = name.rsplit("/", 1)[-1]
        if msgtype == FLOAT64:
            axis = "mach" if base == "mach" or len(floats) == 1 else base
            key = "mach_topic" if axis == "mach" else None
        elif msgtype == STAMPED:
            axis, key = "input", "input_topic"
        else:
            raise LpvError(f"input topic {name} has type {msgtype}; the node takes {' or '.join(INPUT_TYPES)}")
        if axis in axes:
            raise LpvError(f"input topics {axes[axis]} and {name} both feed {axis}")
        axes[axis] = name
        if key is not None:
            params[key] = name
        else:
            remaps += ["-r", f"{axis}:={name}"]
        params[f"qos_overrides.{name}.subscription.reliability"] = "reliable"
    return params, remaps, list(axes)


def replay(grid_file: str | Path, bag: str | Path, output: str | Path, *, rate: float = 1.0,
           node_params: Mapping[str, Any] | None = None, input_topics: Sequence[str] | None = None,
           topics: Sequence[str] = OUTPUT_TOPICS, overwrite: bool = False, timeout: float = 60.0,
           note: Callable[[str], None] | None = None) -> ReplayResult:
    """Play ``bag`` through a model-server node on ``grid_file`` and record its outputs to ``output``.

    Parameters
    ----------
    grid_file : str or Path
        The grid file the node serves.
    bag : str or Path
        The input bag (its input topics are played; other topics are ignored).
    output : str or Path
        The bag to write (MCAP, metadata version 9) with the input topics and ``topics``.
    rate : float
        Playback speed factor.
    node_params : mapping, optional
        Extra node parameters (``name -> value``), e.g. ``{"deadband": 0.002}``.
    input_topics : sequence of str, optional
        The topics to play (default: every topic of the bag of a type in :data:`INPUT_TYPES`).
    timeout : float
        Seconds allowed for each wait (start-up, and the end of the replay after the last message).

    Raises
    ------
    LpvError
        If the node, the player or the recorder fails, or the node does not report every input.
    """
    say = note or (lambda _text: None)
    info = bag_info(bag)
    if input_topics is None:
        inputs = {t.name: t.msgtype for t in info.topics if t.msgtype in INPUT_TYPES}
        if not inputs:
            raise LpvError(f"{bag}: no topic of type {' or '.join(INPUT_TYPES)} to replay")
    else:
        inputs = {t.name: t.msgtype for t in (info.topic(topic_name(name)) for name in input_topics)}
    n_inputs = sum(info.topic(name).count for name in inputs)
    if n_inputs == 0:
        raise LpvError(f"{bag}: topics {', '.join(inputs)} have no messages to replay")
    t0 = time.monotonic()
    wiring, remaps, keys = input_arguments(inputs)
    params = {"grid_file": str(Path(grid_file).resolve()), **REPLAY_PARAMS, **wiring, **(node_params or {})}
    node = subprocess.Popen([sys.executable, "-m", "lpv_model_server.ros.node", "--ros-args", *_param_args(params),
                             *remaps],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    node_log = _Lines(node.stderr)
    player: subprocess.Popen[str] | None = None
    stop = threading.Event()
    done = threading.Event()
    state: dict[str, Any] = {"last_received": None, "error": None, "result": None, "model_subscribers": 0,
                             "input_publishers": {}}
    store = lpv_typestore()
    diag_type = "diagnostic_msgs/msg/DiagnosticArray"

    def watch(name: str, data: bytes) -> None:
        if name != "/diagnostics":
            return
        msg = store.deserialize_cdr(data, diag_type)
        for st in msg.status:
            values = {kv.key: kv.value for kv in st.values}
            if "model_subscribers" in values:
                state["model_subscribers"] = int(values["model_subscribers"])
            if values.get("input_publishers"):
                state["input_publishers"] = dict(item.split("=") for item in values["input_publishers"].split(","))
            if "inputs_received" not in values:
                continue
            state["last_received"] = int(values["inputs_received"])
            if (values.get("trigger") == "event" and values.get("input_stale") == "true"
                    and state["last_received"] == n_inputs):
                done.set()
                stop.set()

    recorder_ready = threading.Event()

    def inputs_matched() -> bool:
        return all(int(state["input_publishers"].get(k, 0)) >= 1 for k in keys)

    def run_recorder() -> None:
        try:
            # The inputs subscribed last: the player starts on seeing them, and by then every output
            # subscription has matched the node's publishers (the first event diagnostic follows
            # the first input at once and must not be missed), and the node has reported (in a
            # diagnostic) that its model publisher has matched this recorder too and that its
            # input subscriptions have matched the player's publishers (a sample that reaches a
            # reader not matched yet on its side comes late, with a repair, after later samples
            # of the other inputs).
            state["result"] = record(output, [*inputs, *topics], overwrite=overwrite, discovery_timeout=timeout,
                                     stop=stop,
                                     ready=lambda _names: recorder_ready.set(), on_message=watch, note=say,
                                     subscribe_last=tuple(inputs),
                                     subscribe_last_when=lambda: state["model_subscribers"] >= 1
                                     and inputs_matched())
        except BaseException as exc:  # reported by the caller's thread
            state["error"] = exc
            recorder_ready.set()

    rec_thread = threading.Thread(target=run_recorder, name="lpv-replay-recorder", daemon=True)
    try:
        deadline = time.monotonic() + timeout
        while not node_log.ready.wait(0.1):
            if node.poll() is not None:
                raise LpvError(f"the node exited with code {node.returncode} before serving: "
                               + (node_log.text().strip().splitlines() or ["no output"])[-1])
            if time.monotonic() > deadline:
                raise LpvError(f"the node did not start serving within {timeout:g} s")
        rec_thread.start()
        # The player creates its publishers first and waits for two subscriptions (node and recorder)
        # on each, which is also what lets the recorder discover the input topics.
        player = subprocess.Popen([sys.executable, "-m", "lpv_model_server.cli.bag", "play", str(bag), "--quiet",
                                   "--rate", repr(float(rate)), "--topics", *inputs, "--wait-for-subscribers", "2",
                                   "--wait-timeout", repr(float(timeout))],
                                  stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  text=True)
        say(f"replaying {n_inputs} messages of {bag} at rate {rate:g}")
        _, perr = player.communicate(timeout=timeout + info.duration_ns * 1e-9 / rate)
        if player.returncode != 0:
            raise LpvError(f"lpv-bag play failed (exit code {player.returncode}): "
                           + (perr.strip().splitlines() or ["no output"])[-1])
        if state["error"] is not None:
            raise LpvError(f"recording failed: {state['error']}")
        if not done.wait(timeout):
            raise LpvError(f"the node took {state['last_received']} of {n_inputs} inputs within {timeout:g} s "
                           "of the end of the bag")
        rec_thread.join(timeout)
        if state["error"] is not None:
            raise LpvError(f"recording failed: {state['error']}")
        result: RecordResult = state["result"]
    finally:
        stop.set()
        if player is not None and player.poll() is None:
            player.kill()
            player.wait()
        if rec_thread.is_alive():
            rec_thread.join(timeout)
        _stop(node, timeout)
    if node.returncode not in (0, -signal.SIGINT):
        raise LpvError(f"the node exited with code {node.returncode}: {node_log.text()[-500:]}")
    return ReplayResult(Path(output), n_inputs, dict(result.topics), node_log.text(), time.monotonic() - t0)

