// README.md of the study: generated from the numbers (never edited by hand), so a rerun rewrites
// it whole. One function per section, in the order they appear.
#include <limits>
#include <sstream>

#include "experiments/study/study_internal.h"

namespace quadtune::study_detail {
namespace {

AveragedCell cell(const std::vector<AveragedCell>& t, std::size_t ch, std::size_t m) { return t[ch * 7 + m]; }

// One stage's row of the tuning table.
void stage_row(std::ostringstream& o, const TunedStage& st, long budget) {
  std::string stages;  // per search stage: algorithm evaluations (why it stopped)
  for (const auto& sg : st.result.search.stages)
    stages += (stages.empty() ? "" : "; ") + sg.algorithm + " " + std::to_string(sg.evaluations) + " (" +
              sg.stop_reason + ")";
  o << "| " << st.name << " | " << st.result.search.evaluations << " of " << budget << " | " << stages
    << " | " << g4(st.result.train_start.cost) << " -> " << g4(st.result.train_best.cost) << " | "
    << g4(st.result.validation_start.cost) << " -> " << g4(st.result.validation_best.cost) << " |\n";
}

// A tuned value this close to a bound, as a fraction of its box in the search's coordinates (log
// for a log-scaled key), is reported as at the edge: the search would have gone further than the
// box allows, or switched the mechanism off (a learning rate at its lower bound).
constexpr double kBoxEdge = 0.01;

// The stage's tuned values at the edge of their boxes: "key = value (lower bound lo)", ...; "" when none.
std::string box_edges(const TunedStage& st) {
  std::string out;
  for (std::size_t j = 0; j < st.params.size() && j < st.result.best.size(); ++j) {
    const TuneParameter& p = st.params[j];
    const double x = st.result.best[j];
    const double u = box_fraction(x, p.lo, p.hi, p.log);
    if (!(u <= kBoxEdge || u >= 1.0 - kBoxEdge)) continue;
    out += (out.empty() ? "" : ", ") + p.key.name() + " = " + g4(x) +
           (u <= kBoxEdge ? " (lower bound " + g4(p.lo) : " (upper bound " + g4(p.hi)) + ")";
  }
  return out;
}

// Table 1 or 2 as in the paper: a row per channel, a column per metric, ours beside the paper's.
void wide(std::ostringstream& o, const std::vector<AveragedCell>& t, const PaperTable& p, const char* title) {
  o << "### " << title
    << "\n\n| | RMSE | MAE | IAE | ISE | ITAE | ITSE | IAC |\n|---|---|---|---|---|---|---|---|\n";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    o << "| " << kTableChannels[ch];
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell a = cell(t, ch, m);
      const bool inside = a.ci_low <= p.pct[ch][m] && p.pct[ch][m] <= a.ci_high;
      o << " | " << pct(a.improvement_pct) << " " << interval(a.ci_low, a.ci_high) << "<br>paper "
        << pct(p.pct[ch][m]) << (inside ? " (inside)" : "");
    }
    o << " |\n";
  }
  o << "\n";
}

// One line each in plain words: better, worse or indistinguishable, and by how much.
void plain(std::ostringstream& o, const std::vector<AveragedCell>& t, const Verdict& v,
           const std::string& base, const std::string& paper_range) {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (std::size_t ch = 0; ch < 3; ++ch)
    for (std::size_t m = 0; m < kErrorMetrics; ++m) {
      lo = std::min(lo, cell(t, ch, m).improvement_pct);
      hi = std::max(hi, cell(t, ch, m).improvement_pct);
    }
  int better = 0, worse = 0;
  for (std::size_t ch = 0; ch < 3; ++ch)
    for (std::size_t m = 0; m < kErrorMetrics; ++m) {
      better += cell(t, ch, m).ci_low > 0;
      worse += cell(t, ch, m).ci_high < 0;
    }
  o << "- In plain words: FEL is ";
  if (better == 18)
    o << "better than " << base << " on every error metric";
  else if (worse == 18)
    o << "worse than " << base << " on every error metric";
  else if (better == 0 && worse == 0)
    o << "indistinguishable from " << base << " on every error metric";
  else
    o << "better than " << base << " in " << better << ", worse in " << worse << " and indistinguishable in "
      << 18 - better - worse << " of the 18 error cells";
  o << ": its error metrics change by " << pct(lo) << " % to " << pct(hi) << " % (the paper: " << paper_range
    << "); the paper's value lies in our interval in " << v.size << " of 18.\n";
}

