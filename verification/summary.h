// The reductions of a campaign (docs/outputs.md, "verify"): RunRecords -> the rows of
// summary.csv and comparison.csv, and the sequential-stopping test. Pure functions of the records:
// no I/O, no clock. Cells are reduced in parallel (OpenMP) into indexed slots, so the rows are the
// same bits for any thread count.
//
// Records layout: records[run * n_controllers + j] for runs 0..runs-1, controller j in the order
// of CampaignSettings::controllers (what fly_runs returns, batch after batch).
//
// Memory: the records may come as a RecordPass (read back from disk, a chunk at a time), and the
// reductions then hold columns, not records: at most `threads` cells' values at a time (8 bytes
// per run each), since the bootstrap resamples a whole column (random access to every value);
// a summary cell adds its deviations from the mean (8 bytes per run), a comparison cell its pairs
// and their differences (about 64 bytes per pair). The rows are the same bits whatever the source.
//
// Bootstrap seeds are functions of (campaign seed, cell) only, never of a thread or of the order
// of the controllers:
//   summary cell:    bootstrap_seed(S, "summary/<controller>/<channel>/<metric>")
//   comparison cell: bootstrap_seed(S, "compare/<baseline>/<candidate>/<channel>/<metric>")
//   bootstrap_seed(S, tag) = splitmix64 of (S xor fnv1a64(tag)) (sim/rng.h); stats:: then draws
//   from Rng::for_stream(seed, "bootstrap").
#pragma once

#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "verification/campaign.h"
#include "verification/statistics.h"

namespace quadtune {

// A (channel, metric) pair of runs.csv: 6 metrics for x and y (no IAC), 7 for z, phi, theta, psi.
struct MetricCell {
  int channel = 0;  // MetricChannel
  int metric = 0;   // index into kMetricNames
};
// The 40 cells in runs.csv order: channels x..psi, metrics RMSE..IAC.
std::vector<MetricCell> metric_cells();

std::uint64_t bootstrap_seed(std::uint64_t campaign_seed, std::string_view tag);

// A campaign's records of runs [0, runs) in the layout above, handed to `chunk` in run order, a
// whole number of runs per call; each call of a RecordPass is one pass over them (in memory, or
// read back from a file by experiments/workflows/verify_run.h).
using RecordChunk = std::function<void(std::span<const RunRecord>)>;
using RecordPass = std::function<void(const RecordChunk& chunk)>;
// The first `runs` runs of `records` (n_controllers records each) as one chunk.
RecordPass records_in_memory(std::span<const RunRecord> records, long runs, long n_controllers);

inline constexpr int kFailureRateMetric = -1;  // SummaryRow::metric of the failure-rate row

struct SummaryRow {
  int controller = 0;       // index into CampaignSettings::controllers
  int channel = 0;          // MetricChannel; unused for the failure rate (channel "all")
  int metric = 0;           // index into kMetricNames, or kFailureRateMetric
  std::string_view method;  // "t", "bca" or "clopper_pearson"
  long n = 0;               // ok runs with a finite value (failure rate: runs)
  double mean = stats::kNaN, std = stats::kNaN;
  double ci_low = stats::kNaN, ci_high = stats::kNaN;
};

// Per controller (in settings order): per cell one row per method of settings.ci (t, then bca),
// over the ok runs with a finite value; then the failure-rate row: n = runs, mean = failures/runs,
// std = sample std of the 0/1 failure indicators, Clopper-Pearson interval at settings.confidence.
std::vector<SummaryRow> summarize(const CampaignSettings& settings, std::span<const RunRecord> records,
                                  long runs, int threads);
std::vector<SummaryRow> summarize(const CampaignSettings& settings, const RecordPass& records, long runs,
                                  int threads);

struct ComparisonRow {
  int baseline = 0, candidate = 0;  // indices into CampaignSettings::controllers, baseline < candidate
  MetricCell cell;
  stats::PairedComparison result;
};

// Every ordered pair (i, j), i < j in settings.controllers order (baseline earlier), every cell,
// over the runs ok for both (and finite in both): stats::compare_paired (BCa on the ratio of means,
// Wilcoxon signed-rank p-value).
std::vector<ComparisonRow> compare_controllers(const CampaignSettings& settings,
                                               std::span<const RunRecord> records, long runs, int threads);
std::vector<ComparisonRow> compare_controllers(const CampaignSettings& settings, const RecordPass& records,
                                               long runs, int threads);

// Sequential stopping (--until-halfwidth X): met when every metric interval of `rows` with n >= 2
// has (ci_high - ci_low) / 2 < X |mean|. The failure rate is excluded (a rate of 0 has mean 0 and
// could never meet a relative criterion). `worst` names the cell furthest from the criterion.
struct HalfwidthCheck {
  bool met = true;
  double worst_ratio = 0.0;  // max over cells of half-width / |mean|
  std::string worst;         // "controller channel metric method"
  long cells = 0;            // cells checked
};
HalfwidthCheck check_halfwidth(const CampaignSettings& settings, std::span<const SummaryRow> rows, double x);

}  // namespace quadtune
