// Input files: every file the formats read (experiment files, override files, waypoint CSVs, flight
// logs, FEL weights) is read whole by one function that first checks what the path names, and
// hashed by its bytes.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "experiments/io/config_error.h"

namespace quadtune {

// Limits on what is read (README, "Limits"). An experiment file and everything it extends, an
// override file and a weights file: 64 MiB each. A CSV (waypoints, a flight log): 256 MiB (10^6
// rows are ~30 MB).
inline constexpr std::uintmax_t kMaxTextFileBytes = std::uintmax_t{64} << 20;
inline constexpr std::uintmax_t kMaxCsvFileBytes = std::uintmax_t{256} << 20;

// The whole file as bytes: a regular file (a link to one is followed) of at most 64 MiB; throws
// ConfigError "<path>: found <what it is>, expected <what>" otherwise, or when it cannot be read.
std::string read_text_file(const std::filesystem::path& path, const std::string& what);
// The same for a CSV input (waypoints, a flight log): a regular file of at most 256 MiB.
std::string read_csv_file(const std::filesystem::path& path, const std::string& what);
// The same for a path named by a key (`value` as written at `at`, "file:line"), at most
// `max_bytes`: ConfigError "<at>: <key>: found "<value>" (<path>: X), expected Y".
std::string read_input_for_key(const std::filesystem::path& path, const std::string& what,
                               std::uintmax_t max_bytes, const std::string& at, const std::string& key,
                               const std::string& value);

// SHA-256 of `data` as 64 lowercase hex digits.
std::string sha256_hex(const std::string& data);

}  // namespace quadtune
