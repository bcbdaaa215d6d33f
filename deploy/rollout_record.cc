#include "deploy/rollout_record.h"

#include <vector>

#include "data_formats/npy.h"

namespace dq::deploy {

void close_rollout(episode::Writer& w, const LoopReport& rep, const std::string& producer, const std::string& notes) {
  episode::Annotations a;
  bool all = !rep.phases.empty();
  for (const auto& p : rep.phases) all &= p.success;
  a.outcome = rep.phases.empty() ? "unknown" : all ? "success" : "failure";
  for (auto p : rep.phases) {
    if (p.frame >= w.frames_written()) p.frame = w.frames_written() - 1;
    a.phases.push_back(p);
  }
  a.notes = notes + "; stopped: " + rep.stop_reason();
  a.extra = {{"loop", rep.to_json()}};
  w.close(a);
  auto ep = episode::Episode::open(w.dir());
  std::vector<int32_t> codes(rep.codes.begin(), rep.codes.end());
  if (static_cast<int64_t>(codes.size()) == ep.num_frames())
    episode::write_derived(ep, "executed_code", npy::serialize(npy::from_int32(codes, {static_cast<int64_t>(codes.size())})),
                           {{"producer", producer}, {"meaning", "hand code index executed at each tick (-1: raw joints)"}});
}

}  // namespace dq::deploy
