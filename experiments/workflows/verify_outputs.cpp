// `quadtune verify`'s files (experiments/workflows/verify_run.h, docs/outputs.md "verify"):
// runs.csv, summary.csv, comparison.csv, the re-flown time series, metrics.png and
// improvements.png, report.md and the manifest's verify part.
#include "experiments/workflows/verify_run.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <map>
#include <sstream>

#include <omp.h>

#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "experiments/workflows/verify_internal.h"

namespace quadtune {
namespace fs = std::filesystem;
using verify_detail::ctrl_name;
using verify_detail::g;
using verify_detail::join;
using verify_detail::pct;

// ---------------------------------------------------------------------------------------------
// Files

void write_runs_csv(const fs::path& path, const VerifySetup& s, std::span<const RunRecord> records,
                    long runs) {
  AtomicFile f(path);
  std::string buf =
      "run,controller,seed,mass_factor,status,channel,metric,value,weight_change_time,t_end,prior_flights,"
      "prior_learning,"
      "prior_diverged\n";
  const long n_prior = s.settings.prior.count;
  const std::string prior_learning(to_string(s.settings.prior.learning));
  const long nc = static_cast<long>(s.settings.controllers.size());
  const auto cells = metric_cells();
  for (long i = 0; i < runs * nc; ++i) {
    const RunRecord& r = records[static_cast<std::size_t>(i)];
    std::string head = std::to_string(r.draw.run) + "," + ctrl_name(s, r.controller) + "," +
                       std::to_string(r.draw.seed) + ",";
    append_number(head, r.draw.mass_factor);
    head += ",";
    head += to_string(r.status);
    head += ",";
    std::string tail = ",";
    append_number(tail, r.draw.weight_change_time);
    tail += ",";
    append_number(tail, r.t_end);
    // FEL alone carries anything from a prior flight: the others' held-out flights are flown alone.
    const bool is_fel =
        s.settings.controllers[static_cast<std::size_t>(r.controller)] == ControllerKind::kFel;
    tail += "," + std::to_string(is_fel ? n_prior : 0) + "," +
            (is_fel ? prior_learning : std::string("none")) + "," + std::to_string(r.prior_diverged) + "\n";
    const bool ok = r.status == RunStatus::kOk;
    for (const auto& cell : cells) {
      buf += head;
      buf += kChannelNames[cell.channel];
      buf += ',';
      buf += kMetricNames[cell.metric];
      buf += ',';
      append_number(buf, ok ? r.metrics.channel[cell.channel][cell.metric] : stats::kNaN);
      buf += tail;
    }
    if (buf.size() > (1u << 20)) {
      f.write(buf);
      buf.clear();
    }
  }
  f.write(buf);
  f.commit();
}

std::string summary_csv(const VerifySetup& s, std::span<const SummaryRow> rows) {
  std::string out = "controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method,confidence\n";
  for (const auto& r : rows) {
    out += ctrl_name(s, r.controller) + ",";
    if (r.metric == kFailureRateMetric)
      out += "all,failure_rate,";
    else
      out += std::string(kChannelNames[r.channel]) + "," + std::string(kMetricNames[r.metric]) + ",";
    out += std::to_string(r.n) + ",";
    for (double v : {r.mean, r.std, r.ci_low, r.ci_high}) {
      append_number(out, v);
      out += ',';
    }
    out += r.method;
    out += ',';
    append_number(out, s.settings.confidence);
    out += '\n';
  }
  return out;
}

std::string comparison_csv(const VerifySetup& s, std::span<const ComparisonRow> rows) {
  std::string out = "baseline,candidate,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value\n";
  for (const auto& r : rows) {
    out += ctrl_name(s, r.baseline) + "," + ctrl_name(s, r.candidate) + "," +
           std::string(kChannelNames[r.cell.channel]) + "," + std::string(kMetricNames[r.cell.metric]) + "," +
           std::to_string(r.result.n_pairs);
    for (double v : {r.result.improvement_pct, r.result.ci_low, r.result.ci_high, r.result.p_value}) {
      out += ',';
      append_number(out, v);
    }
    out += '\n';
  }
  return out;
}

namespace {
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
bool same_metrics(const Metrics& a, const Metrics& b) {
  for (int ch = 0; ch < kNumChannels; ++ch)
    for (int m = 0; m < 7; ++m)
      if (!same_bits(a.channel[ch][m], b.channel[ch][m])) return false;
  return a.rows == b.rows;
}
}  // namespace

void write_timeseries(OutputFolder& folder, const VerifySetup& s, std::span<const RunRecord> records,
                      int threads) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  const long n = static_cast<long>(s.save_timeseries.size()) * nc;
  std::vector<std::string> names(static_cast<std::size_t>(n)), errors(static_cast<std::size_t>(n));
  for (long i = 0; i < n; ++i) {
    const long run = s.save_timeseries[static_cast<std::size_t>(i / nc)];
    names[static_cast<std::size_t>(i)] =
        "runs/" + std::to_string(run) + "-" + ctrl_name(s, static_cast<int>(i % nc));
    std::error_code ec;
    fs::create_directories(folder.path(names[static_cast<std::size_t>(i)]), ec);
    if (ec)
      throw std::runtime_error(folder.shown(names[static_cast<std::size_t>(i)]).string() +
                               ": cannot create: " + ec.message());
  }
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads > 0 ? threads : omp_get_max_threads())
  for (long i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    try {
      const long run = s.save_timeseries[ui / static_cast<std::size_t>(nc)];
      const int j = static_cast<int>(i % nc);
      const RunRecord& rec = records[static_cast<std::size_t>(run * nc + j)];
      TimeseriesCsvSink sink(folder.path(names[ui] + "/timeseries.csv"));
      const RunResult res =
          fly_after_prior(run_scenario(s.settings, s.bases[static_cast<std::size_t>(j)], rec.draw),
                          s.settings.prior, nullptr, &sink);
      sink.commit();
      if (res.status != rec.status || !same_metrics(res.metrics, rec.metrics))
        errors[ui] =
            names[ui] + ": the re-flown run does not reproduce the campaign's metrics (internal error)";
    } catch (const std::exception& e) {
      errors[ui] = names[ui] + ": " + e.what();
    }
  }
  for (const auto& e : errors)
    if (!e.empty()) throw std::runtime_error(e);
  for (const auto& nm : names) folder.add(nm + "/timeseries.csv");
}

