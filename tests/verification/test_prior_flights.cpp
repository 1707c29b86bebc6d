// Repeated flights (verification/prior_flights.h, issue 13 §2): a campaign with K prior flights
// equals the chain flown by hand (K flights through simulate() carrying the weights, then the
// held-out flight), through the library and through the command line (verify, then simulate
// --init-weights); frozen weights stay bit-equal during the held-out flight; the prior seeds come
// from their own stream (the held-out draws do not move); the records do not depend on the
// thread count; PID flies its held-out flight alone; the bound is checked by the reader and the
// flag. Flights are 3 s long (experiment.duration).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "sim/rng.h"
#include "verification/campaign.h"
#include "verification/prior_flights.h"

#include "tests/support.h"

#ifndef QUADTUNE_BIN
#error "QUADTUNE_BIN must be the path of the quadtune executable"
#endif

namespace quadtune {
namespace {

using namespace test_support;

Scenario short_flight(const std::string& controller) {
  return load_experiment(kConical, {"experiment.duration=3", "experiment.controller=\"" + controller + "\""})
      .scenario;
}

CampaignSettings prior_campaign(long prior, PriorLearning learning, std::vector<ControllerKind> kinds) {
  CampaignSettings c;
  c.controllers = std::move(kinds);
  c.runs = 2;
  c.seed = 7;
  c.mass.kind = MassDistribution::Kind::kUniform;
  c.mass.lo = 0.95;
  c.mass.hi = 1.05;
  c.prior = {prior, learning};
  return c;
}

bool same_weights(const std::array<FelWeights, 3>& a, const std::array<FelWeights, 3>& b) {
  for (int i = 0; i < 3; ++i)
    if (a[i].w1 != b[i].w1 || a[i].b1 != b[i].b1 || a[i].w2 != b[i].w2 || a[i].b2 != b[i].b2) return false;
  return true;
}

void expect_same_metrics(const Metrics& a, const Metrics& b, const std::string& what) {
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < 7; ++m) {
      const double x = a.channel[c][m], y = b.channel[c][m];  // x, y have no IAC (NaN in both)
      if (!(std::isnan(x) && std::isnan(y))) {
        EXPECT_EQ(x, y) << what << " channel " << c << " metric " << m;
      }
    }
}

TEST(PriorFlights, SeedsComeFromTheirOwnStream) {
  const std::uint64_t s = derive_seed(7, 3);
  EXPECT_EQ(prior_flight_seed(s, 0), derive_seed(s ^ fnv1a64("prior_flights"), 0));
  EXPECT_EQ(prior_flight_seed(s, 2), derive_seed(s ^ fnv1a64("prior_flights"), 2));
  EXPECT_NE(prior_flight_seed(s, 0), prior_flight_seed(s, 1));
  EXPECT_NE(prior_flight_seed(s, 0), s);
  EXPECT_LT(prior_flight_seed(s, 5), std::uint64_t{1} << 63);  // replayable with simulate --seed
  // The run's own draws do not move with K.
  const Scenario base = short_flight("fel");
  const RunDraw d0 = draw_run(prior_campaign(0, PriorLearning::kOn, {ControllerKind::kFel}), base, 1);
  const RunDraw d3 = draw_run(prior_campaign(3, PriorLearning::kOn, {ControllerKind::kFel}), base, 1);
  EXPECT_EQ(d0.seed, d3.seed);
  EXPECT_EQ(d0.mass_factor, d3.mass_factor);
  EXPECT_EQ(d0.weight_change_time, d3.weight_change_time);
}

// The K = 3 campaign's FEL records equal the chain flown by hand through simulate().
TEST(PriorFlights, CampaignEqualsTheChainByHand) {
  const Scenario fel = short_flight("fel");
  for (const PriorLearning learning : {PriorLearning::kOn, PriorLearning::kFrozen}) {
    const CampaignSettings c = prior_campaign(3, learning, {ControllerKind::kFel});
    const std::vector<RunRecord> rec = fly_runs(c, {fel}, 0, c.runs, 2);
    ASSERT_EQ(rec.size(), 2u);
    for (long run = 0; run < c.runs; ++run) {
      const RunDraw d = draw_run(c, fel, run);
      Scenario s = run_scenario(c, fel, d);
      std::optional<std::array<FelWeights, 3>> w;
      for (long k = 0; k < 3; ++k) {
        Scenario p = s;
        p.seed = derive_seed(d.seed ^ fnv1a64("prior_flights"), static_cast<std::uint64_t>(k));
        p.controller.fel_initial_weights = w;
        const RunResult r = simulate(p);
        ASSERT_EQ(r.status, RunStatus::kOk) << "prior flight " << k;
        w = r.fel_final_weights;
      }
      s.controller.fel_initial_weights = w;
      if (learning == PriorLearning::kFrozen) s.controller.fel.learning_rate = {0.0, 0.0, 0.0};
      const RunResult held = simulate(s);
      const RunRecord& r = rec[static_cast<std::size_t>(run)];
      EXPECT_EQ(r.status, held.status);
      EXPECT_EQ(r.prior_diverged, 0);
      expect_same_metrics(r.metrics, held.metrics,
                          std::string(to_string(learning)) + " run " + std::to_string(run));
      // Frozen: the held-out flight ends with the weights it started from, bit for bit; on: it learns.
      ASSERT_TRUE(held.fel_final_weights);
      EXPECT_EQ(same_weights(*held.fel_final_weights, *w), learning == PriorLearning::kFrozen);
    }
  }
}

// The prior flights change the held-out flight (the weights are carried), frozen differs from on,
// and the records are the same for 1 and 2 threads. PID flies its held-out flight alone.
TEST(PriorFlights, CarriesWeightsDeterministicallyAndLeavesThePidAlone) {
  const std::vector<Scenario> bases = {short_flight("pid"), short_flight("fel")};
  const std::vector<ControllerKind> kinds = {ControllerKind::kPid, ControllerKind::kFel};
  const auto none = fly_runs(prior_campaign(0, PriorLearning::kOn, kinds), bases, 0, 2, 1);
  const auto on1 = fly_runs(prior_campaign(2, PriorLearning::kOn, kinds), bases, 0, 2, 1);
  const auto on2 = fly_runs(prior_campaign(2, PriorLearning::kOn, kinds), bases, 0, 2, 2);
  const auto frozen = fly_runs(prior_campaign(2, PriorLearning::kFrozen, kinds), bases, 0, 2, 2);
  ASSERT_EQ(on1.size(), 4u);
  for (std::size_t i = 0; i < on1.size(); ++i) {
    expect_same_metrics(on1[i].metrics, on2[i].metrics, "threads, record " + std::to_string(i));
    EXPECT_EQ(on1[i].draw.seed, none[i].draw.seed);
    const bool is_fel = on1[i].controller == 1;
    if (!is_fel) {
      expect_same_metrics(on1[i].metrics, none[i].metrics, "pid, record " + std::to_string(i));
      expect_same_metrics(frozen[i].metrics, none[i].metrics, "pid frozen, record " + std::to_string(i));
    } else {
      EXPECT_NE(on1[i].metrics.channel[kChPhi][0], none[i].metrics.channel[kChPhi][0]) << "record " << i;
      EXPECT_NE(on1[i].metrics.channel[kChPhi][0], frozen[i].metrics.channel[kChPhi][0]) << "record " << i;
    }
  }
}

// The chains stage by stage in lanes (fly_after_prior_batch, what campaigns fly) are
// fly_after_prior's one by one, bit for bit, outcomes included; PID runs fly alone in the batch.
TEST(PriorFlights, BatchOfChainsEqualsEachChainAlone) {
  std::vector<Scenario> held;
  for (int i = 0; i < 5; ++i) {
    Scenario s = short_flight(i == 2 ? "pid" : "fel");
    s.seed = 100 + static_cast<std::uint64_t>(i);
    s.true_mass_factor = 1.0 + 0.01 * i;
    held.push_back(s);
  }
  for (const PriorLearning learning : {PriorLearning::kOn, PriorLearning::kFrozen}) {
    const PriorFlights p{2, learning};
    std::vector<PriorOutcome> outcomes;
    const std::vector<RunResult> batch = fly_after_prior_batch(held, p, 2, &outcomes);
    ASSERT_EQ(batch.size(), held.size());
    for (std::size_t i = 0; i < held.size(); ++i) {
      PriorOutcome o;
      const RunResult alone = fly_after_prior(held[i], p, &o);
      const std::string what = std::string(to_string(learning)) + " run " + std::to_string(i);
      EXPECT_EQ(batch[i].status, alone.status) << what;
      expect_same_metrics(batch[i].metrics, alone.metrics, what);
      EXPECT_EQ(outcomes[i].flown, o.flown) << what;
      EXPECT_EQ(outcomes[i].diverged, o.diverged) << what;
      EXPECT_EQ(o.flown, i == 2 ? 0 : 2) << what;
      ASSERT_EQ(batch[i].fel_final_weights.has_value(), alone.fel_final_weights.has_value());
      if (alone.fel_final_weights) {
        EXPECT_TRUE(same_weights(*batch[i].fel_final_weights, *alone.fel_final_weights));
      }
    }
  }
}

TEST(PriorFlights, BoundIsChecked) {
  PriorFlights p{kMaxPriorFlights, PriorLearning::kOn};
  std::string err;
  EXPECT_TRUE(p.IsValid(&err));
  p.count = kMaxPriorFlights + 1;
  EXPECT_FALSE(p.IsValid(&err));
  EXPECT_NE(err.find("prior_flights"), std::string::npos) << err;
  EXPECT_EQ(prior_learning_from_string("frozen"), PriorLearning::kFrozen);
  EXPECT_EQ(prior_learning_from_string("off"), std::nullopt);
}

class PriorFlightsCli : public TempDirTest {};

// [verify] prior_flights and prior_learning are read; an out-of-range value names the key.
TEST_F(PriorFlightsCli, VerifySectionIsRead) {
  const Experiment ex =
      load_checked_experiment(kConical, {"verify.prior_flights=4", "verify.prior_learning=\"frozen\""});
  const CampaignSettings c = read_verify_settings(ex);
  EXPECT_EQ(c.prior.count, 4);
  EXPECT_EQ(c.prior.learning, PriorLearning::kFrozen);
  try {
    (void)load_checked_experiment(kConical, {"verify.prior_flights=" + std::to_string(kMaxPriorFlights + 1)});
    ADD_FAILURE() << "no error";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("prior_flights"), std::string::npos) << e.what();
  }
  const auto r =
      run_in(dir_, QUADTUNE_BIN,
             {"verify", kConical, "--prior-flights", std::to_string(kMaxPriorFlights + 1), "--quiet"});
  EXPECT_EQ(r.rc, 2) << r.err;
  EXPECT_NE(r.err.find("--prior-flights"), std::string::npos) << r.err;
}

