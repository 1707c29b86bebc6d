#include "experiments/commands.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "experiments/config.h"
#include "experiments/output.h"
#include "experiments/version.h"

namespace quadtune {
namespace fs = std::filesystem;

namespace {

std::vector<std::string> overrides_of(const SimulateArgs& a) {
  std::vector<std::string> o = a.set;
  if (a.controller) o.push_back("experiment.controller=\"" + *a.controller + "\"");
  if (a.seed) o.push_back("experiment.seed=" + std::to_string(*a.seed));
  if (a.no_noise) o.push_back("noise.enabled=false");
  if (a.no_disturbances) o.push_back("disturbances.enabled=false");
  return o;
}

nlohmann::json gains_json(const Scenario& s) {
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

void print_table(const RunResult& r, std::FILE* out) {
  std::fprintf(out, "%-6s", "");
  for (auto m : kMetricNames) std::fprintf(out, " %12.*s", static_cast<int>(m.size()), m.data());
  std::fprintf(out, "\n");
  for (int c = 0; c < kNumChannels; ++c) {
    std::fprintf(out, "%-6.*s", static_cast<int>(kChannelNames[c].size()), kChannelNames[c].data());
    for (int m = 0; m < 7; ++m) {
      const double v = r.metrics.channel[c][m];
      if (std::isnan(v)) std::fprintf(out, " %12s", "-");
      else std::fprintf(out, " %12.5g", v);
    }
    std::fprintf(out, "\n");
  }
}

}  // namespace

int run_simulate(const SimulateArgs& args) {
  Experiment ex;
  try {
    ex = load_experiment(args.experiment, overrides_of(args));
    if (args.init_weights) {
      const std::string& wf = *args.init_weights;
      if (ex.scenario.controller.kind != ControllerKind::kFel)
        throw ConfigError("--init-weights: only the fel controller has weights (controller is " +
                          std::string(to_string(ex.scenario.controller.kind)) + ")");
      if (!fs::is_regular_file(wf)) throw ConfigError(wf + ": --init-weights needs a regular file (a fel_weights.json)");
      const std::string text = read_text_file(wf, "the weights file");
      nlohmann::json j;
      try {
        j = nlohmann::json::parse(text);
      } catch (const nlohmann::json::exception& e) {
        throw ConfigError(wf + ": not valid JSON: " + e.what());
      }
      auto w = fel_weights_from_json(j.is_object() && j.contains("weights") ? j.at("weights") : j, wf);
      for (int a = 0; a < 3; ++a)
        if (w[a].hidden != ex.scenario.controller.fel.hidden)
          throw ConfigError(wf + ": hidden = " + std::to_string(w[a].hidden) +
                            " but attitude.fel.hidden = " + std::to_string(ex.scenario.controller.fel.hidden));
      ex.scenario.controller.fel_initial_weights = std::move(w);
      // The weights are part of the configuration: record where they came from and what they were.
      ex.resolved["attitude"]["fel"]["initial_weights"] = {{"file", wf}, {"sha256", sha256_hex(text)}};
      ex.config_sha256 = sha256_hex(ex.resolved.dump());
    }
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "quadtune simulate: %s\n", e.what());
    return kExitBadInput;
  }
  const Scenario& sc = ex.scenario;
  const std::string ctrl(to_string(sc.controller.kind));
  const fs::path out = args.out.empty()
                           ? fs::path("results") / "simulate" / (ex.name + "-" + ctrl + "-seed" + std::to_string(sc.seed))
                           : fs::path(args.out);
  try {
    fs::create_directories(out);
    // The manifest is written last and marks a complete run: remove an earlier run's manifest
    // first, and any output of ours this run will not rewrite, so nothing stale stands beside
    // the new files.
    for (const char* f : {"manifest.json", "fel_weights.json"}) fs::remove(out / f);
    TimeseriesCsvSink ts(out / "timeseries.csv");
    const auto t0 = std::chrono::steady_clock::now();
    const RunResult r = simulate(sc, &ts);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    ts.commit();
    write_text_atomic(out / "metrics.csv", metrics_csv(r));

    nlohmann::json m;
    m["tool"] = {{"name", "quadtune"}, {"version", kVersion}, {"git_commit", kGitCommit}};
    m["command"] = args.command_line;
    m["experiment"] = args.experiment;
    m["config_sha256"] = ex.config_sha256;
    m["seed"] = sc.seed;
    m["controller"] = ctrl;
    m["control_period"] = sc.control_period_s;
    m["duration"] = sc.duration_s;
    m["integration_substeps"] = sc.integration_substeps;
    m["plant"] = {{"mass", sc.plant.mass}, {"Ix", sc.plant.Ix}, {"Iy", sc.plant.Iy}, {"Iz", sc.plant.Iz}, {"g", sc.plant.g}};
    const auto& k = sc.position_gains;
    m["position_gains"] = {{"k1", k.k1}, {"k2", k.k2}, {"k3", k.k3}, {"k4", k.k4}, {"k5", k.k5}, {"k6", k.k6}};
    m["attitude_gains"] = gains_json(sc);
    m["noise"] = sc.noise.enabled;
    m["disturbances"] = sc.disturbances_enabled;
    m["status"] = std::string(to_string(r.status));
    m["reason"] = r.reason;
    m["t_end"] = r.t_end;
    m["rows"] = r.rows;
    m["wall_seconds"] = wall;
    m["saturation_steps"] = {{"thrust", r.saturation.thrust},
                             {"tau_phi", r.saturation.torque[0]},
                             {"tau_theta", r.saturation.torque[1]},
                             {"tau_psi", r.saturation.torque[2]},
                             {"tilt", r.saturation.tilt}};
    nlohmann::json files = {"timeseries.csv", "metrics.csv", "manifest.json"};
    if (sc.controller.kind == ControllerKind::kFel) {
      const auto& f = sc.controller.fel;
      m["fel"] = {{"hidden", f.hidden},
                  {"learning_rate", {f.learning_rate[0], f.learning_rate[1], f.learning_rate[2]}},
                  {"output_scale", f.output_scale},
                  {"initialisation", sc.controller.fel_initial_weights
                                         ? nlohmann::json{{"from_file", *args.init_weights}}
                                         : nlohmann::json{{"uniform_range", f.init_range},
                                                          {"output_uniform_range", f.init_output_range},
                                                          {"stream", "fel_init"}, {"seed", sc.seed}}}};
      nlohmann::json w = {{"description", "FEL network weights at the end of the run (eq. 30): "
                                          "w1 is H x 3 row-major; load with --init-weights"},
                          {"weights", fel_weights_to_json(*r.fel_final_weights)}};
      write_text_atomic(out / "fel_weights.json", w.dump(1) + "\n");
      files.push_back("fel_weights.json");
    }
    m["outputs"] = files;
    m["config"] = ex.resolved;
    write_text_atomic(out / "manifest.json", m.dump(2) + "\n");

    if (!args.quiet) {
      std::printf("%s  controller=%s  seed=%llu  status=%s%s%s  (%.3f s wall)\n", ex.name.c_str(), ctrl.c_str(),
                  static_cast<unsigned long long>(sc.seed), std::string(to_string(r.status)).c_str(),
                  r.reason.empty() ? "" : ": ", r.reason.c_str(), wall);
      print_table(r, stdout);
      std::printf("wrote %s\n", out.string().c_str());
    }
    return r.status == RunStatus::kOk ? kExitOk : kExitDiverged;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "quadtune simulate: %s\n", e.what());
    return kExitIoError;
  }
}

int run_validate(const ValidateArgs& args) {
  int rc = kExitOk;
  for (const auto& f : args.experiments) {
    try {
      const Experiment ex = load_experiment(f, args.set);
      std::printf("%s: ok (%s, %ld steps of %g s, controller %s, config_sha256 %s)\n", f.c_str(), ex.name.c_str(),
                  ex.scenario.steps(), ex.scenario.control_period_s,
                  std::string(to_string(ex.scenario.controller.kind)).c_str(), ex.config_sha256.c_str());
    } catch (const ConfigError& e) {
      std::fprintf(stderr, "quadtune validate: %s\n", e.what());
      rc = kExitBadInput;
    }
  }
  return rc;
}

}  // namespace quadtune
