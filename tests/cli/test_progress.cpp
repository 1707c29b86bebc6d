// Progress on stderr (experiments/cli/common.h, --progress and --progress-interval; issue 15,
// item 7): with stderr not a terminal (as here, a file), plain lines at the interval and a last
// one, or JSON lines for scripts; verify counts runs as they land, not batches; --quiet and a
// short run in the default mode print nothing; a bad mode or interval exits 2 on every command.
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/support.h"

namespace progress_test {  // named: the unity build puts the test files of test_cli in one unit

namespace fs = std::filesystem;
using namespace quadtune::test_support;

using Progress = TempDirTest;

CommandResult run(const std::string& args, const fs::path& dir) {
  return run_shell(std::string(QUADTUNE_BIN) + " " + args, dir / ".stdout", dir / ".stderr");
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

// A campaign long enough for several lines at a 0.02-s interval: 200 runs of 3 controllers over
// 20-s flights, in batches of 100 (the lines between two batch ends count runs as they land; a
// batch of 4-s flights in lanes took 0.09 s, less than the 0.1 s between two redraws).
std::string campaign() {  // a function, not a global: kConical may not be initialised yet
  return "verify " + kConical + " --runs 200 --batch 100 --threads 1 --set experiment.duration=20 --ci t";
}

TEST_F(Progress, PlainLinesAtTheIntervalCountRunsAsTheyLandAndEndWithALastLine) {
  const CommandResult r =
      run(campaign() + " --progress plain --progress-interval 0.02 --out " + (dir_ / "v").string(), dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::vector<std::string> l = lines_of(r.err);
  ASSERT_GE(l.size(), 3u) << r.err;
  long last = -1;
  bool inside_a_batch = false;
  for (const auto& line : l) {
    ASSERT_EQ(line.rfind("quadtune verify conical, runs: ", 0), 0u) << line;
    EXPECT_EQ(line.find('\r'), std::string::npos) << "no terminal control characters in a file";
    const long done = std::stol(line.substr(std::string("quadtune verify conical, runs: ").size()));
    EXPECT_GE(done, last) << "the count never goes back";
    inside_a_batch = inside_a_batch || (done > 0 && done < 200 && done != 100);
    last = done;
  }
  EXPECT_TRUE(inside_a_batch) << "a line between two batch ends: per run, not per batch\n" << r.err;
  EXPECT_NE(l.back().find("200/200"), std::string::npos) << l.back();
  EXPECT_NE(l.back().find("done in"), std::string::npos) << l.back();
}

TEST_F(Progress, JsonLinesParseAndTheLastSaysFinished) {
  const CommandResult r =
      run(campaign() + " --progress jsonl --progress-interval 0.02 --out " + (dir_ / "v").string(), dir_);
  ASSERT_EQ(r.rc, 0) << r.err;
  const std::vector<std::string> l = lines_of(r.err);
  ASSERT_GE(l.size(), 2u) << r.err;
  for (const auto& line : l) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["what"], "verify conical, runs");
    EXPECT_EQ(j["total"], 200);
    for (const char* k : {"done", "elapsed_s", "rate_per_s", "eta_s", "detail"})
      EXPECT_TRUE(j.contains(k)) << k;
  }
  const auto end = nlohmann::json::parse(l.back());
  EXPECT_EQ(end["done"], 200);
  EXPECT_TRUE(end["finished"].get<bool>());
}

TEST_F(Progress, QuietAndAShortRunInTheDefaultModePrintNothing) {
  const std::string out = " --out " + (dir_ / "v").string();
  const CommandResult quiet =
      run(campaign() + " --progress plain --progress-interval 0.05 --quiet" + out, dir_);
  ASSERT_EQ(quiet.rc, 0) << quiet.err;
  EXPECT_EQ(quiet.err, "");
  // auto with stderr a file is plain at 10 s: a campaign of a second prints no line at all.
  const CommandResult dflt = run("verify " + kConical + " --runs 4 --set experiment.duration=2" + out, dir_);
  ASSERT_EQ(dflt.rc, 0) << dflt.err;
  EXPECT_EQ(dflt.err, "");
}

TEST_F(Progress, TuneAndIdentifyReportTheirEvaluationsAndIterations) {
  const CommandResult t = run("tune " + kConical +
                                  " --controller pid --budget 6 --set experiment.duration=2 --progress jsonl "
                                  "--progress-interval 0.01 --out " +
                                  (dir_ / "t").string(),
                              dir_);
  ASSERT_EQ(t.rc, 0) << t.err;
  const auto tl = lines_of(t.err);
  ASSERT_FALSE(tl.empty());
  const auto tend = nlohmann::json::parse(tl.back());
  EXPECT_EQ(tend["what"], "tune pid");
  EXPECT_EQ(tend["done"], 6);
  EXPECT_EQ(tend["total"], 6);
  EXPECT_EQ(tend["detail"].get<std::string>().rfind("best ", 0), 0u) << tend.dump();

  ASSERT_EQ(
      run("simulate " + kConical + " --set experiment.duration=5 --quiet --out " + (dir_ / "log").string(),
          dir_)
          .rc,
      0);
  const CommandResult i =
      run("identify " + (dir_ / "log" / "timeseries.csv").string() + " --experiment " + kConical +
              " --progress jsonl --progress-interval 0.01 --out " + (dir_ / "id").string(),
          dir_);
  ASSERT_EQ(i.rc, 0) << i.err;
  const auto il = lines_of(i.err);
  ASSERT_FALSE(il.empty());
  const auto iend = nlohmann::json::parse(il.back());
  EXPECT_EQ(iend["what"], "identify timeseries.csv, iterations");
  EXPECT_GE(iend["done"].get<long>(), 1);
  EXPECT_TRUE(iend["total"].is_null()) << "the number of iterations is not known in advance";
  EXPECT_EQ(iend["detail"].get<std::string>().rfind("cost ", 0), 0u) << iend.dump();
}

TEST_F(Progress, ABadModeOrIntervalExitsTwoOnEveryCommand) {
  const std::vector<std::string> commands = {"verify " + kConical, "tune " + kConical + " --controller pid",
                                             "identify log.csv --experiment " + kConical,
                                             "reproduce --quick"};
  for (const std::string& command : commands) {
    for (const auto& [flag, named] : {std::pair<std::string, std::string>{"--progress bogus", "\"bogus\""},
                                      {"--progress-interval 0", "\"0\""},
                                      {"--progress-interval nan", "\"nan\""}}) {
      const CommandResult r = run(command + " " + flag + " --out " + (dir_ / "o").string(), dir_);
      EXPECT_EQ(r.rc, 2) << command << " " << flag;
      EXPECT_NE(r.err.find(named), std::string::npos) << r.err;
      EXPECT_FALSE(fs::exists(dir_ / "o"));
    }
  }
}

}  // namespace progress_test
