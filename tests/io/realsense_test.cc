// The RealSense recording layout: multi-frame folders (ir_left/, ir_right/, depth/, rgb/,
// timestamps.txt), the single pair left.png + right.png + camera_depth_mm.png, and the calibration
// file they need, with every bad field named.

#include <gtest/gtest.h>

#include <filesystem>
#include <string>

#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"
#include "test_util.h"

namespace nsl::io {
namespace {

namespace fs = std::filesystem;
using test::ExpectErrorContaining;
using test::TempDir;

constexpr int kW = 32, kH = 24;

// fx = 40, B = 0.05 m, the right principal point 2 px to the right of the left one.
const char* kCalibration =
    "# a test rig\n"
    "ir: {width: 32, height: 24, fx: 40, fy: 41, cx: 15.5, cy: 11.5, cx_right: 17.5}\n"
    "baseline: 0.05\n"
    "depth_scale: 1000\n"
    "fps: 15\n";

ImageU8 Ramp(int shift) {
  ImageU8 im(kW, kH);
  for (int y = 0; y < kH; ++y)
    for (int x = 0; x < kW; ++x) im(x, y) = static_cast<uint8_t>(7 * x + 3 * y + shift);
  return im;
}

// Three frames; frame i's camera depth is 1000 + 100 i mm with a hole (0) at (4, 4).
std::string WriteMultiFrame(const TempDir& dir, bool depth = true, bool stamps = true) {
  const std::string root = dir / "rs_recording";
  for (const char* d : {"ir_left", "ir_right", "depth"}) {
    if (std::string(d) == "depth" && !depth) continue;
    fs::create_directories(root + "/" + d);
  }
  for (int i = 0; i < 3; ++i) {
    const std::string name = Str("/00000", i, ".png");
    WriteGray8(root + "/ir_left" + name, Ramp(i));
    WriteGray8(root + "/ir_right" + name, Ramp(i + 1));
    if (depth) {
      ImageU16 z(kW, kH, static_cast<uint16_t>(1000 + 100 * i));
      z(4, 4) = 0;
      WriteGray16(root + "/depth" + name, z);
    }
  }
  if (stamps) test::WriteText(root + "/timestamps.txt", "# t (s)\n100.5\n100.55\n100.625\n");
  test::WriteText(root + "/calibration.yaml", kCalibration);
  return root;
}

std::string WriteSinglePair(const TempDir& dir, bool depth = true) {
  const std::string root = dir / "emitter_on";
  fs::create_directories(root);
  WriteGray8(root + "/left.png", Ramp(0));
  WriteGray8(root + "/right.png", Ramp(5));
  if (depth) WriteGray16(root + "/camera_depth_mm.png", ImageU16(kW, kH, 750));
  return root;
}

TEST(RealSense, MultiFrameFolderIsDetectedAndRead) {
  TempDir dir;
  const std::string root = WriteMultiFrame(dir);
  EXPECT_EQ(DetectSequenceFormat(root), "realsense");
  const Sequence seq = OpenSequence(root);
  EXPECT_EQ(seq.format, "realsense");
  ASSERT_EQ(seq.size(), 3);
  const Rig& rig = seq.rig;
  EXPECT_EQ(rig.mode, SlMode::kStereo);
  EXPECT_EQ(rig.ir_left, PinholeCamera(40, 41, 15.5, 11.5, kW, kH));
  EXPECT_EQ(rig.right, PinholeCamera(40, 41, 17.5, 11.5, kW, kH));  // cx_right
  EXPECT_DOUBLE_EQ(rig.baseline(), 0.05);
  EXPECT_NEAR((rig.left_from_right.Translation() - Vec3(0.05, 0, 0)).norm(), 0.0, 1e-15);
  // No colour camera: IR-left is the RGB frame.
  EXPECT_EQ(rig.rgb, rig.ir_left);
  EXPECT_NEAR((rig.rgb_from_ir_left.Matrix() - Mat4::Identity()).norm(), 0.0, 1e-15);
  EXPECT_DOUBLE_EQ(rig.depth_scale, 1000.0);
  EXPECT_DOUBLE_EQ(rig.fps, 15.0);
  EXPECT_TRUE(seq.has(kIrLeft) && seq.has(kIrRight) && seq.has(kSensorDepth));
  EXPECT_FALSE(seq.has(kRgb) || seq.has(kDepthGt));
  EXPECT_DOUBLE_EQ(seq.frames[0].timestamp, 100.5);
  EXPECT_DOUBLE_EQ(seq.frames[2].timestamp, 100.625);
  const Frame f = seq.Load(2);
  EXPECT_TRUE(f.ir_left == Ramp(2));
  EXPECT_TRUE(f.ir_right == Ramp(3));
  ASSERT_TRUE(f.sensor_depth.SameSize(kW, kH));
  EXPECT_FLOAT_EQ(f.sensor_depth(10, 10), 1.2f);  // millimetres -> metres
  EXPECT_EQ(f.sensor_depth(4, 4), 0.0f);          // no depth stays none
  // The own format's depth_gt/ marks a sequence whose writer has not finished, not a recording.
  fs::create_directories(root + "/depth_gt");
  EXPECT_EQ(DetectSequenceFormat(root), "");
}

TEST(RealSense, WithoutTimestampsFramesAreAtTheCalibrationsRate) {
  TempDir dir;
  const std::string root = WriteMultiFrame(dir, /*depth=*/false, /*stamps=*/false);
  const Sequence seq = OpenSequence(root);
  ASSERT_EQ(seq.size(), 3);
  EXPECT_DOUBLE_EQ(seq.frames[2].timestamp, 2.0 / 15.0);
  EXPECT_FALSE(seq.has(kSensorDepth));
  // The defaults: depth_scale 1000, fps 30.
  test::WriteText(root + "/calibration.yaml",
                  "ir: {width: 32, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5}\n"
                  "baseline: 0.05\n");
  const Sequence d = OpenSequence(root);
  EXPECT_DOUBLE_EQ(d.rig.fps, 30.0);
  EXPECT_DOUBLE_EQ(d.rig.depth_scale, 1000.0);
  EXPECT_DOUBLE_EQ(d.rig.right.cx, 15.5);  // no cx_right: the left one
}

TEST(RealSense, SinglePairWithCalibrationElsewhere) {
  TempDir dir;
  const std::string root = WriteSinglePair(dir);
  EXPECT_EQ(DetectSequenceFormat(root), "realsense");
  // OpenCV's own header reads as well.
  test::WriteText(dir / "d4xx.yaml", std::string("%YAML:1.0\n---\n") + kCalibration);
  SequenceOptions o;
  o.calibration = dir / "d4xx.yaml";
  const Sequence seq = OpenSequence(root, o);
  ASSERT_EQ(seq.size(), 1);
  EXPECT_EQ(seq.rig.mode, SlMode::kStereo);
  EXPECT_DOUBLE_EQ(seq.frames[0].timestamp, 0.0);
  const Frame f = seq.Load(0);
  EXPECT_TRUE(f.ir_left == Ramp(0));
  EXPECT_TRUE(f.ir_right == Ramp(5));
  EXPECT_FLOAT_EQ(f.sensor_depth(0, 0), 0.75f);
  // Without the camera's depth: IR only.
  fs::remove(root + "/camera_depth_mm.png");
  EXPECT_FALSE(OpenSequence(root, o).has(kSensorDepth));
}

TEST(RealSense, CameraDepthIsRegisteredIntoTheColourCamera) {
  TempDir dir;
  const std::string root = WriteMultiFrame(dir);
  fs::create_directories(root + "/rgb");
  for (int i = 0; i < 3; ++i)
    WriteRgb8(root + Str("/rgb/00000", i, ".png"), ImageRgb8(kW, kH, Rgb8{9, 8, 7}));
  // The colour camera 5 cm to IR-left's left (a point is at x + 0.05 in it): at 1 m, with
  // fx = 40, the depth moves 2 px to the right.
  test::WriteText(root + "/calibration.yaml",
                  std::string(kCalibration) +
                      "rgb: {width: 32, height: 24, fx: 40, fy: 41, cx: 15.5, cy: 11.5}\n"
                      "rgb_from_ir_left: [1, 0, 0, 0.05, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n");
  const Sequence seq = OpenSequence(root);
  EXPECT_EQ(seq.rig.rgb, PinholeCamera(40, 41, 15.5, 11.5, kW, kH));
  EXPECT_NEAR(seq.rig.rgb_from_ir_left.Translation().x(), 0.05, 1e-15);
  const Frame f = seq.Load(0);
  EXPECT_EQ(f.rgb(3, 3), (Rgb8{9, 8, 7}));
  ASSERT_TRUE(f.sensor_depth.SameSize(kW, kH));
  EXPECT_FLOAT_EQ(f.sensor_depth(20, 10), 1.0f);
  EXPECT_EQ(f.sensor_depth(6, 4), 0.0f);  // the hole at (4, 4), moved
  EXPECT_FLOAT_EQ(f.sensor_depth(4, 4), 1.0f);
  EXPECT_EQ(f.sensor_depth(0, 10), 0.0f);  // nothing lands on the first 2 columns
  EXPECT_EQ(f.sensor_depth(1, 10), 0.0f);
  EXPECT_FLOAT_EQ(f.sensor_depth(2, 10), 1.0f);
  // rgb/ needs the colour camera in the calibration.
  test::WriteText(root + "/calibration.yaml", kCalibration);
  ExpectErrorContaining([&] { OpenSequence(root); }, {"calibration.yaml", "'rgb'", "rgb/"});
}

TEST(RealSense, MissingCalibrationSaysWhereToGiveIt) {
  TempDir dir;
  const std::string root = WriteSinglePair(dir);
  ExpectErrorContaining([&] { OpenSequence(root); }, {"emitter_on", "sequence.calibration"});
  SequenceOptions o;
  o.calibration = dir / "nowhere.yaml";
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"nowhere.yaml"});
}

