"""Hostile start-up input: every failure is one ``ERROR:`` line and exit code 1, never a traceback;
a grid the loader accepts is either served with finite messages or refused at start.

Each case starts the real node process (``python -m lpv_model_server.ros.node``) in the test's own
ROS domain.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import rosenv
from nodeproc import TIMEOUT, NodeClient, start_node, stop_node, write_grid

from lpv_model_server.io import load_grid, save_grid
from lpv_model_server.schedule import LpvGrid
from lpv_msgs.msg import StateSpaceModel

CONFIG = Path(__file__).resolve().parents[2] / "lpv_model_server" / "config" / "model_server.yaml"

#: An invalid value of its kind for every parameter the node declares (the packaged parameter file
#: lists them all: test_ros_node.py checks that against the node), and a word the error must contain.
INVALID = {
    "grid_file": ("''", "no grid file given"),
    "autostart": ("maybe", "autostart"),
    "mach_topic": ("9mach", "mach_topic '9mach' is not a valid topic name"),
    "input_topic": ("'air data'", "input_topic 'air data' is not a valid topic name"),
    "publish_policy": ("bogus", "publish_policy must be one of"),
    "deadband": ("-1.0", "deadband out of range"),
    "rate_hz": ("0.0", "rate_hz out of range"),
    "out_of_envelope": ("extrapolate", "out_of_envelope must be one of"),
    "excitation": ("chirp", "excitation must be one of"),
    "response_horizon": ("100.0", "response_horizon out of range"),
    "response_dt": ("0.0", "response_dt out of range"),
    "response_rate_hz": ("1000.0", "response_rate_hz out of range"),
    "staleness_timeout": ("-1.0", "staleness_timeout out of range"),
    "stuck_timeout": ("-0.5", "stuck_timeout out of range"),
    "expected_input_rate_min": ("-1.0", "expected_input_rate_min out of range"),
    "expected_input_rate_max": ("-2.0", "expected_input_rate_max out of range"),
    "hardware_id": ("5", "hardware_id"),
    "input_batching": ("sometimes", "input_batching"),
    "input_batch_over": ("-1", "input_batch_over out of range"),
    "qos_depth": ("0", "qos_depth out of range"),
    "spin_mode": ("spinning", "spin_mode must be one of"),
}


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_grid(tmp_path_factory.mktemp("hostile") / "grid.npz")


def one_error(proc: subprocess.Popen[str]) -> str:
    """The node's exit: code 1 and exactly one stderr line, an ``ERROR:`` line (returned)."""
    try:
        _, err = proc.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        raise
    lines = [line for line in err.splitlines() if line.strip()]
    assert proc.returncode == 1 and len(lines) == 1 and lines[0].startswith("ERROR: "), err
    assert "Traceback" not in err
    return lines[0]


def test_the_table_covers_every_declared_parameter() -> None:
    assert set(INVALID) == set(yaml.safe_load(CONFIG.read_text())["/**"]["ros__parameters"])