// The conditions named, "; "-separated, or "none of the conditions tried".
std::string list(const std::vector<std::string>& v) {
  std::string r;
  for (std::size_t i = 0; i < v.size(); ++i) r += (i ? "; " : "") + v[i];
  return r.empty() ? std::string("none of the conditions tried") : r;
}

}  // namespace

// "conical, square and spiral"
std::string Study::trajectory_list() const {
  std::string r;
  for (std::size_t i = 0; i < traj_.size(); ++i)
    r += (i ? (i + 1 == traj_.size() ? " and " : ", ") : "") + traj_[i];
  return r;
}

std::string Study::readme() const {
  std::ostringstream o;
  readme_head(o);
  readme_tuning(o);
  readme_verification(o);
  o << "## Tables 1 and 2: ours against the paper's\n\n";
  wide(o, table1_, c_.table1, "Table 1: FEL against the fixed-gain PID (%, positive = FEL better)");
  wide(o, table2_, c_.table2, "Table 2: FEL against the fuzzy PID (%, positive = FEL better)");
  readme_findings(o);
  readme_conditions(o);
  readme_disagreement(o);
  readme_open_values(o);
  readme_files(o);
  return o.str();
}

// Title, quick-mode warning, provenance, how to rerun.
void Study::readme_head(std::ostringstream& o) const {
  o << "# Reproducing Baghelani, Roshanian and Teshnehlab: Tables 1-2, Figures 2-17, and when FEL wins\n\n";
  if (c_.quick)
    o << "**Quick mode (`--quick`): tiny budgets and run counts, the same code path. These numbers test the "
         "pipeline; they are not "
         "the study. The full study: `quadtune reproduce`.**\n\n";
  o << "Written by `quadtune reproduce" << (c_.quick ? " --quick" : "") << "` from `"
    << c_.file.filename().string() << "` (configuration SHA-256 " << c_.sha256.substr(0, 12)
    << "...; `manifest.json` holds the tool version, commit, compiler, "
    << "libraries, every seed, budget, experiment hash and the wall time of every stage). Generated from the "
       "numbers: rerunning "
       "rewrites it.\n\n";
  o << "## Rerun\n\n```sh\n./build/experiments/quadtune reproduce            # the full study into "
       "results/paper (see manifest.json: wall_seconds)\n"
    << "./build/experiments/quadtune reproduce --quick    # the same steps with tiny budgets, into "
       "results/paper-quick (< 1 min)\n```\n\n"
    << "Same command, same bytes: every table and CSV is identical for any `--threads`.\n\n";
}

