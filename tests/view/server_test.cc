// dq view's server and content (view/view.h) over real HTTP on 127.0.0.1: a Host that is not this
// server, another site's Origin, any method but GET and a path out of the folder are refused; every
// answer carries the framing and sniffing headers; the JSON endpoints describe sample_data's
// episodes, the shipped policy's run and a small evaluation folder (failures first, files linked)
// and find that evaluation for its run; the cloud is the training input's size and format.
#include "view/view.h"

#include <gtest/gtest.h>

#include <cstring>
#include <string>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "data_formats/episode.h"
#include "tests/testing/testing.h"

namespace dq::view {
namespace {

namespace net = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using nlohmann::json;
using tcp = net::ip::tcp;

struct Answer {
  int status = 0;
  std::string body;
  http::response<http::string_body> res;
};

Answer request(int port, const std::string& target, const std::string& host = "127.0.0.1",
               http::verb verb = http::verb::get, const std::string& origin = "", const std::string& range = "") {
  net::io_context io;
  tcp::socket s(io);
  s.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(port)));
  http::request<http::string_body> req{verb, target, 11};
  if (!host.empty()) req.set(http::field::host, host);
  if (!origin.empty()) req.set(http::field::origin, origin);
  if (!range.empty()) req.set(http::field::range, range);
  req.prepare_payload();
  http::write(s, req);
  beast::flat_buffer b;
  Answer a;
  http::response_parser<http::string_body> p;
  p.body_limit(1 << 28);
  http::read(s, b, p);
  a.res = p.release();
  a.status = static_cast<int>(a.res.result_int());
  a.body = a.res.body();
  return a;
}

json get_json(int port, const std::string& target) {
  const Answer a = request(port, target);
  EXPECT_EQ(a.status, 200) << target << ": " << a.body;
  return json::parse(a.body);
}

const stdfs::path kSample = testing::source_path("sample_data/pick_place");
const stdfs::path kShipped = testing::source_path("sample_data/policies/pick_place_dqrise");

struct Serving {
  std::shared_ptr<const Site> site;
  std::unique_ptr<Server> server;
  explicit Serving(const stdfs::path& dir, ServerOptions o = {}) : site(std::make_shared<const Site>(dir)) {
    server = std::make_unique<Server>(site, o);
  }
  int port() const { return server->port(); }
};

TEST(ViewServer, RefusesOtherHostsOriginsMethodsAndPathsOutsideTheFolder) {
  ServerOptions o;
  o.hosts = {"MyBox"};
  Serving s(kShipped, o);
  const int port = s.port();
  EXPECT_EQ(request(port, "/").status, 200);
  EXPECT_EQ(request(port, "/", fmt::format("localhost:{}", port)).status, 200);
  EXPECT_EQ(request(port, "/", "mybox").status, 200);  // a listed name (case-insensitive)
  // DNS rebinding: the attacker's page's Host is its own name.
  EXPECT_EQ(request(port, "/", "evil.example").status, 403);
  EXPECT_EQ(request(port, "/", fmt::format("evil.example:{}", port)).status, 403);
  EXPECT_EQ(request(port, "/", "127.0.0.1:1").status, 403);  // another port
  EXPECT_EQ(request(port, "/", "").status, 403);              // none
  EXPECT_EQ(s.server->stats().refused_host, 4);
  // Another site's page: refused; this server's own origin: served.
  EXPECT_EQ(request(port, "/api/run", "127.0.0.1", http::verb::get, "http://evil.example").status, 403);
  EXPECT_EQ(request(port, "/api/run", "127.0.0.1", http::verb::get, "null").status, 403);
  EXPECT_EQ(request(port, "/api/run", "127.0.0.1", http::verb::get, fmt::format("http://localhost:{}", port)).status, 200);
  EXPECT_EQ(s.server->stats().refused_origin, 2);
  // Only GET.
  for (auto v : {http::verb::post, http::verb::put, http::verb::delete_, http::verb::head, http::verb::options}) {
    const Answer a = request(port, "/", "127.0.0.1", v);
    EXPECT_EQ(a.status, 405) << http::to_string(v);
    EXPECT_EQ(a.res[http::field::allow], "GET");
  }
  // Out of the folder: "..", encoded or not, absolute, backslashes, NUL; a symlink pointing out.
  for (const char* t : {"/file/../../../etc/passwd", "/file/%2e%2e/%2e%2e/etc/passwd", "/file/quant/../../x.json",
                        "/file//etc/passwd", "/file/..%5c..%5cetc", "/file/a%00.json", "/../etc/passwd"})
    EXPECT_EQ(request(port, t).status, 403) << t;
  EXPECT_EQ(request(port, "/file/run.json").status, 200);       // inside: served
  EXPECT_EQ(request(port, "/file/policy.safetensors").status, 404);  // not a file the page shows
  EXPECT_EQ(request(port, "/file/nothing.json").status, 404);
  EXPECT_EQ(request(port, "/file/%zz").status, 400);

  testing::TempDir d("dq-view-link");
  fs::atomic_write(d / "loss.csv", "epoch,step,lr,loss\n0,1,0.001,0.5\n");
  stdfs::create_symlink("/etc/hostname", d / "out.json");
  Serving l(d.path());
  EXPECT_EQ(request(l.port(), "/file/out.json").status, 403);
  EXPECT_EQ(request(l.port(), "/file/loss.csv").status, 200);
}

