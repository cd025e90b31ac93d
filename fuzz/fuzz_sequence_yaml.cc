// The own sequence format (OpenSequence on a folder with sequence.yaml): input part 0 is
// sequence.yaml, part 1 (optional) timestamps.txt, in a folder that holds one frame of every
// image kind and a pattern, so that a valid description opens.

#include <cstddef>
#include <cstdint>

#include "fuzz_util.h"
#include "nslslam/io/image_io.h"
#include "nslslam/io/sequence.h"

namespace {

const nsl::fuzz::fs::path& SequenceDir() {
  static const nsl::fuzz::fs::path dir = [] {
    const nsl::fuzz::fs::path d = nsl::fuzz::ScratchDir() / "seq";
    for (const char* sub : {"ir_left", "ir_right", "rgb", "depth_gt"})
      nsl::fuzz::fs::create_directories(d / sub);
    const nsl::ImageU8 gray(4, 3, 7);
    nsl::io::WriteGray8((d / "ir_left" / "000000.png").string(), gray);
    nsl::io::WriteGray8((d / "ir_right" / "000000.png").string(), gray);
    nsl::io::WriteGray8((d / "pattern.png").string(), gray);
    nsl::io::WriteRgb8((d / "rgb" / "000000.png").string(), nsl::ImageRgb8(4, 3));
    nsl::io::WriteGray16((d / "depth_gt" / "000000.png").string(), nsl::ImageU16(4, 3));
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const nsl::fuzz::fs::path& dir = SequenceDir();
  const auto parts = nsl::fuzz::SplitParts(data, size, 2);
  nsl::fuzz::WriteOrRemove(dir / "sequence.yaml", nsl::fuzz::Part(parts, 0));
  nsl::fuzz::WriteOrRemove(dir / "timestamps.txt", nsl::fuzz::Part(parts, 1));
  nsl::fuzz::ExpectResultOrError(
      [&] { nsl::fuzz::CheckTrajectory(nsl::io::OpenSequence(dir.string()).groundtruth); });
  return 0;
}
