#include "tools/plot/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace tether::plot {
namespace {

const cv::Scalar kColors[] = {{180, 119, 31}, {14, 127, 255}, {44, 160, 44}, {40, 39, 214}, {189, 103, 148}, {75, 86, 140}};
constexpr int kW = 900, kH = 500, kLeft = 80, kRight = 30, kTop = 50, kBottom = 60;
int g_w = kW, g_h = kH;  // the frame being drawn (timeline_image draws other sizes)

std::string tick(double v) {
  char b[32];
  if (std::abs(v) >= 100 || v == std::floor(v))
    std::snprintf(b, sizeof b, "%.0f", v);
  else
    std::snprintf(b, sizeof b, "%.2g", v);
  return b;
}

double nice_max(double v) {
  if (!(v > 0)) return 1;
  const double p = std::pow(10, std::floor(std::log10(v)));
  for (double m : {1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0})
    if (m * p >= v) return m * p;
  return 10 * p;
}

struct Frame {
  int kW = g_w, kH = g_h;
  cv::Mat img{g_h, g_w, CV_8UC3, cv::Scalar(255, 255, 255)};
  double x0, x1, y0, y1;
  int px(double x) const { return kLeft + static_cast<int>((x - x0) / (x1 - x0) * (kW - kLeft - kRight)); }
  int py(double y) const { return kH - kBottom - static_cast<int>((y - y0) / (y1 - y0) * (kH - kTop - kBottom)); }
  void axes(const std::string& title, const std::string& xl, const std::string& yl) {
    cv::putText(img, title, {kLeft, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.65, {0, 0, 0}, 1, cv::LINE_AA);
    cv::rectangle(img, {kLeft, kTop}, {kW - kRight, kH - kBottom}, {0, 0, 0}, 1);
    for (int i = 0; i <= 5; ++i) {
      const double xv = x0 + (x1 - x0) * i / 5, yv = y0 + (y1 - y0) * i / 5;
      cv::line(img, {px(xv), kH - kBottom}, {px(xv), kH - kBottom + 5}, {0, 0, 0});
      cv::putText(img, tick(xv), {px(xv) - 15, kH - kBottom + 22}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
      cv::line(img, {kLeft - 5, py(yv)}, {kLeft, py(yv)}, {0, 0, 0});
      cv::line(img, {kLeft, py(yv)}, {kW - kRight, py(yv)}, {225, 225, 225});
      cv::putText(img, tick(yv), {5, py(yv) + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
    }
    cv::putText(img, xl, {kW / 2 - 60, kH - 15}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 1, cv::LINE_AA);
    cv::putText(img, yl, {5, kTop - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  }
  void legend(const std::vector<Series>& s) {
    for (size_t i = 0; i < s.size(); ++i) {
      const int y = kTop + 20 + 20 * static_cast<int>(i);
      cv::rectangle(img, {kW - kRight - 260, y - 10}, {kW - kRight - 245, y + 2}, kColors[i % 6], cv::FILLED);
      cv::putText(img, s[i].name, {kW - kRight - 238, y}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
    }
  }
  void save(const std::string& path) const {
    if (!cv::imwrite(path, img)) throw std::runtime_error("cannot write " + path);
  }
};

}  // namespace

void histogram_png(const std::string& path, const std::string& title, const std::string& x_label,
                   const std::vector<Series>& series, int bins, double x_max) {
  double hi = x_max;
  if (hi <= 0)
    for (const auto& s : series)
      for (double v : s.y) hi = std::max(hi, v);
  hi = nice_max(hi);
  std::vector<std::vector<double>> counts(series.size(), std::vector<double>(bins, 0));
  double top = 0;
  for (size_t k = 0; k < series.size(); ++k) {
    for (double v : series[k].y) {
      const int b = std::clamp(static_cast<int>(v / hi * bins), 0, bins - 1);
      counts[k][b] += 1;
    }
    for (double c : counts[k]) top = std::max(top, c);
  }
  Frame f;
  f.x0 = 0;
  f.x1 = hi;
  f.y0 = 0;
  f.y1 = nice_max(top);
  f.axes(title, x_label, "count");
  // Overlaid step outlines: every series stays readable where they overlap.
  for (size_t k = 0; k < series.size(); ++k) {
    std::vector<cv::Point> pts;
    pts.push_back({f.px(0), f.py(0)});
    for (int b = 0; b < bins; ++b) {
      pts.push_back({f.px(hi * b / bins), f.py(counts[k][b])});
      pts.push_back({f.px(hi * (b + 1) / bins), f.py(counts[k][b])});
    }
    pts.push_back({f.px(hi), f.py(0)});
    cv::polylines(f.img, pts, false, kColors[k % 6], 2, cv::LINE_AA);
  }
  f.legend(series);
  f.save(path);
}

cv::Mat timeline_image(const std::string& title, const std::string& x_label, const std::string& y_label,
                       const std::vector<Series>& series, int width, int height, bool lines, double x_min, double x_max) {
  g_w = width;
  g_h = height;
  double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size(); ++i) {
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y0 = std::min(y0, s.y[i]);
      y1 = std::max(y1, s.y[i]);
    }
  if (x_max > x_min) x0 = x_min, x1 = x_max;
  if (x0 > x1) x0 = 0, x1 = 1;
  if (x1 <= x0) x1 = x0 + 1;
  if (y0 > y1) y0 = 0, y1 = 1;
  const double pad = std::max(1e-9, (y1 - y0) * 0.08);
  Frame f;
  f.x0 = x0;
  f.x1 = x1;
  f.y0 = y0 - pad;
  f.y1 = y1 + pad;
  f.axes(title, x_label, y_label);
  for (size_t k = 0; k < series.size(); ++k)
    for (size_t i = 0; i < series[k].x.size(); ++i) {
      const cv::Point p{f.px(series[k].x[i]), f.py(series[k].y[i])};
      if (lines && i > 0)
        cv::line(f.img, {f.px(series[k].x[i - 1]), f.py(series[k].y[i - 1])}, p, kColors[k % 6], 2, cv::LINE_AA);
      else if (!lines)
        cv::circle(f.img, p, 1, kColors[k % 6], cv::FILLED, cv::LINE_AA);
    }
  f.legend(series);
  g_w = kW;
  g_h = kH;
  return f.img;
}

void timeline_png(const std::string& path, const std::string& title, const std::string& x_label, const std::string& y_label,
                  const std::vector<Series>& series) {
  double x0 = 1e300, x1 = -1e300, y1 = 0;
  for (const auto& s : series)
    for (size_t i = 0; i < s.x.size(); ++i) {
      x0 = std::min(x0, s.x[i]);
      x1 = std::max(x1, s.x[i]);
      y1 = std::max(y1, s.y[i]);
    }
  if (x0 > x1) x0 = 0, x1 = 1;
  if (x1 <= x0) x1 = x0 + 1;
  Frame f;
  f.x0 = x0;
  f.x1 = x1;
  f.y0 = 0;
  f.y1 = nice_max(y1);
  f.axes(title, x_label, y_label);
  // Points, not lines: samples from several files need not be contiguous in time.
  for (size_t k = 0; k < series.size(); ++k)
    for (size_t i = 0; i < series[k].x.size(); ++i)
      cv::circle(f.img, {f.px(series[k].x[i]), f.py(series[k].y[i])}, 1, kColors[k % 6], cv::FILLED, cv::LINE_AA);
  f.legend(series);
  f.save(path);
}

void bars_png(const std::string& path, const std::string& title, const std::string& y_label,
              const std::vector<std::string>& categories, const std::vector<BarSeries>& series, double y_max) {
  g_w = kW;
  g_h = kH;
  Frame f;
  f.x0 = 0;
  f.x1 = std::max<double>(1, static_cast<double>(categories.size()));
  f.y0 = 0;
  f.y1 = y_max > 0 ? y_max : 1;
  f.img.setTo(cv::Scalar(255, 255, 255));
  cv::putText(f.img, title, {kLeft, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.65, {0, 0, 0}, 1, cv::LINE_AA);
  cv::rectangle(f.img, {kLeft, kTop}, {kW - kRight, kH - kBottom}, {0, 0, 0}, 1);
  for (int i = 0; i <= 5; ++i) {
    const double yv = f.y1 * i / 5;
    cv::line(f.img, {kLeft, f.py(yv)}, {kW - kRight, f.py(yv)}, {225, 225, 225});
    cv::putText(f.img, tick(yv), {5, f.py(yv) + 5}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  }
  cv::putText(f.img, y_label, {5, kTop - 6}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  const double group = 1.0, bar = 0.8 / std::max<size_t>(1, series.size());
  for (size_t c = 0; c < categories.size(); ++c) {
    cv::putText(f.img, categories[c], {f.px(c * group + 0.1), kH - kBottom + 22}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1,
                cv::LINE_AA);
    for (size_t s = 0; s < series.size(); ++s) {
      if (c >= series[s].y.size()) continue;
      const double x = c * group + 0.1 + s * bar;
      const double y = std::clamp(series[s].y[c], 0.0, f.y1);
      cv::rectangle(f.img, {f.px(x), f.py(y)}, {f.px(x + bar * 0.9), f.py(0)}, kColors[s % 6], cv::FILLED);
      if (c < series[s].err_low.size() && c < series[s].err_high.size()) {
        const int xm = (f.px(x) + f.px(x + bar * 0.9)) / 2;
        const int lo = f.py(std::clamp(series[s].err_low[c], 0.0, f.y1)), hi = f.py(std::clamp(series[s].err_high[c], 0.0, f.y1));
        cv::line(f.img, {xm, lo}, {xm, hi}, {0, 0, 0}, 1);
        cv::line(f.img, {xm - 5, lo}, {xm + 5, lo}, {0, 0, 0}, 1);
        cv::line(f.img, {xm - 5, hi}, {xm + 5, hi}, {0, 0, 0}, 1);
      }
    }
  }
  std::vector<Series> legend;
  for (const auto& s : series) legend.push_back({s.name, {}, {}});
  f.legend(legend);
  if (!cv::imwrite(path, f.img)) throw std::runtime_error(path + ": cannot write the PNG");
}

}  // namespace tether::plot
