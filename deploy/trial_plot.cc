#include "deploy/trial_plot.h"

#include <algorithm>
#include <cmath>
#include <system_error>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dq::deploy {

namespace stdfs = std::filesystem;
using nlohmann::json;

namespace {

const cv::Scalar kBlack(0, 0, 0), kGrid(235, 235, 235), kDemo(190, 190, 190), kExec(200, 80, 20), kStart(40, 160, 40),
    kEnd(30, 30, 200), kObject(20, 120, 220), kCode(150, 60, 150);

void text(cv::Mat& img, const std::string& s, cv::Point at, double scale = 0.45, const cv::Scalar& c = kBlack) {
  cv::putText(img, s, at, cv::FONT_HERSHEY_SIMPLEX, scale, c, 1, cv::LINE_AA);
}

// A "nice" tick step (1, 2 or 5 times a power of ten) for about `n` ticks over `range`.
double nice_step(double range, int n) {
  const double raw = range / std::max(1, n);
  const double p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0})
    if (raw <= m * p) return m * p;
  return 10 * p;
}

bool xy_of(const json& j, std::array<double, 2>* xy) {
  if (!j.is_object() || !j.contains("xy") || !j["xy"].is_array() || j["xy"].size() != 2) return false;
  if (!j["xy"][0].is_number() || !j["xy"][1].is_number()) return false;
  *xy = {j["xy"][0].get<double>(), j["xy"][1].get<double>()};
  return true;
}

// An object's half extent in the top view (m): a bin's inner half width, a toy's size, a lid's radius.
double half_extent(const json& j) {
  if (j.contains("inner_half_width") && j["inner_half_width"].is_number()) return j["inner_half_width"].get<double>();
  if (j.contains("lid_radius") && j["lid_radius"].is_number()) return j["lid_radius"].get<double>();
  if (j.contains("size") && j["size"].is_array() && j["size"].size() >= 2 && j["size"][0].is_number() && j["size"][1].is_number())
    return 0.5 * std::max(j["size"][0].get<double>(), j["size"][1].get<double>());
  return 0.01;
}