// 1. Tuning: the search, the training flights, a row per stage.
void Study::readme_tuning(std::ostringstream& o) const {
  o << "## What was run\n\n";
  o << "1. **Tuning**, every stage from the values in the experiment files, with the same search: "
    << c_.tune.algorithm << " then " << c_.tune.local_algorithm << " (search seed " << c_.tune.seed
    << "), minimising the " << position_.objective
    << " (a diverged flight costs more than any completed one: tuning/objective.h). Training: seeds "
    << c_.tune.train_seed_first << ".." << c_.tune.train_seed_first + c_.tune.train_seed_count - 1
    << " x true-mass factors [";
  for (std::size_t i = 0; i < c_.tune.mass_factors.size(); ++i)
    o << (i ? ", " : "") << num(c_.tune.mass_factors[i]);
  o << "] = " << n_train()
    << " flights per candidate, with the paper's noise, disturbances (eq. 43-47) and the weight change; "
    << "validation (reported, not used): seeds " << c_.tune.validation_seed_first << ".."
    << c_.tune.validation_seed_first + c_.tune.validation_seed_count - 1 << ".\n";
  o << "   - the backstepping gains k1..k6 once, with the PID attitude loop, on " << traj_.front() << " ("
    << c_.tune.position_budget << " evaluations);\n";
  o << "   - then per trajectory (" << trajectory_list() << ") each attitude controller's own space with "
    << c_.tune.budget
    << " evaluations: `pid` (9 gains), `fuzzy_pid` (18 ranges and universes), `fel` (learning rates, output "
       "scale, output-layer "
       "initial range) with FEL's feedback gains = that trajectory's tuned PID.\n\n";
  o << "Evaluations used of each stage's cap, and per search stage why it stopped (MAXEVAL_REACHED: its "
       "share of the cap; "
       "XTOL/FTOL_REACHED: converged before it; the counts differ between controllers where a stage stopped "
       "early):\n\n";
  o << "| stage | evaluations | search stages: evaluations (stop reason) | training cost start -> best | "
       "validation cost start -> best |\n"
       "|---|---|---|---|---|\n";
  stage_row(o, position_, c_.tune.position_budget);
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    stage_row(o, pid_[i], c_.tune.budget);
    stage_row(o, fuzzy_[i], c_.tune.budget);
    stage_row(o, fel_[i], c_.tune.budget);
  }
  o << "\nWhere the fuzzy PID's search started (issue 13: at the fuzzy PID closest to the tuned PID, its Kp "
       "and Kd ranges the PID's "
       "kp, kd +- "
    << num(100 * c_.tune.fuzzy_start_spread)
    << " %, when that flies; probed by a one-evaluation stage "
       "`tuning/<trajectory>/fuzzy_pid-near_pid_probe/`):\n\n";
  for (std::size_t i = 0; i < traj_.size() && i < fuzzy_start_.size(); ++i)
    o << "- " << traj_[i] << ": " << fuzzy_start_[i] << ".\n";
  o << "\nTuned values at the edge of their box (within " << num(100 * kBoxEdge)
    << " % of its width, on the log scale for log-scaled keys): there the search would have gone further "
       "than the box allows, and a learning rate or output scale at its lower bound means it preferred an "
       "FEL that barely learns (the `learning` arm of the conditions is the FEL that does):\n\n";
  std::vector<const TunedStage*> stages = {&position_};
  for (std::size_t i = 0; i < traj_.size(); ++i)
    for (const auto* v : {&pid_, &fuzzy_, &fel_})
      if (i < v->size()) stages.push_back(&(*v)[i]);
  for (const TunedStage* st : stages) {
    const std::string edges = box_edges(*st);
    o << "- " << st->name << ": " << (edges.empty() ? "none" : edges) << ".\n";
  }
}

