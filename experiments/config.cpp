#include "experiments/config.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <iomanip>
#include <set>
#include <span>
#include <regex>
#include <sstream>

#include <libfccp/csv.h>
#include <openssl/evp.h>
#include <toml++/toml.h>

#include "sim/keys.h"

namespace quadtune {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string fmt(double v) {
  std::ostringstream o;
  o << std::setprecision(17) << v;
  return o.str();
}

std::string where(const toml::node* n, const std::string& file) {
  if (n && n->source().path && n->source().begin.line > 0)
    return *n->source().path + ":" + std::to_string(n->source().begin.line);
  return file;
}

std::string describe(const toml::node& n) {
  if (auto s = n.as_string()) return "string \"" + s->get() + "\"";
  if (auto i = n.as_integer()) return "integer " + std::to_string(i->get());
  if (auto f = n.as_floating_point()) return "float " + fmt(f->get());
  if (auto b = n.as_boolean()) return std::string("boolean ") + (b->get() ? "true" : "false");
  if (n.is_array()) return "an array";
  if (n.is_table()) return "a table";
  return "a date/time";
}

// A range rule: `ok(v)` and the text shown when it fails ("> 0 (kg)").
struct Rule {
  std::function<bool(double)> ok;
  std::string allowed;
};
Rule positive(const std::string& unit) { return {[](double v) { return v > 0.0; }, "a finite number > 0 " + unit}; }
Rule non_negative(const std::string& unit) { return {[](double v) { return v >= 0.0; }, "a finite number >= 0 " + unit}; }
Rule any(const std::string& unit) { return {[](double) { return true; }, "a finite number " + unit}; }

// One TOML table being read: remembers which keys were read so the rest can be reported as unknown.
class Section {
 public:
  Section(const toml::table* t, std::string prefix, std::string file) : t_(t), prefix_(std::move(prefix)), file_(std::move(file)) {}

  bool has(const std::string& key) const { return t_ && t_->contains(key); }

  [[noreturn]] void fail(const toml::node* n, const std::string& key, const std::string& msg) const {
    throw ConfigError(where(n ? n : t_, file_) + ": " + full(key) + ": " + msg);
  }

  double number(const std::string& key, double def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    return check_number(*n, key, rule);
  }

  // An optional number that may also be the string "inf" (no bound).
  double number_or_inf(const std::string& key, double def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    if (auto s = n->as_string(); s && s->get() == "inf") return kInf;
    return check_number(*n, key, rule);
  }

  long integer(const std::string& key, long def, long lo, long hi) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto i = n->as_integer();
    if (!i) fail(n, key, "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], found " + describe(*n));
    if (i->get() < lo || i->get() > hi)
      fail(n, key, "expected an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "], found " + std::to_string(i->get()));
    return static_cast<long>(i->get());
  }

