// A limit checked before toml++ sees a text: toml++ parses a dotted key (`a.b.c = 1`) or a table
// header (`[a.b.c]`) by recursion per component, so a key of ~35,000 components (a 70 KB file)
// overflows the stack (SIGSEGV). Its nesting of arrays and inline tables is already bounded by
// toml++ (TOML_MAX_NESTED_VALUES = 256, an ordinary parse error). Every TOML text quadtune reads
// -- experiment files, what they extend, --params files, --set overrides, the study's paper.toml --
// goes through parse_toml_text.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

#include <toml++/toml.h>

namespace quadtune {

// At most this many components in one key or table header; the deepest key of an experiment file
// has 4 (attitude.pid.phi.kp).
inline constexpr std::size_t kMaxTomlKeyComponents = 64;

struct DeepTomlKey {
  std::size_t line = 0;        // 1-based
  std::size_t components = 0;  // how many it has (the count stops at kMaxTomlKeyComponents + 1)
};

// The first key or table header of `text` with more than kMaxTomlKeyComponents components, by a
// scan that follows TOML's lexical structure (strings of the four kinds, comments, arrays and
// inline tables, keys at the start of a statement, after '{' and after ',' inside an inline table).
// nullopt when there is none. Text that is not valid TOML is not judged here: toml++ reports it.
std::optional<DeepTomlKey> find_deep_toml_key(std::string_view text);

// toml::parse(text, source) after that check; a key too deep throws ConfigError (experiments/io/
// config.h) "<source>:<line>: found a key of more than 64 components, expected at most 64".
// toml::parse_error passes through for the caller to word.
toml::table parse_toml_text(std::string_view text, const std::string& source);
// The same for a whole file's text (an experiment file, a log map): invalid TOML throws ConfigError
// "<file>:<line>: found invalid TOML (<what toml++ says>), expected a TOML file (https://toml.io)".
toml::table parse_toml_file_text(std::string_view text, const std::string& file);

}  // namespace quadtune