TEST(RealSense, BadCalibrationFieldsAreNamed) {
  TempDir dir;
  const std::string root = WriteSinglePair(dir);
  const std::string cal = root + "/calibration.yaml";
  const std::string ir = "ir: {width: 32, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5}\n";
  const std::string rgb = "rgb: {width: 32, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5}\n";
  const std::string eye = "rgb_from_ir_left: [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n";
  struct Case {
    std::string text, needle;
  };
  const Case cases[] = {
      {"baseline: 0.05\n", "'ir'"},
      {"ir: 3\nbaseline: 0.05\n", "'ir' must be a map"},
      {"ir: {width: 32, height: 24, fx: 40, fy: 40, cx: 15.5}\nbaseline: 0.05\n", "ir.cy"},
      {"ir: {width: 32, height: 24, fx: -4, fy: 40, cx: 15.5, cy: 11.5}\nbaseline: 0.05\n",
       "ir.fx"},
      {"ir: {width: 32, height: 24, fx: abc, fy: 40, cx: 15.5, cy: 11.5}\nbaseline: 0.05\n",
       "ir.fx"},
      {"ir: {width: 32.5, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5}\nbaseline: 0.05\n",
       "ir.width"},
      {"ir: {width: 32, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5, cx_rigth: 2}\n"
       "baseline: 0.05\n",
       "ir.cx_rigth"},
      {ir, "'baseline'"},
      {ir + "baseline: -0.05\n", "'baseline'"},
      {ir + "baseline: 50\n", "'baseline'"},  // millimetres
      {ir + "baseline: 0.05\ndepth_scale: 0\n", "'depth_scale'"},
      {ir + "baseline: 0.05\ndepth_scal: 1000\n", "'depth_scal'"},
      {ir + "baseline: 0.05\nfps: -30\n", "'fps'"},
      {ir + "baseline: 0.05\n" + rgb, "'rgb_from_ir_left'"},
      {ir + "baseline: 0.05\n" + eye, "'rgb'"},
      {ir + "baseline: 0.05\n" + rgb + "rgb_from_ir_left: [1, 0, 0]\n", "rgb_from_ir_left"},
      {ir + "baseline: 0.05\n" + rgb + "rgb_from_ir_left: [2,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1]\n",
       "rgb_from_ir_left"},
      {ir + "baseline: 0.05\n" +
           "rgb: {width: 0, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5}\n" + eye,
       "rgb.width"},
      {"ir: {width: 64, height: 24, fx: 40, fy: 40, cx: 15.5, cy: 11.5}\nbaseline: 0.05\n",
       "left.png"},  // the images are 32x24
      {"ir: [1, 2\n", "calibration.yaml"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    test::WriteText(cal, c.text);
    ExpectErrorContaining([&] { OpenSequence(root); }, {"calibration.yaml", c.needle});
  }
  test::WriteText(cal, ir + "baseline: 0.05\n");
  EXPECT_NO_THROW(OpenSequence(root));
}

TEST(RealSense, MissingImagesAreNamed) {
  TempDir dir;
  std::string root = WriteSinglePair(dir);
  test::WriteText(root + "/calibration.yaml", kCalibration);
  fs::remove(root + "/right.png");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"right.png", "missing"});

  root = WriteMultiFrame(dir);
  fs::remove(root + "/ir_right/000001.png");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"ir_right/000001.png", "missing"});
  WriteGray8(root + "/ir_right/000001.png", Ramp(0));
  fs::remove(root + "/depth/000002.png");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"depth/000002.png", "missing"});
  WriteGray16(root + "/depth/000002.png", ImageU16(kW, kH, 1));
  // A gap in ir_left/ would end the recording early without a word.
  fs::rename(root + "/ir_left/000002.png", root + "/ir_left/000003.png");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"ir_left/000002.png", "gaps"});
  fs::rename(root + "/ir_left/000003.png", root + "/ir_left/000002.png");
  test::WriteText(root + "/timestamps.txt", "1\n2\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"timestamps.txt"});
  fs::remove(root + "/timestamps.txt");
  fs::remove_all(root + "/ir_right");
  ExpectErrorContaining([&] { OpenRealSense(root); }, {"ir_right", "missing"});
  // Detection wants both folders (an unfinished own-format sequence has ir_left/ alone).
  ExpectErrorContaining([&] { OpenSequence(root); }, {"not a sequence", "ir_right/"});
}

}  // namespace
}  // namespace nsl::io
