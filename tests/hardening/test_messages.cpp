// Messages: every loader message has the form "file:line: key: found X, expected Y"; a failed
// rename or create gives the system's reason; temporary files are created exclusively and never
// follow a planted link.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

// Every message of the loader -- single keys and the cross-key rules (thrust_max vs thrust_min,
// fuzzy kp_max vs kp_min) alike -- starts "file:line: key: found ..., expected ...".
TEST_F(TempDir, EveryLoaderMessageHasTheFormFileLineKeyFoundExpected) {
  const std::string base = "extends = \"" + kConical.string() + "\"\n";
  const std::vector<std::string> files = {
      "[plant]\nmass = -1\n",
      "[plant]\nmass = \"heavy\"\n",
      "[plant]\nmasss = 1\n",
      "[plant]\nmass = [1, 2]\n",
      "plant = 3\n",
      "[noise]\nenabled = 1\n",
      "[limits]\ntorque_max = [0.3, 0.3]\n",
      "[limits]\ntorque_max = [0.3, \"a\", 0.3]\n",
      "[limits]\nthrust_min = 9.0\n",
      "[attitude.fuzzy_pid.phi]\nkp_min = 9.0\n",
      "[experiment]\nname = \"../escape\"\n",
      "[experiment]\ncontroller = \"lqr\"\n",
      "[experiment]\nintegration_substeps = 1.5\n",
      "[initial_state]\nposition = [0, 0, 1]\n",
      "[[disturbances.terms]]\nchannel = \"w\"\n",
      "[[disturbances.terms]]\namplitude = 1\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nbogus = 1\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nomega1 = 2\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nt_start = 5\nt_end = 1\n",
      "[[disturbances.terms]]\nchannel = \"z\"\nt_start = \"inf\"\n",
      "[tune]\nbudget = 0\n",
      "[tune]\nbudget = 1.5\n",
      "[tune]\nbudgett = 3\n",
      "[tune]\nmass_factors = []\n",
      "[tune]\naggregate = \"median\"\n",
      "[[tune.terms]]\nchannel = \"x\"\n",
      "[[tune.param]]\nlo = 1\n",
      "[verify]\nruns = 0\n",
      "[verify]\ncontrollers = [\"lqr\"]\n",
      "[verify]\nweight_change_time = [1, 2, 3]\n",
      "[verify]\nconfidence = 1.5\n",
      "tune = 5\n",
      "extends = 5\n",
  };
  for (const auto& body : files) {
    const fs::path f = write("bad.toml", body.rfind("extends", 0) == 0 ? body : base + body);
    const std::string msg = config_error([&] { load_checked_experiment(f); });
    EXPECT_TRUE(has_message_form(msg)) << body << "-> " << msg;
    EXPECT_EQ(msg.rfind(f.string() + ":", 0), 0u) << body << "-> " << msg;  // the file and its line first
  }
  // --set and --params
  for (const std::string set :
       {"plant.mass=-1", "plant.mass=heavy", "plant.masss=1", "experiment.seed=1e400", "plant"}) {
    const std::string msg = config_error([&] { load_checked_experiment(kConical, {set}); });
    EXPECT_TRUE(contains(msg, "--set " + set)) << msg;
    EXPECT_TRUE(contains(msg, ": found ") && contains(msg, ", expected ")) << msg;
  }
  const fs::path over = write("over.toml", "[tune]\nbudget = 3\n");
  const std::string msg = config_error([&] { load_checked_experiment(kConical, {}, {over}); });
  EXPECT_TRUE(has_message_form(msg)) << msg;
  // The prefix attitude. is kept, and the key the user wrote is the one blamed.
  const std::string fz =
      config_error([&] { load_checked_experiment(kConical, {"attitude.fuzzy_pid.theta.kd_min=9"}); });
  EXPECT_TRUE(
      contains(fz, "attitude.fuzzy_pid.theta.kd_min: found 9, expected < attitude.fuzzy_pid.theta.kd_max"))
      << fz;
}

TEST_F(TempDir, AFailedRenameOrCreateSaysWhy) {
  // The final name is a non-empty directory: rename(2) fails with EISDIR/ENOTEMPTY.
  fs::create_directories(dir_ / "target" / "x");
  try {
    AtomicFile f(dir_ / "target");
    f.write("data");
    f.commit();
    ADD_FAILURE() << "commit should fail";
  } catch (const std::runtime_error& e) {
    EXPECT_FALSE(contains(e.what(), "Success")) << e.what();
    EXPECT_TRUE(contains(e.what(), (dir_ / "target").string())) << e.what();
  }
  // Nothing left behind.
  for (const auto& e : fs::directory_iterator(dir_)) EXPECT_EQ(e.path().filename(), "target") << e.path();
  // A folder that cannot take a temporary file: the reason, not "Success".
  fs::create_directories(dir_ / "ro");
  fs::permissions(dir_ / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  if (::geteuid() != 0) {  // root writes anyway
    try {
      AtomicFile f(dir_ / "ro" / "x.csv");
      ADD_FAILURE() << "creating a temporary in a read-only folder should fail";
    } catch (const std::runtime_error& e) {
      EXPECT_TRUE(contains(e.what(), "Permission denied")) << e.what();
    }
  }
  fs::permissions(dir_ / "ro", fs::perms::owner_all);
}

TEST_F(TempDir, TemporaryFilesAreCreatedExclusivelyAndNeverFollowALink) {
  // The old temporary name was predictable (".<name>.tmp.<pid>") and opened following links: a
  // planted link redirected the output onto any file. Plant links under every name of that kind.
  const fs::path victim = write("victim.txt", "precious");
  for (const std::string& n : std::vector<std::string>{".out.csv.tmp." + std::to_string(::getpid()),
                                                       ".out.csv.tmp", ".out.csv.tmp-XXXXXX"})
    fs::create_symlink(victim, dir_ / n);
  {
    AtomicFile f(dir_ / "out.csv");
    f.write("new contents\n");
    f.commit();
  }
  EXPECT_EQ(slurp(victim), "precious");
  EXPECT_EQ(slurp(dir_ / "out.csv"), "new contents\n");
  EXPECT_FALSE(fs::is_symlink(dir_ / "out.csv"));
  // Destroyed without commit: the temporary is removed, the final name never appears.
  {
    AtomicFile g(dir_ / "never.csv");
    g.write("x");
  }
  EXPECT_FALSE(fs::exists(dir_ / "never.csv"));
  int temporaries = 0;
  for (const auto& e : fs::directory_iterator(dir_))
    if (e.path().filename().string().rfind(".never.csv.tmp", 0) == 0) ++temporaries;
  EXPECT_EQ(temporaries, 0);
}

}  // namespace
}  // namespace quadtune::hardening
