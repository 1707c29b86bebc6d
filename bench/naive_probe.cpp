// quadtune_naive_probe: the naive probe, the speed reference of the throughput target
//   "200-run PID campaign with one RK4 step: <= 0.5x the naive probe".
//
// What it measures. It loads experiments/conical.toml through the project's loader
// (load_experiment, experiments/io/config.h), so it flies the file's parameters, with
// experiment.integration_substeps forced to 1 and experiment.controller to pid. Then it flies
// runs 1..N (seed = run number, N = 200) in a deliberately plain, single-threaded scalar loop of
// the same equations, written out below: no Eigen, no SIMD, no lanes, no OpenMP, std::sin/cos,
// the build's ordinary -O2. Per control step k (t = k h), in the order of sim/simulator.cpp:
//   1. measure: position and attitude + Gaussian noise (velocity and gyro noise when set);
//   2. backstepping eq. (22)-(28) on the reference at t (scenario.trajectory->at(t)), the tilt
//      limit on phi_ref, theta_ref, thrust saturation;
//   3. PID eq. (38) per axis with the scenario's gains and derivative source, torque saturation,
//      the actuator lag (time constants; a transport delay is refused);
//   4. the tracking-metric sums of sim/metrics.cpp on the 6 channels (RMSE, MAE, IAE, ISE, ITAE,
//      ITSE, IAC), e = reference - true state, u = applied T and torques;
//   5. the true mass (weight change), the disturbances of eq. (43)-(47) at t + h/2, and one
//      classical RK4 step of the plant eq. (1)-(4) over the period (integration_substeps steps);
//   6. the divergence checks on the state at t + h.
// Not in the probe (so it does less work than quadtune's flight, never more): the requirement
// metrics (sim/requirements.h), the saturation counts, the fault messages.
// It is a speed reference, not a bit-identical copy: its noise comes from std::mt19937_64 and
// std::normal_distribution seeded with the run number (quadtune uses xoshiro256++ and run seeds
// derive_seed(seed, i)), so its mean RMSE of x agrees with quadtune's summary in magnitude only.
//
// With --quadtune PATH it also runs, as a child process, the command of the target
//   PATH verify <experiment> --controllers pid --set experiment.integration_substeps=1
//        --runs N --threads 1 --quiet --out <fresh temporary directory>
// times its wall clock (and its CPU time, from wait4), reads the mean RMSE of x from the
// campaign's summary.csv and prints the ratio quadtune / probe (target: <= 0.5). The quadtune
// figure includes the whole command (loading, statistics with the BCa bootstrap, the files).
// With --repeat R each side is timed R times, alternating, and the ratio uses the fastest of each
// (the machine is shared: the minimum is the least disturbed measure).
//
// Build and run (from the source tree):
//   cmake --build build-u --target quadtune_naive_probe quadtune -j1
//   build-u/bench/quadtune_naive_probe --quadtune build-u/experiments/quadtune --repeat 5
// Options: --experiment PATH (default experiments/conical.toml), --runs N (default 200),
// --repeat R (default 1), --quadtune PATH, --quadtune-arg ARG (appended to the verify command;
// repeatable, e.g. --quadtune-arg --ci --quadtune-arg t), --set KEY=VALUE (an experiment key for
// both sides, repeatable; e.g. --set noise.enabled=false makes every run the same flight, and
// the two mean RMSEs of x then agree to rounding: a check that the probe flies the same equations).
// Output: one line per measure ("probe ..." / "quadtune ...": runs, wall s, CPU s, us per run,
// mean RMSE x), then "ratio ...".
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "experiments/io/config.h"

extern char** environ;

