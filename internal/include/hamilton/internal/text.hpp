// hamilton — text helpers for error messages and fixed-width fields, private to the libraries
// (one copy, so that a quoted value reads the same whichever reader reports it).
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

namespace hamilton::internal {

/// `text` as it appears in an error message: in double quotes, at most 40 bytes (then "..."), and
/// every byte outside printable ASCII, '"' and '\\' as \xNN, so a message never carries control
/// characters or megabytes of junk.
inline std::string quote(std::string_view text) {
  constexpr std::size_t kMaxShown = 40;
  constexpr char kHex[] = "0123456789ABCDEF";
  std::string out = "\"";
  for (std::size_t i = 0; i < text.size() && i < kMaxShown; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c < 0x20 || c >= 0x7F || c == '"' || c == '\\') {
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 0xF];
    } else {
      out += static_cast<char>(c);
    }
  }
  if (text.size() > kMaxShown) out += "...";
  out += '"';
  return out;
}

/// Reads exactly `count` decimal digits of `s` from `pos` into `value`. Returns false, leaving
/// `value` unchanged, if `s` is too short or any of them is not a digit (no sign, no spaces).
inline bool read_digits(std::string_view s, std::size_t pos, std::size_t count, int& value) {
  if (pos > s.size() || count > s.size() - pos) return false;
  int v = 0;
  for (std::size_t i = pos; i < pos + count; ++i) {
    if (s[i] < '0' || s[i] > '9') return false;
    v = v * 10 + (s[i] - '0');
  }
  value = v;
  return true;
}

}  // namespace hamilton::internal
