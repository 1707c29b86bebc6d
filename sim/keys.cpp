#include "sim/keys.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "sim/key_table.h"

namespace quadtune {
using key_table::kHalfPi;

std::string number_text(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (std::isnan(v)) return "nan";
  char buf[32];
  const auto r = std::to_chars(buf, buf + sizeof buf, v);
  return std::string(buf, r.ptr);
}

std::string number_text(double v, int significant) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (std::isnan(v)) return "nan";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*g", significant, v);
  return buf;
}

bool parse_finite(std::string_view text, double* v) {
  double x = 0.0;
  const auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), x);
  if (text.empty() || ec != std::errc() || p != text.data() + text.size() || !std::isfinite(x)) return false;
  *v = x;
  return true;
}

std::vector<std::string_view> split_text(std::string_view text, char sep) {
  std::vector<std::string_view> out;
  for (std::size_t start = 0;;) {
    const std::size_t at = text.find(sep, start);
    out.push_back(text.substr(start, at == std::string_view::npos ? std::string_view::npos : at - start));
    if (at == std::string_view::npos) return out;
    start = at + 1;
  }
}

std::string join_text(const std::vector<std::string>& pieces, std::string_view sep) {
  std::string out;
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    if (i > 0) out += sep;
    out += pieces[i];
  }
  return out;
}

std::string_view to_string(KeyType t) {
  switch (t) {
    case KeyType::kNumber: return "number";
    case KeyType::kNumberOrInf: return "number or \"inf\"";
    case KeyType::kVector3: return "array of 3 numbers";
    case KeyType::kVector4: return "array of 4 numbers";
    case KeyType::kInteger: return "integer";
    case KeyType::kBoolean: return "boolean";
    case KeyType::kString: return "string";
    case KeyType::kTableArray: return "array of tables";
  }
  return "?";
}

bool KeyRange::contains(double v) const {
  if (std::isnan(v)) return false;
  if (std::isinf(v)) return false;
  const bool lo_ok = lo_closed ? v >= lo : v > lo;
  const bool hi_ok = hi_closed ? v <= hi : v < hi;
  return lo_ok && hi_ok;
}

std::string KeyRange::text() const {
  const bool has_lo = std::isfinite(lo), has_hi = std::isfinite(hi);
  if (!has_lo && !has_hi) return "";
  if (has_lo && !has_hi) return (lo_closed ? ">= " : "> ") + number_text(lo);
  if (!has_lo) return (hi_closed ? "<= " : "< ") + number_text(hi);
  const std::string hi_text = std::abs(hi - kHalfPi) < 1e-15 ? "pi/2" : number_text(hi);
  return std::string("in ") + (lo_closed ? "[" : "(") + number_text(lo) + ", " + hi_text +
         (hi_closed ? "]" : ")");
}

std::string KeySpec::allowed() const {
  const std::string u = unit.empty() ? "" : " (" + unit + ")";
  const std::string r = range.text().empty() ? "" : " " + range.text();
  switch (type) {
    case KeyType::kNumber: return "a finite number" + r + u;
    case KeyType::kNumberOrInf: {
      const bool pos = std::isinf(range.hi), neg = std::isinf(range.lo);
      return "a finite number" + r + u +
             (pos && neg ? ", \"inf\" or \"-inf\""
              : pos      ? ", or \"inf\""
                         : ", or \"-inf\"");
    }
    case KeyType::kVector3: return "an array of 3 finite numbers" + r + u;
    case KeyType::kVector4: return "an array of 4 finite numbers" + r + u;
    case KeyType::kInteger:
      return "an integer in [" + std::to_string(int_lo) + ", " + std::to_string(int_hi) + "]";
    case KeyType::kBoolean: return "true or false";
    case KeyType::kString: {
      if (choices.empty()) return "a string";
      std::string list;
      for (const auto& c : choices) list += (list.empty() ? "\"" : ", \"") + c + "\"";
      return "one of " + list;
    }
    case KeyType::kTableArray: return "an array of tables";
  }
  return "?";
}

const std::vector<KeySpec>& experiment_keys() {
  static const std::vector<KeySpec> keys = key_table::build_keys();  // immutable after construction
  return keys;
}

const std::vector<KeySpec>& disturbance_term_keys() {
  static const std::vector<KeySpec> keys = key_table::build_term_keys();
  return keys;
}

const KeySpec* find_key(std::string_view name) {
  for (const auto& k : experiment_keys())
    if (k.name == name) return &k;
  return nullptr;
}

