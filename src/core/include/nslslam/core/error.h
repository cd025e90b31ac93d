#pragma once
// The one error type of nslslam.
//
// Programming errors and bad input (missing/corrupt files, wrong sizes, bad config values) throw
// nsl::Error with a one-line message that names the file, line or field. Data-dependent outcomes
// (a registration that did not converge, a lost frame) are returned as result structs instead.

#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace nsl {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

// Concatenates any streamable arguments into a string: Str("frame ", 3, ": ", 0.5).
template <typename... Args>
std::string Str(Args&&... args) {
  std::ostringstream os;
  (os << ... << std::forward<Args>(args));
  return os.str();
}

// Throws nsl::Error with the concatenated message.
template <typename... Args>
[[noreturn]] void Fail(Args&&... args) {
  throw Error(Str(std::forward<Args>(args)...));
}

// Throws nsl::Error unless cond holds.
template <typename... Args>
void Require(bool cond, Args&&... args) {
  if (!cond) Fail(std::forward<Args>(args)...);
}

// Runs f() and rethrows an nsl::Error from it as "prefix.<message>" (unchanged for an empty
// prefix). Validators name fields relative to their struct ("max_keypoints must be ..."); an
// aggregate adds its member's name and the config layer the section's
// ("tracking.anchor.max_keypoints must be ...").
template <typename F>
void WithPrefix(const std::string& prefix, F&& f) {
  try {
    std::forward<F>(f)();
  } catch (const Error& e) {
    if (prefix.empty()) throw;
    throw Error(prefix + "." + e.what());
  }
}

}  // namespace nsl
