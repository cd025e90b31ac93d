// SGM micro-benchmarks, side by side with OpenCV's cv::StereoSGBM on the same structured-light
// frames (office0 frame 0, projector mode: IR-left + the pattern), the same disparity range and
// the same thread count (2), in one binary so that the ratios come from one run.
//
//   build/bin/bench_sgm --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
//
// Sizes: 848x480 with 128 disparities and 424x240 with 64 (args: width, disparities).

#include <benchmark/benchmark.h>

#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include "nslslam/depth/sgm.h"
#include "nslslam/io/sequence.h"
#include "nslslam/synth/synthesizer.h"

namespace nsl::depth {
namespace {

constexpr int kThreads = 2;

struct Frame {
  ImageU8 left, right;
  cv::Mat cv_left, cv_right;
};

ThreadPool& Pool() {
  static ThreadPool pool(kThreads);
  return pool;
}

// One synthetic projector-mode frame per width, written once under the temp directory.
const Frame& GetFrame(int width) {
  static std::map<int, Frame> frames;
  auto it = frames.find(width);
  if (it != frames.end()) return it->second;
  const int height = width * 480 / 848;
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("nsl_bench_sgm_" + std::to_string(width)))
          .string();
  if (!std::filesystem::exists(dir + "/sequence.yaml")) {
    synth::SynthOptions o;
    o.preset = "office0";
    o.frames = 1;
    o.width = width;
    o.height = height;
    synth::Synthesize(o, dir, Pool());
  }
  const io::Sequence seq = io::OpenSequence(dir);
  Frame f;
  f.left = seq.Load(0, io::kIrLeft).ir_left;
  f.right = seq.pattern;
  f.cv_left = cv::Mat(height, width, CV_8UC1, f.left.data()).clone();
  f.cv_right = cv::Mat(height, width, CV_8UC1, f.right.data()).clone();
  return frames.emplace(width, std::move(f)).first->second;
}

DisparityRange Range(int disparities) {
  DisparityRange r;
  r.min = 0;
  r.count = disparities;
  return r;
}

SgmOptions Options(int paths) {
  SgmOptions o;
  o.paths = paths;
  return o;
}

void SetLabel(benchmark::State& state, const std::string& what) {
  state.SetLabel(what + " " + std::to_string(state.range(0)) + "x" +
                 std::to_string(state.range(0) * 480 / 848) + "/" + std::to_string(state.range(1)));
  state.SetItemsProcessed(state.iterations() * state.range(0) * (state.range(0) * 480 / 848) *
                          state.range(1));
}

void BM_SgmCensus(benchmark::State& state) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmMatcher m(Options(8), Pool());
  for (auto _ : state) m.Census(f.left, f.right);
  SetLabel(state, "census " + m.kernel());
}

void BM_SgmCost(benchmark::State& state) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmMatcher m(Options(8), Pool());
  m.Census(f.left, f.right);
  for (auto _ : state) m.CostOnly(Range(static_cast<int>(state.range(1))));
  SetLabel(state, "cost " + m.kernel());
}

// Cost + aggregation + winner-take-all with the checks (they are fused per row).
void BM_SgmAggregate(benchmark::State& state, int paths, const char* kernel) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmMatcher m(Options(paths), Pool(), kernel);
  SgmResult r;
  m.Census(f.left, f.right);
  const DisparityRange range = Range(static_cast<int>(state.range(1)));
  m.Aggregate(range, &r);
  for (auto _ : state) m.Aggregate(range, &r);
  SetLabel(state, std::to_string(paths) + "-path " + m.kernel());
}

void BM_SgmPost(benchmark::State& state) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmOptions o = Options(8);
  o.smooth = false;  // speckle removal alone (without the images PostProcess does not refine)
  SgmMatcher m(o, Pool());
  SgmResult r;
  const DisparityRange range = Range(static_cast<int>(state.range(1)));
  m.Census(f.left, f.right);
  m.Aggregate(range, &r);
  const SgmResult before = r;
  for (auto _ : state) {
    state.PauseTiming();
    r.disparity = before.disparity;
    state.ResumeTiming();
    m.PostProcess(range, &r);
  }
  SetLabel(state, "speckle");
}

// The intensity refinement alone, on the final disparities of a decode without it.
void BM_SgmRefine(benchmark::State& state) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmOptions o = Options(8);
  o.refine = false;
  o.smooth = false;
  SgmMatcher m(o, Pool());
  SgmResult r;
  m.Match(f.left, f.right, Range(static_cast<int>(state.range(1))), &r);
  const SgmResult before = r;
  for (auto _ : state) {
    state.PauseTiming();
    r.disparity = before.disparity;
    r.confidence = before.confidence;
    state.ResumeTiming();
    m.Refine(f.left, f.right, &r);
  }
  SetLabel(state, "refine " + m.kernel());
}

