// deploy: a policy rollout saved as an episode (`dq deploy --record`, `dq eval --record`).
//
// The control loop appends every tick to the episode::Writer (images, measured state, sent
// commands); close_rollout() then writes the annotations from the loop's report (outcome from
// the task's phases, each phase's frame clamped to the frames written, the loop report in
// extra) and derived/executed_code: the hand code index executed at each tick (-1 where the
// scheme sends raw joints or nothing was commanded yet).
#pragma once
#include <filesystem>
#include <string>

#include "data_formats/episode.h"
#include "deploy/control_loop.h"

namespace dq::deploy {

// Closes the writer with the rollout's annotations and writes derived/executed_code when the
// report has one code per recorded frame. `notes` goes into the annotations.
// `producer` ("dq deploy", "dq eval") is recorded in the derived data's provenance.
void close_rollout(episode::Writer& w, const LoopReport& rep, const std::string& producer, const std::string& notes);

}  // namespace dq::deploy