  bool boolean(const std::string& key, bool def) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto b = n->as_boolean();
    if (!b) fail(n, key, "expected true or false, found " + describe(*n));
    return b->get();
  }

  std::string text(const std::string& key, const std::string& def, const std::vector<std::string>& allowed = {}) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto s = n->as_string();
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "\"" : ", \"") + a + "\"";
    if (!s) fail(n, key, "expected a string" + (allowed.empty() ? std::string() : " (one of " + list + ")") + ", found " + describe(*n));
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), s->get()) == allowed.end())
      fail(n, key, "found \"" + s->get() + "\", allowed: " + list);
    return s->get();
  }

  std::array<double, 3> triple(const std::string& key, const std::array<double, 3>& def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto a = n->as_array();
    if (!a || a->size() != 3) fail(n, key, "expected an array of 3 numbers, found " + (a ? "an array of " + std::to_string(a->size()) : describe(*n)));
    std::array<double, 3> v;
    for (int i = 0; i < 3; ++i) v[i] = check_number(*a->get(i), key + "[" + std::to_string(i) + "]", rule);
    return v;
  }

  std::vector<double> numbers(const std::string& key, const std::vector<double>& def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto a = n->as_array();
    if (!a || a->empty()) fail(n, key, "found " + (a ? std::string("an empty array") : describe(*n)) + ", expected a non-empty array of " + rule.allowed);
    std::vector<double> v;
    for (std::size_t i = 0; i < a->size(); ++i) v.push_back(check_number(*a->get(i), key + "[" + std::to_string(i) + "]", rule));
    return v;
  }

  // A string or an array of strings.
  std::vector<std::string> texts(const std::string& key, const std::vector<std::string>& def) {
    const toml::node* n = get(key);
    if (!n) return def;
    if (auto s = n->as_string()) return {s->get()};
    auto a = n->as_array();
    if (!a) fail(n, key, "found " + describe(*n) + ", expected a string or an array of strings");
    std::vector<std::string> v;
    for (std::size_t i = 0; i < a->size(); ++i) {
      auto s = a->get(i)->as_string();
      if (!s) fail(a->get(i), key + "[" + std::to_string(i) + "]", "found " + describe(*a->get(i)) + ", expected a string");
      v.push_back(s->get());
    }
    return v;
  }

  const toml::node* node(const std::string& key) const { return t_ ? t_->get(key) : nullptr; }
  std::string where_is(const std::string& key) const { return where(node(key) ? node(key) : t_, file_); }

  Eigen::Vector3d vec3(const std::string& key, const Eigen::Vector3d& def, const std::string& unit) {
    const auto v = triple(key, {def.x(), def.y(), def.z()}, any(unit));
    return {v[0], v[1], v[2]};
  }

  Section sub(const std::string& key) {
    const toml::node* n = get(key);
    if (n && !n->is_table()) fail(n, key, "expected a table, found " + describe(*n));
    return Section(n ? n->as_table() : nullptr, full(key), file_);
  }

  const toml::array* array(const std::string& key) {
    const toml::node* n = get(key);
    if (n && !n->is_array()) fail(n, key, "expected an array of tables, found " + describe(*n));
    return n ? n->as_array() : nullptr;
  }

  // Every key of the table must have been read.
  void finish() const {
    if (!t_) return;
    for (const auto& [k, v] : *t_) {
      const std::string key(k.str());
      if (!used_.count(key)) {
        std::string list;
        for (const auto& u : used_) list += (list.empty() ? "" : ", ") + u;
        fail(&v, key, "unknown key; allowed here: " + list);
      }
    }
  }

  std::string full(const std::string& key) const { return prefix_.empty() ? key : prefix_ + "." + key; }
  const std::string& file() const { return file_; }
  // The file a key was written in ("--set" for an override; "" if absent or unknown).
  std::string origin(const std::string& key) const {
    const toml::node* n = t_ ? t_->get(key) : nullptr;
    return n && n->source().path ? *n->source().path : std::string();
  }

 private:
  const toml::node* get(const std::string& key) {
    used_.insert(key);
    return t_ ? t_->get(key) : nullptr;
  }
  double check_number(const toml::node& n, const std::string& key, const Rule& rule) const {
    double v;
    if (auto i = n.as_integer()) v = static_cast<double>(i->get());
    else if (auto f = n.as_floating_point()) v = f->get();
    else fail(&n, key, "expected " + rule.allowed + ", found " + describe(n));
    if (!std::isfinite(v) || !rule.ok(v)) fail(&n, key, "expected " + rule.allowed + ", found " + fmt(v));
    return v;
  }

  const toml::table* t_;
  std::string prefix_;
  std::string file_;
  std::set<std::string> used_;
};

// Overlay b onto a: tables merge key by key, anything else replaces. Nodes are moved, not copied,
// because toml++ keeps a node's source position (file and line, for error messages) only on move.
void merge(toml::table& a, toml::table&& b) {
  for (auto&& [k, v] : b) {
    toml::node* existing = a.get(k);
    if (existing && existing->is_table() && v.is_table()) {
      merge(*existing->as_table(), std::move(*v.as_table()));
    } else {
      v.visit([&](auto&& val) { a.insert_or_assign(k, std::move(val)); });
    }
  }
}

toml::table parse_override(const std::string& o) {
  const auto eq = o.find('=');
  if (eq == std::string::npos || eq == 0) throw ConfigError("--set " + o + ": expected key=value, e.g. --set plant.mass=0.44");
  const std::string key = o.substr(0, eq), value = o.substr(eq + 1);
  if (o.find_first_of("\r\n") != std::string::npos) throw ConfigError("--set " + o + ": a key=value may not contain a line break");
  try {
    return toml::parse(key + " = " + value, std::string_view("--set"));
  } catch (const toml::parse_error&) {
  }
  // Not a TOML value: take it as a string (e.g. --set experiment.controller=fel).
  std::ostringstream quoted;
  quoted << key << " = " << toml::value<std::string>(value);
  try {
    return toml::parse(quoted.str(), std::string_view("--set"));
  } catch (const toml::parse_error& e) {
    throw ConfigError("--set " + o + ": " + std::string(e.description()));
  }
}

