# Above the libraries (sim/, tuning/, verification/), one folder and one target per layer, each
# depending only on the layers below it (README.md of each folder; checked by
# cmake/check_layers.cmake, the ctest "layers"):
#   io/         quadtune_io         formats: experiment files, CSV, JSON, output folders, provenance, plots (sim/ only)
#   workflows/  quadtune_workflows  the tune run and the verify run (+ tuning/, verification/)
#   study/      quadtune_study      the paper study (reproduce)
#   cli/        quadtune_cli        one thin file per command, MPI set-up, key docs; the quadtune binary
#   python/     quadtune (module)   import quadtune: the same library calls for Python (docs/python.md)
# The experiment files users run (conical.toml, square.toml, spiral.toml, paper.toml) stay here.
add_subdirectory(io)
add_subdirectory(workflows)
add_subdirectory(study)
add_subdirectory(cli)
if(QUADTUNE_WITH_PYTHON)
  add_subdirectory(python)
endif()

# Everything above the libraries, for the tests and benchmarks that exercise it whole.
add_library(quadtune_experiments INTERFACE)
add_library(quadtune::experiments ALIAS quadtune_experiments)
target_link_libraries(quadtune_experiments INTERFACE quadtune::study)
