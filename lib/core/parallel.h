// dq/core: the one parallel-for. A process-wide pool sized by set_num_threads()
// (the CLI's --threads, else env DQ_THREADS, else the hardware concurrency, divided by the
// number of MPI processes on this machine when launched by mpirun).
// Work is split into contiguous static ranges, so a kernel that writes disjoint rows per
// range is deterministic. Runs inline when there is one thread, one range, or when called
// from inside a pool worker (no nested parallelism). The pool serves one calling thread at a
// time: a parallel_for on another thread while it is busy (e.g. the recorder on the control
// thread while the inference thread runs the policy) runs inline on that thread, never waiting.
#pragma once
#include <cstdint>
#include <functional>

namespace dq {

void set_num_threads(int n);  // n <= 0: default
int num_threads();

// Calls fn(begin, end) over a partition of [0, n) into at most num_threads() ranges of
// at least `grain` items each. Blocks until all ranges are done; rethrows the first
// exception thrown by fn.
void parallel_for(int64_t n, int64_t grain, const std::function<void(int64_t, int64_t)>& fn);

// While one is alive, parallel_for on this thread runs inline (for a helper thread that must
// leave the pool to another, e.g. the training data path building the next batch while the
// step runs).
class SerialScope {
 public:
  SerialScope();
  ~SerialScope();
  SerialScope(const SerialScope&) = delete;
  SerialScope& operator=(const SerialScope&) = delete;

 private:
  bool prev_;
};

// Same partition rule, exposed so callers can size per-range scratch: the number of
// ranges parallel_for(n, grain, ...) will use.
int64_t parallel_ranges(int64_t n, int64_t grain);

}  // namespace dq
