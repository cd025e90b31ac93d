// The RGB-D readers users bring their data in: Microsoft 7-Scenes (depth in millimetres with
// 65535 for no depth, colour from another camera) and the calibration of a TUM-layout folder.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include "nslslam/core/log.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"
#include "test_util.h"

namespace nsl::io {
namespace {

namespace fs = std::filesystem;
using test::ExpectErrorContaining;
using test::TempDir;

constexpr int kW = 40, kH = 30;

std::string SevenName(const std::string& root, int i, const char* suffix) {
  char buf[48];
  std::snprintf(buf, sizeof(buf), "/frame-%06d.%s", i, suffix);
  return root + buf;
}

void WritePose(const std::string& path, const SE3& T, double wobble = 0.0) {
  Mat4 m = T.Matrix();
  m(0, 1) += wobble;  // KinectFusion's float rotations are not quite orthonormal
  std::ofstream out(path);
  out << std::setprecision(17);
  for (int r = 0; r < 4; ++r)
    out << m(r, 0) << " " << m(r, 1) << " " << m(r, 2) << " " << m(r, 3) << "\n";
}

// 3 frames at 1 m (frame i at 1 + 0.1 i), a hole coded 65535 at (5, 5), a colour ramp r = 5 x.
std::string WriteSevenScenes(const TempDir& dir, bool colour = true) {
  const std::string root = dir / "redkitchen_seq01";
  fs::create_directories(root);
  test::WriteText(root + "/camera-intrinsics.txt", "30 0 19.5\n0 30 14.5\n0 0 1\n");
  for (int i = 0; i < 3; ++i) {
    ImageU16 depth(kW, kH, static_cast<uint16_t>(1000 + 100 * i));
    depth(5, 5) = 65535;
    depth(6, 5) = 0;
    WriteGray16(SevenName(root, i, "depth.png"), depth);
    if (colour) {
      ImageRgb8 rgb(kW, kH);
      for (int y = 0; y < kH; ++y)
        for (int x = 0; x < kW; ++x)
          rgb(x, y) = Rgb8{static_cast<uint8_t>(5 * x), static_cast<uint8_t>(y), 7};
      WriteRgb8(SevenName(root, i, "color.png"), rgb);
    }
    WritePose(SevenName(root, i, "pose.txt"), SE3::Trans(0.1 * i, 0, 0) * SE3::Rot(Vec3(0, 0.1, 0)),
              i == 1 ? 2e-4 : 0.0);
  }
  return root;
}

// Captures warnings while alive.
class Warnings {
 public:
  Warnings() {
    log::SetSink(
        [this](log::Level l, const std::string& m) {
          if (l == log::Level::kWarn) lines.push_back(m);
        },
        log::Level::kInfo);
  }
  ~Warnings() { log::SetSink(nullptr); }
  std::vector<std::string> lines;
};

TEST(SevenScenes, DetectedAndReadWithMillimetreDepthAndNoDepthCode) {
  TempDir dir;
  const std::string root = WriteSevenScenes(dir);
  EXPECT_EQ(DetectSequenceFormat(root), "7scenes");
  SequenceOptions o;
  o.sevenscenes_rgb = RgbRegistration::kAsIs;
  const Sequence seq = OpenSequence(root, o);
  EXPECT_EQ(seq.format, "7scenes");
  ASSERT_EQ(seq.size(), 3);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 30.0);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.cx, 19.5);
  EXPECT_EQ(seq.rig.rgb.width, kW);
  EXPECT_NEAR(seq.frames[2].timestamp, 2 / 30.0, 1e-12);
  const Frame f = seq.Load(2);
  EXPECT_FLOAT_EQ(f.sensor_depth(0, 0), 1.2f);
  EXPECT_EQ(f.sensor_depth(5, 5), 0.0f);  // 65535 = no depth
  EXPECT_EQ(f.sensor_depth(6, 5), 0.0f);
  EXPECT_EQ(f.rgb(4, 0).r, 20);
  // Ground truth: the depth camera's camera-to-world, orthonormalised where it wobbles.
  ASSERT_EQ(seq.groundtruth.size(), 3u);
  const SE3 want = SE3::Trans(0.1, 0, 0) * SE3::Rot(Vec3(0, 0.1, 0));
  const auto gt = seq.GroundTruthPose(1);
  ASSERT_TRUE(gt.has_value());
  EXPECT_LT((gt->Translation() - want.Translation()).norm(), 1e-12);
  EXPECT_LT((gt->Rotation() - want.Rotation()).norm(), 1e-3);
  EXPECT_LT((gt->Rotation() * gt->Rotation().transpose() - Mat3::Identity()).norm(), 1e-12);
}

