// Quadrotor rigid-body plant, paper eq. (1)-(4), and its fixed-step RK4 integrator.
//   state  s = [x y z vx vy vz phi theta psi p q r]   (m, m/s, rad, rad/s; position and velocity
//              in the world frame F_W, Euler angles, body rates in F_B)
//   input  u = [T tau_phi tau_theta tau_psi]          (N, N m), held constant over a control period
// Disturbances enter as an acceleration d_z added to dv_z/dt and as torques added to the applied
// torques (docs/outputs.md).
//
// The equations are written once, below, as templates on the scalar type T: the simulator runs
// them with T = double (plant_derivative, rk4_step, integrate_period), tuning/identify.cpp with
// T = ceres::Jet so that automatic differentiation sees exactly the equations the simulator runs.
// Any T with +, -, *, / (also mixed with double) and ADL-visible sin, cos works. A Jet's scalar
// part agrees with the double path to a few ulp, not bit for bit: it takes libm's sin and cos
// where double takes the fdlibm kernels (sim/lane_math.h), and ceres::Jet divides through the reciprocal.
#pragma once

#include <array>
#include <cmath>
#include <type_traits>

#include <Eigen/Core>

#include "sim/attitude_controller.h"
#include "sim/lane_math.h"

namespace quadtune {

struct PlantParams {
  double mass = 0.429;      // nominal mass m (kg); the controller is designed with this value
  double Ix = 2.237568e-3;  // roll inertia (kg m^2)
  double Iy = 2.985236e-3;  // pitch inertia (kg m^2)
  double Iz = 4.80374e-3;   // yaw inertia (kg m^2)
  double g = 9.81;          // gravitational acceleration (m/s^2), paper section 3
};

using StateVector = Eigen::Matrix<double, 12, 1>;

// Indices into StateVector.
enum StateIndex : int { kX = 0, kY, kZ, kVx, kVy, kVz, kPhi, kTheta, kPsi, kP, kQ, kR };
// Their names, in that order: the state columns of timeseries.csv and flight logs, the keys of a
// log map, and how messages name a component.
inline constexpr const char* kStateNames[12] = {"x",   "y",     "z",   "vx", "vy", "vz",
                                                "phi", "theta", "psi", "p",  "q",  "r"};

struct ControlInput {
  double thrust_N = 0.0;  // T (N)
  Axes torque_Nm{};       // tau_phi, tau_theta, tau_psi (N m)
};
// The inputs' names, T then the torques: their columns in timeseries.csv and flight logs.
inline constexpr const char* kInputNames[4] = {"T", "tau_phi", "tau_theta", "tau_psi"};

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

// ---- The same plant with a generic scalar T (the double functions above call these) ----------

template <class T>
using StateVectorT = Eigen::Matrix<T, 12, 1>;

// PlantParams with scalar T (mass is not used by the derivative: the true mass is the forcing's).
template <class T>
struct PlantParamsT {
  T mass, Ix, Iy, Iz, g;  // kg, kg m^2 (three), m/s^2
};

// PlantForcing with scalar T.
template <class T>
struct PlantForcingT {
  T mass_kg;                     // true mass over the period (kg)
  T d_z;                         // added to dv_z/dt (m/s^2)
  std::array<T, 3> d_torque_Nm;  // added to the applied torques (N m)
};

inline PlantParamsT<double> to_scalar_params(const PlantParams& p) { return {p.mass, p.Ix, p.Iy, p.Iz, p.g}; }
inline PlantForcingT<double> to_scalar_forcing(const PlantForcing& f) {
  return {f.mass_kg, f.d_z, f.d_torque_Nm};
}

// Constants of eq. (2)-(4) over one control period (inertia ratios, inverse inertias, T/m,
// angular accelerations from the held torques), computed once instead of in every RK4 stage.
// The input is data (double) for every T.
template <class T>
struct PeriodCoefficientsT {
  T cx, cy, cz;  // (Iy - Iz)/Ix, (Iz - Ix)/Iy, (Ix - Iy)/Iz
  T a;           // T/m (m/s^2)
  T ax, ay, az;  // (tau + d)/I per axis (rad/s^2)
  T g, d_z;      // m/s^2
  // Field by field (the lanes of sim/plant_lanes.h gather them from each flight's double ones).
  PeriodCoefficientsT() = default;
  PeriodCoefficientsT(const PlantParamsT<T>& p, const ControlInput& u, const PlantForcingT<T>& f)
      : cx((p.Iy - p.Iz) / p.Ix),
        cy((p.Iz - p.Ix) / p.Iy),
        cz((p.Ix - p.Iy) / p.Iz),
        a(u.thrust_N / f.mass_kg),
        ax((u.torque_Nm[0] + f.d_torque_Nm[0]) / p.Ix),
        ay((u.torque_Nm[1] + f.d_torque_Nm[1]) / p.Iy),
        az((u.torque_Nm[2] + f.d_torque_Nm[2]) / p.Iz),
        g(p.g),
        d_z(f.d_z) {}
  // The same with the input as T: identify fits the mixer's coefficients (sim/mixer.h), on which
  // T and tau depend.
  PeriodCoefficientsT(const PlantParamsT<T>& p, const T& thrust_N, const std::array<T, 3>& torque_Nm,
                      const PlantForcingT<T>& f)
      : cx((p.Iy - p.Iz) / p.Ix),
        cy((p.Iz - p.Ix) / p.Iy),
        cz((p.Ix - p.Iy) / p.Iz),
        a(thrust_N / f.mass_kg),
        ax((torque_Nm[0] + f.d_torque_Nm[0]) / p.Ix),
        ay((torque_Nm[1] + f.d_torque_Nm[1]) / p.Iy),
        az((torque_Nm[2] + f.d_torque_Nm[2]) / p.Iz),
        g(p.g),
        d_z(f.d_z) {}
};


// sin and cos of the three Euler angles at once. The plant spends most of its time here (libm's
// sincos was 46 % of the 60 s conical flight), so while all three angles lie in [-pi/4, pi/4] --
// normal flight -- they are evaluated together, branch-free, with the fdlibm kernels (sim/lane_math.h)
// (within 4e-16 of libm on that interval, checked against libm by tests/sim/test_plant_derivative.cpp);
// otherwise with libm. Measured: RK4 control period (4 substeps) 614 -> 500 ns, 60 s conical PID
// flight 4.8 -> 4.5 ms. Plain IEEE operations only (no FMA contraction), so every path gives the
// same bits on every run and thread.
// Any other T (a Jet) takes the type's own sin and cos (found by ADL): differentiating the kernel
// polynomials instead made the identification's Jacobians 1.5x as slow, for the same derivative.
// A batch of lanes has its own specialisation (sim/plant_lanes_impl.h): the same kernels per
// lane, and libm for a lane whose angles leave the interval, so each lane gets the double bits.
template <class T, class Enable = void>
struct EulerSinCos {
  static void eval(const T& phi, const T& theta, const T& psi, T* sn, T* cs) {
    using std::sin, std::cos;
    sn[0] = sin(phi), cs[0] = cos(phi);
    sn[1] = sin(theta), cs[1] = cos(theta);
    sn[2] = sin(psi), cs[2] = cos(psi);
  }
};

template <>
struct EulerSinCos<double> {
  static void eval(double phi, double theta, double psi, double* sn, double* cs) {
    constexpr double b = kSinCosKernelBound;
    if (!(std::abs(phi) <= b && std::abs(theta) <= b && std::abs(psi) <= b)) {
      sn[0] = std::sin(phi), cs[0] = std::cos(phi);
      sn[1] = std::sin(theta), cs[1] = std::cos(theta);
      sn[2] = std::sin(psi), cs[2] = std::cos(psi);
      return;
    }
    const double a[4] = {phi, theta, psi, 0.0};
    for (int i = 0; i < 4; ++i) fdlibm_sincos_kernel(a[i], sn[i], cs[i]);
  }
};

template <class T>
inline void euler_sincos(const T& phi, const T& theta, const T& psi, T* sn, T* cs) {
  EulerSinCos<T>::eval(phi, theta, psi, sn, cs);
}

// ds/dt of eq. (1)-(4) with the period's coefficients. S is any 12-component state indexed by
// StateIndex: StateVectorT<T>, or an array of batches (the lanes of sim/plant_lanes.h).
template <class T, class S = StateVectorT<T>>
inline S plant_derivative_t(const PeriodCoefficientsT<T>& c, const S& s) {
  const T phi = s[kPhi], theta = s[kTheta], psi = s[kPsi];
  const T pr = s[kP], qr = s[kQ], rr = s[kR];
  T sn[4], cs[4];
  euler_sincos(phi, theta, psi, sn, cs);
  const T sphi = sn[0], cphi = cs[0], sth = sn[1], cth = cs[1], spsi = sn[2], cpsi = cs[2];
  const T inv_cth = 1.0 / cth;
  const T tth = sth * inv_cth;

  S d;
  // eq. (1)
  d[kX] = s[kVx];
  d[kY] = s[kVy];
  d[kZ] = s[kVz];
  // eq. (2), with d_z added to dv_z/dt
  d[kVx] = c.a * (cphi * sth * cpsi + sphi * spsi);
  d[kVy] = c.a * (cphi * sth * spsi - sphi * cpsi);
  d[kVz] = c.a * cphi * cth - c.g + c.d_z;
  // eq. (3)
  d[kPhi] = pr + sphi * tth * qr + cphi * tth * rr;
  d[kTheta] = cphi * qr - sphi * rr;
  d[kPsi] = (sphi * qr + cphi * rr) * inv_cth;
  // eq. (4), torques plus disturbance torques
  d[kP] = c.cx * qr * rr + c.ax;
  d[kQ] = c.cy * pr * rr + c.ay;
  d[kR] = c.cz * pr * qr + c.az;
  return d;
}

// ds/dt of eq. (1)-(4), with the true mass of `f` and its disturbances.
template <class T>
inline StateVectorT<T> plant_derivative_t(const PlantParamsT<T>& p, const StateVectorT<T>& s,
                                          const ControlInput& u, const PlantForcingT<T>& f) {
  return plant_derivative_t(PeriodCoefficientsT<T>(p, u, f), s);
}

// One classical RK4 step of length dt (D: double, or a batch of the lanes' steps). Written
// component by component, in the order of the vector form s + dt/6 (k1 + 2 k2 + 2 k3 + k4), so
// that every state type S gives the same operations, hence the same bits per lane.
template <class T, class S, class D>
inline void rk4_step_t(const PeriodCoefficientsT<T>& c, const D& dt, S& s) {
  const D half = 0.5 * dt, sixth = dt / 6.0;
  S y;
  const S k1 = plant_derivative_t<T, S>(c, s);
  for (int i = 0; i < 12; ++i) y[i] = s[i] + half * k1[i];
  const S k2 = plant_derivative_t<T, S>(c, y);
  for (int i = 0; i < 12; ++i) y[i] = s[i] + half * k2[i];
  const S k3 = plant_derivative_t<T, S>(c, y);
  for (int i = 0; i < 12; ++i) y[i] = s[i] + dt * k3[i];
  const S k4 = plant_derivative_t<T, S>(c, y);
  for (int i = 0; i < 12; ++i) s[i] = s[i] + sixth * (((k1[i] + 2.0 * k2[i]) + 2.0 * k3[i]) + k4[i]);
}

// One control period h in `substeps` RK4 steps (zero-order hold on the input and the forcing).
template <class T, class S>
inline void integrate_period_t(const PeriodCoefficientsT<T>& c, double h, int substeps, S& s) {
  const double dt = h / substeps;
  for (int i = 0; i < substeps; ++i) rk4_step_t(c, dt, s);
}

}  // namespace quadtune
