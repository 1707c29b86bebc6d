#include "sim/fuzzy_pid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <utility>

#include "sim/keys.h"

namespace quadtune {
namespace {

using Table = std::array<std::array<FuzzyOut, kNumFuzzySets>, kNumFuzzySets>;
using AlphaTable = std::array<std::array<int, kNumFuzzySets>, kNumFuzzySets>;

constexpr FuzzyOut S = FuzzyOut::S;
constexpr FuzzyOut B = FuzzyOut::B;

// Kp' rules (Zhao, Tomizuka & Isaka 1993), rows e = NB..PB, columns de = NB..PB.
constexpr Table kKpPrime = {{
    {B, B, B, B, B, B, B},  // NB
    {S, B, B, B, B, B, S},  // NM
    {S, S, B, B, B, S, S},  // NS
    {S, S, S, B, S, S, S},  // ZO
    {S, S, B, B, B, S, S},  // PS
    {S, B, B, B, B, B, S},  // PM
    {B, B, B, B, B, B, B},  // PB
}};

// Kd' rules: Zhao, Tomizuka & Isaka 1993, Fig. 5, rows e = NB..PB, columns de = NB..PB. Not the
// complement of Kp' (9 of the 49 cells differ: NM/PM at de = NM, PM; NS/PS at de = NS, PS; ZO at
// de = ZO): around the set point the derivative gain is Big, at a large error it is Small.
constexpr Table kKdPrime = {{
    {S, S, S, S, S, S, S},  // NB
    {B, B, S, S, S, B, B},  // NM
    {B, B, B, S, B, B, B},  // NS
    {B, B, B, B, B, B, B},  // ZO
    {B, B, B, S, B, B, B},  // PS
    {B, B, S, S, S, B, B},  // PM
    {S, S, S, S, S, S, S},  // PB
}};

// alpha = Ti / Td rules, rows e = NB..PB, columns de = NB..PB.
constexpr AlphaTable kAlpha = {{
    {2, 2, 2, 2, 2, 2, 2},  // NB
    {3, 3, 2, 2, 2, 3, 3},  // NM
    {4, 3, 3, 2, 3, 3, 4},  // NS
    {5, 4, 3, 3, 3, 4, 5},  // ZO
    {4, 3, 3, 2, 3, 3, 4},  // PS
    {3, 3, 2, 2, 2, 3, 3},  // PM
    {2, 2, 2, 2, 2, 2, 2},  // PB
}};

// The published tables have equal rows for N and P sets of the same size.
constexpr bool rows_symmetric() {
  for (int i = 0; i < kNumFuzzySets; ++i)
    for (int j = 0; j < kNumFuzzySets; ++j)
      if (kKpPrime[i][j] != kKpPrime[6 - i][j] || kKdPrime[i][j] != kKdPrime[6 - i][j] ||
          kAlpha[i][j] != kAlpha[6 - i][j])
        return false;
  return true;
}
static_assert(rows_symmetric(), "rule rows for N and P sets of the same size must be equal");

void check_index(int ie, int ide) {
  if (ie < 0 || ie >= kNumFuzzySets || ide < 0 || ide >= kNumFuzzySets)
    throw std::out_of_range("fuzzy rule index (" + std::to_string(ie) + ", " + std::to_string(ide) +
                            ") outside 0..6");
}

// Memberships of all 7 sets at u = 3 x / x_max, i.e. x in units of the set spacing, so that the
// centres are the exact integers -3..3 and the memberships of neighbours sum to 1 to rounding.
std::array<double, kNumFuzzySets> memberships(double x, double x_max) {
  const double u = std::clamp(3.0 * x / x_max, -3.0, 3.0);  // saturation: NB, PB stay at 1
  std::array<double, kNumFuzzySets> mu{};
  for (int i = 0; i < kNumFuzzySets; ++i) mu[i] = std::max(0.0, 1.0 - std::abs(u - (i - 3)));
  return mu;
}

bool check_axis(const FuzzyAxisOptions& o, const std::string& prefix, std::string* error) {
  const auto fail = [&](const std::string& msg) {
    if (error) *error = prefix + msg;
    return false;
  };
  const std::pair<const char*, double> fields[] = {{"kp_min", o.kp_min}, {"kp_max", o.kp_max},
                                                   {"kd_min", o.kd_min}, {"kd_max", o.kd_max},
                                                   {"e_max", o.e_max},   {"de_max", o.de_max}};
  for (const auto& [name, v] : fields)
    if (!std::isfinite(v)) return fail(std::string(name) + " must be finite, got " + number_text(v));
  if (!(o.kp_min > 0.0)) return fail("kp_min must be > 0 (N m/rad), got " + number_text(o.kp_min));
  if (!(o.kp_max > o.kp_min))
    return fail("kp_max must be > kp_min (" + number_text(o.kp_min) + "), got " + number_text(o.kp_max));
  if (!(o.kd_min > 0.0)) return fail("kd_min must be > 0 (N m s/rad), got " + number_text(o.kd_min));
  if (!(o.kd_max > o.kd_min))
    return fail("kd_max must be > kd_min (" + number_text(o.kd_min) + "), got " + number_text(o.kd_max));
  if (!(o.e_max > 0.0)) return fail("e_max must be > 0 (rad), got " + number_text(o.e_max));
  if (!(o.de_max > 0.0))
    return fail("de_max must be > 0 (rad per control step), got " + number_text(o.de_max));
  return true;
}

constexpr const char* kAxisNames[3] = {"phi", "theta", "psi"};

}  // namespace

bool FuzzyPidOptions::IsValid(std::string* error) const {
  for (int a = 0; a < 3; ++a)
    if (!check_axis(axes[a], std::string("fuzzy_pid.") + kAxisNames[a] + ".", error)) return false;
  return true;
}

FuzzyOut kp_prime_rule(int ie, int ide) {
  check_index(ie, ide);
  return kKpPrime[ie][ide];
}

FuzzyOut kd_prime_rule(int ie, int ide) {
  check_index(ie, ide);
  return kKdPrime[ie][ide];
}

int alpha_rule(int ie, int ide) {
  check_index(ie, ide);
  return kAlpha[ie][ide];
}

double membership(int set, double x, double x_max) {
  if (set < 0 || set >= kNumFuzzySets)
    throw std::out_of_range("fuzzy set index " + std::to_string(set) + " outside 0..6");
  if (!(x_max > 0.0))
    throw std::invalid_argument("fuzzy universe half-width must be > 0, got " + number_text(x_max));
  if (std::isnan(x)) return x;
  return memberships(x, x_max)[set];
}

double output_membership(FuzzyOut set, double x) {
  return set == FuzzyOut::S ? -std::log(x) / 4.0 : -std::log1p(-x) / 4.0;
}

double output_value(FuzzyOut set, double mu) {
  // -expm1(-4 mu) is 1 - exp(-4 mu) without the cancellation at small mu.
  return set == FuzzyOut::S ? std::exp(-4.0 * mu) : -std::expm1(-4.0 * mu);
}

ScheduledGains schedule_gains(const FuzzyAxisOptions& o, double e, double de) {
  if (std::isnan(e) || std::isnan(de)) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    return {nan, nan, nan, nan, nan, nan};
  }
  const auto mu_e = memberships(e, o.e_max);
  const auto mu_de = memberships(de, o.de_max);
  double sum_mu = 0.0, sum_kp = 0.0, sum_kd = 0.0, sum_alpha = 0.0;
  for (int i = 0; i < kNumFuzzySets; ++i) {
    if (mu_e[i] == 0.0) continue;  // at most 2 sets per input fire: skip the others' exp()
    for (int j = 0; j < kNumFuzzySets; ++j) {
      const double mu = mu_e[i] * mu_de[j];
      if (mu == 0.0) continue;
      sum_mu += mu;
      sum_kp += mu * output_value(kKpPrime[i][j], mu);
      sum_kd += mu * output_value(kKdPrime[i][j], mu);
      sum_alpha += mu * kAlpha[i][j];
    }
  }
  // sum_mu is 1 up to rounding (both partitions of unity), never 0.
  ScheduledGains g;
  g.kp_prime = sum_kp / sum_mu;
  g.kd_prime = sum_kd / sum_mu;
  g.alpha = sum_alpha / sum_mu;
  g.kp = (o.kp_max - o.kp_min) * g.kp_prime + o.kp_min;
  g.kd = (o.kd_max - o.kd_min) * g.kd_prime + o.kd_min;
  g.ki = g.kp * g.kp / (g.alpha * g.kd);
  return g;
}

