# Shared compile settings for nslslam's own targets (never applied to third-party code).

set(NSL_SANITIZER_FLAGS "")
if(NSL_BUILD_FUZZERS)
  # libFuzzer's coverage in every library a fuzz target links; the targets add -fsanitize=fuzzer.
  set(NSL_SANITIZER_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
                          -fno-sanitize-recover=undefined)
elseif(NSL_ASAN)
  set(NSL_SANITIZER_FLAGS -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
elseif(NSL_TSAN)
  set(NSL_SANITIZER_FLAGS -fsanitize=thread -fno-omit-frame-pointer)
endif()
# GCC's instrumentation defeats the flow analysis behind -Wmaybe-uninitialized, which then reports
# initialised values (std::regex's NFA states in libstdc++ 12); GCC's manual advises against -Werror
# with sanitizers. The uninstrumented build keeps the warning as an error.
set(NSL_SANITIZER_WARNING_FLAGS "")
if(NSL_SANITIZER_FLAGS AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(NSL_SANITIZER_WARNING_FLAGS -Wno-maybe-uninitialized)
endif()

function(nsl_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                           -Wold-style-cast -Wcast-align -Woverloaded-virtual)
  if(NSL_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(NSL_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
  if(NSL_SANITIZER_FLAGS)
    target_compile_options(${target} PRIVATE ${NSL_SANITIZER_FLAGS} ${NSL_SANITIZER_WARNING_FLAGS})
    target_link_options(${target} PRIVATE ${NSL_SANITIZER_FLAGS})
  endif()
endfunction()

# nsl_add_module(NAME SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# One library per module: nslslam::NAME, headers under src/NAME/include/nslslam/NAME/.
function(nsl_add_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(nsl_${name} STATIC ${ARG_SOURCES})
  add_library(nslslam::${name} ALIAS nsl_${name})
  target_include_directories(nsl_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(nsl_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  set_target_properties(nsl_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  nsl_target_defaults(nsl_${name})
endfunction()
