// Writing results exactly as docs/outputs.md specifies: full precision (shortest
// round-trip representation, equivalent to %.17g), `nan` for undefined values, atomic writes
// (a file appears complete under its final name or not at all).
#pragma once

#include <cstdio>
#include <filesystem>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "sim/simulator.h"

namespace quadtune {

// Appends number_text(v) (sim/keys.h): the shortest text that reads back as exactly v ("nan",
// "inf", "-inf" for non-finite values).
void append_number(std::string& out, double v);

// A file written under a temporary name in the same directory and renamed into place by commit().
// Destroyed without commit(), it removes the temporary: nothing half-written survives. The
// temporary is created exclusively with an unpredictable name (mkostemp: O_CREAT | O_EXCL, so a
// planted file or link of that name is never opened or followed); errors name the file and the
// system's reason.
class AtomicFile {
 public:
  explicit AtomicFile(const std::filesystem::path& final_path);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  void write(const std::string& s);
  void commit();  // flush, fsync, rename; throws std::runtime_error on an I/O error

 private:
  std::filesystem::path final_, tmp_;
  std::FILE* f_ = nullptr;
};

void write_text_atomic(const std::filesystem::path& path, const std::string& content);

// timeseries.csv's columns (the names of the header, in order), given the controller's extra
// columns, and a row's values in that order: the one declaration of the file's layout, which
// TimeseriesCsvSink writes and the Python module's arrays (experiments/python/) hold.
std::vector<std::string> timeseries_columns(std::span<const std::string> extra_columns);
// Appends row `r`'s values (timeseries_columns(extra).size() of them) to `out`.
void append_timeseries_values(const StepRecord& r, std::span<const double> extra, std::vector<double>& out);

// The timeseries.csv columns of outputs.md, then quadtune's extensions: the commands before
// saturation (T_cmd, tau_*_cmd, phi_ref_cmd, theta_ref_cmd) and the controller's extra columns.
// `every` = N writes rows k with k % N == 0 only (`simulate --timeseries every N`; 1: every row).
// Memory stays flat in the number of steps: the text is written out in blocks of about 1 MiB.
class TimeseriesCsvSink final : public StepSink {
 public:
  explicit TimeseriesCsvSink(const std::filesystem::path& path, long every = 1);
  void begin(std::span<const std::string> extra_columns) override;
  void record(const StepRecord& row, std::span<const double> extra) override;
  void commit();
  long rows_written() const { return written_; }

 private:
  AtomicFile file_;
  std::string buf_;
  std::vector<double> row_;
  long every_ = 1;
  long seen_ = 0, written_ = 0;
};

// metrics.csv: channel,metric,value: the tracking rows (sim/metrics.h), then the requirement rows
// (sim/requirements.h, requirement_rows). A diverged run's values are written as nan (its partial
// metrics would reward flying less); the manifest says why and when it diverged.
std::string metrics_csv(const RunResult& r);
// metrics.csv's rows as values, in the file's order (channel and metric as the file names them).
struct MetricRow {
  std::string_view channel, metric;
  double value = 0.0;
};
std::vector<MetricRow> metric_rows(const RunResult& r);

}  // namespace quadtune
