// Log maps (experiments/io/log_map.h): units and frames converted as computed by hand, files of
// two rates joined on time, quaternions and rotor commands, every bad map and log refused naming
// the file, the key or column and the row; and end to end, simulated flights exported with jitter,
// two rates, a gap and rotor commands, fitted back by identify within 3 standard errors.
#include "experiments/io/log_map.h"

#include <cmath>
#include <cstdint>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "tests/support.h"
#include "tuning/identify.h"

namespace quadtune {
namespace {

using test_support::config_error;
using test_support::TempDirTest;

constexpr double kPi = 3.14159265358979323846;

class LogMapTest : public TempDirTest {
 protected:
  std::filesystem::path put(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
    return dir_ / name;
  }
  LogMap map(const std::string& body) { return read_log_map_file(put("map.toml", "[log]\n" + body)); }
  static MappedLogOptions options(double h = 0.01) {
    MappedLogOptions o;
    o.control_period_s = h;
    o.min_rows = 2;
    return o;
  }
};

const std::string kPoseKeys =
    "x = \"px\"\ny = \"py\"\nz = \"pz\"\nphi = \"r\"\ntheta = \"p\"\npsi = \"yw\"\n"
    "T = \"T\"\ntau_phi = \"a\"\ntau_theta = \"b\"\ntau_psi = \"c\"\n";

TEST_F(LogMapTest, ConvertsMillisecondsMillimetresDegreesAndTheFrdFrame) {
  const auto f = put("log.csv",
                     "time_ms,px,py,pz,r,p,yw,T,a,b,c\n"
                     "1000,1234,-500,2000,90,-45,180,4.2,0.01,0.02,0.03\n"
                     "1010,1244,-500,2000,90,-45,180,4.2,0.01,0.02,0.03\n");
  const LogMap m = map("time = \"time_ms\"\ntime_unit = \"ms\"\nposition_unit = \"mm\"\nangle_unit = \"deg\"\n"
                       "frame = \"frd\"\n" + kPoseKeys);
  EXPECT_EQ(m.columns(), LogColumns::kMeasured);
  const FlightLog log = read_mapped_log({f}, m, options());
  ASSERT_EQ(log.rows(), 2u);
  EXPECT_DOUBLE_EQ(log.t[0], 1.0);
  EXPECT_NEAR(log.t[1], 1.01, 1e-15);
  // mm -> m; frd: y and z change sign, theta and psi too; deg -> rad.
  EXPECT_NEAR(log.state[0][kX], 1.234, 1e-15);
  EXPECT_NEAR(log.state[1][kX], 1.244, 1e-12);
  EXPECT_NEAR(log.state[0][kY], 0.5, 1e-15);
  EXPECT_NEAR(log.state[0][kZ], -2.0, 1e-15);
  EXPECT_NEAR(log.state[0][kPhi], kPi / 2, 1e-15);
  EXPECT_NEAR(log.state[0][kTheta], kPi / 4, 1e-15);
  EXPECT_NEAR(log.state[0][kPsi], -kPi, 1e-15);
  EXPECT_TRUE(std::isnan(log.state[0][kVx]));
  EXPECT_EQ(log.input[0].thrust_N, 4.2);
  EXPECT_EQ(log.input[0].torque_Nm[0], 0.01);
  EXPECT_EQ(log.input[0].torque_Nm[1], -0.02);
  EXPECT_EQ(log.input[0].torque_Nm[2], -0.03);
  EXPECT_FALSE(log.mixer);
}

TEST_F(LogMapTest, JoinsTwoRatesAQuaternionAndRotorCommandsOnTime) {
  // Position at 50 Hz, attitude quaternion (30 deg about z: w = cos 15 deg, z = sin 15 deg) and
  // rotor commands at 100 Hz; time in us.
  const double w = std::cos(kPi / 12), s = std::sin(kPi / 12);
  std::ostringstream pos, att;
  att.precision(17);
  pos << "timestamp,px,py,pz\n";
  att << "timestamp,q0,q1,q2,q3,m1,m2,m3,m4\n";
  for (int k = 0; k <= 4; ++k) {
    if (k % 2 == 0) pos << 20000 * (k / 2) << "," << 0.1 * k << ",0,1\n";
    att << 10000 * k << "," << w << ",0,0," << s << ",0.5,0.6,0.5,0.6\n";
  }
  const auto p = put("pos.csv", pos.str()), a = put("att.csv", att.str());
  const LogMap m = map("time = \"timestamp\"\ntime_unit = \"us\"\nx = \"px\"\ny = \"py\"\nz = \"pz\"\n"
                       "quaternion = [\"q0\", \"q1\", \"q2\", \"q3\"]\nrotors = [\"m1\", \"m2\", \"m3\", \"m4\"]\n"
                       "rotor_unit = \"command\"\n");
  MappedLogOptions o = options();
  o.rotors.command_to_speed = {0.0, 600.0, 0.0};
  const FlightLog log = read_mapped_log({p, a}, m, o);
  ASSERT_EQ(log.rows(), 5u);
  for (int k = 0; k <= 4; ++k) {
    // The 50 Hz position is observed at its samples; between them (10 ms from either, more than
    // h/2) it is not: NaN, which identify leaves out.
    if (k % 2 == 0)
      EXPECT_NEAR(log.state[k][kX], 0.1 * k, 1e-12) << k;
    else
      EXPECT_TRUE(std::isnan(log.state[k][kX])) << k;
    EXPECT_NEAR(log.state[k][kPsi], kPi / 6, 1e-12) << k;
    EXPECT_NEAR(log.state[k][kPhi], 0.0, 1e-12) << k;
  }
  ASSERT_TRUE(log.mixer);
  const ControlInput u = mix_rotor_speeds(o.rotors, {300.0, 360.0, 300.0, 360.0});
  EXPECT_DOUBLE_EQ(log.input[2].thrust_N, u.thrust_N);
  EXPECT_DOUBLE_EQ(log.input[2].torque_Nm[2], u.torque_Nm[2]);
  EXPECT_LT(u.torque_Nm[2], 0.0);  // rotors 2 and 4 (counter-clockwise) faster: a negative yaw torque
}

TEST_F(LogMapTest, EveryBadMapNamesTheFileAndTheKey) {
  struct Case {
    std::string body, must;
  };
  const std::vector<Case> cases = {
      {kPoseKeys + "time_unit = \"sec\"\n", "log.time_unit: found \"sec\", expected one of \"s\", \"ms\", \"us\""},
      {kPoseKeys + "angle_unit = \"grad\"\n", "log.angle_unit"},
      {kPoseKeys + "position_unit = \"cm\"\n", "log.position_unit"},
      {kPoseKeys + "frame = \"ned\"\n", "log.frame"},
      {kPoseKeys + "tme = \"t\"\n", "log.tme: found an unknown key"},
      {kPoseKeys + "rotors = [\"a\", \"b\", \"c\", \"d\"]\n", "log.rotors: found both T/tau_* and rotors"},
      {kPoseKeys + "quaternion = [\"a\", \"b\", \"c\"]\n", "log.quaternion: found an array of 3"},
      {kPoseKeys + "vx = \"vx\"\n", "log.vx: found 1 of vx, vy, vz, p, q, r"},
      {kPoseKeys + "max_gap = -1\n", "log.max_gap"},
      {"y = \"py\"\nz = \"pz\"\n", "log.x: found no column"},
      {"x = \"px\"\ny = \"py\"\nz = \"pz\"\nphi = \"r\"\nT = \"T\"\n", "log.theta: found no column"},
  };
  for (const auto& c : cases) {
    const std::string e = config_error([&] { map(c.body); });
    EXPECT_NE(e.find("map.toml"), std::string::npos) << c.body << e;
    EXPECT_NE(e.find(c.must), std::string::npos) << c.body << "\n" << e;
  }
  EXPECT_NE(config_error([&] { read_log_map_file(put("no.toml", "[lg]\nx = 1\n")); }).find("no.toml"),
            std::string::npos);
}

TEST_F(LogMapTest, EveryBadLogNamesTheFileTheColumnWithItsMapKeyAndTheRow) {
  const LogMap m = map(kPoseKeys);
  const std::string head = "t,px,py,pz,r,p,yw,T,a,b,c\n", row = ",0,0,1,0,0,0,4,0,0,0\n";
  struct Case {
    std::string text, must;
  };
  const std::vector<Case> cases = {
      {"t,px,py,r,p,yw,T,a,b,c\n0,0,0,0,0,0,4,0,0,0\n", "pz (map key log.z of"},
      {head + "0" + row + "0.01,0,zero,1,0,0,0,4,0,0,0\n", "bad.csv:3: py: found \"zero\""},
      {head + "0.02" + row + "0.01" + row, "bad.csv:3: t (map key log.time"},
      {head + "0" + row + "0.01,0,0,1,0,0,0,4,0,0\n", "bad.csv:3: found 10 cells"},
      {head + "0" + row, "bad.csv:2: found 1 data rows"},
  };
  for (const auto& c : cases) {
    const auto f = put("bad.csv", c.text);
    const std::string e = config_error([&] { read_mapped_log({f}, m, options()); });
    EXPECT_NE(e.find(c.must), std::string::npos) << c.text << "\n" << e;
  }
  // A gap (0.01 -> 1 s) leaves two pieces of 2 rows: none holds one segment of 3 rows.
  MappedLogOptions three = options();
  three.min_rows = 3;
  const auto gap = put("gap.csv", head + "0" + row + "0.01" + row + "1" + row + "1.01" + row);
  EXPECT_NE(config_error([&] { read_mapped_log({gap}, m, three); }).find("in 2 piece(s) of at most 2"),
            std::string::npos);
  // A missing column lists what was found; a file the map reads nothing from is named.
  const auto f = put("bad.csv", cases[0].text);
  const std::string missing = config_error([&] { read_mapped_log({f}, m, options()); });
  EXPECT_NE(missing.find("bad.csv: t, px, py, r, p, yw"), std::string::npos) << missing;
  const auto good = put("good.csv", head + "0" + row + "0.01" + row);
  const auto extra = put("extra.csv", "t,u\n0,1\n0.01,2\n");
  EXPECT_NE(config_error([&] { read_mapped_log({good, extra}, m, options()); }).find("extra.csv:1: found none"),
            std::string::npos);
  // Rotor commands outside [0, 1].
  const LogMap rm = map("x = \"px\"\ny = \"py\"\nz = \"pz\"\nphi = \"r\"\ntheta = \"p\"\npsi = \"yw\"\n"
                        "rotors = [\"m1\", \"m2\", \"m3\", \"m4\"]\nrotor_unit = \"command\"\n");
  const auto rf = put("rot.csv", "t,px,py,pz,r,p,yw,m1,m2,m3,m4\n0,0,0,1,0,0,0,0.5,0.5,0.5,0.5\n"
                                 "0.01,0,0,1,0,0,0,0.5,1.5,0.5,0.5\n");
  EXPECT_NE(config_error([&] { read_mapped_log({rf}, rm, options()); })
                .find("rot.csv:3: m2 (map key log.rotors[1] of"),
            std::string::npos);
}

TEST_F(LogMapTest, WithoutAMapAMeasuredTimeseriesIsFittedAsMeasuredAndSaysSo) {
  const auto f = put("timeseries.csv", "t,x_meas,y_meas,z_meas,phi_meas,theta_meas,psi_meas,T,tau_phi,tau_theta,"
                                       "tau_psi\n0,0,0,1,0,0,0,4,0,0,0\n0.01,0,0,1,0,0,0,4,0,0,0\n");
  IdentifyLogRequest q;
  q.files = {f};
  q.options = options();
  const IdentifyLog r = read_identify_log(q);
  EXPECT_EQ(r.columns, LogColumns::kMeasured);
  EXPECT_NE(r.note.find("--columns measured"), std::string::npos) << r.note;
  q.columns = "true";
  EXPECT_NE(config_error([&] { read_identify_log(q); }).find("give --map"), std::string::npos);
  q.files = {put("other.csv", "time,a\n0,1\n")};
  q.columns = "auto";
  EXPECT_NE(config_error([&] { read_identify_log(q); }).find("columns found: time, a"), std::string::npos);
}

TEST_F(LogMapTest, TheMapMayBeTheExperimentsLogTableAndAMapFileWins) {
  const std::string flight = std::string(QUADTUNE_SOURCE_DIR) + "/tests/data/export/flight.toml";
  put("exp.toml", "extends = \"" + flight + "\"\n[log]\ntime_unit = \"ms\"\n" + kPoseKeys);
  const Experiment ex = load_experiment(dir_ / "exp.toml");
  ASSERT_TRUE(ex.document);
  IdentifyLogRequest q;
  q.files = {put("log.csv", "t,px,py,pz,r,p,yw,T,a,b,c\n0,0,0,1,0,0,0,4,0,0,0\n10,0,0,1,0,0,0,4,0,0,0\n")};
  q.experiment_log = ex.document->root["log"].as_table();
  q.experiment_file = (dir_ / "exp.toml").string();
  q.options = options();
  const IdentifyLog r = read_identify_log(q);
  EXPECT_EQ(r.map, q.experiment_file + " [log]");
  EXPECT_EQ(r.log.rows(), 2u);  // t in ms: 0 and 10 ms
  EXPECT_NE(r.note.find("--columns measured"), std::string::npos);
  // A [log] table is not an experiment key: an override file (--params) may not carry one.
  put("over.toml", "[log]\nx = \"px\"\n");
  EXPECT_NE(config_error([&] { load_experiment(dir_ / "exp.toml", {}, {dir_ / "over.toml"}); }).find("[log]"),
            std::string::npos);
  // --map wins over the experiment's table: t in s, the two rows 10 s apart, a gap: two pieces.
  q.map_file = put("map.toml", "[log]\ntime_unit = \"s\"\n" + kPoseKeys);
  q.options.min_rows = 1;  // pieces of one row
  const IdentifyLog m = read_identify_log(q);
  EXPECT_EQ(m.map, q.map_file.string());
  ASSERT_EQ(m.log.rows(), 2u);
  EXPECT_DOUBLE_EQ(m.log.t[1], 10.0);
  EXPECT_EQ(m.log.piece_starts, std::vector<std::size_t>{1});
}

// ---- End to end: simulated flights exported as a logger would, fitted back --------------------

struct Export {
  double jitter_s = 0.0;       // uniform in [-jitter, jitter] on every timestamp
  int position_every = 1;      // position written every n-th period
  double gap_from = 0.0, gap_to = 0.0;  // no position or attitude sample in (from, to)
  bool rotor_commands = false;  // normalised rotor commands instead of T, tau
  double true_kt = 9.0e-6;      // the thrust coefficient the commands are made with
};

// The MINSTD generator: deterministic jitter on every platform.
struct Minstd {
  std::uint64_t s = 1;
  double uniform() {  // in [-1, 1)
    s = (48271 * s) % 2147483647;
    return 2.0 * static_cast<double>(s) / 2147483647.0 - 1.0;
  }
};

// Writes pos.csv and att.csv (timestamp in us) from a flight's measured log.
std::vector<std::filesystem::path> write_export(const std::filesystem::path& dir, const FlightLog& meas,
                                                const Export& e, const RotorParams& nominal) {
  std::ostringstream pos, att;
  pos.precision(12), att.precision(12);
  pos << "timestamp,x_meas,y_meas,z_meas\n";
  att << "timestamp,phi_meas,theta_meas,psi_meas," << (e.rotor_commands ? "c1,c2,c3,c4" : "T,tau_phi,tau_theta,tau_psi")
      << "\n";
  Minstd rng;
  const double d = nominal.arm_length_m / std::sqrt(2.0);
  for (std::size_t k = 0; k < meas.rows(); ++k) {
    const double t = meas.t[k];
    const bool in_gap = t > e.gap_from && t < e.gap_to;
    auto stamp = [&] { return std::llround(1e6 + 1e6 * (t + e.jitter_s * rng.uniform())); };
    const StateVector& s = meas.state[k];
    if (k % e.position_every == 0 && !in_gap) pos << stamp() << "," << s[kX] << "," << s[kY] << "," << s[kZ] << "\n";
    if (in_gap) continue;
    att << stamp() << "," << s[kPhi] << "," << s[kTheta] << "," << s[kPsi];
    const ControlInput& u = meas.input[k];
    if (!e.rotor_commands) {
      att << "," << u.thrust_N << "," << u.torque_Nm[0] << "," << u.torque_Nm[1] << "," << u.torque_Nm[2] << "\n";
      continue;
    }
    // The x mixer inverted (sim/mixer.h) with the true k_T; omega = 600 c (plant.command_to_speed).
    const double A = u.torque_Nm[0] / d, B = u.torque_Nm[1] / d,
                 C = u.torque_Nm[2] * e.true_kt / nominal.drag_coefficient, T = u.thrust_N;
    const double f[4] = {(T + A - B + C) / 4, (T + A + B - C) / 4, (T - A + B + C) / 4, (T - A - B - C) / 4};
    for (double fi : f) att << "," << std::sqrt(fi / e.true_kt) / 600.0;
    att << "\n";
  }
  std::ofstream(dir / "pos.csv") << pos.str();
  std::ofstream(dir / "att.csv") << att.str();
  return {dir / "pos.csv", dir / "att.csv"};
}

// The measured log of the export flight (tests/data/export/flight.toml) of the "different drone".
struct Flight {
  Scenario nominal;  // the experiment as identify reads it: the starting values
  FlightLog meas;
};
Flight fly(double duration) {
  const std::string exp = std::string(QUADTUNE_SOURCE_DIR) + "/tests/data/export/flight.toml";
  const std::string dur = "experiment.duration=" + std::to_string(duration);
  Flight f;
  f.nominal = load_experiment(exp, {dur}).scenario;
  const Scenario truth = load_experiment(exp, {dur, "plant.mass=0.5", "plant.Ix=2.5e-3"}).scenario;
  struct Sink final : StepSink {
    FlightLog log;
    void record(const StepRecord& row, std::span<const double>) override {
      StateVector m = StateVector::Constant(std::numeric_limits<double>::quiet_NaN());
      for (int i = 0; i < 3; ++i) m[kX + i] = row.meas[i], m[kPhi + i] = row.meas[3 + i];
      log.t.push_back(row.t);
      log.state.push_back(m);
      log.input.push_back(row.applied);
    }
  } sink;
  EXPECT_EQ(simulate(truth, &sink).status, RunStatus::kOk);
  f.meas = std::move(sink.log);
  return f;
}

// Fits `fit` on the export `e` and checks each estimate against the truth within 3 SE.
void fit_back(const std::filesystem::path& dir, const Flight& f, const Export& e, const std::vector<std::string>& fit,
              long expected_pieces) {
  const std::string inputs = e.rotor_commands ? "rotors = [\"c1\", \"c2\", \"c3\", \"c4\"]\nrotor_unit = \"command\"\n"
                                              : "T = \"T\"\ntau_phi = \"tau_phi\"\ntau_theta = \"tau_theta\"\n"
                                                "tau_psi = \"tau_psi\"\n";
  std::ofstream(dir / "map.toml") << "[log]\ntime = \"timestamp\"\ntime_unit = \"us\"\nx = \"x_meas\"\ny = \"y_meas\"\n"
                                     "z = \"z_meas\"\nphi = \"phi_meas\"\ntheta = \"theta_meas\"\npsi = \"psi_meas\"\n"
                                  << inputs;
  const Scenario& sc = f.nominal;
  MappedLogOptions o;
  o.control_period_s = sc.control_period_s;
  o.integration_substeps = sc.integration_substeps;
  o.rotors = sc.rotors;
  o.min_rows = 51;
  const FlightLog log = read_mapped_log(write_export(dir, f.meas, e, sc.rotors), read_log_map_file(dir / "map.toml"), o);
  EXPECT_EQ(static_cast<long>(log.piece_starts.size()) + 1, expected_pieces);
  IdentifyOptions opt;
  opt.fit = fit;
  opt.columns = LogColumns::kMeasured;
  opt.position_noise_std_m = sc.noise.position_std_m;
  opt.attitude_noise_std_rad = sc.noise.attitude_std_rad;
  ModelParameters start;
  start.plant = sc.plant;
  start.rotors = sc.rotors;
  if (e.rotor_commands) start.plant.mass = 0.5;  // weighed: k_T and m are seen as k_T / m only
  const IdentifyResult r = identify(log, start, opt);
  EXPECT_TRUE(r.converged) << r.termination;
  for (const auto& p : r.parameters) {
    const double truth = p.name == "plant.mass"                 ? 0.5
                         : p.name == "plant.Ix"                 ? 2.5e-3
                         : p.name == "plant.Iy"                 ? sc.plant.Iy
                         : p.name == "plant.Iz"                 ? sc.plant.Iz
                         : p.name == "plant.thrust_coefficient" ? e.true_kt
                                                                : NAN;
    ASSERT_TRUE(p.identifiable && std::isfinite(p.std_error)) << p.name;
    EXPECT_LT(std::abs(p.estimate - truth), 3.0 * p.std_error)
        << p.name << " " << p.estimate << " +- " << p.std_error << " truth " << truth;
    EXPECT_LT(p.std_error, 0.2 * truth) << p.name;  // the check means something
  }
}

TEST_F(LogMapTest, JitteredMultiRateAndRotorExportsAreFittedBackWithinThreeStandardErrors) {
#ifdef QUADTUNE_SANITIZED_BUILD
  // The instrumented fit is ~17x slower: a 5 s flight and the rotor variant only (the shipped
  // jittered two-rate export is fitted under the sanitizers by tests/cli/test_identify.cpp).
  const double duration = 5.0;
#else
  const double duration = 6.0;
#endif
  const Flight f = fly(duration);
  // Normalised rotor commands, jittered (+-0.2 ms): the thrust coefficient with the mass held.
  Export rotors;
  rotors.jitter_s = 2e-4;
  rotors.rotor_commands = true;
  fit_back(dir_, f, rotors, {"plant.thrust_coefficient", "plant.Ix", "plant.Iy"}, 1);
#ifndef QUADTUNE_SANITIZED_BUILD
  // Jittered and at two rates (position 50 Hz, attitude and inputs 100 Hz).
  Export multi;
  multi.jitter_s = 2e-4;
  multi.position_every = 2;
  fit_back(dir_, f, multi, {"plant.mass", "plant.Ix", "plant.Iy", "plant.Iz"}, 1);
  // Jittered, one rate, with a 0.3 s pause of the logger after the first third: two pieces.
  Export paused;
  paused.jitter_s = 2e-4;
  paused.gap_from = duration / 3, paused.gap_to = duration / 3 + 0.3;
  fit_back(dir_, f, paused, {"plant.mass", "plant.Ix", "plant.Iy", "plant.Iz"}, 2);
#endif
}

}  // namespace
}  // namespace quadtune
