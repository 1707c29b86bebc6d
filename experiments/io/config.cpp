#include "experiments/io/config.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <functional>
#include <iomanip>
#include <set>
#include <span>
#include <regex>
#include <sstream>

#include <fcntl.h>
#include <openssl/evp.h>
#include <sys/stat.h>
#include <toml++/toml.h>
#include <unistd.h>

#include "experiments/io/toml_guard.h"
#include "experiments/io/toml_section.h"
#include "sim/keys.h"

namespace quadtune {
namespace {

namespace fs = std::filesystem;
using namespace toml_section;  // Section, Rule, describe, where, shown
constexpr double kInf = std::numeric_limits<double>::infinity();

// Limits on what is read (README, "Limits"). An experiment file and everything it extends, an
// override file and a weights file: 64 MiB each. A waypoint CSV: 256 MiB (10^6 rows are ~30 MB).
constexpr std::uintmax_t kMaxTextFileBytes = std::uintmax_t{64} << 20;
constexpr std::uintmax_t kMaxCsvFileBytes = std::uintmax_t{256} << 20;
// An experiment file may extend a chain of at most this many further files.
constexpr int kMaxExtends = 8;
// The loader samples the reference at this many points of [0, (N + 2) h] (plus the ends).
constexpr long kReferenceSamples = 4096;

// The shortest text that reads back as v ("nan", "inf", "-inf" for non-finite values).
std::string fmt(double v) { return number_text(v); }


bool from_set(const std::string& origin) { return origin.rfind("--set", 0) == 0; }


std::string mib(std::uintmax_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }

// What a path that is not a regular file is.
std::string file_kind(mode_t m) {
  if (S_ISDIR(m)) return "a directory";
  if (S_ISFIFO(m)) return "a FIFO";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISSOCK(m)) return "a socket";
  return "a special file";
}

// Why an input file could not be read: "found <found>, expected <expected>".
struct FileProblem {
  std::string found, expected;
};

// Reads a whole input file. The path must name a regular file (after symbolic links) of at most
// `max_bytes`: it is examined with stat() before it is opened, opened with O_NONBLOCK (a FIFO or a
// device swapped in after the stat cannot block the open), and checked again with fstat() on the
// descriptor (same file, still regular) before a byte is read. A directory never reads as empty.
std::string read_input(const fs::path& p, const std::string& what, std::uintmax_t max_bytes, FileProblem* problem) {
  const std::string expected = what + " (a regular file of at most " + mib(max_bytes) + ")";
  auto fail = [&](std::string found) {
    *problem = {std::move(found), expected};
    return std::string();
  };
  auto sys = [](int e) { return std::string(std::strerror(e)); };
  if (p.empty()) return fail("an empty path");
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) {
    const int e = errno;
    if (e == ENOENT) return fail("no such file");
    if (e == ENOTDIR) return fail("no such file (a part of the path is not a directory)");
    return fail("a path that cannot be examined (" + sys(e) + ")");
  }
  if (!S_ISREG(st.st_mode)) return fail(file_kind(st.st_mode));
  if (static_cast<std::uintmax_t>(st.st_size) > max_bytes) return fail("a file of " + std::to_string(st.st_size) + " bytes");
  const int fd = ::open(p.c_str(), O_RDONLY | O_NONBLOCK | O_NOCTTY | O_CLOEXEC);
  if (fd < 0) return fail("a file that cannot be opened (" + sys(errno) + ")");
  struct stat st2 {};
  if (::fstat(fd, &st2) != 0 || !S_ISREG(st2.st_mode) || st2.st_dev != st.st_dev || st2.st_ino != st.st_ino) {
    ::close(fd);
    return fail(S_ISREG(st2.st_mode) ? std::string("a file replaced while it was opened") : file_kind(st2.st_mode));
  }
  std::string out;
  out.reserve(static_cast<std::size_t>(st2.st_size));
  char buf[1 << 16];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      return fail("a file that cannot be read (" + sys(e) + ")");
    }
    if (n == 0) break;
    out.append(buf, static_cast<std::size_t>(n));
    if (out.size() > max_bytes) {
      ::close(fd);
      return fail("a file growing beyond " + mib(max_bytes) + " while it was read");
    }
  }
  ::close(fd);
  problem->found.clear();
  return out;
}

// read_input for a path the user gave directly: "<path>: found X, expected Y".
std::string read_input_or_throw(const fs::path& p, const std::string& what, std::uintmax_t max_bytes) {
  FileProblem pr;
  std::string text = read_input(p, what, max_bytes, &pr);
  if (!pr.found.empty()) throw ConfigError(p.string() + ": found " + pr.found + ", expected " + pr.expected);
  return text;
}

// read_input for a path named by a key: "<where>: <key>: found "<value>" (<path>: X), expected Y".
std::string read_input_for_key(const fs::path& p, const std::string& what, std::uintmax_t max_bytes, const std::string& at,
                               const std::string& key, const std::string& value) {
  FileProblem pr;
  std::string text = read_input(p, what, max_bytes, &pr);
  if (!pr.found.empty())
    throw ConfigError(at + ": " + key + ": found " + shown(value) + " (" + p.string() + ": " + pr.found + "), expected " + pr.expected);
  return text;
}



// Overlay b onto a: tables merge key by key, anything else replaces. Nodes are moved, not copied,
// because toml++ keeps a node's source position (file and line, for error messages) only on move.
void merge(toml::table& a, toml::table&& b) {
  for (auto&& [k, v] : b) {
    const toml::key& key = k;  // a structured binding cannot be captured by clang 14's lambdas
    toml::node* existing = a.get(key);
    if (existing && existing->is_table() && v.is_table()) {
      merge(*existing->as_table(), std::move(*v.as_table()));
    } else {
      v.visit([&](auto&& val) { a.insert_or_assign(key, std::move(val)); });
    }
  }
}

