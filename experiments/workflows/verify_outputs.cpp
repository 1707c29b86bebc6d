// `quadtune verify`'s files (experiments/workflows/verify_run.h, docs/outputs.md "verify"):
// runs.csv, summary.csv, comparison.csv, the re-flown time series, report.md, the terminal's
// paired table and the manifest's verify part (the figures: verify_figures.cpp).
#include "experiments/workflows/verify_run.h"

#include <algorithm>
#include <array>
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
using verify_detail::pct;

// ---------------------------------------------------------------------------------------------
// Files

void runs_csv(const VerifySetup& s, std::span<const RunRecord> records, long runs,
              const std::function<void(const std::string&)>& write) {
  runs_csv(s, records_in_memory(records, runs, static_cast<long>(s.settings.controllers.size())), runs,
           write);
}

void runs_csv(const VerifySetup& s, const RecordPass& records, long runs,
              const std::function<void(const std::string&)>& write) {
  std::string buf =
      "run,controller,seed,mass_factor,status,channel,metric,value,weight_change_time,t_end,prior_flights,"
      "prior_learning,"
      "prior_diverged";
  for (const auto& d : s.settings.draws) buf += "," + d.name();
  buf += "\n";
  const long n_prior = s.settings.prior.count;
  const std::string prior_learning(to_string(s.settings.prior.learning));
  const long nc = static_cast<long>(s.settings.controllers.size());
  const auto cells = metric_cells();
  long seen = 0;
  records([&](std::span<const RunRecord> chunk) {
    for (const RunRecord& r : chunk) {
      if (seen++ >= runs * nc) break;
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
              (is_fel ? prior_learning : std::string("none")) + "," + std::to_string(r.prior_diverged);
      for (double v : r.draw.values) {
        tail += ",";
        append_number(tail, v);
      }
      tail += "\n";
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
        write(buf);
        buf.clear();
      }
    }
  });
  write(buf);
}

void write_runs_csv(const fs::path& path, const VerifySetup& s, std::span<const RunRecord> records,
                    long runs) {
  write_runs_csv(path, s, records_in_memory(records, runs, static_cast<long>(s.settings.controllers.size())),
                 runs);
}

