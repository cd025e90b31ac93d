// Depth decoders: the factory, SGM on synthetic structured-light frames with exact ground truth,
// registration into the RGB camera, and `nslslam depth` end to end.

#include "nslslam/depth/decoder.h"
#include "nslslam/depth_neural/neural_decoder.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>

#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/pattern.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/sl_model.h"
#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::depth {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

TEST(DepthDecoder, FactoryKnowsSgmAndNeuralAndRefusesTheRest) {
  ThreadPool pool(1);
  DepthOptions o;
  EXPECT_EQ(CreateDepthDecoder("sgm", o, pool)->name(), "sgm");
  o.neural.weights = "/nonexistent/weights.pt";
  try {
    CreateDepthDecoder("neural", o, pool);
    ADD_FAILURE() << "neural without weights did not throw";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("depth.neural: /nonexistent/weights.pt: no such weights"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(CreateDepthDecoder("libsgm", o, pool), Error);
}

// Decodes frame `i` of a synthesised sequence and returns the fraction of ground-truth pixels
// within `tol` relative error, checking that invalid pixels are 0.
double FractionWithin(const io::Sequence& seq, int i, double tol, DepthDecoder& dec,
                      double* valid_fraction) {
  const bool stereo = seq.rig.mode == SlMode::kStereo;
  const io::Frame f = seq.Load(i, io::kIrLeft | io::kIrRight | io::kDepthGt);
  DecoderInput in;
  in.rig = &seq.rig;
  in.ir_left = &f.ir_left;
  in.right = stereo ? &f.ir_right : &seq.pattern;
  const DecodeResult r = dec.Decode(in);
  EXPECT_TRUE(r.depth_rgb.SameSize(f.depth_gt));
  size_t gt = 0, good = 0, valid = 0;
  for (size_t p = 0; p < f.depth_gt.size(); ++p) {
    const float z = r.depth_rgb.data()[p], g = f.depth_gt.data()[p];
    EXPECT_TRUE(std::isfinite(z) && z >= 0.0f);
    if (r.disparity.data()[p] == 0.0f) {
      EXPECT_EQ(r.depth.data()[p], 0.0f);
    }
    if (g <= 0) continue;
    ++gt;
    if (z > 0) ++valid;
    if (z > 0 && std::abs(z - g) <= tol * g) ++good;
  }
  *valid_fraction = static_cast<double>(valid) / gt;
  return static_cast<double>(good) / gt;
}

// Every preset's first view at 424x240: how much of each view SGM recovers depends on what it
// shows (projector shadows beside near objects, the left border the pattern does not reach), so
// the bar is on the mean with a floor for each view. Measured when written: within 5 % 0.83-0.92
// (mean 0.89), valid 0.84-0.94 (mean 0.91).
TEST(DepthDecoder, SgmRecoversSyntheticProjectorDepth) {
  TempDir dir;
  ThreadPool pool(2);
  DepthOptions o;
  auto dec = CreateDepthDecoder("sgm", o, pool);
  double sum_within = 0, sum_valid = 0;
  int n = 0;
  for (const std::string& preset : synth::PresetNames()) {
    synth::SynthOptions so;
    so.preset = preset;
    so.frames = 1;
    so.width = 424;
    so.height = 240;
    synth::Synthesize(so, dir / preset, pool);
    const io::Sequence seq = io::OpenSequence(dir / preset);
    double valid = 0;
    const double within = FractionWithin(seq, 0, 0.05, *dec, &valid);
    std::printf("%s: within 5 %% %.3f, valid %.3f\n", preset.c_str(), within, valid);
    EXPECT_GE(within, 0.78) << preset << ", valid " << valid;
    EXPECT_GE(valid, 0.82) << preset;
    sum_within += within;
    sum_valid += valid;
    ++n;
  }
  EXPECT_GE(sum_within / n, 0.86);
  EXPECT_GE(sum_valid / n, 0.88);
}

TEST(DepthDecoder, SgmRecoversSyntheticStereoDepth) {
  TempDir dir;
  ThreadPool pool(2);
  synth::SynthOptions so;
  so.preset = "room1";
  so.frames = 1;
  so.width = 424;
  so.height = 240;
  so.mode = SlMode::kStereo;
  synth::Synthesize(so, dir / "seq", pool);
  const io::Sequence seq = io::OpenSequence(dir / "seq");
  DepthOptions o;
  auto dec = CreateDepthDecoder("sgm", o, pool);
  double valid = 0;
  EXPECT_GE(FractionWithin(seq, 0, 0.05, *dec, &valid), 0.8) << "valid " << valid;
}

TEST(DepthDecoder, RejectsBadInputNamingIt) {
  ThreadPool pool(1);
  auto dec = CreateDepthDecoder("sgm", DepthOptions{}, pool);
  Rig rig;
  rig.mode = SlMode::kProjector;
  rig.ir_left = PinholeCamera(100, 100, 63.5, 31.5, 128, 64);
  rig.right = rig.ir_left;
  rig.rgb = rig.ir_left;
  rig.left_from_right = SE3(Mat3::Identity(), Vec3(0.08, 0, 0));
  ImageU8 left(128, 64, 10), pattern(128, 64, 20), small(64, 64, 0);
  DecoderInput in{&rig, &left, nullptr};
  EXPECT_THROW(dec->Decode(in), Error);  // no pattern
  in.right = &small;
  EXPECT_THROW(dec->Decode(in), Error);  // sizes differ
  in.right = &pattern;
  EXPECT_NO_THROW(dec->Decode(in));
  Rig none = rig;
  none.mode = SlMode::kNone;
  in.rig = &none;
  EXPECT_THROW(dec->Decode(in), Error);
  Rig rotated = rig;
  rotated.left_from_right = SE3(so3::Exp(Vec3(0, 0.1, 0)), Vec3(0.08, 0, 0));
  in.rig = &rotated;
  try {
    dec->Decode(in);
    ADD_FAILURE();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("rectified"), std::string::npos);
  }
}

// A rig whose right camera's principal point sits 20 px right of IR-left's (Middlebury's doffs):
// z = fx * B / (d + 20).
TEST(DepthDecoder, PrincipalPointOffsetEntersDepth) {
  Rig rig;
  rig.mode = SlMode::kStereo;
  rig.ir_left = PinholeCamera(250, 250, 159.5, 79.5, 320, 160);
  rig.right = rig.ir_left;
  rig.right.cx += 20;
  rig.rgb = rig.ir_left;
  rig.left_from_right = SE3::Trans(0.08, 0, 0);
  const StereoGeometry g = RectifiedGeometry(rig);
  EXPECT_DOUBLE_EQ(g.fx_b, 20.0);
  EXPECT_DOUBLE_EQ(g.cx_offset, 20.0);
  ImageF32 disparity(6, 1, 0.0f);
  const float d[6] = {10.0f, 22.55f, 0.0f, -5.0f, -20.0f, -30.0f};
  std::copy(d, d + 6, disparity.data());
  DepthImage z;
  DisparityToDepth(disparity, g, &z);
  EXPECT_NEAR(z(0, 0), 20.0 / 30.0, 1e-6);
  EXPECT_NEAR(z(1, 0), 20.0 / 42.55, 1e-6);
  EXPECT_EQ(z(2, 0), 0.0f);                 // 0 stays the invalid marker
  EXPECT_NEAR(z(3, 0), 20.0 / 15.0, 1e-6);  // d + offset > 0: valid
  EXPECT_EQ(z(4, 0), 0.0f);                 // d + offset = 0: at infinity
  EXPECT_EQ(z(5, 0), 0.0f);                 // behind the cameras
  for (int i = 0; i < 6; ++i) {
    if (z(i, 0) > 0) {
      EXPECT_NEAR(g.Disparity(z(i, 0)), d[i], 1e-4);
    }
    EXPECT_NEAR(g.Depth(d[i]), z(i, 0), 1e-6);
  }
  // Without the offset the same disparity means another depth: what the old z = fx * B / d gave.
  DisparityToDepth(disparity, StereoGeometry{20.0, 0.0}, &z);
  EXPECT_NEAR(z(0, 0), 2.0, 1e-6);
  EXPECT_EQ(z(3, 0), 0.0f);
}

// A fronto-parallel plane at depth z, rendered through each camera's own intrinsics by the
// synthesiser's projector model (so the disparity formula under test plays no part), for a rig
// whose right camera (IR-right, or the projector) has cx_right = cx_left + cx_offset.
struct PlaneFrame {
  Rig rig;
  ImageU8 left, right;
};

PlaneFrame MakePlaneFrame(SlMode mode, double cx_offset, double z) {
  const int w = 320, h = 160;
  PlaneFrame p;
  p.rig.mode = mode;
  p.rig.ir_left = PinholeCamera(250, 250, 159.5, 79.5, w, h);
  p.rig.right = p.rig.ir_left;
  p.rig.right.cx += cx_offset;
  p.rig.rgb = p.rig.ir_left;
  p.rig.left_from_right = SE3::Trans(0.08, 0, 0);
  const ImageU8 dots8 = synth::GenerateDotPattern(w, h, 3);
  const ImageF32 dots = synth::ToFloat(dots8);
  const DepthImage plane(w, h, static_cast<float>(z));
  auto view = [&](const PinholeCamera& cam, const SE3& proj_from_cam, const PinholeCamera& proj) {
    const synth::ProjectorSample s =
        synth::SampleProjector(plane, cam, proj_from_cam, proj, dots, {});
    ImageU8 out(w, h);
    for (size_t i = 0; i < out.size(); ++i)
      out.data()[i] = static_cast<uint8_t>(std::lround(30.0f + 200.0f * s.pattern.data()[i]));
    return out;
  };
  if (mode == SlMode::kProjector) {
    p.left = view(p.rig.ir_left, p.rig.left_from_right.Inverse(), p.rig.right);
    p.right = dots8;
  } else {
    // The projector half-way between the IR cameras, a little wider than they are.
    const PinholeCamera projector(200, 200, 159.5, 79.5, w, h);
    const SE3 proj_from_left = SE3::Trans(0.04, 0, 0).Inverse();
    p.left = view(p.rig.ir_left, proj_from_left, projector);
    p.right = view(p.rig.right, proj_from_left * p.rig.left_from_right, projector);
  }
  return p;
}

// Fraction of the pixels right of `x0` (the left border has no match) whose decoded depth is
// within `tol` (relative) of the plane's.
double PlaneWithin(SlMode mode, double cx_offset, double z, double tol) {
  const PlaneFrame p = MakePlaneFrame(mode, cx_offset, z);
  ThreadPool pool(2);
  auto dec = CreateDepthDecoder("sgm", DepthOptions{}, pool);
  const DecodeResult r = dec->Decode(DecoderInput{&p.rig, &p.left, &p.right});
  const int x0 = 70;  // beyond the largest disparity here (62.6 px) and the census window
  size_t n = 0, good = 0;
  for (int y = 4; y < r.depth_rgb.height() - 4; ++y)
    for (int x = x0; x < r.depth_rgb.width() - 5; ++x) {
      ++n;
      good += std::abs(r.depth_rgb(x, y) - z) <= tol * z;
    }
  return static_cast<double>(good) / n;
}

class PlaneOffset : public ::testing::TestWithParam<SlMode> {};

// The plane at 0.47 m (fx * B / z = 42.55 px): the decoded depth is as good with the right
// principal point 20 px to either side as with equal ones (the old z = fx * B / d put the +20
// plane at 0.89 m). Measured when written: within 0.5 % 0.999 (projector) and 0.987-0.988
// (stereo), the same with and without the offset.
TEST_P(PlaneOffset, DecodedPlaneKeepsItsDepth) {
  const SlMode mode = GetParam();
  const double z = 0.47, tol = 0.005;
  const double equal = PlaneWithin(mode, 0.0, z, tol);
  EXPECT_GE(equal, 0.95);
  for (const double offset : {20.0, -20.0}) {
    const double within = PlaneWithin(mode, offset, z, tol);
    std::printf("%s, cx_right - cx_left = %+.0f: within 0.5 %% %.3f (equal cx %.3f)\n",
                ToName(mode), offset, within, equal);
    EXPECT_GE(within, 0.95) << "cx_right - cx_left = " << offset;
  }
}

INSTANTIATE_TEST_SUITE_P(Modes, PlaneOffset, ::testing::Values(SlMode::kProjector, SlMode::kStereo),
                         [](const auto& p) { return std::string(ToName(p.param)); });

// fx * B = 20 and cx_right - cx_left = 150: 0.2..10 m would need disparities -148..-50 px, none of
// which the matcher searches.
TEST(DepthDecoder, RefusesADepthRangeTheOffsetPutsOutOfReach) {
  const PlaneFrame p = MakePlaneFrame(SlMode::kStereo, 150.0, 0.47);
  ThreadPool pool(1);
  auto dec = CreateDepthDecoder("sgm", DepthOptions{}, pool);
  test::ExpectErrorContaining(
      [&] {
        dec->Decode(DecoderInput{&p.rig, &p.left, &p.right});
      },
      {"cx_right - cx_left = 150", "min_depth", "0.2..10 m"});
}

TEST(DepthDecoder, RegistrationIntoAnotherRgbCamera) {
  Rig rig;
  rig.mode = SlMode::kProjector;
  rig.ir_left = PinholeCamera(100, 100, 31.5, 23.5, 64, 48);
  rig.rgb = PinholeCamera(50, 50, 15.5, 11.5, 32, 24);
  DepthImage ir(64, 48, 2.0f);
  ir(0, 0) = 0.0f;
  DepthImage out;
  // Same pose, half resolution: every RGB pixel is hit, depth unchanged.
  RegisterDepthToRgb(ir, rig, &out);
  ASSERT_TRUE(out.SameSize(32, 24));
  for (float z : out.pixels()) EXPECT_FLOAT_EQ(z, 2.0f);
  // Identity and equal cameras: the same image.
  rig.rgb = rig.ir_left;
  RegisterDepthToRgb(ir, rig, &out);
  EXPECT_TRUE(out == ir);
  // A translation along z: depth shifts, no pixel invents depth where the IR had none.
  rig.rgb_from_ir_left = SE3(Mat3::Identity(), Vec3(0, 0, 0.5));
  DepthImage half(64, 48, 0.0f);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 32; ++x) half(x, y) = 2.0f;
  RegisterDepthToRgb(half, rig, &out);
  size_t filled = 0;
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x)
      if (out(x, y) > 0) {
        ++filled;
        EXPECT_FLOAT_EQ(out(x, y), 2.5f);
        EXPECT_LT(x, 40);
      }
  EXPECT_GT(filled, 0u);
}

