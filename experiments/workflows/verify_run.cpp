#include "experiments/workflows/verify_run.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>

#include "experiments/io/output.h"
#include "experiments/io/toml_section.h"
#include "experiments/version.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/verify_internal.h"

namespace quadtune {
namespace fs = std::filesystem;

// The helpers shared with verify_campaign.cpp and verify_outputs.cpp (verify_internal.h).
namespace verify_detail {
std::string g(double v, int precision) { return number_text(v, precision); }

std::string pct(double v) {
  if (std::isnan(v)) return "nan";
  char buf[48];
  if (v != 0.0 && std::abs(v) < 0.1)
    std::snprintf(buf, sizeof buf, "%.2g", v);
  else
    std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

std::string ctrl_name(const VerifySetup& s, int j) {
  return s.settings.variant_name(static_cast<std::size_t>(j));
}

}  // namespace verify_detail

using verify_detail::ctrl_name;
using verify_detail::g;
using verify_detail::pct;

namespace {

std::string ci_name(CiMethod m) { return m == CiMethod::kT ? "t" : m == CiMethod::kBca ? "bca" : "both"; }

}  // namespace

// ---------------------------------------------------------------------------------------------
// Setup

namespace {

// --controllers a,b,c (the flag repeatable): each controller once.
void apply_controllers(const std::vector<std::string>& lists, CampaignSettings& c) {
  c.controllers.clear();
  for (const auto& list : lists)
    for (const std::string_view piece : split_text(list, ',')) {
      const std::string name(piece);
      const auto k = controller_kind_from_string(name);
      if (!k)
        throw ConfigError("--controllers: found \"" + name + "\", expected a comma-separated list of " +
                          controller_names_text());
      if (std::find(c.controllers.begin(), c.controllers.end(), *k) != c.controllers.end())
        throw ConfigError("--controllers: \"" + name +
                          "\" given twice; each controller flies once (two settings of one controller: "
                          "--variant NAME=CONTROLLER:FILE)");
      c.controllers.push_back(*k);
    }
}

// --variant NAME=CONTROLLER[:FILE[,FILE...]], after the --controllers given.
void apply_variants(const VerifyRequest& r, VerifySetup& s) {
  CampaignSettings& c = s.settings;
  if (r.variants.empty()) return;
  if (!r.controllers) c.controllers.clear();
  for (auto k : c.controllers) c.variants.emplace_back(to_string(k));
  s.variant_params.assign(c.controllers.size(), {});
  const std::string form = "expected NAME=CONTROLLER[:FILE[,FILE...]] with CONTROLLER one of " +
                           controller_names_text() +
                           ", e.g. tuned=pid:results/tune/conical-pid-seed1/best.toml";
  for (const auto& v : r.variants) {
    const auto eq = v.find('=');
    if (eq == std::string::npos || eq == 0) throw ConfigError("--variant: found \"" + v + "\", " + form);
    const std::string name = v.substr(0, eq), rest = v.substr(eq + 1);
    const auto colon = rest.find(':');
    const std::string ctrl = rest.substr(0, colon);
    const auto k = controller_kind_from_string(ctrl);
    if (!k)
      throw ConfigError("--variant: found controller \"" + ctrl + "\" in \"" + v + "\", " + form +
                        did_you_mean(ctrl, controller_names()));
    std::vector<fs::path> files;
    if (colon != std::string::npos)
      for (const std::string_view f : split_text(std::string_view(rest).substr(colon + 1), ',')) {
        if (f.empty()) throw ConfigError("--variant: an empty file name in \"" + v + "\", " + form);
        files.emplace_back(f);
      }
    std::string err;
    if (!valid_variant_name(name, &err)) throw ConfigError("--variant: " + err + " (in \"" + v + "\")");
    if (std::find(c.variants.begin(), c.variants.end(), name) != c.variants.end())
      throw ConfigError("--variant: \"" + name + "\" given twice (in \"" + v +
                        "\"); each variant has its own name");
    c.controllers.push_back(*k);
    c.variants.push_back(name);
    s.variant_params.push_back(std::move(files));
  }
}

// --draw KEY=SPEC, each over the [verify.draw] of the same key.
void apply_draws(const VerifyRequest& r, CampaignSettings& c) {
  std::set<std::string> given;
  for (const auto& text : r.draws) {
    const auto eq = text.find('=');
    if (eq == std::string::npos || eq == 0)
      throw ConfigError(
          "--draw: found \"" + text +
          "\", expected KEY=SPEC, SPEC one of uniform:LO:HI, normal:MEAN:STD[:LO:HI], list:A,B,... "
          "(e.g. plant.Ix=uniform:0.0020:0.0026)");
    try {
      const KeyDraw d = parse_draw(text.substr(0, eq), text.substr(eq + 1));
      if (!given.insert(d.name()).second)
        throw std::invalid_argument("\"" + d.name() + "\" is drawn twice (in \"" + text +
                                    "\"); each key once");
      // Over the file's draw of the key, in its place (the order of runs.csv's columns).
      const auto same = std::find_if(c.draws.begin(), c.draws.end(),
                                     [&](const KeyDraw& e) { return e.name() == d.name(); });
      if (same != c.draws.end())
        *same = d;
      else
        c.add_draw(d);
    } catch (const std::invalid_argument& e) {
      throw ConfigError("--draw: " + std::string(e.what()));
    }
  }
}

// The flags over the [verify] section's values, each checked.
void apply_flags(const VerifyRequest& r, CampaignSettings& c) {
  if (r.controllers) apply_controllers(*r.controllers, c);
  apply_draws(r, c);
  auto in = [](long lo, long hi) {
    return "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  };
  if (r.runs) {
    if (*r.runs < kMinRuns || *r.runs > kMaxRuns)
      throw ConfigError("--runs: found " + std::to_string(*r.runs) + ", expected " + in(kMinRuns, kMaxRuns));
    c.runs = *r.runs;
  }
  if (r.batch) {
    if (*r.batch < kMinBatch || *r.batch > kMaxBatch)
      throw ConfigError("--batch: found " + std::to_string(*r.batch) + ", expected " +
                        in(kMinBatch, kMaxBatch));
    c.batch = *r.batch;
  }
  if (r.seed) {
    if (*r.seed < 0)
      throw ConfigError("--seed: found " + std::to_string(*r.seed) + ", expected an integer >= 0");
    c.seed = static_cast<std::uint64_t>(*r.seed);
  }
  if (r.ci) {
    if (*r.ci == "t")
      c.ci = CiMethod::kT;
    else if (*r.ci == "bca")
      c.ci = CiMethod::kBca;
    else if (*r.ci == "both")
      c.ci = CiMethod::kBoth;
    else
      throw ConfigError("--ci: found \"" + *r.ci + "\", expected t, bca or both");
  }
  if (r.confidence) {
    if (!(*r.confidence > 0.0 && *r.confidence < 1.0))
      throw ConfigError("--confidence: found " + number_text(*r.confidence) +
                        ", expected a number in (0, 1), e.g. 0.95");
    c.confidence = *r.confidence;
  }
  if (r.until_halfwidth) {
    if (!(std::isfinite(*r.until_halfwidth) && *r.until_halfwidth > 0.0))
      throw ConfigError("--until-halfwidth: found " + number_text(*r.until_halfwidth) +
                        ", expected a number > 0 (a fraction of |mean|, e.g. 0.05)");
    if (!r.max_runs)
      throw ConfigError("--until-halfwidth: found " + number_text(*r.until_halfwidth) +
                        " without --max-runs; allowed: --until-halfwidth X --max-runs N (N >= --runs), which "
                        "bounds the campaign");
    c.until_halfwidth = *r.until_halfwidth;
  }
  if (r.prior_flights) {
    if (*r.prior_flights < 0 || *r.prior_flights > kMaxPriorFlights)
      throw ConfigError("--prior-flights: found " + std::to_string(*r.prior_flights) +
                        ", expected an integer in [0, " + std::to_string(kMaxPriorFlights) + "]");
    c.prior.count = *r.prior_flights;
  }
  if (r.prior_learning) {
    const auto l = prior_learning_from_string(*r.prior_learning);
    if (!l) throw ConfigError("--prior-learning: found \"" + *r.prior_learning + "\", expected on or frozen");
    c.prior.learning = *l;
  }
  if (r.max_runs) {
    if (!r.until_halfwidth)
      throw ConfigError("--max-runs: found " + std::to_string(*r.max_runs) +
                        " without --until-halfwidth; allowed only with --until-halfwidth X");
    if (*r.max_runs > kMaxRuns)
      throw ConfigError("--max-runs: found " + std::to_string(*r.max_runs) + ", expected " +
                        in(kMinRuns, kMaxRuns));
    if (*r.max_runs < c.runs)
      throw ConfigError("--max-runs: found " + std::to_string(*r.max_runs) +
                        ", expected an integer >= the runs (" + std::to_string(c.runs) + ")");
    c.max_runs = *r.max_runs;
  }
}

// --params-for CONTROLLER=FILE, each for a controller of the campaign.
void read_params_for(const VerifyRequest& r, const std::vector<std::string>& names, VerifySetup& s) {
  for (const auto& pf : r.params_for) {
    const auto eq = pf.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == pf.size())
      throw ConfigError("--params-for: found \"" + pf +
                        "\", expected CONTROLLER=FILE, e.g. fel=results/tune/conical-fel-seed1/best.toml");
    const std::string name = pf.substr(0, eq);
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end())
      throw ConfigError("--params-for: found \"" + name + "\" (" + pf +
                        "), which is not in --controllers or --variant; allowed: " + join_text(names, ", ") +
                        did_you_mean(name, names));
    const std::size_t j = static_cast<std::size_t>(it - names.begin());
    if (!s.params_for[j].empty()) throw ConfigError("--params-for: controller \"" + name + "\" given twice");
    s.params_for[j] = pf.substr(eq + 1);
  }
}

// --save-timeseries: run indices of the campaign, sorted, each once.
void read_save_timeseries(const VerifyRequest& r, VerifySetup& s) {
  const CampaignSettings& c = s.settings;
  for (long i : r.save_timeseries) {
    if (i < 0 || i >= c.runs)
      throw ConfigError("--save-timeseries: found " + std::to_string(i) + ", expected run indices in [0, " +
                        std::to_string(c.runs - 1) + "] (the campaign flies runs 0.." +
                        std::to_string(c.runs - 1) + ")");
  }
  s.save_timeseries = r.save_timeseries;
  std::sort(s.save_timeseries.begin(), s.save_timeseries.end());
  s.save_timeseries.erase(std::unique(s.save_timeseries.begin(), s.save_timeseries.end()),
                          s.save_timeseries.end());
}

// One base per variant: --set and experiment.controller, --params, the variant's files, then its --params-for
// file.
void load_bases(const VerifyRequest& r, VerifySetup& s) {
  const CampaignSettings& c = s.settings;
  for (std::size_t j = 0; j < c.controllers.size(); ++j) {
    std::vector<std::string> over = r.set;
    over.push_back("experiment.controller=\"" + std::string(to_string(c.controllers[j])) + "\"");
    std::vector<fs::path> params = r.params;
    if (j < s.variant_params.size())
      params.insert(params.end(), s.variant_params[j].begin(), s.variant_params[j].end());
    if (!s.params_for[j].empty()) params.push_back(s.params_for[j]);
    s.experiments.push_back(load_checked_experiment(r.experiment, over, params));
    s.bases.push_back(s.experiments.back().scenario);
  }
  // Before anything is written: every run's scenario, with drawn keys the first kDrawnRunsChecked
  // runs (fly_runs checks each batch again before it flies).
  try {
    check_runs(c, s.bases, 0, std::min(s.max_runs(), kDrawnRunsChecked));
  } catch (const std::invalid_argument& e) {
    throw ConfigError(r.experiment.string() + ": variant " + e.what());
  }
}

}  // namespace

VerifySetup make_verify_setup(const VerifyRequest& r) {
  VerifySetup s;
  // The [verify] section and the experiment name come from the file as --set and --params leave it.
  const Experiment first = load_checked_experiment(r.experiment, r.set, r.params);
  CampaignSettings& c = s.settings;
  c = read_verify_settings(first);
  apply_flags(r, c);
  apply_variants(r, s);
  std::string err;
  if (!c.IsValid(&err)) throw ConfigError("verify: " + err);

  // --params-for NAME=FILE, each for a variant of the campaign.
  s.params_for.assign(c.controllers.size(), {});
  std::vector<std::string> names;
  for (std::size_t j = 0; j < c.controllers.size(); ++j) names.push_back(c.variant_name(j));
  read_params_for(r, names, s);
  read_save_timeseries(r, s);
  load_bases(r, s);

  s.out = r.out.empty() ? fs::path("results") / "verify" / (first.name + "-seed" + std::to_string(c.seed))
                        : r.out;
  s.fingerprint = fingerprint_of(s);
  s.fingerprint_sha256 = sha256_hex(s.fingerprint.dump());
  s.identity = identity_of(s.fingerprint);
  s.identity_sha256 = sha256_hex(s.identity.dump());
  return s;
}

nlohmann::json identity_of(const nlohmann::json& fingerprint) {
  nlohmann::json j = fingerprint;
  if (j.is_object() && j.contains("campaign") && j["campaign"].is_object())
    for (const char* k : {"runs", "max_runs", "until_halfwidth", "batch"}) j["campaign"].erase(k);
  return j;
}

nlohmann::json fingerprint_of(const VerifySetup& s) {
  const CampaignSettings& c = s.settings;
  nlohmann::json j;
  j["tool"] = {{"version", kVersion}, {"git_commit", kGitCommit}};
  nlohmann::json ex = nlohmann::json::object();
  for (std::size_t i = 0; i < s.experiments.size(); ++i)
    ex[ctrl_name(s, static_cast<int>(i))] = s.experiments[i].config_sha256;
  j["experiment"] = ex;
  std::vector<std::string> names;
  for (std::size_t i = 0; i < c.controllers.size(); ++i) names.push_back(c.variant_name(i));
  nlohmann::json mass = {{"kind", c.mass.kind == MassDistribution::Kind::kList      ? "list"
                                  : c.mass.kind == MassDistribution::Kind::kUniform ? "uniform"
                                                                                    : "normal"}};
  if (c.mass.kind == MassDistribution::Kind::kList)
    mass["list"] = c.mass.list;
  else
    mass.update({{"lo", c.mass.lo}, {"hi", c.mass.hi}});
  if (c.mass.kind == MassDistribution::Kind::kNormal)
    mass.update({{"mean", c.mass.mean}, {"std", c.mass.std}});
  j["campaign"] = {
      {"controllers", names},
      {"runs", c.runs},
      {"seed", c.seed},
      {"mass", mass},
      {"weight_change_time", c.weight_change_time.uniform
                                 ? nlohmann::json{c.weight_change_time.lo, c.weight_change_time.hi}
                                 : nlohmann::json("experiment")},
      {"noise", c.noise},
      {"noise_scale", c.noise_scale},
      {"disturbances", c.disturbances},
      {"confidence", c.confidence},
      {"ci", ci_name(c.ci)},
      {"bootstrap_resamples", c.bootstrap_resamples},
      {"batch", c.batch},
      {"until_halfwidth", c.until_halfwidth},
      {"max_runs", c.max_runs},
  };
  // Only when set, so that a campaign without variants or draws keeps its fingerprint.
  if (!c.variants.empty()) {
    std::vector<std::string> kinds;
    for (auto k : c.controllers) kinds.emplace_back(to_string(k));
    j["campaign"]["variant_controllers"] = kinds;
  }
  if (!c.draws.empty()) {
    nlohmann::json d = nlohmann::json::array();
    for (const auto& k : c.draws) d.push_back({{"key", k.name()}, {"spec", k.spec}});
    j["campaign"]["draws"] = d;
  }
  // Only when set, so that a campaign without prior flights keeps its fingerprint.
  if (c.prior.count > 0 || c.prior.learning != PriorLearning::kOn)
    j["campaign"]["prior"] = {{"flights", c.prior.count}, {"learning", to_string(c.prior.learning)}};
  return j;
}

nlohmann::json resolved_configs(const VerifySetup& s) {
  nlohmann::json j = nlohmann::json::object();
  for (std::size_t i = 0; i < s.experiments.size(); ++i)
    j[ctrl_name(s, static_cast<int>(i))] = s.experiments[i].resolved;
  return j;
}

namespace {
// "key: A then, B now (controllers)" for every key of the resolved configurations that differs,
// one entry per key and pair of values, in key order.
std::vector<std::string> config_differences(const nlohmann::json& then, const nlohmann::json& now) {
  const nlohmann::json a = then.flatten(), b = now.flatten();
  std::set<std::string> paths;
  for (auto it = a.begin(); it != a.end(); ++it) paths.insert(it.key());
  for (auto it = b.begin(); it != b.end(); ++it) paths.insert(it.key());
  std::map<std::string, std::vector<std::string>> by_change;  // "key: A then, B now" -> controllers
  std::vector<std::string> order;
  for (const auto& path : paths) {
    const bool ina = a.contains(path), inb = b.contains(path);
    if (ina && inb && a[path] == b[path]) continue;
    const std::size_t slash = path.find('/', 1);  // "/<controller>/<key path>"
    if (slash == std::string::npos) continue;
    std::string key = path.substr(slash + 1);
    std::replace(key.begin(), key.end(), '/', '.');
    const std::string change = key + ": " + (ina ? a[path].dump() : std::string("(absent)")) + " then, " +
                               (inb ? b[path].dump() : std::string("(absent)")) + " now";
    if (!by_change.count(change)) order.push_back(change);
    by_change[change].push_back(path.substr(1, slash - 1));
  }
  std::vector<std::string> out;
  for (const auto& c : order) out.push_back(c + " (" + join_text(by_change[c], ", ") + ")");
  return out;
}
}  // namespace

std::string fingerprint_difference(const nlohmann::json& then, const nlohmann::json& now,
                                   const nlohmann::json& resolved_then, const nlohmann::json& resolved_now) {
  const bool by_key = resolved_then.is_object() && resolved_now.is_object();
  const nlohmann::json a = then.flatten(), b = now.flatten();
  std::set<std::string> keys;
  for (auto it = a.begin(); it != a.end(); ++it) keys.insert(it.key());
  for (auto it = b.begin(); it != b.end(); ++it) keys.insert(it.key());
  std::vector<std::string> diffs;
  for (const auto& k : keys) {
    const bool ina = a.contains(k), inb = b.contains(k);
    if (ina && inb && a[k] == b[k]) continue;
    std::string name = k.substr(1);
    std::replace(name.begin(), name.end(), '/', '.');
    if (by_key && name.rfind("experiment.", 0) == 0) continue;  // named by its keys below
    std::string what = name + ": " + (ina ? a[k].dump() : std::string("(absent)")) + " then, " +
                       (inb ? b[k].dump() : std::string("(absent)")) + " now";
    if (name.rfind("experiment.", 0) == 0)
      what += " (the resolved configuration of " + name.substr(11) +
              ": the experiment file, --params, --params-for or --set changed)";
    diffs.push_back(what);
  }
  if (by_key)
    for (auto& d : config_differences(resolved_then, resolved_now)) diffs.push_back(std::move(d));
  if (diffs.size() > 6) {
    const std::size_t more = diffs.size() - 6;
    diffs.resize(6);
    diffs.push_back("and " + std::to_string(more) + " more");
  }
  return join_text(diffs, "; ");
}

}  // namespace quadtune
