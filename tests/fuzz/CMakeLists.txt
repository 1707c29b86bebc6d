# libFuzzer targets for the readers of user files (tests/fuzz/fuzz_targets.h). Built when
# QUADTUNE_FUZZ is ON, with clang (libFuzzer is part of it) and the sanitizers:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DQUADTUNE_FUZZ=ON -DQUADTUNE_SANITIZE=ON
# scripts/fuzz.sh [SECONDS] does this, builds the targets and runs each one.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "QUADTUNE_FUZZ needs clang (CC=clang CXX=clang++): libFuzzer comes with it (Debian: clang, libfuzzer-14-dev)")
endif()
if(NOT QUADTUNE_SANITIZE)
  message(FATAL_ERROR "QUADTUNE_FUZZ needs -DQUADTUNE_SANITIZE=ON: the fuzzers look for AddressSanitizer and UBSan reports")
endif()

# Coverage feedback from the code under test: the simulator core and the experiment readers.
foreach(lib quadtune_sim quadtune_io quadtune_workflows)
  target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
endforeach()

foreach(target experiment waypoints weights flight_log)
  add_executable(fuzz_${target} fuzz_${target}.cpp fuzz_common.cpp)
  target_compile_definitions(fuzz_${target} PRIVATE QUADTUNE_LIBFUZZER)
  target_compile_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${target} PRIVATE quadtune::experiments)
endforeach()
