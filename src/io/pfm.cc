#include "nslslam/io/pfm.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string_view>
#include <system_error>

#include "nslslam/core/error.h"
#include "nslslam/io/atomic_file.h"

namespace nsl::io {
namespace {

constexpr size_t kMaxHeaderBytes = 256;

bool HostIsLittleEndian() {
  const uint16_t one = 1;
  unsigned char first = 0;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

// Next whitespace-delimited token of the header starting at *pos; empty if none complete.
std::string_view NextToken(std::string_view header, size_t* pos) {
  size_t i = *pos;
  while (i < header.size() && IsSpace(header[i])) ++i;
  const size_t start = i;
  while (i < header.size() && !IsSpace(header[i])) ++i;
  *pos = i;
  if (i >= header.size()) return {};  // token not terminated within the header window
  return header.substr(start, i - start);
}

bool ParseDimension(std::string_view s, int* out) {
  if (s.empty() || s.size() > 9) return false;
  int v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + (c - '0');
  }
  if (v <= 0) return false;
  *out = v;
  return true;
}

std::string Printable(std::string_view s) {
  std::string out;
  for (char c : s.substr(0, 16)) out += (c >= 32 && c < 127) ? c : '?';
  return out;
}

}  // namespace

std::vector<ImageF32> ReadPfmChannels(const std::string& path) {
  std::error_code ec;
  Require(std::filesystem::exists(path, ec) && !ec, path, ": cannot open file (does not exist)");
  Require(std::filesystem::is_regular_file(path, ec) && !ec, path,
          ": cannot open file (not a regular file)");
  std::ifstream in(path, std::ios::binary);
  Require(in.is_open(), path, ": cannot open file");
  in.seekg(0, std::ios::end);
  const std::streamoff end = in.tellg();
  Require(end >= 0, path, ": cannot determine the file size");
  const uint64_t file_size = static_cast<uint64_t>(end);
  in.seekg(0, std::ios::beg);

  std::string header(static_cast<size_t>(std::min<uint64_t>(file_size, kMaxHeaderBytes)), '\0');
  in.read(header.data(), static_cast<std::streamsize>(header.size()));
  Require(in.gcount() == static_cast<std::streamsize>(header.size()), path, ": read error");

  size_t pos = 0;
  const std::string_view magic = NextToken(header, &pos);
  int channels = 0;
  if (magic == "Pf") {
    channels = 1;
  } else if (magic == "PF") {
    channels = 3;
  } else {
    Fail(path, ": not a PFM file (bad magic '", Printable(magic.empty() ? header : magic),
         "', expected 'Pf' or 'PF')");
  }
  const std::string_view ws = NextToken(header, &pos);
  const std::string_view hs = NextToken(header, &pos);
  int width = 0, height = 0;
  if (!ParseDimension(ws, &width) || !ParseDimension(hs, &height)) {
    Fail(path, ": bad PFM dimensions '", Printable(ws), " ", Printable(hs),
         "' (expected two positive integers)");
  }
  const std::string_view ss = NextToken(header, &pos);
  double scale = 0.0;
  const auto res = std::from_chars(ss.data(), ss.data() + ss.size(), scale);
  if (ss.empty() || res.ec != std::errc() || res.ptr != ss.data() + ss.size() ||
      !std::isfinite(scale) || scale == 0.0) {
    Fail(path, ": bad PFM scale '", Printable(ss), "' (expected a non-zero number)");
  }
  const bool file_little = scale < 0.0;

  // Exactly one whitespace character ends the header (tolerate "\r\n" when the size says so).
  const uint64_t value_bytes = 4 * static_cast<uint64_t>(channels);
  uint64_t data_start = pos + 1;
  const uint64_t wh = static_cast<uint64_t>(width) * static_cast<uint64_t>(height);
  const uint64_t needed = wh * value_bytes;  // < 2^60, no overflow
  if (header[pos] == '\r' && pos + 1 < header.size() && header[pos + 1] == '\n' &&
      file_size - data_start == needed + 1) {
    data_start += 1;
  }
  const uint64_t available = file_size - data_start;
  if (available < needed) {
    Fail(path, ": truncated data: expected ", width, "x", height, "x", channels, " floats (",
         needed, " bytes), file has ", available, " bytes of data");
  }
  if (available > needed) {
    Fail(path, ": ", available - needed, " unexpected trailing bytes after the ", width, "x",
         height, "x", channels, " floats");
  }

  in.clear();
  in.seekg(static_cast<std::streamoff>(data_start), std::ios::beg);
  std::vector<unsigned char> data(static_cast<size_t>(needed));
  in.read(reinterpret_cast<char*>(data.data()), static_cast<std::streamsize>(data.size()));
  Require(in.gcount() == static_cast<std::streamsize>(data.size()), path, ": read error");

  const bool swap = file_little != HostIsLittleEndian();
  std::vector<ImageF32> out(static_cast<size_t>(channels), ImageF32(width, height));
  const unsigned char* p = data.data();
  for (int r = 0; r < height; ++r) {
    const int y = height - 1 - r;  // file rows are bottom to top
    for (int x = 0; x < width; ++x) {
      for (int c = 0; c < channels; ++c) {
        unsigned char b[4];
        std::memcpy(b, p, 4);
        p += 4;
        if (swap) std::reverse(b, b + 4);
        float v = 0.0f;
        std::memcpy(&v, b, 4);
        out[static_cast<size_t>(c)](x, y) = v;
      }
    }
  }
  return out;
}

ImageF32 ReadPfm(const std::string& path) { return std::move(ReadPfmChannels(path)[0]); }

void WritePfmChannels(const std::string& path, const std::vector<ImageF32>& channels) {
  Require(channels.size() == 1 || channels.size() == 3, path, ": cannot write PFM with ",
          channels.size(), " channels (1 or 3 supported)");
  const int width = channels[0].width();
  const int height = channels[0].height();
  Require(width > 0 && height > 0, path, ": cannot write an empty PFM image");
  for (const auto& c : channels) {
    Require(c.SameSize(width, height), path, ": PFM channels differ in size: ", c.width(), "x",
            c.height(), " vs ", width, "x", height);
  }
  AtomicFile out(path);
  out.Write(Str(channels.size() == 1 ? "Pf" : "PF", '\n', width, ' ', height, "\n-1\n"));
  const bool little = HostIsLittleEndian();
  std::vector<unsigned char> row(static_cast<size_t>(width) * channels.size() * 4);
  for (int y = height - 1; y >= 0; --y) {
    unsigned char* p = row.data();
    for (int x = 0; x < width; ++x) {
      for (const auto& c : channels) {
        const float v = c(x, y);
        std::memcpy(p, &v, 4);
        if (!little) std::reverse(p, p + 4);
        p += 4;
      }
    }
    out.Write(row.data(), row.size());
  }
  out.Commit();
}

void WritePfm(const std::string& path, const ImageF32& image) {
  WritePfmChannels(path, std::vector<ImageF32>{image});
}

}  // namespace nsl::io
