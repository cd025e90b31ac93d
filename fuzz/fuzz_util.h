#pragma once
// Helpers of the fuzz targets: the parsers read files, so each input is written to a scratch
// folder of this process (libFuzzer may run several processes at once in the same folder).

#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <vector>

#include "nslslam/core/error.h"
#include "nslslam/core/trajectory.h"

namespace nsl::fuzz {

namespace fs = std::filesystem;

// The scratch folder, created on first use and removed when the process exits normally.
inline const fs::path& ScratchDir() {
  struct Dir {
    fs::path path;
    Dir() {
      path = fs::temp_directory_path() / ("nsl_fuzz_" + std::to_string(getpid()));
      fs::remove_all(path);
      fs::create_directories(path);
    }
    ~Dir() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  };
  static const Dir dir;
  return dir.path;
}

inline void WriteFile(const fs::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) std::abort();  // the harness itself failed, not the parser
}

// Writes `bytes` to `path`, or removes `path` when the part is absent.
inline void WriteOrRemove(const fs::path& path, const std::string_view* bytes) {
  if (bytes) {
    WriteFile(path, *bytes);
  } else {
    std::error_code ec;
    fs::remove(path, ec);
  }
}

// One input that stands for several files: the parts are separated by NUL bytes, which none of
// the text formats holds, so the fuzzer splits and joins files with one-byte mutations.
inline std::vector<std::string_view> SplitParts(const uint8_t* data, size_t size,
                                                size_t max_parts) {
  std::vector<std::string_view> parts;
  const std::string_view all(reinterpret_cast<const char*>(data), size);
  size_t begin = 0;
  while (parts.size() + 1 < max_parts) {
    const size_t nul = all.find('\0', begin);
    if (nul == std::string_view::npos) break;
    parts.push_back(all.substr(begin, nul - begin));
    begin = nul + 1;
  }
  parts.push_back(all.substr(begin));
  return parts;
}

// Part i, or nullptr when the input has fewer parts.
inline const std::string_view* Part(const std::vector<std::string_view>& parts, size_t i) {
  return i < parts.size() ? &parts[i] : nullptr;
}

// The contract of every parser: a valid result or nsl::Error. Anything else escapes to libFuzzer
// (an uncaught exception aborts, which it reports as a crash).
template <typename F>
void ExpectResultOrError(F&& f) {
  try {
    f();
  } catch (const Error&) {
  }
}

// A trajectory that a reader returns must hold finite poses with unit quaternions, strictly
// increasing in time; anything else aborts, which libFuzzer reports as a crash.
inline void CheckTrajectory(const Trajectory& trajectory) {
  for (size_t i = 0; i < trajectory.size(); ++i) {
    const StampedPose& p = trajectory[i];
    const double q_norm = p.world_from_cam.Quaternion().norm();
    const bool ok = std::isfinite(p.timestamp) && p.world_from_cam.Translation().allFinite() &&
                    std::abs(q_norm - 1.0) < 1e-6 &&
                    (i == 0 || p.timestamp > trajectory[i - 1].timestamp);
    if (!ok) {
      std::fprintf(stderr, "invalid pose %zu returned: t %.17g, |q| %.17g\n", i, p.timestamp,
                   q_norm);
      std::abort();
    }
  }
}

}  // namespace nsl::fuzz
