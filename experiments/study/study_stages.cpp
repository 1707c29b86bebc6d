// The study's tuning stages and verification campaigns. A campaign takes the flights an earlier
// campaign already flew (same resolved configuration, same draws) instead of flying them again.
#include <algorithm>
#include <optional>

#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "experiments/study/study_internal.h"
#include "experiments/workflows/settings.h"
#include "experiments/workflows/tune_ranks.h"

namespace quadtune::study_detail {
namespace {

std::string draws_key(const CampaignSettings& s) {
  std::string k = "seed=" + std::to_string(s.seed) + ";mass=";
  if (s.mass.kind == MassDistribution::Kind::kList) {
    k += "list";
    for (double v : s.mass.list) k += "," + num(v);
  } else {
    k += (s.mass.kind == MassDistribution::Kind::kUniform ? "uniform," : "normal,") + num(s.mass.lo) + "," +
         num(s.mass.hi) + "," + num(s.mass.mean) + "," + num(s.mass.std);
  }
  k += ";wct=" + std::string(s.weight_change_time.uniform ? "uniform," + num(s.weight_change_time.lo) + "," +
                                                                num(s.weight_change_time.hi)
                                                          : "fixed");
  k += ";noise=" + std::to_string(s.noise) + "," + num(s.noise_scale) +
       ";dist=" + std::to_string(s.disturbances);
  return k;
}

// A space key whose experiment value lies outside its search box (the shipped FEL learning rates
// after the normalised step: 2.5e-8 against the box [1e-4, 1]) starts at the nearest point of the
// box instead of refusing the stage; keys given explicitly keep their own start.
void add_clamped_starts(const std::string& space, const Scenario& s, std::vector<ParamSetting>& params) {
  const NamedSpace* sp = find_space(space);
  if (!sp) return;
  for (const auto& k : sp->keys) {
    if (std::any_of(params.begin(), params.end(), [&](const ParamSetting& p) { return p.key == k; }))
      continue;
    const KeyRef ref = parse_key_ref(k);
    if (!ref.spec->tune) continue;
    const double v = get_number(s, ref), lo = ref.spec->tune->lo, hi = ref.spec->tune->hi;
    if (v >= lo && v <= hi) continue;
    params.push_back({k, std::nullopt, std::nullopt, std::clamp(v, lo, hi), std::nullopt,
                      "reproduce: the experiment's value clamped into the box"});
  }
}

}  // namespace

TunedStage Study::tune_stage(const std::string& name, const std::string& dir, const fs::path& experiment,
                             ControllerKind k, const std::string& space, long budget, const Overrides& base,
                             const StageOptions& seeds) {
  check_stop();
  const auto t_start = std::chrono::steady_clock::now();
  label_ = step("tune " + name);
  Overrides ov = base;
  put(ov, "experiment.controller", "\"" + ctrl(k) + "\"");
  const std::vector<std::string> list = flatten(ov);
  const Experiment ex = load_checked_experiment(experiment, list);
  TuneSettings t = read_tune_settings(ex);  // the objective of the experiment's [tune] section
  t.spaces = {space};
  t.params = seeds.params;
  add_clamped_starts(space, ex.scenario, t.params);
  t.experiments.clear();
  t.algorithm = c_.tune.algorithm;
  t.local_algorithm = c_.tune.local_algorithm;
  t.budget = budget;
  t.max_time_s = 0.0;  // a wall-clock stop would make the study depend on the machine
  t.seed = c_.tune.seed;
  t.train_seed_first = c_.tune.train_seed_first;
  t.train_seed_count = seeds.train > 0 ? seeds.train : c_.tune.train_seed_count;
  t.validation_seed_first = c_.tune.validation_seed_first;
  t.validation_seed_count = seeds.validation > 0 ? seeds.validation : c_.tune.validation_seed_count;
  t.mass_factors = c_.tune.mass_factors;
  TuneSetup setup = make_tune_setup(ex, t, list, {}, o_.threads);
  setup.problem.search.stop = o_.stop;
  setup.problem.validate_bests = false;  // no validation_cost column here (docs/outputs.md): not flown
  const long per_eval = n_train() * flight_units(k), planned = tune_units(budget, k), base_done = done_;
  std::string history = history_header(setup.problem.params);
  TunedStage s;
  s.name = name;
  s.dir = dir;
  ranks_.sync();  // every rank built this stage from its files
  if (root()) {
    // Under ranks rank 0 searches and the others fly their shares of every candidate.
    std::optional<RankFlier> flier;
    if (ranks_.size() > 1) setup.problem.flier = &flier.emplace(*ranks_.comm());
    s.result = run_tuning(setup.problem, [&](const EvaluationRecord& rec) {
      append_history_row(history, rec);
      done_ = base_done + std::min(planned, (rec.index + 1) * per_eval);
      report("evaluation " + std::to_string(rec.index + 1) + "/" + std::to_string(budget) + ", best " +
             g4(rec.best_cost));
    });
    flier.reset();  // the other ranks stop serving
    if (s.result.search.interrupted) throw Stop{};
    check_stop();
  } else {
    serve_tune_ranks(setup.problem, *ranks_.comm());
  }
  ranks_.share_stage(s.result);
  done_ = base_done + planned;
  s.params = setup.problem.params;
  s.objective = setup.problem.objective.describe();
  s.best = ex.scenario;
  apply(setup.problem.params, s.result.best, s.best);
  std::vector<const KeySpec*> written;
  for (const auto& p : setup.problem.params) {
    if (std::find(written.begin(), written.end(), p.key.spec) != written.end()) continue;
    written.push_back(p.key.spec);
    put(s.tuned, p.key.spec->name, format_value(s.best, *p.key.spec));
  }
  if (!root()) return s;  // its files and manifest entry are rank 0's
  const std::string command =
      "quadtune reproduce" + std::string(c_.quick ? " --quick" : "") + " (stage " + name + ")";
  mkdir(dir);
  folder_->write(dir + "/history.csv", history);
  folder_->write(dir + "/best.toml", best_toml(setup, s.result, command));
  const std::string plot_error =
      run_gnuplot(folder_->path(dir), convergence_plot_script(setup.problem.params));
  if (plot_error.empty())
    folder_->add(dir + "/convergence.png");
  else
    figure_errors_.push_back(dir + "/convergence.png: " + plot_error);
  folder_->write(dir + "/report.md", tune_report(setup, s.result, command, false, plot_error));
  nlohmann::json m = tune_manifest(setup, s.result, false);
  m["name"] = name;
  m["folder"] = dir;
  m["experiment"] = experiment.string();
  m["controller"] = ctrl(k);
  m["config_sha256"] = ex.config_sha256;
  m["overrides"] = list;
  m["wall_seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  stage_log_.push_back(std::move(m));
  return s;
}

// Step 1: k1..k6 once, then per trajectory the PID, the fuzzy PID and FEL (on that PID).
void Study::tune_all(const std::string& position_name) {
  position_ =
      tune_stage("position (" + position_name + ", pid)", "tuning/position", c_.study.position_experiment,
                 ControllerKind::kPid, "position", c_.tune.position_budget, {});
  pos_ = position_.tuned;
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    const fs::path& f = c_.study.experiments[i];
    const std::string d = "tuning/" + traj_[i] + "/";
    pid_.push_back(
        tune_stage(traj_[i] + " pid", d + "pid", f, ControllerKind::kPid, "pid", c_.tune.budget, pos_));
    const StageOptions fuzzy = fuzzy_start(i, f);
    fuzzy_.push_back(tune_stage(traj_[i] + " fuzzy_pid", d + "fuzzy_pid", f, ControllerKind::kFuzzyPid,
                                "fuzzy_pid", c_.tune.budget, pos_, fuzzy));
    fel_.push_back(tune_stage(traj_[i] + " fel", d + "fel", f, ControllerKind::kFel, "fel", c_.tune.budget,
                              merged(pos_, pid_[i].tuned)));
  }
}

// Zhao's fuzzy PID started at the fuzzy controller closest to the tuned PID (issue 13 §3): per
// axis, with the PID's kp and kd, Kp in [kp (1 - s), kp (1 + s)] and Kd in [kd (1 - s), kd (1 + s)]
// at the start (s = fuzzy_start_spread), so the scheduled gains stay within s of the PID's
// whatever the rules say; the box lets the search widen them to [kp / b, kp] x [kp, b kp] (b =
// fuzzy_box). Ki is not free in Zhao's scheme (Ki = Kp^2 / (alpha Kd)): the PID's ki is not matched.
std::vector<ParamSetting> Study::fuzzy_near_pid(const Scenario& pid) const {
  const double s = c_.tune.fuzzy_start_spread, b = c_.tune.fuzzy_box;
  std::vector<ParamSetting> out;
  for (const char* axis : {"phi", "theta", "psi"})
    for (const char* g : {"kp", "kd"}) {
      const double v = get_number(pid, parse_key_ref(std::string("attitude.pid.") + axis + "." + g));
      const std::string k = std::string("attitude.fuzzy_pid.") + axis + "." + g;
      const std::string origin = "paper.toml [tune] fuzzy_near_pid";
      out.push_back({k + "_min", v / b, v * (1.0 - 0.5 * s), v * (1.0 - s), std::nullopt, origin});
      out.push_back({k + "_max", v * (1.0 + 0.5 * s), v * b, v * (1.0 + s), std::nullopt, origin});
    }
  return out;
}

// The fuzzy stage's start (issue 13 §3): the fuzzy PID closest to trajectory i's tuned PID when it
// flies, probed first as a one-evaluation stage (its start only); when any of its training flights
// diverges, the experiment file's values as before. fuzzy_start_[i] says which and why.
StageOptions Study::fuzzy_start(std::size_t i, const fs::path& file) {
  StageOptions o;
  if (!c_.tune.fuzzy_near_pid) {
    fuzzy_start_.push_back("the experiment file's values ([tune] fuzzy_near_pid = false)");
    return o;
  }
  o.params = fuzzy_near_pid(pid_[i].best);
  const TunedStage probe = tune_stage(traj_[i] + " fuzzy_pid near-PID start (probe)",
                                      "tuning/" + traj_[i] + "/fuzzy_pid-near_pid_probe", file,
                                      ControllerKind::kFuzzyPid, "fuzzy_pid", 1, pos_, o);
  const SetScore& s = probe.result.train_start;
  if (s.n_diverged == 0) {
    fuzzy_start_.push_back("the fuzzy PID closest to the tuned PID (training cost " + g4(s.cost) + ", PID " +
                           g4(pid_[i].result.train_best.cost) + ")");
    return o;
  }
  fuzzy_start_.push_back(
      "the experiment file's values: the fuzzy PID closest to the tuned PID diverged in " +
      std::to_string(s.n_diverged) +
      " training flights (Zhao's Ki = Kp^2 / (alpha Kd) is not free: at the PID's kp, kd it is " +
      ki_ratio(pid_[i].best) + " the PID's ki)");
  o.params.clear();
  return o;
}

// "a..b x" per axis: Zhao's Ki = kp^2 / (alpha kd), alpha in [2, 5], over the PID's ki.
std::string Study::ki_ratio(const Scenario& pid) {
  std::string s;
  for (const char* axis : {"phi", "theta", "psi"}) {
    auto g = [&](const char* k) {
      return get_number(pid, parse_key_ref(std::string("attitude.pid.") + axis + "." + k));
    };
    const double r = g("kp") * g("kp") / g("kd") / g("ki");
    s += (s.empty() ? "" : ", ") + std::string(axis) + " " + g4(r / 5.0) + ".." + g4(r / 2.0) + "x";
  }
  return s;
}

// Step 2: the main campaign of every trajectory (all three controllers) and the override files.
void Study::verify_all() {
  main_over_.resize(traj_.size());
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    main_over_[i] = {merged(pos_, pid_[i].tuned), merged(pos_, fuzzy_[i].tuned),
                     merged(merged(pos_, pid_[i].tuned), fel_[i].tuned)};
    main_.push_back(campaign("main " + traj_[i], "verify/" + traj_[i], i, kAllKinds, main_over_[i],
                             c_.verify.runs, true));
    if (root()) write_params_files(i);
  }
}

