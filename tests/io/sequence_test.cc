#include "nslslam/io/sequence.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <vector>

#include "nslslam/core/log.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/trajectory_io.h"
#include "test_util.h"

namespace nsl::io {
namespace {

namespace fs = std::filesystem;
using test::ExpectErrorContaining;
using test::TempDir;

Rig ProjectorRig(int w, int h) {
  Rig rig;
  rig.mode = SlMode::kProjector;
  rig.ir_left = PinholeCamera(50, 50, (w - 1) / 2.0, (h - 1) / 2.0, w, h);
  rig.right = rig.ir_left;
  rig.rgb = rig.ir_left;
  rig.left_from_right = SE3::Trans(0.08, 0, 0);
  rig.fps = 30;
  return rig;
}

Frame MakeFrame(int i, const Rig& rig, bool stereo) {
  Frame f;
  f.index = i;
  f.timestamp = i / rig.fps;
  const int w = rig.rgb.width, h = rig.rgb.height;
  f.ir_left = ImageU8(w, h);
  f.rgb = ImageRgb8(w, h);
  f.depth_gt = DepthImage(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      f.ir_left(x, y) = static_cast<uint8_t>(x * 3 + y + i);
      f.rgb(x, y) = Rgb8{static_cast<uint8_t>(x), static_cast<uint8_t>(y), static_cast<uint8_t>(i)};
      f.depth_gt(x, y) = (x + y) % 5 == 0 ? 0.0f : 0.5f + 0.0002f * (x + 10 * y + i);
    }
  if (stereo) f.ir_right = f.ir_left;
  return f;
}

Trajectory MakeGt(int n, double fps) {
  Trajectory t;
  for (int i = 0; i < n; ++i) {
    Vec6 xi;
    xi << 0.01 * i, 0.02, 0, 0.1 * i, 0, 1;
    t.push_back({i / fps, SE3::Exp(xi)});
  }
  return t;
}

std::string WriteSl(const TempDir& dir, bool stereo, int n = 3) {
  Rig rig = ProjectorRig(12, 8);
  if (stereo) {
    rig.mode = SlMode::kStereo;
    rig.left_from_right = SE3::Trans(0.05, 0, 0);
  }
  const std::string root = dir / "seq";
  SlSequenceWriter w(root, rig);
  if (!stereo) {
    ImageU8 pattern(12, 8);
    for (size_t k = 0; k < pattern.size(); ++k) pattern.data()[k] = (k * 37) % 256;
    w.WritePattern(pattern);
  }
  for (int i = 0; i < n; ++i) w.WriteFrame(MakeFrame(i, rig, stereo));
  w.Finish(MakeGt(n, rig.fps));
  return root;
}

TEST(SlSequence, WriteThenReadBackIsIdentical) {
  for (bool stereo : {false, true}) {
    TempDir dir;
    const std::string root = WriteSl(dir, stereo);
    EXPECT_EQ(DetectSequenceFormat(root), "nslslam-sl");
    const Sequence seq = OpenSequence(root);
    EXPECT_EQ(seq.format, "nslslam-sl");
    ASSERT_EQ(seq.size(), 3);
    EXPECT_EQ(seq.rig.mode, stereo ? SlMode::kStereo : SlMode::kProjector);
    EXPECT_NEAR(seq.rig.baseline(), stereo ? 0.05 : 0.08, 1e-12);
    EXPECT_EQ(seq.rig.ir_left, ProjectorRig(12, 8).ir_left);
    EXPECT_EQ(seq.has(kIrRight), stereo);
    EXPECT_EQ(seq.pattern.empty(), stereo);
    const Rig rig = seq.rig;
    for (int i = 0; i < 3; ++i) {
      const Frame f = seq.Load(i);
      const Frame ref = MakeFrame(i, rig, stereo);
      EXPECT_EQ(f.ir_left, ref.ir_left);
      EXPECT_EQ(f.rgb, ref.rgb);
      EXPECT_EQ(f.ir_right, ref.ir_right);
      for (size_t k = 0; k < ref.depth_gt.size(); ++k) {
        EXPECT_NEAR(f.depth_gt.data()[k], ref.depth_gt.data()[k], 0.5 / 5000 + 1e-7);
      }
      EXPECT_DOUBLE_EQ(f.timestamp, i / 30.0);
      const auto gt = seq.GroundTruthPose(i);
      ASSERT_TRUE(gt.has_value());
      EXPECT_LT((gt->Matrix() - MakeGt(3, 30)[i].world_from_cam.Matrix()).norm(), 1e-8);
    }
    // Only the requested parts are loaded.
    const Frame only_rgb = seq.Load(1, kRgb);
    EXPECT_TRUE(only_rgb.ir_left.empty());
    EXPECT_FALSE(only_rgb.rgb.empty());
  }
}

TEST(SlSequence, FrameJobsWriteWhatWriteFrameWrites) {
  for (bool stereo : {false, true}) {
    TempDir dir;
    const std::string a = WriteSl(dir, stereo);
    Rig rig = ProjectorRig(12, 8);
    if (stereo) {
      rig.mode = SlMode::kStereo;
      rig.left_from_right = SE3::Trans(0.05, 0, 0);
    }
    const std::string b = dir / "jobs";
    SlSequenceWriter w(b, rig);
    if (!stereo) {
      ImageU8 pattern(12, 8);
      for (size_t k = 0; k < pattern.size(); ++k) pattern.data()[k] = (k * 37) % 256;
      w.WritePattern(pattern);
    }
    std::vector<Frame> frames;
    for (int i = 0; i < 3; ++i) frames.push_back(MakeFrame(i, rig, stereo));
    std::vector<std::function<void()>> jobs;
    for (const Frame& f : frames)  // all frames recorded first, the files written afterwards
      for (auto& job : w.WriteFrameJobs(f)) jobs.push_back(std::move(job));
    EXPECT_EQ(jobs.size(), stereo ? 12u : 9u);  // IR (x2 in stereo), colour, depth per frame
    for (auto it = jobs.rbegin(); it != jobs.rend(); ++it) (*it)();  // any order
    w.Finish(MakeGt(3, rig.fps));
    size_t files = 0;
    for (const auto& e : fs::recursive_directory_iterator(a)) {
      if (!e.is_regular_file()) continue;
      const fs::path rel = fs::relative(e.path(), a);
      std::ifstream fa(e.path(), std::ios::binary), fb(fs::path(b) / rel, std::ios::binary);
      ASSERT_TRUE(fb.good()) << rel;
      const std::string da((std::istreambuf_iterator<char>(fa)), {}),
          db((std::istreambuf_iterator<char>(fb)), {});
      EXPECT_EQ(da, db) << rel;
      ++files;
    }
    EXPECT_GE(files, 10u);
  }
}

TEST(SlSequence, InterruptedWriterLeavesNoSequence) {
  TempDir dir;
  const std::string root = WriteSl(dir, false);
  Rig rig = ProjectorRig(12, 8);
  SlSequenceWriter w(root, rig);  // starts over: the old sequence.yaml is gone at once
  w.WriteFrame(MakeFrame(0, rig, false));
  EXPECT_EQ(DetectSequenceFormat(root), "");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"not a sequence"});
}

