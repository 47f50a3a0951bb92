// hamilton — private helpers shared by the AEM units: aem.cpp (CCSDS time codes and these helpers),
// aem_parse.cpp (the reader) and aem_write.cpp (the writer). Not installed; only io/src includes it.
#pragma once

#include <hamilton/io/aem.hpp>

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>

namespace hamilton::io::detail {

// 504.0-B-1/B-2 6.6.1: AEM lines are at most 254 characters.
inline constexpr std::size_t kAemMaxLineLength = 254;

enum class TimeSystem { utc, tai, tt, gps };

// A blank of KVN text: space or TAB.
bool is_blank(char c);
// `s` without leading and trailing blanks.
std::string_view trim(std::string_view s);
// `s` with a-z turned into A-Z (KVN values compare case-insensitively).
std::string upper(std::string_view s);
// A frame name for comparison: upper case, runs of blanks and '_' as one blank, trimmed
// ("EME2000", "eme 2000" and "EME_2000" compare equal).
std::string normalize_name(std::string_view s);

// "UTC", "TAI", "TT" or "GPS" in any case, surrounding blanks allowed; nullopt otherwise.
std::optional<TimeSystem> time_system_from(std::string_view s);

// Strict number syntax: an optional '+' (which std/fast_float from_chars do not take) and a
// finite value that uses the whole field. False, `value` untouched, otherwise.
bool parse_double(std::string_view s, double& value);
// The same syntax for an integer that fits an int.
bool parse_int(std::string_view s, int& value);

// Parses a CCSDS time code A or B in time system `ts`; returns an empty string on success, else the
// reason. Errors are values here so that the reader can attach file and line without catching
// exceptions.
std::string parse_time_code(std::string_view text, TimeSystem ts, ccsds::TaiTime& out);

}  // namespace hamilton::io::detail
