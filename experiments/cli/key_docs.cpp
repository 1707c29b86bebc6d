#include "experiments/cli/key_docs.h"

#include <sstream>

#include "sim/keys.h"
#include "tuning/tune.h"

namespace quadtune {
namespace {
std::string cell(const std::string& s) {
  std::string o;
  for (char c : s) o += c == '|' ? std::string("\\|") : std::string(1, c);
  return o;
}
std::string row(const KeySpec& k, const Scenario* defaults) {
  // disturbances.terms[] keys have no accessor: their defaults are written out.
  std::string def = k.default_text.empty() && defaults ? format_value(*defaults, k) : k.default_text;
  if (def.empty()) def = "-";
  std::string range = "-";
  if (k.tune)
    range = number_text(k.tune->lo, 6) + " .. " + number_text(k.tune->hi, 6) + (k.tune->log ? " log" : "");
  else if (!k.not_tunable.empty())
    range = "not tunable";
  else if (k.numeric())
    range = "give LO:HI";
  return "| `" + k.name + "` | " + cell(k.unit.empty() ? "-" : k.unit) + " | " + cell(def) + " | " +
         cell(k.allowed()) + " | " + range + " | " + cell(k.doc) + " |\n";
}
}  // namespace

std::string keys_markdown() {
  const Scenario defaults{};
  std::string out =
      "| key | unit | default | allowed | search range | meaning |\n|---|---|---|---|---|---|\n";
  for (const auto& k : experiment_keys()) out += row(k, &defaults);
  for (const auto& k : disturbance_term_keys()) out += row(k, nullptr);
  return out;
}

std::string spaces_markdown() {
  std::string out = "| space | keys | what |\n|---|---|---|\n";
  for (const auto& s : named_spaces()) {
    std::string keys;
    for (const auto& k : s.keys) keys += (keys.empty() ? "`" : ", `") + k + "`";
    out += "| `" + s.name + "` | " + keys + " | " + cell(s.doc) + " |\n";
  }
  return out;
}

}  // namespace quadtune