// The plane smoothing alone, on the refined disparities of a decode without it.
void BM_SgmSmooth(benchmark::State& state) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmOptions o = Options(8);
  o.smooth = false;
  SgmMatcher coarse(o, Pool());
  SgmResult r;
  coarse.Match(f.left, f.right, Range(static_cast<int>(state.range(1))), &r);
  const SgmResult before = r;
  SgmMatcher m(Options(8), Pool());
  for (auto _ : state) {
    state.PauseTiming();
    r.disparity = before.disparity;
    state.ResumeTiming();
    m.Smooth(&r);
  }
  SetLabel(state, "smooth " + m.kernel());
}

void BM_SgmFull(benchmark::State& state, int paths, bool refine) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  SgmOptions o = Options(paths);
  o.refine = refine;
  o.smooth = refine;
  SgmMatcher m(o, Pool());
  SgmResult r;
  const DisparityRange range = Range(static_cast<int>(state.range(1)));
  m.Match(f.left, f.right, range, &r);
  for (auto _ : state) m.Match(f.left, f.right, range, &r);
  SetLabel(state, "ours " + std::to_string(paths) + "-path " + m.kernel() +
                      (refine ? "" : " no refinement or smoothing"));
}

void BM_OpenCv(benchmark::State& state, int mode, const char* name) {
  const Frame& f = GetFrame(static_cast<int>(state.range(0)));
  cv::setNumThreads(kThreads);
  // The same parameters as benchmarks/sgm_peer.cc (accuracy runs).
  const int block = 5;
  auto sgbm = cv::StereoSGBM::create(0, static_cast<int>(state.range(1)), block, 8 * block * block,
                                     32 * block * block, 1, 63, 10, 100, 2, mode);
  cv::Mat disp;
  sgbm->compute(f.cv_left, f.cv_right, disp);
  for (auto _ : state) sgbm->compute(f.cv_left, f.cv_right, disp);
  SetLabel(state, std::string("opencv ") + name);
}

void Sizes(benchmark::internal::Benchmark* b) {
  b->Args({848, 128})->Args({424, 64})->Unit(benchmark::kMillisecond)->UseRealTime();
}
// The app's default depth range (0.2-10 m) at 848x480 with the synthetic rig gives 224
// disparities (see DisparityRangeFor); 256 is the next multiple of 64.
void DefaultRange(benchmark::internal::Benchmark* b) {
  b->Args({848, 224})->Args({848, 256})->Unit(benchmark::kMillisecond)->UseRealTime();
}

BENCHMARK(BM_SgmCensus)->Apply(Sizes);
BENCHMARK(BM_SgmCost)->Apply(Sizes);
BENCHMARK_CAPTURE(BM_SgmAggregate, p8_auto, 8, "auto")->Apply(Sizes);
BENCHMARK_CAPTURE(BM_SgmAggregate, p8_sse2, 8, "sse2")->Apply(Sizes);
BENCHMARK_CAPTURE(BM_SgmAggregate, p4_auto, 4, "auto")->Apply(Sizes);
BENCHMARK(BM_SgmPost)->Apply(Sizes);
BENCHMARK(BM_SgmRefine)->Apply(Sizes);
BENCHMARK(BM_SgmSmooth)->Apply(Sizes);
// The race: ours and OpenCV's three modes, interleaved per size.
BENCHMARK_CAPTURE(BM_SgmFull, p8, 8, true)->Apply(Sizes);
BENCHMARK_CAPTURE(BM_SgmFull, p8_norefine, 8, false)->Apply(Sizes);
BENCHMARK_CAPTURE(BM_OpenCv, sgbm_3way, cv::StereoSGBM::MODE_SGBM_3WAY, "SGBM_3WAY")->Apply(Sizes);
BENCHMARK_CAPTURE(BM_OpenCv, sgbm, cv::StereoSGBM::MODE_SGBM, "SGBM")->Apply(Sizes);
BENCHMARK_CAPTURE(BM_OpenCv, hh, cv::StereoSGBM::MODE_HH, "HH")->Apply(Sizes);
BENCHMARK_CAPTURE(BM_SgmFull, p4, 4, true)->Apply(Sizes);
BENCHMARK_CAPTURE(BM_SgmFull, p8_default_range, 8, true)->Apply(DefaultRange);
BENCHMARK_CAPTURE(BM_OpenCv, sgbm_3way_default_range, cv::StereoSGBM::MODE_SGBM_3WAY, "SGBM_3WAY")
    ->Apply(DefaultRange);

}  // namespace
}  // namespace nsl::depth

BENCHMARK_MAIN();
