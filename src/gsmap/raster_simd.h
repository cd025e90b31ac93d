#pragma once
// Internal to the rasterizer: float lanes (four: SSE2 or plain arrays; eight: AVX2 where the
// translation unit is compiled for it) and the exponential of the compositing. Everything here
// has internal linkage, so translation units compiled with different target flags never share
// (and the linker never merges) one of these functions.

#include <cstdint>
#include <cstring>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace nsl::gsmap {
namespace {  // NOLINT(build/namespaces): internal linkage on purpose (see above)

// ---- Four float lanes. Masks are lanes with all bits set (true) or clear (false). ----
#if defined(__SSE2__)
struct F4 {
  __m128 v;
  static F4 Splat(float x) { return {_mm_set1_ps(x)}; }
};
inline F4 Set1(float x) { return {_mm_set1_ps(x)}; }
inline F4 Make4(float a, float b, float c, float d) { return {_mm_set_ps(d, c, b, a)}; }
inline F4 Sqrt(F4 a) { return {_mm_sqrt_ps(a.v)}; }
inline F4 Load(const float* p) { return {_mm_loadu_ps(p)}; }
inline void Store(float* p, F4 a) { _mm_storeu_ps(p, a.v); }
inline F4 LoadI(const int32_t* p) {
  return {_mm_castsi128_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p)))};
}
inline void StoreI(int32_t* p, F4 a) {
  _mm_storeu_si128(reinterpret_cast<__m128i*>(p), _mm_castps_si128(a.v));
}
inline F4 SetI(int32_t k) { return {_mm_castsi128_ps(_mm_set1_epi32(k))}; }
// Signed 32-bit lanes a - b (a mask lane is -1: subtracting masks counts set lanes).
inline F4 SubI(F4 a, F4 b) {
  return {_mm_castsi128_ps(_mm_sub_epi32(_mm_castps_si128(a.v), _mm_castps_si128(b.v)))};
}
inline F4 operator+(F4 a, F4 b) { return {_mm_add_ps(a.v, b.v)}; }
inline F4 operator-(F4 a, F4 b) { return {_mm_sub_ps(a.v, b.v)}; }
inline F4 operator*(F4 a, F4 b) { return {_mm_mul_ps(a.v, b.v)}; }
inline F4 operator/(F4 a, F4 b) { return {_mm_div_ps(a.v, b.v)}; }
inline F4 Min(F4 a, F4 b) { return {_mm_min_ps(a.v, b.v)}; }
inline F4 Max(F4 a, F4 b) { return {_mm_max_ps(a.v, b.v)}; }
inline F4 Less(F4 a, F4 b) { return {_mm_cmplt_ps(a.v, b.v)}; }
inline F4 LessEq(F4 a, F4 b) { return {_mm_cmple_ps(a.v, b.v)}; }
inline F4 GreaterEq(F4 a, F4 b) { return {_mm_cmpge_ps(a.v, b.v)}; }
inline F4 GreaterI(F4 a, F4 b) {  // signed 32-bit lanes
  return {_mm_castsi128_ps(_mm_cmpgt_epi32(_mm_castps_si128(a.v), _mm_castps_si128(b.v)))};
}
inline F4 And(F4 m, F4 a) { return {_mm_and_ps(m.v, a.v)}; }
inline F4 AndNot(F4 m, F4 a) { return {_mm_andnot_ps(m.v, a.v)}; }  // a where m is false
inline F4 Or(F4 a, F4 b) { return {_mm_or_ps(a.v, b.v)}; }
inline F4 Select(F4 m, F4 a, F4 b) { return Or(And(m, a), AndNot(m, b)); }
inline int Bits(F4 m) { return _mm_movemask_ps(m.v); }
inline F4 Ramp() { return {_mm_set_ps(3.0f, 2.0f, 1.0f, 0.0f)}; }
// bits(p) + (bits(t) - bits(magic)) * 2^23: p scaled by 2^n with n encoded in t.
inline F4 ScalePow2(F4 p, F4 t, F4 magic) {
  const __m128i n = _mm_sub_epi32(_mm_castps_si128(t.v), _mm_castps_si128(magic.v));
  return {_mm_castsi128_ps(_mm_add_epi32(_mm_castps_si128(p.v), _mm_slli_epi32(n, 23)))};
}
// (sum of a, sum of b, sum of c, sum of d).
inline F4 Sum4(F4 a, F4 b, F4 c, F4 d) {
  const __m128 ab = _mm_add_ps(_mm_unpacklo_ps(a.v, b.v), _mm_unpackhi_ps(a.v, b.v));
  const __m128 cd = _mm_add_ps(_mm_unpacklo_ps(c.v, d.v), _mm_unpackhi_ps(c.v, d.v));
  return {_mm_add_ps(_mm_movelh_ps(ab, cd), _mm_movehl_ps(cd, ab))};
}
#else
struct F4 {
  float v[4];
  static F4 Splat(float x) { return {{x, x, x, x}}; }
};
inline uint32_t FB(float x) {
  uint32_t u;
  std::memcpy(&u, &x, 4);
  return u;
}
inline float BF(uint32_t u) {
  float x;
  std::memcpy(&x, &u, 4);
  return x;
}
template <typename Fn>
inline F4 Map(F4 a, F4 b, Fn fn) {
  F4 r;
  for (int i = 0; i < 4; ++i) r.v[i] = fn(a.v[i], b.v[i]);
  return r;
}
inline float MaskOf(bool c) { return BF(c ? 0xffffffffu : 0u); }
inline F4 Set1(float x) { return {{x, x, x, x}}; }
inline F4 Make4(float a, float b, float c, float d) { return {{a, b, c, d}}; }
inline F4 Sqrt(F4 a) {
  return {{std::sqrt(a.v[0]), std::sqrt(a.v[1]), std::sqrt(a.v[2]), std::sqrt(a.v[3])}};
}
inline F4 Load(const float* p) {
  F4 r;
  std::memcpy(r.v, p, 16);
  return r;
}
inline void Store(float* p, F4 a) { std::memcpy(p, a.v, 16); }
inline F4 LoadI(const int32_t* p) {
  F4 r;
  std::memcpy(r.v, p, 16);
  return r;
}
inline void StoreI(int32_t* p, F4 a) { std::memcpy(p, a.v, 16); }
inline F4 SetI(int32_t k) {
  float x;
  std::memcpy(&x, &k, 4);
  return Set1(x);
}
inline F4 SubI(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return BF(FB(x) - FB(y)); });
}
inline F4 operator+(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return x + y; });
}
inline F4 operator-(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return x - y; });
}
inline F4 operator*(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return x * y; });
}
inline F4 operator/(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return x / y; });
}
inline F4 Min(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return x < y ? x : y; });
}
inline F4 Max(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return x > y ? x : y; });
}
inline F4 Less(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return MaskOf(x < y); });
}
inline F4 LessEq(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return MaskOf(x <= y); });
}
inline F4 GreaterEq(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return MaskOf(x >= y); });
}
inline F4 GreaterI(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) {
    int32_t i, j;
    std::memcpy(&i, &x, 4);
    std::memcpy(&j, &y, 4);
    return MaskOf(i > j);
  });
}
inline F4 And(F4 m, F4 a) {
  return Map(m, a, [](float x, float y) { return BF(FB(x) & FB(y)); });
}
inline F4 AndNot(F4 m, F4 a) {
  return Map(m, a, [](float x, float y) { return BF(~FB(x) & FB(y)); });
}
inline F4 Or(F4 a, F4 b) {
  return Map(a, b, [](float x, float y) { return BF(FB(x) | FB(y)); });
}
inline F4 Select(F4 m, F4 a, F4 b) { return Or(And(m, a), AndNot(m, b)); }
inline int Bits(F4 m) {
  int b = 0;
  for (int i = 0; i < 4; ++i) b |= static_cast<int>(FB(m.v[i]) >> 31) << i;
  return b;
}
inline F4 Ramp() { return {{0.0f, 1.0f, 2.0f, 3.0f}}; }
inline F4 ScalePow2(F4 p, F4 t, F4 magic) {
  return Map(p, t, [&](float x, float y) {
    const uint32_t n = FB(y) - FB(magic.v[0]);
    return BF(FB(x) + (n << 23));
  });
}
inline F4 Sum4(F4 a, F4 b, F4 c, F4 d) {
  const auto h = [](const F4& x) { return (x.v[0] + x.v[2]) + (x.v[1] + x.v[3]); };
  return {{h(a), h(b), h(c), h(d)}};
}
#endif