// One --set: "key=value", the value parsed as TOML, else taken as a string. Its nodes carry the
// source "--set key=value", which every message about them shows.
toml::table parse_override(const std::string& o) {
  const auto eq = o.find('=');
  const std::string src = "--set " + o;
  if (eq == std::string::npos || eq == 0) throw ConfigError(src + ": found no key=value, expected key=value, e.g. --set plant.mass=0.44");
  if (o.find_first_of("\r\n") != std::string::npos) throw ConfigError(src + ": found a line break, expected one key=value per --set");
  const std::string key = o.substr(0, eq), value = o.substr(eq + 1);
  std::string reason;
  try {
    return parse_toml_text(key + " = " + value, src);
  } catch (const toml::parse_error& e) {
    reason = std::string(e.description());
  }
  // A numeric key's value that is not a TOML value (a number out of range, "1.5x") is an error
  // here: read as a string it would be reported as a string the user never meant.
  if (const KeySpec* k = find_key(key); k && k->numeric())
    throw ConfigError(src + ": " + key + ": found " + shown(value) + " (not a TOML value: " + reason + "), expected " + k->allowed());
  // Not a TOML value: take it as a string (e.g. --set experiment.controller=fel).
  std::ostringstream quoted;
  quoted << key << " = " << toml::value<std::string>(value);
  try {
    return parse_toml_text(quoted.str(), src);
  } catch (const toml::parse_error& e) {
    throw ConfigError(src + ": found " + shown(key) + " (" + std::string(e.description()) + "), expected a dotted key such as plant.mass");
  }
}

// disturbances.terms (disturbance_term_keys() documents them); disturbances.enabled is a registry key.
// `t_max` (s): the last time the simulator samples them; a term whose argument overflows before
// it (omega1 = 1e308) or whose amplitude overflows in SI units is an error naming the key.
std::vector<DisturbanceTerm> load_disturbances(Section& d, const PlantParams& plant, double t_max) {
  const toml::array* terms = d.array("terms");
  if (!terms) return paper_disturbances(plant);
  std::vector<DisturbanceTerm> out;
  for (std::size_t i = 0; i < terms->size(); ++i) {
    const toml::node* n = terms->get(i);
    const std::string name = "terms[" + std::to_string(i) + "]";
    if (!n->is_table()) d.fail(n, name, describe(*n), "a table");
    Section s(n->as_table(), d.full(name), d.file());
    DisturbanceTerm t;
    const std::string ch = s.text("channel", "", {"z", "phi", "theta", "psi"});
    if (ch.empty()) s.fail(n, "channel", "no value", "one of \"z\", \"phi\", \"theta\", \"psi\" (required)");
    t.channel = ch == "z" ? DisturbanceChannel::kZ : ch == "phi" ? DisturbanceChannel::kPhi
              : ch == "theta" ? DisturbanceChannel::kTheta : DisturbanceChannel::kPsi;
    const std::string shape = s.text("shape", "constant", {"constant", "sin_cos", "sine"});
    t.shape = shape == "constant" ? DisturbanceShape::kConstant : shape == "sin_cos" ? DisturbanceShape::kSinCos : DisturbanceShape::kSine;
    const bool is_z = t.channel == DisturbanceChannel::kZ;
    const std::string unit = is_z ? s.text("unit", "m/s^2", {"m/s^2", "g"}) : s.text("unit", "N m", {"N m", "rad/s^2"});
    const double raw = s.number("amplitude", 0.0, any("(in `unit`)"));
    double amp = raw;
    if (unit == "g") amp *= plant.g;
    if (unit == "rad/s^2") {
      const double I = t.channel == DisturbanceChannel::kPhi ? plant.Ix : t.channel == DisturbanceChannel::kTheta ? plant.Iy : plant.Iz;
      amp *= I;  // an angular acceleration becomes the torque that produces it
    }
    if (!std::isfinite(amp))
      s.fail(s.node("amplitude"), "amplitude", fmt(raw) + " " + unit,
             "an amplitude that stays finite in SI units (" + unit + " x " + (unit == "g" ? "plant.g" : "the axis inertia") + " = inf)");
    t.amplitude = amp;
    for (const char* k : {"omega1", "omega2", "phase"}) {
      const bool used = (t.shape == DisturbanceShape::kSinCos && std::string(k) != "phase") ||
                        (t.shape == DisturbanceShape::kSine && std::string(k) != "omega2");
      if (s.has(k) && !used)
        s.fail(s.node(k), k, describe(*s.node(k)), "no " + std::string(k) + " for shape \"" + shape + "\" (it has no meaning there)");
    }
    t.omega1 = s.number("omega1", 0.0, any("(rad/s)"));
    t.omega2 = s.number("omega2", 0.0, any("(rad/s)"));
    t.phase = s.number("phase", 0.0, any("(rad)"));
    for (const auto& [k, w] : {std::pair<const char*, double>{"omega1", t.omega1}, {"omega2", t.omega2}})
      if (!std::isfinite(std::abs(w) * t_max + std::abs(t.phase)))
        s.fail(s.node(k), k, fmt(w), "|" + std::string(k) + "| x t + |phase| finite up to the end of the flight (t = " + fmt(t_max) + " s)");
    t.t_start = s.number_or_inf("t_start", -kInf, any("(s), \"-inf\", or omit for no start"));
    t.t_end = s.number_or_inf("t_end", kInf, any("(s), or \"inf\""));
    if (t.t_start == kInf) s.fail(s.node("t_start"), "t_start", "inf", "a finite number (s) or \"-inf\"");
    if (t.t_end == -kInf) s.fail(s.node("t_end"), "t_end", "-inf", "a finite number (s) or \"inf\"");
    if (!(t.t_start < t.t_end)) s.fail(s.node("t_end"), "t_end", fmt(t.t_end), "> t_start (" + fmt(t.t_start) + ")");
    s.text("source", "");  // free text: where the term comes from
    s.finish();
    out.push_back(t);
  }
  return out;
}

