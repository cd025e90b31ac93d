// Internal: the one source of the SGM kernels. Included by sgm_kernels_{scalar,sse2,avx2}.cc,
// each defining NSL_SGM_NS (a namespace of its own, so that nothing compiled with AVX2 flags can
// be picked by the linker for another kernel set) and NSL_SGM_VEC (0 scalar, 1 SSE2, 2 AVX2,
// 3 AVX-512BW: 64 disparities per register, so it runs disparity counts that are a multiple of 64
// and hands the others to the AVX2 set).
// No header guard on purpose; no std:: templates inside (they would be shared across the sets).

#include <cstddef>
#include <cstdint>
#include <cstring>

#include "sgm_kernels.h"

#if NSL_SGM_VEC >= 2
#include <immintrin.h>
#elif NSL_SGM_VEC == 1
#include <emmintrin.h>
#endif

namespace nsl::depth::kernels::NSL_SGM_NS {
namespace {

inline int MinI(int a, int b) { return a < b ? a : b; }

// For the helpers on the critical path of a pass (an out-of-line call spills the registers).
#define NSL_SGM_INLINE __attribute__((always_inline)) inline

// ---- one register of unsigned bytes ------------------------------------------------------------
#if NSL_SGM_VEC == 3
// The AVX2 four-register horizontal minimum (bytes), shared by the AVX-512 reductions.
NSL_SGM_INLINE void HMin4x256(const __m256i* v, uint8_t* out) {
  const __m256i a = _mm256_min_epu8(_mm256_permute2x128_si256(v[0], v[1], 0x20),
                                    _mm256_permute2x128_si256(v[0], v[1], 0x31));
  const __m256i b = _mm256_min_epu8(_mm256_permute2x128_si256(v[2], v[3], 0x20),
                                    _mm256_permute2x128_si256(v[2], v[3], 0x31));
  __m256i c = _mm256_min_epu8(_mm256_unpacklo_epi64(a, b), _mm256_unpackhi_epi64(a, b));
  c = _mm256_min_epu8(c, _mm256_srli_epi64(c, 32));
  c = _mm256_min_epu8(c, _mm256_srli_epi64(c, 16));
  c = _mm256_min_epu8(c, _mm256_srli_epi64(c, 8));
  const __m128i lo = _mm256_castsi256_si128(c), hi = _mm256_extracti128_si256(c, 1);
  out[0] = static_cast<uint8_t>(_mm_cvtsi128_si32(lo) & 0xFF);
  out[1] = static_cast<uint8_t>(_mm_cvtsi128_si32(hi) & 0xFF);
  out[2] = static_cast<uint8_t>(_mm_extract_epi8(lo, 8));
  out[3] = static_cast<uint8_t>(_mm_extract_epi8(hi, 8));
}
// The byte minimum of the two 256-bit halves (a half swap: GCC 12's 256-bit extract warns).
NSL_SGM_INLINE __m256i Halves(__m512i v) {
  return _mm512_castsi512_si256(_mm512_min_epu8(v, _mm512_shuffle_i64x2(v, v, 0x4E)));
}

struct V {
  __m512i r;
  static constexpr int kLanes = 64;
  static V Load(const uint8_t* p) { return {_mm512_loadu_si512(p)}; }
  static void Store(uint8_t* p, V v) { _mm512_storeu_si512(p, v.r); }
  static V Set1(uint8_t x) { return {_mm512_set1_epi8(static_cast<char>(x))}; }
  static V Zero() { return {_mm512_setzero_si512()}; }
  static V FirstLane() { return {_mm512_maskz_set1_epi8(__mmask64{1}, -1)}; }
  static V LastLane() { return {_mm512_maskz_set1_epi8(__mmask64{1} << 63, -1)}; }
  static V AddSat(V a, V b) { return {_mm512_adds_epu8(a.r, b.r)}; }
  static V Add(V a, V b) { return {_mm512_add_epi8(a.r, b.r)}; }
  static V Sub(V a, V b) { return {_mm512_sub_epi8(a.r, b.r)}; }
  static V SubSat(V a, V b) { return {_mm512_subs_epu8(a.r, b.r)}; }
  static V And(V a, V b) { return {_mm512_and_si512(a.r, b.r)}; }
  static V Shr4(V v) { return {_mm512_and_si512(_mm512_srli_epi16(v.r, 4), _mm512_set1_epi8(15))}; }
  static V Shl2(V v) { return {_mm512_slli_epi16(v.r, 2)}; }  // bytes < 64 only
  static V Min(V a, V b) { return {_mm512_min_epu8(a.r, b.r)}; }
  static V Or(V a, V b) { return {_mm512_or_si512(a.r, b.r)}; }
  static V Xor(V a, V b) { return {_mm512_xor_si512(a.r, b.r)}; }
  // As the AVX2 ones: a 128-bit lane shift across the registers (valignd), then the byte shift
  // inside each 128-bit lane (vpalignr).
  static V Up(V cur, V prev) {
    return {_mm512_alignr_epi8(cur.r, _mm512_alignr_epi32(cur.r, prev.r, 12), 15)};
  }
  static V Down(V cur, V next) {
    return {_mm512_alignr_epi8(_mm512_alignr_epi32(next.r, cur.r, 4), cur.r, 1)};
  }
  NSL_SGM_INLINE static uint8_t HMin(V v) {
    const __m256i h = Halves(v.r);
    __m128i m = _mm_min_epu8(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 8));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 4));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 2));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 1));
    return static_cast<uint8_t>(_mm_cvtsi128_si32(m) & 0xFF);
  }
  NSL_SGM_INLINE static void HMinN(const V* v, int n, uint8_t* out) {
    if (n != 4) {
      for (int i = 0; i < n; ++i) out[i] = HMin(v[i]);
      return;
    }
    const __m256i h[4] = {Halves(v[0].r), Halves(v[1].r), Halves(v[2].r), Halves(v[3].r)};
    HMin4x256(h, out);
  }
  // As the AVX2 StoreSum: the multiply-add leaves k 0-7, 16-23, 32-39, 48-55 in the low
  // register and k 8-15, 24-31, 40-47, 56-63 in the high one; partial sums stay so.
  NSL_SGM_INLINE static void StoreSum(uint16_t* dst, const V* v, int n, const uint16_t* add) {
    const __m512i ones = _mm512_set1_epi8(1);
    __m512i lo = _mm512_maddubs_epi16(_mm512_unpacklo_epi8(v[0].r, v[1].r), ones);
    __m512i hi = _mm512_maddubs_epi16(_mm512_unpackhi_epi8(v[0].r, v[1].r), ones);
    for (int i = 2; i < n; i += 2) {
      lo = _mm512_add_epi16(lo,
                            _mm512_maddubs_epi16(_mm512_unpacklo_epi8(v[i].r, v[i + 1].r), ones));
      hi = _mm512_add_epi16(hi,
                            _mm512_maddubs_epi16(_mm512_unpackhi_epi8(v[i].r, v[i + 1].r), ones));
    }
    if (add == nullptr) {
      _mm512_storeu_si512(dst, lo);
      _mm512_storeu_si512(dst + 32, hi);
      return;
    }
    lo = _mm512_add_epi16(lo, _mm512_loadu_si512(add));
    hi = _mm512_add_epi16(hi, _mm512_loadu_si512(add + 32));
    const __m512i first = _mm512_setr_epi64(0, 1, 8, 9, 2, 3, 10, 11);
    const __m512i second = _mm512_setr_epi64(4, 5, 12, 13, 6, 7, 14, 15);
    _mm512_storeu_si512(dst, _mm512_permutex2var_epi64(lo, first, hi));
    _mm512_storeu_si512(dst + 32, _mm512_permutex2var_epi64(lo, second, hi));
  }
};
#elif NSL_SGM_VEC == 2
struct V {
  __m256i r;
  static constexpr int kLanes = 32;
  static V Load(const uint8_t* p) {
    return {_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))};
  }
  static void Store(uint8_t* p, V v) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), v.r); }
  static V Set1(uint8_t x) { return {_mm256_set1_epi8(static_cast<char>(x))}; }
  static V Zero() { return {_mm256_setzero_si256()}; }
  static V FirstLane() {
    return {_mm256_setr_epi8(-1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                             0, 0, 0, 0, 0, 0, 0, 0, 0)};
  }
  static V LastLane() {
    return {_mm256_setr_epi8(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                             0, 0, 0, 0, 0, 0, 0, -1)};
  }
  static V AddSat(V a, V b) { return {_mm256_adds_epu8(a.r, b.r)}; }
  static V Add(V a, V b) { return {_mm256_add_epi8(a.r, b.r)}; }
  static V Sub(V a, V b) { return {_mm256_sub_epi8(a.r, b.r)}; }
  static V SubSat(V a, V b) { return {_mm256_subs_epu8(a.r, b.r)}; }
  static V And(V a, V b) { return {_mm256_and_si256(a.r, b.r)}; }
  static V Shr4(V v) { return {_mm256_and_si256(_mm256_srli_epi16(v.r, 4), _mm256_set1_epi8(15))}; }
  static V Shl2(V v) { return {_mm256_slli_epi16(v.r, 2)}; }  // bytes < 64 only
  static V Min(V a, V b) { return {_mm256_min_epu8(a.r, b.r)}; }
  static V Or(V a, V b) { return {_mm256_or_si256(a.r, b.r)}; }
  static V Xor(V a, V b) { return {_mm256_xor_si256(a.r, b.r)}; }
  // Up(cur, prev): lane i = cur[i - 1], lane 0 = prev's last lane; Down(cur, next): lane i =
  // cur[i + 1], the last lane = next's first lane (a row of registers shifted by one lane).
  static V Up(V cur, V prev) {
    return {_mm256_alignr_epi8(cur.r, _mm256_permute2x128_si256(cur.r, prev.r, 0x03), 15)};
  }
  static V Down(V cur, V next) {
    return {_mm256_alignr_epi8(_mm256_permute2x128_si256(cur.r, next.r, 0x21), cur.r, 1)};
  }
  NSL_SGM_INLINE static uint8_t HMin(V v) {
    __m128i m = _mm_min_epu8(_mm256_castsi256_si128(v.r), _mm256_extracti128_si256(v.r, 1));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 8));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 4));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 2));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 1));
    return static_cast<uint8_t>(_mm_cvtsi128_si32(m) & 0xFF);
  }
  // out[i] = HMin(v[i]) for i < n, four registers reduced together.
  NSL_SGM_INLINE static void HMinN(const V* v, int n, uint8_t* out) {
    if (n != 4) {
      for (int i = 0; i < n; ++i) out[i] = HMin(v[i]);
      return;
    }
    const __m256i a = _mm256_min_epu8(_mm256_permute2x128_si256(v[0].r, v[1].r, 0x20),
                                      _mm256_permute2x128_si256(v[0].r, v[1].r, 0x31));
    const __m256i b = _mm256_min_epu8(_mm256_permute2x128_si256(v[2].r, v[3].r, 0x20),
                                      _mm256_permute2x128_si256(v[2].r, v[3].r, 0x31));
    __m256i c = _mm256_min_epu8(_mm256_unpacklo_epi64(a, b), _mm256_unpackhi_epi64(a, b));
    c = _mm256_min_epu8(c, _mm256_srli_epi64(c, 32));
    c = _mm256_min_epu8(c, _mm256_srli_epi64(c, 16));
    c = _mm256_min_epu8(c, _mm256_srli_epi64(c, 8));
    // Byte 0: v[0], 8: v[2], 16: v[1], 24: v[3].
    const __m128i lo = _mm256_castsi256_si128(c), hi = _mm256_extracti128_si256(c, 1);
    out[0] = static_cast<uint8_t>(_mm_cvtsi128_si32(lo) & 0xFF);
    out[1] = static_cast<uint8_t>(_mm_cvtsi128_si32(hi) & 0xFF);
    out[2] = static_cast<uint8_t>(_mm_extract_epi8(lo, 8));
    out[3] = static_cast<uint8_t>(_mm_extract_epi8(hi, 8));
  }
  static V Popcount(V v) {
    const __m256i lut = _mm256_setr_epi8(0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2,
                                         1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4);
    const __m256i low = _mm256_set1_epi8(0x0F);
    const __m256i lo = _mm256_and_si256(v.r, low);
    const __m256i hi = _mm256_and_si256(_mm256_srli_epi16(v.r, 4), low);
    return {_mm256_add_epi8(_mm256_shuffle_epi8(lut, lo), _mm256_shuffle_epi8(lut, hi))};
  }
  // dst[0..kLanes) = sum of the n registers (n even), widened to 16 bits, plus add[0..kLanes).
  // Pairs of registers are interleaved and summed by one multiply-add each, which leaves the
  // 16-bit sums in a lane-permuted order (k 0-7, 16-23 | 8-15, 24-31). A partial sum (add ==
  // nullptr, it goes to a slot) stays permuted; a final one (add = such a slot) is put back in
  // natural order.
  NSL_SGM_INLINE static void StoreSum(uint16_t* dst, const V* v, int n, const uint16_t* add) {
    const __m256i ones = _mm256_set1_epi8(1);
    __m256i lo = _mm256_maddubs_epi16(_mm256_unpacklo_epi8(v[0].r, v[1].r), ones);
    __m256i hi = _mm256_maddubs_epi16(_mm256_unpackhi_epi8(v[0].r, v[1].r), ones);
    for (int i = 2; i < n; i += 2) {
      lo = _mm256_add_epi16(lo,
                            _mm256_maddubs_epi16(_mm256_unpacklo_epi8(v[i].r, v[i + 1].r), ones));
      hi = _mm256_add_epi16(hi,
                            _mm256_maddubs_epi16(_mm256_unpackhi_epi8(v[i].r, v[i + 1].r), ones));
    }
    if (add == nullptr) {
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst), lo);
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + 16), hi);
      return;
    }
    lo = _mm256_add_epi16(lo, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(add)));
    hi = _mm256_add_epi16(hi, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(add + 16)));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst), _mm256_permute2x128_si256(lo, hi, 0x20));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(dst + 16),
                        _mm256_permute2x128_si256(lo, hi, 0x31));
  }
};
#elif NSL_SGM_VEC == 1
struct V {
  __m128i r;
  static constexpr int kLanes = 16;
  static V Load(const uint8_t* p) { return {_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))}; }
  static void Store(uint8_t* p, V v) { _mm_storeu_si128(reinterpret_cast<__m128i*>(p), v.r); }
  static V Set1(uint8_t x) { return {_mm_set1_epi8(static_cast<char>(x))}; }
  static V Zero() { return {_mm_setzero_si128()}; }
  static V FirstLane() { return {_mm_setr_epi8(-1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)}; }
  static V LastLane() { return {_mm_setr_epi8(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, -1)}; }
  static V AddSat(V a, V b) { return {_mm_adds_epu8(a.r, b.r)}; }
  static V Add(V a, V b) { return {_mm_add_epi8(a.r, b.r)}; }
  static V Sub(V a, V b) { return {_mm_sub_epi8(a.r, b.r)}; }
  static V SubSat(V a, V b) { return {_mm_subs_epu8(a.r, b.r)}; }
  static V And(V a, V b) { return {_mm_and_si128(a.r, b.r)}; }
  static V Shr4(V v) { return {_mm_and_si128(_mm_srli_epi16(v.r, 4), _mm_set1_epi8(15))}; }
  static V Shl2(V v) { return {_mm_slli_epi16(v.r, 2)}; }  // bytes < 64 only
  static V Min(V a, V b) { return {_mm_min_epu8(a.r, b.r)}; }
  static V Or(V a, V b) { return {_mm_or_si128(a.r, b.r)}; }
  static V Xor(V a, V b) { return {_mm_xor_si128(a.r, b.r)}; }
  static V Shl4(V v) { return {_mm_slli_epi16(v.r, 4)}; }  // bytes < 16 only
  static V Up(V cur, V prev) {
    return {_mm_or_si128(_mm_slli_si128(cur.r, 1), _mm_srli_si128(prev.r, 15))};
  }
  static V Down(V cur, V next) {
    return {_mm_or_si128(_mm_srli_si128(cur.r, 1), _mm_slli_si128(next.r, 15))};
  }
  NSL_SGM_INLINE static uint8_t HMin(V v) {
    __m128i m = _mm_min_epu8(v.r, _mm_srli_si128(v.r, 8));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 4));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 2));
    m = _mm_min_epu8(m, _mm_srli_si128(m, 1));
    return static_cast<uint8_t>(_mm_cvtsi128_si32(m) & 0xFF);
  }
  NSL_SGM_INLINE static void HMinN(const V* v, int n, uint8_t* out) {
    for (int i = 0; i < n; ++i) out[i] = HMin(v[i]);
  }
  static V Popcount(V v) {  // SWAR on bytes (SSE2 has no byte shuffle)
    const __m128i m1 = _mm_set1_epi8(0x55), m2 = _mm_set1_epi8(0x33), m4 = _mm_set1_epi8(0x0F);
    __m128i x = _mm_sub_epi8(v.r, _mm_and_si128(_mm_srli_epi16(v.r, 1), m1));
    x = _mm_add_epi8(_mm_and_si128(x, m2), _mm_and_si128(_mm_srli_epi16(x, 2), m2));
    return {_mm_and_si128(_mm_add_epi8(x, _mm_srli_epi16(x, 4)), m4)};
  }
  NSL_SGM_INLINE static void StoreSum(uint16_t* dst, const V* v, int n, const uint16_t* add) {
    const __m128i z = _mm_setzero_si128();
    __m128i lo = _mm_unpacklo_epi8(v[0].r, z), hi = _mm_unpackhi_epi8(v[0].r, z);
    if (add != nullptr) {
      lo = _mm_add_epi16(lo, _mm_loadu_si128(reinterpret_cast<const __m128i*>(add)));
      hi = _mm_add_epi16(hi, _mm_loadu_si128(reinterpret_cast<const __m128i*>(add + 8)));
    }
    for (int i = 1; i < n; ++i) {
      lo = _mm_add_epi16(lo, _mm_unpacklo_epi8(v[i].r, z));
      hi = _mm_add_epi16(hi, _mm_unpackhi_epi8(v[i].r, z));
    }
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst), lo);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + 8), hi);
  }
};
#else
struct V {  // one lane: the reference semantics of every operation
  uint8_t r;
  static constexpr int kLanes = 1;
  static V Load(const uint8_t* p) { return {*p}; }
  static void Store(uint8_t* p, V v) { *p = v.r; }
  static V Set1(uint8_t x) { return {x}; }
  static V Zero() { return {0}; }
  static V FirstLane() { return {255}; }
  static V LastLane() { return {255}; }
  static V AddSat(V a, V b) { return {static_cast<uint8_t>(MinI(a.r + b.r, 255))}; }
  static V Add(V a, V b) { return {static_cast<uint8_t>(a.r + b.r)}; }
  static V Sub(V a, V b) { return {static_cast<uint8_t>(a.r - b.r)}; }
  static V SubSat(V a, V b) { return {static_cast<uint8_t>(a.r > b.r ? a.r - b.r : 0)}; }
  static V And(V a, V b) { return {static_cast<uint8_t>(a.r & b.r)}; }
  static V Shr4(V v) { return {static_cast<uint8_t>(v.r >> 4)}; }
  static V Shl2(V v) { return {static_cast<uint8_t>(v.r << 2)}; }
  static V Min(V a, V b) { return {a.r < b.r ? a.r : b.r}; }
  static V Or(V a, V b) { return {static_cast<uint8_t>(a.r | b.r)}; }
  static V Xor(V a, V b) { return {static_cast<uint8_t>(a.r ^ b.r)}; }
  static V Shl4(V v) { return {static_cast<uint8_t>(v.r << 4)}; }
  static V Up(V, V prev) { return prev; }
  static V Down(V, V next) { return next; }
  NSL_SGM_INLINE static uint8_t HMin(V v) { return v.r; }
  NSL_SGM_INLINE static void HMinN(const V* v, int n, uint8_t* out) {
    for (int i = 0; i < n; ++i) out[i] = HMin(v[i]);
  }
  static V Popcount(V v) { return {static_cast<uint8_t>(__builtin_popcount(v.r))}; }
  NSL_SGM_INLINE static void StoreSum(uint16_t* dst, const V* v, int n, const uint16_t* add) {
    int s = add != nullptr ? *add : 0;
    for (int i = 0; i < n; ++i) s += v[i].r;
    *dst = static_cast<uint16_t>(s);
  }
};
#endif

