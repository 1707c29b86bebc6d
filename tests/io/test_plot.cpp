// Figures (experiments/io/plot.h): the PNG terminal line, and run_gnuplot's contract -- a figure
// drawn is a real PNG, a bad script is reported with gnuplot's message and never throws, and the
// script and error files are gone afterwards. Skipped when gnuplot is not installed.
#include <cstdlib>
#include <filesystem>
#include <string>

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

}  // namespace
}  // namespace quadtune