void top_view(cv::Mat& img, const cv::Rect& area, const TrialPlot& p) {
  // Bounds over everything drawn, then one scale for both axes (a true top view).
  double x0 = INFINITY, x1 = -INFINITY, y0 = INFINITY, y1 = -INFINITY;
  auto grow = [&](double x, double y, double r = 0) {
    if (!std::isfinite(x) || !std::isfinite(y)) return;
    x0 = std::min(x0, x - r), x1 = std::max(x1, x + r), y0 = std::min(y0, y - r), y1 = std::max(y1, y + r);
  };
  for (const auto& q : p.executed) grow(q[0], q[1]);
  for (const auto& d : p.demos)
    for (const auto& q : d) grow(q[0], q[1]);
  if (p.layout.is_object())
    for (const auto& [name, obj] : p.layout.items()) {
      std::array<double, 2> xy;
      if (xy_of(obj, &xy)) grow(xy[0], xy[1], half_extent(obj));
    }
  if (!std::isfinite(x0)) x0 = 0.3, x1 = 0.7, y0 = -0.2, y1 = 0.2;
  const double span = std::max({x1 - x0, y1 - y0, 0.05});
  const double cx = 0.5 * (x0 + x1), cy = 0.5 * (y0 + y1);
  const double half_w = 0.55 * span * std::max(1.0, static_cast<double>(area.width) / area.height);
  const double half_h = 0.55 * span * std::max(1.0, static_cast<double>(area.height) / area.width);
  const double scale = std::min(area.width / (2 * half_w), area.height / (2 * half_h));
  auto px = [&](double x, double y) {
    return cv::Point(area.x + area.width / 2 + static_cast<int>(std::lround((x - cx) * scale)),
                     area.y + area.height / 2 - static_cast<int>(std::lround((y - cy) * scale)));
  };
  // Grid and tick labels (metres).
  const double vx0 = cx - area.width / (2 * scale), vx1 = cx + area.width / (2 * scale);
  const double vy0 = cy - area.height / (2 * scale), vy1 = cy + area.height / (2 * scale);
  const double step = nice_step(std::max(vx1 - vx0, vy1 - vy0), 8);
  for (double x = std::ceil(vx0 / step) * step; x <= vx1; x += step) {
    cv::Point a = px(x, vy0), b = px(x, vy1);
    cv::line(img, {a.x, area.y}, {b.x, area.y + area.height}, kGrid, 1);
    text(img, fmt::format("{:.2f}", x), {a.x - 14, area.y + area.height + 16}, 0.38);
  }
  for (double y = std::ceil(vy0 / step) * step; y <= vy1; y += step) {
    cv::Point a = px(vx0, y);
    cv::line(img, {area.x, a.y}, {area.x + area.width, a.y}, kGrid, 1);
    text(img, fmt::format("{:.2f}", y), {area.x - 44, a.y + 4}, 0.38);
  }
  cv::rectangle(img, area, kBlack, 1);
  text(img, "x (m, base frame)", {area.x + area.width / 2 - 60, area.y + area.height + 34});
  text(img, "y (m)", {area.x - 60, area.y - 8});
  cv::Mat roi = img(area);  // clip the drawing to the plot area
  auto rpx = [&](double x, double y) { return px(x, y) - area.tl(); };
  for (const auto& d : p.demos) {
    std::vector<cv::Point> pts;
    for (const auto& q : d) pts.push_back(rpx(q[0], q[1]));
    if (pts.size() > 1) cv::polylines(roi, pts, false, kDemo, 1, cv::LINE_AA);
  }
  if (p.layout.is_object())
    for (const auto& [name, obj] : p.layout.items()) {
      std::array<double, 2> xy;
      if (!xy_of(obj, &xy)) continue;
      const double r = half_extent(obj);
      cv::Point c = rpx(xy[0], xy[1]);
      const int rp = std::max(3, static_cast<int>(std::lround(r * scale)));
      if (obj.contains("inner_half_width"))
        cv::rectangle(roi, c - cv::Point(rp, rp), c + cv::Point(rp, rp), kObject, 2, cv::LINE_AA);
      else
        cv::circle(roi, c, rp, kObject, cv::FILLED, cv::LINE_AA);
      text(roi, name, c + cv::Point(rp + 4, -rp - 2), 0.45, kObject);
    }
  std::vector<cv::Point> pts;
  for (const auto& q : p.executed)
    if (std::isfinite(q[0]) && std::isfinite(q[1])) pts.push_back(rpx(q[0], q[1]));
  if (pts.size() > 1) cv::polylines(roi, pts, false, kExec, 2, cv::LINE_AA);
  if (!pts.empty()) {
    cv::circle(roi, pts.front(), 6, kStart, cv::FILLED, cv::LINE_AA);
    cv::drawMarker(roi, pts.back(), kEnd, cv::MARKER_TILTED_CROSS, 14, 2, cv::LINE_AA);
  }
  // Legend, right of the plot.
  int lx = area.x + area.width + 16, ly = area.y + 14;
  auto entry = [&](const cv::Scalar& c, const std::string& s, int kind) {
    if (kind == 0) cv::line(img, {lx, ly - 4}, {lx + 24, ly - 4}, c, 2, cv::LINE_AA);
    if (kind == 1) cv::circle(img, {lx + 12, ly - 4}, 5, c, cv::FILLED, cv::LINE_AA);
    if (kind == 2) cv::drawMarker(img, {lx + 12, ly - 4}, c, cv::MARKER_TILTED_CROSS, 12, 2, cv::LINE_AA);
    if (kind == 3) cv::rectangle(img, {lx + 6, ly - 10}, {lx + 18, ly + 2}, c, 2, cv::LINE_AA);
    text(img, s, {lx + 32, ly}, 0.42);
    ly += 20;
  };
  entry(kExec, "executed TCP (measured)", 0);
  entry(kStart, "start", 1);
  entry(kEnd, "end", 2);
  entry(kDemo, p.demos_note.empty() ? fmt::format("demonstrations ({})", p.demos.size()) : p.demos_note, 0);
  if (p.layout.is_object())
    for (const auto& [name, obj] : p.layout.items()) {
      std::array<double, 2> xy;
      if (xy_of(obj, &xy)) entry(kObject, fmt::format("{} ({:.3f}, {:.3f})", name, xy[0], xy[1]), obj.contains("inner_half_width") ? 3 : 1);
    }
}

