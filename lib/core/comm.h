// dq/core: the job's processes for work spread over processes and machines (MPI).
//
//   mpirun -np 4 dq train ...      data-parallel training (trainers/data_parallel.h)
//   mpirun -np 4 dq eval ...       trials split between the ranks (dq eval)
//
// Without an MPI launcher (no OMPI_COMM_WORLD_SIZE / PMI_SIZE / PMIX_RANK in the environment)
// MPI is never initialised and the world is this one process: every call is then a no-op or
// the identity. Only the thread that first calls world() may call the collective methods
// (MPI_THREAD_FUNNELED); every rank must make the same collective calls in the same order.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace dq {

class Comm {
 public:
  // The job's processes; MPI is initialised on the first call when under a launcher.
  static Comm& world();
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool distributed() const { return size_ > 1; }
  // Element-wise sums over all ranks, in place (MPI_Allreduce); no-ops for one process.
  void sum(double* data, int64_t n) const;
  void sum(float* data, int64_t n) const;
  void barrier() const;
  // Rank 0's value on every rank (MPI_Bcast); at most 2^31 - 1 bytes.
  void broadcast(std::string& s) const;
  // Every rank's string, in rank order, on rank 0 (empty on the others); at most 2^31 - 1 bytes
  // in all.
  std::vector<std::string> gather(const std::string& mine) const;
  // Ends every rank of the job (after an error on one rank, so the others do not wait forever).
  [[noreturn]] void abort(int code) const;

 private:
  Comm();
  int rank_ = 0, size_ = 1;
  bool mpi_ = false;
};

}  // namespace dq
