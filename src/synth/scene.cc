#include "nslslam/synth/scene.h"

#include <cmath>
#if defined(__SSE2__)
#include <emmintrin.h>
#include <xmmintrin.h>
#endif

#include "nslslam/core/error.h"

namespace nsl::synth {
namespace {

// The lattice hash, in stages: h(x, y, z) = Finish(Rotl17(Rotl13(seed * A ^ x * B) ^ y * C) ^ z *
// D).
constexpr uint32_t kHashA = 0x9E3779B1u, kHashB = 0x85EBCA77u, kHashC = 0xC2B2AE3Du,
                   kHashD = 0x27D4EB2Fu;
inline uint32_t HashX(int32_t x, uint32_t seed) {
  uint32_t h = seed * kHashA;
  h ^= static_cast<uint32_t>(x) * kHashB;
  return (h << 13) | (h >> 19);
}
inline uint32_t HashXY(uint32_t hx, int32_t y) {
  const uint32_t h = hx ^ static_cast<uint32_t>(y) * kHashC;
  return (h << 17) | (h >> 15);
}
inline float LatticeValue(uint32_t hxy, int32_t z) {
  uint32_t h = hxy ^ static_cast<uint32_t>(z) * kHashD;
  h ^= h >> 16;
  h *= 0x7FEB352Du;
  h ^= h >> 15;
  h *= 0x846CA68Bu;
  h ^= h >> 16;
  return static_cast<float>(h & 0xFFFFFFu) / static_cast<float>(0xFFFFFF);
}

// The 8 lattice values of a cell, corner (i, j, k) at [4 i + 2 j + k].
void LatticeCell(int32_t x, int32_t y, int32_t z, uint32_t seed, float* c) {
  for (int i = 0; i < 2; ++i) {
    const uint32_t hx = HashX(x + i, seed);
    for (int j = 0; j < 2; ++j) {
      const uint32_t hxy = HashXY(hx, y + j);
      for (int k = 0; k < 2; ++k) c[4 * i + 2 * j + k] = LatticeValue(hxy, z + k);
    }
  }
}

float Smooth(float t) { return t * t * (3.0f - 2.0f * t); }

// n <= 4 value-noise samples at once, lane l at q[l] with seed[l]: ValueNoise3's values, each
// lane's arithmetic being ValueNoise3's (IEEE single precision, in its order) four lanes wide.
void ValueNoise3x4(const Vec3f* q, const uint32_t* seed, int n, NoiseCache* cache, float* out) {
#if defined(__SSE2__)
  const Vec3f& q0 = q[0];
  const Vec3f& q1 = q[n > 1 ? 1 : 0];  // unused lanes repeat lane 0
  const Vec3f& q2 = q[n > 2 ? 2 : 0];
  const Vec3f& q3 = q[n > 3 ? 3 : 0];
  // std::floor as the compiler inlines it: truncate, step down where that rounded up, keep the
  // sign (-0 stays -0); |x| >= 2^23 (integral) and NaN pass through.
  auto floor4 = [](__m128 x) {
    const __m128 sign = _mm_set1_ps(-0.0f);
    const __m128 pass = _mm_cmpnlt_ps(_mm_andnot_ps(sign, x), _mm_set1_ps(8388608.0f));
    __m128 t = _mm_cvtepi32_ps(_mm_cvttps_epi32(x));
    t = _mm_sub_ps(t, _mm_and_ps(_mm_cmpnle_ps(t, x), _mm_set1_ps(1.0f)));
    t = _mm_or_ps(t, _mm_and_ps(x, sign));
    return _mm_or_ps(_mm_and_ps(pass, x), _mm_andnot_ps(pass, t));
  };
  auto smooth4 = [](__m128 t) {
    return _mm_mul_ps(_mm_mul_ps(t, t),
                      _mm_sub_ps(_mm_set1_ps(3.0f), _mm_mul_ps(_mm_set1_ps(2.0f), t)));
  };
  auto lerp4 = [](__m128 a, __m128 b, __m128 t) {
    return _mm_add_ps(a, _mm_mul_ps(_mm_sub_ps(b, a), t));
  };
  const __m128 x = _mm_set_ps(q3.x(), q2.x(), q1.x(), q0.x());
  const __m128 y = _mm_set_ps(q3.y(), q2.y(), q1.y(), q0.y());
  const __m128 z = _mm_set_ps(q3.z(), q2.z(), q1.z(), q0.z());
  const __m128 fx = floor4(x), fy = floor4(y), fz = floor4(z);
  alignas(16) int32_t ix[4], iy[4], iz[4];
  _mm_store_si128(reinterpret_cast<__m128i*>(ix), _mm_cvttps_epi32(fx));
  _mm_store_si128(reinterpret_cast<__m128i*>(iy), _mm_cvttps_epi32(fy));
  _mm_store_si128(reinterpret_cast<__m128i*>(iz), _mm_cvttps_epi32(fz));
  const __m128 tx = smooth4(_mm_sub_ps(x, fx)), ty = smooth4(_mm_sub_ps(y, fy)),
               tz = smooth4(_mm_sub_ps(z, fz));
  // Each lane's 8 corners as two vectors (read before the next lane's lookup, which may replace
  // the cache entry), transposed to one vector per corner.
  __m128 lo[4], hi[4];
  for (int l = 0; l < 4; ++l) {
    const uint32_t sd = seed[l < n ? l : 0];
    if (cache) {
      const float* cc = cache->Cell(ix[l], iy[l], iz[l], sd);
      lo[l] = _mm_loadu_ps(cc);
      hi[l] = _mm_loadu_ps(cc + 4);
    } else {
      float c[8];
      LatticeCell(ix[l], iy[l], iz[l], sd, c);
      lo[l] = _mm_loadu_ps(c);
      hi[l] = _mm_loadu_ps(c + 4);
    }
  }
  _MM_TRANSPOSE4_PS(lo[0], lo[1], lo[2], lo[3]);  // lo[k]: corner k of every lane
  _MM_TRANSPOSE4_PS(hi[0], hi[1], hi[2], hi[3]);  // hi[k]: corner 4 + k
  auto c = [&](int k) { return k < 4 ? lo[k] : hi[k - 4]; };
  const __m128 x00 = lerp4(c(0), c(4), tx), x10 = lerp4(c(2), c(6), tx);
  const __m128 x01 = lerp4(c(1), c(5), tx), x11 = lerp4(c(3), c(7), tx);
  alignas(16) float r[4];
  _mm_store_ps(r, lerp4(lerp4(x00, x10, ty), lerp4(x01, x11, ty), tz));
  for (int l = 0; l < n; ++l) out[l] = r[l];
#else
  for (int l = 0; l < n; ++l) out[l] = ValueNoise3(q[l], seed[l], cache);
#endif
}

// The octaves' points and seeds (lane o: p * 2.03^o, seed + 101 o, the 2.03 applied o times).
void Octaves(const Vec3f& p, uint32_t seed, int octaves, Vec3f* q, uint32_t* seeds) {
  Vec3f v = p;
  for (int o = 0; o < octaves; ++o) {
    q[o] = v;
    seeds[o] = seed + 101u * static_cast<uint32_t>(o);
    v *= 2.03f;
  }
}

// The octaves' values summed with weights 1/2, 1/4, ..., normalised (in the order of the loop
// that evaluates one octave after the other).
float FbmSum(const float* values, int octaves) {
  float sum = 0, amp = 0.5f, norm = 0;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * values[o];
    norm += amp;
    amp *= 0.5f;
  }
  return sum / norm;
}

// Fractal noise with up to 4 octaves, evaluated four lanes wide.
float Fbm(const Vec3f& p, uint32_t seed, int octaves, NoiseCache* cache) {
  Vec3f q[4];
  uint32_t seeds[4];
  float values[4];
  Octaves(p, seed, octaves, q, seeds);
  ValueNoise3x4(q, seeds, octaves, cache, values);
  return FbmSum(values, octaves);
}

Vec3f Mix(const Vec3f& a, const Vec3f& b, float t) { return a + (b - a) * t; }

}  // namespace

