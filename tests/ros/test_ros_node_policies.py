"""The node's publication policies, a flood of input, and live parameter changes (node as a separate process).

Order is made deterministic without sleeps: Mach messages on the one ``mach`` topic reach the node's
single-threaded executor in order and its models leave in order, so after inputs that must not
publish, a *probe* input that must publish is sent and its model awaited; any model the earlier
inputs produced would have arrived before it.  Times are taken from the models' header stamps.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.parameter import Parameter

sys.path.insert(0, str(Path(__file__).resolve().parent))

from nodeproc import (
    QOS,
    NodeClient,
    assert_is_interpolation,
    diagnostic_values,
    launcher,
    model_subscribers,
    stamp_s,
    write_grid,
)

from lpv_model_server.io import load_grid
from lpv_model_server.schedule import LpvGrid
from lpv_msgs.msg import StateSpaceModel

OK, CLAMPED, HELD = StateSpaceModel.STATUS_OK, StateSpaceModel.STATUS_CLAMPED, StateSpaceModel.STATUS_HELD


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_grid(tmp_path_factory.mktemp("grid") / "grid.npz")


@pytest.fixture(scope="module")
def grid(grid_file: Path) -> LpvGrid:
    return load_grid(grid_file)


@pytest.fixture
def launch(grid_file: Path, domain_id: int, ros_context: Any) -> Iterator[Callable[..., NodeClient]]:
    """Start the node with ``-p`` parameters and return a ready client; afterwards it must exit cleanly on SIGINT."""
    yield from launcher(grid_file, domain_id, ros_context)


def probe(client: NodeClient, silent: list[float], mach: float) -> list[StateSpaceModel]:
    """Publish ``silent`` then ``mach``; wait for the model at ``mach``; every model that came meanwhile."""
    n = len(client.models)
    for m in silent:
        client.publish(m)
    client.publish(mach)
    client.wait_for(lambda: any(msg.mach == mach for msg in client.models[n:]), f"the model at Mach {mach}")
    return client.models[n:]


def test_rate_policy_publishes_the_latest_model_at_the_rate(launch, grid: LpvGrid) -> None:
    client = launch("publish_policy:=rate", "rate_hz:=20.0")
    first = 0.61
    client.publish(first)
    client.wait_for(lambda: bool(client.models), "the first model")
    # A republished model keeps its stamp (the measurement time of its input).  The ticks are never faster
    # than the rate: 40 more at 20 Hz cannot come in much less than 2 s (load on the machine only delays
    # them; how close to the rate the node keeps is a figure for bench/bench_node.py, not an assertion).
    t0 = time.monotonic()
    client.wait_for(lambda: len(client.models) >= 41, "40 more models")
    assert time.monotonic() - t0 >= 1.0
    assert len({stamp_s(m) for m in client.models}) == 1
    ref = grid.evaluate(first)
    for msg in client.models:  # one input: every tick republishes its model
        assert msg.status == OK
        assert_is_interpolation(msg, ref)
    # No input after the first one: after the staleness timeout (0.5 s) the models say so, and their
    # input_age grows with the time since the stamp.
    flags = [m.input_flags for m in client.models]
    assert flags[0] == 0 and flags[-1] == StateSpaceModel.INPUT_STALE and flags == sorted(flags)
    ages = [m.input_age for m in client.models]
    assert ages == sorted(ages) and ages[-1] >= 1.0
    # Several inputs between two ticks: the latest one wins, and the models never go back to an older input.
    sent = [0.64, 0.67, 0.7, 0.73]
    n = len(client.models)
    for m in sent:
        client.publish(m)
    client.wait_for(lambda: any(msg.mach == sent[-1] for msg in client.models[n:]), "a model at the latest Mach")
    k = n + next(i for i, msg in enumerate(client.models[n:]) if msg.mach == sent[-1])
    client.wait_for(lambda: len(client.models) >= k + 5, "five more ticks")
    order = [([first, *sent]).index(msg.mach) for msg in client.models[n:]]
    assert order == sorted(order)
    assert all(msg.mach == sent[-1] for msg in client.models[k:])
    for msg in client.models[n:]:
        assert_is_interpolation(msg, grid.evaluate(msg.mach))


def test_on_change_publishes_exactly_the_changes_beyond_the_deadband(launch, grid: LpvGrid) -> None:
    db = 0.01
    # Every input served in turn (no batching of a backlog): the rule is checked input by input.
    client = launch(f"deadband:={db}", "input_batching:=false")
    assert client.get_parameter("publish_policy") == "on_change" and client.get_parameter("deadband") == db
    first = client.send(0.6)
    assert [m.mach for m in client.models] == [0.6] and first.status == OK
    # Within the deadband of the last *published* Mach: nothing, even as the inputs drift; beyond it: one model.
    assert [m.mach for m in probe(client, [0.604, 0.608], 0.612)] == [0.612]
    assert [m.mach for m in probe(client, [0.603, 0.6215, 0.612], 0.6005)] == [0.6005]  # both sides, and equal
    assert [m.mach for m in probe(client, [0.605, 0.596], 0.875)] == [0.875]
    # A status change publishes even within the deadband (0.885 clamps to the edge 0.88: 0.005 away);
    # the same status at the same clamped Mach does not.
    hi = grid.envelope[1]
    got = probe(client, [hi + 0.005, hi + 0.01], hi - 0.001)
    assert [(m.mach, m.status) for m in got] == [(hi, CLAMPED), (hi - 0.001, OK)]
    assert len(client.models) == 6
    for msg in client.models:
        assert_is_interpolation(msg, grid.evaluate(msg.mach))


def _served_at_last(client: NodeClient, value: float, what: str, attempts: int = 6) -> None:
    """Wait for the model of ``value``, the last input of a flood, publishing it again if it does not come:
    the input is best effort (it matches every publisher), so the last sample of a flood can be lost in
    transport (a full socket buffer drops the newest datagrams), and only a later sample can replace it."""
    for k in range(attempts):
        try:
            client.wait_for(lambda: any(m.mach == value for m in client.models[-5:]), what, 10.0)
            return
        except AssertionError:
            if k == attempts - 1 or client.proc.poll() is not None:
                raise
            client.publish(value)


def test_flood_of_input_leaves_the_node_serving_the_last_input(launch, grid: LpvGrid) -> None:
    client = launch("deadband:=0.0")
    lo, hi = grid.envelope
    for m in np.linspace(0.55, 0.6, 20):
        client.send(float(m))
    client.wait_for(lambda: bool(client.responses), "the first wing-tip response")
    burst = [float(v) for v in np.linspace(0.8, 0.85, 2000)]
    for v in burst:
        client.publish(v)
    _served_at_last(client, burst[-1], "the model of the burst's end")
    assert client.get_model(0.7).success
    # The node's memory over many updates (VmRSS growth < 2 MB over 100,000) is a figure of
    # bench/bench_node.py: an RSS threshold here would measure the machine's load as much as the node.
    n = 20_000
    values = [float(v) for v in lo + (hi - lo) * (np.arange(n) + 1.0) / (n + 1.0)]
    n_models = len(client.models)
    for v in values:
        client.publish(v)
    last = values[-1]
    _served_at_last(client, last, "the model of the last input")
    # Afterwards: GetModel answered, the last model is the last input's, nothing older came after it.
    res = client.get_model(0.7, timeout=5.0)
    assert res.success and res.model.mach == 0.7
    assert client.models[-1].mach == last and client.models[-1].status == OK
    assert_is_interpolation(client.models[-1], grid.evaluate(last))
    machs = [m.mach for m in client.models[n_models:]]
    assert machs == sorted(machs) and len(set(machs)) == len(machs)  # in input order, no repeats
    # Diagnostics still come, and report the last input.
    k = len(client.diagnostics)
    client.wait_for(lambda: len(client.diagnostics) > k, "a diagnostics message after the flood")
    values_kv = diagnostic_values(client.diagnostics[-1])
    assert values_kv["mach"] == f"{last:.6g}" and values_kv["status"] == "OK"
    assert 20 < int(values_kv["inputs_received"]) <= n + len(burst) + 20
    assert client.proc.poll() is None


@pytest.mark.parametrize(("batch_over", "in_turn"), [(100, True), (0, False)])
def test_a_stalled_node_serves_a_short_backlog_in_turn_and_a_flood_by_its_newest(launch, grid: LpvGrid,
                                                                                  batch_over: int,
                                                                                  in_turn: bool) -> None:
    # The node is stopped (SIGSTOP) while 40 inputs are published to it, reliably, into a 1000-deep input queue,
    # and its models kept 1000 deep too; continued, it finds them as one backlog (or a few).  With
    # input_batch_over 100 a backlog of 40 is a stall of the machine: every input gets its model, in order.  With
    # 0 it is a flood: only the newest of each backlog is served (far fewer models), the last input's included.
    client = launch("deadband:=0.0", f"input_batch_over:={batch_over}", "qos_depth:=1000",
                    "qos_overrides./mach.subscription.reliability:=reliable",
                    "qos_overrides./lpv/model.publisher.depth:=1000")
    client.send(0.6)
    n = len(client.models)
    values = [float(v) for v in np.linspace(0.62, 0.7, 40)]
    os.kill(client.proc.pid, signal.SIGSTOP)
    try:
        for v in values:
            client.publish(v)
    finally:
        os.kill(client.proc.pid, signal.SIGCONT)
    client.wait_for(lambda: any(m.mach == values[-1] for m in client.models[n:]), "the model of the last input")
    got = [m.mach for m in client.models[n:]]
    if in_turn:
        assert got == values
    else:
        assert len(got) < len(values) // 2 and got[-1] == values[-1] and got == sorted(got)
    for msg in client.models[n:]:
        assert_is_interpolation(msg, grid.evaluate(msg.mach))


def test_heartbeats_go_on_under_a_stream_and_silence_is_still_noticed(launch) -> None:
    # Under a stream faster than the 20 Hz tick the tick never fires (each input restarts it), so the 1 Hz
    # heartbeat comes from the inputs: a stream of 50 Hz for 2.5 s must still give periodic heartbeats that
    # count the inputs, and once it stops the tick runs again and reports the input stale (timeout 0.5 s).
    client = launch("deadband:=0.0", "staleness_timeout:=0.5")
    client.send(0.6)
    k = len(client.diagnostics)
    t0 = time.monotonic()
    for i in range(125):  # paced by spinning the client until each send time (no sleep)
        client.wait_for(lambda i=i: time.monotonic() >= t0 + 0.02 * i, "the next send time")
        client.publish(0.61 + 1e-4 * i)
    # (a heartbeat from before the stream may reach the client after the first model: counted by its inputs)
    during = [diagnostic_values(d) for d in client.diagnostics[k:]]
    beats = [kv for kv in during if kv["trigger"] == "periodic" and int(kv["inputs_received"]) > 1]
    assert beats and all(kv["input_stale"] == "false" for kv in beats)
    assert int(beats[-1]["inputs_received"]) > int(beats[0]["inputs_received"]) or len(beats) == 1
    n = len(client.diagnostics)
    client.wait_for(lambda: any(diagnostic_values(d)["input_stale"] == "true" and diagnostic_values(d)["trigger"]
                                == "event" for d in client.diagnostics[n:]), "the stale event after the stream")


def test_clamp_and_hold_statuses_and_live_parameter_changes(launch, grid: LpvGrid) -> None:
    client = launch("deadband:=0.0")
    lo, hi = grid.envelope
    assert client.get_parameter("out_of_envelope") == "clamp"
    # clamp: evaluated at the nearest edge, status CLAMPED (below the envelope too, as long as Mach >= 0)
    above, below = client.send(hi + 0.05), client.send(lo - 0.1)
    assert (above.status, above.mach, below.status, below.mach) == (CLAMPED, hi, CLAMPED, lo)
    assert_is_interpolation(above, grid.evaluate(hi))
    assert_is_interpolation(below, grid.evaluate(lo))
    assert client.send(0.7).status == OK
    # Rejected, each with its reason; the parameters and the behaviour stay as they were.
    results = client.set_parameters(
        Parameter("publish_policy", value="bogus"), Parameter("out_of_envelope", value="wrap"),
        Parameter("excitation", value="chirp"), Parameter("deadband", value=-1.0),
        Parameter("deadband", value="wide"), Parameter("response_horizon", value=math.inf),
        Parameter("rate_hz", value=10.0))
    assert [r.successful for r in results] == [False] * 7
    reasons = [r.reason for r in results]
    assert "publish_policy must be one of" in reasons[0] and "'bogus'" in reasons[0]
    assert "out_of_envelope must be one of" in reasons[1] and "'wrap'" in reasons[1]
    assert "excitation must be one of" in reasons[2]
    assert "out of range" in reasons[3] and "deadband" in reasons[3]
    assert "type" in reasons[4].lower()
    assert reasons[5]  # infinite: outside the descriptor's range (or refused as not finite)
    assert "read-only" in reasons[6]
    for name, value in (("publish_policy", "on_change"), ("out_of_envelope", "clamp"), ("excitation", "gust"),
                        ("deadband", 0.0), ("response_horizon", 2.0), ("rate_hz", 50.0)):
        assert client.get_parameter(name) == value, name
    assert client.send(hi + 0.05).status == CLAMPED
    assert client.send(0.71).status == OK
    # Accepted: hold keeps the last valid model (status HELD) instead of clamping.
    assert [r.successful for r in client.set_parameters(Parameter("out_of_envelope", value="hold"))] == [True]
    assert client.get_parameter("out_of_envelope") == "hold"
    held = client.send(hi + 0.05)
    assert held.status == HELD and held.mach == 0.71
    assert_is_interpolation(held, grid.evaluate(0.71))
    assert client.send(0.72).status == OK
    assert [r.successful for r in client.set_parameters(Parameter("out_of_envelope", value="clamp"))] == [True]
    assert client.send(hi + 0.06).status == CLAMPED
    # Accepted: a wider deadband takes effect on the next input.
    assert [r.successful for r in client.set_parameters(Parameter("deadband", value=0.02))] == [True]
    assert client.send(0.7).status == OK
    assert [m.mach for m in probe(client, [0.71, 0.685], 0.73)] == [0.73]


def test_live_switch_of_publish_policy_and_response_horizon_check(launch, grid: LpvGrid) -> None:
    client = launch("deadband:=0.0", "rate_hz:=20.0")
    assert client.send(0.70).status == OK
    # on_change -> rate: the timer republishes the latest model with no new input.
    assert [r.successful for r in client.set_parameters(Parameter("publish_policy", value="rate"))] == [True]
    n = len(client.models)
    client.wait_for(lambda: len(client.models) >= n + 3, "models from the rate timer")
    assert all(m.mach == 0.70 for m in client.models[n:])
    # rate -> on_change: republishing stops; the next change publishes exactly once.
    assert [r.successful for r in client.set_parameters(Parameter("publish_policy", value="on_change"))] == [True]
    got = probe(client, [], 0.71)
    tail = [m.mach for m in got if m.mach != 0.70]
    assert tail == [0.71]
    after = probe(client, [0.71], 0.72)  # a repeat of 0.71 publishes nothing (deadband 0, no change)
    assert [m.mach for m in after] == [0.72]
    # A horizon shorter than the time step is refused, with the reason.
    assert [r.successful for r in client.set_parameters(Parameter("response_horizon", value=0.05))] == [True]
    res = client.set_parameters(Parameter("response_dt", value=0.1))
    assert not res[0].successful and "response_horizon" in res[0].reason and "response_dt" in res[0].reason
    assert client.get_parameter("response_dt") == 0.01


def test_a_diagnostic_reports_each_model_subscriber_joining_and_leaving(launch) -> None:
    # The node's model publisher reports matches (ready waited for the test's own subscription); a
    # second subscriber joining, then leaving, each gives a "subscribers" diagnostic with the count
    # (not only the periodic one, which carries the count too).
    client = launch()
    assert model_subscribers(client.diagnostics) == 1

    def subscribers_event(since: int, count: int) -> bool:
        for arr in client.diagnostics[since:]:
            kv = {x.key: x.value for x in arr.status[0].values}
            if kv["trigger"] == "subscribers" and kv["model_subscribers"] == str(count):
                return True
        return False

    n = len(client.diagnostics)
    extra = client.node.create_subscription(StateSpaceModel, "lpv/model", lambda _m: None, QOS)
    client.wait_for(lambda: subscribers_event(n, 2), "a subscribers diagnostic with 2 model subscribers")
    n = len(client.diagnostics)
    client.node.destroy_subscription(extra)
    client.wait_for(lambda: subscribers_event(n, 1), "a subscribers diagnostic with 1 model subscriber")
