// The conditions (step 4): FEL against the same PID as (a) the noise, (b) the tuned PID's gains
// scaled down, (c) FEL's learning rate, (d) the noise with both re-tuned, (e) the experiment files'
// hand-set gains scaled down, change ((f)-(k): study_model_error.cpp); conditions.csv,
// conditions_by_trajectory.csv, conditions.md and a figure per factor.
#include <sstream>

#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "experiments/study/study_internal.h"

namespace quadtune::study_detail {

void Study::run_conditions() {
  pid_base_.assign(traj_.size(), {});
  fel_base_.assign(traj_.size(), {});
  for (std::size_t i = 0; i < traj_.size(); ++i) {
    pid_base_[i] = main_over_[i][0];
    fel_base_[i] = main_over_[i][2];
  }
  noise_conditions();  // (a)
  {                    // (b) this study's tuned PID, weakened
    std::vector<const Scenario*> from;
    for (const auto& st : pid_) from.push_back(&st.best);
    gain_sweep("pid_gain_scale", c_.conditions.gain_scales, from, pid_base_, fel_base_);
  }
  learning_rate_conditions();  // (c)
  retuned_noise_conditions();  // (d)
  {  // (e) the experiment files as shipped (hand-set gains, not tuned here), weakened
    std::vector<const Scenario*> from;
    for (const auto& e : shipped_) from.push_back(&e.scenario);
    gain_sweep("shipped_pid_gain_scale", c_.conditions.shipped_gain_scales, from,
               std::vector<Overrides>(traj_.size()), std::vector<Overrides>(traj_.size()));
  }
  model_error_conditions();  // (f)-(k), study_model_error.cpp
  label_ = step("conditions: tables and figures");
  report("");
  if (root()) conditions_outputs();
}

// (a) the noise std at each level, both controllers as tuned.
void Study::noise_conditions() {
  for (double l : c_.conditions.noise_levels) {
    std::vector<Overrides> p = pid_base_, f = fel_base_;
    for (std::size_t i = 0; i < traj_.size(); ++i) {
      p[i] = merged(p[i], noise(l));
      f[i] = merged(f[i], noise(l));
    }
    levels_.push_back(condition_level("noise_std", l, p, f, ""));
  }
}

// A gain sweep: every PID gain of `from` x the level, for the PID and for FEL's feedback part;
// it stops after the first level at which the PID diverges in gain_stop_failure_rate of the runs.
void Study::gain_sweep(const std::string& factor, const std::vector<double>& scales,
                       const std::vector<const Scenario*>& from, const std::vector<Overrides>& pbase,
                       const std::vector<Overrides>& fbase) {
  const long T = static_cast<long>(traj_.size());
  for (std::size_t li = 0; li < scales.size(); ++li) {
    std::vector<Overrides> p = pbase, f = fbase;
    for (std::size_t i = 0; i < traj_.size(); ++i) {
      p[i] = merged(p[i], scaled_pid(*from[i], scales[li]));
      f[i] = merged(f[i], scaled_pid(*from[i], scales[li]));
    }
    levels_.push_back(condition_level(factor, scales[li], p, f, ""));
    const ConditionLevel& L = levels_.back();
    if (static_cast<double>(L.pid_failures) >=
        c_.conditions.gain_stop_failure_rate * static_cast<double>(L.runs)) {
      for (std::size_t k = li + 1; k < scales.size(); ++k) {
        skipped_[factor].push_back(scales[k]);
        total_ -= T * campaign_units(c_.conditions.runs, kPidFel);
        stages_ -= static_cast<int>(T);
      }
      break;
    }
  }
}

// (c) FEL's tuned learning rates x each multiplier (clipped at 1), the PID as tuned.
void Study::learning_rate_conditions() {
  for (double m : c_.conditions.learning_rate_multipliers) {
    std::vector<Overrides> f = fel_base_;
    bool clipped = false;
    for (std::size_t i = 0; i < traj_.size(); ++i) f[i] = merged(f[i], scaled_learning_rate(i, m, &clipped));
    levels_.push_back(
        condition_level("fel_learning_rate_scale", m, pid_base_, f, clipped ? "clipped at 1" : ""));
  }
}

// (d) the noise std at each level with the PID, then FEL on it, re-tuned there.
void Study::retuned_noise_conditions() {
  for (double l : c_.conditions.retune_noise_levels) {
    std::vector<Overrides> p(traj_.size()), f(traj_.size());
    for (std::size_t i = 0; i < traj_.size(); ++i) {
      if (is_base_noise(l, shipped_[i].scenario)) {  // the main study's tuning is exactly this one
        p[i] = pid_base_[i];
        f[i] = fel_base_[i];
        continue;
      }
      const fs::path& file = c_.study.experiments[i];
      const std::string d = "tuning/retuned_noise_std-" + num(l) + "/" + traj_[i] + "/";
      const Overrides base = merged(pos_, noise(l));
      const TunedStage sp = tune_stage(traj_[i] + " pid at noise " + num(l), d + "pid", file,
                                       ControllerKind::kPid, "pid", c_.conditions.retune_budget, base);
      const TunedStage sf =
          tune_stage(traj_[i] + " fel at noise " + num(l), d + "fel", file, ControllerKind::kFel, "fel",
                     c_.conditions.retune_budget, merged(base, sp.tuned));
      p[i] = merged(base, sp.tuned);
      f[i] = merged(merged(base, sp.tuned), sf.tuned);
    }
    levels_.push_back(condition_level("retuned_noise_std", l, p, f, ""));
  }
}

// Every PID gain of `from` x s, as overrides.
Overrides Study::scaled_pid(const Scenario& from, double s) {
  Overrides o;
  for (const char* axis : {"phi", "theta", "psi"})
    for (const char* g : {"kp", "ki", "kd"}) {
      const std::string key = std::string("attitude.pid.") + axis + "." + g;
      o.emplace_back(key, num(s * get_number(from, parse_key_ref(key))));
    }
  return o;
}

Overrides Study::scaled_learning_rate(std::size_t t, double m, bool* clipped) const {
  std::string v = "[";
  for (int i = 0; i < 3; ++i) {
    const double lr =
        m * get_number(fel_[t].best, parse_key_ref("attitude.fel.learning_rate[" + std::to_string(i) + "]"));
    if (lr > 1.0) *clipped = true;
    v += (i ? ", " : "") + num(std::min(1.0, lr));  // the key's range: eta in [0, 1] (paper)
  }
  return {{"attitude.fel.learning_rate", v + "]"}};
}

ConditionLevel Study::condition_level(const std::string& factor, double level,
                                      const std::vector<Overrides>& pid, const std::vector<Overrides>& fel,
                                      const std::string& note, const LevelOptions& opt) {
  ConditionLevel L;
  L.factor = factor;
  L.level = level;
  L.level_text = opt.level_text;
  L.fel_arm = opt.arm;
  L.note = note;
  std::vector<CampaignResult> cs;
  const std::vector<ControllerKind> kinds = {ControllerKind::kPid, ControllerKind::kFel};
  const long runs = opt.runs > 0 ? opt.runs : c_.conditions.runs;
  const std::string name = factor + "/" + L.label() + (opt.arm == "tuned" ? "" : "-" + opt.arm);
  for (std::size_t t = 0; t < traj_.size(); ++t) {
    const std::string dir = "conditions/" + name + "/" + traj_[t];
    cs.push_back(campaign(name + " " + traj_[t], dir, t, kinds, {pid[t], fel[t]}, runs,
                          c_.conditions.runs_csv, opt.prior));
  }
  std::vector<const CampaignResult*> ptrs;
  for (const auto& cr : cs) {
    ptrs.push_back(&cr);
    L.runs += cr.runs;
    L.pid_failures += cr.failures(ControllerKind::kPid);
    L.fel_failures += cr.failures(ControllerKind::kFel);
    for (const auto& row : cr.comparisons) {
      const int ch = row.cell.channel;
      if (ch < kChPhi) continue;
      L.by_trajectory_csv += factor + "," + L.label() + "," + cr.trajectory + "," +
                             kTableChannels[static_cast<std::size_t>(ch - kChPhi)] + "," +
                             std::string(kMetricNames[row.cell.metric]) + "," +
                             std::to_string(row.result.n_pairs);
      for (double v : {row.result.improvement_pct, row.result.ci_low, row.result.ci_high, row.result.p_value})
        L.by_trajectory_csv += "," + num(v);
      L.by_trajectory_csv += "," + std::to_string(cr.runs) + "," +
                             std::to_string(cr.failures(ControllerKind::kPid)) + "," +
                             std::to_string(cr.failures(ControllerKind::kFel)) + "," + L.fel_arm + "\n";
    }
  }
  // The bootstrap stream of the tuned arm keeps its old name, so the conditions (a)-(e) keep their bytes.
  if (root()) L.cells = averaged(ptrs, ControllerKind::kPid, ControllerKind::kFel, "conditions/" + name);
  return L;
}

Study::Figure Study::condition_figure(const std::string& factor, const std::string& xlabel,
                                      const std::vector<const ConditionLevel*>& levels) {
  const std::string dat = ".conditions_" + factor + ".dat", png = "conditions_" + factor + ".png";
  std::string d = "# index level, then per channel (roll pitch yaw): RMSE pct lo hi, IAC pct lo hi\n";
  std::string xt;
  for (std::size_t i = 0; i < levels.size(); ++i) {
    d += std::to_string(i) + " " + std::to_string(i);
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (int m : {0, 6}) {
        const AveragedCell& a = levels[i]->cells[ch * 7 + static_cast<std::size_t>(m)];
        d += " " + num(a.improvement_pct) + " " + num(a.ci_low) + " " + num(a.ci_high);
      }
    d += "\n";
    const std::string arm = levels[i]->fel_arm == "tuned" ? "" : " " + levels[i]->fel_arm;
    xt += (i ? ", " : "") + std::string("'") + levels[i]->label() + arm + "' " + std::to_string(i);
  }
  write_text_atomic(folder_->path(dat), d);
  std::string s = png_terminal(png, 1000, 1100);
  s += "set datafile missing 'nan'\nset grid\nset key outside right top\nset termoption noenhanced\n";
  s += "set xtics (" + xt +
       ")\nset xrange [-0.5:" + std::to_string(static_cast<double>(levels.size()) - 0.5) + "]\n";
  s += "set xlabel '" + xlabel + "'\n";
  s += "set multiplot layout 3,1 title 'FEL against the same PID: paired improvement averaged over the "
       "trajectories, " +
       num(100 * c_.study.confidence) + " % bands (" + factor + ")'\n";
  for (std::size_t ch = 0; ch < 3; ++ch) {
    const int base = 3 + static_cast<int>(ch) * 6;
    auto col = [](int i) { return std::to_string(i); };
    s += "set title '" + std::string(kTableChannels[ch]) + "'\nset ylabel 'improvement (%)'\n";
    s += "plot '" + dat + "' using 1:" + col(base + 1) + ":" + col(base + 2) +
         " with filledcurves fc rgb '#2ca02c' fs transparent solid 0.25 noborder title 'RMSE interval', \\\n";
    s += "     '' using 1:" + col(base) + ":" + col(base + 1) + ":" + col(base + 2) +
         " with yerrorlines lc rgb '#2ca02c' lw 2 pt 7 title 'RMSE', \\\n";
    s += "     '' using 1:" + col(base + 4) + ":" + col(base + 5) +
         " with filledcurves fc rgb '#8c564b' fs transparent solid 0.15 noborder title 'IAC interval', \\\n";
    s += "     '' using 1:" + col(base + 3) + ":" + col(base + 4) + ":" + col(base + 5) +
         " with yerrorlines lc rgb '#8c564b' lw 1 pt 5 title 'IAC (control effort)', \\\n";
    s += "     " + num(c_.table1.pct[ch][0]) +
         " with lines dt 2 lw 2 lc rgb '#000000' title 'paper Table 1 RMSE', \\\n";
    s += "     " + num(c_.table1.pct[ch][6]) +
         " with lines dt 3 lw 1 lc rgb '#8c564b' title 'paper Table 1 IAC', \\\n";
    s += "     0 with lines lw 1 lc rgb '#7f7f7f' notitle\n";
  }
  s += "unset multiplot\n";
  return {dat, png, s};
}

void Study::draw_figures_here(const std::vector<Figure>& figures) {
  std::vector<std::string> scripts;
  for (const auto& f : figures) scripts.push_back(f.script);
  const std::vector<std::string> errors = run_gnuplot_batch(folder_->path(""), scripts);
  for (std::size_t i = 0; i < figures.size(); ++i) {
    std::error_code ec;
    fs::remove(folder_->path(figures[i].data), ec);
    if (errors[i].empty())
      folder_->add(figures[i].png);
    else
      figure_errors_.push_back(figures[i].png + ": " + errors[i]);
  }
}

void Study::conditions_outputs() {
  std::string csv =
      "factor,level,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,runs,baseline_failures,candidate_"
      "failures,fel_arm\n";
  std::string by =
      "factor,level,trajectory,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value,runs,baseline_"
      "failures,candidate_failures,fel_arm\n";
  for (const auto& L : levels_) {
    for (std::size_t c = 0; c < 3; ++c)
      for (std::size_t m = 0; m < 7; ++m) {
        const AveragedCell& a = L.cells[c * 7 + m];
        csv += L.factor + "," + L.label() + "," + kTableChannels[c] + "," + std::string(kMetricNames[m]) +
               "," + std::to_string(a.n_pairs) + "," + num(a.improvement_pct) + "," + num(a.ci_low) + "," +
               num(a.ci_high) + "," + std::to_string(L.runs) + "," + std::to_string(L.pid_failures) + "," +
               std::to_string(L.fel_failures) + "," + L.fel_arm + "\n";
      }
    by += L.by_trajectory_csv;
  }
  folder_->write("conditions.csv", csv);
  folder_->write("conditions_by_trajectory.csv", by);

  std::ostringstream md;
  md << "# Conditions: when does FEL beat the PID it is built on?\n\n"
     << "FEL's paired improvement over the same PID (positive = FEL better), averaged over the trajectories, "
        "with "
     << num(100 * c_.study.confidence)
     << " % percentile intervals of the joint paired bootstrap (as Table 1); " << c_.conditions.runs
     << " held-out runs per controller and trajectory at every level. `sign`: error cells (of 18: roll, "
        "pitch, yaw x RMSE .. ITSE) "
     << "whose interval lies on the paper's side of 0; `opposite`: on the other side; `size`: cells whose "
        "interval holds the paper's "
     << "Table 1 value. Failures: diverged runs of PID / FEL, pooled over the trajectories.\n\n";
  std::vector<Figure> figures;
  for (const auto& f : kFactors) {
    std::vector<const ConditionLevel*> ls;
    for (const auto& L : levels_)
      if (L.factor == f.name) ls.push_back(&L);
    if (ls.empty()) continue;
    md << "## " << f.name << "\n\n"
       << f.what << ".\n\n![" << f.name << "](conditions_" << f.name << ".png)\n\n";
    md << "| level | FEL arm | roll RMSE | pitch RMSE | yaw RMSE | roll IAC | pitch IAC | yaw IAC | sign | "
          "opposite | size | failures PID / FEL (of runs) |\n";
    md << "|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const ConditionLevel* L : ls) {
      const Verdict v = verdict_of(L->cells, c_.table1);
      md << "| " << L->label() << (L->note.empty() ? "" : " (" + L->note + ")") << " | " << L->fel_arm;
      for (int m : {0, 6})
        for (std::size_t ch = 0; ch < 3; ++ch) {
          const AveragedCell& a = L->cells[ch * 7 + static_cast<std::size_t>(m)];
          md << " | " << pct(a.improvement_pct) << " " << interval(a.ci_low, a.ci_high);
        }
      md << " | " << v.sign << " | " << v.opposite << " | " << v.size << " | " << L->pid_failures << " / "
         << L->fel_failures << " (" << L->runs << ") |\n";
    }
    if (skipped_.count(f.name)) {
      md << "\nNot flown (the PID's failure rate reached " << num(c_.conditions.gain_stop_failure_rate)
         << " at the previous level):";
      for (double s : skipped_.at(f.name)) md << " " << num(s);
      md << ".\n";
    }
    md << "\n";
    if (!ls.empty()) figures.push_back(condition_figure(f.name, f.xlabel, ls));
  }
  draw_figures_here(figures);
  md << "Every cell of every level: `conditions.csv`; per trajectory with BCa intervals and p-values: "
        "`conditions_by_trajectory.csv`; "
        "each campaign's summary.csv and comparison.csv: `conditions/<factor>/<level>/<trajectory>/`.\n";
  folder_->write("conditions.md", md.str());
}

}  // namespace quadtune::study_detail
