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
quadtune_hot_library(quadtune_sim)
