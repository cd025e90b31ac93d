#include "nslslam/synth/sl_model.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "nslslam/core/error.h"

namespace nsl::synth {

void SlModelOptions::Validate() const {
  Require(std::isfinite(alpha) && alpha >= 0, "alpha must be non-negative");
  Require(std::isfinite(gamma) && gamma > 0, "gamma must be positive");
  Require(std::isfinite(eta) && eta >= 0, "eta must be non-negative");
  Require(std::isfinite(beta) && beta >= 0, "beta must be non-negative (0 = calibrate)");
  Require(saturation_target >= 0 && saturation_target < 0.5,
          "saturation_target must be in [0, 0.5)");
  Require(retinex_sigma > 0, "retinex_sigma must be positive");
  Require(blur_sigma >= 0 && blur_sigma < 10, "blur_sigma must be in [0, 10)");
  Require(shot_noise >= 0 && read_noise >= 0, "shot_noise and read_noise must be non-negative");
}

float SampleBilinear(const ImageF32& img, double u, double v) {
  if (!(u >= 0 && v >= 0 && u <= img.width() - 1 && v <= img.height() - 1)) return 0.0f;
  return SampleBilinearInside(img, u, v);
}

ImageF32 ToFloat(const ImageU8& image) {
  ImageF32 out(image.width(), image.height());
  for (size_t i = 0; i < image.size(); ++i) out.data()[i] = image.data()[i] / 255.0f;
  return out;
}

ImageF32 Luminance(const ImageRgb8& rgb) {
  ImageF32 out(rgb.width(), rgb.height());
  for (size_t i = 0; i < rgb.size(); ++i) {
    const Rgb8& p = rgb.data()[i];
    out.data()[i] = (0.299f * p.r + 0.587f * p.g + 0.114f * p.b) / 255.0f;
  }
  return out;
}

ProjectorSample SampleProjector(const DepthImage& depth, const PinholeCamera& cam,
                                const SE3& proj_from_cam, const PinholeCamera& proj,
                                const ImageF32& pattern, const LitFunction& lit, ThreadPool* pool) {
  Require(depth.SameSize(cam.width, cam.height), "SampleProjector: depth is ", depth.width(), "x",
          depth.height(), ", camera is ", cam.width, "x", cam.height);
  Require(pattern.SameSize(proj.width, proj.height), "SampleProjector: pattern is ",
          pattern.width(), "x", pattern.height(), ", projector is ", proj.width, "x", proj.height);
  ProjectorSample s;
  s.pattern.Reset(cam.width, cam.height, 0.0f);
  s.zp.Reset(cam.width, cam.height, 0.0f);
  s.u_p.Reset(cam.width, cam.height, -1.0f);
  s.v_p.Reset(cam.width, cam.height, -1.0f);
  auto rows = [&](size_t y0, size_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      for (int x = 0; x < cam.width; ++x) {
        const float z = depth(x, y);
        if (!(z > 0)) continue;
        const Vec3 xc = cam.Backproject(x, y, z);
        const Vec3 xp = proj_from_cam * xc;
        if (xp.z() <= 1e-6) continue;
        const Vec2 uv = proj.Project(xp);
        if (uv.x() < 0 || uv.y() < 0 || uv.x() > proj.width - 1 || uv.y() > proj.height - 1)
          continue;
        if (lit && !lit(x, y, xc)) continue;
        s.pattern(x, y) = SampleBilinear(pattern, uv.x(), uv.y());
        s.zp(x, y) = static_cast<float>(xp.z());
        s.u_p(x, y) = static_cast<float>(uv.x());
        s.v_p(x, y) = static_cast<float>(uv.y());
      }
    }
  };
  if (pool) {
    pool->ParallelFor(static_cast<size_t>(cam.height), rows, 4);
  } else {
    rows(0, static_cast<size_t>(cam.height));
  }
  return s;
}

namespace {
// fn(y0, y1) over the rows, on `pool` when given.
void ForRows(int height, ThreadPool* pool, const std::function<void(size_t, size_t)>& fn) {
  if (pool) {
    pool->ParallelFor(static_cast<size_t>(height), fn, 4);
  } else {
    fn(0, static_cast<size_t>(height));
  }
}
}  // namespace

ImageF32 RetinexReflectance(const ImageF32& lum, double sigma, ThreadPool* pool) {
  constexpr float kEps = 1.0f / 255.0f;
  cv::Mat log_i(lum.height(), lum.width(), CV_32F);
  ForRows(lum.height(), pool, [&](size_t y0, size_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      float* row = log_i.ptr<float>(y);
      for (int x = 0; x < lum.width(); ++x) row[x] = std::log(lum(x, y) + kEps);
    }
  });
  cv::Mat log_l;
  cv::GaussianBlur(log_i, log_l, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  ImageF32 r(lum.width(), lum.height());
  ForRows(lum.height(), pool, [&](size_t y0, size_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const float* li = log_i.ptr<float>(y);
      const float* ll = log_l.ptr<float>(y);
      for (int x = 0; x < lum.width(); ++x) r(x, y) = std::min(4.0f, std::exp(li[x] - ll[x]));
    }
  });
  return r;
}

ImageF32 ComposeIr(const ImageF32& ambient, const ImageF32& refl, const ProjectorSample& s,
                   double beta, const SlModelOptions& o) {
  Require(ambient.SameSize(s.pattern) && refl.SameSize(s.pattern), "ComposeIr: size mismatch");
  ImageF32 out(ambient.width(), ambient.height());
  for (size_t i = 0; i < out.size(); ++i) {
    const float v = IrModelValue(ambient.data()[i], refl.data()[i], s.pattern.data()[i],
                                 s.zp.data()[i], beta, o);
    out.data()[i] = std::clamp(v, 0.0f, 1.0f);
  }
  return out;
}

