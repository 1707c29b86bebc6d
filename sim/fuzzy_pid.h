// Fuzzy gain-scheduled PID attitude controller: the paper's fuzzy-PID baseline, its ref. [5]:
//   Z.-Y. Zhao, M. Tomizuka, S. Isaka, "Fuzzy gain scheduling of PID controllers",
//   IEEE Trans. Syst. Man Cybern. 23(5), 1392-1398, 1993, doi:10.1109/21.260670.
// Rule base: Kp' and alpha as in Zhao et al. 1993; Kd' as in their Fig. 5.
//
// Per axis and control step k, with e(k) = alpha_ref(k) - alpha_meas(k) (rad) and
// de(k) = e(k) - e(k-1) (rad per step, 0 at k = 0) -- Zhao's input; with attitude.derivative
// "gyro" or "filtered", de(k) = h D_k, the chosen de/dt estimate times h (sim/pid.h):
//  1. Fuzzification. e and de each have 7 triangular sets NB NM NS ZO PS PM PB (index 0..6),
//     evenly spaced over [-x_max, x_max] (x_max = e_max or de_max): centre c_i = (i - 3) x_max / 3,
//     each triangle reaching 0 at its neighbours' centres. NB is 1 for x <= -x_max and PB is 1 for
//     x >= x_max (saturation), so the 7 memberships sum to 1 for every x.
//  2. Rules. Rule (i, j): "if e is A_i and de is B_j then Kp' is C_ij, Kd' is D_ij, alpha = a_ij",
//     strength mu_ij = mu_Ai(e) * mu_Bj(de) (product).
//  3. Output sets on [0, 1]: mu_S(x) = -ln(x)/4 (Small), mu_B(x) = -ln(1 - x)/4 (Big). A rule of
//     strength mu outputs the inverse x = exp(-4 mu) (Small) or x = 1 - exp(-4 mu) (Big); alpha's
//     sets are singletons in {2, 3, 4, 5}.
//  4. Defuzzification: each of Kp', Kd', alpha = sum_ij mu_ij x_ij / sum_ij mu_ij over the 49 rules.
//  5. Gains: Kp = (Kp_max - Kp_min) Kp' + Kp_min, Kd = (Kd_max - Kd_min) Kd' + Kd_min,
//     Ki = Kp^2 / (alpha Kd)  (Zhao's Ti = alpha Td with Td = Kd / Kp).
//  6. Command: the paper's eq. (38) with the scheduled gains of step k,
//       u(k) = Kp(k) e(k) + Ki(k) h sum_{j<=k} e(j) + Kd(k) de(k) / h,
//     computed by Pid (sim/pid.h), so the integral is the position-form sum times the current Ki.
#pragma once

#include <array>
#include <span>
#include <string>
#include <vector>

#include "sim/attitude_controller.h"
#include "sim/pid.h"

namespace quadtune {

// Scheduling ranges and input universes of one attitude axis. The defaults are placeholders; the
// experiment file sets the real values. Zhao suggests Kp in [0.32, 0.6] Ku, Kd in [0.08, 0.15] Ku Tu.
struct FuzzyAxisOptions {
  double kp_min = 0.15;  // Kp at Kp' = 0 (N m / rad)
  double kp_max = 0.30;  // Kp at Kp' = 1 (N m / rad)
  double kd_min = 0.02;  // Kd at Kd' = 0 (N m s / rad)
  double kd_max = 0.04;  // Kd at Kd' = 1 (N m s / rad)
  double e_max = 0.3;    // half-width of the e universe [-e_max, e_max] (rad); NB/PB saturate beyond
  double de_max = 0.05;  // half-width of the de(k) = e(k) - e(k-1) universe (rad per control step)
};

struct FuzzyPidOptions {
  std::array<FuzzyAxisOptions, 3> axes{};  // phi, theta, psi

  // True if every field is finite, kp_min > 0, kd_min > 0, kp_max > kp_min, kd_max > kd_min,
  // e_max > 0 and de_max > 0. Otherwise writes a message naming the field and axis to *error
  // (if non-null), e.g. "fuzzy_pid.theta.kp_max must be > kp_min (0.3), got 0.1", and returns false.
  bool IsValid(std::string* error) const;
};

// Indices of the 7 input sets.
inline constexpr int kNumFuzzySets = 7;
inline constexpr std::array<const char*, kNumFuzzySets> kFuzzySetNames = {"NB", "NM", "NS", "ZO",
                                                                          "PS", "PM", "PB"};

// The two output sets of Kp' and Kd'.
enum class FuzzyOut { S, B };  // Small, Big

// Rule consequents, rows ie = e's set, columns ide = de's set, both 0..6 = NB..PB.
// Throw std::out_of_range for an index outside 0..6.
FuzzyOut kp_prime_rule(int ie, int ide);
FuzzyOut kd_prime_rule(int ie, int ide);  // Zhao et al. 1993, Fig. 5 (not the complement of Kp')
int alpha_rule(int ie, int ide);          // in {2, 3, 4, 5}

// Membership of x in input set `set` (0..6 = NB..PB) of the universe [-x_max, x_max] (step 1).
// Throws std::out_of_range for a bad set, std::invalid_argument unless x_max > 0. NaN x gives NaN.
double membership(int set, double x, double x_max);

// Output-set membership mu_S(x) = -ln(x)/4 or mu_B(x) = -ln(1 - x)/4, x in [0, 1] (step 3).
double output_membership(FuzzyOut set, double x);
// Its inverse: the value a rule of strength mu outputs, exp(-4 mu) (S) or 1 - exp(-4 mu) (B).
double output_value(FuzzyOut set, double mu);

struct ScheduledGains {
  double kp = 0.0;        // N m / rad
  double ki = 0.0;        // N m / (rad s)
  double kd = 0.0;        // N m s / rad
  double kp_prime = 0.0;  // Kp' in [0, 1]
  double kd_prime = 0.0;  // Kd' in [0, 1]
  double alpha = 0.0;     // Ti / Td, in [2, 5]
};

// Steps 1-5 for one axis: the gains for error e (rad) and difference de (rad per step). Inputs
// outside the universes saturate (+-inf included); a NaN input gives NaN gains, so a diverged run
// stays visible. `options` is assumed valid (FuzzyPidOptions::IsValid).
ScheduledGains schedule_gains(const FuzzyAxisOptions& options, double e, double de);

class FuzzyPidAttitude final : public AttitudeController {
 public:
  // h: control period (s). Throws std::invalid_argument if !options.IsValid() or h is not finite
  // and > 0.
  // derivative: where de(k) and the D term come from (sim/pid.h; default the paper's difference).
  FuzzyPidAttitude(const FuzzyPidOptions& options, double h, const DerivativeOptions& derivative = {});

  // Step 6 on each axis: out.u_fb = u(k) (N m), out.u_nn = 0.
  AttitudeOutput update(const AttitudeInput& in) override;

  // kp_phi, ki_phi, kd_phi, kp_theta, ..., kd_psi.
  std::vector<std::string> extra_column_names() const override;
  // The gains scheduled by the last update() (NaN before the first). Throws std::invalid_argument
  // if out.size() != 9.
  void extra_values(std::span<double> out) const override;

  const std::array<ScheduledGains, 3>& last_gains() const { return gains_; }

 private:
  FuzzyPidOptions options_;
  std::array<Pid, 3> pid_;               // integrator and previous error per axis (eq. 38)
  std::array<ScheduledGains, 3> gains_;  // last scheduled gains per axis
};

}  // namespace quadtune
