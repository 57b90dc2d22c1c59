"""The Mach x altitude bags of bags/ replayed through the running node on a gtm-like-envelope grid.

As tests/ros/test_bag_replay.py does for the Mach bags: the node runs as its own process on a grid
built here from the ``gtm-like-envelope`` preset (the settings of scripts/demo.sh, see
scripts/make_bags.py),
``lpv-bag play`` publishes both input topics of the bag (``/mach`` and ``/altitude``), and the outputs
are recorded into a real bag (that the committed input bags are their profiles is checked in
tests/ros/test_bag_replay.py).  That bag is checked against an independent derivation:

* every model equals ``scipy.interpolate.RegularGridInterpolator`` over the retained grid's
  matrices at the model's point to 1e-12 (relative to the largest entry), and its slopes along
  Mach and altitude the interpolator's differences across the cell (tests/ros/replay_expect.py);
* the models come in the count and order that the published rules predict for the played input
  sequence (per-axis inputs, the point the latest value of each axis), with their status and input
  flags, and so do the event diagnostics, whose unstable modes come from the eigenvalues of the
  interpolator's A;
* for ``faulty_envelope``, the fault list predicts the statuses: HELD for each NaN / inf / negative
  burst on either axis, CLAMPED at the envelope edge of the spiked axis, one stale episode per
  one-axis dropout and one stuck episode per frozen axis;
* a short bag of the stamped input (lpv_msgs/SchedulingInput, both axes by name), written here with
  the project's BagWriter: one model per input, the interpolator's, stamped with the input's
  measurement time.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv
from replay_expect import CLAMPED, HELD, RgiReference, assert_one_matches, expect_all, same_values

from lpv_model_server.errors import LpvError
from lpv_model_server.flight_profiles import ENVELOPE_FAULTS, ENVELOPE_PROFILES, START_NS, flight_profile
from lpv_model_server.io import grid_id, load_grid
from lpv_model_server.ros.bagio import BagWriter, read_messages
from lpv_model_server.ros.convert import msg_partials
from lpv_model_server.ros.replay import input_arguments, replay
from lpv_model_server.ros.typestore import lpv_typestore
from lpv_model_server.serving import tip_response

BAGS = rosenv.ROOT / "bags"
LPV_GRID = rosenv.ROOT / ".venv" / "bin" / "lpv-grid"
# As the Mach replays (a deep input queue, every input served), with the staleness and stuck timeouts
# 20 ms off the 40 ms sample grid of faulty_envelope: no input arrives within delivery jitter of the
# moment a silence or a frozen value passes its timeout.
NODE = {"deadband": 0.0005, "staleness_timeout": 1.02, "stuck_timeout": 1.02, "qos_depth": 1000,
        "excitation": "gust", "response_horizon": 1.0, "response_dt": 0.02, "out_of_envelope": "clamp"}
RATES = {"envelope_climb": 2.0, "faulty_envelope": 1.0}
AXES = ["mach", "altitude"]


@pytest.fixture(scope="module")
def envelope_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A grid of the gtm-like-envelope preset, as scripts/make_bags.py's ENVELOPE_GRID builds it."""
    out = tmp_path_factory.mktemp("envelope_grid")
    subprocess.run([str(LPV_GRID), "generate", "--preset", "gtm-like-envelope", "-o", str(out / "envelope.npz"),
                    "--quiet"], check=True)
    make_bags = (rosenv.ROOT / "scripts" / "make_bags.py").read_text()
    settings = ["--norm", "h2", "--delta", "20", "--criterion", "optimal", "--modes", "6"]
    assert " ".join(settings) in make_bags, "keep the grid in step with ENVELOPE_GRID of scripts/make_bags.py"
    subprocess.run([str(LPV_GRID), "build", str(out / "envelope.npz"), *settings, "-o", str(out / "grid2d.npz"),
                    "--quiet"], check=True)
    return out / "grid2d.npz"


def assert_is_reference(m: object, ref: RgiReference) -> None:
    """A model message equals the interpolator at its point: matrices and the slopes along each axis."""
    point = tuple(m.parameters)  # type: ignore[attr-defined]
    want, slopes = ref.matrices(point), ref.partials(point)
    got_slopes = msg_partials(m)  # type: ignore[arg-type]
    assert list(got_slopes) == AXES
    n, nu, nw, ny = (int(getattr(m, f)) for f in ("n_states", "n_inputs", "n_disturbances", "n_outputs"))
    shapes = {"a": (n, n), "b": (n, nu), "e": (n, nw), "c": (ny, n), "d": (ny, nu)}
    for k, shape in shapes.items():
        got = np.asarray(getattr(m, k)).reshape(shape)
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, want[k], rtol=0, atol=1e-12 * max(1.0, np.abs(want[k]).max()), err_msg=k)
        for axis in AXES:
            assert np.all(np.isfinite(got_slopes[axis][k]))
            scale = max(1.0, np.abs(slopes[axis][k]).max())
            np.testing.assert_allclose(got_slopes[axis][k], slopes[axis][k], rtol=0, atol=1e-12 * scale,
                                       err_msg=f"d{k}/d{axis}")