void code_panel(cv::Mat& img, const cv::Rect& area, const TrialPlot& p) {
  const int n = static_cast<int>(p.codes.size());
  int K = p.num_codes;
  for (int c : p.codes) K = std::max(K, c + 1);
  text(img, "executed hand code per tick", {area.x, area.y - 10}, 0.5);
  cv::rectangle(img, area, kBlack, 1);
  text(img, "tick", {area.x + area.width / 2 - 10, area.y + area.height + 32});
  if (n == 0 || K == 0) {
    text(img, n == 0 ? "no ticks" : "no hand codes: this scheme sends raw hand joints", {area.x + 20, area.y + area.height / 2});
    return;
  }
  auto px_x = [&](double t) { return area.x + static_cast<int>(std::lround(t / n * area.width)); };
  auto px_y = [&](double c) { return area.y + area.height - static_cast<int>(std::lround((c + 0.5) / K * area.height)); };
  const int ystep = K <= 16 ? 1 : static_cast<int>(nice_step(K, 8));
  for (int c = 0; c < K; c += ystep) {
    cv::line(img, {area.x, px_y(c)}, {area.x + area.width, px_y(c)}, kGrid, 1);
    text(img, std::to_string(c), {area.x - 24, px_y(c) + 4}, 0.38);
  }
  const double xstep = nice_step(n, 10);
  for (double t = 0; t <= n; t += xstep) {
    cv::line(img, {px_x(t), area.y + area.height}, {px_x(t), area.y + area.height + 4}, kBlack, 1);
    text(img, fmt::format("{:.0f}", t), {px_x(t) - 8, area.y + area.height + 16}, 0.38);
  }
  for (const auto& ph : p.phases) {
    if (!ph.success || ph.frame < 0) continue;
    const int x = px_x(static_cast<double>(ph.frame));
    cv::line(img, {x, area.y}, {x, area.y + area.height}, kStart, 1, cv::LINE_AA);
    text(img, ph.name, {x + 3, area.y + 14}, 0.42, kStart);
  }
  // Step plot: one level per tick, joined where consecutive ticks both have a code.
  for (int t = 0; t < n; ++t) {
    if (p.codes[t] < 0) continue;
    const int y = px_y(p.codes[t]);
    cv::line(img, {px_x(t), y}, {px_x(t + 1), y}, kCode, 2, cv::LINE_AA);
    if (t + 1 < n && p.codes[t + 1] >= 0 && p.codes[t + 1] != p.codes[t])
      cv::line(img, {px_x(t + 1), y}, {px_x(t + 1), px_y(p.codes[t + 1])}, kCode, 1, cv::LINE_AA);
  }
}

}  // namespace

void save_trial_plot(const stdfs::path& path, const TrialPlot& p) {
  const int W = 1000, top_h = 600, bottom_h = 250;
  cv::Mat img(top_h + bottom_h, W, CV_8UC3, cv::Scalar(255, 255, 255));
  text(img, p.title, {16, 24}, 0.55);
  top_view(img, cv::Rect(70, 50, W - 70 - 300, top_h - 50 - 50), p);
  code_panel(img, cv::Rect(70, top_h + 30, W - 70 - 30, bottom_h - 30 - 45), p);
  if (!path.parent_path().empty()) fs::make_dirs(path.parent_path());
  const std::string tmp = path.string() + ".tmp.png";
  if (!cv::imwrite(tmp, img)) throw Error(path.string(), "could not write the trial plot (PNG)");
  std::error_code ec;
  stdfs::rename(tmp, path, ec);
  if (ec) throw Error(path.string(), "could not write the trial plot: " + ec.message());
}

Demonstrations load_demonstrations(const std::string& ckpt) {
  Demonstrations d;
  const stdfs::path c(ckpt);
  stdfs::path tc;
  for (const stdfs::path& dir : {c, c / "..", c / ".." / ".."})
    if (stdfs::exists(dir / "train_config.json")) {
      tc = (dir / "train_config.json").lexically_normal();
      break;
    }
  if (tc.empty()) {
    d.note = "demonstrations: no train_config.json";
    return d;
  }
  json j;
  try {
    j = json::parse(fs::read_file(tc));
  } catch (const std::exception&) {
    d.note = "demonstrations: unreadable train_config.json";
    return d;
  }
  if (!j.contains("data") || !j["data"].is_string() || !j.contains("train_episodes") || !j["train_episodes"].is_array()) {
    d.note = "demonstrations: not named in train_config.json";
    return d;
  }
  stdfs::path data = j["data"].get<std::string>();
  if (!stdfs::is_directory(data) && data.is_relative() && stdfs::is_directory(tc.parent_path() / data)) data = tc.parent_path() / data;
  if (!stdfs::is_directory(data)) {
    d.note = "demonstrations: training dataset not found";  // its path may be another machine's: not named
    return d;
  }
  for (const auto& name : j["train_episodes"]) {
    if (!name.is_string()) continue;
    try {
      auto ep = episode::Episode::open(data / name.get<std::string>());
      PathXY path;
      path.reserve(static_cast<size_t>(ep.num_frames()));
      for (const auto& f : ep.frames()) path.push_back({f.tcp[0], f.tcp[1]});
      d.tcp_xy.push_back(std::move(path));
    } catch (const Error&) {
      // an episode that moved or broke since training: drawn without it
    }
  }
  d.note = fmt::format("demonstrations ({} of {})", d.tcp_xy.size(), j["train_episodes"].size());
  return d;
}

}  // namespace dq::deploy
