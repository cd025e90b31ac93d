// TUM RGB-D folders (OpenSequence on rgb.txt + depth.txt): input part 0 is rgb.txt, part 1
// depth.txt, part 2 (optional) groundtruth.txt; the folder name selects freiburg1's camera.

#include <cstddef>
#include <cstdint>

#include "fuzz_util.h"
#include "nslslam/io/sequence.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const nsl::fuzz::fs::path dir = [] {
    const nsl::fuzz::fs::path d = nsl::fuzz::ScratchDir() / "rgbd_dataset_freiburg1_fuzz";
    nsl::fuzz::fs::create_directories(d);
    return d;
  }();
  const auto parts = nsl::fuzz::SplitParts(data, size, 3);
  nsl::fuzz::WriteOrRemove(dir / "rgb.txt", nsl::fuzz::Part(parts, 0));
  nsl::fuzz::WriteOrRemove(dir / "depth.txt", nsl::fuzz::Part(parts, 1));
  nsl::fuzz::WriteOrRemove(dir / "groundtruth.txt", nsl::fuzz::Part(parts, 2));
  nsl::fuzz::ExpectResultOrError(
      [&] { nsl::fuzz::CheckTrajectory(nsl::io::OpenSequence(dir.string()).groundtruth); });
  return 0;
}