TEST(SlSequence, WriterRejectsBadFrames) {
  TempDir dir;
  Rig rig = ProjectorRig(12, 8);
  SlSequenceWriter w(dir / "s", rig);
  ExpectErrorContaining([&] { w.WriteFrame(MakeFrame(1, rig, false)); }, {"in order"});
  Frame f = MakeFrame(0, rig, false);
  f.rgb = ImageRgb8(5, 5);
  ExpectErrorContaining([&] { w.WriteFrame(f); }, {"rgb", "5x5", "12x8"});
  w.WriteFrame(MakeFrame(0, rig, false));
  ExpectErrorContaining([&] { w.Finish(MakeGt(1, 30)); }, {"WritePattern"});
}

// Non-uniform timestamps (TUM's, with a gap where a frame was dropped) survive the round trip
// exactly, through timestamps.txt, and groundtruth.txt is stamped with them.
TEST(SlSequence, NonUniformTimestampsRoundTrip) {
  TempDir dir;
  const Rig rig = ProjectorRig(12, 8);
  const std::vector<double> stamps = {1305031102.175304, 1305031102.211214, 1305031102.243211,
                                      1305031102.3112, 1305031102.343152};
  const int n = static_cast<int>(stamps.size());
  Trajectory gt = MakeGt(n, rig.fps);
  {
    SlSequenceWriter w(dir / "seq", rig);
    w.WritePattern(ImageU8(12, 8, 7));
    for (int i = 0; i < n; ++i) {
      Frame f = MakeFrame(i, rig, false);
      f.timestamp = stamps[i];
      w.WriteFrame(f);
      gt[i].timestamp = stamps[i];
    }
    w.Finish(gt);
  }
  EXPECT_TRUE(fs::exists(dir / "seq/timestamps.txt"));
  const Sequence seq = OpenSequence(dir / "seq");
  ASSERT_EQ(seq.size(), n);
  ASSERT_EQ(seq.groundtruth.size(), stamps.size());
  for (int i = 0; i < n; ++i) {
    EXPECT_NEAR(seq.frames[i].timestamp, stamps[i], 1e-9) << i;
    EXPECT_NEAR(seq.Load(i, kRgb).timestamp, stamps[i], 1e-9) << i;
    EXPECT_NEAR(seq.groundtruth[i].timestamp, stamps[i], 1e-9) << i;
    const auto pose = seq.GroundTruthPose(i);
    ASSERT_TRUE(pose.has_value()) << i;
    EXPECT_LT((pose->Matrix() - gt[i].world_from_cam.Matrix()).norm(), 1e-8) << i;
  }
  // Frames at i / fps write no timestamps.txt (the files of a rendered sequence stay as they
  // were), and rewriting the folder removes the old one.
  const std::string uniform = WriteSl(dir, false);
  EXPECT_FALSE(fs::exists(dir / "seq/timestamps.txt"));
  EXPECT_DOUBLE_EQ(OpenSequence(uniform).frames[2].timestamp, 2 / 30.0);
}

