# libFuzzer targets, one per parser (scripts/fuzz.sh builds and runs them). The libraries they
# link carry the same sanitizers and the fuzzer's coverage (NSL_SANITIZER_FLAGS).
set(NSL_FUZZERS fuzz_config fuzz_sequence_yaml fuzz_tum_lists fuzz_trajectory fuzz_ply fuzz_pfm
                fuzz_png_depth fuzz_sevenscenes_pose)
foreach(name IN LISTS NSL_FUZZERS)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE nslslam::io)
  nsl_target_defaults(${name})
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()
add_custom_target(fuzzers DEPENDS ${NSL_FUZZERS})