// disturbances.terms (disturbance_term_keys() documents them); disturbances.enabled is a registry key.
std::vector<DisturbanceTerm> load_disturbances(Section& d, const PlantParams& plant) {
  const toml::array* terms = d.array("terms");
  if (!terms) return paper_disturbances(plant);
  std::vector<DisturbanceTerm> out;
  for (std::size_t i = 0; i < terms->size(); ++i) {
    const toml::node* n = terms->get(i);
    const std::string prefix = d.full("terms") + "[" + std::to_string(i) + "]";
    if (!n->is_table()) d.fail(n, "terms", "entry " + std::to_string(i) + " is not a table");
    Section s(n->as_table(), prefix, d.file());
    DisturbanceTerm t;
    const std::string ch = s.text("channel", "", {"z", "phi", "theta", "psi"});
    if (ch.empty()) s.fail(n, "channel", "required (\"z\", \"phi\", \"theta\" or \"psi\")");
    t.channel = ch == "z" ? DisturbanceChannel::kZ : ch == "phi" ? DisturbanceChannel::kPhi
              : ch == "theta" ? DisturbanceChannel::kTheta : DisturbanceChannel::kPsi;
    const std::string shape = s.text("shape", "constant", {"constant", "sin_cos", "sine"});
    t.shape = shape == "constant" ? DisturbanceShape::kConstant : shape == "sin_cos" ? DisturbanceShape::kSinCos : DisturbanceShape::kSine;
    const bool is_z = t.channel == DisturbanceChannel::kZ;
    const std::string unit = is_z ? s.text("unit", "m/s^2", {"m/s^2", "g"}) : s.text("unit", "N m", {"N m", "rad/s^2"});
    double amp = s.number("amplitude", 0.0, any("(in `unit`)"));
    if (unit == "g") amp *= plant.g;
    if (unit == "rad/s^2") {
      const double I = t.channel == DisturbanceChannel::kPhi ? plant.Ix : t.channel == DisturbanceChannel::kTheta ? plant.Iy : plant.Iz;
      amp *= I;  // an angular acceleration becomes the torque that produces it
    }
    t.amplitude = amp;
    for (const char* k : {"omega1", "omega2", "phase"}) {
      const bool used = (t.shape == DisturbanceShape::kSinCos && std::string(k) != "phase") ||
                        (t.shape == DisturbanceShape::kSine && std::string(k) != "omega2");
      if (s.has(k) && !used) s.fail(n->as_table()->get(k), k, "has no meaning for shape \"" + shape + "\"");
    }
    t.omega1 = s.number("omega1", 0.0, any("(rad/s)"));
    t.omega2 = s.number("omega2", 0.0, any("(rad/s)"));
    t.phase = s.number("phase", 0.0, any("(rad)"));
    t.t_start = s.number_or_inf("t_start", -kInf, any("(s), or omit for no start"));
    t.t_end = s.number_or_inf("t_end", kInf, any("(s), or \"inf\""));
    if (!(t.t_start < t.t_end)) s.fail(n, "t_end", "must be > t_start (" + fmt(t.t_start) + "), found " + fmt(t.t_end));
    s.text("source", "");  // free text: where the term comes from
    s.finish();
    out.push_back(t);
  }
  return out;
}

constexpr const char* kAxisNames[3] = {"phi", "theta", "psi"};

}  // namespace

std::vector<Waypoint> read_waypoints_csv(const std::filesystem::path& file) {
  std::vector<Waypoint> out;
  try {
    io::CSVReader<5, io::trim_chars<' ', '\t'>, io::no_quote_escape<','>, io::throw_on_overflow, io::no_comment> in(file.string());
    in.read_header(io::ignore_extra_column, "t", "x", "y", "z", "psi");
    Waypoint w;
    double x, y, z;
    while (in.read_row(w.t, x, y, z, w.psi)) {
      w.pos = {x, y, z};
      if (!std::isfinite(w.t) || !w.pos.allFinite() || !std::isfinite(w.psi))
        throw ConfigError(file.string() + ":" + std::to_string(in.get_file_line()) + ": non-finite value");
      if (!out.empty() && !(w.t > out.back().t))
        throw ConfigError(file.string() + ":" + std::to_string(in.get_file_line()) + ": t = " + fmt(w.t) +
                          " does not increase (previous t = " + fmt(out.back().t) + ")");
      out.push_back(w);
    }
  } catch (const io::error::base& e) {
    throw ConfigError(std::string("waypoint file: ") + e.what() + " (expected a header t,x,y,z,psi and numeric rows)");
  }
  if (out.size() < 2) throw ConfigError(file.string() + ": needs at least 2 waypoints, found " + std::to_string(out.size()));
  return out;
}