constexpr const char* kAxisNames[3] = {"phi", "theta", "psi"};

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// A CSV cell as a finite decimal number: an optional sign, digits, an optional fraction and
// exponent. Empty cells, hexadecimal, "nan", "inf" and anything after the number are refused.
// Returns "" and sets v, or what was wrong ("expected ...").
std::string parse_cell(std::string_view cell, double& v) {
  if (cell.empty()) return "a finite decimal number";
  std::string_view digits = cell;
  const bool plus = digits.front() == '+';
  if (plus) digits.remove_prefix(1);
  auto starts_number = [](char c) { return std::isdigit(static_cast<unsigned char>(c)) || c == '.'; };
  if (digits.empty() || !(starts_number(digits.front()) || (!plus && digits.front() == '-' && digits.size() > 1 && starts_number(digits[1]))))
    return "a finite decimal number";
  const auto r = std::from_chars(digits.data(), digits.data() + digits.size(), v, std::chars_format::general);
  if (r.ec == std::errc::result_out_of_range) return "a finite decimal number within the double range";
  if (r.ec != std::errc() || r.ptr != digits.data() + digits.size()) return "a finite decimal number";
  if (!std::isfinite(v)) return "a finite decimal number";
  return "";
}

// Splits a line at commas (no quoting: waypoint files hold numbers only), trimming each cell.
void split_cells(std::string_view line, std::vector<std::string_view>& cells) {
  cells.clear();
  for (std::size_t at = 0;;) {
    const std::size_t comma = line.find(',', at);
    cells.push_back(trim(line.substr(at, comma == std::string_view::npos ? std::string_view::npos : comma - at)));
    if (comma == std::string_view::npos) break;
    at = comma + 1;
  }
}

// Waypoints and the line of the file each came from.
struct WaypointRows {
  std::vector<Waypoint> points;
  std::vector<long> lines;
};

// The waypoint CSV format (config.h): a header naming t, x, y, z, psi (any order, other columns
// ignored), then one row per waypoint with as many cells as the header. Accepted: a UTF-8 BOM,
// LF or CRLF, spaces or tabs around cells, empty lines at the end.
WaypointRows parse_waypoints(std::string_view text, const std::string& f) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  std::vector<std::string_view> lines;
  while (!text.empty()) {
    const std::size_t nl = text.find('\n');
    std::string_view line = text.substr(0, nl);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    lines.push_back(line);
    if (nl == std::string_view::npos) break;
    text.remove_prefix(nl + 1);
  }
  while (!lines.empty() && trim(lines.back()).empty()) lines.pop_back();
  if (lines.empty()) throw ConfigError(f + ":1: found an empty file, expected a header t,x,y,z,psi");
  static constexpr const char* kCols[5] = {"t", "x", "y", "z", "psi"};
  std::vector<std::string_view> cells;
  split_cells(lines[0], cells);
  const std::size_t n_cells = cells.size();
  std::size_t at[5];
  for (int c = 0; c < 5; ++c) {
    at[c] = n_cells;
    for (std::size_t i = 0; i < n_cells; ++i) {
      if (cells[i] != kCols[c]) continue;
      if (at[c] != n_cells)
        throw ConfigError(f + ":1: " + kCols[c] + ": found the column twice (header cells " + std::to_string(at[c] + 1) + " and " +
                          std::to_string(i + 1) + "), expected it once");
      at[c] = i;
    }
    if (at[c] == n_cells)
      throw ConfigError(f + ":1: " + kCols[c] + ": found no such column in the header " + shown(lines[0]) +
                        ", expected a header naming t, x, y, z, psi (s, m, m, m, rad)");
  }
  WaypointRows out;
  for (std::size_t li = 1; li < lines.size(); ++li) {
    const std::string at_line = f + ":" + std::to_string(li + 1) + ": ";
    if (trim(lines[li]).empty()) throw ConfigError(at_line + "found an empty line, expected " + std::to_string(n_cells) + " cells as in the header");
    split_cells(lines[li], cells);
    if (cells.size() != n_cells)
      throw ConfigError(at_line + "found " + std::to_string(cells.size()) + " cells, expected " + std::to_string(n_cells) + " as in the header");
    double v[5];
    for (int c = 0; c < 5; ++c) {
      const std::string expected = parse_cell(cells[at[c]], v[c]);
      if (!expected.empty())
        throw ConfigError(at_line + kCols[c] + ": found " + (cells[at[c]].empty() ? std::string("an empty cell") : shown(cells[at[c]])) +
                          ", expected " + expected);
    }
    Waypoint w{v[0], {v[1], v[2], v[3]}, v[4]};
    if (!out.points.empty()) {
      const Waypoint& p = out.points.back();
      if (!(w.t > p.t))
        throw ConfigError(at_line + "t: found t = " + fmt(w.t) + " after t = " + fmt(p.t) + ", expected times that increase strictly");
      // What the trajectory derives from two consecutive waypoints must be finite too.
      if (!std::isfinite(w.t - p.t)) throw ConfigError(at_line + "t: found " + fmt(w.t) + " after " + fmt(p.t) + ", expected a finite leg duration");
      for (int c = 0; c < 4; ++c) {
        const double a = c < 3 ? p.pos[c] : p.psi, b = c < 3 ? w.pos[c] : w.psi;
        if (!std::isfinite(b - a))
          throw ConfigError(at_line + kCols[c + 1] + ": found " + fmt(b) + " after " + fmt(a) + ", expected a finite difference to the previous waypoint");
      }
    }
    out.points.push_back(w);
    out.lines.push_back(static_cast<long>(li + 1));
  }
  if (out.points.size() < 2)
    throw ConfigError(f + ":" + std::to_string(lines.size()) + ": found " + std::to_string(out.points.size()) +
                      " waypoints, expected at least 2");
  return out;
}

}  // namespace

