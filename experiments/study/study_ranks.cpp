// The study over MPI ranks (experiments/study/reproduce.h, "MPI ranks"): StudyRanks, the messages
// of the study's own steps; a tuning stage's candidates go through RankFlier and
// serve_tune_ranks (experiments/workflows/tune_ranks.h).
//
// Messages. Rank 0 broadcasts, first byte:
//   'G'  a gather follows: every rank sends one framed part (below), rank 0 then sends 'g';
//   'g'  data for every rank (the records of a batch, a stage's best), nothing follows;
//   'd', 's', 'a'  the study ended: done, stopped (a signal), failed; sent once, last.
// RankFlier's candidates (first byte 1, a gather follows) and its end (0) come in between, inside
// a tuning stage. A part is: status 'k' (ok), 'B' (invalid input: exit 2) or 'E' (another
// error: exit 1), u64 length, bytes (the records, or the error message). Gathered parts are
// concatenated in rank order.
//
// Errors. A rank other than 0 only ever waits in a broadcast of rank 0, or in a gather that rank 0
// announced (after which rank 0 catches its own errors until it has gathered): so when rank 0
// fails anywhere, the 'a' it sends reaches every rank at its next wait. A rank other than 0 that
// fails answers every gather with its error (drain) until that 'a': rank 0 throws the error of
// the lowest such rank at the next gather. Deterministic errors (a bad experiment file) happen
// on every rank at the same step; rank 0 reports, the others stay silent.
//
// Per batch of a campaign (batch runs of n_c controllers, K ranks): 3 broadcasts and 1 gather,
// the gather carrying the batch's records (record_bytes each, ~2 KB) and the last broadcast all
// of them back. Per tuning stage: a sync (3 messages), RankFlier's 2 per evaluation, the best.
#include <cstdint>
#include <exception>

#include "experiments/io/config.h"
#include "experiments/study/study_internal.h"
#include "experiments/workflows/bytes.h"