const float* NoiseCache::Fill(Entry* e, int32_t x, int32_t y, int32_t z, uint32_t seed) {
  LatticeCell(x, y, z, seed, e->c);
  e->x = x;
  e->y = y;
  e->z = z;
  e->seed = seed;
  e->valid = true;
  return e->c;
}

float ValueNoise3(const Vec3f& p, uint32_t seed, NoiseCache* cache) {
  const float fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int32_t x = static_cast<int32_t>(fx), y = static_cast<int32_t>(fy),
                z = static_cast<int32_t>(fz);
  const float tx = Smooth(p.x() - fx), ty = Smooth(p.y() - fy), tz = Smooth(p.z() - fz);
  float own[8];
  const float* c = own;
  if (cache) {
    c = cache->Cell(x, y, z, seed);
  } else {
    LatticeCell(x, y, z, seed, own);
  }
  auto lerp = [](float a, float b, float t) { return a + (b - a) * t; };
  const float x00 = lerp(c[0], c[4], tx), x10 = lerp(c[2], c[6], tx);
  const float x01 = lerp(c[1], c[5], tx), x11 = lerp(c[3], c[7], tx);
  return lerp(lerp(x00, x10, ty), lerp(x01, x11, ty), tz);
}

Vec3f EvaluateTexture(const Material& m, const Vec3f& p, NoiseCache* cache) {
  const Vec3f q = p / std::max(m.scale, 1e-4f);
  switch (m.kind) {
    case TextureKind::kSolid:
      return m.color_a;
    case TextureKind::kNoise:
      return Mix(m.color_a, m.color_b, Fbm(q, m.seed, 4, cache));
    case TextureKind::kChecker: {
      const int s = static_cast<int>(std::floor(q.x() + 1e-4f)) +
                    static_cast<int>(std::floor(q.y() + 1e-4f)) +
                    static_cast<int>(std::floor(q.z() + 1e-4f));
      const Vec3f base = (s & 1) ? m.color_a : m.color_b;
      return base * (0.85f + 0.3f * Fbm(q * 4.0f, m.seed, 2, cache));
    }
    case TextureKind::kStripes: {
      const float w = q.x() + 0.8f * q.y() + 2.5f * Fbm(q * 0.5f, m.seed, 3, cache);
      const float t = 0.5f + 0.5f * std::sin(6.2831853f * w);
      return Mix(m.color_a, m.color_b, t * t);
    }
    case TextureKind::kImage:
      return m.color_a;  // sampled by Scene::Albedo with UVs
    case TextureKind::kBlotches: {
      // Fbm(q, seed, 3) and ValueNoise3(2.7 q, seed + 7) in one four-lane evaluation.
      Vec3f lanes[4];
      uint32_t seeds[4];
      float values[4];
      Octaves(q, m.seed, 3, lanes, seeds);
      lanes[3] = q * 2.7f;
      seeds[3] = m.seed + 7u;
      ValueNoise3x4(lanes, seeds, 4, cache, values);
      const float n = FbmSum(values, 3);
      const float n2 = values[3];
      // Both colours and their inverses computed, one selected (no branch on the noise).
      const Vec3f base = n > 0.5f ? m.color_a : m.color_b;
      const Vec3f inverse = Vec3f(1.0f, 1.0f, 1.0f) - base * 0.8f;
      const bool flip = n2 > 0.72f;
      return Vec3f(flip ? inverse.x() : base.x(), flip ? inverse.y() : base.y(),
                   flip ? inverse.z() : base.z());
    }
  }
  return m.color_a;
}