// 2.-5. Verification, the tables' method, the conditions, the figures.
void Study::readme_verification(std::ostringstream& o) const {
  o << "\n2. **Verification** on held-out seeds: " << c_.verify.runs
    << " runs per controller and trajectory, run i flying seed "
    << "derive_seed(" << c_.verify.seed
    << ", i) (none is a training or validation seed; checked) with a true-mass factor "
    << c_.verify.mass.describe()
    << ", every controller on the same noise, mass and disturbances (common random numbers). "
    << "Campaign files: `verify/<trajectory>/` (runs.csv, summary.csv, comparison.csv).\n\n";
  o << "| trajectory | diverged runs pid | fuzzy_pid | fel |\n|---|---|---|---|\n";
  for (const auto& cr : main_)
    o << "| " << cr.trajectory << " | " << cr.failures(ControllerKind::kPid) << " / " << cr.runs << " | "
      << cr.failures(ControllerKind::kFuzzyPid) << " / " << cr.runs << " | "
      << cr.failures(ControllerKind::kFel) << " / " << cr.runs << " |\n";
  o << "\n3. **Tables 1-2**: each cell is the average over the trajectories of the paired improvement 100 (1 "
       "- mean(FEL) / mean(baseline)) "
    << "(positive = FEL better, the paper's sign), with a " << num(100 * c_.study.confidence)
    << " % **percentile** interval from a joint "
    << "paired bootstrap (" << c_.study.bootstrap_resamples
    << " replicates; runs resampled within each trajectory, the same draws for "
    << "all 21 cells). Per trajectory (BCa intervals, as comparison.csv): `table1_by_trajectory.*`, "
       "`table2_by_trajectory.*`.\n";
  o << "4. **Conditions** (`conditions.md`, `conditions.csv`, `conditions_*.png`): FEL against the same PID "
       "as (a) the noise, (b) the "
       "tuned PID's gains scaled down, (c) FEL's learning rate, (d) the noise with both re-tuned, (e) the "
       "experiment files' hand-set "
       "gains scaled down, change; "
    << c_.conditions.runs
    << " held-out runs (the same seeds) per controller, trajectory and level; in (d) the PID and then FEL on "
       "it are "
       "re-tuned at each noise level with "
    << c_.conditions.retune_budget
    << " evaluations each on the same training flights (at the paper's 0.1 the main tuning is used). "
    << "(f)-(k), issue 13: the attitude loop with something to learn: (f) an actuator lag, (g) an inertia "
       "error, (h) the disturbances "
       "as torques, (i)-(j) K prior flights with FEL's weights carried over (learning on or frozen during "
       "the held-out flight; on the "
       "plant with a "
    << num(c_.conditions.prior_actuator_lag) << " s lag and " << num(c_.conditions.prior_inertia_factor)
    << "x inertia), (k) the D term's derivative source at each noise std (PID and FEL re-tuned in each cell "
       "with "
    << c_.conditions.derivative_retune_budget << " evaluations on "
    << c_.conditions.derivative_train_seed_count << " training seeds x the mass factors); "
    << c_.conditions.model_error_runs << " held-out runs per level ((i)-(j): " << c_.conditions.prior_runs
    << "), gains tuned on the nominal plant; each level flown with two FEL arms against the same PID: "
       "`tuned` (this study's FEL) and `learning` (fixed: H = "
    << c_.conditions.learning_hidden << ", eta = " << num(c_.conditions.learning_rate) << ", output scale "
    << num(c_.conditions.learning_output_scale) << ", initial output weights "
    << num(c_.conditions.learning_init_output_range)
    << "; the hyperparameters tests/test_fel.cpp shows to learn).\n";
  o << "5. **Figures** (`figures/`): per trajectory the paper's Figures 2-9 / 10-17 from held-out run "
    << c_.study.figure_run
    << " of every controller (path, positions, position errors, Euler angles, attitude errors, controls, "
       "metric bars with "
       "intervals, cumulative IAC); pid blue, fuzzy_pid orange, fel green.\n\n";
}

// Findings in plain words: Tables 1 and 2 against the paper's, with the verdicts.
void Study::readme_findings(std::ostringstream& o) const {
  const Verdict v1 = verdict_of(table1_, c_.table1), v2 = verdict_of(table2_, c_.table2);
  o << "## Findings in plain words\n\n";
  readme_sentence(o, table1_, c_.table1, v1, "the PID it is built on (Table 1)");
  o << "  " << per_trajectory_rmse(ControllerKind::kPid, ControllerKind::kFel) << "\n";
  plain(o, table1_, v1, "the PID", "+49.4 % to +98.3 %");
  readme_sentence(o, table2_, c_.table2, v2, "the fuzzy PID (Table 2)");
  o << "  " << per_trajectory_rmse(ControllerKind::kFuzzyPid, ControllerKind::kFel) << "\n";
  plain(o, table2_, v2, "the fuzzy PID", "-21.6 % to +86.3 %");
  readme_table3(o);
  readme_fel_position(o);
}

void Study::readme_sentence(std::ostringstream& o, const std::vector<AveragedCell>& t, const PaperTable& p,
                            const Verdict& v, const std::string& base) const {
  o << "- **FEL against " << base << "**: ";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const AveragedCell a = cell(t, ch, 0);
    o << (ch ? "; " : "") << kTableChannels[ch] << " RMSE " << pct(a.improvement_pct) << " % "
      << interval(a.ci_low, a.ci_high) << " (paper " << pct(p.pct[ch][0]) << " %)";
  }
  o << ". Of the 18 error cells (RMSE .. ITSE), " << v.sign
    << " have an interval on the paper's side of zero, " << v.opposite << " on the other side, "
    << 18 - v.sign - v.opposite << " include zero; the paper's value lies inside our interval in " << v.size
    << ". Control effort (IAC): ";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const AveragedCell a = cell(t, ch, 6);
    o << (ch ? ", " : "") << kTableChannels[ch] << " " << pct(a.improvement_pct) << " % "
      << interval(a.ci_low, a.ci_high) << " (paper " << pct(p.pct[ch][6]) << ")";
  }
  o << ". Verdict: the paper's table is "
    << (v.sign >= c_.sign_cells_min ? (v.size >= c_.size_cells_min ? "reproduced in sign and size"
                                                                   : "reproduced in sign, not in size")
                                    : "not reproduced")
    << " (criterion: sign in >= " << c_.sign_cells_min
    << " and the paper's value inside in >= " << c_.size_cells_min << " of the 18 error cells, "
    << "fixed in paper.toml before the study ran).\n";
}