namespace {
// Parses one experiment file; a top-level `extends = "other.toml"` (relative to this file) loads
// that file first and lays this one over it (tables merge key by key, other values replace).
toml::table parse_experiment_file(const std::filesystem::path& path, int depth) {
  const std::string file = path.string();
  if (depth > 8) throw ConfigError(file + ": extends: more than 8 levels (a cycle?)");
  const std::string text = read_text_file(path, "the experiment file");
  toml::table t;
  try {
    t = toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    throw ConfigError(file + ":" + std::to_string(e.source().begin.line) + ": " + std::string(e.description()));
  }
  const toml::node* ext = t.get("extends");
  if (!ext) return t;
  if (!ext->is_string()) throw ConfigError(where(ext, file) + ": extends: expected a file name (string), found " + describe(*ext));
  std::filesystem::path base = ext->as_string()->get();
  if (base.is_relative()) base = path.parent_path() / base;
  toml::table merged = parse_experiment_file(base, depth + 1);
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

// One key's TOML value into the scenario, checked against its declaration (sim/keys.h).
void read_key(const toml::node& n, const KeySpec& k, Scenario& sc, const std::string& file) {
  auto fail = [&](const std::string& found) -> void {
    throw ConfigError(where(&n, file) + ": " + k.name + ": found " + found + ", expected " + k.allowed());
  };
  auto number = [&](const toml::node& v, bool inf_ok) {
    double x;
    if (inf_ok)
      if (auto s = v.as_string(); s && s->get() == "inf") return kInf;
    if (auto i = v.as_integer()) x = static_cast<double>(i->get());
    else if (auto f = v.as_floating_point()) x = f->get();
    else { fail(describe(v)); return 0.0; }
    if (!k.range.contains(x)) fail(fmt(x));
    return x;
  };
  switch (k.type) {
    case KeyType::kNumber: *k.numbers(sc) = number(n, false); return;
    case KeyType::kNumberOrInf: *k.numbers(sc) = number(n, true); return;
    case KeyType::kVector3: {
      auto a = n.as_array();
      if (!a || a->size() != 3) fail(a ? "an array of " + std::to_string(a->size()) : describe(n));
      double* out = k.numbers(sc);
      for (int i = 0; i < 3; ++i) {
        const toml::node& e = *a->get(i);
        double x;
        if (auto iv = e.as_integer()) x = static_cast<double>(iv->get());
        else if (auto f = e.as_floating_point()) x = f->get();
        else throw ConfigError(where(&n, file) + ": " + k.name + "[" + std::to_string(i) + "]: found " + describe(e) + ", expected " + k.allowed());
        if (!k.range.contains(x))
          throw ConfigError(where(&n, file) + ": " + k.name + "[" + std::to_string(i) + "]: found " + fmt(x) + ", expected " + k.allowed());
        out[i] = x;
      }
      return;
    }
    case KeyType::kInteger: {
      auto i = n.as_integer();
      if (!i) fail(describe(n));
      if (i->get() < k.int_lo || i->get() > k.int_hi) fail(std::to_string(i->get()));
      k.set_int(sc, i->get());
      return;
    }
    case KeyType::kBoolean: {
      auto b = n.as_boolean();
      if (!b) fail(describe(n));
      *k.flag(sc) = b->get();
      return;
    }
    case KeyType::kString: {
      auto s = n.as_string();
      if (!s) fail(describe(n));
      if (!k.choices.empty() && std::find(k.choices.begin(), k.choices.end(), s->get()) == k.choices.end())
        fail("\"" + s->get() + "\"");
      k.set_text(sc, s->get());
      return;
    }
    case KeyType::kTableArray: return;  // read by its own reader
  }
}

// True when `path` is a table of the key space (a proper prefix of some key).
bool is_key_table(const std::string& path) {
  for (const auto& k : experiment_keys())
    if (k.name.size() > path.size() && k.name.compare(0, path.size(), path) == 0 && k.name[path.size()] == '.') return true;
  return false;
}

// What may stand in table `path`: the next component of every key under it.
std::string allowed_under(const std::string& path) {
  std::set<std::string> next;
  const std::string pre = path.empty() ? "" : path + ".";
  for (const auto& k : experiment_keys()) {
    if (k.name.compare(0, pre.size(), pre) != 0) continue;
    next.insert(k.name.substr(pre.size(), k.name.find('.', pre.size()) - pre.size()));
  }
  if (path.empty()) next.insert(kNonScenarioTables.begin(), kNonScenarioTables.end());
  std::string list;
  for (const auto& n : next) list += (list.empty() ? "" : ", ") + n;
  return list;
}

// Every key written must be declared: reports the first that is not, with its file and line.
void check_known_keys(const toml::table& t, const std::string& path, const std::string& file) {
  for (const auto& [key, node] : t) {
    const std::string full = path.empty() ? std::string(key.str()) : path + "." + std::string(key.str());
    if (path.empty() && std::find(kNonScenarioTables.begin(), kNonScenarioTables.end(), key.str()) != kNonScenarioTables.end()) continue;
    if (find_key(full)) continue;
    if (is_key_table(full)) {
      if (!node.is_table()) throw ConfigError(where(&node, file) + ": " + full + ": found " + describe(node) + ", expected a table");
      check_known_keys(*node.as_table(), full, file);
      continue;
    }
    throw ConfigError(where(&node, file) + ": " + full + ": unknown key; allowed here: " + allowed_under(path));
  }
}

// A name becomes a folder under results/: no separators, no "..", nothing hidden.
void check_name(const toml::node* n, const std::string& name, const std::string& file) {
  const bool ok = !name.empty() && name.size() <= 100 && name.find("..") == std::string::npos && name.front() != '.' &&
                  name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.") == std::string::npos;
  if (!ok)
    throw ConfigError(where(n, file) + ": experiment.name: found \"" + name +
                      "\", expected 1-100 letters, digits, '-', '_' or '.', not starting with '.' and without \"..\" (it names a folder)");
}

}  // namespace

namespace {

constexpr const char* kMetricList = "RMSE, MAE, IAE, ISE, ITAE, ITSE, IAC";

int index_of(std::span<const std::string_view> names, const std::string& v) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == v) return static_cast<int>(i);
  return -1;
}

