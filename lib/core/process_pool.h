// dq/core: jobs in worker processes — for work that needs a process each (a simulator and its
// OpenGL context per worker: dq collect, dq eval).
//
//   int failed = run_in_processes(4, jobs.size(),
//       [&](size_t i) { return run_job(i); },                        // in a child
//       [&](size_t i, const std::string& line) { account(i, line); });  // in the parent, as they end
//
// Worker w (0 .. workers-1) runs jobs w, w + workers, ... in order in a forked child; each job's
// returned line (one line: no '\n') reaches on_result in the parent as soon as the job ends.
// A job that throws ends its worker: the child prints "<log prefix>: error: <message>" on stderr
// and exits 1; the other workers go on. Returns the number of workers that failed (0: every job's
// result was delivered). Threads: call from a single-threaded process (fork); on_result runs on
// the calling thread. Throws dq::Error if pipe() or fork() fails.
#pragma once
#include <cstddef>
#include <functional>
#include <string>

namespace dq {

int run_in_processes(int workers, size_t num_jobs, const std::function<std::string(size_t)>& run,
                     const std::function<void(size_t, const std::string&)>& on_result);

}  // namespace dq
