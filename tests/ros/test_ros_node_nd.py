"""The node on a Mach x altitude grid, on real DDS: one Float64 topic per axis and the stamped input,
every model equal to ``LpvGrid.evaluate`` to 1e-12 (matrices, the slopes with respect to both axes,
the cell and its weights), per-axis clamping, GetModel by name, GridInfo axes."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from nodeproc import NodeClient, assert_is_evaluation, start_node, stop_node, write_grid_2d

from lpv_model_server.io import grid_id, load_grid
from lpv_msgs.msg import GridInfo, SchedulingInput, StateSpaceModel
from lpv_msgs.srv import GetModel

OK, CLAMPED, HELD = StateSpaceModel.STATUS_OK, StateSpaceModel.STATUS_CLAMPED, StateSpaceModel.STATUS_HELD


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_grid_2d(tmp_path_factory.mktemp("nd") / "grid.npz")


@pytest.fixture
def client(grid_file: Path, domain_id: int, ros_context: Any) -> Any:
    c = NodeClient(ros_context, start_node(grid_file, domain_id, "deadband:=0.0", "input_batching:=false"))
    c.wait_ready()
    yield c
    c.node.destroy_node()
    code, err = stop_node(c.proc)
    assert code == 0 and "Traceback" not in err, err


def test_per_axis_topics_serve_the_multilinear_model(client: Any, grid_file: Path) -> None:
    grid = load_grid(grid_file)
    # (the reduction keeps a tensor sub-grid with inner points on both axes: interpolation inside cells)
    assert grid.parameter_names == ("mach", "altitude") and min(len(v) for v in grid.grid.values) >= 3
    alt = client.node.create_publisher(Float64, "altitude", QoSProfile(depth=10))
    client.wait_for(lambda: alt.get_subscription_count() > 0, "the node's altitude subscription")
    # Mach alone: no altitude yet, so nothing to serve (an invalid point: no model).
    client.publish(0.62)
    n = len(client.models)
    # (best effort: the node's reader may match this publisher after it matched the reader, so repeat the
    # value until the node has it)
    client.wait_for(lambda: (alt.publish(Float64(data=3000.0)), len(client.models) > n)[1],
                    "the first model (both axes known)")
    first = client.models[n]
    assert first.status == OK and list(first.parameter_names) == ["mach", "altitude"]
    assert list(first.parameter_units) == ["1", "m"] and first.mach == 0.62
    assert len(first.da_dmach) == 0 and len(first.da_dparameters) == 2 * first.n_states ** 2
    assert_is_evaluation(first, grid.evaluate((0.62, 3000.0)))
    rng = np.random.default_rng(7)
    for mach, h in zip(rng.uniform(0.5, 0.85, 6), rng.uniform(0.0, 10000.0, 6), strict=True):
        m1 = client.send(float(mach))  # the latest altitude with the new Mach
        assert_is_evaluation(m1, grid.evaluate((float(mach), 3000.0 if m1 is first else m1.parameters[1])))
        n = len(client.models)
        alt.publish(Float64(data=float(h)))
        client.wait_for(lambda n=n: len(client.models) > n, "the model after an altitude")
        assert_is_evaluation(client.models[n], grid.evaluate((float(mach), float(h))))
    # Outside on one axis: clamped on that axis only.
    n = len(client.models)
    alt.publish(Float64(data=12500.0))
    client.wait_for(lambda: len(client.models) > n, "the clamped model")
    clamped = client.models[n]
    assert clamped.status == CLAMPED and clamped.parameters[1] == 10000.0
    assert clamped.requested_parameters[1] == 12500.0
    assert_is_evaluation(clamped, grid.evaluate(tuple(clamped.requested_parameters), out_of_envelope="clamp"))


def test_stamped_input_by_name_in_any_order(client: Any, grid_file: Path) -> None:
    grid = load_grid(grid_file)
    pub = client.node.create_publisher(SchedulingInput, "lpv/scheduling_input", QoSProfile(depth=10))
    client.wait_for(lambda: pub.get_subscription_count() > 0, "the node's stamped-input subscription")
    msg = SchedulingInput(names=["altitude", "mach"], values=[6500.0, 0.71])
    msg.header.stamp.sec = 1_780_000_123
    n = len(client.models)
    pub.publish(msg)
    client.wait_for(lambda: len(client.models) > n, "the model of the stamped input")
    got = client.models[n]
    assert got.header.stamp.sec == 1_780_000_123
    assert_is_evaluation(got, grid.evaluate({"mach": 0.71, "altitude": 6500.0}))
    n = len(client.models)
    pub.publish(SchedulingInput(names=["mach"], values=[0.72]))  # an axis missing: invalid, held
    client.wait_for(lambda: len(client.models) > n, "the held model")
    assert client.models[n].status == HELD and tuple(client.models[n].parameters) == (0.71, 6500.0)


def test_get_model_and_grid_info(client: Any, grid_file: Path) -> None:
    grid = load_grid(grid_file)
    res = client.call(client.get_model_srv, GetModel.Request(parameter_names=["altitude", "mach"],
                                                             parameters=[2000.0, 0.8]), "GetModel")
    assert res.success and res.status == OK
    assert_is_evaluation(res.model, grid.evaluate((0.8, 2000.0)))
    res = client.call(client.get_model_srv, GetModel.Request(parameter_names=["mach", "altitude"],
                                                             parameters=[0.95, -50.0]), "GetModel outside")
    assert res.success and res.status == CLAMPED and tuple(res.model.parameters) == (0.85, 0.0)
    res = client.call(client.get_model_srv, GetModel.Request(mach=0.7), "GetModel by mach alone")
    assert not res.success and "by name" in res.message
    infos: list[GridInfo] = []
    client.node.create_subscription(GridInfo, "lpv/grid_info", infos.append,
                                    QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                               durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client.wait_for(lambda: bool(infos), "the latched GridInfo")
    info = infos[0]
    assert info.grid_id == grid_id(grid)
    assert [(a.name, a.unit, list(a.values)) for a in info.axes] == [
        (n, u, list(v)) for n, u, v in zip(grid.parameter_names, ("1", "m"), grid.grid.values, strict=True)]
    assert list(info.retained_mach) == list(grid.grid.values[0])
