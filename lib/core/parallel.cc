#include "core/parallel.h"

#include <algorithm>
#include <condition_variable>
#include <cstdlib>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace dq {
namespace {

thread_local bool t_in_worker = false;

int default_threads() {
  if (const char* e = std::getenv("DQ_THREADS")) {
    int v = std::atoi(e);
    if (v > 0) return v;
  }
  unsigned hc = std::thread::hardware_concurrency();
  int n = hc ? static_cast<int>(hc) : 1;
  // Processes of an MPI job on this machine share its cores (OpenMPI, then MPICH's variable).
  for (const char* k : {"OMPI_COMM_WORLD_LOCAL_SIZE", "MPI_LOCALNRANKS"})
    if (const char* e = std::getenv(k)) {
      int local = std::atoi(e);
      if (local > 1) return std::max(1, n / local);
    }
  return n;
}

class Pool {
 public:
  explicit Pool(int n) {
    for (int i = 0; i < n - 1; ++i) workers_.emplace_back([this] { loop(); });
  }
  ~Pool() {
    {
      std::lock_guard<std::mutex> l(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    for (auto& w : workers_) w.join();
  }
  int size() const { return static_cast<int>(workers_.size()) + 1; }

  // Runs job(k) for k in [0, count) on the workers and the caller. The pool serves one caller
  // at a time: returns false at once (running nothing) if another thread's run is in progress.
  bool try_run(int64_t count, const std::function<void(int64_t)>& job) {
    std::unique_lock<std::mutex> busy(run_mu_, std::try_to_lock);
    if (!busy.owns_lock()) return false;
    std::unique_lock<std::mutex> l(mu_);
    job_ = &job;
    count_ = count;
    next_ = 0;
    pending_ = count;
    error_ = nullptr;
    ++generation_;
    l.unlock();
    cv_.notify_all();
    work();
    l.lock();
    done_cv_.wait(l, [this] { return pending_ == 0; });
    job_ = nullptr;
    if (error_) std::rethrow_exception(error_);
    return true;
  }

 private:
  void work() {
    for (;;) {
      int64_t k;
      const std::function<void(int64_t)>* job;
      {
        std::lock_guard<std::mutex> l(mu_);
        if (!job_ || next_ >= count_) return;
        k = next_++;
        job = job_;
      }
      try {
        (*job)(k);
      } catch (...) {
        std::lock_guard<std::mutex> l(mu_);
        if (!error_) error_ = std::current_exception();
      }
      std::lock_guard<std::mutex> l(mu_);
      if (--pending_ == 0) done_cv_.notify_all();
    }
  }
  void loop() {
    t_in_worker = true;
    uint64_t seen = 0;
    for (;;) {
      {
        std::unique_lock<std::mutex> l(mu_);
        cv_.wait(l, [&] { return stop_ || (generation_ != seen && job_ && next_ < count_); });
        if (stop_) return;
        seen = generation_;
      }
      work();
    }
  }

  std::vector<std::thread> workers_;
  std::mutex run_mu_;  // held by the caller of a run
  std::mutex mu_;
  std::condition_variable cv_, done_cv_;
  const std::function<void(int64_t)>* job_ = nullptr;
  int64_t count_ = 0, next_ = 0, pending_ = 0;
  uint64_t generation_ = 0;
  std::exception_ptr error_;
  bool stop_ = false;
};

std::mutex g_pool_mu;
int g_threads = 0;
Pool* g_pool = nullptr;

Pool& pool() {
  std::lock_guard<std::mutex> l(g_pool_mu);
  if (g_threads <= 0) g_threads = default_threads();
  if (!g_pool || g_pool->size() != g_threads) {
    delete g_pool;
    g_pool = new Pool(g_threads);
  }
  return *g_pool;
}

}  // namespace

SerialScope::SerialScope() : prev_(t_in_worker) { t_in_worker = true; }
SerialScope::~SerialScope() { t_in_worker = prev_; }

void set_num_threads(int n) {
  std::lock_guard<std::mutex> l(g_pool_mu);
  g_threads = n > 0 ? n : default_threads();
}

int num_threads() {
  std::lock_guard<std::mutex> l(g_pool_mu);
  if (g_threads <= 0) g_threads = default_threads();
  return g_threads;
}

int64_t parallel_ranges(int64_t n, int64_t grain) {
  if (n <= 0) return 0;
  grain = std::max<int64_t>(1, grain);
  int64_t by_grain = (n + grain - 1) / grain;
  return std::max<int64_t>(1, std::min<int64_t>(num_threads(), by_grain));
}

void parallel_for(int64_t n, int64_t grain, const std::function<void(int64_t, int64_t)>& fn) {
  if (n <= 0) return;
  int64_t ranges = parallel_ranges(n, grain);
  if (ranges == 1 || t_in_worker) {
    fn(0, n);
    return;
  }
  auto bounds = [n, ranges](int64_t k) { return n * k / ranges; };
  bool ran = pool().try_run(ranges, [&](int64_t k) {
    bool was = t_in_worker;
    t_in_worker = true;
    try {
      fn(bounds(k), bounds(k + 1));
    } catch (...) {
      t_in_worker = was;
      throw;
    }
    t_in_worker = was;
  });
  if (!ran) fn(0, n);  // another thread holds the pool: run on this one rather than wait
}

}  // namespace dq
