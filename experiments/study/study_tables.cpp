// The averaged tables: averaged_improvement (experiments/study/reproduce.h, the joint paired
// bootstrap), the verdicts against the paper, Tables 1 and 2 (csv, md) and per trajectory.
#include <algorithm>
#include <sstream>

#include "experiments/study/study_internal.h"
#include "sim/rng.h"
#include "verification/statistics.h"

namespace quadtune {
// ---------------------------------------------------------------------------------------------
// The averaged tables' bootstrap

namespace {

using study_detail::kNaN;

__extension__ typedef unsigned __int128 u128;  // GCC and Clang; the product of two 64-bit words

// Uniform index in {0, ..., n-1}: Lemire (2019), exact (as verification/statistics.cpp).
std::uint64_t uniform_index(Rng& rng, std::uint64_t n) {
  u128 m = static_cast<u128>(rng.next_u64()) * n;
  std::uint64_t lo = static_cast<std::uint64_t>(m);
  if (lo < n) {
    const std::uint64_t threshold = (0 - n) % n;
    while (lo < threshold) {
      m = static_cast<u128>(rng.next_u64()) * n;
      lo = static_cast<std::uint64_t>(m);
    }
  }
  return static_cast<std::uint64_t>(m >> 64);
}

}  // namespace

std::vector<AveragedCell> averaged_improvement(std::span<const PairedStratum> strata, std::size_t n_cells,
                                               double confidence, int resamples, std::uint64_t seed) {
  if (!(confidence > 0.0 && confidence < 1.0))
    throw std::invalid_argument("averaged_improvement: confidence must lie in (0, 1)");
  if (resamples < 100) throw std::invalid_argument("averaged_improvement: resamples must be >= 100");
  std::vector<AveragedCell> out(n_cells);
  if (strata.empty() || n_cells == 0) return out;
  const std::size_t T = strata.size();
  std::vector<std::size_t> n(T);
  bool any_empty = false, any_small = false;
  for (std::size_t t = 0; t < T; ++t) {
    if (strata[t].baseline.size() != strata[t].candidate.size() || strata[t].baseline.size() % n_cells != 0)
      throw std::invalid_argument("averaged_improvement: stratum " + std::to_string(t) +
                                  " has unequal or ragged samples");
    n[t] = strata[t].baseline.size() / n_cells;
    any_empty |= n[t] == 0;
    any_small |= n[t] < 2;
  }
  auto improvement = [](double sb, double sc) { return sb == 0.0 ? kNaN : 100.0 * (1.0 - sc / sb); };
  for (std::size_t k = 0; k < n_cells; ++k) {
    long pairs = 0;
    double acc = 0.0;
    for (std::size_t t = 0; t < T; ++t) {
      double sb = 0.0, sc = 0.0;
      for (std::size_t i = 0; i < n[t]; ++i) {
        sb += strata[t].baseline[i * n_cells + k];
        sc += strata[t].candidate[i * n_cells + k];
      }
      acc += improvement(sb, sc);
      pairs += static_cast<long>(n[t]);
    }
    out[k].n_pairs = pairs;
    out[k].improvement_pct = any_empty ? kNaN : acc / static_cast<double>(T);
  }
  if (any_small) return out;
  Rng rng = Rng::for_stream(seed, "bootstrap");
  const std::size_t B = static_cast<std::size_t>(resamples);
  std::vector<double> reps(n_cells * B);  // cell-major
  std::vector<double> sb(n_cells), sc(n_cells), acc(n_cells);
  for (std::size_t b = 0; b < B; ++b) {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (std::size_t t = 0; t < T; ++t) {
      std::fill(sb.begin(), sb.end(), 0.0);
      std::fill(sc.begin(), sc.end(), 0.0);
      const double* pb = strata[t].baseline.data();
      const double* pc = strata[t].candidate.data();
      for (std::size_t j = 0; j < n[t]; ++j) {
        const std::size_t i = static_cast<std::size_t>(uniform_index(rng, n[t]));
        for (std::size_t k = 0; k < n_cells; ++k) {
          sb[k] += pb[i * n_cells + k];
          sc[k] += pc[i * n_cells + k];
        }
      }
      for (std::size_t k = 0; k < n_cells; ++k) acc[k] += improvement(sb[k], sc[k]);
    }
    for (std::size_t k = 0; k < n_cells; ++k) reps[k * B + b] = acc[k] / static_cast<double>(T);
  }
  const double lo_p = (1.0 - confidence) / 2.0, hi_p = (1.0 + confidence) / 2.0;
  for (std::size_t k = 0; k < n_cells; ++k) {
    std::span<double> r(reps.data() + k * B, B);
    if (std::any_of(r.begin(), r.end(), [](double v) { return !std::isfinite(v); })) continue;
    std::sort(r.begin(), r.end());
    out[k].ci_low = stats::quantile_sorted(r, lo_p);
    out[k].ci_high = stats::quantile_sorted(r, hi_p);
  }
  return out;
}

namespace study_detail {

Verdict verdict_of(const std::vector<AveragedCell>& cells, const PaperTable& p) {
  Verdict v;
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = cells[c * 7 + m];
      const double pv = p.pct[c][m];
      const bool same = (pv > 0 && a.ci_low > 0) || (pv < 0 && a.ci_high < 0);
      const bool opp = (pv > 0 && a.ci_high < 0) || (pv < 0 && a.ci_low > 0);
      const bool inside = a.ci_low <= pv && pv <= a.ci_high;
      if (m < kErrorMetrics) {
        v.sign += same;
        v.opposite += opp;
        v.size += inside;
      } else {
        v.iac_sign += same;
        v.iac_size += inside;
      }
    }
  return v;
}

std::vector<AveragedCell> Study::averaged(const std::vector<const CampaignResult*>& cs, ControllerKind b,
                                          ControllerKind c, const std::string& tag) const {
  std::vector<PairedStratum> strata;
  for (const CampaignResult* cr : cs) {
    const int jb = cr->index_of(b), jc = cr->index_of(c);
    const long nc = static_cast<long>(cr->setup.settings.controllers.size());
    PairedStratum st;
    for (long r = 0; r < cr->runs; ++r) {
      const RunRecord& rb = cr->records[static_cast<std::size_t>(r * nc + jb)];
      const RunRecord& rc = cr->records[static_cast<std::size_t>(r * nc + jc)];
      if (rb.status != RunStatus::kOk || rc.status != RunStatus::kOk) continue;
      std::array<double, kCells> vb{}, vc{};
      bool finite = true;
      for (std::size_t ch = 0; ch < 3; ++ch)
        for (int m = 0; m < 7; ++m) {
          vb[ch * 7 + m] = rb.metrics.channel[kAttitudeChannels[ch]][m];
          vc[ch * 7 + m] = rc.metrics.channel[kAttitudeChannels[ch]][m];
          finite = finite && std::isfinite(vb[ch * 7 + m]) && std::isfinite(vc[ch * 7 + m]);
        }
      if (!finite) continue;
      st.baseline.insert(st.baseline.end(), vb.begin(), vb.end());
      st.candidate.insert(st.candidate.end(), vc.begin(), vc.end());
    }
    strata.push_back(std::move(st));
  }
  return averaged_improvement(
      strata, kCells, c_.study.confidence, c_.study.bootstrap_resamples,
      bootstrap_seed(c_.study.bootstrap_seed, "reproduce/" + tag + "/" + ctrl(b) + "/" + ctrl(c)));
}

// Tables 1 and 2 from the main campaigns, with their per-trajectory companions.
void Study::tables(ReproduceOutcome& out) {
  std::vector<const CampaignResult*> mp;
  for (const auto& cr : main_) mp.push_back(&cr);
  table1_ = averaged(mp, ControllerKind::kPid, ControllerKind::kFel, "table1");
  table2_ = averaged(mp, ControllerKind::kFuzzyPid, ControllerKind::kFel, "table2");
  folder_->write("table1.csv", table_csv(table1_, c_.table1));
  folder_->write("table2.csv", table_csv(table2_, c_.table2));
  out.table1_md = table_md("Table 1: FEL against the fixed-gain PID", table1_, c_.table1, "pid");
  out.table2_md =
      table_md("Table 2: FEL against the fuzzy gain-scheduled PID", table2_, c_.table2, "fuzzy_pid");
  folder_->write("table1.md", out.table1_md);
  folder_->write("table2.md", out.table2_md);
  folder_->write("table1_by_trajectory.csv",
                by_trajectory(main_, ControllerKind::kPid, ControllerKind::kFel, c_.table1, false));
  folder_->write("table2_by_trajectory.csv",
                by_trajectory(main_, ControllerKind::kFuzzyPid, ControllerKind::kFel, c_.table2, false));
  folder_->write("table1_by_trajectory.md",
                by_trajectory(main_, ControllerKind::kPid, ControllerKind::kFel, c_.table1, true));
  folder_->write("table2_by_trajectory.md",
                by_trajectory(main_, ControllerKind::kFuzzyPid, ControllerKind::kFel, c_.table2, true));
}

std::string Study::table_csv(const std::vector<AveragedCell>& cells, const PaperTable& p) const {
  std::string out = "channel,metric,improvement_pct,ci_low,ci_high,paper_pct,paper_inside_ci\n";
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = cells[c * 7 + m];
      const double pv = p.pct[c][m];
      out += std::string(kTableChannels[c]) + "," + std::string(kMetricNames[m]) + "," +
             num(a.improvement_pct) + "," + num(a.ci_low) + "," + num(a.ci_high) + "," + num(pv) + "," +
             (a.ci_low <= pv && pv <= a.ci_high ? "true" : "false") + "\n";
    }
  return out;
}

