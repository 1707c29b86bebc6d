// Explicit, seedable random streams. No global RNG exists in quadtune: every random draw comes
// from an Rng that a run owns, derived from (seed, stream name) so that adding a new stream
// never shifts an existing one (common random numbers across controllers).
#pragma once

#include <cmath>
#include <cstdint>
#include <string_view>

#include "sim/lane_math.h"

namespace quadtune {

// SplitMix64 (Steele, Lea, Flood 2014): used to expand seeds into generator state.
constexpr std::uint64_t splitmix64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// FNV-1a 64-bit hash of a stream name.
constexpr std::uint64_t fnv1a64(std::string_view s) {
  std::uint64_t h = 0xCBF29CE484222325ULL;
  for (char c : s) {
    h ^= static_cast<unsigned char>(c);
    h *= 0x100000001B3ULL;
  }
  return h;
}

// The named streams of one run (scenario seed s): Rng::for_stream(s, name). Declared once here.
inline constexpr std::string_view kStreamMeasurementNoise =
    "measurement_noise";                                                    // position and attitude noise
inline constexpr std::string_view kStreamVelocityNoise = "velocity_noise";  // velocity noise
inline constexpr std::string_view kStreamRateNoise = "rate_noise";          // gyro noise on p, q, r
inline constexpr std::string_view kStreamFelInit = "fel_init";              // FEL weight initialisation
inline constexpr std::string_view kStreamMassDraw =
    "mass_draw";  // a campaign's mass factor and weight-change time
inline constexpr std::string_view kStreamPriorFlights =
    "prior_flights";  // the seeds of a run's prior flights (verification/prior_flights.h)

// The seed of run `run` of a campaign with seed `campaign_seed`: the one derivation every command
// uses. Below 2^63 so that it can be given back to `quadtune simulate --seed` to replay the run alone.
constexpr std::uint64_t derive_seed(std::uint64_t campaign_seed, std::uint64_t run) {
  std::uint64_t x = campaign_seed ^ fnv1a64("campaign");
  splitmix64(x);
  x ^= run * 0xD1B54A32D192ED03ULL;
  return splitmix64(x) >> 1;
}

// xoshiro256++ (Blackman, Vigna 2019) with a portable Gaussian (Marsaglia polar method, with the
// project's own log), so the same seed gives the same numbers with any compiler and standard library.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) {
    std::uint64_t x = seed;
    for (auto& w : s_) w = splitmix64(x);
  }

  // The generator for a named stream of a run: independent of every other stream name.
  static Rng for_stream(std::uint64_t seed, std::string_view stream) {
    std::uint64_t x = seed ^ fnv1a64(stream);
    return Rng(splitmix64(x));
  }

  // Always inlined, also in unoptimised code: the generator sits in the inner loops (noise draws,
  // bootstrap resampling), and an out-of-line copy compiled at -O0 in one file (the sanitizer
  // build's test files) would otherwise be the one the linker keeps for every caller, the
  // optimised libraries' included. The same instructions in Release, where it is inlined anyway.
  [[gnu::always_inline]] std::uint64_t next_u64() { return next_t(s_); }

  // Uniform in [0, 1) with 53 random bits.
  [[gnu::always_inline]] double uniform01() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }

  // Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform01(); }

  // Standard normal N(0, 1): the two of a pair in turn (normal_pair_t below).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double z0, z1;
    normal_pair_t<double>(s_, z0, z1);
    spare_ = z1;
    has_spare_ = true;
    return z0;
  }

  // For drawing whole pairs in lanes (sim/plant_lanes.h, noise_lanes): the generator's words, and
  // whether a pair's second value is pending (then normal() must draw it first).
  std::uint64_t (&words())[4] { return s_; }
  bool has_spare() const { return has_spare_; }

  // One xoshiro256++ step on a lane type's words (U: std::uint64_t, or a batch of them).
  template <class U>
  [[gnu::always_inline]] static U next_t(U (&w)[4]) {
    const U result = rotl_t(w[0] + w[3], 23) + w[0];
    const U t = w[1] << 17;
    w[2] ^= w[0];
    w[3] ^= w[1];
    w[1] ^= w[2];
    w[0] ^= w[3];
    w[2] ^= t;
    w[3] = rotl_t(w[3], 45);
    return result;
  }

  // The Marsaglia polar method's pair from the words `s`, on a lane type T (double: one stream; a
  // batch: one stream per lane): u, v = 2 uniform01() - 1 until 0 < s = u^2 + v^2 < 1, then
  // (u, v) sqrt(-2 log(s) / s), with lane_log (sim/lane_math.h). A lane's words advance only until
  // its pair is accepted, so every lane draws exactly what the double path draws.
  template <class T>
  static void normal_pair_t(typename LaneOps<T>::U (&s)[4], T& z0, T& z1) {
    using O = LaneOps<T>;
    using U = typename O::U;
    T u(0.0), v(0.0), q(0.0);
    auto accepted = u != u;  // false in every lane
    for (;;) {
      U w[4] = {s[0], s[1], s[2], s[3]};
      const T du = 2.0 * (O::exact_double(next_t(w) >> 11) * 0x1.0p-53) - 1.0;
      const T dv = 2.0 * (O::exact_double(next_t(w) >> 11) * 0x1.0p-53) - 1.0;
      const T dq = du * du + dv * dv;
      const auto ok = O::both(dq < 1.0, dq != 0.0);
      const auto take = O::both(ok, !accepted);
      for (int i = 0; i < 4; ++i) s[i] = O::sel_bits(accepted, s[i], w[i]);
      u = O::sel(take, du, u);
      v = O::sel(take, dv, v);
      q = O::sel(take, dq, q);
      accepted = O::either(accepted, ok);
      if (O::all(accepted)) break;
    }
    const T f = O::sqrt(-2.0 * lane_log(q) / q);
    z0 = u * f;
    z1 = v * f;
  }

 private:
  template <class U>
  [[gnu::always_inline]] static U rotl_t(const U& x, int k) {
    return (x << k) | (x >> (64 - k));
  }
  std::uint64_t s_[4];
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace quadtune
