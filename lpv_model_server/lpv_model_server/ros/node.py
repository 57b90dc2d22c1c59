"""The model-server node: Mach in, interpolated reduced-order model, wing-tip responses and diagnostics out.

A thin shell over :class:`lpv_model_server.serving.ModelServer`: ``__init__``
declares parameters and wires publishers, subscriptions, timers and the
service; every decision is the library's.
"""

from __future__ import annotations

import gc
import math
import struct
import sys
import time
from collections.abc import Sequence
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64

from lpv_msgs.srv import GetModel

from ..errors import LpvError
from ..io import grid_id as compute_grid_id
from ..io import load_grid
from ..serving import (
    STATUS_HELD,
    Health,
    InputMonitor,
    ModelServer,
    ModeSummary,
    ServedModel,
    health,
    mode_summary,
    tip_response,
)
from .convert import grid_info_msg, model_to_msg, response_to_msg
from .wire import ModelSerializer

__all__ = ["ModelServerNode", "main"]

_CHOICES = {"publish_policy": ("on_change", "rate"), "out_of_envelope": ("clamp", "hold"),
            "excitation": ("gust", "impulse", "step"), "spin_mode": ("wait", "busy")}


def _desc(text: str, *, lo: float | None = None, hi: float | None = None, integer: bool = False,
          read_only: bool = False) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None and hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


