// Two ranks in one process, for the tests of the MPI paths (tune's ranks, the study's): rank 0 and
// rank 1 on two threads, talking through a CampaignComm in memory. Messages queue, so a rank may
// broadcast or gather several times before the other reads (as MPI's buffered small messages let
// it); each call blocks only for what it must receive.
#pragma once

#include <condition_variable>
#include <deque>
#include <mutex>
#include <string>

#include "experiments/workflows/verify_run.h"

namespace quadtune::test_support {

// What the two ranks share: rank 0's broadcasts to rank 1, rank 1's gathered parts to rank 0.
struct TwoRankMailbox {
  std::mutex m;
  std::condition_variable cv;
  std::deque<std::string> to_rank1, to_rank0;
};

class ThreadRank final : public CampaignComm {
 public:
  ThreadRank(TwoRankMailbox& box, int rank) : box_(box), rank_(rank) {}
  int rank() const override { return rank_; }
  int size() const override { return 2; }
  void broadcast(std::string& bytes) override {
    std::unique_lock<std::mutex> lock(box_.m);
    if (rank_ == 0) {
      box_.to_rank1.push_back(bytes);
      box_.cv.notify_all();
      return;
    }
    box_.cv.wait(lock, [&] { return !box_.to_rank1.empty(); });
    bytes = std::move(box_.to_rank1.front());
    box_.to_rank1.pop_front();
  }
  std::string gather(const std::string& mine) override {
    std::unique_lock<std::mutex> lock(box_.m);
    if (rank_ == 1) {
      box_.to_rank0.push_back(mine);
      box_.cv.notify_all();
      return "";
    }
    box_.cv.wait(lock, [&] { return !box_.to_rank0.empty(); });
    std::string all = mine + box_.to_rank0.front();
    box_.to_rank0.pop_front();
    return all;
  }

 private:
  TwoRankMailbox& box_;
  int rank_;
};

}  // namespace quadtune::test_support
