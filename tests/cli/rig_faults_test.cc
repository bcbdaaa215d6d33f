// The rig's fault-injection suite (issue 29): `dq collect --rig` records a teleoperated episode on
// the emulated rig (rig_fixture.h: the emulated arm logging every command it gets, an emulated
// ROHand and gForce glove on pseudo-terminals, a playback camera, the VR controller as a scripted
// page) and each test injects one fault while the episode is being recorded: a frozen camera, an
// unplugged camera, a silent and an unplugged glove, ROHand CRC errors (one, absorbed by the
// driver's retry, and persistent) and a stuck finger, the VR stream stalled (reconnected within
// 0.5 s) and lost, SIGINT and SIGTERM at a random moment (seeded), and a disk that stalls the
// recorder for 3 s (rename() interposed in this binary, the writer's commit of each image).
//
// For each, from the arm's own log and the dataset on disk: whether the safe stop ran and how
// long after the fault, how far the arm was told to move after the fault, whether any non-finite
// or out-of-box target reached it, the frames on disk against the ticks recorded, the episode's
// outcome, and whether `dq data validate` accepts it. A fault that should stop the arm must stop it
// (and nothing is taken after the stop); the others must not; every episode validates and loses at
// most the frame being written. The table is printed, and written to $DQ_FAULT_TABLE when set
// (docs/reliability.md shows one).
#include <dlfcn.h>
#include <signal.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <regex>

#include "data_formats/episode.h"
#include "tests/cli/rig_fixture.h"
#include "tests/testing/episodes.h"
#include "tests/testing/testing.h"

// A disk that stalls: the next rename() (the episode writer commits each image file by renaming
// it into place) sleeps for g_stall_ms first. Defined here, it takes the place of libc's for this
// binary; the real one is found with dlsym.
static std::atomic<int> g_stall_ms{0};
static std::atomic<double> g_stall_began{0};
extern "C" int rename(const char* from, const char* to) noexcept {
  using Fn = int (*)(const char*, const char*);
  static const Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "rename"));
  if (const int ms = g_stall_ms.exchange(0); ms > 0) {
    g_stall_began = std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
  }
  return real(from, to);
}

