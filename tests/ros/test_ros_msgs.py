"""lpv_msgs as built by colcon: the Python types import, their fields are exactly those specified,
and a process started with rosenv.ros_env() and the venv's python can use them."""

from __future__ import annotations

import os
import subprocess

import rosenv

from lpv_msgs.msg import GridInfo, ModeInfo, StateSpaceModel, WingTipResponse
from lpv_msgs.srv import GetModel

SEQ_D = "sequence<double>"
SEQ_S = "sequence<string>"

STATE_SPACE_MODEL = {
    "header": "std_msgs/Header",
    "mach": "double",
    "n_states": "uint32",
    "n_inputs": "uint32",
    "n_disturbances": "uint32",
    "n_outputs": "uint32",
    **{k: SEQ_D for k in ("a", "b", "e", "c", "d")},
    **{k: SEQ_D for k in ("da_dmach", "db_dmach", "de_dmach", "dc_dmach", "dd_dmach")},
    **{k: SEQ_S for k in ("state_names", "input_names", "disturbance_names", "output_names")},
    "lower_index": "uint32",
    "upper_index": "uint32",
    "weight": "double",
    "modes": "sequence<lpv_msgs/ModeInfo>",
    "grid_id": "string",
    "status": "uint8",
}
MODE_INFO = {
    "name": "string",
    "aligned_index": "uint32",
    "natural_frequency": "double",
    "damping_ratio": "double",
    "unstable": "boolean",
}
WING_TIP_RESPONSE = {
    "header": "std_msgs/Header",
    "mach": "double",
    "excitation": "string",
    "dt": "double",
    "time": SEQ_D,
    "station_names": SEQ_S,
    "station_positions": SEQ_D,
    **{k: SEQ_D for k in ("bending", "bending_rate", "torsion", "torsion_rate")},
}
GRID_INFO = {
    "grid_id": "string",
    "retained_mach": SEQ_D,
    "retained_modes": "sequence<uint32>",
    "norm": "string",
    "delta": "double",
    "sigma": "double",
    "provenance": "string",
}


def test_fields_are_exactly_the_specified_ones_in_order() -> None:
    for cls, want in ((StateSpaceModel, STATE_SPACE_MODEL), (ModeInfo, MODE_INFO),
                      (WingTipResponse, WING_TIP_RESPONSE), (GridInfo, GRID_INFO)):
        assert list(cls.get_fields_and_field_types().items()) == list(want.items()), cls.__name__


def test_status_constants() -> None:
    assert (StateSpaceModel.STATUS_OK, StateSpaceModel.STATUS_CLAMPED, StateSpaceModel.STATUS_HELD) == (0, 1, 2)
    assert StateSpaceModel().status == StateSpaceModel.STATUS_OK


def test_get_model_service() -> None:
    assert GetModel.Request.get_fields_and_field_types() == {"mach": "double"}
    assert list(GetModel.Response.get_fields_and_field_types().items()) == [
        ("success", "boolean"), ("message", "string"), ("model", "lpv_msgs/StateSpaceModel")]
    response = GetModel.Response(success=True, model=StateSpaceModel(mach=0.7, status=StateSpaceModel.STATUS_CLAMPED))
    assert response.model.status == StateSpaceModel.STATUS_CLAMPED


def test_a_subprocess_with_ros_env_uses_the_workspace() -> None:
    code = (
        "import os, rclpy\n"
        "from rclpy.serialization import serialize_message\n"
        "from lpv_msgs.msg import StateSpaceModel, ModeInfo\n"
        "m = StateSpaceModel(modes=[ModeInfo(name='bending_1')], status=StateSpaceModel.STATUS_HELD)\n"
        "print(len(serialize_message(m)), os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'],"
        " os.environ['RMW_IMPLEMENTATION'], rclpy.get_rmw_implementation_identifier())\n"
    )
    # From a bare environment, so that only what ros_env.sh sets can make this work.
    env = rosenv.ros_env({"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/")}, ROS_DOMAIN_ID="0")
    out = subprocess.run([str(rosenv.VENV_PYTHON), "-c", code], env=env, capture_output=True, text=True,
                         timeout=60, check=False)
    assert out.returncode == 0, out.stderr
    size, discovery, rmw, rmw_live = out.stdout.split()
    assert int(size) > 0
    assert (discovery, rmw, rmw_live) == ("LOCALHOST", "rmw_fastrtps_cpp", "rmw_fastrtps_cpp")
