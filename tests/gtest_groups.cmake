# Read by ctest when it starts (TEST_INCLUDE_FILES; tests/CMakeLists.txt writes one small file per
# test executable that sets quadtune_exe, quadtune_exe_name and quadtune_workdir and includes this).
# Defines the executable's ctest tests: one per GoogleTest suite, "<executable>:<Suite>", which runs
# the suite's cases in one process (--gtest_filter=Suite.*), and one per case for the long cases
# of tests/test_costs.cmake, which run alone, start first (their COST) and are left out of their
# suite's process. A process per suite instead of per case: an instrumented process costs about
# 0.1 s to start and end (LeakSanitizer's exit scan is a third of it) and the suite has about 440
# cases in some 90 suites (tests/README.md, "Time"). Every case of the suite still runs, in
# declaration order; GoogleTest's output names each one, and --output-on-failure shows it.
include("${CMAKE_CURRENT_LIST_DIR}/test_costs.cmake")
# The cost that `list` (name, cost, name, cost, ...) gives `name`, or "" when it names none.
function(quadtune_listed_cost list name out)
  list(FIND ${list} "${name}" at)
  set(cost "")
  if(NOT at EQUAL -1)
    math(EXPR cost_at "${at} + 1")
    list(GET ${list} ${cost_at} cost)
  endif()
  set(${out} "${cost}" PARENT_SCOPE)
endfunction()
execute_process(COMMAND "${quadtune_exe}" --gtest_list_tests OUTPUT_VARIABLE listing RESULT_VARIABLE rc
                TIMEOUT 60)
if(NOT rc EQUAL 0)
  # Not built (or it cannot start): one test that fails and says so.
  add_test("${quadtune_exe_name}:NOT_BUILT" "${quadtune_exe}" --gtest_list_tests)
  return()
endif()
string(REPLACE "\n" ";" lines "${listing}")
set(suite "")
set(suites "")
foreach(line IN LISTS lines)
  string(REGEX REPLACE "[ ]*#.*$" "" line "${line}")  # "  Case  # GetParam() = ..." of a parameterised test
  if(line MATCHES "^([^ ].*)\\.$")
    set(suite "${CMAKE_MATCH_1}")
    list(APPEND suites "${suite}")
    set(alone_${suite} "")
  elseif(line MATCHES "^  (.+)$" AND NOT suite STREQUAL "")
    set(case "${suite}.${CMAKE_MATCH_1}")
    quadtune_listed_cost(quadtune_test_costs "${case}" cost)
    if(NOT cost STREQUAL "")
      add_test("${case}" "${quadtune_exe}" "--gtest_filter=${case}")
      set_tests_properties("${case}" PROPERTIES WORKING_DIRECTORY "${quadtune_workdir}" TIMEOUT 600 COST ${cost})
      list(APPEND alone_${suite} "${case}")
    endif()
  endif()
endforeach()
foreach(suite IN LISTS suites)
  set(filter "${suite}.*")
  if(alone_${suite})
    list(JOIN alone_${suite} ":" minus)
    set(filter "${filter}-${minus}")
  endif()
  set(name "${quadtune_exe_name}:${suite}")
  add_test("${name}" "${quadtune_exe}" "--gtest_filter=${filter}")
  set_tests_properties("${name}" PROPERTIES WORKING_DIRECTORY "${quadtune_workdir}" TIMEOUT 600)
  quadtune_listed_cost(quadtune_group_costs "${name}" cost)
  if(NOT cost STREQUAL "")
    set_tests_properties("${name}" PROPERTIES COST ${cost})
  endif()
endforeach()