TEST(SevenScenes, ColourIsWarpedIntoTheDepthCameraOrDropped) {
  TempDir dir;
  const std::string root = WriteSevenScenes(dir);
  SequenceOptions o;
  // Same intrinsics and no offset: the warp is the identity.
  o.sevenscenes_rgb_camera = "30 30 19.5 14.5";
  o.sevenscenes_rgb_from_depth = "0 0 0";
  Frame f = OpenSequence(root, o).Load(0, kRgb);
  EXPECT_TRUE(f.sensor_depth.empty());  // read for the warp only
  for (int x : {0, 10, 39}) EXPECT_EQ(f.rgb(x, 10).r, 5 * x) << x;
  // 2 cm to the colour camera's +x at 1 m moves a point by fx * 0.02 / 1 = 0.6 px to the left in
  // the colour image: depth pixel u sees colour at u - 0.6 (r = 5 (u - 0.6)).
  o.sevenscenes_rgb_from_depth = "-0.02 0 0";
  f = OpenSequence(root, o).Load(0, kRgb | kSensorDepth);
  EXPECT_FALSE(f.sensor_depth.empty());
  for (int x : {10, 20, 30}) EXPECT_NEAR(f.rgb(x, 10).r, 5 * (x - 0.6), 0.51) << x;
  // A depth hole takes the frame's median depth, so the image has no black seams.
  EXPECT_NEAR(f.rgb(5, 5).r, 5 * (5 - 0.6), 0.51);
  // A colour pixel with no source (left of the colour image) is black.
  EXPECT_EQ(f.rgb(0, 10).r, 0);

  o.sevenscenes_rgb = RgbRegistration::kDrop;
  const Sequence dropped = OpenSequence(root, o);
  EXPECT_FALSE(dropped.has(kRgb));
  EXPECT_TRUE(dropped.Load(0).rgb.empty());

  Warnings w;
  o.sevenscenes_rgb = RgbRegistration::kAsIs;
  OpenSequence(root, o);
  ASSERT_EQ(w.lines.size(), 1u);
  EXPECT_NE(w.lines[0].find("as_is"), std::string::npos) << w.lines[0];
}

TEST(SevenScenes, DepthOnlyFolderAndOverriddenIntrinsics) {
  TempDir dir;
  const std::string root = WriteSevenScenes(dir, /*colour=*/false);
  fs::remove(root + "/camera-intrinsics.txt");
  Sequence seq = OpenSequence(root);
  EXPECT_FALSE(seq.has(kRgb));
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 585.0);  // the dataset's published intrinsics
  SequenceOptions o;
  o.intrinsics = "100, 101, 20, 15";
  seq = OpenSequence(root, o);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fy, 101.0);
  EXPECT_EQ(seq.rig.rgb.height, kH);
  o.intrinsics = "100 101 20";
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"intrinsics", "fx fy cx cy"});
  o.intrinsics = "100 -1 20 15";
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"intrinsics"});
}