std::vector<Waypoint> read_waypoints_csv(const std::filesystem::path& file) {
  const std::string text = read_input_or_throw(file, "a waypoint CSV", kMaxCsvFileBytes);
  return parse_waypoints(text, file.string()).points;
}

namespace {

// The sources of a configuration in the order they are laid over each other (the deepest base of
// an extends chain first, --set last): a key written in a later layer is the one the user meant.
using Layers = std::vector<std::string>;

// Parses one experiment file; a top-level `extends = "other.toml"` (relative to this file) loads
// that file first and lays this one over it (tables merge key by key, other values replace).
// `chain`: the files above this one (the first is the file the user named), for the depth limit and
// cycles; `text` is the file's contents, already read; `layers` gets the files in overlay order.
toml::table parse_experiment_text(const std::string& text, const fs::path& path, std::vector<fs::path>& chain, Layers& layers);

std::string chain_text(const std::vector<fs::path>& chain) {
  std::string s;
  for (const auto& p : chain) s += (s.empty() ? "" : " -> ") + p.string();
  return s;
}

toml::table parse_experiment_file(const fs::path& path, const std::string& what, Layers& layers) {
  std::vector<fs::path> chain;
  const std::string text = read_input_or_throw(path, what, kMaxTextFileBytes);
  return parse_experiment_text(text, path, chain, layers);
}

toml::table parse_experiment_text(const std::string& text, const fs::path& path, std::vector<fs::path>& chain, Layers& layers) {
  const std::string file = path.string();
  chain.push_back(path);
  toml::table t;
  try {
    t = parse_toml_text(text, file);
  } catch (const toml::parse_error& e) {
    throw ConfigError(file + ":" + std::to_string(e.source().begin.line) + ": found invalid TOML (" + std::string(e.description()) +
                      "), expected a TOML file (https://toml.io)");
  }
  const toml::node* ext = t.get("extends");
  if (!ext) {
    layers.push_back(file);
    return t;
  }
  const std::string at = where(ext, file);
  if (!ext->is_string()) throw ConfigError(at + ": extends: found " + describe(*ext) + ", expected a file name (a string)");
  const std::string name = ext->as_string()->get();
  fs::path base = name;
  if (base.is_relative()) base = path.parent_path() / base;
  // A cycle: the same file (after links and "..") already on the chain.
  std::error_code ec;
  const fs::path canon = fs::weakly_canonical(base, ec);
  for (const auto& p : chain) {
    std::error_code ec2;
    if (!ec && fs::weakly_canonical(p, ec2) == canon && !ec2)
      throw ConfigError(at + ": extends: found " + shown(name) + ", a cycle (" + chain_text(chain) + " -> " + base.string() +
                        "), expected a chain of files without repeats");
  }
  if (static_cast<int>(chain.size()) > kMaxExtends)
    throw ConfigError(at + ": extends: found a chain of " + std::to_string(chain.size() + 1) + " files (" + chain_text(chain) + " -> " +
                      base.string() + "), expected an experiment file and at most " + std::to_string(kMaxExtends) + " files it extends");
  const std::string base_text = read_input_for_key(base, "an experiment file", kMaxTextFileBytes, at, "extends", name);
  toml::table merged = parse_experiment_text(base_text, base, chain, layers);
  layers.push_back(file);
  t.erase("extends");
  // A name belongs to its file: one that extends another is named by its own file stem unless
  // it sets experiment.name, so that its results never land in the base experiment's folder.
  if (!t.at_path("experiment.name"))
    if (toml::table* e = merged["experiment"].as_table()) e->erase("name");
  merge(merged, std::move(t));
  return merged;
}
}  // namespace