namespace {

using namespace quadtune;

double cpu_now_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double wall_now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// The plant eq. (1)-(4): ds/dt for s = [x y z vx vy vz phi theta psi p q r].
void derivative(const double* s, double a_thrust, double g, double d_z, const double* ang_acc,
                double cx, double cy, double cz, double* d) {
  const double sphi = std::sin(s[6]), cphi = std::cos(s[6]);
  const double sth = std::sin(s[7]), cth = std::cos(s[7]);
  const double spsi = std::sin(s[8]), cpsi = std::cos(s[8]);
  const double tth = sth / cth;
  const double p = s[9], q = s[10], r = s[11];
  d[0] = s[3];
  d[1] = s[4];
  d[2] = s[5];
  d[3] = a_thrust * (cphi * sth * cpsi + sphi * spsi);
  d[4] = a_thrust * (cphi * sth * spsi - sphi * cpsi);
  d[5] = a_thrust * cphi * cth - g + d_z;
  d[6] = p + sphi * tth * q + cphi * tth * r;
  d[7] = cphi * q - sphi * r;
  d[8] = (sphi * q + cphi * r) / cth;
  d[9] = cx * q * r + ang_acc[0];
  d[10] = cy * p * r + ang_acc[1];
  d[11] = cz * p * q + ang_acc[2];
}

double clampd(double v, double lo, double hi) { return v < lo ? lo : (v > hi ? hi : v); }

struct ProbeResult {
  bool ok = true;
  double metric[6][7] = {};  // channel x metric (RMSE, MAE, IAE, ISE, ITAE, ITSE, IAC)
};

// One flight of the scenario with noise seed `seed`, plainly.
ProbeResult fly(const Scenario& sc, std::uint64_t seed) {
  const double h = sc.control_period_s;
  const long n_steps = sc.steps();
  const int substeps = sc.integration_substeps;
  const double m = sc.plant.mass, g = sc.plant.g;
  const double Ix = sc.plant.Ix, Iy = sc.plant.Iy, Iz = sc.plant.Iz;
  const double I[3] = {Ix, Iy, Iz};
  const double cx = (Iy - Iz) / Ix, cy = (Iz - Ix) / Iy, cz = (Ix - Iy) / Iz;
  const PositionGains& k = sc.position_gains;
  const ActuatorLimits& lim = sc.limits;
  const DivergenceBounds& div = sc.divergence;
  const DerivativeSource dsrc = sc.controller.derivative.source;
  const double b_filt = -std::expm1(-2.0 * 3.14159265358979323846 * sc.controller.derivative.cutoff_hz * h);
  double lag_a[4];
  for (int i = 0; i < 4; ++i) {
    const double c = sc.actuators.time_constant_s[i];
    lag_a[i] = c > 0.0 ? -std::expm1(-h / c) : 1.0;
  }

  std::mt19937_64 eng(seed), veng(seed ^ 0x9E3779B97F4A7C15ULL), reng(seed ^ 0xBF58476D1CE4E5B9ULL);
  std::normal_distribution<double> normal(0.0, 1.0), vnormal(0.0, 1.0), rnormal(0.0, 1.0);

  double s[12];
  for (int i = 0; i < 12; ++i) s[i] = sc.initial_state[i];

  // PID state per axis.
  double sum_e[3] = {0, 0, 0}, prev_e[3] = {0, 0, 0}, prev_ref[3] = {0, 0, 0}, d_filt[3] = {0, 0, 0};
  bool first = true;
  double act[4] = {0, 0, 0, 0};  // the actuators' output (lag state)

  // Metric sums per channel.
  double s_abs[6] = {}, s_sq[6] = {}, s_tabs[6] = {}, s_tsq[6] = {}, s_u[6] = {};
  long rows = 0;
  bool ok = true;

  ReferencePoint ref = sc.trajectory->at(0.0);
  for (long step = 0; step < n_steps; ++step) {
    const double t = static_cast<double>(step) * h;

    // 1. measurement
    double mp[3] = {s[0], s[1], s[2]}, ma[3] = {s[6], s[7], s[8]};
    double mv[3] = {s[3], s[4], s[5]}, mr[3] = {s[9], s[10], s[11]};
    if (sc.noise.enabled) {
      for (int i = 0; i < 3; ++i) mp[i] += sc.noise.position_std_m * normal(eng);
      for (int i = 0; i < 3; ++i) ma[i] += sc.noise.attitude_std_rad * normal(eng);
      if (sc.noise.velocity_std_mps > 0.0)
        for (int i = 0; i < 3; ++i) mv[i] += sc.noise.velocity_std_mps * vnormal(veng);
      if (sc.noise.rate_std_radps > 0.0)
        for (int i = 0; i < 3; ++i) mr[i] += sc.noise.rate_std_radps * rnormal(reng);
    }

    // 2. backstepping eq. (22)-(28), tilt limit
    double ep[3], ev[3];
    for (int i = 0; i < 3; ++i) {
      ep[i] = ref.pos[i] - mp[i];
      ev[i] = ref.vel[i] - mv[i];
    }
    const double thrust_cmd = m / (std::cos(ma[0]) * std::cos(ma[1])) *
                              (ref.acc[2] + g + (1.0 + k.k5 * k.k6) * ep[2] + (k.k5 + k.k6) * ev[2]);
    const double T_div = std::max(thrust_cmd, 1e-3 * m * g);
    const double Ux = m / T_div * (ref.acc[0] + (1.0 + k.k1 * k.k2) * ep[0] + (k.k1 + k.k2) * ev[0]);
    const double Uy = m / T_div * (ref.acc[1] + (1.0 + k.k3 * k.k4) * ep[1] + (k.k3 + k.k4) * ev[1]);
    const double spr = std::sin(ref.psi), cpr = std::cos(ref.psi);
    double phi_ref = std::asin(clampd(Ux * spr - Uy * cpr, -1.0, 1.0));
    double theta_ref = std::asin(clampd((Ux * cpr + Uy * spr) / std::cos(phi_ref), -1.0, 1.0));
    phi_ref = clampd(phi_ref, -lim.tilt_max_rad, lim.tilt_max_rad);
    theta_ref = clampd(theta_ref, -lim.tilt_max_rad, lim.tilt_max_rad);

    // 3. PID eq. (38) per axis
    const double aref[3] = {phi_ref, theta_ref, ref.psi};
    double euler_rate[3] = {0, 0, 0};
    if (dsrc == DerivativeSource::kGyro) {
      const double sp = std::sin(ma[0]), cp = std::cos(ma[0]), ct = std::cos(ma[1]), tt = std::tan(ma[1]);
      euler_rate[0] = mr[0] + sp * tt * mr[1] + cp * tt * mr[2];
      euler_rate[1] = cp * mr[1] - sp * mr[2];
      euler_rate[2] = (sp * mr[1] + cp * mr[2]) / ct;
    }
    double u_cmd[4];
    u_cmd[0] = clampd(thrust_cmd, lim.thrust_min_N, lim.thrust_max_N);
    for (int a = 0; a < 3; ++a) {
      const PidGains& gn = sc.controller.pid[a];
      const double e = aref[a] - ma[a];
      sum_e[a] += e;
      double deriv;
      if (dsrc == DerivativeSource::kDifference) {
        deriv = first ? 0.0 : (e - prev_e[a]) / h;
      } else if (dsrc == DerivativeSource::kGyro) {
        deriv = (first ? 0.0 : (aref[a] - prev_ref[a]) / h) - euler_rate[a];
      } else {
        const double q = first ? 0.0 : (e - prev_e[a]) / h;
        d_filt[a] = d_filt[a] + b_filt * (q - d_filt[a]);
        deriv = d_filt[a];
      }
      const double u = gn.kp * e + gn.ki * h * sum_e[a] + gn.kd * deriv;
      prev_e[a] = e;
      prev_ref[a] = aref[a];
      u_cmd[1 + a] = clampd(u, -lim.torque_max_Nm[a], lim.torque_max_Nm[a]);
    }
    for (int i = 0; i < 4; ++i) act[i] = first ? u_cmd[i] : act[i] + lag_a[i] * (u_cmd[i] - act[i]);
    first = false;

    // 4. metrics
    const double e6[6] = {ref.pos[0] - s[0], ref.pos[1] - s[1], ref.pos[2] - s[2],
                          phi_ref - s[6],    theta_ref - s[7],  ref.psi - s[8]};
    const double u6[6] = {0.0, 0.0, act[0], act[1], act[2], act[3]};
    for (int c = 0; c < 6; ++c) {
      const double ae = std::abs(e6[c]), e2 = e6[c] * e6[c];
      s_abs[c] += ae;
      s_sq[c] += e2;
      s_tabs[c] += t * ae;
      s_tsq[c] += t * e2;
      s_u[c] += std::abs(u6[c]);
    }
    ++rows;

    // 5. forcing and one RK4 step (integration_substeps of them) over [t, t + h)
    const bool changed = sc.weight_change.enabled && t >= sc.weight_change.time_s;
    const double mass = m * sc.true_mass_factor * (changed ? sc.weight_change.factor : 1.0);
    double d_z = 0.0, d_tau[3] = {0, 0, 0};
    if (sc.disturbances_enabled) {
      const double td = t + 0.5 * h;
      for (const DisturbanceTerm& d : sc.disturbances) {
        if (!(td > d.t_start && td < d.t_end)) continue;
        double amp = d.amplitude;
        const int axis = d.channel == DisturbanceChannel::kPhi     ? 0
                         : d.channel == DisturbanceChannel::kTheta ? 1
                         : d.channel == DisturbanceChannel::kPsi   ? 2
                                                                   : -1;
        if (axis >= 0 && !std::isnan(d.angular_value))
          amp = sc.disturbance_angular_unit == AngularDisturbanceUnit::kTorque ? d.angular_value
                                                                               : d.angular_value * I[axis];
        double x = amp;
        if (d.shape == DisturbanceShape::kSinCos) x *= std::sin(d.omega1 * td) * std::cos(d.omega2 * td);
        if (d.shape == DisturbanceShape::kSine) x *= std::sin(d.omega1 * td + d.phase);
        if (axis < 0)
          d_z += x;
        else
          d_tau[axis] += x;
      }
    }
    const double a_thrust = act[0] / mass;
    const double ang_acc[3] = {(act[1] + d_tau[0]) / Ix, (act[2] + d_tau[1]) / Iy, (act[3] + d_tau[2]) / Iz};
    const double dt = h / substeps;
    for (int sub = 0; sub < substeps; ++sub) {
      double k1[12], k2[12], k3[12], k4[12], y[12];
      derivative(s, a_thrust, g, d_z, ang_acc, cx, cy, cz, k1);
      for (int i = 0; i < 12; ++i) y[i] = s[i] + 0.5 * dt * k1[i];
      derivative(y, a_thrust, g, d_z, ang_acc, cx, cy, cz, k2);
      for (int i = 0; i < 12; ++i) y[i] = s[i] + 0.5 * dt * k2[i];
      derivative(y, a_thrust, g, d_z, ang_acc, cx, cy, cz, k3);
      for (int i = 0; i < 12; ++i) y[i] = s[i] + dt * k3[i];
      derivative(y, a_thrust, g, d_z, ang_acc, cx, cy, cz, k4);
      for (int i = 0; i < 12; ++i) s[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }

    // 6. divergence checks at t + h (the reference there is the next step's)
    ref = sc.trajectory->at(static_cast<double>(step + 1) * h);
    bool finite = true;
    for (int i = 0; i < 12; ++i) finite = finite && std::isfinite(s[i]);
    const double ex = ref.pos[0] - s[0], ey = ref.pos[1] - s[1], ez = ref.pos[2] - s[2];
    if (!finite || std::max(std::abs(s[6]), std::abs(s[7])) > div.max_tilt_rad ||
        std::sqrt(ex * ex + ey * ey + ez * ez) > div.max_position_error_m ||
        std::abs(ref.psi - s[8]) > div.max_yaw_error_rad || s[2] < div.min_altitude_m) {
      ok = false;
      break;
    }
  }

  ProbeResult r;
  r.ok = ok;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  for (int c = 0; c < 6; ++c) {
    const double n = static_cast<double>(rows);
    double* mc = r.metric[c];
    mc[0] = std::sqrt(s_sq[c] / n);
    mc[1] = s_abs[c] / n;
    mc[2] = h * s_abs[c];
    mc[3] = h * s_sq[c];
    mc[4] = h * s_tabs[c];
    mc[5] = h * s_tsq[c];
    mc[6] = (c < 2) ? nan : h * s_u[c];
  }
  return r;
}

struct Measure {
  double wall_s = 0, cpu_s = 0, mean_rmse_x = 0;
  long diverged = 0;
  double checksum = 0;  // every metric of every ok run: keeps the compiler from dropping any sum
};

Measure run_probe(const Scenario& sc, long runs) {
  Measure m;
  const double w0 = wall_now_s(), c0 = cpu_now_s();
  double sum_rmse_x = 0.0;
  long ok_runs = 0;
  for (long i = 1; i <= runs; ++i) {
    const ProbeResult r = fly(sc, static_cast<std::uint64_t>(i));
    if (!r.ok) {
      ++m.diverged;
      continue;
    }
    ++ok_runs;
    sum_rmse_x += r.metric[0][0];
    for (int c = 0; c < 6; ++c)
      for (int j = 0; j < 7; ++j)
        if (!std::isnan(r.metric[c][j])) m.checksum += r.metric[c][j];
  }
  m.wall_s = wall_now_s() - w0;
  m.cpu_s = cpu_now_s() - c0;
  m.mean_rmse_x = ok_runs ? sum_rmse_x / static_cast<double>(ok_runs) : std::numeric_limits<double>::quiet_NaN();
  return m;
}

// The mean of pid,x,RMSE in a campaign's summary.csv (columns controller,channel,metric,n,mean,...).
double summary_rmse_x(const std::filesystem::path& csv) {
  std::ifstream in(csv);
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("pid,x,RMSE,", 0) != 0) continue;
    std::stringstream ss(line);
    std::string field;
    for (int i = 0; i < 5 && std::getline(ss, field, ','); ++i) {
    }
    return std::strtod(field.c_str(), nullptr);
  }
  return std::numeric_limits<double>::quiet_NaN();
}

