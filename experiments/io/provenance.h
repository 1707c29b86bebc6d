// The provenance every command's manifest starts with, built in one place: the tool, the build
// (compiler, libraries), the command line; and what a loaded experiment contributes (its file,
// configuration hash, the resolved configuration and the summary keys of docs/outputs.md).
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "experiments/io/config.h"

namespace quadtune {

// {"tool": {...}, "build": {...}, "command": ...}; `more_libraries` ({"name": version, ...}) join
// build.libraries: the layers above add theirs (experiments/workflows/settings.h).
nlohmann::json provenance(const std::string& command_line,
                          const nlohmann::json& more_libraries = nlohmann::json::object());

// The experiment's part of a manifest: experiment, config_sha256, seed, controller,
// control_period, duration, integration_substeps, plant, position_gains, attitude_gains, noise,
// disturbances, config.
nlohmann::json experiment_provenance(const Experiment& ex);

// The attitude gains of docs/outputs.md: the PID's, or the fuzzy PID's scheduled at e = de = 0.
nlohmann::json attitude_gains_json(const Scenario& s);

}  // namespace quadtune
