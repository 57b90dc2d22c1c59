"""The ROS 2 environment of the project, for tests that start ROS processes.

``scripts/ros_env.sh`` is the one description of what a process needs to use the colcon workspace
``ros2_ws/install`` with the venv's python; :func:`ros_env` evaluates that file with bash and returns
the result as a dict, to pass as ``env=`` to :mod:`subprocess`. Start such subprocesses with
:data:`VENV_PYTHON` (the ROS wheels' ``.pth`` hook re-executes that interpreter with their library
path), never with a bare ``python3``.

:func:`claim_domain_id` gives the calling process a ``ROS_DOMAIN_ID`` that no other process on this
machine holds through this function (other sessions run tests at the same time), so tests see only
their own nodes.
"""

from __future__ import annotations

import fcntl
import os
import subprocess
from collections.abc import Mapping
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ENV_SCRIPT = ROOT / "scripts" / "ros_env.sh"
VENV_PYTHON = ROOT / ".venv" / "bin" / "python"
INSTALL = ROOT / "ros2_ws" / "install"

#: Variables that ros_env.sh must set for the ROS tests to mean anything.
REQUIRED = ("AMENT_PREFIX_PATH", "PYTHONPATH", "LD_LIBRARY_PATH", "RMW_IMPLEMENTATION", "ROS_AUTOMATIC_DISCOVERY_RANGE")

# Domain ids handed out by claim_domain_id: clear of 0 (the default) and of the low ids people use by
# hand, and within 0..101, the range whose DDS ports are valid on Linux.
_DOMAIN_RANGE = range(30, 100)
_LOCK_DIR = Path(os.environ.get("TMPDIR", "/tmp")) / "lpv_ros_domain_ids"
_held: dict[int, int] = {}  # domain id -> open lock file descriptor, held until the process exits

# Set by bash itself, not by ros_env.sh: meaningless (or wrong) in another process.
_SHELL_VARS = frozenset({"_", "SHLVL", "PWD", "OLDPWD"})


@cache
def _evaluated(base: tuple[tuple[str, str], ...]) -> tuple[tuple[str, str], ...]:
    out = subprocess.run(
        ["bash", "-c", 'set -euo pipefail; source "$1"; env -0', "ros_env", str(ENV_SCRIPT)],
        env=dict(base), check=True, capture_output=True,
    ).stdout
    pairs = (item.split(b"=", 1) for item in out.split(b"\0") if item)
    return tuple((k.decode(), v.decode()) for k, v in pairs if k.decode() not in _SHELL_VARS)


def ros_env(base: Mapping[str, str] | None = None, **extra: str) -> dict[str, str]:
    """The environment of a process that uses ros2_ws/install with the venv's python.

    ``base`` (default: this process's environment) is what ``scripts/ros_env.sh`` is sourced on;
    ``extra`` is set on top, e.g. ``ros_env(ROS_DOMAIN_ID=str(claim_domain_id()))``.
    """
    env = dict(_evaluated(tuple(sorted((os.environ if base is None else base).items()))))
    env.update(extra)
    return env


def missing() -> list[str]:
    """What this process lacks of the ROS environment (empty when it was started with it)."""
    problems = [f"{k} is not set" for k in REQUIRED if not os.environ.get(k)]
    if not (INSTALL / "lpv_msgs" / "share" / "lpv_msgs" / "package.xml").is_file():
        problems.append(f"{INSTALL}/lpv_msgs is not built (run: bash scripts/setup_ros.sh)")
    elif str(INSTALL / "lpv_msgs" / "lib") not in os.environ.get("LD_LIBRARY_PATH", "").split(os.pathsep):
        problems.append("LD_LIBRARY_PATH lacks ros2_ws/install/lpv_msgs/lib")
    return problems


def claim_domain_id() -> int:
    """A ROS_DOMAIN_ID for this process alone, held (by a file lock) until the process exits.

    Repeated calls return the same id.
    """
    if _held:
        return next(iter(_held))
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    start = os.getpid() % len(_DOMAIN_RANGE)  # spread the first tries of concurrent processes
    for k in range(len(_DOMAIN_RANGE)):
        domain = _DOMAIN_RANGE[(start + k) % len(_DOMAIN_RANGE)]
        fd = os.open(_LOCK_DIR / f"{domain}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _held[domain] = fd
        return domain
    raise RuntimeError(f"every ROS_DOMAIN_ID in {_DOMAIN_RANGE} is held by another process")
