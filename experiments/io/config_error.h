// The one exception of the formats layer: a user error in an input file or an override.
#pragma once

#include <stdexcept>

namespace quadtune {

// A user error in an experiment file, a CSV input (waypoints, a flight log) or a --set override,
// with the message "file:line: key: found X, expected Y" (exit code 2).
class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace quadtune
