#include "nslslam/pipeline/pipeline.h"
#include "nslslam/gsmap/convert.h"
#include "nslslam/pipeline/decoder_source.h"
#include "nslslam/pipeline/optimized_gaussian_map.h"
#include "nslslam/pipeline/run_report.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <thread>

#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::pipeline {
namespace {

class PipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    synth::SynthOptions o;
    o.preset = "office1";
    o.frames = 16;
    o.width = 212;
    o.height = 120;
    ThreadPool pool(2);
    synth::Synthesize(o, *dir_ / "seq", pool);
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static test::TempDir* dir_;
};
test::TempDir* PipelineTest::dir_ = nullptr;

// A depth source that blanks some frames (a decoder that failed, a covered lens).
class BlankingSource : public DepthSource {
 public:
  explicit BlankingSource(std::vector<int> blank) : blank_(std::move(blank)) {}
  std::string name() const override { return "blanking"; }
  unsigned parts() const override { return io::kDepthGt; }
  DepthImage Depth(const io::Frame& f) override {
    for (int b : blank_)
      if (b == f.index) return DepthImage(f.depth_gt.width(), f.depth_gt.height(), 0.0f);
    return f.depth_gt;
  }

 private:
  std::vector<int> blank_;
};

// The blackout tests' sequence: a preset synthesised into dir/seq and opened.
io::Sequence SynthesizeAndOpen(const test::TempDir& dir, const std::string& preset, int frames,
                               int width, int height, synth::Realism realism, ThreadPool& pool) {
  synth::SynthOptions o;
  o.preset = preset;
  o.frames = frames;
  o.width = width;
  o.height = height;
  o.realism = realism;
  synth::Synthesize(o, dir / "seq", pool);
  return io::OpenSequence(dir / "seq");
}

// The backend solves inside the frame loop, so that every run of a test solves the same problems.
PipelineConfig BlackoutConfig() {
  PipelineConfig cfg;
  cfg.backend.threaded = false;
  return cfg;
}

std::vector<int> FrameRange(int first, int end) {
  std::vector<int> frames;
  for (int i = first; i < end; ++i) frames.push_back(i);
  return frames;
}

TEST_F(PipelineTest, RegistryHasBuiltinsAndExplainsMissingDecoders) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(1);
  DepthSourceRegistry reg = DepthSourceRegistry::WithBuiltins();
  EXPECT_EQ(reg.Names(), (std::vector<std::string>{"gt", "sensor"}));
  EXPECT_EQ(reg.Create("gt", seq, pool)->name(), "gt");
  test::ExpectErrorContaining([&] { reg.Create("sgm", seq, pool); },
                              {"'sgm'", "not built in this build", "nslslam::depth"});
  test::ExpectErrorContaining([&] { reg.Create("sensor", seq, pool); }, {"sensor_depth"});
  // The application registers the decoders: then "sgm" decodes the IR images.
  RegisterDecoderSources(&reg, depth::DepthOptions{});
  const io::Frame f = seq.Load(0, reg.Create("sgm", seq, pool)->parts() | io::kDepthGt);
  const DepthImage d = reg.Create("sgm", seq, pool)->Depth(f);
  size_t valid = 0, close = 0;
  for (size_t k = 0; k < d.size(); ++k) {
    if (d.data()[k] <= 0 || f.depth_gt.data()[k] <= 0) continue;
    ++valid;
    close += std::abs(d.data()[k] - f.depth_gt.data()[k]) <
             0.1f * f.depth_gt.data()[k];  // 212x120: ~6 px disparities
  }
  EXPECT_GT(valid, d.size() / 2);
  EXPECT_GT(close, valid * 8 / 10);
  test::ExpectErrorContaining([&] { reg.Create("magic", seq, pool); }, {"unknown", "magic"});
  reg.Register("blanking", "test", [](const io::Sequence&, ThreadPool&) {
    return std::make_unique<BlankingSource>(std::vector<int>{});
  });
  EXPECT_TRUE(reg.Has("blanking"));
}

