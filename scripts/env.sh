# Source this file (bash) to use the built workspace by hand:
#   source scripts/env.sh
#   hopper_sim_run --help        # or: install/hopper_sim/lib/hopper_sim/<executable>
# It activates .venv (the ROS 2 underlay from PyPI) and sources install/setup.bash (the overlay).
_hopper_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ ! -f "$_hopper_root/install/setup.bash" ]; then
  echo "workspace not built: run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_hopper_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_hopper_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_hopper_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export ROS_VERSION=2 ROS_PYTHON_VERSION=3
export ROS_DISTRO="${ROS_DISTRO:-kilted}"  # the distribution of the wheels (ros2 doctor checks it)
# colcon's setup scripts reference unset variables; relax nounset while sourcing them.
_hopper_u="$-"; set +u
# shellcheck disable=SC1091
source "$_hopper_root/install/setup.bash"
case "$_hopper_u" in *u*) set -u ;; esac
unset _hopper_u _hopper_root
