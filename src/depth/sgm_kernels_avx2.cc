// AVX2 kernels. CMake compiles this file with -mavx2 (x86-64 only); the matcher calls them only
// when __builtin_cpu_supports("avx2") says the CPU has AVX2.
#if defined(__AVX2__)
#define NSL_SGM_NS avx2_impl
#define NSL_SGM_VEC 2
#define NSL_SGM_NAME "avx2"
#include "sgm_kernels_impl.h"

namespace nsl::depth::kernels {
const Kernels* Avx2Kernels() { return &avx2_impl::Get(); }
}  // namespace nsl::depth::kernels
#else
#include "sgm_kernels.h"
namespace nsl::depth::kernels {
const Kernels* Avx2Kernels() { return nullptr; }
}  // namespace nsl::depth::kernels
#endif
