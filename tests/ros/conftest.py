"""Fixtures of the ROS 2 tests: real rclpy on loopback DDS, in a ROS domain of this process's own.

These tests need the ROS environment from before the interpreter starts (the dynamic loader reads
LD_LIBRARY_PATH only then): run them through ``bash scripts/test.sh``, or ``source
scripts/ros_env.sh`` first.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

# The helper module next to this file (pytest runs with --import-mode=importlib, which adds no test
# folder to sys.path).
sys.path.insert(0, str(Path(__file__).resolve().parent))

import rosenv

_problems = rosenv.missing()
if _problems:
    raise RuntimeError(
        "the ROS tests need the ROS environment from the start of the process: "
        + "; ".join(_problems)
        + ". Run them with `bash scripts/test.sh`, or `source scripts/ros_env.sh` before pytest."
    )

# Claimed at import, before any test can create a context, and published to subprocesses.
DOMAIN_ID = rosenv.claim_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)


@pytest.fixture(scope="session")
def domain_id() -> int:
    """The ROS_DOMAIN_ID this test process holds."""
    return DOMAIN_ID


@pytest.fixture
def ros_context(domain_id: int) -> Iterator[Any]:
    """An initialised rclpy context on this process's domain, shut down after the test."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        yield context
    finally:
        context.try_shutdown()


def pytest_configure(config: pytest.Config) -> None:
    # rosidl_parser (imported by the generated message modules) imports lark-parser 0.12, the 'lark'
    # its wheel asks for, which imports the stdlib modules that Python 3.11 deprecates.
    for module in ("sre_parse", "sre_constants"):
        config.addinivalue_line("filterwarnings", f"ignore:module '{module}' is deprecated:DeprecationWarning")
