// Four-lane kernels: SSE2 (the x86-64 baseline) or plain float arrays elsewhere.
#define NSL_RAST_NS sse2_impl
#define NSL_RAST_LANES 4
#if defined(__SSE2__)
#define NSL_RAST_NAME "sse2"
#else
#define NSL_RAST_NAME "scalar"
#endif
#include "raster_kernels_impl.h"

namespace nsl::gsmap::kernels {
const Kernels& Sse2Kernels() { return sse2_impl::Get(); }
}  // namespace nsl::gsmap::kernels