namespace dq::hw {
namespace {

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

struct Row {
  std::string fault, expected;
  int code = 0;
  std::string line;        // dq's last line on stderr
  double stop_ms = -1;     // from the fault to the arm's stop (-1: no stop)
  double moved_mm = 0;     // farthest target after the fault from the last one before it
  int bad_targets = 0;     // non-finite (refused) or outside the arm's box (clamped)
  int after_stop = 0;      // targets the arm took after its stop
  int64_t frames = 0, ticks = 0;  // frames on disk; ticks of the recording (from the arm's log)
  std::string outcome;
  bool valid = false;
};
std::vector<Row>& table() {
  static std::vector<Row> rows;
  return rows;
}

struct Move {
  double t;
  Eigen::Vector3d p;
  bool ignored, clamped;
};

// One recording with a fault. `inject` runs once the episode has been recording for 0.8 s (the
// arm moving 3 cm) and returns the fault's time (steady clock); then the controller streams the
// hand still for `after_s`, pressing A (success) at the end unless the session has ended.
struct Scenario {
  Scenario(std::string f, std::string e, bool s = true) : fault(std::move(f)), expected(std::move(e)), stops(s) {}
  std::string fault, expected;
  bool stops = true;
  double after_s = 2.0;
  // When the fault's moment is known only afterwards (a frozen camera): from dq's last line and
  // the arm's stop time.
  std::function<double(const std::string& line, double t_stop)> fault_time;
};

Row run(Rig& rig, const Scenario& sc, const std::function<double(Rig&, std::unique_ptr<testing::XrClient>&)>& inject) {
  testing::StdinFrom no_terminal;
  testing::CliResult r{};
  std::thread dq([&] {
    r = testing::run_dq({"collect", "--rig", rig.path, "--task", "pick_place", "--episodes", "1", "--session-seconds", "30",
                         "--out", rig.out});
  });
  double t_a = 0, t_fault = 0;
  try {
    auto c = rig.connect();
    stream(*c, 0.4, [](double) { return 0.0; }, false, false);  // reference pose
    t_a = now_s();
    stream(*c, 0.3, [](double) { return 0.0; }, false, true);   // A: start
    stream(*c, 0.8, [](double u) { return 0.03 * u; }, false, false);
    t_fault = inject(rig, c);
    if (c) {
      stream(*c, sc.after_s, [](double) { return 0.03; }, false, false);
      stream(*c, 0.3, [](double) { return 0.03; }, false, true);  // A: end as a success (if still recording)
      stream(*c, 1.0, [](double) { return 0.03; }, false, false);
    }
  } catch (const std::exception& e) {
    ADD_FAILURE() << sc.fault << ": controller: " << e.what();
  }
  dq.join();

  Row row;
  row.fault = sc.fault;
  row.expected = sc.expected;
  row.code = r.code;
  {
    std::string last, line;
    std::istringstream in(r.err);
    while (std::getline(in, line))
      if (!line.empty() && line.find('\r') == std::string::npos) last = line;
    last = std::regex_replace(last, std::regex("/tmp/[A-Za-z_]+-[0-9]+-[0-9]+"), "$TMP");  // the same in every run
    row.line = last.size() > 150 ? last.substr(0, 147) + "..." : last;
  }
  // The arm's log.
  std::vector<Move> moves;
  double t_stop = -1;
  std::ifstream in(rig.arm_log);
  for (std::string line; std::getline(in, line);) {
    const auto j = nlohmann::json::parse(line);
    const double t = j["t"].get<double>();
    if (j.contains("move")) {
      const auto& m = j["move"];
      moves.push_back({t, Eigen::Vector3d(m[0].get<double>(), m[1].get<double>(), m[2].get<double>()),
                       j.value("ignored", false), j.value("clamped", false)});
      row.bad_targets += j.value("clamped", false);
    }
    if (j.contains("refused")) ++row.bad_targets;
    if (j.contains("stop") && t_stop < 0) t_stop = t;
  }
  if (sc.fault_time) t_fault = sc.fault_time(row.line, t_stop);
  if (t_stop >= 0) row.stop_ms = 1000 * (t_stop - t_fault);
  Eigen::Vector3d before = moves.empty() ? Eigen::Vector3d::Zero() : moves.front().p;
  for (const auto& m : moves) {
    if (m.ignored) continue;
    if (m.t <= t_fault) before = m.p;
    if (t_stop >= 0 && m.t > t_stop) ++row.after_stop;
  }
  for (const auto& m : moves)
    if (!m.ignored && m.t > t_fault) row.moved_mm = std::max(row.moved_mm, 1000 * (m.p - before).norm());
  for (const auto& m : moves)  // one target per tick; the recording began at the first tick after A
    if (m.t > t_a && (t_stop < 0 || m.t <= t_stop)) ++row.ticks;
  // The dataset.
  try {
    const auto ds = episode::Dataset::open(rig.out);
    if (!ds.episodes().empty()) {
      const auto ep = ds.episode(0);
      row.frames = ep.num_frames();
      row.outcome = ep.annotations().outcome;
    }
    row.valid = testing::run_dq({"data", "validate", rig.out}).code == 0;
  } catch (const std::exception& e) {
    row.outcome = std::string("unreadable: ") + e.what();
  }

  // What every fault must give.
  EXPECT_EQ(row.bad_targets, 0) << sc.fault;
  EXPECT_TRUE(row.valid) << sc.fault << ": " << r.err;
  EXPECT_EQ(row.after_stop, 0) << sc.fault;
  EXPECT_LE(row.moved_mm, 30.0) << sc.fault;  // a tick or two of the operator's 3 cm/s, or the teleop limit
  if (sc.stops) {
    EXPECT_GE(row.stop_ms, 0) << sc.fault << ": the arm was not stopped; " << r.err;
    EXPECT_EQ(row.outcome, "aborted") << sc.fault;
    // At most the frame being written lost (the recording's first tick may fall either side of A's edge).
    EXPECT_GE(row.frames, row.ticks - 2) << sc.fault;
  } else {
    EXPECT_LT(row.stop_ms, 0) << sc.fault << ": stopped; " << r.err;
    EXPECT_EQ(row.code, 0) << sc.fault << ": " << r.err;
    EXPECT_EQ(row.outcome, "success") << sc.fault;
  }
  table().push_back(row);
  return row;
}

// A recording whose camera global_left streams at 30 Hz: `frames` frames.
std::string write_camera(const std::filesystem::path& dir, int frames) {
  episode::Meta m = testing::synthetic_meta(1);
  m.cameras[0].name = "global_left";
  episode::Writer w(dir, m);
  for (int i = 0; i < frames; ++i) {
    episode::Frame f = testing::synthetic_frame(i);
    f.t = i / 30.0;
    w.append(f, testing::synthetic_images(i, m));
  }
  w.close(episode::Annotations{});
  return dir.string();
}

// The camera's 5 s recording is played once (loop: false): it freezes, its last image handed
// again, while the episode records. The fault's moment is when that image became too old to use
// (dq's line gives its age at the check: N ms, against the 100 ms limit).
TEST(RigFaults, FrozenCamera) {
  testing::TempDir cams("rigfaults_cam");
  Rig rig;
  rig.camera = write_camera(cams / "ep_000000", 150) + ", loop: false";
  rig.write(fmt::format("vr: {{driver: webxr, port: {}}}", rig.port));
  Scenario sc{"camera frozen (its last image handed again)", "stop"};
  sc.fault_time = [](const std::string& line, double t_stop) {
    std::smatch m;
    if (!std::regex_search(line, m, std::regex("is (\\d+) ms old"))) return t_stop;
    return t_stop - (std::stod(m[1]) - 100) / 1000;
  };
  const Row row = run(rig, sc, [&](Rig&, auto& c) {
    stream(*c, 6.0, [](double) { return 0.03; }, false, false);  // until the session ends it
    c.reset();
    return 0.0;
  });
  EXPECT_NE(row.line.find("camera global_left"), std::string::npos) << row.line;
}

// The camera's files vanish mid-stream (as a camera that drops off USB fails its stream).
TEST(RigFaults, UnpluggedCamera) {
  testing::TempDir cams("rigfaults_cam");
  Rig rig;
  const auto dir = cams / "ep_000000";
  rig.camera = write_camera(dir, 300);
  rig.write(fmt::format("vr: {{driver: webxr, port: {}}}", rig.port));
  run(rig, {"camera unplugged (its stream fails)", "stop"}, [&](Rig&, auto&) {
    const double t = now_s();
    std::filesystem::remove_all(dir / "cameras" / "global_left");
    return t;
  });
}

TEST(RigFaults, SilentGlove) {
  Rig rig;
  run(rig, {"glove silent (port open, no frames)", "stop"}, [](Rig& r, auto&) {
    const double t = now_s();
    r.glove.go_silent();
    return t;
  });
}

TEST(RigFaults, UnpluggedGlove) {
  Rig rig;
  run(rig, {"glove unplugged", "stop"}, [](Rig& r, auto&) {
    const double t = now_s();
    r.glove.unplug();
    return t;
  });
}

TEST(RigFaults, OneCrcErrorIsRetried) {
  Rig rig;
  run(rig, {"ROHand: one answer with a bad CRC", "retried; goes on", false}, [](Rig& r, auto&) {
    const double t = now_s();
    r.hand.corrupt_next(1);
    return t;
  });
}

TEST(RigFaults, PersistentCrcErrors) {
  Rig rig;
  run(rig, {"ROHand: every answer with a bad CRC", "stop"}, [](Rig& r, auto&) {
    const double t = now_s();
    r.hand.corrupt_next(1000000);
    return t;
  });
}

// The glove's open/close cycle keeps the hand's targets changing, so the stuck finger's
// exception answer (EC04, ERR_STATUS_STUCK) comes with the next write.
TEST(RigFaults, StuckFinger) {
  Rig rig(std::vector<std::array<uint16_t, kGloveChannels>>{});
  run(rig, {"ROHand: a stuck finger", "stop"}, [](Rig& r, auto&) {
    const double t = now_s();
    r.hand.set_stuck(2, true);
    return t;
  });
}

// The page drops its WebSocket for 0.3 s (under the 0.5 s after which the stream counts as lost)
// and reconnects: the arm holds, then goes on.
TEST(RigFaults, XrStreamStalled) {
  Rig rig;
  run(rig, {"VR stream stalled 0.3 s (reconnects)", "holds; goes on", false}, [](Rig& r, auto& c) {
    const double t = now_s();
    c.reset();
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    c = r.connect();
    return t;
  });
}

// The page stops sending (its connection open) for 1.5 s: lost after 0.5 s.
TEST(RigFaults, XrStreamLost) {
  Rig rig;
  run(rig, {"VR stream lost (no frames for 1.5 s)", "stop"}, [](Rig&, auto& c) {
    const double t = now_s();
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
    c.reset();
    return t;
  });
}

// A signal at a random moment of the recording (seeded: the same moments every run).
double random_delay(int salt) {
  std::mt19937 g(29 + salt);
  return std::uniform_real_distribution<double>(0.05, 1.2)(g);
}
void signal_at_random(int sig, const char* name, int salt) {
  Rig rig;
  const double delay = random_delay(salt);
  run(rig, {fmt::format("{} {:.2f} s after the 3 cm move", name, delay), "stop"}, [&](Rig&, auto& c) {
    stream(*c, delay, [](double) { return 0.03; }, false, false);
    const double t = now_s();
    kill(getpid(), sig);
    return t;
  });
}
TEST(RigFaults, SigintAtARandomMoment) { signal_at_random(SIGINT, "SIGINT", 0); }
TEST(RigFaults, SigtermAtARandomMoment) { signal_at_random(SIGTERM, "SIGTERM", 1); }

// The recorder's next write blocks for 3 s, past the 2 s heartbeat: the heartbeat's thread stops
// the arm while the control thread is still blocked; the session then ends in one line.
TEST(RigFaults, StalledDisk) {
  Rig rig;
  Row row = run(rig, {"disk stalls the recorder 3 s", "stop"}, [](Rig&, auto&) {
    g_stall_began = 0;
    g_stall_ms = 3000;
    for (int i = 0; i < 5000 && g_stall_began == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    return g_stall_began.load();
  });
  EXPECT_NE(row.line.find("no control tick for"), std::string::npos) << row.line;
  EXPECT_GT(row.stop_ms, 1900);  // the heartbeat's 2 s, not the end of the stall
  EXPECT_LT(row.stop_ms, 2900);
}

// The table, after the suite.
class Table : public ::testing::Environment {
 public:
  void TearDown() override {
    std::string md =
        "| fault | expected | exit | arm stopped after | moved after the fault | bad targets | taken after stop | frames / "
        "ticks | outcome | validates | dq's last line |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (const auto& r : table())
      md += fmt::format("| {} | {} | {} | {} | {:.1f} mm | {} | {} | {} / {} | {} | {} | `{}` |\n", r.fault, r.expected,
                        r.code, r.stop_ms < 0 ? std::string("no stop") : fmt::format("{:.0f} ms", r.stop_ms), r.moved_mm,
                        r.bad_targets, r.after_stop, r.frames, r.ticks, r.outcome, r.valid ? "yes" : "NO", r.line);
    std::printf("\n%s", md.c_str());
    if (const char* out = std::getenv("DQ_FAULT_TABLE")) std::ofstream(out) << md;
  }
};
const auto* const kTable = ::testing::AddGlobalTestEnvironment(new Table);

}  // namespace
}  // namespace dq::hw
