# quadtune_experiments: experiment files -> scenarios, results -> files, and the CLI commands.
set(QUADTUNE_VERSION_HEADER "${CMAKE_CURRENT_BINARY_DIR}/include/experiments/version.h")
add_custom_target(quadtune_version
  COMMAND "${CMAKE_COMMAND}" -DSRC="${PROJECT_SOURCE_DIR}" -DOUT="${QUADTUNE_VERSION_HEADER}"
          -DVERSION="${PROJECT_VERSION}" -P "${PROJECT_SOURCE_DIR}/cmake/version.cmake"
  BYPRODUCTS "${QUADTUNE_VERSION_HEADER}"
  COMMENT "Recording the git commit in version.h")
find_package(OpenSSL REQUIRED)
add_library(quadtune_experiments config.cpp output.cpp commands.cpp flight_log.cpp)
add_library(quadtune::experiments ALIAS quadtune_experiments)
add_dependencies(quadtune_experiments quadtune_version)
target_include_directories(quadtune_experiments PUBLIC "${PROJECT_SOURCE_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/include")
target_link_libraries(quadtune_experiments
  PUBLIC quadtune::sim quadtune::tuning quadtune::verification nlohmann_json::nlohmann_json
  PRIVATE tomlplusplus::tomlplusplus FastCppCsvParser::FastCppCsvParser OpenSSL::Crypto)

add_executable(quadtune main.cpp)
add_dependencies(quadtune quadtune_version)
target_link_libraries(quadtune PRIVATE quadtune::experiments CLI11::CLI11)

# libfccp's csv.h copies the file name for its error messages with a bounded strncpy.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(config.cpp PROPERTIES COMPILE_OPTIONS "-Wno-stringop-truncation")
endif()
