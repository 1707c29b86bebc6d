#include "experiments/workflows/tune_record.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <chrono>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <stdexcept>

#include "experiments/io/config_error.h"
#include "experiments/io/input_file.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/version.h"
#include "experiments/workflows/verify_run.h"

namespace quadtune {
namespace fs = std::filesystem;

namespace tune_record_detail {

const std::string kMagic = "quadtune-tune-record 1 ";
constexpr std::size_t kCheckDigits = 16;

void append_hex(std::string& out, double v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::hex);
  out.append(buf, r.ptr);
}

void append_hex_list(std::string& out, std::span<const double> v) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i) out += ',';
    append_hex(out, v[i]);
  }
}

bool parse_hex(std::string_view s, double& v) {
  if (s.empty()) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v, std::chars_format::hex);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool parse_hex_list(std::string_view s, std::size_t n, std::vector<double>& v) {
  v.clear();
  if (s.empty()) return n == 0;
  for (auto f : split_text(s, ',')) {
    double d;
    if (!parse_hex(f, d)) return false;
    v.push_back(d);
  }
  return n == std::string_view::npos || v.size() == n;
}

// Why `line` (without its newline) is not evaluation `index` of the record ("" when it is).
std::string parse_line(std::string_view line, long index, std::size_t n_params, std::size_t n_terms,
                       bool residuals, std::size_t n_constraints, RecordedEvaluation& e) {
  const std::size_t cut = line.rfind(';');
  if (cut == std::string_view::npos || line.size() - cut - 1 != kCheckDigits ||
      sha256_hex(std::string(line.substr(0, cut))).compare(0, kCheckDigits, line.substr(cut + 1)) != 0)
    return "its check does not match its content";
  const auto f = split_text(line.substr(0, cut), ';');
  const std::size_t fields = n_constraints > 0 ? 8 : 7;
  if (f.size() != fields)
    return "expected " + std::to_string(fields + 1) + " fields separated by ';', found " +
           std::to_string(f.size() + 1);
  if (f[0] != std::to_string(index + 1)) return "expected evaluation " + std::to_string(index + 1);
  long nd = -1;
  const auto r = std::from_chars(f[3].data(), f[3].data() + f[3].size(), nd);
  if (r.ec != std::errc() || r.ptr != f[3].data() + f[3].size() || nd < 0) return "bad n_diverged";
  e.eval.n_diverged = nd;
  if (!parse_hex_list(f[1], n_params, e.x)) return "expected " + std::to_string(n_params) + " parameters";
  if (!parse_hex(f[2], e.eval.cost)) return "bad cost";
  if (!parse_hex_list(f[4], n_terms, e.terms)) return "expected " + std::to_string(n_terms) + " terms";
  e.validation_cost.reset();
  if (!f[5].empty()) {
    double v;
    if (!parse_hex(f[5], v)) return "bad validation cost";
    e.validation_cost = v;
  }
  if (!parse_hex_list(f[6], residuals ? std::string_view::npos : 0, e.eval.residuals) ||
      (residuals && e.eval.residuals.empty()))
    return residuals ? "expected residuals (a Ceres stage)" : "expected no residuals";
  if (n_constraints > 0 && !parse_hex_list(f[7], n_constraints, e.eval.constraints))
    return "expected " + std::to_string(n_constraints) + " constraint violations";
  return "";
}

}  // namespace tune_record_detail
namespace trd = tune_record_detail;

namespace {
// The experiments' names in the training set's order, the second of a name "name#2" and so on:
// two files may share an [experiment] name, and each must be told apart.
std::vector<std::string> unique_experiment_names(const TuneSetup& s) {
  std::vector<std::string> out;
  std::map<std::string, int> seen;
  for (const auto& e : s.experiments) {
    const int k = ++seen[e.name];
    out.push_back(k == 1 ? e.name : e.name + "#" + std::to_string(k));
  }
  return out;
}
}  // namespace

