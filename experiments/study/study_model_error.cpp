// The conditions of issue 13 §4: model error and sensing in the attitude loop, each factor alone
// with the gains tuned on the nominal plant (unless the factor re-tunes), FEL flown as two arms
// against the same PID: `tuned` (this study's tuned FEL) and `learning` (fixed hyperparameters
// that tests/test_fel.cpp shows to learn, [conditions] learning_*). And Table 3: the fuzzy PID
// against the PID (which part of Table 2 is FEL's and which the baseline's).
//   actuator_lag          time constant of T and the torques at each level, delay when > 0
//   inertia_factor        the plant's Ix, Iy, Iz x level
//   disturbance_unit      eq. 45-47 read as angular accelerations or as torques
//   prior_flights_on/_frozen  K training flights before each held-out flight (verification/prior_flights.h),
//                         on the plant of prior_actuator_lag and prior_inertia_factor
//   derivative_source     de/dt from the difference, the gyro or the filter, at each noise std, PID and
//                         FEL re-tuned in each cell
#include <sstream>

#include "experiments/study/study_internal.h"

namespace quadtune::study_detail {

void Study::model_error_conditions() {
  const StudyConditionSettings& c = c_.conditions;
  for (double l : c.actuator_lags)
    both_arms("actuator_lag", l, "", lag(l), pid_base_, fel_base_, c.model_error_runs, {});
  for (double f : c.inertia_factors) {
    std::vector<Overrides> p = pid_base_, fl = fel_base_;
    for (std::size_t i = 0; i < traj_.size(); ++i) {
      p[i] = merged(p[i], inertia(i, f));
      fl[i] = merged(fl[i], inertia(i, f));
    }
    both_arms("inertia_factor", f, "", {}, p, fl, c.model_error_runs, {});
  }
  for (std::size_t u = 0; u < c.disturbance_units.size(); ++u)
    both_arms("disturbance_unit", static_cast<double>(u), c.disturbance_units[u],
              {{"disturbances.angular_unit", "\"" + c.disturbance_units[u] + "\""}}, pid_base_, fel_base_,
              c.model_error_runs, {});
  prior_flight_conditions();
  derivative_conditions();
}

// Every level's campaigns twice: PID against the tuned FEL, then against the learning FEL (the
// PID's flights are reused). `extra` is laid over both controllers of every trajectory.
void Study::both_arms(const std::string& factor, double level, const std::string& text,
                      const Overrides& extra, const std::vector<Overrides>& pid,
                      const std::vector<Overrides>& fel, long runs, const PriorFlights& prior) {
  std::vector<Overrides> p = pid, tuned = fel, learning = fel;
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    p[i] = merged(p[i], extra);
    tuned[i] = merged(tuned[i], extra);
    learning[i] = merged(merged(learning[i], extra), learning_arm());
  }
  for (const char* arm : {"tuned", "learning"}) {
    LevelOptions o;
    o.runs = runs;
    o.arm = arm;
    o.level_text = text;
    o.prior = prior;
    levels_.push_back(
        condition_level(factor, level, p, std::string(arm) == "tuned" ? tuned : learning, "", o));
  }
}

// K prior flights, learning on and frozen during the held-out flight, on the plant with the
// prior-flight model error (there is something to learn; tests/test_fel.cpp).
void Study::prior_flight_conditions() {
  const StudyConditionSettings& c = c_.conditions;
  Overrides plant = lag(c.prior_actuator_lag);
  std::vector<Overrides> p = pid_base_, f = fel_base_;
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    p[i] = merged(p[i], inertia(i, c.prior_inertia_factor));
    f[i] = merged(f[i], inertia(i, c.prior_inertia_factor));
  }
  for (const PriorLearning l : {PriorLearning::kOn, PriorLearning::kFrozen})
    for (double k : c.prior_flight_counts)
      both_arms(std::string("prior_flights_") + std::string(to_string(l)), k, "", plant, p, f, c.prior_runs,
                {static_cast<long>(k), l});
}