void write_runs_csv(const fs::path& path, const VerifySetup& s, const RecordPass& records, long runs) {
  AtomicFile f(path);
  runs_csv(s, records, runs, [&f](const std::string& text) { f.write(text); });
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

void write_timeseries(OutputFolder& folder, const VerifySetup& s, const RecordPass& records, int threads) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  const long n = static_cast<long>(s.save_timeseries.size()) * nc;
  if (n == 0) return;
  // The saved runs' records, in save_timeseries order (sorted), gathered in one pass.
  std::vector<RunRecord> saved;
  saved.reserve(static_cast<std::size_t>(n));
  long seen = 0;
  records([&](std::span<const RunRecord> chunk) {
    for (const RunRecord& r : chunk) {
      const long run = seen++ / nc;
      if (std::binary_search(s.save_timeseries.begin(), s.save_timeseries.end(), run)) saved.push_back(r);
    }
  });
  if (static_cast<long>(saved.size()) != n)
    throw std::runtime_error("--save-timeseries: the campaign's records lack a saved run (internal error)");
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
      const int j = static_cast<int>(i % nc);
      const RunRecord& rec = saved[ui];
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

// report.md's header and settings table, ending with why the campaign stopped.
void report_settings(std::ostringstream& r, const VerifySetup& s, const CampaignOutcome& o,
                     const std::vector<std::string>& names, const std::string& conf,
                     const std::string& command) {
  const CampaignSettings& c = s.settings;
  const long nc = static_cast<long>(c.controllers.size());
  r << "# quadtune verify: " << s.experiments.front().name << ", " << join_text(names, ", ") << "\n\n";
  r << "Command: `" << command << "`\n\n";
  r << "Monte Carlo campaign of " << o.runs << " runs per controller (" << o.runs * nc
    << " flights), common random numbers: "
    << "every controller flies run i with the same seed, mass factor, weight-change time and "
       "disturbances.\n\n";
  r << "## Settings\n\n";
  r << "| setting | value |\n|---|---|\n";
  r << "| experiment | `" << s.experiments.front().path.string() << "` |\n";
  for (long j = 0; j < nc; ++j) {
    const std::size_t u = static_cast<std::size_t>(j);
    std::string files;
    if (u < s.variant_params.size())
      for (const auto& f : s.variant_params[u])
        files += (files.empty() ? "" : ", ") + ("`" + f.string() + "`");
    r << "| configuration of " << names[u] << " | "
      << (c.variants.empty()
              ? ""
              : std::string(to_string(c.controllers[u])) + (files.empty() ? "" : " with " + files) + "; ")
      << "sha256 `" << s.experiments[u].config_sha256.substr(0, 16) << "…`"
      << (s.params_for[u].empty() ? "" : ", --params-for `" + s.params_for[u].string() + "`") << " |\n";
  }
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
  for (const auto& d : c.draws)
    r << "| drawn `" << d.name() << "` | " << d.spec << ", stream `draw/" << d.name() << "` |\n";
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

}  // namespace

std::string paired_rmse_table(const VerifySetup& s, std::span<const ComparisonRow> comparisons) {
  if (comparisons.empty()) return "";
  const std::string conf = g(100 * s.settings.confidence, 4) + " %";
  std::vector<std::vector<std::string>> rows = {{"RMSE improvement %"}};
  for (int ch = 0; ch < kNumChannels; ++ch) rows[0].emplace_back(kChannelNames[ch]);
  for (const auto& c : comparisons) {
    if (c.cell.metric != 0) continue;  // RMSE
    const std::string pair = ctrl_name(s, c.baseline) + " -> " + ctrl_name(s, c.candidate);
    if (rows.back().front() != pair) rows.push_back({pair});
    const auto& x = c.result;
    rows.back().push_back(pct(x.improvement_pct) + " [" + pct(x.ci_low) + ", " + pct(x.ci_high) + "]");
  }
  std::vector<std::size_t> width(rows[0].size(), 0);
  for (const auto& row : rows)
    for (std::size_t i = 0; i < row.size() && i < width.size(); ++i)
      width[i] = std::max(width[i], row[i].size());
  std::string out =
      "Paired RMSE improvement in % [" + conf + " paired BCa interval], positive = candidate better:\n";
  for (const auto& row : rows) {
    for (std::size_t i = 0; i < row.size(); ++i)
      out += (i ? "  " : "") + row[i] + std::string(i + 1 < row.size() ? width[i] - row[i].size() : 0, ' ');
    out += "\n";
  }
  return out;
}

namespace {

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
  std::string draw_cols, draw_sets;  // runs.csv's drawn-key columns, and the replay's --set of each
  for (const auto& d : c.draws) {
    draw_cols += ", `" + d.name() + "`";
    draw_sets += " --set " + d.name() + "=<" + d.name() + ">";
  }
  r << "## Files\n\n- `runs.csv`: every run, controller, channel and metric (diverged runs keep their rows, "
       "values nan); "
    << "extension columns `weight_change_time`, `t_end`, `prior_flights`, `prior_learning`, "
       "`prior_diverged`"
    << (draw_cols.empty() ? "" : " and the drawn keys" + draw_cols)
    << ". Replay run i alone: `quadtune simulate EXPERIMENT --controller C --seed <seed> "
    << "--set plant.true_mass_factor=<mass_factor> --set weight_change.time=<weight_change_time>" << draw_sets
    << "` (with the variant's override files as --params).\n"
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
  if (!c.variants.empty()) {
    nlohmann::json v = nlohmann::json::array();
    for (std::size_t j = 0; j < c.controllers.size(); ++j) {
      std::vector<std::string> files;
      if (j < s.variant_params.size())
        for (const auto& f : s.variant_params[j]) files.push_back(f.string());
      v.push_back({{"name", names[j]}, {"controller", to_string(c.controllers[j])}, {"params", files}});
    }
    m["variants"] = v;
  }
  if (!c.draws.empty()) {
    nlohmann::json d = nlohmann::json::array();
    for (const auto& k : c.draws)
      d.push_back({{"key", k.name()}, {"spec", k.spec}, {"stream", "draw/" + k.name()}});
    m["draws"] = d;
  }
  m["config_sha256"] = hashes;
  m["seed"] = c.seed;
  m["control_period"] = s.bases.front().control_period_s;
  m["duration"] = s.bases.front().duration_s;
  m["noise"] = c.noise && s.bases.front().noise.enabled;
  m["disturbances"] = c.disturbances && s.bases.front().disturbances_enabled;
  m["params_for"] = params_for;
  m["prior_flights"] = {{"count", c.prior.count},
                        {"learning", to_string(c.prior.learning)},
                        {"diverged", o.prior_diverged},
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
