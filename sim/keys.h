// The key registry: every key of an experiment file declared once -- its name, type, unit, allowed
// values, one line of documentation, the tuner's default search range, and how it reads and writes
// the Scenario field it stands for. The experiment loader, `--set` and `--params` (via the
// loader), Scenario::IsValid, the resolved configuration in every manifest, the tuner's parameter
// space, `best.toml` and the README's key table (`quadtune keys --markdown`) all read this list, so
// they cannot drift apart. Defaults are the Scenario's own member initialisers (one place again).
//
// A tunable parameter is a key: `position_controller.k1`, `attitude.pid.phi.kp`, or an element of a
// vector key, `attitude.fel.learning_rate[2]`.
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "sim/simulator.h"

namespace quadtune {

enum class KeyType {
  kNumber,       // a finite double
  kNumberOrInf,  // a finite double, or the string "inf" / "-inf" (no bound) on an unbounded side of the range
  kVector3,      // an array of 3 finite doubles; elements addressed as key[0..2]
  kVector4,      // an array of 4 finite doubles; elements addressed as key[0..3]
  kInteger,      // a TOML integer (tuned as a real number rounded to the nearest integer)
  kBoolean,
  kString,      // free text, or one of `choices`
  kTableArray,  // an array of tables with its own keys (disturbances.terms; read by the loader)
};
std::string_view to_string(KeyType t);

// Allowed values of a numeric key: lo < v < hi, or <= where closed. Infinite ends are open.
struct KeyRange {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_closed = false, hi_closed = false;
  bool contains(double v) const;
  std::string text() const;  // "> 0", ">= 0", "in [0, 1]", "any" ...
};

// The tuner's default search box for a key (physical units); log = searched in log(value).
struct TuneRange {
  double lo = 0.0, hi = 0.0;
  bool log = false;
};

struct KeySpec {
  std::string name;  // dotted path, e.g. "attitude.fel.output_scale"
  KeyType type = KeyType::kNumber;
  std::string unit;                  // "kg", "N m/rad", "" (dimensionless)
  KeyRange range;                    // numeric kinds (each element of a vector)
  std::vector<std::string> choices;  // kString: allowed values (empty = free text)
  std::string doc;                   // one line
  std::string default_text;          // shown in the docs when the default is not a Scenario field value
  std::optional<TuneRange> tune;     // default search range (named spaces use it)
  std::string not_tunable;           // why, for numeric keys the tuner refuses (empty = tunable)

  // Accessors (the one set that matches `type` is non-null).
  std::function<double*(Scenario&)> numbers;  // kNumber, kNumberOrInf (1 value), kVector3 (3), kVector4 (4)
  std::function<std::int64_t(const Scenario&)> get_int;
  std::function<void(Scenario&, std::int64_t)> set_int;
  std::int64_t int_lo = 0, int_hi = 0;                   // kInteger bounds (closed)
  std::function<bool*(Scenario&)> flag;                  // kBoolean
  std::function<std::string(const Scenario&)> get_text;  // kString
  std::function<void(Scenario&, const std::string&)> set_text;

  int size() const { return type == KeyType::kVector3 ? 3 : type == KeyType::kVector4 ? 4 : 1; }
  bool vector() const { return type == KeyType::kVector3 || type == KeyType::kVector4; }
  bool numeric() const {
    return type == KeyType::kNumber || type == KeyType::kNumberOrInf || vector() || type == KeyType::kInteger;
  }
  // kNumberOrInf: whether v (+-inf) may stand for "no bound" (the range is open on that side).
  bool allows_infinite(double v) const {
    return type == KeyType::kNumberOrInf && (v > 0 ? std::isinf(range.hi) : std::isinf(range.lo));
  }
  // "a finite number > 0 (kg)", "an integer in [1, 100000]", "true or false", "one of ..."
  std::string allowed() const;
};

// Every key, in the order of the experiment file's sections.
const std::vector<KeySpec>& experiment_keys();
// The keys of one entry of `disturbances.terms` (documentation and the loader's checks).
const std::vector<KeySpec>& disturbance_term_keys();
const KeySpec* find_key(std::string_view name);

// One numeric value: a key and, for a vector key, the element.
struct KeyRef {
  const KeySpec* spec = nullptr;
  int index = 0;             // element of a vector key
  std::string name() const;  // "attitude.fel.learning_rate[2]" or the key itself
};
// Parses "key" or "key[i]". Throws std::invalid_argument naming the key and what is allowed
// (unknown key, not numeric, index out of range, a vector key without an index).
KeyRef parse_key_ref(std::string_view text);

// The shortest text that reads back as exactly v ("inf", "-inf", "nan" when not finite): how
// every message and override file shows a number.
std::string number_text(double v);
// v with `significant` significant digits ("%.*g"; "inf", "-inf", "nan" when not finite): how
// reports and tables show a number meant to be read rather than read back.
std::string number_text(double v, int significant);
// The inverse of number_text for the flags and specs that take a number: all of `text` a finite
// number in std::from_chars' form ("0.002", "-1e-3"; no blanks, no "inf" or "nan").
bool parse_finite(std::string_view text, double* v);
// `text` cut at every `sep` (n separators: n + 1 pieces, empty ones kept), views into `text`.
std::vector<std::string_view> split_text(std::string_view text, char sep);
// The inverse: the pieces with `sep` between them ("" for none).
std::string join_text(const std::vector<std::string>& pieces, std::string_view sep);

// The IsValid convention: puts `message` into `*error` (when given) and returns false.
inline bool fail(std::string* error, const std::string& message) {
  if (error) *error = message;
  return false;
}

// Reads and writes a numeric value. An integer key is written rounded to the nearest integer.
double get_number(const Scenario& s, const KeyRef& k);
void set_number(Scenario& s, const KeyRef& k, double v);

// The value of a key as text for an override file or a report ("0.018", "[1, 2, 3]", "\"pid\"",
// "inf"), full precision.
std::string format_value(const Scenario& s, const KeySpec& k);

// Every key's value against its range; the message names the key, the value and what is allowed.
bool keys_are_valid(const Scenario& s, std::string* error);

}  // namespace quadtune