// Each derivative source at each noise std, the PID and then FEL on it re-tuned in the cell with
// the smaller budget and training set of [conditions] derivative_*.
void Study::derivative_conditions() {
  const StudyConditionSettings& c = c_.conditions;
  for (const std::string& src : c.derivative_sources)
    for (double l : c.derivative_noise_levels) {
      std::vector<Overrides> p(traj_.size()), f(traj_.size());
      Overrides cell = merged(noise(l), {{"attitude.derivative", "\"" + src + "\""}});
      if (src == "gyro") put(cell, "noise.rate_std", num(l));  // assumed: the gyro's std (rad/s) = the level
      for (std::size_t i = 0; i < traj_.size(); ++i) {
        if (src == "difference" &&
            is_base_noise(l, shipped_[i].scenario)) {  // the main study's tuning is exactly this cell
          p[i] = pid_base_[i];
          f[i] = fel_base_[i];
          continue;
        }
        const fs::path& file = c_.study.experiments[i];
        const std::string d = "tuning/derivative_source-" + src + "-" + num(l) + "/" + traj_[i] + "/";
        StageOptions seeds;
        seeds.train = c.derivative_train_seed_count;
        seeds.validation = c.derivative_validation_seed_count;
        const Overrides base = merged(pos_, cell);
        const TunedStage sp =
            tune_stage(traj_[i] + " pid, " + src + " at noise " + num(l), d + "pid", file,
                       ControllerKind::kPid, "pid", c.derivative_retune_budget, base, seeds);
        const TunedStage sf = tune_stage(traj_[i] + " fel, " + src + " at noise " + num(l), d + "fel", file,
                                         ControllerKind::kFel, "fel", c.derivative_retune_budget,
                                         merged(base, sp.tuned), seeds);
        p[i] = merged(base, sp.tuned);
        f[i] = merged(merged(base, sp.tuned), sf.tuned);
      }
      both_arms("derivative_source", l, src + "@" + num(l), {}, p, f, c.model_error_runs, {});
    }
}

Overrides Study::learning_arm() const {
  const StudyConditionSettings& c = c_.conditions;
  const std::string eta = num(c.learning_rate);
  return {{"attitude.fel.hidden", std::to_string(c.learning_hidden)},
          {"attitude.fel.learning_rate", "[" + eta + ", " + eta + ", " + eta + "]"},
          {"attitude.fel.output_scale", num(c.learning_output_scale)},
          {"attitude.fel.init_range", num(c.learning_init_range)},
          {"attitude.fel.init_output_range", num(c.learning_init_output_range)}};
}

Overrides Study::lag(double time_constant) const {
  const std::string t = num(time_constant);
  return {{"actuators.time_constant", "[" + t + ", " + t + ", " + t + ", " + t + "]"},
          {"actuators.delay_steps",
           std::to_string(time_constant > 0.0 ? c_.conditions.actuator_delay_steps : 0)}};
}

Overrides Study::inertia(std::size_t t, double factor) const {
  const PlantParams& p = shipped_[t].scenario.plant;
  return {
      {"plant.Ix", num(factor * p.Ix)}, {"plant.Iy", num(factor * p.Iy)}, {"plant.Iz", num(factor * p.Iz)}};
}

// Table 3: the fuzzy PID against the PID on the main campaigns (positive = fuzzy PID better).
void Study::table3() {
  std::vector<const CampaignResult*> mp;
  for (const auto& cr : main_) mp.push_back(&cr);
  table3_ = averaged(mp, ControllerKind::kPid, ControllerKind::kFuzzyPid, "table3");
  std::string csv = "channel,metric,improvement_pct,ci_low,ci_high\n";
  std::ostringstream md;
  md << "# Table 3: the fuzzy gain-scheduled PID against the fixed-gain PID\n\n"
     << "Not in the paper. The average over the trajectories of the paired improvement 100 (1 - "
        "mean(fuzzy_pid) / mean(pid)) over the "
     << "held-out runs of the main campaigns; positive = the fuzzy PID better. Interval: "
     << num(100 * c_.study.confidence)
     << " % percentile interval of the joint paired bootstrap (as Tables 1-2). Table 2 = FEL against the "
        "fuzzy PID; so "
     << "Table 1 - Table 3 (roughly) is what the fuzzy PID's scheduling itself adds or takes away.\n\n"
     << "| channel | metric | fuzzy_pid vs pid (%) | interval | pairs |\n|---|---|---|---|---|\n";
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = table3_[c * 7 + m];
      csv += std::string(kTableChannels[c]) + "," + std::string(kMetricNames[m]) + "," +
             num(a.improvement_pct) + "," + num(a.ci_low) + "," + num(a.ci_high) + "\n";
      md << "| " << kTableChannels[c] << " | " << kMetricNames[m] << " | " << pct(a.improvement_pct) << " | "
         << interval(a.ci_low, a.ci_high) << " | " << a.n_pairs << " |\n";
    }
  folder_->write("table3.csv", csv);
  folder_->write("table3.md", md.str());
}

}  // namespace quadtune::study_detail

namespace quadtune::study_detail {

// A level's verdict from its three attitude RMSE intervals (FEL against the same PID).
std::string Study::level_verdict(const ConditionLevel& L) const {
  std::vector<std::string> better, worse;
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const AveragedCell& a = L.cells[ch * 7];
    if (a.ci_low > 0) better.emplace_back(kTableChannels[ch]);
    if (a.ci_high < 0) worse.emplace_back(kTableChannels[ch]);
  }
  auto names = [](const std::vector<std::string>& v) {
    std::string s;
    for (std::size_t i = 0; i < v.size(); ++i) s += (i ? (i + 1 == v.size() ? " and " : ", ") : "") + v[i];
    return s;
  };
  if (better.empty() && worse.empty()) return "no attitude RMSE difference shown";
  std::string s;
  if (!better.empty()) s = "FEL better on " + names(better) + " RMSE";
  if (!worse.empty()) s += (s.empty() ? "FEL worse on " : ", worse on ") + names(worse) + " RMSE";
  return s;
}

