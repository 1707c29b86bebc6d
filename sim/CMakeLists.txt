# quadtune_sim: the simulator core. Pure computation, no file or console I/O: one call turns a
# scenario (experiment + controller config + seed) into metrics and an exit status.
add_library(quadtune_sim
  backstepping.cpp
  disturbance.cpp
  fel.cpp
  fuzzy_pid.cpp
  metrics.cpp
  pid.cpp
  plant.cpp
  plant_lanes.cpp
  simulator.cpp
  flight_log.cpp
  log_resample.cpp
  keys.cpp
  key_table.cpp
  trajectory.cpp
  requirements.cpp
)
add_library(quadtune::sim ALIAS quadtune_sim)
target_include_directories(quadtune_sim PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(quadtune_sim PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX)

# Flights in lanes (sim/plant_lanes.h): one translation unit per instruction set, compiled with its
# flags and kept out of the unity batches, so that nothing compiled for AVX reaches code that runs
# on a processor without it. Which one runs is chosen at run time.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(lane_sources plant_lanes_sse2.cpp plant_lanes_avx2.cpp plant_lanes_avx512.cpp)
  target_sources(quadtune_sim PRIVATE ${lane_sources})
  set_source_files_properties(${lane_sources} PROPERTIES SKIP_UNITY_BUILD_INCLUSION ON)
  set_source_files_properties(plant_lanes_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2")
  # -mfma only because Eigen's headers refuse -mavx512f without it; nothing here is contracted
  # (-ffp-contract=off) and xsimd's operators never emit FMA.
  # -Wno-uninitialized: GCC 12 warns inside its own avx512fintrin.h (_mm512_undefined_pd as the
  # pass-through of xsimd's unmasked sqrt), not in this code.
  set_source_files_properties(plant_lanes_avx512.cpp PROPERTIES COMPILE_OPTIONS "-mavx512f;-mavx512dq;-mfma;-Wno-uninitialized")
  target_compile_definitions(quadtune_sim PRIVATE QUADTUNE_X86_LANES)
  # xsimd's headers only: Debian's xsimd target names an `xtl` library it does not provide (its
  # xsimd_xtl integration, unused here), so linking the target fails.
  target_include_directories(quadtune_sim PRIVATE $<TARGET_PROPERTY:xsimd,INTERFACE_INCLUDE_DIRECTORIES>)
endif()
quadtune_hot_library(quadtune_sim)
