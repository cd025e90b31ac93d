#pragma once
// Option choices and outcomes are enums inside nslslam; strings exist only at the edges (config
// files, --set, the command line, JSON). An enum gets its names by one specialisation:
//
//   enum class Feedback { kSoft, kHard, kNone };
//   template <> struct EnumNames<Feedback> {
//     static constexpr std::pair<Feedback, const char*> kNames[] = {
//         {Feedback::kSoft, "soft"}, ...};
//   };
//
// and then ToName / ParseName / ChoicesOf convert, and the config layer binds such a member as a
// string field that accepts exactly those names.

#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "nslslam/core/error.h"

namespace nsl {

template <typename E>
struct EnumNames;  // specialise with `static constexpr std::pair<E, const char*> kNames[]`

template <typename E, typename = void>
struct HasEnumNames : std::false_type {};
template <typename E>
struct HasEnumNames<E, std::void_t<decltype(EnumNames<E>::kNames)>> : std::true_type {};

template <typename E>
const char* ToName(E value) {
  for (const auto& [v, name] : EnumNames<E>::kNames)
    if (v == value) return name;
  return "?";
}

template <typename E>
std::optional<E> ParseName(std::string_view text) {
  for (const auto& [v, name] : EnumNames<E>::kNames)
    if (text == name) return v;
  return std::nullopt;
}

// "a | b | c": the accepted names, for help strings and error messages.
template <typename E>
std::string ChoicesOf() {
  std::string out;
  for (const auto& [v, name] : EnumNames<E>::kNames) {
    (void)v;
    if (!out.empty()) out += " | ";
    out += name;
  }
  return out;
}

// ParseName that throws nsl::Error "<what> must be one of a | b | c, got 'x'".
template <typename E>
E ParseNameOrFail(std::string_view text, const std::string& what) {
  const std::optional<E> v = ParseName<E>(text);
  Require(v.has_value(), what, " must be one of ", ChoicesOf<E>(), ", got '", std::string(text),
          "'");
  return *v;
}

}  // namespace nsl
