#include "experiments/workflows/settings.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <toml++/toml.h>

#include "experiments/io/provenance.h"
#include "experiments/io/toml_section.h"
#include "sim/keys.h"

namespace quadtune {

using namespace toml_section;

namespace {

constexpr const char* kMetricList = "RMSE, MAE, IAE, ISE, ITAE, ITSE, IAC";

int index_of(std::span<const std::string_view> names, const std::string& v) {
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == v) return static_cast<int>(i);
  return -1;
}

// A message of a settings' IsValid ("budget: found 0, expected ...") at the line of the key it
// starts with, when that key was written in `section`.
std::string at_key(const toml::node* section, const std::string& prefix, const std::string& err,
                   const std::string& file) {
  const std::string key = err.substr(0, err.find_first_of(":[ "));
  const toml::table* t = section ? section->as_table() : nullptr;
  const toml::node* n = t ? t->get(key) : nullptr;
  return where(n ? n : section, file) + ": " + prefix + "." + err;
}

// Constraint::channel from its name ("all" included); -1 if unknown.
int constraint_channel(const std::string& name) {
  if (name == kAllChannelName) return kChAll;
  return index_of(kChannelNames, name);
}

std::vector<std::string> constraint_channel_names() {
  std::vector<std::string> out(kChannelNames.begin(), kChannelNames.end());
  out.emplace_back(kAllChannelName);
  return out;
}

// The channels a metric applies to, for messages: "x, y, z, phi, theta, psi".
std::string channels_of(const Constraint& c) {
  std::string out;
  for (int ch = 0; ch <= kChAll; ++ch) {
    const bool ok = c.requirement ? requirement_applies(c.metric, ch)
                                  : ch < kChAll && !(c.metric == 6 && (ch == kChX || ch == kChY));
    if (ok) out += (out.empty() ? "" : ", ") + std::string(requirement_channel_name(ch));
  }
  return out;
}

// [tune]: the parameters, objective, scenario sets and search of `quadtune tune` (README).
TuneSettings read_tune_section(const toml::node* node, const std::filesystem::path& path) {
  TuneSettings t;
  const std::string file = path.string();
  if (!node) return t;
  if (!node->is_table())
    throw ConfigError(where(node, file) + ": tune: found " + describe(*node) + ", expected a table");
  Section s(node->as_table(), "tune", file);
  t.spaces = s.texts("space", t.spaces);
  t.algorithm = s.text("algorithm", t.algorithm);
  t.local_algorithm = s.text("local_algorithm", t.local_algorithm);
  t.budget = s.integer("budget", t.budget, 1, 100000000);
  t.max_time_s = s.number("max_time", t.max_time_s, non_negative("(s; 0 = no limit)"));
  t.seed = static_cast<std::uint64_t>(
      s.integer("seed", static_cast<long>(t.seed), 0, std::numeric_limits<long>::max()));
  t.train_seed_first =
      s.integer("train_seed_first", t.train_seed_first, 0, std::numeric_limits<long>::max() / 2);
  t.train_seed_count = s.integer("train_seed_count", t.train_seed_count, 1, 1000000);
  t.validation_seed_first =
      s.integer("validation_seed_first", t.validation_seed_first, 0, std::numeric_limits<long>::max() / 2);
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
      const std::string name = "terms[" + std::to_string(i) + "]";
      if (!n->is_table()) s.fail(n, name, describe(*n), "a table");
      Section e(n->as_table(), "tune." + name, file);
      std::vector<std::string> ch(kChannelNames.begin(), kChannelNames.end()),
          me(kMetricNames.begin(), kMetricNames.end());
      MetricTerm term;
      term.channel = index_of(kChannelNames, e.text("channel", "", ch));
      term.metric = index_of(kMetricNames, e.text("metric", "", me));
      if (term.channel < 0) e.fail(n, "channel", "no value", "one of x, y, z, phi, theta, psi (required)");
      if (term.metric < 0)
        e.fail(n, "metric", "no value", std::string("one of ") + kMetricList + " (required)");
      term.weight = e.number("weight", 1.0, non_negative(""));
      e.finish();
      t.objective.terms.push_back(term);
    }
  }
  if (const toml::array* params = s.array("param")) {
    for (std::size_t i = 0; i < params->size(); ++i) {
      const toml::node* n = params->get(i);
      const std::string name = "param[" + std::to_string(i) + "]";
      if (!n->is_table()) s.fail(n, name, describe(*n), "a table");
      Section e(n->as_table(), "tune." + name, file);
      ParamSetting p;
      p.origin = where(n, file);
      p.key = e.text("key", "");
      if (p.key.empty())
        e.fail(n, "key", "no value", "an experiment key, e.g. \"attitude.pid.phi.kp\" (required)");
      if (e.has("lo")) p.lo = e.number("lo", 0.0, any(""));
      if (e.has("hi")) p.hi = e.number("hi", 0.0, any(""));
      if (e.has("start")) p.start = e.number("start", 0.0, any(""));
      if (e.has("log")) p.log = e.boolean("log", false);
      e.finish();
      t.params.push_back(p);
    }
  }
  if (s.has("constraints")) {
    const toml::node* n = s.node("constraints");
    for (const auto& text : s.texts("constraints", {}))
      t.constraints.push_back(parse_constraint(text, where(n, file) + ": tune.constraints"));
  }
  s.finish();
  std::string err;
  if (!t.IsValid(&err)) throw ConfigError(at_key(node, "tune", err, file));
  return t;
}