namespace {
const char* colour_of(ControllerKind k) {
  switch (k) {
    case ControllerKind::kPid: return "#1f77b4";
    case ControllerKind::kFuzzyPid: return "#ff7f0e";
    case ControllerKind::kFel: return "#2ca02c";
  }
  return "#000000";
}
const char* unit_of(int channel) { return channel <= kChZ ? "m" : "rad"; }

void remove_quietly(const fs::path& p) {
  std::error_code ec;
  fs::remove(p, ec);
}

// metrics.png's script; writes its data file .metrics.dat (one row per run; column 1 + j * 6 +
// c + 1 is controller j's RMSE on channel c).
std::string metrics_script(const fs::path& dir, const VerifySetup& s, std::span<const RunRecord> records,
                           long runs) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  std::string dat = "# run, then RMSE per controller and channel (quadtune verify); nan = diverged\n";
  for (long r = 0; r < runs; ++r) {
    dat += std::to_string(r);
    for (long j = 0; j < nc; ++j) {
      const RunRecord& rec = records[static_cast<std::size_t>(r * nc + j)];
      for (int ch = 0; ch < kNumChannels; ++ch) {
        dat += ' ';
        append_number(dat, rec.status == RunStatus::kOk ? rec.metrics.channel[ch].rmse : stats::kNaN);
      }
    }
    dat += '\n';
  }
  write_text_atomic(dir / ".metrics.dat", dat);  // a data file for gnuplot only: not an output
  std::string xt;
  for (long j = 0; j < nc; ++j)
    xt +=
        (j ? ", " : "") + std::string("'") + ctrl_name(s, static_cast<int>(j)) + "' " + std::to_string(j + 1);
  std::string sc = png_terminal("metrics.png", 1200, 760);
  sc +=
      "set termoption noenhanced\nset datafile missing 'nan'\nset style fill solid 0.35 border -1\nset style "
      "boxplot outliers pointtype 7\n";
  sc += "set pointsize 0.4\nunset key\nset grid ytics\nset xtics (" + xt +
        ")\nset xrange [0.4:" + std::to_string(nc) + ".6]\n";
  sc +=
      "set multiplot layout 2,3 title 'RMSE of every run by controller and channel (box: quartiles; "
      "whiskers: 1.5 IQR; " +
      std::to_string(runs) + " runs)'\n";
  for (int ch = 0; ch < kNumChannels; ++ch) {
    sc +=
        "set title '" + std::string(kChannelNames[ch]) + "'\nset ylabel 'RMSE (" + unit_of(ch) + ")'\nplot ";
    for (long j = 0; j < nc; ++j) {
      const long col = 2 + j * kNumChannels + ch;
      sc += std::string(j ? ", " : "") + "'.metrics.dat' using (" + std::to_string(j + 1) +
            "):" + std::to_string(col) + " with boxplot lc rgb '" +
            colour_of(s.settings.controllers[static_cast<std::size_t>(j)]) + "'";
    }
    sc += "\n";
  }
  sc += "unset multiplot\nunset output\nreset\n";
  return sc;
}