// Runs `args` as a child process; wall and CPU (user + sys, from wait4) time. False on failure.
bool run_child(const std::vector<std::string>& args, double& wall_s, double& cpu_s) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const double w0 = wall_now_s();
  pid_t pid = 0;
  if (posix_spawn(&pid, argv[0], nullptr, nullptr, argv.data(), environ) != 0) return false;
  int status = 0;
  rusage ru{};
  if (wait4(pid, &status, 0, &ru) != pid) return false;
  wall_s = wall_now_s() - w0;
  cpu_s = static_cast<double>(ru.ru_utime.tv_sec + ru.ru_stime.tv_sec) +
          1e-6 * static_cast<double>(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
  return WIFEXITED(status) && WEXITSTATUS(status) == 0;
}

void print_line(const char* who, long runs, const Measure& m, const char* note) {
  std::printf("%-8s runs=%ld wall_s=%.4f cpu_s=%.4f us_per_run=%.1f mean_rmse_x=%.9g diverged=%ld%s\n", who,
              runs, m.wall_s, m.cpu_s, 1e6 * m.wall_s / static_cast<double>(runs), m.mean_rmse_x, m.diverged,
              note);
}

}  // namespace

int main(int argc, char** argv) {
  std::string experiment = QUADTUNE_SOURCE_DIR "/experiments/conical.toml";
  std::string quadtune_bin;
  std::vector<std::string> extra;
  std::vector<std::string> sets = {"experiment.integration_substeps=1", "experiment.controller=\"pid\""};
  long runs = 200;
  int repeat = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--experiment" && has_value) {
      experiment = argv[++i];
    } else if (a == "--quadtune" && has_value) {
      quadtune_bin = argv[++i];
    } else if (a == "--quadtune-arg" && has_value) {
      extra.emplace_back(argv[++i]);
    } else if (a == "--set" && has_value) {
      sets.emplace_back(argv[++i]);
    } else if (a == "--runs" && has_value) {
      runs = std::atol(argv[++i]);
    } else if (a == "--repeat" && has_value) {
      repeat = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr,
                   "usage: %s [--experiment PATH] [--runs N] [--repeat R] [--quadtune PATH] "
                   "[--quadtune-arg ARG]... [--set KEY=VALUE]...\n",
                   argv[0]);
      return a == "-h" || a == "--help" ? 0 : 2;
    }
  }
  if (runs < 1 || repeat < 1) {
    std::fprintf(stderr, "--runs and --repeat must be >= 1\n");
    return 2;
  }

  Scenario sc;
  try {
    sc = load_experiment(experiment, sets).scenario;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  if (sc.actuators.delay_steps != 0) {
    std::fprintf(stderr, "the probe has no actuator delay (actuators.delay_steps = %d)\n", sc.actuators.delay_steps);
    return 1;
  }
  std::printf("experiment %s: %ld steps of %g s, %d RK4 step(s) per period, controller pid\n", experiment.c_str(),
              sc.steps(), sc.control_period_s, sc.integration_substeps);

  std::filesystem::path tmp;
  if (!quadtune_bin.empty()) {
    std::string templ = (std::filesystem::temp_directory_path() / "quadtune_naive_probe.XXXXXX").string();
    if (!mkdtemp(templ.data())) {
      std::perror("mkdtemp");
      return 1;
    }
    tmp = templ;
  }

  Measure best_probe, best_qt;
  best_probe.wall_s = best_qt.wall_s = std::numeric_limits<double>::infinity();
  best_probe.cpu_s = best_qt.cpu_s = std::numeric_limits<double>::infinity();
  double checksum = 0.0;
  int rc = 0;
  for (int rep = 0; rep < repeat; ++rep) {
    const Measure p = run_probe(sc, runs);
    checksum += p.checksum;
    print_line("probe", runs, p, "");
    if (p.wall_s < best_probe.wall_s) best_probe = p;
    best_probe.cpu_s = std::min(best_probe.cpu_s, p.cpu_s);

    if (quadtune_bin.empty()) continue;
    const std::filesystem::path out = tmp / ("verify-" + std::to_string(rep));
    std::vector<std::string> cmd = {quadtune_bin, "verify", experiment, "--controllers", "pid",
                                    "--set", "experiment.integration_substeps=1", "--runs", std::to_string(runs),
                                    "--threads", "1", "--quiet", "--out", out.string()};
    for (std::size_t j = 2; j < sets.size(); ++j) {  // the user's --set (the first two are in cmd)
      cmd.emplace_back("--set");
      cmd.push_back(sets[j]);
    }
    cmd.insert(cmd.end(), extra.begin(), extra.end());
    Measure q;
    if (!run_child(cmd, q.wall_s, q.cpu_s)) {
      std::fprintf(stderr, "quadtune verify failed:");
      for (const std::string& c : cmd) std::fprintf(stderr, " %s", c.c_str());
      std::fprintf(stderr, "\n");
      rc = 1;
      break;
    }
    q.mean_rmse_x = summary_rmse_x(out / "summary.csv");
    print_line("quadtune", runs, q, " (summary.csv; run seeds derive_seed(1, i))");
    if (q.wall_s < best_qt.wall_s) best_qt = q;
    best_qt.cpu_s = std::min(best_qt.cpu_s, q.cpu_s);
  }
  if (!tmp.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(tmp, ec);
  }
  std::printf("checksum %.17g\n", checksum);
  if (rc == 0 && !quadtune_bin.empty())
    std::printf("ratio quadtune/probe (fastest of %d): wall %.3f, cpu %.3f (target <= 0.5)\n", repeat,
                best_qt.wall_s / best_probe.wall_s, best_qt.cpu_s / best_probe.cpu_s);
  return rc;
}