// When does FEL win: every condition's levels, where FEL did best, the conditions that reproduce.
void Study::readme_conditions(std::ostringstream& o) const {
  o << "\n### When does FEL win? (conditions.md)\n\n";
  std::vector<std::string> both, sign_only;
  for (const auto& f : kFactors) {
    std::vector<const ConditionLevel*> ls;
    for (const auto& L : levels_)
      if (L.factor == f.name) ls.push_back(&L);
    if (ls.empty()) continue;
    o << "- **" << f.name << "** " << f.what << ": ";
    for (std::size_t i = 0; i < ls.size(); ++i) {
      const Verdict v = verdict_of(ls[i]->cells, c_.table1);
      const AveragedCell r = cell(ls[i]->cells, 0, 0), p = cell(ls[i]->cells, 1, 0),
                         y = cell(ls[i]->cells, 2, 0);
      o << (i ? "; " : "") << "at " << ls[i]->label() << (ls[i]->note.empty() ? "" : " (" + ls[i]->note + ")")
        << (ls[i]->fel_arm == "tuned" ? "" : " (" + ls[i]->fel_arm + " FEL)") << " RMSE roll "
        << pct(r.improvement_pct) << " " << interval(r.ci_low, r.ci_high) << ", pitch "
        << pct(p.improvement_pct) << " " << interval(p.ci_low, p.ci_high) << ", yaw "
        << pct(y.improvement_pct) << " " << interval(y.ci_low, y.ci_high) << " %, sign " << v.sign
        << "/18, opposite " << v.opposite << ", size " << v.size << "/18, diverged PID "
        << ls[i]->pid_failures << " FEL " << ls[i]->fel_failures << " of " << ls[i]->runs << ": **"
        << level_verdict(*ls[i]) << "**";
      const std::string tag = std::string(f.name) + " = " + ls[i]->label() +
                              (ls[i]->fel_arm == "tuned" ? "" : " (" + ls[i]->fel_arm + ")");
      if (v.sign >= c_.sign_cells_min && v.size >= c_.size_cells_min)
        both.push_back(tag);
      else if (v.sign >= c_.sign_cells_min)
        sign_only.push_back(tag);
    }
    if (skipped_.count(f.name))
      o << "; below " << num(ls.back()->level) << " not flown (the PID diverged in at least "
        << num(100 * c_.conditions.gain_stop_failure_rate) << " % of the runs)";
    o << ".\n";
  }
  readme_best_condition(o);
  o << "\nIn one sentence: the paper's Table 1 (FEL +49 % to +98 % better than the PID on every error "
       "metric) is **reproduced in sign and "
       "size** under: "
    << list(both) << "; **in sign only** under: " << list(sign_only)
    << ". (Criterion as above; every level's numbers are in `conditions.csv`, so another criterion can be "
       "applied to the same data.)\n\n";
}

// The level where FEL did best against the PID: the most error cells significantly better.
void Study::readme_best_condition(std::ostringstream& o) const {
  const ConditionLevel* best = nullptr;
  int best_better = -1;
  double best_rmse = -std::numeric_limits<double>::infinity();
  for (const auto& L : levels_) {
    int better = 0;
    double rmse = 0.0;
    for (std::size_t ch = 0; ch < 3; ++ch) {
      for (std::size_t m = 0; m < kErrorMetrics; ++m) better += cell(L.cells, ch, m).ci_low > 0;
      rmse += cell(L.cells, ch, 0).improvement_pct / 3.0;
    }
    if (better > best_better || (better == best_better && rmse > best_rmse)) {
      best = &L;
      best_better = better;
      best_rmse = rmse;
    }
  }
  if (best)
    o << "\nWhere FEL did best against the PID: " << best->factor << " = " << best->label() << " ("
      << best->fel_arm << " FEL), with " << best_better
      << " of 18 error cells significantly better and a mean RMSE change over roll, pitch and yaw of "
      << pct(best_rmse) << " %.\n";
}

