# quadtune_tuning: the tuning objective, the searches (NLopt, Ceres) and model fitting (Ceres).
# Depends on quadtune_sim only: no TOML, no JSON, no files.
add_library(quadtune_tuning
  objective.cpp   # cost of a flight and of a candidate; the divergence penalty
  search.cpp      # NLopt / Ceres searches over a normalised box
  search_options.cpp  # the searches' options checked, the algorithm names accepted
  tune.cpp        # parameter spaces, scenario sets, scoring, the tuning run
  versions.cpp    # library versions for manifests
  identify.cpp    # plant identification by multiple shooting (Ceres, automatic differentiation)
  constraint.cpp  # tune constraints: flight values, aggregation, normalised violation, penalty bound
)
add_library(quadtune::tuning ALIAS quadtune_tuning)
target_include_directories(quadtune_tuning PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(quadtune_tuning PUBLIC quadtune::sim PRIVATE NLopt::nlopt Ceres::ceres)
# -O3 in Release; not a hot library in the sanitizer build: at -O2 there clang spends 100 s on
# identify.cpp's Ceres Jets (36 s at -O1), and the identification tests run no faster.
target_compile_options(quadtune_tuning PRIVATE $<$<CONFIG:Release>:-O3>)
