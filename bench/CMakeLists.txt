# Google Benchmark targets: timing lives here, never in unit tests. Run build/bench/quadtune_bench.
add_executable(quadtune_bench bench_fel.cpp bench_io.cpp bench_sim.cpp bench_tune.cpp bench_verify.cpp)
target_link_libraries(quadtune_bench PRIVATE quadtune::sim quadtune::experiments benchmark::benchmark_main)
target_compile_definitions(quadtune_bench PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(quadtune_bench PRIVATE $<$<CONFIG:Release>:-O3>)

# The naive probe: the same flight equations as a plain scalar loop (no Eigen, SIMD or
# threads) at -O2, timed against `quadtune verify` (bench/naive_probe.cpp says how to run it).
add_executable(quadtune_naive_probe naive_probe.cpp)
target_link_libraries(quadtune_naive_probe PRIVATE quadtune::io)
target_compile_definitions(quadtune_naive_probe PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(quadtune_naive_probe PRIVATE $<$<CONFIG:Release>:-O2>)
set_target_properties(quadtune_naive_probe PROPERTIES UNITY_BUILD OFF)
if(QUADTUNE_BUILD_TESTS)
  # A smoke run: the probe and the verify command it times both fly (3 runs; no timing checked).
  add_test(NAME Bench.NaiveProbeSmoke
           COMMAND quadtune_naive_probe --runs 3 --quadtune $<TARGET_FILE:quadtune>
           WORKING_DIRECTORY "${PROJECT_SOURCE_DIR}")
  set_tests_properties(Bench.NaiveProbeSmoke PROPERTIES PASS_REGULAR_EXPRESSION "ratio quadtune/probe")
endif()