double CalibrateBeta(const ImageF32& ambient, const ImageF32& refl, const ProjectorSample& s,
                     const SlModelOptions& o) {
  const size_t n = ambient.size();
  Require(n > 0, "CalibrateBeta: empty reference frame");
  auto saturated = [&](double beta) {
    size_t count = 0;
    for (size_t i = 0; i < n; ++i) {
      if (IrModelValue(ambient.data()[i], refl.data()[i], s.pattern.data()[i], s.zp.data()[i], beta,
                       o) >= 1.0f) {
        ++count;
      }
    }
    return static_cast<double>(count) / n;
  };
  double lo = 0.0, hi = 16.0;
  if (saturated(hi) <= o.saturation_target) return hi;  // cannot saturate: take the cap
  for (int it = 0; it < 40; ++it) {
    const double mid = 0.5 * (lo + hi);
    (saturated(mid) <= o.saturation_target ? lo : hi) = mid;
  }
  return lo;
}

ImageU8 ApplySensor(const ImageF32& ir, const SlModelOptions& o, std::mt19937& rng) {
  SensorNoise noise;
  DrawSensorNoise(ir.width(), ir.height(), o, rng, &noise);
  return ApplySensor(ir, o, noise);
}

void DrawSensorNoise(int width, int height, const SlModelOptions& o, std::mt19937& rng,
                     SensorNoise* out) {
  const size_t n = static_cast<size_t>(width) * static_cast<size_t>(height);
  out->shot.resize(o.shot_noise > 0 ? n : 0);
  out->read.resize(o.read_noise > 0 ? n : 0);
  std::normal_distribution<float> n01(0.0f, 1.0f);  // one per image, as ApplySensor
  for (size_t i = 0; i < n; ++i) {
    if (o.shot_noise > 0) out->shot[i] = n01(rng);
    if (o.read_noise > 0) out->read[i] = n01(rng);
  }
}

ImageU8 ApplySensor(const ImageF32& ir, const SlModelOptions& o, const SensorNoise& noise,
                    ThreadPool* pool) {
  const size_t n = ir.size();
  Require(noise.shot.size() == (o.shot_noise > 0 ? n : 0) &&
              noise.read.size() == (o.read_noise > 0 ? n : 0),
          "ApplySensor: the noise draws are not for a ", ir.width(), "x", ir.height(), " image");
  cv::Mat m(ir.height(), ir.width(), CV_32F, const_cast<float*>(ir.data()));
  cv::Mat blurred;
  if (o.blur_sigma > 0) {
    cv::GaussianBlur(m, blurred, cv::Size(0, 0), o.blur_sigma, o.blur_sigma, cv::BORDER_REFLECT);
  } else {
    blurred = m.clone();
  }
  ImageU8 out(ir.width(), ir.height());
  ForRows(ir.height(), pool, [&](size_t y0, size_t y1) {
    for (int y = static_cast<int>(y0); y < static_cast<int>(y1); ++y) {
      const float* row = blurred.ptr<float>(y);
      const size_t base = static_cast<size_t>(y) * static_cast<size_t>(ir.width());
      for (int x = 0; x < ir.width(); ++x) {
        float v = row[x];
        if (o.shot_noise > 0)
          v += static_cast<float>(o.shot_noise) * std::sqrt(std::max(v, 0.0f)) *
               noise.shot[base + static_cast<size_t>(x)];
        if (o.read_noise > 0)
          v += static_cast<float>(o.read_noise) * noise.read[base + static_cast<size_t>(x)];
        out(x, y) = static_cast<uint8_t>(std::lround(255.0f * std::clamp(v, 0.0f, 1.0f)));
      }
    }
  });
  return out;
}

LitFunction DepthMapVisibility(const DepthImage& depth, const PinholeCamera& cam,
                               const SE3& proj_from_cam, const PinholeCamera& proj,
                               double tolerance) {
  // Splat every camera point into the projector's z-buffer (2x2 footprint to avoid pinholes).
  auto zbuf =
      std::make_shared<ImageF32>(proj.width, proj.height, std::numeric_limits<float>::infinity());
  for (int y = 0; y < cam.height; ++y)
    for (int x = 0; x < cam.width; ++x) {
      const float z = depth(x, y);
      if (!(z > 0)) continue;
      const Vec3 xp = proj_from_cam * cam.Backproject(x, y, z);
      if (xp.z() <= 1e-6) continue;
      const Vec2 uv = proj.Project(xp);
      const int u0 = static_cast<int>(std::floor(uv.x())),
                v0 = static_cast<int>(std::floor(uv.y()));
      for (int dv = 0; dv <= 1; ++dv)
        for (int du = 0; du <= 1; ++du) {
          const int u = u0 + du, v = v0 + dv;
          if (u < 0 || v < 0 || u >= proj.width || v >= proj.height) continue;
          float& zb = (*zbuf)(u, v);
          zb = std::min(zb, static_cast<float>(xp.z()));
        }
    }
  return [zbuf, proj, proj_from_cam, tolerance](int, int, const Eigen::Vector3d& xc) {
    const Vec3 xp = proj_from_cam * xc;
    const Vec2 uv = proj.Project(xp);
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    if (u < 0 || v < 0 || u >= proj.width || v >= proj.height) return false;
    return xp.z() <= (*zbuf)(u, v) * (1.0 + tolerance);
  };
}

}  // namespace nsl::synth
