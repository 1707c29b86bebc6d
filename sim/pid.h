// Discrete PID, paper eq. (38), and the fixed-gain PID attitude controller.
//   u_k = kp e_k + ki h sum_{j<=k} e_j + kd (e_k - e_{k-1}) / h,  derivative 0 at k = 0,
// with e_k = alpha_ref(k) - alpha_meas(k) (docs/outputs.md). No anti-windup and no
// derivative filter: the paper has neither.
#pragma once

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

// Scalar PID state for one axis. The gains are passed per call so that gain-scheduled
// controllers (fuzzy PID) reuse the same integrator and difference.
class Pid {
 public:
  explicit Pid(double h) : h_(h) {}
  // Advances one step with error e and returns the command of eq. (38).
  double update(double e, const PidGains& g) {
    sum_e_ += e;
    const double de = first_ ? 0.0 : e - prev_e_;
    first_ = false;
    prev_e_ = e;
    return g.kp * e + g.ki * h_ * sum_e_ + g.kd * de / h_;
  }
  // e_k - e_{k-1} the next update() would see (0 before the first step).
  double difference(double e) const { return first_ ? 0.0 : e - prev_e_; }
  double h() const { return h_; }

 private:
  double h_;           // control period (s)
  double sum_e_ = 0.0;  // sum_{j<=k} e_j (rad)
  double prev_e_ = 0.0;
  bool first_ = true;
};

class PidAttitude final : public AttitudeController {
 public:
  PidAttitude(const AttitudePidGains& gains, double h) : gains_(gains), pid_{Pid(h), Pid(h), Pid(h)} {}
  AttitudeOutput update(const AttitudeInput& in) override {
    AttitudeOutput out;
    for (int a = 0; a < 3; ++a) out.u_fb[a] = pid_[a].update(in.ref[a] - in.meas[a], gains_[a]);
    return out;
  }

 private:
  AttitudePidGains gains_;
  std::array<Pid, 3> pid_;
};

}  // namespace quadtune