// tuning/<trajectory>/<controller>/params.toml: every key the study set, for simulate --params.
void Study::write_params_files(std::size_t i) {
  const std::vector<ControllerKind>& all = kAllKinds;
  for (std::size_t j = 0; j < all.size(); ++j) {
    std::string p =
        "# quadtune reproduce: every key the study tuned for " + ctrl(all[j]) + " on " + traj_[i] +
        " (position gains, the controller's space" +
        (all[j] == ControllerKind::kFel ? ", FEL's feedback PID" : "") +
        "), as one override file.\n# Replay held-out run i (from the repository root): quadtune simulate "
        "experiments/" +
        c_.study.experiments[i].filename().string() + " --controller " + ctrl(all[j]) +
        " --params <this file> --seed <seed>"
        " --set plant.true_mass_factor=<mass_factor>, with run i's seed and mass_factor from verify/" +
        traj_[i] + "/runs.csv of this study.\n";
    for (const auto& [k, v] : main_over_[i][j]) p += k + " = " + v + "\n";
    folder_->write("tuning/" + traj_[i] + "/" + ctrl(all[j]) + "/params.toml", p);
  }
}

CampaignResult Study::campaign(const std::string& name, const std::string& dir, std::size_t traj,
                               const std::vector<ControllerKind>& kinds,
                               const std::vector<Overrides>& overrides, long runs, bool runs_csv,
                               const PriorFlights& prior) {
  check_stop();
  const auto t_start = std::chrono::steady_clock::now();
  label_ = step("verify " + name);
  CampaignResult cr;
  cr.name = name;
  cr.dir = dir;
  cr.trajectory = traj_[traj];
  cr.runs = runs;
  campaign_setup(cr, traj, kinds, overrides, prior);
  const std::vector<std::string> keys = fly_or_reuse(cr);
  campaign_outputs(cr, keys, runs_csv);
  log_campaign(cr, traj, overrides, runs_csv, t_start);
  return cr;
}

