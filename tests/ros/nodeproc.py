"""Helpers of the tests that run the model-server node as a separate process on real DDS.

:func:`start_node` starts ``python -m lpv_model_server.ros.node`` in the test's ROS domain;
:class:`NodeClient` is the test's side of it (Mach publisher, model and diagnostics subscriptions,
GetModel and SetParameters clients) with every wait on an event (matched endpoints, an arrived
message, a service response) under a deadline, spinning the executor in between; no sleeps.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv
from independent import checked_build
from synthetic import make_smooth_set

from lpv_model_server.io import save_grid
from lpv_model_server.pipeline import build_grid
from lpv_model_server.ros.convert import msg_partials, msg_to_model
from lpv_msgs.msg import StateSpaceModel, WingTipResponse
from lpv_msgs.srv import GetModel

TIMEOUT = 30.0
NODE_NAME = "lpv_model_server"
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE)


def write_grid(path: Path) -> Path:
    """The small synthetic grid of the node tests (Mach 0.5 ... 0.88, 3 modes)."""
    ms, _ = make_smooth_set(p=10, m=5, unstable_mode=True)
    save_grid(checked_build(ms, delta=0.5, n_modes=3).grid, path)
    return path


def write_grid_2d(path: Path) -> Path:
    """A Mach x altitude grid (synthetic modal set of tests/nd_sets.py on Mach 0.5 ... 0.85 at 8 points x
    altitude 0 ... 10000 m at 5), reduced at delta 0.01 (6 x 4 retained points)."""
    from nd_sets import modal_set

    ms = modal_set({"mach": np.linspace(0.5, 0.85, 8), "altitude": [0.0, 2500.0, 5000.0, 7500.0, 10000.0]})
    save_grid(build_grid(ms, delta=0.01, n_modes=3).grid, path)
    return path


def assert_is_evaluation(msg: StateSpaceModel, ref: Any) -> None:
    """A model message equals ``LpvGrid.evaluate`` on any grid to 1e-12: matrices, the slopes with
    respect to every axis, the point and its cell."""
    model, _ = msg_to_model(msg)
    assert tuple(msg.parameters) == ref.point and tuple(msg.requested_parameters) == ref.requested_point
    for k in ("a", "b", "c", "d", "e"):
        np.testing.assert_allclose(getattr(model, k), getattr(ref.model, k), rtol=0, atol=1e-12, err_msg=k)
    partials = msg_partials(msg)
    assert list(partials) == list(ref.partials)
    for axis, want in ref.partials.items():
        for k in ("a", "b", "c", "d", "e"):
            np.testing.assert_allclose(partials[axis][k], want[k], rtol=0, atol=1e-12, err_msg=f"d{k}/d{axis}")
    assert [(lo, hi) for lo, hi in zip(msg.lower_indices, msg.upper_indices, strict=True)] == list(ref.cells)
    np.testing.assert_allclose(msg.weights, ref.weights, rtol=0, atol=1e-15)


def launcher(grid_file: Path, domain_id: int, context: Any) -> Iterator[Callable[..., NodeClient]]:
    """The body of the tests' ``launch`` fixtures: ``launch(*params, grid=..., ready=True)`` starts the
    node with ``-p`` parameters and returns its client (ready: endpoints matched); afterwards every
    node started must exit cleanly on SIGINT."""
    started: list[NodeClient] = []

    def _launch(*params: str, grid: Path = grid_file, ready: bool = True) -> NodeClient:
        client = NodeClient(context, start_node(grid, domain_id, *params))
        started.append(client)
        if ready:
            client.wait_ready()
        return client

    yield _launch
    for client in started:
        client.node.destroy_node()
        code, err = stop_node(client.proc)
        assert code == 0 and "Traceback" not in err, err


def start_node(grid: Path, domain_id: int, *params: str, ros_args: Sequence[str] = ()) -> subprocess.Popen[str]:
    """The node on ``grid`` with ``-p`` for each of ``params`` ("name:=value"), after ``ros_args``."""
    args = [str(rosenv.VENV_PYTHON), "-m", "lpv_model_server.ros.node", "--ros-args", *ros_args,
            "-p", f"grid_file:={grid}"]
    for prm in params:
        args += ["-p", prm]
    return subprocess.Popen(args, env=rosenv.ros_env(ROS_DOMAIN_ID=str(domain_id)), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def stop_node(proc: subprocess.Popen[str]) -> tuple[int, str]:
    """SIGINT (if still running), wait; the exit code and what the node wrote to stderr."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=TIMEOUT)
    return proc.returncode, err


def stamp_s(msg: Any) -> float:
    """The header stamp of a message, seconds."""
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def diagnostic_values(arr: DiagnosticArray) -> dict[str, str]:
    """The key-value pairs of every status of one diagnostics message (input, model, grid) in one dict."""
    return {kv.key: kv.value for st in arr.status for kv in st.values}


