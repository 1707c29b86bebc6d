// Hashes: config_sha256 hashes contents, not the spelling of the paths that reach them.
#include "tests/hardening/hardening.h"

namespace quadtune::hardening {
namespace {

TEST_F(TempDir, ConfigHashDoesNotDependOnHowTheWaypointPathIsSpelled) {
  write("w.csv", "t,x,y,z,psi\n0,0,0,2,0\n5,1,0,2,0\n10,1,1,2,0\n");
  fs::create_directories(dir_ / "sub");
  const fs::path exp = write(
      "sub/e.toml",
      "extends = \"" + kConical.string() +
          "\"\n[experiment]\nname = \"wp\"\n[trajectory]\ntype = \"waypoints\"\n[trajectory.waypoints]\n"
          "file = \"../w.csv\"\n");
  std::set<std::string> hashes;
  for (const std::string& spelling :
       std::vector<std::string>{"../w.csv", "./../w.csv", "../sub/../w.csv", (dir_ / "w.csv").string(),
                                (dir_ / "." / "w.csv").string()}) {
    const Experiment ex = load_checked_experiment(exp, {"trajectory.waypoints.file=\"" + spelling + "\""});
    EXPECT_EQ(ex.resolved["trajectory"]["waypoints"]["file"], spelling);  // recorded as written
    hashes.insert(ex.config_sha256);
  }
  hashes.insert(load_checked_experiment(exp).config_sha256);
  EXPECT_EQ(hashes.size(), 1u);
  // The same file reached from another directory (a copy elsewhere): the same hash again.
  write("other/w.csv", slurp(dir_ / "w.csv"));
  const fs::path exp2 = write("other/e.toml", slurp(exp));
  EXPECT_EQ(load_checked_experiment(exp2, {"trajectory.waypoints.file=\"w.csv\""}).config_sha256,
            *hashes.begin());
  // Other contents: another hash.
  write("w.csv", "t,x,y,z,psi\n0,0,0,2,0\n5,1,0,2,0\n10,1,2,2,0\n");
  EXPECT_NE(load_checked_experiment(exp).config_sha256, *hashes.begin());
}

}  // namespace
}  // namespace quadtune::hardening
