#include "experiments/cli/mpi_comm.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <mpi.h>

namespace quadtune {
namespace {

void check(int rc, const char* what) {
  if (rc != MPI_SUCCESS)
    throw std::runtime_error(std::string("MPI: ") + what + " failed (error " + std::to_string(rc) + ")");
}

// Waits for a non-blocking collective: tests it without pause for a millisecond (the next
// message of a step comes within microseconds), then sleeps between tests, up to 2 ms. A blocking
// collective would spin all the time: a rank waiting through rank 0's serial work (the study's
// figures and tables, gnuplot) would take a core from it whenever the ranks share cores.
void wait_for(MPI_Request& request, const char* what) {
  using clock = std::chrono::steady_clock;
  const auto spin_until = clock::now() + std::chrono::milliseconds(1);
  auto nap = std::chrono::microseconds(20);
  for (;;) {
    int done = 0;
    check(MPI_Test(&request, &done, MPI_STATUS_IGNORE), what);
    if (done) return;
    if (clock::now() < spin_until) continue;
    std::this_thread::sleep_for(nap);
    nap = std::min(2 * nap, std::chrono::microseconds(2000));
  }
}

int as_count(std::size_t n) {
  if (n > static_cast<std::size_t>(INT_MAX))
    throw std::runtime_error("MPI: a message of " + std::to_string(n) +
                             " bytes exceeds INT_MAX; use a smaller batch");
  return static_cast<int>(n);
}

class MpiComm final : public CampaignComm {
 public:
  MpiComm() {
    int provided = 0;
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  ~MpiComm() override { MPI_Finalize(); }
  int rank() const override { return rank_; }
  int size() const override { return size_; }

  void broadcast(std::string& bytes) override {
    std::uint64_t n = bytes.size();
    MPI_Request r;
    check(MPI_Ibcast(&n, 1, MPI_UINT64_T, 0, MPI_COMM_WORLD, &r), "MPI_Ibcast");
    wait_for(r, "MPI_Ibcast");
    bytes.resize(n);
    if (n == 0) return;
    check(MPI_Ibcast(bytes.data(), as_count(n), MPI_BYTE, 0, MPI_COMM_WORLD, &r), "MPI_Ibcast");
    wait_for(r, "MPI_Ibcast");
  }

  std::string gather(const std::string& mine) override {
    const int n = as_count(mine.size());
    std::vector<int> counts(rank_ == 0 ? static_cast<std::size_t>(size_) : 0), displs(counts.size());
    MPI_Request r;
    check(MPI_Igather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD, &r), "MPI_Igather");
    wait_for(r, "MPI_Igather");
    std::string all;
    if (rank_ == 0) {
      std::size_t total = 0;
      for (std::size_t r = 0; r < counts.size(); ++r) {
        displs[r] = as_count(total);
        total += static_cast<std::size_t>(counts[r]);
      }
      all.resize(total);
      as_count(total);
    }
    check(MPI_Igatherv(mine.data(), n, MPI_BYTE, all.data(), counts.data(), displs.data(), MPI_BYTE, 0,
                       MPI_COMM_WORLD, &r),
          "MPI_Igatherv");
    wait_for(r, "MPI_Igatherv");
    return all;
  }

 private:
  int rank_ = 0, size_ = 1;
};

}  // namespace

bool launched_by_mpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"})
    if (std::getenv(v)) return true;
  return false;
}

std::unique_ptr<CampaignComm> make_mpi_comm() { return std::make_unique<MpiComm>(); }

}  // namespace quadtune
