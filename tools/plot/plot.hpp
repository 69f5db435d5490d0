#pragma once
// Small PNG plots for the evidence tools (OpenCV drawing, no plotting dependency): histograms
// and timelines with axes, ticks, a title and a legend. Good enough to look at, not to publish.
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

namespace tether::plot {

struct Series {
  std::string name;
  std::vector<double> x, y;  // timeline: x = time; histogram: y = values (x unused)
};

// Histogram of each series' values (overlaid, shared bins from 0 to the max or `x_max`).
void histogram_png(const std::string& path, const std::string& title, const std::string& x_label,
                   const std::vector<Series>& series, int bins = 50, double x_max = 0);

// A timeline panel as an image (for composing pages): points, or lines when `lines` is set
// (step series such as clutch and authority read better as lines).
cv::Mat timeline_image(const std::string& title, const std::string& x_label, const std::string& y_label,
                       const std::vector<Series>& series, int width, int height, bool lines = false, double x_min = 0,
                       double x_max = 0);

// Lines of (x, y) points.
void timeline_png(const std::string& path, const std::string& title, const std::string& x_label,
                  const std::string& y_label, const std::vector<Series>& series);

}  // namespace tether::plot
