// `quadtune verify`'s figures (experiments/workflows/verify_run.h, docs/outputs.md "verify"):
// metrics.png (the RMSE distributions per variant) and improvements.png (the paired improvements
// with their intervals), drawn by one gnuplot process.
#include "experiments/workflows/verify_run.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>

#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "experiments/workflows/verify_internal.h"

namespace quadtune {
namespace fs = std::filesystem;
using verify_detail::ctrl_name;
using verify_detail::g;
using verify_detail::pct;
namespace {
const char* colour_of(ControllerKind k) {
  switch (k) {
    case ControllerKind::kPid: return "#1f77b4";
    case ControllerKind::kFuzzyPid: return "#ff7f0e";
    case ControllerKind::kFel: return "#2ca02c";
  }
  return "#000000";
}
// A variant's colour: its controller's without --variant (the figures of a --controllers campaign
// keep their colours), else the variant's place in a palette of 8, so that two variants of one
// controller differ.
std::string colour_of(const CampaignSettings& c, std::size_t j) {
  static constexpr std::array<const char*, 8> kPalette = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728",
                                                          "#9467bd", "#8c564b", "#e377c2", "#17becf"};
  return c.variants.empty() ? colour_of(c.controllers[j]) : kPalette[j % kPalette.size()];
}
const char* unit_of(int channel) { return channel <= kChZ ? "m" : "rad"; }

void remove_quietly(const fs::path& p) {
  std::error_code ec;
  fs::remove(p, ec);
}

// metrics.png's script; writes its data file .metrics.dat (one row per run; column 1 + j * 6 +
// c + 1 is controller j's RMSE on channel c).
std::string metrics_script(const fs::path& dir, const VerifySetup& s, const RecordPass& records, long runs) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  // Written as the records pass, a MiB at a time: the data of a million runs never sits in memory.
  AtomicFile f(dir / ".metrics.dat");  // a data file for gnuplot only: not an output
  std::string dat = "# run, then RMSE per controller and channel (quadtune verify); nan = diverged\n";
  long seen = 0;
  records([&](std::span<const RunRecord> chunk) {
    for (const RunRecord& rec : chunk) {
      const long r = seen / nc, j = seen % nc;
      if (seen++ >= runs * nc) return;
      if (j == 0) dat += std::to_string(r);
      for (int ch = 0; ch < kNumChannels; ++ch) {
        dat += ' ';
        append_number(dat, rec.status == RunStatus::kOk ? rec.metrics.channel[ch].rmse : stats::kNaN);
      }
      if (j == nc - 1) {
        dat += '\n';
        if (dat.size() > (1u << 20)) {
          f.write(dat);
          dat.clear();
        }
      }
    }
  });
  f.write(dat);
  f.commit();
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
            colour_of(s.settings, static_cast<std::size_t>(j)) + "'";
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
          colour_of(s.settings, static_cast<std::size_t>(pairs[p].second)) + "'\n";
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
  if (!err.empty()) return FiguresResult{join_text(pngs, ", ") + ": " + err, {}};
  return FiguresResult{"", pngs};
}

}  // namespace

FiguresResult draw_verify_figures(const fs::path& dir, const VerifySetup& s, const RecordPass& records,
                                  long runs, std::span<const ComparisonRow> comparisons) {
  // Both figures in one gnuplot process (its start-up is most of a figure's cost).
  const std::string sc = metrics_script(dir, s, records, runs);
  if (comparisons.empty()) return draw_script(dir, sc, {"metrics.png"});
  return draw_script(dir, sc + improvements_script(dir, s, comparisons), {"metrics.png", "improvements.png"});
}

}  // namespace quadtune
