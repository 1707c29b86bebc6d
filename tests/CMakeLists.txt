include(GoogleTest)
# One executable per unit, mirroring the sources.
function(quadtune_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

quadtune_test(test_fuzzy_pid quadtune::sim)
quadtune_test(test_fel quadtune::sim)
