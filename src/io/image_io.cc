#include "nslslam/io/image_io.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "nslslam/core/error.h"
#include "nslslam/io/atomic_file.h"

namespace nsl::io {
namespace {

constexpr uint8_t kPngSig[8] = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};

uint32_t BigEndian(const uint8_t* p, int bytes) {
  uint32_t v = 0;
  for (int i = 0; i < bytes; ++i) v = (v << 8) | p[i];
  return v;
}

// Width and height from the header (a PNG's IHDR chunk, a JPEG's frame marker), so that a corrupt
// size is refused before the decoder allocates for it.
ImageSize HeaderSize(const std::string& path, const std::vector<uint8_t>& b, bool is_png) {
  if (is_png) {
    Require(b.size() >= 24 && std::memcmp(b.data() + 12, "IHDR", 4) == 0, path,
            ": corrupt PNG (IHDR is not the first chunk)");
    return {static_cast<int>(std::min<uint32_t>(BigEndian(b.data() + 16, 4), INT32_MAX)),
            static_cast<int>(std::min<uint32_t>(BigEndian(b.data() + 20, 4), INT32_MAX))};
  }
  // The markers before the frame, read as libjpeg reads them: bytes other than 0xFF and 0xFF fill
  // bytes are skipped, standalone markers have no length.
  size_t i = 2;
  while (i + 1 < b.size()) {
    if (b[i] != 0xFF || b[i + 1] == 0xFF) {
      ++i;
      continue;
    }
    const uint8_t m = b[i + 1];
    if (m == 0x01 || (m >= 0xD0 && m <= 0xD8)) {
      i += 2;
      continue;
    }
    if (m == 0xD9 || m == 0xDA) break;  // end of image or scan data before any frame
    Require(i + 4 <= b.size(), path, ": truncated JPEG (marker without a length)");
    const size_t length = BigEndian(b.data() + i + 2, 2);
    Require(length >= 2, path, ": corrupt JPEG (marker length ", length, ")");
    const bool frame = m >= 0xC0 && m <= 0xCF && m != 0xC4 && m != 0xC8 && m != 0xCC;
    if (frame) {
      Require(i + 9 <= b.size(), path, ": truncated JPEG (frame header)");
      return {static_cast<int>(BigEndian(b.data() + i + 7, 2)),
              static_cast<int>(BigEndian(b.data() + i + 5, 2))};
    }
    i += 2 + length;
  }
  Fail(path, ": corrupt JPEG (no frame header)");
}

// Reads the whole file ourselves, so that a missing file and a corrupt file get distinct messages
// and OpenCV never touches the filesystem.
cv::Mat Decode(const std::string& path) {
  std::error_code ec;
  Require(std::filesystem::is_regular_file(path, ec), path, ": no such image file");
  std::ifstream in(path, std::ios::binary);
  Require(in.good(), path, ": cannot open image file");
  std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                             std::istreambuf_iterator<char>());
  Require(!bytes.empty(), path, ": image file is empty");
  // PNG: check the signature and the IEND chunk ourselves; libpng may return a partially decoded
  // image for a truncated file.
  const bool is_png = bytes.size() >= 8 && std::memcmp(bytes.data(), kPngSig, 8) == 0;
  if (is_png) {
    static const uint8_t kIend[8] = {'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82};
    Require(
        bytes.size() >= 8 + 12 + 12 && std::memcmp(bytes.data() + bytes.size() - 8, kIend, 8) == 0,
        path, ": truncated or corrupt PNG (no IEND chunk at the end)");
  }
  // Only the formats the datasets use: OpenCV would also decode a dozen others, each allocating
  // whatever size its header declares.
  const bool is_jpeg =
      bytes.size() >= 3 && bytes[0] == 0xFF && bytes[1] == 0xD8 && bytes[2] == 0xFF;
  Require(is_png || is_jpeg, path, ": cannot decode image (not a PNG or JPEG file)");
  const ImageSize size = HeaderSize(path, bytes, is_png);
  Require(size.width > 0 && size.height > 0 &&
              static_cast<uint64_t>(size.width) * static_cast<uint64_t>(size.height) <= kMaxPixels,
          path, ": image size ", size.width, "x", size.height, " is empty or over the ", kMaxPixels,
          " pixels this reader accepts (corrupt header?)");
  cv::Mat mat;
  try {
    mat = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    Fail(path, ": cannot decode image (", e.err, ")");
  }
  Require(!mat.empty(), path, ": cannot decode image (corrupt or unsupported format)");
  return mat;
}

void CheckSize(const std::string& path, const cv::Mat& m, ImageSize expected) {
  if (expected.any()) return;
  Require(m.cols == expected.width && m.rows == expected.height, path, ": image is ", m.cols, "x",
          m.rows, ", expected ", expected.width, "x", expected.height);
}

std::string DepthName(int depth) {
  switch (depth) {
    case CV_8U:
      return "8-bit";
    case CV_16U:
      return "16-bit";
    case CV_32F:
      return "32-bit float";
    default:
      return "unsupported bit depth";
  }
}

template <typename T>
Image<T> FromMat(const cv::Mat& m) {
  Image<T> img(m.cols, m.rows);
  for (int y = 0; y < m.rows; ++y) std::memcpy(img.row(y), m.ptr(y), sizeof(T) * m.cols);
  return img;
}

// Encodes in memory (the format from the extension) and writes through AtomicFile: a failed
// write never leaves a truncated image under the final name.
void Encode(const std::string& path, const cv::Mat& m) {
  const auto parent = std::filesystem::path(path).parent_path();
  std::error_code ec;
  if (!parent.empty() && !std::filesystem::exists(parent, ec)) {
    Fail(path, ": directory does not exist");
  }
  std::vector<uint8_t> bytes;
  bool ok = false;
  try {
    ok = cv::imencode(std::filesystem::path(path).extension().string(), m, bytes);
  } catch (const cv::Exception& e) {
    Fail(path, ": cannot encode image (", e.err, ")");
  }
  Require(ok, path, ": cannot encode image");
  WriteFileAtomically(path,
                      std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

struct QuietOpenCv {
  QuietOpenCv() { cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT); }
};

cv::Mat DecodeQuiet(const std::string& path) {
  static QuietOpenCv quiet;  // OpenCV must not print on our behalf
  (void)quiet;
  return Decode(path);
}

}  // namespace

ImageU8 ReadGray8(const std::string& path, ImageSize expected, bool allow_colour) {
  cv::Mat m = DecodeQuiet(path);
  Require(m.depth() == CV_8U, path, ": expected an 8-bit image, got ", DepthName(m.depth()));
  if (m.channels() != 1) {
    Require(allow_colour, path, ": expected a single-channel image, got ", m.channels(),
            " channels");
    cv::Mat g;
    cv::cvtColor(m, g, m.channels() == 4 ? cv::COLOR_BGRA2GRAY : cv::COLOR_BGR2GRAY);
    m = g;
  }
  CheckSize(path, m, expected);
  return FromMat<uint8_t>(m);
}

ImageRgb8 ReadRgb8(const std::string& path, ImageSize expected) {
  cv::Mat m = DecodeQuiet(path);
  Require(m.depth() == CV_8U, path, ": expected an 8-bit colour image, got ", DepthName(m.depth()));
  cv::Mat rgb;
  switch (m.channels()) {
    case 1:
      cv::cvtColor(m, rgb, cv::COLOR_GRAY2RGB);
      break;
    case 3:
      cv::cvtColor(m, rgb, cv::COLOR_BGR2RGB);
      break;
    case 4:
      cv::cvtColor(m, rgb, cv::COLOR_BGRA2RGB);
      break;
    default:
      Fail(path, ": unsupported channel count ", m.channels());
  }
  CheckSize(path, rgb, expected);
  return FromMat<Rgb8>(rgb);
}

ImageU16 ReadGray16(const std::string& path, ImageSize expected) {
  cv::Mat m = DecodeQuiet(path);
  Require(m.depth() == CV_16U, path, ": expected a 16-bit image, got ", DepthName(m.depth()));
  Require(m.channels() == 1, path, ": expected a single-channel 16-bit image, got ", m.channels(),
          " channels");
  CheckSize(path, m, expected);
  return FromMat<uint16_t>(m);
}

DepthImage ReadDepthPng(const std::string& path, double scale, ImageSize expected,
                        uint16_t missing) {
  Require(std::isfinite(scale) && scale > 0, path, ": depth scale must be positive, got ", scale);
  const ImageU16 raw = ReadGray16(path, expected);
  DepthImage depth(raw.width(), raw.height());
  const float inv = static_cast<float>(1.0 / scale);
  for (size_t i = 0; i < raw.size(); ++i) {
    const uint16_t v = raw.data()[i];
    depth.data()[i] = missing != 0 && v == missing ? 0.0f : static_cast<float>(v) * inv;
  }
  return depth;
}

void WriteGray8(const std::string& path, const ImageU8& image) {
  Require(!image.empty(), path, ": refusing to write an empty image");
  cv::Mat m(image.height(), image.width(), CV_8UC1, const_cast<uint8_t*>(image.data()));
  Encode(path, m);
}

void WriteRgb8(const std::string& path, const ImageRgb8& image) {
  Require(!image.empty(), path, ": refusing to write an empty image");
  cv::Mat m(image.height(), image.width(), CV_8UC3, const_cast<Rgb8*>(image.data()));
  cv::Mat bgr;
  cv::cvtColor(m, bgr, cv::COLOR_RGB2BGR);
  Encode(path, bgr);
}

void WriteGray16(const std::string& path, const ImageU16& image) {
  Require(!image.empty(), path, ": refusing to write an empty image");
  cv::Mat m(image.height(), image.width(), CV_16UC1, const_cast<uint16_t*>(image.data()));
  Encode(path, m);
}

uint16_t QuantizeDepth(float metres, double scale) {
  if (!std::isfinite(metres) || metres <= 0) return 0;
  const double v = std::round(static_cast<double>(metres) * scale);
  if (v < 1 || v > 65535) return 0;
  return static_cast<uint16_t>(v);
}

size_t WriteDepthPng(const std::string& path, const DepthImage& depth, double scale) {
  Require(std::isfinite(scale) && scale > 0, path, ": depth scale must be positive, got ", scale);
  ImageU16 raw(depth.width(), depth.height());
  size_t dropped = 0;
  for (size_t i = 0; i < depth.size(); ++i) {
    const float z = depth.data()[i];
    raw.data()[i] = QuantizeDepth(z, scale);
    if (raw.data()[i] == 0 && z != 0.0f) ++dropped;
  }
  WriteGray16(path, raw);
  return dropped;
}

}  // namespace nsl::io
