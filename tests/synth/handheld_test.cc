// The hand-held realism tier (synth --realism handheld): each effect on its own.

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "nslslam/io/sequence.h"
#include "nslslam/synth/pattern.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::synth {
namespace {

namespace fs = std::filesystem;
using test::TempDir;

constexpr double kDeg = M_PI / 180.0;

SynthOptions SmallHandheld() {
  SynthOptions o;
  o.preset = "office1";
  o.frames = 4;
  o.width = 106;
  o.height = 60;
  o.seed = 3;
  o.realism = Realism::kHandheld;
  return o;
}

// Handheld options with every per-frame random effect off (no noise, constant gain), so that
// one effect at a time can be compared exactly.
SynthOptions Quiet() {
  SynthOptions o = SmallHandheld();
  o.sl.shot_noise = 0;
  o.handheld.read_noise = 0;
  o.handheld.gain = 1;
  o.handheld.gain_drift = 0;
  o.handheld.gain_step = 0;
  o.sl.beta = 2.0;  // fixed, so that runs with other settings compose alike
  return o;
}

std::string Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

double MeanAbsDiff(const ImageU8& a, const ImageU8& b) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += std::abs(a.data()[i] - b.data()[i]);
  return sum / static_cast<double>(a.size());
}

double Mean(const ImageU8& a) {
  double sum = 0;
  for (size_t i = 0; i < a.size(); ++i) sum += a.data()[i];
  return sum / static_cast<double>(a.size());
}

TEST(Handheld, RealismNamesAndBadOptionsAreNamed) {
  EXPECT_EQ(ParseNameOrFail<Realism>("handheld", "synth --realism"), Realism::kHandheld);
  EXPECT_EQ(ParseNameOrFail<Realism>("easy", "synth --realism"), Realism::kEasy);
  test::ExpectErrorContaining([] { ParseNameOrFail<Realism>("shaky", "synth --realism"); },
                              {"synth --realism", "easy | handheld", "shaky"});
  EXPECT_NO_THROW(HandheldOptions().Validate());
  EXPECT_NO_THROW(SmallHandheld().Validate());
  auto expect_bad = [](const std::string& field, auto set) {
    SynthOptions o = SmallHandheld();
    set(o.handheld);
    test::ExpectErrorContaining([&] { o.Validate(); }, {"handheld." + field});
  };
  expect_bad("subframes", [](HandheldOptions& h) { h.subframes = 0; });
  expect_bad("subframes", [](HandheldOptions& h) { h.subframes = 50; });
  expect_bad("subframes", [](HandheldOptions& h) { h.subframes = 4; });
  expect_bad("exposure_ms", [](HandheldOptions& h) { h.exposure_ms = -1; });
  expect_bad("max_angular_speed_deg", [](HandheldOptions& h) { h.max_angular_speed_deg = 5; });
  expect_bad("nominal_speed", [](HandheldOptions& h) { h.nominal_speed = 2 * h.max_speed; });
  expect_bad("fast_turn_peak_deg_s", [](HandheldOptions& h) { h.fast_turn_peak_deg_s = 200; });
  expect_bad("dot_spacing_px", [](HandheldOptions& h) { h.dot_spacing_px = 1; });
  expect_bad("calibration_error", [](HandheldOptions& h) { h.calibration_error = 0.5; });
  expect_bad("rgb_time_offset_ms", [](HandheldOptions& h) { h.rgb_time_offset_ms = NAN; });
  expect_bad("gain", [](HandheldOptions& h) { h.gain = 0; });
  expect_bad("dark_fraction", [](HandheldOptions& h) { h.dark_fraction = 1.5; });
  SynthOptions conv = SmallHandheld();
  conv.from_tum = "/nonexistent";
  test::ExpectErrorContaining([&] { conv.Validate(); }, {"realism handheld", "rendered scene"});
}

