// The reference-semantics kernels: one lane at a time, no intrinsics.
#define NSL_SGM_NS scalar_impl
#define NSL_SGM_VEC 0
#define NSL_SGM_NAME "scalar"
#include "sgm_kernels_impl.h"

namespace nsl::depth::kernels {
const Kernels& ScalarKernels() { return scalar_impl::Get(); }
}  // namespace nsl::depth::kernels
