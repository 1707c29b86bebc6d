// Fuzz target: the experiment loader with extends, --params and --set (tests/fuzz/fuzz_targets.h).
#include <cmath>
#include <string>
#include <vector>

#include "experiments/io/config.h"
#include "experiments/workflows/settings.h"
#include "sim/simulator.h"
#include "tests/fuzz/fuzz_targets.h"

namespace quadtune::fuzz {
namespace {

// The input's parts, split at lines "#%%" (a TOML comment, so a lost separator still parses).
std::vector<std::string_view> split_parts(std::string_view in) {
  std::vector<std::string_view> parts;
  constexpr std::string_view sep = "\n#%%\n";
  while (parts.size() < 4) {
    const std::size_t at = in.find(sep);
    if (at == std::string_view::npos) break;
    parts.push_back(in.substr(0, at));
    in.remove_prefix(at + sep.size());
  }
  parts.push_back(in);
  return parts;
}

void check(bool ok, const std::string& what) {
  if (!ok) throw FuzzFailure(what);
}

}  // namespace

int quadtune_fuzz_experiment(const std::uint8_t* data, std::size_t size) {
  const std::filesystem::path& dir = scratch_dir();
  const std::vector<std::string_view> parts =
      split_parts(std::string_view(reinterpret_cast<const char*>(data), size));
  static constexpr const char* kNames[5] = {"main.toml", "base.toml", "params.toml", "set.txt", "w.csv"};
  for (std::size_t i = 0; i < 5; ++i) {
    std::error_code ec;
    std::filesystem::remove(dir / kNames[i], ec);
    if (i < parts.size()) write_file(dir / kNames[i], parts[i]);
  }
  std::vector<std::filesystem::path> params;
  if (parts.size() > 2) params.push_back(dir / "params.toml");
  std::vector<std::string> sets;
  if (parts.size() > 3) {
    std::string_view s = parts[3];
    while (!s.empty() && sets.size() < 8) {
      const std::size_t nl = s.find('\n');
      if (nl != 0) sets.emplace_back(s.substr(0, nl));
      if (nl == std::string_view::npos) break;
      s.remove_prefix(nl + 1);
    }
  }
  Experiment ex;
  try {
    ex = load_checked_experiment(dir / "main.toml", sets, params);
  } catch (const ConfigError&) {
    return 0;  // refused with a message: the expected outcome of most inputs
  }
  // What loads is a valid scenario, hashed deterministically.
  std::string err;
  check(ex.scenario.IsValid(&err), "a loaded scenario is invalid: " + err);
  check(ex.config_sha256.size() == 64, "config_sha256 is not 64 hex digits");
  check(load_checked_experiment(dir / "main.toml", sets, params).config_sha256 == ex.config_sha256,
        "loading twice gives another hash");
  check(ex.scenario.steps() >= 1 && ex.scenario.steps() <= static_cast<long>(Scenario::kMaxSteps),
        "steps out of bounds");
  const auto r0 = ex.scenario.trajectory->at(0.0);
  check(r0.pos.allFinite() && r0.vel.allFinite() && r0.acc.allFinite() && std::isfinite(r0.psi),
        "the reference at t = 0 is not finite");
  // Three control steps of the loaded scenario (bounded work: a huge network or many substeps are
  // cut down; they are data, not code paths).
  Scenario s = ex.scenario;
  s.duration_s = 3.0 * s.control_period_s;
  s.integration_substeps = std::min(s.integration_substeps, 16);
  s.controller.fel.hidden = std::min(s.controller.fel.hidden, 64);
  if (!s.IsValid(&err)) return 0;  // a value only valid for the full flight (none today)
  const RunResult r = simulate(s);
  check(r.status == RunStatus::kOk || !r.reason.empty(), "a diverged run without a reason");
  check(r.rows >= 0 && r.rows <= 3, "rows out of bounds");
  return 0;
}

}  // namespace quadtune::fuzz

#ifdef QUADTUNE_LIBFUZZER
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return quadtune::fuzz::quadtune_fuzz_experiment(data, size);
}
#endif
