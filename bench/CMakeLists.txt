add_executable(quadtune_bench bench_fel.cpp)
target_link_libraries(quadtune_bench PRIVATE quadtune::sim benchmark::benchmark_main)
target_compile_options(quadtune_bench PRIVATE $<$<CONFIG:Release>:-O3>)