TEST(Handheld, SameSeedSameBytes) {
  TempDir dir;
  ThreadPool pool(2);
  Synthesize(SmallHandheld(), dir / "a", pool);
  Synthesize(SmallHandheld(), dir / "b", pool);
  for (const char* f : {"sequence.yaml", "groundtruth.txt", "pattern.png", "ir_left/000003.png",
                        "rgb/000002.png", "depth_gt/000001.png"}) {
    EXPECT_EQ(Bytes(dir / (std::string("a/") + f)), Bytes(dir / (std::string("b/") + f))) << f;
  }
  SynthOptions other = SmallHandheld();
  other.seed = 4;
  Synthesize(other, dir / "c", pool);
  EXPECT_NE(Bytes(dir / "a/ir_left/000000.png"), Bytes(dir / "c/ir_left/000000.png"));
}

// Largest frame-to-frame rotation and translation rates (deg/s, m/s).
std::pair<double, double> PeakRates(const GeneratedTrajectory& t, double fps) {
  double w = 0, v = 0;
  for (size_t i = 1; i < t.poses.size(); ++i) {
    const SE3 rel = t.poses[i - 1].world_from_cam.Inverse() * t.poses[i].world_from_cam;
    w = std::max(w, rel.AngleRad() * fps / kDeg);
    v = std::max(v, rel.TranslationNorm() * fps);
  }
  return {w, v};
}

TEST(Handheld, TrajectoryTurnsFasterWithinItsLimitsAndStaysFree) {
  const Scene scene = BuildPreset("room0", 0);
  const RayCaster caster(scene);
  TrajectoryOptions easy;
  easy.frames = 300;
  easy.seed = 5;
  const HandheldOptions h;
  const TrajectoryOptions hand = HandheldTrajectory(h, easy);
  const GeneratedTrajectory te = GenerateTrajectory(caster, easy);
  const GeneratedTrajectory th = GenerateTrajectory(caster, hand);
  const auto [we, ve] = PeakRates(te, easy.fps);
  const auto [wh, vh] = PeakRates(th, hand.fps);
  EXPECT_GT(th.fast_turns, 0);
  EXPECT_EQ(te.fast_turns, 0);
  EXPECT_LE(we, easy.max_angular_speed_deg);
  // A fast turn peaks at fast_turn_peak_deg_s on top of the path.
  EXPECT_GT(wh, 0.9 * h.fast_turn_peak_deg_s);
  EXPECT_GT(wh, 1.8 * we);
  EXPECT_LE(wh, h.max_angular_speed_deg);
  EXPECT_LE(vh, h.max_speed);
  EXPECT_GT(vh, ve);
  for (const StampedPose& p : th.poses)
    ASSERT_TRUE(IsFree(caster, p.world_from_cam.Translation(), 0.5 * hand.clearance));
  // The continuous path is what the frames sample.
  for (int f : {0, 57, 299}) {
    const SE3 a = th.pose_at(f / hand.fps), b = th.poses[f].world_from_cam;
    EXPECT_LT((a.Translation() - b.Translation()).norm(), 1e-12);
    EXPECT_LT((a.Inverse() * b).AngleRad(), 1e-9);
  }
}

// Dots per area: local maxima (strict in their 3x3 neighbourhood) above a threshold.
double MeasuredSpacing(const ImageU8& p) {
  int dots = 0;
  for (int y = 1; y + 1 < p.height(); ++y)
    for (int x = 1; x + 1 < p.width(); ++x) {
      const int v = p(x, y);
      if (v < 60) continue;
      bool peak = true;
      for (int dy = -1; dy <= 1 && peak; ++dy)
        for (int dx = -1; dx <= 1 && peak; ++dx) {
          if (dx == 0 && dy == 0) continue;
          const int w = p(x + dx, y + dy);
          // Ties broken towards the top-left, so that a flat-topped dot counts once.
          peak = (dy < 0 || (dy == 0 && dx < 0)) ? v > w : v >= w;
        }
      dots += peak;
    }
  return std::sqrt((p.width() - 2.0) * (p.height() - 2.0) / std::max(dots, 1));
}

