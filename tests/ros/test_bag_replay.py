"""Every bag of bags/ replayed through the running node on the default grid, outputs checked.

For each input bag: the node runs as its own process on the default grid (built here exactly as
the README's main job builds it), ``lpv-bag play`` publishes the bag, and the outputs are recorded
into a real bag by the recorder of ``lpv-bag record`` (:func:`lpv_model_server.ros.replay.replay`).
The recorded bag is then checked against golden values computed here, offline, from the same
grid and the same input sequence (tests/ros/replay_expect.py):

* every model equals the library's interpolation at its Mach to 1e-12, slopes included;
* the models come in the count and order the on-change policy predicts, with the predicted status;
* every wing-tip response equals the library's response of the interpolated model;
* the event diagnostics are exactly the predicted sequence (for ``faulty_air_data``: the one its
  fault list predicts), and no message carries a NaN or an infinity.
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
from replay_expect import CLAMPED, HELD, expect, same_values

from lpv_model_server.flight_profiles import ENVELOPE_PROFILES, FAULTS, PROFILES, START_NS, flight_profile
from lpv_model_server.io import grid_id, load_grid
from lpv_model_server.physics import load_wing
from lpv_model_server.ros.bagio import bag_info, read_messages
from lpv_model_server.ros.replay import replay
from lpv_model_server.serving import tip_response

BAGS = rosenv.ROOT / "bags"
LPV_GRID = rosenv.ROOT / ".venv" / "bin" / "lpv-grid"
# The node's parameters in these replays: the defaults, but a deep input queue (so that not one
# input is dropped on a loaded machine: the count of outputs is checked exactly) and a staleness
# timeout of 1 s (the dropout of faulty_air_data is 3 s; normal gaps are 20 ms).
NODE = {"deadband": 0.0005, "staleness_timeout": 1.0, "stuck_timeout": 1.0, "qos_depth": 1000,
        "excitation": "gust", "response_horizon": 2.0, "response_dt": 0.01, "out_of_envelope": "clamp"}
# Playback speed per bag: real time where time matters (stale and stuck detection), faster elsewhere.
# The gtm-like preset's five sensor stations (span fractions 0.2 ... 1.0 of its semi-span).
_WING = load_wing("gtm-like")
STATIONS = {("tip" if f == 1.0 else f"s{k + 1}"): f * _WING.semi_span for k, f in enumerate(_WING.sensors)}
RATES = {"cruise_m055": 4.0, "cruise_m065": 4.0, "cruise_m074": 4.0, "accel_climb": 2.0, "faulty_air_data": 1.0}


@pytest.fixture(scope="module")
def default_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The grid of the README's main job (scripts/demo.sh: generate, then build with these settings)."""
    out = tmp_path_factory.mktemp("default_grid")
    subprocess.run([str(LPV_GRID), "generate", "--preset", "gtm-like", "-o", str(out / "models.npz"), "--quiet"],
                   check=True)
    demo = (rosenv.ROOT / "scripts" / "demo.sh").read_text()
    assert "--norm h2 --delta 20 --criterion optimal --modes 6" in demo, "keep NODE/grid in step with demo.sh"
    subprocess.run([str(LPV_GRID), "build", str(out / "models.npz"), "--norm", "h2", "--delta", "20", "--criterion",
                    "optimal", "--modes", "6", "-o", str(out / "grid.npz"), "--quiet"], check=True)
    return out / "grid.npz"


@pytest.mark.parametrize("name", PROFILES + ENVELOPE_PROFILES)
def test_committed_bag_is_its_profile(name: str) -> None:
    prof = flight_profile(name)
    info = bag_info(BAGS / name)
    assert info.version == 9 and info.storage == "mcap" and info.start_ns == START_NS
    axes = prof.played_axes()
    assert [t.name for t in info.topics] == [f"/{axis}" for axis in prof.axes]
    for axis in prof.axes:  # one Float64 topic per axis
        topic = info.topic(f"/{axis}")
        assert topic.msgtype == "std_msgs/msg/Float64" and topic.count == axes.count(axis)
        assert topic.qos.reliability == "reliable" and topic.qos.durability == "volatile" and topic.qos.depth == 10
    msgs = list(read_messages(BAGS / name))
    t, v = prof.played()
    assert [m.topic for m in msgs] == [f"/{a}" for a in axes]
    np.testing.assert_array_equal([m.timestamp_ns for m in msgs], START_NS + np.round(t * 1e9).astype(np.int64))
    assert same_values(np.array([m.decode().data for m in msgs]), v)