// The campaign's experiments (one per controller, its overrides and experiment.controller) and
// settings: the study's runs, seed, mass draws, confidence and bootstrap; both interval kinds.
void Study::campaign_setup(CampaignResult& cr, std::size_t traj, const std::vector<ControllerKind>& kinds,
                           const std::vector<Overrides>& overrides, const PriorFlights& prior) {
  const long runs = cr.runs;
  VerifySetup& s = cr.setup;
  for (std::size_t j = 0; j < kinds.size(); ++j) {
    Overrides ov = overrides[j];
    put(ov, "experiment.controller", "\"" + ctrl(kinds[j]) + "\"");
    s.experiments.push_back(load_checked_experiment(c_.study.experiments[traj], flatten(ov)));
    s.bases.push_back(s.experiments.back().scenario);
  }
  CampaignSettings& cs = s.settings;
  cs = read_verify_settings(s.experiments.front());
  cs.controllers = kinds;
  cs.runs = runs;
  cs.seed = c_.verify.seed;
  cs.mass = c_.verify.mass;
  cs.confidence = c_.study.confidence;
  cs.bootstrap_resamples = c_.study.bootstrap_resamples;
  cs.ci = CiMethod::kBoth;
  cs.batch = c_.verify.batch;
  cs.until_halfwidth = 0.0;
  cs.max_runs = 0;
  cs.prior = prior;
  std::string err;
  if (!cs.IsValid(&err)) throw ConfigError(cr.name + ": verify: " + err);
  s.params_for.assign(kinds.size(), {});
  s.out = o_.out / cr.dir;
}

