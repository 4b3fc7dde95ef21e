# Links every terrain_nav program by its name to the one binary that holds them all
# (rust/terrain_nodes/src/bin/terrain_node.rs, which runs the program it is called as), so
# `rosrun terrain_nav terrain_motor` and a launch file's type="terrain_motor" find it.
#
#   cmake -DBINARY=<terrain_node to ask> -DTARGET=<what each link points at> -DDEST=<dir> -P link_programs.cmake
#
# The names are the binary's own (`terrain_node --list`: the node table's nodes and the other
# programs), so a new node needs no line here.
foreach(var BINARY TARGET DEST)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "link_programs.cmake: -D${var}=... is missing")
  endif()
endforeach()
execute_process(COMMAND "${BINARY}" --list OUTPUT_VARIABLE names RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "link_programs.cmake: ${BINARY} --list failed (${rc})")
endif()
string(STRIP "${names}" names)
string(REPLACE "\n" ";" names "${names}")
file(MAKE_DIRECTORY "${DEST}")
foreach(name ${names})
  file(CREATE_LINK "${TARGET}" "${DEST}/${name}" SYMBOLIC)
endforeach()
list(LENGTH names count)
message(STATUS "terrain_nav: ${count} programs linked in ${DEST}")
