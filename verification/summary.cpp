#include "verification/summary.h"

#include <cmath>
#include <stdexcept>

#include <omp.h>

#include "sim/rng.h"

namespace quadtune {
namespace {

int thread_count(int threads) { return threads > 0 ? threads : omp_get_max_threads(); }

std::string controller_name(const CampaignSettings& s, int j) {
  return s.variant_name(static_cast<std::size_t>(j));
}

std::string cell_tag(const MetricCell& c) {
  return std::string(kChannelNames[c.channel]) + "/" + std::string(kMetricNames[c.metric]);
}

bool ok_value(const RunRecord& r, const MetricCell& c, double* v) {
  if (r.status != RunStatus::kOk) return false;
  *v = r.metrics.channel[c.channel][c.metric];
  return std::isfinite(*v);
}

// Runs the tasks [0, n) in parallel; the first exception (by task index) is rethrown afterwards,
// so no exception escapes the parallel region and the error reported does not depend on threads.
template <class F>
void parallel_tasks(long n, int threads, F&& f) {
  std::vector<std::string> errors(static_cast<std::size_t>(n));
#pragma omp parallel for schedule(dynamic, 1) num_threads(thread_count(threads))
  for (long i = 0; i < n; ++i) {
    try {
      f(i);
    } catch (const std::exception& e) {
      errors[static_cast<std::size_t>(i)] = e.what();
      if (errors[static_cast<std::size_t>(i)].empty()) errors[static_cast<std::size_t>(i)] = "error";
    }
  }
  for (const auto& e : errors)
    if (!e.empty()) throw std::invalid_argument(e);
}

void check_records(const CampaignSettings& s, std::span<const RunRecord> records, long runs) {
  const long nc = static_cast<long>(s.controllers.size());
  if (runs < 0 || static_cast<long>(records.size()) < runs * nc)
    throw std::invalid_argument("summary: " + std::to_string(records.size()) + " records for " +
                                std::to_string(runs) + " runs x " + std::to_string(nc) + " controllers");
}

}  // namespace

std::vector<MetricCell> metric_cells() {
  std::vector<MetricCell> cells;
  for (int c = 0; c < kNumChannels; ++c)
    for (int m = 0; m < static_cast<int>(kMetricNames.size()); ++m)
      if (!(m == 6 && (c == kChX || c == kChY))) cells.push_back({c, m});
  return cells;
}

std::uint64_t bootstrap_seed(std::uint64_t campaign_seed, std::string_view tag) {
  std::uint64_t x = campaign_seed ^ fnv1a64(tag);
  return splitmix64(x);
}

std::vector<SummaryRow> summarize(const CampaignSettings& s, std::span<const RunRecord> records, long runs,
                                  int threads) {
  check_records(s, records, runs);
  const std::vector<MetricCell> cells = metric_cells();
  const long nc = static_cast<long>(s.controllers.size()), ncell = static_cast<long>(cells.size());
  const bool want_t = s.ci != CiMethod::kBca, want_bca = s.ci != CiMethod::kT;
  const long per_cell = (want_t ? 1 : 0) + (want_bca ? 1 : 0);
  // Slots: controller j holds ncell * per_cell metric rows, then its failure-rate row.
  const long per_controller = ncell * per_cell + 1;
  std::vector<SummaryRow> rows(static_cast<std::size_t>(nc * per_controller));

  parallel_tasks(nc * ncell, threads, [&](long task) {
    const int j = static_cast<int>(task / ncell);
    const MetricCell& cell = cells[static_cast<std::size_t>(task % ncell)];
    std::vector<double> x;
    x.reserve(static_cast<std::size_t>(runs));
    for (long r = 0; r < runs; ++r) {
      double v;
      if (ok_value(records[static_cast<std::size_t>(r * nc + j)], cell, &v)) x.push_back(v);
    }
    SummaryRow base;
    base.controller = j;
    base.channel = cell.channel;
    base.metric = cell.metric;
    base.n = static_cast<long>(x.size());
    base.mean = stats::mean(x);
    base.std = stats::sample_std(x);
    SummaryRow* out = &rows[static_cast<std::size_t>(j * per_controller + (task % ncell) * per_cell)];
    if (want_t) {
      *out = base;
      out->method = "t";
      const stats::Interval iv = stats::t_interval(x, s.confidence);
      out->ci_low = iv.low;
      out->ci_high = iv.high;
      ++out;
    }
    if (want_bca) {
      *out = base;
      out->method = "bca";
      const stats::BootstrapOptions opt{
          s.bootstrap_resamples,
          bootstrap_seed(s.seed, "summary/" + controller_name(s, j) + "/" + cell_tag(cell))};
      const stats::Interval iv = stats::bca_interval(x, s.confidence, opt);
      out->ci_low = iv.low;
      out->ci_high = iv.high;
    }
  });

  for (long j = 0; j < nc; ++j) {
    std::vector<double> fail(static_cast<std::size_t>(runs));
    long k = 0;
    for (long r = 0; r < runs; ++r) {
      const bool f = records[static_cast<std::size_t>(r * nc + j)].status != RunStatus::kOk;
      fail[static_cast<std::size_t>(r)] = f ? 1.0 : 0.0;
      k += f ? 1 : 0;
    }
    SummaryRow& f = rows[static_cast<std::size_t>(j * per_controller + per_controller - 1)];
    f.controller = static_cast<int>(j);
    f.metric = kFailureRateMetric;
    f.method = "clopper_pearson";
    f.n = runs;
    f.mean = runs > 0 ? static_cast<double>(k) / static_cast<double>(runs) : stats::kNaN;
    f.std = stats::sample_std(fail);
    const stats::Interval iv = stats::clopper_pearson(k, runs, s.confidence);
    f.ci_low = iv.low;
    f.ci_high = iv.high;
  }
  return rows;
}

std::vector<ComparisonRow> compare_controllers(const CampaignSettings& s, std::span<const RunRecord> records,
                                               long runs, int threads) {
  check_records(s, records, runs);
  const std::vector<MetricCell> cells = metric_cells();
  const long nc = static_cast<long>(s.controllers.size()), ncell = static_cast<long>(cells.size());
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < nc; ++i)
    for (int j = i + 1; j < nc; ++j) pairs.emplace_back(i, j);
  std::vector<ComparisonRow> rows(pairs.size() * static_cast<std::size_t>(ncell));
  parallel_tasks(static_cast<long>(rows.size()), threads, [&](long task) {
    const auto [bi, ci] = pairs[static_cast<std::size_t>(task / ncell)];
    const MetricCell& cell = cells[static_cast<std::size_t>(task % ncell)];
    std::vector<double> b, c;
    b.reserve(static_cast<std::size_t>(runs));
    c.reserve(static_cast<std::size_t>(runs));
    for (long r = 0; r < runs; ++r) {
      double vb, vc;
      if (ok_value(records[static_cast<std::size_t>(r * nc + bi)], cell, &vb) &&
          ok_value(records[static_cast<std::size_t>(r * nc + ci)], cell, &vc)) {
        b.push_back(vb);
        c.push_back(vc);
      }
    }
    ComparisonRow& row = rows[static_cast<std::size_t>(task)];
    row.baseline = bi;
    row.candidate = ci;
    row.cell = cell;
    const stats::BootstrapOptions opt{
        s.bootstrap_resamples, bootstrap_seed(s.seed, "compare/" + controller_name(s, bi) + "/" +
                                                          controller_name(s, ci) + "/" + cell_tag(cell))};
    row.result = stats::compare_paired(b, c, s.confidence, opt);
  });
  return rows;
}

HalfwidthCheck check_halfwidth(const CampaignSettings& s, std::span<const SummaryRow> rows, double x) {
  HalfwidthCheck h;
  for (const auto& r : rows) {
    if (r.metric == kFailureRateMetric || r.n < 2) continue;
    ++h.cells;
    const double half = 0.5 * (r.ci_high - r.ci_low);
    // A zero-width interval (every value equal) is as narrow as it gets: met, ratio 0.
    const double ratio = half == 0.0 ? 0.0 : half / std::abs(r.mean);  // inf for a zero mean
    if (!(half == 0.0 || half < x * std::abs(r.mean))) h.met = false;
    if (h.worst.empty() || !(ratio <= h.worst_ratio)) {
      h.worst_ratio = ratio;
      h.worst = controller_name(s, r.controller) + " " + std::string(kChannelNames[r.channel]) + " " +
                std::string(kMetricNames[r.metric]) + " (" + std::string(r.method) + ")";
    }
  }
  return h;
}

}  // namespace quadtune
