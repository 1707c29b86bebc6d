# Read by ctest after the discovered tests are defined (TEST_INCLUDE_FILES, tests/CMakeLists.txt).
# ctest -j starts the tests of highest COST first; without a history (a fresh build folder has no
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
list(LENGTH quadtune_test_costs n)
math(EXPR last "${n} - 1")
foreach(i RANGE 0 ${last} 2)
  math(EXPR j "${i} + 1")
  list(GET quadtune_test_costs ${i} name)
  list(GET quadtune_test_costs ${j} cost)
  set_tests_properties("${name}" PROPERTIES COST ${cost})
endforeach()
