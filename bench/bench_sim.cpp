// Inner-loop speed of the simulator core: the 60 s conical flight on one core, without writing a
// time series (O(1) memory), and its parts. Counters: ns per control step, simulated seconds per
// wall second.
#include <benchmark/benchmark.h>

#include "experiments/io/config.h"
#include "sim/plant_lanes.h"
#include "sim/simulator.h"

namespace {

using namespace quadtune;

Scenario conical(const std::string& controller) {
  return load_experiment(QUADTUNE_SOURCE_DIR "/experiments/conical.toml",
                         {"experiment.controller=\"" + controller + "\""})
      .scenario;
}

void flight(benchmark::State& state, const std::string& controller) {
  const Scenario sc = conical(controller);
  long steps = 0;
  for (auto _ : state) {
    RunResult r = simulate(sc);
    benchmark::DoNotOptimize(r);
    steps += r.rows;
  }
  state.counters["ns_per_step"] = benchmark::Counter(
      static_cast<double>(steps) * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["realtime_factor"] =
      benchmark::Counter(static_cast<double>(steps) * sc.control_period_s, benchmark::Counter::kIsRate);
}

void BM_ConicalFlightPid(benchmark::State& s) { flight(s, "pid"); }
void BM_ConicalFlightFuzzyPid(benchmark::State& s) { flight(s, "fuzzy_pid"); }
void BM_ConicalFlightFel(benchmark::State& s) { flight(s, "fel"); }
BENCHMARK(BM_ConicalFlightPid)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ConicalFlightFuzzyPid)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ConicalFlightFel)->Unit(benchmark::kMillisecond);

// 1,000 seeds of the conical PID flight through simulate_batch on 2 threads: the C++ side of the
// Python module's cost (bench/python_batch.py flies the same batch through
// quadtune.simulate_batch and prints the ratio).
void BM_SimulateBatch1000Pid(benchmark::State& state) {
  std::vector<Scenario> scenarios(1000, conical("pid"));
  for (std::size_t i = 0; i < scenarios.size(); ++i) scenarios[i].seed = i + 1;
  for (auto _ : state) {
    auto r = simulate_batch(scenarios, 2);
    benchmark::DoNotOptimize(r);
  }
}
BENCHMARK(BM_SimulateBatch1000Pid)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

// 256 seeds of one controller on one thread with W flights in lockstep (sim/plant_lanes.h):
// what the lanes gain per flight. Arguments: controller (0 pid, 1 fuzzy_pid, 2 fel), W.
void BM_BatchLanes(benchmark::State& state) {
  static constexpr const char* kinds[3] = {"pid", "fuzzy_pid", "fel"};
  const int lanes = static_cast<int>(state.range(1));
  if (!lanes_supported(lanes)) {
    state.SkipWithError("this processor does not run that width");
    return;
  }
  std::vector<Scenario> scenarios(256, conical(kinds[state.range(0)]));
  for (std::size_t i = 0; i < scenarios.size(); ++i) scenarios[i].seed = i + 1;
  for (auto _ : state) {
    auto r = simulate_batch(scenarios, 1, {.lanes = lanes});
    benchmark::DoNotOptimize(r);
  }
  state.counters["us_per_flight"] =
      benchmark::Counter(static_cast<double>(scenarios.size()) * 1e-6,
                         benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_BatchLanes)
    ->ArgsProduct({{0, 1, 2}, {1, 2, 4, 8}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);

void BM_PlantDerivative(benchmark::State& state) {
  PlantParams p;
  StateVector s;
  s << 0.1, 0.2, 2.0, 0.3, -0.2, 0.8, 0.05, -0.04, 0.08, 0.3, -0.2, 0.1;
  ControlInput u{4.3, {0.01, -0.02, 0.003}};
  PlantForcing f;
  for (auto _ : state) {
    benchmark::DoNotOptimize(s);
    StateVector d = plant_derivative(p, s, u, f);
    benchmark::DoNotOptimize(d);
  }
}
BENCHMARK(BM_PlantDerivative);

void BM_ControlPeriodRk4x4(benchmark::State& state) {
  PlantParams p;
  StateVector s;
  s << 0.1, 0.2, 2.0, 0.3, -0.2, 0.8, 0.05, -0.04, 0.08, 0.3, -0.2, 0.1;
  const StateVector s0 = s;
  ControlInput u{4.3, {0.0, 0.0, 0.0}};
  PlantForcing f;
  for (auto _ : state) {
    s = s0;
    integrate_period(p, u, f, 0.01, 4, s);
    benchmark::DoNotOptimize(s);
  }
}
BENCHMARK(BM_ControlPeriodRk4x4);

void BM_ConicalReference(benchmark::State& state) {
  ConicalTrajectory t{ConicalParams{}};
  double time = 0.0;
  for (auto _ : state) {
    ReferencePoint r = t.at(time);
    double phi, theta;
    feedforward_attitude(r, 9.81, phi, theta);
    benchmark::DoNotOptimize(phi);
    benchmark::DoNotOptimize(theta);
    time += 0.01;
  }
}
BENCHMARK(BM_ConicalReference);

}  // namespace