// verify --prior-flights 2 and run 0 flown by hand with the commands of the header: simulate the
// two prior flights (fel_weights.json carried with --init-weights), then the held-out flight.
TEST_F(PriorFlightsCli, VerifyEqualsSimulateChainByHand) {
  const auto v =
      run_in(dir_, QUADTUNE_BIN,
             {"verify", kConical, "--controllers", "pid,fel", "--runs", "1", "--seed", "3", "--prior-flights",
              "2", "--prior-learning", "frozen", "--set", "experiment.duration=3", "--out", "v", "--quiet"});
  ASSERT_EQ(v.rc, 0) << v.err;
  const auto rows = lines(slurp(dir_ / "v" / "runs.csv"));
  ASSERT_GT(rows.size(), 1u);
  EXPECT_EQ(
      rows[0],
      "run,controller,seed,mass_factor,status,channel,metric,value,weight_change_time,t_end,prior_flights,"
      "prior_learning,prior_diverged");
  std::map<std::string, std::string> fel_value;  // channel/metric -> value
  std::string seed, mass, wct;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const auto f = split(rows[i]);
    ASSERT_EQ(f.size(), 13u) << rows[i];
    if (f[1] == "pid") {
      EXPECT_EQ(f[10], "0");
      EXPECT_EQ(f[11], "none");
      continue;
    }
    EXPECT_EQ(f[10], "2");
    EXPECT_EQ(f[11], "frozen");
    EXPECT_EQ(f[12], "0");
    seed = f[2], mass = f[3], wct = f[8];
    fel_value[f[5] + "/" + f[6]] = f[7];
  }
  ASSERT_FALSE(seed.empty());
  const std::uint64_t s = std::stoull(seed);
  const std::vector<std::string> common = {"--controller", "fel",
                                           "--set",        "experiment.duration=3",
                                           "--set",        "plant.true_mass_factor=" + mass,
                                           "--set",        "weight_change.time=" + wct,
                                           "--quiet"};
  std::string weights;
  for (long k = 0; k < 2; ++k) {
    std::vector<std::string> args = {"simulate", kConical,
                                     "--seed",   std::to_string(prior_flight_seed(s, k)),
                                     "--out",    "p" + std::to_string(k)};
    args.insert(args.end(), common.begin(), common.end());
    if (!weights.empty()) args.insert(args.end(), {"--init-weights", weights});
    const auto r = run_in(dir_, QUADTUNE_BIN, args);
    ASSERT_EQ(r.rc, 0) << r.err;
    weights = (dir_ / ("p" + std::to_string(k)) / "fel_weights.json").string();
  }
  std::vector<std::string> args = {
      "simulate", kConical,         "--seed", seed,    "--out",
      "held",     "--init-weights", weights,  "--set", "attitude.fel.learning_rate=[0, 0, 0]"};
  args.insert(args.end(), common.begin(), common.end());
  const auto r = run_in(dir_, QUADTUNE_BIN, args);
  ASSERT_EQ(r.rc, 0) << r.err;
  const auto m = lines(slurp(dir_ / "held" / "metrics.csv"));
  ASSERT_GT(m.size(), 1u);
  // Every tracking row (runs.csv holds those; the requirement rows after them are simulate's own).
  std::size_t compared = 0;
  for (std::size_t i = 1; i < m.size(); ++i) {
    const auto f = split(m[i]);
    ASSERT_EQ(f.size(), 3u);
    if (std::find(kMetricNames.begin(), kMetricNames.end(), f[1]) == kMetricNames.end()) continue;
    EXPECT_EQ(fel_value.at(f[0] + "/" + f[1]), f[2]) << m[i];
    ++compared;
  }
  EXPECT_EQ(compared, fel_value.size());
  EXPECT_EQ(compared, 40u);
  // Frozen: the held-out flight ends with the weights it started from.
  const auto start = nlohmann::json::parse(slurp(weights))["weights"];
  const auto end = nlohmann::json::parse(slurp(dir_ / "held" / "fel_weights.json"))["weights"];
  EXPECT_EQ(start, end);
}

}  // namespace
}  // namespace quadtune
