"""A real round trip of lpv_msgs types over loopback DDS (Fast DDS), inside this process: a
StateSpaceModel with nested modes published and received, and the GetModel service called.

Every wait is on a DDS event (matched endpoints, an arrived message, a service response) with a
deadline, spinning the executor in between; no sleeps."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
import rclpy
from builtin_interfaces.msg import Time
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from lpv_msgs.msg import ModeInfo, StateSpaceModel
from lpv_msgs.srv import GetModel

TIMEOUT = 20.0  # s; discovery on loopback takes well under a second here
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.VOLATILE)


def spin_until(executor: SingleThreadedExecutor, done: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + TIMEOUT
    while not done():
        left = deadline - time.monotonic()
        if left <= 0:
            raise AssertionError(f"timed out after {TIMEOUT} s waiting for {what}")
        executor.spin_once(timeout_sec=min(left, 0.25))


@pytest.fixture
def executor(ros_context: Any) -> Iterator[SingleThreadedExecutor]:
    ex = SingleThreadedExecutor(context=ros_context)
    try:
        yield ex
    finally:
        ex.shutdown()


def model(k: int) -> StateSpaceModel:
    n, nu, nw, ny = 4, 2, 1, 3
    vals = [float(i) + 0.25 * k for i in range(n * n)]
    return StateSpaceModel(
        header=Header(stamp=Time(sec=100 + k, nanosec=500), frame_id="aircraft"),
        mach=0.6 + 0.01 * k, n_states=n, n_inputs=nu, n_disturbances=nw, n_outputs=ny,
        a=vals, b=[1.0] * (n * nu), e=[-2.5] * (n * nw), c=[0.5] * (ny * n), d=[0.0] * (ny * nu),
        da_dmach=[1e-3] * (n * n), db_dmach=[2e-3] * (n * nu), de_dmach=[3e-3] * (n * nw),
        dc_dmach=[4e-3] * (ny * n), dd_dmach=[5e-3] * (ny * nu),
        state_names=[f"x{i}" for i in range(n)], input_names=["aileron [rad]", "elevator [rad]"],
        disturbance_names=["gust [m/s]"], output_names=["tip_bending [m]", "tip_torsion [rad]", "q [rad/s]"],
        lower_index=2, upper_index=3, weight=0.4,
        modes=[ModeInfo(name="bending_1", aligned_index=0, natural_frequency=12.5, damping_ratio=0.03),
               ModeInfo(name="torsion_1", aligned_index=1, natural_frequency=40.0, damping_ratio=-0.01,
                        unstable=True)],
        grid_id="deadbeef", status=StateSpaceModel.STATUS_OK if k % 2 == 0 else StateSpaceModel.STATUS_HELD)


def test_environment_is_loopback_on_an_own_domain(ros_context: Any, domain_id: int) -> None:
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert rclpy.get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
    assert ros_context.get_domain_id() == domain_id == int(os.environ["ROS_DOMAIN_ID"])


def test_state_space_model_publish_subscribe_round_trip(ros_context: Any, executor: SingleThreadedExecutor) -> None:
    pub_node = rclpy.create_node("lpv_test_publisher", context=ros_context)
    sub_node = rclpy.create_node("lpv_test_subscriber", context=ros_context)
    executor.add_node(pub_node)
    executor.add_node(sub_node)
    matched = {"pub": threading.Event(), "sub": threading.Event()}
    received: list[StateSpaceModel] = []
    try:
        pub = pub_node.create_publisher(
            StateSpaceModel, "lpv/model", QOS,
            event_callbacks=PublisherEventCallbacks(matched=lambda info: info.current_count and matched["pub"].set()))
        sub_node.create_subscription(
            StateSpaceModel, "lpv/model", received.append, QOS,
            event_callbacks=SubscriptionEventCallbacks(
                matched=lambda info: info.current_count and matched["sub"].set()))
        spin_until(executor, lambda: matched["pub"].is_set() and matched["sub"].is_set(), "matched endpoints")
        assert pub.get_subscription_count() == 1

        sent = [model(k) for k in range(5)]
        for msg in sent:
            pub.publish(msg)
        spin_until(executor, lambda: len(received) >= len(sent), f"{len(sent)} messages")
        assert received == sent  # reliable, keep-last 10: all of them, in order, field for field
        assert received[1].status == StateSpaceModel.STATUS_HELD
        assert [m.name for m in received[0].modes] == ["bending_1", "torsion_1"]
        assert received[0].modes[1].unstable
    finally:
        executor.remove_node(pub_node)
        executor.remove_node(sub_node)
        pub_node.destroy_node()
        sub_node.destroy_node()


def test_get_model_service_round_trip(ros_context: Any, executor: SingleThreadedExecutor) -> None:
    node = rclpy.create_node("lpv_test_service", context=ros_context)
    executor.add_node(node)

    def serve(request: GetModel.Request, response: GetModel.Response) -> GetModel.Response:
        response.success = 0.0 <= request.mach <= 1.0
        response.message = "" if response.success else f"Mach {request.mach} is not a valid Mach number"
        if response.success:
            response.model = model(0)
            response.model.mach = request.mach
        return response

    try:
        node.create_service(GetModel, "lpv/get_model", serve)
        client = node.create_client(GetModel, "lpv/get_model")
        spin_until(executor, client.service_is_ready, "the service")
        for mach, ok in ((0.72, True), (-1.0, False)):
            future = client.call_async(GetModel.Request(mach=mach))
            spin_until(executor, future.done, "the response")
            response = future.result()
            assert response is not None and response.success is ok
            if ok:
                assert response.model.mach == mach and response.model.modes == model(0).modes
            else:
                assert "not a valid" in response.message
    finally:
        executor.remove_node(node)
        node.destroy_node()
