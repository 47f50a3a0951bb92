// CCSDS time codes (ccsds::) and the lexical helpers shared by the AEM reader and writer. See aem.hpp
// and docs/aem.md for the conventions.
#include <hamilton/io/aem.hpp>
#include <hamilton/internal/text.hpp>

#include "aem_internal.hpp"

#include <erfa.h>
#include <fast_float/fast_float.h>
#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <optional>
#include <system_error>

namespace hamilton::io {
namespace {

constexpr double kSecondsPerDay = 86400.0;
// TAI − GPS time is fixed at 19 s (GPS time has no leap seconds since its 1980 origin).
constexpr double kTaiMinusGps = 19.0;

bool is_leap_year(int y) { return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0; }

// The field as from_chars takes it: without the one '+' the KVN syntax allows in front. nullopt
// for an empty field or a second sign ("+-1", "++1").
std::optional<std::string_view> without_plus(std::string_view s) {
  const bool plus = !s.empty() && s.front() == '+';
  if (plus) s.remove_prefix(1);
  if (s.empty() || s.front() == '+' || (plus && s.front() == '-')) return std::nullopt;
  return s;
}

}  // namespace

namespace detail {

bool is_blank(char c) { return c == ' ' || c == '\t'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_blank(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_blank(s.back())) s.remove_suffix(1);
  return s;
}

std::string upper(std::string_view s) {
  std::string r(s);
  for (char& c : r) {
    if (c >= 'a' && c <= 'z') c = static_cast<char>(c - 'a' + 'A');
  }
  return r;
}

std::optional<TimeSystem> time_system_from(std::string_view s) {
  const std::string u = upper(trim(s));
  if (u == "UTC") return TimeSystem::utc;
  if (u == "TAI") return TimeSystem::tai;
  if (u == "TT") return TimeSystem::tt;
  if (u == "GPS") return TimeSystem::gps;
  return std::nullopt;
}

bool parse_double(std::string_view s, double& value) {
  const std::optional<std::string_view> f = without_plus(s);
  if (!f) return false;
  double v = 0.0;
  const auto r = fast_float::from_chars(f->data(), f->data() + f->size(), v);
  if (r.ec != std::errc() || r.ptr != f->data() + f->size() || !std::isfinite(v)) return false;
  value = v;
  return true;
}

bool parse_int(std::string_view s, int& value) {
  const std::optional<std::string_view> f = without_plus(s);
  if (!f) return false;
  int v = 0;
  const auto r = std::from_chars(f->data(), f->data() + f->size(), v);
  if (r.ec != std::errc() || r.ptr != f->data() + f->size()) return false;
  value = v;
  return true;
}

std::string normalize_name(std::string_view s) {
  std::string r;
  bool pending_blank = false;
  for (char c : upper(trim(s))) {
    if (c == '_' || is_blank(c)) {
      pending_blank = true;
      continue;
    }
    if (pending_blank && !r.empty()) r.push_back(' ');
    pending_blank = false;
    r.push_back(c);
  }
  return r;
}

std::string parse_time_code(std::string_view text, TimeSystem ts, ccsds::TaiTime& out) {
  std::string_view s = text;
  if (!s.empty() && s.back() == 'Z') {
    if (ts != TimeSystem::utc) return "the 'Z' terminator means UTC, but the time system is not UTC";
    s.remove_suffix(1);
  }
  int year = 0, month = 0, day = 0;
  std::size_t pos = 0;
  if (!internal::read_digits(s, 0, 4, year) || s.size() < 5 || s[4] != '-') {
    return "expected YYYY-MM-DDThh:mm:ss[.d...] or YYYY-DDDThh:mm:ss[.d...]";
  }
  if (s.size() > 7 && s[7] == '-') {
    if (!internal::read_digits(s, 5, 2, month) || !internal::read_digits(s, 8, 2, day)) return "bad YYYY-MM-DD date";
    pos = 10;
  } else {
    int doy = 0;
    if (!internal::read_digits(s, 5, 3, doy)) return "expected YYYY-MM-DDThh:mm:ss[.d...] or YYYY-DDDThh:mm:ss[.d...]";
    const int ndays = is_leap_year(year) ? 366 : 365;
    if (doy < 1 || doy > ndays) return fmt::format("day of year {} is outside 1..{}", doy, ndays);
    static constexpr int kMonthDays[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    month = 1;
    day = doy;
    for (int m = 0; m < 12; ++m) {
      const int len = kMonthDays[m] + (m == 1 && is_leap_year(year) ? 1 : 0);
      if (day <= len) break;
      day -= len;
      ++month;
    }
    pos = 8;
  }
  int hour = 0, minute = 0, isec = 0;
  if (pos >= s.size() || s[pos] != 'T') return "expected 'T' between date and time";
  if (!internal::read_digits(s, pos + 1, 2, hour) || pos + 3 >= s.size() || s[pos + 3] != ':' ||
      !internal::read_digits(s, pos + 4, 2, minute) || pos + 6 >= s.size() || s[pos + 6] != ':' ||
      !internal::read_digits(s, pos + 7, 2, isec)) {
    return "expected hh:mm:ss after 'T'";
  }
  const std::size_t sec_begin = pos + 7;
  std::size_t sec_end = pos + 9;
  if (sec_end < s.size()) {
    if (s[sec_end] != '.' || sec_end + 1 >= s.size()) return "unexpected characters after the seconds";
    for (std::size_t i = sec_end + 1; i < s.size(); ++i) {
      if (s[i] < '0' || s[i] > '9') return "unexpected characters in the fraction of seconds";
    }
    sec_end = s.size();
  }
  double sec = 0.0;
  if (!parse_double(s.substr(sec_begin, sec_end - sec_begin), sec)) return "bad seconds";
  if (month < 1 || month > 12) return fmt::format("month {} is outside 1..12", month);
  if (hour > 23) return fmt::format("hour {} is outside 0..23", hour);
  if (minute > 59) return fmt::format("minute {} is outside 0..59", minute);
  if (ts == TimeSystem::utc && year < 1960) return "UTC before 1960 is not supported";
  (void)isec;

  // ERFA's "UTC" scale knows which days end with a leap second (86401 s long); other scales do not.
  const char* scale = ts == TimeSystem::utc ? "UTC" : (ts == TimeSystem::tt ? "TT" : "TAI");
  double d1 = 0.0, d2 = 0.0;
  const int j = eraDtf2d(scale, year, month, day, hour, minute, sec, &d1, &d2);
  if (j == -3) return fmt::format("day {} does not exist in {:04d}-{:02d}", day, year, month);
  if (j >= 2) return sec >= 60.0 ? "seconds = 60 only in UTC at the end of a day with a leap second"
                                 : "time is after the end of the day";
  if (j < 0) return "date or time out of range";
  ccsds::TaiTime t;
  switch (ts) {
    case TimeSystem::utc:
      if (eraUtctai(d1, d2, &t.jd1, &t.jd2) < 0) return "UTC date out of range";
      break;
    case TimeSystem::tt:
      eraTttai(d1, d2, &t.jd1, &t.jd2);
      break;
    case TimeSystem::gps:
      t = ccsds::add_seconds(ccsds::TaiTime{d1, d2}, kTaiMinusGps);
      break;
    case TimeSystem::tai:
      t = ccsds::TaiTime{d1, d2};
      break;
  }
  out = t;
  return {};
}

}  // namespace detail

namespace ccsds {

TaiTime parse_time(std::string_view text, std::string_view time_system) {
  const auto ts = detail::time_system_from(time_system);
  if (!ts) throw std::invalid_argument(fmt::format("time system '{}' is not supported (UTC, TAI, TT, GPS)", time_system));
  TaiTime t;
  const std::string err = detail::parse_time_code(text, *ts, t);
  if (!err.empty()) throw std::invalid_argument(fmt::format("bad CCSDS time '{}': {}", text, err));
  return t;
}

std::string format_utc(const TaiTime& t, int fraction_digits) {
  if (fraction_digits < 0 || fraction_digits > 9) throw std::invalid_argument("fraction_digits must be within 0..9");
  double u1 = 0.0, u2 = 0.0;
  if (!std::isfinite(t.jd1) || !std::isfinite(t.jd2) || eraTaiutc(t.jd1, t.jd2, &u1, &u2) < 0) {
    throw std::invalid_argument("instant cannot be expressed in UTC");
  }
  int y = 0, mo = 0, d = 0, hmsf[4] = {0, 0, 0, 0};
  if (eraD2dtf("UTC", fraction_digits, u1, u2, &y, &mo, &d, hmsf) < 0 || y < 1960 || y > 9999) {
    throw std::invalid_argument("instant cannot be expressed in UTC between 1960 and 9999");
  }
  std::string s = fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}", y, mo, d, hmsf[0], hmsf[1], hmsf[2]);
  if (fraction_digits > 0) s += fmt::format(".{:0{}d}", hmsf[3], fraction_digits);
  return s;
}

double seconds_between(const TaiTime& from, const TaiTime& to) {
  // Differences of like parts first: both are exact or nearly so, and keep the small fraction.
  return ((to.jd1 - from.jd1) + (to.jd2 - from.jd2)) * kSecondsPerDay;
}

TaiTime add_seconds(const TaiTime& t, double seconds) {
  const double days = seconds / kSecondsPerDay;
  const double whole = std::floor(days);
  return TaiTime{t.jd1 + whole, t.jd2 + (days - whole)};
}

}  // namespace ccsds

}  // namespace hamilton::io
