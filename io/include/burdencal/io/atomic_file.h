// Output files written under a temporary name and renamed into place.
//
// An interrupted run must never leave a half-written result nor destroy an earlier one
// (DESIGN.md, "Data contracts"). WriteFileAtomic writes `content` to a hidden temporary in the
// same directory (`.name.tmp<pid>.ext`), flushes it, and renames it over `path` (rename(2) is
// atomic within a file system). TempPathFor gives writers that need a file name (HDF5, video) the
// same scheme.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace burdencal::io {

// The temporary sibling of `path` that writers fill before CommitTemp renames it.
std::filesystem::path TempPathFor(const std::filesystem::path& path);

// Renames `tmp` over `path`; throws InputError (naming `path`) on failure.
void CommitTemp(const std::filesystem::path& tmp, const std::filesystem::path& path);

void WriteFileAtomic(const std::filesystem::path& path, const std::string& content);

// Pretty-printed JSON, newline-terminated, written atomically.
void WriteJsonAtomic(const std::filesystem::path& path, const nlohmann::json& value);

// Reads and parses a JSON file; InputError names the file and the parse error.
nlohmann::json ReadJsonFile(const std::filesystem::path& path);

}  // namespace burdencal::io