namespace {

// One key's TOML value into the scenario, checked against its declaration (sim/keys.h).
void read_key(const toml::node& n, const KeySpec& k, Scenario& sc, const std::string& file) {
  auto fail = [&](const std::string& name, const std::string& found) -> void {
    throw ConfigError(where(&n, file) + ": " + name + ": found " + found + ", expected " + k.allowed());
  };
  auto number = [&](const toml::node& v, const std::string& name, bool inf_ok) {
    double x;
    if (inf_ok) {
      if (auto s = v.as_string(); s && s->get() == "inf") return kInf;
      if (auto f = v.as_floating_point(); f && f->get() == kInf) return kInf;
    }
    if (auto i = v.as_integer()) x = static_cast<double>(i->get());
    else if (auto f = v.as_floating_point()) x = f->get();
    else { fail(name, describe(v)); return 0.0; }
    if (!k.range.contains(x)) fail(name, fmt(x));
    return x;
  };
  switch (k.type) {
    case KeyType::kNumber: *k.numbers(sc) = number(n, k.name, false); return;
    case KeyType::kNumberOrInf: *k.numbers(sc) = number(n, k.name, true); return;
    case KeyType::kVector3: {
      auto a = n.as_array();
      if (!a || a->size() != 3) fail(k.name, describe(n));
      double* out = k.numbers(sc);
      for (int i = 0; i < 3; ++i) out[i] = number(*a->get(i), k.name + "[" + std::to_string(i) + "]", false);
      return;
    }
    case KeyType::kInteger: {
      // A TOML integer only: a float (even 1e300 or 3.0) is refused, never converted.
      auto i = n.as_integer();
      if (!i) fail(k.name, describe(n));
      if (i->get() < k.int_lo || i->get() > k.int_hi) fail(k.name, std::to_string(i->get()));
      k.set_int(sc, i->get());
      return;
    }
    case KeyType::kBoolean: {
      auto b = n.as_boolean();
      if (!b) fail(k.name, describe(n));
      *k.flag(sc) = b->get();
      return;
    }
    case KeyType::kString: {
      auto s = n.as_string();
      if (!s) fail(k.name, describe(n));
      if (!k.choices.empty() && std::find(k.choices.begin(), k.choices.end(), s->get()) == k.choices.end()) fail(k.name, shown(s->get()));
      k.set_text(sc, s->get());
      return;
    }
    case KeyType::kTableArray: return;  // read by its own reader
  }
}

// True when `path` is a table of the key space (a proper prefix of some key).
bool is_key_table(const std::string& path) {
  for (const auto& k : experiment_keys())
    if (k.name.size() > path.size() && k.name.compare(0, path.size(), path) == 0 && k.name[path.size()] == '.') return true;
  return false;
}

// What may stand in table `path`: the next component of every key under it.
std::string allowed_under(const std::string& path) {
  std::set<std::string> next;
  const std::string pre = path.empty() ? "" : path + ".";
  for (const auto& k : experiment_keys()) {
    if (k.name.compare(0, pre.size(), pre) != 0) continue;
    next.insert(k.name.substr(pre.size(), k.name.find('.', pre.size()) - pre.size()));
  }
  if (path.empty()) next.insert(kNonScenarioTables.begin(), kNonScenarioTables.end());
  std::string list;
  for (const auto& n : next) list += (list.empty() ? "" : ", ") + n;
  return list;
}

// Every key written must be declared: reports the first that is not, with its file and line.
void check_known_keys(const toml::table& t, const std::string& path, const std::string& file) {
  for (const auto& [key, node] : t) {
    const std::string full = path.empty() ? std::string(key.str()) : path + "." + std::string(key.str());
    if (path.empty() && std::find(kNonScenarioTables.begin(), kNonScenarioTables.end(), key.str()) != kNonScenarioTables.end()) continue;
    if (find_key(full)) continue;
    if (is_key_table(full)) {
      if (!node.is_table()) throw ConfigError(where(&node, file) + ": " + full + ": found " + describe(node) + ", expected a table");
      check_known_keys(*node.as_table(), full, file);
      continue;
    }
    throw ConfigError(where(&node, file) + ": " + full + ": found an unknown key, expected one of " + allowed_under(path));
  }
}

// A name becomes a folder under results/: no separators, no "..", nothing hidden.
void check_name(const toml::node* n, const std::string& name, const std::string& file) {
  const bool ok = !name.empty() && name.size() <= 100 && name.find("..") == std::string::npos && name.front() != '.' &&
                  name.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789-_.") == std::string::npos;
  if (!ok)
    throw ConfigError(where(n, file) + ": experiment.name: found " + shown(name) +
                      ", expected 1-100 letters, digits, '-', '_' or '.', not starting with '.' and without \"..\" (it names a folder)");
}

// "where: key: found <value>, expected <expected>" for a registry key, at the line it was written
// (the experiment file when it was not written).
[[noreturn]] void fail_key(const toml::table& root, const std::string& key, const std::string& found, const std::string& expected,
                           const std::string& file) {
  throw ConfigError(where(root.at_path(key).node(), file) + ": " + key + ": found " + found + ", expected " + expected);
}
// Of two keys in a relation, the one to blame: the one written in the later layer (the child over
// its base, --params over the file, --set last); `a` when neither or both come from one layer.
std::string blame(const toml::table& root, const Layers& layers, const std::string& a, const std::string& b) {
  auto rank = [&](const std::string& key) -> long {
    const toml::node* n = root.at_path(key).node();
    if (!n) return -2;
    if (!n->source().path) return -1;
    const auto it = std::find(layers.begin(), layers.end(), *n->source().path);
    return it == layers.end() ? -1 : it - layers.begin();
  };
  return rank(b) > rank(a) ? b : a;
}

// What relates keys to each other, checked here so that the message can name the line of the key
// the user wrote (Scenario::IsValid checks the same and stays the backstop).
void check_relations(const Scenario& sc, const toml::table& root, const Layers& layers, const std::string& file) {
  const double n = sc.duration_s / sc.control_period_s;
  if (!(n >= 0.5 && n <= Scenario::kMaxSteps)) {
    const std::string k = blame(root, layers, "experiment.duration", "experiment.control_period");
    fail_key(root, k, fmt(k == "experiment.duration" ? sc.duration_s : sc.control_period_s) + " s",
             "experiment.duration / experiment.control_period between 1 and " + fmt(Scenario::kMaxSteps) + " control steps (" +
                 fmt(sc.duration_s) + " s / " + fmt(sc.control_period_s) + " s = " + fmt(n) + ")",
             file);
  }
  if (!(sc.limits.thrust_max_N > sc.limits.thrust_min_N)) {
    const std::string k = blame(root, layers, "limits.thrust_max", "limits.thrust_min");
    if (k == "limits.thrust_max")
      fail_key(root, k, fmt(sc.limits.thrust_max_N), "> limits.thrust_min (" + fmt(sc.limits.thrust_min_N) + " N)", file);
    fail_key(root, k, fmt(sc.limits.thrust_min_N), "< limits.thrust_max (" + fmt(sc.limits.thrust_max_N) + " N)", file);
  }
  for (int a = 0; a < 3; ++a) {
    const auto& o = sc.controller.fuzzy.axes[a];
    const std::string p = std::string("attitude.fuzzy_pid.") + kAxisNames[a] + ".";
    for (const auto& [lo, hi, name] : {std::tuple{o.kp_min, o.kp_max, "kp"}, std::tuple{o.kd_min, o.kd_max, "kd"}}) {
      if (hi > lo) continue;
      const std::string kmax = p + name + "_max", kmin = p + name + "_min";
      const std::string k = blame(root, layers, kmax, kmin);
      if (k == kmax) fail_key(root, k, fmt(hi), "> " + kmin + " (" + fmt(lo) + ")", file);
      fail_key(root, k, fmt(lo), "< " + kmax + " (" + fmt(hi) + ")", file);
    }
  }
}

// The type's name as the keys spell it ("square").
std::string type_name(const Scenario& sc) { return find_key("trajectory.type")->get_text(sc); }

// The numeric key of trajectory.<type> with the largest magnitude: the one to blame when the
// reference overflows.
const KeySpec* largest_trajectory_key(const Scenario& sc) {
  const std::string pre = "trajectory." + type_name(sc) + ".";
  const KeySpec* best = nullptr;
  double best_v = -1.0;
  for (const auto& k : experiment_keys()) {
    if (k.name.rfind(pre, 0) != 0 || !k.numeric()) continue;
    for (int i = 0; i < k.size(); ++i) {
      const double v = std::abs(get_number(sc, {&k, i}));
      if (v > best_v) best_v = v, best = &k;
    }
  }
  return best;
}

// A leg of a waypoint trajectory whose velocity or acceleration overflows: which, or "".
std::string leg_overflow(const std::vector<Waypoint>& w, LegTiming timing, std::size_t& leg) {
  for (std::size_t i = 0; i + 1 < w.size(); ++i) {
    const double T = w[i + 1].t - w[i].t;
    const double d = std::max((w[i + 1].pos - w[i].pos).cwiseAbs().maxCoeff(), std::abs(w[i + 1].psi - w[i].psi));
    leg = i;
    // Peak |ds/dt| and |d2s/dt2| of the leg's timing law (quintic: 30/16 and 10/sqrt(3)).
    const double v = timing == LegTiming::kQuintic ? 1.875 * d / T : d / T;
    if (!std::isfinite(v)) return "a velocity of " + fmt(v);
    if (timing == LegTiming::kQuintic && !std::isfinite(5.7735026918962584 * d / (T * T))) return "an infinite acceleration";
  }
  return "";
}

// The reference the simulator flies must be finite wherever it is sampled: t in [0, (N + 2) h]
// (the FEL looks two steps ahead). Finite parameters can still overflow what is derived from them
// (a square's vertex times with leg_time = 1e308, the conical acceleration with omega = 1e200):
// such a file is refused here, naming the key and its value.
void build_trajectory(Scenario& sc, const toml::table& root, const std::string& file, const WaypointRows* csv,
                      const std::string& csv_name) {
  const double t_max = static_cast<double>(sc.steps() + 2) * sc.control_period_s;
  const std::string reason = "a reference that stays finite over the flight";
  if (sc.trajectory_spec.type == TrajectoryType::kSquare) {
    const SquareParams& q = sc.trajectory_spec.square;
    if (!std::isfinite(4.0 * q.laps * q.leg_time))
      fail_key(root, "trajectory.square.leg_time", fmt(q.leg_time),
               "4 x laps x leg_time finite (laps = " + std::to_string(q.laps) + ": the last vertex would be at t = inf)", file);
    if (!std::isfinite(q.x0 + q.side) || !std::isfinite(q.y0 + q.side))
      fail_key(root, "trajectory.square.side", fmt(q.side),
               "x0 + side and y0 + side finite (x0 = " + fmt(q.x0) + ", y0 = " + fmt(q.y0) + ")", file);
  }
  try {
    sc.trajectory = make_trajectory(sc.trajectory_spec);
  } catch (const std::invalid_argument& e) {
    const KeySpec* k = largest_trajectory_key(sc);
    if (!k) throw ConfigError(file + ": trajectory.type: found " + shown(type_name(sc)) + ", expected a trajectory: " + e.what());
    fail_key(root, k->name, format_value(sc, *k), reason + " (" + e.what() + ")", file);
  }
  if (const auto* w = dynamic_cast<const WaypointTrajectory*>(sc.trajectory.get())) {
    std::size_t leg = 0;
    const std::string what = leg_overflow(w->waypoints(), sc.trajectory_spec.type == TrajectoryType::kSquare
                                                              ? sc.trajectory_spec.square.timing : sc.trajectory_spec.waypoints.timing, leg);
    if (!what.empty()) {
      if (csv)
        throw ConfigError(csv_name + ":" + std::to_string(csv->lines[leg + 1]) + ": t: found t = " + fmt(csv->points[leg + 1].t) +
                          " after t = " + fmt(csv->points[leg].t) + ", expected a leg whose velocity and acceleration are finite (" +
                          what + ")");
      fail_key(root, "trajectory.square.leg_time", fmt(sc.trajectory_spec.square.leg_time),
               "a leg time for which side / leg_time stays finite (side = " + fmt(sc.trajectory_spec.square.side) + ": " + what + ")", file);
    }
  }
  for (long j = 0; j <= kReferenceSamples + 2; ++j) {
    // The first three control instants, then an even grid up to t_max.
    const double t = j < 3 ? static_cast<double>(j) * sc.control_period_s : t_max * static_cast<double>(j - 2) / kReferenceSamples;
    const ReferencePoint r = sc.trajectory->at(t);
    std::string bad;
    if (!r.pos.allFinite()) bad = "position";
    else if (!r.vel.allFinite()) bad = "velocity";
    else if (!r.acc.allFinite()) bad = "acceleration";
    else if (!std::isfinite(r.psi)) bad = "yaw";
    if (bad.empty()) continue;
    const KeySpec* k = largest_trajectory_key(sc);
    const std::string at = " (at t = " + fmt(t) + " s its " + bad + " is not finite)";
    if (!k) throw ConfigError(csv_name + ": found waypoints whose reference is not finite" + at + ", expected " + reason);
    fail_key(root, k->name, format_value(sc, *k), reason + at, file);
  }
}

}  // namespace

