// CSV input: the one reader of every CSV the project reads (waypoint files, flight logs for
// identify, the timeseries.csv files the study's figures draw), through the CSV parser the
// project names, libfccp (Ben Strasser's fast-cpp-csv-parser, Debian libfccp-dev): its
// io::LineReader splits the text into numbered lines (it drops a UTF-8 byte-order mark and the CR
// of a CRLF), its io::no_quote_escape<','> and io::trim_chars<' ', '\t'> policies split a line into
// cells and trim them. Numbers are read here with std::from_chars (libfccp's own float parser
// rounds differently from strtod, and its messages call a float cell an "integer").
//
// The format: line 1 is a header naming the columns, then one row per line with as many cells as
// the header; no quoting (the files hold numbers). Columns are found by their header name, in any
// order; columns not asked for are ignored.
// Accepted: a UTF-8 byte-order mark, LF or CRLF line endings, spaces or tabs around a cell, empty
// lines at the end. Rejected, with ConfigError "file:line: column: found X, expected Y" (line 1 is
// the header; no "column: " when the problem is the whole line): an empty file; a column asked for
// that the header lacks or names twice; an empty line before a row; a row with another number of
// cells than the header; a NUL byte; a line longer than libfccp's limit (2^24 - 1 bytes); and,
// through number(), an empty, non-numeric, out-of-range or non-finite cell.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "experiments/io/config_error.h"

namespace quadtune {

// What a message about a numeric cell says was expected, by what is wrong with the cell. The
// defaults are the waypoint reader's words; the flight-log reader keeps its own
// (experiments/io/flight_log.h). Found is "an empty cell" or the cell quoted.
struct CsvNumberWords {
  std::string empty = "a finite decimal number";         // "" (after trimming)
  std::string not_a_number = "a finite decimal number";  // "1.5x", "0x10", "+-1", "\"1\""
  std::string not_finite = "a finite decimal number";    // "nan", "inf", "-inf"
  std::string out_of_range = "a finite decimal number within the double range";  // "1e999"
};

// Why a cell is not a finite decimal number: an optional sign ('+' or '-', one), digits, an
// optional fraction and exponent, nothing else (no hexadecimal, no "nan" or "inf").
enum class CsvNumberProblem { kNone, kEmpty, kNotANumber, kNotFinite, kOutOfRange };
// Parses `cell` (already trimmed); sets v when the result is kNone.
CsvNumberProblem parse_csv_number(std::string_view cell, double& v);

// Reads a CSV row by row (a file of 10^6 rows is never held as cells).
class CsvReader {
 public:
  // `text`: the CSV's bytes, which must outlive the reader; `file`: the name messages show;
  // `columns`: the header names to read (cell(c) is columns[c]); `header_expected`: what a
  // message about the header says was expected ("a header naming t, x, y, z, psi"). Reads the
  // header. Throws ConfigError.
  CsvReader(std::string_view text, std::string file, std::vector<std::string> columns,
            std::string header_expected);
  // The same for a file, read whole by read_csv_file (a regular file within the CSV size limit;
  // `what` names it in the message when it is not one, e.g. "a waypoint CSV"); the reader keeps
  // the text.
  static CsvReader open(const std::filesystem::path& file, const std::string& what,
                        std::vector<std::string> columns, std::string header_expected);
  CsvReader(const CsvReader&) = delete;
  CsvReader& operator=(const CsvReader&) = delete;
  ~CsvReader();

  // Moves to the next row; false after the last one (empty lines at the end are not rows).
  bool next_row();
  // Column c (an index into `columns`) of the current row, trimmed; valid until next_row().
  std::string_view cell(std::size_t c) const;
  // The same as a finite decimal number (parse_csv_number), or ConfigError
  // "file:line: <column>: found <cell>, expected <words>".
  double number(std::size_t c, const CsvNumberWords& words = {}) const;

  // Reads `columns` (cell(c) is columns[c]) instead of those given to the constructor, before the
  // first row; a reader opened with no columns reads the header only, for header(). Throws
  // ConfigError as the constructor does.
  void select(std::vector<std::string> columns, const std::string& header_expected);
  const std::vector<std::string>& header() const;  // the header's cells, trimmed

  const std::string& file() const;
  std::size_t header_cells() const;  // cells of the header (= of every row)
  long line() const;                 // the current row's line (the header is line 1)
  long last_line() const;            // the last line that is not empty (1 before any row)
  // "file:line: " of the current row, for the caller's own checks of a row.
  std::string at() const;

 private:
  struct OwnText {};
  CsvReader(std::string text, std::string file, std::vector<std::string> columns, std::string header_expected,
            OwnText);
  struct Impl;
  std::unique_ptr<Impl> impl_;  // libfccp's reader: csv.h stays out of this header
};

}  // namespace quadtune
