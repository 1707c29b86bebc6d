// A campaign's draws (verification/campaign.h): run i's seed is derive_seed(campaign seed, i),
// spelled out here from the header's formula (SplitMix64 over the campaign seed xor FNV-1a of
// "campaign", xor i times a fixed odd constant); the mass factor and weight-change time come from
// that seed's "mass_draw" stream, in that order; a list of mass factors is cycled; run_scenario
// applies the draw and the campaign's noise and disturbance switches; the settings' checks name
// the setting. No flight is flown except in the last test (two 1 s hovers).
#include <cmath>
#include <cstdint>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sim/rng.h"
#include "tests/scenarios.h"
#include "verification/campaign.h"

namespace quadtune {
namespace {

// The derivation of campaign.h / sim/rng.h, written out independently of the library.
std::uint64_t reference_splitmix(std::uint64_t& x) {
  x += 0x9E3779B97F4A7C15ULL;
  std::uint64_t z = x;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}
std::uint64_t reference_run_seed(std::uint64_t campaign_seed, std::uint64_t run) {
  std::uint64_t fnv = 0xCBF29CE484222325ULL;  // FNV-1a 64 of "campaign"
  for (char c : std::string("campaign")) fnv = (fnv ^ static_cast<unsigned char>(c)) * 0x100000001B3ULL;
  std::uint64_t x = campaign_seed ^ fnv;
  reference_splitmix(x);
  x ^= run * 0xD1B54A32D192ED03ULL;
  return reference_splitmix(x) >> 1;
}

Scenario base_with_weight_change_at(double t) {
  Scenario s;
  s.weight_change.time_s = t;
  return s;
}

TEST(CampaignDraws, RunSeedsAreDeriveSeedOfTheCampaignSeedAndTheRunIndex) {
  CampaignSettings c;
  c.seed = 42;
  const Scenario base;
  std::set<std::uint64_t> seen;
  for (long i = 0; i < 1000; ++i) {
    const RunDraw d = draw_run(c, base, i);
    EXPECT_EQ(d.run, i);
    EXPECT_EQ(d.seed, reference_run_seed(42, static_cast<std::uint64_t>(i))) << "run " << i;
    EXPECT_LT(d.seed, std::uint64_t{1} << 63) << "run " << i << ": must replay as simulate --seed";
    seen.insert(d.seed);
  }
  EXPECT_EQ(seen.size(), 1000u);
  // Another campaign seed: other run seeds (none of the first ten repeats).
  c.seed = 43;
  for (long i = 0; i < 10; ++i) EXPECT_EQ(seen.count(draw_run(c, base, i).seed), 0u) << i;
}

TEST(CampaignDraws, AListOfMassFactorsIsCycledAndAFixedTimeIsTheExperiments) {
  CampaignSettings c;
  c.mass.kind = MassDistribution::Kind::kList;
  c.mass.list = {0.95, 1.0, 1.05};
  const Scenario base = base_with_weight_change_at(12.5);
  const double expected[] = {0.95, 1.0, 1.05, 0.95, 1.0, 1.05, 0.95};
  for (long i = 0; i < 7; ++i) {
    const RunDraw d = draw_run(c, base, i);
    EXPECT_EQ(d.mass_factor, expected[i]) << i;
    EXPECT_EQ(d.weight_change_time, 12.5) << i;
  }
  EXPECT_EQ(c.mass.describe(), "list [0.95, 1, 1.05] cycled over runs");
}

TEST(CampaignDraws, UniformDrawsAreTheMassDrawStreamTimeFirstThenMass) {
  CampaignSettings c;
  c.seed = 7;
  c.mass.kind = MassDistribution::Kind::kUniform;
  c.mass.lo = 0.9;
  c.mass.hi = 1.1;
  c.weight_change_time.uniform = true;
  c.weight_change_time.lo = 10.0;
  c.weight_change_time.hi = 30.0;
  const Scenario base = base_with_weight_change_at(20.0);
  for (long i : {0L, 1L, 17L, 999L}) {
    const RunDraw d = draw_run(c, base, i);
    Rng rng = Rng::for_stream(reference_run_seed(7, static_cast<std::uint64_t>(i)), "mass_draw");
    const double u_time = rng.uniform01(), u_mass = rng.uniform01();
    EXPECT_EQ(d.weight_change_time, 10.0 + 20.0 * u_time) << i;
    EXPECT_EQ(d.mass_factor, 0.9 + (1.1 - 0.9) * u_mass) << i;
    EXPECT_GE(d.mass_factor, 0.9);
    EXPECT_LT(d.mass_factor, 1.1);
    // The same draw for every controller and every call: a function of (campaign seed, run) only.
    Scenario other = base;
    other.controller.kind = ControllerKind::kFel;
    const RunDraw again = draw_run(c, other, i);
    EXPECT_EQ(again.seed, d.seed);
    EXPECT_EQ(again.mass_factor, d.mass_factor);
    EXPECT_EQ(again.weight_change_time, d.weight_change_time);
  }
}

TEST(CampaignDraws, ATruncatedNormalStaysInItsWindowAndLeavesTheTimeDrawAlone) {
  CampaignSettings c;
  c.mass.kind = MassDistribution::Kind::kNormal;
  c.mass.mean = 1.0;
  c.mass.std = 0.2;
  c.mass.lo = 0.98;  // a narrow window: most normal draws are rejected
  c.mass.hi = 1.02;
  c.weight_change_time.uniform = true;
  c.weight_change_time.lo = 0.0;
  c.weight_change_time.hi = 1.0;
  const Scenario base;
  for (long i = 0; i < 200; ++i) {
    const RunDraw d = draw_run(c, base, i);
    EXPECT_GE(d.mass_factor, 0.98) << i;
    EXPECT_LE(d.mass_factor, 1.02) << i;
    // The time is drawn before the variable number of normal draws: the stream's first number.
    EXPECT_EQ(d.weight_change_time, Rng::for_stream(d.seed, "mass_draw").uniform01()) << i;
  }
}

TEST(CampaignDraws, RunScenarioAppliesTheDrawAndTheCampaignsSwitches) {
  CampaignSettings c;
  c.noise_scale = 0.5;
  Scenario base;
  base.noise.position_std_m = 0.1;
  base.noise.attitude_std_rad = 0.2;
  base.noise.velocity_std_mps = 0.4;
  base.noise.rate_std_radps = 0.8;  // the gyro's rate noise (noise.rate_std) scales like the others
  const RunDraw d{3, 123456789, 1.07, 4.5, {}};
  Scenario s = run_scenario(c, base, d);
  EXPECT_EQ(s.seed, 123456789u);
  EXPECT_EQ(s.true_mass_factor, 1.07);
  EXPECT_EQ(s.weight_change.time_s, 4.5);
  EXPECT_EQ(s.noise.position_std_m, 0.05);
  EXPECT_EQ(s.noise.attitude_std_rad, 0.1);
  EXPECT_EQ(s.noise.velocity_std_mps, 0.2);
  EXPECT_EQ(s.noise.rate_std_radps, 0.4);
  EXPECT_TRUE(s.noise.enabled);
  EXPECT_TRUE(s.disturbances_enabled);
  // A switch is on only when both the experiment and the campaign have it on.
  c.noise = false;
  EXPECT_FALSE(run_scenario(c, base, d).noise.enabled);
  c.noise = true;
  base.noise.enabled = false;
  EXPECT_FALSE(run_scenario(c, base, d).noise.enabled);
  c.disturbances = false;
  EXPECT_FALSE(run_scenario(c, base, d).disturbances_enabled);
}

TEST(CampaignSettingsCheck, EveryBadSettingIsNamed) {
  auto error_of = [](const CampaignSettings& c) {
    std::string e;
    EXPECT_FALSE(c.IsValid(&e));
    return e;
  };
  std::string e;
  EXPECT_TRUE(CampaignSettings{}.IsValid(&e)) << e;
  CampaignSettings c;
  c.controllers = {ControllerKind::kPid, ControllerKind::kPid};
  EXPECT_EQ(error_of(c), "controllers: pid given twice");
  c = {};
  c.runs = 0;
  EXPECT_EQ(error_of(c), "runs: found 0, expected an integer in [1, 100000000]");  // kMinRuns..kMaxRuns
  c = {};
  c.confidence = 1.0;
  EXPECT_EQ(error_of(c), "confidence: found 1, expected a number in (0, 1)");
  c = {};
  c.until_halfwidth = 0.01;
  c.max_runs = 50;
  EXPECT_EQ(error_of(c), "max_runs: found 50, expected >= runs (100) with until_halfwidth");
  c = {};
  c.mass.list = {1.0, -0.5};
  EXPECT_EQ(error_of(c), "mass_factors: found -0.5, expected finite numbers > 0");
  c = {};
  c.mass.kind = MassDistribution::Kind::kUniform;
  c.mass.lo = 1.2;
  c.mass.hi = 1.1;
  EXPECT_EQ(error_of(c), "mass_lo, mass_hi: found [1.2, 1.1], expected 0 < mass_lo < mass_hi");
  c = {};
  c.weight_change_time.uniform = true;
  c.weight_change_time.lo = 5.0;
  c.weight_change_time.hi = 1.0;
  EXPECT_EQ(error_of(c), "weight_change_time: found [5, 1], expected finite lo <= hi (s)");
}

TEST(CampaignSettingsCheck, VariantNamesAreUniqueAndAControllersNameIsOnlyItsOwn) {
  std::string e;
  CampaignSettings c;
  c.controllers = {ControllerKind::kPid, ControllerKind::kPid, ControllerKind::kFel};
  c.variants = {"pid", "tuned", "fel"};
  EXPECT_TRUE(c.IsValid(&e)) << e;
  EXPECT_EQ(c.variant_name(1), "tuned");
  c.variants = {"pid", "pid", "fel"};
  EXPECT_FALSE(c.IsValid(&e));
  EXPECT_EQ(e, "variants: pid given twice");
  c.variants = {"pid", "fel", "x"};
  EXPECT_FALSE(c.IsValid(&e));
  EXPECT_EQ(e, "variant \"fel\" flies pid: a controller's name names only that controller's variant");
  c.variants = {"pid", "all", "x"};
  EXPECT_FALSE(c.IsValid(&e));
  EXPECT_EQ(e, "variant name \"all\": reserved");
  c.variants = {"pid"};
  EXPECT_FALSE(c.IsValid(&e));
  EXPECT_EQ(e, "variants: one name per controller expected");
}

// The draw of a key, by hand: the uniform of the stream "draw/<key>" of the run seed, mapped to
// [lo, hi]; a list cycled over runs; a truncated normal inside its window.
TEST(CampaignDraws, AKeyIsDrawnFromItsOwnStreamAndLandsInEveryScenarioOfTheRun) {
  CampaignSettings c;
  c.add_draw(parse_key_draw("plant.Ix", "uniform:0.002:0.003"));
  c.add_draw(parse_key_draw("actuators.time_constant[2]", "list:0.01,0.02,0.03"));
  c.add_draw(parse_key_draw("plant.Iz", "normal:0.0045:0.001:0.004:0.005"));
  const Scenario base;
  for (long run = 0; run < 20; ++run) {
    const RunDraw d = draw_run(c, base, run);
    ASSERT_EQ(d.values.size(), 3u);
    Rng rng = Rng::for_stream(d.seed, "draw/plant.Ix");
    EXPECT_EQ(d.values[0], 0.002 + (0.003 - 0.002) * rng.uniform01());
    EXPECT_EQ(d.values[1], (std::vector<double>{0.01, 0.02, 0.03})[static_cast<std::size_t>(run % 3)]);
    EXPECT_GE(d.values[2], 0.004);
    EXPECT_LE(d.values[2], 0.005);
    const Scenario s = run_scenario(c, base, d);
    EXPECT_EQ(s.plant.Ix, d.values[0]);
    EXPECT_EQ(s.actuators.time_constant_s[2], d.values[1]);
    EXPECT_EQ(s.plant.Iz, d.values[2]);
    // The mass and weight-change draws keep their own stream: unchanged by the key draws.
    EXPECT_EQ(d.mass_factor, draw_run(CampaignSettings{}, base, run).mass_factor);
  }
  // The mass factor and the weight-change time are the two special keys.
  c.add_draw(parse_key_draw("plant.true_mass_factor", "uniform:0.9:1.1"));
  c.add_draw(parse_key_draw("weight_change.time", "uniform:10:20"));
  EXPECT_EQ(c.draws.size(), 3u);
  EXPECT_EQ(c.mass.kind, MassDistribution::Kind::kUniform);
  EXPECT_EQ(c.mass.lo, 0.9);
  EXPECT_TRUE(c.weight_change_time.uniform);
  EXPECT_EQ(c.weight_change_time.hi, 20.0);
  EXPECT_THROW(c.add_draw(parse_key_draw("plant.Ix", "uniform:0.002:0.003")), std::invalid_argument);
  EXPECT_THROW(c.add_draw(parse_key_draw("weight_change.time", "list:1,2")), std::invalid_argument);
}

TEST(CampaignDraws, ABadSpecIsRefusedNamingItAndWhatIsAllowed) {
  auto error_of = [](const std::string& key, const std::string& spec) {
    try {
      (void)parse_key_draw(key, spec);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_EQ(error_of("plant.Ix", "uniform:0.003:0.002"),
            "\"plant.Ix=uniform:0.003:0.002\": expected LO < HI");
  EXPECT_NE(error_of("plant.Ix", "uniform:1").find("not a distribution; allowed: uniform:LO:HI"),
            std::string::npos);
  EXPECT_NE(error_of("plant.Ix", "list:0.002,abc").find("\"abc\" is not a finite number"), std::string::npos);
  EXPECT_NE(error_of("plant.Ix", "list:0.002,-1").find("-1 is outside the key's range"), std::string::npos);
  EXPECT_NE(error_of("plant.Ix", "normal:0.002:0").find("expected STD > 0"), std::string::npos);
  EXPECT_NE(error_of("plant.Ix", "normal:0.002:0.001:0.006:0.007").find("less than 0.1 %"),
            std::string::npos);
  EXPECT_EQ(error_of("trajectory.conical.z0", "normal:2:0.1"), "(accepted)");  // its range is unbounded
  EXPECT_NE(error_of("attitude.pid.phi.kp", "normal:0.007:0.001").find("give bounds"), std::string::npos);
  EXPECT_EQ(error_of("actuators.delay_steps", "list:0,1,2"), "(accepted)");  // an integer key, rounded
  // An integer key's drawn value is the integer it flies with (runs.csv, the replay command).
  const KeyDraw steps = parse_key_draw("actuators.delay_steps", "uniform:0:3");
  for (long run = 0; run < 10; ++run) {
    const double v = steps.sample(derive_seed(1, static_cast<std::uint64_t>(run)), run);
    EXPECT_EQ(v, std::round(v));
    EXPECT_TRUE(v >= 0.0 && v <= 3.0) << v;
  }
}

// The tests' hover scenario (tests/scenarios.h) with the weight change inside its flight.
Scenario hover(double duration) {
  Scenario s = test_support::hover_scenario(duration);
  s.weight_change.time_s = 0.5;
  return s;
}

TEST(CampaignFlights, RecordsAreIndexedByRunAndControllerWhateverTheThreads) {
  CampaignSettings c;
  c.controllers = {ControllerKind::kPid};
  const Scenario base = hover(1.0);
  const std::vector<RunRecord> one = fly_runs(c, {base}, 2, 4, 1), two = fly_runs(c, {base}, 2, 4, 2);
  ASSERT_EQ(one.size(), 2u);
  ASSERT_EQ(two.size(), 2u);
  for (std::size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(one[k].draw.run, static_cast<long>(2 + k));
    EXPECT_EQ(one[k].draw.seed, reference_run_seed(c.seed, 2 + k));
    EXPECT_EQ(one[k].controller, 0);
    EXPECT_EQ(one[k].t_end, two[k].t_end);
    EXPECT_EQ(one[k].metrics.channel[kChZ].rmse, two[k].metrics.channel[kChZ].rmse);
  }
  EXPECT_THROW(fly_runs(c, {base, base}, 0, 1, 1), std::invalid_argument);  // one base per controller
}

}  // namespace
}  // namespace quadtune
