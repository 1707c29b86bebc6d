#include "experiments/io/config.h"

#include <regex>
#include <sstream>

#include <toml++/toml.h>

#include "experiments/io/registry_reader.h"
#include "experiments/io/toml_guard.h"
#include "experiments/io/toml_section.h"
#include "sim/keys.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using namespace toml_section;  // Section, describe, where, shown
using registry_reader::Layers;

// An experiment file may extend a chain of at most this many further files.
constexpr int kMaxExtends = 8;

bool from_set(const std::string& origin) { return origin.rfind("--set", 0) == 0; }

// Overlay b onto a: tables merge key by key, anything else replaces. Nodes are moved, not copied,
// because toml++ keeps a node's source position (file and line, for error messages) only on move.
void merge(toml::table& a, toml::table&& b) {
  for (auto&& [k, v] : b) {
    const toml::key& key = k;  // a structured binding cannot be captured by clang 14's lambdas
    toml::node* existing = a.get(key);
    if (existing && existing->is_table() && v.is_table()) {
      merge(*existing->as_table(), std::move(*v.as_table()));
    } else {
      v.visit([&](auto&& val) { a.insert_or_assign(key, std::move(val)); });
    }
  }
}

// One --set: "key=value", the value parsed as TOML, else taken as a string. Its nodes carry the
// source "--set key=value", which every message about them shows.
toml::table parse_override(const std::string& o) {
  const auto eq = o.find('=');
  const std::string src = "--set " + o;
  if (eq == std::string::npos || eq == 0)
    throw ConfigError(src + ": found no key=value, expected key=value, e.g. --set plant.mass=0.44");
  if (o.find_first_of("\r\n") != std::string::npos)
    throw ConfigError(src + ": found a line break, expected one key=value per --set");
  const std::string key = o.substr(0, eq), value = o.substr(eq + 1);
  std::string reason;
  try {
    return parse_toml_text(key + " = " + value, src);
  } catch (const toml::parse_error& e) {
    reason = std::string(e.description());
  }
  // A numeric key's value that is not a TOML value (a number out of range, "1.5x") is an error
  // here: read as a string it would be reported as a string the user never meant.
  if (const KeySpec* k = find_key(key); k && k->numeric())
    throw ConfigError(src + ": " + key + ": found " + shown(value) + " (not a TOML value: " + reason +
                      "), expected " + k->allowed());
  // Not a TOML value: take it as a string (e.g. --set experiment.controller=fel).
  std::ostringstream quoted;
  quoted << key << " = " << toml::value<std::string>(value);
  try {
    return parse_toml_text(quoted.str(), src);
  } catch (const toml::parse_error& e) {
    throw ConfigError(src + ": found " + shown(key) + " (" + std::string(e.description()) +
                      "), expected a dotted key such as plant.mass");
  }
}

// Parses one experiment file; a top-level `extends = "other.toml"` (relative to this file) loads
// that file first and lays this one over it (tables merge key by key, other values replace).
// `chain`: the files above this one (the first is the file the user named), for the depth limit and
// cycles; `text` is the file's contents, already read; `layers` gets the files in overlay order.
toml::table parse_experiment_text(const std::string& text, const fs::path& path, std::vector<fs::path>& chain,
                                  Layers& layers);

std::string chain_text(const std::vector<fs::path>& chain) {
  std::string s;
  for (const auto& p : chain) s += (s.empty() ? "" : " -> ") + p.string();
  return s;
}

toml::table parse_experiment_file(const fs::path& path, const std::string& what, Layers& layers) {
  std::vector<fs::path> chain;
  const std::string text = read_text_file(path, what);
  return parse_experiment_text(text, path, chain, layers);
}