// ---- one register of 16-bit lanes (winner-take-all; every value is < 0x7FFF) ------------------
#if NSL_SGM_VEC == 3
struct W {
  __m512i r;
  static constexpr int kLanes = 32;
  static W Load(const uint16_t* p) { return {_mm512_loadu_si512(p)}; }
  static void Store(uint16_t* p, W v) { _mm512_storeu_si512(p, v.r); }
  static W Set1(int x) { return {_mm512_set1_epi16(static_cast<short>(x))}; }
  static W Min(W a, W b) { return {_mm512_min_epi16(a.r, b.r)}; }
  static W Or(W a, W b) { return {_mm512_or_si512(a.r, b.r)}; }
  // The first lane where a == b, -1 if none.
  static int FirstEq(W a, W b) {
    const auto m = static_cast<unsigned>(_mm512_cmpeq_epi16_mask(a.r, b.r));
    return m != 0 ? __builtin_ctz(m) : -1;
  }
  // Lane i = cur[i - 1], lane 0 = prev's last lane; Last: the last lane.
  static W ShiftUp(W cur, W prev) {
    return {_mm512_alignr_epi8(cur.r, _mm512_alignr_epi32(cur.r, prev.r, 12), 14)};
  }
  static uint16_t Last(W v) {
    return static_cast<uint16_t>(_mm_extract_epi16(_mm512_extracti32x4_epi32(v.r, 3), 7));
  }
  static uint16_t HMin(W v) {
    const __m256i h =
        _mm512_castsi512_si256(_mm512_min_epu16(v.r, _mm512_shuffle_i64x2(v.r, v.r, 0x4E)));
    const __m128i m = _mm_min_epu16(_mm256_castsi256_si128(h), _mm256_extracti128_si256(h, 1));
    return static_cast<uint16_t>(_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF);
  }
};
#elif NSL_SGM_VEC == 2
struct W {
  __m256i r;
  static constexpr int kLanes = 16;
  static W Load(const uint16_t* p) {
    return {_mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))};
  }
  static void Store(uint16_t* p, W v) { _mm256_storeu_si256(reinterpret_cast<__m256i*>(p), v.r); }
  static W Set1(int x) { return {_mm256_set1_epi16(static_cast<short>(x))}; }
  static W Iota() {
    return {_mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15)};
  }
  static W Min(W a, W b) { return {_mm256_min_epi16(a.r, b.r)}; }
  static W Add(W a, W b) { return {_mm256_add_epi16(a.r, b.r)}; }
  static W Or(W a, W b) { return {_mm256_or_si256(a.r, b.r)}; }
  static W And(W a, W b) { return {_mm256_and_si256(a.r, b.r)}; }
  static W Gt(W a, W b) { return {_mm256_cmpgt_epi16(a.r, b.r)}; }
  // Two bits per lane where a == b (lane i at bits 2i, 2i + 1).
  static unsigned EqMask(W a, W b) {
    return static_cast<unsigned>(_mm256_movemask_epi8(_mm256_cmpeq_epi16(a.r, b.r)));
  }
  static int FirstEq(W a, W b) {
    const unsigned m = EqMask(a, b);
    return m != 0 ? __builtin_ctz(m) / 2 : -1;
  }
  static W ShiftUp(W cur, W prev) {
    return {_mm256_alignr_epi8(cur.r, _mm256_permute2x128_si256(cur.r, prev.r, 0x03), 14)};
  }
  static uint16_t Last(W v) { return static_cast<uint16_t>(_mm256_extract_epi16(v.r, 15)); }
  static uint16_t HMin(W v) {
    const __m128i m = _mm_min_epu16(_mm256_castsi256_si128(v.r), _mm256_extracti128_si256(v.r, 1));
    return static_cast<uint16_t>(_mm_cvtsi128_si32(_mm_minpos_epu16(m)) & 0xFFFF);
  }
};
#elif NSL_SGM_VEC == 1
struct W {
  __m128i r;
  static constexpr int kLanes = 8;
  static W Load(const uint16_t* p) {
    return {_mm_loadu_si128(reinterpret_cast<const __m128i*>(p))};
  }
  static void Store(uint16_t* p, W v) { _mm_storeu_si128(reinterpret_cast<__m128i*>(p), v.r); }
  static W Set1(int x) { return {_mm_set1_epi16(static_cast<short>(x))}; }
  static W Iota() { return {_mm_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7)}; }
  static W Min(W a, W b) { return {_mm_min_epi16(a.r, b.r)}; }
  static W Add(W a, W b) { return {_mm_add_epi16(a.r, b.r)}; }
  static W Or(W a, W b) { return {_mm_or_si128(a.r, b.r)}; }
  static W And(W a, W b) { return {_mm_and_si128(a.r, b.r)}; }
  static W Gt(W a, W b) { return {_mm_cmpgt_epi16(a.r, b.r)}; }
  static unsigned EqMask(W a, W b) {
    return static_cast<unsigned>(_mm_movemask_epi8(_mm_cmpeq_epi16(a.r, b.r)));
  }
  static int FirstEq(W a, W b) {
    const unsigned m = EqMask(a, b);
    return m != 0 ? __builtin_ctz(m) / 2 : -1;
  }
  static W ShiftUp(W cur, W prev) {
    return {_mm_or_si128(_mm_slli_si128(cur.r, 2), _mm_srli_si128(prev.r, 14))};
  }
  static uint16_t Last(W v) { return static_cast<uint16_t>(_mm_extract_epi16(v.r, 7)); }
  static uint16_t HMin(W v) {
    __m128i m = _mm_min_epi16(v.r, _mm_srli_si128(v.r, 8));
    m = _mm_min_epi16(m, _mm_srli_si128(m, 4));
    m = _mm_min_epi16(m, _mm_srli_si128(m, 2));
    return static_cast<uint16_t>(_mm_cvtsi128_si32(m) & 0xFFFF);
  }
};
#else
struct W {
  int16_t r;
  static constexpr int kLanes = 1;
  static W Load(const uint16_t* p) { return {static_cast<int16_t>(*p)}; }
  static void Store(uint16_t* p, W v) { *p = static_cast<uint16_t>(v.r); }
  static W Set1(int x) { return {static_cast<int16_t>(x)}; }
  static W Iota() { return {0}; }
  static W Min(W a, W b) { return {a.r < b.r ? a.r : b.r}; }
  static W Add(W a, W b) { return {static_cast<int16_t>(a.r + b.r)}; }
  static W Or(W a, W b) { return {static_cast<int16_t>(a.r | b.r)}; }
  static W And(W a, W b) { return {static_cast<int16_t>(a.r & b.r)}; }
  static W Gt(W a, W b) { return {static_cast<int16_t>(a.r > b.r ? -1 : 0)}; }
  static unsigned EqMask(W a, W b) { return a.r == b.r ? 3u : 0u; }
  static int FirstEq(W a, W b) { return a.r == b.r ? 0 : -1; }
  static W ShiftUp(W, W prev) { return prev; }
  static uint16_t Last(W v) { return static_cast<uint16_t>(v.r); }
  static uint16_t HMin(W v) { return static_cast<uint16_t>(v.r); }
};
#endif

