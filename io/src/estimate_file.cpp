// The estimate file: EstimateWriter and EstimateReader.
#include <hamilton/io/dataset.hpp>
#include <hamilton/internal/text.hpp>

#include "dataset_internal.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace hamilton::io {

using namespace detail;

const std::vector<std::string> kEstimateColumns = {
    "t",           "qx",          "qy",          "qz",           "qw",           "bias_x",       "bias_y",
    "bias_z",      "sigma_att_x", "sigma_att_y", "sigma_att_z",  "sigma_bias_x", "sigma_bias_y", "sigma_bias_z"};

// =============================================================================================
// Estimate output
// =============================================================================================

EstimateWriter::EstimateWriter(const std::filesystem::path& file, std::vector<std::string> extra_columns)
    : file_(file), extra_count_(extra_columns.size()) {
  std::vector<std::string> header = kEstimateColumns;
  for (std::size_t i = 0; i < extra_columns.size(); ++i) {
    const std::string& c = extra_columns[i];
    if (const auto p = csv::text_field_problem(c)) {
      throw std::invalid_argument(fmt::format("EstimateWriter: column name {}: {}", internal::quote(c), *p));
    }
    if (std::find(kEstimateColumns.begin(), kEstimateColumns.end(), c) != kEstimateColumns.end() ||
        std::find(extra_columns.begin(), extra_columns.begin() + static_cast<std::ptrdiff_t>(i), c) !=
            extra_columns.begin() + static_cast<std::ptrdiff_t>(i)) {
      throw std::invalid_argument(fmt::format("EstimateWriter: duplicate column name {}", internal::quote(c)));
    }
    header.push_back(c);
  }
  write_header(file_, buf_, header);
}

void EstimateWriter::write(const EstimateRow& r) {
  const std::string w = "EstimateWriter";
  check_time(w, rows_, r.t, last_t_, /*strictly=*/true);
  check_quaternion(w, rows_, r.q_I_B);
  if (!finite3(r.bias)) bad_data(w, rows_, "bias is not finite");
  if (!finite3(r.sigma_att) || !(r.sigma_att.minCoeff() >= 0.0)) bad_data(w, rows_, "sigma_att must be finite and >= 0");
  if (!finite3(r.sigma_bias) || !(r.sigma_bias.minCoeff() >= 0.0)) {
    bad_data(w, rows_, "sigma_bias must be finite and >= 0");
  }
  if (r.extra.size() != extra_count_) {
    bad_data(w, rows_, fmt::format("{} extra values for {} extra columns", r.extra.size(), extra_count_));
  }
  for (const double v : r.extra) {
    if (!std::isfinite(v)) bad_data(w, rows_, "an extra value is not finite");
  }
  // The format fixes the sign: qw >= 0. signbit also catches w = -0.0, so "-0" never appears.
  const Quaternion q = std::signbit(r.q_I_B.w()) ? -r.q_I_B : r.q_I_B;
  CsvRowWriter row(file_, buf_);
  row.append(r.t);
  row.append(q);
  row.append(r.bias);
  row.append(r.sigma_att);
  row.append(r.sigma_bias);
  for (const double v : r.extra) row.append(v);
  row.end_row();
  last_t_ = r.t;
  ++rows_;
}

void EstimateWriter::commit() { file_.commit(); }

EstimateReader::EstimateReader(const std::filesystem::path& file) : csv_(csv::Reader::open(file)) { init(); }
EstimateReader::EstimateReader(std::istream& in, std::string file_name) : csv_(in, std::move(file_name)) { init(); }

void EstimateReader::init() {
  csv_.read_header({.required = kEstimateColumns, .allow_extra = true});
  extra_columns_.assign(csv_.columns().begin() + static_cast<std::ptrdiff_t>(kEstimateColumns.size()),
                        csv_.columns().end());
}

bool EstimateReader::next(EstimateRow& out) {
  if (!csv_.next()) return false;
  const double t = csv_.number(0);
  check_increasing(csv_, rows_, t, last_t_, last_line_);
  out.t = t;
  out.q_I_B = read_quaternion(csv_, 1);
  if (out.q_I_B.w() < 0.0) csv_.fail(4, "qw must be >= 0 (estimate files store the sign with qw >= 0)");
  out.bias = Eigen::Vector3d(csv_.number(5), csv_.number(6), csv_.number(7));
  for (std::size_t i = 0; i < 3; ++i) {
    out.sigma_att[static_cast<Eigen::Index>(i)] = csv_.number(8 + i);
    out.sigma_bias[static_cast<Eigen::Index>(i)] = csv_.number(11 + i);
  }
  for (std::size_t i = 8; i < 14; ++i) {
    if (csv_.number(i) < 0.0) csv_.fail(i, fmt::format("a standard deviation must be >= 0, found {}", csv_.number(i)));
  }
  out.extra.resize(extra_columns_.size());
  for (std::size_t i = 0; i < extra_columns_.size(); ++i) out.extra[i] = csv_.number(kEstimateColumns.size() + i);
  last_t_ = t;
  last_line_ = csv_.line();
  ++rows_;
  return true;
}

}  // namespace hamilton::io
