// Atomic output files: see atomic_file.h.
#include "burdencal/io/atomic_file.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <system_error>

#include "burdencal/io/error.h"

namespace burdencal::io {

std::filesystem::path TempPathFor(const std::filesystem::path& path) {
  // Hidden sibling that keeps the extension (video writers pick the container from it).
  const auto name = fmt::format(".{}.tmp{}{}", path.stem().string(), static_cast<long>(::getpid()),
                                path.extension().string());
  return path.parent_path() / name;
}

void CommitTemp(const std::filesystem::path& tmp, const std::filesystem::path& path) {
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw InputError(path.string(), "cannot write output file (rename failed)");
  }
}

void WriteFileAtomic(const std::filesystem::path& path, const std::string& content) {
  const auto tmp = TempPathFor(path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(path.string(), "cannot open output file for writing");
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    if (!out) {
      out.close();
      std::error_code ec;
      std::filesystem::remove(tmp, ec);
      throw InputError(path.string(), "write failed (disk full?)");
    }
  }
  CommitTemp(tmp, path);
}

void WriteJsonAtomic(const std::filesystem::path& path, const nlohmann::json& value) {
  WriteFileAtomic(path, value.dump(2) + "\n");
}

nlohmann::json ReadJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string(), "cannot open file (missing or unreadable)");
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(path.string(), fmt::format("not valid JSON ({})", e.what()));
  }
}

}  // namespace burdencal::io