// ---- census ------------------------------------------------------------------------------------
// Byte planes of the census codes of one row: plane b (at planes + b * plane_stride) holds bits
// 8b..8b+7 of every pixel's code; bit i = row[x + off_a[i]] < row[x + off_b[i]].
// kCentre: every off_b is 0 (the full census compares against the centre pixel).
template <bool kCentre>
void CensusRowT(const uint8_t* row, int width, const int* off_a, const int* off_b, int bits,
                bool times4, uint8_t* planes, size_t plane_stride) {
  const V one = V::Set1(1), low = V::Set1(15);
  for (int b = 0; b * 8 < bits; ++b) {
    uint8_t* lo = planes + static_cast<size_t>(2 * b) * plane_stride;
    uint8_t* hi = lo + plane_stride;
    const int n = MinI(8, bits - 8 * b);
    const int* oa = off_a + 8 * b;
    const int* ob = off_b + 8 * b;
    // Whole registers; the last one ends at the row's end (it may overlap the one before).
    for (int x0 = 0; x0 < width; x0 += V::kLanes) {
      const int x = x0 + V::kLanes <= width ? x0 : width - V::kLanes;
      const uint8_t* r = row + x;
      V acc = V::Zero();
      // acc = 2 acc + (a < b), the highest bit first.
      if (kCentre) {
        const V vb = V::Load(r);
        if (n == 8) {
#pragma GCC unroll 8
          for (int i = 7; i >= 0; --i)
            acc = V::Add(V::Add(acc, acc), V::Min(V::SubSat(vb, V::Load(r + oa[i])), one));
        } else {
          for (int i = n - 1; i >= 0; --i)
            acc = V::Add(V::Add(acc, acc), V::Min(V::SubSat(vb, V::Load(r + oa[i])), one));
        }
      } else {
        for (int i = n - 1; i >= 0; --i)
          acc = V::Add(V::Add(acc, acc),
                       V::Min(V::SubSat(V::Load(r + ob[i]), V::Load(r + oa[i])), one));
      }
      V l = V::And(acc, low), h = V::Shr4(acc);
      if (times4) {
        l = V::Shl2(l);
        h = V::Shl2(h);
      }
      V::Store(lo + x, l);
      V::Store(hi + x, h);
    }
  }
}