int Scene::AddMaterial(const Material& m) {
  materials.push_back(m);
  return static_cast<int>(materials.size()) - 1;
}

void Scene::AddTriangle(const Vec3f& a, const Vec3f& b, const Vec3f& c, int material) {
  const int32_t base = static_cast<int32_t>(vertices.size());
  vertices.push_back(a);
  vertices.push_back(b);
  vertices.push_back(c);
  triangles.push_back({base, base + 1, base + 2});
  triangle_material.push_back(material);
}

void Scene::AddQuad(const Vec3f& a, const Vec3f& b, const Vec3f& c, const Vec3f& d, int material,
                    int nu, int nv) {
  const int32_t base = static_cast<int32_t>(vertices.size());
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      const float s = static_cast<float>(i) / nu, t = static_cast<float>(j) / nv;
      vertices.push_back((1 - t) * ((1 - s) * a + s * b) + t * ((1 - s) * d + s * c));
    }
  auto idx = [&](int i, int j) { return base + j * (nu + 1) + i; };
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      triangles.push_back({idx(i, j), idx(i + 1, j), idx(i + 1, j + 1)});
      triangles.push_back({idx(i, j), idx(i + 1, j + 1), idx(i, j + 1)});
      triangle_material.push_back(material);
      triangle_material.push_back(material);
    }
}

void Scene::AddBox(const Vec3f& lo, const Vec3f& hi, int material, bool obstacle) {
  const Vec3f p[8] = {{lo.x(), lo.y(), lo.z()}, {hi.x(), lo.y(), lo.z()}, {hi.x(), hi.y(), lo.z()},
                      {lo.x(), hi.y(), lo.z()}, {lo.x(), lo.y(), hi.z()}, {hi.x(), lo.y(), hi.z()},
                      {hi.x(), hi.y(), hi.z()}, {lo.x(), hi.y(), hi.z()}};
  AddQuad(p[0], p[3], p[2], p[1], material);  // bottom (normal -z)
  AddQuad(p[4], p[5], p[6], p[7], material);  // top (+z)
  AddQuad(p[0], p[1], p[5], p[4], material);  // -y
  AddQuad(p[1], p[2], p[6], p[5], material);  // +x
  AddQuad(p[2], p[3], p[7], p[6], material);  // +y
  AddQuad(p[3], p[0], p[4], p[7], material);  // -x
  if (obstacle) obstacles.emplace_back(lo.cast<double>(), hi.cast<double>());
}

