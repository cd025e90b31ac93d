// AVX-512 (F + BW) kernels. CMake compiles this file with -mavx512f -mavx512bw (x86-64 only); the
// matcher calls them only when the CPU reports both. Disparity counts that are not a multiple
// of 64 (and rows narrower than 64 pixels in the census) go to the AVX2 kernels.
#if defined(__AVX512F__) && defined(__AVX512BW__)
#define NSL_SGM_NS avx512_impl
#define NSL_SGM_VEC 3
#define NSL_SGM_NAME "avx512"
// GCC 12's AVX-512 intrinsics pass _mm*_undefined_*() as the unused merge source, which
// -W(maybe-)uninitialized reports once inlined (a false positive, fixed in later GCCs).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include "sgm_kernels_impl.h"

namespace nsl::depth::kernels {
const Kernels* Avx512Kernels() { return Avx2Kernels() != nullptr ? &avx512_impl::Get() : nullptr; }
}  // namespace nsl::depth::kernels
#else
#include "sgm_kernels.h"
namespace nsl::depth::kernels {
const Kernels* Avx512Kernels() { return nullptr; }
}  // namespace nsl::depth::kernels
#endif
