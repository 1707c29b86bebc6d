// Reading user files: a 10^6-row waypoint CSV (39 MB) through the CSV reader, the limit that
// tests/hardening/test_limits.cpp checks for correctness. Counter: rows per second.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <benchmark/benchmark.h>
#include <unistd.h>

#include "experiments/io/waypoints.h"

namespace {

void BM_ReadMillionRowWaypointCsv(benchmark::State& state) {
  const std::filesystem::path p =
      std::filesystem::temp_directory_path() / ("quadtune_bench_" + std::to_string(::getpid()) + ".csv");
  {
    std::ofstream out(p);
    out << "t,x,y,z,psi\n";
    char line[96];
    for (long i = 0; i < 1'000'000; ++i) {
      std::snprintf(line, sizeof line, "%ld.5,%.6f,%.6f,2.0,%.4f\n", i, std::sin(i * 1e-3),
                    std::cos(i * 1e-3), 1e-4 * static_cast<double>(i % 1000));
      out << line;
    }
  }
  long rows = 0;
  for (auto _ : state) {
    const auto w = quadtune::read_waypoints_csv(p);
    rows += static_cast<long>(w.size());
    benchmark::DoNotOptimize(w.data());
  }
  std::filesystem::remove(p);
  state.counters["rows_per_s"] = benchmark::Counter(static_cast<double>(rows), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ReadMillionRowWaypointCsv)->Unit(benchmark::kMillisecond);

}  // namespace
