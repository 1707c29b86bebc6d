// Explicit, seedable random streams. No global RNG exists in quadtune: every random draw comes
// from an Rng that a run owns, derived from (seed, stream name) so that adding a new stream
// never shifts an existing one (common random numbers across controllers).
#pragma once

#include <cmath>
#include <cstdint>
#include <string_view>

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

// xoshiro256++ (Blackman, Vigna 2019) with a portable Gaussian (Marsaglia polar method), so the
// same seed gives the same numbers with any compiler and standard library.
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
  [[gnu::always_inline]] std::uint64_t next_u64() {
    const std::uint64_t result = rotl(s_[0] + s_[3], 23) + s_[0];
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return result;
  }

  // Uniform in [0, 1) with 53 random bits.
  [[gnu::always_inline]] double uniform01() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }

  // Uniform in [lo, hi).
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform01(); }

  // Standard normal N(0, 1).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * uniform01() - 1.0;
      v = 2.0 * uniform01() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * f;
    has_spare_ = true;
    return u * f;
  }

 private:
  [[gnu::always_inline]] static constexpr std::uint64_t rotl(std::uint64_t x, int k) {
    return (x << k) | (x >> (64 - k));
  }
  std::uint64_t s_[4];
  double spare_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace quadtune
