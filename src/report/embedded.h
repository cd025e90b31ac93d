#pragma once
// Files compiled into the module by cmake/EmbedFile.cmake (src/report/CMakeLists.txt), so that
// the binary writes complete reports without the source tree: three.js (third_party/three), its
// licence, and the page's own script and style.

#include <string_view>

namespace nsl::report::embedded {

std::string_view ThreeJs();       // third_party/three/three.module.min.js (three.js r160)
std::string_view ThreeLicense();  // third_party/three/LICENSE (MIT)
std::string_view ReportJs();      // src/report/report.js
std::string_view ReportCss();     // src/report/report.css

}  // namespace nsl::report::embedded
