#include "experiments/io/log_map.h"

#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

#include "experiments/io/csv.h"
#include "experiments/io/flight_log.h"
#include "experiments/io/input_file.h"
#include "experiments/io/toml_guard.h"
#include "experiments/io/toml_section.h"
#include "sim/log_resample.h"

namespace quadtune {
namespace fs = std::filesystem;
using toml_section::Section;
using toml_section::shown;

namespace {

constexpr int kPose[6] = {kX, kY, kZ, kPhi, kTheta, kPsi};

const CsvNumberWords kMapNumberWords = {"a finite number", "a number", "a finite number",
                                     "a finite number (out of the double range)"};

// The frame "frd" flips y, z (and their rates), theta, psi, q, r: D = diag(1, -1, -1) on both
// frames, and the ZYX Euler angles of D R D are (phi, -theta, -psi).
bool frd_flips(int i) {
  return i == kY || i == kZ || i == kVy || i == kVz || i == kTheta || i == kPsi || i == kQ || i == kR;
}

// A column the map names: its map key, where it goes, and how it is scaled.
struct Wanted {
  std::string column, key;
  int target;  // 0..11 state, 100+a input a, 200+i rotor i, 300+i quaternion component i
  double scale = 1.0;
};

std::vector<Wanted> wanted_columns(const LogMap& m) {
  std::vector<Wanted> w;
  for (int i = 0; i < 12; ++i)
    if (!m.state[i].empty())
      w.push_back({m.state[i], kStateNames[i], i,
                   (i < kPhi ? m.position_unit_m : m.angle_unit_rad) * (m.frd && frd_flips(i) ? -1.0 : 1.0)});
  for (int i = 0; i < 4; ++i)
    if (!m.quaternion[i].empty())
      w.push_back({m.quaternion[i], "quaternion[" + std::to_string(i) + "]", 300 + i, 1.0});
  for (int a = 0; a < 4; ++a)
    if (!m.inputs[a].empty())
      w.push_back({m.inputs[a], kInputNames[a], 100 + a, (m.frd && (a == 2 || a == 3)) ? -1.0 : 1.0});
  const double rotor_scale = m.rotor_unit == RotorUnit::kRpm ? 2.0 * std::numbers::pi / 60.0 : 1.0;
  for (int i = 0; i < 4; ++i)
    if (!m.rotors[i].empty())
      w.push_back({m.rotors[i], "rotors[" + std::to_string(i) + "]", 200 + i, rotor_scale});
  return w;
}

// Unwraps an angle channel in place: a step of more than pi is taken as a wrap of 2 pi.
void unwrap(std::vector<double>& v) {
  double offset = 0.0;
  for (std::size_t j = 1; j < v.size(); ++j) {
    const double raw = v[j] + offset, step = raw - v[j - 1];
    if (step > std::numbers::pi) offset -= 2.0 * std::numbers::pi * std::round(step / (2.0 * std::numbers::pi));
    if (step < -std::numbers::pi) offset += 2.0 * std::numbers::pi * std::round(-step / (2.0 * std::numbers::pi));
    v[j] += offset;
  }
}

// Euler angles (ZYX, eq. 3) of unit quaternions w x y z, sample by sample.
std::array<std::vector<double>, 3> euler_of(const std::array<std::vector<double>, 4>& q) {
  std::array<std::vector<double>, 3> e;
  for (std::size_t j = 0; j < q[0].size(); ++j) {
    double w = q[0][j], x = q[1][j], y = q[2][j], z = q[3][j];
    const double n = std::sqrt(w * w + x * x + y * y + z * z);
    w /= n, x /= n, y /= n, z /= n;
    e[0].push_back(std::atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)));
    e[1].push_back(std::asin(std::clamp(2.0 * (w * y - z * x), -1.0, 1.0)));
    e[2].push_back(std::atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)));
  }
  return e;
}

std::string map_key_text(const LogMap& m, const std::string& key) {
  return "map key log." + key + (m.source.empty() ? "" : " of " + m.source);
}

}  // namespace

LogColumns LogMap::columns() const {
  for (const auto& s : state)
    if (s.empty()) return LogColumns::kMeasured;
  return LogColumns::kTrue;
}

