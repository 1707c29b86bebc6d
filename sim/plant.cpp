#include "sim/plant.h"

namespace quadtune {

// The double path of the templates in plant.h (compiled here with the simulator's flags).

StateVector plant_derivative(const PlantParams& p, const StateVector& s, const ControlInput& u,
                             const PlantForcing& f) {
  return plant_derivative_t(PeriodCoefficientsT<double>(to_scalar_params(p), u, to_scalar_forcing(f)), s);
}

void rk4_step(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double dt, StateVector& s) {
  rk4_step_t(PeriodCoefficientsT<double>(to_scalar_params(p), u, to_scalar_forcing(f)), dt, s);
}

void integrate_period(const PlantParams& p, const ControlInput& u, const PlantForcing& f, double h,
                      int substeps, StateVector& s) {
  const PeriodCoefficientsT<double> c(to_scalar_params(p), u, to_scalar_forcing(f));
  integrate_period_t(c, h, substeps, s);
}

}  // namespace quadtune
