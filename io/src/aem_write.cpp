// The CCSDS AEM (KVN) writer: write_aem, format_aem and write_aem_file. See aem.hpp and docs/aem.md
// for the conventions.
#include <hamilton/io/aem.hpp>
#include <hamilton/io/atomic_file.hpp>

#include "aem_internal.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <ostream>
#include <system_error>

namespace hamilton::io {
namespace {

using namespace detail;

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
  if (line.size() > kAemMaxLineLength) {
    throw std::invalid_argument(fmt::format("AEM line longer than {} characters: '{}...'", kAemMaxLineLength,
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