LogMap timeseries_log_map(LogColumns columns) {
  LogMap m;
  m.source = "the timeseries.csv names (no --map)";
  for (int i = 0; i < 12; ++i) {
    if (columns == LogColumns::kTrue)
      m.state[i] = kStateNames[i];
    else if (i < 3 || (i >= kPhi && i <= kPsi))
      m.state[i] = std::string(kStateNames[i]) + "_meas";
  }
  for (int a = 0; a < 4; ++a) m.inputs[a] = kInputNames[a];
  return m;
}

LogMap read_log_map(const toml::table& log, const std::string& file) {
  Section s(&log, "log", file);
  LogMap m;
  m.source = file;
  m.time = s.text("time", "t");
  const std::string tu = s.text("time_unit", "s", {"s", "ms", "us"});
  m.time_unit_s = tu == "s" ? 1.0 : tu == "ms" ? 1e-3 : 1e-6;
  m.position_unit_m = s.text("position_unit", "m", {"m", "mm"}) == "m" ? 1.0 : 1e-3;
  m.angle_unit_rad = s.text("angle_unit", "rad", {"rad", "deg"}) == "rad" ? 1.0 : std::numbers::pi / 180.0;
  m.frd = s.text("frame", "flu", {"flu", "frd"}) == "frd";
  for (int i = 0; i < 12; ++i) m.state[i] = s.text(kStateNames[i], "");
  for (int a = 0; a < 4; ++a) m.inputs[a] = s.text(kInputNames[a], "");
  auto four = [&](const std::string& key, std::array<std::string, 4>& out) {
    if (!s.has(key)) return;
    const std::vector<std::string> v = s.texts(key, {});
    if (v.size() != 4) s.fail(s.node(key), key, "an array of " + std::to_string(v.size()), "an array of 4 column names");
    for (int i = 0; i < 4; ++i) out[i] = v[i];
  };
  four("quaternion", m.quaternion);
  four("rotors", m.rotors);
  const std::string ru = s.text("rotor_unit", "rad/s", {"rad/s", "rpm", "command"});
  m.rotor_unit = ru == "rad/s" ? RotorUnit::kRadPerS : ru == "rpm" ? RotorUnit::kRpm : RotorUnit::kCommand;
  m.max_gap_s = s.number("max_gap", 0.05, toml_section::positive("(s)"));
  s.finish();
  // The pose: x, y, z and the angles or a quaternion; one kind of input.
  for (int i : {kX, kY, kZ})
    if (m.state[i].empty()) s.fail(nullptr, kStateNames[i], "no column", "the column of " + std::string(kStateNames[i]));
  const bool euler = !m.state[kPhi].empty() || !m.state[kTheta].empty() || !m.state[kPsi].empty();
  if (euler == !m.quaternion[0].empty())
    s.fail(nullptr, euler ? "quaternion" : "phi", euler ? "both Euler angles and a quaternion" : "no attitude",
           "phi, theta and psi, or quaternion = [w, x, y, z]");
  for (int i : {kPhi, kTheta, kPsi})
    if (euler && m.state[i].empty())
      s.fail(nullptr, kStateNames[i], "no column", "all three of phi, theta, psi");
  const bool forces = !m.inputs[0].empty() || !m.inputs[1].empty() || !m.inputs[2].empty() || !m.inputs[3].empty();
  if (forces == m.rotor_inputs())
    s.fail(nullptr, forces ? "rotors" : "T", forces ? "both T/tau_* and rotors" : "no inputs",
           "T, tau_phi, tau_theta and tau_psi, or rotors = [r1, r2, r3, r4]");
  for (int a = 0; a < 4; ++a)
    if (forces && m.inputs[a].empty()) s.fail(nullptr, kInputNames[a], "no column", "all four of T and tau_*");
  int rates = 0;
  for (int i : {kVx, kVy, kVz, kP, kQ, kR}) rates += !m.state[i].empty();
  if (rates != 0 && (rates != 6 || !euler))
    s.fail(nullptr, "vx", std::to_string(rates) + " of vx, vy, vz, p, q, r",
           "none (a measured log) or all six with phi, theta, psi (the whole state: --columns true)");
  return m;
}

LogMap read_log_map_file(const fs::path& file) {
  const toml::table t = parse_toml_file_text(read_text_file(file, "a log map (TOML)"), file.string());
  for (const auto& [k, v] : t)
    if (k.str() != "log")
      throw ConfigError(toml_section::where(&v, file.string()) + ": " + std::string(k.str()) +
                        ": found an unknown key, expected only the [log] table");
  const toml::table* log = t["log"].as_table();
  if (!log) throw ConfigError(file.string() + ": log: found no [log] table, expected the log map (README)");
  return read_log_map(*log, file.string());
}

