// Reference trajectories with analytic position, velocity, acceleration and yaw. A trajectory is
// immutable after construction, so one instance may be shared read-only by any number of runs.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace quadtune {

struct ReferencePoint {
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();  // x_r, y_r, z_r (m, world frame)
  Eigen::Vector3d vel = Eigen::Vector3d::Zero();  // first derivative (m/s)
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();  // second derivative (m/s^2)
  double psi = 0.0;                               // psi_r (rad)
};

class Trajectory {
 public:
  virtual ~Trajectory() = default;
  virtual ReferencePoint at(double t) const = 0;
  // The time of the trajectory's step when it is a step response (sim/requirements.h: rise time,
  // overshoot, settling time): a step's t_step, a hover's 0 (the step from the initial state);
  // nullopt for the others.
  virtual std::optional<double> step_time() const { return std::nullopt; }
};

// Paper eq. (48)-(51): x_r = a t sin(w t), y_r = a t cos(w t), z_r = c t + z0, psi_r = A sin(w_psi t),
// with a = 0.2 m/s, w = 1/3 rad/s, c = 0.8 m/s, z0 = 2 m, A = 0.0873 rad, w_psi = 1/3 rad/s.
struct ConicalParams {
  double radius_rate = 0.2;       // a (m/s)
  double omega = 1.0 / 3.0;       // w (rad/s)
  double climb_rate = 0.8;        // c (m/s)
  double z0 = 2.0;                // (m)
  double yaw_amplitude = 0.0873;  // A (rad)
  double yaw_omega = 1.0 / 3.0;   // w_psi (rad/s)
};
class ConicalTrajectory final : public Trajectory {
 public:
  explicit ConicalTrajectory(const ConicalParams& c) : c_(c) {}
  ReferencePoint at(double t) const override;

 private:
  ConicalParams c_;
};

// The paper names a spiral trajectory (Tables 1-2) but never defines it. quadtune's spiral is a
// constant-radius climbing helix: x_r = R cos(w t), y_r = R sin(w t), z_r = z0 + c t,
// psi_r = A sin(w_psi t). All values are choices, documented in experiments/spiral.toml.
struct SpiralParams {
  double radius = 2.0;                                 // R (m)
  double omega = 2.0 * 3.14159265358979323846 / 20.0;  // w (rad/s)
  double climb_rate = 0.1;                             // c (m/s)
  double z0 = 2.0;                                     // (m)
  double yaw_amplitude = 0.0873;                       // A (rad)
  double yaw_omega = 1.0 / 3.0;                        // w_psi (rad/s)
};
class SpiralTrajectory final : public Trajectory {
 public:
  explicit SpiralTrajectory(const SpiralParams& s) : s_(s) {}
  ReferencePoint at(double t) const override;

 private:
  SpiralParams s_;
};

// Constant position and yaw (tests, hover studies).
class HoverTrajectory final : public Trajectory {
 public:
  HoverTrajectory(const Eigen::Vector3d& pos, double psi) {
    r_.pos = pos;
    r_.psi = psi;
  }
  ReferencePoint at(double) const override { return r_; }
  std::optional<double> step_time() const override { return 0.0; }

 private:
  ReferencePoint r_;
};

// Hold `from` until t_step, then `to` (a position and yaw step; velocity and acceleration 0).
class StepTrajectory final : public Trajectory {
 public:
  StepTrajectory(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double psi_from, double psi_to,
                 double t_step)
      : from_(from), to_(to), psi_from_(psi_from), psi_to_(psi_to), t_step_(t_step) {}
  ReferencePoint at(double t) const override;
  std::optional<double> step_time() const override { return t_step_; }

 private:
  Eigen::Vector3d from_, to_;
  double psi_from_, psi_to_, t_step_;
};

struct Waypoint {
  double t = 0.0;                                 // s
  Eigen::Vector3d pos = Eigen::Vector3d::Zero();  // m
  double psi = 0.0;                               // rad
};

// How a waypoint trajectory moves along each straight leg between consecutive waypoints.
enum class LegTiming {
  // Constant speed along the leg (linear interpolation in time, the paper's square): velocity is
  // piecewise constant and steps at each waypoint (the new leg's velocity is used from the
  // waypoint on); acceleration is 0.
  kLinear,
  // Rest-to-rest minimum-jerk profile s(u) = 10u^3 - 15u^4 + 6u^5 along the same straight leg:
  // position, velocity and acceleration are continuous, and zero velocity at every waypoint.
  kQuintic,
};

// Straight legs between timed waypoints; holds the first waypoint before its time and the last
// after its time. Yaw is interpolated with the same timing law.
class WaypointTrajectory final : public Trajectory {
 public:
  // Throws std::invalid_argument unless there are >= 2 waypoints with finite, strictly increasing times.
  WaypointTrajectory(std::vector<Waypoint> waypoints, LegTiming timing);
  ReferencePoint at(double t) const override;
  const std::vector<Waypoint>& waypoints() const { return wp_; }

 private:
  std::vector<Waypoint> wp_;
  LegTiming timing_;
};

// The paper's square (section "B. Square Trajectory"): vertices (x0,y0), (x0+side,y0),
// (x0+side,y0+side), (x0,y0+side) at constant altitude, visited in that order starting at t = 0
// and repeated for `laps` laps, each leg taking leg_time seconds; constant yaw.
struct SquareParams {
  double side = 2.0;          // m
  double altitude = 2.0;      // m
  double leg_time = 5.0;      // s
  double x0 = 0.0, y0 = 0.0;  // first vertex (m)
  double yaw = 0.0;           // rad
  int laps = 3;
  LegTiming timing = LegTiming::kLinear;
};
std::vector<Waypoint> square_waypoints(const SquareParams& s);

struct HoverParams {
  Eigen::Vector3d position{0.0, 0.0, 2.0};  // m
  double yaw = 0.0;                         // rad
};

struct StepParams {
  Eigen::Vector3d from{0.0, 0.0, 2.0};  // position before `time` (m)
  Eigen::Vector3d to{1.0, 0.0, 2.0};    // position from `time` on (m)
  double yaw_from = 0.0, yaw_to = 0.0;  // rad
  double time = 1.0;                    // s
};

struct WaypointsParams {
  std::string file;  // where the points came from (recorded, never read here)
  LegTiming timing = LegTiming::kLinear;
  std::vector<Waypoint> points;  // read by the experiment loader
};

enum class TrajectoryType { kConical, kSquare, kSpiral, kHover, kStep, kWaypoints };

// A trajectory as data: the type and every type's parameters (a scenario keeps them all, so that
// switching `trajectory.type` needs nothing else). make_trajectory() builds the selected one.
struct TrajectorySpec {
  TrajectoryType type = TrajectoryType::kConical;
  ConicalParams conical{};
  SpiralParams spiral{};
  SquareParams square{};
  HoverParams hover{};
  StepParams step{};
  WaypointsParams waypoints{};
};

// Throws std::invalid_argument when the selected type's parameters cannot make a trajectory
// (fewer than 2 waypoints, times not increasing or not finite).
std::shared_ptr<const Trajectory> make_trajectory(const TrajectorySpec& spec);

}  // namespace quadtune
