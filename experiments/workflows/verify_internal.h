// The verify run's private helpers, shared by verify_run.cpp, verify_campaign.cpp and
// verify_outputs.cpp (no other file includes it). Defined in verify_run.cpp, beside the
// formatters they forward to.
#pragma once

#include <string>
#include <vector>

#include "experiments/workflows/verify_run.h"

namespace quadtune::verify_detail {

std::string g(double v, int precision = 4);  // "%.*g"; "nan"
std::string pct(double v);  // a percentage for the tables: two decimals, or two digits below 0.1
std::string ctrl_name(const VerifySetup& s, int j);  // controller j's name

}  // namespace quadtune::verify_detail
