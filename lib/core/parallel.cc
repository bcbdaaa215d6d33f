#include "core/parallel.h"

#include <algorithm>
#include <atomic>
#include <chrono>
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

// How long an idle thread spins before it sleeps, in microseconds (env DQ_SPIN_US, default
// 200, 0 = always sleep). The ops of a batch-1 UNet pass come back to back a few microseconds
// apart, and waking a sleeping thread costs tens of microseconds (a futex call on each side):
// spinning across those gaps is what OpenMP runtimes do (GOMP_SPINCOUNT). A thread that has
// spun this long without work sleeps, so an idle process does not burn its cores.
int64_t spin_ns() {
  static const int64_t ns = [] {
    int64_t us = 200;
    if (const char* e = std::getenv("DQ_SPIN_US")) us = std::clamp<int64_t>(std::atoll(e), 0, 100000);
    return us * 1000;
  }();
  return ns;
}

inline void cpu_relax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

// Spins until pred() holds or spin_ns() have passed; returns pred().
template <class Pred>
bool spin_until(Pred pred) {
  const int64_t limit = spin_ns();
  if (limit <= 0) return pred();
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0;; ++i) {
    if (pred()) return true;
    for (int k = 0; k < 16; ++k) cpu_relax();
    if ((i & 63) == 63 &&
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count() > limit)
      return pred();
  }
}

class Pool {
 public:
  explicit Pool(int n) {
    for (int i = 0; i < n - 1; ++i) workers_.emplace_back([this] { loop(); });
  }
  ~Pool() {
    {
      std::lock_guard<std::mutex> l(mu_);
      stop_.store(true);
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
    {
      std::lock_guard<std::mutex> l(mu_);
      job_ = &job;
      count_ = count;
      next_ = 0;
      pending_.store(count);
      error_ = nullptr;
      generation_.fetch_add(1);
    }
    // Sleeping workers need the futex; spinning ones see the generation change by themselves.
    if (sleepers_.load() > 0) cv_.notify_all();
    work();
    if (!spin_until([this] { return pending_.load(std::memory_order_acquire) == 0; })) {
      std::unique_lock<std::mutex> l(mu_);
      caller_waiting_.store(true);
      done_cv_.wait(l, [this] { return pending_.load() == 0; });
      caller_waiting_.store(false);
    }
    std::lock_guard<std::mutex> l(mu_);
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
      // The last range done: wake the caller only if it went to sleep (it re-checks pending_
      // under mu_ after announcing itself, so the notify below cannot be lost).
      if (pending_.fetch_sub(1) == 1 && caller_waiting_.load()) {
        std::lock_guard<std::mutex> l(mu_);
        done_cv_.notify_all();
      }
    }
  }
  void loop() {
    t_in_worker = true;
    uint64_t seen = 0;
    for (;;) {
      spin_until([&] { return stop_.load(std::memory_order_relaxed) || generation_.load(std::memory_order_acquire) != seen; });
      {
        std::unique_lock<std::mutex> l(mu_);
        if (!stop_.load() && generation_.load() == seen) {
          sleepers_.fetch_add(1);
          cv_.wait(l, [&] { return stop_.load() || generation_.load() != seen; });
          sleepers_.fetch_sub(1);
        }
        if (stop_.load()) return;
        seen = generation_.load();
      }
      work();
    }
  }

  std::vector<std::thread> workers_;
  std::mutex run_mu_;  // held by the caller of a run
  std::mutex mu_;      // guards job_, count_, next_, error_; the cvs wait on it
  std::condition_variable cv_, done_cv_;
  const std::function<void(int64_t)>* job_ = nullptr;
  int64_t count_ = 0, next_ = 0;
  std::atomic<int64_t> pending_{0};
  std::atomic<uint64_t> generation_{0};  // changed under mu_, read without it while spinning
  std::atomic<int> sleepers_{0};         // workers blocked (or about to block) on cv_
  std::atomic<bool> caller_waiting_{false};
  std::exception_ptr error_;
  std::atomic<bool> stop_{false};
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
