// Fuzz target: the FEL weights reader (tests/fuzz/fuzz_targets.h).
#include <cmath>

#include <nlohmann/json.hpp>

#include "experiments/io/config.h"
#include "sim/fel.h"
#include "sim/rng.h"
#include "tests/fuzz/fuzz_targets.h"

namespace quadtune::fuzz {

int quadtune_fuzz_weights(const std::uint8_t* data, std::size_t size) {
  // As `simulate --init-weights` reads a file: JSON, then its "weights" member if it has one.
  const nlohmann::json j = nlohmann::json::parse(data, data + size, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return 0;
  std::array<FelWeights, 3> w;
  try {
    w = fel_weights_from_json(j.is_object() && j.contains("weights") ? j.at("weights") : j, "fuzz.json");
  } catch (const ConfigError&) {
    return 0;
  }
  for (const auto& a : w) {
    const auto H = static_cast<std::size_t>(a.hidden);
    if (a.hidden < 1 || a.hidden > 100000 || a.w1.size() != 3 * H || a.b1.size() != H || a.w2.size() != H)
      throw FuzzFailure("weights of inconsistent sizes accepted");
    for (double v : a.w1)
      if (!std::isfinite(v)) throw FuzzFailure("a non-finite weight accepted");
    if (!std::isfinite(a.b2)) throw FuzzFailure("a non-finite b2 accepted");
  }
  if (w[0].hidden != w[1].hidden || w[0].hidden != w[2].hidden || w[0].hidden > 1000) return 0;
  // The controller takes them and runs (its outputs may overflow: that is the simulator's to judge).
  FelOptions opt;
  opt.hidden = w[0].hidden;
  Rng rng = Rng::for_stream(1, kStreamFelInit);
  FelAttitude fel(opt, AttitudePidGains{}, 0.01, rng);
  fel.set_weights(w);
  AttitudeInput in;
  in.ref = {0.1, -0.1, 0.05};
  in.ref_ahead1 = in.ref;
  in.ref_ahead2 = in.ref;
  for (int k = 0; k < 3; ++k) {
    in.t = 0.01 * k;
    fel.update(in);
  }
  return 0;
}

}  // namespace quadtune::fuzz

#ifdef QUADTUNE_LIBFUZZER
extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return quadtune::fuzz::quadtune_fuzz_weights(data, size);
}
#endif