inline F4 Fold(F4 a) { return a; }

#if defined(__AVX2__)
// ---- Eight float lanes (AVX2; no FMA, so every lane rounds exactly like F4). ----
struct F8 {
  __m256 v;
  static F8 Splat(float x) { return {_mm256_set1_ps(x)}; }
};
inline F8 Load8(const float* p) { return {_mm256_loadu_ps(p)}; }
inline F8 Sqrt(F8 a) { return {_mm256_sqrt_ps(a.v)}; }
inline void Store(float* p, F8 a) { _mm256_storeu_ps(p, a.v); }
inline F8 LoadI8(const int32_t* p) {
  return {_mm256_castsi256_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p)))};
}
inline void StoreI(int32_t* p, F8 a) {
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), _mm256_castps_si256(a.v));
}
inline F8 SetI8(int32_t k) { return {_mm256_castsi256_ps(_mm256_set1_epi32(k))}; }
inline F8 SubI(F8 a, F8 b) {
  return {
      _mm256_castsi256_ps(_mm256_sub_epi32(_mm256_castps_si256(a.v), _mm256_castps_si256(b.v)))};
}
inline F8 operator+(F8 a, F8 b) { return {_mm256_add_ps(a.v, b.v)}; }
inline F8 operator-(F8 a, F8 b) { return {_mm256_sub_ps(a.v, b.v)}; }
inline F8 operator*(F8 a, F8 b) { return {_mm256_mul_ps(a.v, b.v)}; }
inline F8 operator/(F8 a, F8 b) { return {_mm256_div_ps(a.v, b.v)}; }
inline F8 Min(F8 a, F8 b) { return {_mm256_min_ps(a.v, b.v)}; }
inline F8 Max(F8 a, F8 b) { return {_mm256_max_ps(a.v, b.v)}; }
inline F8 Less(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_LT_OS)}; }
inline F8 LessEq(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_LE_OS)}; }
inline F8 GreaterEq(F8 a, F8 b) { return {_mm256_cmp_ps(a.v, b.v, _CMP_GE_OS)}; }
inline F8 GreaterI(F8 a, F8 b) {
  return {
      _mm256_castsi256_ps(_mm256_cmpgt_epi32(_mm256_castps_si256(a.v), _mm256_castps_si256(b.v)))};
}
inline F8 And(F8 m, F8 a) { return {_mm256_and_ps(m.v, a.v)}; }
inline F8 AndNot(F8 m, F8 a) { return {_mm256_andnot_ps(m.v, a.v)}; }
inline F8 Or(F8 a, F8 b) { return {_mm256_or_ps(a.v, b.v)}; }
// A blend instead of and/andnot/or: one instruction, same bits.
inline F8 Select(F8 m, F8 a, F8 b) { return {_mm256_blendv_ps(b.v, a.v, m.v)}; }
inline int Bits(F8 m) { return _mm256_movemask_ps(m.v); }
inline F8 Ramp8() { return {_mm256_set_ps(7.0f, 6.0f, 5.0f, 4.0f, 3.0f, 2.0f, 1.0f, 0.0f)}; }
inline F8 ScalePow2(F8 p, F8 t, F8 magic) {
  const __m256i n = _mm256_sub_epi32(_mm256_castps_si256(t.v), _mm256_castps_si256(magic.v));
  return {
      _mm256_castsi256_ps(_mm256_add_epi32(_mm256_castps_si256(p.v), _mm256_slli_epi32(n, 23)))};
}
// Lanes i and i + 4 added: four lanes whose total is the total of a.
inline F4 Fold(F8 a) {
  return {_mm_add_ps(_mm256_castps256_ps128(a.v), _mm256_extractf128_ps(a.v, 1))};
}
#endif

