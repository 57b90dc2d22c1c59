#!/usr/bin/env bash
# The whole check: set-up, ruff, mypy on the package, then the test suite.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
bash scripts/setup.sh
# ROS 2 libraries must be on the loader path before the interpreter starts (tests/ros need them).
source scripts/ros_env.sh
v="$here/.venv/bin"
echo "[test] ruff" >&2
"$v/ruff" check lpv_model_server tests bench scripts
echo "[test] mypy" >&2
"$v/mypy" lpv_model_server/lpv_model_server
echo "[test] pytest" >&2
"$v/pytest" "$@"
