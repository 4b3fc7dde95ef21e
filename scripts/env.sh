# Source this (bash) to use terrain_nav from the checkout: ROS tools, the catkin package, cargo.
# scripts/setup.sh must have run once. Safe to source repeatedly.
TERRAIN_NAV_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export TERRAIN_NAV_ROOT
# Debian's ROS tools are /usr/bin python3 scripts; a pyenv python3 first on PATH lacks rospy & co.
export PATH="$HOME/.cargo/bin:/usr/bin:/bin:$PATH"
export ROS_PYTHON_VERSION=3
export ROSRUST_MSG_PATH=/usr/share
if [ -f "$TERRAIN_NAV_ROOT/catkin_ws/devel/setup.bash" ]; then
  # catkin's setup scripts read unset variables: relax `set -u` while they run.
  case $- in *u*) _tn_nounset=1; set +u ;; *) _tn_nounset=0 ;; esac
  # shellcheck disable=SC1091
  source "$TERRAIN_NAV_ROOT/catkin_ws/devel/setup.bash"
  [ "$_tn_nounset" = 1 ] && set -u
  unset _tn_nounset
else
  export ROS_PACKAGE_PATH="$TERRAIN_NAV_ROOT/catkin_ws/src:/usr/share"
fi
