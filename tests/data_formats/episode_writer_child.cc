// A writer process for the crash test: writes frames as fast as it can and prints the
// number of committed frames after each append ("0" once started), until it is killed.
// Usage: episode_writer_child <episode dir> <max frames>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "data_formats/episode.h"
#include "tests/testing/episodes.h"

int main(int argc, char** argv) {
  if (argc != 3) return 2;
  // Tell the parent the process is up (dynamic loading done) before the episode exists.
  if (::write(STDOUT_FILENO, "0\n", 2) < 0) return 1;
  auto meta = dq::testing::synthetic_meta(2, 64, 48);
  dq::episode::WriterOptions opt;
  opt.sync = "none";  // SIGKILL safety does not need fsync; the page cache keeps what was written
  dq::episode::Writer w(argv[1], meta, opt);
  long n = std::atol(argv[2]);
  for (long i = 0; i < n; ++i) {
    w.append(dq::testing::synthetic_frame(i), dq::testing::synthetic_images(i, meta));
    std::string line = std::to_string(i + 1) + "\n";
    if (::write(STDOUT_FILENO, line.data(), line.size()) < 0) return 1;
  }
  w.close({});
  return 0;
}
