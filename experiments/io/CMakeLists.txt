# quadtune_io: formats. Depends on sim/ only.
set(QUADTUNE_VERSION_HEADER "${CMAKE_CURRENT_BINARY_DIR}/include/experiments/version.h")
add_custom_target(quadtune_version
  COMMAND "${CMAKE_COMMAND}" -DSRC="${PROJECT_SOURCE_DIR}" -DOUT="${QUADTUNE_VERSION_HEADER}"
          -DVERSION="${PROJECT_VERSION}" -P "${PROJECT_SOURCE_DIR}/cmake/version.cmake"
  BYPRODUCTS "${QUADTUNE_VERSION_HEADER}"
  COMMENT "Recording the git commit in version.h")
find_package(OpenSSL REQUIRED)
add_library(quadtune_io
  toml_guard.cpp      # the key-depth limit checked before toml++ parses any text
  config.cpp          # experiment files: the TOML overlay (extends, --params, --set) and the loader
  registry_reader.cpp # the keys of an experiment file -> Scenario (the key registry, sim/keys.h)
  waypoints.cpp       # waypoint CSV files
  fel_weights.cpp     # FEL weights JSON
  input_file.cpp      # reading input files (regular, within a size limit) and hashing them
  csv.cpp             # the CSV reader (libfccp): waypoints, flight logs, timeseries for figures
  flight_log.cpp      # timeseries.csv -> FlightLog (identify)
  log_map.cpp         # log maps: columns, units, several files -> FlightLog (identify)
  output.cpp          # numbers, CSV sinks, metrics.csv
  output_folder.cpp   # staged, locked, swapped output folders
  plot.cpp            # gnuplot figures
  provenance.cpp      # the manifest's common part
)
add_library(quadtune::io ALIAS quadtune_io)
add_dependencies(quadtune_io quadtune_version)
target_include_directories(quadtune_io PUBLIC "${PROJECT_SOURCE_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/include")
# toml++ is public: the layers above read their own tables of the experiment's document (toml_section.h).
target_link_libraries(quadtune_io
  PUBLIC quadtune::sim nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus
  PRIVATE FastCppCsvParser::FastCppCsvParser OpenSSL::Crypto Boost::headers)
quadtune_cold_library(quadtune_io)
# The CSV reader parses logs of millions of rows: the build type's level, not the layer's -O1.
set_property(SOURCE csv.cpp APPEND PROPERTY COMPILE_OPTIONS $<$<CONFIG:Release>:-O3>)
# libfccp's csv.h copies the file name for its error messages with a bounded strncpy; csv.cpp is
# the one file that includes it.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_property(SOURCE csv.cpp APPEND PROPERTY COMPILE_OPTIONS -Wno-stringop-truncation)
endif()