class ModelServerNode(Node):
    """ROS 2 node serving the LPV grid (see the package README for topics and parameters)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("lpv_model_server", **kwargs)
        p = self.declare_parameter
        p("grid_file", "", _desc("reduced grid file (.npz) written by lpv-grid build", read_only=True))
        p("mach_topic", "mach", _desc("std_msgs/Float64 topic with the air-data Mach number", read_only=True))
        p("publish_policy", "on_change", _desc("on_change (with deadband) or rate (rate_hz)"))
        p("deadband", 0.0005, _desc("Mach change that triggers an on_change publication", lo=0.0, hi=0.1))
        p("rate_hz", 50.0, _desc("publication rate of the rate policy (Hz)", lo=0.1, hi=1000.0, read_only=True))
        p("out_of_envelope", "clamp", _desc("clamp (status CLAMPED) or hold (status HELD)"))
        p("excitation", "gust", _desc("wing-tip response excitation: gust (1-cosine), impulse or step"))
        p("response_horizon", 2.0, _desc("response horizon (s)", lo=0.01, hi=60.0))
        p("response_dt", 0.01, _desc("response time step (s)", lo=1e-4, hi=1.0))
        p("response_rate_hz", 5.0, _desc("wing-tip response publication rate (Hz)", lo=0.1, hi=100.0,
                                         read_only=True))
        p("staleness_timeout", 0.5, _desc("input age after which diagnostics report stale data (s)", lo=0.0,
                                          hi=3600.0))
        p("stuck_timeout", 1.0, _desc("time over which an exactly repeated Mach value means a stuck source (s); "
                                      "0 disables", lo=0.0, hi=3600.0))
        p("qos_depth", 10, _desc("keep-last depth of the topics", lo=1, hi=1000, integer=True, read_only=True))
        p("spin_mode", "wait", _desc("wait: block until work arrives (no CPU when idle); busy: poll without "
                                     "blocking, a whole core for the lowest latency (cores that idle deeply "
                                     "wake slowly)", read_only=True))
        # Values given at start (-p, a YAML file) pass through the same checks as live changes.
        initial = self._validate([self.get_parameter(name) for name in (*_CHOICES, "response_horizon")])
        if not initial.successful:
            raise LpvError(f"bad parameter: {initial.reason}")
        self.add_on_set_parameters_callback(self._validate)

        path = self.get_parameter("grid_file").value
        if not path:
            raise LpvError("parameter grid_file is empty: give the grid file written by lpv-grid build")
        self.grid = load_grid(path)
        self.grid_id = compute_grid_id(self.grid)
        self.server = ModelServer(self.grid, out_of_envelope=self.get_parameter("out_of_envelope").value,
                                  deadband=self.get_parameter("deadband").value)
        depth = int(self.get_parameter("qos_depth").value)
        qos = QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        from lpv_msgs.msg import GridInfo, StateSpaceModel, WingTipResponse

        # A subscriber joining or leaving lpv/model gets a diagnostic at once ("subscribers"): on a
        # volatile topic, models published before a subscriber's reader is matched never reach it.
        self.pub_model = self.create_publisher(StateSpaceModel, "lpv/model", qos,
                                               event_callbacks=PublisherEventCallbacks(matched=self._on_model_matched))
        self.pub_resp = self.create_publisher(WingTipResponse, "lpv/wing_tip_response", qos)
        self.pub_info = self.create_publisher(GridInfo, "lpv/grid_info", latched)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", qos)
        self.wire = self._model_serializer(StateSpaceModel)
        self.stations = self._stations()
        # Raw: the callback reads the one float64 of the CDR (after the 4-byte encapsulation
        # header) instead of having a Float64 object built for it.
        self.create_subscription(Float64, self.get_parameter("mach_topic").value, self._on_mach_raw, qos, raw=True)
        self.create_service(GetModel, "lpv/get_model", self._on_get_model)
        self.pub_info.publish(grid_info_msg(self.grid, self.grid_id))
        self.latest: ServedModel | None = None
        self.monitor = InputMonitor(staleness_timeout=float(self.get_parameter("staleness_timeout").value),
                                    stuck_timeout=float(self.get_parameter("stuck_timeout").value))
        self.latest_modes: list[ModeSummary] = []
        self.last_health_key: tuple[Any, ...] | None = None
        self.n_events = 0
        self.last_error = ""
        self.n_inputs = 0
        self.response_dirty = False
        # Responses (about 1 ms each) are computed right after an input has been served, when the
        # next input is furthest away, so they do not delay a model; the tick covers a quiet input.
        self.response_period = 1.0 / float(self.get_parameter("response_rate_hz").value)
        self.last_response_time = -math.inf
        self.last_heartbeat = -math.inf
        # Few timers: the executor rebuilds its wait set on every spin, at a cost per entity. One
        # 20 Hz tick does the health check (staleness: the event diagnostic comes within 50 ms of
        # the timeout), the 1 Hz heartbeat and the quiet-input responses; the rate timer exists only
        # while the policy is rate.
        self.rate_timer: Any = None
        self.publish_policy = str(self.get_parameter("publish_policy").value)
        self._set_rate_timer(self.publish_policy == "rate")
        self.create_timer(0.05, self._tick)
        # The responses under continuous input: a one-shot timer started after an input, so that the
        # response (about 1 ms of CPU, several on a cold core) runs half an input interval later,
        # when the subscribers have taken that input's model and before the next input arrives.
        # Computed right after the publication, it competed with them for the CPU and set the
        # latency tail (p99) of one model in twenty at 100 Hz.
        self.response_timer = self.create_timer(0.005, self._on_response_timer, autostart=False)
        self.response_scheduled = False
        lo, hi = self.grid.envelope
        self.get_logger().info(f"serving grid {self.grid_id[:12]} from {path}: Mach {lo:g}..{hi:g}, "
                               f"{self.grid.models[0].n_states} states")

    # --- parameters -------------------------------------------------------------------------------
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
        for prm in params:
            if hasattr(self, "server"):
                if prm.name == "out_of_envelope":
                    self.server.set_policy(prm.value)
                elif prm.name == "deadband":
                    self.server.set_deadband(float(prm.value))
                elif prm.name == "staleness_timeout":
                    self.monitor.staleness_timeout = float(prm.value)
                elif prm.name == "stuck_timeout":
                    self.monitor.stuck_timeout = float(prm.value)
                elif prm.name == "publish_policy":
                    self.publish_policy = str(prm.value)
                    self._set_rate_timer(prm.value == "rate")
        return SetParametersResult(successful=True)

    def _set_rate_timer(self, on: bool) -> None:
        if on and self.rate_timer is None:
            self.rate_timer = self.create_timer(1.0 / float(self.get_parameter("rate_hz").value), self._on_rate)
        elif not on and self.rate_timer is not None:
            self.destroy_timer(self.rate_timer)
            self.rate_timer = None

    def _stations(self) -> dict[str, float]:
        """Station positions (m from the root) recorded in the grid file by lpv-grid build, if any."""
        raw = self.grid.provenance.get("station_positions", {})
        ok = isinstance(raw, dict) and all(isinstance(k, str) and isinstance(v, (int, float)) and
                                           not isinstance(v, bool) and math.isfinite(v) and v >= 0
                                           for k, v in raw.items())
        if not ok:
            self.get_logger().warning(f"ignoring the grid's station_positions {raw!r}: expected a mapping of "
                                      "station names to positions >= 0 (m)")
            return {}
        return {str(k): float(v) for k, v in raw.items()}

    def _model_serializer(self, msg_type: Any) -> ModelSerializer | None:
        """The pre-serialised model path, if rclpy reads its bytes back to model_to_msg's messages."""
        try:
            wire = ModelSerializer(self.grid, self.grid_id)
            lo, hi = self.grid.envelope
            for mach, status in ((lo, 0), (0.5 * (lo + hi), 1), (hi, 2)):
                sched = self.grid.evaluate(mach)
                modes = mode_summary(self.grid, sched)
                stamp = self.get_clock().now()
                want = model_to_msg(sched, status=status, grid_id=self.grid_id, modes=modes, stamp=stamp.to_msg())
                got = deserialize_message(wire.encode(sched, modes, status, stamp.nanoseconds), msg_type)
                if got != want:
                    raise ValueError(f"rclpy reads the bytes at Mach {mach:g} back to a different message")
        except ValueError as exc:
            self.get_logger().warning(f"pre-serialised model messages disabled ({exc}); building messages instead")
            return None
        return wire

    # --- input ------------------------------------------------------------------------------------
    def _on_mach_raw(self, data: bytes) -> None:
        # Encapsulation byte 1: 1 = little-endian CDR, 0 = big-endian.  A short sample (not a
        # Float64) counts as an invalid value: the last model is held, as for NaN.
        if len(data) < 12:
            self._serve(math.nan)
            return
        self._serve(struct.unpack_from("<d" if data[1] & 1 else ">d", data, 4)[0])

    def _on_mach(self, msg: Float64) -> None:
        self._serve(float(msg.data))

    def _serve(self, value: float) -> None:
        now = time.monotonic()
        self.n_inputs += 1
        served = self.server.update(value)
        previous = self.monitor.last_time
        self.monitor.observe(value, now)
        if served.reason:
            self.last_error = served.reason
            log = self.get_logger()
            if served.status == STATUS_HELD:
                log.warning(served.reason, throttle_duration_sec=1.0)
            else:
                log.info(served.reason, throttle_duration_sec=1.0)
        if served.scheduled is not None:
            self.response_dirty = True
        if served.scheduled is not None and (self.latest is None or served.scheduled is not self.latest.scheduled):
            self.latest_modes = mode_summary(self.grid, served.scheduled)
        self.latest = served
        if served.scheduled is not None and self.publish_policy == "on_change" and self.server.should_publish(served):
            self._publish(served)
        self._check_health(now)
        due = now - self.last_response_time >= self.response_period
        if self.response_dirty and due and not self.response_scheduled:
            gap = 0.01 if previous is None else now - previous
            self.response_timer.timer_period_ns = int(1e9 * min(max(0.5 * gap, 0.0005), 0.025))
            self.response_timer.reset()
            self.response_scheduled = True

    def _on_response_timer(self) -> None:
        self.response_timer.cancel()
        self.response_scheduled = False
        self._publish_response(time.monotonic())

    def _on_rate(self) -> None:
        # This timer exists only while the policy is rate (_set_rate_timer).
        if self.latest is not None and self.latest.scheduled is not None:
            self._publish(self.latest)

    def _publish(self, served: ServedModel) -> None:
        sched = served.scheduled
        assert sched is not None
        stamp = self.get_clock().now()
        if self.wire is not None:
            self.pub_model.publish(self.wire.encode(sched, self.latest_modes, served.status, stamp.nanoseconds))
        else:
            self.pub_model.publish(model_to_msg(sched, status=served.status, grid_id=self.grid_id,
                                                modes=self.latest_modes, stamp=stamp.to_msg()))
        self.server.mark_published(served)

    def _tick(self) -> None:
        now = time.monotonic()
        self._check_health(now)
        if now - self.last_heartbeat >= 1.0:
            self.last_heartbeat = now
            self._publish_diagnostics(self._health(now), "periodic")
        # While inputs arrive, the input callback publishes the responses between them.
        last_input = self.monitor.last_time
        quiet = last_input is None or now - last_input >= self.response_period
        if quiet and now - self.last_response_time >= self.response_period:
            self._publish_response(now)

    def _publish_response(self, now: float) -> None:
        if self.latest is None or self.latest.scheduled is None or not self.response_dirty:
            return
        self.response_dirty = False
        self.last_response_time = now
        exc = self.get_parameter("excitation").value
        dt = float(self.get_parameter("response_dt").value)
        resp = tip_response(self.latest.scheduled, excitation=exc, dt=dt,
                            horizon=float(self.get_parameter("response_horizon").value))
        self.pub_resp.publish(response_to_msg(resp, mach=self.latest.scheduled.parameter, excitation=exc, dt=dt,
                                              stamp=self.get_clock().now().to_msg(), stations=self.stations))

    def _on_get_model(self, request: GetModel.Request, response: GetModel.Response) -> GetModel.Response:
        mach = float(request.mach)
        if not math.isfinite(mach):
            response.success, response.message = False, f"invalid Mach {mach!r}"
            return response
        try:
            sched = self.grid.evaluate(mach, out_of_envelope="error")
        except LpvError as exc:
            response.success, response.message = False, str(exc)
            return response
        response.model = model_to_msg(sched, status=0, grid_id=self.grid_id, modes=mode_summary(self.grid, sched),
                                      stamp=self.get_clock().now().to_msg())
        response.success, response.message = True, ""
        return response

    # --- diagnostics ------------------------------------------------------------------------------
    def _health(self, now: float) -> Health:
        modes = self.latest_modes if self.latest is not None and self.latest.scheduled is not None else None
        return health(self.latest, modes, stale=self.monitor.stale(now), stuck=self.monitor.stuck(),
                      age=self.monitor.age(now))

    def _check_health(self, now: float) -> None:
        """Publish an event diagnostic when the health key (condition, stale, stuck, unstable modes) changes."""
        h = self._health(now)
        if h.key != self.last_health_key:
            self.last_health_key = h.key
            self.n_events += 1
            self._publish_diagnostics(h, "event")

    def _on_model_matched(self, _info: Any) -> None:
        self._publish_diagnostics(self._health(time.monotonic()), "subscribers")

    def _publish_diagnostics(self, h: Health, trigger: str) -> None:
        st = DiagnosticStatus(name="lpv_model_server: model", hardware_id=self.grid_id[:12])
        lo, hi = self.grid.envelope
        age = self.monitor.age(time.monotonic())
        kv = [KeyValue(key="trigger", value=trigger), KeyValue(key="event_count", value=str(self.n_events)),
              KeyValue(key="grid_id", value=self.grid_id), KeyValue(key="envelope", value=f"{lo:g}..{hi:g}"),
              KeyValue(key="inputs_received", value=str(self.n_inputs)),
              KeyValue(key="input_age_s", value="never" if age is None else f"{age:.3f}"),
              KeyValue(key="input_condition", value=h.condition),
              KeyValue(key="input_stale", value=str(h.stale).lower()),
              KeyValue(key="input_stuck", value=str(h.stuck).lower())]
        if self.latest is not None and self.latest.scheduled is not None:
            sched, modes = self.latest.scheduled, self.latest_modes
            kv += [KeyValue(key="mach", value=f"{sched.parameter:.6g}"),
                   KeyValue(key="status", value=("OK", "CLAMPED", "HELD")[self.latest.status]),
                   KeyValue(key="unstable_modes", value=",".join(h.unstable)),
                   KeyValue(key="least_damping_ratio", value=f"{min(m.damping_ratio for m in modes):.6g}")]
        kv.append(KeyValue(key="model_subscribers", value=str(self.pub_model.get_subscription_count())))
        kv.append(KeyValue(key="last_error", value=self.last_error))
        st.level = bytes([h.level])
        st.message, st.values = h.message, kv
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (``model_server`` console script, ``ros2 run lpv_model_server model_server``)."""
    rclpy.init(args=list(argv) if argv is not None else None)
    node: ModelServerNode | None = None
    code = 0
    try:
        node = ModelServerNode()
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
    except Exception:
        # SIGINT/SIGTERM shuts the context down under whatever rclpy was creating (set-up, the busy
        # loop's next wait set): RCLError "context is invalid", a normal end.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
