// Micro-benchmarks of synthesis stages at 848x480: primary rays, projector sampling with shadow
// rays, and the image-formation model.

#include <benchmark/benchmark.h>

#include "nslslam/synth/pattern.h"
#include "nslslam/synth/presets.h"
#include "nslslam/synth/raycaster.h"
#include "nslslam/synth/sl_model.h"
#include "nslslam/synth/synthesizer.h"
#include "nslslam/synth/trajectory_gen.h"

namespace nsl::synth {
namespace {

struct Fixture {
  Scene scene = BuildPreset("office0", 0);
  RayCaster caster{scene};
  ThreadPool pool{2};
  SynthOptions opts;
  Rig rig = MakeSynthRig(opts);
  SE3 pose = LookAt(Vec3(2.0, 1.7, 1.4), Vec3(4.0, 2.0, 0.8));
  ImageF32 pattern = ToFloat(GenerateDotPattern(848, 480, 1));
};

Fixture& F() {
  static Fixture f;
  return f;
}

void BM_RenderGBuffer(benchmark::State& state) {
  Fixture& f = F();
  for (auto _ : state) benchmark::DoNotOptimize(f.caster.Render(f.rig.ir_left, f.pose, f.pool));
  state.SetItemsProcessed(state.iterations() * 848 * 480);
}
BENCHMARK(BM_RenderGBuffer)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ProjectorWithShadowRays(benchmark::State& state) {
  Fixture& f = F();
  const GBuffer g = f.caster.Render(f.rig.ir_left, f.pose, f.pool);
  const Vec3f centre = (f.pose * f.rig.left_from_right.Translation()).cast<float>();
  const LitFunction lit = [&](int x, int y, const Eigen::Vector3d&) {
    return !f.caster.Occluded(centre, g.point(x, y), 2e-3f);
  };
  for (auto _ : state) {
    benchmark::DoNotOptimize(SampleProjector(g.depth, f.rig.ir_left, f.rig.left_from_right.Inverse(),
                                             f.rig.right, f.pattern, lit, &f.pool));
  }
}
BENCHMARK(BM_ProjectorWithShadowRays)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_RetinexAndCompose(benchmark::State& state) {
  Fixture& f = F();
  const GBuffer g = f.caster.Render(f.rig.ir_left, f.pose, f.pool);
  const ProjectorSample s = SampleProjector(g.depth, f.rig.ir_left, f.rig.left_from_right.Inverse(),
                                            f.rig.right, f.pattern, nullptr, &f.pool);
  ImageF32 lum(848, 480, 0.5f);
  SlModelOptions o;
  std::mt19937 rng(1);
  for (auto _ : state) {
    const ImageF32 r = RetinexReflectance(lum, o.retinex_sigma);
    benchmark::DoNotOptimize(ApplySensor(ComposeIr(lum, r, s, 1.0, o), o, rng));
  }
}
BENCHMARK(BM_RetinexAndCompose)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace nsl::synth

BENCHMARK_MAIN();