toml::table parse_experiment_text(const std::string& text, const fs::path& path, std::vector<fs::path>& chain,
                                  Layers& layers) {
  const std::string file = path.string();
  chain.push_back(path);
  toml::table t = parse_toml_file_text(text, file);
  const toml::node* ext = t.get("extends");
  if (!ext) {
    layers.push_back(file);
    return t;
  }
  const std::string at = where(ext, file);
  if (!ext->is_string())
    throw ConfigError(at + ": extends: found " + describe(*ext) + ", expected a file name (a string)");
  const std::string name = ext->as_string()->get();
  fs::path base = name;
  if (base.is_relative()) base = path.parent_path() / base;
  // A cycle: the same file (after links and "..") already on the chain.
  std::error_code ec;
  const fs::path canon = fs::weakly_canonical(base, ec);
  for (const auto& p : chain) {
    std::error_code ec2;
    if (!ec && fs::weakly_canonical(p, ec2) == canon && !ec2)
      throw ConfigError(at + ": extends: found " + shown(name) + ", a cycle (" + chain_text(chain) + " -> " +
                        base.string() + "), expected a chain of files without repeats");
  }
  if (static_cast<int>(chain.size()) > kMaxExtends)
    throw ConfigError(at + ": extends: found a chain of " + std::to_string(chain.size() + 1) + " files (" +
                      chain_text(chain) + " -> " + base.string() +
                      "), expected an experiment file and at most " + std::to_string(kMaxExtends) +
                      " files it extends");
  const std::string base_text =
      read_input_for_key(base, "an experiment file", kMaxTextFileBytes, at, "extends", name);
  toml::table merged = parse_experiment_text(base_text, base, chain, layers);
  layers.push_back(file);
  t.erase("extends");
  // A name belongs to its file: one that extends another is named by its own file stem unless
  // it sets experiment.name, so that its results never land in the base experiment's folder.
  if (!t.at_path("experiment.name"))
    if (toml::table* e = merged["experiment"].as_table()) e->erase("name");
  merge(merged, std::move(t));
  return merged;
}

}  // namespace

namespace {

// The file, what it extends, the override files (--params) and --set laid over each other, in
// that order (the later wins), every key checked to be declared.
toml::table merged_document(const fs::path& path, const std::vector<std::string>& overrides,
                            const std::vector<fs::path>& params_files, Layers& layers) {
  toml::table root = parse_experiment_file(path, "an experiment file", layers);
  for (const auto& pf : params_files) {
    toml::table over = parse_experiment_file(pf, "an override file (--params)", layers);
    for (const char* t : kNonScenarioTables)
      if (over.contains(t))
        throw ConfigError(where(over.get(t), pf.string()) + ": " + t + ": found a [" + t +
                          "] table, expected experiment keys only (an override file, --params)");
    merge(root, std::move(over));
  }
  for (const auto& o : overrides) {
    merge(root, parse_override(o));
    layers.push_back("--set " + o);
  }
  registry_reader::check_known_keys(root, "", path.string());
  return root;
}

// The waypoint file of trajectory.waypoints.file, relative to the file that names it, read here
// once: the points flown and the hash recorded come from the same bytes. Returns its manifest
// entry ({"count", "sha256"}); `rows` and `csv_name` for the messages of build_trajectory.
nlohmann::json read_waypoint_file(Scenario& sc, const toml::table& root, const fs::path& path,
                                  WaypointRows& rows, std::string& csv_name) {
  const std::string file = path.string();
  const toml::node* fn = root.at_path("trajectory.waypoints.file").node();
  if (!fn)
    throw ConfigError(file +
                      ": trajectory.waypoints.file: found no value, expected a CSV file name when "
                      "trajectory.type = \"waypoints\"");
  const std::string origin = fn->source().path ? *fn->source().path : std::string();
  fs::path csv = sc.trajectory_spec.waypoints.file;
  if (csv.is_relative())
    csv = (origin.empty() || from_set(origin) ? path : fs::path(origin)).parent_path() / csv;
  csv_name = csv.string();
  const std::string text = read_input_for_key(csv, "a waypoint CSV", kMaxCsvFileBytes, where(fn, file),
                                              "trajectory.waypoints.file", sc.trajectory_spec.waypoints.file);
  rows = parse_waypoint_rows(text, csv_name);
  sc.trajectory_spec.waypoints.points = rows.points;
  return {{"count", rows.points.size()}, {"sha256", sha256_hex(text)}};
}

// The start: on the reference unless initial_state.at_reference = false.
void place_start(Scenario& sc, const toml::table& root, const std::string& file) {
  const toml::node* pos = root.at_path("initial_state.position").node();
  const toml::node* vel = root.at_path("initial_state.velocity").node();
  const ReferencePoint r0 = sc.trajectory->at(0.0);
  if (sc.initial_at_reference && (pos || vel)) {
    const std::string k = pos ? "initial_state.position" : "initial_state.velocity";
    throw ConfigError(where(pos ? pos : vel, file) + ": " + k + ": found a start " +
                      (pos ? "position" : "velocity") +
                      " with initial_state.at_reference = true, expected at_reference = false to use it");
  }
  if (!pos) sc.initial_state.segment<3>(kX) = r0.pos;
  if (!vel && sc.initial_at_reference) sc.initial_state.segment<3>(kVx) = r0.vel;
  if (!root.at_path("initial_state.attitude").node()) sc.initial_state[kPsi] = r0.psi;
}

}  // namespace

