#include "nslslam/core/camera.h"

#include <gtest/gtest.h>

#include "nslslam/core/error.h"
#include "nslslam/core/image.h"
#include "nslslam/core/rig.h"
#include "test_util.h"

namespace nsl {
namespace {

TEST(PinholeCamera, ProjectBackprojectRoundTrip) {
  const PinholeCamera cam(600, 610, 423.5, 239.5, 848, 480);
  for (double u : {0.0, 100.25, 847.0})
    for (double v : {0.0, 239.5, 479.0}) {
      const Vec3 p = cam.Backproject(u, v, 2.5);
      EXPECT_DOUBLE_EQ(p.z(), 2.5);
      const Vec2 uv = cam.Project(p);
      EXPECT_NEAR(uv.x(), u, 1e-9);
      EXPECT_NEAR(uv.y(), v, 1e-9);
    }
  // Opencv convention: x right, y down, z forward.
  EXPECT_GT(cam.Project(Vec3(0.1, 0, 1)).x(), cam.cx);
  EXPECT_GT(cam.Project(Vec3(0, 0.1, 1)).y(), cam.cy);
}

TEST(PinholeCamera, ScalingKeepsPixelCentreConvention) {
  const PinholeCamera cam(600, 600, 423.5, 239.5, 848, 480);
  const PinholeCamera half = cam.Scaled(424, 240);
  EXPECT_DOUBLE_EQ(half.fx, 300);
  EXPECT_DOUBLE_EQ(half.cx, 211.5);  // the image centre stays the image centre
  EXPECT_DOUBLE_EQ(half.cy, 119.5);
  // A ray hits the same relative image position: the left edge of the image is -0.5 in both.
  const Vec3 p = cam.Backproject(-0.5, -0.5, 1.0);
  const Vec2 uv = half.Project(p);
  EXPECT_NEAR(uv.x(), -0.5, 1e-12);
  EXPECT_NEAR(uv.y(), -0.5, 1e-12);
  EXPECT_TRUE(cam.InImage(Vec2(847.4, 0)));
  EXPECT_FALSE(cam.InImage(Vec2(847.5, 0)));
}

TEST(PinholeCamera, ValidateNamesTheField) {
  PinholeCamera cam(600, 600, 100, 100, 200, 200);
  cam.fy = -1;
  try {
    cam.Validate("rig.rgb");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rig.rgb.fy"), std::string::npos) << e.what();
  }
  cam = PinholeCamera(600, 600, 100, 100, 0, 200);
  EXPECT_THROW(cam.Validate(), Error);
  // Values that parse but are no camera.
  const PinholeCamera ok(600, 600, 100, 100, 200, 200);
  auto bad = [&](auto change, const char* field) {
    PinholeCamera c = ok;
    change(c);
    test::ExpectErrorContaining([&] { c.Validate("rig.rgb"); }, {std::string("rig.rgb") + field});
  };
  bad([](PinholeCamera& c) { c.cx = 1e300; }, ".cx");
  bad([](PinholeCamera& c) { c.cy = -201; }, ".cy");
  bad([](PinholeCamera& c) { c.fx = 1e7; }, ".fx");
  bad([](PinholeCamera& c) { c.fy = NAN; }, ".fy");
  bad([](PinholeCamera& c) { c.width = c.height = 60000; }, ": 60000x60000");
  EXPECT_NO_THROW(PinholeCamera(600, 600, -150, 350, 200, 200).Validate());
}

TEST(Rig, ValidateChecksModeSpecificFields) {
  Rig rig;
  rig.rgb = PinholeCamera(600, 600, 100, 100, 200, 200);
  EXPECT_NO_THROW(rig.Validate());
  rig.mode = SlMode::kProjector;
  EXPECT_THROW(rig.Validate(), Error);  // no IR camera
  rig.ir_left = rig.rgb;
  rig.right = rig.rgb;
  EXPECT_THROW(rig.Validate(), Error);  // zero baseline
  rig.left_from_right = SE3::Trans(0.08, 0, 0);
  EXPECT_NO_THROW(rig.Validate());
  EXPECT_DOUBLE_EQ(rig.baseline(), 0.08);
  rig.depth_scale = 0;
  EXPECT_THROW(rig.Validate(), Error);
  EXPECT_EQ(ParseName<SlMode>("stereo"), SlMode::kStereo);
  EXPECT_FALSE(ParseName<SlMode>("laser").has_value());
  EXPECT_THROW(ParseNameOrFail<SlMode>("laser", "mode"), Error);
}

TEST(Image, IndexingIsRowMajor) {
  ImageU16 img(3, 2, 7);
  img(2, 1) = 9;
  EXPECT_EQ(img.data()[5], 9);
  EXPECT_EQ(img.row(1)[2], 9);
  EXPECT_TRUE(img.SameSize(3, 2));
  EXPECT_THROW(img.Reset(-1, 2), Error);
}

}  // namespace
}  // namespace nsl
