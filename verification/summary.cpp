#include "verification/summary.h"

#include <algorithm>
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

RecordPass records_in_memory(std::span<const RunRecord> records, long runs, long n_controllers) {
  return [records, n = static_cast<std::size_t>(std::max(0L, runs) * n_controllers)](
             const RecordChunk& chunk) { chunk(records.first(std::min(n, records.size()))); };
}

std::vector<SummaryRow> summarize(const CampaignSettings& s, std::span<const RunRecord> records, long runs,
                                  int threads) {
  check_records(s, records, runs);
  return summarize(s, records_in_memory(records, runs, static_cast<long>(s.controllers.size())), runs,
                   threads);
}

namespace {

// A pass handed over `seen` records: at least those of `runs` runs of nc controllers.
void check_passed(long seen, long runs, long nc) {
  if (seen < runs * nc)
    throw std::invalid_argument("summary: " + std::to_string(seen) + " records for " + std::to_string(runs) +
                                " runs x " + std::to_string(nc) + " controllers");
}

// One group of tasks [first, last): `collect(first, last, record, j)` sees every record of one
// pass (j its controller), then `reduce(task)` runs for each task of the group in parallel. The
// callers hold one group's columns at a time, and each task's result is a function of its column
// alone: the same bits for any group size and thread count.
template <class Collect, class Reduce>
void one_group(const RecordPass& pass, long runs, long nc, long first, long last, int threads,
               Collect&& collect, Reduce&& reduce) {
  long seen = 0;
  pass([&](std::span<const RunRecord> chunk) {
    for (const RunRecord& r : chunk) {
      if (seen < runs * nc) collect(first, last, r, static_cast<int>(seen % nc));
      ++seen;
    }
  });
  check_passed(seen, runs, nc);
  parallel_tasks(last - first, threads, [&](long t) { reduce(first + t); });
}

}  // namespace