// improvements.png's script; writes its data file .improvements.dat (one block per pair, gnuplot
// index, one row per channel: RMSE improvement).
std::string improvements_script(const fs::path& dir, const VerifySetup& s,
                                std::span<const ComparisonRow> comparisons) {
  std::string idat =
      "# channel index, improvement_pct, ci_low, ci_high of RMSE; one block per (baseline, candidate)\n";
  std::vector<std::pair<int, int>> pairs;
  for (const auto& row : comparisons) {
    if (row.cell.metric != 0) continue;
    if (pairs.empty() || pairs.back() != std::make_pair(row.baseline, row.candidate)) {
      if (!pairs.empty()) idat += "\n\n";
      pairs.emplace_back(row.baseline, row.candidate);
    }
    idat += std::to_string(row.cell.channel + 1) + ' ';
    for (double v : {row.result.improvement_pct, row.result.ci_low, row.result.ci_high}) {
      append_number(idat, v);
      idat += ' ';
    }
    idat.back() = '\n';
  }
  write_text_atomic(dir / ".improvements.dat", idat);
  std::string ct;
  for (int ch = 0; ch < kNumChannels; ++ch)
    ct +=
        (ch ? ", " : "") + std::string("'") + std::string(kChannelNames[ch]) + "' " + std::to_string(ch + 1);
  std::string is = png_terminal("improvements.png", std::max(500, 420 * static_cast<int>(pairs.size())), 520);
  is += "set termoption noenhanced\nset datafile missing 'nan'\nunset key\nset grid ytics\nset xtics (" + ct +
        ")\nset xrange [0.5:6.5]\n";
  is += "set ylabel 'RMSE improvement (%), positive = candidate better'\n";
  is += "set multiplot layout 1," + std::to_string(pairs.size()) +
        " title 'Paired RMSE improvement of candidate over baseline, " + g(100 * s.settings.confidence, 3) +
        " % BCa intervals'\n";
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    is += "set title '" + ctrl_name(s, pairs[p].first) + " -> " + ctrl_name(s, pairs[p].second) + "'\n";
    is += "plot 0 with lines dt 2 lc rgb '#808080', '.improvements.dat' index " + std::to_string(p) +
          " using 1:2:3:4 with yerrorbars pt 7 ps 0.8 lw 1.5 lc rgb '" +
          colour_of(s.settings.controllers[static_cast<std::size_t>(pairs[p].second)]) + "'\n";
  }
  is += "unset multiplot\n";
  return is;
}

