#pragma once
// Headless camera rendering on the CPU: an EGL surfaceless context (Mesa llvmpipe) and MuJoCo's
// offscreen buffer. One renderer per process (one GL context); render() is synchronous.
#include <mujoco/mujoco.h>

#include <cstdint>
#include <string>
#include <vector>

namespace tether {

struct RenderedImage {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;  // row 0 = top, 3 bytes per pixel
};

// What llvmpipe spends its time on (320x240 here, front + wrist camera of the pick-place scene):
// "full" (shadows, the model's 4x multisampling) 7.5 ms a pair; "fast" (neither) 1.4 ms.
struct RenderQuality {
  bool shadows = false;
  bool multisampling = false;  // the model's <quality offsamples>, else none
  static RenderQuality fast() { return {}; }
  static RenderQuality full() { return {true, true}; }
  // "fast" or "full"; throws std::invalid_argument otherwise.
  static RenderQuality named(const std::string& name);
};

class OffscreenRenderer {
 public:
  // Throws std::runtime_error when EGL or the MuJoCo context cannot be made (a one-line reason).
  // width/height must fit the model's <visual><global offwidth/offheight>.
  OffscreenRenderer(const mjModel* m, int width, int height, RenderQuality quality = RenderQuality::full());
  ~OffscreenRenderer();
  OffscreenRenderer(const OffscreenRenderer&) = delete;
  OffscreenRenderer& operator=(const OffscreenRenderer&) = delete;

  // Renders fixed camera `camera` (name in the model). segmentation = true gives, per pixel,
  // the id of the model geom seen there (-1 for background) in `geom_ids` instead of colors.
  void render(const mjModel* m, mjData* d, const std::string& camera, RenderedImage& out);
  void render_geom_ids(const mjModel* m, mjData* d, const std::string& camera, std::vector<int>& geom_ids);
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  void draw(const mjModel* m, mjData* d, const std::string& camera, bool segmentation);
  int width_, height_;
  RenderQuality quality_;
  void* egl_display_ = nullptr;
  void* egl_context_ = nullptr;
  mjvScene scn_;
  mjvCamera cam_;
  mjvOption opt_;
  mjrContext con_;
  std::vector<uint8_t> buffer_;
};

// JPEG (quality 0..100) or PNG bytes of an image, via OpenCV.
std::vector<uint8_t> encode_image(const RenderedImage& img, const std::string& format, int jpeg_quality = 85);

}  // namespace tether
