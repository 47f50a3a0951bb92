// hamilton — the error type for bad input files, thrown by every reader of the project (io, sky,
// sim, app).
#pragma once

#include <cstddef>
#include <stdexcept>
#include <string>
#include <utility>

namespace hamilton {

/// A problem in an input file. what() is "FILE:LINE: message" (or "FILE: message" when no line
/// applies, line() == 0), the form editors and CI logs recognise. The CLI prints what() and exits 1.
class InputError : public std::runtime_error {
 public:
  InputError(std::string file, std::size_t line, const std::string& message)
      : std::runtime_error(format(file, line, message)), file_(std::move(file)), line_(line), message_(message) {}

  const std::string& file() const noexcept { return file_; }
  /// 1-based line number; 0 when the problem is not on a particular line (e.g. a missing file).
  std::size_t line() const noexcept { return line_; }
  const std::string& message() const noexcept { return message_; }

 private:
  static std::string format(const std::string& file, std::size_t line, const std::string& message) {
    return line > 0 ? file + ":" + std::to_string(line) + ": " + message : file + ": " + message;
  }
  std::string file_;
  std::size_t line_;
  std::string message_;
};

}  // namespace hamilton
