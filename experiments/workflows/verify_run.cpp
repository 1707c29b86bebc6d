#include "experiments/workflows/verify_run.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <exception>
#include <fstream>
#include <future>
#include <map>
#include <set>
#include <sstream>
#include <type_traits>

#include <fcntl.h>
#include <omp.h>
#include <unistd.h>

#include "experiments/workflows/settings.h"
#include "experiments/io/output.h"
#include "experiments/io/plot.h"
#include "experiments/version.h"
#include "sim/keys.h"
#include "sim/rng.h"

namespace quadtune {
namespace fs = std::filesystem;
namespace {

std::string full(double v) { return number_text(v); }

std::string g(double v, int precision = 4) {
  if (std::isnan(v)) return "nan";
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.*g", precision, v);
  return buf;
}

// A percentage for the tables: two decimals, or two significant digits below 0.1 (never "-0.00").
std::string pct(double v) {
  if (std::isnan(v)) return "nan";
  char buf[48];
  if (v != 0.0 && std::abs(v) < 0.1) std::snprintf(buf, sizeof buf, "%.2g", v);
  else std::snprintf(buf, sizeof buf, "%.2f", v);
  return buf;
}

std::string ctrl_name(const VerifySetup& s, int j) { return std::string(to_string(s.settings.controllers[static_cast<std::size_t>(j)])); }

std::string join(const std::vector<std::string>& v, const std::string& sep) {
  std::string o;
  for (std::size_t i = 0; i < v.size(); ++i) o += (i ? sep : "") + v[i];
  return o;
}

std::string ci_name(CiMethod m) { return m == CiMethod::kT ? "t" : m == CiMethod::kBca ? "bca" : "both"; }

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Setup

VerifySetup make_verify_setup(const VerifyRequest& r) {
  VerifySetup s;
  // The [verify] section and the experiment name come from the file as --set and --params leave it.
  const Experiment first = load_checked_experiment(r.experiment, r.set, r.params);
  CampaignSettings& c = s.settings;
  c = read_verify_settings(first);

  if (r.controllers) {
    c.controllers.clear();
    for (const auto& list : *r.controllers)
      for (const auto& name : split_commas(list)) {
        const auto k = controller_kind_from_string(name);
        if (!k) throw ConfigError("--controllers: found \"" + name + "\", expected a comma-separated list of " + controller_names_text());
        if (std::find(c.controllers.begin(), c.controllers.end(), *k) != c.controllers.end())
          throw ConfigError("--controllers: \"" + name + "\" given twice; each controller flies once");
        c.controllers.push_back(*k);
      }
  }
  auto in = [](long lo, long hi) { return "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]"; };
  if (r.runs) {
    if (*r.runs < kMinRuns || *r.runs > kMaxRuns)
      throw ConfigError("--runs: found " + std::to_string(*r.runs) + ", expected " + in(kMinRuns, kMaxRuns));
    c.runs = *r.runs;
  }
  if (r.batch) {
    if (*r.batch < kMinBatch || *r.batch > kMaxBatch)
      throw ConfigError("--batch: found " + std::to_string(*r.batch) + ", expected " + in(kMinBatch, kMaxBatch));
    c.batch = *r.batch;
  }
  if (r.seed) {
    if (*r.seed < 0) throw ConfigError("--seed: found " + std::to_string(*r.seed) + ", expected an integer >= 0");
    c.seed = static_cast<std::uint64_t>(*r.seed);
  }
  if (r.ci) {
    if (*r.ci == "t") c.ci = CiMethod::kT;
    else if (*r.ci == "bca") c.ci = CiMethod::kBca;
    else if (*r.ci == "both") c.ci = CiMethod::kBoth;
    else throw ConfigError("--ci: found \"" + *r.ci + "\", expected t, bca or both");
  }
  if (r.confidence) {
    if (!(*r.confidence > 0.0 && *r.confidence < 1.0))
      throw ConfigError("--confidence: found " + full(*r.confidence) + ", expected a number in (0, 1), e.g. 0.95");
    c.confidence = *r.confidence;
  }
  if (r.until_halfwidth) {
    if (!(std::isfinite(*r.until_halfwidth) && *r.until_halfwidth > 0.0))
      throw ConfigError("--until-halfwidth: found " + full(*r.until_halfwidth) + ", expected a number > 0 (a fraction of |mean|, e.g. 0.05)");
    if (!r.max_runs)
      throw ConfigError("--until-halfwidth: found " + full(*r.until_halfwidth) +
                        " without --max-runs; allowed: --until-halfwidth X --max-runs N (N >= --runs), which bounds the campaign");
    c.until_halfwidth = *r.until_halfwidth;
  }
  if (r.max_runs) {
    if (!r.until_halfwidth)
      throw ConfigError("--max-runs: found " + std::to_string(*r.max_runs) + " without --until-halfwidth; allowed only with --until-halfwidth X");
    if (*r.max_runs > kMaxRuns)
      throw ConfigError("--max-runs: found " + std::to_string(*r.max_runs) + ", expected " + in(kMinRuns, kMaxRuns));
    if (*r.max_runs < c.runs)
      throw ConfigError("--max-runs: found " + std::to_string(*r.max_runs) + ", expected an integer >= the runs (" + std::to_string(c.runs) + ")");
    c.max_runs = *r.max_runs;
  }
  std::string err;
  if (!c.IsValid(&err)) throw ConfigError("verify: " + err);

  // --params-for CONTROLLER=FILE, each for a controller of the campaign.
  s.params_for.assign(c.controllers.size(), {});
  std::vector<std::string> names;
  for (auto k : c.controllers) names.emplace_back(to_string(k));
  for (const auto& pf : r.params_for) {
    const auto eq = pf.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == pf.size())
      throw ConfigError("--params-for: found \"" + pf + "\", expected CONTROLLER=FILE, e.g. fel=results/tune/conical-fel-seed1/best.toml");
    const std::string name = pf.substr(0, eq);
    const auto it = std::find(names.begin(), names.end(), name);
    if (it == names.end())
      throw ConfigError("--params-for: found controller \"" + name + "\" (" + pf + "), which is not in --controllers; allowed: " + join(names, ", "));
    const std::size_t j = static_cast<std::size_t>(it - names.begin());
    if (!s.params_for[j].empty()) throw ConfigError("--params-for: controller \"" + name + "\" given twice");
    s.params_for[j] = pf.substr(eq + 1);
  }