std::vector<std::string> csv_header(const fs::path& file) {
  CsvReader in = CsvReader::open(file, "a flight log CSV", {}, "a header naming the columns");
  return in.header();
}

namespace {

// Which file holds each wanted column; ConfigError when none or two do, or a file holds none.
std::vector<std::size_t> find_files(const std::vector<fs::path>& files,
                                    const std::vector<std::vector<std::string>>& headers,
                                    const std::vector<Wanted>& wanted, const LogMap& m) {
  std::string found;
  for (std::size_t f = 0; f < files.size(); ++f)
    found += (found.empty() ? "" : "; ") + files[f].string() + ": " + join_text(headers[f], ", ");
  std::vector<std::size_t> owner;
  for (const auto& w : wanted) {
    std::size_t at = files.size();
    for (std::size_t f = 0; f < files.size(); ++f) {
      if (std::find(headers[f].begin(), headers[f].end(), w.column) == headers[f].end()) continue;
      if (at != files.size())
        throw ConfigError(files[f].string() + ":1: " + w.column + " (" + map_key_text(m, w.key) +
                          "): found the column in " + files[at].string() + " too, expected it in one file");
      at = f;
    }
    if (at == files.size())
      throw ConfigError((files.size() == 1 ? files[0].string() + ":1: " : std::string("")) + w.column + " (" +
                        map_key_text(m, w.key) + "): found no such column, expected a column named " +
                        shown(w.column) + "; columns found: " + found);
    owner.push_back(at);
  }
  for (std::size_t f = 0; f < files.size(); ++f) {
    if (std::find(headers[f].begin(), headers[f].end(), m.time) == headers[f].end())
      throw ConfigError(files[f].string() + ":1: " + m.time + " (" + map_key_text(m, "time") +
                        "): found no such column, expected the time column in every file; columns found: " +
                        join_text(headers[f], ", "));
    if (std::find(owner.begin(), owner.end(), f) == owner.end())
      throw ConfigError(files[f].string() + ":1: found none of the map's columns (columns found: " +
                        join_text(headers[f], ", ") + "), expected a file that the map (" + m.source + ") reads from");
  }
  return owner;
}

// The wanted columns of file f as channels (scaled; rotor commands checked).
void read_file_channels(const fs::path& file, const std::vector<Wanted>& wanted,
                        const std::vector<std::size_t>& owner, std::size_t f, const LogMap& m,
                        std::vector<std::vector<double>>& times, std::vector<std::vector<double>>& values) {
  std::vector<std::string> names = {m.time};
  std::vector<std::size_t> which;
  for (std::size_t w = 0; w < wanted.size(); ++w)
    if (owner[w] == f) names.push_back(wanted[w].column), which.push_back(w);
  CsvReader in = CsvReader::open(file, "a flight log CSV", names, "a header naming the map's columns");
  std::vector<double> t;
  while (in.next_row()) {
    const double tv = in.number(0, kMapNumberWords) * m.time_unit_s;
    if (!t.empty() && !(tv > t.back()))
      throw ConfigError(in.at() + m.time + " (" + map_key_text(m, "time") + "): found " +
                        std::string(in.cell(0)) + ", expected a time after the previous row's (strictly increasing)");
    t.push_back(tv);
    for (std::size_t c = 0; c < which.size(); ++c) {
      const Wanted& w = wanted[which[c]];
      const double v = in.number(c + 1, kMapNumberWords);
      const bool command = w.target >= 200 && w.target < 300 && m.rotor_unit == RotorUnit::kCommand;
      if (w.target >= 200 && w.target < 300 && (command ? !(v >= 0.0 && v <= 1.0) : !(v >= 0.0)))
        throw ConfigError(in.at() + w.column + " (" + map_key_text(m, w.key) + "): found " + std::string(in.cell(c + 1)) +
                          ", expected " + (command ? "a normalised command in [0, 1]" : "a rotor speed >= 0"));
      values[which[c]].push_back(v * w.scale);
    }
  }
  if (t.size() < 2)
    throw ConfigError(file.string() + ":" + std::to_string(in.last_line()) + ": found " + std::to_string(t.size()) +
                      " data rows, expected at least 2");
  for (std::size_t w : which) times[w] = t;
}

// The channels on the grid (sim/log_resample.h), as a FlightLog; rotor speeds through the mixer.
FlightLog flight_log_of(const std::vector<LogChannel>& ch, const std::vector<int>& target, const LogMap& m,
                        const MappedLogOptions& o) {
  ResampleOptions ro;
  ro.control_period_s = o.control_period_s;
  ro.max_gap_s = m.max_gap_s;
  std::string err;
  if (!ro.IsValid(&err)) throw ConfigError(m.source + ": log.max_gap: " + err);
  ResampledLog r;
  try {
    r = resample_log(ch, ro);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(std::string(e.what()) + " (map " + m.source + ")");
  }
  FlightLog log;
  log.control_period_s = o.control_period_s;
  log.integration_substeps = o.integration_substeps;
  log.t = r.t;
  log.piece_starts = r.piece_starts;
  const std::size_t n = r.t.size();
  log.state.assign(n, StateVector::Constant(std::numeric_limits<double>::quiet_NaN()));
  log.input.assign(n, ControlInput{});
  std::vector<std::array<double, 4>> omega(m.rotor_inputs() ? n : 0);
  for (std::size_t c = 0; c < ch.size(); ++c) {
    const int tg = target[c];
    for (std::size_t k = 0; k < n; ++k) {
      const double v = r.values[c][k];
      if (tg < 100)
        log.state[k][tg] = v;
      else if (tg == 100)
        log.input[k].thrust_N = v;
      else if (tg < 200)
        log.input[k].torque_Nm[tg - 101] = v;
      else
        omega[k][tg - 200] = m.rotor_unit == RotorUnit::kCommand ? command_speed(o.rotors, v) : v;
    }
  }
  if (m.rotor_inputs()) {
    for (std::size_t k = 0; k < n; ++k) log.input[k] = mix_rotor_speeds(o.rotors, omega[k]);
    log.mixer = o.rotors;
  }
  std::size_t longest = 0, from = 0;  // the longest piece between gaps
  for (std::size_t p = 0; p <= log.piece_starts.size(); ++p) {
    const std::size_t to = p < log.piece_starts.size() ? log.piece_starts[p] : n;
    longest = std::max(longest, to - from);
    from = to;
  }
  if (static_cast<long>(longest) < o.min_rows)
    throw ConfigError(m.source + ": found " + std::to_string(n) + " rows on the control-period grid in " +
                      std::to_string(log.piece_starts.size() + 1) + " piece(s) of at most " +
                      std::to_string(longest) + " (" + std::to_string(r.grid_points_dropped) +
                      " grid times in gaps longer than log.max_gap " + number_text(m.max_gap_s) +
                      " s), expected a piece of at least " + std::to_string(o.min_rows) +
                      " rows (one shooting segment)");
  return log;
}

}  // namespace

