// Counting allocators for tests and benchmarks: replaces the global operator new / delete
// (every form) and interposes malloc / calloc / realloc / free / posix_memalign /
// aligned_alloc / memalign, forwarding to glibc's __libc_* entry points, so C++ containers,
// Eigen (malloc), OpenCV (posix_memalign) and MuJoCo (malloc) are all counted.
//
// Include in exactly ONE translation unit of a binary (it defines the replacements).
// Counting is per thread and windowed: while g_window is set, an allocation on a thread whose
// t_control is true adds to g_control (and prints a backtrace to stderr for the first
// 3 - g_traces of them), any other thread's to g_other.
#pragma once
#include <execinfo.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstddef>
#include <cstdio>
#include <new>

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace dq::testing::allocs {
inline std::atomic<bool> g_window{false};      // counting on
inline std::atomic<long> g_control{0};         // allocations on the control thread inside the window
inline std::atomic<long> g_other{0};           // allocations on any other thread inside the window
inline std::atomic<int> g_traces{0};           // backtraces printed (first few control-thread allocations)
inline thread_local bool t_control = false;    // this thread is the control thread
inline thread_local bool t_in_hook = false;    // re-entrancy guard (backtrace() may allocate)

inline void note_alloc(size_t bytes) {
  if (!g_window.load(std::memory_order_relaxed) || t_in_hook) return;
  if (!t_control) {
    g_other.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  g_control.fetch_add(1, std::memory_order_relaxed);
  if (g_traces.fetch_add(1) < 3) {  // where it came from, for the failure message
    t_in_hook = true;
    char msg[96];
    int n = std::snprintf(msg, sizeof msg, "control-thread allocation of %zu bytes at:\n", bytes);
    (void)!write(2, msg, static_cast<size_t>(n));
    void* frames[32];
    int k = backtrace(frames, 32);
    backtrace_symbols_fd(frames, k, 2);
    t_in_hook = false;
  }
}
inline void* counted_new(size_t n) {
  dq::testing::allocs::note_alloc(n);
  void* p = __libc_malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
inline void* counted_new_aligned(size_t n, size_t al) {
  dq::testing::allocs::note_alloc(n);
  void* p = __libc_memalign(al, n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
}  // namespace dq::testing::allocs

extern "C" {
void* malloc(size_t n) {
  dq::testing::allocs::note_alloc(n);
  return __libc_malloc(n);
}
void* calloc(size_t a, size_t b) {
  dq::testing::allocs::note_alloc(a * b);
  return __libc_calloc(a, b);
}
void* realloc(void* p, size_t n) {
  dq::testing::allocs::note_alloc(n);
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
void* memalign(size_t al, size_t n) {
  dq::testing::allocs::note_alloc(n);
  return __libc_memalign(al, n);
}
void* aligned_alloc(size_t al, size_t n) {
  dq::testing::allocs::note_alloc(n);
  return __libc_memalign(al, n);
}
int posix_memalign(void** out, size_t al, size_t n) {
  dq::testing::allocs::note_alloc(n);
  void* p = __libc_memalign(al, n);
  if (!p) return ENOMEM;
  *out = p;
  return 0;
}
}

void* operator new(size_t n) { return dq::testing::allocs::counted_new(n); }
void* operator new[](size_t n) { return dq::testing::allocs::counted_new(n); }
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  dq::testing::allocs::note_alloc(n);
  return __libc_malloc(n ? n : 1);
}
void* operator new[](size_t n, const std::nothrow_t&) noexcept {
  dq::testing::allocs::note_alloc(n);
  return __libc_malloc(n ? n : 1);
}
void* operator new(size_t n, std::align_val_t al) { return dq::testing::allocs::counted_new_aligned(n, static_cast<size_t>(al)); }
void* operator new[](size_t n, std::align_val_t al) { return dq::testing::allocs::counted_new_aligned(n, static_cast<size_t>(al)); }
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, size_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { __libc_free(p); }

