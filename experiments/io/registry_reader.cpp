#include "experiments/io/registry_reader.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <tuple>

#include "sim/keys.h"
#include "sim/metrics.h"

namespace quadtune::registry_reader {
namespace {

using namespace toml_section;  // Section, Rule, describe, where, shown
constexpr double kInf = std::numeric_limits<double>::infinity();
// The loader samples the reference at this many points of [0, (N + 2) h] (plus the ends).
constexpr long kReferenceSamples = 4096;

}  // namespace

// disturbances.terms (disturbance_term_keys() documents them); disturbances.enabled is a registry key.
// `t_max` (s): the last time the simulator samples them; a term whose argument overflows before
// it (omega1 = 1e308) or whose amplitude overflows in SI units is an error naming the key.
std::vector<DisturbanceTerm> load_disturbances(Section& d, const PlantParams& plant, double t_max) {
  const toml::array* terms = d.array("terms");
  if (!terms) return paper_disturbances(plant);
  std::vector<DisturbanceTerm> out;
  for (std::size_t i = 0; i < terms->size(); ++i) {
    const toml::node* n = terms->get(i);
    const std::string name = "terms[" + std::to_string(i) + "]";
    if (!n->is_table()) d.fail(n, name, describe(*n), "a table");
    Section s(n->as_table(), d.full(name), d.file());
    DisturbanceTerm t;
    const std::string ch = s.text("channel", "", {"z", "phi", "theta", "psi"});
    if (ch.empty()) s.fail(n, "channel", "no value", "one of \"z\", \"phi\", \"theta\", \"psi\" (required)");
    t.channel = ch == "z"       ? DisturbanceChannel::kZ
                : ch == "phi"   ? DisturbanceChannel::kPhi
                : ch == "theta" ? DisturbanceChannel::kTheta
                                : DisturbanceChannel::kPsi;
    const std::string shape = s.text("shape", "constant", {"constant", "sin_cos", "sine"});
    t.shape = shape == "constant"  ? DisturbanceShape::kConstant
              : shape == "sin_cos" ? DisturbanceShape::kSinCos
                                   : DisturbanceShape::kSine;
    const bool is_z = t.channel == DisturbanceChannel::kZ;
    const std::string unit =
        is_z ? s.text("unit", "m/s^2", {"m/s^2", "g"}) : s.text("unit", "N m", {"N m", "rad/s^2"});
    const double raw = s.number("amplitude", 0.0, any("(in `unit`)"));
    double amp = raw;
    if (unit == "g") amp *= plant.g;
    if (unit == "rad/s^2") {
      const double I = t.channel == DisturbanceChannel::kPhi     ? plant.Ix
                       : t.channel == DisturbanceChannel::kTheta ? plant.Iy
                                                                 : plant.Iz;
      amp *= I;  // an angular acceleration becomes the torque that produces it
      t.angular_value =
          raw;  // disturbances.angular_unit = "torque" reads it as N m instead (acting_disturbances)
    }
    if (!std::isfinite(amp))
      s.fail(s.node("amplitude"), "amplitude", number_text(raw) + " " + unit,
             "an amplitude that stays finite in SI units (" + unit + " x " +
                 (unit == "g" ? "plant.g" : "the axis inertia") + " = inf)");
    t.amplitude = amp;
    for (const char* k : {"omega1", "omega2", "phase"}) {
      const bool used = (t.shape == DisturbanceShape::kSinCos && std::string(k) != "phase") ||
                        (t.shape == DisturbanceShape::kSine && std::string(k) != "omega2");
      if (s.has(k) && !used)
        s.fail(s.node(k), k, describe(*s.node(k)),
               "no " + std::string(k) + " for shape \"" + shape + "\" (it has no meaning there)");
    }
    t.omega1 = s.number("omega1", 0.0, any("(rad/s)"));
    t.omega2 = s.number("omega2", 0.0, any("(rad/s)"));
    t.phase = s.number("phase", 0.0, any("(rad)"));
    for (const auto& [k, w] : {std::pair<const char*, double>{"omega1", t.omega1}, {"omega2", t.omega2}})
      if (!std::isfinite(std::abs(w) * t_max + std::abs(t.phase)))
        s.fail(s.node(k), k, number_text(w),
               "|" + std::string(k) +
                   "| x t + |phase| finite up to the end of the flight (t = " + number_text(t_max) + " s)");
    t.t_start = s.number_or_inf("t_start", -kInf, any("(s), \"-inf\", or omit for no start"));
    t.t_end = s.number_or_inf("t_end", kInf, any("(s), or \"inf\""));
    if (t.t_start == kInf) s.fail(s.node("t_start"), "t_start", "inf", "a finite number (s) or \"-inf\"");
    if (t.t_end == -kInf) s.fail(s.node("t_end"), "t_end", "-inf", "a finite number (s) or \"inf\"");
    if (!(t.t_start < t.t_end))
      s.fail(s.node("t_end"), "t_end", number_text(t.t_end), "> t_start (" + number_text(t.t_start) + ")");
    s.text("source", "");  // free text: where the term comes from
    s.finish();
    out.push_back(t);
  }
  return out;
}

// One key's TOML value into the scenario, checked against its declaration (sim/keys.h).
void read_key(const toml::node& n, const KeySpec& k, Scenario& sc, const std::string& file) {
  auto fail = [&](const std::string& name, const std::string& found) -> void {
    throw ConfigError(where(&n, file) + ": " + name + ": found " + found + ", expected " + k.allowed());
  };
  auto number = [&](const toml::node& v, const std::string& name, bool inf_ok) {
    double x;
    if (inf_ok) {
      double inf = 0.0;
      if (auto s = v.as_string(); s && (s->get() == "inf" || s->get() == "-inf"))
        inf = s->get() == "inf" ? kInf : -kInf;
      if (auto f = v.as_floating_point(); f && std::isinf(f->get())) inf = f->get();
      if (inf != 0.0) {
        if (!k.allows_infinite(inf)) fail(name, describe(v));
        return inf;
      }
    }
    if (auto i = v.as_integer())
      x = static_cast<double>(i->get());
    else if (auto f = v.as_floating_point())
      x = f->get();
    else {
      fail(name, describe(v));
      return 0.0;
    }
    if (!k.range.contains(x)) fail(name, number_text(x));
    return x;
  };
  switch (k.type) {
    case KeyType::kNumber: *k.numbers(sc) = number(n, k.name, false); return;
    case KeyType::kNumberOrInf: *k.numbers(sc) = number(n, k.name, true); return;
    case KeyType::kVector3:
    case KeyType::kVector4: {
      auto a = n.as_array();
      if (!a || a->size() != static_cast<std::size_t>(k.size())) fail(k.name, describe(n));
      double* out = k.numbers(sc);
      for (int i = 0; i < k.size(); ++i)
        out[i] = number(*a->get(i), k.name + "[" + std::to_string(i) + "]", false);
      return;
    }
    case KeyType::kInteger: {
      // A TOML integer only: a float (even 1e300 or 3.0) is refused, never converted.
      auto i = n.as_integer();
      if (!i) fail(k.name, describe(n));
      if (i->get() < k.int_lo || i->get() > k.int_hi) fail(k.name, std::to_string(i->get()));
      k.set_int(sc, i->get());
      return;
    }
    case KeyType::kBoolean: {
      auto b = n.as_boolean();
      if (!b) fail(k.name, describe(n));
      *k.flag(sc) = b->get();
      return;
    }
    case KeyType::kString: {
      auto s = n.as_string();
      if (!s) fail(k.name, describe(n));
      if (!k.choices.empty() && std::find(k.choices.begin(), k.choices.end(), s->get()) == k.choices.end())
        fail(k.name, shown(s->get()));
      k.set_text(sc, s->get());
      return;
    }
    case KeyType::kTableArray: return;  // read by its own reader
  }
}

namespace {

// True when `path` is a table of the key space (a proper prefix of some key).
bool is_key_table(const std::string& path) {
  for (const auto& k : experiment_keys())
    if (k.name.size() > path.size() && k.name.compare(0, path.size(), path) == 0 &&
        k.name[path.size()] == '.')
      return true;
  return false;
}

// What may stand in table `path`: the next component of every key under it, sorted.
std::vector<std::string> names_under(const std::string& path) {
  std::set<std::string> next;
  const std::string pre = path.empty() ? "" : path + ".";
  for (const auto& k : experiment_keys()) {
    if (k.name.compare(0, pre.size(), pre) != 0) continue;
    next.insert(k.name.substr(pre.size(), k.name.find('.', pre.size()) - pre.size()));
  }
  if (path.empty()) next.insert(kNonScenarioTables.begin(), kNonScenarioTables.end());
  return {next.begin(), next.end()};
}

}  // namespace

// Every key written must be declared: reports the first that is not, with its file and line.
void check_known_keys(const toml::table& t, const std::string& path, const std::string& file) {
  for (const auto& [key, node] : t) {
    const std::string full = path.empty() ? std::string(key.str()) : path + "." + std::string(key.str());
    if (path.empty() && std::find(kNonScenarioTables.begin(), kNonScenarioTables.end(), key.str()) !=
                            kNonScenarioTables.end())
      continue;
    if (find_key(full)) continue;
    if (is_key_table(full)) {
      if (!node.is_table())
        throw ConfigError(where(&node, file) + ": " + full + ": found " + describe(node) +
                          ", expected a table");
      check_known_keys(*node.as_table(), full, file);
      continue;
    }
    throw ConfigError(where(&node, file) + ": " + full + ": found an unknown key, expected one of " +
                      toml_section::names_with_suggestion(key.str(), names_under(path)));
  }
}

// A name becomes a folder under results/: no separators, no "..", nothing hidden.
void check_name(const toml::node* n, const std::string& name, const std::string& file) {
  const bool ok =
      !name.empty() && name.size() <= 100 && name.find("..") == std::string::npos && name.front() != '.' &&
      name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.") ==
          std::string::npos;
  if (!ok)
    throw ConfigError(where(n, file) + ": experiment.name: found " + shown(name) +
                      ", expected 1-100 letters, digits, '-', '_' or '.', not starting with '.' and without "
                      "\"..\" (it names a folder)");
}

namespace {

// "where: key: found <value>, expected <expected>" for a registry key, at the line it was written
// (the experiment file when it was not written).
[[noreturn]] void fail_key(const toml::table& root, const std::string& key, const std::string& found,
                           const std::string& expected, const std::string& file) {
  throw ConfigError(where(root.at_path(key).node(), file) + ": " + key + ": found " + found + ", expected " +
                    expected);
}
// Of two keys in a relation, the one to blame: the one written in the later layer (the child over
// its base, --params over the file, --set last); `a` when neither or both come from one layer.
std::string blame(const toml::table& root, const Layers& layers, const std::string& a, const std::string& b) {
  auto rank = [&](const std::string& key) -> long {
    const toml::node* n = root.at_path(key).node();
    if (!n) return -2;
    if (!n->source().path) return -1;
    const auto it = std::find(layers.begin(), layers.end(), *n->source().path);
    return it == layers.end() ? -1 : it - layers.begin();
  };
  return rank(b) > rank(a) ? b : a;
}

}  // namespace

// What relates keys to each other, checked here so that the message can name the line of the key
// the user wrote (Scenario::IsValid checks the same and stays the backstop).
void check_relations(const Scenario& sc, const toml::table& root, const Layers& layers,
                     const std::string& file) {
  const double n = sc.duration_s / sc.control_period_s;
  if (!(n >= 0.5 && n <= Scenario::kMaxSteps)) {
    const std::string k = blame(root, layers, "experiment.duration", "experiment.control_period");
    fail_key(root, k, number_text(k == "experiment.duration" ? sc.duration_s : sc.control_period_s) + " s",
             "experiment.duration / experiment.control_period between 1 and " +
                 number_text(Scenario::kMaxSteps) + " control steps (" + number_text(sc.duration_s) +
                 " s / " + number_text(sc.control_period_s) + " s = " + number_text(n) + ")",
             file);
  }
  if (!(sc.limits.thrust_max_N > sc.limits.thrust_min_N)) {
    const std::string k = blame(root, layers, "limits.thrust_max", "limits.thrust_min");
    if (k == "limits.thrust_max")
      fail_key(root, k, number_text(sc.limits.thrust_max_N),
               "> limits.thrust_min (" + number_text(sc.limits.thrust_min_N) + " N)", file);
    fail_key(root, k, number_text(sc.limits.thrust_min_N),
             "< limits.thrust_max (" + number_text(sc.limits.thrust_max_N) + " N)", file);
  }
  for (int a = 0; a < 3; ++a) {
    const auto& o = sc.controller.fuzzy.axes[a];
    const std::string p = "attitude.fuzzy_pid." + std::string(kChannelNames[kChPhi + a]) + ".";
    for (const auto& [lo, hi, name] :
         {std::tuple{o.kp_min, o.kp_max, "kp"}, std::tuple{o.kd_min, o.kd_max, "kd"}}) {
      if (hi > lo) continue;
      const std::string kmax = p + name + "_max", kmin = p + name + "_min";
      const std::string k = blame(root, layers, kmax, kmin);
      if (k == kmax) fail_key(root, k, number_text(hi), "> " + kmin + " (" + number_text(lo) + ")", file);
      fail_key(root, k, number_text(lo), "< " + kmax + " (" + number_text(hi) + ")", file);
    }
  }
}

namespace {

// The type's name as the keys spell it ("square").
std::string type_name(const Scenario& sc) { return find_key("trajectory.type")->get_text(sc); }

// The numeric key of trajectory.<type> with the largest magnitude: the one to blame when the
// reference overflows.
const KeySpec* largest_trajectory_key(const Scenario& sc) {
  const std::string pre = "trajectory." + type_name(sc) + ".";
  const KeySpec* best = nullptr;
  double best_v = -1.0;
  for (const auto& k : experiment_keys()) {
    if (k.name.rfind(pre, 0) != 0 || !k.numeric()) continue;
    for (int i = 0; i < k.size(); ++i) {
      const double v = std::abs(get_number(sc, {&k, i}));
      if (v > best_v) best_v = v, best = &k;
    }
  }
  return best;
}

// A leg of a waypoint trajectory whose velocity or acceleration overflows: which, or "".
std::string leg_overflow(const std::vector<Waypoint>& w, LegTiming timing, std::size_t& leg) {
  for (std::size_t i = 0; i + 1 < w.size(); ++i) {
    const double T = w[i + 1].t - w[i].t;
    const double d =
        std::max((w[i + 1].pos - w[i].pos).cwiseAbs().maxCoeff(), std::abs(w[i + 1].psi - w[i].psi));
    leg = i;
    // Peak |ds/dt| and |d2s/dt2| of the leg's timing law (quintic: 30/16 and 10/sqrt(3)).
    const double v = timing == LegTiming::kQuintic ? 1.875 * d / T : d / T;
    if (!std::isfinite(v)) return "a velocity of " + number_text(v);
    if (timing == LegTiming::kQuintic && !std::isfinite(5.7735026918962584 * d / (T * T)))
      return "an infinite acceleration";
  }
  return "";
}

}  // namespace

// The reference the simulator flies must be finite wherever it is sampled: t in [0, (N + 2) h]
// (the FEL looks two steps ahead). Finite parameters can still overflow what is derived from them
// (a square's vertex times with leg_time = 1e308, the conical acceleration with omega = 1e200):
// such a file is refused here, naming the key and its value.
void build_trajectory(Scenario& sc, const toml::table& root, const std::string& file, const WaypointRows* csv,
                      const std::string& csv_name) {
  const double t_max = static_cast<double>(sc.steps() + 2) * sc.control_period_s;
  const std::string reason = "a reference that stays finite over the flight";
  if (sc.trajectory_spec.type == TrajectoryType::kSquare) {
    const SquareParams& q = sc.trajectory_spec.square;
    if (!std::isfinite(4.0 * q.laps * q.leg_time))
      fail_key(root, "trajectory.square.leg_time", number_text(q.leg_time),
               "4 x laps x leg_time finite (laps = " + std::to_string(q.laps) +
                   ": the last vertex would be at t = inf)",
               file);
    if (!std::isfinite(q.x0 + q.side) || !std::isfinite(q.y0 + q.side))
      fail_key(
          root, "trajectory.square.side", number_text(q.side),
          "x0 + side and y0 + side finite (x0 = " + number_text(q.x0) + ", y0 = " + number_text(q.y0) + ")",
          file);
  }
  try {
    sc.trajectory = make_trajectory(sc.trajectory_spec);
  } catch (const std::invalid_argument& e) {
    const KeySpec* k = largest_trajectory_key(sc);
    if (!k)
      throw ConfigError(file + ": trajectory.type: found " + shown(type_name(sc)) +
                        ", expected a trajectory: " + e.what());
    fail_key(root, k->name, format_value(sc, *k), reason + " (" + e.what() + ")", file);
  }
  if (const auto* w = dynamic_cast<const WaypointTrajectory*>(sc.trajectory.get())) {
    std::size_t leg = 0;
    const std::string what =
        leg_overflow(w->waypoints(),
                     sc.trajectory_spec.type == TrajectoryType::kSquare ? sc.trajectory_spec.square.timing
                                                                        : sc.trajectory_spec.waypoints.timing,
                     leg);
    if (!what.empty()) {
      if (csv)
        throw ConfigError(csv_name + ":" + std::to_string(csv->lines[leg + 1]) +
                          ": t: found t = " + number_text(csv->points[leg + 1].t) +
                          " after t = " + number_text(csv->points[leg].t) +
                          ", expected a leg whose velocity and acceleration are finite (" + what + ")");
      fail_key(root, "trajectory.square.leg_time", number_text(sc.trajectory_spec.square.leg_time),
               "a leg time for which side / leg_time stays finite (side = " +
                   number_text(sc.trajectory_spec.square.side) + ": " + what + ")",
               file);
    }
  }
  for (long j = 0; j <= kReferenceSamples + 2; ++j) {
    // The first three control instants, then an even grid up to t_max.
    const double t = j < 3 ? static_cast<double>(j) * sc.control_period_s
                           : t_max * static_cast<double>(j - 2) / kReferenceSamples;
    const ReferencePoint r = sc.trajectory->at(t);
    std::string bad;
    if (!r.pos.allFinite())
      bad = "position";
    else if (!r.vel.allFinite())
      bad = "velocity";
    else if (!r.acc.allFinite())
      bad = "acceleration";
    else if (!std::isfinite(r.psi))
      bad = "yaw";
    if (bad.empty()) continue;
    const KeySpec* k = largest_trajectory_key(sc);
    const std::string at = " (at t = " + number_text(t) + " s its " + bad + " is not finite)";
    if (!k)
      throw ConfigError(csv_name + ": found waypoints whose reference is not finite" + at + ", expected " +
                        reason);
    fail_key(root, k->name, format_value(sc, *k), reason + at, file);
  }
}

}  // namespace quadtune::registry_reader
