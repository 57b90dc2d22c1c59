# Source this file (bash): `source scripts/ros_env.sh`. It sets what a process needs to use the
# colcon workspace ros2_ws/install (built by scripts/setup_ros.sh) with the project venv's python,
# the way /opt/ros/jazzy/setup.bash + install/setup.bash would on a ROS 2 machine.
# tests/ros/rosenv.py reads the environment from this file, so it is the one place that says it.
#
# Start ROS processes with .venv/bin/python (first on PATH after this): the ROS wheels install a .pth
# hook that re-executes that interpreter with LD_LIBRARY_PATH extended by the wheels' library folders.
_lpv_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_lpv_venv="$_lpv_root/.venv"
_lpv_install="$_lpv_root/ros2_ws/install"

# Prepend $2 to the :-separated variable named $1, once.
_lpv_prepend() {
  local cur="${!1:-}"
  case ":$cur:" in
    *":$2:"*) ;;
    *) export "$1=$2${cur:+:$cur}" ;;
  esac
}

# The underlay is the venv (the wheels install their share/ and lib/ there); the overlays are the
# workspace's packages. Replaced, not extended: an /opt/ros underlay must not mix with the wheels.
export AMENT_PREFIX_PATH="$_lpv_venv"
export CMAKE_PREFIX_PATH="$_lpv_venv"
_lpv_prepend LD_LIBRARY_PATH "$_lpv_venv/lib"
_lpv_prepend PATH "$_lpv_venv/bin"
for _lpv_pkg in "$_lpv_install"/*/; do
  _lpv_pkg="${_lpv_pkg%/}"
  _lpv_name="$(basename "$_lpv_pkg")"
  if [ ! -f "$_lpv_pkg/share/$_lpv_name/package.xml" ]; then
    continue
  fi
  export AMENT_PREFIX_PATH="$_lpv_pkg:$AMENT_PREFIX_PATH"
  export CMAKE_PREFIX_PATH="$_lpv_pkg:$CMAKE_PREFIX_PATH"
  if compgen -G "$_lpv_pkg/lib/*.so*" > /dev/null; then
    _lpv_prepend LD_LIBRARY_PATH "$_lpv_pkg/lib"
  fi
  # lpv_model_server's Python code comes from the venv's editable install of the source tree, so an
  # edit is live without a rebuild; its copy in install/ is left off PYTHONPATH so it cannot shadow it.
  if [ "$_lpv_name" = lpv_model_server ]; then
    continue
  fi
  for _lpv_sp in "$_lpv_pkg"/lib/python3*/site-packages "$_lpv_pkg"/local/lib/python3*/dist-packages; do
    if [ -d "$_lpv_sp" ]; then
      _lpv_prepend PYTHONPATH "$_lpv_sp"
    fi
  done
done

export ROS_VERSION=2
export ROS_DISTRO=jazzy
export ROS_PYTHON_VERSION=3
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
# Discovery stays on this machine (loopback only).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

unset _lpv_root _lpv_venv _lpv_install _lpv_pkg _lpv_name _lpv_sp
unset -f _lpv_prepend
