nsl_add_module(core
  SOURCES se3.cc camera.cc depth_warp.cc rig.cc log.cc thread_pool.cc gaussians.cc point_fit.cc
  PUBLIC_DEPS Eigen3::Eigen Threads::Threads)
# The covariance normalisation and the point-set fit feed GICP and RANSAC: keep their rounding
# independent of the compiler's contraction choices, as tracking, gsmap and eval do.
set_source_files_properties(gaussians.cc point_fit.cc PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