nlohmann::json tune_fingerprint(const TuneSetup& s) {
  nlohmann::json j;
  j["tool"] = {{"version", kVersion}, {"git_commit", kGitCommit}};
  // Each experiment's configuration by its unique name, and their order (the training set's).
  const std::vector<std::string> names = unique_experiment_names(s);
  nlohmann::json ex = nlohmann::json::object();
  std::string ex_order;
  for (std::size_t i = 0; i < names.size(); ++i) {
    ex[names[i]] = s.experiments[i].config_sha256;
    ex_order += (i ? "," : "") + names[i];
  }
  j["experiment"] = ex;
  j["experiment_order"] = ex_order;
  // One entry per key (a refusal names each changed or missing key once) and their order (x's).
  nlohmann::json params = nlohmann::json::object();
  std::string order;
  for (const auto& p : s.problem.params) {
    params[p.key.name()] = number_text(p.lo) + ":" + number_text(p.hi) + (p.log ? ":log" : ":linear") +
                           ", start " + number_text(p.start);
    order += (order.empty() ? "" : ",") + p.key.name();
  }
  j["parameters"] = params;
  j["parameter_order"] = order;
  nlohmann::json terms = nlohmann::json::array();
  for (const auto& t : s.problem.objective.terms)
    terms.push_back(
        {{"channel", kChannelNames[t.channel]}, {"metric", kMetricNames[t.metric]}, {"weight", t.weight}});
  const ObjectiveOptions& o = s.problem.objective;
  j["objective"] = {{"terms", terms},
                    {"aggregate", std::string(to_string(o.aggregation))},
                    {"std_weight", o.std_weight},
                    {"cvar_level", o.cvar_level}};
  const TuneSettings& t = s.settings;
  j["training"] = {{"seed_first", t.train_seed_first},
                   {"seed_count", t.train_seed_count},
                   {"mass_factors", t.mass_factors}};
  j["validation"] = {{"seed_first", t.validation_seed_first}, {"seed_count", t.validation_seed_count}};
  j["algorithm"] = t.algorithm;
  j["local_algorithm"] = t.local_algorithm;
  j["search_seed"] = t.seed;
  // Only when given, so that an unconstrained search keeps its fingerprint.
  if (!s.problem.constraints.empty()) {
    nlohmann::json c = nlohmann::json::array();
    for (const Constraint& k : s.problem.constraints) c.push_back(k.describe());
    j["constraints"] = c;
  }
  return j;
}

nlohmann::json tune_resolved(const TuneSetup& s) {
  const std::vector<std::string> names = unique_experiment_names(s);
  nlohmann::json r = nlohmann::json::object();
  for (std::size_t i = 0; i < names.size(); ++i) r[names[i]] = s.experiments[i].resolved;
  return r;
}

bool record_residuals(const TuneSetup& s) {
  return s.settings.algorithm == "ceres" || s.settings.local_algorithm == "ceres";
}

std::string record_header(const std::string& sha256) { return trd::kMagic + sha256 + "\n"; }

std::string record_line(const TuneEvaluation& e, bool with_residuals) {
  std::string l = std::to_string(e.search.index + 1) + ';';
  trd::append_hex_list(l, e.search.x);
  l += ';';
  trd::append_hex(l, e.search.eval.cost);
  l += ';' + std::to_string(e.search.eval.n_diverged) + ';';
  trd::append_hex_list(l, e.terms);
  l += ';';
  if (e.validation_cost) trd::append_hex(l, *e.validation_cost);
  l += ';';
  if (with_residuals) trd::append_hex_list(l, e.search.eval.residuals);
  if (!e.search.eval.constraints.empty()) {
    l += ';';
    trd::append_hex_list(l, e.search.eval.constraints);
  }
  return l + ';' + sha256_hex(l).substr(0, trd::kCheckDigits) + '\n';
}

