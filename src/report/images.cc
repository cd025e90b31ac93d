#include "images.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "nslslam/core/error.h"

namespace nsl::report {
namespace {

int CvColorMap(ColorMap map) {
  return map == ColorMap::kTurbo ? cv::COLORMAP_TURBO : cv::COLORMAP_VIRIDIS;
}

std::string EncodePng(const cv::Mat& m, const char* what) {
  std::vector<uchar> bytes;
  // Level 3: most of the size of level 9 at a fraction of the time (the report must be cheap).
  const bool ok = cv::imencode(".png", m, bytes, {cv::IMWRITE_PNG_COMPRESSION, 3});
  Require(ok && !bytes.empty(), "report: could not encode the ", what, " as PNG");
  return std::string(bytes.begin(), bytes.end());
}

cv::Size Scaled(int width, int height, int max_width) {
  if (width <= max_width) return {width, height};
  return {
      max_width,
      std::max(1, static_cast<int>(std::lround(static_cast<double>(height) * max_width / width)))};
}

}  // namespace

std::string Base64(std::string_view in) {
  static constexpr char kTable[] =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((in.size() + 2) / 3 * 4);
  size_t i = 0;
  const auto byte = [&in](size_t k) { return static_cast<uint32_t>(static_cast<uint8_t>(in[k])); };
  for (; i + 2 < in.size(); i += 3) {
    const uint32_t v = byte(i) << 16 | byte(i + 1) << 8 | byte(i + 2);
    out += kTable[v >> 18 & 63];
    out += kTable[v >> 12 & 63];
    out += kTable[v >> 6 & 63];
    out += kTable[v & 63];
  }
  if (i + 1 == in.size()) {
    const uint32_t v = byte(i) << 16;
    out += kTable[v >> 18 & 63];
    out += kTable[v >> 12 & 63];
    out += "==";
  } else if (i + 2 == in.size()) {
    const uint32_t v = byte(i) << 16 | byte(i + 1) << 8;
    out += kTable[v >> 18 & 63];
    out += kTable[v >> 12 & 63];
    out += kTable[v >> 6 & 63];
    out += '=';
  }
  return out;
}

std::vector<std::string> ColorMapStops(ColorMap map, int n) {
  cv::Mat ramp(1, n, CV_8UC1);
  for (int i = 0; i < n; ++i)
    ramp.at<uchar>(0, i) = static_cast<uchar>(std::lround(255.0 * i / std::max(1, n - 1)));
  cv::Mat bgr;
  cv::applyColorMap(ramp, bgr, CvColorMap(map));
  std::vector<std::string> stops;
  for (int i = 0; i < n; ++i) {
    const cv::Vec3b c = bgr.at<cv::Vec3b>(0, i);
    char buf[8];
    std::snprintf(buf, sizeof(buf), "#%02x%02x%02x", c[2], c[1], c[0]);
    stops.push_back(buf);
  }
  return stops;
}

std::string GrayPng(const ImageU8& image, int max_width) {
  Require(!image.empty(), "report: empty IR image");
  const cv::Mat m(image.height(), image.width(), CV_8UC1, const_cast<uint8_t*>(image.data()));
  const cv::Size size = Scaled(image.width(), image.height(), max_width);
  if (size.width == image.width()) return EncodePng(m, "IR image");
  cv::Mat small;
  cv::resize(m, small, size, 0, 0, cv::INTER_AREA);
  return EncodePng(small, "IR image");
}

std::string ColorMappedPng(const ImageF32& values, double lo, double hi, ColorMap map,
                           int max_width) {
  Require(!values.empty(), "report: empty depth image");
  const cv::Mat m(values.height(), values.width(), CV_32FC1, const_cast<float*>(values.data()));
  cv::Mat small = m;
  const cv::Size size = Scaled(values.width(), values.height(), max_width);
  if (size.width != values.width()) cv::resize(m, small, size, 0, 0, cv::INTER_NEAREST);
  const double span = hi > lo ? hi - lo : 1.0;
  cv::Mat u8(small.rows, small.cols, CV_8UC1), missing(small.rows, small.cols, CV_8UC1);
  for (int y = 0; y < small.rows; ++y) {
    const float* src = small.ptr<float>(y);
    uchar* dst = u8.ptr<uchar>(y);
    uchar* miss = missing.ptr<uchar>(y);
    for (int x = 0; x < small.cols; ++x) {
      const bool ok = std::isfinite(src[x]);
      miss[x] = ok ? 0 : 255;
      const double t = ok ? std::clamp((src[x] - lo) / span, 0.0, 1.0) : 0.0;
      dst[x] = static_cast<uchar>(std::lround(255.0 * t));
    }
  }
  cv::Mat bgr;
  cv::applyColorMap(u8, bgr, CvColorMap(map));
  bgr.setTo(cv::Scalar(255, 255, 255), missing);
  return EncodePng(bgr, "colour-mapped image");
}

double Quantile(const std::vector<const ImageF32*>& images, double q) {
  size_t total = 0;
  for (const ImageF32* im : images) total += im->size();
  const size_t stride = std::max<size_t>(1, total / 200000);
  std::vector<float> v;
  for (const ImageF32* im : images)
    for (size_t i = 0; i < im->size(); i += stride)
      if (std::isfinite(im->data()[i])) v.push_back(im->data()[i]);
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

}  // namespace nsl::report