def model_subscribers(diagnostics: Sequence[DiagnosticArray]) -> int:
    """The node's count of lpv/model subscribers in the latest of its diagnostics (-1 before any).

    A test's own counts only say that the test has matched the node's endpoints; the node's model
    publisher may not yet have matched the test's subscription, and a model published then is lost
    (the topic is volatile).  The node sends a diagnostic on each match, with this count.
    """
    return int(_latest_value(diagnostics, "model_subscribers") or -1)


def input_publishers(diagnostics: Sequence[DiagnosticArray], axis: str = "mach") -> int:
    """The node's count of publishers matched on its ``axis`` input in the latest of its diagnostics
    (-1 before any): the node's side of the match, after which a sample the test sends is taken
    (before it, a sample that reached the node's reader is dropped or, reliable, comes late)."""
    value = _latest_value(diagnostics, "input_publishers")
    counts = dict(item.split("=") for item in value.split(",")) if value else {}
    return int(counts.get(axis, -1))


def _latest_value(diagnostics: Sequence[DiagnosticArray], key: str) -> str | None:
    for arr in reversed(diagnostics):
        for st in arr.status:
            for kv in st.values:
                if kv.key == key:
                    return str(kv.value)
    return None


class NodeClient:
    """The test's node: talks to the model-server node of one test."""

    def __init__(self, context: Any, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.node = rclpy.create_node("lpv_test_policies", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.models: list[StateSpaceModel] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.responses: list[WingTipResponse] = []
        self.pub = self.node.create_publisher(Float64, "mach", QOS)
        self.sub = self.node.create_subscription(StateSpaceModel, "lpv/model", self.models.append, QOS)
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.diagnostics.append, QOS)
        self.node.create_subscription(WingTipResponse, "lpv/wing_tip_response", self.responses.append, QOS)
        self.get_model_srv = self.node.create_client(GetModel, "lpv/get_model")
        self.set_params_srv = self.node.create_client(SetParameters, f"/{NODE_NAME}/set_parameters")
        self.get_params_srv = self.node.create_client(GetParameters, f"/{NODE_NAME}/get_parameters")

    def wait_for(self, cond: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
        """Spin until ``cond()``; fail after ``timeout`` seconds, or as soon as the node process has exited."""
        deadline = time.monotonic() + timeout
        while not cond():
            if self.proc.poll() is not None:
                raise AssertionError(f"the node exited (code {self.proc.returncode}) while waiting for {what}: "
                                     f"{self.proc.stderr.read() if self.proc.stderr else ''}")
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def wait_ready(self) -> None:
        """Until the Mach and model topics are matched on both sides (see :func:`model_subscribers`
        and :func:`input_publishers`) and the services are up."""
        self.wait_for(lambda: self.pub.get_subscription_count() > 0 and self.sub.get_publisher_count() > 0
                      and self.get_model_srv.service_is_ready() and self.set_params_srv.service_is_ready()
                      and self.get_params_srv.service_is_ready() and model_subscribers(self.diagnostics) >= 1
                      and input_publishers(self.diagnostics) >= 1, "the node's endpoints")

    def publish(self, mach: float) -> None:
        self.pub.publish(Float64(data=float(mach)))

    def send(self, mach: float) -> StateSpaceModel:
        """Publish one Mach value and return the next model that arrives."""
        n = len(self.models)
        self.publish(mach)
        self.wait_for(lambda: len(self.models) > n, f"a model after Mach {mach}")
        return self.models[n]

    def call(self, client: Any, request: Any, what: str, timeout: float = TIMEOUT) -> Any:
        future = client.call_async(request)
        self.wait_for(future.done, what, timeout)
        return future.result()

    def get_model(self, mach: float, timeout: float = TIMEOUT) -> GetModel.Response:
        return self.call(self.get_model_srv, GetModel.Request(mach=float(mach)), f"GetModel({mach})", timeout)

    def set_parameters(self, *params: Parameter) -> Sequence[SetParametersResult]:
        """SetParameters on the node: one result per parameter."""
        req = SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
        return list(self.call(self.set_params_srv, req, "the SetParameters response").results)

    def get_parameter(self, name: str) -> Any:
        res = self.call(self.get_params_srv, GetParameters.Request(names=[name]), "the GetParameters response")
        return Parameter.from_parameter_msg(ParameterMsg(name=name, value=res.values[0])).value


def assert_is_interpolation(msg: StateSpaceModel, ref: Any) -> None:
    """The matrices and slopes of a model message equal a ScheduledModel (``LpvGrid.evaluate``) to 1e-12."""
    model, slopes = msg_to_model(msg)
    assert msg.mach == ref.parameter
    for k in ("a", "b", "c", "d", "e"):
        np.testing.assert_allclose(getattr(model, k), getattr(ref.model, k), rtol=0, atol=1e-12, err_msg=k)
        np.testing.assert_allclose(slopes[k], ref.slopes[k], rtol=0, atol=1e-12, err_msg=f"d{k}_dmach")