TEST_F(PipelineTest, LostFramesAreReportedAndThePipelineContinues) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  BlankingSource src({6, 7});
  PipelineConfig cfg;
  int callbacks = 0;
  PipelineCallbacks cb;
  cb.on_frame = [&](const tracking::TrackingResult&) { ++callbacks; };
  const PipelineResult r = RunPipeline(seq, src, cfg, pool, cb);
  EXPECT_EQ(callbacks, seq.size());
  ASSERT_EQ(r.trajectory.size(), static_cast<size_t>(seq.size()));
  EXPECT_EQ(r.lost_frames, 2);
  EXPECT_EQ(r.frames[6].status, tracking::TrackingStatus::kLost);
  EXPECT_EQ(r.frames[7].status, tracking::TrackingStatus::kLost);
  EXPECT_EQ(r.frames[8].status, tracking::TrackingStatus::kOk) << r.frames[8].lost_detail;
  EXPECT_TRUE(r.frames[8].relocalized);
  const RunMetrics m =
      EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  EXPECT_EQ(m.lost_frame_indices, (std::vector<int>{6, 7}));
  EXPECT_EQ(m.status_counts.at("lost"), 2);
  EXPECT_TRUE(m.has_groundtruth);
  EXPECT_LT(m.ate_first_frame.rmse, 0.02);
  EXPECT_FALSE(m.has_rpe) << "the sequence is shorter than two 1 s pairs";
  eval::RpeOptions rpe;
  rpe.delta = 2;
  rpe.delta_unit = eval::DeltaUnit::kFrames;
  const RunMetrics with_rpe =
      EvaluateRun(seq, r, eval::AteOptions(), rpe, eval::ReconOptions(), pool);
  ASSERT_TRUE(with_rpe.has_rpe);
  EXPECT_GT(with_rpe.rpe.pairs, 5);
  EXPECT_LT(with_rpe.rpe.trans_rmse, 0.02);
  EXPECT_TRUE(m.has_scene);
  EXPECT_GT(m.recon.precision, 0.9);
  const io::GaussianCloud g = gsmap::ToGaussianCloud(r.gaussians);
  EXPECT_EQ(g.size(), r.gaussians.size());
  EXPECT_GT(g.size(), 100u);
}

