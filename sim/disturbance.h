// External disturbances, paper eq. (43)-(47), as a list of time-windowed terms per channel.
// Values are in SI: an acceleration (m/s^2) added to dv_z/dt for channel z, a torque (N m) added to
// the applied torque for phi/theta/psi. The simulator evaluates them at the middle of each
// control period, t_k + h/2, and holds them over [t_k, t_k+h) like the command, which is how they
// are logged: a window (a, b) whose ends lie on the control grid then acts over exactly [a, b).
#pragma once

#include <limits>
#include <vector>

#include "sim/attitude_controller.h"
#include "sim/plant.h"

namespace quadtune {

enum class DisturbanceChannel { kZ, kPhi, kTheta, kPsi };
enum class DisturbanceShape {
  kConstant,  // amplitude
  kSinCos,    // amplitude * sin(omega1 t) * cos(omega2 t)        (eq. 45)
  kSine,      // amplitude * sin(omega1 t + phase)
};

struct DisturbanceTerm {
  DisturbanceChannel channel = DisturbanceChannel::kZ;
  DisturbanceShape shape = DisturbanceShape::kConstant;
  double amplitude = 0.0;  // m/s^2 (z) or N m (angles)
  double omega1 = 0.0;     // rad/s
  double omega2 = 0.0;     // rad/s
  double phase = 0.0;      // rad
  // Active for t_start < t < t_end (open interval, as eq. 43-47 write it).
  double t_start = -std::numeric_limits<double>::infinity();  // s
  double t_end = std::numeric_limits<double>::infinity();     // s
  // An angle term written as an angular acceleration (rad/s^2, the reading of eq. 45-47): the
  // value as written; NaN otherwise. `amplitude` then holds I x value (N m) for the loader's plant.
  double angular_value = std::numeric_limits<double>::quiet_NaN();
};

// How the angle terms written in rad/s^2 act (`disturbances.angular_unit`):
//   kAcceleration: an angular acceleration added to dp/dt, dq/dt, dr/dt, i.e. the torque I x value
//                  (today's reading of eq. 45-47; roll/pitch give 4.5e-6 and 6.0e-6 N m);
//   kTorque:       the value itself, in N m (eq. 45-47 read as torques; logged d_* = the value).
enum class AngularDisturbanceUnit { kAcceleration, kTorque };

struct DisturbanceValue {
  double d_z = 0.0;  // m/s^2
  Axes d_torque{};   // N m
};

DisturbanceValue evaluate_disturbances(const std::vector<DisturbanceTerm>& terms, double t);

// The terms as they act on `plant`: a term with an angular_value gets amplitude = I_axis x value
// (kAcceleration; the product the loader forms, bit for bit) or = value (kTorque); every other
// term is returned unchanged.
std::vector<DisturbanceTerm> acting_disturbances(const std::vector<DisturbanceTerm>& terms,
                                                 const PlantParams& plant, AngularDisturbanceUnit unit);

// The paper's five terms, eq. (43)-(47): d_z in m/s^2 (0.5 g and -0.45 g). The paper gives the
// roll/pitch/yaw terms no unit; they are read (assumed) as angular accelerations added to dp/dt,
// dq/dt, dr/dt, as d_z is added to dv_z/dt, and so enter as the torques I * value. Read as torques
// instead, eq. (47)'s 0.105 N m would exceed the AR.Drone's yaw authority (~0.1 N m from Ct/Cf).
std::vector<DisturbanceTerm> paper_disturbances(const PlantParams& plant);

}  // namespace quadtune
