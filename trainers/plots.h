// trainers: small report plots drawn with OpenCV (PNG), no plotting library needed.
#pragma once
#include <string>
#include <vector>

namespace dq::trainers {

struct Series {
  std::string label;
  std::vector<double> y;
};

// A line chart of one or more series against their index; log_y plots log10(y).
// Draws into an image region of the given size; see save_panels.
struct LinePanel {
  std::string title, xlabel;
  std::vector<Series> series;
  bool log_y = false;
};
struct BarPanel {
  std::string title, xlabel;
  std::vector<double> values;
  std::vector<std::string> labels;  // one per bar (may be empty)
};
// Per-item polylines (e.g. joint values per code): lines[j] has one value per x position.
struct ProfilePanel {
  std::string title, xlabel;
  std::vector<Series> lines;
  std::vector<std::string> xticks;
};

// Writes panels stacked vertically to a PNG (throws dq::Error if it cannot be written).
void save_panels(const std::string& path, const std::vector<LinePanel>& lines, const std::vector<BarPanel>& bars,
                 const std::vector<ProfilePanel>& profiles = {}, int width = 900, int panel_height = 320);

}  // namespace dq::trainers
