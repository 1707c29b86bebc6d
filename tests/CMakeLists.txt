# tests/ mirrors the sources: one folder per source folder, one GoogleTest executable per folder
# (test_<folder>), one test file per unit inside it. One executable per folder rather than one per
# file: each executable costs a link against every library it uses, and a few executables link in
# a fraction of the time of two dozen; ctest runs each suite as one process, the long cases alone (tests/gtest_groups.cmake).
#
# quadtune_test(<executable> SOURCES <files>... LIBS <libraries>... [BIN])
#   BIN: the tests run the quadtune binary (QUADTUNE_BIN), which is then built first.
# Every executable gets QUADTUNE_SOURCE_DIR (the shipped experiment files, the README).
# Discovery (--gtest_list_tests) runs when ctest starts (PRE_TEST), not after every link.
# The test files themselves are compiled at -O1 in Release: the libraries they test keep their
# Release flags (-O3, the same bytes as the shipped binary), while the test code -- mostly
# GoogleTest macros and set-up -- compiles about twice as fast at -O1 and runs no slower than
# needed (its heavy work is inside the libraries). Not -O0: GCC then emits every inline function
# of Eigen and GoogleTest out of line (test_sim's first batch 22 -> 34 s). In the sanitizer build
# (QUADTUNE_SANITIZE) the test files are compiled at -O0, still instrumented: the instrumented
# libraries keep their -O1 or -O2 (quadtune_hot_library in CMakeLists.txt), and clang compiles the
# test files at -O0 in a third of its -O1 time.
function(quadtune_test_flags target)
  target_compile_options(${target} PRIVATE $<$<CONFIG:Release>:-O1> -Winvalid-pch)
  # The precompiled header and the test files with the same code model (with the Python module
  # the libraries are PIC, the test executables need not be): else GCC refuses the header.
  set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE OFF)
  if(QUADTUNE_SANITIZE)
    target_compile_options(${target} PRIVATE -O0)
  endif()
endfunction()

