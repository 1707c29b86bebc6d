// The Python module's conversions: quadtune's CSV text (the CLI's own writers' output) into
// columns numpy and pandas take directly, timeseries rows into zero-copy arrays, Python override
// values into the TOML text of --set, and the SIGINT guard of a long call.
#pragma once

#include <atomic>
#include <csignal>
#include <string>
#include <vector>

#include <pybind11/pybind11.h>

namespace quadtune::python {
namespace py = pybind11;

// {column name: values} in header order, from a CSV of the CLI's writers (runs.csv, summary.csv,
// comparison.csv, metrics.csv, history.csv), read by the project's one CSV reader
// (experiments/io/csv.h). A column whose every cell is a decimal integer becomes an int64 array
// (uint64 when a value exceeds int64, as run seeds may); one whose every cell is a number
// ("nan", "inf" included; an empty cell reads as nan) a float64 array; any other a list of str.
// Numbers are the shortest text that reads back exactly (number_text), so every value is the
// CLI's bit for bit.
py::dict columns_of_csv(const std::string& text, const std::string& name);

// `rows` x `columns.size()` values, row-major, moved into one float64 array (owned by numpy,
// no copy); returns {column: a strided view of that array} in column order.
py::dict columns_of_rows(std::vector<double>&& values, const std::vector<std::string>& columns);

// "key=value" overrides (what --set takes) from a dict {key: value} or a list of "key=value"
// strings. A bool becomes true/false, an int its decimal digits, a float its shortest exact text,
// a str a TOML string, a list or tuple a TOML array of these. Raises TypeError for another type.
std::vector<std::string> overrides_of(const py::handle& set, const std::string& argument);
// A list of str (or one str) as a vector; TypeError naming `argument` otherwise.
std::vector<std::string> strings_of(const py::handle& value, const std::string& argument);

// While alive, SIGINT (Ctrl-C) sets flag() instead of raising KeyboardInterrupt, so that the
// long call it guards, running without the GIL, stops at its next check (between flights, steps,
// batches or evaluations: the hooks the commands poll for SIGINT). The previous handler is put
// back when the guard ends; raise_if_stopped() then raises KeyboardInterrupt in Python. Only the
// main thread receives signals: elsewhere the guard installs nothing. Construct with the GIL held.
class StopGuard {
 public:
  StopGuard();
  ~StopGuard();
  StopGuard(const StopGuard&) = delete;
  StopGuard& operator=(const StopGuard&) = delete;
  const std::atomic<bool>* flag() const;
  bool stopped() const;
  // With the GIL held: KeyboardInterrupt when the guard saw SIGINT.
  void raise_if_stopped() const;

 private:
  bool installed_ = false;
  struct sigaction previous_ {};
};

}  // namespace quadtune::python
