# The Python module `quadtune` (docs/python.md): one thin binding per command over the library call
# the command makes. Built into <build>/python/ (PYTHONPATH=<build>/python), installed by
# `cmake --install` into QUADTUNE_PYTHON_INSTALL_DIR (Debian's dist-packages of the prefix).
set(QUADTUNE_PYTHON_INSTALL_DIR "lib/python3/dist-packages"
    CACHE STRING "Where cmake --install puts the Python module (relative to the prefix)")
pybind11_add_module(quadtune_python MODULE NO_EXTRAS  # NO_EXTRAS: no LTO (a slow link for nothing measurable)
  module.cpp   # the functions: load, simulate, simulate_batch, verify, tune
  tables.cpp   # CSV text -> columns, rows -> arrays, overrides, the SIGINT guard
)
target_link_libraries(quadtune_python PRIVATE quadtune::workflows)
quadtune_cold_library(quadtune_python)
set_target_properties(quadtune_python PROPERTIES OUTPUT_NAME quadtune
                      LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}/python")
install(TARGETS quadtune_python LIBRARY DESTINATION "${QUADTUNE_PYTHON_INSTALL_DIR}")