Experiment load_experiment(const std::filesystem::path& path, const std::vector<std::string>& overrides,
                           const std::vector<std::filesystem::path>& params_files) {
  const std::string file = path.string();
  Layers layers;
  toml::table root = parse_experiment_file(path, "an experiment file", layers);
  // Override files, then --set, laid over the experiment like `extends` (the later wins).
  for (const auto& pf : params_files) {
    toml::table over = parse_experiment_file(pf, "an override file (--params)", layers);
    for (const char* t : kNonScenarioTables)
      if (over.contains(t))
        throw ConfigError(where(over.get(t), pf.string()) + ": " + t + ": found a [" + t +
                          "] table, expected experiment keys only (an override file, --params)");
    merge(root, std::move(over));
  }
  for (const auto& o : overrides) {
    merge(root, parse_override(o));
    layers.push_back("--set " + o);
  }
  check_known_keys(root, "", file);

  Experiment ex;
  ex.path = path;
  Scenario& sc = ex.scenario;
  sc.name = path.stem().string();
  for (const auto& k : experiment_keys())
    if (const toml::node* n = root.at_path(k.name).node()) read_key(*n, k, sc, file);
  check_name(root.at_path("experiment.name").node(), sc.name, file);
  check_relations(sc, root, layers, file);

  // The trajectory: a waypoint file is relative to the file that names it, and is read here,
  // once: the points flown and the hash recorded come from the same bytes.
  nlohmann::json waypoints_json;
  WaypointRows rows;
  std::string csv_name;
  if (sc.trajectory_spec.type == TrajectoryType::kWaypoints) {
    const toml::node* fn = root.at_path("trajectory.waypoints.file").node();
    if (!fn)
      throw ConfigError(file + ": trajectory.waypoints.file: found no value, expected a CSV file name when trajectory.type = \"waypoints\"");
    const std::string origin = fn->source().path ? *fn->source().path : std::string();
    fs::path csv = sc.trajectory_spec.waypoints.file;
    if (csv.is_relative()) csv = (origin.empty() || from_set(origin) ? path : fs::path(origin)).parent_path() / csv;
    csv_name = csv.string();
    const std::string text = read_input_for_key(csv, "a waypoint CSV", kMaxCsvFileBytes, where(fn, file), "trajectory.waypoints.file",
                                                sc.trajectory_spec.waypoints.file);
    rows = parse_waypoints(text, csv_name);
    sc.trajectory_spec.waypoints.points = rows.points;
    waypoints_json = {{"count", rows.points.size()}, {"sha256", sha256_hex(text)}};
  }
  build_trajectory(sc, root, file, waypoints_json.is_null() ? nullptr : &rows, csv_name);

  // The start: on the reference unless at_reference = false.
  const toml::node* pos = root.at_path("initial_state.position").node();
  const toml::node* vel = root.at_path("initial_state.velocity").node();
  const ReferencePoint r0 = sc.trajectory->at(0.0);
  if (sc.initial_at_reference && (pos || vel)) {
    const std::string k = pos ? "initial_state.position" : "initial_state.velocity";
    throw ConfigError(where(pos ? pos : vel, file) + ": " + k + ": found a start " + (pos ? "position" : "velocity") +
                      " with initial_state.at_reference = true, expected at_reference = false to use it");
  }
  if (!pos) sc.initial_state.segment<3>(kX) = r0.pos;
  if (!vel && sc.initial_at_reference) sc.initial_state.segment<3>(kVx) = r0.vel;
  if (!root.at_path("initial_state.attitude").node()) sc.initial_state[kPsi] = r0.psi;

  // Disturbances: the paper's eq. (43)-(47) unless terms are given.
  Section d(root["disturbances"].as_table(), "disturbances", file);
  sc.disturbances = load_disturbances(d, sc.plant, static_cast<double>(sc.steps()) * sc.control_period_s);

  std::string err;
  if (!sc.IsValid(&err)) throw ConfigError(file + ": " + err);

  ex.name = sc.name;
  ex.description = sc.description;
  ex.resolved = scenario_to_json(sc);
  if (!waypoints_json.is_null()) ex.resolved["trajectory"]["waypoints"].update(waypoints_json);
  ex.config_sha256 = config_hash(ex.resolved);
  auto doc = std::make_shared<ExperimentDocument>();
  doc->root = std::move(root);
  ex.document = std::move(doc);
  return ex;
}

