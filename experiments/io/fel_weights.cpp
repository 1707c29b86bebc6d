#include "experiments/io/fel_weights.h"

#include <cmath>
#include <cstdint>

#include "experiments/io/toml_section.h"
#include "sim/keys.h"
#include "sim/metrics.h"

namespace quadtune {

using toml_section::shown;

nlohmann::json fel_weights_to_json(const std::array<FelWeights, 3>& w) {
  nlohmann::json j;
  for (int a = 0; a < 3; ++a)
    j[std::string(kChannelNames[kChPhi + a])] = {
        {"hidden", w[a].hidden}, {"w1", w[a].w1}, {"b1", w[a].b1}, {"w2", w[a].w2}, {"b2", w[a].b2}};
  return j;
}

namespace {
// A JSON value as a message shows it.
std::string describe_json(const nlohmann::json& v) {
  switch (v.type()) {
    case nlohmann::json::value_t::null: return "null";
    case nlohmann::json::value_t::object: return "an object";
    case nlohmann::json::value_t::array: return "an array of " + std::to_string(v.size());
    case nlohmann::json::value_t::string: return "string " + shown(v.get_ref<const std::string&>());
    case nlohmann::json::value_t::boolean:
      return std::string("boolean ") + (v.get<bool>() ? "true" : "false");
    case nlohmann::json::value_t::number_integer: return "integer " + std::to_string(v.get<std::int64_t>());
    case nlohmann::json::value_t::number_unsigned: return "integer " + std::to_string(v.get<std::uint64_t>());
    case nlohmann::json::value_t::number_float: return "float " + number_text(v.get<double>());
    default: return "a binary value";
  }
}
}  // namespace

std::array<FelWeights, 3> fel_weights_from_json(const nlohmann::json& j, const std::string& source) {
  static const std::string layout =
      "{\"phi\": {\"hidden\": H, \"w1\": [3 H numbers], \"b1\": [H], \"w2\": [H], \"b2\": a number}, "
      "\"theta\": ..., \"psi\": ...}";
  auto fail = [&](const std::string& key, const std::string& found, const std::string& expected) {
    throw ConfigError(source + ": " + key + (key.empty() ? "" : ": ") + "found " + found + ", expected " +
                      expected);
  };
  if (!j.is_object()) fail("", describe_json(j), layout);
  std::array<FelWeights, 3> w;
  for (int a = 0; a < 3; ++a) {
    const std::string ax(kChannelNames[kChPhi + a]);
    const auto it = j.find(ax);
    if (it == j.end()) fail(ax, "no such key", layout);
    const nlohmann::json& n = *it;
    if (!n.is_object()) fail(ax, describe_json(n), "an object with the keys hidden, w1, b1, w2, b2");
    auto member = [&](const char* key) -> const nlohmann::json& {
      const auto m = n.find(key);
      if (m == n.end()) fail(ax, "no key \"" + std::string(key) + "\"", "the keys hidden, w1, b1, w2, b2");
      return *m;
    };
    // A JSON integer only: a float (1e300, 10.0) is refused, never converted.
    const nlohmann::json& hj = member("hidden");
    const std::string range = "an integer in [1, 100000]";
    if (hj.is_number_unsigned()) {
      if (hj.get<std::uint64_t>() > 100000)
        fail(ax + ".hidden", std::to_string(hj.get<std::uint64_t>()), range);
    } else if (hj.is_number_integer()) {
      if (hj.get<std::int64_t>() < 1 || hj.get<std::int64_t>() > 100000)
        fail(ax + ".hidden", std::to_string(hj.get<std::int64_t>()), range);
    } else {
      fail(ax + ".hidden", describe_json(hj), range);
    }
    const long H = hj.get<long>();
    if (H < 1) fail(ax + ".hidden", std::to_string(H), range);
    w[a].hidden = static_cast<int>(H);
    auto numbers = [&](const char* key, long count, const std::string& count_text) {
      const nlohmann::json& v = member(key);
      const std::string name = ax + "." + key;
      if (!v.is_array() || static_cast<long>(v.size()) != count)
        fail(name, describe_json(v),
             "an array of " + count_text + " = " + std::to_string(count) + " numbers");
      std::vector<double> out(static_cast<std::size_t>(count));
      for (long i = 0; i < count; ++i) {
        const nlohmann::json& e = v[static_cast<std::size_t>(i)];
        if (!e.is_number() || !std::isfinite(e.get<double>()))
          fail(name + "[" + std::to_string(i) + "]", describe_json(e), "a finite number");
        out[static_cast<std::size_t>(i)] = e.get<double>();
      }
      return out;
    };
    w[a].w1 = numbers("w1", 3 * H, "3 x hidden");
    w[a].b1 = numbers("b1", H, "hidden");
    w[a].w2 = numbers("w2", H, "hidden");
    const nlohmann::json& b2 = member("b2");
    if (!b2.is_number() || !std::isfinite(b2.get<double>()))
      fail(ax + ".b2", describe_json(b2), "a finite number");
    w[a].b2 = b2.get<double>();
  }
  return w;
}

}  // namespace quadtune
