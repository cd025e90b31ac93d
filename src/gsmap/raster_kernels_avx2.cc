// Eight-lane AVX2 kernels. CMake compiles this file with -mavx2 (x86-64 only; no -mfma, so the
// lanes round like the four-lane kernels); the rasterizer calls them only when
// __builtin_cpu_supports("avx2") says the CPU has AVX2.
#if defined(__AVX2__)
#define NSL_RAST_NS avx2_impl
#define NSL_RAST_LANES 8
#define NSL_RAST_NAME "avx2"
#include "raster_kernels_impl.h"

namespace nsl::gsmap::kernels {
const Kernels* Avx2Kernels() { return &avx2_impl::Get(); }
}  // namespace nsl::gsmap::kernels
#else
#include "raster_kernels.h"
namespace nsl::gsmap::kernels {
const Kernels* Avx2Kernels() { return nullptr; }
}  // namespace nsl::gsmap::kernels
#endif
