#include "experiments/io/csv.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <optional>

// One thread: the reader fills its buffer on the caller's thread (no std::thread per file).
#define CSV_IO_NO_THREAD
#include <libfccp/csv.h>

#include "experiments/io/config.h"
#include "experiments/io/toml_section.h"

namespace quadtune {
namespace {

using Trim = io::trim_chars<' ', '\t'>;
using Separator = io::no_quote_escape<','>;

bool starts_number(char c) { return std::isdigit(static_cast<unsigned char>(c)) || c == '.'; }

bool blank(const char* line) { return line[std::strspn(line, " \t")] == '\0'; }

// Splits a line (libfccp's buffer, which it may write into) at the separator, trimming each cell.
void split(char* line, std::vector<std::string_view>& cells) {
  cells.clear();
  for (char* col = line;;) {
    char* end = col + (Separator::find_next_column_end(col) - col);
    const bool last = *end == '\0';
    char* b = col;
    char* e = end;
    Trim::trim(b, e);
    cells.emplace_back(b, static_cast<std::size_t>(e - b));
    if (last) return;
    col = end + 1;
  }
}

}  // namespace

CsvNumberProblem parse_csv_number(std::string_view cell, double& v) {
  if (cell.empty()) return CsvNumberProblem::kEmpty;
  std::string_view digits = cell;
  const bool plus = digits.front() == '+';
  if (plus) digits.remove_prefix(1);  // from_chars takes no '+'
  double x = 0.0;
  const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), x, std::chars_format::general);
  const bool whole = r.ec == std::errc() && r.ptr == digits.data() + digits.size();
  if (whole && !std::isfinite(x)) return CsvNumberProblem::kNotFinite;  // "nan", "inf", "-inf"
  const bool decimal =
      !digits.empty() && (starts_number(digits.front()) ||
                          (!plus && digits.front() == '-' && digits.size() > 1 && starts_number(digits[1])));
  if (!decimal) return CsvNumberProblem::kNotANumber;
  if (r.ec == std::errc::result_out_of_range) return CsvNumberProblem::kOutOfRange;
  if (!whole) return CsvNumberProblem::kNotANumber;
  v = x;
  return CsvNumberProblem::kNone;
}

struct CsvReader::Impl {
  std::string owned;  // the text when the reader read the file itself
  std::string file;
  std::vector<std::string> columns;
  std::optional<io::LineReader> lines;
  std::vector<std::string_view> cells;  // of the current line
  std::vector<std::size_t> at;          // header cell of each column asked for
  std::vector<std::string_view> row;    // the current row's cells of the columns asked for
  std::size_t header_cells = 0;
  std::vector<std::string> header;  // the header's cells
  std::string header_line;          // as messages show it
  long line = 1, last_line = 1;

  std::string where(long l) const { return file + ":" + std::to_string(l) + ": "; }

  // The next line, or nullptr at the end; libfccp's errors become ConfigError.
  char* next_line() {
    try {
      return lines->next_line();
    } catch (const io::error::line_length_limit_exceeded&) {
      throw ConfigError(where(static_cast<long>(lines->get_file_line())) +
                        "found a line longer than 2^24 - 1 bytes, expected a CSV row (libfccp's limit)");
    }
  }

  void start(std::string_view text, std::string header_expected) {
    // A NUL would end a line early inside libfccp: refused, naming its line.
    if (const void* nul = std::memchr(text.data(), '\0', text.size())) {
      const auto n = static_cast<std::size_t>(static_cast<const char*>(nul) - text.data());
      throw ConfigError(where(1 + std::count(text.begin(), text.begin() + static_cast<long>(n), '\n')) +
                        "found a NUL byte, expected text");
    }
    lines.emplace(file, text.data(), text.data() + text.size());
    char* header = next_line();
    // An empty file: nothing but blank lines. A blank header followed by rows lacks the columns.
    bool empty = header == nullptr;
    const std::string header_line = header ? header : "";  // as the message shows it
    std::string header_text = header_line;                 // split() writes into it
    if (header && blank(header)) {
      empty = true;
      while (char* l = next_line())
        if (!blank(l)) empty = false;
    }
    if (empty) throw ConfigError(where(1) + "found an empty file, expected " + header_expected);
    split(header_text.data(), cells);
    header_cells = cells.size();
    this->header.assign(cells.begin(), cells.end());
    this->header_line = header_line;
    find_columns(header_expected);
  }

