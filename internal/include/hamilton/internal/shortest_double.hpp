// hamilton — the text of a double in the files hamilton writes: the shortest digits that parse back
// to the same double, laid out exactly as fmt's "{}" lays them out, so that files written through
// std::to_chars are byte for byte those written through fmt before.
#pragma once

#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <system_error>

namespace hamilton::internal {

/// Characters write_shortest() writes at most ("-0.0000" + 17 digits, or "-d.16digitse-308").
inline constexpr std::size_t kMaxShortestChars = 25;

/// Writes finite `value` at `out` (room for kMaxShortestChars) and returns the end. The digits are
/// std::to_chars' shortest round trip (those of fmt's Dragonbox: the shortest, nearest the exact
/// value). The layout is fmt's "{}": with the decimal exponent E of the first digit, fixed
/// notation when −4 ≤ E < 16 ("0.0001", "123", "1000000000000000"; no trailing ".0"), otherwise
/// d[.ddd]e±XX with at least two exponent digits ("1e-05", "1.5e+16", "5e-324"). Zero is "0", −0.0
/// is "-0". (Plain std::to_chars picks whichever of the two notations is shorter, e.g. "1e+05"
/// for 100000, and "general" switches at E ≥ the digit count: neither is fmt's rule.)
inline char* write_shortest(char* out, double value) {
  if (value == 0.0) {
    if (std::signbit(value)) *out++ = '-';
    *out++ = '0';
    return out;
  }
  char sci[32];
  const std::to_chars_result r = std::to_chars(sci, sci + sizeof sci, value, std::chars_format::scientific);
  // sci = [-]d[.ddd]e(+|-)XX[X]
  const char* p = sci;
  if (*p == '-') *out++ = *p++;
  const char* e = p;
  while (*e != 'e') ++e;
  int exp10 = 0;
  for (const char* x = e + 2; x < r.ptr; ++x) exp10 = 10 * exp10 + (*x - '0');
  if (e[1] == '-') exp10 = -exp10;
  if (exp10 < -4 || exp10 >= 16) {
    const std::size_t n = static_cast<std::size_t>(r.ptr - p);
    std::memcpy(out, p, n);
    return out + n;
  }
  // The digits without the point.
  char digits[20];
  std::size_t nd = 0;
  digits[nd++] = p[0];
  for (const char* x = p + 2; x < e; ++x) digits[nd++] = *x;  // p[1] is '.' when there are more digits
  if (exp10 < 0) {
    *out++ = '0';
    *out++ = '.';
    for (int z = exp10 + 1; z < 0; ++z) *out++ = '0';
    std::memcpy(out, digits, nd);
    return out + nd;
  }
  const std::size_t int_digits = static_cast<std::size_t>(exp10) + 1;
  if (nd <= int_digits) {
    std::memcpy(out, digits, nd);
    out += nd;
    for (std::size_t z = nd; z < int_digits; ++z) *out++ = '0';
    return out;
  }
  std::memcpy(out, digits, int_digits);
  out += int_digits;
  *out++ = '.';
  std::memcpy(out, digits + int_digits, nd - int_digits);
  return out + (nd - int_digits);
}

}  // namespace hamilton::internal