// The range of the per-flight paired RMSE changes of Table 1's runs (FEL against the PID), per
// attitude channel: what one flight alone would have shown.
std::string Study::per_flight_spread() const {
  std::ostringstream o;
  o << "Per flight, 100 (1 - FEL / PID) on the RMSE ranged over";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (const auto& cr : main_) {
      const int jp = cr.index_of(ControllerKind::kPid), jf = cr.index_of(ControllerKind::kFel);
      const long nc = static_cast<long>(cr.setup.settings.controllers.size());
      for (long r = 0; r < cr.runs; ++r) {
        const RunRecord& p = cr.records[static_cast<std::size_t>(r * nc + jp)];
        const RunRecord& f = cr.records[static_cast<std::size_t>(r * nc + jf)];
        if (p.status != RunStatus::kOk || f.status != RunStatus::kOk) continue;
        const double v = 100.0 * (1.0 - f.metrics.channel[kAttitudeChannels[ch]][0] /
                                            p.metrics.channel[kAttitudeChannels[ch]][0]);
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
    }
    o << (ch ? "," : "") << " " << kTableChannels[ch] << " " << pct(lo) << " .. " << pct(hi) << " %";
  }
  o << " (all trajectories); a single flight shows the sign of the mean only where such a range excludes 0.";
  return o.str();
}

// The position channels (x, y, z RMSE) where FEL moves them against the PID, per trajectory, with
// the main campaigns' BCa intervals.
void Study::readme_fel_position(std::ostringstream& o) const {
  o << "- **Position channels** (FEL against the PID, RMSE, per trajectory; FEL changes only the attitude "
       "loop, so any change here "
       "comes through it): ";
  std::vector<std::string> moved;
  for (const auto& cr : main_) {
    const int jp = cr.index_of(ControllerKind::kPid), jf = cr.index_of(ControllerKind::kFel);
    for (const auto& row : cr.comparisons) {
      if (row.baseline != jp || row.candidate != jf || row.cell.metric != 0 || row.cell.channel > kChZ)
        continue;
      const auto& x = row.result;
      if (!(x.ci_low > 0 || x.ci_high < 0)) continue;
      moved.push_back(cr.trajectory + " " + std::string(kChannelNames[row.cell.channel]) + " " +
                      pct(x.improvement_pct) + " % " + interval(x.ci_low, x.ci_high));
    }
  }
  if (moved.empty()) o << "no interval excludes 0.\n";
  for (std::size_t i = 0; i < moved.size(); ++i)
    o << (i ? "; " : "") << moved[i] << (i + 1 == moved.size() ? " (positive = FEL better).\n" : "");
}

// Table 3 in one line per channel (the PID against the fuzzy PID).
void Study::readme_table3(std::ostringstream& o) const {
  o << "- **The fuzzy PID against the PID (Table 3, `table3.md`; not in the paper)**: RMSE";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const AveragedCell& a = table3_[ch * 7];
    o << (ch ? "," : "") << " " << kTableChannels[ch] << " " << pct(a.improvement_pct) << " % "
      << interval(a.ci_low, a.ci_high);
  }
  o << " (positive = the fuzzy PID better). Table 2 compares FEL with this fuzzy PID, so where Table 3 is "
       "negative part of Table 2's "
       "FEL advantage is the fuzzy PID's deficit, not FEL's gain.\n";
}

}  // namespace quadtune::study_detail

namespace quadtune::study_detail {

// "Per trajectory (RMSE, BCa): conical roll +x [lo, hi], ..." beside an average of Tables 1-2.
std::string Study::per_trajectory_rmse(ControllerKind b, ControllerKind c) const {
  std::ostringstream o;
  o << "Per trajectory (RMSE, " << num(100 * c_.study.confidence) << " % BCa):";
  for (std::size_t t = 0; t < main_.size(); ++t) {
    const CampaignResult& cr = main_[t];
    const int jb = cr.index_of(b), jc = cr.index_of(c);
    o << (t ? ";" : "") << " " << cr.trajectory;
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (const auto& row : cr.comparisons)
        if (row.baseline == jb && row.candidate == jc && row.cell.metric == 0 &&
            row.cell.channel == kAttitudeChannels[ch])
          o << (ch ? "," : "") << " " << kTableChannels[ch] << " " << pct(row.result.improvement_pct) << " "
            << interval(row.result.ci_low, row.result.ci_high);
  }
  o << " (the average's spread between trajectories).";
  return o.str();
}

}  // namespace quadtune::study_detail