// A blackout of 12 frames (a covered lens, a decoder that failed), four times longer than the
// motion model may bridge on its own: the frames are LOST, the first frame after it is
// re-localised against the keyframes, the lost poses are interpolated across the gap, and the
// run's ATE stays within twice the uninterrupted run's (the reliability bar).
TEST(PipelineBlackout, ABlackoutIsRelocalisedAndBridgedWithinTwiceTheUninterruptedAte) {
  test::TempDir dir;
  ThreadPool pool(2);
  const io::Sequence seq =
      SynthesizeAndOpen(dir, "office1", 48, 212, 120, synth::Realism::kEasy, pool);
  const PipelineConfig cfg = BlackoutConfig();
  const std::vector<int> blackout = FrameRange(16, 28);
  BlankingSource none({}), dark(blackout);
  const PipelineResult base = RunPipeline(seq, none, cfg, pool);
  const PipelineResult r = RunPipeline(seq, dark, cfg, pool);
  ASSERT_EQ(r.lost_frames, 12);
  for (int i : blackout) {
    EXPECT_EQ(r.frames[i].status, tracking::TrackingStatus::kLost) << i;
    EXPECT_TRUE(r.frames[i].bridged) << i;
  }
  // Beyond the motion model's frames only a re-localisation ends the loss (depth-less frames are
  // LOST for their own reason first).
  EXPECT_EQ(r.frames[27].lost_reason, tracking::LostReason::kTooFewDepthPoints);
  EXPECT_TRUE(r.frames[28].ok()) << r.frames[28].lost_detail;
  EXPECT_TRUE(r.frames[28].relocalized);
  EXPECT_EQ(r.bridged_frames, 12);
  const RunMetrics mb =
      EvaluateRun(seq, base, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  const RunMetrics m =
      EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  EXPECT_EQ(m.bridged_frames, 12);
  EXPECT_GE(m.relocalized_frames, 1);
  // The ATE over the frames tracking did not lose leaves the 12 bridged ones out; without LOST
  // frames it is not measured.
  ASSERT_TRUE(m.has_ate_se3_tracked);
  EXPECT_EQ(m.ate_se3_tracked.pairs, m.ate_se3.pairs - 12);
  EXPECT_FALSE(mb.has_ate_se3_tracked);
  EXPECT_LT(m.ate_se3.rmse, 2 * mb.ate_se3.rmse + 1e-3)
      << "blackout " << m.ate_se3.rmse << " m, uninterrupted " << mb.ate_se3.rmse << " m";
  // The camera moved during the blackout: holding the last pose would not have scored this.
  const SE3 moved = (*seq.GroundTruthPose(15)).Inverse() * *seq.GroundTruthPose(28);
  EXPECT_GT(moved.TranslationNorm(), 5 * m.ate_se3.rmse) << moved.TranslationNorm();
}

// A second of blackout during hand-held motion, after which the camera looks where no keyframe
// did for about five seconds and then comes back. Without a new map every frame until the
// return is LOST; with one (pipeline.new_map_frames, the default) they are tracked in a map of
// their own that joins the old one when tracking re-localises, and only the blackout is LOST,
// bridged along the velocities on either side of it.
TEST(PipelineBlackout, AfterABlackoutIntoAnUnseenViewANewMapJoinsTheOldOneOnReturn) {
  test::TempDir dir;
  ThreadPool pool(2);
  const io::Sequence seq =
      SynthesizeAndOpen(dir, "room0", 300, 424, 240, synth::Realism::kHandheld, pool);
  const PipelineConfig cfg = BlackoutConfig();
  BlankingSource none({}), dark(FrameRange(100, 130));
  const PipelineResult base = RunPipeline(seq, none, cfg, pool);
  const PipelineResult joined = RunPipeline(seq, dark, cfg, pool);
  PipelineConfig off = cfg;
  off.pipeline.new_map_frames = 0;
  const PipelineResult lost = RunPipeline(seq, dark, off, pool);
  auto ate = [&](const PipelineResult& r) {
    return EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool)
        .ate_se3.rmse;
  };
  const double ate_base = ate(base), ate_joined = ate(joined), ate_lost = ate(lost);
  EXPECT_EQ(base.lost_frames, 0);
  // Without the new map the loss lasts until the camera is back where it was.
  EXPECT_GT(lost.lost_frames, 130);
  EXPECT_EQ(lost.new_maps, 0);
  EXPECT_EQ(joined.new_maps, 1);
  EXPECT_EQ(joined.joined_maps, 1);
  EXPECT_EQ(joined.lost_frames, 30);
  EXPECT_EQ(joined.new_map_frames, lost.lost_frames - 30);
  ASSERT_EQ(joined.frames.size(), 300u);
  for (int i = 0; i < 300; ++i) {
    const tracking::TrackingResult& f = joined.frames[static_cast<size_t>(i)];
    EXPECT_EQ(f.frame, i);  // the waiting frames entered the run in order
    if (i >= 100 && i < 130) {
      EXPECT_FALSE(f.ok()) << i;
      EXPECT_TRUE(f.bridged) << i;
    }
  }
  EXPECT_TRUE(joined.frames[130].new_map);
  EXPECT_FALSE(joined.frames[299].new_map);
  EXPECT_LT(ate_joined, 2 * ate_base)
      << "joined " << ate_joined << " m, uninterrupted " << ate_base;
  EXPECT_LT(5 * ate_joined, ate_lost) << "joined " << ate_joined << " m, lost " << ate_lost;
}

// A keyframe is in the tracking target the moment it is queued, before the mapper thread seeds it.
TEST_F(PipelineTest, QueuedKeyframesAreInTheTargetAtOnce) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  gsmap::MapperOptions mo;
  mo.async = true;
  gsmap::MapOptions map_options;
  map_options.target_voxel = 0.1;  // coarse enough to thin this small map
  OptimizedGaussianMap target(map_options, mo, tracking::DepthMapOptions{}, 30, 1e-3, &pool);
  EXPECT_EQ(target.Snapshot()->gaussians.size(), 0u);
  const io::Frame f = seq.Load(0, io::kRgb | io::kDepthGt);
  target.InsertKeyframe({0, &f.depth_gt, &f.rgb, seq.rig.rgb, *seq.GroundTruthPose(0)});
  const auto snap = target.Snapshot();
  EXPECT_GT(snap->gaussians.size(), 100u);
  EXPECT_EQ(snap->gaussians.covariances.size(), snap->gaussians.size());
  EXPECT_EQ(snap->keyframe_frames, std::vector<int>{0});
  target.Finish();
  // The mapper's own Gaussians replaced the interim ones.
  EXPECT_EQ(target.pending_keyframes(), 0);
  EXPECT_EQ(target.Snapshot()->keyframe_frames, std::vector<int>{0});
  // ...thinned to the target voxel: one keyframe, so every Gaussian is visible.
  const gsmap::GaussianParams& p = target.map().params();
  const std::vector<char> thinned =
      gsmap::ThinOnVoxels(p, std::vector<char>(p.size(), 1), map_options.target_voxel);
  EXPECT_EQ(target.Snapshot()->gaussians.size(),
            static_cast<size_t>(std::count(thinned.begin(), thinned.end(), 1)));
  EXPECT_LT(target.Snapshot()->gaussians.size(), p.size());
  EXPECT_GT(target.Version(), snap->version);
}

