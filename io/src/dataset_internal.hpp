// hamilton — private helpers shared by the units of the dataset format: dataset_json.cpp,
// sensor_csv.cpp and estimate_file.cpp. Not installed; only io/src includes it.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>

#include <Eigen/Core>
#include <fmt/format.h>

#include <cmath>
#include <cstddef>
#include <iterator>
#include <stdexcept>
#include <string>

namespace hamilton::io::detail {

// ---- reader checks -------------------------------------------------------------------------------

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

// The strictly increasing time check shared by gyro, truth and estimate files.
inline void check_increasing(const csv::Reader& r, std::size_t rows, double t, double last_t, std::size_t last_line) {
  if (rows == 0) return;
  if (t == last_t) r.fail(0, fmt::format("duplicate time t = {} (also on line {})", t, last_line));
  if (t < last_t) {
    r.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {}", t, last_t, last_line));
  }
}

// ---- writer checks -------------------------------------------------------------------------------

[[noreturn]] inline void bad_data(const std::string& writer, std::size_t index, const std::string& message) {
  throw std::invalid_argument(fmt::format("{}: record {}: {}", writer, index, message));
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

inline void put_header(AtomicFile& file, const std::string& header) { file.stream() << header << '\n'; }

inline void put(AtomicFile& file, std::string& buf) {
  file.stream().write(buf.data(), static_cast<std::streamsize>(buf.size()));
  buf.clear();
}

inline void append_vec(std::string& buf, const Eigen::Vector3d& v) {
  fmt::format_to(std::back_inserter(buf), ",{},{},{}", v.x(), v.y(), v.z());
}

}  // namespace hamilton::io::detail
