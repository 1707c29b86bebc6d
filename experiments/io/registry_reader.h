// Reading an experiment's keys into a Scenario: each key against its declaration in the key
// registry (sim/keys.h), the tables that hold no key refused, then what relates keys to each
// other, the disturbance terms and the trajectory (finite wherever it is flown). Every message is
// "file:line: key: found X, expected Y" at the line the key was written. The experiment loader
// (experiments/io/config.cpp) calls these in this order; they are not an API of their own.
#pragma once

#include <string>
#include <vector>

#include <toml++/toml.h>

#include "experiments/io/config_error.h"
#include "experiments/io/toml_section.h"
#include "experiments/io/waypoints.h"
#include "sim/keys.h"
#include "sim/simulator.h"

namespace quadtune::registry_reader {

// The sources of a configuration in the order they are laid over each other (the deepest base of
// an extends chain first, --set last): a key written in a later layer is the one the user meant.
using Layers = std::vector<std::string>;

// Every key written in `t` (the table at dotted `path`, "" for the root) is declared, or a table
// of declared keys; the top-level tables of kNonScenarioTables are skipped.
void check_known_keys(const toml::table& t, const std::string& path, const std::string& file);
// One key's TOML value `n` into the scenario, type- and range-checked against `k`.
void read_key(const toml::node& n, const KeySpec& k, Scenario& sc, const std::string& file);
// experiment.name names a results folder: 1-100 of [A-Za-z0-9._-], no leading '.', no "..".
void check_name(const toml::node* n, const std::string& name, const std::string& file);
// Relations between keys (duration / control_period steps, thrust_max > thrust_min, the fuzzy
// PID's min < max), blaming the key written in the later layer.
void check_relations(const Scenario& sc, const toml::table& root, const Layers& layers,
                     const std::string& file);
// disturbances.terms into terms (the paper's eq. (43)-(47) when absent); `t_max` (s) the last time
// the simulator samples them.
std::vector<DisturbanceTerm> load_disturbances(toml_section::Section& d, const PlantParams& plant,
                                               double t_max);
// Makes sc.trajectory and checks it is finite wherever it is sampled; `csv` (nullptr unless the
// trajectory is a waypoint file named `csv_name`) gives the line of a waypoint to blame.
void build_trajectory(Scenario& sc, const toml::table& root, const std::string& file, const WaypointRows* csv,
                      const std::string& csv_name);

}  // namespace quadtune::registry_reader