TEST(Handheld, PatternHasTheRealD435Spacing) {
  const HandheldOptions h;
  const ImageU8 real = GenerateDotPatternWithSpacing(848, 480, 7, h.dot_spacing_px, h.dot_sigma_px);
  const double s = MeasuredSpacing(real);
  EXPECT_GT(s, 8.7);
  EXPECT_LT(s, 9.8);
  // The easy tier's pattern is about twice as dense.
  const double easy = MeasuredSpacing(MakePattern("d435", 848, 480, 7));
  EXPECT_LT(easy, 6.0);
  RecordProperty("handheld_spacing_px", std::to_string(s));
  RecordProperty("easy_spacing_px", std::to_string(easy));
  // And the synthesiser's pattern.png at 848 wide is the handheld one.
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions o = SmallHandheld();
  o.frames = 1;
  o.width = 848;
  o.height = 120;
  Synthesize(o, dir / "s", pool);
  const io::Sequence seq = io::OpenSequence(dir / "s");
  const double written = MeasuredSpacing(seq.pattern);
  EXPECT_GT(written, 8.5);
  EXPECT_LT(written, 10.0);
}

TEST(Handheld, MotionBlurChangesTheImageWithinTheExposure) {
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions sharp = Quiet();
  sharp.handheld.subframes = 1;
  SynthOptions blurred = Quiet();
  blurred.handheld.subframes = 3;
  blurred.handheld.exposure_ms = 15;
  SynthOptions instant = blurred;  // three sub-frames at one instant: no blur at all
  instant.handheld.exposure_ms = 0;
  Synthesize(sharp, dir / "sharp", pool);
  Synthesize(blurred, dir / "blur", pool);
  Synthesize(instant, dir / "instant", pool);
  const io::Sequence s = io::OpenSequence(dir / "sharp");
  const io::Sequence b = io::OpenSequence(dir / "blur");
  const io::Sequence i = io::OpenSequence(dir / "instant");
  for (int f : {1, 2}) {
    const io::Frame fs = s.Load(f), fb = b.Load(f), fi = i.Load(f);
    EXPECT_EQ(fs.ir_left, fi.ir_left) << f;
    const double blur = MeanAbsDiff(fs.ir_left, fb.ir_left);
    EXPECT_GT(blur, 0.05) << f;
    // 15 ms of motion changes the image less than a frame's 33 ms does.
    EXPECT_LT(blur, MeanAbsDiff(fs.ir_left, s.Load(f + 1).ir_left)) << f;
    EXPECT_NE(fs.rgb, fb.rgb) << f;
    // The ground truth stays the mid-exposure instant.
    EXPECT_EQ(fs.depth_gt, fb.depth_gt) << f;
    EXPECT_EQ(s.GroundTruthPose(f)->Matrix(), b.GroundTruthPose(f)->Matrix());
  }
}

TEST(Handheld, WrittenCalibrationIsOffByTheConfiguredError) {
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions o = SmallHandheld();
  o.frames = 1;
  o.handheld.calibration_error = 0.004;
  const SynthReport r = Synthesize(o, dir / "s", pool);
  const io::Sequence seq = io::OpenSequence(dir / "s");
  const Rig& rendered = r.rendered_rig;
  for (const auto& [w, c] :
       {std::pair{seq.rig.ir_left, rendered.ir_left}, std::pair{seq.rig.rgb, rendered.rgb},
        std::pair{seq.rig.right, rendered.right}}) {
    EXPECT_NEAR(std::abs(w.fx / c.fx - 1), 0.004, 1e-9);
    EXPECT_NEAR(std::abs(w.fy / c.fy - 1), 0.004, 1e-9);
    EXPECT_NEAR(w.cx, c.cx, 1e-9);
  }
  EXPECT_NEAR(std::abs(seq.rig.baseline() / rendered.baseline() - 1), 0.004, 1e-9);
  // The easy tier writes what it rendered with.
  SynthOptions e = o;
  e.realism = Realism::kEasy;
  const SynthReport re = Synthesize(e, dir / "e", pool);
  EXPECT_DOUBLE_EQ(re.rig.ir_left.fx, re.rendered_rig.ir_left.fx);
  EXPECT_DOUBLE_EQ(re.rig.baseline(), re.rendered_rig.baseline());
}

