"""The model-server node: scheduling inputs in, interpolated reduced-order model, wing-tip responses
and diagnostics out, as a managed (lifecycle) ROS 2 component.

A thin shell over :mod:`lpv_model_server.serving`: the node declares parameters and wires
publishers, subscriptions, timers and services; every decision (what to serve, when to publish,
health) is the library's.

Lifecycle (``rclpy.lifecycle``): ``on_configure`` loads and checks the grid file
(:func:`~lpv_model_server.serving.load_servable_grid`) and creates the publishers (lifecycle
publishers), subscriptions, services and timers; ``on_activate`` enables the publishers, publishes
the latched GridInfo and starts serving; ``on_deactivate`` stops serving (inputs are ignored);
``on_cleanup`` / ``on_shutdown`` destroy what configure created.  With ``autostart`` (default)
``main`` configures and activates the node at once.  ``~/load_grid`` swaps grids while active.

Threads: the executor's (every callback, every publication) and the response thread, which
computes the wing-tip responses (about 1 ms each) off the input path and hands each message back
to the executor thread through a guard condition (:class:`_ResponseWorker`).
"""

from __future__ import annotations

import gc
import math
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions, QoSPolicyKind
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from std_msgs.msg import Float64

from lpv_msgs.srv import GetModel, LoadGrid

from ..errors import LpvError
from ..schedule import ScheduledModel
from ..serving import (
    STATUS_HELD,
    Health,
    InputRate,
    LoadedGrid,
    ModelServer,
    ModeSummary,
    PointMonitor,
    ServedModel,
    health,
    health_key,
    input_flags,
    load_servable_grid,
    mode_summary,
    tip_response,
)
from .convert import grid_info_msg, mach_of, model_to_msg, response_to_msg
from .wire import ModelSerializer

__all__ = ["ModelServerNode", "main"]

_CHOICES = {"publish_policy": ("on_change", "rate"), "out_of_envelope": ("clamp", "hold"),
            "excitation": ("gust", "impulse", "step"), "spin_mode": ("wait", "busy")}
_TOPIC_PARAMETERS = ("mach_topic", "input_topic")
_NS = 1_000_000_000
_T = TypeVar("_T")
_STATUS_NAMES = ("OK", "CLAMPED", "HELD")
#: Most inputs taken from the reader's queue in one callback (a flood never starves the executor).
_DRAIN_LIMIT = 10_000
#: The interpreter's thread switch interval in the node's process (s; CPython's default is 5 ms):
#: how long an input may wait for the GIL while the response thread computes.
_SWITCH_INTERVAL = 0.0002


def _desc(text: str, *, lo: float | None = None, hi: float | None = None, integer: bool = False,
          read_only: bool = False) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None and hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


@dataclass(frozen=True)
class _Serving:
    """Everything that belongs to one grid, swapped as one reference (no model mixes two grids)."""

    loaded: LoadedGrid
    server: ModelServer
    wire: ModelSerializer | None


@dataclass(frozen=True)
class _ResponseJob:
    """One wing-tip response to compute: the model, its grid and its stamp, and the settings.

    ``epoch`` is the node's response epoch when the job was made: a deactivation or a grid swap
    starts a new one, and a response finished for an older epoch is dropped, never published.
    """

    epoch: int
    serving: _Serving
    scheduled: ScheduledModel
    stamp_ns: int
    excitation: str
    horizon: float
    dt: float


def _build_response(job: _ResponseJob) -> Any:
    """The WingTipResponse message of a job (a pure function of it: runs in the response thread).

    Raises
    ------
    ValueError, LpvError
        When the response cannot be computed or is not finite (the node reports it).
    """
    resp = tip_response(job.scheduled, excitation=job.excitation,  # type: ignore[arg-type]
                        horizon=job.horizon, dt=job.dt)
    loaded = job.serving.loaded
    msg = response_to_msg(resp, point=job.scheduled.point, excitation=job.excitation, dt=job.dt,
                          stations=loaded.stations, parameter_names=loaded.grid.parameter_names)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(job.stamp_ns, _NS)
    return msg


