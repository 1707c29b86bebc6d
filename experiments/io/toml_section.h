// Reading TOML tables with messages of one form, "file:line: key: found X, expected Y": the
// experiment loader (config.cpp) and the study configuration (reproduce.cpp) both read through
// Section. Header-only; include it only where toml++ is linked.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include <toml++/toml.h>
#include <Eigen/Core>

#include "experiments/io/config.h"
#include "sim/keys.h"

namespace quadtune::toml_section {

// A text as a message shows it: quoted, at most 60 characters, control characters escaped.
inline std::string shown(std::string_view s) {
  std::string out = "\"";
  for (std::size_t i = 0; i < s.size() && i < 60; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c == 0x7f) {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02x", c);
      out += b;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out + (s.size() > 60 ? "...\"" : "\"");
}

// The name of `names` closest to `word` by edit distance (insertions, deletions, substitutions
// and swaps of neighbours), when it is close enough to be a typo (at most 1 edit for words of up
// to 4 characters, 2 up to 8, else 3): "" otherwise. For messages: "did you mean ...?".
inline std::string closest_name(std::string_view word, const std::vector<std::string>& names) {
  const std::size_t limit = word.size() <= 4 ? 1 : word.size() <= 8 ? 2 : 3;
  std::string best;
  std::size_t best_d = limit + 1;
  for (const auto& n : names) {
    if (n == word) continue;
    // Optimal string alignment distance, rows of the dynamic programme.
    std::vector<std::size_t> prev2(n.size() + 1), prev(n.size() + 1), cur(n.size() + 1);
    for (std::size_t j = 0; j <= n.size(); ++j) prev[j] = j;
    for (std::size_t i = 1; i <= word.size(); ++i) {
      cur[0] = i;
      for (std::size_t j = 1; j <= n.size(); ++j) {
        const std::size_t sub = prev[j - 1] + (word[i - 1] == n[j - 1] ? 0 : 1);
        cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, sub});
        if (i > 1 && j > 1 && word[i - 1] == n[j - 2] && word[i - 2] == n[j - 1])
          cur[j] = std::min(cur[j], prev2[j - 2] + 1);
      }
      prev2.swap(prev);
      prev.swap(cur);
    }
    if (prev[n.size()] < best_d) {
      best_d = prev[n.size()];
      best = n;
    }
  }
  return best;
}

// "; did you mean "name"?" when closest_name finds one, else "".
inline std::string did_you_mean(std::string_view word, const std::vector<std::string>& names) {
  const std::string c = closest_name(word, names);
  return c.empty() ? "" : "; did you mean " + shown(c) + "?";
}

// What a message expects in place of `word`: "a, b, c", then did_you_mean's suggestion.
inline std::string names_with_suggestion(std::string_view word, const std::vector<std::string>& names) {
  std::string list;
  for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
  return list + did_you_mean(word, names);
}

// "file:line" of a node; an override of --set is named by itself ("--set key=value").
inline std::string where(const toml::node* n, const std::string& file) {
  if (n && n->source().path) {
    const std::string& p = *n->source().path;
    if (p.rfind("--set", 0) == 0) return p;
    if (n->source().begin.line > 0) return p + ":" + std::to_string(n->source().begin.line);
  }
  return file;
}

inline std::string describe(const toml::node& n) {
  if (auto s = n.as_string()) return "string " + shown(s->get());
  if (auto i = n.as_integer()) return "integer " + std::to_string(i->get());
  if (auto f = n.as_floating_point()) {
    std::string t = number_text(f->get());
    if (t.find_first_not_of("-0123456789") == std::string::npos) t += ".0";  // a float, visibly: 3.0, not 3
    return "float " + t;
  }
  if (auto b = n.as_boolean()) return std::string("boolean ") + (b->get() ? "true" : "false");
  if (auto a = n.as_array()) return "an array of " + std::to_string(a->size());
  if (n.is_table()) return "a table";
  return "a date/time";
}

// A range rule: `ok(v)` and the text shown when it fails ("a finite number > 0 (kg)").
struct Rule {
  std::function<bool(double)> ok;
  std::string allowed;
};
inline Rule positive(const std::string& unit) {
  return {[](double v) { return v > 0.0; }, "a finite number > 0 " + unit};
}
inline Rule non_negative(const std::string& unit) {
  return {[](double v) { return v >= 0.0; }, "a finite number >= 0 " + unit};
}
inline Rule any(const std::string& unit) {
  return {[](double) { return true; }, "a finite number " + unit};
}

// One TOML table being read: remembers which keys were read so the rest can be reported as unknown.
// Every message has the form "file:line: key: found X, expected Y".
class Section {
 public:
  Section(const toml::table* t, std::string prefix, std::string file)
      : t_(t), prefix_(std::move(prefix)), file_(std::move(file)) {}

  bool present() const { return t_ != nullptr; }  // the table exists in the file
  bool has(const std::string& key) const { return t_ && t_->contains(key); }

  // "where: prefix.key: found <found>, expected <expected>"; `n` the node shown (the table if null).
  [[noreturn]] void fail(const toml::node* n, const std::string& key, const std::string& found,
                         const std::string& expected) const {
    throw ConfigError(where(n ? n : t_, file_) + ": " + full(key) + ": found " + found + ", expected " +
                      expected);
  }

  double number(const std::string& key, double def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    return check_number(*n, key, rule);
  }

