// The builders of the key registry's table (sim/key_table.cpp), for sim/keys.cpp only: every
// other file reads the keys through sim/keys.h (experiment_keys(), disturbance_term_keys()).
#pragma once

#include <vector>

#include "sim/keys.h"

namespace quadtune::key_table {

// pi/2: the open bound of the tilt keys, shown as "pi/2" by KeyRange::text().
inline constexpr double kHalfPi = 1.5707963267948966;

std::vector<KeySpec> build_keys();       // every experiment key, in the order of the key docs
std::vector<KeySpec> build_term_keys();  // the keys of one disturbances.terms[] entry

}  // namespace quadtune::key_table
