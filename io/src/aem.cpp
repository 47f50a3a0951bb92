// hamilton — CCSDS AEM (KVN) writer and reader. See aem.hpp and docs/aem.md for the conventions.
#include <hamilton/io/aem.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/internal/text.hpp>

#include <erfa.h>
#include <fast_float/fast_float.h>
#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <ctime>
#include <fstream>
#include <istream>
#include <ostream>
#include <sstream>
#include <system_error>
#include <utility>

namespace hamilton::io {
namespace {

constexpr double kSecondsPerDay = 86400.0;
// 504.0-B-1/B-2 6.6.1: AEM lines are at most 254 characters.
constexpr std::size_t kMaxLineLength = 254;
// TAI − GPS time is fixed at 19 s (GPS time has no leap seconds since its 1980 origin).
constexpr double kTaiMinusGps = 19.0;

enum class TimeSystem { utc, tai, tt, gps };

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

bool is_leap_year(int y) { return (y % 4 == 0 && y % 100 != 0) || y % 400 == 0; }

// Strict number syntax: an optional '+' (which std/fast_float from_chars do not take) and a
// finite value that uses the whole field.
bool parse_double(std::string_view s, double& value) {
  const char* first = s.data();
  const char* last = first + s.size();
  if (first != last && *first == '+') ++first;
  if (first == last || *first == '+' || (*first == '-' && s.front() == '+')) return false;
  double v = 0.0;
  const auto r = fast_float::from_chars(first, last, v);
  if (r.ec != std::errc() || r.ptr != last || !std::isfinite(v)) return false;
  value = v;
  return true;
}

bool parse_int(std::string_view s, int& value) {
  const char* first = s.data();
  const char* last = first + s.size();
  if (first != last && *first == '+') ++first;
  if (first == last || *first == '+' || (*first == '-' && s.front() == '+')) return false;
  int v = 0;
  const auto r = std::from_chars(first, last, v);
  if (r.ec != std::errc() || r.ptr != last) return false;
  value = v;
  return true;
}

// Parses a CCSDS time code A or B; returns an empty string on success, else the reason. Errors are
// values here so that the reader can attach file and line without catching exceptions.
std::string parse_time_impl(std::string_view text, TimeSystem ts, ccsds::TaiTime& out) {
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

// ---------------------------------------------------------------------------------------------
// Line input: CR, LF, CR LF and LF CR all end a line (504.0-B-2 6.6.6).
// ---------------------------------------------------------------------------------------------
class LineReader {
 public:
  LineReader(std::streambuf* sb, const std::string& source) : sb_(sb), source_(source) {}

  /// Next line (TABs turned into blanks); false at end of input.
  bool next(std::string& line) {
    using traits = std::streambuf::traits_type;
    line.clear();
    if (sb_ == nullptr) return false;
    int c = sb_->sbumpc();
    if (traits::eq_int_type(c, traits::eof())) return false;
    ++number_;
    while (!traits::eq_int_type(c, traits::eof())) {
      const char ch = traits::to_char_type(c);
      if (ch == '\n' || ch == '\r') {
        const int n = sb_->sgetc();
        if (!traits::eq_int_type(n, traits::eof()) && traits::to_char_type(n) == (ch == '\n' ? '\r' : '\n')) {
          sb_->sbumpc();
        }
        return true;
      }
      const auto uc = static_cast<unsigned char>(ch);
      if (ch == '\t') {
        line.push_back(' ');
      } else if (uc < 0x20 || uc > 0x7E) {
        throw InputError(source_, number_,
                         fmt::format("column {}: byte 0x{:02X} is not printable ASCII", line.size() + 1, uc));
      } else {
        line.push_back(ch);
      }
      if (line.size() > kMaxLineLength) {
        throw InputError(source_, number_, fmt::format("line longer than {} characters", kMaxLineLength));
      }
      c = sb_->sbumpc();
    }
    return true;
  }
  std::size_t number() const { return number_; }

 private:
  std::streambuf* sb_;
  const std::string& source_;
  std::size_t number_ = 0;
};

class ViewBuf : public std::streambuf {
 public:
  explicit ViewBuf(std::string_view s) {
    // The buffer is only read; streambuf's interface just lacks a const get area.
    char* p = const_cast<char*>(s.data());
    setg(p, p, p + s.size());
  }
};

// ---------------------------------------------------------------------------------------------
// Reader
// ---------------------------------------------------------------------------------------------
enum class Kind { blank, comment, kvn, other };

struct Line {
  Kind kind = Kind::blank;
  std::string_view text;   // trimmed line (other), or comment text
  std::string_view key;    // kvn
  std::string_view value;  // kvn
};

struct Value {
  std::string text;
  std::size_t line = 0;
};

bool valid_keyword(std::string_view k) {
  if (k.empty()) return false;
  return std::all_of(k.begin(), k.end(), [](char c) { return (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_'; });
}

constexpr std::string_view kMetaKeys1[] = {"OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME_A",
                                           "REF_FRAME_B", "ATTITUDE_DIR", "TIME_SYSTEM", "START_TIME",
                                           "USEABLE_START_TIME", "USEABLE_STOP_TIME", "STOP_TIME",
                                           "ATTITUDE_TYPE", "QUATERNION_TYPE", "EULER_ROT_SEQ", "RATE_FRAME",
                                           "INTERPOLATION_METHOD", "INTERPOLATION_DEGREE"};
constexpr std::string_view kMetaKeys2[] = {"OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME_A",
                                           "REF_FRAME_B", "TIME_SYSTEM", "START_TIME", "USEABLE_START_TIME",
                                           "USEABLE_STOP_TIME", "STOP_TIME", "ATTITUDE_TYPE", "EULER_ROT_SEQ",
                                           "ANGVEL_FRAME", "RATE_FRAME", "INTERPOLATION_METHOD",
                                           "INTERPOLATION_DEGREE"};
constexpr std::string_view kTypes1[] = {"QUATERNION", "QUATERNION/DERIVATIVE", "QUATERNION/RATE", "EULER_ANGLE",
                                        "EULER_ANGLE/RATE", "SPIN", "SPIN/NUTATION"};
constexpr std::string_view kTypes2[] = {"QUATERNION", "QUATERNION/DERIVATIVE", "QUATERNION/ANGVEL",
                                        "EULER_ANGLE", "EULER_ANGLE/DERIVATIVE", "EULER_ANGLE/ANGVEL",
                                        "SPIN", "SPIN/NUTATION", "SPIN/NUTATION_MOM"};

template <std::size_t N>
bool contains(const std::string_view (&list)[N], std::string_view s) {
  return std::find(std::begin(list), std::end(list), s) != std::end(list);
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

const char* version_name(AemVersion v) { return v == AemVersion::v1_0 ? "1.0" : "2.0"; }

class Parser {
 public:
  Parser(std::streambuf* sb, const std::string& source, std::string_view reference_epoch,
         const AemReadOptions& options)
      : lines_(sb, source), source_(source), options_(options) {
    const std::string err = parse_time_impl(trim(reference_epoch), TimeSystem::utc, reference_);
    if (!err.empty()) {
      throw std::invalid_argument(fmt::format("reference epoch '{}': {}", reference_epoch, err));
    }
  }

  AemMessage run() {
    AemMessage msg;
    parse_header(msg.header);
    version_ = msg.header.version;
    // parse_header stopped at the first META_START.
    while (true) {
      msg.segments.push_back(parse_segment());
      Line l;
      if (!next_nonblank(l)) break;
      if (l.kind == Kind::other && l.text == "META_START") continue;
      if (l.kind == Kind::comment) fail("COMMENT is not allowed after DATA_STOP");
      fail("expected META_START or the end of the file after DATA_STOP");
    }
    return msg;
  }

 private:
  [[noreturn]] void fail(const std::string& message) const { throw InputError(source_, lines_.number(), message); }
  [[noreturn]] void fail_at(std::size_t line, const std::string& message) const {
    throw InputError(source_, line, message);
  }

  Line classify() {
    Line l;
    const std::string_view t = trim(buffer_);
    if (t.empty()) return l;
    const std::size_t blank = t.find(' ');
    if (t.substr(0, blank) == "COMMENT") {
      l.kind = Kind::comment;
      l.text = blank == std::string_view::npos ? std::string_view{} : trim(t.substr(blank));
      return l;
    }
    const std::size_t eq = t.find('=');
    if (eq != std::string_view::npos) {
      l.kind = Kind::kvn;
      l.key = trim(t.substr(0, eq));
      l.value = trim(t.substr(eq + 1));
      if (!valid_keyword(l.key)) {
        fail(fmt::format("'{}' is not a keyword (upper-case letters, digits and '_' only)", l.key));
      }
      if (l.value.empty()) fail(fmt::format("{}: empty value", l.key));
      return l;
    }
    l.kind = Kind::other;
    l.text = t;
    return l;
  }

  bool next_line(Line& l) {
    if (!lines_.next(buffer_)) return false;
    l = classify();
    return true;
  }
  bool next_nonblank(Line& l) {
    while (next_line(l)) {
      if (l.kind != Kind::blank) return true;
    }
    return false;
  }

  void parse_header(AemHeader& h) {
    Line l;
    if (!next_nonblank(l)) fail_at(0, "empty file: expected CCSDS_AEM_VERS");
    if (l.kind != Kind::kvn || l.key != "CCSDS_AEM_VERS") {
      fail("the first non-blank line must be CCSDS_AEM_VERS = 1.0 or 2.0");
    }
    if (l.value == "1.0") {
      h.version = AemVersion::v1_0;
    } else if (l.value == "2.0") {
      h.version = AemVersion::v2_0;
    } else {
      fail(fmt::format("CCSDS_AEM_VERS: unsupported version '{}' (supported: 1.0, 2.0)", l.value));
    }
    const bool v2 = h.version == AemVersion::v2_0;
    bool keyword_seen = false;
    bool have_creation = false, have_originator = false;
    while (true) {
      if (!next_nonblank(l)) fail("end of file in the header: expected META_START");
      if (l.kind == Kind::comment) {
        if (keyword_seen) fail("COMMENT is allowed in the header only right after CCSDS_AEM_VERS");
        h.comments.emplace_back(l.text);
        continue;
      }
      if (l.kind == Kind::other && l.text == "META_START") break;
      if (l.kind != Kind::kvn) fail(fmt::format("expected a header keyword or META_START, found '{}'", l.text));
      keyword_seen = true;
      auto set_once = [&](auto& field, bool& have) {
        if (have) fail(fmt::format("{}: duplicate keyword", l.key));
        have = true;
        field = std::string(l.value);
      };
      bool have_class = h.classification.has_value(), have_id = h.message_id.has_value();
      if (l.key == "CREATION_DATE") {
        ccsds::TaiTime t;
        const std::string err = parse_time_impl(l.value, TimeSystem::utc, t);
        if (!err.empty()) fail(fmt::format("CREATION_DATE: bad time '{}': {}", l.value, err));
        set_once(h.creation_date, have_creation);
      } else if (l.key == "ORIGINATOR") {
        set_once(h.originator, have_originator);
      } else if (v2 && l.key == "MESSAGE_ID") {
        set_once(h.message_id, have_id);
      } else if (v2 && l.key == "CLASSIFICATION") {
        set_once(h.classification, have_class);
      } else if (l.key == "CCSDS_AEM_VERS") {
        fail("CCSDS_AEM_VERS: duplicate keyword");
      } else {
        fail(fmt::format("{}: not an AEM {} header keyword", l.key, version_name(h.version)));
      }
    }
    if (!have_creation) fail("the header lacks the mandatory CREATION_DATE");
    if (!have_originator) fail("the header lacks the mandatory ORIGINATOR");
  }

  // Parses one segment; the current line is its META_START.
  AemSegment parse_segment() {
    AemSegment seg;
    seg.source = source_;
    seg.meta_line = lines_.number();
    const bool v2 = version_ == AemVersion::v2_0;
    std::vector<std::pair<std::string, Value>> kv;
    auto find = [&](std::string_view key) -> const Value* {
      for (const auto& [k, v] : kv) {
        if (k == key) return &v;
      }
      return nullptr;
    };
    Line l;
    while (true) {
      if (!next_nonblank(l)) fail(fmt::format("end of file in the metadata block opened at line {}", seg.meta_line));
      if (l.kind == Kind::comment) {
        if (!kv.empty()) fail("COMMENT is allowed in metadata only before the first keyword");
        seg.metadata.comments.emplace_back(l.text);
        continue;
      }
      if (l.kind == Kind::other && l.text == "META_STOP") break;
      if (l.kind != Kind::kvn) fail(fmt::format("expected a metadata keyword or META_STOP, found '{}'", l.text));
      const bool known = v2 ? contains(kMetaKeys2, l.key) : contains(kMetaKeys1, l.key);
      if (!known) {
        std::string hint;
        if (v2 && (l.key == "ATTITUDE_DIR" || l.key == "QUATERNION_TYPE")) {
          hint = " (AEM 2.0 removed it: the direction is always A to B and the order Q1 Q2 Q3 QC)";
        } else if (l.key == "CREATION_DATE" || l.key == "ORIGINATOR") {
          hint = " (it belongs in the header)";
        }
        fail(fmt::format("{}: not an AEM {} metadata keyword{}", l.key, version_name(version_), hint));
      }
      if (find(l.key) != nullptr) fail(fmt::format("{}: duplicate keyword", l.key));
      kv.emplace_back(std::string(l.key), Value{std::string(l.value), lines_.number()});
    }
    const std::size_t stop_line = lines_.number();
    AemMetadata& m = seg.metadata;
    auto required = [&](std::string_view key) -> const Value& {
      const Value* v = find(key);
      if (v == nullptr) fail_at(stop_line, fmt::format("the metadata block lacks the mandatory {}", key));
      return *v;
    };
    auto optional_value = [&](std::string_view key) -> std::optional<std::string> {
      const Value* v = find(key);
      return v != nullptr ? std::optional<std::string>(v->text) : std::nullopt;
    };
    m.object_name = required("OBJECT_NAME").text;
    m.object_id = required("OBJECT_ID").text;
    m.center_name = optional_value("CENTER_NAME");
    m.ref_frame_a = required("REF_FRAME_A").text;
    const Value& frame_b = required("REF_FRAME_B");
    m.ref_frame_b = frame_b.text;
    if (normalize_name(m.ref_frame_a) == normalize_name(m.ref_frame_b)) {
      fail_at(frame_b.line, "REF_FRAME_B: the same frame as REF_FRAME_A");
    }
    const Value& tsv = required("TIME_SYSTEM");
    const auto ts = time_system_from(tsv.text);
    if (!ts) fail_at(tsv.line, fmt::format("TIME_SYSTEM: '{}' is not supported (UTC, TAI, TT, GPS)", tsv.text));
    time_system_ = *ts;
    m.time_system = upper(tsv.text);

    const Value& type = required("ATTITUDE_TYPE");
    m.attitude_type = upper(type.text);
    if (!(v2 ? contains(kTypes2, m.attitude_type) : contains(kTypes1, m.attitude_type))) {
      fail_at(type.line, fmt::format("ATTITUDE_TYPE: '{}' is not an AEM {} attitude type", type.text,
                                     version_name(version_)));
    }
    if (m.attitude_type == "QUATERNION") {
      extra_count_ = 0;
    } else if (m.attitude_type == "QUATERNION/DERIVATIVE") {
      extra_count_ = 4;
    } else if (m.attitude_type == "QUATERNION/RATE" || m.attitude_type == "QUATERNION/ANGVEL") {
      extra_count_ = 3;
    } else {
      fail_at(type.line, fmt::format("ATTITUDE_TYPE: {} is valid AEM but not supported here (quaternion types only)",
                                     m.attitude_type));
    }
    if (!v2) {
      const Value& dir = required("ATTITUDE_DIR");
      const std::string d = upper(dir.text);
      if (d == "A2B") {
        m.attitude_dir = AemAttitudeDir::a2b;
      } else if (d == "B2A") {
        m.attitude_dir = AemAttitudeDir::b2a;
      } else {
        fail_at(dir.line, fmt::format("ATTITUDE_DIR: '{}' is neither A2B nor B2A", dir.text));
      }
      const Value& qt = required("QUATERNION_TYPE");
      const std::string q = upper(qt.text);
      if (q == "FIRST") {
        m.quaternion_order = AemQuaternionOrder::scalar_first;
      } else if (q == "LAST") {
        m.quaternion_order = AemQuaternionOrder::scalar_last;
      } else {
        fail_at(qt.line, fmt::format("QUATERNION_TYPE: '{}' is neither FIRST nor LAST", qt.text));
      }
    }
    m.euler_rot_seq = optional_value("EULER_ROT_SEQ");
    m.rate_frame = optional_value("RATE_FRAME");
    if (!m.rate_frame) m.rate_frame = optional_value("ANGVEL_FRAME");
    m.interpolation_method = optional_value("INTERPOLATION_METHOD");
    if (const Value* deg = find("INTERPOLATION_DEGREE")) {
      int d = 0;
      if (!parse_int(deg->text, d) || d < 0) {
        fail_at(deg->line, fmt::format("INTERPOLATION_DEGREE: '{}' is not a non-negative integer", deg->text));
      }
      m.interpolation_degree = d;
    } else if (v2 && m.interpolation_method) {
      fail_at(stop_line, "INTERPOLATION_METHOD needs INTERPOLATION_DEGREE");
    }

    auto time_of = [&](const Value& v, std::string_view key) {
      ccsds::TaiTime t;
      const std::string err = parse_time_impl(v.text, time_system_, t);
      if (!err.empty()) fail_at(v.line, fmt::format("{}: bad time '{}': {}", key, v.text, err));
      return ccsds::seconds_between(reference_, t);
    };
    const Value& start = required("START_TIME");
    const Value& stop = required("STOP_TIME");
    m.start_time = start.text;
    m.stop_time = stop.text;
    seg.start_t = time_of(start, "START_TIME");
    seg.stop_t = time_of(stop, "STOP_TIME");
    if (seg.stop_t < seg.start_t) fail_at(stop.line, "STOP_TIME is before START_TIME");
    if (const Value* us = find("USEABLE_START_TIME")) {
      m.useable_start_time = us->text;
      seg.useable_start_t = time_of(*us, "USEABLE_START_TIME");
      if (*seg.useable_start_t < seg.start_t || *seg.useable_start_t > seg.stop_t) {
        fail_at(us->line, "USEABLE_START_TIME is outside START_TIME..STOP_TIME");
      }
    }
    if (const Value* ue = find("USEABLE_STOP_TIME")) {
      m.useable_stop_time = ue->text;
      seg.useable_stop_t = time_of(*ue, "USEABLE_STOP_TIME");
      if (*seg.useable_stop_t < seg.start_t || *seg.useable_stop_t > seg.stop_t) {
        fail_at(ue->line, "USEABLE_STOP_TIME is outside START_TIME..STOP_TIME");
      }
      if (seg.useable_start_t && *seg.useable_stop_t < *seg.useable_start_t) {
        fail_at(ue->line, "USEABLE_STOP_TIME is before USEABLE_START_TIME");
      }
    }

    if (!next_nonblank(l)) fail("end of file after META_STOP: expected DATA_START");
    if (l.kind != Kind::other || l.text != "DATA_START") {
      fail(l.kind == Kind::comment ? "COMMENT is not allowed between META_STOP and DATA_START"
                                   : "expected DATA_START after META_STOP");
    }
    parse_data(seg);
    return seg;
  }

  void parse_data(AemSegment& seg) {
    const std::size_t data_line = lines_.number();
    const AemMetadata& m = seg.metadata;
    const bool first = m.quaternion_order == AemQuaternionOrder::scalar_first;
    const char* const qnames_first[4] = {"QC", "Q1", "Q2", "Q3"};
    const char* const qnames_last[4] = {"Q1", "Q2", "Q3", "QC"};
    const char* const* qnames = first ? qnames_first : qnames_last;
    const char* const dot_first[4] = {"QC_DOT", "Q1_DOT", "Q2_DOT", "Q3_DOT"};
    const char* const dot_last[4] = {"Q1_DOT", "Q2_DOT", "Q3_DOT", "QC_DOT"};
    const char* const rate1[4] = {"X_RATE", "Y_RATE", "Z_RATE", ""};
    const char* const angvel2[4] = {"ANGVEL_X", "ANGVEL_Y", "ANGVEL_Z", ""};
    const char* const* xnames = extra_count_ == 4 ? (first ? dot_first : dot_last)
                                                  : (version_ == AemVersion::v1_0 ? rate1 : angvel2);
    const std::size_t nfields = 5 + static_cast<std::size_t>(extra_count_);
    Line l;
    std::string_view fields[9];
    while (true) {
      if (!next_nonblank(l)) fail(fmt::format("end of file in the data block opened at line {} (missing DATA_STOP)", data_line));
      if (l.kind == Kind::comment) {
        if (!seg.records.empty()) fail("COMMENT is not allowed between data lines");
        seg.data_comments.emplace_back(l.text);
        continue;
      }
      if (l.kind == Kind::kvn) fail(fmt::format("{}: keyword inside a data block (missing DATA_STOP?)", l.key));
      if (l.text == "DATA_STOP") break;
      if (l.text == "META_START" || l.text == "META_STOP" || l.text == "DATA_START") {
        fail(fmt::format("{} inside a data block (missing DATA_STOP?)", l.text));
      }
      // Split on blanks.
      std::size_t n = 0;
      std::string_view rest = l.text;
      while (!rest.empty()) {
        const std::size_t end = rest.find(' ');
        const std::string_view tok = rest.substr(0, end);
        if (n < 9) fields[n] = tok;
        ++n;
        if (end == std::string_view::npos) break;
        rest = trim(rest.substr(end));
      }
      if (n != nfields) {
        std::string expected = fmt::format("EPOCH {} {} {} {}", qnames[0], qnames[1], qnames[2], qnames[3]);
        for (int i = 0; i < extra_count_; ++i) expected += std::string(" ") + xnames[i];
        fail(fmt::format("{} data line needs {} fields ({}), found {}", m.attitude_type, nfields, expected, n));
      }
      AemRecord rec;
      rec.line = lines_.number();
      ccsds::TaiTime epoch;
      const std::string err = parse_time_impl(fields[0], time_system_, epoch);
      if (!err.empty()) fail(fmt::format("EPOCH: bad time '{}': {}", fields[0], err));
      rec.t = ccsds::seconds_between(reference_, epoch);
      if (!seg.records.empty() && !(rec.t > seg.records.back().t)) {
        fail(fmt::format("EPOCH {} is not after the previous data line's epoch", fields[0]));
      }
      if (rec.t < seg.start_t || rec.t > seg.stop_t) {
        fail(fmt::format("EPOCH {} is outside START_TIME..STOP_TIME ({} .. {})", fields[0], m.start_time, m.stop_time));
      }
      double c[4];
      for (int i = 0; i < 4; ++i) {
        if (!parse_double(fields[1 + i], c[i])) {
          fail(fmt::format("{}: '{}' is not a finite number", qnames[i], fields[1 + i]));
        }
      }
      for (int i = 0; i < extra_count_; ++i) {
        if (!parse_double(fields[5 + i], rec.extra[static_cast<std::size_t>(i)])) {
          fail(fmt::format("{}: '{}' is not a finite number", xnames[i], fields[5 + i]));
        }
      }
      rec.extra_count = extra_count_;
      const Quaternion q_file =
          first ? Quaternion::from_wxyz(c[0], c[1], c[2], c[3]) : Quaternion::from_xyzw(c[0], c[1], c[2], c[3]);
      const double norm = q_file.norm();
      if (!(std::abs(norm - 1.0) <= options_.unit_tolerance)) {
        fail(fmt::format("quaternion norm {:.9f} differs from 1 by more than {:g}", norm, options_.unit_tolerance));
      }
      const Quaternion q_unit = Quaternion::from_xyzw(q_file.xyzw() / norm);
      // The file holds the quaternion "from X to Y" of ATTITUDE_DIR = X2Y, which is our q_X_Y.
      rec.q_A_B = m.attitude_dir == AemAttitudeDir::a2b ? q_unit : q_unit.conjugate();
      seg.records.push_back(rec);
    }
    if (seg.records.empty()) fail("the data block has no data lines");
  }

  LineReader lines_;
  const std::string& source_;
  AemReadOptions options_;
  ccsds::TaiTime reference_;
  AemVersion version_ = AemVersion::v2_0;
  TimeSystem time_system_ = TimeSystem::utc;
  int extra_count_ = 0;
  std::string buffer_;
};

// ---------------------------------------------------------------------------------------------
// Writer helpers
// ---------------------------------------------------------------------------------------------
void check_text(std::string_view what, std::string_view s, bool comment) {
  if (!comment && s.empty()) throw std::invalid_argument(fmt::format("AEM {}: empty value", what));
  for (char c : s) {
    const auto uc = static_cast<unsigned char>(c);
    if (uc < 0x20 || uc > 0x7E) throw std::invalid_argument(fmt::format("AEM {}: not printable ASCII", what));
  }
  if (comment) return;
  if (trim(s) != s) throw std::invalid_argument(fmt::format("AEM {}: leading or trailing blanks", what));
  const bool has_upper = std::any_of(s.begin(), s.end(), [](char c) { return c >= 'A' && c <= 'Z'; });
  const bool has_lower = std::any_of(s.begin(), s.end(), [](char c) { return c >= 'a' && c <= 'z'; });
  if (has_upper && has_lower) {
    throw std::invalid_argument(fmt::format("AEM {} '{}': text values must be all upper or all lower case", what, s));
  }
}

void put_line(std::string& out, std::string_view line) {
  if (line.size() > kMaxLineLength) {
    throw std::invalid_argument(fmt::format("AEM line longer than {} characters: '{}...'", kMaxLineLength,
                                            line.substr(0, 40)));
  }
  out.append(line);
  out.push_back('\n');
}

void put_kv(std::string& out, std::string_view key, std::string_view value) {
  put_line(out, fmt::format("{} = {}", key, value));
}

// 16 significant digits in fixed point for |v| ≤ 1 (504.0-B-2 6.8.4.1); never "-0".
std::string format_component(double v) {
  if (std::abs(v) < 5e-16) v = 0.0;
  return fmt::format("{:.15f}", v);
}

std::string now_utc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  return fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}", tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday,
                     tm.tm_hour, tm.tm_min, tm.tm_sec);
}

std::string build_aem(const std::vector<AttitudeSample>& samples, std::string_view epoch_utc,
                      const AemWriteOptions& o) {
  const bool v2 = o.version == AemVersion::v2_0;
  if (v2 && o.attitude_dir != AemAttitudeDir::a2b) {
    throw std::invalid_argument("AEM 2.0 has no ATTITUDE_DIR: the quaternion is always from A to B");
  }
  if (v2 && o.quaternion_order != AemQuaternionOrder::scalar_last) {
    throw std::invalid_argument("AEM 2.0 has no QUATERNION_TYPE: the order is always Q1 Q2 Q3 QC");
  }
  if (o.time_fraction_digits < 0 || o.time_fraction_digits > 9) {
    throw std::invalid_argument("AEM time_fraction_digits must be within 0..9");
  }
  if (samples.empty()) throw std::invalid_argument("AEM writer: no samples");
  if (!v2 && o.message_id) throw std::invalid_argument("AEM 1.0 has no MESSAGE_ID");
  check_text("inertial_frame", o.inertial_frame, false);
  check_text("body_frame", o.body_frame, false);
  if (normalize_name(o.inertial_frame) == normalize_name(o.body_frame)) {
    throw std::invalid_argument("AEM writer: inertial_frame and body_frame are the same frame");
  }
  check_text("object_name", o.object_name, false);
  check_text("object_id", o.object_id, false);
  if (o.center_name) check_text("center_name", *o.center_name, false);
  check_text("originator", o.originator, false);
  if (o.message_id) check_text("message_id", *o.message_id, false);
  if (o.interpolation_method) check_text("interpolation_method", *o.interpolation_method, false);
  if (o.interpolation_method.has_value() != o.interpolation_degree.has_value()) {
    throw std::invalid_argument("AEM writer: interpolation_method and interpolation_degree go together");
  }
  if (o.interpolation_degree && *o.interpolation_degree < 0) {
    throw std::invalid_argument("AEM writer: interpolation_degree must be >= 0");
  }
  for (const auto& c : o.header_comments) check_text("comment", c, true);
  for (const auto& c : o.metadata_comments) check_text("comment", c, true);

  const ccsds::TaiTime epoch = ccsds::parse_time(trim(epoch_utc), "UTC");
  const int ndp = o.time_fraction_digits;
  auto stamp = [&](double t, std::string_view what) {
    if (!std::isfinite(t)) throw std::invalid_argument(fmt::format("AEM writer: {} is not finite", what));
    return ccsds::format_utc(ccsds::add_seconds(epoch, t), ndp);
  };
  std::string creation = o.creation_date.empty() ? now_utc() : o.creation_date;
  (void)ccsds::parse_time(creation, "UTC");
  check_text("creation_date", creation, false);

  // Data lines first, so that every check happens before any text is produced.
  std::vector<std::string> epochs;
  epochs.reserve(samples.size());
  for (std::size_t i = 0; i < samples.size(); ++i) {
    epochs.push_back(stamp(samples[i].t, "sample time"));
    if (i > 0 && !(samples[i].t > samples[i - 1].t && epochs[i] > epochs[i - 1])) {
      throw std::invalid_argument(fmt::format(
          "AEM writer: sample {} (t = {} s) is not after the previous one at {} decimals of seconds", i,
          samples[i].t, ndp));
    }
    if (!samples[i].q_I_B.is_unit(1e-6)) {
      throw std::invalid_argument(fmt::format("AEM writer: sample {} q_I_B is not a unit quaternion", i));
    }
  }
  const std::string start = o.start_t ? stamp(*o.start_t, "start_t") : epochs.front();
  const std::string stop = o.stop_t ? stamp(*o.stop_t, "stop_t") : epochs.back();
  // Same-format time strings order as the instants do (a leap second's ":60" sorts after ":59").
  if (start > epochs.front() || stop < epochs.back()) {
    throw std::invalid_argument("AEM writer: start_t..stop_t must enclose every sample");
  }
  std::optional<std::string> ustart, ustop;
  if (o.useable_start_t) ustart = stamp(*o.useable_start_t, "useable_start_t");
  if (o.useable_stop_t) ustop = stamp(*o.useable_stop_t, "useable_stop_t");
  if ((ustart && (*ustart < start || *ustart > stop)) || (ustop && (*ustop < start || *ustop > stop)) ||
      (ustart && ustop && *ustop < *ustart)) {
    throw std::invalid_argument("AEM writer: useable times must lie within start..stop, in order");
  }

  std::string out;
  out.reserve(512 + samples.size() * 100);
  put_kv(out, "CCSDS_AEM_VERS", v2 ? "2.0" : "1.0");
  for (const auto& c : o.header_comments) put_line(out, c.empty() ? std::string("COMMENT") : "COMMENT " + c);
  put_kv(out, "CREATION_DATE", creation);
  put_kv(out, "ORIGINATOR", o.originator);
  if (o.message_id) put_kv(out, "MESSAGE_ID", *o.message_id);
  out.push_back('\n');
  put_line(out, "META_START");
  for (const auto& c : o.metadata_comments) put_line(out, c.empty() ? std::string("COMMENT") : "COMMENT " + c);
  put_kv(out, "OBJECT_NAME", o.object_name);
  put_kv(out, "OBJECT_ID", o.object_id);
  if (o.center_name) put_kv(out, "CENTER_NAME", *o.center_name);
  put_kv(out, "REF_FRAME_A", o.body_is_frame_a ? o.body_frame : o.inertial_frame);
  put_kv(out, "REF_FRAME_B", o.body_is_frame_a ? o.inertial_frame : o.body_frame);
  if (!v2) put_kv(out, "ATTITUDE_DIR", o.attitude_dir == AemAttitudeDir::a2b ? "A2B" : "B2A");
  put_kv(out, "TIME_SYSTEM", "UTC");
  put_kv(out, "START_TIME", start);
  if (ustart) put_kv(out, "USEABLE_START_TIME", *ustart);
  if (ustop) put_kv(out, "USEABLE_STOP_TIME", *ustop);
  put_kv(out, "STOP_TIME", stop);
  put_kv(out, "ATTITUDE_TYPE", "QUATERNION");
  if (!v2) put_kv(out, "QUATERNION_TYPE", o.quaternion_order == AemQuaternionOrder::scalar_first ? "FIRST" : "LAST");
  if (o.interpolation_method) {
    put_kv(out, "INTERPOLATION_METHOD", *o.interpolation_method);
    put_kv(out, "INTERPOLATION_DEGREE", std::to_string(*o.interpolation_degree));
  }
  put_line(out, "META_STOP");
  out.push_back('\n');
  put_line(out, "DATA_START");
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const Quaternion q_I_B = samples[i].q_I_B.normalized();
    // Frame A is the inertial frame unless the body was asked to be A; then q_A_B = q_B_I = q_I_B*.
    const Quaternion q_A_B = o.body_is_frame_a ? q_I_B.conjugate() : q_I_B;
    const Quaternion q_file = canonical(o.attitude_dir == AemAttitudeDir::a2b ? q_A_B : q_A_B.conjugate());
    if (o.quaternion_order == AemQuaternionOrder::scalar_first) {
      put_line(out, fmt::format("{} {} {} {} {}", epochs[i], format_component(q_file.w()), format_component(q_file.x()),
                                format_component(q_file.y()), format_component(q_file.z())));
    } else {
      put_line(out, fmt::format("{} {} {} {} {}", epochs[i], format_component(q_file.x()), format_component(q_file.y()),
                                format_component(q_file.z()), format_component(q_file.w())));
    }
  }
  put_line(out, "DATA_STOP");
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Public API
// ---------------------------------------------------------------------------------------------
namespace ccsds {

TaiTime parse_time(std::string_view text, std::string_view time_system) {
  const auto ts = time_system_from(time_system);
  if (!ts) throw std::invalid_argument(fmt::format("time system '{}' is not supported (UTC, TAI, TT, GPS)", time_system));
  TaiTime t;
  const std::string err = parse_time_impl(text, *ts, t);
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

AemMessage parse_aem(std::istream& in, const std::string& source_name, std::string_view reference_epoch_utc,
                     const AemReadOptions& options) {
  Parser parser(in.rdbuf(), source_name, reference_epoch_utc, options);
  return parser.run();
}

AemMessage parse_aem_string(std::string_view text, const std::string& source_name,
                            std::string_view reference_epoch_utc, const AemReadOptions& options) {
  ViewBuf buf(text);
  Parser parser(&buf, source_name, reference_epoch_utc, options);
  return parser.run();
}

AemMessage read_aem(const std::filesystem::path& path, std::string_view reference_epoch_utc,
                    const AemReadOptions& options) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, "cannot open the file");
  return parse_aem(in, path.string(), reference_epoch_utc, options);
}

std::vector<AttitudeSample> to_q_inertial_body(const AemSegment& segment, std::string_view inertial_frame) {
  const std::string want = normalize_name(inertial_frame);
  const bool a = normalize_name(segment.metadata.ref_frame_a) == want;
  const bool b = normalize_name(segment.metadata.ref_frame_b) == want;
  if (a == b) {
    throw InputError(segment.source, segment.meta_line,
                     fmt::format("exactly one of REF_FRAME_A ({}) and REF_FRAME_B ({}) must be the inertial frame '{}'",
                                 segment.metadata.ref_frame_a, segment.metadata.ref_frame_b, inertial_frame));
  }
  std::vector<AttitudeSample> out;
  out.reserve(segment.records.size());
  for (const AemRecord& r : segment.records) {
    AttitudeSample s;
    s.t = r.t;
    // A inertial: q_I_B = q_A_B. B inertial (body is A): q_I_B = q_B_A = q_A_B*.
    s.q_I_B = a ? r.q_A_B : r.q_A_B.conjugate();
    out.push_back(s);
  }
  return out;
}

void write_aem(std::ostream& out, const std::vector<AttitudeSample>& samples, std::string_view epoch_utc,
               const AemWriteOptions& options) {
  const std::string text = build_aem(samples, epoch_utc, options);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
}

std::string format_aem(const std::vector<AttitudeSample>& samples, std::string_view epoch_utc,
                       const AemWriteOptions& options) {
  return build_aem(samples, epoch_utc, options);
}

void write_aem_file(const std::filesystem::path& path, const std::vector<AttitudeSample>& samples,
                    std::string_view epoch_utc, const AemWriteOptions& options) {
  const std::string text = build_aem(samples, epoch_utc, options);
  try {
    AtomicFile file(path);
    file.stream().write(text.data(), static_cast<std::streamsize>(text.size()));
    file.commit();
  } catch (const std::system_error& e) {
    // One error type for every file problem, as the CLI expects ("FILE: message").
    throw InputError(path.string(), 0, e.what());
  }
}

}  // namespace hamilton::io
