find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs imgproc)
find_package(nlohmann_json 3 REQUIRED)

# The files a report inlines are compiled into the module rather than read at run time: the
# installed binary then writes complete, offline-viewable reports without the source tree, and a
# report cannot pick up a different three.js than the one the build was tested with.
set(REPORT_EMBEDDED "")
function(nsl_embed_file input function)
  get_filename_component(name ${input} NAME)
  set(output ${CMAKE_CURRENT_BINARY_DIR}/embedded_${function}.cc)
  add_custom_command(
    OUTPUT ${output}
    COMMAND ${CMAKE_COMMAND} -DINPUT=${input} -DOUTPUT=${output}
            -DNAMESPACE=nsl::report::embedded -DFUNCTION=${function}
            -P ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
    DEPENDS ${input} ${PROJECT_SOURCE_DIR}/cmake/EmbedFile.cmake
    COMMENT "Embedding ${name}"
    VERBATIM)
  set(REPORT_EMBEDDED ${REPORT_EMBEDDED} ${output} PARENT_SCOPE)
endfunction()
nsl_embed_file(${PROJECT_SOURCE_DIR}/third_party/three/three.module.min.js ThreeJs)
nsl_embed_file(${PROJECT_SOURCE_DIR}/third_party/three/LICENSE ThreeLicense)
nsl_embed_file(${CMAKE_CURRENT_SOURCE_DIR}/report.js ReportJs)
nsl_embed_file(${CMAKE_CURRENT_SOURCE_DIR}/report.css ReportCss)

nsl_add_module(report
  SOURCES html_report.cc svg.cc images.cc ${REPORT_EMBEDDED}
  PUBLIC_DEPS nslslam::core nslslam::io nslslam::eval nlohmann_json::nlohmann_json
  PRIVATE_DEPS opencv_core opencv_imgcodecs opencv_imgproc)
target_include_directories(nsl_report SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
target_include_directories(nsl_report PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
