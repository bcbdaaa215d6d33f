#include "trainers/plots.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dq::trainers {
namespace {

const cv::Scalar kColors[] = {{200, 80, 20}, {30, 120, 230}, {40, 160, 40}, {30, 30, 200},
                              {150, 60, 150}, {20, 160, 180}, {90, 90, 90}};

struct Frame {
  cv::Rect plot;
  double y0, y1;
};

Frame draw_frame(cv::Mat& img, int top, int width, int height, const std::string& title, const std::string& xlabel,
                 double y0, double y1, bool log_y) {
  cv::Rect plot(70, top + 30, width - 100, height - 70);
  cv::rectangle(img, plot, cv::Scalar(0, 0, 0), 1);
  cv::putText(img, title, {plot.x, top + 20}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(img, xlabel, {plot.x + plot.width / 2 - 30, plot.y + plot.height + 32}, cv::FONT_HERSHEY_SIMPLEX, 0.45,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  if (y1 <= y0) y1 = y0 + 1;
  for (int i = 0; i <= 4; ++i) {
    double v = y0 + (y1 - y0) * i / 4;
    int y = plot.y + plot.height - static_cast<int>(plot.height * i / 4.0);
    cv::line(img, {plot.x - 4, y}, {plot.x, y}, cv::Scalar(0, 0, 0));
    std::string s = log_y ? fmt::format("{:.2g}", std::pow(10.0, v)) : fmt::format("{:.3g}", v);
    cv::putText(img, s, {4, y + 4}, cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  return {plot, y0, y1};
}

cv::Point to_px(const Frame& f, double xi, double xn, double y) {
  double fx = xn <= 1 ? 0.5 : xi / (xn - 1);
  double fy = (y - f.y0) / (f.y1 - f.y0);
  return {f.plot.x + static_cast<int>(fx * f.plot.width), f.plot.y + f.plot.height - static_cast<int>(fy * f.plot.height)};
}

}  // namespace

void save_panels(const std::string& path, const std::vector<LinePanel>& lines, const std::vector<BarPanel>& bars,
                 const std::vector<ProfilePanel>& profiles, int width, int ph) {
  int n = static_cast<int>(lines.size() + bars.size() + profiles.size());
  cv::Mat img(std::max(1, n) * ph, width, CV_8UC3, cv::Scalar(255, 255, 255));
  int top = 0;
  for (const auto& p : lines) {
    double lo = INFINITY, hi = -INFINITY;
    size_t len = 0;
    for (auto& s : p.series)
      for (double v : s.y) {
        double t = p.log_y ? std::log10(std::max(v, 1e-12)) : v;
        if (std::isfinite(t)) lo = std::min(lo, t), hi = std::max(hi, t);
        len = std::max(len, s.y.size());
      }
    if (!std::isfinite(lo)) lo = 0, hi = 1;
    Frame f = draw_frame(img, top, width, ph, p.title, p.xlabel, lo, hi, p.log_y);
    for (size_t si = 0; si < p.series.size(); ++si) {
      const auto& s = p.series[si];
      std::vector<cv::Point> pts;
      for (size_t i = 0; i < s.y.size(); ++i)
        pts.push_back(to_px(f, static_cast<double>(i), static_cast<double>(len), p.log_y ? std::log10(std::max(s.y[i], 1e-12)) : s.y[i]));
      if (!pts.empty()) cv::polylines(img, pts, false, kColors[si % 7], 2, cv::LINE_AA);
      cv::putText(img, s.label, {f.plot.x + f.plot.width - 160, f.plot.y + 18 + 16 * static_cast<int>(si)},
                  cv::FONT_HERSHEY_SIMPLEX, 0.45, kColors[si % 7], 1, cv::LINE_AA);
    }
    cv::putText(img, fmt::format("{}", len), {f.plot.x + f.plot.width - 20, f.plot.y + f.plot.height + 16},
                cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    top += ph;
  }
  for (const auto& b : bars) {
    double hi = 0;
    for (double v : b.values) hi = std::max(hi, v);
    Frame f = draw_frame(img, top, width, ph, b.title, b.xlabel, 0, hi > 0 ? hi : 1, false);
    int nb = static_cast<int>(b.values.size());
    for (int i = 0; i < nb; ++i) {
      int x0 = f.plot.x + f.plot.width * i / std::max(nb, 1) + 2;
      int x1 = f.plot.x + f.plot.width * (i + 1) / std::max(nb, 1) - 2;
      cv::Point top_left = to_px(f, 0, 1, b.values[i]);
      cv::rectangle(img, {x0, top_left.y}, {x1, f.plot.y + f.plot.height}, kColors[i % 2 ? 1 : 0], cv::FILLED);
      if (i < static_cast<int>(b.labels.size()))
        cv::putText(img, b.labels[i], {x0, f.plot.y + f.plot.height + 14}, cv::FONT_HERSHEY_SIMPLEX, 0.35,
                    cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    }
    top += ph;
  }
  for (const auto& p : profiles) {
    double lo = INFINITY, hi = -INFINITY;
    size_t len = 0;
    for (auto& s : p.lines)
      for (double v : s.y) lo = std::min(lo, v), hi = std::max(hi, v), len = std::max(len, s.y.size());
    if (!std::isfinite(lo)) lo = 0, hi = 1;
    double pad = (hi - lo) * 0.05 + 1e-9;
    Frame f = draw_frame(img, top, width, ph, p.title, p.xlabel, lo - pad, hi + pad, false);
    for (size_t si = 0; si < p.lines.size(); ++si) {
      const auto& s = p.lines[si];
      std::vector<cv::Point> pts;
      for (size_t i = 0; i < s.y.size(); ++i) pts.push_back(to_px(f, static_cast<double>(i), static_cast<double>(len), s.y[i]));
      if (!pts.empty()) cv::polylines(img, pts, false, kColors[si % 7], 2, cv::LINE_AA);
      for (auto& q : pts) cv::circle(img, q, 3, kColors[si % 7], cv::FILLED);
      cv::putText(img, s.label, {f.plot.x + 8 + 120 * static_cast<int>(si % 6), f.plot.y + 16 + 14 * static_cast<int>(si / 6)},
                  cv::FONT_HERSHEY_SIMPLEX, 0.4, kColors[si % 7], 1, cv::LINE_AA);
    }
    for (size_t i = 0; i < p.xticks.size(); ++i) {
      cv::Point q = to_px(f, static_cast<double>(i), static_cast<double>(len), f.y0);
      cv::putText(img, p.xticks[i], {q.x - 6, q.y + 14}, cv::FONT_HERSHEY_SIMPLEX, 0.35, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    }
    top += ph;
  }
  std::string tmp = path + ".tmp.png";
  if (!cv::imwrite(tmp, img)) throw Error(path, "could not write PNG");
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw Error(path, "could not write PNG: " + ec.message());
}

}  // namespace dq::trainers
