nsl_add_module(core
  SOURCES se3.cc camera.cc rig.cc log.cc thread_pool.cc
  PUBLIC_DEPS Eigen3::Eigen Threads::Threads)
