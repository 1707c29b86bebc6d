// A campaign's records on disk (experiments/workflows/verify_run.h, run_campaign with a
// checkpoint): the batch loop keeps them in the checkpoint's records.bin only, and every file
// written from them through a RecordPass (runs.csv, summary.csv, comparison.csv, records.bin,
// metrics.png's data) is byte-identical to the one written from the records held in memory (the
// loop without a checkpoint, as the Python module runs it), for a campaign that crosses several
// batches, for 1 and 2 threads, with sequential stopping, and for a checkpoint that was
// reopened (a resume) and then continued.
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "experiments/workflows/verify_run.h"
#include "tests/support.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using test_support::slurp;

class VerifyRecordsOnDisk : public test_support::TempDirTest {
 protected:
  // conical.toml, 1-s flights, three variants, 11 runs in batches of 3 (the last one short).
  VerifySetup setup(const std::string& out, std::vector<std::string> extra_flags = {}) const {
    write("exp.toml",
          "extends = \"" + test_support::kConical +
              "\"\n[experiment]\nname = \"vdisk\"\nduration = 1.0\n[weight_change]\nfactor = 1.3\n"
              "time = 0.5\n[verify]\ncontrollers = [\"pid\", \"fuzzy_pid\", \"fel\"]\nruns = 11\n"
              "batch = 3\nmass = \"uniform\"\nmass_lo = 0.85\nmass_hi = 1.15\n"
              "bootstrap_resamples = 200\n");
    VerifyRequest r;
    r.experiment = dir_ / "exp.toml";
    r.out = dir_ / out;
    r.draws = std::move(extra_flags);
    return make_verify_setup(r);
  }

  // Every file a RecordPass feeds, as text: runs.csv, summary.csv, comparison.csv, records.bin.
  std::vector<std::string> files_of(const VerifySetup& s, const RecordPass& records, long runs, int threads,
                                    const std::string& name) const {
    std::string runs_text;
    runs_csv(s, records, runs, [&runs_text](const std::string& t) { runs_text += t; });
    const fs::path bin = dir_ / (name + ".records.bin");
    write_records_bin(bin, s, records, runs);
    return {runs_text, summary_csv(s, summarize(s.settings, records, runs, threads)),
            comparison_csv(s, compare_controllers(s.settings, records, runs, threads)), slurp(bin)};
  }

  void expect_same(const std::vector<std::string>& a, const std::vector<std::string>& b,
                   const std::string& what) const {
    const char* names[] = {"runs.csv", "summary.csv", "comparison.csv", "records.bin"};
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_FALSE(a[i].empty()) << names[i];
      EXPECT_TRUE(a[i] == b[i]) << names[i] << " differs: " << what;
    }
  }
};

TEST_F(VerifyRecordsOnDisk, EveryFileIsTheBytesOfTheRecordsInMemory) {
  const VerifySetup s = setup("a", {"plant.Ix=uniform:0.0020:0.0026"});
  CampaignComm one;
  CampaignHooks hooks;
  hooks.threads = 2;
  const CampaignOutcome memory = run_campaign(s, {}, nullptr, one, hooks);
  ASSERT_EQ(memory.runs, 11);
  ASSERT_EQ(memory.records.size(), 33u);
  EXPECT_TRUE(memory.records_file.empty());
  const auto expected = files_of(s, outcome_records(s, memory), memory.runs, 2, "memory");

  for (int threads : {1, 2}) {
    Checkpoint ckpt = Checkpoint::create(s.out, s.identity, s.identity_sha256, resolved_configs(s));
    hooks.threads = threads;
    const CampaignOutcome disk = run_campaign(s, {}, &ckpt, one, hooks);
    EXPECT_EQ(disk.runs, 11);
    EXPECT_TRUE(disk.records.empty()) << "with a checkpoint the records stay on disk";
    EXPECT_EQ(disk.records_file, ckpt.records_file());
    EXPECT_EQ(disk.prior_diverged, memory.prior_diverged);
    expect_same(expected, files_of(s, outcome_records(s, disk), disk.runs, threads, "disk"),
                std::to_string(threads) + " threads");
    // A pass asking for more runs than the file holds is refused, not read short.
    EXPECT_THROW(records_in_file(disk.records_file, 3, 1, 12)([](std::span<const RunRecord>) {}),
                 std::runtime_error);
    ckpt.remove();
  }
}

TEST_F(VerifyRecordsOnDisk, AReopenedCheckpointContinuesToTheSameBytes) {
  VerifySetup s = setup("b");
  CampaignComm one;
  CampaignHooks hooks;
  hooks.threads = 2;
  const CampaignOutcome memory = run_campaign(s, {}, nullptr, one, hooks);
  const auto expected = files_of(s, outcome_records(s, memory), memory.runs, 2, "memory");

  // Five runs flown in batches of 2, then the checkpoint reopened as --resume does (tallied, not
  // read into memory) and continued to the 11 runs in batches of 3: records.bin is still written in
  // blocks of 3 runs.
  VerifySetup first = s;
  first.settings.runs = 5;
  first.settings.batch = 2;
  {
    Checkpoint ckpt = Checkpoint::create(s.out, s.identity, s.identity_sha256, resolved_configs(s));
    ASSERT_EQ(run_campaign(first, {}, &ckpt, one, hooks).runs, 5);
  }
  std::optional<Checkpoint> ckpt =
      Checkpoint::open(s.out, s.identity, s.identity_sha256, resolved_configs(s), 3, 0, nullptr);
  ASSERT_TRUE(ckpt);
  EXPECT_EQ(ckpt->opened().runs, 5);
  EXPECT_THROW(run_campaign(s, memory.records, &*ckpt, one, hooks), std::invalid_argument)
      << "with a checkpoint, the records are the checkpoint's";
  const CampaignOutcome disk = run_campaign(s, {}, &*ckpt, one, hooks);
  EXPECT_EQ(disk.resumed_runs, 5);
  EXPECT_EQ(disk.runs, 11);
  expect_same(expected, files_of(s, outcome_records(s, disk), disk.runs, 2, "disk"), "resumed");
  ckpt->remove();
}

TEST_F(VerifyRecordsOnDisk, SequentialStoppingDecidesAsInMemory) {
  VerifySetup s = setup("c");
  s.settings.runs = 4;
  s.settings.until_halfwidth = 0.02;
  s.settings.max_runs = 10;
  CampaignComm one;
  CampaignHooks hooks;
  hooks.threads = 2;
  const CampaignOutcome memory = run_campaign(s, {}, nullptr, one, hooks);
  EXPECT_GT(memory.runs, 4) << "the criterion was tested after a batch beyond the runs asked for";
  Checkpoint ckpt = Checkpoint::create(s.out, s.identity, s.identity_sha256, resolved_configs(s));
  const CampaignOutcome disk = run_campaign(s, {}, &ckpt, one, hooks);
  EXPECT_EQ(disk.runs, memory.runs);
  EXPECT_EQ(disk.stop_reason, memory.stop_reason);
  ASSERT_TRUE(disk.last_check && memory.last_check);
  EXPECT_EQ(disk.last_check->worst, memory.last_check->worst);
  EXPECT_EQ(disk.last_check->worst_ratio, memory.last_check->worst_ratio);
  expect_same(files_of(s, outcome_records(s, memory), memory.runs, 2, "memory"),
              files_of(s, outcome_records(s, disk), disk.runs, 2, "disk"), "until_halfwidth");
  ckpt.remove();
}

}  // namespace
}  // namespace quadtune