// [verify]: the campaign of `quadtune verify` (README).
CampaignSettings read_verify_section(const toml::node* node, const std::filesystem::path& path) {
  CampaignSettings c;
  const std::string file = path.string();
  if (!node) return c;
  if (!node->is_table())
    throw ConfigError(where(node, file) + ": verify: found " + describe(*node) + ", expected a table");
  Section s(node->as_table(), "verify", file);
  if (s.has("controllers")) {
    c.controllers.clear();
    for (const auto& name : s.texts("controllers", {})) {
      const auto k = controller_kind_from_string(name);
      if (!k) s.fail(s.node("controllers"), "controllers", shown(name), controller_names_text(", ", " or "));
      c.controllers.push_back(*k);
    }
  }
  c.runs = s.integer("runs", c.runs, kMinRuns, kMaxRuns);
  c.seed = static_cast<std::uint64_t>(
      s.integer("seed", static_cast<long>(c.seed), 0, std::numeric_limits<long>::max()));
  c.batch = s.integer("batch", c.batch, kMinBatch, kMaxBatch);
  const std::string mass = s.text("mass", "list", {"list", "uniform", "normal"});
  c.mass.kind = mass == "list"      ? MassDistribution::Kind::kList
                : mass == "uniform" ? MassDistribution::Kind::kUniform
                                    : MassDistribution::Kind::kNormal;
  c.mass.list = s.numbers("mass_factors", c.mass.list, positive("(true mass / nominal)"));
  c.mass.lo = s.number("mass_lo", c.mass.lo, positive(""));
  c.mass.hi = s.number("mass_hi", c.mass.hi, positive(""));
  c.mass.mean = s.number("mass_mean", c.mass.mean, positive(""));
  c.mass.std = s.number("mass_std", c.mass.std, non_negative(""));
  if (s.has("weight_change_time")) {
    const auto w = s.numbers("weight_change_time", {}, any("(s)"));
    if (w.size() != 2)
      s.fail(s.node("weight_change_time"), "weight_change_time", "an array of " + std::to_string(w.size()),
             "[lo, hi] (s): a uniform draw");
    c.weight_change_time = {true, w[0], w[1]};
  }
  c.noise = s.boolean("noise", c.noise);
  c.noise_scale = s.number("noise_scale", c.noise_scale, non_negative(""));
  c.disturbances = s.boolean("disturbances", c.disturbances);
  c.confidence = s.number("confidence", c.confidence,
                          {[](double v) { return v > 0.0 && v < 1.0; }, "a number in (0, 1)"});
  const std::string ci = s.text("ci", "both", {"t", "bca", "both"});
  c.ci = ci == "t" ? CiMethod::kT : ci == "bca" ? CiMethod::kBca : CiMethod::kBoth;
  c.bootstrap_resamples =
      static_cast<int>(s.integer("bootstrap_resamples", c.bootstrap_resamples, 100, 1000000));
  c.prior.count = s.integer("prior_flights", c.prior.count, 0, kMaxPriorFlights);
  c.prior.learning = *prior_learning_from_string(
      s.text("prior_learning", std::string(to_string(c.prior.learning)), {"on", "frozen"}));
  // [verify.draw]: "KEY" = "SPEC" (verification/campaign.h, KeyDraw), in the file's order.
  if (const Section d = s.sub("draw"); d.present()) {
    std::vector<std::pair<std::string, const toml::node*>> entries;  // in the file's order
    for (const auto& [k, v] : *s.node("draw")->as_table()) entries.emplace_back(std::string(k.str()), &v);
    std::stable_sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) {
      return a.second->source().begin.line < b.second->source().begin.line;
    });
    for (const auto& [key, node] : entries) {
      const toml::node& v = *node;
      const auto* spec = v.as_string();
      if (!spec)
        throw ConfigError(where(&v, file) + ": verify.draw." + key + ": found " + describe(v) +
                          ", expected a string such as \"uniform:LO:HI\"");
      try {
        c.add_draw(parse_draw(key, spec->get()));
      } catch (const std::invalid_argument& e) {
        throw ConfigError(where(&v, file) + ": verify.draw: " + e.what());
      }
    }
  }
  s.finish();
  std::string err;
  if (!c.IsValid(&err)) throw ConfigError(at_key(node, "verify", err, file));
  return c;
}

}  // namespace

