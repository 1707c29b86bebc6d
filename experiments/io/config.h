// Experiment files: TOML -> a validated Scenario. Every key is known (an unknown key is an error),
// every value is type- and range-checked once here, at the edge, with a message that names the
// file, the line, the key, the value found and what is allowed.
#pragma once

#include <array>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "experiments/io/config_error.h"
#include "experiments/io/fel_weights.h"  // the parts of the formats an experiment file names
#include "experiments/io/input_file.h"
#include "experiments/io/waypoints.h"
#include "sim/simulator.h"

namespace quadtune {

// The experiment's merged TOML document (the file, what it extends, --params, --set), kept for the
// layers above that own the other top-level tables ([tune], [verify]: experiments/workflows/
// settings.h reads them). Defined in experiments/io/toml_section.h.
class ExperimentDocument;

struct Experiment {
  std::filesystem::path path;  // the experiment file
  std::string name;            // [experiment] name (= scenario.name)
  std::string description;     // [experiment] description
  Scenario scenario;           // fully resolved and validated
  nlohmann::json resolved;     // the complete resolved configuration (manifest "config")
  std::string config_sha256;   // config_hash(resolved): identical configurations hash identically
  std::shared_ptr<const ExperimentDocument> document;  // for the readers of kNonScenarioTables
};

// Top-level tables of an experiment file that are not scenario keys: each is read by the layer that
// owns it (experiments/workflows/settings.h), from Experiment::document.
inline constexpr std::array<const char*, 3> kNonScenarioTables = {"tune", "verify", "log"};  // log: experiments/io/log_map.h

// Loads `path` (and the file its top-level `extends = "base.toml"` names, which it overlays), lays
// each override file of `params_files` over it (same key space; the later wins), then `overrides`
// ("dotted.key=value", the value parsed as TOML and taken as a string when it is not valid TOML),
// resolves defaults and validates every key against the registry (sim/keys.h). Throws ConfigError.
Experiment load_experiment(const std::filesystem::path& path, const std::vector<std::string>& overrides = {},
                           const std::vector<std::filesystem::path>& params_files = {});

// The resolved configuration of a scenario as JSON (what the manifest records under "config"):
// every registry key by its dotted path, plus the disturbance terms.
nlohmann::json scenario_to_json(const Scenario& s);

// SHA-256 of the resolved configuration, with files entering by their contents' hash only (not
// by how their path was spelled).
std::string config_hash(const nlohmann::json& resolved);

}  // namespace quadtune
