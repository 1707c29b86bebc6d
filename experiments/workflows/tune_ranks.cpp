#include "experiments/workflows/tune_ranks.h"

#include "experiments/workflows/bytes.h"

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <type_traits>

namespace quadtune {
namespace {

// Written field by field where a struct has padding (RequirementMetrics: its bools), so that the
// bytes are a function of the values alone.
static_assert(std::has_unique_object_representations_v<SaturationCounts>);
static_assert(sizeof(Metrics) == sizeof(Metrics::channel) + sizeof(long));

using bytes::put;

// bytes::take within `in`: a message cut short is an error, never a read past its end.
template <typename T>
T take_from(const std::string& in, std::size_t& at) {
  if (in.size() - at < sizeof(T)) throw std::runtime_error("tune ranks: a message cut short");
  const char* p = in.data() + at;
  at += sizeof(T);
  return bytes::take<T>(p);
}

// The message of a candidate: op (1 fly, 0 finished), the set, x.
std::string candidate_message(int set_index, std::span<const double> x) {
  std::string m;
  put(m, std::uint8_t{1});
  put(m, std::int32_t{set_index});
  put(m, static_cast<std::uint64_t>(x.size()));
  for (double v : x) put(m, v);
  return m;
}

// Rank r's share [first, last) of n flights over k ranks.
std::pair<std::size_t, std::size_t> share(std::size_t n, int rank, int k) {
  return {n * static_cast<std::size_t>(rank) / static_cast<std::size_t>(k),
          n * static_cast<std::size_t>(rank + 1) / static_cast<std::size_t>(k)};
}

std::string fly_share(const std::vector<Scenario>& flown, int rank, int k, int threads) {
  const auto [first, last] = share(flown.size(), rank, k);
  return serialize_results(simulate_batch(std::span<const Scenario>(flown).subspan(first, last - first), threads));
}

}  // namespace

std::string serialize_results(std::span<const RunResult> results) {
  std::string out;
  for (const RunResult& r : results) {
    put(out, static_cast<std::int32_t>(r.status));
    put(out, static_cast<std::int64_t>(r.rows));
    put(out, r.t_end);
    put(out, r.metrics);
    put(out, r.requirements.value);
    put(out, r.requirements.stepped);
    put(out, r.saturation);
    for (int i = 0; i < 12; ++i) put(out, r.final_state[i]);
    put(out, static_cast<std::uint64_t>(r.reason.size()));
    out += r.reason;
  }
  return out;
}

std::vector<RunResult> deserialize_results(const std::string& bytes) {
  std::vector<RunResult> out;
  std::size_t at = 0;
  while (at < bytes.size()) {
    RunResult r;
    const auto status = take_from<std::int32_t>(bytes, at);
    if (status != 0 && status != 1) throw std::runtime_error("tune ranks: a result with status " + std::to_string(status));
    r.status = static_cast<RunStatus>(status);
    r.rows = static_cast<long>(take_from<std::int64_t>(bytes, at));
    r.t_end = take_from<double>(bytes, at);
    r.metrics = take_from<Metrics>(bytes, at);
    r.requirements.value = take_from<decltype(r.requirements.value)>(bytes, at);
    r.requirements.stepped = take_from<decltype(r.requirements.stepped)>(bytes, at);
    r.saturation = take_from<SaturationCounts>(bytes, at);
    for (int i = 0; i < 12; ++i) r.final_state[i] = take_from<double>(bytes, at);
    const auto n = take_from<std::uint64_t>(bytes, at);
    if (bytes.size() - at < n) throw std::runtime_error("tune ranks: a message cut short");
    r.reason = bytes.substr(at, n);
    at += n;
    out.push_back(std::move(r));
  }
  return out;
}

RankFlier::~RankFlier() { finish(); }

void RankFlier::finish() {
  if (finished_) return;
  finished_ = true;
  std::string m;
  put(m, std::uint8_t{0});
  comm_.broadcast(m);
}

std::vector<RunResult> RankFlier::fly(int set_index, std::span<const double> x, const std::vector<Scenario>& flown,
                                      int threads) {
  std::string m = candidate_message(set_index, x);
  comm_.broadcast(m);
  return deserialize_results(comm_.gather(fly_share(flown, 0, comm_.size(), threads)));
}

void serve_tune_ranks(const TuneProblem& p, CampaignComm& comm) {
  for (;;) {
    std::string m;
    comm.broadcast(m);
    std::size_t at = 0;
    if (take_from<std::uint8_t>(m, at) == 0) return;
    const auto set_index = take_from<std::int32_t>(m, at);
    std::vector<double> x(take_from<std::uint64_t>(m, at));
    for (double& v : x) v = take_from<double>(m, at);
    std::vector<bool> valid;
    const std::vector<Scenario> flown =
        candidate_scenarios(set_index == 0 ? p.training : p.validation, p.params, x, &valid);
    comm.gather(fly_share(flown, comm.rank(), comm.size(), p.threads));
  }
}

}  // namespace quadtune