std::vector<RecordedEvaluation> parse_record(const std::string& text, const std::string& sha256,
                                             std::size_t n_params, std::size_t n_terms, bool residuals,
                                             const fs::path& file, bool torn_tail_ok,
                                             std::size_t* complete_bytes, std::size_t n_constraints) {
  const std::string header = record_header(sha256);
  if (text.compare(0, header.size(), header) != 0)
    throw ConfigError("--resume: " + file.string() + ": its header is not that of this search's record (\"" +
                      header.substr(0, header.size() - 1) + "\"); run without --resume to start afresh");
  std::vector<RecordedEvaluation> out;
  std::size_t pos = header.size();
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    const bool last = nl == std::string::npos || nl + 1 == text.size();
    RecordedEvaluation e;
    const std::string why =
        nl == std::string::npos
            ? "no end of line"
            : trd::parse_line(std::string_view(text).substr(pos, nl - pos), static_cast<long>(out.size()),
                              n_params, n_terms, residuals, n_constraints, e);
    if (!why.empty()) {
      if (last && torn_tail_ok) break;  // the line a kill cut short
      throw ConfigError("--resume: " + file.string() + ": line " + std::to_string(out.size() + 2) + ": " +
                        why +
                        "; the record was altered or is not this search's. Run without --resume to start "
                        "afresh");
    }
    out.push_back(std::move(e));
    pos = nl + 1;
  }
  if (complete_bytes) *complete_bytes = pos;
  return out;
}

// ---------------------------------------------------------------------------------------------
// The checkpoint

fs::path TuneCheckpoint::dir_for(const fs::path& out) { return Checkpoint::dir_for(out); }

TuneCheckpoint TuneCheckpoint::create(const fs::path& out, const nlohmann::json& info,
                                      const std::string& record, std::size_t lines) {
  TuneCheckpoint c;
  c.dir_ = dir_for(out);
  if (const std::string why = unsafe_parent(c.dir_.parent_path()); !why.empty()) throw OutputFolderError(why);
  std::error_code ec;
  if (fs::exists(fs::symlink_status(c.dir_))) {
    // Ours only: a real folder of this user's holding the checkpoint's files (and the temporary
    // files of AtomicFile a kill leaves), never a folder of the user's that has the name.
    std::vector<fs::path> leftovers;  // temporary files of writes a kill cut short
    if (!is_own_resume_folder(c.dir_, {"fingerprint.json", kTuneRecordFile},
                              {"fingerprint.json", kTuneRecordFile}, &leftovers))
      throw OutputFolderError(
          c.dir_.string() +
          ": exists and is not a tune checkpoint of this user (it may only hold "
          "fingerprint.json and evaluations.txt); refusing to replace it (move it away or "
          "choose another --out)");
    for (const auto& f : leftovers) fs::remove(f, ec);
  } else if (::mkdir(c.dir_.c_str(), 0700) != 0) {
    throw std::runtime_error(sys_error(c.dir_.string() + ": cannot create the checkpoint folder"));
  }
  // The record first, then the fingerprint: a kill in between leaves the old fingerprint with a
  // record whose header names the new one, which --resume refuses rather than misreads.
  const fs::path rec = c.dir_ / kTuneRecordFile;
  write_text_atomic(rec, record);
  write_text_atomic(c.dir_ / "fingerprint.json", info.dump(2) + "\n");
  fsync_dir(c.dir_);
  fsync_dir(c.dir_.parent_path());
  c.fd_ = ::open(rec.c_str(), O_WRONLY | O_APPEND | O_NOFOLLOW | O_CLOEXEC);
  c.synced_ = std::chrono::steady_clock::now();
  if (c.fd_ < 0) throw std::runtime_error(sys_error(rec.string() + ": cannot open the checkpoint"));
  // Where each line ends, to cut the record back to a prefix.
  std::size_t pos = record.find('\n') + 1;
  c.ends_.push_back(pos);
  for (std::size_t i = 0; i < lines; ++i) {
    pos = record.find('\n', pos) + 1;
    c.ends_.push_back(pos);
  }
  return c;
}

TuneCheckpoint::TuneCheckpoint(TuneCheckpoint&& o) noexcept
    : dir_(std::move(o.dir_)), fd_(o.fd_), ends_(std::move(o.ends_)), synced_(o.synced_) {
  o.fd_ = -1;
}

TuneCheckpoint::~TuneCheckpoint() {
  if (fd_ >= 0) ::close(fd_);
}

void TuneCheckpoint::put(long index, const std::string& line) {
  const fs::path rec = dir_ / kTuneRecordFile;
  const auto k = static_cast<std::size_t>(index);
  if (k + 1 < ends_.size()) {
    if (::ftruncate(fd_, static_cast<off_t>(ends_[k])) != 0)
      throw std::runtime_error(sys_error(rec.string() + ": cannot cut the record"));
    ends_.resize(k + 1);
  }
  write_all(fd_, line, rec);
  ends_.push_back(ends_.back() + line.size());
  const auto now = std::chrono::steady_clock::now();
  if (now - synced_ >= kSyncInterval) {
    if (::fdatasync(fd_) != 0) throw std::runtime_error(sys_error(rec.string() + ": flush failed"));
    synced_ = now;
  }
}

