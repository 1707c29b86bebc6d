// `quadtune identify`: fit the plant of eq. (1)-(4) to a logged flight (tuning/identify.h) and write
// identified.toml (an override file for --params), report.md, residuals.png and manifest.json.
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include <CLI/CLI.hpp>

#include "experiments/cli/commands.h"
#include "experiments/cli/common.h"
#include "experiments/io/config.h"
#include "experiments/io/flight_log.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/io/plot.h"
#include "experiments/io/provenance.h"
#include "experiments/workflows/settings.h"
#include "sim/keys.h"
#include "tuning/identify.h"

namespace quadtune::cli {
namespace fs = std::filesystem;
namespace {

struct IdentifyArgs {
  std::string log, experiment, columns = "true", out;
  std::vector<std::string> fit, set, params;
  int segment_steps = 50, threads = 1;
  bool quiet = false;
  ProgressOptions progress;
};

constexpr const char* kStateNames[12] = {"x",   "y",     "z",   "vx", "vy", "vz",
                                         "phi", "theta", "psi", "p",  "q",  "r"};

std::string identified_toml(const IdentifyResult& r, const std::string& command) {
  std::string t =
      "# quadtune identify: the fitted plant as an override file (quadtune simulate|tune|verify --params "
      "identified.toml).\n";
  t += "# command: " + command + "\n";
  for (const auto& p : r.parameters)
    t += "# " + p.name + ": " + number_text(p.estimate) + " +- " + number_text(p.std_error) +
         " (standard error; start " + number_text(p.start) +
         (p.identifiable ? "" : "; NOT identifiable from this log") + ")\n";
  t += "# constant disturbances (d_*), when fitted, are nuisance parameters: reported above, not written as "
       "keys.\n";
  for (const auto& p : r.parameters)
    if (p.name.rfind("plant.", 0) == 0 && p.identifiable)
      t += p.name + " = " + number_text(p.estimate) + "\n";
  return t;
}

std::string report(const IdentifyResult& r, const IdentifyArgs& a, const std::string& command,
                   const std::string& plot_error) {
  std::ostringstream o;
  o << "# quadtune identify: " << a.log << "\n\nCommand: `" << command << "`\n\n";
  o << "Columns: " << a.columns << "; segments of " << a.segment_steps << " control periods ("
    << r.num_segments << " segments); " << r.num_residuals << " residuals, " << r.num_free_parameters
    << " free parameters; residual variance sigma^2 = " << number_text(r.residual_variance, 6)
    << " (standard errors scaled by it).\n\n";
  o << "## Estimates\n\n| parameter | start | estimate | standard error | 95 % interval | identifiable "
       "|\n|---|---|---|---|---|---|\n";
  for (const auto& p : r.parameters)
    o << "| `" << p.name << "` | " << number_text(p.start, 6) << " | " << number_text(p.estimate, 9) << " | "
      << number_text(p.std_error, 3) << " | [" << number_text(p.ci_low, 7) << ", "
      << number_text(p.ci_high, 7) << "] | " << (p.identifiable ? "yes" : "**no**") << " |\n";
  if (!r.covariance_message.empty()) o << "\nCovariance: " << r.covariance_message << "\n";
  o << "\n## Correlation\n\n|";
  for (const auto& p : r.parameters) o << " | `" << p.name << "`";
  o << " |\n|---";
  for (std::size_t i = 0; i < r.parameters.size(); ++i) o << "|---";
  o << "|\n";
  for (std::size_t i = 0; i < r.parameters.size(); ++i) {
    o << "| `" << r.parameters[i].name << "`";
    for (std::size_t j = 0; j < r.parameters.size(); ++j)
      o << " | " << number_text(r.correlation(static_cast<long>(i), static_cast<long>(j)), 3);
    o << " |\n";
  }
  o << "\n## Residual RMS per state (predicted - logged)\n\n| state | RMS |\n|---|---|\n";
  for (int i = 0; i < 12; ++i)
    o << "| " << kStateNames[i] << " | " << number_text(r.residual_rms[i], 4) << " |\n";
  o << "\n## Ceres\n\n"
    << r.iterations << " iterations, termination " << r.termination << ", "
    << number_text(r.solver_seconds, 4) << " s.\n\n```\n"
    << r.brief_report << "\n```\n\n![residuals](residuals.png)\n";
  if (!plot_error.empty()) o << "\n(residuals.png not drawn: " << plot_error << ")\n";
  return o.str();
}

// Logged vs predicted: each segment propagated from the logged true state with the estimate (the
// one integrator of sim/plant.h), written as a CSV for gnuplot. Needs the true-state columns.
std::string prediction_csv(const FlightLog& log, const ModelParameters& m, int segment_steps) {
  std::string out = "t,x,y,z,phi,theta,psi,x_pred,y_pred,z_pred,phi_pred,theta_pred,psi_pred\n";
  PlantForcing f;
  f.mass_kg = m.plant.mass;
  f.d_z = m.d_z;
  f.d_torque_Nm = m.d_torque_Nm;
  StateVector s = log.state.front();
  for (std::size_t k = 0; k < log.rows(); ++k) {
    if (k % static_cast<std::size_t>(segment_steps) == 0) s = log.state[k];
    append_number(out, log.t[k]);
    for (int i : {0, 1, 2, 6, 7, 8}) {
      out += ',';
      append_number(out, log.state[k][i]);
    }
    for (int i : {0, 1, 2, 6, 7, 8}) {
      out += ',';
      append_number(out, s[i]);
    }
    out += '\n';
    integrate_period(m.plant, log.input[k], f, log.control_period_s, log.integration_substeps, s);
  }
  return out;
}

std::string residual_plot_script() {
  std::string s = png_terminal("residuals.png", 1000, 1000);
  s += "set datafile separator ','\nset grid\nset key outside right top\nset multiplot layout 3,2 title "
       "'logged (grey) vs predicted by the fitted plant (blue), per segment'\n";
  const char* names[6] = {"x", "y", "z", "phi", "theta", "psi"};
  const char* units[6] = {"(m)", "(m)", "(m)", "(rad)", "(rad)", "(rad)"};
  for (int i = 0; i < 6; ++i)
    s += std::string("set xlabel 't (s)'\nset ylabel '") + names[i] + " " + units[i] +
         "'\nplot '.pred.csv' using 1:" + std::to_string(2 + i) +
         " with lines lw 3 lc rgb '#bbbbbb' title 'logged', '' using 1:" + std::to_string(8 + i) +
         " with lines lw 1 lc rgb '#1f77b4' title 'predicted'\n";
  return s + "unset multiplot\n";
}

// What identify reads before it fits: the experiment, the options from the flags, the log.
// Throws ConfigError or std::invalid_argument naming the flag or file.
struct IdentifyInputs {
  Experiment ex;
  FlightLog log;
  IdentifyOptions opt;
  ModelParameters start;
};

IdentifyInputs read_identify_inputs(const IdentifyArgs& a) {
  IdentifyInputs in;
  in.ex =
      load_checked_experiment(a.experiment, a.set, std::vector<fs::path>(a.params.begin(), a.params.end()));
  const Scenario& sc = in.ex.scenario;
  IdentifyOptions& opt = in.opt;
  const auto cols = log_columns_from_string(a.columns);
  if (!cols) throw ConfigError("--columns: found \"" + a.columns + "\", expected true or measured");
  if (!a.fit.empty()) opt.fit = a.fit;
  for (const auto& f : opt.fit)
    if (std::find(kIdentifyParameterNames.begin(), kIdentifyParameterNames.end(), f) ==
        kIdentifyParameterNames.end())
      throw ConfigError(
          "--fit: found \"" + f +
          "\", expected plant.mass, plant.Ix, plant.Iy, plant.Iz, d_z, d_phi, d_theta or d_psi");
  opt.segment_steps = a.segment_steps;
  opt.columns = *cols;
  opt.threads = a.threads;
  opt.position_noise_std_m = sc.noise.position_std_m > 0 ? sc.noise.position_std_m : opt.position_noise_std_m;
  opt.attitude_noise_std_rad =
      sc.noise.attitude_std_rad > 0 ? sc.noise.attitude_std_rad : opt.attitude_noise_std_rad;
  std::string err;
  if (!opt.IsValid(&err)) throw ConfigError(err);
  FlightLogReadOptions ro;
  ro.columns = opt.columns;
  ro.control_period_s = sc.control_period_s;
  ro.integration_substeps = sc.integration_substeps;
  ro.min_rows = opt.segment_steps + 1;
  in.log = read_flight_log_csv(a.log, ro);
  in.start.plant = sc.plant;
  return in;
}

// residuals.png, drawn from the log's true states (read again when the fit used the measured
// ones); "" when drawn, else why not.
std::string draw_residuals(OutputFolder& folder, const IdentifyArgs& a, const IdentifyInputs& in,
                           const IdentifyResult& r) {
  try {
    FlightLogReadOptions tro;
    tro.columns = LogColumns::kTrue;
    tro.control_period_s = in.log.control_period_s;
    tro.integration_substeps = in.log.integration_substeps;
    const FlightLog truth = in.opt.columns == LogColumns::kTrue ? in.log : read_flight_log_csv(a.log, tro);
    folder.write(".pred.csv", prediction_csv(truth, r.estimate, in.opt.segment_steps));
    const std::string plot_error = run_gnuplot(folder.path(""), residual_plot_script());
    folder.remove(".pred.csv");
    return plot_error;
  } catch (const ConfigError& e) {
    return std::string("the log has no true-state columns to propagate from (") + e.what() + ")";
  }
}

// The manifest's "identify" object: the log, the options, the estimates and how the fit ended.
nlohmann::json identify_manifest(const IdentifyArgs& a, const IdentifyInputs& in, const IdentifyResult& r) {
  nlohmann::json est = nlohmann::json::array();
  for (const auto& p : r.parameters)
    est.push_back(
        {{"name", p.name},
         {"start", p.start},
         {"estimate", p.estimate},
         {"std_error", std::isfinite(p.std_error) ? nlohmann::json(p.std_error) : nlohmann::json(nullptr)},
         {"identifiable", p.identifiable}});
  return {{"log", a.log},
          {"log_sha256", file_sha256(a.log)},
          {"columns", a.columns},
          {"segment_steps", in.opt.segment_steps},
          {"rows", in.log.rows()},
          {"estimates", est},
          {"termination", r.termination},
          {"iterations", r.iterations},
          {"converged", r.converged},
          {"covariance_ok", r.covariance_ok},
          {"residual_variance", r.residual_variance},
          {"solver_seconds", r.solver_seconds},
          {"threads", in.opt.threads}};
}

int run_identify(const IdentifyArgs& a, const std::string& command) {
  IdentifyInputs in;
  try {
    in = read_identify_inputs(a);
  } catch (const ConfigError& e) {
    error("identify", e.what());
    return kExitBadInput;
  } catch (const std::invalid_argument& e) {
    error("identify", e.what());
    return kExitBadInput;
  }
  const fs::path out =
      a.out.empty() ? fs::path("results") / "identify" / fs::path(a.log).stem() : fs::path(a.out);
  try {
    OutputFolder folder(out);
    in.opt.stop = &stop_flag();
    Progress progress(a.progress, !a.quiet,
                      "identify " + fs::path(a.log).filename().string() + ", iterations");
    in.opt.on_iteration = [&](long iteration, double cost) {
      char detail[48];
      std::snprintf(detail, sizeof detail, "cost %.6g", cost);
      progress.update(iteration, 0, detail);
    };
    const IdentifyResult r = identify(in.log, in.start, in.opt);
    progress.finish();
    if (r.interrupted) return interrupted("identify", out);
    folder.write("identified.toml", identified_toml(r, command));
    const std::string plot_error = draw_residuals(folder, a, in, r);
    if (plot_error.empty()) folder.add("residuals.png");
    folder.write("report.md", report(r, a, command, plot_error));
    nlohmann::json m = command_provenance(command);
    m.update(experiment_provenance(in.ex));
    m["identify"] = identify_manifest(a, in, r);
    m["status"] = r.converged ? "ok" : "not_converged";
    if (stop_requested()) return interrupted("identify", out);  // a signal while the files were written
    folder.commit(std::move(m));
    if (!a.quiet) {
      for (const auto& p : r.parameters)
        std::printf("%-10s %14.8g +- %-10.3g (start %g)%s\n", p.name.c_str(), p.estimate, p.std_error,
                    p.start, p.identifiable ? "" : "  not identifiable");
      std::printf("%s, %d iterations, %.2f s; wrote %s\n", r.termination.c_str(), r.iterations,
                  r.solver_seconds, out.string().c_str());
    }
    return kExitOk;
  } catch (...) {
    return exit_code_of_current_exception("identify");
  }
}

}  // namespace

Runner add_identify(CLI::App& app, const std::string& command_line) {
  auto a = std::make_shared<IdentifyArgs>();
  auto* c = app.add_subcommand(
      "identify", "Fit the plant (mass, inertias, constant disturbances) to a logged flight with Ceres");
  c->add_option("log", a->log, "Flight log: a timeseries.csv (columns of docs/outputs.md)")->required();
  c->add_option("--experiment", a->experiment,
                "Experiment file: control period, integration, starting values")
      ->required();
  c->add_option("--fit", a->fit,
                "Parameters to fit (comma separated): plant.mass, plant.Ix, plant.Iy, plant.Iz, d_z, d_phi, "
                "d_theta, d_psi (default the four plant ones)")
      ->delimiter(',')
      ->allow_extra_args(false);
  c->add_option("--segment-steps", a->segment_steps, "Control periods per shooting segment (default 50)")
      ->check(DecimalInteger(1, 10000000));
  c->add_option("--columns", a->columns,
                "true: fit to the true state; measured: to the noisy x_meas..psi_meas only")
      ->check(CLI::IsMember({"true", "measured"}));
  c->add_option("--threads", a->threads,
                "Threads for the residuals (default 1); the estimate does not depend on it")
      ->check(DecimalInteger(1, 1024));
  c->add_option("--params", a->params, "Override file laid over the experiment (repeatable)")
      ->allow_extra_args(false);
  c->add_option("--set", a->set, "Override a key of the experiment (repeatable)")->allow_extra_args(false);
  c->add_option("--out", a->out, "Output directory (default results/identify/<log stem>)")
      ->check(NonEmptyPath());
  c->add_flag("--quiet", a->quiet, "Print nothing on success");
  add_progress_options(c, a->progress);
  return [a, command_line] { return run_identify(*a, command_line); };
}

}  // namespace quadtune::cli
