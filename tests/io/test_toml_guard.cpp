// The key-depth limit checked before toml++ parses a text (experiments/io/toml_guard.h): a key of
// ~35,000 components overflowed toml++'s stack (SIGSEGV, exit 139) through every command that reads
// TOML and through --set. Keys of up to 64 components pass; deeper ones are refused with the line,
// whatever kind of key they are; dots that are not in a key (strings, comments, numbers) never count.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "experiments/io/config.h"
#include "experiments/io/toml_guard.h"
#include "experiments/workflows/settings.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;

// "a.a. ... .a": a dotted key of n components.
std::string key_of(std::size_t n) {
  std::string k = "a";
  for (std::size_t i = 1; i < n; ++i) k += ".a";
  return k;
}

TEST(TomlGuard, ShippedFilesHaveNoDeepKey) {
  for (const char* f : {"conical.toml", "square.toml", "spiral.toml", "paper.toml"}) {
    const std::string text = test_support::slurp(fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / f);
    ASSERT_FALSE(text.empty()) << f;
    EXPECT_FALSE(find_deep_toml_key(text).has_value()) << f;
  }
}

TEST(TomlGuard, SixtyFourComponentsPassSixtyFiveAreFoundWithTheirLine) {
  EXPECT_FALSE(find_deep_toml_key(key_of(64) + " = 1\n").has_value());
  const auto deep = find_deep_toml_key("x = 1\n\n" + key_of(65) + " = 1\n");
  ASSERT_TRUE(deep.has_value());
  EXPECT_EQ(deep->line, 3u);
  EXPECT_EQ(deep->components, 65u);
}

TEST(TomlGuard, EveryKindOfKeyIsCounted) {
  const std::string deep = key_of(70);
  // A table header, an array-of-tables header, blanks and quoted components, a key in an inline
  // table (after '{' and after ','), a key inside an inline table within an array.
  for (const std::string& text :
       {"[" + deep + "]\n", "[[" + deep + "]]\n", "[ a . \"b.c\" . 'd' . " + deep + " ]\n",
        "t = {" + deep + " = 1}\n", "t = {x = 1, " + deep + " = 2}\n",
        "t = [1, {x = [2, 3], " + deep + " = 4}]\n"}) {
    const auto found = find_deep_toml_key(text);
    ASSERT_TRUE(found.has_value()) << text.substr(0, 40);
    EXPECT_EQ(found->line, 1u);
  }
}

TEST(TomlGuard, DotsOutsideKeysDoNotCount) {
  const std::string dots = key_of(200);
  std::string floats = "v = [";
  for (int i = 0; i < 200; ++i) floats += "1.5, ";
  floats += "2.5]\n";
  for (const std::string& text :
       {"s = \"" + dots + "\"\n", "s = '" + dots + "'\n", "# " + dots + "\n", floats,
        "s = \"\"\"\n" + dots + "\n\"\"\"\n", "s = '''\n" + dots + "\n'''\n", "s = \"\\\"" + dots + "\"\n",
        "a = [\n  1.5,\n  \"" + dots + "\",\n]\n", "t = {x = \"" + dots + "\"}\n",
        "\"" + dots + "\" = 1\n"}) {
    EXPECT_FALSE(find_deep_toml_key(text).has_value()) << text.substr(0, 60);
  }
  // After a multi-line string that spans lines, lines are still counted.
  const auto found = find_deep_toml_key("s = \"\"\"\nline\\\nnext\n\"\"\"\n" + key_of(65) + " = 1\n");
  ASSERT_TRUE(found.has_value());
  EXPECT_EQ(found->line, 5u);
}

using TempDir = test_support::TempDirTest;

// The crash of the hostile pass: 40,000 components in a file, in a header and in --set: a
// ConfigError naming where (exit 2 from every command), never a crash.
TEST_F(TempDir, DeepKeysInFilesAndOverridesAreRefusedWithTheirPlace) {
  const fs::path f = write("deep.toml", "# a hostile file\n" + key_of(40000) + " = 1\n");
  try {
    (void)load_checked_experiment(f);
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()),
              f.string() + ":2: found a key of more than 64 components, expected at most 64");
  }
  const fs::path h = write("header.toml", "[" + key_of(40000) + "]\n");
  EXPECT_THROW((void)load_checked_experiment(h), ConfigError);
  const fs::path ok = fs::path(QUADTUNE_SOURCE_DIR) / "experiments" / "conical.toml";
  try {
    (void)load_checked_experiment(ok, {key_of(40000) + "=1"});
    ADD_FAILURE() << "no ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("--set a.a.a", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find("found a key of more than 64 components"), std::string::npos);
    EXPECT_LT(std::string(e.what()).size(), 200u);  // the 80,000-character override is not echoed whole
  }
}

}  // namespace
}  // namespace quadtune