// Tracking on the calling thread against snapshots the asynchronous mapper publishes from its own
// thread (the configuration the ThreadSanitizer build checks).
TEST_F(PipelineTest, TrackingAgainstTheAsyncMapperRunsConcurrently) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  DepthSourceRegistry reg = DepthSourceRegistry::WithBuiltins();
  const auto src = reg.Create("gt", seq, pool);
  PipelineConfig cfg;
  cfg.mapping.enabled = true;
  cfg.mapper.async = true;
  cfg.mapper.threads = 2;
  cfg.mapper.final_steps = 5;
  cfg.tracker.keyframes.mapping_interval = 4;
  std::vector<uint64_t> versions;
  PipelineCallbacks cb;
  cb.on_frame = [&](const tracking::TrackingResult& t) { versions.push_back(t.map_version); };
  const PipelineResult r = RunPipeline(seq, *src, cfg, pool, cb);
  ASSERT_EQ(r.frames.size(), static_cast<size_t>(seq.size()));
  EXPECT_EQ(r.lost_frames, 0);
  EXPECT_EQ(r.map_kind, MapKind::kOptimizedGaussians);
  ASSERT_TRUE(r.map_quality.has_value());
  EXPECT_GT(r.map_quality->steps, 0u);
  EXPECT_GT(r.gaussians.size(), 100u);
  EXPECT_GE(r.map_quality->keyframes, 4);
  // Tracking saw the map grow: later frames register against newer published versions.
  ASSERT_FALSE(versions.empty());
  EXPECT_GT(versions.back(), versions.front());
  const RunMetrics m =
      EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  EXPECT_LT(m.ate_first_frame.rmse, 0.03);
}

// The whole loop of the paper's system on its threads: tracking against the asynchronous mapper,
// the backend closing loops on its own thread, and its corrections reaching the map and the
// tracker (feedback) while both run. Every frame is a backend keyframe and loops are allowed four
// keyframes apart, so a 16-frame sequence closes some; every correction counts as a move.
TEST_F(PipelineTest, BackendFeedbackReachesTheMapWhileTrackingAndMappingRun) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  DepthSourceRegistry reg = DepthSourceRegistry::WithBuiltins();
  const auto src = reg.Create("gt", seq, pool);
  for (const Feedback feedback : {Feedback::kSoft, Feedback::kHard, Feedback::kNone}) {
    PipelineConfig cfg;
    cfg.mapping.enabled = true;
    cfg.mapper.async = true;
    cfg.mapper.threads = 2;
    cfg.mapper.final_steps = 5;
    cfg.tracker.keyframes.mapping_interval = 2;
    cfg.backend.enabled = true;
    cfg.backend.feedback = feedback;
    cfg.backend.min_frames = 1;
    cfg.backend.min_translation_m = 0;
    cfg.backend.min_rotation_deg = 0;
    cfg.backend.loop_min_gap = 4;
    cfg.backend.loop_min_inliers = 12;
    cfg.backend.feedback_min_m = 0;
    cfg.backend.feedback_min_deg = 0;
    const PipelineResult r = RunPipeline(seq, *src, cfg, pool, {});
    const std::string what = ToName(feedback);
    ASSERT_EQ(r.frames.size(), static_cast<size_t>(seq.size())) << what;
    ASSERT_TRUE(r.backend.has_value()) << what;
    EXPECT_EQ(r.feedback, feedback);
    EXPECT_GE(r.backend->loops, 1) << what;
    if (feedback == Feedback::kNone) {
      EXPECT_EQ(r.feedback_events, 0);
    } else {
      EXPECT_GE(r.feedback_events, 1) << what;
      EXPECT_GE(r.feedback_keyframes, 1) << what;
    }
    EXPECT_EQ(r.lost_frames, 0) << what;
    ASSERT_EQ(r.tracked_trajectory.size(), r.trajectory.size()) << what;
    const RunMetrics m =
        EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
    EXPECT_LT(m.ate_first_frame.rmse, 0.03) << what;
    EXPECT_GT(m.recon.precision, 0.8) << what;
  }
}

