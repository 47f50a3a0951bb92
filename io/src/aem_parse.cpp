// The CCSDS AEM (KVN) reader: parse_aem, parse_aem_string, read_aem and to_q_inertial_body. See
// aem.hpp and docs/aem.md for the conventions.
#include <hamilton/io/aem.hpp>
#include <hamilton/io/file_checks.hpp>

#include "aem_internal.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <istream>
#include <iterator>
#include <system_error>
#include <utility>

namespace hamilton::io {
namespace {

using namespace detail;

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
      if (line.size() > kAemMaxLineLength) {
        throw InputError(source_, number_, fmt::format("line longer than {} characters", kAemMaxLineLength));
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

const char* version_name(AemVersion v) { return v == AemVersion::v1_0 ? "1.0" : "2.0"; }

class Parser {
 public:
  Parser(std::streambuf* sb, const std::string& source, std::string_view reference_epoch,
         const AemReadOptions& options)
      : lines_(sb, source), source_(source), options_(options) {
    const std::string err = parse_time_code(trim(reference_epoch), TimeSystem::utc, reference_);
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
        const std::string err = parse_time_code(l.value, TimeSystem::utc, t);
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
      const std::string err = parse_time_code(v.text, time_system_, t);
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
      const std::string err = parse_time_code(fields[0], time_system_, epoch);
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

}  // namespace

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
  check_regular_input(path);  // stat first: a FIFO would block the open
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

}  // namespace hamilton::io