class _ResponseWorker:
    """Computes wing-tip responses in a thread of its own, off the input path.

    The input path submits a :class:`_ResponseJob` (a snapshot: one grid, one model, one stamp)
    with a delay; the thread waits out the delay, builds the message with ``build`` and calls
    ``ready`` (a guard condition's trigger): the executor thread then takes the result with
    :meth:`take` and publishes it, so publications, grid swaps and lifecycle transitions all
    happen in one thread.  A job submitted while another waits replaces it; one result is kept
    (the newest).  The response is about 1 ms of Python (NumPy and SciPy calls on small arrays):
    it holds the GIL, and :func:`main` shortens the interpreter's switch interval so that an input
    arriving meanwhile waits for it at most that long.
    """

    def __init__(self, build: Callable[[_ResponseJob], Any], ready: Callable[[], None]) -> None:
        self._build, self._ready = build, ready
        self._cond = threading.Condition()
        self._job: _ResponseJob | None = None
        self._due = 0.0
        self._result: tuple[_ResponseJob, Any, str] | None = None
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="lpv-responses", daemon=True)
        self._thread.start()

    def submit(self, job: _ResponseJob, delay: float) -> None:
        """Compute ``job`` in ``delay`` seconds (monotonic clock)."""
        with self._cond:
            self._job, self._due = job, time.monotonic() + delay
            self._cond.notify()

    def take(self) -> tuple[_ResponseJob, Any, str] | None:
        """The newest finished response (job, message or None, error message), once."""
        with self._cond:
            result, self._result = self._result, None
        return result

    def stop(self) -> None:
        """End the thread (a response in progress is finished first, then dropped)."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self._thread.join()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._stopping and (self._job is None or time.monotonic() < self._due):
                    self._cond.wait(None if self._job is None else max(0.0, self._due - time.monotonic()))
                if self._stopping or self._job is None:
                    return
                job, self._job = self._job, None
            try:
                result: tuple[_ResponseJob, Any, str] = (job, self._build(job), "")
            except Exception as exc:  # reported by the node, as a failed publication
                result = (job, None, str(exc))
            with self._cond:
                if self._stopping:
                    return
                self._result = result
            try:
                self._ready()
            except Exception:  # the guard condition's context is shut down: the node is ending
                return


class ModelServerNode(LifecycleNode):
    """ROS 2 lifecycle node serving the LPV grid (see the package README for topics and parameters)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("lpv_model_server", **kwargs)
        p = self.declare_parameter
        p("grid_file", "", _desc("reduced grid file (.npz) written by lpv-grid build (~/load_grid swaps it)",
                                 read_only=True))
        p("autostart", True, _desc("configure and activate at start (false: wait for a lifecycle manager)",
                                   read_only=True))
        p("mach_topic", "mach", _desc("std_msgs/Float64 topic with the air-data Mach number", read_only=True))
        p("input_topic", "lpv/scheduling_input", _desc("lpv_msgs/SchedulingInput topic (stamped, every axis by "
                                                       "name)", read_only=True))
        p("publish_policy", "on_change", _desc("on_change (with deadband) or rate (rate_hz)"))
        p("deadband", 0.0005, _desc("Mach change that triggers an on_change publication", lo=0.0, hi=0.1))
        p("rate_hz", 50.0, _desc("publication rate of the rate policy (Hz)", lo=0.1, hi=1000.0, read_only=True))
        p("out_of_envelope", "clamp", _desc("clamp (status CLAMPED) or hold (status HELD)"))
        p("excitation", "gust", _desc("wing-tip response excitation: gust (1-cosine), impulse or step"))
        p("response_horizon", 2.0, _desc("response horizon (s)", lo=0.01, hi=60.0))
        p("response_dt", 0.01, _desc("response time step (s)", lo=1e-4, hi=1.0))
        p("response_rate_hz", 5.0, _desc("wing-tip response publication rate (Hz)", lo=0.1, hi=100.0,
                                         read_only=True))
        p("staleness_timeout", 0.5, _desc("input age after which the input is stale (s, node clock)", lo=0.0,
                                          hi=3600.0))
        p("stuck_timeout", 1.0, _desc("time over which an exactly repeated input value means a stuck source (s); "
                                      "0 disables", lo=0.0, hi=3600.0))
        p("expected_input_rate_min", 0.0, _desc("lowest expected input rate (Hz) for the diagnostics; 0: none",
                                                lo=0.0, hi=1e6))
        p("expected_input_rate_max", 0.0, _desc("highest expected input rate (Hz) for the diagnostics; 0: none",
                                                lo=0.0, hi=1e6))
        p("hardware_id", "", _desc("hardware_id of the diagnostics (default: lpv_model_server@<host name>)",
                                   read_only=True))
        p("input_batching", True, _desc("under a backlog of more than input_batch_over inputs, serve only the "
                                        "newest input of it (the others are counted and monitored); false: serve "
                                        "every input in turn", read_only=True))
        p("input_batch_over", 8, _desc("under input batching, a backlog of up to this many inputs waiting behind "
                                       "the one taken is still served input by input (a stall of the machine, "
                                       "not a flood); 0: every backlog by its newest input", lo=0, hi=100000,
                                       integer=True, read_only=True))
        p("qos_depth", 10, _desc("keep-last depth of the input, response and diagnostics topics (lpv/model: its "
                                 "QoS override parameters)", lo=1, hi=100000, integer=True, read_only=True))
        p("spin_mode", "wait", _desc("wait: block until work arrives (no CPU when idle); busy: poll without "
                                     "blocking, a whole core for the lowest latency (cores that idle deeply "
                                     "wake slowly)", read_only=True))
        # Values given at start (-p, a YAML file) pass through the same checks as live changes.
        initial = self._validate([self.get_parameter(name) for name in (*_CHOICES, "response_horizon")])
        if not initial.successful:
            raise LpvError(f"bad parameter: {initial.reason}")
        for name in _TOPIC_PARAMETERS:
            self._check_topic(name)
        self.add_on_set_parameters_callback(self._validate)
        self.error = ""  # why the last transition failed
        self.autostarting = False
        self.serving: _Serving | None = None
        self.active = False
        self.entities: list[tuple[str, Any]] = []
        self.hardware_id = str(self.get_parameter("hardware_id").value) or f"lpv_model_server@{socket.gethostname()}"
        self.batching = bool(self.get_parameter("input_batching").value)
        self.batch_over = int(self.get_parameter("input_batch_over").value)
        self.publish_policy = str(self.get_parameter("publish_policy").value)
        self.rate_timer: Any = None
        self.responder: _ResponseWorker | None = None
        self.response_epoch = 0
        self._reset_state()

    def _reset_state(self) -> None:
        """The serving state of a configured node before its first input."""
        self.latest: ServedModel | None = None
        self.latest_stamp_ns = 0  # measurement time of the input the latest model comes from
        self.inputs: dict[str, float] = {}  # the latest value of each axis
        names = () if self.serving is None else self.serving.loaded.grid.parameter_names
        self.monitor = PointMonitor(names, staleness_timeout=float(self.get_parameter("staleness_timeout").value),
                                    stuck_timeout=float(self.get_parameter("stuck_timeout").value))
        self.rate = InputRate(expected_min=float(self.get_parameter("expected_input_rate_min").value),
                              expected_max=float(self.get_parameter("expected_input_rate_max").value))
        self.latest_modes: list[ModeSummary] = []
        self.last_health_key: tuple[Any, ...] | None = None
        self.n_events = 0
        self.last_error = ""
        self.publish_error = ""
        self.n_publish_failures = 0
        self.n_inputs = 0
        self.n_swaps = 0
        self.response_dirty = False  # the latest model has no response submitted yet
        self.response_pending = False  # a response submitted and not yet taken back
        self.response_epoch += 1  # (results of jobs of an older epoch are dropped)
        self.last_response_time = -math.inf
        self.last_heartbeat = -math.inf
        self.flags = 0

    # --- parameters -------------------------------------------------------------------------------
    def _check_topic(self, name: str) -> None:
        from rclpy.expand_topic_name import expand_topic_name
        from rclpy.validate_full_topic_name import validate_full_topic_name

        value = self.get_parameter(name).value
        try:
            validate_full_topic_name(expand_topic_name(value, self.get_name(), self.get_namespace()))
        except (ValueError, rclpy.exceptions.NameValidationException) as exc:
            reason = str(exc).split(", at /")[0].replace("\n", " ")
            raise LpvError(f"bad parameter: {name} {value!r} is not a valid topic name ({reason})") from None

    def _validate(self, params: Sequence[Parameter]) -> SetParametersResult:
        for prm in params:
            if prm.name in _CHOICES and prm.value not in _CHOICES[prm.name]:
                return SetParametersResult(successful=False,
                                           reason=f"{prm.name} must be one of {_CHOICES[prm.name]}, got {prm.value!r}")
            if prm.type_ == ParameterType.PARAMETER_DOUBLE and not math.isfinite(float(prm.value)):
                return SetParametersResult(successful=False, reason=f"{prm.name} must be finite")
        new = {prm.name: prm.value for prm in params}
        horizon = float(new.get("response_horizon", self.get_parameter("response_horizon").value))
        dt = float(new.get("response_dt", self.get_parameter("response_dt").value))
        if horizon < dt:
            return SetParametersResult(successful=False, reason=f"response_horizon ({horizon:g} s) must not be "
                                       f"shorter than response_dt ({dt:g} s)")
        serving = getattr(self, "serving", None)
        for prm in params:
            if prm.name == "out_of_envelope" and serving is not None:
                serving.server.set_policy(prm.value)
            elif prm.name == "deadband" and serving is not None:
                serving.server.set_deadband(float(prm.value))
            elif prm.name == "staleness_timeout" and hasattr(self, "monitor"):
                self.monitor.set_timeouts(staleness_timeout=float(prm.value))
            elif prm.name == "stuck_timeout" and hasattr(self, "monitor"):
                self.monitor.set_timeouts(stuck_timeout=float(prm.value))
            elif prm.name == "expected_input_rate_min" and hasattr(self, "rate"):
                self.rate.expected_min = float(prm.value)
            elif prm.name == "expected_input_rate_max" and hasattr(self, "rate"):
                self.rate.expected_max = float(prm.value)
            elif prm.name == "publish_policy" and hasattr(self, "rate_timer"):
                self.publish_policy = str(prm.value)
                self._set_rate_timer(prm.value == "rate" and serving is not None)
        return SetParametersResult(successful=True)

    def _set_rate_timer(self, on: bool) -> None:
        if on and self.rate_timer is None:
            self.rate_timer = self.create_timer(1.0 / float(self.get_parameter("rate_hz").value), self._on_rate)
        elif not on and self.rate_timer is not None:
            self.destroy_timer(self.rate_timer)
            self.rate_timer = None

    # --- grid -------------------------------------------------------------------------------------
    def _prepare(self, path: str, settings: dict[str, Any]) -> _Serving:
        """Load, check and wrap one grid file (no node state touched: runs in a worker thread for a swap)."""
        loaded = load_servable_grid(path, excitation=settings["excitation"], horizon=settings["response_horizon"],
                                    dt=settings["response_dt"])
        server = ModelServer(loaded.grid, out_of_envelope=settings["out_of_envelope"], deadband=settings["deadband"])
        return _Serving(loaded, server, self._model_serializer(loaded))

    def _settings(self) -> dict[str, Any]:
        names = ("excitation", "response_horizon", "response_dt", "out_of_envelope", "deadband")
        return {name: self.get_parameter(name).value for name in names}

    def _model_serializer(self, loaded: LoadedGrid) -> ModelSerializer | None:
        """The pre-serialised model path, if rclpy reads its bytes back to model_to_msg's messages."""
        from lpv_msgs.msg import StateSpaceModel

        grid, gid = loaded.grid, loaded.grid_id
        try:
            wire = ModelSerializer(grid, gid)
            bounds = grid.bounds
            for f, status in ((0.0, 0), (0.37, 1), (1.0, 2)):
                point = tuple(lo + f * (hi - lo) for lo, hi in bounds)
                sched = grid.evaluate(point)
                modes = mode_summary(grid, sched)
                stamp = self.get_clock().now()
                want = model_to_msg(sched, status=status, grid_id=gid, modes=modes, stamp=stamp.to_msg(),
                                    parameter_names=grid.parameter_names, input_flags=status, input_age=0.25)
                got = deserialize_message(wire.encode(sched, modes, status, stamp.nanoseconds, status, 0.25),
                                          StateSpaceModel)
                if got != want:
                    raise ValueError(f"rclpy reads the bytes at {point} back to a different message")
        except ValueError as exc:
            self.get_logger().warning(f"pre-serialised model messages disabled ({exc}); building messages instead")
            return None
        return wire

    # --- lifecycle --------------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.serving = self._prepare(str(self.get_parameter("grid_file").value), self._settings())
            if self.serving.loaded.warning:
                self.get_logger().warning(self.serving.loaded.warning)
            try:
                self._create_entities()
            except Exception as exc:  # rclpy's checks of the QoS override parameters
                raise LpvError(f"bad parameter: {_one_line(exc)}") from None
        except Exception as exc:  # the reason, as the one ERROR line (autostart) or the transition's log
            self.error = str(exc)
            if not self.autostarting:  # (autostart: main() prints the one ERROR line)
                self.get_logger().error(f"configure failed: {exc}")
            self._destroy_entities()
            self.serving = None
            return TransitionCallbackReturn.FAILURE
        self._reset_state()
        return super().on_configure(state)

    def _create_entities(self) -> None:
        from lpv_msgs.msg import GridInfo, SchedulingInput, StateSpaceModel, WingTipResponse

        depth = int(self.get_parameter("qos_depth").value)
        qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        # Best effort: matched by reliable and by best-effort publishers (the sensor-data QoS of air-data
        # drivers, REP 2003); overridable (qos_overrides.<topic>.subscription.*).
        qos_in = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        overrides = QoSOverridingOptions.with_default_policies()
        model_overrides = QoSOverridingOptions(policy_kinds=(QoSPolicyKind.HISTORY, QoSPolicyKind.DEPTH,
                                                             QoSPolicyKind.RELIABILITY, QoSPolicyKind.DURABILITY))
        add = self.entities.append
        # The outputs have no offered-incompatible-QoS / incompatible-type warnings of their own (rclpy's
        # default event handlers): a subscriber that cannot match is told so by its own client library
        # (rclpy and rclcpp warn on the requesting side by default), and each handler is one more
        # waitable that the executor walks on every spin of the input path (bench/bench_node.py).  The
        # inputs keep theirs: an air-data driver that does not match is reported here.
        quiet = PublisherEventCallbacks(use_default_callbacks=False)
        # A subscriber joining or leaving lpv/model gets a diagnostic at once ("subscribers").
        self.pub_model = self.create_lifecycle_publisher(
            StateSpaceModel, "lpv/model", latched, qos_overriding_options=model_overrides,
            event_callbacks=PublisherEventCallbacks(matched=self._on_model_matched, use_default_callbacks=False))
        add(("lifecycle_publisher", self.pub_model))
        self.pub_resp = self.create_lifecycle_publisher(WingTipResponse, "lpv/wing_tip_response", qos,
                                                        event_callbacks=quiet)
        add(("lifecycle_publisher", self.pub_resp))
        self.pub_info = self.create_lifecycle_publisher(GridInfo, "lpv/grid_info", latched, event_callbacks=quiet)
        add(("lifecycle_publisher", self.pub_info))
        self.pub_diag = self.create_lifecycle_publisher(DiagnosticArray, "/diagnostics", qos, event_callbacks=quiet)
        add(("lifecycle_publisher", self.pub_diag))
        # One Float64 topic per axis: mach_topic for the Mach axis, the axis name for the others
        # (remap them as usual).  Raw: the callback reads the one float64 of the CDR (after the
        # 4-byte encapsulation header) instead of having a Float64 object built for it.
        # A publisher matched or unmatched on an input (on the node's side of the match: the earliest
        # moment its samples are taken) is reported at once ("publishers", key input_publishers).
        assert self.serving is not None
        self.axis_subs: dict[str, Any] = {}
        self.input_publishers: dict[str, int] = {}
        self.axis_callbacks = {axis: self._axis_callback(axis) for axis in self.serving.loaded.grid.parameter_names}
        for axis, callback in self.axis_callbacks.items():
            topic = str(self.get_parameter("mach_topic").value) if axis == "mach" else axis
            sub = self.create_subscription(Float64, topic, callback, qos_in, raw=True,
                                           qos_overriding_options=overrides,
                                           event_callbacks=self._input_events(axis))
            self.axis_subs[axis] = sub
            add(("subscription", sub))
        self.sub_input = self.create_subscription(SchedulingInput, self.get_parameter("input_topic").value,
                                                  self._on_input, qos_in, qos_overriding_options=overrides,
                                                  event_callbacks=self._input_events("input"))
        add(("subscription", self.sub_input))
        add(("service", self.create_service(GetModel, "lpv/get_model", self._on_get_model)))
        # Its own callback group: the service's coroutine stays in progress while a worker thread
        # loads the new grid, and a callback group in progress keeps its other members out of the
        # executor's wait set; the inputs and timers (default group) go on, and the guard
        # condition (this group) wakes the executor when the worker is done.
        swap_group = MutuallyExclusiveCallbackGroup()
        add(("service", self.create_service(LoadGrid, "~/load_grid", self._on_load_grid, callback_group=swap_group)))
        self.wake = self.create_guard_condition(lambda: None, callback_group=swap_group)
        add(("guard_condition", self.wake))
        # Few timers: the executor rebuilds its wait set on every spin, at a cost per entity. One
        # 20 Hz tick does the health check (staleness: the event comes within 50 ms of the timeout),
        # the 1 Hz heartbeat and the quiet-input responses; the rate timer exists only while the
        # policy is rate.  Timers and staleness follow the node clock (use_sim_time: /clock).
        # Every input restarts the tick (see _take): while inputs arrive faster than 20 Hz it does not
        # fire, so it neither costs a spin per 50 ms nor delays an input that arrives while it runs.
        self.tick_timer = self.create_timer(0.05, self._tick)
        add(("timer", self.tick_timer))
        # The wing-tip responses (about 1 ms of CPU each) are computed in a thread of their own, which
        # hands each one back through this guard condition: the executor thread publishes it.
        self.response_ready = self.create_guard_condition(self._on_response_done)
        add(("guard_condition", self.response_ready))
        self.responder = _ResponseWorker(_build_response, self.response_ready.trigger)
        self.response_period = 1.0 / float(self.get_parameter("response_rate_hz").value)

    def _destroy_entities(self) -> None:
        self._stop_responder()
        self._set_rate_timer(False)
        for kind, entity in reversed(self.entities):
            getattr(self, f"destroy_{kind}")(entity)
        self.entities.clear()

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)
        assert self.serving is not None
        self.active = True
        self._set_rate_timer(self.publish_policy == "rate")
        self.pub_info.publish(grid_info_msg(self.serving.loaded.grid, self.serving.loaded.grid_id))
        loaded = self.serving.loaded
        self.get_logger().info(f"serving grid {loaded.grid_id[:12]} from {loaded.path}: {_envelope(loaded)}, "
                               f"{loaded.grid.models[0].n_states} states")
        self._publish_diagnostics(self._health(self._now()), "activate")
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._publish_diagnostics(self._health(self._now()), "deactivate")
        self.active = False
        self._set_rate_timer(False)
        self.response_epoch += 1  # a response in progress is dropped
        self.response_pending = False
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_entities()
        self.serving = None
        self._reset_state()
        return super().on_cleanup(state)

    def _stop_responder(self) -> None:
        if self.responder is not None:
            self.responder.stop()
            self.responder = None

    def destroy_node(self) -> None:
        """Stop the response thread (it triggers a guard condition of this node), then destroy the node."""
        self._stop_responder()
        super().destroy_node()

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = False
        self._destroy_entities()
        self.serving = None
        return super().on_shutdown(state)

    # --- input ------------------------------------------------------------------------------------
    def _now(self) -> float:
        ns: int = self.get_clock().now().nanoseconds
        return ns / _NS

    @staticmethod
    def _mach_of(data: bytes) -> float:
        # Encapsulation byte 1: 1 = little-endian CDR, 0 = big-endian.  A short sample (not a
        # Float64) counts as an invalid value: the last model is held, as for NaN.
        if len(data) < 12:
            return math.nan
        value: float = struct.unpack_from("<d" if data[1] & 1 else ">d", data, 4)[0]
        return value

    @staticmethod
    def _waiting(sub: Any) -> list[tuple[Any, Any]]:
        """The samples waiting in a subscription's reader with their MessageInfo, oldest first."""
        out: list[tuple[Any, Any]] = []
        handle = sub.handle
        with handle:
            for _ in range(_DRAIN_LIMIT):
                got = handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                out.append(got)
        return out

    def _drain(self, sub: Any) -> list[Any]:
        """The samples waiting in a subscription's reader, oldest first (input batching; none without)."""
        return [msg for msg, _ in self._waiting(sub)] if self.batching else []

    def _batches(self, taken: list[_T]) -> list[list[_T]]:
        """The inputs taken at once (the one in hand and those waiting behind it, oldest first) in the
        batches they are served in: one by one without batching, or when no more than
        ``input_batch_over`` were waiting (a short stall of the machine, which the node then catches up
        on); otherwise all in one, of which only the newest is served (a flood)."""
        return [[x] for x in taken] if not self.batching or len(taken) - 1 <= self.batch_over else [taken]

    def _axis_callback(self, axis: str) -> Any:
        """The raw callback of ``axis``' Float64 topic.

        On one axis the sample is served as it comes (with the backlog under input batching).  On
        several, the executor takes the ready readers in their order of creation, not in the order
        their samples came: so the callback also takes every sample waiting on every axis and
        serves them all in the order of their reception (the DDS reception timestamps of their
        MessageInfo): a point never pairs a value with an older one of another axis than the one
        that arrived before it.
        """
        assert self.serving is not None
        if len(self.serving.loaded.grid.parameter_names) == 1:
            def on_value(data: bytes) -> None:
                if not self.active:
                    return
                values = [self._mach_of(data)] + [self._mach_of(d) for d in self._drain(self.axis_subs[axis])]
                now_ns = self.get_clock().now().nanoseconds
                for batch in self._batches([{axis: v} for v in values]):
                    self._take(batch, now_ns, now_ns)

            return on_value

        def on_sample(data: bytes, info: Mapping[str, int]) -> None:
            if not self.active:
                return
            samples = [(info["received_timestamp"], axis, data)]
            for name, sub in self.axis_subs.items():
                samples += [(i["received_timestamp"], name, d) for d, i in self._waiting(sub)]
            samples.sort(key=lambda sample: sample[0])  # stable: ties keep this sample first
            updates = [{name: self._mach_of(d)} for _, name, d in samples]
            now_ns = self.get_clock().now().nanoseconds
            for batch in self._batches(updates):
                self._take(batch, now_ns, now_ns)

        return on_sample

    def _on_mach_raw(self, data: bytes) -> None:
        """The Mach topic's callback (the 1-D contract; on several axes as if received now)."""
        callback = self.axis_callbacks["mach"]
        if len(self.axis_callbacks) == 1:
            callback(data)
        else:
            callback(data, {"received_timestamp": time.time_ns()})

    def _on_input(self, msg: Any) -> None:
        if not self.active or self.serving is None:
            return
        batch = [msg, *self._drain(self.sub_input)]
        axes = self.serving.loaded.grid.parameter_names
        points = []
        for m in batch:
            names, vals = list(m.names), [float(v) for v in m.values]
            # Every axis of the grid once, nothing else; otherwise an invalid input (held).
            if sorted(names) == sorted(axes) and len(set(names)) == len(names) == len(vals):
                points.append(dict(zip(names, vals, strict=True)))
            else:
                points.append(dict.fromkeys(axes, math.nan))
                self.last_error = (f"input names {names} (with {len(vals)} values) do not match the grid's axes "
                                   f"{list(axes)}")
        stamps = [m.header.stamp.sec * _NS + m.header.stamp.nanosec for m in batch]
        for served in self._batches(list(zip(points, stamps, strict=True))):
            self._take([point for point, _ in served], served[-1][1])  # stamped by its newest input

    def _take(self, updates: list[dict[str, float]], stamp_ns: int, now_ns: int | None = None) -> None:
        """Monitor every value of a batch (axis -> value per input), serve the newest point (every
        one in turn without batching); ``now_ns``: the node clock's time, if the caller has just read it."""
        now = self._now() if now_ns is None else now_ns / _NS
        previous = self.monitor.last_time
        for update in updates:
            for axis, v in update.items():
                self.monitor.observe(axis, v, now)
            self.inputs.update(update)
        self.n_inputs += len(updates)
        self._serve(self._point(), stamp_ns, now)
        # Under continuous input the response is computed half an input interval later, when the
        # subscribers have taken this input's model and before the next input arrives.
        gap = 0.01 if previous is None else now - previous
        self._submit_response(now, min(max(0.5 * gap, 0.0005), 0.025))
        # What the tick would do while inputs arrive (the health check was _serve's), after the model's
        # publication: the tick starts again from this input.
        self._heartbeat(now)
        self.tick_timer.reset()

    def _point(self) -> tuple[float, ...]:
        """The latest value of every axis (NaN for an axis without one yet: an invalid point)."""
        assert self.serving is not None
        return tuple(self.inputs.get(n, math.nan) for n in self.serving.loaded.grid.parameter_names)

    def _serve(self, value: tuple[float, ...], stamp_ns: int, now: float) -> None:
        serving = self.serving
        assert serving is not None
        served = serving.server.update(value)
        if served.reason:
            self.last_error = served.reason
            log = self.get_logger()
            if served.status == STATUS_HELD:
                log.warning(served.reason, throttle_duration_sec=1.0)
            else:
                log.info(served.reason, throttle_duration_sec=1.0)
        if served.scheduled is not None:
            self.response_dirty = True
            if self.latest is None or served.scheduled is not self.latest.scheduled:
                self.latest_modes = mode_summary(serving.loaded.grid, served.scheduled)
                self.latest_stamp_ns = stamp_ns
        self.latest = served
        self.flags = input_flags(stale=self.monitor.stale(now), stuck=self.monitor.stuck())
        if self.publish_policy == "on_change" and serving.server.should_publish(served, self.flags):
            self._publish(served, now)
        self._check_health(now)

    def _on_rate(self) -> None:
        # This timer exists only while the policy is rate; a republished model keeps its stamp.
        if self.active and self.latest is not None and self.latest.scheduled is not None:
            self._publish(self.latest, self._now())

    def _publish(self, served: ServedModel, now: float) -> None:
        """Publish one model; a failure holds the last published model and is reported, never raised."""
        serving = self.serving
        sched = served.scheduled
        assert serving is not None and sched is not None
        age = max(0.0, now - self.latest_stamp_ns / _NS)
        try:
            if serving.wire is not None:
                self.pub_model.publish(serving.wire.encode(sched, self.latest_modes, served.status,
                                                           self.latest_stamp_ns, self.flags, age))
            else:
                sec, nsec = divmod(self.latest_stamp_ns, _NS)
                msg = model_to_msg(sched, status=served.status, grid_id=serving.loaded.grid_id,
                                   modes=self.latest_modes, parameter_names=serving.loaded.grid.parameter_names,
                                   input_flags=self.flags, input_age=age)
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
                self.pub_model.publish(msg)
        except Exception as exc:  # a publication failure must never end the node (reported instead)
            self._publish_failed(f"model publication failed: {exc}")
            return
        self.publish_error = ""
        serving.server.mark_published(served, self.flags)

    def _publish_failed(self, reason: str) -> None:
        self.n_publish_failures += 1
        first = self.publish_error != reason
        self.publish_error = self.last_error = reason
        self.get_logger().error(reason + "; holding the last published model", throttle_duration_sec=1.0)
        if first:
            self._publish_diagnostics(self._health(self._now()), "event")

    def _tick(self) -> None:
        if not self.active:
            return
        now = self._now()
        self._check_health(now)
        self._heartbeat(now)
        # While inputs arrive, the input path submits the responses between them.
        last_input = self.monitor.last_time
        if last_input is None or now - last_input >= self.response_period:
            self._submit_response(now, 0.0)

    def _heartbeat(self, now: float) -> None:
        """The periodic diagnostics (1 Hz) and the input-rate sample, when due."""
        if now - self.last_heartbeat >= 1.0:
            self.last_heartbeat = now
            self.rate.sample(now, self.n_inputs)
            self._publish_diagnostics(self._health(now), "periodic")

    def _submit_response(self, now: float, delay: float) -> None:
        """Have the response of the latest model computed in ``delay`` s, if one is due (at most
        ``response_rate_hz``, one at a time, and only for a model that has none yet)."""
        serving, latest, responder = self.serving, self.latest, self.responder
        if not (self.active and self.response_dirty and not self.response_pending
                and now - self.last_response_time >= self.response_period):
            return
        if serving is None or latest is None or latest.scheduled is None or responder is None:
            return
        self.response_dirty = False
        self.response_pending = True
        self.last_response_time = now
        value = self.get_parameter
        responder.submit(_ResponseJob(self.response_epoch, serving, latest.scheduled, self.latest_stamp_ns,
                                      str(value("excitation").value), float(value("response_horizon").value),
                                      float(value("response_dt").value)), delay)

    def _on_response_done(self) -> None:
        """Publish the response the thread finished, unless its epoch has ended (deactivated, swapped)."""
        result = None if self.responder is None else self.responder.take()
        if result is None:
            return
        job, msg, error = result
        if job.epoch != self.response_epoch or not self.active:
            return
        self.response_pending = False
        try:
            if msg is None:
                raise ValueError(error)
            self.pub_resp.publish(msg)
        except Exception as exc:  # as for models: reported, never raised
            self._publish_failed(f"wing-tip response failed: {exc}")

    # --- services ---------------------------------------------------------------------------------
    def _on_get_model(self, request: GetModel.Request, response: GetModel.Response) -> GetModel.Response:
        serving = self.serving
        response.status = STATUS_HELD
        if not self.active or serving is None:
            response.success, response.message = False, "the node is not active"
            return response
        grid = serving.loaded.grid
        axes = list(grid.parameter_names)
        names, values = list(request.parameter_names), [float(v) for v in request.parameters]
        if not names:
            if axes != ["mach"]:
                response.success, response.message = False, f"give the parameters by name: {axes}"
                return response
            names, values = ["mach"], [float(request.mach)]
        if sorted(names) != sorted(axes) or len(set(names)) != len(names) or len(values) != len(names):
            response.success = False
            response.message = (f"parameters {names} with {len(values)} values do not match the grid's axes "
                                f"{axes}: give each axis once")
            return response
        given = dict(zip(names, values, strict=True))
        served = serving.server.evaluate(tuple(given[a] for a in axes))
        response.message = served.reason
        if served.scheduled is None:
            response.success = False
            return response
        try:
            response.model = model_to_msg(served.scheduled, status=served.status, grid_id=serving.loaded.grid_id,
                                          modes=mode_summary(grid, served.scheduled), parameter_names=axes,
                                          stamp=self.get_clock().now().to_msg())
        except ValueError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.success, response.status = True, served.status
        return response

    async def _on_load_grid(self, request: LoadGrid.Request, response: LoadGrid.Response) -> LoadGrid.Response:
        """Load and check the new grid in a worker thread (the executor keeps serving), then swap."""
        response.grid_id = "" if self.serving is None else self.serving.loaded.grid_id
        if not self.active:
            response.success, response.message = False, "the node is not active"
            return response
        path, settings = str(request.path), self._settings()
        done: Future = Future()

        def work() -> None:
            try:
                done.set_result(self._prepare(path, settings))
            except Exception as exc:
                done.set_exception(exc)
            self.wake.trigger()

        threading.Thread(target=work, name="lpv-load-grid", daemon=True).start()
        try:
            new = await done
        except Exception as exc:  # any reason to refuse the file is the answer, never the end of the node
            response.success, response.message = False, str(exc)
            self.get_logger().error(f"load_grid refused {path}: {exc}")
            return response
        if not self.active or self.serving is None:
            response.success, response.message = False, "the node was deactivated during the load"
            return response
        old_axes, new_axes = self.serving.loaded.grid.parameter_names, new.loaded.grid.parameter_names
        if new_axes != old_axes:
            response.success = False
            response.message = (f"{path}: its axes {list(new_axes)} differ from the served grid's {list(old_axes)} "
                                "(the input topics are per axis): reconfigure the node for it instead")
            return response
        self._swap(new)
        response.success, response.grid_id = True, new.loaded.grid_id
        return response

    def _swap(self, new: _Serving) -> None:
        """Serve ``new`` from now on: one reference assignment; the latest input re-served on it."""
        old = self.serving
        assert old is not None
        new.server.set_policy(old.server.out_of_envelope)
        new.server.set_deadband(old.server.deadband)
        self.serving = new
        self.n_swaps += 1
        self.response_epoch += 1  # no response of the old grid is published from now on
        self.response_pending = False
        self.latest, self.latest_modes = None, []
        self.pub_info.publish(grid_info_msg(new.loaded.grid, new.loaded.grid_id))
        self.get_logger().info(f"serving grid {new.loaded.grid_id[:12]} from {new.loaded.path} (swap {self.n_swaps})")
        if self.inputs:
            self._serve(self._point(), self.latest_stamp_ns, self._now())
        self._publish_diagnostics(self._health(self._now()), "grid")

    # --- diagnostics ------------------------------------------------------------------------------
    def _health(self, now: float) -> Health:
        modes = self.latest_modes if self.latest is not None and self.latest.scheduled is not None else None
        return health(self.latest, modes, stale=self.monitor.stale(now), stuck=self.monitor.stuck(),
                      age=self.monitor.age(now))

    def _check_health(self, now: float) -> None:
        """An event diagnostic when the health key changes; a model republished when the input flags do."""
        latest = self.latest
        modes = self.latest_modes if latest is not None and latest.scheduled is not None else None
        key = health_key(latest, modes, stale=self.monitor.stale(now), stuck=self.monitor.stuck())
        if key != self.last_health_key:
            h = self._health(now)
            self.last_health_key = h.key
            self.n_events += 1
            flags = input_flags(stale=h.stale, stuck=h.stuck)
            latest, serving = self.latest, self.serving
            if flags != self.flags and latest is not None and serving is not None:
                self.flags = flags
                if self.publish_policy == "on_change" and serving.server.should_publish(latest, flags):
                    self._publish(latest, now)
            self._publish_diagnostics(h, "event")

    def _on_model_matched(self, _info: Any) -> None:
        if self.active:
            self._publish_diagnostics(self._health(self._now()), "subscribers")

    def _input_events(self, key: str) -> SubscriptionEventCallbacks:
        """The matched-event callback of one input (``key``: its axis, or ``input`` for the stamped input)."""
        self.input_publishers[key] = 0

        def matched(info: Any) -> None:
            self.input_publishers[key] = int(info.current_count)
            if self.active:
                self._publish_diagnostics(self._health(self._now()), "publishers")

        return SubscriptionEventCallbacks(matched=matched)

    def _publish_diagnostics(self, h: Health, trigger: str) -> None:
        """One array, one status per concern (input, model, grid), named ``<node>: <concern>``."""
        serving = self.serving
        if serving is None:
            return
        fqn = self.get_fully_qualified_name()
        now = self._now()
        age = self.monitor.age(now)
        rate = self.rate.rate
        common = [KeyValue(key="trigger", value=trigger), KeyValue(key="event_count", value=str(self.n_events))]
        subscribers = KeyValue(key="model_subscribers", value=str(self.pub_model.get_subscription_count()))
        in_level, in_message = h.input_level, h.input_message
        rate_problem = self.rate.problem()
        if rate_problem and in_level == 0:
            in_level, in_message = 1, rate_problem
        inputs = [*common, KeyValue(key="inputs_received", value=str(self.n_inputs)),
                  KeyValue(key="input_age_s", value="never" if age is None else f"{age:.3f}"),
                  KeyValue(key="input_condition", value=h.condition),
                  KeyValue(key="input_stale", value=str(h.stale).lower()),
                  KeyValue(key="input_stuck", value=str(h.stuck).lower()),
                  KeyValue(key="input_rate_hz", value="unknown" if rate is None else f"{rate:.4g}"),
                  KeyValue(key="expected_input_rate_min_hz", value=f"{self.rate.expected_min:g}"),
                  KeyValue(key="expected_input_rate_max_hz", value=f"{self.rate.expected_max:g}"),
                  KeyValue(key="input_publishers",
                           value=",".join(f"{k}={n}" for k, n in self.input_publishers.items())),
                  subscribers]
        model = [*common, subscribers, KeyValue(key="publish_failures", value=str(self.n_publish_failures)),
                 KeyValue(key="last_error", value=self.last_error)]
        mo_level, mo_message = h.model_level, h.model_message
        if self.publish_error:
            mo_level, mo_message = 2, self.publish_error
        if self.latest is not None and self.latest.scheduled is not None:
            sched, modes = self.latest.scheduled, self.latest_modes
            axes = serving.loaded.grid.parameter_names
            point = ", ".join(f"{n}={v:.6g}" for n, v in zip(axes, sched.point, strict=True))
            model += [KeyValue(key="parameters", value=point)]
            if "mach" in axes:
                model.append(KeyValue(key="mach", value=f"{mach_of(axes, sched.point):.6g}"))
            model += [KeyValue(key="status", value=_STATUS_NAMES[self.latest.status]),
                      KeyValue(key="input_flags", value=str(self.flags)),
                      KeyValue(key="unstable_modes", value=",".join(h.unstable)),
                      KeyValue(key="least_damping_ratio", value=f"{min(m.damping_ratio for m in modes):.6g}")]
        loaded = serving.loaded
        grid = [*common, KeyValue(key="grid_id", value=loaded.grid_id), KeyValue(key="grid_file", value=loaded.path),
                KeyValue(key="axes", value=",".join(loaded.grid.parameter_names)),
                KeyValue(key="envelope", value=_envelope(loaded)),
                KeyValue(key="n_states", value=str(loaded.grid.models[0].n_states)),
                KeyValue(key="grid_swaps", value=str(self.n_swaps))]
        statuses = []
        for concern, level, message, values in (("input", in_level, in_message, inputs),
                                                 ("model", mo_level, mo_message, model),
                                                 ("grid", 0, f"grid {loaded.grid_id[:12]}", grid)):
            st = DiagnosticStatus(name=f"{fqn}: {concern}", hardware_id=self.hardware_id, message=message,
                                  values=values)
            st.level = bytes([level])
            statuses.append(st)
        arr = DiagnosticArray(status=statuses)
        arr.header.stamp = self.get_clock().now().to_msg()
        try:
            self.pub_diag.publish(arr)
        except Exception as exc:  # never ends the node
            self.get_logger().error(f"diagnostics publication failed: {exc}", throttle_duration_sec=1.0)