std::vector<SummaryRow> summarize(const CampaignSettings& s, const RecordPass& pass, long runs, int threads) {
  const std::vector<MetricCell> cells = metric_cells();
  const long nc = static_cast<long>(s.controllers.size()), ncell = static_cast<long>(cells.size());
  if (runs < 0) throw std::invalid_argument("summary: " + std::to_string(runs) + " runs");
  const bool want_t = s.ci != CiMethod::kBca, want_bca = s.ci != CiMethod::kT;
  const long per_cell = (want_t ? 1 : 0) + (want_bca ? 1 : 0);
  // Slots: controller j holds ncell * per_cell metric rows, then its failure-rate row.
  const long per_controller = ncell * per_cell + 1;
  std::vector<SummaryRow> rows(static_cast<std::size_t>(nc * per_controller));

  // Task j * ncell + c: controller j's cell c; its column x[task - first] holds the values of the
  // ok runs with a finite value, in run order.
  const long group = thread_count(threads);
  std::vector<std::vector<double>> x(static_cast<std::size_t>(group));
  auto collect = [&](long first, long last, const RunRecord& r, int j) {
    for (long task = std::max(first, j * ncell); task < std::min(last, (j + 1) * ncell); ++task) {
      double v;
      if (ok_value(r, cells[static_cast<std::size_t>(task % ncell)], &v))
        x[static_cast<std::size_t>(task - first)].push_back(v);
    }
  };
  long group_first = 0;
  auto reduce = [&](long task) {
    std::vector<double>& xs = x[static_cast<std::size_t>(task - group_first)];
    const int j = static_cast<int>(task / ncell);
    const MetricCell& cell = cells[static_cast<std::size_t>(task % ncell)];
    SummaryRow base;
    base.controller = j;
    base.channel = cell.channel;
    base.metric = cell.metric;
    base.n = static_cast<long>(xs.size());
    base.mean = stats::mean(xs);
    base.std = stats::sample_std(xs);
    SummaryRow* out = &rows[static_cast<std::size_t>(j * per_controller + (task % ncell) * per_cell)];
    if (want_t) {
      *out = base;
      out->method = "t";
      const stats::Interval iv = stats::t_interval(xs, s.confidence);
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
      const stats::Interval iv = stats::bca_interval(xs, s.confidence, opt);
      out->ci_low = iv.low;
      out->ci_high = iv.high;
    }
    std::vector<double>().swap(xs);  // the column's memory goes back before the next group
  };
  const long n_tasks = nc * ncell;
  for (long first = 0; first < n_tasks; first += group) {
    group_first = first;
    for (long t = 0; t < std::min(group, n_tasks - first); ++t)
      x[static_cast<std::size_t>(t)].reserve(static_cast<std::size_t>(runs));
    one_group(pass, runs, nc, first, std::min(n_tasks, first + group), threads, collect, reduce);
  }

  // The failure indicators, one byte per run and controller, then each controller's 0/1 column.
  std::vector<std::uint8_t> failed(static_cast<std::size_t>(runs * nc));
  long seen = 0;
  pass([&](std::span<const RunRecord> chunk) {
    for (const RunRecord& r : chunk) {
      if (seen < runs * nc) failed[static_cast<std::size_t>(seen)] = r.status != RunStatus::kOk;
      ++seen;
    }
  });
  check_passed(seen, runs, nc);
  for (long j = 0; j < nc; ++j) {
    std::vector<double> fail(static_cast<std::size_t>(runs));
    long k = 0;
    for (long r = 0; r < runs; ++r) {
      const bool f = failed[static_cast<std::size_t>(r * nc + j)] != 0;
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
  return compare_controllers(s, records_in_memory(records, runs, static_cast<long>(s.controllers.size())),
                             runs, threads);
}

std::vector<ComparisonRow> compare_controllers(const CampaignSettings& s, const RecordPass& pass, long runs,
                                               int threads) {
  const std::vector<MetricCell> cells = metric_cells();
  const long nc = static_cast<long>(s.controllers.size()), ncell = static_cast<long>(cells.size());
  if (runs < 0) throw std::invalid_argument("summary: " + std::to_string(runs) + " runs");
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < nc; ++i)
    for (int j = i + 1; j < nc; ++j) pairs.emplace_back(i, j);
  std::vector<ComparisonRow> rows(pairs.size() * static_cast<std::size_t>(ncell));
  const long n_tasks = static_cast<long>(rows.size());
  if (n_tasks == 0) return rows;
  // Task p * ncell + c: pair p's cell c; b and c hold the values of the runs ok (and finite) for
  // both, in run order. A run's baseline value waits in `held` until its candidate's record.
  const long group = thread_count(threads);
  std::vector<std::vector<double>> b(static_cast<std::size_t>(group)), c(b.size());
  std::vector<double> held(static_cast<std::size_t>(group));
  std::vector<std::uint8_t> held_ok(held.size());
  long group_first = 0;
  auto collect = [&](long first, long last, const RunRecord& r, int j) {
    for (long task = first; task < last; ++task) {
      const auto [bi, ci] = pairs[static_cast<std::size_t>(task / ncell)];
      if (j != bi && j != ci) continue;
      const std::size_t t = static_cast<std::size_t>(task - first);
      double v = 0.0;
      const bool ok = ok_value(r, cells[static_cast<std::size_t>(task % ncell)], &v);
      if (j == bi) {
        held[t] = v;
        held_ok[t] = ok;
      } else if (ok && held_ok[t]) {  // the baseline's record comes first: bi < ci
        b[t].push_back(held[t]);
        c[t].push_back(v);
      }
    }
  };
  auto reduce = [&](long task) {
    const std::size_t t = static_cast<std::size_t>(task - group_first);
    const auto [bi, ci] = pairs[static_cast<std::size_t>(task / ncell)];
    const MetricCell& cell = cells[static_cast<std::size_t>(task % ncell)];
    ComparisonRow& row = rows[static_cast<std::size_t>(task)];
    row.baseline = bi;
    row.candidate = ci;
    row.cell = cell;
    const stats::BootstrapOptions opt{
        s.bootstrap_resamples, bootstrap_seed(s.seed, "compare/" + controller_name(s, bi) + "/" +
                                                          controller_name(s, ci) + "/" + cell_tag(cell))};
    row.result = stats::compare_paired(b[t], c[t], s.confidence, opt);
    std::vector<double>().swap(b[t]);
    std::vector<double>().swap(c[t]);
  };
  for (long first = 0; first < n_tasks; first += group) {
    group_first = first;
    for (long t = 0; t < std::min(group, n_tasks - first); ++t) {
      b[static_cast<std::size_t>(t)].reserve(static_cast<std::size_t>(runs));
      c[static_cast<std::size_t>(t)].reserve(static_cast<std::size_t>(runs));
    }
    one_group(pass, runs, nc, first, std::min(n_tasks, first + group), threads, collect, reduce);
  }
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
