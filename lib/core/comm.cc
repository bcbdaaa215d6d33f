#include "core/comm.h"

#include <cstdlib>
#include <limits>
#include <numeric>

#include <mpi.h>

#include <fmt/format.h>

#include "core/error.h"

namespace dq {
namespace {

bool under_launcher() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"})
    if (std::getenv(v)) return true;
  return false;
}

void check(int rc, const char* what) {
  if (rc != MPI_SUCCESS) {
    char msg[MPI_MAX_ERROR_STRING];
    int len = 0;
    MPI_Error_string(rc, msg, &len);
    throw Error(fmt::format("MPI {}: {}", what, std::string(msg, static_cast<size_t>(len))));
  }
}

void finalize() {
  int done = 0;
  MPI_Finalized(&done);
  if (!done) MPI_Finalize();
}

// MPI counts are int: large buffers go in pieces.
template <class T>
void allreduce(T* data, int64_t n, MPI_Datatype type) {
  constexpr int64_t kMax = std::numeric_limits<int>::max() / 2;
  for (int64_t off = 0; off < n; off += kMax) {
    int count = static_cast<int>(std::min(kMax, n - off));
    check(MPI_Allreduce(MPI_IN_PLACE, data + off, count, type, MPI_SUM, MPI_COMM_WORLD), "allreduce");
  }
}

}  // namespace

Comm::Comm() {
  if (!under_launcher()) return;
  int inited = 0;
  MPI_Initialized(&inited);
  if (!inited) {
    int provided = 0;
    // Only the thread that calls Comm's methods uses MPI; the rest are compute threads.
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "init");
    std::atexit(finalize);
  }
  mpi_ = true;
  check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "rank");
  check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "size");
}

Comm& Comm::world() {
  static Comm c;
  return c;
}

void Comm::sum(double* data, int64_t n) const {
  if (distributed() && n > 0) allreduce(data, n, MPI_DOUBLE);
}
void Comm::sum(float* data, int64_t n) const {
  if (distributed() && n > 0) allreduce(data, n, MPI_FLOAT);
}
void Comm::barrier() const {
  if (distributed()) check(MPI_Barrier(MPI_COMM_WORLD), "barrier");
}
void Comm::broadcast(std::string& s) const {
  if (!distributed()) return;
  int64_t n = static_cast<int64_t>(s.size());
  check(MPI_Bcast(&n, 1, MPI_INT64_T, 0, MPI_COMM_WORLD), "broadcast");
  if (n < 0 || n > std::numeric_limits<int>::max()) throw Error(fmt::format("MPI broadcast: {} bytes", n));
  s.resize(static_cast<size_t>(n));
  if (n) check(MPI_Bcast(s.data(), static_cast<int>(n), MPI_CHAR, 0, MPI_COMM_WORLD), "broadcast");
}

std::vector<std::string> Comm::gather(const std::string& mine) const {
  if (!distributed()) return {mine};
  if (mine.size() > static_cast<size_t>(std::numeric_limits<int>::max()))
    throw Error(fmt::format("MPI gather: {} bytes from rank {}", mine.size(), rank_));
  int n = static_cast<int>(mine.size());
  std::vector<int> sizes(rank_ == 0 ? size_ : 0);
  check(MPI_Gather(&n, 1, MPI_INT, sizes.data(), 1, MPI_INT, 0, MPI_COMM_WORLD), "gather");
  std::vector<int> offsets(sizes.size(), 0);
  int64_t total = 0;
  for (size_t r = 0; r < sizes.size(); ++r) {
    offsets[r] = static_cast<int>(total);
    total += sizes[r];
  }
  if (total > std::numeric_limits<int>::max()) throw Error(fmt::format("MPI gather: {} bytes in all", total));
  std::string all(static_cast<size_t>(total), '\0');
  check(MPI_Gatherv(mine.data(), n, MPI_CHAR, all.data(), sizes.data(), offsets.data(), MPI_CHAR, 0, MPI_COMM_WORLD),
        "gather");
  std::vector<std::string> out;
  for (size_t r = 0; r < sizes.size(); ++r) out.push_back(all.substr(static_cast<size_t>(offsets[r]), static_cast<size_t>(sizes[r])));
  return out;
}

void Comm::abort(int code) const {
  if (mpi_) MPI_Abort(MPI_COMM_WORLD, code);
  std::exit(code);
}

}  // namespace dq