  for (long i : r.save_timeseries) {
    if (i < 0 || i >= c.runs)
      throw ConfigError("--save-timeseries: found " + std::to_string(i) + ", expected run indices in [0, " + std::to_string(c.runs - 1) +
                        "] (the campaign flies runs 0.." + std::to_string(c.runs - 1) + ")");
  }
  s.save_timeseries = r.save_timeseries;
  std::sort(s.save_timeseries.begin(), s.save_timeseries.end());
  s.save_timeseries.erase(std::unique(s.save_timeseries.begin(), s.save_timeseries.end()), s.save_timeseries.end());

  // One base per controller: --set and experiment.controller, --params then its --params-for file.
  for (std::size_t j = 0; j < c.controllers.size(); ++j) {
    std::vector<std::string> over = r.set;
    over.push_back("experiment.controller=\"" + names[j] + "\"");
    std::vector<fs::path> params = r.params;
    if (!s.params_for[j].empty()) params.push_back(s.params_for[j]);
    s.experiments.push_back(load_checked_experiment(r.experiment, over, params));
    s.bases.push_back(s.experiments.back().scenario);
    // Every run's scenario is valid when run 0's is: the draws only set the seed, a mass factor
    // > 0 and a weight-change time, which IsValid accepts at any finite value.
    const Scenario probe = run_scenario(c, s.bases.back(), draw_run(c, s.bases.back(), 0));
    if (!probe.IsValid(&err)) throw ConfigError(r.experiment.string() + " (controller " + names[j] + "): " + err);
  }

