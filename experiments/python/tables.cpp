#include "experiments/python/tables.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <string_view>

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "experiments/io/csv.h"
#include "sim/keys.h"

namespace quadtune::python {
namespace {

// The module's one piece of process state: written by its SIGINT handler, read by the long call.
std::atomic<bool> g_stop{false};
extern "C" void on_sigint(int) { g_stop.store(true); }

bool is_integer_text(std::string_view c) {
  if (!c.empty() && c.front() == '-') c.remove_prefix(1);
  if (c.empty()) return false;
  for (char ch : c)
    if (ch < '0' || ch > '9') return false;
  return true;
}

// A column's cells as the type every one of them fits (see columns_of_csv).
py::object column_object(const std::vector<std::string>& cells) {
  bool integers = true, numbers = true, unsigned_needed = false;
  for (const std::string& c : cells) {
    if (integers && !is_integer_text(c)) integers = false;
    if (integers) {
      std::int64_t v = 0;
      if (std::from_chars(c.data(), c.data() + c.size(), v).ec != std::errc()) {
        std::uint64_t u = 0;
        if (c.front() != '-' && std::from_chars(c.data(), c.data() + c.size(), u).ec == std::errc())
          unsigned_needed = true;
        else
          integers = false;
      }
    }
    if (!integers && numbers && !c.empty()) {
      double v = 0.0;
      const auto r = std::from_chars(c.data(), c.data() + c.size(), v);
      if (r.ec != std::errc() || r.ptr != c.data() + c.size()) numbers = false;
    }
    if (!numbers) break;
  }
  const auto n = static_cast<py::ssize_t>(cells.size());
  if (integers && !cells.empty()) {
    if (unsigned_needed) {
      py::array_t<std::uint64_t> a(n);
      auto* p = a.mutable_data();
      for (py::ssize_t i = 0; i < n; ++i) std::from_chars(cells[i].data(), cells[i].data() + cells[i].size(), p[i]);
      return a;
    }
    py::array_t<std::int64_t> a(n);
    auto* p = a.mutable_data();
    for (py::ssize_t i = 0; i < n; ++i) std::from_chars(cells[i].data(), cells[i].data() + cells[i].size(), p[i]);
    return a;
  }
  if (numbers) {
    py::array_t<double> a(n);
    auto* p = a.mutable_data();
    for (py::ssize_t i = 0; i < n; ++i) {
      const std::string& c = cells[i];
      p[i] = std::numeric_limits<double>::quiet_NaN();
      if (!c.empty()) std::from_chars(c.data(), c.data() + c.size(), p[i]);
    }
    return a;
  }
  py::list l(n);
  for (py::ssize_t i = 0; i < n; ++i) l[i] = py::str(cells[i]);
  return l;
}

// A TOML value's text for one Python value.
std::string toml_text(const py::handle& v, const std::string& where) {
  if (py::isinstance<py::bool_>(v)) return v.cast<bool>() ? "true" : "false";
  if (py::isinstance<py::int_>(v)) return py::str(v).cast<std::string>();
  if (py::isinstance<py::float_>(v)) {  // a TOML float, never an integer: 3.0 is "3.0", not "3"
    std::string t = number_text(v.cast<double>());
    if (t.find_first_of(".eina") == std::string::npos) t += ".0";
    return t;
  }
  if (py::isinstance<py::str>(v)) {
    std::string out = "\"";
    for (char c : v.cast<std::string>()) {
      if (c == '"' || c == '\\') out += '\\';
      out += c;
    }
    return out + "\"";
  }
  if (py::isinstance<py::list>(v) || py::isinstance<py::tuple>(v)) {
    std::string out = "[";
    for (const py::handle& e : v) out += (out.size() > 1 ? ", " : "") + toml_text(e, where);
    return out + "]";
  }
  throw py::type_error(where + ": found a " + py::str(v.get_type().attr("__name__")).cast<std::string>() +
                       ", expected a bool, int, float, str or a list of them");
}

}  // namespace

py::dict columns_of_csv(const std::string& text, const std::string& name) {
  const std::string_view header = std::string_view(text).substr(0, text.find('\n'));
  std::vector<std::string> names;
  for (std::string_view h : split_text(header, ',')) names.emplace_back(h);
  CsvReader reader(text, name, names, "the header " + name + " is written with");
  std::vector<std::vector<std::string>> cells(names.size());
  while (reader.next_row())
    for (std::size_t c = 0; c < names.size(); ++c) cells[c].emplace_back(reader.cell(c));
  py::dict out;
  for (std::size_t c = 0; c < names.size(); ++c) out[py::str(names[c])] = column_object(cells[c]);
  return out;
}

py::dict columns_of_rows(std::vector<double>&& values, const std::vector<std::string>& columns) {
  const auto ncol = static_cast<py::ssize_t>(columns.size());
  const py::ssize_t rows = ncol == 0 ? 0 : static_cast<py::ssize_t>(values.size()) / ncol;
  auto* owned = new std::vector<double>(std::move(values));
  py::capsule free_it(owned, [](void* p) { delete static_cast<std::vector<double>*>(p); });
  const auto row_stride = static_cast<py::ssize_t>(sizeof(double)) * ncol;
  py::array_t<double> all({rows, ncol}, {row_stride, static_cast<py::ssize_t>(sizeof(double))}, owned->data(),
                          free_it);
  py::dict out;
  for (py::ssize_t j = 0; j < ncol; ++j)
    out[py::str(columns[static_cast<std::size_t>(j)])] =
        py::array_t<double>({rows}, {row_stride}, owned->data() + j, all);
  return out;
}

std::vector<std::string> overrides_of(const py::handle& set, const std::string& argument) {
  if (set.is_none()) return {};
  if (!py::isinstance<py::dict>(set)) return strings_of(set, argument);
  std::vector<std::string> out;
  for (const auto& [k, v] : set.cast<py::dict>()) {
    if (!py::isinstance<py::str>(k)) throw py::type_error(argument + ": keys must be str (\"plant.mass\")");
    const std::string key = k.cast<std::string>();
    out.push_back(key + "=" + toml_text(v, argument + "[\"" + key + "\"]"));
  }
  return out;
}

std::vector<std::string> strings_of(const py::handle& value, const std::string& argument) {
  if (value.is_none()) return {};
  if (py::isinstance<py::str>(value)) return {value.cast<std::string>()};
  std::vector<std::string> out;
  if (!py::isinstance<py::list>(value) && !py::isinstance<py::tuple>(value))
    throw py::type_error(argument + ": expected a str or a list of str");
  for (const py::handle& e : value) {
    if (!py::isinstance<py::str>(e)) throw py::type_error(argument + ": expected a str or a list of str");
    out.push_back(e.cast<std::string>());
  }
  return out;
}

StopGuard::StopGuard() {
  g_stop.store(false);
  const py::module_ threading = py::module_::import("threading");
  if (!threading.attr("current_thread")().is(threading.attr("main_thread")())) return;
  struct sigaction sa {};
  sa.sa_handler = on_sigint;
  sigemptyset(&sa.sa_mask);
  installed_ = sigaction(SIGINT, &sa, &previous_) == 0;
}

StopGuard::~StopGuard() {
  if (installed_) sigaction(SIGINT, &previous_, nullptr);
}

const std::atomic<bool>* StopGuard::flag() const { return &g_stop; }
bool StopGuard::stopped() const { return g_stop.load(); }

void StopGuard::raise_if_stopped() const {
  if (!stopped()) return;
  PyErr_SetNone(PyExc_KeyboardInterrupt);
  throw py::error_already_set();
}

}  // namespace quadtune::python
