# Google Benchmark targets: timing lives here, never in unit tests. Run build/bench/quadtune_bench.
add_executable(quadtune_bench bench_fel.cpp bench_io.cpp bench_sim.cpp bench_tune.cpp bench_verify.cpp)
target_link_libraries(quadtune_bench PRIVATE quadtune::sim quadtune::experiments benchmark::benchmark_main)
target_compile_definitions(quadtune_bench PRIVATE QUADTUNE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(quadtune_bench PRIVATE $<$<CONFIG:Release>:-O3>)
