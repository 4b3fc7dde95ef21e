cmake_minimum_required(VERSION 3.10)
project(terrain_nav)

find_package(catkin REQUIRED)
catkin_package()

# The nodes are Rust binaries built by cargo from the repository root; catkin only places them
# where rosrun/roslaunch look (devel/lib/terrain_nav): one for each rust/terrain_nodes/src/bin/*.rs
# (CONFIGURE_DEPENDS: a new one is picked up by the next catkin_make).
get_filename_component(TERRAIN_NAV_ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../../.." ABSOLUTE)
file(GLOB TERRAIN_NAV_NODE_SOURCES CONFIGURE_DEPENDS "${TERRAIN_NAV_ROOT}/rust/terrain_nodes/src/bin/*.rs")
set(TERRAIN_NAV_NODES "")
foreach(source ${TERRAIN_NAV_NODE_SOURCES})
  get_filename_component(node "${source}" NAME_WE)
  list(APPEND TERRAIN_NAV_NODES ${node})
endforeach()
set(TERRAIN_NAV_BIN_DIR "${CATKIN_DEVEL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}")

set(link_commands "")
foreach(node ${TERRAIN_NAV_NODES})
  list(APPEND link_commands COMMAND ${CMAKE_COMMAND} -E create_symlink
       "${TERRAIN_NAV_ROOT}/target/release/${node}" "${TERRAIN_NAV_BIN_DIR}/${node}")
endforeach()

add_custom_target(terrain_nav_rust ALL
  # The same selection as scripts/setup.sh: a different one unifies features differently and
  # rebuilds half the dependency tree.
  COMMAND cargo build --release --locked --workspace --bins
  COMMAND ${CMAKE_COMMAND} -E make_directory "${TERRAIN_NAV_BIN_DIR}"
  ${link_commands}
  WORKING_DIRECTORY "${TERRAIN_NAV_ROOT}"
  COMMENT "cargo build --release (terrain_nav nodes)"
  USES_TERMINAL)

foreach(node ${TERRAIN_NAV_NODES})
  install(PROGRAMS "${TERRAIN_NAV_ROOT}/target/release/${node}" DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endforeach()
install(DIRECTORY launch rviz DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
# The shipped backbone weights, where an installed node looks for them
# (terrain_features::backbone::models_dir; TERRAIN_NAV_MODELS overrides).
install(DIRECTORY "${TERRAIN_NAV_ROOT}/models" DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
