#pragma once
// Images with explicit pixel types, row-major, width x height. Depth images are float metres with
// 0 meaning "no depth" (NaN is never stored by nslslam; readers reject it).

#include <cstdint>
#include <vector>

#include "nslslam/core/error.h"

namespace nsl {

struct Rgb8 {
  uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb8& o) const { return r == o.r && g == o.g && b == o.b; }
};

template <typename T>
class Image {
 public:
  using Pixel = T;
  Image() = default;
  Image(int width, int height, T fill = T()) { Reset(width, height, fill); }

  void Reset(int width, int height, T fill = T()) {
    Require(width >= 0 && height >= 0, "image size must be non-negative, got ", width, "x", height);
    width_ = width;
    height_ = height;
    data_.assign(static_cast<size_t>(width) * static_cast<size_t>(height), fill);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return data_.empty(); }
  size_t size() const { return data_.size(); }
  bool SameSize(int w, int h) const { return w == width_ && h == height_; }
  template <typename U>
  bool SameSize(const Image<U>& o) const {
    return o.width() == width_ && o.height() == height_;
  }

  T& operator()(int x, int y) { return data_[Index(x, y)]; }
  const T& operator()(int x, int y) const { return data_[Index(x, y)]; }
  T* row(int y) { return data_.data() + static_cast<size_t>(y) * width_; }
  const T* row(int y) const { return data_.data() + static_cast<size_t>(y) * width_; }
  T* data() { return data_.data(); }
  const T* data() const { return data_.data(); }
  std::vector<T>& pixels() { return data_; }
  const std::vector<T>& pixels() const { return data_; }

  bool operator==(const Image& o) const {
    return width_ == o.width_ && height_ == o.height_ && data_ == o.data_;
  }
  bool operator!=(const Image& o) const { return !(*this == o); }

 private:
  size_t Index(int x, int y) const {
    return static_cast<size_t>(y) * static_cast<size_t>(width_) + static_cast<size_t>(x);
  }
  int width_ = 0;
  int height_ = 0;
  std::vector<T> data_;
};

using ImageU8 = Image<uint8_t>;
using ImageU16 = Image<uint16_t>;
using ImageF32 = Image<float>;
using ImageRgb8 = Image<Rgb8>;
using DepthImage = ImageF32;  // metres, 0 = invalid

}  // namespace nsl
