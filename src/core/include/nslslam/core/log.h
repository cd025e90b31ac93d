#pragma once
// Logging: libraries never print. They call nsl::log::Info(...) etc., which forwards to one sink
// that the application installs at start-up (the nslslam CLI installs an spdlog sink). Without a
// sink, messages are dropped. The sink is process-wide by nature; it is set once and read under a
// lock, so logging is thread-safe.

#include <functional>
#include <string>
#include <utility>

#include "nslslam/core/error.h"

namespace nsl::log {

enum class Level { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3, kOff = 4 };

using Sink = std::function<void(Level, const std::string&)>;

// Installs the sink (nullptr removes it). Messages below min_level are not formatted at all.
void SetSink(Sink sink, Level min_level = Level::kInfo);
Level MinLevel();
void Write(Level level, const std::string& message);

template <typename... Args>
void Debug(Args&&... args) {
  if (MinLevel() <= Level::kDebug) Write(Level::kDebug, Str(std::forward<Args>(args)...));
}
template <typename... Args>
void Info(Args&&... args) {
  if (MinLevel() <= Level::kInfo) Write(Level::kInfo, Str(std::forward<Args>(args)...));
}
template <typename... Args>
void Warn(Args&&... args) {
  if (MinLevel() <= Level::kWarn) Write(Level::kWarn, Str(std::forward<Args>(args)...));
}
template <typename... Args>
void Err(Args&&... args) {
  if (MinLevel() <= Level::kError) Write(Level::kError, Str(std::forward<Args>(args)...));
}

}  // namespace nsl::log