// With the backend the reconstruction is fused per backend keyframe; segments dropped to bound
// memory are read again at the end, and the cloud comes out the same (up to where the voxel
// means of a segment fall).
TEST_F(PipelineTest, ReconstructionSegmentsBeyondTheMemoryBudgetAreReadAgain) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  DepthSourceRegistry reg = DepthSourceRegistry::WithBuiltins();
  const auto src = reg.Create("gt", seq, pool);
  std::vector<size_t> sizes;
  std::vector<double> precision;
  for (const double budget : {512.0, 0.0}) {
    PipelineConfig cfg;
    cfg.backend.min_frames = 1;
    cfg.backend.min_translation_m = 0;
    cfg.backend.min_rotation_deg = 0;
    cfg.fusion.voxel_size = 0.05;
    cfg.fusion.segment_memory_mb = budget;
    const PipelineResult r = RunPipeline(seq, *src, cfg, pool, {});
    ASSERT_TRUE(r.backend.has_value());
    EXPECT_GE(r.backend->keyframes, 10);
    sizes.push_back(r.reconstruction.size());
    const RunMetrics m =
        EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
    precision.push_back(m.recon.precision);
  }
  EXPECT_NEAR(static_cast<double>(sizes[1]), static_cast<double>(sizes[0]), 0.05 * sizes[0]);
  EXPECT_GT(precision[0], 0.9);
  EXPECT_NEAR(precision[1], precision[0], 0.02);
}

// The backend's call: a corrected keyframe pose reaches the optimised map (the mapper applies
// it to its keyframe) and the interim Gaussians of a keyframe the mapper has not seeded yet.
TEST_F(PipelineTest, CorrectedKeyframePosesReachTheOptimisedMap) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  gsmap::MapperOptions mo;
  mo.async = false;  // the mapper seeds in InsertKeyframe: nothing pending afterwards
  mo.steps_per_keyframe = 1;
  gsmap::MapOptions map_options;
  map_options.feedback = Feedback::kHard;  // Gaussians follow the pose rigidly
  OptimizedGaussianMap map(map_options, mo, tracking::DepthMapOptions{}, 30, 1e-3, &pool);
  for (int i : {0, 4}) {
    const io::Frame f = seq.Load(i, io::kRgb | io::kDepthGt);
    map.InsertKeyframe({i, &f.depth_gt, &f.rgb, seq.rig.rgb, *seq.GroundTruthPose(i)});
  }
  const uint64_t before = map.Version();
  const SE3 corrected = SE3::Trans(0.05, 0, 0) * *seq.GroundTruthPose(4);
  map.CorrectKeyframePoses({{4, corrected}});
  test::ExpectErrorContaining(
      [&] {
        map.CorrectKeyframePoses({{3, corrected}});
      },
      {"frame 3", "no keyframe"});
  map.Finish();
  EXPECT_GT(map.Version(), before);
  ASSERT_EQ(map.map().keyframes().size(), 2u);
  EXPECT_LT((map.map().keyframes()[1].world_from_cam.Inverse() * corrected).TranslationNorm(),
            1e-9);
  EXPECT_LT((map.map().keyframes()[0].world_from_cam.Inverse() * *seq.GroundTruthPose(0))
                .TranslationNorm(),
            1e-9);
  const MapStatistics st = map.Statistics();
  EXPECT_EQ(st.keyframes, 2);
  EXPECT_GT(st.gaussians, 100u);
  EXPECT_EQ(map.Gaussians().size(), map.map().params().size());
}

