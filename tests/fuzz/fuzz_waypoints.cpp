// Fuzz target: the waypoint CSV reader (tests/fuzz/fuzz_targets.h).
#include <cmath>

#include "experiments/io/config.h"
#include "sim/trajectory.h"
#include "tests/fuzz/fuzz_targets.h"

namespace quadtune::fuzz {

int quadtune_fuzz_waypoints(const std::uint8_t* data, std::size_t size) {
  const std::filesystem::path file = scratch_dir() / "waypoints.csv";
  write_file(file, std::string_view(reinterpret_cast<const char*>(data), size));
  std::vector<Waypoint> w;
  try {
    w = read_waypoints_csv(file);
  } catch (const ConfigError&) {
    return 0;
  }
  if (w.size() < 2) throw FuzzFailure("fewer than 2 waypoints accepted");
  for (std::size_t i = 0; i < w.size(); ++i) {
    if (!std::isfinite(w[i].t) || !w[i].pos.allFinite() || !std::isfinite(w[i].psi))
      throw FuzzFailure("a non-finite waypoint accepted");
    if (i > 0 && !(w[i].t > w[i - 1].t)) throw FuzzFailure("waypoint times do not increase");
    if (i > 0 && !((w[i].pos - w[i - 1].pos).allFinite() && std::isfinite(w[i].t - w[i - 1].t)))
      throw FuzzFailure("consecutive waypoints with an infinite difference accepted");
  }
  // As a trajectory (both timings): sampling must not crash; positions stay finite.
  for (LegTiming timing : {LegTiming::kLinear, LegTiming::kQuintic}) {
    const WaypointTrajectory traj(w, timing);
    const double t0 = w.front().t, t1 = w.back().t;
    for (int j = -1; j <= 9; ++j) {
      const double t = t0 + (t1 - t0) * j / 8.0;
      const ReferencePoint r = traj.at(std::isfinite(t) ? t : t0);
      if (!r.pos.allFinite()) throw FuzzFailure("a waypoint trajectory position is not finite");
    }
  }
  return 0;
}

}  // namespace quadtune::fuzz

#ifdef QUADTUNE_LIBFUZZER
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return quadtune::fuzz::quadtune_fuzz_waypoints(data, size);
}
#endif
