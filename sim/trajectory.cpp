#include "sim/trajectory.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace quadtune {

ReferencePoint ConicalTrajectory::at(double t) const {
  const double a = c_.radius_rate, w = c_.omega;
  const double s = std::sin(w * t), c = std::cos(w * t);
  ReferencePoint r;
  r.pos = {a * t * s, a * t * c, c_.climb_rate * t + c_.z0};  // eq. (48)-(50)
  r.vel = {a * s + a * t * w * c, a * c - a * t * w * s, c_.climb_rate};
  r.acc = {2.0 * a * w * c - a * t * w * w * s, -2.0 * a * w * s - a * t * w * w * c, 0.0};
  r.psi = c_.yaw_amplitude * std::sin(c_.yaw_omega * t);  // eq. (51)
  return r;
}

ReferencePoint SpiralTrajectory::at(double t) const {
  const double R = s_.radius, w = s_.omega;
  const double s = std::sin(w * t), c = std::cos(w * t);
  ReferencePoint r;
  r.pos = {R * c, R * s, s_.z0 + s_.climb_rate * t};
  r.vel = {-R * w * s, R * w * c, s_.climb_rate};
  r.acc = {-R * w * w * c, -R * w * w * s, 0.0};
  r.psi = s_.yaw_amplitude * std::sin(s_.yaw_omega * t);
  return r;
}

ReferencePoint StepTrajectory::at(double t) const {
  ReferencePoint r;
  const bool after = t >= t_step_;
  r.pos = after ? to_ : from_;
  r.psi = after ? psi_to_ : psi_from_;
  return r;
}

WaypointTrajectory::WaypointTrajectory(std::vector<Waypoint> waypoints, LegTiming timing)
    : wp_(std::move(waypoints)), timing_(timing) {
  if (wp_.size() < 2)
    throw std::invalid_argument("a waypoint trajectory needs at least 2 waypoints, got " +
                                std::to_string(wp_.size()));
  for (std::size_t i = 0; i < wp_.size(); ++i) {
    const auto& w = wp_[i];
    if (!std::isfinite(w.t) || !w.pos.allFinite() || !std::isfinite(w.psi))
      throw std::invalid_argument("waypoint " + std::to_string(i) + " has a non-finite value");
    if (i > 0 && !(w.t > wp_[i - 1].t))
      throw std::invalid_argument("waypoint times must increase strictly: waypoint " + std::to_string(i) +
                                  " has t = " + std::to_string(w.t) +
                                  " after t = " + std::to_string(wp_[i - 1].t));
  }
}

ReferencePoint WaypointTrajectory::at(double t) const {
  ReferencePoint r;
  if (t < wp_.front().t) {
    r.pos = wp_.front().pos;
    r.psi = wp_.front().psi;
    return r;
  }
  if (t >= wp_.back().t) {
    r.pos = wp_.back().pos;
    r.psi = wp_.back().psi;
    return r;
  }
  // Leg i is [wp_[i].t, wp_[i+1].t): the waypoint itself belongs to the leg that starts there.
  const auto it =
      std::upper_bound(wp_.begin(), wp_.end(), t, [](double tt, const Waypoint& w) { return tt < w.t; });
  const Waypoint& a = *(it - 1);
  const Waypoint& b = *it;
  const double T = b.t - a.t;
  const double u = (t - a.t) / T;
  double s = u, ds = 1.0 / T, dds = 0.0;  // path parameter and its time derivatives
  if (timing_ == LegTiming::kQuintic) {
    const double u2 = u * u, u3 = u2 * u;
    s = u3 * (10.0 - 15.0 * u + 6.0 * u2);
    ds = 30.0 * u2 * (1.0 - u) * (1.0 - u) / T;
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T);
  }
  const Eigen::Vector3d d = b.pos - a.pos;
  r.pos = a.pos + s * d;
  r.vel = ds * d;
  r.acc = dds * d;
  r.psi = a.psi + s * (b.psi - a.psi);
  return r;
}

std::vector<Waypoint> square_waypoints(const SquareParams& s) {
  const double xs[4] = {s.x0, s.x0 + s.side, s.x0 + s.side, s.x0};
  const double ys[4] = {s.y0, s.y0, s.y0 + s.side, s.y0 + s.side};
  std::vector<Waypoint> w;
  const int n = 4 * s.laps + 1;
  for (int i = 0; i < n; ++i) w.push_back({i * s.leg_time, {xs[i % 4], ys[i % 4], s.altitude}, s.yaw});
  return w;
}

std::shared_ptr<const Trajectory> make_trajectory(const TrajectorySpec& spec) {
  switch (spec.type) {
    case TrajectoryType::kConical: return std::make_shared<ConicalTrajectory>(spec.conical);
    case TrajectoryType::kSpiral: return std::make_shared<SpiralTrajectory>(spec.spiral);
    case TrajectoryType::kSquare:
      return std::make_shared<WaypointTrajectory>(square_waypoints(spec.square), spec.square.timing);
    case TrajectoryType::kHover:
      return std::make_shared<HoverTrajectory>(spec.hover.position, spec.hover.yaw);
    case TrajectoryType::kStep:
      return std::make_shared<StepTrajectory>(spec.step.from, spec.step.to, spec.step.yaw_from,
                                              spec.step.yaw_to, spec.step.time);
    case TrajectoryType::kWaypoints:
      return std::make_shared<WaypointTrajectory>(spec.waypoints.points, spec.waypoints.timing);
  }
  throw std::invalid_argument("unknown trajectory type");
}

}  // namespace quadtune