FuzzyPidAttitude::FuzzyPidAttitude(const FuzzyPidOptions& options, double h,
                                   const DerivativeOptions& derivative)
    : options_(options), pid_{Pid(h, derivative), Pid(h, derivative), Pid(h, derivative)} {
  std::string error;
  if (!options.IsValid(&error)) throw std::invalid_argument(error);
  if (!std::isfinite(h) || !(h > 0.0))
    throw std::invalid_argument("fuzzy_pid: control period h must be finite and > 0 (s), got " +
                                number_text(h));
  const double nan = std::numeric_limits<double>::quiet_NaN();
  gains_.fill({nan, nan, nan, nan, nan, nan});  // nothing scheduled yet
}

AttitudeOutput FuzzyPidAttitude::update(const AttitudeInput& in) {
  AttitudeOutput out;  // u_nn stays 0
  for (int a = 0; a < 3; ++a) {
    const double e = in.ref[a] - in.meas[a];
    const double r = in.ref[a], w = in.euler_rate_meas[a];
    gains_[a] = schedule_gains(options_.axes[a], e, pid_[a].difference(e, r, w));
    out.u_fb[a] = pid_[a].update(e, {gains_[a].kp, gains_[a].ki, gains_[a].kd}, r, w);
  }
  return out;
}

std::vector<std::string> FuzzyPidAttitude::extra_column_names() const {
  std::vector<std::string> names;
  for (const char* axis : kAxisNames)
    for (const char* gain : {"kp_", "ki_", "kd_"}) names.push_back(std::string(gain) + axis);
  return names;
}

void FuzzyPidAttitude::extra_values(std::span<double> out) const {
  if (out.size() != 9)
    throw std::invalid_argument("fuzzy_pid: extra_values needs 9 slots, got " + std::to_string(out.size()));
  for (int a = 0; a < 3; ++a) {
    out[3 * a + 0] = gains_[a].kp;
    out[3 * a + 1] = gains_[a].ki;
    out[3 * a + 2] = gains_[a].kd;
  }
}

}  // namespace quadtune
