// The backstepping position and thrust law, paper eq. (22)-(28) (sim/backstepping.h states it), as
// one template on the lane type T: backstepping() runs it on double, the lanes of
// sim/plant_lanes.h on a batch of W flights. Plain operations and the kernels of sim/lane_math.h
// only (no Eigen), so every lane gets the bits of the double path.
#pragma once

#include "sim/lane_math.h"

namespace quadtune {

// std::clamp(x, -1, 1), lane-wise (NaN stays NaN).
template <class T>
inline T clamp_unit(const T& x) {
  using O = LaneOps<T>;
  return O::sel(x < -1.0, T(-1.0), O::sel(x > 1.0, T(1.0), x));  // x > 1: hi < x
}

// eq. (27)-(28): the roll and pitch that point the thrust along U at yaw psi_r; an arcsine's
// argument outside [-1, 1] is clamped (the laws ask for more tilt than exists).
template <class T>
inline void desired_tilt_t(const T& Ux, const T& Uy, const T& psi_r, T& phi_r, T& theta_r) {
  T s, c;
  lane_sincos(psi_r, s, c);
  phi_r = lane_asin(clamp_unit(Ux * s - Uy * c));
  theta_r = lane_asin(clamp_unit((Ux * c + Uy * s) / lane_cos(phi_r)));
}

// One evaluation of eq. (22)-(28): reference position, velocity and acceleration (world frame),
// yaw reference, measured position and velocity, measured roll and pitch; gains k1..k6.
template <class T>
struct PositionLawIn {
  T mass, g, k[6];
  T ref_pos[3], ref_vel[3], ref_acc[3], ref_psi;
  T pos[3], vel[3], phi, theta;
};
template <class T>
struct PositionLawOut {
  T thrust, ux, uy, phi_ref, theta_ref;
};

// Each field of `in` in declaration order, for the lanes' gather (sim/plant_lanes_impl.h).
template <class T, class F>
inline void for_each_field(PositionLawIn<T>& in, F&& f) {
  f(in.mass), f(in.g);
  for (T& v : in.k) f(v);
  for (T& v : in.ref_pos) f(v);
  for (T& v : in.ref_vel) f(v);
  for (T& v : in.ref_acc) f(v);
  f(in.ref_psi);
  for (T& v : in.pos) f(v);
  for (T& v : in.vel) f(v);
  f(in.phi), f(in.theta);
}
inline constexpr int kPositionLawFields = 26;

// cos(phi) cos(theta): the tilt's cosine (the requirement metrics' peak tilt, sim/requirements.h).
template <class T>
inline T tilt_cosine_t(const T& phi, const T& theta) {
  return lane_cos(phi) * lane_cos(theta);
}

template <class T>
inline PositionLawOut<T> position_law_t(const PositionLawIn<T>& in) {
  using O = LaneOps<T>;
  T e[3], de[3];
  for (int i = 0; i < 3; ++i) {
    e[i] = in.ref_pos[i] - in.pos[i];  // eq. (5)-(6), (9), (12)
    de[i] = in.ref_vel[i] - in.vel[i];
  }
  const T* k = in.k;
  PositionLawOut<T> out;
  out.thrust = in.mass / (lane_cos(in.phi) * lane_cos(in.theta)) *
               (in.ref_acc[2] + in.g + (1.0 + k[4] * k[5]) * e[2] + (k[4] + k[5]) * de[2]);  // eq. (22)
  // Eq. (23)-(24) divide by T: a free-fall demand (no or negative thrust) takes a floor of
  // 1e-3 m g instead (std::max, lane-wise).
  const T floor = 1e-3 * in.mass * in.g;
  const T T_ = O::sel(out.thrust < floor, floor, out.thrust);
  out.ux = in.mass / T_ * (in.ref_acc[0] + (1.0 + k[0] * k[1]) * e[0] + (k[0] + k[1]) * de[0]);  // eq. (23)
  out.uy = in.mass / T_ * (in.ref_acc[1] + (1.0 + k[2] * k[3]) * e[1] + (k[2] + k[3]) * de[1]);  // eq. (24)
  desired_tilt_t(out.ux, out.uy, in.ref_psi, out.phi_ref, out.theta_ref);  // eq. (27)-(28)
  return out;
}

}  // namespace quadtune