// [tune]: the parameters, objective, scenario sets and search of `quadtune tune` (README).
TuneSettings read_tune_section(const toml::node* node, const std::filesystem::path& path) {
  TuneSettings t;
  const std::string file = path.string();
  if (!node) return t;
  if (!node->is_table()) throw ConfigError(where(node, file) + ": tune: found " + describe(*node) + ", expected a table");
  Section s(node->as_table(), "tune", file);
  t.spaces = s.texts("space", t.spaces);
  t.algorithm = s.text("algorithm", t.algorithm);
  t.local_algorithm = s.text("local_algorithm", t.local_algorithm);
  t.budget = s.integer("budget", t.budget, 1, 100000000);
  t.max_time_s = s.number("max_time", t.max_time_s, non_negative("(s; 0 = no limit)"));
  t.seed = static_cast<std::uint64_t>(s.integer("seed", static_cast<long>(t.seed), 0, std::numeric_limits<long>::max()));
  t.train_seed_first = s.integer("train_seed_first", t.train_seed_first, 0, std::numeric_limits<long>::max() / 2);
  t.train_seed_count = s.integer("train_seed_count", t.train_seed_count, 1, 1000000);
  t.validation_seed_first = s.integer("validation_seed_first", t.validation_seed_first, 0, std::numeric_limits<long>::max() / 2);
  t.validation_seed_count = s.integer("validation_seed_count", t.validation_seed_count, 1, 1000000);
  t.mass_factors = s.numbers("mass_factors", t.mass_factors, positive("(true mass / nominal)"));
  t.experiments = s.texts("experiments", t.experiments);
  for (auto& e : t.experiments)
    if (std::filesystem::path(e).is_relative()) e = (path.parent_path() / e).string();
  const std::string agg = s.text("aggregate", "mean", {"mean", "mean+std", "cvar", "max"});
  t.objective.aggregation = *aggregation_from_string(agg);
  t.objective.std_weight = s.number("std_weight", t.objective.std_weight, non_negative(""));
  t.objective.cvar_level = s.number("cvar_level", t.objective.cvar_level,
                                    {[](double v) { return v >= 0.0 && v < 1.0; }, "a number in [0, 1)"});
  if (const toml::array* terms = s.array("terms")) {
    t.objective.terms.clear();
    for (std::size_t i = 0; i < terms->size(); ++i) {
      const toml::node* n = terms->get(i);
      if (!n->is_table()) s.fail(n, "terms", "entry " + std::to_string(i) + " is not a table");
      Section e(n->as_table(), "tune.terms[" + std::to_string(i) + "]", file);
      std::vector<std::string> ch(kChannelNames.begin(), kChannelNames.end()), me(kMetricNames.begin(), kMetricNames.end());
      MetricTerm term;
      term.channel = index_of(kChannelNames, e.text("channel", "", ch));
      term.metric = index_of(kMetricNames, e.text("metric", "", me));
      if (term.channel < 0) e.fail(n, "channel", "required: one of x, y, z, phi, theta, psi");
      if (term.metric < 0) e.fail(n, "metric", std::string("required: one of ") + kMetricList);
      term.weight = e.number("weight", 1.0, non_negative(""));
      e.finish();
      t.objective.terms.push_back(term);
    }
  }
  if (const toml::array* params = s.array("param")) {
    for (std::size_t i = 0; i < params->size(); ++i) {
      const toml::node* n = params->get(i);
      if (!n->is_table()) s.fail(n, "param", "entry " + std::to_string(i) + " is not a table");
      Section e(n->as_table(), "tune.param[" + std::to_string(i) + "]", file);
      ParamSetting p;
      p.origin = where(n, file);
      p.key = e.text("key", "");
      if (p.key.empty()) e.fail(n, "key", "required: an experiment key, e.g. \"attitude.pid.phi.kp\"");
      if (e.has("lo")) p.lo = e.number("lo", 0.0, any(""));
      if (e.has("hi")) p.hi = e.number("hi", 0.0, any(""));
      if (e.has("start")) p.start = e.number("start", 0.0, any(""));
      if (e.has("log")) p.log = e.boolean("log", false);
      e.finish();
      t.params.push_back(p);
    }
  }
  s.finish();
  std::string err;
  if (!t.IsValid(&err)) throw ConfigError(where(node, file) + ": tune." + err);
  return t;
}

