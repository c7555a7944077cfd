// Errors raised at the boundary of burdencal (files, fields, values).
//
// Every failure a user can cause (a missing file, a field out of range, a video that does not
// decode) is reported as an InputError whose what() is one line naming the file, the field and
// what is wrong. The CLI prints that line and exits non-zero; nothing below the CLI calls exit().
#pragma once

#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace burdencal {

class InputError : public std::runtime_error {
 public:
  InputError(const std::string& file, const std::string& what)
      : std::runtime_error(file.empty() ? what : file + ": " + what), file_(file) {}
  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

// Throws InputError unless `ok`; `fmt_str` describes the problem.
template <typename... Args>
void Require(bool ok, const std::string& file, fmt::format_string<Args...> fmt_str,
             Args&&... args) {
  if (!ok) throw InputError(file, fmt::format(fmt_str, std::forward<Args>(args)...));
}

}  // namespace burdencal