// Runs gnuplot on `script` in `dir`, then removes the data files.
FiguresResult draw_script(const fs::path& dir, const std::string& script,
                          const std::vector<std::string>& pngs) {
  std::string err = run_gnuplot(dir, script);
  remove_quietly(dir / ".metrics.dat");
  remove_quietly(dir / ".improvements.dat");
  if (!err.empty()) return FiguresResult{join(pngs, ", ") + ": " + err, {}};
  return FiguresResult{"", pngs};
}

}  // namespace

FiguresResult draw_verify_figures(const fs::path& dir, const VerifySetup& s,
                                  std::span<const RunRecord> records, long runs,
                                  std::span<const ComparisonRow> comparisons) {
  // Both figures in one gnuplot process (its start-up is most of a figure's cost).
  const std::string sc = metrics_script(dir, s, records, runs);
  if (comparisons.empty()) return draw_script(dir, sc, {"metrics.png"});
  return draw_script(dir, sc + improvements_script(dir, s, comparisons), {"metrics.png", "improvements.png"});
}

namespace {

// report.md's header and settings table, ending with why the campaign stopped.
void report_settings(std::ostringstream& r, const VerifySetup& s, const CampaignOutcome& o,
                     const std::vector<std::string>& names, const std::string& conf,
                     const std::string& command) {
  const CampaignSettings& c = s.settings;
  const long nc = static_cast<long>(c.controllers.size());
  r << "# quadtune verify: " << s.experiments.front().name << ", " << join(names, ", ") << "\n\n";
  r << "Command: `" << command << "`\n\n";
  r << "Monte Carlo campaign of " << o.runs << " runs per controller (" << o.runs * nc
    << " flights), common random numbers: "
    << "every controller flies run i with the same seed, mass factor, weight-change time and "
       "disturbances.\n\n";
  r << "## Settings\n\n";
  r << "| setting | value |\n|---|---|\n";
  r << "| experiment | `" << s.experiments.front().path.string() << "` |\n";
  for (long j = 0; j < nc; ++j)
    r << "| configuration of " << names[static_cast<std::size_t>(j)] << " | sha256 `"
      << s.experiments[static_cast<std::size_t>(j)].config_sha256.substr(0, 16) << "…`"
      << (s.params_for[static_cast<std::size_t>(j)].empty()
              ? ""
              : ", --params-for `" + s.params_for[static_cast<std::size_t>(j)].string() + "`")
      << " |\n";
  r << "| campaign seed | " << c.seed << " (run i: seed = derive_seed(" << c.seed << ", i), sim/rng.h) |\n";
  r << "| runs | " << o.runs << " (asked: " << c.runs;
  if (c.until_halfwidth > 0.0)
    r << ", then batches until half-width < " << g(c.until_halfwidth) << " |mean|, at most " << c.max_runs;
  r << "; batches of " << c.batch << ") |\n";
  r << "| mass factor (true / nominal) | " << c.mass.describe() << ", stream `mass_draw` |\n";
  r << "| weight-change time | "
    << (c.weight_change_time.uniform
            ? "uniform in [" + g(c.weight_change_time.lo) + ", " + g(c.weight_change_time.hi) +
                  "] s, stream `mass_draw`"
            : "fixed, the experiment's " + g(s.bases.front().weight_change.time_s) + " s")
    << (s.bases.front().weight_change.enabled ? "" : " (weight change disabled)") << " |\n";
  r << "| measurement noise | "
    << (c.noise && s.bases.front().noise.enabled ? "on, stds x " + g(c.noise_scale) : std::string("off"))
    << " (stream `measurement_noise`) |\n";
  r << "| disturbances | " << (c.disturbances && s.bases.front().disturbances_enabled ? "on" : "off")
    << " |\n";
  r << "| prior flights | " << prior_flights_text(c.prior) << " |\n";
  r << "| confidence | " << conf << " |\n";
  r << "| intervals | "
    << (c.ci == CiMethod::kT     ? "Student t"
        : c.ci == CiMethod::kBca ? "BCa bootstrap"
                                 : "Student t and BCa bootstrap")
    << " on each mean; BCa with " << c.bootstrap_resamples << " resamples |\n";
  r << "| bootstrap seeds | per cell: splitmix64(" << c.seed
    << " xor fnv1a64(\"summary/<controller>/<channel>/<metric>\" or "
       "\"compare/<baseline>/<candidate>/<channel>/<metric>\")) |\n";
  r << "\nStopping: " << o.stop_reason << ".\n\n";
}

void report_failures(std::ostringstream& r, std::span<const SummaryRow> summary,
                     const std::vector<std::string>& names, const std::string& conf) {
  r << "## Failure rates\n\nA run fails when it diverges (tilt, position or yaw error beyond the "
       "experiment's bounds); "
    << "interval: Clopper-Pearson (exact binomial), " << conf << ".\n\n";
  r << "| controller | failures | runs | rate | interval |\n|---|---|---|---|---|\n";
  for (const auto& row : summary)
    if (row.metric == kFailureRateMetric)
      r << "| " << names[static_cast<std::size_t>(row.controller)] << " | "
        << std::lround(row.mean * static_cast<double>(row.n)) << " | " << row.n << " | " << g(row.mean, 3)
        << " | [" << g(row.ci_low, 3) << ", " << g(row.ci_high, 3) << "] |\n";
  r << "\n";
}

// A table of the metrics (columns) by channel (rows); IAC only on the channels it has.
void report_table(std::ostringstream& r, const std::function<std::string(int ch, int m)>& cell, int ch_first,
                  int ch_last, bool attitude) {
  static const char* kAttitudeRows[3] = {"roll", "pitch", "yaw"};
  r << "| |";
  for (auto m : kMetricNames) r << " " << m << " |";
  r << "\n|---|";
  for (std::size_t m = 0; m < kMetricNames.size(); ++m) r << "---|";
  r << "\n";
  for (int ch = ch_first; ch <= ch_last; ++ch) {
    r << "| "
      << (attitude ? std::string(kAttitudeRows[ch - kChPhi]) + " (" + std::string(kChannelNames[ch]) + ")"
                   : std::string(kChannelNames[ch]))
      << " |";
    for (int m = 0; m < 7; ++m) r << " " << ((m == 6 && ch < kChZ) ? std::string("—") : cell(ch, m)) << " |";
    r << "\n";
  }
  r << "\n";
}

// One (baseline, candidate) pair: the comparison rows [p, p + the metric cells).
void report_comparison(std::ostringstream& r, std::span<const ComparisonRow> comparisons, std::size_t p,
                       const std::vector<std::string>& names) {
  const ComparisonRow& head = comparisons[p];
  std::map<std::pair<int, int>, const ComparisonRow*> at;
  long lo_pairs = -1, hi_pairs = 0;
  for (std::size_t q = p; q < p + metric_cells().size(); ++q) {
    at[{comparisons[q].cell.channel, comparisons[q].cell.metric}] = &comparisons[q];
    lo_pairs =
        lo_pairs < 0 ? comparisons[q].result.n_pairs : std::min(lo_pairs, comparisons[q].result.n_pairs);
    hi_pairs = std::max(hi_pairs, comparisons[q].result.n_pairs);
  }
  const std::string b = names[static_cast<std::size_t>(head.baseline)],
                    cand = names[static_cast<std::size_t>(head.candidate)];
  r << "### " << b << " -> " << cand << " (baseline " << b << ", candidate " << cand << ")\n\n";
  r << "Pairs: " << lo_pairs << (lo_pairs == hi_pairs ? "" : ".." + std::to_string(hi_pairs)) << ".\n\n";
  auto imp = [&](int ch, int m) {
    const auto& x = at.at({ch, m})->result;
    return pct(x.improvement_pct) + " [" + pct(x.ci_low) + ", " + pct(x.ci_high) + "]";
  };
  auto pv = [&](int ch, int m) { return g(at.at({ch, m})->result.p_value, 3); };
  r << "Attitude (the shape of the paper's Tables 1-2), improvement in %:\n\n";
  report_table(r, imp, kChPhi, kChPsi, true);
  r << "Position, improvement in %:\n\n";
  report_table(r, imp, kChX, kChZ, false);
  r << "Wilcoxon signed-rank p-values:\n\n";
  report_table(r, pv, kChX, kChPsi, false);
}

void report_comparisons(std::ostringstream& r, const CampaignSettings& c,
                        std::span<const ComparisonRow> comparisons, const std::vector<std::string>& names,
                        const std::string& conf) {
  if (!comparisons.empty()) {
    r << "## Paired comparisons\n\n";
    r << "Each cell: `improvement_pct [low, high]`, improvement_pct = 100 (1 - mean(candidate) / "
         "mean(baseline)) over the runs ok for "
      << "both controllers (same seed and mass factor); positive = candidate better (smaller metric), the "
         "sign convention of the paper's "
      << "Tables 1 and 2. Interval: paired BCa bootstrap (" << c.bootstrap_resamples
      << " resamples of the run pairs) on the ratio of "
      << "means, " << conf << ". Baseline = the controller listed earlier in --controllers.\n\n";
    r << "p-values: two-sided Wilcoxon signed-rank test on the paired differences baseline - candidate "
         "(zeros dropped; exact null "
      << "distribution for up to 25 non-zero pairs without ties, else the normal approximation with "
         "continuity and tie corrections, "
      << "as R's wilcox.test). They test each cell separately: with 40 cells per comparison, about 2 of them "
         "fall below 0.05 by chance "
      << "when the controllers do not differ.\n\n";
    for (std::size_t p = 0; p < comparisons.size(); p += metric_cells().size())
      report_comparison(r, comparisons, p, names);
  } else {
    r << "## Paired comparisons\n\nOne controller only: no comparison.\n\n";
  }
}

void report_means(std::ostringstream& r, const CampaignSettings& c, std::span<const SummaryRow> summary,
                  const std::vector<std::string>& names, const std::string& conf) {
  const long nc = static_cast<long>(c.controllers.size());
  r << "## Means per controller\n\nEach cell: `mean [low, high]` over the ok runs, " << conf << " "
    << (c.ci == CiMethod::kBca ? "BCa" : "Student t") << " interval"
    << (c.ci == CiMethod::kBoth ? " (BCa intervals in summary.csv)" : "")
    << ". Units: m, rad (RMSE, MAE); m s, rad s (IAE); m^2 s, rad^2 s (ISE); m s^2, rad s^2 (ITAE); m^2 s^2, "
       "rad^2 s^2 (ITSE); "
    << "N s, N m s (IAC).\n\n";
  const std::string_view shown = c.ci == CiMethod::kBca ? "bca" : "t";
  for (long j = 0; j < nc; ++j) {
    std::map<std::pair<int, int>, const SummaryRow*> at;
    long n_lo = -1;
    for (const auto& row : summary)
      if (row.controller == j && row.metric != kFailureRateMetric && row.method == shown) {
        at[{row.channel, row.metric}] = &row;
        n_lo = n_lo < 0 ? row.n : std::min(n_lo, row.n);
      }
    r << "### " << names[static_cast<std::size_t>(j)] << " (n = " << n_lo << " ok runs)\n\n";
    report_table(
        r,
        [&](int ch, int m) {
          const SummaryRow& x = *at.at({ch, m});
          return g(x.mean) + " [" + g(x.ci_low) + ", " + g(x.ci_high) + "]";
        },
        kChX, kChPsi, false);
  }
}

}  // namespace

