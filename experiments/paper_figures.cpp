#include "experiments/paper_figures.h"

#include "experiments/plot.h"

namespace quadtune {

std::string controller_colour(const std::string& c) {
  if (c == "pid") return "#1f77b4";
  if (c == "fuzzy_pid") return "#ff7f0e";
  if (c == "fel") return "#2ca02c";
  return "#7f7f7f";
}

namespace {

const char* kHeader = "set datafile separator ','\nset grid\nset key outside right top\n";

// One panel per column: `plot` lines for every controller of `expr` (a gnuplot using-expression
// on named columns, e.g. "(column('x_ref')-column('x'))").
std::string lines(const std::vector<FigureSeries>& s, const std::string& x, const std::string& y, const std::string& suffix = "",
                  bool with_ref = false, const std::string& ref = "") {
  std::string p = "plot ";
  bool first = true;
  if (with_ref) {
    p += "'" + s.front().timeseries + "' using " + x + ":" + ref + " with lines lw 2 dt 2 lc rgb '#000000' title 'reference'";
    first = false;
  }
  for (const auto& f : s) {
    p += (first ? "" : ", \\\n     ") + std::string("'") + f.timeseries + "' using " + x + ":" + y + " with lines lw 1 lc rgb '" +
         controller_colour(f.controller) + "' title '" + f.controller + suffix + "'";
    first = false;
  }
  return p + "\n";
}

std::string col(const std::string& name) { return "(column('" + name + "'))"; }
std::string err(const std::string& ref, const std::string& v) { return "(column('" + ref + "')-column('" + v + "'))"; }

}  // namespace

std::vector<std::string> draw_trajectory_figures(const std::filesystem::path& dir, const std::string& prefix,
                                                 const std::string& title, const std::vector<FigureSeries>& series,
                                                 const std::string& summary, double h, std::vector<std::string>& errors) {
  std::vector<std::string> written;
  auto draw = [&](const std::string& name, const std::string& body, int w = 1000, int hgt = 700) {
    const std::string file = prefix + "_" + name + ".png";
    const std::string e = run_gnuplot(dir, png_terminal(file, w, hgt) + kHeader + body);
    if (e.empty()) written.push_back(file);
    else errors.push_back(file + ": " + e);
  };
  const std::string t = col("t");
  // Fig. 2 / 10: the path in 3D with the reference.
  {
    std::string b = "set title '" + title + ": path (paper Fig. 2, 10)'\nset xlabel 'x (m)'\nset ylabel 'y (m)'\nset zlabel 'z (m)' rotate\nset view 60,30\n";
    b += "splot '" + series.front().timeseries + "' using " + col("x_ref") + ":" + col("y_ref") + ":" + col("z_ref") +
         " with lines lw 2 dt 2 lc rgb '#000000' title 'reference'";
    for (const auto& s : series)
      b += ", \\\n      '" + s.timeseries + "' using " + col("x") + ":" + col("y") + ":" + col("z") + " with lines lc rgb '" +
           controller_colour(s.controller) + "' title '" + s.controller + "'";
    draw("path3d", b + "\n");
  }
  // Fig. 3 / 11 and 4 / 12: positions and their errors.
  auto three = [&](const std::string& name, const std::string& fig, const std::string& ylab, bool errors_only,
                   const std::vector<std::array<std::string, 2>>& chans) {
    std::string b = "set multiplot layout 3,1 title '" + title + ": " + fig + "'\nset xlabel 't (s)'\n";
    for (const auto& [v, r] : chans) {
      b += "set ylabel '" + (errors_only ? "e_{" + v + "}" : v) + " " + ylab + "'\n";
      b += errors_only ? lines(series, t, err(r, v)) : lines(series, t, col(v), "", true, col(r));
    }
    draw(name, b + "unset multiplot\n", 1000, 900);
  };
  three("positions", "positions (paper Fig. 3, 11)", "(m)", false, {{"x", "x_ref"}, {"y", "y_ref"}, {"z", "z_ref"}});
  three("position_errors", "position errors, reference - true (paper Fig. 4, 12)", "(m)", true,
        {{"x", "x_ref"}, {"y", "y_ref"}, {"z", "z_ref"}});
  // Fig. 5 / 13 and 6 / 14: the Euler angles with their references (each controller has its own
  // phi_ref, theta_ref from its position loop: the reference drawn is the first controller's).
  three("angles", "Euler angles (paper Fig. 5, 13)", "(rad)", false, {{"phi", "phi_ref"}, {"theta", "theta_ref"}, {"psi", "psi_ref"}});
  three("attitude_errors", "attitude errors, reference - true (paper Fig. 6, 14)", "(rad)", true,
        {{"phi", "phi_ref"}, {"theta", "theta_ref"}, {"psi", "psi_ref"}});
  // Fig. 7 / 15: control signals.
  {
    std::string b = "set multiplot layout 4,1 title '" + title + ": control signals, applied (paper Fig. 7, 15)'\nset xlabel 't (s)'\n";
    for (const auto& [c, u] : std::vector<std::array<std::string, 2>>{{"T", "(N)"}, {"tau_phi", "(N m)"}, {"tau_theta", "(N m)"}, {"tau_psi", "(N m)"}}) {
      b += "set ylabel '" + c + " " + u + "'\n" + lines(series, t, col(c));
    }
    draw("controls", b + "unset multiplot\n", 1000, 1100);
  }
  // Fig. 8 / 16: the metrics of the attitude channels with their intervals (from summary.csv,
  // the t interval rows), one bar group per metric.
  {
    std::string b = "set multiplot layout 3,1 title '" + title + ": attitude metrics, mean and 95 % interval over the campaign (paper Fig. 8, 16)'\n";
    b += "set style data histograms\nset style histogram errorbars gap 2 lw 1\nset style fill solid 0.8 border -1\nset logscale y\n";
    b += "set ylabel 'value (log)'\n";
    for (const char* ch : {"phi", "theta", "psi"}) {
      b += "set title '" + std::string(ch) + "'\nplot ";
      bool first = true;
      for (const auto& s : series) {
        b += (first ? "" : ", \\\n     ") + std::string("'< awk -F, \"\\$1==\\\"") + s.controller + "\\\" && \\$2==\\\"" + ch +
             "\\\" && \\$9==\\\"t\\\"\" " + summary + "' using 5:7:8:xtic(3) title '" + s.controller + "' lc rgb '" +
             controller_colour(s.controller) + "'";
        first = false;
      }
      b += "\n";
    }
    draw("metrics", b + "unset multiplot\n", 1000, 1100);
  }
  // Fig. 9 / 17: the cumulative integral of |u| (IAC so far).
  {
    std::string b = "set multiplot layout 4,1 title '" + title + ": cumulative IAC, h sum |u| (paper Fig. 9, 17)'\nset xlabel 't (s)'\n";
    const std::string hh = std::to_string(h);
    for (const auto& [c, u] : std::vector<std::array<std::string, 2>>{{"T", "(N s)"}, {"tau_phi", "(N m s)"}, {"tau_theta", "(N m s)"}, {"tau_psi", "(N m s)"}}) {
      b += "set ylabel 'IAC " + c + " " + u + "'\nplot ";
      bool first = true;
      for (const auto& s : series) {
        b += (first ? "" : ", \\\n     ") + std::string("acc=0, '") + s.timeseries + "' using " + t + ":(acc=acc+abs(column('" + c + "'))*" + hh +
             ", acc) with lines lc rgb '" + controller_colour(s.controller) + "' title '" + s.controller + "'";
        first = false;
      }
      b += "\n";
    }
    draw("cumulative_iac", b + "unset multiplot\n", 1000, 1100);
  }
  return written;
}

}  // namespace quadtune