void TuneCheckpoint::remove() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
  std::error_code ec;
  fs::remove_all(dir_, ec);
  fsync_dir(dir_.parent_path());
}

// ---------------------------------------------------------------------------------------------
// --resume

namespace {

struct Loaded {
  std::vector<RecordedEvaluation> evaluations;
  std::string text;  // header and complete lines
  long budget = 0;
  bool finished = false;
  std::string source;
  fs::path file;
};

struct Expected {
  nlohmann::json fingerprint, resolved;
  std::string sha256;
  std::size_t n_params = 0, n_terms = 0, n_constraints = 0;
  bool residuals = false;
};

nlohmann::json read_json(const fs::path& p, const std::string& what) {
  try {
    return nlohmann::json::parse(read_bytes(p));
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError("--resume: " + p.string() + ": not " + what + " (" + e.what() +
                      "); run without --resume to start afresh");
  }
}

// The checkpoint beside `out`; nullopt when there is none (or a kill cut its creation short).
std::optional<Loaded> read_checkpoint(const fs::path& out, const Expected& x) {
  const fs::path dir = TuneCheckpoint::dir_for(out), fp = dir / "fingerprint.json",
                 rec = dir / kTuneRecordFile;
  if (!fs::exists(fs::symlink_status(dir))) return std::nullopt;
  const bool fp_there = fs::exists(fs::symlink_status(fp)), rec_there = fs::exists(fs::symlink_status(rec));
  if (!owned_by_user(dir, true) || (fp_there && !owned_by_user(fp, false)) ||
      (rec_there && !owned_by_user(rec, false)))
    throw ConfigError("--resume: " + dir.string() +
                      ": not a tune checkpoint of this user (a real folder holding fingerprint.json and " +
                      kTuneRecordFile + ", not links); run without --resume to start afresh");
  if (!fp_there || !rec_there) return std::nullopt;
  const nlohmann::json saved = read_json(fp, "a tune checkpoint");
  if (!saved.is_object() || !saved.contains("sha256") || !saved.contains("fingerprint") ||
      !saved.contains("budget") || !saved["budget"].is_number_integer())
    throw ConfigError("--resume: " + fp.string() +
                      ": not a tune checkpoint; run without --resume to start afresh");
  if (saved["sha256"] != x.sha256)
    throw ConfigError("--resume: the checkpoint " + dir.string() + " was made by a different search: " +
                      fingerprint_difference(saved["fingerprint"], x.fingerprint,
                                             saved.value("resolved", nlohmann::json()), x.resolved) +
                      ". Run with the original settings and --resume, or without --resume to start afresh");
  Loaded l;
  l.text = read_bytes(rec);
  std::size_t complete = 0;
  l.evaluations = parse_record(l.text, x.sha256, x.n_params, x.n_terms, x.residuals, rec, true, &complete,
                               x.n_constraints);
  l.text.resize(complete);
  l.budget = saved["budget"].get<long>();
  l.source = "checkpoint";
  l.file = rec;
  return l;
}

// The record of the tune result in `out`; nullopt when `out` holds no result.
std::optional<Loaded> read_output(const fs::path& out, const TuneSetup& s, const Expected& x) {
  const fs::path mp = out / "manifest.json", rec = out / kTuneRecordFile;
  if (!fs::exists(mp)) return std::nullopt;
  const nlohmann::json m = read_json(mp, "a result's manifest");
  if (!m.is_object() || !m.contains("tune") || !m["tune"].is_object())
    throw ConfigError("--resume: " + out.string() + " holds the result of another command (" +
                      (m.is_object() ? m.value("command", std::string("unknown")) : std::string("unknown")) +
                      "), not of quadtune tune, and no checkpoint is beside it");
  const nlohmann::json& t = m["tune"];
  if (!t.contains("fingerprint_sha256") || !fs::exists(rec))
    throw ConfigError("--resume: " + out.string() + " holds a tune result without its record (" +
                      kTuneRecordFile +
                      "; written since tune --resume exists); run without --resume to start afresh");
  if (t["fingerprint_sha256"] != x.sha256) {
    // The manifest keeps the first experiment's resolved configuration ("config"): by key when
    // that is the only one.
    nlohmann::json then = nullptr, now = nullptr;
    if (s.experiments.size() == 1 && m.contains("config")) {
      then = {{s.experiments.front().name, m["config"]}};
      now = x.resolved;
    }
    throw ConfigError(
        "--resume: " + out.string() + " holds a tune search with different settings: " +
        fingerprint_difference(t.value("fingerprint", nlohmann::json::object()), x.fingerprint, then, now) +
        "; run without --resume to replace it");
  }
  Loaded l;
  l.text = read_bytes(rec);
  l.evaluations = parse_record(l.text, x.sha256, x.n_params, x.n_terms, x.residuals, rec, false, nullptr,
                               x.n_constraints);
  l.budget = t.value("budget", 0L);
  l.finished = !t.value("interrupted", true) && !t.value("time_limit_reached", true);
  l.source = "output folder";
  l.file = rec;
  return l;
}

void set_budget(TuneSetup& s, long budget) {
  s.settings.budget = budget;
  s.problem.search.budget = budget;
}

}  // namespace