TEST(SlSequence, CorruptTimestampsFileIsRefusedNamingIt) {
  TempDir dir;
  const std::string root = WriteSl(dir, false);  // 3 frames
  const std::string file = root + "/timestamps.txt";
  auto expect = [&](const std::string& text, std::initializer_list<std::string> needles) {
    test::WriteText(file, text);
    ExpectErrorContaining([&] { OpenSequence(root); }, needles);
  };
  expect("0.1\n0.2\n", {"timestamps.txt", "2 timestamps for 3 frames"});
  expect("# t\n0.1\n0.2\n0.3\n0.4\n", {"timestamps.txt:5", "more than 3"});
  expect("0.1\n0.3\n0.2\n", {"timestamps.txt:3", "not after"});
  expect("0.1\n0.1\n0.2\n", {"timestamps.txt:2", "not after"});
  expect("0.1\nnan\n0.3\n", {"timestamps.txt:2", "not finite"});
  expect("0.1\ninf\n0.3\n", {"timestamps.txt:2", "not finite"});
  expect("0.1\n0.2 x\n0.3\n", {"timestamps.txt:2", "one timestamp per line"});
  expect("0.1\nabc\n0.3\n", {"timestamps.txt:2", "not a number"});
  expect("", {"timestamps.txt", "0 timestamps for 3 frames"});
  // Comments and blank lines are skipped.
  test::WriteText(file, "# comment\n\n100.5\n100.75\n101\n");
  ASSERT_NO_THROW(OpenSequence(root));
  EXPECT_DOUBLE_EQ(OpenSequence(root).frames[1].timestamp, 100.75);
}

TEST(SlSequence, WriterRejectsBadTimestamps) {
  TempDir dir;
  Rig rig = ProjectorRig(12, 8);
  SlSequenceWriter w(dir / "s", rig);
  w.WritePattern(ImageU8(12, 8, 7));
  Frame f = MakeFrame(0, rig, false);
  f.timestamp = std::nan("");
  ExpectErrorContaining([&] { w.WriteFrame(f); }, {"frame 0", "non-finite timestamp"});
  f.timestamp = 5.0;
  w.WriteFrame(f);
  f = MakeFrame(1, rig, false);
  f.timestamp = 5.0;
  ExpectErrorContaining([&] { w.WriteFrame(f); }, {"frame 1", "not after frame 0"});
  f.timestamp = 5.5;
  w.WriteFrame(f);
  // A pose stamped at another time than its frame is refused, naming both.
  ExpectErrorContaining([&] { w.Finish(MakeGt(2, 30)); },
                        {"ground-truth pose 0", "frame 0", "one row per frame"});
}

