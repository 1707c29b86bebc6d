# quadtune_experiments: experiment files -> scenarios, results -> files, and the CLI commands.
configure_file(version.h.in "${CMAKE_CURRENT_BINARY_DIR}/include/experiments/version.h" @ONLY)
find_package(OpenSSL REQUIRED)
add_library(quadtune_experiments config.cpp output.cpp commands.cpp)
add_library(quadtune::experiments ALIAS quadtune_experiments)
target_include_directories(quadtune_experiments PUBLIC "${PROJECT_SOURCE_DIR}" "${CMAKE_CURRENT_BINARY_DIR}/include")
target_link_libraries(quadtune_experiments
  PUBLIC quadtune::sim nlohmann_json::nlohmann_json
  PRIVATE tomlplusplus::tomlplusplus FastCppCsvParser::FastCppCsvParser OpenSSL::Crypto)

add_executable(quadtune main.cpp)
target_link_libraries(quadtune PRIVATE quadtune::experiments CLI11::CLI11)

# GCC 12 false positives: -Wrestrict inside std::string (GCC bug 105329) and -Wstringop-truncation
# inside libfccp's csv.h (a bounded strncpy of the file name it reports in errors).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(config.cpp output.cpp commands.cpp PROPERTIES COMPILE_OPTIONS "-Wno-restrict;-Wno-stringop-truncation")
endif()
