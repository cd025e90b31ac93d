// Image files: depth PNGs (ReadDepthPng, through ReadGray16) and the 8-bit readers that share
// their decoding (ReadGray8 with colour allowed, ReadRgb8).

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz_util.h"
#include "nslslam/io/image_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = (nsl::fuzz::ScratchDir() / "input.png").string();
  nsl::fuzz::WriteFile(path, std::string_view(reinterpret_cast<const char*>(data), size));
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadDepthPng(path, 1000.0, {}, 65535); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadGray8(path, {}, true); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadRgb8(path); });
  return 0;
}
