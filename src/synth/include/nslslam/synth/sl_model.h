#pragma once
// The paper's structured-light image-formation model (its supplementary material):
//   x_c = d * Kc^-1 u,   x_p = T_p<-c x_c,   pi_p = Pi(Kp x_p),   P sampled bilinearly at pi_p,
//   I~ = clip(gamma * [alpha * I + beta * P(pi_p) * R / (1 + eta * z_p^2)], 0, 1)
// with I the ambient (luminance) image, R its reflectance from a Retinex decomposition
// (illumination = Gaussian smoothing in the log domain, reflectance by division) and beta
// calibrated once on a reference frame (low saturation, high pattern contrast), then fixed.
// Pixels the projector cannot see (occluded along the projector ray) receive no pattern.
// Sensor effects (optics blur, shot and read noise, 8-bit quantisation) are applied after.

#include <algorithm>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "nslslam/core/camera.h"
#include "nslslam/core/image.h"
#include "nslslam/core/thread_pool.h"

namespace nsl::synth {

struct SlModelOptions {
  double alpha = 0.3;
  double gamma = 1.0;
  double eta = 0.02;
  double beta = 0.0;
  double saturation_target = 0.01;
  // Off only in tests of the geometry.
  bool retinex = true;
  double retinex_sigma = 12.0;
  double blur_sigma = 0.5;
  double shot_noise = 0.015;
  double read_noise = 0.004;
  bool quantize = true;  // 8-bit output (always true for files; false keeps floats)

  void Validate() const;
  template <typename V>
  void VisitFields(V&& v) {
    v("alpha", alpha, "ambient weight alpha");
    v("gamma", gamma, "exposure gain gamma");
    v("eta", eta, "attenuation eta in 1/(1 + eta z_p^2), z_p in m");
    v("beta", beta, "pattern gain beta; 0 = calibrate on the first frame");
    v("saturation_target", saturation_target, "saturated-pixel fraction the calibration allows");
    v("retinex", retinex, "reflectance from a Retinex decomposition (false: R = 1)");
    v("retinex_sigma", retinex_sigma, "Retinex Gaussian sigma in the log domain (px)");
    v("blur_sigma", blur_sigma, "optics blur sigma (px), 0 = off");
    v("shot_noise", shot_noise,
      "signal-dependent noise std at full scale (s * sqrt(v) at intensity v)");
    v("read_noise", read_noise, "additive read noise std");
  }
};

// What the projector contributes to one IR view.
struct ProjectorSample {
  ImageF32 pattern;   // P(pi_p) in [0, 1]; 0 where unlit (outside the projector or occluded)
  ImageF32 zp;        // z of the point in the projector frame (m); 0 where unlit
  ImageF32 u_p, v_p;  // the projector pixel coordinates pi_p (for tests and diagnostics)
};

// `lit(x, y, x_c)` says whether the point x_c (camera frame) of pixel (x, y) is seen by the
// projector (not occluded); it is only asked for points that project inside the pattern.
using LitFunction = std::function<bool(int x, int y, const Eigen::Vector3d& x_c)>;

// Rows are processed in parallel on `pool` when given; `lit` must then be thread-safe.
ProjectorSample SampleProjector(const DepthImage& depth, const PinholeCamera& camera,
                                const SE3& projector_from_camera, const PinholeCamera& projector,
                                const ImageF32& pattern, const LitFunction& lit,
                                ThreadPool* pool = nullptr);

// Bilinear sample with integer pixel centres; 0 outside the image.
float SampleBilinear(const ImageF32& image, double u, double v);
// The same for a (u, v) the caller has checked is inside the image: the hot loops' inline form.
inline float SampleBilinearInside(const ImageF32& img, double u, double v) {
  const int x0 = std::min(static_cast<int>(u), img.width() - 2 < 0 ? 0 : img.width() - 2);
  const int y0 = std::min(static_cast<int>(v), img.height() - 2 < 0 ? 0 : img.height() - 2);
  const int x1 = std::min(x0 + 1, img.width() - 1), y1 = std::min(y0 + 1, img.height() - 1);
  const float fx = static_cast<float>(u - x0), fy = static_cast<float>(v - y0);
  const float a = img(x0, y0) + fx * (img(x1, y0) - img(x0, y0));
  const float b = img(x0, y1) + fx * (img(x1, y1) - img(x0, y1));
  return a + fy * (b - a);
}

ImageF32 ToFloat(const ImageU8& image);    // /255
ImageF32 Luminance(const ImageRgb8& rgb);  // Rec. 601 luma in [0, 1]
// Rows in parallel on `pool` when given (the same values).
ImageF32 RetinexReflectance(const ImageF32& luminance, double sigma, ThreadPool* pool = nullptr);

// The model's value at one pixel before clipping: gamma * (alpha * ambient + beta * p * refl /
// (1 + eta * zp^2)), the pattern term 0 where p is 0 (unlit).
inline float IrModelValue(float ambient, float refl, float p, float zp, double beta,
                          const SlModelOptions& o) {
  const double pat = p > 0 ? beta * p * refl / (1.0 + o.eta * zp * zp) : 0.0;
  return static_cast<float>(o.gamma * (o.alpha * ambient + pat));
}

// The noise-free model value per pixel (clipped to [0, 1]).
ImageF32 ComposeIr(const ImageF32& ambient, const ImageF32& reflectance,
                   const ProjectorSample& sample, double beta, const SlModelOptions& options);
// Largest beta whose saturated fraction stays within options.saturation_target.
double CalibrateBeta(const ImageF32& ambient, const ImageF32& reflectance,
                     const ProjectorSample& sample, const SlModelOptions& options);
// Optics blur, shot + read noise, quantisation to 8 bits.
ImageU8 ApplySensor(const ImageF32& ir, const SlModelOptions& options, std::mt19937& rng);

// The standard normal draws ApplySensor takes from `rng` for a width x height image, in its
// order (per pixel the shot noise's, then the read noise's; those of a zero noise are not drawn).
struct SensorNoise {
  std::vector<float> shot, read;  // per pixel, empty when that noise is off
};
void DrawSensorNoise(int width, int height, const SlModelOptions& options, std::mt19937& rng,
                     SensorNoise* out);
// ApplySensor with the draws taken beforehand (DrawSensorNoise on the same rng state gives the
// same bytes as ApplySensor); rows in parallel on `pool` when given.
ImageU8 ApplySensor(const ImageF32& ir, const SlModelOptions& options, const SensorNoise& noise,
                    ThreadPool* pool = nullptr);

// A projector z-buffer built from a depth map (for sequences without a mesh, e.g. Replica):
// lit(x, y, x_c) is true when x_c is within `tolerance` (relative) of the nearest surface the
// projector sees along its ray.
LitFunction DepthMapVisibility(const DepthImage& depth, const PinholeCamera& camera,
                               const SE3& projector_from_camera, const PinholeCamera& projector,
                               double tolerance = 0.03);

}  // namespace nsl::synth