void ExpectYamlError(const std::string& root, const std::string& from, const std::string& to,
                     std::initializer_list<std::string> needles) {
  const std::string y = root + "/sequence.yaml";
  std::ifstream in(y);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t pos = text.find(from);
  ASSERT_NE(pos, std::string::npos) << from;
  const std::string orig = text;
  text.replace(pos, from.size(), to);
  test::WriteText(y, text);
  ExpectErrorContaining([&] { OpenSequence(root); }, needles);
  test::WriteText(y, orig);
}

TEST(SlSequence, MalformedYamlNamesTheField) {
  TempDir dir;
  const std::string root = WriteSl(dir, false);
  ExpectYamlError(root, "mode: projector", "mode: laser", {"sequence.yaml", "mode", "laser"});
  ExpectYamlError(root, "num_frames: 3", "num_frames: 4", {"000003.png", "missing"});
  ExpectYamlError(root, "num_frames: 3", "num_frames: 2",
                  {"3 frame files", "sequence.yaml declares 2", "num_frames"});
  ExpectYamlError(root, "num_frames: 3", "num_frames: three", {"sequence.yaml", "num_frames"});
  ExpectYamlError(root, "num_frames: 3", "", {"sequence.yaml", "num_frames"});
  ExpectYamlError(root, "fx: 50", "fx: -50", {"sequence.yaml", "fx"});
  ExpectYamlError(root, "depth_scale: 5000", "depth_scale: 0", {"sequence.yaml", "depth_scale"});
  ExpectYamlError(root, "format: nslslam-sl", "format: other", {"sequence.yaml", "format"});
  ExpectYamlError(root, "version: 1", "version: 2", {"sequence.yaml", "version"});
  ExpectYamlError(root, "baseline: 0.08", "baseline: 0.05", {"sequence.yaml", "baseline"});
  ExpectYamlError(root, "mode: projector", "mode: [", {"sequence.yaml", "YAML"});
  ExpectYamlError(root, "fps: 30", "fps: 30\nrgb_rolling_shutter_ms: -5",
                  {"sequence.yaml", "rgb_readout_ms"});
  ExpectYamlError(root, "fps: 30", "fps: 30\nrgb_rolling_shutter_ms: slow",
                  {"sequence.yaml", "rgb_rolling_shutter_ms"});
  EXPECT_NO_THROW(OpenSequence(root));
}

// The colour camera's rolling-shutter readout is optional in sequence.yaml (0: a global shutter)
// and written only when there is one.
TEST(SlSequence, TheColourReadoutRoundTrips) {
  TempDir dir;
  Rig rig = ProjectorRig(12, 8);
  rig.rgb_readout_ms = 18.5;
  {
    SlSequenceWriter w(dir / "rs", rig);
    w.WritePattern(ImageU8(12, 8, 100));
    w.WriteFrame(MakeFrame(0, rig, false));
    w.Finish(MakeGt(1, 30));
  }
  EXPECT_DOUBLE_EQ(OpenSequence(dir / "rs").rig.rgb_readout_ms, 18.5);
  const std::string root = WriteSl(dir, false);
  EXPECT_EQ(OpenSequence(root).rig.rgb_readout_ms, 0.0);
  std::ifstream yaml(root + "/sequence.yaml");
  const std::string text((std::istreambuf_iterator<char>(yaml)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("fps"), std::string::npos);
  EXPECT_EQ(text.find("rgb_rolling_shutter_ms"), std::string::npos);
}

TEST(SlSequence, BadFilesAreReportedWithTheirNames) {
  TempDir dir;
  const std::string root = WriteSl(dir, false);
  // Wrong image size.
  WriteGray8(root + "/ir_left/000001.png", ImageU8(10, 8));
  const Sequence seq = OpenSequence(root);
  ExpectErrorContaining([&] { seq.Load(1); }, {"ir_left/000001.png", "10x8", "12x8"});
  // Truncated PNG.
  fs::resize_file(root + "/rgb/000002.png", 30);
  ExpectErrorContaining([&] { seq.Load(2); }, {"rgb/000002.png"});
  ExpectErrorContaining([&] { seq.Load(7); }, {"out of range"});
  // NaN pose in the ground truth.
  test::WriteText(root + "/groundtruth.txt", "0 0 0 0 0 0 0 1\n0.0333 nan 0 0 0 0 0 1\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"groundtruth.txt:2", "not finite"});
  // Missing pattern.
  fs::remove(root + "/groundtruth.txt");
  fs::remove(root + "/pattern.png");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"pattern.png"});
  ExpectErrorContaining([&] { OpenSequence(dir / "nowhere"); }, {"nowhere", "no such"});
}