std::string KeyRef::name() const {
  if (!spec) return "";
  return spec->vector() ? spec->name + "[" + std::to_string(index) + "]" : spec->name;
}

KeyRef parse_key_ref(std::string_view text) {
  std::string_view name = text;
  int index = -1;
  if (const auto lb = text.find('['); lb != std::string_view::npos) {
    name = text.substr(0, lb);
    const std::string_view rest = text.substr(lb + 1);
    int i = -1;
    const auto [p, ec] = std::from_chars(rest.data(), rest.data() + rest.size(), i);
    if (ec != std::errc() || p == rest.data() || std::string_view(p, rest.data() + rest.size() - p) != "]")
      throw std::invalid_argument(
          std::string(text) + ": expected key or key[i] with i an element index (0, 1, 2 for an array of 3)");
    index = i;
  }
  const KeySpec* k = find_key(name);
  if (!k) throw std::invalid_argument(std::string(name) + ": unknown key (`quadtune keys` lists them)");
  if (!k->numeric())
    throw std::invalid_argument(std::string(name) + ": not a numeric key (it is " +
                                std::string(to_string(k->type)) + ")");
  if (k->vector()) {
    if (index < 0 || index >= k->size())
      throw std::invalid_argument(std::string(text) + ": " + k->name + " is an array of " +
                                  std::to_string(k->size()) + ": name an element, " + k->name +
                                  (k->size() == 3 ? "[0], [1] or [2]" : "[0], [1], [2] or [3]"));
  } else if (index >= 0) {
    throw std::invalid_argument(std::string(text) + ": " + k->name + " is not an array");
  }
  return {k, index < 0 ? 0 : index};
}

double get_number(const Scenario& s, const KeyRef& k) {
  if (k.spec->type == KeyType::kInteger) return static_cast<double>(k.spec->get_int(s));
  return k.spec->numbers(const_cast<Scenario&>(s))[k.index];
}

void set_number(Scenario& s, const KeyRef& k, double v) {
  if (k.spec->type == KeyType::kInteger) {
    const double c =
        std::clamp(std::round(v), static_cast<double>(k.spec->int_lo), static_cast<double>(k.spec->int_hi));
    k.spec->set_int(s, static_cast<std::int64_t>(c));
    return;
  }
  k.spec->numbers(s)[k.index] = v;
}

std::string format_value(const Scenario& s, const KeySpec& k) {
  Scenario& m = const_cast<Scenario&>(s);
  switch (k.type) {
    case KeyType::kNumber: return number_text(*k.numbers(m));
    case KeyType::kNumberOrInf: {
      const double v = *k.numbers(m);
      return std::isinf(v) ? (v > 0 ? "\"inf\"" : "\"-inf\"") : number_text(v);
    }
    case KeyType::kVector3:
    case KeyType::kVector4: {
      const double* v = k.numbers(m);
      std::string out = "[";
      for (int i = 0; i < k.size(); ++i) out += (i ? ", " : "") + number_text(v[i]);
      return out + "]";
    }
    case KeyType::kInteger: return std::to_string(k.get_int(s));
    case KeyType::kBoolean: return *k.flag(m) ? "true" : "false";
    case KeyType::kString: {
      std::string out = "\"";
      for (char c : k.get_text(s)) {
        if (c == '"' || c == '\\') out += '\\';
        out += c;
      }
      return out + "\"";
    }
    case KeyType::kTableArray: return "";
  }
  return "";
}

bool keys_are_valid(const Scenario& s, std::string* error) {
  Scenario& m = const_cast<Scenario&>(s);
  for (const auto& k : experiment_keys()) {
    if (k.type == KeyType::kNumber || k.vector() || k.type == KeyType::kNumberOrInf) {
      const double* v = k.numbers(m);
      for (int i = 0; i < k.size(); ++i) {
        if (std::isinf(v[i]) && k.allows_infinite(v[i])) continue;
        if (!k.range.contains(v[i])) {
          if (error)
            *error = (k.size() > 1 ? k.name + "[" + std::to_string(i) + "]" : k.name) + ": expected " +
                     k.allowed() + ", found " + number_text(v[i]);
          return false;
        }
      }
    } else if (k.type == KeyType::kInteger) {
      const std::int64_t v = k.get_int(s);
      if (v < k.int_lo || v > k.int_hi) {
        if (error) *error = k.name + ": expected " + k.allowed() + ", found " + std::to_string(v);
        return false;
      }
    }
  }
  return true;
}

}  // namespace quadtune
