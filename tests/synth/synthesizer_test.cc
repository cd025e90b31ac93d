#include "nslslam/synth/synthesizer.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iomanip>

#include "nslslam/io/image_io.h"
#include "nslslam/io/ply.h"
#include "nslslam/io/sequence.h"
#include "nslslam/io/trajectory_io.h"
#include "nslslam/synth/mesh_loader.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "test_util.h"

namespace nsl::synth {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

SynthOptions Small(SlMode mode = SlMode::kProjector) {
  SynthOptions o;
  o.preset = "office1";
  o.frames = 4;
  o.width = 106;
  o.height = 60;
  o.mode = mode;
  o.seed = 3;
  return o;
}

std::string Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TEST(Synthesizer, SameSeedSameBytes) {
  TempDir dir;
  ThreadPool pool(2);
  Synthesize(Small(), dir / "a", pool);
  Synthesize(Small(), dir / "b", pool);
  for (const char* f : {"sequence.yaml", "groundtruth.txt", "pattern.png", "scene.ply",
                        "ir_left/000003.png", "rgb/000002.png", "depth_gt/000001.png"}) {
    EXPECT_EQ(Bytes(dir / (std::string("a/") + f)), Bytes(dir / (std::string("b/") + f))) << f;
  }
  SynthOptions other = Small();
  other.seed = 4;
  Synthesize(other, dir / "c", pool);
  EXPECT_NE(Bytes(dir / "a/ir_left/000000.png"), Bytes(dir / "c/ir_left/000000.png"));
}

TEST(Synthesizer, SequenceReadsBackWithExactGroundTruth) {
  TempDir dir;
  ThreadPool pool(2);
  const SynthOptions o = Small();
  const SynthReport r = Synthesize(o, dir / "s", pool);
  EXPECT_GT(r.beta, 0.0);
  const io::Sequence seq = io::OpenSequence(dir / "s");
  ASSERT_EQ(seq.size(), 4);
  EXPECT_EQ(seq.rig.mode, SlMode::kProjector);
  EXPECT_NEAR(seq.rig.baseline(), 0.08, 1e-12);
  EXPECT_EQ(seq.rig.ir_left.width, 106);
  EXPECT_FALSE(seq.pattern.empty());
  EXPECT_FALSE(seq.scene_mesh.empty());
  // Ground-truth depth matches a fresh render at the ground-truth pose (to PNG quantisation).
  const Scene scene = BuildPreset(o.preset, static_cast<uint32_t>(o.seed));
  const RayCaster caster(scene);
  for (int i : {0, 3}) {
    const io::Frame f = seq.Load(i);
    ASSERT_FALSE(f.ir_left.empty());
    ASSERT_FALSE(f.rgb.empty());
    const auto pose = seq.GroundTruthPose(i);
    ASSERT_TRUE(pose.has_value());
    const GBuffer g = caster.Render(seq.rig.rgb, *pose, pool);
    for (size_t k = 0; k < g.depth.size(); ++k) {
      ASSERT_NEAR(f.depth_gt.data()[k], g.depth.data()[k], 0.5 / 5000 + 1e-6) << k;
    }
  }
  // scene.ply is the rendered geometry.
  const TriangleMesh mesh = io::ReadTriangleMesh(seq.scene_mesh);
  EXPECT_EQ(mesh.faces.size(), scene.triangles.size());
}

TEST(Synthesizer, StereoModeWritesBothIrViews) {
  TempDir dir;
  ThreadPool pool(2);
  Synthesize(Small(SlMode::kStereo), dir / "s", pool);
  const io::Sequence seq = io::OpenSequence(dir / "s");
  EXPECT_EQ(seq.rig.mode, SlMode::kStereo);
  EXPECT_NEAR(seq.rig.baseline(), 0.05, 1e-12);
  const io::Frame f = seq.Load(1);
  ASSERT_FALSE(f.ir_right.empty());
  EXPECT_NE(f.ir_left, f.ir_right);
  EXPECT_TRUE(seq.pattern.empty());
}

TEST(Synthesizer, RejectsBadOptionsBeforeWritingAnything) {
  TempDir dir;
  ThreadPool pool(1);
  SynthOptions o = Small();
  o.mode = SlMode::kNone;
  test::ExpectErrorContaining([&] { Synthesize(o, dir / "s", pool); },
                              {"mode must be projector or stereo", "none"});
  o = Small();
  o.frames = 0;
  test::ExpectErrorContaining([&] { Synthesize(o, dir / "s", pool); }, {"frames must be in"});
  o = Small();
  o.preset = "attic";
  test::ExpectErrorContaining([&] { Synthesize(o, dir / "s", pool); }, {"attic"});
  EXPECT_FALSE(fs::exists(dir / "s/sequence.yaml"));
}

TEST(Synthesizer, ConvertsAReplicaSequence) {
  TempDir dir;
  ThreadPool pool(2);
  // A fake Replica release: a rendered room as results/frame*.jpg + depth*.png + traj.txt.
  const std::string rep = dir / "Replica/room0";
  fs::create_directories(rep + "/results");
  test::WriteText(dir / "Replica/cam_params.json",
                  R"({"camera": {"w": 106, "h": 60, "fx": 53.0, "fy": 53.0, "cx": 52.5,)"
                  R"( "cy": 29.5, "scale": 6553.5}})");
  const Scene scene = BuildPreset("room0", 0);
  const RayCaster caster(scene);
  const PinholeCamera cam(53, 53, 52.5, 29.5, 106, 60);
  std::ofstream traj(rep + "/traj.txt");
  const Vec3 c = scene.room.center();
  for (int i = 0; i < 3; ++i) {
    const SE3 pose = LookAt(Vec3(c.x() + 0.05 * i, c.y(), 1.4), Vec3(c.x() + 2, c.y() + 1, 0.8));
    const GBuffer g = caster.Render(cam, pose, pool);
    ImageRgb8 rgb(106, 60);
    for (size_t k = 0; k < rgb.size(); ++k) {
      const Vec3f a = g.albedo.data()[k] * 255.0f;
      rgb.data()[k] = Rgb8{static_cast<uint8_t>(a.x()), static_cast<uint8_t>(a.y()),
                           static_cast<uint8_t>(a.z())};
    }
    io::WriteRgb8(rep + Str("/results/frame00000", i, ".jpg"), rgb);
    io::WriteDepthPng(rep + Str("/results/depth00000", i, ".png"), g.depth, 6553.5);
    const Mat4 m = pose.Matrix();
    for (int k = 0; k < 16; ++k) traj << m(k / 4, k % 4) << (k == 15 ? "\n" : " ");
  }
  traj.close();
  SynthOptions o;
  o.from_replica = rep;
  o.frames = 10;  // more than the source has: all 3 are converted
  const SynthReport r = Synthesize(o, dir / "sl", pool);
  EXPECT_EQ(r.frames, 3);
  const io::Sequence seq = io::OpenSequence(dir / "sl");
  ASSERT_EQ(seq.size(), 3);
  EXPECT_EQ(seq.rig.rgb, cam);
  const io::Frame f = seq.Load(2);
  EXPECT_FALSE(f.ir_left.empty());
  EXPECT_NEAR(f.depth_gt(50, 30),
              io::ReadDepthPng(rep + "/results/depth000002.png", 6553.5)(50, 30), 1e-3);
  o.mode = SlMode::kStereo;
  test::ExpectErrorContaining([&] { Synthesize(o, dir / "sl2", pool); }, {"projector"});
}

TEST(MeshLoader, ObjWithColoursAndTexturesAndErrors) {
  TempDir dir;
  ImageRgb8 tex(4, 4, Rgb8{200, 10, 10});
  io::WriteRgb8(dir / "tex.png", tex);
  test::WriteText(dir / "m.mtl", "newmtl red\nKd 0.8 0.1 0.1\nnewmtl img\nmap_Kd tex.png\n");
  test::WriteText(dir / "m.obj",
                  "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\n"
                  "vt 0 1\nusemtl red\nf 1 2 3\nusemtl img\nf 1/1 3/3 4/4\n");
  const Scene s = LoadMeshScene(dir / "m.obj");
  EXPECT_EQ(s.triangles.size(), 2u);
  EXPECT_NEAR(s.Albedo(0, Vec3f(0.5f, 0.2f, 0), 0.3f, 0.3f).x(), 0.8f, 1e-6f);
  EXPECT_GT(s.Albedo(1, Vec3f(0.2f, 0.5f, 0), 0.3f, 0.3f).x(), 0.5f);  // red texture
  test::WriteText(dir / "bad.obj", "v 0 0 0\nv 1 0 0\nf 1 2 7\n");
  test::ExpectErrorContaining([&] { LoadMeshScene(dir / "bad.obj"); },
                              {"bad.obj:3", "out of range"});
  test::WriteText(dir / "bad2.obj", "v 0 zero 0\n");
  test::ExpectErrorContaining([&] { LoadMeshScene(dir / "bad2.obj"); }, {"bad2.obj:1"});
  test::ExpectErrorContaining([&] { LoadMeshScene(dir / "m.stl"); }, {"m.stl"});
}

TEST(MeshLoader, UserMeshRendersAlongAPlannedTrajectory) {
  TempDir dir;
  ThreadPool pool(2);
  // Write a preset as a PLY mesh and render it as a user mesh.
  const Scene scene = BuildPreset("office0", 1);
  TriangleMesh m;
  m.vertices = scene.vertices;
  m.faces = scene.triangles;
  m.colors.assign(scene.vertices.size(), {180, 120, 60});
  io::WriteTriangleMesh(dir / "room.ply", m);
  SynthOptions o = Small();
  o.mesh = dir / "room.ply";
  o.frames = 3;
  const SynthReport r = Synthesize(o, dir / "s", pool);
  EXPECT_EQ(r.frames, 3);
  const io::Sequence seq = io::OpenSequence(dir / "s");
  const io::Frame f = seq.Load(0);
  size_t valid = 0;
  for (float z : f.depth_gt.pixels()) valid += z > 0;
  EXPECT_EQ(valid, f.depth_gt.size());  // inside a closed room every pixel has depth
}

}  // namespace
}  // namespace nsl::synth

