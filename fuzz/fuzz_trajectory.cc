// TUM trajectories (ReadTumTrajectory) and per-frame timestamp files (ReadTimestampFile).

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz_util.h"
#include "nslslam/io/trajectory_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = (nsl::fuzz::ScratchDir() / "trajectory.txt").string();
  nsl::fuzz::WriteFile(path, std::string_view(reinterpret_cast<const char*>(data), size));
  nsl::fuzz::ExpectResultOrError(
      [&] { nsl::fuzz::CheckTrajectory(nsl::io::ReadTumTrajectory(path)); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadTimestampFile(path); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadTimestampFile(path, 2); });
  return 0;
}
