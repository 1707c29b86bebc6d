// libFuzzer targets for the readers of user files (issue 10). Each target is a plain function,
// callable without libFuzzer: the fuzz build (tests/fuzz/CMakeLists.txt, scripts/fuzz.sh) wraps
// it in LLVMFuzzerTestOneInput, and the normal test suite (tests/test_fuzz_replay.cpp) replays
// every file of tests/fuzz/corpus/<target>/ through it, so an input that once crashed stays a
// regression test.
//
// A target returns 0 for every input. A user error (ConfigError) is the expected outcome of most
// inputs; anything else -- another exception, a broken invariant of what was read (FuzzFailure),
// a sanitizer report, a hang -- is a finding.
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <string_view>

namespace quadtune::fuzz {

// A broken invariant of a successful read (e.g. a waypoint list that does not increase).
struct FuzzFailure : std::logic_error {
  using std::logic_error::logic_error;
};

// The experiment loader with its overlays. The input is split at lines "#%%" into up to five
// parts, written to a private folder as main.toml, base.toml, params.toml, set.txt and w.csv:
// main.toml is loaded with params.toml as --params (when present) and each line of set.txt as a
// --set; main.toml may `extends = "base.toml"` and name `file = "w.csv"`. The folder also holds a
// directory "adir" and a FIFO "fifo" for the inputs to name. A scenario that loads is checked
// (valid, same hash when loaded again) and flown for three control steps.
int quadtune_fuzz_experiment(const std::uint8_t* data, std::size_t size);

// read_waypoints_csv on the input as a file; what it returns is checked (>= 2 points, finite,
// strictly increasing t) and sampled as a trajectory.
int quadtune_fuzz_waypoints(const std::uint8_t* data, std::size_t size);

// fel_weights_from_json on the input parsed as JSON (the "weights" member when there is one, as
// `simulate --init-weights` does); weights that load are checked and drive a FEL controller once.
int quadtune_fuzz_weights(const std::uint8_t* data, std::size_t size);

// read_flight_log_csv (experiments/flight_log.h) on the input as a file, with the true or the
// measured columns by the first byte; what it returns is checked.
int quadtune_fuzz_flight_log(const std::uint8_t* data, std::size_t size);

// A private folder of this process for the targets' files (created once, removed at exit).
const std::filesystem::path& scratch_dir();
// Writes `content` to `path` (replacing it).
void write_file(const std::filesystem::path& path, std::string_view content);

}  // namespace quadtune::fuzz