void CensusRow(const uint8_t* row, int width, const int* off_a, const int* off_b, int bits,
               bool times4, uint8_t* planes, size_t plane_stride) {
#if NSL_SGM_VEC == 3
  if (width < V::kLanes) {  // whole registers only
    ::nsl::depth::kernels::Avx2Kernels()->census_row(row, width, off_a, off_b, bits, times4, planes,
                                                     plane_stride);
    return;
  }
#endif
  bool centre = true;
  for (int i = 0; i < bits; ++i) centre = centre && off_b[i] == 0;
  if (centre) {
    CensusRowT<true>(row, width, off_a, off_b, bits, times4, planes, plane_stride);
  } else {
    CensusRowT<false>(row, width, off_a, off_b, bits, times4, planes, plane_stride);
  }
}

// ---- matching cost -----------------------------------------------------------------------------
// cost[x * count + k] = popcount(left(x) ^ right(x - dmin - k)), or bits when x - dmin - k < 0.
// Both censuses come as nibble planes: byte plane b of the code is split into plane 2b (its low
// nibble) and 2b + 1 (its high nibble). left: stride width, each entry 4 * nibble; right: stride
// plane_stride, each entry the nibble, reversed: entry j holds the right code at column
// width - 1 - j (zero beyond the image). PL: the number of byte planes (loops unrolled).
#if NSL_SGM_VEC == 2
// Row v: popcount(i ^ v) for i = 0..15, in both 128-bit lanes (a byte-shuffle table).
struct NibbleLuts {
  alignas(32) uint8_t t[16][32];
};
constexpr NibbleLuts MakeNibbleLuts() {
  NibbleLuts l{};
  for (int v = 0; v < 16; ++v)
    for (int i = 0; i < 32; ++i) {
      const int x = (i & 15) ^ v;
      l.t[v][i] = static_cast<uint8_t>((x & 1) + ((x >> 1) & 1) + ((x >> 2) & 1) + ((x >> 3) & 1));
    }
  return l;
}
constexpr NibbleLuts kNibbleLuts = MakeNibbleLuts();