// ---- TUM RGB-D ---------------------------------------------------------------------------------

std::string WriteTum(const TempDir& dir) {
  const std::string root = dir / "rgbd_dataset_freiburg1_test";
  fs::create_directories(root + "/rgb");
  fs::create_directories(root + "/depth");
  std::ofstream rgb(root + "/rgb.txt"), depth(root + "/depth.txt"), gt(root + "/groundtruth.txt");
  rgb << "# color images\n# file: 'x'\n# timestamp filename\n";
  depth << "# depth maps\n";
  gt << "# ground truth trajectory\n";
  const double t0 = 1305031102.175304;
  for (int i = 0; i < 4; ++i) {
    const double tr = t0 + i / 30.0, td = tr + 0.004 * (i % 2 ? 1 : -1);
    const std::string rn = Str("rgb/", i, ".png"), dn = Str("depth/", i, ".png");
    WriteRgb8(root + "/" + rn, ImageRgb8(640, 480, Rgb8{1, 2, 3}));
    WriteGray16(root + "/" + dn, ImageU16(640, 480, static_cast<uint16_t>(5000 + i)));
    rgb << std::setprecision(16) << tr << " " << rn << "\n";
    depth << std::setprecision(16) << td << " " << dn << "\n";
  }
  // A depth frame far from any rgb frame is not associated.
  depth << std::setprecision(16) << t0 + 10 << " depth/0.png\n";
  for (int k = 0; k < 20; ++k) {
    gt << std::setprecision(16) << t0 - 0.05 + k * 0.01 << " " << 0.01 * k << " 0 0 0 0 0 1\n";
  }
  return root;
}

TEST(TumRgbd, ReadsAssociatedFramesIntrinsicsAndGroundTruth) {
  TempDir dir;
  const std::string root = WriteTum(dir);
  EXPECT_EQ(DetectSequenceFormat(root), "tum-rgbd");
  const Sequence seq = OpenSequence(root);
  EXPECT_EQ(seq.format, "tum-rgbd");
  ASSERT_EQ(seq.size(), 4);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 517.3);  // freiburg1 from the folder name
  EXPECT_TRUE(seq.has(kSensorDepth));
  EXPECT_FALSE(seq.has(kDepthGt));
  const Frame f = seq.Load(2);
  EXPECT_FLOAT_EQ(f.sensor_depth(0, 0), 5002 / 5000.0f);
  EXPECT_EQ(f.rgb(3, 3).g, 2);
  // Ground truth at 100 Hz is interpolated to the frame time.
  const auto gt = seq.GroundTruthPose(1);
  ASSERT_TRUE(gt.has_value());
  const double expect_x = 0.01 * ((seq.frames[1].timestamp - (1305031102.175304 - 0.05)) / 0.01);
  EXPECT_NEAR(gt->Translation().x(), expect_x, 1e-6);
  SequenceOptions o;
  o.tum_camera = "fr3";
  EXPECT_DOUBLE_EQ(OpenSequence(root, o).rig.rgb.fx, 535.4);
  o.tum_camera = "kinect9";
  ExpectErrorContaining([&] { OpenSequence(root, o); }, {"tum_camera must be", "kinect9"});
}

TEST(TumRgbd, GuessedIntrinsicsAreAWarning) {
  TempDir dir;
  const std::string fr1 = WriteTum(dir);
  const std::string other = dir / "my_realsense_room";
  fs::rename(fr1, other);
  std::vector<std::string> warnings;
  log::SetSink(
      [&](log::Level l, const std::string& m) {
        if (l == log::Level::kWarn) warnings.push_back(m);
      },
      log::Level::kInfo);
  const Sequence seq = OpenSequence(other);
  SequenceOptions fr2;
  fr2.tum_camera = "fr2";
  const Sequence given = OpenSequence(other, fr2);
  log::SetSink(nullptr);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 525.0);
  EXPECT_DOUBLE_EQ(given.rig.rgb.fx, 520.9);
  ASSERT_EQ(warnings.size(), 1u);  // the given intrinsics are no guess
  EXPECT_NE(warnings[0].find("my_realsense_room"), std::string::npos) << warnings[0];
  EXPECT_NE(warnings[0].find("sequence.tum_camera"), std::string::npos) << warnings[0];
}