TuneResume prepare_tune_resume(TuneSetup& s, const fs::path& out, bool resume, bool budget_given) {
  Expected x;
  x.fingerprint = tune_fingerprint(s);
  x.sha256 = sha256_hex(x.fingerprint.dump());
  x.resolved = tune_resolved(s);
  x.n_params = s.problem.params.size();
  x.n_terms = s.problem.objective.terms.size();
  x.n_constraints = s.problem.constraints.size();
  x.residuals = record_residuals(s);
  TuneResume r;
  r.fingerprint = x.fingerprint;
  r.fingerprint_sha256 = x.sha256;
  std::string text = record_header(x.sha256);
  std::size_t lines = 0;
  const fs::path ck = TuneCheckpoint::dir_for(out);
  if (resume) {
    std::optional<Loaded> l = read_checkpoint(out, x);
    if (!l) l = read_output(out, s, x);
    if (!l) {
      r.note = "--resume: no record of a search for " + out.string() + "; starting afresh";
    } else {
      const long n = static_cast<long>(l->evaluations.size());
      if (!budget_given) set_budget(s, l->budget);
      if (s.settings.budget < n)
        throw ConfigError("--budget " + std::to_string(s.settings.budget) + ": the record " +
                          l->file.string() + " holds " + std::to_string(n) +
                          " evaluations; a resumed search continues it, expected --budget >= " +
                          std::to_string(n) + " (or run without --resume, into another --out)");
      if (l->finished && s.settings.budget == l->budget) {
        r.already_complete = true;
        r.note = out.string() + ": already complete (" + std::to_string(n) + " evaluations, budget " +
                 std::to_string(l->budget) + "); nothing to resume (a larger --budget extends it)";
        return r;
      }
      r.note = "resuming from " + l->file.string() + ": " + std::to_string(n) +
               " evaluations recorded, budget " + std::to_string(s.settings.budget);
      text = std::move(l->text);
      lines = l->evaluations.size();
      r.replay = std::move(l->evaluations);
      r.source = l->source;
    }
  } else if (fs::exists(fs::symlink_status(ck))) {
    r.note = "starting afresh; discarding the checkpoint " + ck.string() +
             " of an interrupted search (--resume continues it)";
  }
  const nlohmann::json info = {{"fingerprint", x.fingerprint},
                               {"sha256", x.sha256},
                               {"budget", s.settings.budget},
                               {"resolved", x.resolved}};
  r.checkpoint.emplace(TuneCheckpoint::create(out, info, text, lines));
  return r;
}

nlohmann::json tune_record_manifest(const TuneResume& r, const TuneResult& result) {
  return {{"fingerprint", r.fingerprint},
          {"fingerprint_sha256", r.fingerprint_sha256},
          {"resume",
           {{"source", r.source.empty() ? "none" : r.source}, {"replayed_evaluations", result.replayed}}}};
}

}  // namespace quadtune
