#include "experiments/study/paper_figures.h"

#include <array>
#include <cmath>
#include <cstdlib>
#include <fstream>

#include "experiments/io/csv.h"
#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "sim/simulator.h"

namespace quadtune {
namespace fs = std::filesystem;

std::string controller_colour(const std::string& c) {
  const auto k = controller_kind_from_string(c);
  if (!k) return "#7f7f7f";
  switch (*k) {
    case ControllerKind::kPid: return "#1f77b4";
    case ControllerKind::kFuzzyPid: return "#ff7f0e";
    case ControllerKind::kFel: return "#2ca02c";
  }
  return "#7f7f7f";
}

namespace {

// The timeseries.csv columns the figures use, in the order of the data file gnuplot reads (its
// column i + 1), followed by the cumulative IAC h sum_{j<=k} |u_j| of T, tau_phi, tau_theta,
// tau_psi (columns 18-21). gnuplot looking up named columns in a 60-column CSV on every row is
// what made the figures slow; this file has only the columns drawn.
constexpr std::array<const char*, 17> kColumns = {
    "t",   "x",       "y",         "z",       "x_ref", "y_ref",   "z_ref",     "phi",    "theta",
    "psi", "phi_ref", "theta_ref", "psi_ref", "T",     "tau_phi", "tau_theta", "tau_psi"};
constexpr int kFirstControl = 13;  // index of T in kColumns
constexpr int kCumulative = 18;    // gnuplot column of the cumulative IAC of T

std::string col(const std::string& name) {
  for (std::size_t i = 0; i < kColumns.size(); ++i)
    if (name == kColumns[i]) return std::to_string(i + 1);
  return "0";
}

// Reads `csv` (timeseries.csv of docs/outputs.md) through the CSV reader and writes `dat`: the
// columns above as written in the CSV, space separated. Returns "" or what is wrong.
std::string extract(const fs::path& csv, const fs::path& dat, double h) {
  std::string out;
  try {
    CsvReader in = CsvReader::open(csv, "a timeseries.csv", {kColumns.begin(), kColumns.end()},
                                   "the timeseries.csv columns of docs/outputs.md");
    std::array<double, 4> acc{};
    while (in.next_row()) {
      for (std::size_t i = 0; i < kColumns.size(); ++i) {
        out.append(in.cell(i));
        out += ' ';
      }
      for (int u = 0; u < 4; ++u) {
        // strtod, not CsvReader::number: a diverged flight's cells may be nan or inf.
        const std::string v(in.cell(static_cast<std::size_t>(kFirstControl + u)));
        acc[static_cast<std::size_t>(u)] += std::abs(std::strtod(v.c_str(), nullptr)) * h;
        append_number(out, acc[static_cast<std::size_t>(u)]);
        out += u < 3 ? ' ' : '\n';
      }
    }
  } catch (const ConfigError& e) {
    return e.what();
  }
  std::ofstream o(dat);
  o << out;
  return o ? "" : dat.string() + ": cannot write";
}

// noenhanced: controller names such as fuzzy_pid are printed as written.
const char* kHeader =
    "set grid\nset key outside right top\nset termoption noenhanced\nset datafile missing 'nan'\n";

struct Series {
  std::string controller, dat;
};

// One panel: a line per controller of column `y` (a gnuplot expression over the data columns)
// against t, optionally the first controller's reference `ref` first.
std::string lines(const std::vector<Series>& s, const std::string& y, const std::string& ref = "") {
  std::string p = "plot ";
  bool first = true;
  if (!ref.empty()) {
    p +=
        "'" + s.front().dat + "' using 1:" + ref + " with lines lw 2 dt 2 lc rgb '#000000' title 'reference'";
    first = false;
  }
  // Earlier controllers drawn wider, so that a later one lying on top of them leaves them visible.
  for (std::size_t i = 0; i < s.size(); ++i) {
    const std::string lw = std::to_string(1.0 + 0.75 * static_cast<double>(s.size() - 1 - i)).substr(0, 4);
    p += (first ? "" : ", \\\n     ") + std::string("'") + s[i].dat + "' using 1:" + y + " with lines lw " +
         lw + " lc rgb '" + controller_colour(s[i].controller) + "' title '" + s[i].controller + "'";
    first = false;
  }
  return p + "\n";
}

std::string diff(const std::string& ref, const std::string& v) {
  return "($" + col(ref) + "-$" + col(v) + ")";
}

// Fig. 2 / 10: the path in 3D with the reference.
std::string path3d(const std::string& title, const std::vector<Series>& s) {
  std::string b = "set title '" + title +
                  ": path (paper Fig. 2, 10)'\nset xlabel 'x (m)'\nset ylabel 'y (m)'\nset zlabel 'z (m)' "
                  "rotate\nset view 60,30\n";
  b += "splot '" + s.front().dat + "' using " + col("x_ref") + ":" + col("y_ref") + ":" + col("z_ref") +
       " with lines lw 2 dt 2 lc rgb '#000000' title 'reference'";
  for (const auto& f : s)
    b += ", \\\n      '" + f.dat + "' using " + col("x") + ":" + col("y") + ":" + col("z") +
         " with lines lc rgb '" + controller_colour(f.controller) + "' title '" + f.controller + "'";
  return b + "\n";
}

// Three panels of (value, reference) channels: the values with the references, or the errors.
std::string three(const std::string& title, const std::vector<Series>& s, const std::string& fig,
                  const std::string& unit, bool errors_only,
                  const std::vector<std::array<std::string, 2>>& chans) {
  std::string b = "set multiplot layout 3,1 title '" + title + ": " + fig + "'\nset xlabel 't (s)'\n";
  for (const auto& [v, r] : chans) {
    b += "set ylabel '" + (errors_only ? r + " - " + v : v) + " " + unit + "'\n";
    b += errors_only ? lines(s, diff(r, v)) : lines(s, col(v), col(r));
  }
  return b + "unset multiplot\n";
}

const std::vector<std::array<std::string, 2>> kControls = {
    {"T", "(N)"}, {"tau_phi", "(N m)"}, {"tau_theta", "(N m)"}, {"tau_psi", "(N m)"}};

// Fig. 7 / 15: control signals.
std::string controls(const std::string& title, const std::vector<Series>& s) {
  std::string b = "set multiplot layout 4,1 title '" + title +
                  ": control signals, applied (paper Fig. 7, 15)'\nset xlabel 't (s)'\n";
  for (const auto& [c, u] : kControls) b += "set ylabel '" + c + " " + u + "'\n" + lines(s, col(c));
  return b + "unset multiplot\n";
}

// Fig. 8 / 16: the metrics of the attitude channels with their intervals (from summary.csv, the
// t-interval rows; columns controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method), one
// bar group per metric in kMetricNames order.
std::string metrics(const std::string& title, const std::vector<Series>& s, const std::string& summary) {
  std::string b = "set multiplot layout 3,1 title '" + title +
                  ": attitude metrics over the campaign, mean and 95 % t interval (paper Fig. 8, 16)'\n";
  b += "set style data histograms\nset style histogram errorbars gap 2 lw 1\nset style fill solid 0.8 border "
       "-1\nset logscale y\n";
  b += "set xtics (\"RMSE\\n(rad)\" 0, \"MAE\\n(rad)\" 1, \"IAE\\n(rad s)\" 2, \"ISE\\n(rad^2 s)\" 3, "
       "\"ITAE\\n(rad s^2)\" 4, "
       "\"ITSE\\n(rad^2 s^2)\" 5, \"IAC\\n(N m s)\" 6)\n";
  b += "set ylabel 'value (log scale)'\nset datafile separator ','\nset bmargin 4\n";
  for (const char* ch : {"phi", "theta", "psi"}) {
    b += "set title '" + std::string(ch) + "'\nplot ";
    bool first = true;
    for (const auto& f : s) {
      b += (first ? "" : ", \\\n     ") + std::string("'< awk -F, \"\\$1==\\\"") + f.controller +
           "\\\" && \\$2==\\\"" + ch + "\\\" && \\$9==\\\"t\\\"\" " + summary + "' using 5:7:8 title '" +
           f.controller + "' lc rgb '" + controller_colour(f.controller) + "'";
      first = false;
    }
    b += "\n";
  }
  return b + "unset multiplot\n";
}

// Fig. 9 / 17: the cumulative integral of |u| (IAC so far).
std::string cumulative_iac(const std::string& title, const std::vector<Series>& s) {
  std::string b = "set multiplot layout 4,1 title '" + title +
                  ": cumulative IAC, h sum |u| (paper Fig. 9, 17)'\nset xlabel 't (s)'\n";
  for (std::size_t i = 0; i < kControls.size(); ++i) {
    const std::string unit = kControls[i][1].substr(0, kControls[i][1].size() - 1) + " s)";
    b += "set ylabel 'IAC " + kControls[i][0] + " " + unit + "'\n" +
         lines(s, std::to_string(kCumulative + static_cast<int>(i)));
  }
  return b + "unset multiplot\n";
}

}  // namespace

std::vector<std::string> draw_trajectory_figures(const std::filesystem::path& dir, const std::string& prefix,
                                                 const std::string& title,
                                                 const std::vector<FigureSeries>& series,
                                                 const std::string& summary, double h,
                                                 std::vector<std::string>& errors) {
  std::vector<std::string> written;
  if (series.empty()) {
    errors.push_back(prefix + ": no flights to draw");
    return written;
  }
  std::vector<Series> s;
  for (const auto& f : series) {
    const std::string dat = "." + prefix + "_" + f.controller + ".dat";
    const std::string e = extract(dir / f.timeseries, dir / dat, h);
    if (!e.empty()) {
      errors.push_back(prefix + ": " + e);
      for (const auto& x : s) fs::remove(dir / x.dat);
      return written;
    }
    s.push_back({f.controller, dat});
  }
  std::vector<std::string> files, scripts;
  auto draw = [&](const std::string& name, const std::string& body, int w = 1000, int hgt = 700) {
    files.push_back(prefix + "_" + name + ".png");
    scripts.push_back(png_terminal(files.back(), w, hgt) + kHeader + body);
  };
  draw("path3d", path3d(title, s));
  // Fig. 3 / 11 and 4 / 12: positions and their errors; Fig. 5 / 13 and 6 / 14: the Euler angles
  // with their references (each controller has its own phi_ref, theta_ref from its position loop:
  // the reference drawn is the first controller's; the errors are each controller's own).
  draw("positions",
       three(title, s, "positions (paper Fig. 3, 11)", "(m)", false,
             {{"x", "x_ref"}, {"y", "y_ref"}, {"z", "z_ref"}}),
       1000, 900);
  draw("position_errors",
       three(title, s, "position errors, reference - true (paper Fig. 4, 12)", "(m)", true,
             {{"x", "x_ref"}, {"y", "y_ref"}, {"z", "z_ref"}}),
       1000, 900);
  draw("angles",
       three(title, s, "Euler angles (paper Fig. 5, 13)", "(rad)", false,
             {{"phi", "phi_ref"}, {"theta", "theta_ref"}, {"psi", "psi_ref"}}),
       1000, 900);
  draw("attitude_errors",
       three(title, s, "attitude errors, reference - true (paper Fig. 6, 14)", "(rad)", true,
             {{"phi", "phi_ref"}, {"theta", "theta_ref"}, {"psi", "psi_ref"}}),
       1000, 900);
  draw("controls", controls(title, s), 1000, 1100);
  draw("metrics", metrics(title, s, summary), 1000, 1200);
  draw("cumulative_iac", cumulative_iac(title, s), 1000, 1100);
  const std::vector<std::string> drawn = run_gnuplot_batch(dir, scripts);
  for (std::size_t i = 0; i < files.size(); ++i)
    if (drawn[i].empty())
      written.push_back(files[i]);
    else
      errors.push_back(files[i] + ": " + drawn[i]);
  for (const auto& f : s) {
    std::error_code ec;
    fs::remove(dir / f.dat, ec);
  }
  return written;
}

}  // namespace quadtune
