#include "sim/render/offscreen_renderer.hpp"

#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace tether {
namespace {

EGLDisplay surfaceless_display() {
  auto get_platform_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  if (!get_platform_display) throw std::runtime_error("EGL: eglGetPlatformDisplayEXT is missing (install libegl-mesa0)");
  EGLDisplay dpy = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  if (dpy == EGL_NO_DISPLAY) throw std::runtime_error("EGL: no surfaceless display (Mesa's EGL is needed)");
  return dpy;
}

}  // namespace

RenderQuality RenderQuality::named(const std::string& name) {
  if (name == "fast") return fast();
  if (name == "full") return full();
  throw std::invalid_argument("render quality '" + name + "': expected fast or full");
}

OffscreenRenderer::OffscreenRenderer(const mjModel* m, int width, int height, RenderQuality quality)
    : width_(width), height_(height), quality_(quality) {
  if (width > m->vis.global.offwidth || height > m->vis.global.offheight)
    throw std::runtime_error("render size " + std::to_string(width) + "x" + std::to_string(height) +
                             " exceeds the model's offscreen buffer " + std::to_string(m->vis.global.offwidth) + "x" +
                             std::to_string(m->vis.global.offheight) + " (<visual><global offwidth/offheight>)");
  EGLDisplay dpy = surfaceless_display();
  EGLint major = 0, minor = 0;
  if (!eglInitialize(dpy, &major, &minor)) throw std::runtime_error("EGL: eglInitialize failed");
  const EGLint attribs[] = {EGL_SURFACE_TYPE,
                            EGL_PBUFFER_BIT,
                            EGL_RED_SIZE,
                            8,
                            EGL_GREEN_SIZE,
                            8,
                            EGL_BLUE_SIZE,
                            8,
                            EGL_ALPHA_SIZE,
                            8,
                            EGL_DEPTH_SIZE,
                            24,
                            EGL_RENDERABLE_TYPE,
                            EGL_OPENGL_BIT,
                            EGL_NONE};
  EGLConfig config;
  EGLint n = 0;
  if (!eglChooseConfig(dpy, attribs, &config, 1, &n) || n < 1) throw std::runtime_error("EGL: no OpenGL config");
  if (!eglBindAPI(EGL_OPENGL_API)) throw std::runtime_error("EGL: cannot bind the OpenGL API");
  EGLContext ctx = eglCreateContext(dpy, config, EGL_NO_CONTEXT, nullptr);
  if (ctx == EGL_NO_CONTEXT) throw std::runtime_error("EGL: cannot create a context");
  if (!eglMakeCurrent(dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, ctx)) throw std::runtime_error("EGL: cannot make the context current");
  egl_display_ = dpy;
  egl_context_ = ctx;

  mjv_defaultScene(&scn_);
  mjv_defaultCamera(&cam_);
  mjv_defaultOption(&opt_);
  mjr_defaultContext(&con_);
  mjv_makeScene(m, &scn_, 2000);
  {
    // The multisample count is read from the model when the context is made; the caller's model
    // is left as it was (the field is restored at once, and nothing else reads it meanwhile).
    auto* mm = const_cast<mjModel*>(m);
    const int samples = mm->vis.quality.offsamples;
    if (!quality_.multisampling) mm->vis.quality.offsamples = 0;
    mjr_makeContext(m, &con_, mjFONTSCALE_100);
    mm->vis.quality.offsamples = samples;
  }
  mjr_setBuffer(mjFB_OFFSCREEN, &con_);
  if (con_.currentBuffer != mjFB_OFFSCREEN) throw std::runtime_error("MuJoCo: offscreen buffer unavailable");
  buffer_.resize(static_cast<size_t>(3) * width * height);
}

OffscreenRenderer::~OffscreenRenderer() {
  mjr_freeContext(&con_);
  mjv_freeScene(&scn_);
  if (egl_display_) {
    eglMakeCurrent(egl_display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(egl_display_, egl_context_);
    eglTerminate(egl_display_);
  }
}

void OffscreenRenderer::draw(const mjModel* m, mjData* d, const std::string& camera, bool segmentation) {
  const int cam = mj_name2id(m, mjOBJ_CAMERA, camera.c_str());
  if (cam < 0) throw std::runtime_error("model has no camera '" + camera + "'");
  cam_.type = mjCAMERA_FIXED;
  cam_.fixedcamid = cam;
  mjv_updateScene(m, d, &opt_, nullptr, &cam_, mjCAT_ALL, &scn_);
  scn_.flags[mjRND_SHADOW] = quality_.shadows && !segmentation;
  scn_.flags[mjRND_SEGMENT] = segmentation;
  scn_.flags[mjRND_IDCOLOR] = segmentation;
  const mjrRect viewport = {0, 0, width_, height_};
  mjr_render(viewport, &scn_, &con_);
  mjr_readPixels(buffer_.data(), nullptr, viewport, &con_);
}

void OffscreenRenderer::render(const mjModel* m, mjData* d, const std::string& camera, RenderedImage& out) {
  draw(m, d, camera, false);
  out.width = width_;
  out.height = height_;
  out.rgb.resize(buffer_.size());
  const size_t row = static_cast<size_t>(3) * width_;
  for (int y = 0; y < height_; ++y)  // OpenGL's row 0 is the bottom
    std::memcpy(out.rgb.data() + row * y, buffer_.data() + row * (height_ - 1 - y), row);
}

void OffscreenRenderer::render_geom_ids(const mjModel* m, mjData* d, const std::string& camera, std::vector<int>& ids) {
  draw(m, d, camera, true);
  ids.assign(static_cast<size_t>(width_) * height_, -1);
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x) {
      const uint8_t* p = buffer_.data() + 3 * (static_cast<size_t>(height_ - 1 - y) * width_ + x);
      const int segid = p[0] + (p[1] << 8) + (p[2] << 16) - 1;  // color = segid + 1, 0 = background
      if (segid < 0 || segid >= scn_.ngeom) continue;
      const mjvGeom& g = scn_.geoms[segid];
      if (g.objtype == mjOBJ_GEOM) ids[static_cast<size_t>(y) * width_ + x] = g.objid;
    }
}

std::vector<uint8_t> encode_image(const RenderedImage& img, const std::string& format, int jpeg_quality) {
  cv::Mat rgb(img.height, img.width, CV_8UC3, const_cast<uint8_t*>(img.rgb.data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  std::vector<uint8_t> out;
  if (format == "jpeg")
    cv::imencode(".jpg", bgr, out, {cv::IMWRITE_JPEG_QUALITY, jpeg_quality});
  else if (format == "png")
    cv::imencode(".png", bgr, out);
  else
    throw std::invalid_argument("encode_image: format must be jpeg or png, got " + format);
  return out;
}

}  // namespace tether
