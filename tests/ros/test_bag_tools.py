"""``lpv-bag`` play / record / info / reindex as subprocesses, against real rclpy endpoints in the test.

Loopback DDS on this process's own ROS domain.  Every wait is on an event (a stderr line of the
tool, a matched endpoint, an arrived message, an acknowledgement, process exit) with a deadline.
"""

from __future__ import annotations

import itertools
import json
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv
from bagmsgs import FLOAT64, SSM, cdr, f64, ssm
from bagproc import TIMEOUT, BagProcess, run

from lpv_model_server.cli.bag import main
from lpv_model_server.ros.bagio import BagWriter, TopicQos, bag_info, read_messages
from lpv_msgs.msg import GridInfo, ModeInfo, StateSpaceModel

T0 = 1_780_315_200_000_000_000  # 2026-06-01T12:00:00Z, ns
RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Endpoints:
    """A node of the test with an executor; raw subscriptions collect (arrival time, bytes).

    The arrival time is the sample's reception by the DDS reader (MessageInfo
    ``received_timestamp``, system clock, in s), not the callback's start: a test process that is
    slow to spin (a loaded machine) then does not bunch the arrivals it measures.
    """

    def __init__(self, context: Any) -> None:
        self.node = rclpy.create_node("lpv_bag_test", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.received: dict[str, list[tuple[float, bytes]]] = {}

    def subscribe(self, msg_type: Any, topic: str, qos: QoSProfile = RELIABLE) -> Any:
        got = self.received.setdefault(topic, [])
        def on_data(data: bytes, info: dict[str, int]) -> None:
            got.append((info["received_timestamp"] * 1e-9, data))

        return self.node.create_subscription(msg_type, topic, on_data, qos, raw=True)

    def spin_until(self, done: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out after {timeout} s waiting for {what}")
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def endpoints(ros_context: Any) -> Iterator[Endpoints]:
    ep = Endpoints(ros_context)
    try:
        yield ep
    finally:
        ep.close()


def model(k: int) -> StateSpaceModel:
    return StateSpaceModel(mach=0.6 + 0.01 * k, n_states=2, n_inputs=1, n_disturbances=1, n_outputs=1,
                           a=[1.0, 2.0, 3.0, 4.0 + k], b=[1.0, 0.0], e=[0.5, 0.5], c=[1.0, 1.0], d=[0.0],
                           state_names=["x0", "x1"], modes=[ModeInfo(name="bending_1", natural_frequency=12.5)],
                           grid_id="cafe", status=k % 3)


def write_bag(path: Path, mach_stamps_s: list[float], model_stamps_s: list[float]) -> dict[str, list[bytes]]:
    """/mach (reliable, volatile, keep-last 10) and /lpv/model (reliable, transient-local, keep-last 1)."""
    data: dict[str, list[bytes]] = {"/mach": [], "/lpv/model": []}
    with BagWriter(path) as bag:
        bag.add_topic("mach", "std_msgs/msg/Float64", TopicQos())
        bag.add_topic("lpv/model", "lpv_msgs/msg/StateSpaceModel", TopicQos(durability="transient_local", depth=1))
        for k, s in enumerate(mach_stamps_s):
            raw = cdr(f64(0.5 + 0.01 * k), FLOAT64)
            bag.write("mach", T0 + round(s * 1e9), raw)
            data["/mach"].append(raw)
        for k, s in enumerate(model_stamps_s):
            raw = cdr(ssm(k), SSM)
            bag.write("lpv/model", T0 + round(s * 1e9), raw)
            data["/lpv/model"].append(raw)
    return data


def padded(data: list[bytes]) -> list[bytes]:
    """What a subscriber receives of published CDR bytes: RTPS pads a serialized payload to 4 bytes."""
    return [d + b"\0" * (-len(d) % 4) for d in data]


def assert_clean_exit(proc: BagProcess, code: int = 0) -> None:
    assert proc.finish() == code, proc.lines
    assert not any("Traceback" in line for line in proc.lines), proc.lines


# -------------------------------------------------------------------------------------------- play

MACH_STAMPS = [0.05 * k for k in range(10)] + [1.5 + 0.05 * k for k in range(5)]  # a 1.05 s gap after 0.45 s


def test_play_delivers_every_message_in_order_with_the_bag_timing_and_qos(
        tmp_path: Path, domain_id: int, endpoints: Endpoints) -> None:
    bag = tmp_path / "flight"
    sent = write_bag(bag, MACH_STAMPS, [0.1, 0.6, 1.6])
    endpoints.subscribe(Float64, "/mach")
    endpoints.subscribe(StateSpaceModel, "/lpv/model")
    proc = BagProcess(domain_id, "play", str(bag), "--rate", "2", "--wait-for-subscribers", "1", "--quiet")
    try:
        qos: dict[str, Any] = {}

        def collect() -> bool:
            for topic in ("/mach", "/lpv/model"):
                if topic not in qos:
                    infos = endpoints.node.get_publishers_info_by_topic(topic)
                    if infos:
                        qos[topic] = infos[0].qos_profile
            return all(len(endpoints.received[t]) == len(sent[t]) for t in sent)

        endpoints.spin_until(collect, "every message of the bag")
        assert_clean_exit(proc)
    finally:
        proc.stop()
    for topic in sent:  # every message, in order, byte for byte
        assert [data for _, data in endpoints.received[topic]] == padded(sent[topic])
    # Published with the QoS recorded in the bag.
    assert (qos["/mach"].reliability, qos["/mach"].durability) == (ReliabilityPolicy.RELIABLE,
                                                                   DurabilityPolicy.VOLATILE)
    assert qos["/lpv/model"].durability == DurabilityPolicy.TRANSIENT_LOCAL
    # Timing: bag intervals / rate (generous bounds: loopback delivery adds milliseconds).
    arrival = [t for t, _ in endpoints.received["/mach"]]
    gaps = [b - a for a, b in itertools.pairwise(arrival)]
    assert 0.35 < gaps[9] < 1.2  # the 1.05 s gap at rate 2: 0.525 s
    small = sorted(gaps[:9] + gaps[10:])
    assert 0.005 < small[len(small) // 2] < 0.1  # 50 ms at rate 2: 25 ms
    assert 0.6 < arrival[-1] - arrival[0] < 2.5  # 1.7 s of bag time at rate 2: 0.85 s


def test_play_start_offset_and_topic_selection(tmp_path: Path, domain_id: int, endpoints: Endpoints) -> None:
    bag = tmp_path / "flight"
    sent = write_bag(bag, MACH_STAMPS, [0.1, 0.6, 1.6])
    endpoints.subscribe(Float64, "/mach")
    endpoints.subscribe(StateSpaceModel, "/lpv/model")
    proc = BagProcess(domain_id, "play", str(bag), "--topics", "mach", "--start-offset", "0.3", "--rate", "5",
                      "--wait-for-subscribers", "1", "--quiet")
    try:
        endpoints.spin_until(lambda: proc.proc.poll() is not None, "the end of the playback")
        assert_clean_exit(proc)
        endpoints.spin_until(lambda: len(endpoints.received["/mach"]) == 9, "the messages after the offset")
    finally:
        proc.stop()
    assert [d for _, d in endpoints.received["/mach"]] == padded(sent["/mach"][6:])  # t >= 0.3 s
    assert endpoints.received["/lpv/model"] == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_play_loop_runs_until_a_signal_stops_it_cleanly(
        tmp_path: Path, domain_id: int, endpoints: Endpoints, sig: signal.Signals) -> None:
    bag = tmp_path / "short"
    sent = write_bag(bag, [0.0, 0.01, 0.02], [])
    endpoints.subscribe(Float64, "/mach")
    proc = BagProcess(domain_id, "play", str(bag), "--topics", "/mach", "--loop", "--rate", "2",
                      "--wait-for-subscribers", "1")
    try:
        endpoints.spin_until(lambda: len(endpoints.received["/mach"]) >= 3 * len(sent["/mach"]), "three passes")
        proc.proc.send_signal(sig)
        assert_clean_exit(proc)
    finally:
        proc.stop()
    got = [d for _, d in endpoints.received["/mach"]]
    assert got[:9] == padded(sent["/mach"]) * 3
    assert any(line.startswith("stopped after") for line in proc.lines), proc.lines


def test_play_times_out_waiting_for_subscribers(tmp_path: Path, domain_id: int) -> None:
    bag = tmp_path / "flight"
    write_bag(bag, [0.0], [])
    code, _, err = run(domain_id, "play", str(bag), "--wait-for-subscribers", "2", "--wait-timeout", "0.5")
    lines = [line for line in err if line.startswith("ERROR")]
    assert code == 1 and len(lines) == 1 and "waiting for 2 subscriber(s)" in lines[0] and "/mach has 0" in lines[0]


# ------------------------------------------------------------------------------------------ record

def wait_matched(endpoints: Endpoints, *pubs: Any) -> None:
    endpoints.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs), "the recorder's subscriptions")


def start_recorder(domain_id: int, bag: Path, *args: str) -> BagProcess:
    proc = BagProcess(domain_id, "record", "-o", str(bag), *args)
    proc.wait_line(lambda line: line.startswith("recording "), "the recorder's ready line")
    return proc


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_record_writes_exactly_what_was_published(
        tmp_path: Path, domain_id: int, endpoints: Endpoints, sig: signal.Signals) -> None:
    bag = tmp_path / "recorded"
    mach = endpoints.node.create_publisher(Float64, "mach", RELIABLE)
    models = endpoints.node.create_publisher(StateSpaceModel, "lpv/model", RELIABLE)
    proc = start_recorder(domain_id, bag, "mach", "/lpv/model", "--flush-interval", "0.2")
    try:
        assert proc.lines[0] == "recording 2 topics: /mach, /lpv/model"
        wait_matched(endpoints, mach, models)
        before = time.time_ns()
        sent_mach = [Float64(data=0.6 + 0.001 * k) for k in range(40)]
        sent_models = [model(k) for k in range(5)]
        for k, msg in enumerate(sent_mach):
            mach.publish(msg)
            if k % 8 == 0:
                models.publish(sent_models[k // 8])
        for pub in (mach, models):  # acknowledged: the recorder's readers hold them all
            assert pub.wait_for_all_acked(Duration(seconds=TIMEOUT))
        after = time.time_ns()
        proc.proc.send_signal(sig)
        assert_clean_exit(proc)
    finally:
        proc.stop()
    assert f"wrote {bag}: 45 messages (/mach: 40, /lpv/model: 5)" in proc.lines
    got = list(read_messages(bag))
    assert [m.data for m in got if m.topic == "/mach"] == [serialize_message(m) for m in sent_mach]
    assert [deserialize_message(m.data, StateSpaceModel) for m in got if m.topic == "/lpv/model"] == sent_models
    stamps = [m.timestamp_ns for m in got]
    assert stamps == sorted(stamps) and before <= stamps[0] and stamps[-1] <= time.time_ns()
    assert stamps[-1] <= after + 10**9  # receive time, system clock
    info = bag_info(bag)
    types = {t.name: t.msgtype for t in info.topics}
    assert types == {"/mach": "std_msgs/msg/Float64", "/lpv/model": "lpv_msgs/msg/StateSpaceModel"}
    # The offered QoS as DDS discovery reports it (history unknown, depth 0), as rosbag2 records it.
    assert info.topic("/mach").qos_profiles == (TopicQos(history="unknown", depth=0),)
    assert info.topic("/mach").qos == TopicQos()
    # The bag's type hashes (rosbags' RIHS01) are the ones rclpy's types announce on the graph.
    for topic in ("/mach", "/lpv/model"):
        (own,) = [i for i in endpoints.node.get_publishers_info_by_topic(topic) if i.node_name == "lpv_bag_test"]
        assert info.topic(topic).type_hash == str(own.topic_type_hash)


def test_record_subscribes_transient_local_and_gets_the_latched_message(
        tmp_path: Path, domain_id: int, endpoints: Endpoints) -> None:
    bag = tmp_path / "latched"
    pub = endpoints.node.create_publisher(GridInfo, "lpv/grid_info", LATCHED)
    latched = GridInfo(grid_id="beef", parameter_name="mach", retained_mach=[0.5, 0.7, 0.9])
    pub.publish(latched)  # before the recorder exists
    proc = BagProcess(domain_id, "record", "-o", str(bag), "lpv/grid_info", "--max-messages", "1", "--quiet")
    try:
        assert_clean_exit(proc)
    finally:
        proc.stop()
    (msg,) = list(read_messages(bag))
    assert deserialize_message(msg.data, GridInfo) == latched
    assert msg.decode().retained_mach.tolist() == [0.5, 0.7, 0.9]
    assert bag_info(bag).topic("lpv/grid_info").qos_profiles == (
        TopicQos(durability="transient_local", history="unknown", depth=0),)


def test_sigkilled_recorder_leaves_a_bag_that_reindex_recovers(
        tmp_path: Path, domain_id: int, endpoints: Endpoints, capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "killed"
    mach = endpoints.node.create_publisher(Float64, "mach", RELIABLE)
    proc = start_recorder(domain_id, bag, "mach", "--flush-interval", "0.1")
    try:
        wait_matched(endpoints, mach)
        sent = [Float64(data=float(k)) for k in range(25)]
        for msg in sent:
            mach.publish(msg)
        # "recorded N messages" is printed after the flush that put them on disk.
        proc.wait_line(lambda line: line == "recorded 25 messages", "the flush of all 25 messages")
        proc.proc.kill()
        assert proc.finish() == -signal.SIGKILL
    finally:
        proc.stop()
    assert main(["info", str(bag)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"ERROR: {bag}: ") and "lpv-bag reindex" in err[0]
    assert main(["reindex", str(bag)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"reindexed {bag}: 25 messages (/mach: 25); dropped an incomplete tail of 0 bytes"]
    assert [m.data for m in read_messages(bag)] == [serialize_message(m) for m in sent]
    assert main(["info", str(bag)]) == 0
    assert "Topic: /mach | Type: std_msgs/msg/Float64 | Count: 25" in capsys.readouterr().out
    assert main(["info", "--json", str(bag)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert (doc["version"], doc["storage"], doc["message_count"]) == (9, "mcap", 25)
    assert doc["topics"][0]["offered_qos_profiles"] == [
        {"reliability": "reliable", "durability": "volatile", "history": "unknown", "depth": 0}]


def test_record_all_topics_includes_a_topic_that_appears_later(
        tmp_path: Path, domain_id: int, endpoints: Endpoints) -> None:
    bag = tmp_path / "all"
    first = endpoints.node.create_publisher(Float64, "first", RELIABLE)
    endpoints.spin_until(lambda: endpoints.node.count_publishers("/first") == 1, "the publisher")
    proc = start_recorder(domain_id, bag, "--all", "--flush-interval", "0.2")
    try:
        wait_matched(endpoints, first)
        later = endpoints.node.create_publisher(Float64, "later", RELIABLE)
        wait_matched(endpoints, later)
        first.publish(Float64(data=1.0))
        later.publish(Float64(data=2.0))
        for pub in (first, later):
            assert pub.wait_for_all_acked(Duration(seconds=TIMEOUT))
        proc.proc.send_signal(signal.SIGINT)
        assert_clean_exit(proc)
    finally:
        proc.stop()
    got = {m.topic: m.decode().data for m in read_messages(bag, topics=["/first", "/later"])}
    assert got == {"/first": 1.0, "/later": 2.0}


def test_record_of_a_topic_without_publisher_fails_clearly(tmp_path: Path, domain_id: int) -> None:
    code, _, err = run(domain_id, "record", "-o", str(tmp_path / "none"), "nothing", "--discovery-timeout", "0.5")
    assert code == 1 and err == ["ERROR: no publisher of /nothing appeared within 0.5 s"]
    assert not (tmp_path / "none").exists()


# ------------------------------------------------------------------------------- bad input, usage

def _truncated(path: Path) -> None:
    mcap = next(path.glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:200])


def _unknown_type(path: Path) -> None:
    meta = path / "metadata.yaml"
    meta.write_text(meta.read_text().replace("type: std_msgs/msg/Float64", "type: foo_msgs/msg/Bar"))


BAD_BAGS = [
    ("missing", lambda p: p.rename(p.with_name("gone")), "does not exist"),
    ("truncated", _truncated, "is truncated"),
    ("unknown type", _unknown_type, "foo_msgs/msg/Bar, which is not in the type store"),
]


@pytest.mark.parametrize("case, damage, phrase", BAD_BAGS, ids=[c[0] for c in BAD_BAGS])
def test_bad_bag_exits_1_with_one_clear_line(tmp_path: Path, domain_id: int, case: str,
                                             damage: Callable[[Path], Any], phrase: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    bag = tmp_path / "bag"
    write_bag(bag, [0.0, 0.1], [])
    damage(bag)
    code, out, err = run(domain_id, "play", str(bag))  # the real process: nothing but the error line
    assert code == 1 and out == []
    assert len(err) == 1 and err[0].startswith(f"ERROR: {bag}") and phrase in err[0], err
    assert main(["info", str(bag)]) == 1
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.splitlines() == err


def test_help_and_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for verb in ("play", "record", "info", "reindex"):
        with pytest.raises(SystemExit) as exit_:
            main([verb, "--help"])
        assert exit_.value.code == 0 and f"usage: lpv-bag {verb}" in capsys.readouterr().out
    for args in (["play", str(tmp_path), "--rate", "0"], ["record", "mach"], ["info"], ["play", "b", "--loop=3"]):
        with pytest.raises(SystemExit) as exit_:
            main(args)
        assert exit_.value.code == 2, args
    assert main(["record", "-o", str(tmp_path / "b")]) == 2
    assert main([]) == 2
    assert "ERROR: give at least one TOPIC to record, or --all" in capsys.readouterr().err
    # The console script is installed (setup.py entry point lpv-bag = lpv_model_server.cli.bag:main).
    res = subprocess.run([str(rosenv.ROOT / ".venv" / "bin" / "lpv-bag"), "--help"], capture_output=True, text=True,
                         env=rosenv.ros_env(), timeout=TIMEOUT)
    assert res.returncode == 0 and "usage: lpv-bag" in res.stdout and "reindex" in res.stdout