KeyDraw parse_draw(std::string_view key, std::string_view spec) {
  const std::string_view base = key.substr(0, key.find('['));
  if (!find_key(base)) {
    std::vector<std::string> names;
    for (const auto& k : experiment_keys())
      if (k.numeric()) names.push_back(k.name);
    throw std::invalid_argument(std::string(base) + ": unknown key (`quadtune keys` lists them)" +
                                did_you_mean(base, names));
  }
  return parse_key_draw(key, spec);
}

std::vector<std::string> constraint_metric_names() {
  std::vector<std::string> out(kMetricNames.begin(), kMetricNames.end());
  out.insert(out.end(), kRequirementNames.begin(), kRequirementNames.end());
  return out;
}

Constraint parse_constraint(const std::string& text, const std::string& where) {
  const std::string head = where + " \"" + text + "\": ";
  const std::string form = "expected METRIC[:CHANNEL]<=VALUE or METRIC[:CHANNEL]>=VALUE, e.g. PEAK_TILT<=0.3";
  Constraint c;
  c.text = text;
  c.origin = where;
  std::size_t op = text.find("<=");
  c.at_most = op != std::string::npos;
  if (!c.at_most) op = text.find(">=");
  if (op == std::string::npos || op == 0) throw ConfigError(head + "no <= or >=; " + form);
  const std::string lhs = text.substr(0, op), rhs = text.substr(op + 2);
  const std::size_t colon = lhs.find(':');
  const std::string metric = lhs.substr(0, colon);
  const std::vector<std::string> metrics = constraint_metric_names();
  const auto m = std::find(metrics.begin(), metrics.end(), metric);
  if (m == metrics.end())
    throw ConfigError(head + "unknown metric " + shown(metric) + "; expected one of " +
                      names_with_suggestion(metric, metrics));
  const int mi = static_cast<int>(m - metrics.begin());
  c.requirement = mi >= static_cast<int>(kMetricNames.size());
  c.metric = c.requirement ? mi - static_cast<int>(kMetricNames.size()) : mi;
  if (colon == std::string::npos) {
    c.channel = kChAll;
  } else {
    const std::string ch = lhs.substr(colon + 1);
    c.channel = constraint_channel(ch);
    if (c.channel < 0)
      throw ConfigError(head + "unknown channel " + shown(ch) + "; expected one of " +
                        names_with_suggestion(ch, constraint_channel_names()));
  }
  const bool applies = c.requirement ? requirement_applies(c.metric, c.channel)
                                     : c.channel < kChAll && !(c.metric == 6 && c.channel < kChZ);
  if (!applies)
    throw ConfigError(head + metric +
                      (colon == std::string::npos
                           ? " needs a channel"
                           : " has no channel " + std::string(requirement_channel_name(c.channel))) +
                      "; write " + metric + ":CHANNEL with CHANNEL one of " + channels_of(c));
  double v = 0.0;
  if (!parse_finite(rhs, &v))
    throw ConfigError(head + "value " + shown(rhs) + " is not a finite number; " + form);
  c.value = v;
  return c;
}

TuneSettings read_tune_settings(const Experiment& ex) {
  return read_tune_section(ex.document ? ex.document->root.at_path("tune").node() : nullptr, ex.path);
}

CampaignSettings read_verify_settings(const Experiment& ex) {
  return read_verify_section(ex.document ? ex.document->root.at_path("verify").node() : nullptr, ex.path);
}

nlohmann::json command_provenance(const std::string& command_line) {
  return provenance(command_line, {{"tuning", tuning_library_versions()}});
}

Experiment load_checked_experiment(const std::filesystem::path& path,
                                   const std::vector<std::string>& overrides,
                                   const std::vector<std::filesystem::path>& params_files) {
  Experiment ex = load_experiment(path, overrides, params_files);
  (void)read_tune_settings(ex);
  (void)read_verify_settings(ex);
  return ex;
}

}  // namespace quadtune
