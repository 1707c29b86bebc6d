// The CSV reader (experiments/io/csv.h): the format it accepts, what it refuses and the message
// it refuses with ("file:line: column: found X, expected Y"), numbers read exactly.
#include "experiments/io/csv.h"

#include <functional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/support.h"

namespace quadtune {
namespace {

using test_support::TempDirTest;

// Every row of `text` as the cells of `columns`.
std::vector<std::vector<std::string>> rows(const std::string& text, const std::vector<std::string>& columns) {
  CsvReader in(text, "f.csv", columns, "a header naming a, b");
  std::vector<std::vector<std::string>> out;
  while (in.next_row()) {
    out.emplace_back();
    for (std::size_t c = 0; c < columns.size(); ++c) out.back().emplace_back(in.cell(c));
  }
  return out;
}

// The message of the ConfigError `f` throws ("" when it throws none).
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string error_of_rows(const std::string& text, const std::vector<std::string>& columns = {"a", "b"}) {
  return error_of([&] { rows(text, columns); });
}

using Rows = std::vector<std::vector<std::string>>;

TEST(CsvReader, ReadsNamedColumnsInAnyOrderIgnoringOthers) {
  EXPECT_EQ(rows("b,c,a\n1,2,3\n4,5,6\n", {"a", "b"}), (Rows{{"3", "1"}, {"6", "4"}}));
}

TEST(CsvReader, AcceptsBomCrlfSpacesTabsAndTrailingEmptyLines) {
  EXPECT_EQ(rows("\xEF\xBB\xBF"
                 "a, b\r\n 1 ,\t2\t\r\n3,4\r\n\r\n \n\t\n",
                 {"a", "b"}),
            (Rows{{"1", "2"}, {"3", "4"}}));
  EXPECT_EQ(rows("a,b\n1,2", {"a", "b"}), (Rows{{"1", "2"}}));  // no line break at the end
  EXPECT_EQ(rows("a,b\n", {"a", "b"}), Rows{});                 // a header alone: no rows
}

TEST(CsvReader, LineNumbersCountTheHeaderAsLineOne) {
  CsvReader in(std::string_view("a\n1\n2\n\n"), "f.csv", {"a"}, "a");
  EXPECT_EQ(in.last_line(), 1);
  ASSERT_TRUE(in.next_row());
  EXPECT_EQ(in.line(), 2);
  EXPECT_EQ(in.at(), "f.csv:2: ");
  ASSERT_TRUE(in.next_row());
  EXPECT_EQ(in.line(), 3);
  EXPECT_FALSE(in.next_row());
  EXPECT_EQ(in.last_line(), 3);  // the empty line 4 is not a row
}

TEST(CsvReader, RefusesAHeaderWithoutOrWithTwiceAColumn) {
  EXPECT_EQ(error_of_rows(""), "f.csv:1: found an empty file, expected a header naming a, b");
  EXPECT_EQ(error_of_rows("\xEF\xBB\xBF\r\n \n"),
            "f.csv:1: found an empty file, expected a header naming a, b");
  EXPECT_EQ(error_of_rows("a,c\n1,2\n"),
            "f.csv:1: b: found no such column in the header \"a,c\", expected a header naming a, b");
  EXPECT_EQ(error_of_rows("\n1,2\n"),
            "f.csv:1: a: found no such column in the header \"\", expected a header naming a, b");
  EXPECT_EQ(error_of_rows("a,b,a\n1,2,3\n"),
            "f.csv:1: a: found the column twice (header cells 1 and 3), expected it once");
}

TEST(CsvReader, RefusesRowsWithAnotherNumberOfCellsAndEmptyLinesBeforeARow) {
  EXPECT_EQ(error_of_rows("a,b\n1,2\n1,2,3\n"), "f.csv:3: found 3 cells, expected 2 as in the header");
  EXPECT_EQ(error_of_rows("a,b\n1\n"), "f.csv:2: found 1 cells, expected 2 as in the header");
  EXPECT_EQ(error_of_rows("a,b\n1,2\n\n \n3,4\n"),
            "f.csv:3: found an empty line, expected 2 cells as in the header");
  // A quote is a character like any other: no quoting, so "1,2" is two cells.
  EXPECT_EQ(error_of_rows("a,b\n\"1,2\",3\n"), "f.csv:2: found 3 cells, expected 2 as in the header");
}

TEST(CsvReader, RefusesANulByteNamingItsLine) {
  EXPECT_EQ(error_of_rows(std::string("a,b\n1,2\n3,\0\n", 12)), "f.csv:3: found a NUL byte, expected text");
}

TEST(CsvReader, NumbersNameTheLineTheColumnAndTheCell) {
  auto number_error = [](const std::string& cell, const CsvNumberWords& words = {}) {
    return error_of([&] {
      const std::string text = "a,b\n1,2\n1," + cell + "\n";
      CsvReader in(text, "f.csv", {"a", "b"}, "a, b");
      while (in.next_row()) in.number(1, words);
    });
  };
  EXPECT_EQ(number_error(""), "f.csv:3: b: found an empty cell, expected a finite decimal number");
  EXPECT_EQ(number_error(" \t"), "f.csv:3: b: found an empty cell, expected a finite decimal number");
  EXPECT_EQ(number_error("1.5x"), "f.csv:3: b: found \"1.5x\", expected a finite decimal number");
  EXPECT_EQ(number_error("nan"), "f.csv:3: b: found \"nan\", expected a finite decimal number");
  EXPECT_EQ(number_error("1e999"),
            "f.csv:3: b: found \"1e999\", expected a finite decimal number within the double range");
  const CsvNumberWords words{"E", "N", "F", "R"};
  EXPECT_EQ(number_error("", words), "f.csv:3: b: found an empty cell, expected E");
  EXPECT_EQ(number_error("0x10", words), "f.csv:3: b: found \"0x10\", expected N");
  EXPECT_EQ(number_error("-inf", words), "f.csv:3: b: found \"-inf\", expected F");
  EXPECT_EQ(number_error("-1e999", words), "f.csv:3: b: found \"-1e999\", expected R");
}

TEST(CsvNumber, AcceptsFiniteDecimalsExactly) {
  struct Case {
    const char* cell;
    double value;
  };
  for (const Case& c :
       {Case{"0.1", 0.1}, Case{"+1.5e0", 1.5}, Case{"-2", -2.0}, Case{".5", 0.5}, Case{"-.5", -0.5},
        Case{"1E3", 1000.0}, Case{"1.7976931348623157e308", 1.7976931348623157e308},
        Case{"0.30000000000000004", 0.30000000000000004}}) {
    double v = 0.0;
    EXPECT_EQ(parse_csv_number(c.cell, v), CsvNumberProblem::kNone) << c.cell;
    EXPECT_EQ(v, c.value) << c.cell;  // the double from_chars rounds to, bit for bit
  }
}

TEST(CsvNumber, ClassifiesWhatIsNotAFiniteDecimal) {
  struct Case {
    const char* cell;
    CsvNumberProblem problem;
  };
  using P = CsvNumberProblem;
  for (const Case& c :
       {Case{"", P::kEmpty}, Case{"+-1", P::kNotANumber}, Case{"-", P::kNotANumber},
        Case{"+", P::kNotANumber}, Case{".", P::kNotANumber}, Case{"0x10", P::kNotANumber},
        Case{"1.5x", P::kNotANumber}, Case{"\"1\"", P::kNotANumber}, Case{"1 2", P::kNotANumber},
        Case{"nan", P::kNotFinite}, Case{"inf", P::kNotFinite}, Case{"-inf", P::kNotFinite},
        Case{"+infinity", P::kNotFinite}, Case{"1e999", P::kOutOfRange}, Case{"-1e999", P::kOutOfRange}}) {
    double v = 42.0;
    EXPECT_EQ(parse_csv_number(c.cell, v), c.problem) << c.cell;
    EXPECT_EQ(v, 42.0) << c.cell;  // v untouched
  }
}

using CsvFile = TempDirTest;

TEST_F(CsvFile, ReadsAFileAndRefusesWhatIsNotARegularFile) {
  CsvReader in = CsvReader::open(write("w.csv", "a,b\n1,2\n"), "a test CSV", {"b"}, "a header naming b");
  ASSERT_TRUE(in.next_row());
  EXPECT_EQ(in.number(0), 2.0);
  EXPECT_EQ(in.file(), (dir_ / "w.csv").string());
  const std::string msg = error_of([&] { CsvReader::open(dir_, "a test CSV", {"b"}, "b"); });
  EXPECT_EQ(msg,
            dir_.string() + ": found a directory, expected a test CSV (a regular file of at most 256 MiB)");
}

}  // namespace
}  // namespace quadtune
