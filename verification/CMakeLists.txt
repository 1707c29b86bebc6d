# quadtune_verification: Monte Carlo campaigns and their statistics. Depends on quadtune_sim only.
add_library(quadtune_verification
  campaign.cpp    # run draws (common random numbers) and the parallel flights
  prior_flights.cpp  # K training flights carrying FEL's weights before each held-out flight
  statistics.cpp  # t and BCa intervals, Clopper-Pearson, paired comparisons (Boost.Math)
  summary.cpp     # runs -> summary.csv / comparison.csv rows, sequential-stopping test
)
add_library(quadtune::verification ALIAS quadtune_verification)
target_include_directories(quadtune_verification PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(quadtune_verification PUBLIC quadtune::sim PRIVATE Boost::headers)
quadtune_hot_library(quadtune_verification)