TEST(ViewServer, EveryAnswerCarriesTheFramingAndSniffingHeaders) {
  Serving s(kSample);
  for (const char* t : {"/", "/app.js", "/style.css", "/api/summary", "/api/episodes", "/nothing", "/img/0/0/0/color.png"}) {
    const Answer a = request(s.port(), t);
    EXPECT_EQ(a.res["X-Frame-Options"], "DENY") << t;
    const std::string csp(a.res["Content-Security-Policy"]);
    EXPECT_NE(csp.find("frame-ancestors 'none'"), std::string::npos) << t;
    EXPECT_NE(csp.find("default-src 'none'"), std::string::npos) << t;  // nothing from elsewhere
    EXPECT_EQ(a.res["X-Content-Type-Options"], "nosniff") << t;
    EXPECT_EQ(a.res[http::field::cache_control], "no-store") << t;
    EXPECT_EQ(a.res[http::field::connection], "close") << t;
  }
  EXPECT_EQ(request(s.port(), "/", "evil.example").res["X-Frame-Options"], "DENY");  // refusals too
  // The page is the compiled-in one, and it names no other site.
  const Answer page = request(s.port(), "/");
  EXPECT_NE(page.body.find("/app.js"), std::string::npos);
  const std::string js = request(s.port(), "/app.js").body;
  EXPECT_NE(js.find("class CloudView"), std::string::npos);
  for (const std::string& p : {page.body, js, request(s.port(), "/style.css").body}) {
    EXPECT_EQ(p.find("http://"), std::string::npos);
    EXPECT_EQ(p.find("https://"), std::string::npos);
  }
}

TEST(ViewServer, ASlowClientIsCutOffAndConnectionsAreBounded) {
  ServerOptions o;
  o.request_timeout_s = 0.3;
  o.max_connections = 2;
  Serving s(kShipped, o);
  net::io_context io;
  tcp::socket a(io), b(io);
  for (auto* k : {&a, &b}) k->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), static_cast<unsigned short>(s.port())));
  ASSERT_TRUE(testing::wait_for([&] { return s.server->stats().timed_out == 2; }, 5.0)) << "idle clients not cut off";
  // Both slots are free again: a request is answered. (A slot is released just after its timeout is
  // counted, so a request in between can still find the server full and be reset: retry briefly.)
  int status = 0;
  EXPECT_TRUE(testing::wait_for(
      [&] {
        try {
          status = request(s.port(), "/api/summary").status;
        } catch (const std::exception&) {
          status = 0;
        }
        return status == 200;
      },
      5.0))
      << status;
}

