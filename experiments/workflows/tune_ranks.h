// `quadtune tune` over MPI ranks (mpirun -np K): rank 0 drives the search (NLopt, Ceres) and
// writes every file; each candidate's scenarios -- the training set of an evaluation, the
// validation set of a new best and of the final scores -- are cut into K contiguous shares, rank
// r flying share r with OpenMP, and the results are gathered to rank 0 bit-exactly in scenario
// order. A result depends on its scenario alone, so history.csv, best.toml, evaluations.txt and
// every cost are the bytes of one process, for any rank and thread count.
//
// Messages per evaluation: one broadcast from rank 0 (1 + 4 + 8 + 8 n_params bytes: the set and
// x; every rank builds the same candidate_scenarios from the same files) and one gather (each
// result ~2.5 KB: the tracking and requirement metrics, saturation counts, final state). The
// ranks otherwise wait, so a rank's share should be at least a few flights per thread: with 16
// training flights, 2 ranks of 2 threads fly 4 flights per thread (docs: README "MPI").
#pragma once

#include <span>
#include <string>
#include <vector>

#include "experiments/workflows/verify_run.h"
#include "tuning/tune.h"

namespace quadtune {

// RunResults <-> bytes, bit-exact (status, rows, t_end, metrics, requirements, saturation, final
// state, reason; not FEL's final weights, which no score reads). Throws std::runtime_error for
// bytes that are not whole results.
std::string serialize_results(std::span<const RunResult> results);
std::vector<RunResult> deserialize_results(const std::string& bytes);

// Rank 0's flier: broadcasts each candidate to the other ranks and gathers their shares. Its
// destructor (or finish()) tells them the search is over; construct it before anything on rank 0
// can fail, so that the others are always released.
class RankFlier final : public SetFlier {
 public:
  explicit RankFlier(CampaignComm& comm) : comm_(comm) {}
  ~RankFlier() override;
  RankFlier(const RankFlier&) = delete;
  RankFlier& operator=(const RankFlier&) = delete;
  std::vector<RunResult> fly(int set_index, std::span<const double> x, const std::vector<Scenario>& flown,
                             int threads) override;
  void finish();

 private:
  CampaignComm& comm_;
  bool finished_ = false;
};

// Ranks other than 0: flies its share of every candidate rank 0 sends, on `problem` (built from
// the same files and flags as rank 0's), until rank 0 finishes.
void serve_tune_ranks(const TuneProblem& problem, CampaignComm& comm);

}  // namespace quadtune
