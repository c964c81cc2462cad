#pragma once
// Running a sweep's jobs (pipeline/run/sweep.h) as `codiff sweep` and `codiff paper` do:
// this rank's share, each job exactly as `codiff run` would run it, then rank 0's merge.

#include <mpi.h>

#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>

#include "pipeline/run/sweep.h"

namespace codiff::tools {

// MPI for as long as the sweep runs, when mpirun started this process (OpenMPI sets
// OMPI_COMM_WORLD_SIZE); otherwise one rank and no MPI at all.
class MpiSession {
 public:
  MpiSession() {
    if (std::getenv("OMPI_COMM_WORLD_SIZE") == nullptr) return;
    int initialised = 0;
    MPI_Initialized(&initialised);
    if (!initialised) MPI_Init(nullptr, nullptr);
    active_ = true;
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &ranks_);
  }
  ~MpiSession() {
    if (active_) MPI_Finalize();
  }
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
  int rank() const { return rank_; }
  int ranks() const { return ranks_; }
  /// Waits for every rank. A rank done with its jobs sleeps between checks instead of spinning a
  /// core, as OpenMPI's MPI_Barrier does, while the others still run theirs.
  void Barrier() const {
    if (!active_) return;
    MPI_Request request;
    MPI_Ibarrier(MPI_COMM_WORLD, &request);
    for (int done = 0; MPI_Test(&request, &done, MPI_STATUS_IGNORE), !done;) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  /// Rank 0's `value`, on every rank.
  int Broadcast(int value) const {
    if (active_) MPI_Bcast(&value, 1, MPI_INT, 0, MPI_COMM_WORLD);
    return value;
  }

 private:
  bool active_ = false;
  int rank_ = 0, ranks_ = 1;
};

/// Runs `mpi`'s share of the jobs of `sweep` into `out` (skipping finished ones; none with
/// `merge_only`), waits for every rank, and on rank 0 merges them into out/sweep.json, sweep.csv
/// and sweep.md and returns the merge (other ranks: an empty result). A failed job is written
/// with its error and the others go on. `label` names the progress bar.
pipeline::SweepResult RunSweepJobs(const pipeline::SweepConfig& sweep, const std::string& out,
                                   const MpiSession& mpi, const std::string& label,
                                   bool merge_only = false);

}  // namespace codiff::tools
