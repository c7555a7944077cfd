// Reading checked fields of JSON inputs (manifests, truth specifications): one rule and one
// error wording for every choice among names, so a manifest and a virtual-lab spec say the same.
#pragma once

#include <fmt/format.h>

#include <cmath>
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

// The number field `key` of `obj`, which must be finite and lie in [lo, hi]; `fallback` when the
// field is absent. Anything else is an InputError naming `file` and the field.
inline double JsonNumber(const nlohmann::json& obj, const char* key, double fallback, double lo,
                         double hi, const std::string& file) {
  if (!obj.contains(key)) return fallback;
  const auto& v = obj.at(key);
  if (!v.is_number()) throw InputError(file, fmt::format("field '{}' must be a number", key));
  const double x = v.get<double>();
  if (!std::isfinite(x) || x < lo || x > hi)
    throw InputError(file, fmt::format("field '{}' = {} is outside [{}, {}]", key, x, lo, hi));
  return x;
}

}  // namespace burdencal::io