std::string Study::table_md(const std::string& title, const std::vector<AveragedCell>& cells,
                            const PaperTable& p, const std::string& versus) const {
  std::ostringstream o;
  o << "# " << title << "\n\n";
  o << "FEL against " << versus << ": the average over the trajectories (";
  for (std::size_t t = 0; t < traj_.size(); ++t) o << (t ? ", " : "") << traj_[t];
  o << ") of the paired improvement 100 (1 - mean(FEL) / mean(" << versus
    << ")) over held-out runs; positive = FEL better (the paper's sign). Interval: "
    << num(100 * c_.study.confidence) << " % percentile interval of a joint paired bootstrap ("
    << c_.study.bootstrap_resamples
    << " replicates; runs resampled within each trajectory, the same draws for every cell). Paper: "
    << p.source << ".\n\n";
  o << "| channel | metric | ours (%) | " << num(100 * c_.study.confidence)
    << " % interval | paper (%) | paper inside | pairs |\n";
  o << "|---|---|---|---|---|---|---|\n";
  for (std::size_t c = 0; c < 3; ++c)
    for (std::size_t m = 0; m < 7; ++m) {
      const AveragedCell& a = cells[c * 7 + m];
      const double pv = p.pct[c][m];
      o << "| " << kTableChannels[c] << " | " << kMetricNames[m] << " | " << pct(a.improvement_pct) << " | "
        << interval(a.ci_low, a.ci_high) << " | " << pct(pv) << " | "
        << (a.ci_low <= pv && pv <= a.ci_high ? "yes" : "no") << " | " << a.n_pairs << " |\n";
    }
  return o.str();
}