// Where ours disagree with the paper, and the reasons it may.
void Study::readme_disagreement(std::ostringstream& o) const {
  const Verdict v1 = verdict_of(table1_, c_.table1), v2 = verdict_of(table2_, c_.table2);
  o << "## Where ours disagree with the paper, and why that may be\n\n";
  o << "In Table 1 the paper's value lies outside our interval in " << 21 - (v1.size + v1.iac_size)
    << " of 21 cells, in Table 2 in " << 21 - (v2.size + v2.iac_size)
    << " of 21. Possible reasons, none of which we can check from the paper:\n\n"
    << "- **Gains.** The paper gives no PID, fuzzy or FEL parameters (\"finely tuned\"). Here every "
       "controller's free parameters come "
       "from the same search with the same budget cap on the same training flights; a stage may stop before "
       "its cap (the evaluations "
       "each used are in the tuning table above), so the evaluation counts can differ. A baseline that is "
       "tuned less carefully than the "
       "controller it is compared with makes any learning controller look better; condition (b) measures how "
       "much.\n"
    << "- **Noise handling.** The paper adds white noise of variance 0.01 (std 0.1 rad on the angles, 0.1 m "
       "on the position) and "
       "says nothing of filtering. Fed unfiltered at 100 Hz, the noise bounds the PID's derivative gain and "
       "FEL's useful learning "
       "rate; the search then prefers a network that barely learns. Condition (a) and (d) vary it.\n"
    << "- **FEL's output scale.** Taken literally (+-1 weights, 100 tanh units, u_nn = net2) the network "
       "commands torques hundreds "
       "of times the AR.Drone's range and every flight diverges; the scale we add "
       "(`attitude.fel.output_scale`, tuned) is not in "
       "the paper.\n"
    << "- **Single runs.** The paper's tables come from one flight per trajectory, without intervals; ours "
       "are averages over "
    << c_.verify.runs << " held-out runs with the weight change, disturbances and a mass spread. "
    << per_flight_spread() << "\n"
    << "- **The spiral** is never defined in the paper (ours: a helix, see below), the square's size and "
       "timing neither; the paper's "
       "averages may be over different trajectories.\n"
    << "- **Disturbance units.** Eq. 45-47 carry no unit; read as torques, eq. 47 would exceed the yaw "
       "authority. We read them as "
       "angular accelerations (assumed); condition (h) flies them as torques.\n\n";
}