TEST(ViewServer, DatasetEndpointsDescribeSampleData) {
  Serving s(kSample);
  EXPECT_EQ(s.site->kind(), Kind::dataset);
  const json sum = get_json(s.port(), "/api/summary");
  EXPECT_EQ(sum["kind"], "dataset");
  const json eps = get_json(s.port(), "/api/episodes");
  const auto ds = episode::Dataset::open(kSample);
  ASSERT_EQ(eps.size(), ds.episodes().size());
  ASSERT_EQ(eps.size(), 6u);
  EXPECT_EQ(eps[0]["name"], "ep_000000");
  const auto ep = ds.episode(0);
  const json e = get_json(s.port(), "/api/episode/0");
  ASSERT_EQ(e["t"].size(), static_cast<size_t>(ep.num_frames()));
  EXPECT_NEAR(e["tcp"][10][2].get<double>(), ep.frame(10).tcp[2], 1e-6);
  EXPECT_NEAR(e["hand"][70][1].get<double>(), ep.frame(70).hand[1], 1e-6);
  EXPECT_EQ(e["cameras"].size(), 2u);
  ASSERT_EQ(e["phases"].size(), ep.annotations().phases.size());
  EXPECT_EQ(e["phases"][0]["name"], "grasp");
  EXPECT_EQ(e["phases"][0]["frame"], ep.annotations().phases[0].frame);
  EXPECT_TRUE(e["hand_code"].is_null());  // sample_data is not re-indexed
  // The cloud: n, xyz (inside the workspace box), rgb.
  const Answer c = request(s.port(), "/api/cloud/0/60");
  ASSERT_EQ(c.status, 200);
  uint32_t n = 0;
  std::memcpy(&n, c.body.data(), 4);
  ASSERT_GT(n, 500u);
  ASSERT_EQ(c.body.size(), 4 + size_t{n} * 15);
  for (uint32_t i = 0; i < n; i += 97) {
    float p[3];
    std::memcpy(p, c.body.data() + 4 + 12 * i, 12);
    EXPECT_GE(p[0], 0.15f); EXPECT_LE(p[0], 0.95f);
    EXPECT_GE(p[2], -0.02f); EXPECT_LE(p[2], 0.55f);
  }
  // Images: the colour PNG as stored, the depth in false colour at the camera's size.
  const Answer col = request(s.port(), "/img/0/1/5/color.png");
  ASSERT_EQ(col.status, 200);
  EXPECT_EQ(col.body, fs::read_file(ep.color_path(ep.frame(5).seq, 1)));
  const Answer dep = request(s.port(), "/img/0/1/5/depth.png");
  ASSERT_EQ(dep.status, 200);
  const cv::Mat img = cv::imdecode(std::vector<uchar>(dep.body.begin(), dep.body.end()), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(img.type(), CV_8UC3);
  EXPECT_EQ(img.cols, ep.meta().cameras[1].width);
  for (const char* t : {"/api/episode/6", "/api/episode/x", "/api/cloud/0/100000", "/img/0/2/0/color.png", "/img/0/0/0/x.png",
                        "/file/ep_000000/meta.json"})
    EXPECT_EQ(request(s.port(), t).status, 404) << t;
}

// A small evaluation folder as dq eval writes it: results.csv, trial files, a video and a plot.
void write_eval(const stdfs::path& d, const stdfs::path& run) {
  fs::make_dirs(d);
  fs::atomic_write(d / "results.csv",
                   "policy,phase,successes,trials,rate,ci_low,ci_high\n"
                   "A,grasp,1,2,0.500000,0.094531,0.905469\nA,place,0,2,0.000000,0.000000,0.657620\nA,average,,,0.250000,,\n");
  fs::atomic_write(d / "results.md", "# pick_place: 2 trials per policy\n");
  fs::make_dirs(d / "trials" / "A");
  fs::make_dirs(d / "videos" / "A");
  fs::atomic_write(d / "videos" / "A" / "trial_001.mp4", std::string(1000, 'v'));
  fs::atomic_write(d / "videos" / "A" / "trial_001_plot.png", "png");
  fs::atomic_write(d / "trials" / "A" / "trial_000.json",
                   R"({"policy": "A", "trial": 0, "seed": 5, "steps": 9, "phases": [{"phase": "grasp", "success": true}, {"phase": "place", "success": true}], "extra": {}})");
  fs::atomic_write(d / "trials" / "A" / "trial_001.json",
                   R"({"policy": "A", "trial": 1, "seed": 6, "steps": 9, "phases": [{"phase": "grasp", "success": false}, {"phase": "place", "success": false}],
                       "extra": {"stop_reason": "max steps", "video": "videos/A/trial_001.mp4", "plot": "videos/A/trial_001_plot.png"}})");
  fs::atomic_write(d / "provenance.json",
                   json{{"cwd", run.parent_path().string()},
                        {"inputs", {{{"role", "checkpoint"}, {"name", "A"}, {"path", run.filename().string() + "/checkpoints/epoch_0001"}}}}}
                       .dump());
}

