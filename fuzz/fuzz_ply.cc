// PLY files through every reader: the general one, the header, point clouds, meshes, Gaussians.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz_util.h"
#include "nslslam/io/ply.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = (nsl::fuzz::ScratchDir() / "input.ply").string();
  nsl::fuzz::WriteFile(path, std::string_view(reinterpret_cast<const char*>(data), size));
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadPlyHeader(path); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadPly(path); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadPointCloud(path); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadTriangleMesh(path); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadGaussians(path); });
  return 0;
}