void Scene::AddCylinder(const Vec3f& c, float r, float h, int material, int segments,
                        bool obstacle) {
  const float kTwoPi = 6.2831853f;
  for (int i = 0; i < segments; ++i) {
    const float a0 = kTwoPi * i / segments, a1 = kTwoPi * (i + 1) / segments;
    const Vec3f p0 = c + Vec3f(r * std::cos(a0), r * std::sin(a0), 0);
    const Vec3f p1 = c + Vec3f(r * std::cos(a1), r * std::sin(a1), 0);
    const Vec3f up(0, 0, h);
    AddQuad(p0, p1, p1 + up, p0 + up, material);
    AddTriangle(c + up, p0 + up, p1 + up, material);
    AddTriangle(c, p1, p0, material);
  }
  if (obstacle) {
    obstacles.emplace_back((c - Vec3f(r, r, 0)).cast<double>(),
                           (c + Vec3f(r, r, h)).cast<double>());
  }
}

void Scene::AddSphere(const Vec3f& c, float r, int material, int rings, int segments,
                      bool obstacle) {
  const float kPi = 3.14159265f;
  auto pt = [&](int i, int j) {
    const float th = kPi * i / rings, ph = 2 * kPi * j / segments;
    return Vec3f(c.x() + r * std::sin(th) * std::cos(ph), c.y() + r * std::sin(th) * std::sin(ph),
                 c.z() + r * std::cos(th));
  };
  for (int i = 0; i < rings; ++i)
    for (int j = 0; j < segments; ++j) {
      const Vec3f a = pt(i, j), b = pt(i + 1, j), cc = pt(i + 1, j + 1), d = pt(i, j + 1);
      if (i > 0) AddTriangle(a, b, d, material);
      if (i < rings - 1) AddTriangle(b, cc, d, material);
    }
  if (obstacle) {
    obstacles.emplace_back((c - Vec3f(r, r, r)).cast<double>(),
                           (c + Vec3f(r, r, r)).cast<double>());
  }
}

Vec3f Scene::TriangleNormal(int tri) const {
  const auto& t = triangles[tri];
  return (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]).normalized();
}

Vec3f Scene::Albedo(int tri, const Vec3f& p, float u, float v, NoiseCache* cache) const {
  const int m = triangle_material[tri];
  const auto& t = triangles[tri];
  if (m >= 0 && materials[m].kind == TextureKind::kImage) {
    const Image<Vec3f>& tex = textures[materials[m].texture];
    const Eigen::Vector2f uv =
        (1 - u - v) * vertex_uv[t[0]] + u * vertex_uv[t[1]] + v * vertex_uv[t[2]];
    // Wrap, OBJ convention (v up), bilinear.
    float fu = uv.x() - std::floor(uv.x()), fv = uv.y() - std::floor(uv.y());
    const float x = fu * tex.width() - 0.5f, y = (1.0f - fv) * tex.height() - 0.5f;
    const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
    const float ax = x - x0, ay = y - y0;
    auto at = [&](int xx, int yy) {
      xx = ((xx % tex.width()) + tex.width()) % tex.width();
      yy = ((yy % tex.height()) + tex.height()) % tex.height();
      return tex(xx, yy);
    };
    return (1 - ay) * ((1 - ax) * at(x0, y0) + ax * at(x0 + 1, y0)) +
           ay * ((1 - ax) * at(x0, y0 + 1) + ax * at(x0 + 1, y0 + 1));
  }
  if (m >= 0) return EvaluateTexture(materials[m], p, cache);
  return (1 - u - v) * vertex_colors[t[0]] + u * vertex_colors[t[1]] + v * vertex_colors[t[2]];
}

void Scene::Validate() const {
  Require(!triangles.empty(), "scene has no triangles");
  Require(triangle_material.size() == triangles.size(), "scene: one material index per triangle");
  Require(vertex_colors.empty() || vertex_colors.size() == vertices.size(),
          "scene: vertex colours must match the vertices");
  const int32_t nv = static_cast<int32_t>(vertices.size());
  for (size_t i = 0; i < triangles.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      Require(triangles[i][k] >= 0 && triangles[i][k] < nv, "scene: triangle ", i,
              " has vertex index ", triangles[i][k], " outside [0, ", nv, ")");
    }
    const int m = triangle_material[i];
    Require(m < static_cast<int>(materials.size()), "scene: triangle ", i, " has material ", m,
            " of ", materials.size());
    if (m >= 0 && materials[m].kind == TextureKind::kImage) {
      Require(materials[m].texture >= 0 &&
                  materials[m].texture < static_cast<int>(textures.size()) &&
                  !textures[materials[m].texture].empty(),
              "scene: material ", m, " has no texture image");
      Require(vertex_uv.size() == vertices.size(), "scene: textured material ", m,
              " needs per-vertex UVs");
    }
    Require(m >= 0 || !vertex_colors.empty(), "scene: triangle ", i,
            " uses vertex colours but the scene has none");
  }
  for (size_t i = 0; i < vertices.size(); ++i) {
    Require(vertices[i].allFinite(), "scene: vertex ", i, " is not finite");
  }
}

}  // namespace nsl::synth
