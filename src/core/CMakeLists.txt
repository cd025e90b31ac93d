nsl_add_module(core
  SOURCES se3.cc camera.cc rig.cc log.cc thread_pool.cc gaussians.cc
  PUBLIC_DEPS Eigen3::Eigen Threads::Threads)
# The covariance normalisation feeds GICP: keep its rounding independent of the compiler's
# contraction choices, as tracking and gsmap do.
set_source_files_properties(gaussians.cc PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
