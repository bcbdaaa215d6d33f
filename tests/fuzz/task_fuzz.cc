// Fuzzes the task-file reader (lib/sim/task_file.cc): parse_yaml() then parse_task_file(), and on
// what it accepts the scene it lays out for two seeds (Task::build, layout, script) and the cell's
// MJCF text (Cell::xml, no MuJoCo compile). Property: nothing from the file reaches the MJCF as
// markup (no <include>). Mesh files resolve in a scratch folder holding one small cube.obj.
#include "sim/task_file.h"

#include "core/config.h"
#include "core/error.h"
#include "core/rng.h"
#include "sim/cell.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

const std::string& base_dir() {
  static const std::string dir = [] {
    const auto d = dq::fuzz::scratch_dir() / "task_base";
    dq::fuzz::write_file(d / "cube.obj",
                         "v -0.02 -0.02 -0.02\nv 0.02 -0.02 -0.02\nv 0.02 0.02 -0.02\nv -0.02 0.02 -0.02\n"
                         "v -0.02 -0.02 0.02\nv 0.02 -0.02 0.02\nv 0.02 0.02 0.02\nv -0.02 0.02 0.02\n"
                         "f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\n"
                         "f 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n");
    return d.string();
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string in = dq::fuzz::bytes(data, size);
  // Device and kernel files as mesh paths would block or stream forever: not what is fuzzed here.
  for (const char* p : {"/dev", "/proc", "/sys"})
    if (in.find(p) != std::string::npos) return 0;
  try {
    const nlohmann::json doc = dq::config::parse_yaml(in, "fuzz_task.yaml");
    auto task = dq::sim::parse_task_file(doc, "fuzz_task.yaml", base_dir());
    (void)task->name();
    (void)task->phases();
    (void)task->time_limit();
    (void)task->script();
    for (uint64_t seed : {0ull, 1000ull}) {
      dq::Rng rng(seed);
      const dq::sim::SceneSpec scene = task->build(rng);
      (void)task->layout().dump();
      dq::sim::CellOptions opt;
      opt.cameras.clear();
      const std::string xml = dq::sim::Cell::xml(scene, opt);
      DQ_FUZZ_CHECK(xml.find("<include") == std::string::npos);
    }
  } catch (const dq::Error&) {
  }
  return 0;
}
