// Errors raised at the boundary of burdencal (files, fields, values).
//
// Every failure a user can cause (a missing file, a field out of range, a video that does not
// decode) is reported as an InputError whose what() is one line naming the file, the field and
// what is wrong. The CLI prints that line and exits non-zero; nothing below the CLI calls exit().
#pragma once

#include <stdexcept>
#include <string>

// Every raiser formats its message with fmt; included here for them.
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

}  // namespace burdencal