Experiment load_experiment(const std::filesystem::path& path, const std::vector<std::string>& overrides,
                           const std::vector<std::filesystem::path>& params_files) {
  namespace rr = registry_reader;
  const std::string file = path.string();
  Layers layers;
  toml::table root = merged_document(path, overrides, params_files, layers);

  Experiment ex;
  ex.path = path;
  Scenario& sc = ex.scenario;
  sc.name = path.stem().string();
  for (const auto& k : experiment_keys())
    if (const toml::node* n = root.at_path(k.name).node()) rr::read_key(*n, k, sc, file);
  rr::check_name(root.at_path("experiment.name").node(), sc.name, file);
  rr::check_relations(sc, root, layers, file);

  nlohmann::json waypoints_json;
  WaypointRows rows;
  std::string csv_name;
  if (sc.trajectory_spec.type == TrajectoryType::kWaypoints)
    waypoints_json = read_waypoint_file(sc, root, path, rows, csv_name);
  rr::build_trajectory(sc, root, file, waypoints_json.is_null() ? nullptr : &rows, csv_name);
  place_start(sc, root, file);

  // Disturbances: the paper's eq. (43)-(47) unless terms are given.
  Section d(root["disturbances"].as_table(), "disturbances", file);
  sc.disturbances = rr::load_disturbances(d, sc.plant, static_cast<double>(sc.steps()) * sc.control_period_s);

  std::string err;
  if (!sc.IsValid(&err)) throw ConfigError(file + ": " + err);

  ex.name = sc.name;
  ex.description = sc.description;
  ex.resolved = scenario_to_json(sc);
  if (!waypoints_json.is_null()) ex.resolved["trajectory"]["waypoints"].update(waypoints_json);
  ex.config_sha256 = config_hash(ex.resolved);
  auto doc = std::make_shared<ExperimentDocument>();
  doc->root = std::move(root);
  ex.document = std::move(doc);
  return ex;
}

std::string config_hash(const nlohmann::json& resolved) {
  // Contents, not spellings: a file named in the configuration enters by its SHA-256 only.
  nlohmann::json j = resolved;
  j["trajectory"]["waypoints"].erase("file");
  if (j["attitude"]["fel"]["initial_weights"].is_object())
    j["attitude"]["fel"]["initial_weights"].erase("file");
  return sha256_hex(j.dump());
}

nlohmann::json scenario_to_json(const Scenario& s) {
  using nlohmann::json;
  json j = json::object();
  Scenario& m = const_cast<Scenario&>(s);
  for (const auto& k : experiment_keys()) {
    json v;
    switch (k.type) {
      case KeyType::kNumber: v = *k.numbers(m); break;
      case KeyType::kNumberOrInf: {
        const double x = *k.numbers(m);
        v = std::isinf(x) ? json(x > 0 ? "inf" : "-inf") : json(x);
        break;
      }
      case KeyType::kVector3:
      case KeyType::kVector4:
        v = json::array();
        for (int i = 0; i < k.size(); ++i) v.push_back(k.numbers(m)[i]);
        break;
      case KeyType::kInteger: v = k.get_int(s); break;
      case KeyType::kBoolean: v = *k.flag(m); break;
      case KeyType::kString: v = k.get_text(s); break;
      case KeyType::kTableArray: continue;
    }
    j[json::json_pointer("/" + std::regex_replace(k.name, std::regex("\\."), "/"))] = v;
  }
  json terms = json::array();
  // The terms as they act (angular_unit applied), in SI.
  for (const auto& d : acting_disturbances(s.disturbances, s.plant, s.disturbance_angular_unit)) {
    static constexpr const char* ch[] = {"z", "phi", "theta", "psi"};
    static constexpr const char* sh[] = {"constant", "sin_cos", "sine"};
    auto t_or = [](double v) { return std::isfinite(v) ? json(v) : json(v > 0 ? "inf" : "-inf"); };
    terms.push_back({{"channel", ch[static_cast<int>(d.channel)]},
                     {"shape", sh[static_cast<int>(d.shape)]},
                     {"amplitude", d.amplitude},
                     {"unit", d.channel == DisturbanceChannel::kZ ? "m/s^2" : "N m"},
                     {"omega1", d.omega1},
                     {"omega2", d.omega2},
                     {"phase", d.phase},
                     {"t_start", t_or(d.t_start)},
                     {"t_end", t_or(d.t_end)}});
  }
  j["disturbances"]["terms"] = terms;
  j["attitude"]["fel"]["initial_weights"] = s.controller.fel_initial_weights ? "file" : "random";
  return j;
}

}  // namespace quadtune