std::string Study::by_trajectory(const std::vector<CampaignResult>& cs, ControllerKind b, ControllerKind c,
                                 const PaperTable& p, bool markdown) const {
  std::ostringstream o;
  if (markdown) {
    o << "# FEL against " << ctrl(b) << ", per trajectory\n\n"
      << "Paired improvement 100 (1 - mean(fel) / mean(" << ctrl(b)
      << ")) over the held-out runs ok for both, with its " << num(100 * c_.study.confidence)
      << " % BCa interval and Wilcoxon signed-rank p-value (as the trajectory's comparison.csv). "
      << "The paper gives only the average over the trajectories; its value is shown beside each for "
         "reference.\n\n";
    o << "| trajectory | channel | metric | ours (%) | interval | paper avg (%) | paper inside | pairs | p "
         "|\n|---|---|---|---|---|---|---|---|---|\n";
  } else {
    o << "trajectory,channel,metric,improvement_pct,ci_low,ci_high,paper_pct,paper_inside_ci,n_pairs,p_"
         "value\n";
  }
  for (const auto& cr : cs) {
    const int jb = cr.index_of(b), jc = cr.index_of(c);
    for (std::size_t ch = 0; ch < 3; ++ch)
      for (int m = 0; m < 7; ++m) {
        const ComparisonRow* row = nullptr;
        for (const auto& r : cr.comparisons)
          if (r.baseline == jb && r.candidate == jc && r.cell.channel == kAttitudeChannels[ch] &&
              r.cell.metric == m)
            row = &r;
        if (!row) throw std::logic_error("reproduce: missing comparison row");
        const auto& x = row->result;
        const double pv = p.pct[ch][static_cast<std::size_t>(m)];
        const bool inside = x.ci_low <= pv && pv <= x.ci_high;
        if (markdown)
          o << "| " << cr.trajectory << " | " << kTableChannels[ch] << " | "
            << kMetricNames[static_cast<std::size_t>(m)] << " | " << pct(x.improvement_pct) << " | "
            << interval(x.ci_low, x.ci_high) << " | " << pct(pv) << " | " << (inside ? "yes" : "no") << " | "
            << x.n_pairs << " | " << g4(x.p_value) << " |\n";
        else
          o << cr.trajectory << "," << kTableChannels[ch] << "," << kMetricNames[static_cast<std::size_t>(m)]
            << "," << num(x.improvement_pct) << "," << num(x.ci_low) << "," << num(x.ci_high) << ","
            << num(pv) << "," << (inside ? "true" : "false") << "," << x.n_pairs << "," << num(x.p_value)
            << "\n";
      }
  }
  return o.str();
}

}  // namespace study_detail
}  // namespace quadtune
