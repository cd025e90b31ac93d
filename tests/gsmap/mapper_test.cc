#include "nslslam/gsmap/mapper.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "nslslam/io/sequence.h"
#include "nslslam/synth/synthesizer.h"
#include "test_util.h"

namespace nsl::gsmap {
namespace {

std::vector<MapperKeyframe> Keyframes(const test::TempDir& dir) {
  ThreadPool pool(2);
  synth::SynthOptions o;
  o.preset = "office0";
  o.frames = 9;
  o.width = 96;
  o.height = 64;
  synth::Synthesize(o, dir / "seq", pool);
  const io::Sequence seq = io::OpenSequence(dir / "seq");
  std::vector<MapperKeyframe> out;
  for (int i = 0; i < seq.size(); i += 4) {
    const io::Frame f = seq.Load(i, io::kRgb | io::kDepthGt);
    out.push_back({i, f.rgb, f.depth_gt, seq.rig.rgb, *seq.GroundTruthPose(i)});
  }
  return out;
}

TEST(Mapper, AsyncMapperPublishesSnapshotsWhileAReaderPolls) {
  test::TempDir dir;
  const auto kfs = Keyframes(dir);
  MapOptions mo;
  MapperOptions o;
  o.async = true;
  o.final_steps = 5;
  Mapper mapper(mo, o);
  std::atomic<bool> done{false}, polling{false};
  std::atomic<uint64_t> max_version{0};
  std::thread reader([&] {
    // Tracking's side: poll snapshots; each must be internally consistent. One last poll after
    // the mapper finished, so a reader that the scheduler starved during mapping still sees a
    // published version.
    bool last = false;
    do {
      last = done;
      const auto s = mapper.Snapshot();
      ASSERT_EQ(s->gaussians.means.size(), s->gaussians.covariances.size());
      max_version = std::max(max_version.load(), s->version);
      polling = true;
    } while (!last);
  });
  while (!polling) std::this_thread::yield();  // the reader polls while keyframes arrive
  for (const auto& k : kfs) mapper.PushKeyframe(k);
  mapper.Finish();
  done = true;
  reader.join();
  EXPECT_EQ(mapper.map().keyframes().size(), kfs.size());
  EXPECT_GT(mapper.map().params().size(), 100u);
  EXPECT_GE(mapper.Snapshot()->version, kfs.size());
  EXPECT_GT(max_version.load(), 0u);
  test::ExpectErrorContaining([&] { mapper.PushKeyframe(kfs[0]); }, {"after Finish"});
}

TEST(Mapper, SynchronousModeIsReproducible) {
  test::TempDir dir;
  const auto kfs = Keyframes(dir);
  MapperOptions o;
  o.async = false;
  o.steps_per_keyframe = 5;
  auto run = [&] {
    Mapper m(MapOptions{}, o);
    for (const auto& k : kfs) m.PushKeyframe(k);
    m.Finish();
    return m.map().params().means;
  };
  EXPECT_EQ(run(), run());
}

TEST(Mapper, AFailureOnTheMapperThreadReachesTheCaller) {
  test::TempDir dir;
  auto kfs = Keyframes(dir);
  MapperOptions o;
  o.async = true;
  Mapper mapper(MapOptions{}, o);
  MapperKeyframe bad = kfs[0];
  bad.depth = DepthImage(3, 3, 1.0f);  // does not match the camera: AddKeyframe throws
  mapper.PushKeyframe(bad);
  test::ExpectErrorContaining([&] { mapper.Finish(); }, {"map keyframe", "must match the camera"});
}

}  // namespace
}  // namespace nsl::gsmap
