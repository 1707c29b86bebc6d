# quadtune_experiments: experiment files (TOML) -> scenarios, flight logs, result writers.
# quadtune_cli + quadtune: the commands (experiments/cli/), one thin file each, and the binary.
set(QUADTUNE_VERSION_HEADER "${CMAKE_CURRENT_BINARY_DIR}/include/experiments/version.h")
add_custom_target(quadtune_version
  COMMAND "${CMAKE_COMMAND}" -DSRC="${PROJECT_SOURCE_DIR}" -DOUT="${QUADTUNE_VERSION_HEADER}"
          -DVERSION="${PROJECT_VERSION}" -P "${PROJECT_SOURCE_DIR}/cmake/version.cmake"
  BYPRODUCTS "${QUADTUNE_VERSION_HEADER}"
  COMMENT "Recording the git commit in version.h")
find_package(OpenSSL REQUIRED)
add_library(quadtune_experiments
  config.cpp          # experiment files, --params, --set -> Scenario (the key registry)
  flight_log.cpp      # timeseries.csv -> FlightLog (identify)
  key_docs.cpp        # the README's key tables from the registry
  output.cpp          # numbers, CSV sinks, metrics.csv
  output_folder.cpp   # staged, locked, swapped output folders
  paper_figures.cpp   # the paper's Figures 2-17 from quadtune's data
  plot.cpp            # gnuplot figures
  provenance.cpp      # the manifest's common part
  reproduce.cpp       # reproduce: the paper study (tune, verify, tables, conditions, figures)
  tune_io.cpp         # tune: setup from files, history.csv, best.toml, report.md
  verify_io.cpp       # verify: campaign setup, batches, checkpoint, runs/summary/comparison.csv, report.md
)
add_library(quadtune::experiments ALIAS quadtune_experiments)
add_dependencies(quadtune_experiments quadtune_version)
target_include_directories(quadtune_experiments PUBLIC "${PROJECT_SOURCE_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/include")
target_link_libraries(quadtune_experiments
  PUBLIC quadtune::sim quadtune::tuning quadtune::verification nlohmann_json::nlohmann_json
  PRIVATE tomlplusplus::tomlplusplus FastCppCsvParser::FastCppCsvParser OpenSSL::Crypto Boost::headers)

add_library(quadtune_cli cli/common.cpp cli/simulate.cpp cli/keys.cpp cli/tune.cpp cli/verify.cpp cli/identify.cpp cli/reproduce.cpp)
add_library(quadtune::cli ALIAS quadtune_cli)
target_link_libraries(quadtune_cli PUBLIC quadtune::experiments CLI11::CLI11)
if(MPI_CXX_FOUND)  # verify under mpirun: the ranks share every batch (experiments/mpi_comm.h)
  target_sources(quadtune_cli PRIVATE mpi_comm.cpp)
  target_link_libraries(quadtune_cli PRIVATE MPI::MPI_CXX)
  target_compile_definitions(quadtune_cli PRIVATE QUADTUNE_HAVE_MPI)
endif()

add_executable(quadtune cli/main.cpp)
target_link_libraries(quadtune PRIVATE quadtune::cli)

# libfccp's csv.h copies the file name for its error messages with a bounded strncpy.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(config.cpp flight_log.cpp PROPERTIES COMPILE_OPTIONS "-Wno-stringop-truncation")
endif()
