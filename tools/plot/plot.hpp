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
void timeline_png(const std::string& path, const std::string& title, const std::string& x_label, const std::string& y_label,
                  const std::vector<Series>& series);

// Grouped bars: one group per category, one bar per series (y = value in [0, y_max]), with an
// interval whisker per bar when err_low/err_high are given (same length as y).
struct BarSeries {
  std::string name;
  std::vector<double> y, err_low, err_high;
};
void bars_png(const std::string& path, const std::string& title, const std::string& y_label,
              const std::vector<std::string>& categories, const std::vector<BarSeries>& series, double y_max = 1);

}  // namespace tether::plot
