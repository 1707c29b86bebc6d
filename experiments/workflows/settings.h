// The [tune] and [verify] sections of an experiment file, read into the settings of the libraries
// that own them (tuning/tune.h, verification/campaign.h) with messages of the loader's form,
// "file:line: tune.key: found X, expected Y" (ConfigError). A missing section gives the defaults.
#pragma once

#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "tuning/tune.h"
#include "verification/campaign.h"

namespace quadtune {

TuneSettings read_tune_settings(const Experiment& ex);

// parse_key_draw (verification/campaign.h) with a nearest-name suggestion for an unknown key.
// Throws std::invalid_argument.
KeyDraw parse_draw(std::string_view key, std::string_view spec);
// A constraint of `tune` (tuning/constraint.h) from its text "METRIC[:CHANNEL]<=VALUE" or ">=".
// Throws ConfigError "<where>: <what> "<text>": <what is wrong>; <what is allowed>", with the
// nearest name for an unknown metric or channel. `where` names the flag or file:line.
Constraint parse_constraint(const std::string& text, const std::string& where);
// The constraints' metric names, tracking then requirement ("RMSE", ..., "SETTLE").
std::vector<std::string> constraint_metric_names();
CampaignSettings read_verify_settings(const Experiment& ex);

// provenance (experiments/io/provenance.h) with the tuning libraries' versions (NLopt, Ceres):
// what every command's manifest starts with.
nlohmann::json command_provenance(const std::string& command_line);

// load_experiment (experiments/io/config.h), then both sections read and checked: what every
// command loads, so that a bad [tune] or [verify] is reported whichever command reads the file.
Experiment load_checked_experiment(const std::filesystem::path& path,
                                   const std::vector<std::string>& overrides = {},
                                   const std::vector<std::filesystem::path>& params_files = {});

}  // namespace quadtune