// One sweep over the row for the G byte planes from b0: per pixel, the left nibbles pick 2G
// tables (kept in registers for all its disparities) and the right nibbles index them; the sums
// are stored (kFirst) or added to the previous sweep's.
template <int G, bool kFirst>
void CostSweep(const Params& p, const uint8_t* left, const uint8_t* right_planes, int b0,
               uint8_t* cost) {
  const int count = p.count, w = p.width;
  const size_t ps = static_cast<size_t>(p.plane_stride);
  const uint8_t* base = &kNibbleLuts.t[0][0];
  const ptrdiff_t j0 = w - 1 + p.dmin;
  const uint8_t* rp[2 * G];
  for (int i = 0; i < 2 * G; ++i)
    rp[i] = right_planes + (2 * static_cast<size_t>(b0) + i) * ps + j0;
  // The left planes follow the right ones in one buffer (same stride): nibble i of left pixel x
  // at rp[i][to_left + x].
  const ptrdiff_t to_left = (left - right_planes) - j0;
  for (int x = 0; x < w; ++x) {
    __m256i t[2 * G];
    for (int i = 0; i < 2 * G; ++i)
      t[i] = _mm256_load_si256(
          reinterpret_cast<const __m256i*>(base + static_cast<size_t>(rp[i][to_left + x]) * 8));
    uint8_t* out = cost + static_cast<size_t>(x) * count;
    for (int k = 0; k < count; k += 32) {
      const ptrdiff_t o = k - x;
      __m256i a = _mm256_add_epi8(
          _mm256_shuffle_epi8(t[0],
                              _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rp[0] + o))),
          _mm256_shuffle_epi8(t[1],
                              _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rp[1] + o))));
      for (int i = 1; i < G; ++i)
        a = _mm256_add_epi8(
            a,
            _mm256_add_epi8(
                _mm256_shuffle_epi8(
                    t[2 * i], _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rp[2 * i] + o))),
                _mm256_shuffle_epi8(
                    t[2 * i + 1],
                    _mm256_loadu_si256(reinterpret_cast<const __m256i*>(rp[2 * i + 1] + o)))));
      if (!kFirst)
        a = _mm256_add_epi8(a, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(out + k)));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + k), a);
    }
  }
}
#endif

#if NSL_SGM_VEC == 3
// With AVX-512 BITALG: the codes as byte planes again (right: lo | hi << 4; left: the entries
// are 4 * nibble), built for the row into `bytes` (2 * planes * plane_stride), then per pixel
// and 64 disparities one xor and one byte popcount per byte plane.
template <int PL>
__attribute__((target("avx512bitalg"))) void CostRowBitalg(const Params& p, const uint8_t* left,
                                                           const uint8_t* right_planes,
                                                           uint8_t* cost, uint8_t* bytes) {
  const int w = p.width, count = p.count;
  const size_t ps = static_cast<size_t>(p.plane_stride);
  for (int b = 0; b < PL; ++b) {
    const uint8_t* rlo = right_planes + 2 * static_cast<size_t>(b) * ps;
    const uint8_t* llo = left + 2 * static_cast<size_t>(b) * ps;
    uint8_t* rout = bytes + static_cast<size_t>(b) * ps;
    uint8_t* lout = bytes + static_cast<size_t>(PL + b) * ps;
    // Nibbles (<= 15, or 4 * nibble <= 60) never carry across bytes in the 16-bit shifts.
    for (size_t j = 0; j < ps; j += 64) {
      _mm512_storeu_si512(rout + j,
                          _mm512_or_si512(_mm512_loadu_si512(rlo + j),
                                          _mm512_slli_epi16(_mm512_loadu_si512(rlo + ps + j), 4)));
      _mm512_storeu_si512(lout + j,
                          _mm512_or_si512(_mm512_srli_epi16(_mm512_loadu_si512(llo + j), 2),
                                          _mm512_slli_epi16(_mm512_loadu_si512(llo + ps + j), 2)));
    }
  }
  const ptrdiff_t j0 = w - 1 + p.dmin;
  for (int x = 0; x < w; ++x) {
    __m512i lb[PL];
    for (int b = 0; b < PL; ++b)
      lb[b] = _mm512_set1_epi8(static_cast<char>(bytes[static_cast<size_t>(PL + b) * ps + x]));
    uint8_t* out = cost + static_cast<size_t>(x) * count;
    const uint8_t* r = bytes + (j0 - x);
    for (int k = 0; k < count; k += 64) {
      __m512i acc = _mm512_popcnt_epi8(_mm512_xor_si512(_mm512_loadu_si512(r + k), lb[0]));
      for (int b = 1; b < PL; ++b)
        acc = _mm512_add_epi8(acc,
                              _mm512_popcnt_epi8(_mm512_xor_si512(
                                  _mm512_loadu_si512(r + static_cast<size_t>(b) * ps + k), lb[b])));
      _mm512_storeu_si512(out + k, acc);
    }
  }
  // Right pixels left of the image, as CostRowT.
  uint8_t outside[2 * 256];
  for (int i = 0; i < 256; ++i) {
    outside[i] = 0;
    outside[256 + i] = static_cast<uint8_t>(p.bits);
  }
  for (int x = 0; x < w && x < p.dmin + count - 1; ++x) {
    uint8_t* out = cost + static_cast<size_t>(x) * count;
    const int first_outside = x - p.dmin + 1 < 0 ? 0 : x - p.dmin + 1;
    const uint8_t* o = outside + 256 - first_outside;
    for (int k = 0; k < count; k += V::kLanes) {
      const V c = V::Load(out + k);
      V::Store(out + k, V::Add(c, V::SubSat(V::Load(o + k), c)));
    }
  }
}

bool HasBitalg() {
  static const bool has = __builtin_cpu_supports("avx512bitalg");
  return has;
}
#endif

#if NSL_SGM_VEC != 3
template <int PL>
void CostRowT(const Params& p, const uint8_t* left, const uint8_t* right_planes, uint8_t* cost) {
  const int count = p.count;
#if NSL_SGM_VEC == 2
  CostSweep<(PL < 4 ? PL : 4), true>(p, left, right_planes, 0, cost);
  if (PL > 4) CostSweep<(PL > 4 ? PL - 4 : 1), false>(p, left, right_planes, 4, cost);
#else
  const size_t ps = static_cast<size_t>(p.plane_stride);
  for (int x = 0; x < p.width; ++x) {
    uint8_t* out = cost + static_cast<size_t>(x) * count;
    const uint8_t* r = right_planes + (p.width - 1 - x + p.dmin);
    V lb[PL];
    for (int b = 0; b < PL; ++b)
      lb[b] = V::Set1(static_cast<uint8_t>((left[2 * b * ps + x] >> 2) |
                                           ((left[(2 * b + 1) * ps + x] >> 2) << 4)));
    for (int k = 0; k < count; k += V::kLanes) {
      V acc = V::Zero();
      for (int b = 0; b < PL; ++b) {
        const uint8_t* rl = r + 2 * b * ps + k;
        const V code = V::Or(V::Load(rl), V::Shl4(V::Load(rl + ps)));
        acc = V::Add(acc, V::Popcount(V::Xor(code, lb[b])));
      }
      V::Store(out + k, acc);
    }
  }
#endif
  // Right pixels left of the image: the largest cost, for k >= x - dmin + 1. outside[256 + i]
  // = bits for i >= 0, else 0; a cost never exceeds bits, so max(cost, outside) sets them.
  uint8_t outside[2 * 256];
  for (int i = 0; i < 256; ++i) {
    outside[i] = 0;
    outside[256 + i] = static_cast<uint8_t>(p.bits);
  }
  for (int x = 0; x < p.width && x < p.dmin + count - 1; ++x) {
    uint8_t* out = cost + static_cast<size_t>(x) * count;
    const int first_outside = x - p.dmin + 1 < 0 ? 0 : x - p.dmin + 1;
    const uint8_t* o = outside + 256 - first_outside;
    for (int k = 0; k < count; k += V::kLanes) {
      const V c = V::Load(out + k);
      V::Store(out + k, V::Add(c, V::SubSat(V::Load(o + k), c)));
    }
  }
}

