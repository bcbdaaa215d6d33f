// deploy: a protocol's trials spread over processes and machines, and joined again.
//
//   mpirun -np N dq eval P --out D       rank r runs every N-th missing trial (r, r+N, ...);
//                                        rank 0 collects every rank's trial files over MPI
//                                        (no shared file system needed) and writes the table
//   dq eval P --out D_k --shard K/N      a job-array task: trial j of the protocol's full list
//                                        ((policy, trial) in protocol order) is shard j mod N's;
//                                        K is 0-based (SLURM_ARRAY_TASK_ID) and runs the
//                                        missing ones of its share, writing no table
//   dq eval P --out D --merge D_0 D_1 …  copies the shards' trial files (and their videos and
//                                        plots) into D and writes results.md / results.csv
//
// Every trial is independent and seeded by its placement, so who runs it does not change its
// file: one process, N ranks and N shards write the same trial files (the timing fields of
// `extra` aside). A resume with another N or another split works, since what runs is always
// "the trials whose file is missing".
#pragma once
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "deploy/protocol.h"

namespace dq::deploy {

struct Shard {
  int index = 0, count = 1;  // 0 <= index < count
  bool all() const { return count == 1; }
};
// "K/N" with 0 <= K < N <= 100000; throws dq::UsageError naming the option otherwise.
Shard parse_shard(const std::string& spec);

// (policy index, trial) in protocol order: the full list the shards divide.
std::vector<std::pair<int, int>> all_trials(const Protocol& p);
// The items of `list` with position j such that j mod count == index.
std::vector<std::pair<int, int>> take_share(const std::vector<std::pair<int, int>>& list, int index, int count);

// Copies every trial file of protocol `p` found under each of `shards` into `out` (with the
// files they link: the trial's video and plot), checking each against the protocol. A trial
// present in two shards with different outcomes is refused (dq::Error naming both files);
// one already in `out` is kept. Returns the number of trial files copied.
int merge_trials(const std::filesystem::path& out, const std::vector<std::filesystem::path>& shards, const Protocol& p);

}  // namespace dq::deploy