int RunNsl(const std::string& args, std::string* out = nullptr) {
  const std::string cmd = std::string(NSL_BINARY) + " " + args;
  FILE* p = popen(cmd.c_str(), "r");
  if (p == nullptr) return -1;
  char buf[4096];
  std::string text;
  while (size_t n = fread(buf, 1, sizeof(buf), p)) text.append(buf, n);
  const int status = pclose(p);
  if (out != nullptr) *out = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(DepthCli, DecodesATinySequenceEndToEnd) {
  if (!fs::exists(NSL_BINARY)) GTEST_SKIP() << "nslslam is not built";
  TempDir dir;
  ASSERT_EQ(RunNsl("synth --preset room0 --frames 3 --size 212x120 --out " + (dir / "seq") +
                   " --log-level off"),
            0);
  std::string json;
  ASSERT_EQ(RunNsl("--threads 2 --log-level off depth --sequence " + (dir / "seq") +
                       " --decoder sgm --out " + (dir / "depth") + " --frames 2",
                   &json),
            0);
  EXPECT_NE(json.find("\"frames\": 2"), std::string::npos) << json;
  EXPECT_NE(json.find("valid_fraction"), std::string::npos);
  EXPECT_NE(json.find("ms_per_frame"), std::string::npos);
  EXPECT_TRUE(fs::exists(dir / "depth/000000.png"));
  EXPECT_TRUE(fs::exists(dir / "depth/000001.png"));
  EXPECT_FALSE(fs::exists(dir / "depth/000002.png"));
  const io::Sequence seq = io::OpenSequence(dir / "seq");
  const DepthImage d = io::ReadDepthPng(dir / "depth/000000.png", seq.rig.depth_scale);
  EXPECT_TRUE(d.SameSize(212, 120));
  ASSERT_EQ(RunNsl("--log-level off eval depth --sequence " + (dir / "seq") + " --depth " +
                       (dir / "depth"),
                   &json),
            0);
  EXPECT_NE(json.find("rmse"), std::string::npos);
  // Bad input: one line naming the problem, exit 1.
  EXPECT_EQ(RunNsl("depth --sequence " + (dir / "seq") + " --decoder neural --out " + (dir / "x") +
                       " --set depth.neural.weights=" + (dir / "none.pt") + " 2>&1",
                   &json),
            1);
  EXPECT_NE(json.find("depth.neural: " + (dir / "none.pt") + ": no such weights file"),
            std::string::npos)
      << json;
  EXPECT_EQ(
      RunNsl("depth --sequence " + (dir / "seq") + " --decoder foo --out " + (dir / "x") + " 2>&1",
             &json),
      1);
  EXPECT_NE(json.find("foo"), std::string::npos) << json;
  fs::remove(dir / "seq/pattern.png");
  EXPECT_EQ(RunNsl("depth --sequence " + (dir / "seq") + " --out " + (dir / "x") + " 2>&1", &json),
            1);
  EXPECT_NE(json.find("pattern"), std::string::npos) << json;
  EXPECT_EQ(RunNsl("--set depth.sgm.p2=250 depth --sequence " + (dir / "seq") + " --out " +
                       (dir / "x") + " 2>&1",
                   &json),
            1);
  EXPECT_NE(json.find("depth.sgm.p2"), std::string::npos) << json;
}

}  // namespace
}  // namespace nsl::depth