std::string verify_report(const VerifySetup& s, const CampaignOutcome& o, std::span<const SummaryRow> summary,
                          std::span<const ComparisonRow> comparisons, const std::string& command,
                          const std::string& plot_error) {
  const CampaignSettings& c = s.settings;
  const long nc = static_cast<long>(c.controllers.size());
  std::vector<std::string> names;
  for (long j = 0; j < nc; ++j) names.push_back(ctrl_name(s, static_cast<int>(j)));
  const std::string conf = g(100 * c.confidence, 4) + " %";
  std::ostringstream r;
  report_settings(r, s, o, names, conf, command);
  report_failures(r, summary, names, conf);
  report_comparisons(r, c, comparisons, names, conf);
  report_means(r, c, summary, names, conf);
  r << "## Figures\n\n![RMSE distributions](metrics.png)\n\n";
  if (!comparisons.empty()) r << "![RMSE improvements](improvements.png)\n\n";
  if (!plot_error.empty()) r << "(figures not drawn: " << plot_error << ")\n\n";
  r << "## Files\n\n- `runs.csv`: every run, controller, channel and metric (diverged runs keep their rows, "
       "values nan); "
    << "extension columns `weight_change_time`, `t_end`, `prior_flights`, `prior_learning`, "
       "`prior_diverged`. Replay run i alone: `quadtune simulate EXPERIMENT --controller C --seed <seed> "
    << "--set plant.true_mass_factor=<mass_factor> --set weight_change.time=<weight_change_time>`.\n"
    << "- `summary.csv`: n, mean, std and intervals per controller, channel, metric and method; failure "
       "rates.\n"
    << "- `comparison.csv`: every (baseline, candidate) pair, channel and metric.\n";
  return r.str();
}

