# Source this file (bash) to get a runtime environment for the ROS 2 workspace ros2_ws/:
#
#   source tools/ros_env.sh
#
# It needs `bash tools/build_ros.sh` (or `make ros`) to have run. It
#   - exports AMENT_PREFIX_PATH=<repo>/.venv (the ROS 2 wheels' prefix) and then sources
#     ros2_ws/install/setup.bash, which prepends the workspace packages to AMENT_PREFIX_PATH,
#     PYTHONPATH, LD_LIBRARY_PATH, CMAKE_PREFIX_PATH and PATH;
#   - turns `set -u` off while sourcing (colcon's scripts read unset variables such as
#     COLCON_TRACE and COLCON_PREFIX_PATH) and restores it;
#   - makes LD_LIBRARY_PATH complete and deterministic: colcon's entries first (the workspace's
#     own libraries), then <venv>/lib, then the wheels' vendored <venv>/.../site-packages/ros_*.libs,
#     without empty entries (colcon leaves a trailing ':', which means "."); and exports
#     _ROS_WHEELS_BOOTSTRAP_COMPLETE=1, the guard of the venv's ros_wheels_bootstrapper .pth. Without
#     it every venv Python re-executes itself with an LD_LIBRARY_PATH built from a Python set, whose
#     order changes from run to run; with aps_msgs both in the install tree and in the venv prefix
#     (tools/build_ros.sh installs both) the loader could then pick either copy's libraries.
#   - puts <repo>/.venv/bin first on PATH;
#   - defaults ROS_AUTOMATIC_DISCOVERY_RANGE to LOCALHOST (this emulation runs on one machine;
#     set it before sourcing to override).
# Override the venv with VENV=/path/to/venv. Sourcing it twice is harmless.

if [ -z "${BASH_VERSION:-}" ]; then
  echo "tools/ros_env.sh: source it from bash" >&2
  return 1 2>/dev/null || exit 1
fi

_aps_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_aps_venv="${VENV:-$_aps_repo/.venv}"
_aps_setup="$_aps_repo/ros2_ws/install/setup.bash"

if [ ! -f "$_aps_setup" ]; then
  echo "tools/ros_env.sh: $_aps_setup not found; run 'make ros' first" >&2
  unset _aps_repo _aps_venv _aps_setup
  return 1
fi

case ":${AMENT_PREFIX_PATH:-}:" in
  *":$_aps_venv:"*) ;;
  *) export AMENT_PREFIX_PATH="$_aps_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}" ;;
esac

case $- in *u*) _aps_nounset=1; set +u ;; *) _aps_nounset=0 ;; esac
# shellcheck disable=SC1090
source "$_aps_setup"
_aps_rc=$?
[ "$_aps_nounset" = 1 ] && set -u

# LD_LIBRARY_PATH: what colcon (and the caller) put there, then what ros_wheels_bootstrapper
# would add (<venv>/lib and the wheels' ros_*.libs), in a fixed order, no empty or repeated entries.
_aps_ld=""
_aps_old_ifs="$IFS"; IFS=:
for _aps_p in ${LD_LIBRARY_PATH:-} "$_aps_venv/lib" \
    $(IFS="$_aps_old_ifs"; for _aps_d in "$_aps_venv"/lib/python3*/site-packages/ros_*.libs; do
        [ -d "$_aps_d" ] && printf '%s:' "$_aps_d"; done); do
  [ -n "$_aps_p" ] || continue
  case ":$_aps_ld:" in *":$_aps_p:"*) ;; *) _aps_ld="${_aps_ld:+$_aps_ld:}$_aps_p" ;; esac
done
IFS="$_aps_old_ifs"
export LD_LIBRARY_PATH="$_aps_ld"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1

case ":$PATH:" in
  *":$_aps_venv/bin:"*) ;;
  *) export PATH="$_aps_venv/bin:$PATH" ;;
esac

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

unset _aps_repo _aps_venv _aps_setup _aps_nounset _aps_ld _aps_old_ifs _aps_p _aps_d
if [ "$_aps_rc" != 0 ]; then
  echo "tools/ros_env.sh: sourcing ros2_ws/install/setup.bash failed ($_aps_rc)" >&2
  unset _aps_rc
  return 1
fi
unset _aps_rc
