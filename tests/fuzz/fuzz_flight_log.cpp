// Fuzz target: the flight-log readers of `identify` (experiments/io/flight_log.h and, with bit 2 of
// the first byte, the log map of experiments/io/log_map.h; tests/fuzz/fuzz_targets.h).
#include <cmath>

#include "experiments/io/config.h"
#include "experiments/io/flight_log.h"
#include "experiments/io/log_map.h"
#include "tests/fuzz/fuzz_targets.h"

namespace quadtune::fuzz {

namespace {

// The input after its first byte cut at lines "#%%": a log map, then one or two CSV files.
int fuzz_log_map(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data) + 1, size - 1);
  std::vector<std::string> parts;
  for (std::size_t start = 0;;) {
    const std::size_t at = text.find("\n#%%\n", start);
    parts.push_back(text.substr(start, at == std::string::npos ? std::string::npos : at - start + 1));
    if (at == std::string::npos || parts.size() == 3) break;
    start = at + 5;
  }
  if (parts.size() < 2) return 0;
  write_file(scratch_dir() / "map.toml", parts[0]);
  std::vector<std::filesystem::path> files;
  for (std::size_t i = 1; i < parts.size(); ++i) {
    files.push_back(scratch_dir() / ("topic" + std::to_string(i) + ".csv"));
    write_file(files.back(), parts[i]);
  }
  MappedLogOptions o;
  o.control_period_s = (data[0] & 2) ? 0.01 : 0.5;
  o.min_rows = 2 + (data[0] >> 4);
  FlightLog log;
  LogColumns columns;
  try {
    const LogMap map = read_log_map_file(scratch_dir() / "map.toml");
    columns = map.columns();
    log = read_mapped_log(files, map, o);
  } catch (const ConfigError&) {
    return 0;
  }
  std::string err;
  if (!log.IsValid(columns, &err)) throw FuzzFailure("an invalid mapped log accepted: " + err);
  if (static_cast<long>(log.rows()) < o.min_rows) throw FuzzFailure("fewer rows than min_rows accepted");
  return 0;
}

}  // namespace

int quadtune_fuzz_flight_log(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  if (data[0] & 4) return fuzz_log_map(data, size);
  // The first byte chooses the options; the rest is the file.
  FlightLogReadOptions opt;
  opt.columns = (data[0] & 1) ? LogColumns::kMeasured : LogColumns::kTrue;
  opt.control_period_s = (data[0] & 2) ? 0.01 : 0.5;
  opt.min_rows = 2 + (data[0] >> 4);
  const std::filesystem::path file = scratch_dir() / "timeseries.csv";
  write_file(file, std::string_view(reinterpret_cast<const char*>(data) + 1, size - 1));
  FlightLog log;
  try {
    log = read_flight_log_csv(file, opt);
  } catch (const ConfigError&) {
    return 0;
  }
  if (static_cast<long>(log.t.size()) < opt.min_rows) throw FuzzFailure("fewer rows than min_rows accepted");
  if (log.state.size() != log.t.size() || log.input.size() != log.t.size())
    throw FuzzFailure("columns of different lengths");
  for (std::size_t k = 0; k < log.t.size(); ++k) {
    if (!std::isfinite(log.t[k])) throw FuzzFailure("a non-finite t accepted");
    if (k > 0 && !(log.t[k] > log.t[k - 1])) throw FuzzFailure("t does not increase");
    const ControlInput& u = log.input[k];
    if (!std::isfinite(u.thrust_N) || !std::isfinite(u.torque_Nm[0]) || !std::isfinite(u.torque_Nm[1]) ||
        !std::isfinite(u.torque_Nm[2]))
      throw FuzzFailure("a non-finite input accepted");
    for (int i : {kX, kY, kZ, kPhi, kTheta, kPsi})
      if (!std::isfinite(log.state[k][i])) throw FuzzFailure("a non-finite position or angle accepted");
  }
  return 0;
}

}  // namespace quadtune::fuzz

#ifdef QUADTUNE_LIBFUZZER
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return quadtune::fuzz::quadtune_fuzz_flight_log(data, size);
}
#endif
