# quadtune_cli + quadtune: the commands, one thin file each, and the binary. Depends on every layer.
add_library(quadtune_cli app.cpp common.cpp simulate.cpp keys.cpp key_docs.cpp tune.cpp verify.cpp identify.cpp reproduce.cpp)
add_library(quadtune::cli ALIAS quadtune_cli)
quadtune_cold_library(quadtune_cli)
# The command files parse a command line and call a library: -O0 (their run time is microseconds
# a process). Measured (CPU s to compile the one unity batch): clang with the sanitizers 33 -> 13,
# GCC 17 -> 14. The other cold layers stay at -O1: at -O0 under the sanitizers they compiled 65 s
# faster but ran 55 s slower over the suite (the quick study 47 -> 80 s, its kill test 24 -> 41 s).
target_compile_options(quadtune_cli PRIVATE -O0)
target_link_libraries(quadtune_cli PUBLIC quadtune::study CLI11::CLI11)
# One unity batch for every command file: CLI11, parsed and instantiated once (about 9 s a batch).
set_target_properties(quadtune_cli PROPERTIES UNITY_BUILD_BATCH_SIZE 16)
if(MPI_CXX_FOUND)  # verify under mpirun: the ranks share every batch (experiments/cli/mpi_comm.h)
  target_sources(quadtune_cli PRIVATE mpi_comm.cpp)
  target_link_libraries(quadtune_cli PRIVATE MPI::MPI_CXX)
  target_compile_definitions(quadtune_cli PRIVATE QUADTUNE_HAVE_MPI)
endif()

add_executable(quadtune main.cpp)
target_link_libraries(quadtune PRIVATE quadtune::cli)
# Where the README's commands run it: build/experiments/quadtune.
set_target_properties(quadtune PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}/experiments")
include(GNUInstallDirs)
install(TARGETS quadtune RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