TEST(SevenScenes, BadPoseFilesAreNamedAndUnplacedFramesWarn) {
  TempDir dir;
  const std::string root = WriteSevenScenes(dir);
  SequenceOptions o;
  o.sevenscenes_rgb_camera = "30 30 19.5 14.5";  // the test's colour size
  test::WriteText(SevenName(root, 1, "pose.txt"),
                  "inf inf inf inf\ninf inf inf inf\ninf inf inf inf\n0 0 0 1\n");
  {
    Warnings w;
    const Sequence seq = OpenSequence(root, o);
    EXPECT_EQ(seq.groundtruth.size(), 2u);
    ASSERT_EQ(w.lines.size(), 1u);
    EXPECT_NE(w.lines[0].find("non-finite"), std::string::npos) << w.lines[0];
  }
  // The default colour camera (640x480's) does not fit this colour size.
  ExpectErrorContaining([&] { OpenSequence(root); }, {"sevenscenes_rgb_camera.cx"});
  test::WriteText(SevenName(root, 1, "pose.txt"), "1 0 0 0\n0 1 0 0\n0 0 1 0\n");
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"frame-000001.pose.txt", "16 numbers"});
  test::WriteText(SevenName(root, 1, "pose.txt"), "1 0 0 0\n0 2 0 0\n0 0 1 0\n0 0 0 1\n");
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"frame-000001.pose.txt", "rotation"});
  test::WriteText(root + "/camera-intrinsics.txt", "30 0 19.5\n");
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"camera-intrinsics.txt", "3x3"});
  fs::remove(SevenName(root, 2, "color.png"));
  test::WriteText(root + "/camera-intrinsics.txt", "30 0 19.5\n0 30 14.5\n0 0 1\n");
  test::WriteText(SevenName(root, 1, "pose.txt"), "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"frame-000002.color.png", "missing"});
  o.sevenscenes_rgb_from_depth = "0 0";
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"sevenscenes_rgb_from_depth"});
}

// ---- TUM-layout folders with a calibration file ------------------------------------------------

std::string WriteTumLayout(const TempDir& dir, const std::string& name) {
  const std::string root = dir / name;
  fs::create_directories(root + "/rgb");
  fs::create_directories(root + "/depth");
  std::ofstream rgb(root + "/rgb.txt"), depth(root + "/depth.txt");
  for (int i = 0; i < 2; ++i) {
    WriteRgb8(root + Str("/rgb/", i, ".png"), ImageRgb8(64, 48, Rgb8{1, 2, 3}));
    WriteGray16(root + Str("/depth/", i, ".png"), ImageU16(64, 48, 1500));
    rgb << 10 + i / 30.0 << " rgb/" << i << ".png\n";
    depth << 10 + i / 30.0 << " depth/" << i << ".png\n";
  }
  return root;
}

TEST(TumRgbd, CalibrationFileGivesIntrinsicsAndDepthScale) {
  TempDir dir;
  const std::string root = WriteTumLayout(dir, "d435_office");
  // As ORB-SLAM ships them: OpenCV FileStorage YAML with its %YAML:1.0 header.
  test::WriteText(root + "/calibration.yaml",
                  "%YAML:1.0\nCamera.fx: 61.5\nCamera.fy: 61.0\nCamera.cx: 31.5\n"
                  "Camera.cy: 23.5\nDepthMapFactor: 1000.0\n");
  Warnings w;
  Sequence seq = OpenSequence(root);
  EXPECT_TRUE(w.lines.empty()) << w.lines.front();  // named by the file: no guess
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 61.5);
  EXPECT_EQ(seq.rig.rgb.width, 64);  // from the images
  EXPECT_FLOAT_EQ(seq.Load(0).sensor_depth(3, 3), 1.5f);
  // sequence.intrinsics wins over the file.
  SequenceOptions o;
  o.intrinsics = "70 70 32 24";
  EXPECT_DOUBLE_EQ(OpenSequence(root, o).rig.rgb.fx, 70.0);
  // ORB-SLAM3 names the camera Camera1; plain YAML without OpenCV's header reads too.
  test::WriteText(dir / "orbslam3.yaml",
                  "Camera1.fx: 50\nCamera1.fy: 50\nCamera1.cx: 31.5\nCamera1.cy: 23.5\n"
                  "Camera.width: 64\nCamera.height: 48\n");
  o = SequenceOptions();
  o.calibration = dir / "orbslam3.yaml";
  seq = OpenSequence(root, o);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 50.0);
  EXPECT_DOUBLE_EQ(seq.sensor_depth_scale, 5000.0);  // no DepthMapFactor: TUM's
  test::WriteText(root + "/calibration.yaml", "%YAML:1.0\nCamera.fx: 61.5\nCamera.fy: 61.0\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"calibration.yaml", "Camera.cx"});
  o.calibration = dir / "absent.yaml";
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"absent.yaml"});
}

}  // namespace
}  // namespace nsl::io
