// libFuzzer target: arbitrary bytes as a UTC time string, given to the two parsers that read one
// (hamilton::Instant::from_utc_iso for pointing and the simulator's scenario epoch, and
// ccsds::parse_time for AEM, which also reads day-of-year forms and other time systems). Each must
// reject bad text with its documented exception and nothing else; and where both accept the same
// text they must agree on the instant (TT) to 10 µs — the parsers were written separately, so
// this is a differential test.
#include <hamilton/io/aem.hpp>
#include <hamilton/sky/earth_frames.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace {
// TT as two-part Julian date → seconds relative to a common reference, keeping the precision of
// the split.
double seconds_apart(const hamilton::sky::JulianDate& a, const hamilton::sky::JulianDate& b) {
  return ((a.jd1 - b.jd1) + (a.jd2 - b.jd2)) * 86400.0;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  std::optional<hamilton::sky::JulianDate> iso, ccsds;
  try {
    iso = hamilton::sky::Instant::from_utc_iso(text).tt();
  } catch (const hamilton::sky::TimeError&) {
  }
  try {
    const hamilton::io::ccsds::TaiTime t = hamilton::io::ccsds::parse_time(text, "UTC");
    ccsds = hamilton::sky::JulianDate{t.jd1, t.jd2 + 32.184 / 86400.0};
  } catch (const std::invalid_argument&) {
  }
  const double tolerance = 1e-5;  // [s]
  if (iso && ccsds && !(std::abs(seconds_apart(*iso, *ccsds)) <= tolerance)) __builtin_trap();
  return 0;
}
