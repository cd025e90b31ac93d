nsl_add_module(depth
  SOURCES decoder.cc sgm.cc sgm_kernels_scalar.cc sgm_kernels_sse2.cc sgm_kernels_avx2.cc
          sgm_kernels_avx512.cc
  PUBLIC_DEPS nslslam::core)
# The AVX2 and AVX-512 kernel sets are compiled with their flags and only called after a run-time
# CPU check; the rest of the module stays at the x86-64 baseline (unless NSL_NATIVE).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  set_source_files_properties(sgm_kernels_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2")
  set_source_files_properties(sgm_kernels_avx512.cc PROPERTIES COMPILE_OPTIONS
                              "-mavx512f;-mavx512bw")
endif()
