#include <ceres/version.h>
#include <nlopt.h>

#include "tuning/tune.h"

namespace quadtune {

std::string tuning_library_versions() {
  int major = 0, minor = 0, bugfix = 0;
  nlopt_version(&major, &minor, &bugfix);
  return "NLopt " + std::to_string(major) + "." + std::to_string(minor) + "." + std::to_string(bugfix) +
         ", Ceres " + CERES_VERSION_STRING;
}

}  // namespace quadtune