TEST(ViewServer, EvalEndpointListsFailuresFirstWithTheirFiles) {
  testing::TempDir d("dq-view-eval");
  write_eval(d / "eval", d / "run");
  Serving s(d / "eval");
  EXPECT_EQ(s.site->kind(), Kind::eval);
  const json ev = get_json(s.port(), "/api/eval");
  EXPECT_EQ(ev["title"], "pick_place: 2 trials per policy");
  ASSERT_EQ(ev["table"]["rows"].size(), 1u);
  EXPECT_EQ(ev["table"]["phases"], json({"grasp", "place"}));
  EXPECT_EQ(ev["table"]["rows"][0]["cells"]["grasp"]["successes"], 1);
  EXPECT_NEAR(ev["table"]["rows"][0]["average"].get<double>(), 0.25, 1e-9);
  ASSERT_EQ(ev["trials"].size(), 2u);
  EXPECT_EQ(ev["trials"][0]["trial"], 1);  // the failure first
  EXPECT_EQ(ev["trials"][0]["success"], false);
  EXPECT_EQ(ev["trials"][0]["video"], "/file/videos/A/trial_001.mp4");
  EXPECT_EQ(ev["trials"][0]["plot"], "/file/videos/A/trial_001_plot.png");
  EXPECT_TRUE(ev["trials"][1]["video"].is_null());
  // The video is served with byte ranges (a browser's player asks for them).
  const Answer v = request(s.port(), "/file/videos/A/trial_001.mp4", "127.0.0.1", http::verb::get, "", "bytes=100-199");
  EXPECT_EQ(v.status, 206);
  EXPECT_EQ(v.body.size(), 100u);
  EXPECT_EQ(v.res[http::field::content_range], "bytes 100-199/1000");
  EXPECT_EQ(v.res[http::field::content_type], "video/mp4");
}

TEST(ViewServer, RunEndpointShowsLossConfigCheckpointsAndTheirEvaluations) {
  {
    Serving s(kShipped);
    EXPECT_EQ(s.site->kind(), Kind::run);
    const json r = get_json(s.port(), "/api/run");
    EXPECT_EQ(r["loss"]["columns"][3], "loss");
    EXPECT_EQ(r["loss"]["rows"].size(), 40u);  // loss.csv: 40 epochs
    EXPECT_TRUE(r["config"].contains("config"));
    EXPECT_TRUE(r["run"].contains("action_source"));
    EXPECT_TRUE(r["checkpoints"].empty());  // an export keeps no checkpoints
  }
  testing::TempDir d("dq-view-run");
  fs::make_dirs(d / "run" / "checkpoints" / "epoch_0001");
  fs::atomic_write(d / "run" / "loss.csv", "epoch,step,lr,loss,arm,hand,val\n0,4,0.001,0.5,0.4,0.1,0.6\n1,8,0.001,0.3,0.2,0.1,0.4\n");
  fs::atomic_write(d / "run" / "run.json", R"({"scheme": "code", "cameras": []})");
  fs::atomic_write(d / "run" / "checkpoints" / "epoch_0001" / "deploy.safetensors", "w");
  fs::atomic_write(d / "run" / "checkpoints" / "epoch_0001" / "run.json", "{}");
  write_eval(d / "evals" / "at1", d / "run");
  Serving s(d / "run");
  const json r = get_json(s.port(), "/api/run");
  EXPECT_EQ(r["run"]["scheme"], "code");
  EXPECT_FALSE(r["run"].contains("cameras"));
  ASSERT_EQ(r["checkpoints"].size(), 1u);
  EXPECT_EQ(r["checkpoints"][0]["epoch"], 1);
  EXPECT_EQ(r["checkpoints"][0]["deployable"], true);
  ASSERT_EQ(r["evaluations"].size(), 1u);
  EXPECT_EQ(r["evaluations"][0]["path"], "evals/at1");
  EXPECT_EQ(r["evaluations"][0]["checkpoint"], "epoch_0001");
  EXPECT_EQ(r["evaluations"][0]["table"]["rows"][0]["policy"], "A");
}

TEST(ViewServer, RefusesFoldersItCannotShow) {
  testing::TempDir d("dq-view-none");
  EXPECT_THROW(Site(d.path()), Error);
  EXPECT_THROW(Site(d / "missing"), Error);
  EXPECT_THROW(Site(kSample / "ep_000000"), Error);  // an episode: its dataset is shown
  try {
    Site s(d.path());
  } catch (const Error& e) {
    EXPECT_NE(e.message().find(d.path().string()), std::string::npos) << e.message();  // names the folder
  }
}

}  // namespace
}  // namespace dq::view
