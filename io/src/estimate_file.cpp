// The estimate file: EstimateWriter and EstimateReader.
#include <hamilton/io/dataset.hpp>

#include "dataset_internal.hpp"

#include <hamilton/internal/shortest_double.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <optional>
#include <stdexcept>
#include <utility>

namespace hamilton::io {

using namespace detail;

const std::vector<std::string> kEstimateColumns = {
    "t",           "qx",          "qy",          "qz",           "qw",           "bias_x",       "bias_y",
    "bias_z",      "sigma_att_x", "sigma_att_y", "sigma_att_z",  "sigma_bias_x", "sigma_bias_y", "sigma_bias_z"};

const std::vector<std::string> kAttitudeCovarianceColumns = {"cov_att_xy", "cov_att_xz", "cov_att_yz"};

namespace {

// Rows are formatted into one buffer that goes to the file in writes of about this size: one
// stream call per ~4000 rows instead of one per row.
constexpr std::size_t kWriteChunk = std::size_t{1} << 20;
// A row: 17 numbers with their separators and the line end.
constexpr std::size_t kMaxRowChars = 17 * (internal::kMaxShortestChars + 1) + 1;

char* put_field(char* out, double value) {
  out = internal::write_shortest(out, value);
  *out++ = ',';
  return out;
}

char* put_fields(char* out, const Eigen::Vector3d& v) {
  out = put_field(out, v.x());
  out = put_field(out, v.y());
  return put_field(out, v.z());
}

// Hands the rows formatted so far to the file.
void flush(AtomicFile& file, std::string& buf) {
  if (buf.empty()) return;
  file.stream().write(buf.data(), static_cast<std::streamsize>(buf.size()));
  buf.clear();
}

}  // namespace

// =============================================================================================
// Estimate output
// =============================================================================================

EstimateWriter::EstimateWriter(const std::filesystem::path& file, EstimateColumns columns)
    : EstimateWriter(AtomicFile(file), columns) {}

EstimateWriter::EstimateWriter(AtomicFile file, EstimateColumns columns) : file_(std::move(file)), columns_(columns) {
  std::vector<std::string> header = kEstimateColumns;
  if (columns_.cov_att_offdiag) {
    header.insert(header.end(), kAttitudeCovarianceColumns.begin(), kAttitudeCovarianceColumns.end());
  }
  write_header(file_, buf_, header);
  buf_.clear();
  buf_.reserve(kWriteChunk + kMaxRowChars);
}

void EstimateWriter::write(const EstimateRow& r) {
  const std::string w = "EstimateWriter";
  check_time(w, rows_, r.t, last_t_, /*strictly=*/true);
  check_quaternion(w, rows_, r.q_I_B);
  if (!finite3(r.bias_B)) bad_data(w, rows_, "bias_B is not finite");
  if (!finite3(r.sigma_att) || !(r.sigma_att.minCoeff() >= 0.0)) bad_data(w, rows_, "sigma_att must be finite and >= 0");
  if (!finite3(r.sigma_bias_B) || !(r.sigma_bias_B.minCoeff() >= 0.0)) {
    bad_data(w, rows_, "sigma_bias_B must be finite and >= 0");
  }
  if (columns_.cov_att_offdiag != r.cov_att_offdiag.has_value()) {
    bad_data(w, rows_, columns_.cov_att_offdiag ? "no cov_att_offdiag, but the file has the covariance columns"
                                                : "a cov_att_offdiag, but the file has no covariance columns");
  }
  if (r.cov_att_offdiag && !finite3(*r.cov_att_offdiag)) bad_data(w, rows_, "cov_att_offdiag is not finite");
  // The format fixes the sign: qw >= 0. signbit also catches w = -0.0, so "-0" never appears.
  const Quaternion q = std::signbit(r.q_I_B.w()) ? -r.q_I_B : r.q_I_B;
  // The fields as detail::CsvRowWriter writes them (csv::append_number: fmt's "{}"), through
  // std::to_chars: the same bytes (tests/io/test_estimate_writer.cpp).
  char row[kMaxRowChars];
  char* end = put_field(row, r.t);
  end = put_field(end, q.x());
  end = put_field(end, q.y());
  end = put_field(end, q.z());
  end = put_field(end, q.w());
  end = put_fields(end, r.bias_B);
  end = put_fields(end, r.sigma_att);
  end = put_fields(end, r.sigma_bias_B);
  if (r.cov_att_offdiag) end = put_fields(end, *r.cov_att_offdiag);
  end[-1] = '\n';  // the last separator ends the row
  if (buf_.size() + kMaxRowChars > kWriteChunk) flush(file_, buf_);
  buf_.append(row, static_cast<std::size_t>(end - row));
  last_t_ = r.t;
  ++rows_;
}

void EstimateWriter::commit() {
  flush(file_, buf_);
  file_.commit();
}

void EstimateWriter::stage(OutputSet& outputs) {
  flush(file_, buf_);
  outputs.add(std::move(file_));
}

EstimateReader::EstimateReader(const std::filesystem::path& file) : csv_(csv::Reader::open(file)) { init(); }
EstimateReader::EstimateReader(std::istream& in, std::string file_name) : csv_(in, std::move(file_name)) { init(); }

void EstimateReader::init() {
  csv_.read_header({.required = kEstimateColumns, .allow_extra = true});
  extra_columns_.assign(csv_.columns().begin() + static_cast<std::ptrdiff_t>(kEstimateColumns.size()),
                        csv_.columns().end());
  std::optional<std::size_t> cols[3];
  for (std::size_t i = 0; i < 3; ++i) cols[i] = csv_.column(kAttitudeCovarianceColumns[i]);
  // Only all three make a covariance; one or two of them are just further columns.
  if (cols[0] && cols[1] && cols[2]) std::copy(std::begin(cols), std::end(cols), std::begin(cov_col_));
}

bool EstimateReader::next(EstimateRow& out) {
  const std::optional<double> t = next_increasing_t(csv_, rows_, last_t_, last_line_, /*rows_required=*/false);
  if (!t) return false;
  out.t = *t;
  out.q_I_B = read_quaternion(csv_, 1);
  if (out.q_I_B.w() < 0.0) csv_.fail(4, "qw must be >= 0 (estimate files store the sign with qw >= 0)");
  out.bias_B = Eigen::Vector3d(csv_.number(5), csv_.number(6), csv_.number(7));
  for (std::size_t i = 0; i < 3; ++i) {
    out.sigma_att[static_cast<Eigen::Index>(i)] = csv_.number(8 + i);
    out.sigma_bias_B[static_cast<Eigen::Index>(i)] = csv_.number(11 + i);
  }
  for (std::size_t i = 8; i < 14; ++i) {
    if (csv_.number(i) < 0.0) csv_.fail(i, fmt::format("a standard deviation must be >= 0, found {}", csv_.number(i)));
  }
  // Further columns are numbers, whether or not this reader returns them.
  for (std::size_t i = kEstimateColumns.size(); i < csv_.columns().size(); ++i) (void)csv_.number(i);
  out.cov_att_offdiag = detail::optional_vector3(csv_, cov_col_);
  last_t_ = *t;
  last_line_ = csv_.line();
  ++rows_;
  return true;
}

}  // namespace hamilton::io
