#include "nslslam/io/config.h"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

#include "nslslam/core/error.h"

namespace nsl::config {

const Field* FindField(const std::vector<Section>& sections, const std::string& key) {
  const size_t dot = key.rfind('.');
  if (dot == std::string::npos) return nullptr;
  const std::string section = key.substr(0, dot), name = key.substr(dot + 1);
  for (const auto& s : sections) {
    if (s.name != section) continue;
    for (const auto& f : s.fields)
      if (f.name == name) return &f;
  }
  return nullptr;
}

namespace {

Field* FindMutableField(std::vector<Section>& sections, const std::string& key) {
  return const_cast<Field*>(FindField(sections, key));
}

bool IsSectionPrefix(const std::vector<Section>& sections, const std::string& prefix) {
  for (const auto& s : sections)
    if (s.name == prefix || s.name.rfind(prefix + ".", 0) == 0) return true;
  return false;
}

void SetValue(Field& f, const std::string& key, const std::string& text,
              const std::string& source) {
  const std::string where = source.empty() ? key : source + ": " + key;
  std::visit(
      [&](auto& ref) {
        using R = std::decay_t<decltype(ref)>;
        if constexpr (std::is_same_v<R, EnumRef>) {
          Require(ref.set(text), where, ": expected one of ", ref.choices, ", got '", text, "'");
        } else if constexpr (std::is_same_v<R, std::string*>) {
          *ref = text;
        } else if constexpr (std::is_same_v<R, bool*>) {
          if (text == "true" || text == "1" || text == "yes" || text == "on") {
            *ref = true;
          } else if (text == "false" || text == "0" || text == "no" || text == "off") {
            *ref = false;
          } else {
            Fail(where, ": expected true or false, got '", text, "'");
          }
        } else if constexpr (std::is_same_v<R, int*>) {
          char* end = nullptr;
          errno = 0;
          const long v = std::strtol(text.c_str(), &end, 10);
          Require(!text.empty() && *end == '\0' && errno == 0 &&
                      v >= std::numeric_limits<int>::min() && v <= std::numeric_limits<int>::max(),
                  where, ": expected an integer, got '", text, "'");
          *ref = static_cast<int>(v);
        } else {
          char* end = nullptr;
          errno = 0;
          const double v = std::strtod(text.c_str(), &end);
          Require(!text.empty() && *end == '\0' && errno == 0 && std::isfinite(v), where,
                  ": expected a number, got '", text, "'");
          *ref = v;
        }
      },
      f.ref);
}

void Walk(const YAML::Node& node, const std::string& prefix, const std::string& source,
          std::vector<Section>& sections) {
  for (const auto& kv : node) {
    const std::string k = kv.first.as<std::string>();
    const std::string key = prefix.empty() ? k : prefix + "." + k;
    if (kv.second.IsMap()) {
      Require(IsSectionPrefix(sections, key), source, ": unknown section '", key, "'");
      Walk(kv.second, key, source, sections);
      continue;
    }
    Field* f = FindMutableField(sections, key);
    Require(f != nullptr, source, ": unknown key '", key, "'");
    Require(kv.second.IsScalar(), source, ": ", key, ": expected a scalar value");
    SetValue(*f, key, kv.second.Scalar(), source);
  }
}

std::string Format(const FieldRef& ref) {
  return std::visit(
      [](const auto& alt) -> std::string {
        using R = std::decay_t<decltype(alt)>;
        if constexpr (std::is_same_v<R, EnumRef>) {
          return alt.get();
        } else if constexpr (std::is_same_v<R, std::string*>) {
          return "\"" + *alt + "\"";
        } else if constexpr (std::is_same_v<R, bool*>) {
          return *alt ? "true" : "false";
        } else if constexpr (std::is_same_v<R, int*>) {
          return std::to_string(*alt);
        } else {
          std::ostringstream os;
          os << std::setprecision(10) << *alt;
          return os.str();
        }
      },
      ref);
}

}  // namespace

void LoadYamlText(const std::string& text, const std::string& source,
                  std::vector<Section>& sections) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    Fail(source, ":", e.mark.line + 1, ": invalid YAML: ", e.msg);
  }
  if (root.IsNull()) return;
  Require(root.IsMap(), source, ": expected a map of sections at the top level");
  try {
    Walk(root, "", source, sections);
  } catch (const YAML::Exception& e) {
    Fail(source, ":", e.mark.line + 1, ": ", e.msg);
  }
}

void LoadYamlFile(const std::string& path, std::vector<Section>& sections) {
  std::ifstream in(path);
  Require(in.good(), path, ": cannot open config file");
  std::stringstream ss;
  ss << in.rdbuf();
  LoadYamlText(ss.str(), path, sections);
}

void ApplyOverride(const std::string& assignment, std::vector<Section>& sections) {
  const size_t eq = assignment.find('=');
  Require(eq != std::string::npos && eq > 0, "--set ", assignment, ": expected section.key=value");
  SetField(assignment.substr(0, eq), assignment.substr(eq + 1), "--set", sections);
}

void SetField(const std::string& key, const std::string& text, const std::string& source,
              std::vector<Section>& sections) {
  Field* f = FindMutableField(sections, key);
  Require(f != nullptr, source, ": unknown key '", key, "'");
  SetValue(*f, key, text, source);
}

void ValidateAll(const std::vector<Section>& sections) {
  for (const auto& s : sections)
    if (s.validate) WithPrefix(s.name, s.validate);
}

std::string DumpYaml(const std::vector<Section>& sections) {
  std::ostringstream os;
  std::vector<std::string> open;  // currently open nested map names
  for (const auto& s : sections) {
    std::vector<std::string> parts;
    std::stringstream ss(s.name);
    for (std::string p; std::getline(ss, p, '.');) parts.push_back(p);
    size_t common = 0;
    while (common < open.size() && common < parts.size() && open[common] == parts[common]) ++common;
    open.resize(common);
    for (size_t i = common; i < parts.size(); ++i) {
      os << std::string(2 * i, ' ') << parts[i] << ":\n";
      open.push_back(parts[i]);
    }
    const std::string indent(2 * parts.size(), ' ');
    for (const auto& f : s.fields) {
      os << indent << f.name << ": " << Format(f.ref);
      if (!f.help.empty()) os << "  # " << f.help;
      os << "\n";
    }
  }
  return os.str();
}

}  // namespace nsl::config
