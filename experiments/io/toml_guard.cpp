#include "experiments/io/toml_guard.h"

#include <vector>

#include "experiments/io/config_error.h"

namespace quadtune {
namespace {

bool bare_key_char(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
}

// A cursor over the text that counts lines.
class Scanner {
 public:
  explicit Scanner(std::string_view text) : s_(text) {}

  std::optional<DeepTomlKey> run() {
    bool key_expected = true;  // at the start of a statement, or after '{' / ',' in an inline table
    while (i_ < s_.size()) {
      const char c = s_[i_];
      if (c == ' ' || c == '\t' || c == '\r') {
        ++i_;
      } else if (c == '\n') {
        ++i_, ++line_;
        if (stack_.empty()) key_expected = true;
      } else if (c == '#') {
        skip_comment();
      } else if (key_expected) {
        key_expected = false;
        if (c == '[' && stack_.empty()) {  // [table] or [[array of tables]]
          ++i_;
          if (i_ < s_.size() && s_[i_] == '[') ++i_;
        } else if (c == '}' && !stack_.empty() && stack_.back() == '{') {  // an empty inline table
          stack_.pop_back();
          ++i_;
          continue;
        }
        if (std::size_t n = key_components(); n > kMaxTomlKeyComponents) return DeepTomlKey{line_, n};
      } else {
        key_expected = value_char(c);
      }
    }
    return std::nullopt;
  }

 private:
  // One character of a value; true when a key follows it (an inline table's '{' or ',').
  bool value_char(char c) {
    switch (c) {
      case '"': skip_string('"'); return false;
      case '\'': skip_string('\''); return false;
      case '[':
      case '{':
        stack_.push_back(c);
        ++i_;
        return c == '{';
      case ']':
      case '}':
        if (!stack_.empty()) stack_.pop_back();
        ++i_;
        return false;
      case ',': ++i_; return !stack_.empty() && stack_.back() == '{';
      default: ++i_; return false;
    }
  }

  // The components of the key at i_ (bare or quoted, joined by dots with optional blanks), counted
  // up to kMaxTomlKeyComponents + 1.
  std::size_t key_components() {
    std::size_t n = 0;
    for (;;) {
      skip_blanks();
      if (i_ >= s_.size()) return n;
      if (s_[i_] == '"' || s_[i_] == '\'') {
        skip_string(s_[i_]);
      } else {
        const std::size_t start = i_;
        while (i_ < s_.size() && bare_key_char(s_[i_])) ++i_;
        if (i_ == start) return n;  // not a key: toml++ reports it
      }
      if (++n > kMaxTomlKeyComponents) return n;
      skip_blanks();
      if (i_ >= s_.size() || s_[i_] != '.') return n;
      ++i_;
    }
  }

  void skip_blanks() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t')) ++i_;
  }
  void skip_comment() {
    while (i_ < s_.size() && s_[i_] != '\n') ++i_;
  }
  // A string opened by `q` at i_: basic ("...", escapes) or literal ('...'), single-line or
  // multi-line (tripled quotes). Ends after the closing quote, or at the end of the line (single)
  // or text (multi) when it is not closed.
  void skip_string(char q) {
    const bool multi = s_.compare(i_, 3, std::string(3, q)) == 0;
    i_ += multi ? 3 : 1;
    while (i_ < s_.size()) {
      const char c = s_[i_];
      if (c == '\\' && q == '"') {
        if (i_ + 1 < s_.size() && s_[i_ + 1] == '\n') ++line_;
        i_ += 2;
        continue;
      }
      if (c == '\n') {
        if (!multi) return;
        ++line_;
      }
      if (c == q && (!multi || s_.compare(i_, 3, std::string(3, q)) == 0)) {
        i_ += multi ? 3 : 1;
        while (multi && i_ < s_.size() && s_[i_] == q) ++i_;  // up to two quotes may close the content
        return;
      }
      ++i_;
    }
  }

  std::string_view s_;
  std::size_t i_ = 0;
  std::size_t line_ = 1;
  std::vector<char> stack_;  // open '[' (arrays) and '{' (inline tables) inside values
};

}  // namespace

std::optional<DeepTomlKey> find_deep_toml_key(std::string_view text) { return Scanner(text).run(); }

toml::table parse_toml_text(std::string_view text, const std::string& source) {
  if (const auto deep = find_deep_toml_key(text)) {
    // An override is named by itself ("--set key=value"), cut to 80 characters: the key is the problem.
    const bool set = source.rfind("--set", 0) == 0;
    const std::string at = set ? (source.size() > 80 ? source.substr(0, 77) + "..." : source)
                               : source + ":" + std::to_string(deep->line);
    throw ConfigError(at + ": found a key of more than " + std::to_string(kMaxTomlKeyComponents) +
                      " components, expected at most " + std::to_string(kMaxTomlKeyComponents));
  }
  return toml::parse(text, source);
}

toml::table parse_toml_file_text(std::string_view text, const std::string& file) {
  try {
    return parse_toml_text(text, file);
  } catch (const toml::parse_error& e) {
    throw ConfigError(file + ":" + std::to_string(e.source().begin.line) + ": found invalid TOML (" +
                      std::string(e.description()) + "), expected a TOML file (https://toml.io)");
  }
}

}  // namespace quadtune
