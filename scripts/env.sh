# Source this file (bash) to use the built heeltoe workspace: the virtual environment,
# the ROS 2 Jazzy wheels' prefix, the colcon install, and DDS kept on loopback in a
# domain of this shell's own (see heeltoe_ros/ros_environment.py).
_heeltoe_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_heeltoe_venv="$_heeltoe_repo/.venv"
export VIRTUAL_ENV="$_heeltoe_venv"
export PATH="$_heeltoe_venv/bin:$PATH"
# The venv is not a colcon prefix: export it before sourcing the install (ament_index needs it).
export AMENT_PREFIX_PATH="$_heeltoe_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_heeltoe_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$_heeltoe_repo/ros2_ws/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  COLCON_CURRENT_PREFIX="$_heeltoe_repo/ros2_ws/install" . "$_heeltoe_repo/ros2_ws/install/setup.bash"
fi
eval "$("$_heeltoe_venv/bin/python" "$_heeltoe_repo/heeltoe_ros/heeltoe_ros/ros_environment.py" --export)"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_heeltoe_repo/output/ros_logs}"
export HEELTOE_CACHE_DIR="${HEELTOE_CACHE_DIR:-$_heeltoe_repo/.heeltoe-cache}"
unset _heeltoe_repo _heeltoe_venv
