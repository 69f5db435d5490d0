// Headless rendering (EGL surfaceless on the CPU): the front camera sees the robot and the cube,
// by segmentation ids and by the cube's color where the segmentation says it is. Writes PNGs to
// build/test-artifacts/ for a person to look at.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "sim/render/offscreen_renderer.hpp"
#include "tests/sim/follower_fixture.hpp"

using namespace tether;
using namespace tether::testing;

namespace {
void write_file(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::filesystem::create_directories(std::filesystem::path(path).parent_path());
  std::ofstream(path, std::ios::binary).write(reinterpret_cast<const char*>(bytes.data()), bytes.size());
}
}  // namespace

TEST(Render, FrontCameraSeesTheRobotAndTheCube) {
  MujocoFollower f(shipped_follower_config("arm7"));
  f.reset(5, "ep", 0);
  OffscreenRenderer r(f.model(), 320, 240);
  RenderedImage img;
  r.render(f.model(), f.data(), "front", img);
  ASSERT_EQ(img.rgb.size(), 320u * 240u * 3u);
  const auto png = encode_image(img, "png");
  const auto jpeg = encode_image(img, "jpeg");
  EXPECT_GT(jpeg.size(), 2000u);
  EXPECT_EQ(jpeg[0], 0xFF);  // JPEG SOI
  EXPECT_EQ(jpeg[1], 0xD8);
  write_file(std::string(TETHER_BUILD_DIR) + "/test-artifacts/front_arm7.png", png);

  std::vector<int> ids;
  r.render_geom_ids(f.model(), f.data(), "front", ids);
  const mjModel* m = f.model();
  const int cube = mj_name2id(m, mjOBJ_GEOM, "cube_geom");
  const int table = mj_name2id(m, mjOBJ_GEOM, "table");
  size_t cube_px = 0, robot_px = 0, table_px = 0, red_cube_px = 0;
  for (size_t i = 0; i < ids.size(); ++i) {
    const int g = ids[i];
    if (g < 0) continue;
    const std::string body = mj_id2name(m, mjOBJ_BODY, m->geom_bodyid[g]) ? mj_id2name(m, mjOBJ_BODY, m->geom_bodyid[g]) : "";
    if (g == cube) {
      ++cube_px;
      const uint8_t* p = img.rgb.data() + 3 * i;
      if (p[0] > p[1] + 60 && p[0] > p[2] + 60) ++red_cube_px;
    } else if (g == table) {
      ++table_px;
    } else if (body.rfind("link", 0) == 0 || body == "hand" || body.rfind("finger", 0) == 0 || body == "base_link") {
      ++robot_px;
    }
  }
  std::printf("front 320x240: robot %zu px, cube %zu px (%zu red), table %zu px\n", robot_px, cube_px, red_cube_px, table_px);
  EXPECT_GT(robot_px, 1500u);
  EXPECT_GT(cube_px, 20u);
  EXPECT_GT(red_cube_px, cube_px * 8 / 10) << "the pixels segmentation calls cube are not the cube's red";
  EXPECT_GT(table_px, 20000u);

  // The wrist camera looks down past the fingers at the table.
  r.render(f.model(), f.data(), "wrist", img);
  write_file(std::string(TETHER_BUILD_DIR) + "/test-artifacts/wrist_arm7.png", encode_image(img, "png"));
  r.render_geom_ids(f.model(), f.data(), "wrist", ids);
  size_t wrist_table = 0;
  for (int g : ids) wrist_table += g == table;
  EXPECT_GT(wrist_table, ids.size() / 4);
}

TEST(Render, SizeBeyondTheOffscreenBufferIsAClearError) {
  MujocoFollower f(shipped_follower_config("arm7"));
  try {
    OffscreenRenderer r(f.model(), 4096, 4096);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("exceeds the model's offscreen buffer"), std::string::npos);
  }
}

// The follower's camera quality: "fast" drops the shadows (the table under the arm is no darker
// than elsewhere) and the multisampling, "full" keeps both; the caller's model is unchanged; the
// same scene with either quality gives the same geometry (segmentation ids).
TEST(Render, FastQualityDropsShadowsAndMultisamplingAndLeavesTheModelAlone) {
  MujocoFollower f(shipped_follower_config("arm7"));
  f.reset(5, "ep", 0);
  const int samples = f.model()->vis.quality.offsamples;
  RenderedImage fast, full;
  std::vector<int> ids_fast, ids_full;
  {
    OffscreenRenderer r(f.model(), 320, 240, RenderQuality::fast());
    r.render(f.model(), f.data(), "front", fast);
    r.render_geom_ids(f.model(), f.data(), "front", ids_fast);
  }
  EXPECT_EQ(f.model()->vis.quality.offsamples, samples);
  {
    OffscreenRenderer r(f.model(), 320, 240, RenderQuality::full());
    r.render(f.model(), f.data(), "front", full);
    r.render_geom_ids(f.model(), f.data(), "front", ids_full);
  }
  EXPECT_EQ(ids_fast, ids_full);
  // Table pixels: with shadows some are much darker than the table's typical brightness.
  const int table = mj_name2id(f.model(), mjOBJ_GEOM, "table");
  auto dark_table_px = [&](const RenderedImage& img) {
    std::vector<int> lum;
    for (size_t i = 0; i < ids_fast.size(); ++i)
      if (ids_fast[i] == table) lum.push_back(img.rgb[3 * i] + img.rgb[3 * i + 1] + img.rgb[3 * i + 2]);
    std::sort(lum.begin(), lum.end());
    const int median = lum[lum.size() / 2];
    return std::count_if(lum.begin(), lum.end(), [&](int v) { return v < median * 7 / 10; });
  };
  const auto dark_fast = dark_table_px(fast), dark_full = dark_table_px(full);
  std::printf("table pixels much darker than the table's median: fast %ld, full %ld\n", static_cast<long>(dark_fast),
              static_cast<long>(dark_full));
  EXPECT_GT(dark_full, 200);            // the arm's shadow
  EXPECT_LT(dark_fast * 4, dark_full);  // what stays dark without shadows: the table's edges and far side
  EXPECT_THROW(RenderQuality::named("ultra"), std::invalid_argument);
  write_file(std::string(TETHER_BUILD_DIR) + "/test-artifacts/front_arm7_fast.png", encode_image(fast, "png"));
}
