"""The launch file's arguments (namespace, use_sim_time, params_file, log_level, grid_file), checked
without the ``launch`` and ``launch_ros`` packages, which are not on PyPI (so ``ros2 launch`` cannot
run here).

The launch file is read as a syntax tree (never executed): its declared arguments, their defaults and
the one ``Node`` action with every ``LaunchConfiguration`` it uses.  Then the command that
launch_ros's ``Node`` action runs for given argument values is formed as launch_ros does it (the
executable found under the package's ``lib/<package>`` of the ament index, the action's
``arguments``, then ``--ros-args -r __node:=<name> -r __ns:=/<namespace>`` and one ``--params-file``
per entry of ``parameters``, a dictionary written to a YAML file under ``/**: ros__parameters``), and
that command is run: the real node, on real DDS, must then have the namespace, the simulated clock,
the parameter file's values and the log level that the arguments asked for.

What this does not check: launch's own evaluation of the substitutions (on a ROS 2 Jazzy machine,
``ros2 launch lpv_model_server model_server.launch.py grid_file:=...`` does that).
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import rclpy
import yaml
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv
from nodeproc import TIMEOUT, stop_node, write_grid

LAUNCH_FILE = rosenv.ROOT / "lpv_model_server" / "launch" / "model_server.launch.py"
PACKAGE = "lpv_model_server"


class Arg(NamedTuple):
    """``LaunchConfiguration(name)``: the value of a launch argument."""

    name: str


class Typed(NamedTuple):
    """``ParameterValue(value, value_type=...)``."""

    value: Any
    value_type: str


class Call(NamedTuple):
    """A launch action (``DeclareLaunchArgument``, ``Node``, ``LaunchDescription``) with its arguments."""

    name: str
    args: list[Any]
    kwargs: dict[str, Any]


def _evaluate(node: ast.expr, names: dict[str, Any]) -> Any:
    """The value of one expression of the launch file, for the few forms it may use (else a failure)."""
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.List):
        return [_evaluate(e, names) for e in node.elts]
    if isinstance(node, ast.Dict):
        return {_evaluate(k, names): _evaluate(v, names) for k, v in zip(node.keys, node.values, strict=True)
                if k is not None}
    if isinstance(node, ast.Name) and node.id in names:
        return names[node.id]
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):  # pathlib's /
        return Path(_evaluate(node.left, names)) / _evaluate(node.right, names)
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
        args = [_evaluate(a, names) for a in node.args]
        kwargs = {k.arg: _evaluate(k.value, names) for k in node.keywords if k.arg is not None}
        func = node.func.id
        if func == "LaunchConfiguration":
            return Arg(*args)
        if func == "ParameterValue":
            return Typed(args[0], kwargs["value_type"])
        if func == "get_package_share_directory":
            return get_package_share_directory(*args)
        if func in ("Path", "str"):
            return str(args[0]) if func == "str" else Path(args[0])
        if func in ("DeclareLaunchArgument", "Node", "LaunchDescription"):
            return Call(func, args, kwargs)
    raise AssertionError(f"{LAUNCH_FILE.name}:{node.lineno}: a construct this test does not read: "
                         f"{ast.unparse(node)[:80]}")


def read_launch_file() -> Call:
    """The LaunchDescription that ``generate_launch_description`` returns, read from its syntax tree."""
    tree = ast.parse(LAUNCH_FILE.read_text(encoding="utf-8"))
    (fn,) = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"]
    names: dict[str, Any] = {"bool": "bool"}
    for stmt in fn.body:
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name):
            names[stmt.targets[0].id] = _evaluate(stmt.value, names)
        elif isinstance(stmt, ast.Return) and stmt.value is not None:
            result = _evaluate(stmt.value, names)
            assert isinstance(result, Call) and result.name == "LaunchDescription"
            return result
        elif not (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)):  # (a docstring)
            raise AssertionError(f"{LAUNCH_FILE.name}:{stmt.lineno}: a statement this test does not read")
    raise AssertionError("generate_launch_description returns nothing")


def _used(value: Any) -> set[str]:
    """The launch arguments a value refers to."""
    if isinstance(value, Arg):
        return {value.name}
    if isinstance(value, Typed):
        return _used(value.value)
    if isinstance(value, list | tuple):
        return set().union(*(_used(v) for v in value)) if value else set()
    if isinstance(value, dict):
        return _used(list(value.values()))
    if isinstance(value, Call):
        return _used([*value.args, *value.kwargs.values()])
    return set()


def _substitute(value: Any, given: dict[str, str]) -> Any:
    """A value with every launch argument replaced (``ParameterValue`` of ``bool``: YAML's reading)."""
    if isinstance(value, Arg):
        return given[value.name]
    if isinstance(value, Typed):
        text = _substitute(value.value, given)
        assert value.value_type == "bool", value
        parsed = yaml.safe_load(text)
        assert isinstance(parsed, bool), f"{text!r} is not a bool"
        return parsed
    if isinstance(value, list):
        return [_substitute(v, given) for v in value]
    if isinstance(value, dict):
        return {k: _substitute(v, given) for k, v in value.items()}
    return value


def launch_command(description: Call, given: dict[str, str], tmp: Path) -> list[str]:
    """The command launch_ros's Node action runs for the launch arguments ``given`` (defaults filled in)."""
    declared = {c.args[0]: c.kwargs.get("default_value") for c in description.args[0]
                if c.name == "DeclareLaunchArgument"}
    values = {name: given.get(name, default) for name, default in declared.items()}
    missing = [name for name, v in values.items() if v is None]
    assert not missing, f"no value for the launch arguments {missing}"
    (node,) = [c for c in description.args[0] if c.name == "Node"]
    kw = node.kwargs
    executable = Path(get_package_prefix(kw["package"])) / "lib" / kw["package"] / kw["executable"]
    namespace = str(_substitute(kw.get("namespace", ""), values))
    cmd = [str(executable), *[str(a) for a in _substitute(kw.get("arguments", []), values)], "--ros-args",
           "-r", f"__node:={kw['name']}", "-r", f"__ns:={namespace if namespace.startswith('/') else '/' + namespace}"]
    for k, entry in enumerate(_substitute(kw.get("parameters", []), values)):
        if isinstance(entry, dict):
            path = tmp / f"launch_params_{k}.yaml"
            path.write_text(yaml.safe_dump({"/**": {"ros__parameters": entry}}), encoding="utf-8")
            entry = path
        cmd += ["--params-file", str(entry)]
    return cmd


def test_the_launch_file_declares_and_uses_its_arguments() -> None:
    description = read_launch_file()
    declared = {c.args[0]: c for c in description.args[0] if c.name == "DeclareLaunchArgument"}
    assert set(declared) == {"grid_file", "namespace", "use_sim_time", "params_file", "log_level"}
    assert all(c.kwargs.get("description") for c in declared.values())
    defaults = {name: c.kwargs.get("default_value") for name, c in declared.items()}
    assert defaults["grid_file"] is None  # required
    assert defaults["namespace"] == "" and defaults["use_sim_time"] == "false" and defaults["log_level"] == "info"
    # The default parameter file is the packaged one, installed into the package's share directory.
    packaged = Path(get_package_share_directory(PACKAGE)) / "config" / "model_server.yaml"
    assert defaults["params_file"] == str(packaged) and packaged.is_file()
    assert packaged.read_text() == (rosenv.ROOT / PACKAGE / "config" / "model_server.yaml").read_text()
    assert set(yaml.safe_load(packaged.read_text())) == {"/**"}  # any namespace
    (node,) = [c for c in description.args[0] if c.name == "Node"]
    assert node.kwargs["package"] == PACKAGE and node.kwargs["executable"] == "model_server"
    # Every argument reaches the node, and the node uses no undeclared one.
    assert _used(node) == set(declared)
    executable = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / "model_server"
    assert executable.is_file(), "ros2 run / launch_ros look for the executable there"


def _run(cmd: list[str], domain_id: int, context: Any, fqn: str, names: list[str]) -> tuple[dict[str, Any], str]:
    """Run ``cmd``; the node ``fqn``'s values of the parameters ``names`` (GetParameters) once its model
    topic ``<namespace>/lpv/model`` exists; then SIGINT: the values and what the node wrote to stderr.

    The node's stderr goes to a file, not a pipe: at ``--log-level debug`` rcl and the middleware write about
    7 kB/s, so a pipe read only at the end (64 KiB) would fill within seconds and stall the node in a write."""
    log = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(cmd, env=rosenv.ros_env(ROS_DOMAIN_ID=str(domain_id)), stdout=subprocess.DEVNULL,
                            stderr=log, text=True)
    node = rclpy.create_node("lpv_test_launch", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + TIMEOUT

    def until(cond: Callable[[], bool], what: str) -> None:
        while not cond():
            assert proc.poll() is None, f"the node exited while waiting for {what}: {_text(log)}"
            assert time.monotonic() < deadline, f"timed out waiting for {what}"
            executor.spin_once(timeout_sec=0.05)

    try:
        client = node.create_client(GetParameters, f"{fqn}/get_parameters")
        until(client.service_is_ready, f"the parameter service of {fqn}")
        future = client.call_async(GetParameters.Request(names=names))
        until(future.done, "the GetParameters response")
        values = {n: Parameter.from_parameter_msg(ParameterMsg(name=n, value=v)).value
                  for n, v in zip(names, future.result().values, strict=True)}
        topic = fqn.rsplit("/", 1)[0] + "/lpv/model"
        until(lambda: topic in dict(node.get_topic_names_and_types()), f"the topic {topic}")
    finally:
        node.destroy_node()
        code, _ = stop_node(proc)
        err = _text(log)
        log.close()
    assert code == 0 and "Traceback" not in err, err
    return values, err


def _text(log: Any) -> str:
    """Everything written to the temporary file ``log`` so far."""
    log.seek(0)
    return str(log.read())


def test_the_launch_arguments_reach_the_node(tmp_path: Path, domain_id: int, ros_context: Any) -> None:
    grid = write_grid(tmp_path / "grid.npz")
    params_file = tmp_path / "flight.yaml"
    params_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"deadband": 0.0125,
                                                                      "hardware_id": "launch-test"}}}))
    cmd = launch_command(read_launch_file(), {"grid_file": str(grid), "namespace": "flight1",
                                              "use_sim_time": "true", "params_file": str(params_file),
                                              "log_level": "debug"}, tmp_path)
    got, err = _run(cmd, domain_id, ros_context, "/flight1/lpv_model_server",
                    ["use_sim_time", "grid_file", "deadband", "hardware_id", "autostart"])
    assert got == {"use_sim_time": True, "grid_file": str(grid), "deadband": 0.0125, "hardware_id": "launch-test",
                   "autostart": True}
    assert "[DEBUG]" in err  # log_level debug


def test_the_default_arguments_and_a_quieter_log_level(tmp_path: Path, domain_id: int, ros_context: Any) -> None:
    """Only grid_file and log_level given: the packaged parameters, no namespace, the system clock;
    with log_level warn the node's INFO start-up line is not printed."""
    grid = write_grid(tmp_path / "grid.npz")
    cmd = launch_command(read_launch_file(), {"grid_file": str(grid), "log_level": "warn"}, tmp_path)
    assert "__ns:=/" in cmd
    got, err = _run(cmd, domain_id, ros_context, "/lpv_model_server", ["use_sim_time", "deadband"])
    packaged = yaml.safe_load((rosenv.ROOT / PACKAGE / "config" / "model_server.yaml").read_text())
    assert got == {"use_sim_time": False, "deadband": packaged["/**"]["ros__parameters"]["deadband"]}
    assert "[INFO]" not in err and "[DEBUG]" not in err