  s.out = r.out.empty() ? fs::path("results") / "verify" / (first.name + "-seed" + std::to_string(c.seed)) : r.out;
  s.fingerprint = fingerprint_of(s);
  s.fingerprint_sha256 = sha256_hex(s.fingerprint.dump());
  return s;
}

nlohmann::json fingerprint_of(const VerifySetup& s) {
  const CampaignSettings& c = s.settings;
  nlohmann::json j;
  j["tool"] = {{"version", kVersion}, {"git_commit", kGitCommit}};
  nlohmann::json ex = nlohmann::json::object();
  for (std::size_t i = 0; i < s.experiments.size(); ++i) ex[ctrl_name(s, static_cast<int>(i))] = s.experiments[i].config_sha256;
  j["experiment"] = ex;
  std::vector<std::string> names;
  for (auto k : c.controllers) names.emplace_back(to_string(k));
  nlohmann::json mass = {{"kind", c.mass.kind == MassDistribution::Kind::kList      ? "list"
                                  : c.mass.kind == MassDistribution::Kind::kUniform ? "uniform"
                                                                                    : "normal"}};
  if (c.mass.kind == MassDistribution::Kind::kList) mass["list"] = c.mass.list;
  else mass.update({{"lo", c.mass.lo}, {"hi", c.mass.hi}});
  if (c.mass.kind == MassDistribution::Kind::kNormal) mass.update({{"mean", c.mass.mean}, {"std", c.mass.std}});
  j["campaign"] = {
      {"controllers", names},
      {"runs", c.runs},
      {"seed", c.seed},
      {"mass", mass},
      {"weight_change_time", c.weight_change_time.uniform ? nlohmann::json{c.weight_change_time.lo, c.weight_change_time.hi}
                                                          : nlohmann::json("experiment")},
      {"noise", c.noise},
      {"noise_scale", c.noise_scale},
      {"disturbances", c.disturbances},
      {"confidence", c.confidence},
      {"ci", ci_name(c.ci)},
      {"bootstrap_resamples", c.bootstrap_resamples},
      {"batch", c.batch},
      {"until_halfwidth", c.until_halfwidth},
      {"max_runs", c.max_runs},
  };
  return j;
}

std::string fingerprint_difference(const nlohmann::json& then, const nlohmann::json& now) {
  const nlohmann::json a = then.flatten(), b = now.flatten();
  std::set<std::string> keys;
  for (auto it = a.begin(); it != a.end(); ++it) keys.insert(it.key());
  for (auto it = b.begin(); it != b.end(); ++it) keys.insert(it.key());
  std::vector<std::string> diffs;
  for (const auto& k : keys) {
    const bool ina = a.contains(k), inb = b.contains(k);
    if (ina && inb && a[k] == b[k]) continue;
    std::string name = k.substr(1);
    std::replace(name.begin(), name.end(), '/', '.');
    std::string what = name + ": " + (ina ? a[k].dump() : std::string("(absent)")) + " then, " + (inb ? b[k].dump() : std::string("(absent)")) + " now";
    if (name.rfind("experiment.", 0) == 0)
      what += " (the resolved configuration of " + name.substr(11) + ": the experiment file, --params, --params-for or --set changed)";
    diffs.push_back(what);
  }
  if (diffs.size() > 6) {
    const std::size_t more = diffs.size() - 6;
    diffs.resize(6);
    diffs.push_back("and " + std::to_string(more) + " more");
  }
  return join(diffs, "; ");
}

// ---------------------------------------------------------------------------------------------
// Records as bytes

namespace {
template <class T>
void put(std::string& out, T v) {
  static_assert(std::is_trivially_copyable_v<T>);
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}
template <class T>
T take(const char*& p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  p += sizeof(T);
  return v;
}
static_assert(std::endian::native == std::endian::little, "the checkpoint format is little-endian");
}  // namespace

std::string serialize_records(std::span<const RunRecord> records) {
  std::string out;
  out.reserve(records.size() * kRecordBytes);
  for (const auto& r : records) {
    put<std::int64_t>(out, r.draw.run);
    put<std::uint64_t>(out, r.draw.seed);
    put<double>(out, r.draw.mass_factor);
    put<double>(out, r.draw.weight_change_time);
    put<std::int32_t>(out, r.controller);
    put<std::int32_t>(out, r.status == RunStatus::kOk ? 0 : 1);
    put<double>(out, r.t_end);
    put<std::int64_t>(out, r.metrics.rows);
    for (const auto& ch : r.metrics.channel)
      for (double v : {ch.rmse, ch.mae, ch.iae, ch.ise, ch.itae, ch.itse, ch.iac}) put<double>(out, v);
  }
  return out;
}

std::vector<RunRecord> deserialize_records(const std::string& bytes) {
  if (bytes.size() % kRecordBytes != 0)
    throw std::runtime_error("run records: " + std::to_string(bytes.size()) + " bytes is not a whole number of records");
  std::vector<RunRecord> out(bytes.size() / kRecordBytes);
  const char* p = bytes.data();
  for (auto& r : out) {
    r.draw.run = take<std::int64_t>(p);
    r.draw.seed = take<std::uint64_t>(p);
    r.draw.mass_factor = take<double>(p);
    r.draw.weight_change_time = take<double>(p);
    r.controller = take<std::int32_t>(p);
    r.status = take<std::int32_t>(p) == 0 ? RunStatus::kOk : RunStatus::kDiverged;
    r.t_end = take<double>(p);
    r.metrics.rows = take<std::int64_t>(p);
    for (auto& ch : r.metrics.channel)
      for (double* v : {&ch.rmse, &ch.mae, &ch.iae, &ch.ise, &ch.itae, &ch.itse, &ch.iac}) *v = take<double>(p);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Checkpoint

namespace {
constexpr std::uint64_t kBlockMagic = 0x3148435441425451ULL;  // "QTBATCH1" little-endian
const std::string kCheckpointMagic = "quadtune-verify-checkpoint 1\n";

std::string sys_error(const std::string& what) { return what + ": " + std::strerror(errno); }

void fsync_dir(const fs::path& d) {
  const int fd = ::open(d.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

void write_all(int fd, const std::string& data, const fs::path& p) {
  std::size_t done = 0;
  while (done < data.size()) {
    const ssize_t n = ::write(fd, data.data() + done, data.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(sys_error(p.string() + ": write failed"));
    }
    done += static_cast<std::size_t>(n);
  }
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream b;
  b << in.rdbuf();
  return b.str();
}
}  // namespace

fs::path Checkpoint::dir_for(const fs::path& out) {
  fs::path d = out;
  if (d.filename().empty()) d = d.parent_path();
  const fs::path parent = d.has_parent_path() ? d.parent_path() : fs::path(".");
  return parent / ("." + d.filename().string() + ".resume");
}

Checkpoint Checkpoint::create(const fs::path& out, const nlohmann::json& fingerprint, const std::string& sha256) {
  Checkpoint c;
  c.dir_ = dir_for(out);
  std::error_code ec;
  fs::remove_all(c.dir_, ec);
  fs::create_directories(c.dir_, ec);
  if (ec) throw std::runtime_error(c.dir_.string() + ": cannot create the checkpoint folder: " + ec.message());
  write_text_atomic(c.dir_ / "fingerprint.json", nlohmann::json{{"fingerprint", fingerprint}, {"sha256", sha256}}.dump(2) + "\n");
  const fs::path rec = c.dir_ / "records.bin";
  const int fd = ::open(rec.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(sys_error(rec.string() + ": cannot create"));
  write_all(fd, kCheckpointMagic + sha256 + "\n", rec);
  const bool ok = ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error(sys_error(rec.string() + ": flush failed"));
  fsync_dir(c.dir_);
  fsync_dir(c.dir_.parent_path());
  return c;
}

std::optional<Checkpoint> Checkpoint::open(const fs::path& out, const nlohmann::json& fingerprint, const std::string& sha256,
                                           std::size_t n_controllers, std::vector<RunRecord>* records) {
  Checkpoint c;
  c.dir_ = dir_for(out);
  const fs::path fp = c.dir_ / "fingerprint.json", rec = c.dir_ / "records.bin";
  if (!fs::is_regular_file(fp) || !fs::is_regular_file(rec)) return std::nullopt;
  nlohmann::json saved;
  try {
    saved = nlohmann::json::parse(slurp(fp));
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError("--resume: " + fp.string() + ": not a verify checkpoint (" + e.what() + "); run without --resume to start afresh");
  }
  if (!saved.is_object() || !saved.contains("sha256") || !saved.contains("fingerprint"))
    throw ConfigError("--resume: " + fp.string() + ": not a verify checkpoint; run without --resume to start afresh");
  if (saved["sha256"] != sha256)
    throw ConfigError("--resume: the checkpoint " + c.dir_.string() + " was made by a different campaign: " +
                      fingerprint_difference(saved["fingerprint"], fingerprint) +
                      ". Run with the original command and --resume, or without --resume to start afresh");
  const std::string bytes = slurp(rec);
  const std::string header = kCheckpointMagic + sha256 + "\n";
  if (bytes.compare(0, header.size(), header) != 0)
    throw ConfigError("--resume: " + rec.string() + ": its header does not match fingerprint.json; run without --resume to start afresh");
  std::size_t pos = header.size();
  records->clear();
  long next = 0;
  for (;;) {
    constexpr std::size_t kHead = 8 * 4;
    if (bytes.size() - pos < kHead) break;
    const char* p = bytes.data() + pos;
    const auto magic = take<std::uint64_t>(p);
    const auto first = take<std::int64_t>(p), last = take<std::int64_t>(p), n = take<std::int64_t>(p);
    if (magic != kBlockMagic || first != next || last <= first || n != (last - first) * static_cast<std::int64_t>(n_controllers)) break;
    const std::size_t payload = static_cast<std::size_t>(n) * kRecordBytes;
    if (bytes.size() - pos - kHead < payload + 8) break;
    const std::string data = bytes.substr(pos + kHead, payload);
    const char* q = bytes.data() + pos + kHead + payload;
    if (take<std::uint64_t>(q) != fnv1a64(data)) break;
    auto batch = deserialize_records(data);
    records->insert(records->end(), batch.begin(), batch.end());
    next = last;
    pos += kHead + payload + 8;
  }
  // Drop a block cut short by a kill, so that the next append follows the last complete one.
  if (pos != bytes.size()) {
    if (::truncate(rec.c_str(), static_cast<off_t>(pos)) != 0) throw std::runtime_error(sys_error(rec.string() + ": cannot truncate"));
  }
  return c;
}

void Checkpoint::append(std::span<const RunRecord> records, long first, long last) {
  const std::string data = serialize_records(records);
  std::string block;
  put<std::uint64_t>(block, kBlockMagic);
  put<std::int64_t>(block, first);
  put<std::int64_t>(block, last);
  put<std::int64_t>(block, static_cast<std::int64_t>(records.size()));
  block += data;
  put<std::uint64_t>(block, fnv1a64(data));
  const fs::path rec = dir_ / "records.bin";
  const int fd = ::open(rec.c_str(), O_WRONLY | O_APPEND | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(sys_error(rec.string() + ": cannot open the checkpoint"));
  try {
    write_all(fd, block, rec);
  } catch (...) {
    ::close(fd);
    throw;
  }
  // fdatasync: the data and the file size reach the disk (the metadata needed to read it back).
  const bool ok = ::fdatasync(fd) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error(sys_error(rec.string() + ": flush failed"));
}

void Checkpoint::remove() {
  std::error_code ec;
  fs::remove_all(dir_, ec);
  fsync_dir(dir_.parent_path());
}

// ---------------------------------------------------------------------------------------------
// The batch loop

int broadcast_int(CampaignComm& comm, int value) {
  if (comm.size() == 1) return value;
  std::string b;
  put<std::int32_t>(b, value);
  comm.broadcast(b);
  const char* p = b.data();
  return take<std::int32_t>(p);
}

CampaignOutcome run_campaign(const VerifySetup& s, std::vector<RunRecord> initial, Checkpoint* checkpoint, CampaignComm& comm,
                             const CampaignHooks& hooks) {
  const auto t0 = std::chrono::steady_clock::now();
  const CampaignSettings& c = s.settings;
  const long nc = static_cast<long>(c.controllers.size());
  const bool root = comm.rank() == 0;
  CampaignOutcome o;
  if (root) {
    o.records = std::move(initial);
    o.resumed_runs = static_cast<long>(o.records.size()) / nc;
  }
  long done = o.resumed_runs;
  const long total = s.max_runs();
  enum : std::int64_t { kEnd = 0, kFly = 1, kAbort = 2 };
  std::exception_ptr failure;
  std::future<void> pending;  // the checkpoint write of the previous batch
  auto wait_pending = [&] {
    if (!pending.valid()) return;
    const auto c0 = std::chrono::steady_clock::now();
    pending.get();  // rethrows a write error
    o.checkpoint_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
  };
  for (;;) {
    std::int64_t cmd = kEnd, first = 0, last = 0;
    if (root) {
      try {
        if (failure) cmd = kAbort;
        else if (hooks.stop && hooks.stop->load()) o.interrupted = true;
        else if (done < c.runs) {
          cmd = kFly, first = done, last = std::min(done + c.batch, c.runs);
        } else if (c.until_halfwidth > 0.0) {
          // With both methods, the t intervals are tested first: while one of them is too wide
          // the criterion fails whatever the BCa intervals say, and they cost a bootstrap each.
          CampaignSettings t_only = c;
          t_only.ci = CiMethod::kT;
          o.last_check = check_halfwidth(c, summarize(c.ci == CiMethod::kBoth ? t_only : c, o.records, done, hooks.threads), c.until_halfwidth);
          if (c.ci == CiMethod::kBoth && o.last_check->met) o.last_check = check_halfwidth(c, summarize(c, o.records, done, hooks.threads), c.until_halfwidth);
          if (o.last_check->met)
            o.stop_reason = "every interval's half-width < " + g(c.until_halfwidth) + " |mean| after " + std::to_string(done) + " runs (" +
                            std::to_string(o.last_check->cells) + " intervals; widest relative half-width " +
                            g(o.last_check->worst_ratio) + ", " + o.last_check->worst + ")";
          else if (done >= c.max_runs)
            o.stop_reason = "--max-runs " + std::to_string(c.max_runs) + " reached before every half-width was < " + g(c.until_halfwidth) +
                            " |mean| (widest relative half-width " + g(o.last_check->worst_ratio) + ", " + o.last_check->worst + ")";
          else
            cmd = kFly, first = done, last = std::min(done + c.batch, c.max_runs);
        } else {
          o.stop_reason = "the " + std::to_string(c.runs) + " runs asked for were flown";
        }
      } catch (...) {
        failure = std::current_exception();
        cmd = kAbort;
      }
    }
    if (comm.size() > 1) {
      std::string b;
      put(b, cmd);
      put(b, first);
      put(b, last);
      comm.broadcast(b);
      const char* p = b.data();
      cmd = take<std::int64_t>(p), first = take<std::int64_t>(p), last = take<std::int64_t>(p);
    }
    if (cmd == kAbort) {
      if (pending.valid()) pending.wait();
      if (failure) std::rethrow_exception(failure);
      throw std::runtime_error("rank 0 stopped the campaign after an error");
    }
    if (cmd == kEnd) break;
    // This rank's share of the batch: a contiguous block of runs, in rank order.
    const long len = last - first, k = comm.size(), r = comm.rank();
    const long my_first = first + r * len / k, my_last = first + (r + 1) * len / k;
    std::vector<RunRecord> mine = fly_runs(c, s.bases, my_first, my_last, hooks.threads);
    std::vector<RunRecord> batch;
    if (k > 1) {
      const std::string all = comm.gather(serialize_records(mine));
      if (root) batch = deserialize_records(all);
    } else {
      batch = std::move(mine);
    }
    if (root) {
      try {
        if (static_cast<long>(batch.size()) != len * nc) throw std::runtime_error("campaign: a batch came back incomplete");
        if (checkpoint) {
          // The batch is written and flushed while the next one flies; one write at a time, in
          // batch order. A kill loses at most the batches not yet flushed: --resume flies them again.
          wait_pending();
          pending = std::async(std::launch::async, [checkpoint, b = batch, first, last] { checkpoint->append(b, first, last); });
        }
        o.records.insert(o.records.end(), batch.begin(), batch.end());
        done = last;
        if (hooks.progress) hooks.progress(done - o.resumed_runs, total - o.resumed_runs);
      } catch (...) {
        failure = std::current_exception();
      }
    }
  }
  if (root) wait_pending();
  o.runs = done;
  o.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return o;
}

// ---------------------------------------------------------------------------------------------
// Files

void write_runs_csv(const fs::path& path, const VerifySetup& s, std::span<const RunRecord> records, long runs) {
  AtomicFile f(path);
  std::string buf = "run,controller,seed,mass_factor,status,channel,metric,value,weight_change_time,t_end\n";
  const long nc = static_cast<long>(s.settings.controllers.size());
  const auto cells = metric_cells();
  for (long i = 0; i < runs * nc; ++i) {
    const RunRecord& r = records[static_cast<std::size_t>(i)];
    std::string head = std::to_string(r.draw.run) + "," + ctrl_name(s, r.controller) + "," + std::to_string(r.draw.seed) + ",";
    append_number(head, r.draw.mass_factor);
    head += ",";
    head += to_string(r.status);
    head += ",";
    std::string tail = ",";
    append_number(tail, r.draw.weight_change_time);
    tail += ",";
    append_number(tail, r.t_end);
    tail += "\n";
    const bool ok = r.status == RunStatus::kOk;
    for (const auto& cell : cells) {
      buf += head;
      buf += kChannelNames[cell.channel];
      buf += ',';
      buf += kMetricNames[cell.metric];
      buf += ',';
      append_number(buf, ok ? r.metrics.channel[cell.channel][cell.metric] : stats::kNaN);
      buf += tail;
    }
    if (buf.size() > (1u << 20)) {
      f.write(buf);
      buf.clear();
    }
  }
  f.write(buf);
  f.commit();
}

std::string summary_csv(const VerifySetup& s, std::span<const SummaryRow> rows) {
  std::string out = "controller,channel,metric,n,mean,std,ci_low,ci_high,ci_method,confidence\n";
  for (const auto& r : rows) {
    out += ctrl_name(s, r.controller) + ",";
    if (r.metric == kFailureRateMetric) out += "all,failure_rate,";
    else out += std::string(kChannelNames[r.channel]) + "," + std::string(kMetricNames[r.metric]) + ",";
    out += std::to_string(r.n) + ",";
    for (double v : {r.mean, r.std, r.ci_low, r.ci_high}) {
      append_number(out, v);
      out += ',';
    }
    out += r.method;
    out += ',';
    append_number(out, s.settings.confidence);
    out += '\n';
  }
  return out;
}

std::string comparison_csv(const VerifySetup& s, std::span<const ComparisonRow> rows) {
  std::string out = "baseline,candidate,channel,metric,n_pairs,improvement_pct,ci_low,ci_high,p_value\n";
  for (const auto& r : rows) {
    out += ctrl_name(s, r.baseline) + "," + ctrl_name(s, r.candidate) + "," + std::string(kChannelNames[r.cell.channel]) + "," +
           std::string(kMetricNames[r.cell.metric]) + "," + std::to_string(r.result.n_pairs);
    for (double v : {r.result.improvement_pct, r.result.ci_low, r.result.ci_high, r.result.p_value}) {
      out += ',';
      append_number(out, v);
    }
    out += '\n';
  }
  return out;
}

namespace {
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
bool same_metrics(const Metrics& a, const Metrics& b) {
  for (int ch = 0; ch < kNumChannels; ++ch)
    for (int m = 0; m < 7; ++m)
      if (!same_bits(a.channel[ch][m], b.channel[ch][m])) return false;
  return a.rows == b.rows;
}
}  // namespace

void write_timeseries(OutputFolder& folder, const VerifySetup& s, std::span<const RunRecord> records, int threads) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  const long n = static_cast<long>(s.save_timeseries.size()) * nc;
  std::vector<std::string> names(static_cast<std::size_t>(n)), errors(static_cast<std::size_t>(n));
  for (long i = 0; i < n; ++i) {
    const long run = s.save_timeseries[static_cast<std::size_t>(i / nc)];
    names[static_cast<std::size_t>(i)] = "runs/" + std::to_string(run) + "-" + ctrl_name(s, static_cast<int>(i % nc));
    std::error_code ec;
    fs::create_directories(folder.path(names[static_cast<std::size_t>(i)]), ec);
    if (ec) throw std::runtime_error(folder.path(names[static_cast<std::size_t>(i)]).string() + ": cannot create: " + ec.message());
  }
#pragma omp parallel for schedule(dynamic, 1) num_threads(threads > 0 ? threads : omp_get_max_threads())
  for (long i = 0; i < n; ++i) {
    const auto ui = static_cast<std::size_t>(i);
    try {
      const long run = s.save_timeseries[ui / static_cast<std::size_t>(nc)];
      const int j = static_cast<int>(i % nc);
      const RunRecord& rec = records[static_cast<std::size_t>(run * nc + j)];
      TimeseriesCsvSink sink(folder.path(names[ui] + "/timeseries.csv"));
      const RunResult res = simulate(run_scenario(s.settings, s.bases[static_cast<std::size_t>(j)], rec.draw), &sink);
      sink.commit();
      if (res.status != rec.status || !same_metrics(res.metrics, rec.metrics))
        errors[ui] = names[ui] + ": the re-flown run does not reproduce the campaign's metrics (internal error)";
    } catch (const std::exception& e) {
      errors[ui] = names[ui] + ": " + e.what();
    }
  }
  for (const auto& e : errors)
    if (!e.empty()) throw std::runtime_error(e);
  for (const auto& nm : names) folder.add(nm + "/timeseries.csv");
}

namespace {
const char* colour_of(ControllerKind k) {
  switch (k) {
    case ControllerKind::kPid: return "#1f77b4";
    case ControllerKind::kFuzzyPid: return "#ff7f0e";
    case ControllerKind::kFel: return "#2ca02c";
  }
  return "#000000";
}
const char* unit_of(int channel) { return channel <= kChZ ? "m" : "rad"; }

void remove_quietly(const fs::path& p) {
  std::error_code ec;
  fs::remove(p, ec);
}
}  // namespace

FiguresResult draw_verify_figures(const fs::path& dir, const VerifySetup& s, std::span<const RunRecord> records, long runs,
                                std::span<const ComparisonRow> comparisons) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  // metrics.dat: one row per run; column 1 + j * 6 + c + 1 is controller j's RMSE on channel c.
  std::string dat = "# run, then RMSE per controller and channel (quadtune verify); nan = diverged\n";
  for (long r = 0; r < runs; ++r) {
    dat += std::to_string(r);
    for (long j = 0; j < nc; ++j) {
      const RunRecord& rec = records[static_cast<std::size_t>(r * nc + j)];
      for (int ch = 0; ch < kNumChannels; ++ch) {
        dat += ' ';
        append_number(dat, rec.status == RunStatus::kOk ? rec.metrics.channel[ch].rmse : stats::kNaN);
      }
    }
    dat += '\n';
  }
  write_text_atomic(dir / ".metrics.dat", dat);  // a data file for gnuplot only: not an output
  std::string xt;
  for (long j = 0; j < nc; ++j) xt += (j ? ", " : "") + std::string("'") + ctrl_name(s, static_cast<int>(j)) + "' " + std::to_string(j + 1);
  std::string sc = png_terminal("metrics.png", 1200, 760);
  sc += "set termoption noenhanced\nset datafile missing 'nan'\nset style fill solid 0.35 border -1\nset style boxplot outliers pointtype 7\n";
  sc += "set pointsize 0.4\nunset key\nset grid ytics\nset xtics (" + xt + ")\nset xrange [0.4:" + std::to_string(nc) + ".6]\n";
  sc += "set multiplot layout 2,3 title 'RMSE of every run by controller and channel (box: quartiles; whiskers: 1.5 IQR; " +
        std::to_string(runs) + " runs)'\n";
  for (int ch = 0; ch < kNumChannels; ++ch) {
    sc += "set title '" + std::string(kChannelNames[ch]) + "'\nset ylabel 'RMSE (" + unit_of(ch) + ")'\nplot ";
    for (long j = 0; j < nc; ++j) {
      const long col = 2 + j * kNumChannels + ch;
      sc += std::string(j ? ", " : "") + "'.metrics.dat' using (" + std::to_string(j + 1) + "):" + std::to_string(col) +
            " with boxplot lc rgb '" + colour_of(s.settings.controllers[static_cast<std::size_t>(j)]) + "'";
    }
    sc += "\n";
  }
  sc += "unset multiplot\nunset output\nreset\n";
  // Both figures in one gnuplot process (its start-up is most of a figure's cost).
  auto draw = [&](const std::string& script, const std::vector<std::string>& pngs) {
    std::string err = run_gnuplot(dir, script);
    remove_quietly(dir / ".metrics.dat");
    remove_quietly(dir / ".improvements.dat");
    if (!err.empty()) return FiguresResult{join(pngs, ", ") + ": " + err, {}};
    return FiguresResult{"", pngs};
  };
  if (comparisons.empty()) return draw(sc, {"metrics.png"});
  // improvements.dat: one block per pair (gnuplot index), one row per channel: RMSE improvement.
  std::string idat = "# channel index, improvement_pct, ci_low, ci_high of RMSE; one block per (baseline, candidate)\n";
  std::vector<std::pair<int, int>> pairs;
  for (const auto& row : comparisons) {
    if (row.cell.metric != 0) continue;
    if (pairs.empty() || pairs.back() != std::make_pair(row.baseline, row.candidate)) {
      if (!pairs.empty()) idat += "\n\n";
      pairs.emplace_back(row.baseline, row.candidate);
    }
    idat += std::to_string(row.cell.channel + 1) + ' ';
    for (double v : {row.result.improvement_pct, row.result.ci_low, row.result.ci_high}) {
      append_number(idat, v);
      idat += ' ';
    }
    idat.back() = '\n';
  }
  write_text_atomic(dir / ".improvements.dat", idat);
  std::string ct;
  for (int ch = 0; ch < kNumChannels; ++ch) ct += (ch ? ", " : "") + std::string("'") + std::string(kChannelNames[ch]) + "' " + std::to_string(ch + 1);
  std::string is = png_terminal("improvements.png", std::max(500, 420 * static_cast<int>(pairs.size())), 520);
  is += "set termoption noenhanced\nset datafile missing 'nan'\nunset key\nset grid ytics\nset xtics (" + ct + ")\nset xrange [0.5:6.5]\n";
  is += "set ylabel 'RMSE improvement (%), positive = candidate better'\n";
  is += "set multiplot layout 1," + std::to_string(pairs.size()) + " title 'Paired RMSE improvement of candidate over baseline, " +
        g(100 * s.settings.confidence, 3) + " % BCa intervals'\n";
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    is += "set title '" + ctrl_name(s, pairs[p].first) + " -> " + ctrl_name(s, pairs[p].second) + "'\n";
    is += "plot 0 with lines dt 2 lc rgb '#808080', '.improvements.dat' index " + std::to_string(p) +
          " using 1:2:3:4 with yerrorbars pt 7 ps 0.8 lw 1.5 lc rgb '" + colour_of(s.settings.controllers[static_cast<std::size_t>(pairs[p].second)]) + "'\n";
  }
  is += "unset multiplot\n";
  return draw(sc + is, {"metrics.png", "improvements.png"});
}

std::string verify_report(const VerifySetup& s, const CampaignOutcome& o, std::span<const SummaryRow> summary,
                          std::span<const ComparisonRow> comparisons, const std::string& command, const std::string& plot_error) {
  const CampaignSettings& c = s.settings;
  const long nc = static_cast<long>(c.controllers.size());
  std::vector<std::string> names;
  for (long j = 0; j < nc; ++j) names.push_back(ctrl_name(s, static_cast<int>(j)));
  const std::string conf = g(100 * c.confidence, 4) + " %";
  std::ostringstream r;
  r << "# quadtune verify: " << s.experiments.front().name << ", " << join(names, ", ") << "\n\n";
  r << "Command: `" << command << "`\n\n";
  r << "Monte Carlo campaign of " << o.runs << " runs per controller (" << o.runs * nc << " flights), common random numbers: "
    << "every controller flies run i with the same seed, mass factor, weight-change time and disturbances.\n\n";
  r << "## Settings\n\n";
  r << "| setting | value |\n|---|---|\n";
  r << "| experiment | `" << s.experiments.front().path.string() << "` |\n";
  for (long j = 0; j < nc; ++j)
    r << "| configuration of " << names[static_cast<std::size_t>(j)] << " | sha256 `" << s.experiments[static_cast<std::size_t>(j)].config_sha256.substr(0, 16)
      << "…`" << (s.params_for[static_cast<std::size_t>(j)].empty() ? "" : ", --params-for `" + s.params_for[static_cast<std::size_t>(j)].string() + "`") << " |\n";
  r << "| campaign seed | " << c.seed << " (run i: seed = derive_seed(" << c.seed << ", i), sim/rng.h) |\n";
  r << "| runs | " << o.runs << " (asked: " << c.runs;
  if (c.until_halfwidth > 0.0) r << ", then batches until half-width < " << g(c.until_halfwidth) << " |mean|, at most " << c.max_runs;
  r << "; batches of " << c.batch << ") |\n";
  r << "| mass factor (true / nominal) | " << c.mass.describe() << ", stream `mass_draw` |\n";
  r << "| weight-change time | "
    << (c.weight_change_time.uniform ? "uniform in [" + g(c.weight_change_time.lo) + ", " + g(c.weight_change_time.hi) + "] s, stream `mass_draw`"
                                     : "fixed, the experiment's " + g(s.bases.front().weight_change.time_s) + " s")
    << (s.bases.front().weight_change.enabled ? "" : " (weight change disabled)") << " |\n";
  r << "| measurement noise | " << (c.noise && s.bases.front().noise.enabled ? "on, stds x " + g(c.noise_scale) : std::string("off"))
    << " (stream `measurement_noise`) |\n";
  r << "| disturbances | " << (c.disturbances && s.bases.front().disturbances_enabled ? "on" : "off") << " |\n";
  r << "| confidence | " << conf << " |\n";
  r << "| intervals | " << (c.ci == CiMethod::kT ? "Student t" : c.ci == CiMethod::kBca ? "BCa bootstrap" : "Student t and BCa bootstrap")
    << " on each mean; BCa with " << c.bootstrap_resamples << " resamples |\n";
  r << "| bootstrap seeds | per cell: splitmix64(" << c.seed
    << " xor fnv1a64(\"summary/<controller>/<channel>/<metric>\" or \"compare/<baseline>/<candidate>/<channel>/<metric>\")) |\n";
  r << "\nStopping: " << o.stop_reason << ".\n\n";

  r << "## Failure rates\n\nA run fails when it diverges (tilt, position or yaw error beyond the experiment's bounds); "
    << "interval: Clopper-Pearson (exact binomial), " << conf << ".\n\n";
  r << "| controller | failures | runs | rate | interval |\n|---|---|---|---|---|\n";
  for (const auto& row : summary)
    if (row.metric == kFailureRateMetric)
      r << "| " << names[static_cast<std::size_t>(row.controller)] << " | " << std::lround(row.mean * static_cast<double>(row.n)) << " | " << row.n
        << " | " << g(row.mean, 3) << " | [" << g(row.ci_low, 3) << ", " << g(row.ci_high, 3) << "] |\n";
  r << "\n";

  static const char* kAttitudeRows[3] = {"roll", "pitch", "yaw"};
  auto table = [&](const std::function<std::string(int ch, int m)>& cell, int ch_first, int ch_last, bool attitude) {
    r << "| |";
    for (auto m : kMetricNames) r << " " << m << " |";
    r << "\n|---|";
    for (std::size_t m = 0; m < kMetricNames.size(); ++m) r << "---|";
    r << "\n";
    for (int ch = ch_first; ch <= ch_last; ++ch) {
      r << "| " << (attitude ? std::string(kAttitudeRows[ch - kChPhi]) + " (" + std::string(kChannelNames[ch]) + ")" : std::string(kChannelNames[ch]))
        << " |";
      for (int m = 0; m < 7; ++m) r << " " << ((m == 6 && ch < kChZ) ? std::string("—") : cell(ch, m)) << " |";
      r << "\n";
    }
    r << "\n";
  };

  if (!comparisons.empty()) {
    r << "## Paired comparisons\n\n";
    r << "Each cell: `improvement_pct [low, high]`, improvement_pct = 100 (1 - mean(candidate) / mean(baseline)) over the runs ok for "
      << "both controllers (same seed and mass factor); positive = candidate better (smaller metric), the sign convention of the paper's "
      << "Tables 1 and 2. Interval: paired BCa bootstrap (" << c.bootstrap_resamples << " resamples of the run pairs) on the ratio of "
      << "means, " << conf << ". Baseline = the controller listed earlier in --controllers.\n\n";
    r << "p-values: two-sided Wilcoxon signed-rank test on the paired differences baseline - candidate (zeros dropped; exact null "
      << "distribution for up to 25 non-zero pairs without ties, else the normal approximation with continuity and tie corrections, "
      << "as R's wilcox.test). They test each cell separately: with 40 cells per comparison, about 2 of them fall below 0.05 by chance "
      << "when the controllers do not differ.\n\n";
    for (std::size_t p = 0; p < comparisons.size(); p += metric_cells().size()) {
      const ComparisonRow& head = comparisons[p];
      std::map<std::pair<int, int>, const ComparisonRow*> at;
      long lo_pairs = -1, hi_pairs = 0;
      for (std::size_t q = p; q < p + metric_cells().size(); ++q) {
        at[{comparisons[q].cell.channel, comparisons[q].cell.metric}] = &comparisons[q];
        lo_pairs = lo_pairs < 0 ? comparisons[q].result.n_pairs : std::min(lo_pairs, comparisons[q].result.n_pairs);
        hi_pairs = std::max(hi_pairs, comparisons[q].result.n_pairs);
      }
      const std::string b = names[static_cast<std::size_t>(head.baseline)], cand = names[static_cast<std::size_t>(head.candidate)];
      r << "### " << b << " -> " << cand << " (baseline " << b << ", candidate " << cand << ")\n\n";
      r << "Pairs: " << lo_pairs << (lo_pairs == hi_pairs ? "" : ".." + std::to_string(hi_pairs)) << ".\n\n";
      auto imp = [&](int ch, int m) {
        const auto& x = at.at({ch, m})->result;
        return pct(x.improvement_pct) + " [" + pct(x.ci_low) + ", " + pct(x.ci_high) + "]";
      };
      auto pv = [&](int ch, int m) { return g(at.at({ch, m})->result.p_value, 3); };
      r << "Attitude (the shape of the paper's Tables 1-2), improvement in %:\n\n";
      table(imp, kChPhi, kChPsi, true);
      r << "Position, improvement in %:\n\n";
      table(imp, kChX, kChZ, false);
      r << "Wilcoxon signed-rank p-values:\n\n";
      table(pv, kChX, kChPsi, false);
    }
  } else {
    r << "## Paired comparisons\n\nOne controller only: no comparison.\n\n";
  }

  r << "## Means per controller\n\nEach cell: `mean [low, high]` over the ok runs, " << conf << " "
    << (c.ci == CiMethod::kBca ? "BCa" : "Student t") << " interval" << (c.ci == CiMethod::kBoth ? " (BCa intervals in summary.csv)" : "")
    << ". Units: m, rad (RMSE, MAE); m s, rad s (IAE); m^2 s, rad^2 s (ISE); m s^2, rad s^2 (ITAE); m^2 s^2, rad^2 s^2 (ITSE); "
    << "N s, N m s (IAC).\n\n";
  const std::string_view shown = c.ci == CiMethod::kBca ? "bca" : "t";
  for (long j = 0; j < nc; ++j) {
    std::map<std::pair<int, int>, const SummaryRow*> at;
    long n_lo = -1;
    for (const auto& row : summary)
      if (row.controller == j && row.metric != kFailureRateMetric && row.method == shown) {
        at[{row.channel, row.metric}] = &row;
        n_lo = n_lo < 0 ? row.n : std::min(n_lo, row.n);
      }
    r << "### " << names[static_cast<std::size_t>(j)] << " (n = " << n_lo << " ok runs)\n\n";
    table([&](int ch, int m) {
      const SummaryRow& x = *at.at({ch, m});
      return g(x.mean) + " [" + g(x.ci_low) + ", " + g(x.ci_high) + "]";
    }, kChX, kChPsi, false);
  }

  r << "## Figures\n\n![RMSE distributions](metrics.png)\n\n";
  if (!comparisons.empty()) r << "![RMSE improvements](improvements.png)\n\n";
  if (!plot_error.empty()) r << "(figures not drawn: " << plot_error << ")\n\n";
  r << "## Files\n\n- `runs.csv`: every run, controller, channel and metric (diverged runs keep their rows, values nan); "
    << "extension columns `weight_change_time`, `t_end`. Replay run i alone: `quadtune simulate EXPERIMENT --controller C --seed <seed> "
    << "--set plant.true_mass_factor=<mass_factor> --set weight_change.time=<weight_change_time>`.\n"
    << "- `summary.csv`: n, mean, std and intervals per controller, channel, metric and method; failure rates.\n"
    << "- `comparison.csv`: every (baseline, candidate) pair, channel and metric.\n";
  return r.str();
}

nlohmann::json verify_manifest(const VerifySetup& s, const CampaignOutcome& o, std::span<const SummaryRow> summary) {
  const CampaignSettings& c = s.settings;
  nlohmann::json m;
  m["experiment"] = s.experiments.front().path.string();
  std::vector<std::string> names;
  nlohmann::json hashes = nlohmann::json::object(), configs = nlohmann::json::object(), params_for = nlohmann::json::object();
  for (std::size_t j = 0; j < c.controllers.size(); ++j) {
    const std::string n = ctrl_name(s, static_cast<int>(j));
    names.push_back(n);
    hashes[n] = s.experiments[j].config_sha256;
    configs[n] = s.experiments[j].resolved;
    if (!s.params_for[j].empty()) params_for[n] = s.params_for[j].string();
  }
  m["controllers"] = names;
  m["config_sha256"] = hashes;
  m["seed"] = c.seed;
  m["control_period"] = s.bases.front().control_period_s;
  m["duration"] = s.bases.front().duration_s;
  m["noise"] = c.noise && s.bases.front().noise.enabled;
  m["disturbances"] = c.disturbances && s.bases.front().disturbances_enabled;
  m["params_for"] = params_for;
  nlohmann::json failures = nlohmann::json::object();
  for (const auto& r : summary)
    if (r.metric == kFailureRateMetric) failures[names[static_cast<std::size_t>(r.controller)]] = std::lround(r.mean * static_cast<double>(r.n));
  m["verify"] = {
      {"fingerprint", s.fingerprint},
      {"fingerprint_sha256", s.fingerprint_sha256},
      {"runs", o.runs},
      {"runs_resumed", o.resumed_runs},
      {"stop_reason", o.stop_reason},
      {"failures", failures},
      {"mass", c.mass.describe()},
      {"save_timeseries", s.save_timeseries},
      {"seeds", "run i: derive_seed(campaign seed, i) (sim/rng.h); streams measurement_noise, velocity_noise, fel_init, mass_draw"},
      {"bootstrap_seeds", "splitmix64(campaign seed xor fnv1a64(\"summary/<controller>/<channel>/<metric>\" | "
                          "\"compare/<baseline>/<candidate>/<channel>/<metric>\")), stream \"bootstrap\""},
      {"p_value", "two-sided Wilcoxon signed-rank on baseline - candidate (verification/statistics.h)"},
  };
  if (o.last_check) m["verify"]["halfwidth_check"] = {{"met", o.last_check->met}, {"worst_ratio", o.last_check->worst_ratio},
                                                     {"worst", o.last_check->worst}, {"cells", o.last_check->cells}};
  m["configs"] = configs;
  m["status"] = "ok";
  return m;
}

}  // namespace quadtune
