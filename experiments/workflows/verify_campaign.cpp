// `quadtune verify`'s batch loop (experiments/workflows/verify_run.h): run records as bytes, the
// checkpoint (resume), and the loop itself (batches, ranks, sequential stopping).
#include "experiments/workflows/verify_run.h"
#include "experiments/workflows/bytes.h"

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <fstream>
#include <future>
#include <sstream>
#include <type_traits>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "experiments/io/input_file.h"
#include "experiments/io/output.h"
#include "experiments/io/output_folder.h"
#include "experiments/workflows/verify_internal.h"
#include "sim/keys.h"
#include "sim/rng.h"

namespace quadtune {
namespace fs = std::filesystem;
using verify_detail::g;

// ---------------------------------------------------------------------------------------------
// Records as bytes

namespace {
using bytes::put;
using bytes::take;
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
    put<std::int32_t>(out, r.prior_diverged);
    put<std::int64_t>(out, r.metrics.rows);
    for (const auto& ch : r.metrics.channel)
      for (double v : {ch.rmse, ch.mae, ch.iae, ch.ise, ch.itae, ch.itse, ch.iac}) put<double>(out, v);
    for (double v : r.draw.values) put<double>(out, v);
  }
  return out;
}

std::vector<RunRecord> deserialize_records(const std::string& bytes, std::size_t n_draws) {
  const std::size_t size = record_bytes(n_draws);
  if (bytes.size() % size != 0)
    throw std::runtime_error("run records: " + std::to_string(bytes.size()) +
                             " bytes is not a whole number of records");
  std::vector<RunRecord> out(bytes.size() / size);
  const char* p = bytes.data();
  for (auto& r : out) {
    r.draw.run = take<std::int64_t>(p);
    r.draw.seed = take<std::uint64_t>(p);
    r.draw.mass_factor = take<double>(p);
    r.draw.weight_change_time = take<double>(p);
    r.controller = take<std::int32_t>(p);
    const auto status = take<std::int32_t>(p);
    if (status != 0 && status != 1)
      throw std::runtime_error("run records: status " + std::to_string(status) +
                               " is neither 0 (ok) nor 1 (diverged)");
    r.status = status == 0 ? RunStatus::kOk : RunStatus::kDiverged;
    r.t_end = take<double>(p);
    r.prior_diverged = take<std::int32_t>(p);
    r.metrics.rows = take<std::int64_t>(p);
    for (auto& ch : r.metrics.channel)
      for (double* v : {&ch.rmse, &ch.mae, &ch.iae, &ch.ise, &ch.itae, &ch.itse, &ch.iac})
        *v = take<double>(p);
    r.draw.values.resize(n_draws);
    for (double& v : r.draw.values) v = take<double>(p);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Checkpoint

namespace {
constexpr std::uint64_t kBlockMagic = 0x3248435441425451ULL;  // "QTBATCH2" little-endian
const std::string kCheckpointMagic = "quadtune-verify-checkpoint 3\n";
constexpr std::size_t kBlockHashBytes = 64;  // SHA-256 of the payload, hex

// The open file `fd` is the one with device `dev` and inode `ino`.
bool same_file(int fd, unsigned long long dev, unsigned long long ino) {
  struct stat st {};
  return fd >= 0 && ::fstat(fd, &st) == 0 && st.st_dev == dev && st.st_ino == ino;
}

// Why a block's records are not what its campaign wrote ("" when they are): record i of the
// block [first, last) is run first + i / nc of controller i % nc (fly_runs' order), with every
// field in its range (the controller and the status index tables of names when runs.csv is
// written). A block that passes its SHA-256 but fails this was altered, or is foreign.
std::string block_problem(const std::vector<RunRecord>& b, long first, long nc) {
  for (std::size_t i = 0; i < b.size(); ++i) {
    const RunRecord& r = b[i];
    const long run = first + static_cast<long>(i) / nc, ctrl = static_cast<long>(i) % nc;
    const std::string at = "record " + std::to_string(i) + " of runs [" + std::to_string(first) + ", ...): ";
    if (r.draw.run != run)
      return at + "run " + std::to_string(r.draw.run) + ", expected " + std::to_string(run);
    if (r.controller != ctrl)
      return at + "controller " + std::to_string(r.controller) + ", expected " + std::to_string(ctrl);
    if (!(std::isfinite(r.draw.mass_factor) && r.draw.mass_factor > 0.0))
      return at + "mass factor " + number_text(r.draw.mass_factor) + ", expected a positive number";
    if (!(std::isfinite(r.t_end) && r.t_end >= 0.0)) return at + "t_end " + number_text(r.t_end);
    if (r.prior_diverged < 0) return at + "prior_diverged " + std::to_string(r.prior_diverged);
    if (r.metrics.rows < 0) return at + "rows " + std::to_string(r.metrics.rows);
    for (double v : r.draw.values)
      if (!std::isfinite(v)) return at + "drawn value " + number_text(v) + ", expected a finite number";
  }
  return "";
}

// The blocks of records.bin from byte `pos` of `in` (`size` bytes long) on, one at a time: each
// complete block's records go to `block(records, first, last)` (in run order); returns where the
// first incomplete block (a kill's torn write) starts, or the file's end. With `check`, a complete
// block is a block whose SHA-256 matches, and one whose records are out of place (block_problem)
// throws ConfigError; without it (a file this process wrote, read back) the layout alone decides.
// One block is in memory at a time, never the file.
std::size_t read_blocks(std::istream& in, std::size_t pos, std::size_t size, std::size_t n_controllers,
                        std::size_t n_draws, const fs::path& rec, bool check,
                        const std::function<void(std::vector<RunRecord>&, long, long)>& block) {
  const std::size_t record_size = record_bytes(n_draws);
  long next = 0;
  std::string head, data, hash;
  in.seekg(static_cast<std::streamoff>(pos));
  for (;;) {
    constexpr std::size_t kHead = 8 * 4;
    if (size - pos < kHead) break;
    head.resize(kHead);
    if (!in.read(head.data(), kHead)) break;
    const char* p = head.data();
    const auto magic = take<std::uint64_t>(p);
    const auto first = take<std::int64_t>(p), last = take<std::int64_t>(p), n = take<std::int64_t>(p);
    if (magic != kBlockMagic || first != next || last <= first ||
        n != (last - first) * static_cast<std::int64_t>(n_controllers))
      break;
    // n is at most (size of the file) / record_size here, so the product does not overflow.
    if (static_cast<std::size_t>(n) > (size - pos - kHead) / record_size) break;
    const std::size_t payload = static_cast<std::size_t>(n) * record_size;
    if (size - pos - kHead < payload + kBlockHashBytes) break;
    data.resize(payload);
    hash.resize(kBlockHashBytes);
    if (!in.read(data.data(), static_cast<std::streamsize>(payload)) ||
        !in.read(hash.data(), kBlockHashBytes))
      break;
    if (check && hash != sha256_hex(data)) break;
    // A complete block with a matching hash: from here on, anything out of place is not a torn
    // write but an altered or foreign file, and is refused rather than read.
    std::vector<RunRecord> batch;
    std::string problem;
    try {
      batch = deserialize_records(data, n_draws);
      if (check) problem = block_problem(batch, first, static_cast<long>(n_controllers));
    } catch (const std::runtime_error& e) {
      problem = e.what();
    }
    if (!problem.empty())
      throw ConfigError("--resume: " + rec.string() + ": " + problem +
                        "; the checkpoint was altered or is not this campaign's. Run without --resume to "
                        "start afresh");
    block(batch, first, last);
    next = last;
    pos += kHead + payload + kBlockHashBytes;
  }
  return pos;
}

// records.bin opened for reading, with its size; throws std::runtime_error when it cannot be.
std::ifstream open_records(const fs::path& rec, std::size_t* size) {
  std::ifstream in(rec, std::ios::binary);
  std::error_code ec;
  *size = static_cast<std::size_t>(fs::file_size(rec, ec));
  if (!in || ec) throw std::runtime_error(rec.string() + ": cannot read");
  return in;
}

// Whether the file starts with `header`.
bool starts_with(std::istream& in, const std::string& header) {
  std::string got(header.size(), '\0');
  in.seekg(0);
  return in.read(got.data(), static_cast<std::streamsize>(got.size())) && got == header;
}

// What `read_blocks` hands over, kept in `records` when given, always tallied.
std::function<void(std::vector<RunRecord>&, long, long)> keep_and_tally(std::vector<RunRecord>* records,
                                                                        RecordTally* tally) {
  if (records) records->clear();
  *tally = {};
  return [records, tally](std::vector<RunRecord>& batch, long, long last) {
    for (const auto& r : batch) tally->prior_diverged += r.prior_diverged;
    tally->runs = last;
    if (records) records->insert(records->end(), batch.begin(), batch.end());
  };
}

}  // namespace

fs::path Checkpoint::dir_for(const fs::path& out) {
  fs::path d = out;
  if (d.filename().empty()) d = d.parent_path();
  const fs::path parent = d.has_parent_path() ? d.parent_path() : fs::path(".");
  return parent / sibling_name(d.filename().string(), ".resume");
}

Checkpoint Checkpoint::create(const fs::path& out, const nlohmann::json& fingerprint,
                              const std::string& sha256, const nlohmann::json& resolved) {
  Checkpoint c;
  c.dir_ = dir_for(out);
  if (const std::string why = unsafe_parent(c.dir_.parent_path()); !why.empty()) throw OutputFolderError(why);
  std::error_code ec;
  // An earlier state is removed only when it is one: a real folder of this user holding nothing
  // but fingerprint.json and records.bin (and what a kill leaves of them). A folder of the user's
  // that happens to have the name (".<name>.resume") is refused, never deleted.
  if (fs::exists(fs::symlink_status(c.dir_)) &&
      !is_own_resume_folder(c.dir_, {"fingerprint.json", "records.bin"}, {"fingerprint.json"}))
    throw OutputFolderError(c.dir_.string() +
                            ": exists and is not a verify checkpoint of this user (it may only hold "
                            "fingerprint.json and records.bin); refusing to remove it (move it away or "
                            "choose another --out)");
  fs::remove_all(c.dir_, ec);
  // Private (0700) until removed: nobody else can plant a name inside it.
  if (::mkdir(c.dir_.c_str(), 0700) != 0)
    throw std::runtime_error(sys_error(c.dir_.string() + ": cannot create the checkpoint folder"));
  write_text_atomic(
      c.dir_ / "fingerprint.json",
      nlohmann::json{{"fingerprint", fingerprint}, {"sha256", sha256}, {"resolved", resolved}}.dump(2) +
          "\n");
  const fs::path rec = c.dir_ / "records.bin";
  const int fd = ::open(rec.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(sys_error(rec.string() + ": cannot create"));
  struct stat st {};
  if (::fstat(fd, &st) == 0) {
    c.dev_ = st.st_dev;
    c.ino_ = st.st_ino;
  }
  write_all(fd, kCheckpointMagic + sha256 + "\n", rec);
  const bool ok = ::fsync(fd) == 0;
  ::close(fd);
  if (!ok) throw std::runtime_error(sys_error(rec.string() + ": flush failed"));
  fsync_dir(c.dir_);
  fsync_dir(c.dir_.parent_path());
  return c;
}

std::optional<Checkpoint> Checkpoint::open(const fs::path& out, const nlohmann::json& fingerprint,
                                           const std::string& sha256, const nlohmann::json& resolved,
                                           std::size_t n_controllers, std::size_t n_draws,
                                           std::vector<RunRecord>* records) {
  Checkpoint c;
  c.dir_ = dir_for(out);
  const fs::path fp = c.dir_ / "fingerprint.json", rec = c.dir_ / "records.bin";
  if (!fs::exists(fs::symlink_status(c.dir_))) return std::nullopt;
  if (const std::string why = unsafe_parent(c.dir_.parent_path()); !why.empty()) throw OutputFolderError(why);
  // Only a checkpoint of this user's, never through a link: a folder or file planted by another
  // user in a shared folder is refused. A state cut short by a kill (no records.bin or no
  // fingerprint.json yet) is none.
  const bool dir_ok = owned_by_user(c.dir_, true);
  const bool rec_there = fs::exists(fs::symlink_status(rec)), fp_there = fs::exists(fs::symlink_status(fp));
  const bool rec_ok = owned_by_user(rec, false, &c.dev_, &c.ino_);
  if (!dir_ok || (rec_there && !rec_ok) || (fp_there && !fs::is_regular_file(fs::symlink_status(fp))))
    throw ConfigError("--resume: " + c.dir_.string() +
                      ": not a verify checkpoint of this user (a real folder holding fingerprint.json and "
                      "records.bin, not links); run without --resume to start afresh");
  if (!rec_there || !fp_there) return std::nullopt;
  nlohmann::json saved;
  try {
    saved = nlohmann::json::parse(read_bytes(fp));
  } catch (const nlohmann::json::exception& e) {
    throw ConfigError("--resume: " + fp.string() + ": not a verify checkpoint (" + e.what() +
                      "); run without --resume to start afresh");
  }
  if (!saved.is_object() || !saved.contains("sha256") || !saved.contains("fingerprint"))
    throw ConfigError("--resume: " + fp.string() +
                      ": not a verify checkpoint; run without --resume to start afresh");
  if (saved["sha256"] != sha256)
    throw ConfigError("--resume: the checkpoint " + c.dir_.string() + " was made by a different campaign: " +
                      fingerprint_difference(saved["fingerprint"], fingerprint,
                                             saved.value("resolved", nlohmann::json()), resolved) +
                      ". Run with the original command and --resume, or without --resume to start afresh");
  std::size_t size = 0;
  std::ifstream in = open_records(rec, &size);
  const std::string header = kCheckpointMagic + sha256 + "\n";
  if (!starts_with(in, header))
    throw ConfigError("--resume: " + rec.string() +
                      ": its header does not match fingerprint.json; run without --resume to start afresh");
  const std::size_t pos = read_blocks(in, header.size(), size, n_controllers, n_draws, rec, true,
                                      keep_and_tally(records, &c.opened_));
  in.close();
  // Drop a block cut short by a kill, so that the next append follows the last complete one.
  if (pos != size) {
    const int fd = ::open(rec.c_str(), O_WRONLY | O_NOFOLLOW | O_CLOEXEC);
    const bool ok = same_file(fd, c.dev_, c.ino_) && ::ftruncate(fd, static_cast<off_t>(pos)) == 0;
    if (fd >= 0) ::close(fd);
    if (!ok) throw std::runtime_error(sys_error(rec.string() + ": cannot truncate"));
  }
  return c;
}

namespace {
// One block of records.bin: the batch [first, last).
std::string block_bytes(std::span<const RunRecord> records, long first, long last) {
  const std::string data = serialize_records(records);
  std::string block;
  put<std::uint64_t>(block, kBlockMagic);
  put<std::int64_t>(block, first);
  put<std::int64_t>(block, last);
  put<std::int64_t>(block, static_cast<std::int64_t>(records.size()));
  block += data;
  block += sha256_hex(data);
  return block;
}
}  // namespace

void write_records_bin(const fs::path& path, const VerifySetup& s, std::span<const RunRecord> records,
                       long runs) {
  write_records_bin(path, s,
                    records_in_memory(records, runs, static_cast<long>(s.settings.controllers.size())), runs);
}

void write_records_bin(const fs::path& path, const VerifySetup& s, const RecordPass& records, long runs) {
  AtomicFile f(path);
  f.write(kCheckpointMagic + s.identity_sha256 + "\n");
  const long nc = static_cast<long>(s.settings.controllers.size());
  // One block per `batch` runs, whatever the chunks: a block waits in `block` until it is whole.
  std::vector<RunRecord> block;
  long first = 0;
  auto flush = [&] {
    const long last = first + static_cast<long>(block.size()) / nc;
    f.write(block_bytes(block, first, last));
    block.clear();
    first = last;
  };
  records([&](std::span<const RunRecord> chunk) {
    for (const RunRecord& r : chunk) {
      if (first + static_cast<long>(block.size()) / nc >= runs) return;
      block.push_back(r);
      if (static_cast<long>(block.size()) == s.settings.batch * nc) flush();
    }
  });
  if (!block.empty()) flush();
  f.commit();
}

std::optional<Checkpoint> Checkpoint::from_result(const fs::path& out, const nlohmann::json& identity,
                                                  const std::string& sha256, const nlohmann::json& resolved,
                                                  std::size_t n_controllers, std::size_t n_draws,
                                                  std::vector<RunRecord>* records) {
  const fs::path src = out / "records.bin";
  if (!fs::is_regular_file(fs::symlink_status(src))) return std::nullopt;
  std::size_t size = 0;
  std::ifstream in = open_records(src, &size);
  const std::string header = kCheckpointMagic + sha256 + "\n";
  if (!starts_with(in, header)) return std::nullopt;
  // Read and checked before the checkpoint is made: records out of place refuse the extension
  // and leave nothing behind. The checkpoint then holds the complete blocks read, copied a piece
  // at a time.
  RecordTally tally;
  const std::size_t end = read_blocks(in, header.size(), size, n_controllers, n_draws, src, true,
                                      keep_and_tally(records, &tally));
  Checkpoint c = create(out, identity, sha256, resolved);
  constexpr std::size_t kPiece = std::size_t{4} << 20;  // in memory at a time; one fdatasync each
  in.clear();
  in.seekg(static_cast<std::streamoff>(header.size()));
  std::string piece;
  for (std::size_t at = header.size(); at < end; at += piece.size()) {
    piece.resize(std::min(kPiece, end - at));
    if (!in.read(piece.data(), static_cast<std::streamsize>(piece.size())))
      throw std::runtime_error(src.string() + ": cannot read");
    c.append_bytes(piece);
  }
  c.opened_ = tally;
  return c;
}

RecordPass records_in_file(const fs::path& path, std::size_t n_controllers, std::size_t n_draws, long runs) {
  return [=](const RecordChunk& chunk) {
    std::size_t size = 0;
    std::ifstream in = open_records(path, &size);
    std::string line;  // the header: the magic line, then the identity's SHA-256
    std::getline(in, line);
    std::getline(in, line);
    if (!in) throw std::runtime_error(path.string() + ": not a records file");
    const auto start = static_cast<std::size_t>(in.tellg());
    const long nc = static_cast<long>(n_controllers);
    long done = 0;
    read_blocks(
        in, start, size, n_controllers, n_draws, path, false,
        [&](std::vector<RunRecord>& batch, long first, long last) {
          if (first >= runs) return;
          done = std::min(last, runs);
          chunk(std::span<const RunRecord>(batch).first(static_cast<std::size_t>((done - first) * nc)));
        });
    if (done < runs)
      throw std::runtime_error(path.string() + ": holds " + std::to_string(done) + " runs, expected " +
                               std::to_string(runs) + " (changed while the campaign ran?)");
  };
}

void Checkpoint::append(std::span<const RunRecord> records, long first, long last) {
  append_bytes(block_bytes(records, first, last));
}

void Checkpoint::append_bytes(const std::string& block) {
  const fs::path rec = dir_ / "records.bin";
  const int fd = ::open(rec.c_str(), O_WRONLY | O_APPEND | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) throw std::runtime_error(sys_error(rec.string() + ": cannot open the checkpoint"));
  if (!same_file(fd, dev_, ino_)) {
    ::close(fd);
    throw std::runtime_error(rec.string() +
                             ": is no longer the checkpoint this campaign wrote (replaced while it "
                             "ran); not written");
  }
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

namespace {

// The loop's state on one rank (the records, the decision and the checkpoint writes on rank 0).
class BatchLoop {
 public:
  enum : std::int64_t { kEnd = 0, kFly = 1, kAbort = 2 };

  BatchLoop(const VerifySetup& s, std::vector<RunRecord> initial, Checkpoint* checkpoint, CampaignComm& comm,
            const CampaignHooks& hooks)
      : s_(s),
        c_(s.settings),
        checkpoint_(checkpoint),
        comm_(comm),
        hooks_(hooks),
        nc_(static_cast<long>(c_.controllers.size())),
        root_(comm.rank() == 0),
        on_disk_(checkpoint != nullptr) {
    if (root_ && on_disk_) {
      if (!initial.empty())
        throw std::invalid_argument("run_campaign: with a checkpoint, the records are the checkpoint's");
      o_.resumed_runs = checkpoint_->opened().runs;
      o_.prior_diverged = checkpoint_->opened().prior_diverged;
    } else if (root_) {
      o_.records = std::move(initial);
      o_.resumed_runs = static_cast<long>(o_.records.size()) / nc_;
      for (const auto& r : o_.records) o_.prior_diverged += r.prior_diverged;
    }
    done_ = o_.resumed_runs;
    total_ = s.max_runs();
  }

  CampaignOutcome run() {
    for (;;) {
      std::int64_t cmd = kEnd, first = 0, last = 0;
      if (root_) decide(cmd, first, last);
      share(cmd, first, last);
      if (cmd == kAbort) {
        if (pending_.valid()) pending_.wait();
        if (failure_) std::rethrow_exception(failure_);
        throw std::runtime_error("rank 0 stopped the campaign after an error");
      }
      if (cmd == kEnd) break;
      std::vector<RunRecord> batch;
      try {
        batch = fly(first, last);
      } catch (...) {
        // With other ranks, rank 0 keeps the error and decides kAbort, so that no rank is left
        // waiting for the next decision; alone, it simply throws.
        if (!root_ || comm_.size() == 1) throw;
        failure_ = std::current_exception();
        continue;
      }
      if (root_) accept(std::move(batch), first, last);
    }
    if (root_) wait_pending();
    o_.runs = done_;
    if (root_ && on_disk_) o_.records_file = checkpoint_->records_file();
    return std::move(o_);
  }

 private:
  void wait_pending() {
    if (!pending_.valid()) return;
    const auto c0 = std::chrono::steady_clock::now();
    pending_.get();  // rethrows a write error
    o_.checkpoint_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - c0).count();
  }

  // Rank 0 decides: fly the next batch, or stop (runs reached, half-widths met, max_runs, a stop
  // signal, an earlier error).
  void decide(std::int64_t& cmd, std::int64_t& first, std::int64_t& last) {
    try {
      if (failure_)
        cmd = kAbort;
      else if (hooks_.stop && hooks_.stop->load())
        o_.interrupted = true;
      else if (done_ < c_.runs) {
        cmd = kFly, first = done_, last = std::min(done_ + c_.batch, c_.runs);
      } else if (c_.until_halfwidth > 0.0) {
        decide_halfwidth(cmd, first, last);
      } else {
        o_.stop_reason = "the " + std::to_string(c_.runs) + " runs asked for were flown";
      }
    } catch (...) {
      failure_ = std::current_exception();
      cmd = kAbort;
    }
  }

  // --until-halfwidth after the runs asked for: another batch until every half-width is small
  // enough or max_runs is reached.
  void decide_halfwidth(std::int64_t& cmd, std::int64_t& first, std::int64_t& last) {
    // With both methods, the t intervals are tested first: while one of them is too wide
    // the criterion fails whatever the BCa intervals say, and they cost a bootstrap each.
    CampaignSettings t_only = c_;
    t_only.ci = CiMethod::kT;
    // On disk, the records so far are the checkpoint's once its last write is done.
    if (on_disk_) wait_pending();
    const RecordPass records = on_disk_
                                   ? records_in_file(checkpoint_->records_file(),
                                                     static_cast<std::size_t>(nc_), c_.draws.size(), done_)
                                   : records_in_memory(o_.records, done_, nc_);
    o_.last_check =
        check_halfwidth(c_, summarize(c_.ci == CiMethod::kBoth ? t_only : c_, records, done_, hooks_.threads),
                        c_.until_halfwidth);
    if (c_.ci == CiMethod::kBoth && o_.last_check->met)
      o_.last_check = check_halfwidth(c_, summarize(c_, records, done_, hooks_.threads), c_.until_halfwidth);
    if (o_.last_check->met)
      o_.stop_reason = "every interval's half-width < " + g(c_.until_halfwidth) + " |mean| after " +
                       std::to_string(done_) + " runs (" + std::to_string(o_.last_check->cells) +
                       " intervals; widest relative half-width " + g(o_.last_check->worst_ratio) + ", " +
                       o_.last_check->worst + ")";
    else if (done_ >= c_.max_runs)
      o_.stop_reason = "--max-runs " + std::to_string(c_.max_runs) +
                       " reached before every half-width was < " + g(c_.until_halfwidth) +
                       " |mean| (widest relative half-width " + g(o_.last_check->worst_ratio) + ", " +
                       o_.last_check->worst + ")";
    else
      cmd = kFly, first = done_, last = std::min(done_ + c_.batch, c_.max_runs);
  }

  // Rank 0's decision on every rank.
  void share(std::int64_t& cmd, std::int64_t& first, std::int64_t& last) {
    if (comm_.size() > 1) {
      std::string b;
      put(b, cmd);
      put(b, first);
      put(b, last);
      comm_.broadcast(b);
      const char* p = b.data();
      cmd = take<std::int64_t>(p), first = take<std::int64_t>(p), last = take<std::int64_t>(p);
    }
  }

  // This rank's share of the batch flown (a contiguous block of runs, in rank order); on rank 0
  // the whole batch, gathered.
  // With several ranks each sends a frame, u8 ok, u64 length, then its records (ok) or its error
  // message: a rank whose flights failed (a drawn scenario that is invalid) still takes part in the
  // gather, and rank 0 throws that rank's error (std::invalid_argument, exit 2, as alone).
  std::vector<RunRecord> fly(std::int64_t first, std::int64_t last) {
    const long len = last - first, k = comm_.size(), r = comm_.rank();
    const long my_first = first + r * len / k, my_last = first + (r + 1) * len / k;
    if (k == 1) return fly_runs(c_, s_.bases, my_first, my_last, hooks_.threads, hooks_.flights);
    std::string payload;
    std::uint8_t ok = 1;
    try {
      payload = serialize_records(fly_runs(c_, s_.bases, my_first, my_last, hooks_.threads, hooks_.flights));
    } catch (const std::exception& e) {
      ok = 0;
      payload = e.what();
    }
    std::string frame;
    put<std::uint8_t>(frame, ok);
    put<std::uint64_t>(frame, payload.size());
    const std::string all = comm_.gather(frame + payload);
    if (!root_) return {};
    std::string records;
    for (std::size_t pos = 0, rank = 0; pos < all.size(); ++rank) {
      if (all.size() - pos < 9) throw std::runtime_error("campaign: a rank's batch came back cut short");
      const char* p = all.data() + pos;
      const auto rank_ok = take<std::uint8_t>(p);
      const auto n = take<std::uint64_t>(p);
      if (n > all.size() - pos - 9) throw std::runtime_error("campaign: a rank's batch came back cut short");
      const std::string body = all.substr(pos + 9, n);
      if (!rank_ok)
        throw std::invalid_argument((rank ? "rank " + std::to_string(rank) + ": " : std::string()) + body);
      records += body;
      pos += 9 + n;
    }
    return deserialize_records(records, c_.draws.size());
  }

  // Rank 0: the batch appended to the records and (on a helper thread) to the checkpoint.
  void accept(std::vector<RunRecord> batch, std::int64_t first, std::int64_t last) {
    const long len = last - first;
    try {
      if (static_cast<long>(batch.size()) != len * nc_)
        throw std::runtime_error("campaign: a batch came back incomplete");
      for (const auto& r : batch) o_.prior_diverged += r.prior_diverged;
      if (!on_disk_) o_.records.insert(o_.records.end(), batch.begin(), batch.end());
      if (checkpoint_) {
        // The batch is written and flushed while the next one flies; one write at a time, in
        // batch order. A kill loses at most the batches not yet flushed: --resume flies them again.
        // Its records are then the checkpoint's alone: memory holds two batches, not the campaign.
        wait_pending();
        pending_ = std::async(std::launch::async, [checkpoint = checkpoint_, b = std::move(batch), first,
                                                   last] { checkpoint->append(b, first, last); });
      }
      done_ = last;
      if (hooks_.progress) hooks_.progress(done_ - o_.resumed_runs, total_ - o_.resumed_runs);
    } catch (...) {
      failure_ = std::current_exception();
    }
  }

  const VerifySetup& s_;
  const CampaignSettings& c_;
  Checkpoint* checkpoint_;
  CampaignComm& comm_;
  const CampaignHooks& hooks_;
  const long nc_;
  const bool root_;
  const bool on_disk_;  // the records go to the checkpoint's file only, not to o_.records
  CampaignOutcome o_;
  long done_ = 0, total_ = 0;
  std::exception_ptr failure_;
  std::future<void> pending_;  // the checkpoint write of the previous batch
};

}  // namespace

RecordPass outcome_records(const VerifySetup& s, const CampaignOutcome& o) {
  const long nc = static_cast<long>(s.settings.controllers.size());
  if (o.records_file.empty()) return records_in_memory(o.records, o.runs, nc);
  return records_in_file(o.records_file, static_cast<std::size_t>(nc), s.settings.draws.size(), o.runs);
}

CampaignOutcome run_campaign(const VerifySetup& s, std::vector<RunRecord> initial, Checkpoint* checkpoint,
                             CampaignComm& comm, const CampaignHooks& hooks) {
  const auto t0 = std::chrono::steady_clock::now();
  CampaignOutcome o = BatchLoop(s, std::move(initial), checkpoint, comm, hooks).run();
  o.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return o;
}

}  // namespace quadtune
