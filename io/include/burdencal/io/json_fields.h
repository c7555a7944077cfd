// Reading checked fields of JSON inputs (manifests, truth specifications): one rule and one
// error wording for every choice among names, so a manifest and a virtual-lab spec say the same.
#pragma once

#include <fmt/format.h>

#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

#include "burdencal/io/error.h"

namespace burdencal::io {

// The string field `key` of `obj`, which must be one of `allowed`; `fallback` when the field
// is absent. Anything else (another string, a number) is an InputError naming `file`:
// "<context>field 'key' must be one of a, b, c".
inline std::string JsonChoice(const nlohmann::json& obj, const char* key,
                              std::initializer_list<const char*> allowed, const char* fallback,
                              const std::string& file, const std::string& context = "") {
  if (!obj.contains(key)) return fallback;
  if (obj[key].is_string()) {
    const std::string v = obj[key].get<std::string>();
    for (const char* a : allowed)
      if (v == a) return v;
  }
  throw InputError(
      file, fmt::format("{}field '{}' must be one of {}", context, key, fmt::join(allowed, ", ")));
}

}  // namespace burdencal::io
