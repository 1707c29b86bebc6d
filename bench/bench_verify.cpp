// Speed of a verify campaign (issue 7: a 1,000-run PID campaign of the conical experiment on 2
// threads in <= 2.5 s wall): fly_runs over runs [0, 1000) of one controller, the paper's noise,
// disturbances and weight change, a true-mass factor uniform in [0.9, 1.1], on 1 and 2 threads.
// Counter runs_per_s; parallel efficiency = (rate on 2 threads) / (2 x rate on 1). The command adds
// the statistics and the files (README: `time quadtune verify ...`).
#include <benchmark/benchmark.h>

#include "experiments/io/config.h"
#include "verification/campaign.h"

namespace {

using namespace quadtune;

void campaign(benchmark::State& state, ControllerKind kind, const char* name) {
  const int threads = static_cast<int>(state.range(0));
  constexpr long kRuns = 1000;
  const Scenario base = load_experiment(QUADTUNE_SOURCE_DIR "/experiments/conical.toml",
                                        {std::string("experiment.controller=\"") + name + "\""})
                            .scenario;
  CampaignSettings c;
  c.controllers = {kind};
  c.runs = kRuns;
  c.mass.kind = MassDistribution::Kind::kUniform;
  c.mass.lo = 0.9;
  c.mass.hi = 1.1;
  for (auto _ : state) {
    std::vector<RunRecord> r = fly_runs(c, {base}, 0, kRuns, threads);
    benchmark::DoNotOptimize(r);
  }
  state.counters["runs_per_s"] =
      benchmark::Counter(static_cast<double>(kRuns), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_VerifyCampaign1000Pid(benchmark::State& s) { campaign(s, ControllerKind::kPid, "pid"); }
void BM_VerifyCampaign1000Fel(benchmark::State& s) { campaign(s, ControllerKind::kFel, "fel"); }
BENCHMARK(BM_VerifyCampaign1000Pid)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(3);
BENCHMARK(BM_VerifyCampaign1000Fel)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(2);

}  // namespace