// The factory: mapping.enabled picks the map; both speak the same interface.
TEST_F(PipelineTest, CreateMapPicksTheMapTheConfigurationNames) {
  ThreadPool pool(1);
  PipelineConfig cfg;
  EXPECT_EQ(cfg.mapping.kind(), MapKind::kDepthKeyframes);
  EXPECT_STREQ(CreateMap(cfg, pool)->name(), "depth keyframes");
  cfg.mapping.enabled = true;
  EXPECT_EQ(cfg.mapping.kind(), MapKind::kOptimizedGaussians);
  cfg.tracker.keyframes.window = cfg.map.max_keyframe_images + 1;  // the window names itself
  test::ExpectErrorContaining([&] { CreateMap(cfg, pool); },
                              {"tracking.keyframes.window", "mapping.max_keyframe_images"});
  cfg.tracker.keyframes.window = PipelineConfig().tracker.keyframes.window;
  std::unique_ptr<Map> map = CreateMap(cfg, pool);
  EXPECT_STREQ(map->name(), "optimised Gaussian map");
  // A photometric map refuses a keyframe without colour, naming the frame.
  const PinholeCamera cam(100, 100, 50, 30, 100, 60);
  const DepthImage depth(cam.width, cam.height, 1.0f);
  test::ExpectErrorContaining(
      [&] {
        map->InsertKeyframe({3, &depth, nullptr, cam, SE3()});
      },
      {"keyframe 3", "colour"});
  map->Finish();
}

// The caller's stop callback ends the run at a frame boundary; the result and its report hold
// the frames so far and say that the run stopped early.
TEST_F(PipelineTest, TheStopCallbackEndsTheRunAfterTheFrameItAnswers) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  BlankingSource src({});
  PipelineConfig cfg;
  PipelineCallbacks cb;
  int asked = 0;
  cb.stop = [&asked] { return ++asked == 5; };
  const PipelineResult r = RunPipeline(seq, src, cfg, pool, cb);
  EXPECT_TRUE(r.stopped_early);
  EXPECT_EQ(r.frames.size(), 5u);
  EXPECT_EQ(r.trajectory.size(), 5u);
  const RunMetrics m =
      EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  const nlohmann::json metrics = RunReport(seq, r, m, true).Metrics();
  EXPECT_FALSE(metrics["complete"].get<bool>());
  EXPECT_EQ(metrics["stopped"], "interrupted");
  EXPECT_EQ(metrics["frames"], 5);
  // Never asked after the last frame: a run that is done is complete.
  cb.stop = [] { return true; };
  cfg.pipeline.max_frames = 1;
  EXPECT_FALSE(RunPipeline(seq, src, cfg, pool, cb).stopped_early);
}

// Decoding ahead on the frame queue's thread (pipeline.prefetch) changes when frames are decoded,
// not what is tracked: the trajectory is the same to the bit as decoding in turn.
TEST_F(PipelineTest, DecodingAheadGivesTheSameRunAsDecodingInTurn) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  PipelineConfig cfg;
  cfg.backend.enabled = false;  // its thread's timing may move which frames it corrects
  std::vector<PipelineResult> runs;
  for (const int prefetch : {0, 2}) {
    BlankingSource src({});
    cfg.pipeline.prefetch = prefetch;
    runs.push_back(RunPipeline(seq, src, cfg, pool, {}));
  }
  ASSERT_EQ(runs[0].trajectory.size(), runs[1].trajectory.size());
  for (size_t k = 0; k < runs[0].trajectory.size(); ++k)
    ASSERT_EQ(runs[0].trajectory[k].world_from_cam.Matrix(),
              runs[1].trajectory[k].world_from_cam.Matrix())
        << "frame " << k;
  EXPECT_EQ(runs[1].dropped_frames, 0);
  EXPECT_GT(runs[1].loop_seconds, 0);
  EXPECT_TRUE(runs[1].stage_seconds.count("wait"));
}