TEST(TumRgbd, RejectsBadLists) {
  TempDir dir;
  const std::string root = WriteTum(dir);
  test::WriteText(root + "/rgb.txt", "1305031102.1 rgb/0.png\nabc rgb/1.png\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"rgb.txt:2", "timestamp"});
  test::WriteText(root + "/rgb.txt", "5.0 rgb/0.png\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"no rgb/depth pairs"});
}

// ---- Replica -----------------------------------------------------------------------------------

std::string WriteReplica(const TempDir& dir, int n) {
  const std::string root = dir / "room0";
  fs::create_directories(root + "/results");
  std::ofstream traj(root + "/traj.txt");
  for (int i = 0; i < n; ++i) {
    WriteRgb8(root + Str("/results/frame00000", i, ".jpg"), ImageRgb8(120, 68, Rgb8{90, 90, 90}));
    WriteGray16(root + Str("/results/depth00000", i, ".png"),
                ImageU16(120, 68, static_cast<uint16_t>(6553.5 * (1 + i))));
    traj << "1 0 0 " << 0.1 * i << " 0 1 0 0 0 0 1 0 0 0 0 1\n";
  }
  test::WriteText(dir / "cam_params.json",
                  R"({"camera": {"w": 120, "h": 68, "fx": 60.0, "fy": 60.0, "cx": 59.5,)"
                  R"( "cy": 33.5, "scale": 6553.5}})");
  test::WriteText(dir / "room0_mesh.ply", "ply\n");
  return root;
}

TEST(Replica, ReadsResultsTrajAndCamParams) {
  TempDir dir;
  const std::string root = WriteReplica(dir, 3);
  EXPECT_EQ(DetectSequenceFormat(root), "replica");
  const Sequence seq = OpenSequence(root);
  ASSERT_EQ(seq.size(), 3);
  EXPECT_EQ(seq.rig.rgb.width, 120);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 60.0);
  EXPECT_NE(seq.scene_mesh.find("room0_mesh.ply"), std::string::npos);
  const Frame f = seq.Load(2);
  EXPECT_NEAR(f.depth_gt(5, 5), 3.0f, 1e-3);
  EXPECT_NEAR(seq.GroundTruthPose(2)->Translation().x(), 0.2, 1e-12);
}

TEST(Replica, RejectsBadTrajAndMissingFrames) {
  TempDir dir;
  const std::string root = WriteReplica(dir, 2);
  test::WriteText(root + "/traj.txt", "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0 0 1 0 0 0 0 1 0\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"traj.txt:2", "16 numbers"});
  test::WriteText(root + "/traj.txt", "2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"traj.txt:1", "rotation"});
  std::string rows;
  for (int i = 0; i < 3; ++i) rows += "1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n";
  test::WriteText(root + "/traj.txt", rows);
  ExpectErrorContaining([&] { OpenSequence(root); }, {"frame000002.jpg", "missing"});
  test::WriteText(dir / "cam_params.json", "{\"camera\": {\"w\": 1}}");
  ExpectErrorContaining([&] { OpenSequence(root); }, {"cam_params.json"});
}

}  // namespace
}  // namespace nsl::io

namespace nsl::io {
namespace {

TEST(SlSequence, RewritingReplacesOldFramesButNeverForeignDirectories) {
  TempDir dir;
  WriteSl(dir, false, 4);
  const std::string root = WriteSl(dir, false, 2);  // fewer frames over the old sequence
  EXPECT_EQ(std::distance(fs::directory_iterator(root + "/ir_left"), fs::directory_iterator()), 2);
  EXPECT_EQ(OpenSequence(root).size(), 2);
  test::WriteText(dir / "other/notes.txt", "");
  fs::create_directories(dir / "other");
  test::WriteText(dir / "other/notes.txt", "keep me");
  ExpectErrorContaining([&] { SlSequenceWriter w(dir / "other", ProjectorRig(12, 8)); },
                        {"not an nslslam sequence"});
  EXPECT_TRUE(fs::exists(dir / "other/notes.txt"));
}

}  // namespace
}  // namespace nsl::io
