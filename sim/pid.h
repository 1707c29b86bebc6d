// Discrete PID, paper eq. (38), and the fixed-gain PID attitude controller.
//   u_k = kp e_k + ki h sum_{j<=k} e_j + kd D_k,
// with e_k = alpha_ref(k) - alpha_meas(k) (docs/outputs.md) and D_k the estimate of de/dt
// chosen by `attitude.derivative` (DerivativeSource, below). The paper's eq. (38) is the
// "difference" source, D_k = (e_k - e_{k-1}) / h, 0 at k = 0. No anti-windup: the paper has none.
#pragma once

#include <cmath>
#include <string>

#include "sim/attitude_controller.h"

namespace quadtune {

struct PidGains {
  double kp = 0.0;  // N m / rad
  double ki = 0.0;  // N m / (rad s)
  double kd = 0.0;  // N m s / rad
};

// Gains for the three attitude axes (phi, theta, psi).
using AttitudePidGains = std::array<PidGains, 3>;

// Checks gains are finite and non-negative; on failure writes a message naming `what` and returns false.
bool validate(const AttitudePidGains& gains, std::string* error);

// Where the D term's de/dt comes from (`attitude.derivative`; the same for PID, fuzzy PID and
// FEL's PID). Per axis, at control step k (k = 0 is the first step), with h the control period:
//  - kDifference (the paper's eq. 38): D_k = (e_k - e_{k-1}) / h, D_0 = 0.
//  - kGyro: D_k = (r_k - r_{k-1}) / h - w_k, with r_k the attitude reference the loop tracks
//    (its backward difference, 0 at k = 0: phi_ref and theta_ref come from the position loop,
//    which has no analytic derivative) and w_k the measured Euler rate of that axis: the state
//    holds Euler angles and BODY rates p, q, r, so w = eq. (3) at the measured angles and the
//    measured (gyro) body rates (AttitudeInput::euler_rate_meas; the simulator forms it).
//  - kFiltered: a first-order low-pass on the difference quotient q_k = (e_k - e_{k-1}) / h
//    (q_0 = 0) with cutoff f_c = `attitude.derivative_cutoff_hz`, discretised exactly at the
//    control period for an input held over it: D_k = D_{k-1} + b (q_k - D_{k-1}), D_{-1} = 0,
//    b = 1 - exp(-2 pi f_c h). DC gain 1; time constant 1 / (2 pi f_c).
enum class DerivativeSource { kDifference, kGyro, kFiltered };

struct DerivativeOptions {
  DerivativeSource source = DerivativeSource::kDifference;
  double cutoff_hz = 5.0;  // f_c of kFiltered (Hz, > 0); assumed default, unused by the other sources
};

// Scalar PID state for one axis. The gains are passed per call so that gain-scheduled
// controllers (fuzzy PID) reuse the same integrator and derivative state.
class Pid {
 public:
  explicit Pid(double h, const DerivativeOptions& d = {})
      : h_(h), source_(d.source), b_(-std::expm1(-2.0 * 3.14159265358979323846 * d.cutoff_hz * h)) {}
  // Advances one step with error e and returns the command of eq. (38). `ref` (rad) and
  // `euler_rate` (measured Euler rate, rad/s) are read by the kGyro source only.
  double update(double e, const PidGains& g, double ref = 0.0, double euler_rate = 0.0) {
    sum_e_ += e;
    double u;
    if (source_ == DerivativeSource::kDifference) {
      const double de = first_ ? 0.0 : e - prev_e_;
      u = g.kp * e + g.ki * h_ * sum_e_ + g.kd * de / h_;  // the paper's eq. (38), its rounding kept
    } else {
      d_ = rate(e, ref, euler_rate);
      u = g.kp * e + g.ki * h_ * sum_e_ + g.kd * d_;
    }
    first_ = false;
    prev_e_ = e;
    prev_ref_ = ref;
    return u;
  }
  // D_k, the de/dt estimate (rad/s) the next update() with the same arguments uses.
  double rate(double e, double ref = 0.0, double euler_rate = 0.0) const {
    switch (source_) {
      case DerivativeSource::kDifference: return first_ ? 0.0 : (e - prev_e_) / h_;
      case DerivativeSource::kGyro: return (first_ ? 0.0 : (ref - prev_ref_) / h_) - euler_rate;
      case DerivativeSource::kFiltered: {
        const double q = first_ ? 0.0 : (e - prev_e_) / h_;
        return d_ + b_ * (q - d_);
      }
    }
    return 0.0;
  }
  // de(k) per control step (rad) the next update() sees: e_k - e_{k-1} (0 before the first step)
  // for kDifference, h D_k otherwise (the fuzzy PID's rule input, Zhao's de(k)).
  double difference(double e, double ref = 0.0, double euler_rate = 0.0) const {
    if (source_ == DerivativeSource::kDifference) return first_ ? 0.0 : e - prev_e_;
    return h_ * rate(e, ref, euler_rate);
  }
  double h() const { return h_; }

 private:
  double h_;  // control period (s)
  DerivativeSource source_;
  double b_;            // kFiltered: 1 - exp(-2 pi f_c h)
  double sum_e_ = 0.0;  // sum_{j<=k} e_j (rad)
  double prev_e_ = 0.0;
  double prev_ref_ = 0.0;  // r_{k-1} (kGyro)
  double d_ = 0.0;         // D_{k-1} (kFiltered; the last D otherwise)
  bool first_ = true;
};

class PidAttitude final : public AttitudeController {
 public:
  PidAttitude(const AttitudePidGains& gains, double h, const DerivativeOptions& d = {})
      : gains_(gains), pid_{Pid(h, d), Pid(h, d), Pid(h, d)} {}
  AttitudeOutput update(const AttitudeInput& in) override {
    AttitudeOutput out;
    for (int a = 0; a < 3; ++a)
      out.u_fb[a] = pid_[a].update(in.ref[a] - in.meas[a], gains_[a], in.ref[a], in.euler_rate_meas[a]);
    return out;
  }

 private:
  AttitudePidGains gains_;
  std::array<Pid, 3> pid_;
};

}  // namespace quadtune
