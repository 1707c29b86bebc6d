#include "verification/campaign.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>
#include <stdexcept>

#include <omp.h>

#include "sim/keys.h"
#include "sim/plant_lanes.h"
#include "sim/rng.h"

namespace quadtune {

bool MassDistribution::IsValid(std::string* error) const {
  if (kind == Kind::kList) {
    if (list.empty()) return fail(error, "mass_factors: empty, expected at least one factor");
    for (double m : list)
      if (!(std::isfinite(m) && m > 0.0))
        return fail(error, "mass_factors: found " + number_text(m) + ", expected finite numbers > 0");
    return true;
  }
  if (!(std::isfinite(lo) && std::isfinite(hi) && lo > 0.0 && lo < hi))
    return fail(error, "mass_lo, mass_hi: found [" + number_text(lo) + ", " + number_text(hi) +
                           "], expected 0 < mass_lo < mass_hi");
  if (kind == Kind::kNormal) {
    if (!(std::isfinite(mean) && std::isfinite(std) && std > 0.0))
      return fail(error, "mass_mean, mass_std: expected a finite mean and std > 0");
    // Rejection sampling must accept often enough to terminate: the window holds >= 1e-3 mass.
    const double a = (lo - mean) / std, b = (hi - mean) / std;
    const double p = 0.5 * (std::erfc(-b / std::sqrt(2.0)) - std::erfc(-a / std::sqrt(2.0)));
    if (!(p >= 1e-3))
      return fail(error,
                  "mass_lo, mass_hi: the truncation window holds less than 0.1 % of the normal distribution");
  }
  return true;
}

std::string MassDistribution::describe() const {
  std::ostringstream o;
  o.precision(6);
  if (kind == Kind::kList) {
    o << "list [";
    for (std::size_t i = 0; i < list.size(); ++i) o << (i ? ", " : "") << list[i];
    o << "] cycled over runs";
  } else if (kind == Kind::kUniform) {
    o << "uniform in [" << lo << ", " << hi << "]";
  } else {
    o << "normal(" << mean << ", " << std << ") truncated to [" << lo << ", " << hi << "]";
  }
  return o.str();
}

bool TimeDistribution::IsValid(std::string* error) const {
  if (!uniform) return true;
  if (!(std::isfinite(lo) && std::isfinite(hi) && lo <= hi))
    return fail(error, "weight_change_time: found [" + number_text(lo) + ", " + number_text(hi) +
                           "], expected finite lo <= hi (s)");
  return true;
}

// ---------------------------------------------------------------------------------------------
// Drawn keys

namespace {
// The normal's mass inside [lo, hi].
double normal_mass(double mean, double std, double lo, double hi) {
  const double a = (lo - mean) / std, b = (hi - mean) / std;
  return 0.5 * (std::erfc(-b / std::sqrt(2.0)) - std::erfc(-a / std::sqrt(2.0)));
}
}  // namespace

KeyDraw parse_key_draw(std::string_view key, std::string_view spec) {
  const std::string allowed =
      "; allowed: uniform:LO:HI, normal:MEAN:STD, normal:MEAN:STD:LO:HI or list:A,B,... "
      "(e.g. plant.Ix=uniform:0.0020:0.0026)";
  KeyDraw d;
  d.key = parse_key_ref(key);
  if (d.name() == "experiment.seed")
    throw std::invalid_argument(
        "experiment.seed: not drawn; every run's seed is derive_seed(campaign seed, run) "
        "(its noise and FEL streams), set by --seed");
  d.spec = std::string(spec);
  const std::string where = "\"" + d.name() + "=" + d.spec + "\"";
  const std::size_t colon = spec.find(':');
  const std::string kind(spec.substr(0, colon));
  const std::vector<std::string_view> args =
      colon == std::string_view::npos ? std::vector<std::string_view>{}
                                      : split_text(spec.substr(colon + 1), kind == "list" ? ',' : ':');
  std::vector<double> v(args.size());
  for (std::size_t i = 0; i < args.size(); ++i)
    if (!parse_finite(args[i], &v[i]))
      throw std::invalid_argument(where + ": \"" + std::string(args[i]) + "\" is not a finite number" +
                                  allowed);
  if (kind == "uniform" && v.size() == 2) {
    d.kind = KeyDraw::Kind::kUniform;
    d.lo = v[0], d.hi = v[1];
  } else if (kind == "normal" && (v.size() == 2 || v.size() == 4)) {
    d.kind = KeyDraw::Kind::kNormal;
    d.mean = v[0], d.std = v[1];
    if (v.size() == 4) d.lo = v[2], d.hi = v[3];
  } else if (kind == "list" && !v.empty()) {
    d.kind = KeyDraw::Kind::kList;
    d.list = v;
  } else {
    throw std::invalid_argument(where + ": not a distribution" + allowed);
  }
  std::string err;
  if (!d.IsValid(&err)) throw std::invalid_argument(where + ": " + err);
  return d;
}

bool KeyDraw::IsValid(std::string* error) const {
  if (!key.spec || !key.spec->numeric()) return fail(error, "not a numeric key");
  // An integer key takes the drawn value rounded to the nearest integer (set_number).
  const bool integer = key.spec->type == KeyType::kInteger;
  // An integer bound as a double inside it: 2^63 - 1 rounds up to 2^63, which no int64 holds.
  auto bound = [](std::int64_t b) {
    const double d = static_cast<double>(b);
    return d >= 9223372036854775808.0 ? std::nextafter(d, 0.0) : d;
  };
  const KeyRange r =
      integer ? KeyRange{bound(key.spec->int_lo), bound(key.spec->int_hi), true, true} : key.spec->range;
  auto outside = [&](double v) { return !r.contains(v); };
  const std::string range = key.spec->allowed();
  switch (kind) {
    case Kind::kList:
      for (double v : list)
        if (outside(v)) return fail(error, number_text(v) + " is outside the key's range: " + range);
      return true;
    case Kind::kUniform:
      if (!(lo < hi)) return fail(error, "expected LO < HI");
      if (outside(lo) || outside(hi))
        return fail(error,
                    "[" + number_text(lo) + ", " + number_text(hi) + "] leaves the key's range: " + range);
      return true;
    case Kind::kNormal:
      if (!(std > 0.0)) return fail(error, "expected STD > 0");
      if (std::isinf(lo) != std::isinf(hi) || (std::isfinite(lo) && !(lo < hi)))
        return fail(error, "expected LO < HI");
      if (std::isinf(lo) && (std::isfinite(r.lo) || std::isfinite(r.hi)))
        return fail(error, "the key's range is " + range + ": give bounds, normal:MEAN:STD:LO:HI, inside it");
      if (outside(lo) && std::isfinite(lo)) return fail(error, "LO leaves the key's range: " + range);
      if (outside(hi) && std::isfinite(hi)) return fail(error, "HI leaves the key's range: " + range);
      if (!(normal_mass(mean, std, lo, hi) >= 1e-3))
        return fail(error, "the truncation window holds less than 0.1 % of the normal distribution");
      return true;
  }
  return true;
}

double KeyDraw::sample(std::uint64_t run_seed, long run) const {
  double v;
  if (kind == Kind::kList) {
    v = list[static_cast<std::size_t>(run) % list.size()];
  } else {
    Rng rng = Rng::for_stream(run_seed, "draw/" + name());
    if (kind == Kind::kUniform) {
      v = lo + (hi - lo) * rng.uniform01();
    } else {
      do v = mean + std * rng.normal();
      while (!(v >= lo && v <= hi));
    }
  }
  // An integer key takes the nearest integer (as set_number does): the value recorded, written
  // to runs.csv and given back to `simulate --set` is the one the run flew.
  return key.spec && key.spec->type == KeyType::kInteger ? std::round(v) : v;
}

void CampaignSettings::add_draw(const KeyDraw& d) {
  const std::string n = d.name();
  for (const auto& e : draws)
    if (e.name() == n) throw std::invalid_argument("\"" + n + "\" is drawn twice; each key once");
  if (n == "plant.true_mass_factor") {
    mass.kind = d.kind == KeyDraw::Kind::kList      ? MassDistribution::Kind::kList
                : d.kind == KeyDraw::Kind::kUniform ? MassDistribution::Kind::kUniform
                                                    : MassDistribution::Kind::kNormal;
    if (d.kind == KeyDraw::Kind::kList) mass.list = d.list;
    mass.lo = d.lo, mass.hi = d.hi, mass.mean = d.mean, mass.std = d.std;
    return;
  }
  if (n == "weight_change.time") {
    if (d.kind != KeyDraw::Kind::kUniform)
      throw std::invalid_argument("\"" + n + "=" + d.spec +
                                  "\": the weight-change time takes uniform:LO:HI only (the first uniform of "
                                  "its stream mass_draw, as [verify] weight_change_time)");
    weight_change_time = {true, d.lo, d.hi};
    return;
  }
  draws.push_back(d);
}

// ---------------------------------------------------------------------------------------------
// Settings

bool valid_variant_name(std::string_view name, std::string* error) {
  if (name.empty() || name.size() > 40)
    return fail(error, "variant name \"" + std::string(name) + "\": expected 1 to 40 characters");
  for (char ch : name)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.'))
      return fail(error,
                  "variant name \"" + std::string(name) + "\": expected letters, digits, '_', '-', '.'");
  if (name == "all" || name.find("..") != std::string_view::npos || name.front() == '.')
    return fail(error, "variant name \"" + std::string(name) + "\": reserved");
  return true;
}

std::string CampaignSettings::variant_name(std::size_t j) const {
  return variants.empty() ? std::string(to_string(controllers[j])) : variants[j];
}

bool CampaignSettings::IsValid(std::string* error) const {
  if (controllers.empty())
    return fail(error, "controllers: empty, expected at least one of " + controller_names_text());
  if (!variants.empty() && variants.size() != controllers.size())
    return fail(error, "variants: one name per controller expected");
  for (std::size_t i = 0; i < controllers.size(); ++i) {
    const std::string n = variant_name(i);
    if (!valid_variant_name(n, error)) return false;
    const auto k = controller_kind_from_string(n);
    if (k && *k != controllers[i])
      return fail(error, "variant \"" + n + "\" flies " + std::string(to_string(controllers[i])) +
                             ": a controller's name names only that controller's variant");
    for (std::size_t j = 0; j < i; ++j)
      if (variant_name(j) == n)
        return fail(error, (variants.empty() ? "controllers: " : "variants: ") + n + " given twice");
  }
  for (std::size_t i = 0; i < draws.size(); ++i) {
    std::string sub;
    if (!draws[i].IsValid(&sub)) return fail(error, "draw " + draws[i].name() + ": " + sub);
  }
  auto in = [](long lo, long hi) {
    return "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  };
  if (runs < kMinRuns || runs > kMaxRuns)
    return fail(error, "runs: found " + std::to_string(runs) + ", expected " + in(kMinRuns, kMaxRuns));
  if (batch < kMinBatch || batch > kMaxBatch)
    return fail(error, "batch: found " + std::to_string(batch) + ", expected " + in(kMinBatch, kMaxBatch));
  if (!(confidence > 0.0 && confidence < 1.0))
    return fail(error, "confidence: found " + number_text(confidence) + ", expected a number in (0, 1)");
  if (bootstrap_resamples < 100) return fail(error, "bootstrap_resamples: expected >= 100");
  if (!(std::isfinite(noise_scale) && noise_scale >= 0.0))
    return fail(error, "noise_scale: expected a finite number >= 0");
  if (until_halfwidth < 0.0 || !std::isfinite(until_halfwidth))
    return fail(error, "until_halfwidth: expected a number > 0");
  if (until_halfwidth > 0.0 && max_runs < runs)
    return fail(error, "max_runs: found " + std::to_string(max_runs) + ", expected >= runs (" +
                           std::to_string(runs) + ") with until_halfwidth");
  std::string sub;
  if (!mass.IsValid(&sub)) return fail(error, sub);
  if (!weight_change_time.IsValid(&sub)) return fail(error, sub);
  if (!prior.IsValid(&sub)) return fail(error, sub);
  return true;
}

RunDraw draw_run(const CampaignSettings& c, const Scenario& base, long run) {
  RunDraw d;
  d.run = run;
  d.seed = derive_seed(c.seed, static_cast<std::uint64_t>(run));
  Rng rng = Rng::for_stream(d.seed, kStreamMassDraw);
  // The weight-change time is drawn first, so the variable number of draws a truncated normal
  // needs never shifts it.
  const double u_time = rng.uniform01();
  d.weight_change_time =
      c.weight_change_time.uniform
          ? c.weight_change_time.lo + (c.weight_change_time.hi - c.weight_change_time.lo) * u_time
          : base.weight_change.time_s;
  switch (c.mass.kind) {
    case MassDistribution::Kind::kList:
      d.mass_factor = c.mass.list[static_cast<std::size_t>(run) % c.mass.list.size()];
      break;
    case MassDistribution::Kind::kUniform:
      d.mass_factor = c.mass.lo + (c.mass.hi - c.mass.lo) * rng.uniform01();
      break;
    case MassDistribution::Kind::kNormal:
      do d.mass_factor = c.mass.mean + c.mass.std * rng.normal();
      while (!(d.mass_factor >= c.mass.lo && d.mass_factor <= c.mass.hi));
      break;
  }
  d.values.reserve(c.draws.size());
  for (const auto& k : c.draws) d.values.push_back(k.sample(d.seed, run));
  return d;
}

Scenario run_scenario(const CampaignSettings& c, const Scenario& base, const RunDraw& d) {
  Scenario s = base;
  // The drawn keys first: they stand for the experiment's values, which the campaign's switches
  // then act on (noise_scale multiplies a drawn noise std too).
  for (std::size_t k = 0; k < c.draws.size() && k < d.values.size(); ++k)
    set_number(s, c.draws[k].key, d.values[k]);
  s.seed = d.seed;
  s.true_mass_factor = d.mass_factor;
  s.weight_change.time_s = d.weight_change_time;
  s.noise.enabled = base.noise.enabled && c.noise;
  s.noise.position_std_m *= c.noise_scale;
  s.noise.attitude_std_rad *= c.noise_scale;
  s.noise.velocity_std_mps *= c.noise_scale;
  s.noise.rate_std_radps *= c.noise_scale;
  s.disturbances_enabled = base.disturbances_enabled && c.disturbances;
  return s;
}

void check_runs(const CampaignSettings& c, const std::vector<Scenario>& bases, long first, long last) {
  const long check_last = c.draws.empty() ? std::min(first + 1, last) : last;
  for (long run = first; run < check_last; ++run)
    for (std::size_t j = 0; j < bases.size(); ++j) {
      std::string err;
      const RunDraw d = draw_run(c, bases[j], run);
      if (run_scenario(c, bases[j], d).IsValid(&err)) continue;
      std::string drawn;
      for (std::size_t k = 0; k < c.draws.size(); ++k)
        drawn += (k ? ", " : "; drawn: ") + c.draws[k].name() + "=" + number_text(d.values[k]);
      throw std::invalid_argument(c.variant_name(j) + ", run " + std::to_string(run) + ": " + err + drawn);
    }
}

std::vector<RunRecord> fly_runs(const CampaignSettings& c, const std::vector<Scenario>& bases, long first,
                                long last, int threads, std::atomic<long>* flights_done) {
  const long nc = static_cast<long>(c.controllers.size());
  if (static_cast<long>(bases.size()) != nc)
    throw std::invalid_argument("fly_runs: one base scenario per controller expected");
  if (first < 0 || last < first) throw std::invalid_argument("fly_runs: bad run range");
  const long n = (last - first) * nc;
  std::vector<RunRecord> out(static_cast<std::size_t>(n));
  // Validate before the parallel regions: no exception may escape them.
  check_runs(c, bases, first, last);
  const auto keep = [&](long i, const RunResult& res, int prior_diverged) {
    RunRecord& r = out[static_cast<std::size_t>(i)];
    r.prior_diverged = prior_diverged;
    r.status = res.status;
    r.t_end = res.t_end;
    r.metrics = res.metrics;
  };
  // The draws are functions of (campaign seed, run). The runs fly as batches, in lanes
  // (simulate_batch), of at most kFlightChunk: a chunk's scenarios and results (a FEL result holds
  // its ~12 KB of final weights) live only while it flies, so a batch of runs holds its records, not
  // its flights. FEL runs after prior flights fly their chains stage by stage (fly_after_prior_batch)
  // in chunks of 8 runs per lane of every thread: progress counts a run once its held-out flight
  // is done, so a chunk's K + 1 stages pass between two counts, and 8 rounds keep the lanes full.
  constexpr std::size_t kFlightChunk = 4096;
  const std::size_t chain_chunk = static_cast<std::size_t>(
      8 * machine_lanes() * (threads > 0 ? threads : omp_get_max_threads()));
  std::vector<Scenario> chunk, chained;
  std::vector<long> chunk_slot, chained_slot;
  const auto fly_chunk = [&] {
    const std::vector<RunResult> flown = simulate_batch(chunk, threads, {.flights_done = flights_done});
    for (std::size_t k = 0; k < flown.size(); ++k) keep(chunk_slot[k], flown[k], 0);
    chunk.clear();
    chunk_slot.clear();
  };
  const auto fly_chained = [&] {
    std::vector<PriorOutcome> prior;
    const std::vector<RunResult> flown = fly_after_prior_batch(chained, c.prior, threads, &prior, flights_done);
    for (std::size_t k = 0; k < flown.size(); ++k) keep(chained_slot[k], flown[k], prior[k].diverged);
    chained.clear();
    chained_slot.clear();
  };
  for (long i = 0; i < n; ++i) {
    const long run = first + i / nc;
    const int j = static_cast<int>(i % nc);
    RunRecord& r = out[static_cast<std::size_t>(i)];
    r.draw = draw_run(c, bases[static_cast<std::size_t>(j)], run);
    r.controller = j;
    Scenario s = run_scenario(c, bases[static_cast<std::size_t>(j)], r.draw);
    const bool prior = needs_prior_flights(s, c.prior);
    (prior ? chained : chunk).push_back(std::move(s));
    (prior ? chained_slot : chunk_slot).push_back(i);
    if (chunk.size() == kFlightChunk) fly_chunk();
    if (chained.size() == chain_chunk) fly_chained();
  }
  if (!chunk.empty()) fly_chunk();
  if (!chained.empty()) fly_chained();
  return out;
}

}  // namespace quadtune
