// The reductions of a campaign (verification/summary.h) over a RecordPass: every row of
// summarize and compare_controllers is the same bits as stats:: applied to the cell's column
// (its ok runs with a finite value, in run order; for a comparison the runs ok and finite for
// both), whether the records come as one span or as a pass in chunks of 1, 4 or 37 runs, and for
// 1, 2 or 3 threads (which set how many columns are held at once). Synthetic records: no flight.
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "sim/rng.h"
#include "tests/support.h"
#include "verification/summary.h"

namespace quadtune {
namespace {

using test_support::same_bits;

constexpr long kSummaryRuns = 37;

// Records of kSummaryRuns runs x 3 controllers: some runs diverged, some values not finite, and a
// cell whose values tie (rounded to 1e-2) so that the Wilcoxon test sees ties.
std::vector<RunRecord> synthetic_records() {
  std::vector<RunRecord> out;
  Rng rng = Rng::for_stream(11, "test_summary");
  for (long r = 0; r < kSummaryRuns; ++r)
    for (int j = 0; j < 3; ++j) {
      RunRecord rec;
      rec.draw.run = r;
      rec.controller = j;
      rec.status = (r * 7 + j) % 11 == 0 ? RunStatus::kDiverged : RunStatus::kOk;
      for (auto& ch : rec.metrics.channel)
        for (double* v : {&ch.rmse, &ch.mae, &ch.iae, &ch.ise, &ch.itae, &ch.itse, &ch.iac})
          *v = (1.0 + 0.1 * j) * (0.5 + rng.uniform01());
      rec.metrics.channel[kChZ].mae = std::round(100.0 * rec.metrics.channel[kChZ].mae) / 100.0;
      if ((r + j) % 9 == 4) rec.metrics.channel[kChPhi].iae = std::numeric_limits<double>::infinity();
      if ((r + j) % 13 == 5) rec.metrics.channel[kChX].ise = std::nan("");
      out.push_back(rec);
    }
  return out;
}

CampaignSettings summary_settings() {
  CampaignSettings s;
  s.controllers = {ControllerKind::kPid, ControllerKind::kFuzzyPid, ControllerKind::kFel};
  s.runs = kSummaryRuns;
  s.seed = 5;
  s.bootstrap_resamples = 200;
  return s;
}

// The records as a pass in chunks of `runs_per_chunk` runs.
RecordPass chunked(const std::vector<RunRecord>& records, std::size_t runs_per_chunk) {
  return [&records, runs_per_chunk](const RecordChunk& chunk) {
    const std::size_t step = runs_per_chunk * 3;
    for (std::size_t i = 0; i < records.size(); i += step)
      chunk(std::span<const RunRecord>(records).subspan(i, std::min(step, records.size() - i)));
  };
}

bool usable(const RunRecord& r, const MetricCell& c, double* v) {
  *v = r.metrics.channel[c.channel][c.metric];
  return r.status == RunStatus::kOk && std::isfinite(*v);
}

std::string tag(const MetricCell& c) {
  return std::string(kChannelNames[c.channel]) + "/" + std::string(kMetricNames[c.metric]);
}

void expect_rows_as_stats(const CampaignSettings& s, const std::vector<RunRecord>& rec,
                          const std::vector<SummaryRow>& rows, const std::string& what) {
  const auto cells = metric_cells();
  ASSERT_EQ(rows.size(), 3 * (cells.size() * 2 + 1)) << what;
  std::size_t i = 0;
  for (int j = 0; j < 3; ++j) {
    for (const MetricCell& c : cells) {
      std::vector<double> x;
      for (long r = 0; r < kSummaryRuns; ++r)
        if (double v; usable(rec[static_cast<std::size_t>(r * 3 + j)], c, &v)) x.push_back(v);
      const stats::Interval t = stats::t_interval(x, s.confidence);
      const stats::Interval b = stats::bca_interval(
          x, s.confidence,
          {s.bootstrap_resamples, bootstrap_seed(s.seed, "summary/" + s.variant_name(j) + "/" + tag(c))});
      for (const auto& [method, iv] : {std::pair{"t", t}, std::pair{"bca", b}}) {
        const SummaryRow& row = rows[i++];
        const std::string at = what + ": " + s.variant_name(j) + " " + tag(c) + " " + method;
        EXPECT_EQ(row.controller, j) << at;
        EXPECT_EQ(row.method, method) << at;
        EXPECT_EQ(row.n, static_cast<long>(x.size())) << at;
        EXPECT_TRUE(same_bits(row.mean, stats::mean(x))) << at;
        EXPECT_TRUE(same_bits(row.std, stats::sample_std(x))) << at;
        EXPECT_TRUE(same_bits(row.ci_low, iv.low)) << at;
        EXPECT_TRUE(same_bits(row.ci_high, iv.high)) << at;
      }
    }
    std::vector<double> fail;
    long k = 0;
    for (long r = 0; r < kSummaryRuns; ++r) {
      const bool f = rec[static_cast<std::size_t>(r * 3 + j)].status != RunStatus::kOk;
      fail.push_back(f ? 1.0 : 0.0);
      k += f;
    }
    const SummaryRow& row = rows[i++];
    EXPECT_EQ(row.metric, kFailureRateMetric) << what;
    EXPECT_EQ(row.n, kSummaryRuns) << what;
    EXPECT_TRUE(same_bits(row.mean, static_cast<double>(k) / kSummaryRuns)) << what;
    EXPECT_TRUE(same_bits(row.std, stats::sample_std(fail))) << what;
    const stats::Interval cp = stats::clopper_pearson(k, kSummaryRuns, s.confidence);
    EXPECT_TRUE(same_bits(row.ci_low, cp.low) && same_bits(row.ci_high, cp.high)) << what;
  }
}

void expect_comparisons_as_stats(const CampaignSettings& s, const std::vector<RunRecord>& rec,
                                 const std::vector<ComparisonRow>& rows, const std::string& what) {
  const auto cells = metric_cells();
  ASSERT_EQ(rows.size(), 3 * cells.size()) << what;
  std::size_t i = 0;
  for (int bi = 0; bi < 3; ++bi)
    for (int ci = bi + 1; ci < 3; ++ci)
      for (const MetricCell& c : cells) {
        std::vector<double> b, d;
        for (long r = 0; r < kSummaryRuns; ++r) {
          double vb, vc;
          if (usable(rec[static_cast<std::size_t>(r * 3 + bi)], c, &vb) &&
              usable(rec[static_cast<std::size_t>(r * 3 + ci)], c, &vc)) {
            b.push_back(vb);
            d.push_back(vc);
          }
        }
        const stats::PairedComparison e = stats::compare_paired(
            b, d, s.confidence,
            {s.bootstrap_resamples, bootstrap_seed(s.seed, "compare/" + s.variant_name(bi) + "/" +
                                                               s.variant_name(ci) + "/" + tag(c))});
        const ComparisonRow& row = rows[i++];
        const std::string at = what + ": " + s.variant_name(bi) + " -> " + s.variant_name(ci) + " " + tag(c);
        EXPECT_EQ(row.baseline, bi) << at;
        EXPECT_EQ(row.candidate, ci) << at;
        EXPECT_EQ(row.result.n_pairs, e.n_pairs) << at;
        EXPECT_TRUE(same_bits(row.result.improvement_pct, e.improvement_pct)) << at;
        EXPECT_TRUE(same_bits(row.result.ci_low, e.ci_low)) << at;
        EXPECT_TRUE(same_bits(row.result.ci_high, e.ci_high)) << at;
        EXPECT_TRUE(same_bits(row.result.p_value, e.p_value)) << at;
        EXPECT_EQ(row.result.p_exact, e.p_exact) << at;
      }
}

TEST(SummaryOfAPass, RowsAreStatsOfEachColumnForAnyChunksAndThreads) {
  const CampaignSettings s = summary_settings();
  const std::vector<RunRecord> rec = synthetic_records();
  for (int threads : {1, 2, 3}) {
    const std::string t = std::to_string(threads) + " threads";
    expect_rows_as_stats(s, rec, summarize(s, rec, kSummaryRuns, threads), "span, " + t);
    expect_comparisons_as_stats(s, rec, compare_controllers(s, rec, kSummaryRuns, threads), "span, " + t);
    for (std::size_t chunk : {1u, 4u, 37u}) {
      const std::string w = "chunks of " + std::to_string(chunk) + " runs, " + t;
      expect_rows_as_stats(s, rec, summarize(s, chunked(rec, chunk), kSummaryRuns, threads), w);
      expect_comparisons_as_stats(s, rec, compare_controllers(s, chunked(rec, chunk), kSummaryRuns, threads),
                                  w);
    }
  }
}

TEST(SummaryOfAPass, APassShortOfTheRunsIsRefusedAndExtraRecordsAreIgnored) {
  const CampaignSettings s = summary_settings();
  const std::vector<RunRecord> rec = synthetic_records();
  EXPECT_THROW(summarize(s, chunked(rec, 4), kSummaryRuns + 1, 2), std::invalid_argument);
  EXPECT_THROW(compare_controllers(s, chunked(rec, 4), kSummaryRuns + 1, 2), std::invalid_argument);
  // The first 20 runs of a pass over 37: the rows of the first 20 alone.
  const std::vector<RunRecord> first(rec.begin(), rec.begin() + 20 * 3);
  const auto a = summarize(s, chunked(rec, 4), 20, 2), b = summarize(s, first, 20, 1);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i)
    EXPECT_TRUE(same_bits(a[i].ci_low, b[i].ci_low) && same_bits(a[i].std, b[i].std) && a[i].n == b[i].n)
        << i;
}

}  // namespace
}  // namespace quadtune