#endif

void CostRow(const Params& p, const uint8_t* left, const uint8_t* right_planes, uint8_t* cost) {
#if NSL_SGM_VEC == 3
  // Else the AVX2 table sweep: its 512-bit form (64-byte loads at every byte offset) measured
  // slower.
  constexpr size_t kBytes = 65536;
  if (p.count % V::kLanes != 0 || !HasBitalg() ||
      2 * static_cast<size_t>(p.planes) * static_cast<size_t>(p.plane_stride) > kBytes) {
    ::nsl::depth::kernels::Avx2Kernels()->cost_row(p, left, right_planes, cost);
    return;
  }
  alignas(64) uint8_t bytes[kBytes];
  switch (p.planes) {
    case 1:
      CostRowBitalg<1>(p, left, right_planes, cost, bytes);
      break;
    case 2:
      CostRowBitalg<2>(p, left, right_planes, cost, bytes);
      break;
    case 3:
      CostRowBitalg<3>(p, left, right_planes, cost, bytes);
      break;
    case 4:
      CostRowBitalg<4>(p, left, right_planes, cost, bytes);
      break;
    case 5:
      CostRowBitalg<5>(p, left, right_planes, cost, bytes);
      break;
    case 6:
      CostRowBitalg<6>(p, left, right_planes, cost, bytes);
      break;
    case 7:
      CostRowBitalg<7>(p, left, right_planes, cost, bytes);
      break;
    default:
      CostRowBitalg<8>(p, left, right_planes, cost, bytes);
      break;
  }
#else
  switch (p.planes) {
    case 1:
      CostRowT<1>(p, left, right_planes, cost);
      break;
    case 2:
      CostRowT<2>(p, left, right_planes, cost);
      break;
    case 3:
      CostRowT<3>(p, left, right_planes, cost);
      break;
    case 4:
      CostRowT<4>(p, left, right_planes, cost);
      break;
    case 5:
      CostRowT<5>(p, left, right_planes, cost);
      break;
    case 6:
      CostRowT<6>(p, left, right_planes, cost);
      break;
    case 7:
      CostRowT<7>(p, left, right_planes, cost);
      break;
    default:
      CostRowT<8>(p, left, right_planes, cost);
      break;
  }
#endif
}

// ---- aggregation -------------------------------------------------------------------------------
// One row of a pass as it walks along x: its buffers (the double buffers by the row's parity)
// and the horizontal path at the previous pixel in h[1..NB] (zero before the first pixel: L = C
// there), 255 in the two guard registers.
template <int NB>
struct Walk {
  const uint8_t* cost;
  uint16_t* sum;
  const uint16_t* add;
  uint8_t* v_cur;
  const uint8_t* v_prev;
  uint8_t* vmin_cur;
  const uint8_t* vmin_prev;
  uint8_t* db_cur;
  const uint8_t* db_prev;
  uint8_t* dbmin_cur;
  const uint8_t* dbmin_prev;
  V h[NB + 2];
  uint8_t hmin = 0;
  Walk(const PassBuffers& b, int parity, const uint8_t* c, uint16_t* s, const uint16_t* a)
      : cost(c),
        sum(s),
        add(a),
        v_cur(b.v[parity]),
        v_prev(b.v[parity ^ 1]),
        vmin_cur(b.vmin[parity]),
        vmin_prev(b.vmin[parity ^ 1]),
        db_cur(b.d_back[parity]),
        db_prev(b.d_back[parity ^ 1]),
        dbmin_cur(b.dbmin[parity]),
        dbmin_prev(b.dbmin[parity ^ 1]) {
    for (int j = 1; j <= NB; ++j) h[j] = V::Zero();
    h[0] = V::Set1(255);
    h[NB + 1] = V::Set1(255);
  }
};

// One pixel x of a row (see PassRowT). d_ahead / damin are shared by the rows of a pass and
// updated in place.
template <int NP, int NB, bool kAdd>
NSL_SGM_INLINE void WalkStep(Walk<NB>& r, uint8_t* d_ahead, uint8_t* damin, ptrdiff_t x,
                             ptrdiff_t dx, V vp1, V vp2) {
  constexpr int kL = V::kLanes;
  constexpr ptrdiff_t kN = static_cast<ptrdiff_t>(NB) * kL;
  const ptrdiff_t o = x * kN, dn = dx * kN;
  const uint8_t* c = r.cost + o;
  const uint8_t* pv = r.v_prev + o;
  const uint8_t* pb = r.db_prev + (o - dn);
  const uint8_t* pa = d_ahead + (o + dn);  // not yet overwritten by this row
  const V mpv = V::Set1(r.vmin_prev[x]);
  const V mpb = NP == 4 ? V::Set1(r.dbmin_prev[x - dx]) : V::Zero();
  const V mpa = NP == 4 ? V::Set1(damin[x + dx]) : V::Zero();
  const V mph = V::Set1(r.hmin);
  const V vmax = V::Set1(255);
  const V limh = V::AddSat(mph, vp2), limv = V::AddSat(mpv, vp2);
  const V limb = V::AddSat(mpb, vp2), lima = V::AddSat(mpa, vp2);
  uint8_t* ov = r.v_cur + o;
  uint8_t* ob = r.db_cur + o;
  uint8_t* oa = d_ahead + o;
  uint16_t* sum = r.sum + o;
  const uint16_t* add = kAdd ? r.add + o : nullptr;
  // Set before the loop (its first step overwrites it) so that no compiler sees it unset.
  V nmin[NP];
  for (int i = 0; i < NP; ++i) nmin[i] = vmax;
  V hn[NB];
#pragma GCC unroll 8
  for (int j = 0; j < NB; ++j) {
    const size_t k = static_cast<size_t>(j) * kL;
    const V vc = V::Load(c + k);
    V res[NP];
    {
      const V bb = V::Up(r.h[j + 1], r.h[j]);
      const V dd = V::Down(r.h[j + 1], r.h[j + 2]);
      const V m = V::Min(V::Min(r.h[j + 1], limh), V::AddSat(V::Min(bb, dd), vp1));
      res[0] = V::Add(V::Sub(m, mph), vc);
      hn[j] = res[0];
    }
    auto row_path = [&](const uint8_t* q, V mp, V lim, uint8_t* out) {
      const V cur = V::Load(q + k);
      V bb, dd;
      if (NB == 1 && V::kLanes > 1) {  // one register per pixel: its lanes shifted, 255 in
        bb = V::Up(cur, vmax);
        dd = V::Down(cur, vmax);
      } else {
        bb = V::Load(q + k - 1);
        dd = V::Load(q + k + 1);
        if (j == 0) bb = V::Or(bb, V::FirstLane());
        if (j == NB - 1) dd = V::Or(dd, V::LastLane());
      }
      const V m = V::Min(V::Min(cur, lim), V::AddSat(V::Min(bb, dd), vp1));
      const V res_path = V::Add(V::Sub(m, mp), vc);
      V::Store(out + k, res_path);
      return res_path;
    };
    res[1] = row_path(pv, mpv, limv, ov);
    if (NP == 4) {
      res[2 % NP] = row_path(pb, mpb, limb, ob);
      res[3 % NP] = row_path(pa, mpa, lima, oa);
    }
    for (int i = 0; i < NP; ++i) nmin[i] = j == 0 ? res[i] : V::Min(nmin[i], res[i]);
    V::StoreSum(sum + k, res, NP, kAdd ? add + k : nullptr);
  }
  uint8_t omin[NP];
  V::HMinN(nmin, NP, omin);
  for (int j = 0; j < NB; ++j) r.h[j + 1] = hn[j];
  r.hmin = omin[0];
  r.vmin_cur[x] = omin[1];
  if (NP == 4) {
    r.dbmin_cur[x] = omin[2 % NP];
    damin[x] = omin[3 % NP];
  }
}

