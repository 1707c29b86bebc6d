# The long test cases, each with its cost: read by tests/gtest_groups.cmake, which gives each its
# own ctest test (the other cases run a suite per process) with this COST. ctest -j starts the
# tests of highest COST first; without a history (a fresh build folder has no
# Testing/Temporary/CTestCostData.txt) every test costs the same and the longest may start last,
# leaving one core idle at the end. The costs are seconds measured in the Release build, raised
# for the two tests that the sanitizer build slows most (identification 17x, the million-row CSV 11x).
set(quadtune_test_costs
  "TempDir.ReproduceKilledAtAnyMomentLeavesACompleteResult" 34
  "QuickStudy.WritesEveryFileFiguresWithDataTablesWithTheirRowsTheSameBytesForAnyThreadsAndStopsCleanly" 38
  "Identify.StandardErrorsAreHonestOverTwentySeeds" 30
  "TempDir.TuneKilledAtAnyMomentLeavesACompleteResult" 20
  "TempDir.AMillionRowWaypointCsvLoadsEveryRowAlsoAsATrajectory" 16
  "TempDir.VerifyKilledAtAnyMomentLeavesACompleteResult" 15
  "TempDir.SimulateKilledAtAnyMomentLeavesACompleteResult" 10
  "TempDir.SigintAndSigtermStopIdentifyWith130And143KeepingThePreviousResult" 5
)

# The longest suites (run as one process each, tests/gtest_groups.cmake), seconds in Release: a
# cost, so that they too start before the short ones.
set(quadtune_group_costs
  "test_study:StudyRanks" 20
  "test_workflows:Verify" 8
  "test_workflows:VerifyVariants" 5
  "test_hardening:TempDir" 5
  "test_tuning:TempDir" 4
  "test_cli:Progress" 3
  "test_sim:ClosedLoop" 3
  "test_tuning:Identify" 3
)
