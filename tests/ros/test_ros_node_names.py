"""Mode names on the wire: the node (a separate process on loopback DDS) publishes the grid's mode
names in ``lpv_msgs/ModeInfo.name`` and names the unstable modes in its diagnostics; the flight report
of a replayed bag labels its damping curves with them.  The default (gtm-like) grid is named from the
physics ("torsion 1"); a set without names gets "mode k (w rad/s)"."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv
from independent import checked_build
from nodeproc import NodeClient, diagnostic_values, start_node, stop_node
from synthetic import make_smooth_set

from lpv_model_server.cli.grid import main
from lpv_model_server.io import load_grid, save_grid
from lpv_model_server.pipeline import summary
from lpv_model_server.report.flight import fig_damping, read_flight, write_flight_report
from lpv_model_server.ros.replay import replay


@pytest.fixture(scope="module")
def named_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The grid of the README's main job (scripts/demo.sh's settings) on the named default set."""
    out = tmp_path_factory.mktemp("named")
    assert main(["generate", "--preset", "gtm-like", "-o", str(out / "models.npz"), "--quiet"]) == 0
    assert main(["build", str(out / "models.npz"), "--norm", "h2", "--delta", "20", "--criterion", "optimal",
                 "--modes", "6", "-o", str(out / "grid.npz"), "--quiet"]) == 0
    return out / "grid.npz"


def _serve(grid: Path, domain_id: int, context: Any, machs: list[float]) -> tuple[list[Any], NodeClient]:
    client = NodeClient(context, start_node(grid, domain_id, "deadband:=0.0"))
    try:
        client.wait_ready()
        return [client.send(m) for m in machs], client
    except BaseException:
        client.node.destroy_node()
        stop_node(client.proc)
        raise


def test_the_node_publishes_the_physical_names_and_names_the_unstable_mode(named_grid: Path, domain_id: int,
                                                                           ros_context: Any) -> None:
    grid = load_grid(named_grid)
    labels = grid.mode_labels
    assert labels[0] == "rigid" and "torsion 1" in labels and len(labels) == 7
    (stable, unstable), client = _serve(named_grid, domain_id, ros_context, [0.5, 0.85])
    try:
        assert [m.name for m in stable.modes] == list(labels) == [m.name for m in unstable.modes]
        assert [m.aligned_index for m in stable.modes] == [max(d.aligned_index, 0) for d in grid.modes]
        assert not any(m.unstable for m in stable.modes)
        # past the flutter onset (Mach 0.775) the flutter mode, torsion 1, is unstable
        flutter = [m.name for m in unstable.modes if m.unstable]
        assert "torsion 1" in flutter and all(m.damping_ratio < 0 for m in unstable.modes if m.unstable)

        def named_in_diagnostics() -> bool:
            return any(diagnostic_values(d).get("unstable_modes") == ",".join(flutter) for d in client.diagnostics)

        client.wait_for(named_in_diagnostics, "a diagnostic naming the unstable modes")
        messages = [st.message for d in client.diagnostics for st in d.status]
        assert f"unstable modes at this Mach: {', '.join(flutter)}" in messages
    finally:
        client.node.destroy_node()
        code, err = stop_node(client.proc)
        assert code == 0 and "Traceback" not in err, err


def test_a_grid_without_names_is_published_with_index_and_frequency(tmp_path: Path, domain_id: int,
                                                                   ros_context: Any) -> None:
    ms, _ = make_smooth_set(p=10, m=5, unstable_mode=True)
    res = checked_build(ms, delta=0.5, n_modes=3)
    path = tmp_path / "grid.npz"
    save_grid(res.grid, path)
    # the names the build computed (from the aligned eigenvalues) and the node's (from the file's blocks)
    want = ["rigid", *summary(res)["retained_mode_names"]]
    assert all(n.startswith("mode ") and n.endswith(" rad/s)") for n in want[1:])
    (msg,), client = _serve(path, domain_id, ros_context, [0.6])
    try:
        assert [m.name for m in msg.modes] == want
    finally:
        client.node.destroy_node()
        code, err = stop_node(client.proc)
        assert code == 0 and "Traceback" not in err, err


def test_the_flight_report_of_a_replay_names_the_modes(named_grid: Path, tmp_path: Path, domain_id: int) -> None:
    grid = load_grid(named_grid)
    res = replay(named_grid, rosenv.ROOT / "bags" / "accel_climb", tmp_path / "out", rate=4.0,
                 node_params={"deadband": 0.0005, "qos_depth": 1000}, timeout=60.0)
    rec = read_flight(res.output)
    assert rec.mode_names == list(grid.mode_labels)
    ax = fig_damping(rec).axes[0]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [*grid.mode_labels, "least damping ratio"]
    write_flight_report(res.output, tmp_path / "report")
    summary_js = json.loads((tmp_path / "report" / "flight_summary.json").read_text())
    onset = summary_js["first_unstable"]
    assert onset is not None and "torsion 1" in onset["modes"] and 0.76 < onset["mach"] < 0.79