std::string config_hash(const nlohmann::json& resolved) {
  // Contents, not spellings: a file named in the configuration enters by its SHA-256 only.
  nlohmann::json j = resolved;
  j["trajectory"]["waypoints"].erase("file");
  if (j["attitude"]["fel"]["initial_weights"].is_object()) j["attitude"]["fel"]["initial_weights"].erase("file");
  return sha256_hex(j.dump());
}

nlohmann::json scenario_to_json(const Scenario& s) {
  using nlohmann::json;
  json j = json::object();
  Scenario& m = const_cast<Scenario&>(s);
  for (const auto& k : experiment_keys()) {
    json v;
    switch (k.type) {
      case KeyType::kNumber: v = *k.numbers(m); break;
      case KeyType::kNumberOrInf: v = std::isinf(*k.numbers(m)) ? json("inf") : json(*k.numbers(m)); break;
      case KeyType::kVector3: v = json::array({k.numbers(m)[0], k.numbers(m)[1], k.numbers(m)[2]}); break;
      case KeyType::kInteger: v = k.get_int(s); break;
      case KeyType::kBoolean: v = *k.flag(m); break;
      case KeyType::kString: v = k.get_text(s); break;
      case KeyType::kTableArray: continue;
    }
    j[json::json_pointer("/" + std::regex_replace(k.name, std::regex("\\."), "/"))] = v;
  }
  json terms = json::array();
  for (const auto& d : s.disturbances) {
    static constexpr const char* ch[] = {"z", "phi", "theta", "psi"};
    static constexpr const char* sh[] = {"constant", "sin_cos", "sine"};
    auto t_or = [](double v) { return std::isfinite(v) ? json(v) : json(v > 0 ? "inf" : "-inf"); };
    terms.push_back({{"channel", ch[static_cast<int>(d.channel)]}, {"shape", sh[static_cast<int>(d.shape)]},
                     {"amplitude", d.amplitude}, {"unit", d.channel == DisturbanceChannel::kZ ? "m/s^2" : "N m"},
                     {"omega1", d.omega1}, {"omega2", d.omega2}, {"phase", d.phase},
                     {"t_start", t_or(d.t_start)}, {"t_end", t_or(d.t_end)}});
  }
  j["disturbances"]["terms"] = terms;
  j["attitude"]["fel"]["initial_weights"] = s.controller.fel_initial_weights ? "file" : "random";
  return j;
}

