// Scenarios built in memory for the tests (no files): one definition shared by the test files
// that fly them.
#pragma once

#include "sim/simulator.h"
#include "sim/trajectory.h"

namespace quadtune::test_support {

// Hovering at the hover trajectory's point for `duration` s, PID attitude control with the
// gains the tuning and campaign tests were written for.
inline Scenario hover_scenario(double duration) {
  Scenario s;
  s.duration_s = duration;
  s.trajectory_spec.type = TrajectoryType::kHover;
  s.trajectory = make_trajectory(s.trajectory_spec);
  s.initial_state.segment<3>(kX) = s.trajectory_spec.hover.position;
  s.controller.pid[0] = s.controller.pid[1] = {0.018, 0.0006, 0.008};
  s.controller.pid[2] = {0.05, 0.0007, 0.002};
  return s;
}

}  // namespace quadtune::test_support