// The values the paper leaves open (a table of data: where each comes from).
void Study::readme_open_values(std::ostringstream& o) const {
  const Scenario& s = shipped_.front().scenario;
  o << "## Values the paper leaves open (from the experiment files; each there with its source or "
       "`assumed`)\n\n"
    << "| value | here | source |\n|---|---|---|\n"
    << "| control period h | " << num(s.control_period_s) << " s (100 Hz) | assumed |\n"
    << "| flight duration | " << num(s.duration_s)
    << " s | assumed (the paper's figures span about a minute) |\n"
    << "| integration | RK4, " << s.integration_substeps
    << " steps per control period | convergence test (tests/test_convergence.cpp) |\n"
    << "| disturbance units | d_z (eq. 43-44) an acceleration in g on dv_z/dt; eq. 45-47 angular "
       "accelerations on dp/dt, dq/dt, dr/dt (logged as torques I x value) | eq. 43-44 paper; eq. 45-47 "
       "assumed |\n"
    << "| disturbance timing | sampled mid-period and held, so a window (a, b) acts over [a, b) | assumed |\n"
    << "| measurement noise | Gaussian std " << num(s.noise.position_std_m) << " m on x, y, z and "
    << num(s.noise.attitude_std_rad)
    << " rad on phi, theta, psi, one draw per control sample, fed to the controllers unfiltered; velocity "
       "std "
    << num(s.noise.velocity_std_mps)
    << " m/s | variance 0.01 from the paper; no filtering and noise-free velocity assumed |\n"
    << "| weight change | x" << num(s.weight_change.factor) << " at t = " << num(s.weight_change.time_s)
    << " s | assumed (the paper: \"sudden weight changes\") |\n"
    << "| plant | AR.Drone 2.0: m = " << num(s.plant.mass) << " kg, Ix, Iy, Iz = " << num(s.plant.Ix) << ", "
    << num(s.plant.Iy) << ", " << num(s.plant.Iz) << " kg m^2 | UFES/UFV ArDrone2 model |\n"
    << "| actuator limits | thrust [" << num(s.limits.thrust_min_N) << ", " << num(s.limits.thrust_max_N)
    << "] N, torques +-" << num(s.limits.torque_max_Nm[0]) << "/" << num(s.limits.torque_max_Nm[1]) << "/"
    << num(s.limits.torque_max_Nm[2]) << " N m, tilt reference +-" << num(s.limits.tilt_max_rad)
    << " rad | paparazzi model; torques assumed from the motor model; ardrone_autonomy default |\n"
    << "| square | 2 m side at 2 m, 5 s legs, 3 laps, linear interpolation | assumed (square.toml) |\n"
    << "| spiral | helix, radius 2 m, one turn per 20 s, climbing 0.1 m/s, the conical yaw reference | "
       "assumed: the paper never defines it (spiral.toml) |\n"
    << "| initial state | on the reference at t = 0, level, at rest in rotation | assumed |\n"
    << "| gains | none in the paper: backstepping k1..k6, PID, fuzzy ranges and FEL's hyperparameters all "
       "tuned here (start: the experiment files) | tuned (this study) |\n"
    << "| FEL output scale, output-layer init range | not in the paper | tuned (this study); hidden layer as "
       "the paper: H = 100, +-1 |\n"
    << "| FEL look-ahead for phi_ref, theta_ref | today's value plus the feed-forward attitude's change | "
       "assumed (README) |\n"
    << "| verification mass | true mass x " << c_.verify.mass.describe()
    << " | assumed (model error; not in the paper) |\n\n";
}

// The files of the study's folder, and the figures that could not be drawn.
void Study::readme_files(std::ostringstream& o) const {
  o << "## Files\n\n"
    << "| file | what |\n|---|---|\n"
    << "| `table1.csv`, `table1.md`, `table2.csv`, `table2.md` | the averaged tables (columns: "
       "docs/outputs.md, \"reproduce\") |\n"
    << "| `table1_by_trajectory.*`, `table2_by_trajectory.*` | per trajectory, BCa intervals and Wilcoxon "
       "p-values |\n"
    << "| `table3.csv`, `table3.md` | the fuzzy PID against the PID (not in the paper) |\n"
    << "| `conditions.csv`, `conditions_by_trajectory.csv`, `conditions.md`, `conditions_*.png` | the "
       "conditions (factor, level) |\n"
    << "| `figures/<trajectory>_*.png` | the paper's Figures 2-17 per trajectory |\n"
    << "| `tuning/position/`, `tuning/<trajectory>/<controller>/` | history.csv, best.toml, report.md, "
       "convergence.png of every stage; "
       "`params.toml`: every key the study set for that controller, for `simulate --params` |\n"
    << "| `tuning/retuned_noise_std-<level>/` | the re-tuning of condition (d) |\n"
    << "| `verify/<trajectory>/` | the main campaigns: runs.csv, summary.csv, comparison.csv |\n"
    << "| `conditions/<factor>/<level>/<trajectory>/` | each condition campaign's summary.csv and "
       "comparison.csv"
    << (c_.conditions.runs_csv ? " and runs.csv"
                               : " (runs.csv not kept: `conditions.runs_csv` in paper.toml)")
    << " |\n"
    << "| `manifest.json` | provenance, seeds, budgets, experiment hashes, wall times, SHA-256 of every file "
       "|\n";
  if (!figure_errors_.empty()) {
    o << "\nFigures that could not be drawn:\n\n";
    for (const auto& e : figure_errors_) o << "- " << e << "\n";
  }
}

}  // namespace quadtune::study_detail
