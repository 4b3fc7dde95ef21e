cmake_minimum_required(VERSION 3.19)
project(terrain_nav)

find_package(catkin REQUIRED)
catkin_package()

# The nodes are Rust, built by cargo from the repository root into one binary that runs the
# program it is called as (rust/terrain_nodes/src/bin/terrain_node.rs). catkin only places a
# link for each program where rosrun/roslaunch look (devel/lib/terrain_nav); the names come
# from the binary itself (link_programs.cmake), so a new node needs nothing here.
get_filename_component(TERRAIN_NAV_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../../.." ABSOLUTE)
set(TERRAIN_NAV_BINARY "${TERRAIN_NAV_ROOT}/target/release/terrain_node")
set(TERRAIN_NAV_BIN_DIR "${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}")
set(TERRAIN_NAV_LINK_SCRIPT "${CMAKE_CURRENT_SOURCE_DIR}/link_programs.cmake")

add_custom_target(terrain_nav_rust ALL
  # The same selection as scripts/setup.sh: a different one unifies features differently and
  # rebuilds half the dependency tree.
  COMMAND cargo build --release --locked --workspace --bins
  COMMAND ${CMAKE_COMMAND} -DBINARY=${TERRAIN_NAV_BINARY} -DTARGET=${TERRAIN_NAV_BINARY}
          -DDEST=${TERRAIN_NAV_BIN_DIR} -P ${TERRAIN_NAV_LINK_SCRIPT}
  WORKING_DIRECTORY "${TERRAIN_NAV_ROOT}"
  COMMENT "cargo build --release (terrain_nav nodes)"
  USES_TERMINAL)

install(PROGRAMS "${TERRAIN_NAV_BINARY}" DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
# Installed, each link points at the installed binary beside it.
install(CODE "execute_process(COMMAND \"${CMAKE_COMMAND}\" -DBINARY=${TERRAIN_NAV_BINARY} -DTARGET=terrain_node
  \"-DDEST=\$ENV{DESTDIR}${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}\" -P ${TERRAIN_NAV_LINK_SCRIPT}
  COMMAND_ERROR_IS_FATAL ANY)")
install(DIRECTORY launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
# The shipped backbone weights, where an installed node looks for them
# (terrain_features::backbone::models_dir; TERRAIN_NAV_MODELS overrides).
install(DIRECTORY "${TERRAIN_NAV_ROOT}/models" DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
