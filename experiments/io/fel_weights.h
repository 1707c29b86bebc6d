// FEL weights as JSON, the format of attitude.fel.initial_weights files and of what tune writes:
// {"phi": {"hidden": H, "w1": [3 H numbers], "b1": [H], "w2": [H], "b2": x}, "theta": ..., "psi": ...}.
#pragma once

#include <array>
#include <string>

#include <nlohmann/json.hpp>

#include "experiments/io/config_error.h"
#include "sim/fel.h"

namespace quadtune {

nlohmann::json fel_weights_to_json(const std::array<FelWeights, 3>& w);
// Reads the weights of the three axes; throws ConfigError "<source>: key: found X, expected Y"
// (hidden a JSON integer in [1, 100000], arrays of the sizes hidden implies, finite numbers).
std::array<FelWeights, 3> fel_weights_from_json(const nlohmann::json& j, const std::string& source);

}  // namespace quadtune