// One row of one pass: NP paths (2: horizontal + vertical; 4: + the two diagonals), NB registers
// per pixel (count = NB * kLanes, the loops over them unrolled). Every path:
//   out[k] = c[k] + min(prev[k], prev[k+-1] + P1, min_prev + P2) - min_prev.
// The horizontal path lives in registers (its neighbours k+-1 by lane shifts); the others read
// the previous row's buffers (k+-1 by unaligned loads, the outermost lanes masked to 255). The
// row buffers have a zero guard pixel (with minimum 0) at x = -1 and x = width, so a diagonal
// that starts at the image border reads L = 0 there, which gives L = C; on the first row of a
// pass the previous-row buffers are zeroed for the same reason.
template <int NP, int NB, bool kAdd>
void PassRowT(const Params& p, int xstep, bool first_row, int parity, const uint16_t* add_from,
              PassBuffers& b) {
  constexpr size_t kN = static_cast<size_t>(NB) * V::kLanes;  // == p.count
  const int w = p.width;
  const V vp1 = V::Set1(static_cast<uint8_t>(p.p1)), vp2 = V::Set1(static_cast<uint8_t>(p.p2));
  if (first_row) {
    const size_t row = static_cast<size_t>(w) * kN;
    std::memset(b.v[parity ^ 1], 0, row);
    std::memset(b.vmin[parity ^ 1], 0, static_cast<size_t>(w));
    if (NP == 4) {
      std::memset(b.d_back[parity ^ 1], 0, row);
      std::memset(b.dbmin[parity ^ 1], 0, static_cast<size_t>(w));
      std::memset(b.d_ahead, 0, row);
      std::memset(b.damin, 0, static_cast<size_t>(w));
    }
  }
  Walk<NB> r(b, parity, b.cost, b.sum, add_from);
  const ptrdiff_t dx = xstep;
  ptrdiff_t x = xstep > 0 ? 0 : w - 1;
  for (int step = 0; step < w; ++step, x += dx)
    WalkStep<NP, NB, kAdd>(r, b.d_ahead, b.damin, x, dx, vp1, vp2);
}

// Two consecutive rows of a pass (rows[0] with parity, rows[1] the next one with parity ^ 1),
// the second kLag pixels behind the first: it reads only pixels of the first row that are done,
// and overwrites only previous-row pixels that the first row has read. The two horizontal paths
// are independent chains, so one hides the other's latency (the minimum of every pixel feeds
// the next one).
template <int NP, int NB, bool kAdd>
void PassPairT(const Params& p, int xstep, int parity, const PairRow* rows, PassBuffers& b) {
  constexpr int kLag = 2;
  const int w = p.width;
  const V vp1 = V::Set1(static_cast<uint8_t>(p.p1)), vp2 = V::Set1(static_cast<uint8_t>(p.p2));
  Walk<NB> r0(b, parity, rows[0].cost, rows[0].sum, rows[0].add_from);
  Walk<NB> r1(b, parity ^ 1, rows[1].cost, rows[1].sum, rows[1].add_from);
  const ptrdiff_t dx = xstep, x0 = xstep > 0 ? 0 : w - 1;
  int s = 0;
  for (; s < kLag && s < w; ++s)
    WalkStep<NP, NB, kAdd>(r0, b.d_ahead, b.damin, x0 + s * dx, dx, vp1, vp2);
  for (; s < w; ++s) {
    WalkStep<NP, NB, kAdd>(r0, b.d_ahead, b.damin, x0 + s * dx, dx, vp1, vp2);
    WalkStep<NP, NB, kAdd>(r1, b.d_ahead, b.damin, x0 + (s - kLag) * dx, dx, vp1, vp2);
  }
  for (int t = s - kLag < 0 ? 0 : s - kLag; t < w; ++t)
    WalkStep<NP, NB, kAdd>(r1, b.d_ahead, b.damin, x0 + t * dx, dx, vp1, vp2);
}

// rows == nullptr: one row (PassRowT), else a pair (add_from unused): interleaved (PassPairT)
// while the two rows' horizontal paths fit in the registers (16 on x86-64 up to AVX2, 32 with
// AVX-512), else one row after the other.
template <int NP, int NB>
void PassRowA(const Params& p, int xstep, bool first_row, int parity, const uint16_t* add_from,
              const PairRow* rows, PassBuffers& b) {
  constexpr bool kInterleave = 2 * (NB + 2) <= (V::kLanes == 64 ? 32 : 16);
  if (rows != nullptr && !kInterleave) {
    PassBuffers one = b;
    for (int i = 0; i < 2; ++i) {
      one.cost = rows[i].cost;
      one.sum = rows[i].sum;
      if (rows[i].add_from != nullptr) {
        PassRowT<NP, NB, true>(p, xstep, false, parity ^ i, rows[i].add_from, one);
      } else {
        PassRowT<NP, NB, false>(p, xstep, false, parity ^ i, nullptr, one);
      }
    }
  } else if (rows != nullptr) {
    if (rows[0].add_from != nullptr) {
      PassPairT<NP, NB, true>(p, xstep, parity, rows, b);
    } else {
      PassPairT<NP, NB, false>(p, xstep, parity, rows, b);
    }
  } else if (add_from != nullptr) {
    PassRowT<NP, NB, true>(p, xstep, first_row, parity, add_from, b);
  } else {
    PassRowT<NP, NB, false>(p, xstep, first_row, parity, add_from, b);
  }
}

// Registers per pixel for c * 32 disparities (AVX-512 runs even c only; 1 keeps the odd ones
// compilable).
constexpr int RegsFor(int c) { return c * 32 / V::kLanes > 0 ? c * 32 / V::kLanes : 1; }

template <int NP>
void PassRowP(const Params& p, int xstep, bool first_row, int parity, const uint16_t* add_from,
              const PairRow* rows, PassBuffers& b) {
  switch (p.count / 32) {
    case 1:
      PassRowA<NP, RegsFor(1)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    case 2:
      PassRowA<NP, RegsFor(2)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    case 3:
      PassRowA<NP, RegsFor(3)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    case 4:
      PassRowA<NP, RegsFor(4)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    case 5:
      PassRowA<NP, RegsFor(5)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    case 6:
      PassRowA<NP, RegsFor(6)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    case 7:
      PassRowA<NP, RegsFor(7)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
    default:
      PassRowA<NP, RegsFor(8)>(p, xstep, first_row, parity, add_from, rows, b);
      break;
  }
}