def _envelope(loaded: LoadedGrid) -> str:
    """The envelope as text: ``mach 0.5..0.88`` (an axis' range, comma-separated per axis)."""
    return ", ".join(f"{n} {lo:g}..{hi:g}" for n, (lo, hi) in zip(loaded.grid.parameter_names, loaded.grid.bounds,
                                                                  strict=True))


def _spin_busy(node: Node) -> None:
    """Serve without ever blocking in the middleware's wait (``spin_mode`` busy).

    At 100 Hz input the cores idle between inputs, and on machines whose cores wake slowly from
    idle (virtual machines, deep C-states) the wake-up and the cold caches cost more than the
    callback: the Mach callback takes about 0.6 ms after 10 ms of idle against 0.06 ms back to
    back (bench/bench_node.py).  Polling keeps the node's core awake, at the price of that core.
    """
    if not rclpy.ok():
        return
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        # (A signal between the check and the next wait set makes spin_once raise RCLError "context
        # is not valid": main() takes that as the normal end, as during set-up.)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.0)
    finally:
        executor.shutdown()


def _start(node: ModelServerNode) -> None:
    """``autostart``: configure and activate, or raise with the reason."""
    node.autostarting = True
    ok = node.trigger_configure() == TransitionCallbackReturn.SUCCESS
    node.autostarting = False
    if not ok:
        raise LpvError(node.error or "configure failed")
    if node.trigger_activate() != TransitionCallbackReturn.SUCCESS:
        raise LpvError(node.error or "activate failed")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``model_server`` console script, ``ros2 run lpv_model_server model_server``).

    Every failure to start (bad arguments or parameter file, bad parameter, bad grid file) is one
    ``ERROR:`` line on stderr and exit code 1.
    """
    node: ModelServerNode | None = None
    code = 0
    started = False
    try:
        _init(argv)
        started = True
        node = ModelServerNode()
        if node.get_parameter("autostart").value:
            _start(node)
        sys.setswitchinterval(_SWITCH_INTERVAL)
        # Everything allocated so far (modules, the grid) lives as long as the process: moved out
        # of the collector's generations, so a full collection never walks it while serving.
        gc.collect()
        gc.freeze()
        if node.get_parameter("spin_mode").value == "busy":
            _spin_busy(node)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (LpvError, OSError) as exc:
        print(f"ERROR: {exc}", file=sys.stderr)
        code = 1
    except ParameterException as exc:
        # A bad parameter given at start (--ros-args -p / a YAML file): rclpy names the parameter.
        print(f"ERROR: bad parameter: {exc}", file=sys.stderr)
        code = 1
    except Exception as exc:
        # SIGINT/SIGTERM shuts the context down under whatever rclpy was creating (set-up, the busy
        # loop's next wait set): RCLError "context is invalid", a normal end.  Before the context
        # exists (rclpy.init failed: bad --ros-args, a missing or broken --params-file) it is a
        # start-up error.
        if not (started and not rclpy.ok()):
            print(f"ERROR: cannot start the node: {_one_line(exc)}", file=sys.stderr)
            code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _init(argv: Sequence[str] | None) -> None:
    """``rclpy.init``, with what rcl prints while it fails (a bad ``--ros-args`` list, a missing or
    broken ``--params-file``) kept out of stderr: the caller prints the one ERROR line."""
    import os
    import tempfile

    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as captured:
        os.dup2(captured.fileno(), 2)
        try:
            rclpy.init(args=list(argv) if argv is not None else None)
        except Exception as exc:
            if type(exc).__name__ == "UnknownROSArgsError":
                raise LpvError(f"unknown --ros-args arguments {exc}") from None
            raise LpvError(f"cannot start the node: {_one_line(exc)}") from None
        else:
            captured.seek(0)
            text = captured.read()
            if text:  # (warnings of a successful init go where they would have gone)
                os.write(saved, text)
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _one_line(exc: BaseException) -> str:
    """An rcl error as one line (rcl appends ", at <file>:<line>" and sometimes a second error)."""
    text = " ".join(str(exc).split())
    return text.split(", at /")[0]


if __name__ == "__main__":
    sys.exit(main())
