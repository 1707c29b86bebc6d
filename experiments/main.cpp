// quadtune command-line entry point. Options are parsed with CLI11; every failure becomes a
// message and an exit code (see experiments/commands.h), never an exception through main.
#include <cstdint>
#include <cstdio>
#include <limits>
#include <string>

#include <CLI/CLI.hpp>

#include "experiments/commands.h"
#include "experiments/version.h"

namespace {
std::string shell_quote(const std::string& s) {
  if (!s.empty() && s.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-./=:,+") == std::string::npos)
    return s;
  std::string q = "'";
  for (char c : s) q += (c == '\'') ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"quadtune: simulate, tune and verify quadrotor flight controllers (backstepping + PID / fuzzy PID / FEL)"};
  app.set_version_flag("--version", std::string("quadtune ") + quadtune::kVersion + " (" + quadtune::kGitCommit + ")");
  app.require_subcommand(1);

  quadtune::SimulateArgs sim;
  auto* s = app.add_subcommand("simulate", "Fly one experiment once; write timeseries.csv, metrics.csv, manifest.json");
  s->add_option("experiment", sim.experiment, "Experiment file (TOML), e.g. experiments/conical.toml")->required();
  s->add_option("--controller", sim.controller, "Attitude controller (overrides experiment.controller)")
      ->check(CLI::IsMember({"pid", "fuzzy_pid", "fel"}));
  s->add_option("--seed", sim.seed, "Run seed >= 0: measurement noise and FEL initialisation streams (overrides experiment.seed)")
      ->check(CLI::Range(std::int64_t{0}, std::numeric_limits<std::int64_t>::max()));
  s->add_flag("--no-noise", sim.no_noise, "Disable measurement noise (noise.enabled = false)");
  s->add_flag("--no-disturbances", sim.no_disturbances, "Disable disturbances (disturbances.enabled = false)");
  s->add_option("--set", sim.set, "Override a key of the experiment file, e.g. --set plant.mass=0.44 (repeatable)");
  s->add_option("--out", sim.out, "Output directory (default results/simulate/<name>-<controller>-seed<N>)");
  s->add_option("--init-weights", sim.init_weights, "FEL only: start from the weights in this file (a fel_weights.json)");
  s->add_flag("--quiet", sim.quiet, "Do not print the metrics table");

  quadtune::ValidateArgs val;
  auto* v = app.add_subcommand("validate", "Check experiment files without running them");
  v->add_option("experiments", val.experiments, "Experiment files (TOML)")->required();
  v->add_option("--set", val.set, "Override a key, as for simulate (repeatable)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : quadtune::kExitBadInput;
  }
  for (int i = 0; i < argc; ++i) sim.command_line += (i ? " " : "") + shell_quote(argv[i]);
  try {
    if (*s) return quadtune::run_simulate(sim);
    if (*v) return quadtune::run_validate(val);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "quadtune: internal error: %s\n", e.what());
    return quadtune::kExitIoError;
  }
  return quadtune::kExitBadInput;
}
