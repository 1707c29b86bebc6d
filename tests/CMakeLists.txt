include(GoogleTest)
# One executable per unit, mirroring the sources.
function(quadtune_test name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

quadtune_test(test_fuzzy_pid quadtune::sim)
quadtune_test(test_fel quadtune::sim)

# Core units (sim/).
quadtune_test(test_plant quadtune::sim)
quadtune_test(test_trajectory quadtune::sim)
quadtune_test(test_backstepping quadtune::sim)
quadtune_test(test_pid quadtune::sim)
quadtune_test(test_metrics quadtune::sim)
quadtune_test(test_disturbance quadtune::sim)
quadtune_test(test_simulator quadtune::sim quadtune::experiments)
target_compile_definitions(test_simulator PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
quadtune_test(test_convergence quadtune::sim quadtune::experiments)
target_compile_definitions(test_convergence PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Experiment files and the command line (experiments/).
quadtune_test(test_toml_guard quadtune::experiments)
target_compile_definitions(test_toml_guard PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
quadtune_test(test_config quadtune::experiments)
target_compile_definitions(test_config PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
quadtune_test(test_cli quadtune::experiments)
target_compile_definitions(test_cli PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_cli quadtune)
quadtune_test(test_plant_derivative quadtune::sim)
quadtune_test(test_closed_loop quadtune::experiments)
target_compile_definitions(test_closed_loop PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# Tuning and verification (tuning/, verification/).
quadtune_test(test_search quadtune::tuning)
quadtune_test(test_statistics quadtune::verification)
quadtune_test(test_identify quadtune::tuning quadtune::experiments)

# The key registry and tuning (sim/keys, tuning/, experiments/workflows/tune_run, the tune command).
quadtune_test(test_keys quadtune::cli)
target_compile_definitions(test_keys PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
quadtune_test(test_tune quadtune::experiments)
target_compile_definitions(test_tune PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_tune quadtune)
quadtune_test(test_verify quadtune::experiments)
target_compile_definitions(test_verify PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_verify quadtune)
if(MPI_CXX_FOUND)
  target_compile_definitions(test_verify PRIVATE QUADTUNE_HAVE_MPI)  # the binary runs under mpirun
endif()
quadtune_test(test_identify_cli quadtune::experiments)
target_compile_definitions(test_identify_cli PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_identify_cli quadtune)

# Hostile input and faults (issue 10): input paths, strict numbers, message form, hashes, limits,
# numerical faults, kill-safety of simulate and tune; the fuzz corpora replayed (tests/fuzz/).
quadtune_test(test_hardening quadtune::cli)
target_compile_definitions(test_hardening PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_hardening quadtune)
quadtune_test(test_cli_arguments quadtune::sim)
target_compile_definitions(test_cli_arguments PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_cli_arguments quadtune)
quadtune_test(test_fuzz_replay quadtune::experiments)
target_sources(test_fuzz_replay PRIVATE fuzz/fuzz_common.cpp fuzz/fuzz_experiment.cpp fuzz/fuzz_waypoints.cpp fuzz/fuzz_weights.cpp
                                        fuzz/fuzz_flight_log.cpp)
target_compile_definitions(test_fuzz_replay PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# The paper study (experiments/study): the averaged tables' bootstrap, paper.toml, reproduce --quick end to end.
quadtune_test(test_reproduce quadtune::experiments)
target_compile_definitions(test_reproduce PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>" QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(test_reproduce quadtune)
find_package(ZLIB)  # optional: the test decodes the figures to check that they show data
if(ZLIB_FOUND)
  target_link_libraries(test_reproduce PRIVATE ZLIB::ZLIB)
  target_compile_definitions(test_reproduce PRIVATE QUADTUNE_HAVE_ZLIB)
endif()

# The layering rule of experiments/README.md: no folder includes one above it.
add_test(NAME layers COMMAND "${CMAKE_COMMAND}" -DSRC=${PROJECT_SOURCE_DIR} -P "${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake")

option(QUADTUNE_FUZZ "Build the libFuzzer targets of tests/fuzz/ (clang, with QUADTUNE_SANITIZE; scripts/fuzz.sh)" OFF)
if(QUADTUNE_FUZZ)
  add_subdirectory(fuzz)
endif()