nlohmann::json fel_weights_to_json(const std::array<FelWeights, 3>& w) {
  nlohmann::json j;
  for (int a = 0; a < 3; ++a)
    j[kAxisNames[a]] = {{"hidden", w[a].hidden}, {"w1", w[a].w1}, {"b1", w[a].b1}, {"w2", w[a].w2}, {"b2", w[a].b2}};
  return j;
}

namespace {
// A JSON value as a message shows it.
std::string describe_json(const nlohmann::json& v) {
  switch (v.type()) {
    case nlohmann::json::value_t::null: return "null";
    case nlohmann::json::value_t::object: return "an object";
    case nlohmann::json::value_t::array: return "an array of " + std::to_string(v.size());
    case nlohmann::json::value_t::string: return "string " + shown(v.get_ref<const std::string&>());
    case nlohmann::json::value_t::boolean: return std::string("boolean ") + (v.get<bool>() ? "true" : "false");
    case nlohmann::json::value_t::number_integer: return "integer " + std::to_string(v.get<std::int64_t>());
    case nlohmann::json::value_t::number_unsigned: return "integer " + std::to_string(v.get<std::uint64_t>());
    case nlohmann::json::value_t::number_float: return "float " + fmt(v.get<double>());
    default: return "a binary value";
  }
}
}  // namespace

std::array<FelWeights, 3> fel_weights_from_json(const nlohmann::json& j, const std::string& source) {
  static const std::string layout =
      "{\"phi\": {\"hidden\": H, \"w1\": [3 H numbers], \"b1\": [H], \"w2\": [H], \"b2\": a number}, \"theta\": ..., \"psi\": ...}";
  auto fail = [&](const std::string& key, const std::string& found, const std::string& expected) {
    throw ConfigError(source + ": " + key + (key.empty() ? "" : ": ") + "found " + found + ", expected " + expected);
  };
  if (!j.is_object()) fail("", describe_json(j), layout);
  std::array<FelWeights, 3> w;
  for (int a = 0; a < 3; ++a) {
    const std::string ax = kAxisNames[a];
    const auto it = j.find(ax);
    if (it == j.end()) fail(ax, "no such key", layout);
    const nlohmann::json& n = *it;
    if (!n.is_object()) fail(ax, describe_json(n), "an object with the keys hidden, w1, b1, w2, b2");
    auto member = [&](const char* key) -> const nlohmann::json& {
      const auto m = n.find(key);
      if (m == n.end()) fail(ax, "no key \"" + std::string(key) + "\"", "the keys hidden, w1, b1, w2, b2");
      return *m;
    };
    // A JSON integer only: a float (1e300, 10.0) is refused, never converted.
    const nlohmann::json& hj = member("hidden");
    const std::string range = "an integer in [1, 100000]";
    if (hj.is_number_unsigned()) {
      if (hj.get<std::uint64_t>() > 100000) fail(ax + ".hidden", std::to_string(hj.get<std::uint64_t>()), range);
    } else if (hj.is_number_integer()) {
      if (hj.get<std::int64_t>() < 1 || hj.get<std::int64_t>() > 100000) fail(ax + ".hidden", std::to_string(hj.get<std::int64_t>()), range);
    } else {
      fail(ax + ".hidden", describe_json(hj), range);
    }
    const long H = hj.get<long>();
    if (H < 1) fail(ax + ".hidden", std::to_string(H), range);
    w[a].hidden = static_cast<int>(H);
    auto numbers = [&](const char* key, long count, const std::string& count_text) {
      const nlohmann::json& v = member(key);
      const std::string name = ax + "." + key;
      if (!v.is_array() || static_cast<long>(v.size()) != count)
        fail(name, describe_json(v), "an array of " + count_text + " = " + std::to_string(count) + " numbers");
      std::vector<double> out(static_cast<std::size_t>(count));
      for (long i = 0; i < count; ++i) {
        const nlohmann::json& e = v[static_cast<std::size_t>(i)];
        if (!e.is_number() || !std::isfinite(e.get<double>())) fail(name + "[" + std::to_string(i) + "]", describe_json(e), "a finite number");
        out[static_cast<std::size_t>(i)] = e.get<double>();
      }
      return out;
    };
    w[a].w1 = numbers("w1", 3 * H, "3 x hidden");
    w[a].b1 = numbers("b1", H, "hidden");
    w[a].w2 = numbers("w2", H, "hidden");
    const nlohmann::json& b2 = member("b2");
    if (!b2.is_number() || !std::isfinite(b2.get<double>())) fail(ax + ".b2", describe_json(b2), "a finite number");
    w[a].b2 = b2.get<double>();
  }
  return w;
}

std::string read_text_file(const std::filesystem::path& p, const std::string& what) {
  return read_input_or_throw(p, what, kMaxTextFileBytes);
}

std::string read_csv_file(const std::filesystem::path& p, const std::string& what) {
  return read_input_or_throw(p, what, kMaxCsvFileBytes);
}

std::string sha256_hex(const std::string& data) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  EVP_Digest(data.data(), data.size(), md, &len, EVP_sha256(), nullptr);
  std::ostringstream o;
  for (unsigned int i = 0; i < len; ++i) o << std::hex << std::setw(2) << std::setfill('0') << static_cast<int>(md[i]);
  return o.str();
}

}  // namespace quadtune