// [verify]: the campaign of `quadtune verify` (README).
CampaignSettings read_verify_section(const toml::node* node, const std::filesystem::path& path) {
  CampaignSettings c;
  const std::string file = path.string();
  if (!node) return c;
  if (!node->is_table()) throw ConfigError(where(node, file) + ": verify: found " + describe(*node) + ", expected a table");
  Section s(node->as_table(), "verify", file);
  if (s.has("controllers")) {
    c.controllers.clear();
    for (const auto& name : s.texts("controllers", {})) {
      const auto k = controller_kind_from_string(name);
      if (!k) s.fail(s.node("controllers"), "controllers", "found \"" + name + "\", expected pid, fuzzy_pid or fel");
      c.controllers.push_back(*k);
    }
  }
  c.runs = s.integer("runs", c.runs, 1, 100000000);
  c.seed = static_cast<std::uint64_t>(s.integer("seed", static_cast<long>(c.seed), 0, std::numeric_limits<long>::max()));
  c.batch = s.integer("batch", c.batch, 1, 1000000);
  const std::string mass = s.text("mass", "list", {"list", "uniform", "normal"});
  c.mass.kind = mass == "list" ? MassDistribution::Kind::kList : mass == "uniform" ? MassDistribution::Kind::kUniform : MassDistribution::Kind::kNormal;
  c.mass.list = s.numbers("mass_factors", c.mass.list, positive("(true mass / nominal)"));
  c.mass.lo = s.number("mass_lo", c.mass.lo, positive(""));
  c.mass.hi = s.number("mass_hi", c.mass.hi, positive(""));
  c.mass.mean = s.number("mass_mean", c.mass.mean, positive(""));
  c.mass.std = s.number("mass_std", c.mass.std, non_negative(""));
  if (s.has("weight_change_time")) {
    const auto w = s.numbers("weight_change_time", {}, any("(s)"));
    if (w.size() != 2) s.fail(s.node("weight_change_time"), "weight_change_time", "expected [lo, hi] (s): a uniform draw");
    c.weight_change_time = {true, w[0], w[1]};
  }
  c.noise = s.boolean("noise", c.noise);
  c.noise_scale = s.number("noise_scale", c.noise_scale, non_negative(""));
  c.disturbances = s.boolean("disturbances", c.disturbances);
  c.confidence = s.number("confidence", c.confidence, {[](double v) { return v > 0.0 && v < 1.0; }, "a number in (0, 1)"});
  const std::string ci = s.text("ci", "both", {"t", "bca", "both"});
  c.ci = ci == "t" ? CiMethod::kT : ci == "bca" ? CiMethod::kBca : CiMethod::kBoth;
  c.bootstrap_resamples = static_cast<int>(s.integer("bootstrap_resamples", c.bootstrap_resamples, 100, 1000000));
  s.finish();
  std::string err;
  if (!c.IsValid(&err)) throw ConfigError(where(node, file) + ": verify." + err);
  return c;
}

}  // namespace