FlightLog read_mapped_log(const std::vector<fs::path>& files, const LogMap& m, const MappedLogOptions& o) {
  if (files.empty()) throw ConfigError("identify: found no log file, expected at least one CSV");
  const std::vector<Wanted> wanted = wanted_columns(m);
  std::vector<std::vector<std::string>> headers;
  for (const auto& f : files) headers.push_back(csv_header(f));
  const std::vector<std::size_t> owner = find_files(files, headers, wanted, m);
  std::vector<std::vector<double>> times(wanted.size()), values(wanted.size());
  for (std::size_t w = 0; w < wanted.size(); ++w)
    if (wanted[w].target > 300 && owner[w] != owner[w - 1])
      throw ConfigError(files[owner[w]].string() + ":1: " + wanted[w].column + " (" + map_key_text(m, wanted[w].key) +
                        "): found it in another file than " + wanted[w - 1].column +
                        ", expected the four quaternion columns in one file");
  for (std::size_t f = 0; f < files.size(); ++f) read_file_channels(files[f], wanted, owner, f, m, times, values);

  // Channels: quaternions become Euler angles (their frame flip applied), angles are unwrapped.
  std::vector<LogChannel> ch;
  std::vector<int> target;
  std::array<std::vector<double>, 4> q;
  for (std::size_t w = 0; w < wanted.size(); ++w) {
    const int tg = wanted[w].target;
    if (tg >= 300) {
      q[tg - 300] = values[w];
      if (tg == 303) {
        std::array<std::vector<double>, 3> e = euler_of(q);
        for (int i = 0; i < 3; ++i) {
          if (m.frd && i > 0)
            for (double& v : e[i]) v = -v;
          ch.push_back({files[owner[w]].string() + ": " + m.quaternion[i] + "..", times[w], std::move(e[i]),
                        ResampleRule::kInterpolate});
          target.push_back(kPhi + i);
        }
      }
      continue;
    }
    ch.push_back({files[owner[w]].string() + ": " + wanted[w].column, times[w], values[w],
                  tg < 100 ? ResampleRule::kInterpolate : ResampleRule::kHold});
    target.push_back(tg);
  }
  for (std::size_t c = 0; c < ch.size(); ++c)
    if (target[c] >= kPhi && target[c] <= kPsi) unwrap(ch[c].v);
  return flight_log_of(ch, target, m, o);
}

}  // namespace quadtune

