#include "sim/pid.h"

#include <cmath>

namespace quadtune {

bool validate(const AttitudePidGains& gains, std::string* error) {
  static constexpr const char* kAxis[3] = {"phi", "theta", "psi"};
  for (int a = 0; a < 3; ++a) {
    const double v[3] = {gains[a].kp, gains[a].ki, gains[a].kd};
    static constexpr const char* kName[3] = {"kp", "ki", "kd"};
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(v[i]) || v[i] < 0.0) {
        if (error)
          *error = std::string(kAxis[a]) + "." + kName[i] + " must be finite and >= 0, got " +
                   std::to_string(v[i]);
        return false;
      }
    }
  }
  return true;
}

}  // namespace quadtune