// Flights already flown by an earlier campaign (same resolved configuration, same draws) are
// taken from it: a flight is a function of its scenario alone. The rest are flown. Returns the
// flights_ key of every controller.
std::vector<std::string> Study::fly_or_reuse(const CampaignResult& cr) {
  const VerifySetup& s = cr.setup;
  const CampaignSettings& cs = s.settings;
  const std::vector<ControllerKind>& kinds = cs.controllers;
  const long runs = cr.runs;
  const std::string dk = draws_key(cs);
  std::vector<std::string> keys;
  std::vector<ControllerKind> missing;
  std::vector<Scenario> missing_bases;
  for (std::size_t j = 0; j < kinds.size(); ++j) {
    // Prior flights change FEL's held-out flight only (verification/prior_flights.h).
    const std::string prior =
        kinds[j] == ControllerKind::kFel && (cs.prior.count > 0 || cs.prior.learning != PriorLearning::kOn)
            ? ";prior=" + std::to_string(cs.prior.count) + "," + std::string(to_string(cs.prior.learning))
            : "";
    keys.push_back(s.experiments[j].config_sha256 + "|" + dk + prior);
    const auto it = flights_.find(keys.back());
    if (it != flights_.end() && static_cast<long>(it->second.size()) >= runs) {
      done_ += runs * flight_units(kinds[j]);
      reused_ += runs;
    } else {
      missing.push_back(kinds[j]);
      missing_bases.push_back(s.bases[j]);
    }
  }
  if (!missing.empty()) fly_missing(cr, keys, missing, missing_bases);
  return keys;
}