namespace quadtune {

namespace {

// The columns of `names` that `header` lacks.
std::vector<std::string> missing_columns(const std::vector<std::string>& header, const LogMap& names) {
  std::vector<std::string> out;
  for (const auto& n : names.state)
    if (!n.empty() && std::find(header.begin(), header.end(), n) == header.end()) out.push_back(n);
  return out;
}

// No map: quadtune's own timeseries.csv, its columns chosen by `columns` (auto: by the header).
IdentifyLog read_timeseries_log(const IdentifyLogRequest& q) {
  IdentifyLog out;
  const fs::path& file = q.files[0];
  if (q.files.size() > 1)
    throw ConfigError(q.files[1].string() + ": found a second log file, expected one timeseries.csv, or a log map "
                      "(--map, or [log] in the experiment) that joins several files on time");
  const std::vector<std::string> header = csv_header(file);
  const std::vector<std::string> no_true = missing_columns(header, timeseries_log_map(LogColumns::kTrue));
  const std::vector<std::string> no_meas = missing_columns(header, timeseries_log_map(LogColumns::kMeasured));
  if (q.columns == "auto") {
    if (no_true.empty()) {
      out.columns = LogColumns::kTrue;
    } else if (no_meas.empty()) {
      out.columns = LogColumns::kMeasured;
      out.note = file.string() + " has no true-state columns (missing " + join_text(no_true, ", ") +
                 "): fitting the measured x_meas..psi_meas, as --columns measured";
    } else {
      throw ConfigError(file.string() + ":1: found neither the true state x..r (missing " + join_text(no_true, ", ") +
                        ") nor the measured pose x_meas..psi_meas (missing " + join_text(no_meas, ", ") +
                        "); columns found: " + join_text(header, ", ") +
                        "; expected the columns of quadtune's timeseries.csv, or a log map (--map) naming "
                        "this file's columns (README \"Logs from other tools\")");
    }
  } else {
    out.columns = q.columns == "true" ? LogColumns::kTrue : LogColumns::kMeasured;
  }
  FlightLogReadOptions ro;
  ro.columns = out.columns;
  ro.control_period_s = q.options.control_period_s;
  ro.integration_substeps = q.options.integration_substeps;
  ro.min_rows = q.options.min_rows;
  try {
    out.log = read_flight_log_csv(file, ro);
  } catch (const ConfigError& e) {
    throw ConfigError(std::string(e.what()) + " (no log map: for a log with its own names, units or clock, give "
                      "--map; README \"Logs from other tools\")");
  }
  return out;
}

}  // namespace

IdentifyLog read_identify_log(const IdentifyLogRequest& q) {
  if (q.files.empty()) throw ConfigError("identify: found no log file, expected at least one CSV");
  std::optional<LogMap> map;
  IdentifyLog out;
  if (!q.map_file.empty()) {
    map = read_log_map_file(q.map_file);
    out.map = q.map_file.string();
  } else if (q.experiment_log) {
    map = read_log_map(*q.experiment_log, q.experiment_file);
    out.map = q.experiment_file + " [log]";
  }
  if (!map) return read_timeseries_log(q);
  const LogColumns mapped = map->columns();
  if (q.columns == "true" && mapped != LogColumns::kTrue)
    throw ConfigError(out.map + ": log: found the pose alone mapped (no vx, vy, vz, p, q, r), expected the whole "
                      "state for --columns true; use --columns measured or auto");
  out.columns = q.columns == "measured" ? LogColumns::kMeasured : mapped;
  if (q.columns == "auto" && mapped == LogColumns::kMeasured)
    out.note = "the map " + out.map + " gives the pose alone (no velocities or rates): fitting as --columns measured";
  out.log = read_mapped_log(q.files, *map, q.options);
  return out;
}

}  // namespace quadtune