@pytest.mark.parametrize("name", ENVELOPE_PROFILES)
def test_envelope_replay_through_the_node(name: str, envelope_grid: Path, tmp_path: Path, domain_id: int) -> None:
    grid = load_grid(envelope_grid)
    assert grid.parameter_names == tuple(AXES)
    ref = RgiReference(grid)
    rate = RATES[name]
    res = replay(envelope_grid, BAGS / name, tmp_path / "out", rate=rate, node_params=NODE, timeout=60.0)
    assert "Traceback" not in res.node_log
    by_topic: dict[str, list] = {}
    for m in read_messages(res.output):
        by_topic.setdefault(m.topic, []).append(m.decode())
    prof = flight_profile(name)
    t_played, v_played = prof.played()
    axes = prof.played_axes()
    # Both inputs were played and recorded, each in its played order.
    for axis in AXES:
        want = np.array([v for v, a in zip(v_played, axes, strict=True) if a == axis])
        assert same_values(np.array([m.data for m in by_topic[f"/{axis}"]]), want)
    alternatives = expect_all(grid, t_played / rate, v_played, axes=axes, deadband=NODE["deadband"],
                              policy=NODE["out_of_envelope"], staleness_timeout=NODE["staleness_timeout"],
                              stuck_timeout=NODE["stuck_timeout"], unstable=ref.unstable)

    # Models: count, order, status and flags as predicted; each one the interpolator's model.
    models = by_topic["/lpv/model"]
    gid = grid_id(grid)
    for m in models:
        assert m.grid_id == gid and list(m.parameter_names) == AXES and list(m.parameter_units) == ["1", "m"]
        assert_is_reference(m, ref)
        assert all(math.isfinite(md.damping_ratio) and math.isfinite(md.natural_frequency) for md in m.modes)

    # Wing-tip responses: the library's response of the model at the response's point.
    responses = by_topic["/lpv/wing_tip_response"]
    assert responses and {tuple(responses[-1].parameters)} == {alt.last_point for alt in alternatives}
    for r in responses[:: max(1, len(responses) // 6)] + responses[-1:]:
        want_r = tip_response(grid.evaluate(tuple(r.parameters)), excitation="gust", horizon=NODE["response_horizon"],
                              dt=NODE["response_dt"])
        shape = (len(r.station_names), len(r.time))
        for field, want in (("bending", want_r.bending), ("torsion", want_r.torsion)):
            np.testing.assert_allclose(np.asarray(getattr(r, field)).reshape(shape), want, rtol=1e-12,
                                       atol=1e-12 * np.abs(want).max())

    # Event diagnostics after the first input: exactly the predicted sequence.
    events = []
    for arr in by_topic["/diagnostics"]:
        kv = {x.key: x.value for st in arr.status for x in st.values}
        if kv["trigger"] == "event" and int(kv["inputs_received"]) >= 1:
            unstable = tuple(kv["unstable_modes"].split(",")) if kv.get("unstable_modes") else ()
            events.append((kv["input_condition"], kv["input_stale"] == "true", kv["input_stuck"] == "true", unstable))
    # Models and events exactly as predicted for one order of tick and input at each fork.
    assert_one_matches([(tuple(m.parameters), m.status, m.input_flags) for m in models], events, alternatives)
    infos = by_topic["/lpv/grid_info"]
    assert len(infos) == 1 and infos[0].grid_id == gid and [a.name for a in infos[0].axes] == AXES

    conditions = [e[0] for e in events]
    onsets = {k: sum(1 for i, e in enumerate(events) if e[k] and (i == 0 or not events[i - 1][k])) for k in (1, 2)}
    if name == "faulty_envelope":
        # The fault list predicts the statuses (the first event is the first Mach before any altitude:
        # held, stale).
        invalid = [f for f in ENVELOPE_FAULTS if f.kind in ("nan", "inf", "negative")]
        spikes = [f for f in ENVELOPE_FAULTS if f.kind.startswith("spike")]
        held_on = [i for i, m in enumerate(models) if m.status == HELD and (i == 0 or models[i - 1].status != HELD)]
        assert len(held_on) == len(invalid)
        assert conditions.count("held_invalid") == len(invalid) + 1 and conditions.count("clamped") == len(spikes)
        clamped = [m for m in models if m.status == CLAMPED]
        for f in spikes:
            k = AXES.index(f.axis)
            edge = grid.bounds[k][1 if f.kind == "spike_high" else 0]
            assert any(m.parameters[k] == edge and m.requested_parameters[k] != edge for m in clamped), f
        dropouts = [f for f in ENVELOPE_FAULTS if f.kind == "dropout"]
        assert onsets[1] == 1 + len(dropouts) + 1  # before the first altitude, each dropout, the end
        assert onsets[2] == len([f for f in ENVELOPE_FAULTS if f.kind == "stuck"])
    else:
        assert all(m.status == 0 for m in models) and onsets == {1: 2, 2: 0}
        # The climb crosses the flutter boundary: stable at the start, an unstable mode at the end.
        assert events[1][3] == () and events[-1][3] != ()


def test_stamped_input_bag_replays_through_the_node(envelope_grid: Path, tmp_path: Path) -> None:
    """A short bag of the stamped input (lpv_msgs/SchedulingInput: both axes by name, in the other order
    than the grid's, the measurement time in the header 3 ms before the log time), written with
    BagWriter and replayed: one model per input, in order, each the interpolator's model at the input's
    point (tests/ros/replay_expect.py) and stamped with the input's measurement time."""
    grid = load_grid(envelope_grid)
    ref = RgiReference(grid)
    n, period = 40, 50_000_000
    mach, altitude = np.linspace(0.55, 0.85, n), np.linspace(9500.0, 12500.0, n)
    types = lpv_typestore().types
    bag = tmp_path / "stamped"
    stamps = []
    with BagWriter(bag) as writer:
        writer.add_topic("/adc/scheduling_input", "lpv_msgs/msg/SchedulingInput")
        for k in range(n):
            log = START_NS + k * period
            sec, nsec = divmod(log - 3_000_000, 1_000_000_000)
            stamps.append((sec, nsec))
            header = types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                                  frame_id="adc")
            writer.write("/adc/scheduling_input", log, types["lpv_msgs/msg/SchedulingInput"](
                header=header, names=["altitude", "mach"], values=np.array([altitude[k], mach[k]])))
    res = replay(envelope_grid, bag, tmp_path / "out", rate=1.0, node_params={**NODE, "deadband": 0.0},
                 timeout=60.0)
    assert "Traceback" not in res.node_log
    models = [m.decode() for m in read_messages(res.output, ["/lpv/model"])]
    # (After the last input the node republishes the last model once its input has gone stale.)
    fresh = [m for m in models if m.input_flags == 0]
    assert [tuple(m.parameters) for m in fresh] == list(zip(mach, altitude, strict=True))
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in fresh] == stamps
    assert all(m.status == 0 for m in models) and len(models) - len(fresh) <= 1
    for m in models:
        assert_is_reference(m, ref)