  // An optional number that may also be the string "inf" (no bound).
  double number_or_inf(const std::string& key, double def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    if (auto s = n->as_string(); s && s->get() == "inf") return std::numeric_limits<double>::infinity();
    if (auto s = n->as_string(); s && s->get() == "-inf") return -std::numeric_limits<double>::infinity();
    if (auto f = n->as_floating_point(); f && std::isinf(f->get())) return f->get();
    return check_number(*n, key, rule);
  }

  long integer(const std::string& key, long def, long lo, long hi) {
    const toml::node* n = get(key);
    if (!n) return def;
    const std::string allowed = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    auto i = n->as_integer();
    if (!i) fail(n, key, describe(*n), allowed);
    if (i->get() < lo || i->get() > hi) fail(n, key, std::to_string(i->get()), allowed);
    return static_cast<long>(i->get());
  }

  bool boolean(const std::string& key, bool def) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto b = n->as_boolean();
    if (!b) fail(n, key, describe(*n), "true or false");
    return b->get();
  }

  std::string text(const std::string& key, const std::string& def,
                   const std::vector<std::string>& allowed = {}) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto s = n->as_string();
    std::string list;
    for (const auto& a : allowed) list += (list.empty() ? "\"" : ", \"") + a + "\"";
    const std::string expected = allowed.empty() ? std::string("a string") : "one of " + list;
    if (!s) fail(n, key, describe(*n), expected);
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), s->get()) == allowed.end())
      fail(n, key, shown(s->get()), expected);
    return s->get();
  }

  std::array<double, 3> triple(const std::string& key, const std::array<double, 3>& def, const Rule& rule) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto a = n->as_array();
    if (!a || a->size() != 3) fail(n, key, describe(*n), "an array of 3 numbers");
    std::array<double, 3> v;
    for (int i = 0; i < 3; ++i) v[i] = check_number(*a->get(i), key + "[" + std::to_string(i) + "]", rule);
    return v;
  }

  // A non-empty array of numbers (exactly `size` of them when size > 0).
  std::vector<double> numbers(const std::string& key, const std::vector<double>& def, const Rule& rule,
                              std::size_t size = 0) {
    const toml::node* n = get(key);
    if (!n) return def;
    auto a = n->as_array();
    if (!a || a->empty() || (size && a->size() != size))
      fail(n, key, describe(*n),
           (size ? "an array of " + std::to_string(size) + " " : std::string("a non-empty array of ")) +
               rule.allowed);
    std::vector<double> v;
    for (std::size_t i = 0; i < a->size(); ++i)
      v.push_back(check_number(*a->get(i), key + "[" + std::to_string(i) + "]", rule));
    return v;
  }

  // A string or an array of strings.
  std::vector<std::string> texts(const std::string& key, const std::vector<std::string>& def) {
    const toml::node* n = get(key);
    if (!n) return def;
    if (auto s = n->as_string()) return {s->get()};
    auto a = n->as_array();
    if (!a) fail(n, key, describe(*n), "a string or an array of strings");
    std::vector<std::string> v;
    for (std::size_t i = 0; i < a->size(); ++i) {
      auto s = a->get(i)->as_string();
      if (!s) fail(a->get(i), key + "[" + std::to_string(i) + "]", describe(*a->get(i)), "a string");
      v.push_back(s->get());
    }
    return v;
  }

  const toml::node* node(const std::string& key) const { return t_ ? t_->get(key) : nullptr; }
  std::string where_is(const std::string& key) const { return where(node(key) ? node(key) : t_, file_); }

  Eigen::Vector3d vec3(const std::string& key, const Eigen::Vector3d& def, const std::string& unit) {
    const auto v = triple(key, {def.x(), def.y(), def.z()}, any(unit));
    return {v[0], v[1], v[2]};
  }

  Section sub(const std::string& key) {
    const toml::node* n = get(key);
    if (n && !n->is_table()) fail(n, key, describe(*n), "a table");
    return Section(n ? n->as_table() : nullptr, full(key), file_);
  }

  const toml::array* array(const std::string& key) {
    const toml::node* n = get(key);
    if (n && !n->is_array()) fail(n, key, describe(*n), "an array of tables");
    return n ? n->as_array() : nullptr;
  }

  // Every key of the table must have been read.
  void finish() const {
    if (!t_) return;
    for (const auto& [k, v] : *t_) {
      const std::string key(k.str());
      if (!used_.count(key)) {
        fail(&v, key, "an unknown key",
             "one of " + names_with_suggestion(key, std::vector<std::string>(used_.begin(), used_.end())));
      }
    }
  }

  std::string full(const std::string& key) const { return prefix_.empty() ? key : prefix_ + "." + key; }
  const std::string& file() const { return file_; }

 private:
  const toml::node* get(const std::string& key) {
    used_.insert(key);
    return t_ ? t_->get(key) : nullptr;
  }
  double check_number(const toml::node& n, const std::string& key, const Rule& rule) const {
    double v;
    if (auto i = n.as_integer())
      v = static_cast<double>(i->get());
    else if (auto f = n.as_floating_point())
      v = f->get();
    else
      fail(&n, key, describe(n), rule.allowed);
    if (!std::isfinite(v) || !rule.ok(v)) fail(&n, key, number_text(v), rule.allowed);
    return v;
  }

  const toml::table* t_;
  std::string prefix_;
  std::string file_;
  std::set<std::string> used_;
};

}  // namespace quadtune::toml_section

namespace quadtune {

// The merged document an experiment was loaded from (experiments/io/config.h).
class ExperimentDocument {
 public:
  toml::table root;
};

}  // namespace quadtune
