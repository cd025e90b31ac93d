// 7-Scenes folders (OpenSequence on frame-XXXXXX.depth.png + .pose.txt): input part 0 is
// frame-000000.pose.txt, part 1 (optional) frame-000001.pose.txt, part 2 (optional)
// camera-intrinsics.txt, next to two small depth images.

#include <cstddef>
#include <cstdint>

#include "fuzz_util.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const nsl::fuzz::fs::path dir = [] {
    const nsl::fuzz::fs::path d = nsl::fuzz::ScratchDir() / "7scenes";
    nsl::fuzz::fs::create_directories(d);
    const nsl::ImageU16 depth(4, 3, 1000);
    nsl::io::WriteGray16((d / "frame-000000.depth.png").string(), depth);
    nsl::io::WriteGray16((d / "frame-000001.depth.png").string(), depth);
    return d;
  }();
  const auto parts = nsl::fuzz::SplitParts(data, size, 3);
  nsl::fuzz::WriteOrRemove(dir / "frame-000000.pose.txt", nsl::fuzz::Part(parts, 0));
  nsl::fuzz::WriteOrRemove(dir / "frame-000001.pose.txt", nsl::fuzz::Part(parts, 1));
  nsl::fuzz::WriteOrRemove(dir / "camera-intrinsics.txt", nsl::fuzz::Part(parts, 2));
  nsl::fuzz::ExpectResultOrError(
      [&] { nsl::fuzz::CheckTrajectory(nsl::io::OpenSequence(dir.string()).groundtruth); });
  return 0;
}