TEST(Handheld, ColourIsRenderedAtTheTimeOffset) {
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions at0 = Quiet();
  at0.handheld.subframes = 1;
  at0.handheld.rgb_time_offset_ms = 0;
  SynthOptions late = at0;
  late.handheld.rgb_time_offset_ms = 1000.0 / at0.fps;  // one frame period
  Synthesize(at0, dir / "a", pool);
  Synthesize(late, dir / "b", pool);
  const io::Sequence a = io::OpenSequence(dir / "a");
  const io::Sequence b = io::OpenSequence(dir / "b");
  for (int f : {0, 1, 2}) {
    const io::Frame fa = a.Load(f), fb = b.Load(f), next = a.Load(f + 1);
    // IR and depth are untouched; the colour is the next frame's instant (up to rounding of
    // f / fps + 1 / fps against (f + 1) / fps at a few edge pixels).
    EXPECT_EQ(fa.ir_left, fb.ir_left) << f;
    EXPECT_EQ(fa.depth_gt, fb.depth_gt) << f;
    size_t same = 0;
    for (size_t k = 0; k < fb.rgb.size(); ++k) same += fb.rgb.data()[k] == next.rgb.data()[k];
    EXPECT_GT(same, 0.99 * fb.rgb.size()) << f;
    EXPECT_NE(fb.rgb, fa.rgb) << f;
  }
}

TEST(Handheld, DarkMaterialsReflectLessIr) {
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions bright = Quiet();
  bright.frames = 1;
  bright.handheld.dark_fraction = 0;
  SynthOptions dark = bright;
  dark.handheld.dark_fraction = 1;
  dark.handheld.dark_reflectance = 0.3;
  Synthesize(bright, dir / "a", pool);
  Synthesize(dark, dir / "b", pool);
  const double ma = Mean(io::OpenSequence(dir / "a").Load(0).ir_left);
  const double mb = Mean(io::OpenSequence(dir / "b").Load(0).ir_left);
  EXPECT_NEAR(mb / ma, 0.3, 0.08);
}

// The share of pixels of row y that are equal in two images.
template <typename Im>
double RowAgreement(const Im& a, const Im& b, int y) {
  int same = 0;
  for (int x = 0; x < a.width(); ++x) same += a(x, y) == b(x, y);
  return static_cast<double>(same) / a.width();
}

