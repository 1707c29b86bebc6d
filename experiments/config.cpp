#include "experiments/config.h"

#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <iomanip>
#include <set>
#include <sstream>

#include <libfccp/csv.h>
#include <openssl/evp.h>
#include <toml++/toml.h>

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
Rule open_unit(const std::string& what) { return {[](double v) { return v >= 0.0 && v <= 1.0; }, "a number in [0, 1] " + what}; }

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

LegTiming timing_from(Section& s) {
  return s.text("timing", "linear", {"linear", "quintic"}) == "quintic" ? LegTiming::kQuintic : LegTiming::kLinear;
}

std::shared_ptr<const Trajectory> load_trajectory(Section& root, const std::filesystem::path& file, nlohmann::json& out) {
  Section t = root.sub("trajectory");
  const std::string type = t.text("type", "conical", {"conical", "square", "spiral", "hover", "step", "waypoints"});
  out = {{"type", type}};
  // Every type's table may be present (so --set trajectory.type=... can switch); all are checked.
  Section c = t.sub("conical");
  ConicalParams cp;
  cp.radius_rate = c.number("radius_rate", cp.radius_rate, any("(m/s)"));
  cp.omega = c.number("omega", cp.omega, any("(rad/s)"));
  cp.climb_rate = c.number("climb_rate", cp.climb_rate, any("(m/s)"));
  cp.z0 = c.number("z0", cp.z0, any("(m)"));
  cp.yaw_amplitude = c.number("yaw_amplitude", cp.yaw_amplitude, any("(rad)"));
  cp.yaw_omega = c.number("yaw_omega", cp.yaw_omega, any("(rad/s)"));
  c.finish();
  Section sp = t.sub("spiral");
  SpiralParams sps;
  sps.radius = sp.number("radius", sps.radius, positive("(m)"));
  sps.omega = sp.number("omega", sps.omega, any("(rad/s)"));
  sps.climb_rate = sp.number("climb_rate", sps.climb_rate, any("(m/s)"));
  sps.z0 = sp.number("z0", sps.z0, any("(m)"));
  sps.yaw_amplitude = sp.number("yaw_amplitude", sps.yaw_amplitude, any("(rad)"));
  sps.yaw_omega = sp.number("yaw_omega", sps.yaw_omega, any("(rad/s)"));
  sp.finish();
  Section sq = t.sub("square");
  SquareParams sqp;
  sqp.side = sq.number("side", sqp.side, positive("(m)"));
  sqp.altitude = sq.number("altitude", sqp.altitude, any("(m)"));
  sqp.leg_time = sq.number("leg_time", sqp.leg_time, positive("(s)"));
  sqp.x0 = sq.number("x0", sqp.x0, any("(m)"));
  sqp.y0 = sq.number("y0", sqp.y0, any("(m)"));
  sqp.yaw = sq.number("yaw", sqp.yaw, any("(rad)"));
  sqp.laps = static_cast<int>(sq.integer("laps", sqp.laps, 1, 100000));
  sqp.timing = timing_from(sq);
  sq.finish();
  Section hv = t.sub("hover");
  const Eigen::Vector3d hpos = hv.vec3("position", {0, 0, 2}, "(m)");
  const double hyaw = hv.number("yaw", 0.0, any("(rad)"));
  hv.finish();
  Section st = t.sub("step");
  const Eigen::Vector3d sfrom = st.vec3("from", {0, 0, 2}, "(m)");
  const Eigen::Vector3d sto = st.vec3("to", {1, 0, 2}, "(m)");
  const double syaw0 = st.number("yaw_from", 0.0, any("(rad)"));
  const double syaw1 = st.number("yaw_to", 0.0, any("(rad)"));
  const double stime = st.number("time", 1.0, any("(s)"));
  st.finish();
  Section wp = t.sub("waypoints");
  const bool has_file = wp.has("file");
  const std::string wfile_origin = wp.origin("file");
  const std::string wfile = wp.text("file", "");
  const LegTiming wtiming = timing_from(wp);
  wp.finish();
  t.finish();

  auto timing_name = [](LegTiming l) { return l == LegTiming::kQuintic ? "quintic" : "linear"; };
  if (type == "conical") {
    out["conical"] = {{"radius_rate", cp.radius_rate}, {"omega", cp.omega}, {"climb_rate", cp.climb_rate},
                      {"z0", cp.z0}, {"yaw_amplitude", cp.yaw_amplitude}, {"yaw_omega", cp.yaw_omega}};
    return std::make_shared<ConicalTrajectory>(cp);
  }
  if (type == "spiral") {
    out["spiral"] = {{"radius", sps.radius}, {"omega", sps.omega}, {"climb_rate", sps.climb_rate},
                     {"z0", sps.z0}, {"yaw_amplitude", sps.yaw_amplitude}, {"yaw_omega", sps.yaw_omega}};
    return std::make_shared<SpiralTrajectory>(sps);
  }
  if (type == "square") {
    out["square"] = {{"side", sqp.side}, {"altitude", sqp.altitude}, {"leg_time", sqp.leg_time}, {"x0", sqp.x0},
                     {"y0", sqp.y0}, {"yaw", sqp.yaw}, {"laps", sqp.laps}, {"timing", timing_name(sqp.timing)}};
    return std::make_shared<WaypointTrajectory>(square_waypoints(sqp), sqp.timing);
  }
  if (type == "hover") {
    out["hover"] = {{"position", {hpos.x(), hpos.y(), hpos.z()}}, {"yaw", hyaw}};
    return std::make_shared<HoverTrajectory>(hpos, hyaw);
  }
  if (type == "step") {
    out["step"] = {{"from", {sfrom.x(), sfrom.y(), sfrom.z()}}, {"to", {sto.x(), sto.y(), sto.z()}},
                   {"yaw_from", syaw0}, {"yaw_to", syaw1}, {"time", stime}};
    return std::make_shared<StepTrajectory>(sfrom, sto, syaw0, syaw1, stime);
  }
  // waypoints
  if (!has_file) throw ConfigError(file.string() + ": trajectory.waypoints.file: required when trajectory.type = \"waypoints\"");
  // A relative path is relative to the file that names it (an `extends` base or the experiment).
  std::filesystem::path csv = wfile;
  if (csv.is_relative()) csv = (wfile_origin.empty() || wfile_origin == "--set" ? file : std::filesystem::path(wfile_origin)).parent_path() / csv;
  auto points = read_waypoints_csv(csv);
  out["waypoints"] = {{"file", csv.string()}, {"timing", timing_name(wtiming)}, {"count", points.size()},
                      {"sha256", sha256_hex(read_text_file(csv, "the waypoint file"))}};
  try {
    return std::make_shared<WaypointTrajectory>(std::move(points), wtiming);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(csv.string() + ": " + e.what());
  }
}

