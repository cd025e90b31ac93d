// SSE2 kernels (the x86-64 baseline: every x86-64 CPU runs them). Elsewhere: the scalar ones.
#if defined(__SSE2__)
#define NSL_SGM_NS sse2_impl
#define NSL_SGM_VEC 1
#define NSL_SGM_NAME "sse2"
#include "sgm_kernels_impl.h"

namespace nsl::depth::kernels {
const Kernels& Sse2Kernels() { return sse2_impl::Get(); }
}  // namespace nsl::depth::kernels
#else
#include "sgm_kernels.h"
namespace nsl::depth::kernels {
const Kernels& Sse2Kernels() { return ScalarKernels(); }
}  // namespace nsl::depth::kernels
#endif
