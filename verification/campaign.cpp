#include "verification/campaign.h"

#include <cmath>
#include <sstream>
#include <stdexcept>

#include <omp.h>

#include "sim/keys.h"
#include "sim/rng.h"

namespace quadtune {
namespace {
bool fail(std::string* error, const std::string& m) {
  if (error) *error = m;
  return false;
}
}  // namespace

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

bool CampaignSettings::IsValid(std::string* error) const {
  if (controllers.empty())
    return fail(error, "controllers: empty, expected at least one of " + controller_names_text());
  for (std::size_t i = 0; i < controllers.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (controllers[i] == controllers[j])
        return fail(error, "controllers: " + std::string(to_string(controllers[i])) + " given twice");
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
  return d;
}

Scenario run_scenario(const CampaignSettings& c, const Scenario& base, const RunDraw& d) {
  Scenario s = base;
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

std::vector<RunRecord> fly_runs(const CampaignSettings& c, const std::vector<Scenario>& bases, long first,
                                long last, int threads, std::atomic<long>* flights_done) {
  const long nc = static_cast<long>(c.controllers.size());
  if (static_cast<long>(bases.size()) != nc)
    throw std::invalid_argument("fly_runs: one base scenario per controller expected");
  if (first < 0 || last < first) throw std::invalid_argument("fly_runs: bad run range");
  const long n = (last - first) * nc;
  std::vector<RunRecord> out(static_cast<std::size_t>(n));
  // Validate before the parallel region: no exception may escape it.
  for (long j = 0; j < nc; ++j) {
    std::string err;
    Scenario probe = run_scenario(c, bases[j], draw_run(c, bases[j], first));
    if (!probe.IsValid(&err))
      throw std::invalid_argument(std::string(to_string(c.controllers[j])) + ": " + err);
  }
  // Each iteration writes only its own slot; the draws are functions of (campaign seed, run).
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads > 0 ? threads : omp_get_max_threads())
  for (long i = 0; i < n; ++i) {
    const long run = first + i / nc;
    const int j = static_cast<int>(i % nc);
    RunRecord& r = out[static_cast<std::size_t>(i)];
    r.draw = draw_run(c, bases[static_cast<std::size_t>(j)], run);
    r.controller = j;
    PriorOutcome prior;
    const RunResult res =
        fly_after_prior(run_scenario(c, bases[static_cast<std::size_t>(j)], r.draw), c.prior, &prior);
    r.prior_diverged = prior.diverged;
    r.status = res.status;
    r.t_end = res.t_end;
    r.metrics = res.metrics;
    if (flights_done) flights_done->fetch_add(1, std::memory_order_relaxed);
  }
  return out;
}

}  // namespace quadtune