Experiment load_experiment(const std::filesystem::path& path, const std::vector<std::string>& overrides,
                           const std::vector<std::filesystem::path>& params_files) {
  const std::string file = path.string();
  toml::table root = parse_experiment_file(path, 0);
  // Override files, then --set, laid over the experiment like `extends` (the later wins).
  for (const auto& pf : params_files) {
    toml::table over = parse_experiment_file(pf, 0);
    for (const char* t : kNonScenarioTables)
      if (over.contains(t)) throw ConfigError(where(over.get(t), pf.string()) + ": " + t + ": an override file (--params) holds experiment keys only");
    merge(root, std::move(over));
  }
  for (const auto& o : overrides) merge(root, parse_override(o));
  check_known_keys(root, "", file);

  Experiment ex;
  ex.path = path;
  Scenario& sc = ex.scenario;
  sc.name = path.stem().string();
  for (const auto& k : experiment_keys())
    if (const toml::node* n = root.at_path(k.name).node()) read_key(*n, k, sc, file);
  check_name(root.at_path("experiment.name").node(), sc.name, file);

  // The trajectory: a waypoint file is relative to the file that names it, and is read here.
  nlohmann::json waypoints_json;
  if (sc.trajectory_spec.type == TrajectoryType::kWaypoints) {
    const toml::node* fn = root.at_path("trajectory.waypoints.file").node();
    if (!fn) throw ConfigError(file + ": trajectory.waypoints.file: required when trajectory.type = \"waypoints\"");
    const std::string origin = fn->source().path ? *fn->source().path : std::string();
    std::filesystem::path csv = sc.trajectory_spec.waypoints.file;
    if (csv.is_relative()) csv = (origin.empty() || origin == "--set" ? path : std::filesystem::path(origin)).parent_path() / csv;
    sc.trajectory_spec.waypoints.points = read_waypoints_csv(csv);
    waypoints_json = {{"count", sc.trajectory_spec.waypoints.points.size()},
                      {"sha256", sha256_hex(read_text_file(csv, "the waypoint file"))}};
  }
  try {
    sc.trajectory = make_trajectory(sc.trajectory_spec);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(file + ": trajectory: " + e.what());
  }

  // The start: on the reference unless at_reference = false.
  const bool has_pos = root.at_path("initial_state.position").node(), has_vel = root.at_path("initial_state.velocity").node();
  const ReferencePoint r0 = sc.trajectory->at(0.0);
  if (sc.initial_at_reference && (has_pos || has_vel))
    throw ConfigError(where(root.at_path(has_pos ? "initial_state.position" : "initial_state.velocity").node(), file) +
                      ": initial_state.at_reference: position/velocity given while at_reference = true; set at_reference = false to use them");
  if (!has_pos) sc.initial_state.segment<3>(kX) = r0.pos;
  if (!has_vel && sc.initial_at_reference) sc.initial_state.segment<3>(kVx) = r0.vel;
  if (!root.at_path("initial_state.attitude").node()) sc.initial_state[kPsi] = r0.psi;

  // Disturbances: the paper's eq. (43)-(47) unless terms are given.
  Section d(root["disturbances"].as_table(), "disturbances", file);
  sc.disturbances = load_disturbances(d, sc.plant);

  std::string err;
  if (!sc.IsValid(&err)) throw ConfigError(file + ": " + err);

  ex.name = sc.name;
  ex.description = sc.description;
  ex.resolved = scenario_to_json(sc);
  if (!waypoints_json.is_null()) ex.resolved["trajectory"]["waypoints"].update(waypoints_json);
  ex.config_sha256 = config_hash(ex.resolved);
  ex.tune = read_tune_section(root.at_path("tune").node(), path);
  ex.verify = read_verify_section(root.at_path("verify").node(), path);
  return ex;
}

