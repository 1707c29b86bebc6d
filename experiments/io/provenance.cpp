#include "experiments/io/provenance.h"

#include <toml++/toml.h>
#include <Eigen/Core>
#include <boost/version.hpp>

#include "experiments/version.h"
#include "sim/plant_lanes.h"

namespace quadtune {

nlohmann::json provenance(const std::string& command_line, const nlohmann::json& more_libraries) {
  nlohmann::json m;
  m["tool"] = {{"name", "quadtune"}, {"version", kVersion}, {"git_commit", kGitCommit}};
  m["build"] = {{"compiler", std::string(__VERSION__)},
                {"cxx_standard", static_cast<long>(__cplusplus)},
                // Flights in lockstep per thread on this machine (sim/plant_lanes.h); the results
                // do not depend on it.
                {"simd_lanes", machine_lanes()},
                {"libraries",
                 {{"eigen", std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) +
                                "." + std::to_string(EIGEN_MINOR_VERSION)},
                  {"nlohmann_json", std::to_string(NLOHMANN_JSON_VERSION_MAJOR) + "." +
                                        std::to_string(NLOHMANN_JSON_VERSION_MINOR) + "." +
                                        std::to_string(NLOHMANN_JSON_VERSION_PATCH)},
                  {"tomlplusplus", std::to_string(TOML_LIB_MAJOR) + "." + std::to_string(TOML_LIB_MINOR) +
                                       "." + std::to_string(TOML_LIB_PATCH)},
                  {"boost", BOOST_LIB_VERSION}}}};
  for (const auto& [name, version] : more_libraries.items()) m["build"]["libraries"][name] = version;
  m["command"] = command_line;
  return m;
}

nlohmann::json attitude_gains_json(const Scenario& s) {
  nlohmann::json g;
  static constexpr const char* ax[3] = {"phi", "theta", "psi"};
  for (int a = 0; a < 3; ++a) {
    PidGains pg = s.controller.pid[a];
    if (s.controller.kind == ControllerKind::kFuzzyPid) {
      // The fuzzy PID's base gains: those it schedules at e = de = 0 (rule ZO/ZO).
      const ScheduledGains sg = schedule_gains(s.controller.fuzzy.axes[a], 0.0, 0.0);
      pg = {sg.kp, sg.ki, sg.kd};
    }
    g[ax[a]] = {{"kp", pg.kp}, {"ki", pg.ki}, {"kd", pg.kd}};
  }
  return g;
}

nlohmann::json experiment_provenance(const Experiment& ex) {
  const Scenario& sc = ex.scenario;
  nlohmann::json m;
  m["experiment"] = ex.path.string();
  m["config_sha256"] = ex.config_sha256;
  m["seed"] = sc.seed;
  m["controller"] = std::string(to_string(sc.controller.kind));
  m["control_period"] = sc.control_period_s;
  m["duration"] = sc.duration_s;
  m["integration_substeps"] = sc.integration_substeps;
  m["plant"] = {{"mass", sc.plant.mass},
                {"Ix", sc.plant.Ix},
                {"Iy", sc.plant.Iy},
                {"Iz", sc.plant.Iz},
                {"g", sc.plant.g}};
  const auto& k = sc.position_gains;
  m["position_gains"] = {{"k1", k.k1}, {"k2", k.k2}, {"k3", k.k3}, {"k4", k.k4}, {"k5", k.k5}, {"k6", k.k6}};
  m["attitude_gains"] = attitude_gains_json(sc);
  m["noise"] = sc.noise.enabled;
  m["disturbances"] = sc.disturbances_enabled;
  m["config"] = ex.resolved;
  return m;
}

}  // namespace quadtune
