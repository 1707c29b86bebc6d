// MPI for `quadtune verify`, `tune` and `reproduce` (built when CMake finds MPI:
// QUADTUNE_HAVE_MPI). `mpirun -np K quadtune verify ...` runs K ranks: each flies its share of
// every batch, rank 0 gathers the records and writes the files (experiments/workflows/verify_run.h,
// "The loop"); tune: experiments/workflows/tune_ranks.h; reproduce: experiments/study/reproduce.h.
//
// MPI is initialised only when an MPI launcher started the process (its environment names the
// job size: OMPI_COMM_WORLD_SIZE for Open MPI, PMI_SIZE for MPICH/Hydra, PMIX_RANK for PMIx), so a
// plain `quadtune verify` and every other command never touch MPI.
#pragma once

#include <memory>

#include "experiments/workflows/verify_run.h"

namespace quadtune {

// True when the environment says an MPI launcher started this process.
bool launched_by_mpi();

// MPI_COMM_WORLD as a CampaignComm: MPI_Init_thread (funneled: only the main thread calls MPI;
// OpenMP threads fly) on construction, MPI_Finalize on destruction. Throws std::runtime_error if
// MPI cannot start. Construct at most once per process.
std::unique_ptr<CampaignComm> make_mpi_comm();

}  // namespace quadtune
