#pragma once
// Configuration: every default lives on the members of one options struct per module; YAML files
// and `--set section.key=value` only override them.
//
// An options struct exposes its fields through
//   template <typename V> void VisitFields(V&& v) { v("name", member, "help"); ... }
// (member types: int, double, bool, std::string, and enums with EnumNames, which read and write
// as their names) and checks them in `void Validate() const`, which throws nsl::Error naming the
// field relative to the struct ("max_dt must be positive"); a struct holding others prefixes
// their messages with the member's name (WithPrefix in core/error.h: "sgm.p1 must be ..."), and
// ValidateAll with the section's, so the user reads the field as written ("eval.ate.max_dt").
// A Section binds a struct to its name (which may be dotted, e.g. "eval.ate" = the YAML map
// eval: { ate: { ... } }).

#include <functional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include "nslslam/core/enum_names.h"

namespace nsl::config {

// An enum member, read and written through its names.
struct EnumRef {
  std::function<std::string()> get;
  std::function<bool(const std::string&)> set;  // false: not one of the names
  std::string choices;                          // "a | b | c"
  template <typename E>
  static EnumRef Of(E* member) {
    return EnumRef{[member] { return std::string(ToName(*member)); },
                   [member](const std::string& text) {
                     const std::optional<E> v = ParseName<E>(text);
                     if (v) *member = *v;
                     return v.has_value();
                   },
                   ChoicesOf<E>()};
  }
};

using FieldRef = std::variant<int*, double*, bool*, std::string*, EnumRef>;

struct Field {
  std::string name;
  std::string help;
  FieldRef ref;
};

struct Section {
  std::string name;
  std::vector<Field> fields;
  std::function<void()> validate;
};

// Binds options to a section with its own check instead of options.Validate() (its messages are
// prefixed with the section name like Validate's).
template <typename Options>
Section MakeSection(std::string name, Options& options, std::function<void()> validate) {
  Section s;
  s.name = std::move(name);
  options.VisitFields([&s](const char* field, auto& member, const char* help) {
    using T = std::decay_t<decltype(member)>;
    if constexpr (std::is_enum_v<T>) {
      static_assert(HasEnumNames<T>::value, "an enum option needs EnumNames");
      s.fields.push_back(Field{field, std::string(help) + " (" + ChoicesOf<T>() + ")",
                               FieldRef(EnumRef::Of(&member))});
    } else {
      s.fields.push_back(Field{field, help, FieldRef(&member)});
    }
  });
  s.validate = std::move(validate);
  return s;
}

template <typename Options>
Section MakeSection(std::string name, Options& options) {
  return MakeSection(std::move(name), options, [&options] { options.Validate(); });
}

// Overrides fields from a YAML document. Throws nsl::Error "<source>: unknown key 'a.b.c'" for a
// key no section declares, and "<source>: a.b.c: expected <type>, got '<text>'" for a bad value.
void LoadYamlText(const std::string& text, const std::string& source,
                  std::vector<Section>& sections);
void LoadYamlFile(const std::string& path, std::vector<Section>& sections);
// Applies "section.key=value" (as given to --set).
void ApplyOverride(const std::string& assignment, std::vector<Section>& sections);
// Sets the field `key` ("section.name") from `text` as --set does, with messages that begin with
// `source`: "<source>: unknown key 'a.b'", "<source>: a.b: expected a number, got 'abc'".
void SetField(const std::string& key, const std::string& text, const std::string& source,
              std::vector<Section>& sections);
// The field `key` ("section.name") names, or nullptr.
const Field* FindField(const std::vector<Section>& sections, const std::string& key);
// Runs every section's check, prefixing its message with the section name:
// "tracking.anchor.max_keypoints must be in [10, 100000]".
void ValidateAll(const std::vector<Section>& sections);
// The effective configuration as YAML, with each field's help as a comment.
std::string DumpYaml(const std::vector<Section>& sections);

}  // namespace nsl::config
