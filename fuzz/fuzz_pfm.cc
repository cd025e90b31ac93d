// PFM images (ReadPfmChannels, ReadPfm).

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz_util.h"
#include "nslslam/io/pfm.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path = (nsl::fuzz::ScratchDir() / "input.pfm").string();
  nsl::fuzz::WriteFile(path, std::string_view(reinterpret_cast<const char*>(data), size));
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadPfmChannels(path); });
  nsl::fuzz::ExpectResultOrError([&] { (void)nsl::io::ReadPfm(path); });
  return 0;
}