  // Each column asked for in the header, once.
  void find_columns(const std::string& header_expected) {
    at.assign(columns.size(), header_cells);
    for (std::size_t c = 0; c < columns.size(); ++c) {
      for (std::size_t i = 0; i < header_cells; ++i) {
        if (header[i] != columns[c]) continue;
        if (at[c] != header_cells)
          throw ConfigError(where(1) + columns[c] + ": found the column twice (header cells " +
                            std::to_string(at[c] + 1) + " and " + std::to_string(i + 1) +
                            "), expected it once");
        at[c] = i;
      }
      if (at[c] == header_cells)
        throw ConfigError(where(1) + columns[c] + ": found no such column in the header " +
                          toml_section::shown(header_line) + ", expected " + header_expected);
    }
    row.resize(columns.size());
  }
};

CsvReader::CsvReader(std::string_view text, std::string file, std::vector<std::string> columns,
                     std::string header_expected)
    : impl_(std::make_unique<Impl>()) {
  impl_->file = std::move(file);
  impl_->columns = std::move(columns);
  impl_->start(text, std::move(header_expected));
}

CsvReader::CsvReader(std::string text, std::string file, std::vector<std::string> columns,
                     std::string header_expected, OwnText)
    : impl_(std::make_unique<Impl>()) {
  impl_->owned = std::move(text);
  impl_->file = std::move(file);
  impl_->columns = std::move(columns);
  impl_->start(impl_->owned, std::move(header_expected));
}

CsvReader CsvReader::open(const std::filesystem::path& file, const std::string& what,
                          std::vector<std::string> columns, std::string header_expected) {
  return CsvReader(read_csv_file(file, what), file.string(), std::move(columns), std::move(header_expected),
                   OwnText{});
}

CsvReader::~CsvReader() = default;

bool CsvReader::next_row() {
  Impl& m = *impl_;
  long first_blank = 0;  // an empty line is an error only when a row follows it
  for (;;) {
    char* l = m.next_line();
    if (!l) return false;
    const long n = static_cast<long>(m.lines->get_file_line());
    if (blank(l)) {
      if (!first_blank) first_blank = n;
      continue;
    }
    if (first_blank)
      throw ConfigError(m.where(first_blank) + "found an empty line, expected " +
                        std::to_string(m.header_cells) + " cells as in the header");
    split(l, m.cells);
    if (m.cells.size() != m.header_cells)
      throw ConfigError(m.where(n) + "found " + std::to_string(m.cells.size()) + " cells, expected " +
                        std::to_string(m.header_cells) + " as in the header");
    for (std::size_t c = 0; c < m.at.size(); ++c) m.row[c] = m.cells[m.at[c]];
    m.line = m.last_line = n;
    return true;
  }
}

std::string_view CsvReader::cell(std::size_t c) const { return impl_->row.at(c); }

double CsvReader::number(std::size_t c, const CsvNumberWords& words) const {
  const std::string_view s = cell(c);
  double v = 0.0;
  const CsvNumberProblem p = parse_csv_number(s, v);
  if (p == CsvNumberProblem::kNone) return v;
  const std::string& expected = p == CsvNumberProblem::kEmpty        ? words.empty
                                : p == CsvNumberProblem::kNotFinite  ? words.not_finite
                                : p == CsvNumberProblem::kOutOfRange ? words.out_of_range
                                                                     : words.not_a_number;
  throw ConfigError(at() + impl_->columns[c] + ": found " +
                    (s.empty() ? std::string("an empty cell") : toml_section::shown(s)) + ", expected " +
                    expected);
}

void CsvReader::select(std::vector<std::string> columns, const std::string& header_expected) {
  impl_->columns = std::move(columns);
  impl_->find_columns(header_expected);
}
const std::vector<std::string>& CsvReader::header() const { return impl_->header; }
const std::string& CsvReader::file() const { return impl_->file; }
std::size_t CsvReader::header_cells() const { return impl_->header_cells; }
long CsvReader::line() const { return impl_->line; }
long CsvReader::last_line() const { return impl_->last_line; }
std::string CsvReader::at() const { return impl_->where(impl_->line); }

}  // namespace quadtune