def test_replay_wires_every_input_topic_to_its_axis() -> None:
    f64, stamped = "std_msgs/msg/Float64", "lpv_msgs/msg/SchedulingInput"
    params, remaps, keys = input_arguments({"/mach": f64, "/altitude": f64, "/adc/input": stamped})
    assert params == {"mach_topic": "/mach", "input_topic": "/adc/input",
                      **{f"qos_overrides./{t}.subscription.reliability": "reliable"
                         for t in ("mach", "altitude", "adc/input")}}
    assert remaps == ["-r", "altitude:=/altitude"] and keys == ["mach", "altitude", "input"]
    # One Float64 topic of any name is the Mach input (the 1-D contract of lpv-bag replay).
    assert input_arguments({"/adc/m": f64})[0]["mach_topic"] == "/adc/m"
    with pytest.raises(LpvError, match="both feed altitude"):
        input_arguments({"/a/altitude": f64, "/b/altitude": f64})
    with pytest.raises(LpvError, match="has type std_msgs/msg/String"):
        input_arguments({"/mach": "std_msgs/msg/String"})


def test_cli_replay_refuses_a_topic_the_bag_lacks(envelope_grid: Path, tmp_path: Path) -> None:
    res = subprocess.run([str(rosenv.ROOT / ".venv" / "bin" / "lpv-bag"), "replay", str(envelope_grid),
                          str(BAGS / "envelope_climb"), "-o", str(tmp_path / "out"), "--input-topic", "/mach",
                          "--input-topic", "/airspeed"], capture_output=True, text=True, timeout=120,
                         env=rosenv.ros_env())
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 1 and len(lines) == 1 and lines[0].startswith("ERROR: ") and "/airspeed" in lines[0]
    assert not (tmp_path / "out").exists()