void PassRow(const Params& p, const uint8_t* left_planes, const uint8_t* right_planes,
             bool compute_cost, int xstep, bool first_row, int parity, const uint16_t* add_from,
             PassBuffers& bufs) {
#if NSL_SGM_VEC == 3
  if (p.count % V::kLanes != 0) {
    ::nsl::depth::kernels::Avx2Kernels()->pass_row(p, left_planes, right_planes, compute_cost,
                                                   xstep, first_row, parity, add_from, bufs);
    return;
  }
#endif
  if (compute_cost) CostRow(p, left_planes, right_planes, bufs.cost);
  if (p.eight_paths) {
    PassRowP<4>(p, xstep, first_row, parity, add_from, nullptr, bufs);
  } else {
    PassRowP<2>(p, xstep, first_row, parity, add_from, nullptr, bufs);
  }
}

void PassPair(const Params& p, bool compute_cost, int xstep, int parity, const PairRow* rows,
              PassBuffers& bufs) {
#if NSL_SGM_VEC == 3
  if (p.count % V::kLanes != 0) {
    ::nsl::depth::kernels::Avx2Kernels()->pass_pair(p, compute_cost, xstep, parity, rows, bufs);
    return;
  }
#endif
  if (compute_cost)
    for (int i = 0; i < 2; ++i) CostRow(p, rows[i].left_planes, rows[i].right_planes, rows[i].cost);
  if (p.eight_paths) {
    PassRowP<4>(p, xstep, false, parity, nullptr, rows, bufs);
  } else {
    PassRowP<2>(p, xstep, false, parity, nullptr, rows, bufs);
  }
}

// ---- winner-take-all ---------------------------------------------------------------------------
// NW registers of 16-bit lanes per pixel (count = NW * kLanes, loops unrolled); every pixel's
// costs are loaded once for the minimum, its first index, the right-image minima and the second
// best outside kb +- 1 (three lanes raised by a sliding mask).
template <int NW>
void WtaRowT(const WtaParams& p, uint16_t* sum, uint16_t* scratch, float* disparity,
             float* confidence, int16_t* raw) {
  constexpr int kL = W::kLanes;
  constexpr int count = NW * kL;
  constexpr size_t n = static_cast<size_t>(count);
  const int w = p.width;
  const int kInf = 0x7FFF;  // above every aggregated cost (8 paths * 255)
  // w + count (and one before): right-image minima, reversed (j = w - 1 - q)
  uint16_t* rmin = scratch + 1;
  uint16_t* best = rmin + w + count;  // w
  uint16_t* second = best + w;        // w
  uint16_t* kbest = second + w;       // w
  uint16_t* near = kbest + w;         // 2 * count + 1: kInf at count - 1, count, count + 1, else 0
  for (int j = 0; j <= 2 * count; ++j) near[j] = 0;
  near[count - 1] = near[count] = near[count + 1] = static_cast<uint16_t>(kInf);
  // The minima rmin[w - 1 - x + k] that pixel x updates (k < count) slide along in registers:
  // win lane k is rmin[w - 1 - x + k]; after pixel x its last lane is final (no later pixel
  // reaches it) and the window moves by one lane (storing it at a one-lane offset per pixel
  // would make every load wait for the previous pixel's overlapping stores).
  W win[NW];
  for (int j = 0; j < NW; ++j) win[j] = W::Set1(kInf);
  const W inf = W::Set1(kInf);
  rmin[w + count - 1] = static_cast<uint16_t>(kInf);  // no pixel reaches it
  for (int x = 0; x < w; ++x) {
    const uint16_t* s = sum + static_cast<size_t>(x) * n;
    W v[NW];
    W vm = W::Load(s);
    v[0] = vm;
#pragma GCC unroll 16
    for (int j = 1; j < NW; ++j) {
      v[j] = W::Load(s + j * kL);
      vm = W::Min(vm, v[j]);
    }
#pragma GCC unroll 16
    for (int j = 0; j < NW; ++j) win[j] = W::Min(win[j], v[j]);
    rmin[w - 1 - x + count - 1] = W::Last(win[NW - 1]);
#pragma GCC unroll 16
    for (int j = NW - 1; j > 0; --j) win[j] = W::ShiftUp(win[j], win[j - 1]);
    win[0] = W::ShiftUp(win[0], inf);
    const uint16_t m = W::HMin(vm);
    const W wm = W::Set1(m);
    int kb = 0;
    for (int j = 0; j < NW; ++j) {
      const int f = W::FirstEq(v[j], wm);
      if (f >= 0) {
        kb = j * kL + f;
        break;
      }
    }
    best[x] = m;
    kbest[x] = static_cast<uint16_t>(kb);
    const uint16_t* nm = near + (count - kb);
    W vs = W::Or(v[0], W::Load(nm));
#pragma GCC unroll 16
    for (int j = 1; j < NW; ++j) vs = W::Min(vs, W::Or(v[j], W::Load(nm + j * kL)));
    second[x] = W::HMin(vs);
  }
  // After the last pixel win lane k is rmin[k - 1] (lane 0, kInf, lands before rmin).
  for (int j = 0; j < NW; ++j) W::Store(rmin - 1 + j * kL, win[j]);
  const float keep_ratio = static_cast<float>(1.0 - p.uniqueness);
  for (int x = 0; x < w; ++x) {
    const uint16_t* s = sum + static_cast<size_t>(x) * n;
    const int kb = kbest[x];
    raw[x] = static_cast<int16_t>(p.dmin + kb);
    disparity[x] = 0.0f;
    confidence[x] = 0.0f;
    if (kb == 0 || kb == count - 1) continue;  // the true disparity is likely outside the range
    if (p.uniqueness > 0 &&
        static_cast<float>(best[x]) > keep_ratio * static_cast<float>(second[x]))
      continue;
    if (p.lr_max_diff >= 0) {
      // Left-right check: the right pixel q = x - kb has its best cost within +-lr_max_diff of kb
      // (the costs S(q + k, k) of right pixel q lie on a diagonal of this row's volume).
      const uint16_t limit = rmin[w - 1 - x + kb];
      bool ok = best[x] <= limit;  // j = 0
      for (int j = 1; j <= p.lr_max_diff && !ok; ++j) {
        if (x - j >= 0 && kb - j >= 0 && sum[static_cast<size_t>(x - j) * n + (kb - j)] <= limit)
          ok = true;
        if (x + j < w && kb + j < count && sum[static_cast<size_t>(x + j) * n + (kb + j)] <= limit)
          ok = true;
      }
      if (!ok) continue;
    }
    float d = static_cast<float>(p.dmin + kb);
    if (p.subpixel) {
      const int c0 = s[kb - 1], c1 = s[kb], c2 = s[kb + 1];
      const int den = c0 + c2 - 2 * c1;
      if (den > 0) d += static_cast<float>(c0 - c2) / static_cast<float>(2 * den);
    }
    if (!(d > 0.0f)) continue;
    disparity[x] = d;
    confidence[x] = second[x] > 0
                        ? static_cast<float>(second[x] - best[x]) / static_cast<float>(second[x])
                        : 0.0f;
  }
}

void WtaRow(const WtaParams& p, uint16_t* sum, uint16_t* scratch, float* disparity,
            float* confidence, int16_t* raw) {
  constexpr int kPer32 = 32 / W::kLanes;
  switch (p.count / 32) {
    case 1:
      WtaRowT<1 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    case 2:
      WtaRowT<2 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    case 3:
      WtaRowT<3 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    case 4:
      WtaRowT<4 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    case 5:
      WtaRowT<5 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    case 6:
      WtaRowT<6 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    case 7:
      WtaRowT<7 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
    default:
      WtaRowT<8 * kPer32>(p, sum, scratch, disparity, confidence, raw);
      break;
  }
}

#include "sgm_refine_impl.h"
#include "sgm_smooth_impl.h"

}  // namespace

const Kernels& Get() {
  static const Kernels k = {NSL_SGM_NAME, CensusRow, CostRow,   PassRow,
                            WtaRow,       PassPair,  RefineRow, SmoothRow};
  return k;
}

}  // namespace nsl::depth::kernels::NSL_SGM_NS
