// The command-line commands. Each returns the process exit code:
//   0 success; 2 invalid input (experiment file, option, CSV, weights file: the message says
//   which file, line or key, what was found and what is allowed); 3 the simulation ran but the
//   flight diverged (a result: all files are written, the manifest says why); 1 I/O error.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace quadtune {

inline constexpr int kExitOk = 0;
inline constexpr int kExitIoError = 1;
inline constexpr int kExitBadInput = 2;
inline constexpr int kExitDiverged = 3;

struct SimulateArgs {
  std::string experiment;                 // EXPERIMENT.toml
  std::optional<std::string> controller;  // --controller
  std::optional<std::int64_t> seed;       // --seed, in [0, 2^63 - 1] (a TOML integer)
  bool no_noise = false;                  // --no-noise
  bool no_disturbances = false;           // --no-disturbances
  std::vector<std::string> set;           // --set key=value (repeatable)
  std::string out;                        // --out DIR (default results/simulate/<name>-<controller>-seed<N>)
  std::optional<std::string> init_weights;  // --init-weights FILE (FEL warm start)
  bool quiet = false;                     // --quiet: no metrics table
  std::string command_line;               // for the manifest
};

int run_simulate(const SimulateArgs& args);

struct ValidateArgs {
  std::vector<std::string> experiments;
  std::vector<std::string> set;
};
// Loads and validates each experiment file and prints its resolved configuration summary.
int run_validate(const ValidateArgs& args);

}  // namespace quadtune