// A depth source slower than the frame rate, in real time: the frames that arrive while one is
// being decoded are dropped, counted and reported, and every frame that was taken is tracked.
TEST_F(PipelineTest, RealTimeDropsTheFramesTheRunIsTooSlowFor) {
  class SlowSource : public BlankingSource {
   public:
    SlowSource() : BlankingSource({}) {}
    DepthImage Depth(const io::Frame& f) override {
      std::this_thread::sleep_for(std::chrono::milliseconds(80));  // 2.4 frame intervals
      return BlankingSource::Depth(f);
    }
  };
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  SlowSource src;
  PipelineConfig cfg;
  cfg.pipeline.realtime = true;
  const PipelineResult r = RunPipeline(seq, src, cfg, pool, {});
  EXPECT_GT(r.dropped_frames, seq.size() / 3);
  EXPECT_EQ(r.frames.size() + static_cast<size_t>(r.dropped_frames),
            static_cast<size_t>(seq.size()));
  EXPECT_EQ(r.frames.back().frame, seq.size() - 1);
  EXPECT_EQ(r.lost_frames, 0);
  const RunMetrics m =
      EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  EXPECT_LT(m.ate_se3.rmse, 0.02);
  const RunReport report(seq, r, m, true);
  EXPECT_EQ(report.Metrics()["tracking"]["dropped_frames"], r.dropped_frames);
  EXPECT_EQ(report.Timings({})["dropped_frames"], r.dropped_frames);
}

// RunReport: the JSON files' keys (the contract) and the per-frame LOST reason.
TEST_F(PipelineTest, RunReportSerialisesTheRun) {
  const io::Sequence seq = io::OpenSequence(*dir_ / "seq");
  ThreadPool pool(2);
  BlankingSource src({5});
  PipelineConfig cfg;
  const PipelineResult r = RunPipeline(seq, src, cfg, pool);
  const RunMetrics m =
      EvaluateRun(seq, r, eval::AteOptions(), eval::RpeOptions(), eval::ReconOptions(), pool);
  const RunReport report(seq, r, m, cfg.tracker.tracking.anchors);
  const nlohmann::json metrics = report.Metrics();
  EXPECT_TRUE(metrics["complete"].get<bool>());
  EXPECT_FALSE(metrics.contains("stopped"));
  for (const char* k : {"ate", "ate_first_frame_rmse", "ate_se3_rmse", "reconstruction",
                        "reconstruction_observed", "tracking", "map"})
    EXPECT_TRUE(metrics.contains(k)) << k;
  EXPECT_EQ(metrics["ate"]["first_frame"]["align"], "first-frame");
  EXPECT_EQ(metrics["tracking"]["lost_frame_indices"], std::vector<int>{5});
  EXPECT_EQ(metrics["map"]["kind"], "depth_keyframes");
  EXPECT_FALSE(metrics["map"]["optimized"].get<bool>());
  const nlohmann::json frames = report.Frames();
  ASSERT_EQ(frames.size(), r.frames.size());
  EXPECT_EQ(frames[5]["status"], "lost");
  EXPECT_EQ(frames[5]["lost_reason"], "too_few_depth_points");
  EXPECT_EQ(frames[6]["lost_reason"], "none");
  EXPECT_EQ(frames[6]["relocalized"], true);
  RunTimes times;
  times.threads = 2;
  const nlohmann::json timings = report.Timings(times);
  for (const char* k : {"tracking_fps", "tracking_ms_per_frame", "map_growth", "peak_rss_mb",
                        "load_s", "depth_s", "tracking_s", "map_s", "reconstruction_s"})
    EXPECT_TRUE(timings.contains(k)) << k;
  EXPECT_EQ(timings["map_growth"].size(), static_cast<size_t>(r.keyframes + 1));
  const nlohmann::json summary = report.Summary("out");
  EXPECT_EQ(summary["lost_frames"], 1);
  EXPECT_EQ(summary["frames"], r.frames.size());
  EXPECT_GT(metrics["tracking"]["mean_inlier_ratio"].get<double>(), 0.5);

  // A run in which no frame was aligned (the first frame only initialises) has no averages.
  cfg.pipeline.max_frames = 1;
  const PipelineResult one = RunPipeline(seq, src, cfg, pool);
  const nlohmann::json t = RunReport(seq, one,
                                     EvaluateRun(seq, one, eval::AteOptions(), eval::RpeOptions(),
                                                 eval::ReconOptions(), pool),
                                     true)
                               .Metrics()["tracking"];
  EXPECT_EQ(t["aligned_frames"], 0);
  for (const char* k : {"mean_inlier_ratio", "mean_iterations", "mean_anchor_count", "mean_alpha",
                        "converged_fraction", "max_applied_correction_m"})
    EXPECT_TRUE(t[k].is_null()) << k;
}

}  // namespace
}  // namespace nsl::pipeline
