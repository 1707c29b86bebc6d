// Quadrotor rigid-body plant, paper eq. (1)-(4), and its fixed-step RK4 integrator.
//   state  s = [x y z vx vy vz phi theta psi p q r]   (m, m/s, rad, rad/s; position and velocity
//              in the world frame F_W, Euler angles, body rates in F_B)
//   input  u = [T tau_phi tau_theta tau_psi]          (N, N m), held constant over a control period
// Disturbances enter as an acceleration d_z added to dv_z/dt and as torques added to the applied
// torques (shared/spec/outputs.md).
#pragma once

#include <Eigen/Core>

#include "sim/attitude_controller.h"

namespace quadtune {

struct PlantParams {
  double mass = 0.429;       // nominal mass m (kg); the controller is designed with this value
  double Ix = 2.237568e-3;   // roll inertia (kg m^2)
  double Iy = 2.985236e-3;   // pitch inertia (kg m^2)
  double Iz = 4.80374e-3;    // yaw inertia (kg m^2)
  double g = 9.81;           // gravitational acceleration (m/s^2), paper section 3
};

using StateVector = Eigen::Matrix<double, 12, 1>;

// Indices into StateVector.
enum StateIndex : int { kX = 0, kY, kZ, kVx, kVy, kVz, kPhi, kTheta, kPsi, kP, kQ, kR };

struct ControlInput {
  double thrust_N = 0.0;  // T (N)
  Axes torque_Nm{};       // tau_phi, tau_theta, tau_psi (N m)
};

// What acts on the plant over one control period besides the command.
struct PlantForcing {
  double mass_kg = 0.429;  // true mass over the period (a sudden weight change alters it)
  double d_z = 0.0;        // acceleration added to dv_z/dt (m/s^2)
  Axes d_torque_Nm{};      // torques added to the applied torques (N m)
};

// ds/dt of eq. (1)-(4), with the true mass of `f` and its disturbances.
StateVector plant_derivative(const PlantParams& p, const StateVector& s, const ControlInput& u,
                             const PlantForcing& f);

// One classical RK4 step of length dt with u and f held constant.
void rk4_step(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double dt, StateVector& s);

// Advances s over one control period h with `substeps` RK4 steps (zero-order hold on u and f).
void integrate_period(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double h,
                      int substeps, StateVector& s);

}  // namespace quadtune
