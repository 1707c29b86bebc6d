// Figures (experiments/io/plot.h): the PNG terminal line, and run_gnuplot's contract -- a figure
// drawn is a real PNG, a bad script is reported with gnuplot's message and never throws, and the
// script and error files are gone afterwards; a batch of scripts in one gnuplot draws the same
// bytes. Skipped when gnuplot is not installed.
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/plot.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::slurp;

TEST(Plot, ThePngTerminalLineNamesTheSizeAndTheOutput) {
  EXPECT_EQ(png_terminal("a.png", 640, 480),
            "set terminal pngcairo size 640,480 font 'Sans,10'\nset output 'a.png'\n");
  EXPECT_EQ(png_terminal("b.png"), "set terminal pngcairo size 900,600 font 'Sans,10'\nset output 'b.png'\n");
}

class PlotGnuplot : public test_support::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    if (std::system("command -v gnuplot > /dev/null 2>&1") != 0) GTEST_SKIP() << "gnuplot is not installed";
  }
};

TEST_F(PlotGnuplot, AScriptDrawsAPngInItsFolderAndLeavesNoScratchFiles) {
  write("d.csv", "0,1\n1,4\n2,9\n");
  const std::string err =
      run_gnuplot(dir_, png_terminal("f.png", 320, 200) +
                            "set datafile separator ','\nplot 'd.csv' using 1:2 with lines\n");
  EXPECT_EQ(err, "");
  const std::string png = slurp(dir_ / "f.png");
  ASSERT_GE(png.size(), 24u);
  EXPECT_EQ(png.substr(0, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  // IHDR: width and height, big-endian, at bytes 16..23.
  auto be32 = [&](std::size_t at) {
    return (static_cast<unsigned char>(png[at]) << 24) | (static_cast<unsigned char>(png[at + 1]) << 16) |
           (static_cast<unsigned char>(png[at + 2]) << 8) | static_cast<unsigned char>(png[at + 3]);
  };
  EXPECT_EQ(be32(16), 320);
  EXPECT_EQ(be32(20), 200);
  EXPECT_FALSE(fs::exists(dir_ / ".plot.gp"));
  EXPECT_FALSE(fs::exists(dir_ / ".plot.err"));
}

TEST_F(PlotGnuplot, ABadScriptIsReportedWithGnuplotsMessageNotThrown) {
  std::string err;
  EXPECT_NO_THROW(err = run_gnuplot(dir_, png_terminal("g.png") + "plot 'missing.csv' using 1:2\n"));
  EXPECT_EQ(err.rfind("gnuplot failed: ", 0), 0u) << err;
  EXPECT_NE(err.find("missing.csv"), std::string::npos) << err;
  EXPECT_FALSE(fs::exists(dir_ / ".plot.gp"));
  EXPECT_FALSE(fs::exists(dir_ / ".plot.err"));
}

// A batch draws what one run_gnuplot per script draws, byte for byte: each script starts from
// `reset session`, so settings of one figure (here a log scale and a title) do not leak into the
// next. A bad script in a batch is reported as its own error and the other figures are still drawn.
TEST_F(PlotGnuplot, ABatchDrawsTheSameBytesAsOneRunPerScriptAndABadScriptIsItsOwnError) {
  write("d.csv", "0,1\n1,4\n2,9\n");
  const std::string body = "set datafile separator ','\nplot 'd.csv' using 1:2 with lines\n";
  const std::string first = png_terminal("a.png", 320, 200) + "set logscale y\nset title 'A'\n" + body;
  const std::string second = png_terminal("b.png", 300, 180) + body;
  ASSERT_EQ(run_gnuplot(dir_, first), "");
  ASSERT_EQ(run_gnuplot(dir_, second), "");
  const std::string a = slurp(dir_ / "a.png"), b = slurp(dir_ / "b.png");
  fs::remove(dir_ / "a.png");
  fs::remove(dir_ / "b.png");
  EXPECT_EQ(run_gnuplot_batch(dir_, {first, second}), (std::vector<std::string>{"", ""}));
  EXPECT_EQ(slurp(dir_ / "a.png"), a);
  EXPECT_EQ(slurp(dir_ / "b.png"), b);
  fs::remove(dir_ / "b.png");
  const std::vector<std::string> e =
      run_gnuplot_batch(dir_, {png_terminal("c.png") + "plot 'missing.csv' using 1:2\n", second});
  ASSERT_EQ(e.size(), 2u);
  EXPECT_NE(e[0].find("missing.csv"), std::string::npos) << e[0];
  EXPECT_EQ(e[1], "");
  EXPECT_EQ(slurp(dir_ / "b.png"), b);
  EXPECT_TRUE(run_gnuplot_batch(dir_, {}).empty());
  EXPECT_FALSE(fs::exists(dir_ / ".plot.gp"));
}

}  // namespace
}  // namespace quadtune