// The missing controllers' runs, in batches (stop flag and progress between them), into flights_.
void Study::fly_missing(const CampaignResult& cr, const std::vector<std::string>& keys,
                        const std::vector<ControllerKind>& missing,
                        const std::vector<Scenario>& missing_bases) {
  const CampaignSettings& cs = cr.setup.settings;
  const std::vector<ControllerKind>& kinds = cs.controllers;
  const long runs = cr.runs;
  CampaignSettings sub = cs;
  sub.controllers = missing;
  std::vector<RunRecord> got;
  got.reserve(static_cast<std::size_t>(runs) * missing.size());
  for (long first = 0; first < runs; first += cs.batch) {
    check_stop();
    const long last = std::min(runs, first + cs.batch);
    // Under ranks each flies its share of the batch; every rank gets all its records.
    const std::vector<RunRecord> part = ranks_.fly_batch(first, last, sub.draws.size(), [&](long a, long b) {
      try {
        return fly_runs(sub, missing_bases, a, b, o_.threads);
      } catch (const std::invalid_argument& e) {
        throw ConfigError(cr.name + ": " + e.what());
      }
    });
    got.insert(got.end(), part.begin(), part.end());
    done_ += campaign_units(last - first, missing);
    report("runs " + std::to_string(last) + "/" + std::to_string(runs));
  }
  flown_ += runs * static_cast<long>(missing.size());
  for (std::size_t m = 0; m < missing.size(); ++m) {
    std::vector<RunRecord> mine;
    for (long r = 0; r < runs; ++r) mine.push_back(got[static_cast<std::size_t>(r) * missing.size() + m]);
    const std::size_t j =
        static_cast<std::size_t>(std::find(kinds.begin(), kinds.end(), missing[m]) - kinds.begin());
    flights_[keys[j]] = std::move(mine);
  }
}

// The campaign's records (from flights_), summary and comparisons, and its files.
void Study::campaign_outputs(CampaignResult& cr, const std::vector<std::string>& keys, bool runs_csv) {
  const VerifySetup& s = cr.setup;
  const CampaignSettings& cs = s.settings;
  const long runs = cr.runs;
  const std::string& dir = cr.dir;
  const long nc = static_cast<long>(cs.controllers.size());
  cr.records.resize(static_cast<std::size_t>(runs * nc));
  for (long r = 0; r < runs; ++r)
    for (long j = 0; j < nc; ++j) {
      RunRecord rec = flights_.at(keys[static_cast<std::size_t>(j)])[static_cast<std::size_t>(r)];
      rec.controller = static_cast<int>(j);
      cr.records[static_cast<std::size_t>(r * nc + j)] = rec;
    }
  if (!root()) return;  // the records are what the later steps read; the rest is rank 0's files
  cr.summary = summarize(cs, cr.records, runs, o_.threads);
  cr.comparisons = compare_controllers(cs, cr.records, runs, o_.threads);
  mkdir(dir);
  if (runs_csv) {
    write_runs_csv(folder_->path(dir + "/runs.csv"), s, cr.records, runs);
    folder_->add(dir + "/runs.csv");
  }
  folder_->write(dir + "/summary.csv", summary_csv(s, cr.summary));
  folder_->write(dir + "/comparison.csv", comparison_csv(s, cr.comparisons));
}

// The campaign's entry in the manifest's "campaigns".
void Study::log_campaign(const CampaignResult& cr, std::size_t traj, const std::vector<Overrides>& overrides,
                         bool runs_csv, std::chrono::steady_clock::time_point t_start) {
  const VerifySetup& s = cr.setup;
  const CampaignSettings& cs = s.settings;
  const std::vector<ControllerKind>& kinds = cs.controllers;
  nlohmann::json m;
  m["name"] = cr.name;
  m["folder"] = cr.dir;
  m["experiment"] = c_.study.experiments[traj].string();
  m["runs"] = cr.runs;
  m["campaign_seed"] = cs.seed;
  m["mass"] = cs.mass.describe();
  m["prior_flights"] = prior_flights_text(cs.prior);
  nlohmann::json ctrls = nlohmann::json::array();
  for (std::size_t j = 0; j < kinds.size(); ++j)
    ctrls.push_back({{"controller", ctrl(kinds[j])},
                     {"config_sha256", s.experiments[j].config_sha256},
                     {"overrides", flatten(overrides[j])},
                     {"failures", cr.failures(kinds[j])}});
  m["controllers"] = ctrls;
  m["runs_csv"] = runs_csv;
  m["wall_seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  campaign_log_.push_back(std::move(m));
}

}  // namespace quadtune::study_detail