std::string config_hash(const nlohmann::json& resolved) {
  // Contents, not spellings: a file named in the configuration enters by its SHA-256 only.
  nlohmann::json j = resolved;
  j["trajectory"]["waypoints"].erase("file");
  if (j["attitude"]["fel"]["initial_weights"].is_object()) j["attitude"]["fel"]["initial_weights"].erase("file");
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
      case KeyType::kNumberOrInf: v = std::isinf(*k.numbers(m)) ? json("inf") : json(*k.numbers(m)); break;
      case KeyType::kVector3: v = json::array({k.numbers(m)[0], k.numbers(m)[1], k.numbers(m)[2]}); break;
      case KeyType::kInteger: v = k.get_int(s); break;
      case KeyType::kBoolean: v = *k.flag(m); break;
      case KeyType::kString: v = k.get_text(s); break;
      case KeyType::kTableArray: continue;
    }
    j[json::json_pointer("/" + std::regex_replace(k.name, std::regex("\\."), "/"))] = v;
  }
  json terms = json::array();
  for (const auto& d : s.disturbances) {
    static constexpr const char* ch[] = {"z", "phi", "theta", "psi"};
    static constexpr const char* sh[] = {"constant", "sin_cos", "sine"};
    auto t_or = [](double v) { return std::isfinite(v) ? json(v) : json(v > 0 ? "inf" : "-inf"); };
    terms.push_back({{"channel", ch[static_cast<int>(d.channel)]}, {"shape", sh[static_cast<int>(d.shape)]},
                     {"amplitude", d.amplitude}, {"unit", d.channel == DisturbanceChannel::kZ ? "m/s^2" : "N m"},
                     {"omega1", d.omega1}, {"omega2", d.omega2}, {"phase", d.phase},
                     {"t_start", t_or(d.t_start)}, {"t_end", t_or(d.t_end)}});
  }
  j["disturbances"]["terms"] = terms;
  j["attitude"]["fel"]["initial_weights"] = s.controller.fel_initial_weights ? "file" : "random";
  return j;
}

nlohmann::json fel_weights_to_json(const std::array<FelWeights, 3>& w) {
  nlohmann::json j;
  for (int a = 0; a < 3; ++a)
    j[kAxisNames[a]] = {{"hidden", w[a].hidden}, {"w1", w[a].w1}, {"b1", w[a].b1}, {"w2", w[a].w2}, {"b2", w[a].b2}};
  return j;
}

std::array<FelWeights, 3> fel_weights_from_json(const nlohmann::json& j, const std::string& source) {
  std::array<FelWeights, 3> w;
  for (int a = 0; a < 3; ++a) {
    const std::string ax = kAxisNames[a];
    try {
      const auto& n = j.at(ax);
      const auto hidden = n.at("hidden").get<std::int64_t>();
      if (hidden < 1 || hidden > 100000)
        throw ConfigError(source + ": " + ax + ".hidden must be in [1, 100000], got " + std::to_string(hidden));
      w[a].hidden = static_cast<int>(hidden);
      w[a].w1 = n.at("w1").get<std::vector<double>>();
      w[a].b1 = n.at("b1").get<std::vector<double>>();
      w[a].w2 = n.at("w2").get<std::vector<double>>();
      w[a].b2 = n.at("b2").get<double>();
    } catch (const nlohmann::json::exception& e) {
      throw ConfigError(source + ": " + ax + ": " + e.what() + " (expected {\"phi\": {\"hidden\", \"w1\", \"b1\", \"w2\", \"b2\"}, \"theta\": ..., \"psi\": ...})");
    }
    const auto H = static_cast<std::size_t>(w[a].hidden);
    if (w[a].hidden < 1 || w[a].w1.size() != 3 * H || w[a].b1.size() != H || w[a].w2.size() != H)
      throw ConfigError(source + ": " + ax + ": sizes do not match hidden = " + std::to_string(w[a].hidden) +
                        " (w1 needs 3*hidden, b1 and w2 hidden values)");
  }
  return w;
}

std::string read_text_file(const std::filesystem::path& p, const std::string& what) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw ConfigError(p.string() + ": cannot open " + what);
  std::stringstream buf;
  buf << in.rdbuf();
  return buf.str();
}

std::string sha256_hex(const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(data.data(), data.size(), md, &len, EVP_sha256(), nullptr);
  std::ostringstream o;
  for (unsigned int i = 0; i < len; ++i) o << std::hex << std::setw(2) << std::setfill('0') << static_cast<int>(md[i]);
  return o.str();
}

}  // namespace quadtune