@pytest.mark.parametrize("name", sorted(INVALID))
def test_every_parameter_with_an_invalid_value(name: str, grid_file: Path, domain_id: int,
                                               tmp_path: Path) -> None:
    value, words = INVALID[name]
    # In a parameter file: an empty string (grid_file, a topic name) cannot be given with -p.
    params = tmp_path / "params.yaml"
    params.write_text(f"/**:\n  ros__parameters:\n    {name}: {value}\n")
    if name == "grid_file":  # (start_node gives grid_file after the file, which would win)
        proc = subprocess.Popen([str(rosenv.VENV_PYTHON), "-m", "lpv_model_server.ros.node", "--ros-args",
                                 "--params-file", str(params)], env=rosenv.ros_env(ROS_DOMAIN_ID=str(domain_id)),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    else:
        proc = start_node(grid_file, domain_id, ros_args=["--params-file", str(params)])
    line = one_error(proc)
    assert words in line, line


def test_invalid_qos_override(grid_file: Path, domain_id: int) -> None:
    line = one_error(start_node(grid_file, domain_id, "qos_overrides./mach.subscription.reliability:=sometimes"))
    assert line.startswith("ERROR: bad parameter") and "reliability" in line


def test_missing_and_broken_parameter_files(grid_file: Path, domain_id: int, tmp_path: Path) -> None:
    missing = tmp_path / "missing.yaml"
    assert "Couldn't parse params file" in one_error(start_node(grid_file, domain_id,
                                                                ros_args=["--params-file", str(missing)]))
    broken = tmp_path / "broken.yaml"
    broken.write_text("lpv_model_server: {ros__parameters: [\n")
    assert str(broken) in one_error(start_node(grid_file, domain_id, ros_args=["--params-file", str(broken)]))
    assert "unknown --ros-args" in one_error(start_node(grid_file, domain_id, ros_args=["--no-such-flag"]))


def _with(grid: LpvGrid, path: Path, **stacks: np.ndarray) -> Path:
    """The grid with some matrix stacks replaced (a valid file: save_grid checksums it)."""
    ms = grid.models
    arrays = {k: np.stack([getattr(m, k) for m in ms]) for k in ("a", "b", "c", "d", "e")}
    arrays.update(stacks)
    m0 = ms[0]
    new = LpvGrid.from_arrays(ms.parameter, arrays["a"], arrays["b"], arrays["c"], arrays["d"], arrays["e"],
                              modes=grid.modes, provenance=grid.provenance, rigid_states=ms.rigid_states,
                              state_names=m0.state_names, input_names=m0.input_names,
                              disturbance_names=m0.disturbance_names, output_names=m0.output_names)
    save_grid(new, path)
    load_grid(path)  # the loader accepts it (without a warning: the test's warnings are errors)
    return path


@pytest.mark.parametrize("case", ["slope overflow", "huge dynamics"])
def test_grid_with_extreme_finite_values_is_refused_at_start(case: str, grid_file: Path, domain_id: int,
                                                             tmp_path: Path) -> None:
    grid = load_grid(grid_file)
    p = grid.parameter.size
    if case == "slope overflow":
        # C alternating between -1e308 and +1e308: each interval's slope (a difference) overflows.
        c = np.stack([(-1.0) ** k * 1e308 * np.ones_like(grid.models[k].c) for k in range(p)])
        path = _with(grid, tmp_path / "grid.npz", c=c)
    else:
        # A of 1e200: the modes' frequencies (products of entries) overflow.
        path = _with(grid, tmp_path / "grid.npz", a=np.stack([np.full_like(m.a, 1e200) for m in grid.models]))
    line = one_error(start_node(path, domain_id))
    assert str(path) in line and "not servable" in line, line


def test_grid_with_huge_finite_feedthrough_is_served(grid_file: Path, domain_id: int, ros_context: Any,
                                                     tmp_path: Path) -> None:
    # Every D entry 1e308 (the file of the issue): the sum over the entries overflows, the entries do
    # not; the node serves them as they are and every message is finite.
    grid = load_grid(grid_file)
    path = _with(grid, tmp_path / "grid.npz", d=np.stack([np.full_like(m.d, 1e308) for m in grid.models]))
    client = NodeClient(ros_context, start_node(path, domain_id, "deadband:=0.0"))
    try:
        client.wait_ready()
        for mach in (0.6, 0.7, 0.95):
            msg = client.send(mach)
            assert msg.status in (StateSpaceModel.STATUS_OK, StateSpaceModel.STATUS_CLAMPED)
            assert np.all(np.asarray(msg.d) == 1e308) and np.all(np.isfinite(np.asarray(msg.a)))
        client.wait_for(lambda: bool(client.responses), "a wing-tip response")
        assert all(np.all(np.isfinite(np.asarray(r.bending))) for r in client.responses)
    finally:
        client.node.destroy_node()
        code, err = stop_node(client.proc)
    assert code == 0 and "Traceback" not in err, err


def test_a_failing_publication_never_ends_the_node(domain_id: int, ros_context: Any, tmp_path: Path) -> None:
    # A grid without a disturbance input and the gust excitation: every wing-tip response fails (a gust
    # needs a disturbance).  The node reports it on /diagnostics (model status ERROR, counted) and goes
    # on serving models.
    from synthetic import make_smooth_set

    from lpv_model_server.pipeline import build_grid

    ms, _ = make_smooth_set(p=10, m=5, nw=0, seed=3)
    path = tmp_path / "no_gust.npz"
    save_grid(build_grid(ms, delta=0.5, n_modes=3).grid, path)
    client = NodeClient(ros_context, start_node(path, domain_id, "deadband:=0.0", "excitation:=gust"))
    try:
        client.wait_ready()
        client.send(0.6)

        def failed() -> bool:
            return any(st.level == b"\x02" and "wing-tip response failed" in st.message
                       for arr in client.diagnostics for st in arr.status if st.name.endswith(": model"))

        client.wait_for(failed, "the model status reporting the failed response")
        for mach in (0.65, 0.7, 0.75):
            assert client.send(mach).mach == mach
        assert not client.responses and client.proc.poll() is None
    finally:
        client.node.destroy_node()
        code, err = stop_node(client.proc)
    assert code == 0 and "Traceback" not in err, err