namespace quadtune::study_detail {
namespace {

constexpr char kGather = 'G', kData = 'g';
constexpr char kOk = 'k', kBadInput = 'B', kError = 'E';

std::string part(char status, const std::string& bytes) {
  std::string p(1, status);
  bytes::put(p, static_cast<std::uint64_t>(bytes.size()));
  return p + bytes;
}

struct Part {
  char status = kOk;
  std::string bytes;
};

// The gathered parts, one per rank; a message cut short is an error.
std::vector<Part> parts_of(const std::string& all, int ranks) {
  std::vector<Part> out;
  std::size_t at = 0;
  for (int r = 0; r < ranks; ++r) {
    if (all.size() - at < 9) throw std::runtime_error("reproduce ranks: a message cut short");
    Part p;
    p.status = all[at];
    const char* q = all.data() + at + 1;
    const auto n = bytes::take<std::uint64_t>(q);
    at += 9;
    if (all.size() - at < n) throw std::runtime_error("reproduce ranks: a message cut short");
    p.bytes = all.substr(at, n);
    at += n;
    out.push_back(std::move(p));
  }
  return out;
}

// Rank 0: throws the error of the lowest rank whose part is one.
void throw_first_error(const std::vector<Part>& parts) {
  for (std::size_t r = 1; r < parts.size(); ++r) {
    if (parts[r].status == kOk) continue;
    const std::string what = "rank " + std::to_string(r) + ": " + parts[r].bytes;
    if (parts[r].status == kBadInput) throw ConfigError(what);
    throw std::runtime_error(what);
  }
}

// Rank r's share [first, last) of runs [a, b) over k ranks (as verify's: experiments/workflows/verify_run.h).
std::pair<long, long> share(long a, long b, int rank, int k) {
  const long n = b - a;
  return {a + n * rank / k, a + n * (rank + 1) / k};
}

// The current exception as a part: its message, and whether it is invalid input.
std::string error_part() {
  try {
    throw;
  } catch (const ConfigError& e) {
    return part(kBadInput, e.what());
  } catch (const std::invalid_argument& e) {
    return part(kBadInput, e.what());
  } catch (const std::exception& e) {
    return part(kError, e.what());
  } catch (...) {
    return part(kError, "unknown error");
  }
}

}  // namespace

bool StudyRanks::root() const { return !comm_ || comm_->rank() == 0; }
int StudyRanks::size() const { return comm_ ? comm_->size() : 1; }

std::string StudyRanks::receive() {
  std::string m;
  comm_->broadcast(m);
  if (m.empty()) throw std::runtime_error("reproduce ranks: an empty message");
  if (m[0] == 'd' || m[0] == 's' || m[0] == 'a') {
    ended_ = true;
    if (m[0] == 's') throw Stop{};
    if (m[0] == 'a') throw StudyRanksEnded{};
  }
  return m;  // 'd' too: only end_wait expects it, the other steps find it out of step
}

void StudyRanks::sync() {
  if (size() == 1) return;
  if (root()) {
    std::string m(1, kGather);
    comm_->broadcast(m);
    throw_first_error(parts_of(comm_->gather(part(kOk, "")), size()));
    std::string go(1, kData);
    comm_->broadcast(go);
    return;
  }
  if (receive()[0] != kGather) throw std::runtime_error("reproduce ranks: out of step (sync)");
  comm_->gather(part(kOk, ""));
  if (receive()[0] != kData) throw std::runtime_error("reproduce ranks: out of step (sync)");
}

std::vector<RunRecord> StudyRanks::fly_batch(long first, long last, std::size_t n_draws,
                                             const std::function<std::vector<RunRecord>(long, long)>& fly) {
  if (size() == 1) return fly(first, last);
  const auto [a, b] = share(first, last, comm_->rank(), size());
  if (root()) {
    std::string m(1, kGather);
    comm_->broadcast(m);
    std::vector<RunRecord> mine;
    std::exception_ptr own;
    try {  // caught until the gather: the other ranks are flying and will gather
      mine = fly(a, b);
    } catch (...) {
      own = std::current_exception();
    }
    const std::vector<Part> parts = parts_of(comm_->gather(part(kOk, "")), size());
    if (own) std::rethrow_exception(own);
    throw_first_error(parts);
    for (std::size_t r = 1; r < parts.size(); ++r) {
      const std::vector<RunRecord> theirs = deserialize_records(parts[r].bytes, n_draws);
      mine.insert(mine.end(), theirs.begin(), theirs.end());
    }
    std::string all(1, kData);
    all += serialize_records(mine);
    comm_->broadcast(all);
    return mine;
  }
  if (receive()[0] != kGather) throw std::runtime_error("reproduce ranks: out of step (batch)");
  std::string reply;
  std::exception_ptr own;
  try {
    reply = part(kOk, serialize_records(fly(a, b)));
  } catch (...) {
    own = std::current_exception();
    reply = error_part();
  }
  comm_->gather(reply);
  if (own) std::rethrow_exception(own);  // drain() then answers rank 0 until it ends the study
  const std::string all = receive();
  if (all[0] != kData) throw std::runtime_error("reproduce ranks: out of step (batch)");
  return deserialize_records(all.substr(1), n_draws);
}

void StudyRanks::share_stage(TuneResult& r) {
  if (size() == 1) return;
  if (root()) {
    std::string m(1, kData);
    bytes::put(m, static_cast<std::uint64_t>(r.best.size()));
    for (double v : r.best) bytes::put(m, v);
    bytes::put(m, r.train_start.cost);
    bytes::put(m, static_cast<std::int64_t>(r.train_start.n_diverged));
    bytes::put(m, r.train_best.cost);
    comm_->broadcast(m);
    return;
  }
  const std::string m = receive();
  if (m[0] != kData || m.size() < 9) throw std::runtime_error("reproduce ranks: out of step (stage)");
  const char* p = m.data() + 1;
  const auto n = bytes::take<std::uint64_t>(p);
  if (m.size() != 1 + 8 + 8 * n + 24) throw std::runtime_error("reproduce ranks: a message cut short");
  r.best.resize(n);
  for (double& v : r.best) v = bytes::take<double>(p);
  r.train_start.cost = bytes::take<double>(p);
  r.train_start.n_diverged = static_cast<long>(bytes::take<std::int64_t>(p));
  r.train_best.cost = bytes::take<double>(p);
}

void StudyRanks::end(char how) {
  if (size() == 1 || !root() || ended_) return;
  ended_ = true;
  std::string m(1, how);
  comm_->broadcast(m);
}

void StudyRanks::end_wait() {
  if (size() == 1 || root()) return;
  if (receive()[0] != 'd') throw std::runtime_error("reproduce ranks: out of step (end)");
}

void StudyRanks::drain(const std::string& error, bool bad_input) {
  if (size() == 1 || root() || ended_) return;
  const std::string reply = part(bad_input ? kBadInput : kError, error);
  for (;;) {
    std::string m;
    comm_->broadcast(m);
    if (m.empty()) continue;
    // A gather follows 'G' and RankFlier's candidates (1): the part's status byte also makes
    // deserialize_results refuse it there ("a result with status ..."), which ends the search.
    if (m[0] == kGather || m[0] == 1) comm_->gather(reply);
    if (m[0] == 'd' || m[0] == 's' || m[0] == 'a') break;
  }
  ended_ = true;
}

}  // namespace quadtune::study_detail