namespace nsl::synth {
namespace {

TEST(Synthesizer, ConvertsATumSequenceSkippingFramesWithoutGroundTruth) {
  TempDir dir;
  ThreadPool pool(2);
  const std::string tum = dir / "rgbd_dataset_freiburg1_fake";
  fs::create_directories(tum + "/rgb");
  fs::create_directories(tum + "/depth");
  std::ofstream rgb(tum + "/rgb.txt"), depth(tum + "/depth.txt"), gt(tum + "/groundtruth.txt");
  for (int i = 0; i < 4; ++i) {
    const double t = 100.0 + i / 30.0;
    io::WriteRgb8(tum + Str("/rgb/", i, ".png"), ImageRgb8(640, 480, Rgb8{120, 100, 90}));
    io::WriteGray16(tum + Str("/depth/", i, ".png"), ImageU16(640, 480, 10000));  // 2 m wall
    rgb << std::setprecision(12) << t << " rgb/" << i << ".png\n";
    depth << std::setprecision(12) << t + 0.002 << " depth/" << i << ".png\n";
  }
  // Ground truth starts after the first frame (as in real TUM sequences).
  for (int k = 2; k < 20; ++k)
    gt << std::setprecision(12) << 100.0 + k * 0.01 << " 0 0 0 0 0 0 1\n";
  rgb.close();
  depth.close();
  gt.close();
  SynthOptions o;
  o.from_tum = tum;
  const SynthReport r = Synthesize(o, dir / "sl", pool);
  EXPECT_EQ(r.skipped_frames, 1);
  EXPECT_EQ(r.frames, 3);
  const io::Sequence seq = io::OpenSequence(dir / "sl");
  ASSERT_EQ(seq.size(), 3);
  EXPECT_DOUBLE_EQ(seq.rig.rgb.fx, 517.3);
  const io::Frame f = seq.Load(0);
  EXPECT_NEAR(f.depth_gt(320, 240), 2.0f, 1e-3);
  // The projector lights the wall: the IR image has dots (bright pixels) on it.
  int bright = 0;
  for (auto v : f.ir_left.pixels()) bright += v > 150;
  EXPECT_GT(bright, 1000);
}

// A TUM sequence's frames come at irregular times (here with a dropped frame); the converted
// sequence keeps them, so its groundtruth.txt rows sit at the source's times and agree with the
// source's groundtruth.txt there (what evo or TUM's evaluate_ate.py pair up).
TEST(Synthesizer, ConvertedTumSequenceKeepsTheSourceTimestamps) {
  TempDir dir;
  ThreadPool pool(2);
  const std::string tum = dir / "rgbd_dataset_freiburg1_stamps";
  fs::create_directories(tum + "/rgb");
  fs::create_directories(tum + "/depth");
  const double t0 = 1305031102.175304;
  const double offsets[5] = {0.0, 0.033112, 0.068911, 0.134208, 0.167101};
  std::ofstream rgb(tum + "/rgb.txt"), depth(tum + "/depth.txt"), gt(tum + "/groundtruth.txt");
  for (int i = 0; i < 5; ++i) {
    io::WriteRgb8(tum + Str("/rgb/", i, ".png"), ImageRgb8(640, 480, Rgb8{120, 100, 90}));
    io::WriteGray16(tum + Str("/depth/", i, ".png"), ImageU16(640, 480, 10000));
    rgb << std::setprecision(16) << t0 + offsets[i] << " rgb/" << i << ".png\n";
    depth << std::setprecision(16) << t0 + offsets[i] + 0.003 << " depth/" << i << ".png\n";
  }
  // Ground truth every 10 ms from after the first frame, moving 0.5 m/s along x.
  for (int k = 2; k < 20; ++k)
    gt << std::setprecision(16) << t0 + k * 0.01 << " " << 0.5 * k * 0.01 << " 0 0 0 0 0 1\n";
  rgb.close();
  depth.close();
  gt.close();
  SynthOptions o;
  o.from_tum = tum;
  const SynthReport r = Synthesize(o, dir / "sl", pool);
  ASSERT_EQ(r.frames, 4);
  EXPECT_EQ(r.skipped_frames, 1);
  EXPECT_TRUE(fs::exists(dir / "sl/timestamps.txt"));
  const io::Sequence src = io::OpenSequence(tum);
  const io::Sequence seq = io::OpenSequence(dir / "sl");
  ASSERT_EQ(seq.size(), 4);
  const Trajectory rows = io::ReadTumTrajectory(dir / "sl/groundtruth.txt");
  ASSERT_EQ(rows.size(), 4u);
  for (int k = 0; k < 4; ++k) {
    const double t = t0 + offsets[k + 1];  // frame 0 had no pose
    EXPECT_NEAR(seq.frames[k].timestamp, src.frames[k + 1].timestamp, 1e-9) << k;
    EXPECT_NEAR(seq.frames[k].timestamp, t, 1e-6) << k;
    EXPECT_NEAR(rows[k].timestamp, t, 1e-6) << k;
    // The source ground truth at that time: x = 0.5 m/s * (t - t0).
    EXPECT_NEAR(rows[k].world_from_cam.Translation().x(), 0.5 * offsets[k + 1], 1e-6) << k;
    const auto pose = seq.GroundTruthPose(k);
    const auto want = src.GroundTruthPose(k + 1);
    ASSERT_TRUE(pose && want) << k;
    EXPECT_LT((pose->Matrix() - want->Matrix()).norm(), 1e-6) << k;
  }
}

}  // namespace
}  // namespace nsl::synth