// Set lanes of a lane mask of up to 8 bits (a table: without -mpopcnt the builtin is a library
// call).
inline int PopCount(int bits) {
  static constexpr int kCount[16] = {0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4};
  return kCount[bits & 15] + kCount[(bits >> 4) & 15];
}

// exp(x): x = n ln2 + r with |r| <= ln2 / 2 (Cody-Waite split of ln2), exp(r) by its Taylor
// polynomial of degree 6 (truncation below 2 ulp), times 2^n through the exponent bits. The same
// operations in the same order for any lane count, so F4 and F8 agree bit for bit.
template <typename V>
inline V ExpV(V x) {
  x = Min(Max(x, V::Splat(-86.0f)), V::Splat(88.0f));
  const V magic = V::Splat(12582912.0f);  // 1.5 * 2^23: adding it rounds to an integer
  const V t = x * V::Splat(1.44269504f) + magic;
  const V n = t - magic;
  V r = x - n * V::Splat(0.693359375f);
  r = r - n * V::Splat(-2.12194440e-4f);
  V p = V::Splat(1.0f / 720.0f);
  p = p * r + V::Splat(1.0f / 120.0f);
  p = p * r + V::Splat(1.0f / 24.0f);
  p = p * r + V::Splat(1.0f / 6.0f);
  p = p * r + V::Splat(0.5f);
  p = p * r + V::Splat(1.0f);
  p = p * r + V::Splat(1.0f);
  return ScalePow2(p, t, magic);
}
inline F4 Exp4(F4 x) { return ExpV(x); }

}  // namespace
}  // namespace nsl::gsmap
