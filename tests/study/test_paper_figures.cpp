// The paper's figures from quadtune's data (experiments/study/paper_figures.h): one fixed colour per
// controller; the eight figures of a trajectory drawn from two short flights' timeseries.csv (real
// PNGs, in the order of the header, the scratch data files removed); what cannot be drawn is
// collected in `errors`, never thrown. The drawing tests are skipped without gnuplot.
#include <cstdlib>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/io/output.h"
#include "experiments/study/paper_figures.h"
#include "sim/simulator.h"
#include "sim/trajectory.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::slurp;

TEST(PaperFigures, EachControllerHasItsOwnFixedColour) {
  EXPECT_EQ(controller_colour("pid"), "#1f77b4");
  EXPECT_EQ(controller_colour("fuzzy_pid"), "#ff7f0e");
  EXPECT_EQ(controller_colour("fel"), "#2ca02c");
  const std::set<std::string> distinct = {controller_colour("pid"), controller_colour("fuzzy_pid"),
                                          controller_colour("fel"), controller_colour("other")};
  EXPECT_EQ(distinct.size(), 4u);  // an unknown name is grey, unlike any controller
}

class PaperFiguresDrawn : public test_support::TempDirTest {
 protected:
  void SetUp() override {
    TempDirTest::SetUp();
    if (std::system("command -v gnuplot > /dev/null 2>&1") != 0) GTEST_SKIP() << "gnuplot is not installed";
  }
  // A 2 s hover of `kind`, its timeseries.csv written to dir_/name.
  void fly(ControllerKind kind, const std::string& name) {
    Scenario s;
    s.duration_s = 2.0;
    s.noise.enabled = false;
    s.trajectory_spec.type = TrajectoryType::kHover;
    s.trajectory = make_trajectory(s.trajectory_spec);
    s.initial_state.segment<3>(kX) = s.trajectory_spec.hover.position;
    s.controller.kind = kind;
    s.controller.pid[0] = s.controller.pid[1] = {0.018, 0.0006, 0.008};
    s.controller.pid[2] = {0.05, 0.0007, 0.002};
    TimeseriesCsvSink sink(dir_ / name);
    ASSERT_EQ(simulate(s, &sink).status, RunStatus::kOk);
    sink.commit();
  }
};

TEST_F(PaperFiguresDrawn, EightFiguresFromTwoFlightsAndNoScratchFilesLeft) {
  fly(ControllerKind::kPid, "pid.csv");
  fly(ControllerKind::kFel, "fel.csv");
  // A summary.csv as verify writes it: every controller, channel and metric (t intervals).
  std::string summary = "controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method,confidence\n";
  for (const char* c : {"pid", "fel"})
    for (const char* ch : {"x", "y", "z", "phi", "theta", "psi"})
      for (const char* m : {"RMSE", "MAE", "IAE", "ISE", "ITAE", "ITSE", "IAC"})
        summary += std::string(c) + "," + ch + "," + m + ",2,0.2,0.01,0.19,0.21,t,0.95\n";
  write("summary.csv", summary);
  std::vector<std::string> errors;
  const std::vector<std::string> written = draw_trajectory_figures(
      dir_, "hover", "hover", {{"pid", "pid.csv"}, {"fel", "fel.csv"}}, "summary.csv", 0.01, errors);
  EXPECT_TRUE(errors.empty()) << errors.front();
  const std::vector<std::string> expected = {"hover_path3d.png",          "hover_positions.png",
                                             "hover_position_errors.png", "hover_angles.png",
                                             "hover_attitude_errors.png", "hover_controls.png",
                                             "hover_metrics.png",         "hover_cumulative_iac.png"};
  EXPECT_EQ(written, expected);
  for (const auto& f : written) EXPECT_EQ(slurp(dir_ / f).substr(0, 4), "\x89PNG") << f;
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_NE(e.path().extension(), ".dat") << e.path() << ": a scratch data file was left behind";
}

TEST_F(PaperFiguresDrawn, WhatCannotBeDrawnIsCollectedNotThrown) {
  std::vector<std::string> errors;
  EXPECT_TRUE(draw_trajectory_figures(dir_, "sq", "square", {}, "summary.csv", 0.01, errors).empty());
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0], "sq: no flights to draw");
  errors.clear();
  fly(ControllerKind::kPid, "pid.csv");
  std::vector<std::string> written;
  EXPECT_NO_THROW(written = draw_trajectory_figures(dir_, "sq", "square",
                                                    {{"pid", "pid.csv"}, {"fel", "missing.csv"}},
                                                    "summary.csv", 0.01, errors));
  EXPECT_TRUE(written.empty());
  ASSERT_EQ(errors.size(), 1u);
  EXPECT_EQ(errors[0].rfind("sq: ", 0), 0u) << errors[0];
  EXPECT_NE(errors[0].find("missing.csv"), std::string::npos) << errors[0];
  for (const auto& e : fs::directory_iterator(dir_)) EXPECT_NE(e.path().extension(), ".dat") << e.path();
}

}  // namespace
}  // namespace quadtune