nlohmann::json verify_manifest(const VerifySetup& s, const CampaignOutcome& o,
                               std::span<const SummaryRow> summary) {
  const CampaignSettings& c = s.settings;
  nlohmann::json m;
  m["experiment"] = s.experiments.front().path.string();
  std::vector<std::string> names;
  nlohmann::json hashes = nlohmann::json::object(), configs = nlohmann::json::object(),
                 params_for = nlohmann::json::object();
  for (std::size_t j = 0; j < c.controllers.size(); ++j) {
    const std::string n = ctrl_name(s, static_cast<int>(j));
    names.push_back(n);
    hashes[n] = s.experiments[j].config_sha256;
    configs[n] = s.experiments[j].resolved;
    if (!s.params_for[j].empty()) params_for[n] = s.params_for[j].string();
  }
  m["controllers"] = names;
  m["config_sha256"] = hashes;
  m["seed"] = c.seed;
  m["control_period"] = s.bases.front().control_period_s;
  m["duration"] = s.bases.front().duration_s;
  m["noise"] = c.noise && s.bases.front().noise.enabled;
  m["disturbances"] = c.disturbances && s.bases.front().disturbances_enabled;
  m["params_for"] = params_for;
  long prior_diverged = 0;
  for (const auto& r : o.records) prior_diverged += r.prior_diverged;
  m["prior_flights"] = {{"count", c.prior.count},
                        {"learning", to_string(c.prior.learning)},
                        {"diverged", prior_diverged},
                        {"rule", prior_flights_text(c.prior)}};
  nlohmann::json failures = nlohmann::json::object();
  for (const auto& r : summary)
    if (r.metric == kFailureRateMetric)
      failures[names[static_cast<std::size_t>(r.controller)]] =
          std::lround(r.mean * static_cast<double>(r.n));
  m["verify"] = {
      {"fingerprint", s.fingerprint},
      {"fingerprint_sha256", s.fingerprint_sha256},
      {"runs", o.runs},
      {"runs_resumed", o.resumed_runs},
      {"stop_reason", o.stop_reason},
      {"failures", failures},
      {"mass", c.mass.describe()},
      {"save_timeseries", s.save_timeseries},
      {"seeds",
       "run i: derive_seed(campaign seed, i) (sim/rng.h); streams measurement_noise, velocity_noise, "
       "fel_init, mass_draw"},
      {"bootstrap_seeds",
       "splitmix64(campaign seed xor fnv1a64(\"summary/<controller>/<channel>/<metric>\" | "
       "\"compare/<baseline>/<candidate>/<channel>/<metric>\")), stream \"bootstrap\""},
      {"p_value", "two-sided Wilcoxon signed-rank on baseline - candidate (verification/statistics.h)"},
  };
  if (o.last_check)
    m["verify"]["halfwidth_check"] = {{"met", o.last_check->met},
                                      {"worst_ratio", o.last_check->worst_ratio},
                                      {"worst", o.last_check->worst},
                                      {"cells", o.last_check->cells}};
  m["configs"] = configs;
  m["status"] = "ok";
  return m;
}

}  // namespace quadtune