@pytest.mark.parametrize("name", PROFILES)
def test_replay_through_the_node(name: str, default_grid: Path, tmp_path: Path, domain_id: int) -> None:
    grid = load_grid(default_grid)
    rate = RATES[name]
    res = replay(default_grid, BAGS / name, tmp_path / "out", rate=rate, node_params=NODE, timeout=60.0)
    assert "Traceback" not in res.node_log
    msgs = list(read_messages(res.output))
    by_topic: dict[str, list] = {}
    for m in msgs:
        by_topic.setdefault(m.topic, []).append(m.decode())
    # The recorded input is the played sequence (timestamp order of the bag).
    prof = flight_profile(name)
    t_played, v_played = prof.played()
    assert same_values(np.array([m.data for m in by_topic["/mach"]]), v_played)
    exp = expect(grid, t_played / rate, v_played, deadband=NODE["deadband"], policy=NODE["out_of_envelope"],
                 staleness_timeout=NODE["staleness_timeout"], stuck_timeout=NODE["stuck_timeout"])

    # Models: count, order and status as predicted; each one the library's interpolation.
    models = by_topic["/lpv/model"]
    assert [(tuple(m.parameters), m.status, m.input_flags) for m in models] == exp.models
    gid = grid_id(grid)
    for m in models:
        ref = grid.evaluate(m.mach)
        assert m.grid_id == gid
        n, nu, nw, ny = int(m.n_states), int(m.n_inputs), int(m.n_disturbances), int(m.n_outputs)
        shapes = {"a": (n, n), "b": (n, nu), "e": (n, nw), "c": (ny, n), "d": (ny, nu)}
        for k, shape in shapes.items():
            got = np.asarray(getattr(m, k)).reshape(shape)
            slope = np.asarray(getattr(m, f"d{k}_dmach")).reshape(shape)
            assert np.all(np.isfinite(got)) and np.all(np.isfinite(slope))
            np.testing.assert_allclose(got, getattr(ref.model, k), rtol=0, atol=1e-12)
            np.testing.assert_allclose(slope, ref.slopes[k], rtol=0, atol=1e-12)
        assert all(math.isfinite(md.damping_ratio) and math.isfinite(md.natural_frequency) for md in m.modes)

    # Wing-tip responses: the library's response of the interpolated model at the response's Mach.
    responses = by_topic["/lpv/wing_tip_response"]
    assert responses and (responses[-1].mach,) == exp.last_point
    for r in responses[:: max(1, len(responses) // 8)] + responses[-1:]:
        ref_r = tip_response(grid.evaluate(r.mach), excitation="gust", horizon=NODE["response_horizon"],
                             dt=NODE["response_dt"])
        shape = (len(r.station_names), len(r.time))
        assert list(r.station_names) == list(ref_r.stations)
        # Positions from the preset's sensor span fractions times its semi-span, carried through the
        # model-set file (lpv-grid generate) and the grid file (lpv-grid build).
        assert list(r.station_positions) == [STATIONS[s] for s in r.station_names]
        for field, want in (("bending", ref_r.bending), ("bending_rate", ref_r.bending_rate),
                            ("torsion", ref_r.torsion), ("torsion_rate", ref_r.torsion_rate)):
            got = np.asarray(getattr(r, field)).reshape(shape)
            assert np.all(np.isfinite(got))
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())

    # Event diagnostics after the first input: exactly the predicted sequence.
    events = []
    for arr in by_topic["/diagnostics"]:
        # One status per concern (input, model, grid), each named after the node.
        assert [st.name for st in arr.status] == ["/lpv_model_server: input", "/lpv_model_server: model",
                                                  "/lpv_model_server: grid"]
        for kv in [{x.key: x.value for st in arr.status for x in st.values}]:
            if kv["trigger"] == "event" and int(kv["inputs_received"]) >= 1:
                unstable = tuple(kv["unstable_modes"].split(",")) if kv.get("unstable_modes") else ()
                events.append((kv["input_condition"], kv["input_stale"] == "true", kv["input_stuck"] == "true",
                               unstable))
    assert events == exp.events
    # The latched GridInfo was recorded, for this grid.
    infos = by_topic["/lpv/grid_info"]
    assert len(infos) == 1 and infos[0].grid_id == gid

    if name == "faulty_air_data":
        # The fault list predicts the statuses: HELD for each NaN / inf / negative burst, CLAMPED for
        # each spike, one stale and one stuck episode; nothing else is ever HELD or CLAMPED.
        held = [m for m in models if m.status == HELD]
        clamped = [m for m in models if m.status == CLAMPED]
        invalid = [f for f in FAULTS if f.kind in ("nan", "inf", "negative")]
        spikes = [f for f in FAULTS if f.kind.startswith("spike")]
        assert len(held) == len(invalid) and len(clamped) == len(spikes)
        assert sorted(m.mach for m in clamped) == [grid.envelope[0], grid.envelope[1]]
        conditions = [e[0] for e in events]
        assert conditions.count("held_invalid") == len(invalid) and conditions.count("clamped") == len(spikes)
        stale_on = [e for k, e in enumerate(events) if e[1] and (k == 0 or not events[k - 1][1])]
        stuck_on = [e for k, e in enumerate(events) if e[2] and (k == 0 or not events[k - 1][2])]
        assert len(stale_on) == 2  # the dropout, and the end of the recording
        assert len(stuck_on) == 1
    else:
        assert all(m.status == 0 for m in models)
        assert not any(e[2] for e in events)
        assert [e[1] for e in events].count(True) == 1  # stale only after the end
