// hamilton — private helpers shared by the units of the dataset format: dataset_json.cpp,
// sensor_csv.cpp and estimate_file.cpp. Not installed; only io/src includes it.
#pragma once

#include <hamilton/core/input_error.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>

#include <Eigen/Core>
#include <fmt/format.h>

#include <cmath>
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::io::detail {

// ---- reader checks -------------------------------------------------------------------------------

[[noreturn]] inline void no_data_rows(const csv::Reader& r) {
  throw InputError(r.file_name(), r.line() + 1, "no data rows (the file has only a header)");
}

// Reads columns i..i+3 as a quaternion [x, y, z, w] of unit norm.
inline Quaternion read_quaternion(const csv::Reader& r, std::size_t i) {
  const Quaternion q = Quaternion::from_xyzw(r.number(i), r.number(i + 1), r.number(i + 2), r.number(i + 3));
  const std::string cols =
      fmt::format("{},{},{},{}", r.columns()[i], r.columns()[i + 1], r.columns()[i + 2], r.columns()[i + 3]);
  if (q.x() == 0.0 && q.y() == 0.0 && q.z() == 0.0 && q.w() == 0.0) {
    r.fail(fmt::format("columns {}: zero quaternion; expected a unit quaternion", cols));
  }
  const double n = q.xyzw().stableNorm();
  if (!(std::abs(n - 1.0) <= kQuaternionNormTolerance)) {
    r.fail(fmt::format("columns {}: quaternion norm {} differs from 1 by more than {}", cols, n,
                       kQuaternionNormTolerance));
  }
  return q;
}

// Advances `r` to its next record and returns its t, checked to be after the t of the previous
// record (`rows` records read so far, the last at `last_t` on `last_line`): the protocol of the
// files whose t is strictly increasing (gyro, truth, estimate). nullopt at the end of the file,
// where a file without any record is an error when `rows_required`. The caller updates the three
// counters once it has read the rest of the record.
inline std::optional<double> next_increasing_t(csv::Reader& r, std::size_t rows, double last_t,
                                               std::size_t last_line, bool rows_required) {
  if (!r.next()) {
    if (rows == 0 && rows_required) no_data_rows(r);
    return std::nullopt;
  }
  const double t = r.number(0);
  if (rows == 0) return t;
  if (t == last_t) r.fail(0, fmt::format("duplicate time t = {} (also on line {})", t, last_line));
  if (t < last_t) {
    r.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {}", t, last_t, last_line));
  }
  return t;
}

// The covariance of a tracker attitude with per-axis σ: diag(σ²). The reader (from the σ columns
// or the tracker's default) and the writers (comparing with the default) compute it in this one
// way, so that a default is recognized bit for bit.
inline Eigen::Matrix3d attitude_covariance(const Eigen::Vector3d& sigma) {
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (Eigen::Index i = 0; i < 3; ++i) cov(i, i) = sigma[i] * sigma[i];
  return cov;
}

// Whether every component of a per-axis σ is in the star σ range (a declared attitude_sigma).
inline bool attitude_sigma_valid(const Eigen::Vector3d& sigma) {
  return (sigma.array() >= kMinStarSigma).all() && (sigma.array() <= kMaxStarSigma).all();
}

// ---- writer checks -------------------------------------------------------------------------------

[[noreturn]] inline void bad_data(const std::string& writer, std::size_t index, const std::string& message) {
  throw std::invalid_argument(fmt::format("{}: record {}: {}", writer, index, message));
}

/// The vector in the three columns `cols` of the current row, or nothing when the file lacks them
/// (cols[0] empty; the readers set all three or none).
inline std::optional<Eigen::Vector3d> optional_vector3(const csv::Reader& r, const std::optional<std::size_t> (&cols)[3]) {
  if (!cols[0]) return std::nullopt;
  return Eigen::Vector3d(r.number(*cols[0]), r.number(*cols[1]), r.number(*cols[2]));
}

inline bool finite3(const Eigen::Vector3d& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

inline void check_quaternion(const std::string& writer, std::size_t index, const Quaternion& q) {
  const Eigen::Vector4d c = q.xyzw();
  if (!(std::isfinite(c[0]) && std::isfinite(c[1]) && std::isfinite(c[2]) && std::isfinite(c[3]))) {
    bad_data(writer, index, "quaternion is not finite");
  }
  if (!(std::abs(c.stableNorm() - 1.0) <= kQuaternionNormTolerance)) {
    bad_data(writer, index, fmt::format("quaternion is not of unit norm (norm {})", c.stableNorm()));
  }
}

inline void check_time(const std::string& writer, std::size_t index, double t, double last_t, bool strictly) {
  if (!std::isfinite(t)) bad_data(writer, index, "t is not finite");
  if (index == 0) return;
  if (strictly ? !(t > last_t) : !(t >= last_t)) {
    bad_data(writer, index, fmt::format("t = {} is not {} the previous t = {}", t, strictly ? "after" : "at or after",
                                        last_t));
  }
}

// ---- the row writer -------------------------------------------------------------------------------

// One CSV record of a dataset writer (GyroWriter, StarWriter, TruthWriter, EstimateWriter): the
// one place where they turn values into fields, so that every number is written in the same
// shortest round-trip form (csv::append_number) and read back bit for bit. The record is built in
// `buffer`, which the writer keeps so that its capacity is reused from row to row, and end_row()
// hands it to `file`. Both must outlive the CsvRowWriter.
class CsvRowWriter {
 public:
  CsvRowWriter(AtomicFile& file, std::string& buffer) : file_(file), buf_(buffer) { buf_.clear(); }

  /// A number field. Precondition: finite (the writers check their data first).
  void append(double value) {
    separate();
    csv::append_number(buf_, value);
  }
  /// Three number fields x, y, z.
  void append(const Eigen::Vector3d& v) {
    append(v.x());
    append(v.y());
    append(v.z());
  }
  /// Four number fields x, y, z, w (the dataset's scalar-last order).
  void append(const Quaternion& q) {
    append(q.x());
    append(q.y());
    append(q.z());
    append(q.w());
  }
  /// A text field, written as given. Precondition: it passed csv::text_field_problem (empty only
  /// in a column that may be empty).
  void append(std::string_view text) {
    separate();
    buf_ += text;
  }
  /// Ends the record and writes it to the file.
  void end_row() {
    buf_ += '\n';
    file_.stream().write(buf_.data(), static_cast<std::streamsize>(buf_.size()));
    buf_.clear();
    first_field_ = true;
  }

 private:
  void separate() {
    if (!first_field_) buf_ += ',';
    first_field_ = false;
  }

  AtomicFile& file_;
  std::string& buf_;
  bool first_field_ = true;
};

// Writes the header line: the column names in order. Precondition: each is a valid text field.
inline void write_header(AtomicFile& file, std::string& buffer, const std::vector<std::string>& columns) {
  CsvRowWriter header(file, buffer);
  for (const std::string& c : columns) header.append(std::string_view(c));
  header.end_row();
}

}  // namespace hamilton::io::detail