std::vector<DisturbanceTerm> load_disturbances(Section& d, const PlantParams& plant, bool& enabled) {
  enabled = d.boolean("enabled", true);
  const toml::array* terms = d.array("terms");
  d.finish();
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

PidGains load_pid(Section s) {
  PidGains g;
  g.kp = s.number("kp", g.kp, non_negative("(N m/rad)"));
  g.ki = s.number("ki", g.ki, non_negative("(N m/(rad s))"));
  g.kd = s.number("kd", g.kd, non_negative("(N m s/rad)"));
  s.finish();
  return g;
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

Experiment load_experiment(const std::filesystem::path& path, const std::vector<std::string>& overrides) {
  const std::string file = path.string();
  toml::table root = parse_experiment_file(path, 0);
  for (const auto& o : overrides) merge(root, parse_override(o));  // parse_override returns a temporary

  Experiment ex;
  ex.path = path;
  Scenario& sc = ex.scenario;
  Section r(&root, "", file);

  Section e = r.sub("experiment");
  ex.name = e.text("name", path.stem().string());
  ex.description = e.text("description", "");
  sc.duration_s = e.number("duration", sc.duration_s, positive("(s)"));
  sc.control_period_s = e.number("control_period", sc.control_period_s, positive("(s)"));
  sc.integration_substeps = static_cast<int>(e.integer("integration_substeps", sc.integration_substeps, 1, 100000));
  sc.seed = static_cast<std::uint64_t>(e.integer("seed", 1, 0, std::numeric_limits<long>::max()));
  sc.controller.kind = *controller_kind_from_string(e.text("controller", "pid", {"pid", "fuzzy_pid", "fel"}));
  e.finish();

  Section p = r.sub("plant");
  sc.plant.mass = p.number("mass", sc.plant.mass, positive("(kg)"));
  sc.plant.Ix = p.number("Ix", sc.plant.Ix, positive("(kg m^2)"));
  sc.plant.Iy = p.number("Iy", sc.plant.Iy, positive("(kg m^2)"));
  sc.plant.Iz = p.number("Iz", sc.plant.Iz, positive("(kg m^2)"));
  sc.plant.g = p.number("g", sc.plant.g, positive("(m/s^2)"));
  p.finish();

  nlohmann::json traj_json;
  sc.trajectory = load_trajectory(r, path, traj_json);

  Section is = r.sub("initial_state");
  const bool at_ref = is.boolean("at_reference", true);
  const ReferencePoint r0 = sc.trajectory->at(0.0);
  Eigen::Vector3d pos = is.vec3("position", r0.pos, "(m)");
  Eigen::Vector3d vel = is.vec3("velocity", at_ref ? r0.vel : Eigen::Vector3d::Zero(), "(m/s)");
  Eigen::Vector3d att = is.vec3("attitude", {0.0, 0.0, r0.psi}, "(rad)");
  const Eigen::Vector3d rates = is.vec3("rates", Eigen::Vector3d::Zero(), "(rad/s)");
  if (at_ref && (is.has("position") || is.has("velocity")))
    is.fail(nullptr, "at_reference", "position/velocity given while at_reference = true; set at_reference = false to use them");
  if (!at_ref && !is.has("position")) pos = r0.pos;
  is.finish();
  sc.initial_state << pos, vel, att, rates;

  Section d = r.sub("disturbances");
  sc.disturbances = load_disturbances(d, sc.plant, sc.disturbances_enabled);

  Section n = r.sub("noise");
  sc.noise.enabled = n.boolean("enabled", sc.noise.enabled);
  sc.noise.position_std_m = n.number("position_std", sc.noise.position_std_m, non_negative("(m)"));
  sc.noise.attitude_std_rad = n.number("attitude_std", sc.noise.attitude_std_rad, non_negative("(rad)"));
  sc.noise.velocity_std_mps = n.number("velocity_std", sc.noise.velocity_std_mps, non_negative("(m/s)"));
  n.finish();

  Section w = r.sub("weight_change");
  sc.weight_change.enabled = w.boolean("enabled", sc.weight_change.enabled);
  sc.weight_change.time_s = w.number("time", sc.weight_change.time_s, any("(s)"));
  sc.weight_change.factor = w.number("factor", sc.weight_change.factor, positive("(true mass / nominal mass)"));
  w.finish();

  Section l = r.sub("limits");
  sc.limits.thrust_min_N = l.number("thrust_min", sc.limits.thrust_min_N, non_negative("(N)"));
  sc.limits.thrust_max_N = l.number("thrust_max", sc.limits.thrust_max_N, positive("(N)"));
  sc.limits.torque_max_Nm = l.triple("torque_max", sc.limits.torque_max_Nm, positive("(N m)"));
  sc.limits.tilt_max_rad = l.number("tilt_max", sc.limits.tilt_max_rad, {[](double v) { return v > 0 && v <= 1.5707963267948966; }, "a number in (0, pi/2] (rad)"});
  l.finish();

  Section dv = r.sub("divergence");
  sc.divergence.max_tilt_rad = dv.number("max_tilt", sc.divergence.max_tilt_rad,
                                         {[](double v) { return v > 0 && v < 1.5707963267948966; }, "a number in (0, pi/2) (rad: eq. 3 is singular at pi/2)"});
  sc.divergence.max_position_error_m = dv.number("max_position_error", sc.divergence.max_position_error_m, positive("(m)"));
  dv.finish();

  Section pc = r.sub("position_controller");
  double* ks[6] = {&sc.position_gains.k1, &sc.position_gains.k2, &sc.position_gains.k3,
                   &sc.position_gains.k4, &sc.position_gains.k5, &sc.position_gains.k6};
  for (int i = 0; i < 6; ++i) *ks[i] = pc.number("k" + std::to_string(i + 1), *ks[i], positive("(1/s)"));
  pc.finish();

  Section att_s = r.sub("attitude");
  Section pid = att_s.sub("pid");
  for (int a = 0; a < 3; ++a) sc.controller.pid[a] = load_pid(pid.sub(kAxisNames[a]));
  pid.finish();
  Section fz = att_s.sub("fuzzy_pid");
  for (int a = 0; a < 3; ++a) {
    Section ax = fz.sub(kAxisNames[a]);
    auto& o = sc.controller.fuzzy.axes[a];
    o.kp_min = ax.number("kp_min", o.kp_min, positive("(N m/rad)"));
    o.kp_max = ax.number("kp_max", o.kp_max, positive("(N m/rad)"));
    o.kd_min = ax.number("kd_min", o.kd_min, positive("(N m s/rad)"));
    o.kd_max = ax.number("kd_max", o.kd_max, positive("(N m s/rad)"));
    o.e_max = ax.number("e_max", o.e_max, positive("(rad)"));
    o.de_max = ax.number("de_max", o.de_max, positive("(rad per control step)"));
    ax.finish();
  }
  fz.finish();
  Section fl = att_s.sub("fel");
  FelOptions& fo = sc.controller.fel;
  fo.hidden = static_cast<int>(fl.integer("hidden", fo.hidden, 1, 100000));
  fo.learning_rate = fl.triple("learning_rate", fo.learning_rate, open_unit("(eta, paper: between 0 and 1)"));
  fo.output_scale = fl.number("output_scale", fo.output_scale, positive("(N m per unit of net2)"));
  fo.init_range = fl.number("init_range", fo.init_range, non_negative(""));
  fo.init_output_range = fl.number("init_output_range", fo.init_output_range, non_negative(""));
  fo.learning_signal_bound = fl.number_or_inf("learning_signal_bound", fo.learning_signal_bound, positive("(N m), or \"inf\""));
  fo.fast_tanh = fl.boolean("fast_tanh", fo.fast_tanh);
  fl.finish();
  att_s.finish();

  r.finish();

  std::string err;
  if (!sc.IsValid(&err)) throw ConfigError(file + ": " + err);

  ex.resolved = scenario_to_json(sc);
  ex.resolved["trajectory"] = traj_json;
  ex.resolved["experiment"]["name"] = ex.name;
  ex.resolved["experiment"]["description"] = ex.description;
  ex.config_sha256 = sha256_hex(ex.resolved.dump());
  return ex;
}

nlohmann::json scenario_to_json(const Scenario& s) {
  using nlohmann::json;
  auto axes = [](const Axes& a) { return json::array({a[0], a[1], a[2]}); };
  json j;
  j["experiment"] = {{"duration", s.duration_s}, {"control_period", s.control_period_s},
                     {"integration_substeps", s.integration_substeps}, {"seed", s.seed},
                     {"controller", std::string(to_string(s.controller.kind))}};
  j["plant"] = {{"mass", s.plant.mass}, {"Ix", s.plant.Ix}, {"Iy", s.plant.Iy}, {"Iz", s.plant.Iz}, {"g", s.plant.g}};
  const auto& x = s.initial_state;
  j["initial_state"] = {{"position", {x[0], x[1], x[2]}}, {"velocity", {x[3], x[4], x[5]}},
                        {"attitude", {x[6], x[7], x[8]}}, {"rates", {x[9], x[10], x[11]}}};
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
  j["disturbances"] = {{"enabled", s.disturbances_enabled}, {"terms", terms}};
  j["noise"] = {{"enabled", s.noise.enabled}, {"position_std", s.noise.position_std_m},
                {"attitude_std", s.noise.attitude_std_rad}, {"velocity_std", s.noise.velocity_std_mps}};
  j["weight_change"] = {{"enabled", s.weight_change.enabled}, {"time", s.weight_change.time_s}, {"factor", s.weight_change.factor}};
  j["limits"] = {{"thrust_min", s.limits.thrust_min_N}, {"thrust_max", s.limits.thrust_max_N},
                 {"torque_max", axes(s.limits.torque_max_Nm)}, {"tilt_max", s.limits.tilt_max_rad}};
  j["divergence"] = {{"max_tilt", s.divergence.max_tilt_rad}, {"max_position_error", s.divergence.max_position_error_m}};
  const auto& k = s.position_gains;
  j["position_controller"] = {{"k1", k.k1}, {"k2", k.k2}, {"k3", k.k3}, {"k4", k.k4}, {"k5", k.k5}, {"k6", k.k6}};
  json pid, fz;
  for (int a = 0; a < 3; ++a) {
    const auto& g = s.controller.pid[a];
    pid[kAxisNames[a]] = {{"kp", g.kp}, {"ki", g.ki}, {"kd", g.kd}};
    const auto& f = s.controller.fuzzy.axes[a];
    fz[kAxisNames[a]] = {{"kp_min", f.kp_min}, {"kp_max", f.kp_max}, {"kd_min", f.kd_min},
                         {"kd_max", f.kd_max}, {"e_max", f.e_max}, {"de_max", f.de_max}};
  }
  const auto& f = s.controller.fel;
  const double lsb = f.learning_signal_bound;
  j["attitude"] = {{"pid", pid}, {"fuzzy_pid", fz},
                   {"fel", {{"hidden", f.hidden}, {"learning_rate", axes(f.learning_rate)}, {"output_scale", f.output_scale},
                            {"init_range", f.init_range}, {"init_output_range", f.init_output_range},
                            {"learning_signal_bound", std::isfinite(lsb) ? json(lsb) : json("inf")},
                            {"fast_tanh", f.fast_tanh}, {"initial_weights", s.controller.fel_initial_weights ? "file" : "random"}}}};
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
