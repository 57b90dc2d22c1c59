"""The node as a managed component, on real DDS (loopback, the test's own domain): QoS of the inputs,
lifecycle transitions, the grid swap under a 100 Hz stream, late joiners, input flags in the model,
GetModel by name, sim time from a bag's /clock, and a flood's intake.

Every wait is on an event (a message, a matched endpoint, a service response) under a deadline.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv
from nodeproc import (
    NodeClient,
    assert_is_interpolation,
    diagnostic_values,
    launcher,
    stamp_s,
    write_grid,
)

from lpv_model_server.flight_profiles import START_NS
from lpv_model_server.io import grid_id, load_grid, save_grid
from lpv_model_server.model import ModelSet
from lpv_model_server.model import StateSpaceModel as StateSpaceModel_
from lpv_model_server.schedule import LpvGrid
from lpv_model_server.serving import tip_response
from lpv_msgs.msg import GridInfo, SchedulingInput, StateSpaceModel
from lpv_msgs.srv import GetModel, LoadGrid

OK, CLAMPED, HELD = StateSpaceModel.STATUS_OK, StateSpaceModel.STATUS_CLAMPED, StateSpaceModel.STATUS_HELD
BAGS = rosenv.ROOT / "bags"
LPV_BAG = rosenv.ROOT / ".venv" / "bin" / "lpv-bag"


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_grid(tmp_path_factory.mktemp("managed") / "grid.npz")


@pytest.fixture(scope="module")
def other_grid_file(grid_file: Path) -> Path:
    """The same models under another provenance: another grid_id, the same envelope."""
    g = load_grid(grid_file)
    path = grid_file.with_name("other.npz")
    save_grid(LpvGrid(g.models, g.modes, {**g.provenance, "note": "the second grid"}), path)
    return path


def _with_station(grid: LpvGrid, gain: float, path: Path) -> Path:
    """``grid`` with its first four outputs, times ``gain``, named as one wing station's (bend_s1, ...):
    the node publishes responses for it, ``gain`` times those of ``gain`` 1."""
    names = ("bend_s1", "bend_rate_s1", "torsion_s1", "torsion_rate_s1")
    ms = grid.models
    models = [StateSpaceModel_(m.a, m.b, gain * m.c[:4], gain * m.d[:4], m.e, state_names=m.state_names,
                               input_names=m.input_names, disturbance_names=m.disturbance_names, output_names=names)
              for m in ms.models]
    station_set = ModelSet(ms.parameter, models, ms.rigid_states, parameter_name=ms.parameter_name)
    save_grid(LpvGrid(station_set, grid.modes, {**grid.provenance, "note": f"station outputs times {gain:g}"}), path)
    return path


@pytest.fixture(scope="module")
def station_grid_files(grid_file: Path) -> tuple[Path, Path]:
    """Two grids with a wing station, the second's outputs twice the first's (two grid_ids, one envelope)."""
    g = load_grid(grid_file)
    return _with_station(g, 1.0, grid_file.with_name("station1.npz")), \
        _with_station(g, 2.0, grid_file.with_name("station2.npz"))


@pytest.fixture
def launch(grid_file: Path, domain_id: int, ros_context: Any) -> Any:
    yield from launcher(grid_file, domain_id, ros_context)


def test_best_effort_and_reliable_publishers_both_drive_the_node(launch: Any) -> None:
    client = launch("deadband:=0.0")
    for k, reliability in enumerate((ReliabilityPolicy.BEST_EFFORT, ReliabilityPolicy.RELIABLE)):
        pub = client.node.create_publisher(Float64, "mach", QoSProfile(depth=10, reliability=reliability))
        client.wait_for(lambda p=pub: p.get_subscription_count() > 0, f"the node's subscription ({reliability})")
        value = 0.6 + 0.05 * k
        n = len(client.models)
        # Repeated: a best-effort sample sent before the node's side has matched this writer is lost.
        timer = client.node.create_timer(0.05, lambda p=pub, v=value: p.publish(Float64(data=v)))
        client.wait_for(lambda v=value, n=n: any(m.mach == v for m in client.models[n:]), f"the model at {value}")
        client.node.destroy_timer(timer)
        client.node.destroy_publisher(pub)


def test_stamped_input_gives_the_model_its_measurement_time(launch: Any, grid_file: Path) -> None:
    client = launch("deadband:=0.0")
    grid = load_grid(grid_file)
    pub = client.node.create_publisher(SchedulingInput, "lpv/scheduling_input", QoSProfile(depth=10))
    client.wait_for(lambda: pub.get_subscription_count() > 0, "the node's stamped-input subscription")
    msg = SchedulingInput(names=["mach"], values=[0.66])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_780_000_000, 123_456_789
    n = len(client.models)
    # Repeated: a sample sent before the node's side has matched this writer is lost (the node's input
    # subscription is best effort); every repeat carries the same stamp and value.
    timer = client.node.create_timer(0.05, lambda: pub.publish(msg))
    client.wait_for(lambda: len(client.models) > n, "the model of the stamped input")
    client.node.destroy_timer(timer)
    model = client.models[n]
    assert (model.header.stamp.sec, model.header.stamp.nanosec) == (1_780_000_000, 123_456_789)
    assert_is_interpolation(model, grid.evaluate(0.66))
    assert list(model.parameter_names) == ["mach"] and list(model.parameters) == [0.66]
    assert list(model.parameter_units) == ["1"] and list(model.da_dparameters) == list(model.da_dmach)
    # A Float64 is stamped with its receive time (node clock: here the system clock).
    before = time.time()
    model = client.send(0.67)
    assert before - 0.5 <= stamp_s(model) <= time.time()
    # Names that are not the grid's axes: an invalid input (held), with the reason.
    pub.publish(SchedulingInput(names=["altitude"], values=[3000.0]))
    n = len(client.models)
    client.wait_for(lambda: len(client.models) > n, "the held model")
    assert client.models[n].status == HELD and client.models[n].mach == 0.67


def _lifecycle(client: NodeClient, transition: int) -> bool:
    cs = client.node.create_client(ChangeState, "/lpv_model_server/change_state")
    client.wait_for(cs.service_is_ready, "the change_state service")
    res = client.call(cs, ChangeState.Request(transition=Transition(id=transition)), f"transition {transition}")
    client.node.destroy_client(cs)
    return bool(res.success)


def _state(client: NodeClient) -> int:
    gs = client.node.create_client(GetState, "/lpv_model_server/get_state")
    client.wait_for(gs.service_is_ready, "the get_state service")
    res = client.call(gs, GetState.Request(), "the state")
    client.node.destroy_client(gs)
    return int(res.current_state.id)


def test_lifecycle_transitions(launch: Any, tmp_path: Path, grid_file: Path) -> None:
    client = launch("autostart:=false", "deadband:=0.0", ready=False)
    assert _state(client) == State.PRIMARY_STATE_UNCONFIGURED
    assert _lifecycle(client, Transition.TRANSITION_CONFIGURE)
    assert _state(client) == State.PRIMARY_STATE_INACTIVE
    # Inactive: the endpoints exist, nothing is served.
    client.wait_for(lambda: client.pub.get_subscription_count() > 0 and client.sub.get_publisher_count() > 0,
                    "the configured node's endpoints")
    res = client.get_model(0.7)
    assert not res.success and "not active" in res.message
    assert _lifecycle(client, Transition.TRANSITION_ACTIVATE)
    client.wait_for(lambda: diagnostic_values(client.diagnostics[-1]).get("model_subscribers", "0") != "0"
                    if client.diagnostics else False, "the active node's diagnostics")
    assert client.send(0.7).status == OK
    assert _lifecycle(client, Transition.TRANSITION_DEACTIVATE)
    assert _state(client) == State.PRIMARY_STATE_INACTIVE
    n = len(client.models)
    client.publish(0.75)
    # Deactivated: GetModel refuses (its answer comes after the input above has been ignored).
    assert not client.get_model(0.7).success and len(client.models) == n
    assert _lifecycle(client, Transition.TRANSITION_CLEANUP)
    assert _state(client) == State.PRIMARY_STATE_UNCONFIGURED
    client.wait_for(lambda: client.pub.get_subscription_count() == 0, "the subscriptions gone after cleanup")
    assert _lifecycle(client, Transition.TRANSITION_CONFIGURE) and _lifecycle(client, Transition.TRANSITION_ACTIVATE)
    client.wait_for(lambda: client.pub.get_subscription_count() > 0 and client.sub.get_publisher_count() > 0,
                    "the endpoints again")
    client.wait_for(lambda: client.get_model(0.71).success, "GetModel after re-activation")


def test_configure_with_a_bad_grid_fails_and_the_node_stays_up(launch: Any, tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a grid")
    client = launch("autostart:=false", grid=bad, ready=False)
    assert not _lifecycle(client, Transition.TRANSITION_CONFIGURE)
    assert _state(client) == State.PRIMARY_STATE_UNCONFIGURED and client.proc.poll() is None


def test_grid_swap_under_a_100_hz_stream(launch: Any, grid_file: Path, other_grid_file: Path, domain_id: int,
                                         tmp_path: Path) -> None:
    client = launch("deadband:=0.0")
    old_id, new_id = grid_id(load_grid(grid_file)), grid_id(load_grid(other_grid_file))
    assert old_id != new_id
    loader = client.node.create_client(LoadGrid, "/lpv_model_server/load_grid")
    client.wait_for(loader.service_is_ready, "the load_grid service")
    # A refused file first: the old grid goes on serving.
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"nothing")
    res = client.call(loader, LoadGrid.Request(path=str(bad)), "load_grid(bad)")
    assert not res.success and str(bad) in res.message and res.grid_id == old_id
    # The 100 Hz stream: accel_climb played by lpv-bag in its own process (its own timing).
    player = subprocess.Popen([str(LPV_BAG), "play", str(BAGS / "accel_climb"), "--topics", "/mach", "--quiet"],
                              env=rosenv.ros_env(ROS_DOMAIN_ID=str(domain_id)), stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        n0 = len(client.models)
        client.wait_for(lambda: len(client.models) >= n0 + 100, "1 s of the stream")
        t_request = time.time()  # (the node clock is the system clock here)
        res = client.call(loader, LoadGrid.Request(path=str(other_grid_file)), "load_grid(other)")
        assert res.success and res.grid_id == new_id, res.message
        n1 = len(client.models)
        client.wait_for(lambda: len(client.models) >= n1 + 100, "1 s more of the stream")
    finally:
        player.kill()
        player.wait()
    models = client.models[n0:]
    ids = [m.grid_id for m in models]
    k = ids.index(new_id)
    assert set(ids[:k]) == {old_id} and set(ids[k:]) == {new_id}, "every model from one grid, old then new"
    stamps = np.array([stamp_s(m) for m in models])
    gaps = np.diff(stamps)
    # From the request (the new grid loaded and checked in a worker thread meanwhile) to 0.2 s after the
    # swap, at most two input intervals (10 ms) without a model.  (Elsewhere the stream has the gaps of
    # the machine's load, printed for comparison.)
    during = (stamps[1:] >= t_request) & (stamps[1:] <= stamps[k] + 0.2)
    print(f"swap: largest gap {gaps[during].max() * 1e3:.1f} ms from the request to 0.2 s after the swap "
          f"({int(during.sum())} gaps), {gaps.max() * 1e3:.1f} ms over the whole stream")
    assert during.sum() >= 10 and float(gaps[during].max()) <= 0.020, f"gap {gaps[during].max() * 1e3:.1f} ms"
    infos: list[GridInfo] = []
    info = client.node.create_subscription(
        GridInfo, "lpv/grid_info", infos.append,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client.wait_for(lambda: bool(infos), "the latched GridInfo")
    assert infos[-1].grid_id == new_id and [a.name for a in infos[-1].axes] == ["mach"]
    client.node.destroy_subscription(info)


def test_grid_swap_every_response_is_of_one_grid(launch: Any, station_grid_files: tuple[Path, Path],
                                                 domain_id: int) -> None:
    """The responses (computed in the node's response thread) across a swap under a 100 Hz stream: each
    one equals the response of one grid's model at its parameters, the old grid's before the new one's,
    never one after the other's; every entry finite."""
    old_file, new_file = station_grid_files
    client = launch("deadband:=0.0", "excitation:=impulse", "response_rate_hz:=20.0", grid=old_file)
    grids = {"old": load_grid(old_file), "new": load_grid(new_file)}
    loader = client.node.create_client(LoadGrid, "/lpv_model_server/load_grid")
    client.wait_for(loader.service_is_ready, "the load_grid service")
    player = subprocess.Popen([str(LPV_BAG), "play", str(BAGS / "accel_climb"), "--topics", "/mach", "--quiet"],
                              env=rosenv.ros_env(ROS_DOMAIN_ID=str(domain_id)), stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        client.wait_for(lambda: len(client.responses) >= 5, "five responses of the old grid")
        res = client.call(loader, LoadGrid.Request(path=str(new_file)), "load_grid(new)")
        assert res.success and res.grid_id == grid_id(grids["new"]), res.message
        n = len(client.responses)
        client.wait_for(lambda: len(client.responses) >= n + 5, "five responses after the swap")
    finally:
        player.kill()
        player.wait()
    origins = []
    for r in client.responses:
        got = np.array([r.bending, r.bending_rate, r.torsion, r.torsion_rate])
        assert got.shape == (4, len(r.time)) and len(r.time) > 1 and np.isfinite(got).all()
        point = tuple(r.parameters)
        matches = []
        for name, grid in grids.items():
            want = tip_response(grid.evaluate(point), excitation="impulse", horizon=2.0, dt=0.01)
            ref = np.array([want.bending[0], want.bending_rate[0], want.torsion[0], want.torsion_rate[0]])
            if np.allclose(got, ref, rtol=1e-12, atol=1e-14 * float(np.abs(ref).max())):
                matches.append(name)
        assert len(matches) == 1, f"the response at {point} is of {matches or 'neither grid'}"
        origins += matches
    k = origins.index("new")
    assert k >= 5 and origins == ["old"] * k + ["new"] * (len(origins) - k), origins


def test_late_subscriber_gets_the_last_model_at_once(launch: Any) -> None:
    client = launch("deadband:=0.0")
    client.send(0.61)
    last = client.send(0.62)
    late: list[StateSpaceModel] = []
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    client.node.create_subscription(StateSpaceModel, "lpv/model", late.append, qos)
    client.wait_for(lambda: bool(late), "the last model, delivered to the late subscriber")
    assert len(late) == 1 and late[0].mach == last.mach and late[0].header.stamp == last.header.stamp


def test_stale_and_stuck_input_are_flags_of_the_model(launch: Any) -> None:
    client = launch("deadband:=0.01", "stuck_timeout:=0.3", "staleness_timeout:=0.3")
    first = client.send(0.65)
    assert first.input_flags == StateSpaceModel.INPUT_FRESH
    # The same value bit for bit at 50 Hz: after 0.3 s a model says STUCK (within the deadband: the flag alone
    # publishes it), with the stamp of the model's own input.
    timer = client.node.create_timer(0.02, lambda: client.publish(0.65))
    client.wait_for(lambda: client.models[-1].input_flags & StateSpaceModel.INPUT_STUCK, "a model flagged STUCK")
    stuck = client.models[-1]
    assert stuck.mach == 0.65 and stuck.status == OK
    # Silence: the last model is republished STALE (and still STUCK), its stamp unchanged.
    client.node.destroy_timer(timer)
    client.wait_for(lambda: client.models[-1].input_flags & StateSpaceModel.INPUT_STALE, "a model flagged STALE")
    stale = client.models[-1]
    assert stale.header.stamp == stuck.header.stamp and stale.input_age >= 0.3
    # A new value: fresh again.
    assert client.send(0.7).input_flags == StateSpaceModel.INPUT_FRESH


def test_get_model_by_name_applies_the_envelope_policy(launch: Any, grid_file: Path) -> None:
    client = launch()
    grid = load_grid(grid_file)
    hi = grid.envelope[1]

    def ask(**kw: Any) -> GetModel.Response:
        return client.call(client.get_model_srv, GetModel.Request(**kw), f"GetModel({kw})")

    res = ask(parameter_names=["mach"], parameters=[0.7])
    assert res.success and res.status == OK and res.message == ""
    assert_is_interpolation(res.model, grid.evaluate(0.7))
    res = ask(parameter_names=["mach"], parameters=[hi + 0.1])
    assert res.success and res.status == CLAMPED and "clamped" in res.message and res.model.mach == hi
    assert list(res.model.requested_parameters) == [hi + 0.1]
    assert_is_interpolation(res.model, grid.evaluate(hi))
    assert ask(mach=0.71).model.mach == 0.71  # 1-D: by the mach field alone
    for bad in ({"parameter_names": ["altitude"], "parameters": [1000.0]}, {"parameter_names": ["mach"]},
                {"parameter_names": ["mach"], "parameters": [float("nan")]}):
        res = ask(**bad)
        assert not res.success and res.status == HELD and res.message
    assert [r.successful for r in client.set_parameters(Parameter("out_of_envelope", value="hold"))] == [True]
    res = ask(parameter_names=["mach"], parameters=[hi + 0.1])
    assert not res.success and res.status == HELD and "outside the envelope" in res.message


def test_sim_time_from_the_clock_of_a_played_bag(launch: Any, domain_id: int) -> None:
    client = launch("deadband:=0.0", "use_sim_time:=true", ready=False)
    client.wait_for(lambda: client.pub.get_subscription_count() > 0 and client.sub.get_publisher_count() > 0,
                    "the node's endpoints")
    player = subprocess.Popen([str(LPV_BAG), "play", str(BAGS / "cruise_m065"), "--topics", "/mach", "--clock",
                               "--quiet", "--wait-for-subscribers", "1"],
                              env=rosenv.ros_env(ROS_DOMAIN_ID=str(domain_id)), stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        n = len(client.models)
        client.wait_for(lambda: len(client.models) >= n + 20, "models of the played bag")
    finally:
        player.kill()
        player.wait()
    # The stamps are bag time (the recording starts at START_NS), not the wall clock of today.
    stamps = np.array([stamp_s(m) for m in client.models[n:]])
    assert np.all(stamps >= START_NS / 1e9 - 1.0) and np.all(stamps <= START_NS / 1e9 + 20.0)
    assert np.all(np.diff(stamps) >= 0)


def test_a_flood_costs_only_the_inputs_it_drops(launch: Any, grid_file: Path) -> None:
    # 50,000 best-effort samples as fast as this process publishes them.  The node drains its reader's
    # queue on every callback and serves the newest value: its intake (inputs_received / sent) is stated,
    # and the model after the flood is the last input's.
    client = launch("deadband:=0.0", "qos_depth:=1000")
    grid = load_grid(grid_file)
    sensor_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    pub = client.node.create_publisher(Float64, "mach", sensor_qos)
    client.wait_for(lambda: pub.get_subscription_count() > 0, "the node's subscription (best effort)")
    lo, hi = grid.envelope
    n = 50_000
    values = lo + (hi - lo) * (np.arange(n) + 1.0) / (n + 2.0)
    received_before = int(diagnostic_values(client.diagnostics[-1])["inputs_received"])
    t0 = time.monotonic()
    msg = Float64()
    for v in values.tolist():
        msg.data = v
        pub.publish(msg)
    rate = n / (time.monotonic() - t0)
    last = float(lo + (hi - lo) * (n + 1.0) / (n + 2.0))
    client.publish(last)  # (reliable: the one input that must arrive)
    client.wait_for(lambda: any(m.mach == last for m in client.models[-3:]), "the model of the last input", 60.0)
    k = len(client.diagnostics)
    client.wait_for(lambda: len(client.diagnostics) > k + 1, "diagnostics after the flood")
    got = int(diagnostic_values(client.diagnostics[-1])["inputs_received"]) - received_before - 1
    intake = got / n
    print(f"flood: {n} inputs at {rate:.0f} msg/s, the node took {got} ({100 * intake:.1f} %)")
    assert client.models[-1].mach == last and client.models[-1].status == OK
    assert_is_interpolation(client.models[-1], grid.evaluate(last))
    assert intake >= 0.5, f"intake {100 * intake:.1f} % at {rate:.0f} msg/s"
    assert client.proc.poll() is None


def test_diagnostics_one_status_per_concern_with_the_measured_input_rate(launch: Any) -> None:
    # 20 Hz of input against an expected 50..200 Hz: the input status says so once the rate is measured
    # (two heartbeats), named after the node, with the hardware_id given.
    client = launch("deadband:=0.0", "expected_input_rate_min:=50.0", "expected_input_rate_max:=200.0",
                    "hardware_id:=adc_left")
    # (Distinct values: a repeated one would be a stuck input, which the status would report first.)
    values = iter(np.linspace(0.6, 0.8, 100_000))
    timer = client.node.create_timer(0.05, lambda: client.publish(float(next(values))))

    def measured_low(arr: Any) -> bool:
        # low, and measured on inputs that arrived (a window before the first input also reads 0 Hz)
        return any(st.name == "/lpv_model_server: input" and "below the expected minimum" in st.message
                   and float({kv.key: kv.value for kv in st.values}.get("input_rate_hz", "0")) > 0
                   for st in arr.status)

    client.wait_for(lambda: any(measured_low(a) for a in client.diagnostics), "an input status reporting the low rate")
    client.node.destroy_timer(timer)
    arr = next(a for a in reversed(client.diagnostics) if measured_low(a))
    names = [st.name for st in arr.status]
    assert names == ["/lpv_model_server: input", "/lpv_model_server: model", "/lpv_model_server: grid"]
    assert {st.hardware_id for st in arr.status} == {"adc_left"}
    inp = {kv.key: kv.value for kv in arr.status[0].values}
    # 20 Hz sent: the measured rate is below the expected minimum (how close to 20 Hz it comes on a loaded
    # machine is not this test's business)
    assert arr.status[0].level == b"\x01" and 0.0 < float(inp["input_rate_hz"]) < 50.0
    assert (inp["expected_input_rate_min_hz"], inp["expected_input_rate_max_hz"]) == ("50", "200")