function(quadtune_test name)
  cmake_parse_arguments(T "BIN" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(T_BIN)
    target_compile_definitions(${name} PRIVATE QUADTUNE_BIN="$<TARGET_FILE:quadtune>")
    add_dependencies(${name} quadtune)
  endif()
  quadtune_test_flags(${name})
  if(QUADTUNE_SANITIZE)  # a test may size its workload for instrumented code (tests/README.md, "Time")
    target_compile_definitions(${name} PRIVATE QUADTUNE_SANITIZED_BUILD)
  endif()
  if(QUADTUNE_PCH)
    target_precompile_headers(${name} REUSE_FROM quadtune_test_pch)
  endif()
  # Its ctest tests are defined when ctest starts (after the build, as gtest_discover_tests'
  # PRE_TEST mode does): a suite per process, the long cases alone (tests/gtest_groups.cmake).
  file(GENERATE OUTPUT "${CMAKE_CURRENT_BINARY_DIR}/${name}_tests.cmake"
       CONTENT "set(quadtune_exe \"$<TARGET_FILE:${name}>\")\nset(quadtune_exe_name ${name})\nset(quadtune_workdir \"${CMAKE_CURRENT_BINARY_DIR}\")\ninclude(\"${CMAKE_CURRENT_SOURCE_DIR}/gtest_groups.cmake\")\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES "${CMAKE_CURRENT_BINARY_DIR}/${name}_tests.cmake")
endfunction()

# One precompiled header for every test file: the standard library, GoogleTest, nlohmann_json and
# Eigen, parsed once per build instead of once per test file (tests/pch.h).
if(QUADTUNE_PCH)
  add_library(quadtune_test_pch OBJECT pch.cpp)
  target_link_libraries(quadtune_test_pch PRIVATE GTest::gtest Eigen3::Eigen nlohmann_json::nlohmann_json OpenMP::OpenMP_CXX)
  target_compile_definitions(quadtune_test_pch PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(QUADTUNE_SANITIZE)  # the same definitions as the test files, or the header is refused
    target_compile_definitions(quadtune_test_pch PRIVATE QUADTUNE_SANITIZED_BUILD)
  endif()
  quadtune_test_flags(quadtune_test_pch)
  target_precompile_headers(quadtune_test_pch PRIVATE pch.h)
endif()

# sim/: plant, trajectories, controllers, metrics, disturbances, the simulator on the shipped
# experiments, the key registry (with the key docs of experiments/cli/ it feeds).
quadtune_test(test_sim
  SOURCES sim/test_plant.cpp sim/test_plant_derivative.cpp sim/test_trajectory.cpp sim/test_backstepping.cpp
          sim/test_pid.cpp sim/test_fuzzy_pid.cpp sim/test_fel.cpp sim/test_metrics.cpp sim/test_requirements.cpp sim/test_disturbance.cpp
          sim/test_simulator.cpp sim/test_convergence.cpp sim/test_closed_loop.cpp sim/test_keys.cpp
          sim/test_mixer.cpp sim/test_log_resample.cpp sim/test_plant_lanes.cpp sim/test_lane_math.cpp
  LIBS quadtune::cli)

# tuning/: the searches, the objective, the tuning run and the tune command, plant identification.
quadtune_test(test_tuning
  SOURCES tuning/test_search.cpp tuning/test_objective.cpp tuning/test_tune.cpp tuning/test_identify.cpp
          tuning/test_constraints.cpp
  LIBS quadtune::experiments BIN)

# verification/: statistics against published tables, the campaign's draws, repeated flights
# (the campaign against the chain flown by hand, through the library and the binary).
quadtune_test(test_verification
  SOURCES verification/test_statistics.cpp verification/test_campaign.cpp verification/test_prior_flights.cpp
          verification/test_summary.cpp
  LIBS quadtune::experiments BIN)

# experiments/io/: experiment files, provenance, plots.
quadtune_test(test_io
  SOURCES io/test_config.cpp io/test_csv.cpp io/test_toml_guard.cpp io/test_provenance.cpp io/test_plot.cpp
          io/test_log_map.cpp
  LIBS quadtune::experiments)

# experiments/workflows/: the tune run's files, the verify run (its files and the verify command
# end to end, MPI included).
quadtune_test(test_workflows
  SOURCES workflows/test_tune_run.cpp workflows/test_tune_resume.cpp workflows/test_tune_ranks.cpp
          workflows/test_verify_run.cpp workflows/test_verify_variants.cpp workflows/test_verify_records.cpp
  LIBS quadtune::experiments BIN)
if(MPI_CXX_FOUND)
  target_compile_definitions(test_workflows PRIVATE QUADTUNE_HAVE_MPI)  # the binary runs under mpirun
endif()

# experiments/study/: the averaged tables' bootstrap, paper.toml, reproduce --quick end to end,
# the figures' data, the study over ranks (MPI included).
quadtune_test(test_study
  SOURCES study/test_reproduce.cpp study/test_paper_figures.cpp study/test_study_ranks.cpp
  LIBS quadtune::experiments BIN)
if(MPI_CXX_FOUND)
  target_compile_definitions(test_study PRIVATE QUADTUNE_HAVE_MPI)  # the binary runs under mpirun
endif()
find_package(ZLIB)  # optional: the test decodes the figures to check that they show data
if(ZLIB_FOUND)
  target_link_libraries(test_study PRIVATE ZLIB::ZLIB)
  target_compile_definitions(test_study PRIVATE QUADTUNE_HAVE_ZLIB)
endif()

# experiments/cli/: the binary end to end (simulate, validate, --version; identify).
quadtune_test(test_cli
  SOURCES cli/test_simulate.cpp cli/test_identify.cpp cli/test_progress.cpp
  LIBS quadtune::cli BIN)

# Hostile input and faults (issue 10), one file per kind (tests/hardening/README in tests/README.md).
quadtune_test(test_hardening
  SOURCES hardening/test_input_paths.cpp hardening/test_numbers.cpp hardening/test_messages.cpp
          hardening/test_hashes.cpp hardening/test_limits.cpp hardening/test_numerical_faults.cpp
          hardening/test_kill_safety.cpp hardening/test_cli_arguments.cpp hardening/test_output_folders.cpp
  LIBS quadtune::cli BIN)
set_target_properties(test_hardening PROPERTIES UNITY_BUILD_BATCH_SIZE 9)  # one batch, not 8 + 1

# The fuzz corpora replayed through the fuzz targets (tests/fuzz/), in every build.
quadtune_test(test_fuzz_replay
  SOURCES fuzz/test_fuzz_replay.cpp fuzz/fuzz_common.cpp fuzz/fuzz_experiment.cpp fuzz/fuzz_waypoints.cpp
          fuzz/fuzz_weights.cpp fuzz/fuzz_flight_log.cpp
  LIBS quadtune::experiments)

# The layering rule of experiments/README.md: no folder includes one above it.
add_test(NAME layers COMMAND "${CMAKE_COMMAND}" -DSRC=${PROJECT_SOURCE_DIR} -P "${PROJECT_SOURCE_DIR}/cmake/check_layers.cmake")

# Scheduling: the longest cases start first so that ctest -j2 overlaps them with the short ones
# (their costs: tests/test_costs.cmake, applied by tests/gtest_groups.cmake).

option(QUADTUNE_FUZZ "Build the libFuzzer targets of tests/fuzz/ (clang, with QUADTUNE_SANITIZE; scripts/fuzz.sh)" OFF)
if(QUADTUNE_FUZZ)
  add_subdirectory(fuzz)
endif()

# experiments/python/: the Python module, by pytest (tests/python/), and the example that sweeps a
# gain (docs/examples/sweep.py), headless, on a few seeds. Only where the module is built (not in
# the sanitizer build: CMakeLists.txt). Debian's python3 with python3-pytest, -numpy, -matplotlib.
if(QUADTUNE_WITH_PYTHON)
  set(quadtune_python_env
      "PYTHONPATH=${PROJECT_BINARY_DIR}/python" "PYTHONDONTWRITEBYTECODE=1" "MPLBACKEND=Agg"
      "QUADTUNE_BIN=$<TARGET_FILE:quadtune>" "QUADTUNE_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  add_test(NAME Python.Module
           COMMAND "${Python_EXECUTABLE}" -m pytest -q -p no:cacheprovider "${CMAKE_CURRENT_SOURCE_DIR}/python")
  add_test(NAME Python.SweepExample
           COMMAND "${Python_EXECUTABLE}" "${PROJECT_SOURCE_DIR}/docs/examples/sweep.py" --points 3 --seeds 2
                   --threads 1 --out "${CMAKE_CURRENT_BINARY_DIR}/sweep.png")
  set_tests_properties(Python.Module Python.SweepExample PROPERTIES ENVIRONMENT "${quadtune_python_env}" TIMEOUT 600)
endif()
