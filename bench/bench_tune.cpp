// Speed of the tuning objective: one candidate of the conical experiment over the default 16
// training scenarios (seeds 101-116), PID and FEL, on 1 and 2 threads. Counters: evaluations per
// second and flights per second; parallel efficiency = (rate on 2 threads) / (2 x rate on 1).
#include <benchmark/benchmark.h>

#include "experiments/io/config.h"
#include "tuning/tune.h"

namespace {

using namespace quadtune;

void objective(benchmark::State& state, const std::string& controller) {
  const int threads = static_cast<int>(state.range(0));
  const Scenario base = load_experiment(QUADTUNE_SOURCE_DIR "/experiments/conical.toml",
                                        {"experiment.controller=\"" + controller + "\""})
                            .scenario;
  const std::vector<Scenario> training = scenario_set({base}, 101, 16, {1.0});
  TuneSettings t;
  const std::vector<TuneParameter> params = resolve_parameters(t, base.controller.kind, base);
  std::vector<double> x;
  for (const auto& p : params) x.push_back(p.start);
  const ObjectiveOptions o;
  for (auto _ : state) {
    SetScore s = score(training, params, x, o, threads);
    benchmark::DoNotOptimize(s);
  }
  state.counters["evaluations_per_s"] =
      benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["flights_per_s"] = benchmark::Counter(16.0, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_TuneObjectivePid(benchmark::State& s) { objective(s, "pid"); }
void BM_TuneObjectiveFel(benchmark::State& s) { objective(s, "fel"); }
BENCHMARK(BM_TuneObjectivePid)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_TuneObjectiveFel)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