// With a readout of R, row y is exposed at t + R ((y + 0.5) / H - 0.5). At 60 rows and 30 frames/s
// a readout of 67.8 ms puts the last row one frame period late and the first one frame early,
// so those rows are the neighbouring frames' rows of a global-shutter sequence.
TEST(Handheld, RollingShutterExposesEachRowAtItsOwnTime) {
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions global = Quiet();
  global.frames = 5;
  global.handheld.subframes = 1;
  global.handheld.rgb_time_offset_ms = 0;
  global.handheld.rgb_rolling_shutter_ms = 0;
  global.handheld.ir_rolling_shutter_ms = 0;
  const double readout_ms = 1000.0 / global.fps / (59.5 / 60 - 0.5);
  SynthOptions rgb_rolls = global;
  rgb_rolls.handheld.rgb_rolling_shutter_ms = readout_ms;
  SynthOptions ir_rolls = global;
  ir_rolls.handheld.ir_rolling_shutter_ms = readout_ms;
  Synthesize(global, dir / "g", pool);
  Synthesize(rgb_rolls, dir / "c", pool);
  Synthesize(ir_rolls, dir / "i", pool);
  const io::Sequence g = io::OpenSequence(dir / "g");
  const io::Sequence c = io::OpenSequence(dir / "c");
  const io::Sequence i = io::OpenSequence(dir / "i");
  for (int f : {1, 2, 3}) {
    const io::Frame prev = g.Load(f - 1), now = g.Load(f), next = g.Load(f + 1);
    const io::Frame fc = c.Load(f), fi = i.Load(f);
    // The colour camera rolls: IR and depth are the global shutter's.
    EXPECT_EQ(fc.ir_left, now.ir_left) << f;
    EXPECT_EQ(fc.depth_gt, now.depth_gt) << f;
    EXPECT_GT(RowAgreement(fc.rgb, next.rgb, 59), 0.95) << f;
    EXPECT_GT(RowAgreement(fc.rgb, prev.rgb, 0), 0.95) << f;
    EXPECT_LT(RowAgreement(fc.rgb, now.rgb, 59), 0.9) << f;
    // The IR camera rolls: its image and the ground-truth depth of each row are the row's instant
    // (to rounding of the times), the colour image stays global.
    EXPECT_EQ(fi.rgb, now.rgb) << f;
    int close = 0, w = fi.depth_gt.width();
    for (int x = 0; x < w; ++x)
      close += std::abs(fi.depth_gt(x, 59) - next.depth_gt(x, 59)) <= 1e-4f * next.depth_gt(x, 59);
    EXPECT_GT(close, 0.95 * w) << f;
    // The IR image's ambient term has a Retinex reflectance smoothed over rows of other times.
    auto row_diff = [](const ImageU8& a, const ImageU8& b, int y) {
      double sum = 0;
      for (int x = 0; x < a.width(); ++x) sum += std::abs(a(x, y) - b(x, y));
      return sum / a.width();
    };
    EXPECT_LT(row_diff(fi.ir_left, next.ir_left, 59), 0.2 * row_diff(fi.ir_left, now.ir_left, 59))
        << f;
    EXPECT_LT(RowAgreement(fi.depth_gt, now.depth_gt, 59), 0.5) << f;
    // The pose is still the frame's time (the middle of the readout).
    EXPECT_EQ(i.GroundTruthPose(f)->Matrix(), g.GroundTruthPose(f)->Matrix());
  }
  // sequence.yaml says what the colour camera's readout is, as a calibration would.
  EXPECT_NEAR(c.rig.rgb_readout_ms, readout_ms, 1e-9);
  EXPECT_EQ(g.rig.rgb_readout_ms, 0.0);
}

TEST(Handheld, GlossyMaterialsFlareAtTheirLobeAndFadeElsewhere) {
  TempDir dir;
  ThreadPool pool(2);
  SynthOptions matte = Quiet();
  matte.frames = 1;
  matte.handheld.glossy_fraction = 0;
  SynthOptions glossy = matte;
  glossy.handheld.glossy_fraction = 1;
  glossy.handheld.glossy_specular = 0.5;
  glossy.handheld.glossy_exponent = 20;
  Synthesize(matte, dir / "m", pool);
  Synthesize(glossy, dir / "g", pool);
  const io::Frame m = io::OpenSequence(dir / "m").Load(0);
  const io::Frame g = io::OpenSequence(dir / "g").Load(0);
  EXPECT_EQ(m.depth_gt, g.depth_gt);  // the geometry is the same
  // IR: a matte surface keeps all of the reflection diffuse; a glossy one sends half of it into
  // the lobe, so most pixels get darker and those whose lobe points at the camera flare.
  size_t darker = 0, flare = 0, n = 0;
  for (size_t k = 0; k < m.ir_left.size(); ++k) {
    const int a = m.ir_left.data()[k], b = g.ir_left.data()[k];
    if (a < 20) continue;
    ++n;
    darker += b < 0.85 * a;
    flare += b > 1.5 * a;
  }
  EXPECT_GT(darker, n / 2);
  EXPECT_GT(flare, n / 200);
  // Colour: white highlights of the room's lights on top of a darker diffuse part.
  size_t highlights = 0, dimmer = 0;
  for (size_t k = 0; k < m.rgb.size(); ++k) {
    const Rgb8 a = m.rgb.data()[k], b = g.rgb.data()[k];
    const int sa = a.r + a.g + a.b, sb = b.r + b.g + b.b;
    dimmer += sb < sa;
    highlights += sb > sa + 60;
  }
  EXPECT_GT(dimmer, m.rgb.size() / 2);
  EXPECT_GT(highlights, m.rgb.size() / 500);
}

}  // namespace
}  // namespace nsl::synth
