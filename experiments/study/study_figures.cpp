// The study's figures: the held-out flights they show, re-flown with a time-series sink, and the
// paper's Figures 2-17 per trajectory (experiments/study/paper_figures.h), drawn in parallel.
#include <atomic>
#include <cstring>
#include <thread>

#include <omp.h>

#include "experiments/io/output.h"
#include "experiments/study/paper_figures.h"
#include "experiments/study/study_internal.h"

namespace quadtune::study_detail {
namespace {

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

}  // namespace

// The flights the figures show: run figure_run of every controller, re-flown through simulate()
// with a sink (the campaign's metrics must come out bit for bit), into <campaign>/runs/.
void Study::figure_flights(const CampaignResult& cr) {
  check_stop();
  const long run = c_.study.figure_run;
  const auto& ks = cr.setup.settings.controllers;
  const long nc = static_cast<long>(ks.size());
  std::vector<std::string> errors(ks.size());
  for (auto k : ks) mkdir(cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(k));
#pragma omp parallel for schedule(dynamic, 1) num_threads(o_.threads > 0 ? o_.threads : omp_get_max_threads())
  for (long j = 0; j < nc; ++j) {
    const auto uj = static_cast<std::size_t>(j);
    const std::string dir = cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(ks[uj]);
    try {
      const RunRecord& rec = cr.records[static_cast<std::size_t>(run * nc + j)];
      TimeseriesCsvSink sink(folder_->path(dir + "/timeseries.csv"));
      const RunResult res = fly_after_prior(run_scenario(cr.setup.settings, cr.setup.bases[uj], rec.draw),
                                            cr.setup.settings.prior, nullptr, &sink);
      sink.commit();
      bool same = res.status == rec.status;
      for (int ch = 0; ch < kNumChannels && same; ++ch)
        for (int m = 0; m < 7; ++m)
          same = same && same_bits(res.metrics.channel[ch][m], rec.metrics.channel[ch][m]);
      if (!same)
        errors[uj] = dir + ": the re-flown run does not reproduce the campaign's metrics (internal error)";
    } catch (const std::exception& e) {
      errors[uj] = dir + ": " + e.what();
    }
  }
  for (const auto& e : errors)
    if (!e.empty()) throw std::runtime_error(e);
  done_ += 3 * 30;
}

// The paper's figures of every trajectory. gnuplot runs in a scratch folder per trajectory
// (figures/.<trajectory>/, it writes its script there), so the trajectories are drawn in parallel
// (up to --threads gnuplot processes); the PNGs then move to figures/<trajectory>_<figure>.png.
void Study::draw_figures() {
  check_stop();
  label_ = step("figures");
  report("drawing");
  const long run = c_.study.figure_run;
  mkdir("figures");
  struct Job {
    std::string scratch, title, summary;
    std::vector<FigureSeries> series;
    double h = 0.01;
    std::vector<std::string> names, errors;
  };
  std::vector<Job> jobs;
  for (const auto& cr : main_) {
    Job j;
    j.scratch = "figures/." + cr.trajectory;
    mkdir(j.scratch);
    const auto& ks = cr.setup.settings.controllers;
    for (auto k : ks)
      j.series.push_back(
          {ctrl(k), "../../" + cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(k) + "/timeseries.csv"});
    const RunDraw d = cr.records[static_cast<std::size_t>(run) * ks.size()].draw;
    j.title = cr.trajectory + ", held-out run " + std::to_string(run) + " (seed " + std::to_string(d.seed) +
              ", mass x" + g4(d.mass_factor) + ")";
    j.summary = "../../" + cr.dir + "/summary.csv";
    j.h = cr.setup.bases.front().control_period_s;
    jobs.push_back(std::move(j));
  }
  const std::size_t workers = std::max<std::size_t>(
      1,
      std::min<std::size_t>(jobs.size(), o_.threads > 0 ? static_cast<std::size_t>(o_.threads)
                                                        : static_cast<std::size_t>(omp_get_max_threads())));
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i = next++; i < jobs.size(); i = next++) {
      Job& j = jobs[i];
      try {
        j.names = draw_trajectory_figures(folder_->path(j.scratch), traj_[i], j.title, j.series, j.summary,
                                          j.h, j.errors);
      } catch (const std::exception& e) {
        j.errors.push_back(e.what());
      }
    }
  };
  std::vector<std::thread> pool;
  for (std::size_t w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  for (const auto& j : jobs) {
    for (const auto& n : j.names) {
      std::error_code ec;
      fs::rename(folder_->path(j.scratch + "/" + n), folder_->path("figures/" + n), ec);
      if (ec)
        throw std::runtime_error(folder_->shown("figures/" + n).string() +
                                 ": cannot move into place: " + ec.message());
      folder_->add("figures/" + n);
    }
    for (const auto& e : j.errors) figure_errors_.push_back("figures/" + e);
    std::error_code ec;
    fs::remove_all(folder_->path(j.scratch), ec);
  }
  for (const auto& cr : main_)
    for (auto k : cr.setup.settings.controllers) {
      const std::string dir = cr.dir + "/runs/" + std::to_string(run) + "-" + ctrl(k);
      if (c_.study.keep_timeseries) {
        folder_->add(dir + "/timeseries.csv");
      } else {
        std::error_code ec;
        fs::remove_all(folder_->path(dir), ec);
        fs::remove(folder_->path(cr.dir + "/runs"), ec);  // once empty
      }
    }
  done_ += static_cast<long>(main_.size()) * 3 * 30;
}

}  // namespace quadtune::study_detail
