// The sensor CSVs: gyro.csv, stars.csv, tracker_attitudes.csv and truth.csv (their streaming
// readers and writers).
#include <hamilton/io/dataset.hpp>
#include <hamilton/internal/text.hpp>
#include <hamilton/core/input_error.hpp>

#include "dataset_internal.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <iterator>
#include <map>
#include <stdexcept>
#include <utility>

namespace hamilton::io {

using namespace detail;

namespace {

// Reads columns i, i+1, i+2 as a unit vector named `what` (e.g. "b" for bx,by,bz).
Eigen::Vector3d read_unit_vector(const csv::Reader& r, std::size_t i, const char* what) {
  const Eigen::Vector3d v(r.number(i), r.number(i + 1), r.number(i + 2));
  const std::string cols = fmt::format("{},{},{}", r.columns()[i], r.columns()[i + 1], r.columns()[i + 2]);
  if (v.x() == 0.0 && v.y() == 0.0 && v.z() == 0.0) {
    r.fail(fmt::format("columns {}: {} is the zero vector; expected a unit vector", cols, what));
  }
  const double n = v.stableNorm();
  if (!(std::abs(n - 1.0) <= kUnitVectorTolerance)) {
    r.fail(fmt::format("columns {}: {} is not a unit vector: norm {} differs from 1 by more than {}", cols, what, n,
                       kUnitVectorTolerance));
  }
  return v;
}

// The fast paths' acceptance of a unit vector or quaternion from its squared norm s: inside this
// margin the norm is within 7.6e-7 of 1 (plus rounding of order 1e-15), so the exact checks of
// read_unit_vector / read_quaternion (zero vector, |stableNorm − 1| ≤ 1e-6) certainly pass; any
// other value goes to those checks.
constexpr double kSureSquaredNormMargin = 1.5e-6;
static_assert(kUnitVectorTolerance == 1e-6 && kQuaternionNormTolerance == 1e-6,
              "kSureSquaredNormMargin assumes a tolerance of 1e-6");

bool surely_unit(double x, double y, double z) { return std::abs(x * x + y * y + z * z - 1.0) <= kSureSquaredNormMargin; }

// The index of tracker `id` when it is known: first the tracker of the previous row (`last`, a
// stream has one or a few trackers in turn), then the map.
bool find_tracker(std::string_view id, const std::vector<std::string>& ids,
                  const std::map<std::string, std::size_t, std::less<>>& index, std::size_t& last) {
  if (last < ids.size() && ids[last] == id) return true;
  const auto it = index.find(id);
  if (it == index.end()) return false;
  last = it->second;
  return true;
}

// The kinds of the columns of `r` for next_parsed(): text for the columns named in `texts`.
std::vector<csv::Reader::FieldKind> field_kinds(const csv::Reader& r, std::initializer_list<std::string_view> texts) {
  std::vector<csv::Reader::FieldKind> kinds;
  for (const std::string& c : r.columns()) {
    const bool text = std::find(texts.begin(), texts.end(), c) != texts.end();
    kinds.push_back(text ? csv::Reader::FieldKind::text : csv::Reader::FieldKind::number);
  }
  return kinds;
}

// ---- writer checks -----------------------------------------------------------------------------

void check_unit_vector(const std::string& writer, std::size_t index, const Eigen::Vector3d& v, const char* what) {
  if (!finite3(v)) bad_data(writer, index, fmt::format("{} is not finite", what));
  if (!(std::abs(v.stableNorm() - 1.0) <= kUnitVectorTolerance)) {
    bad_data(writer, index, fmt::format("{} is not a unit vector (norm {})", what, v.stableNorm()));
  }
}

std::vector<StarTracker> checked_trackers(std::span<const StarTracker> trackers, const char* writer) {
  for (std::size_t i = 0; i < trackers.size(); ++i) {
    if (const auto p = csv::text_field_problem(trackers[i].id)) {
      throw std::invalid_argument(fmt::format("{}: tracker {} id {}: {}", writer, i, internal::quote(trackers[i].id), *p));
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (trackers[j].id == trackers[i].id) {
        throw std::invalid_argument(fmt::format("{}: duplicate tracker id {}", writer, internal::quote(trackers[i].id)));
      }
    }
  }
  return {trackers.begin(), trackers.end()};
}

// The index of the tracker whose id is in column `col` of the current row; an unknown id is an
// error listing (some of) the known ones.
std::size_t tracker_of_row(const csv::Reader& r, std::size_t col,
                           const std::map<std::string, std::size_t, std::less<>>& index) {
  const std::string_view id = r.text(col);
  const auto it = index.find(id);
  if (it != index.end()) return it->second;
  std::string known;
  std::size_t n = 0;
  for (const auto& [name, i] : index) {
    if (n++ == 8) {
      known += ", ...";
      break;
    }
    if (!known.empty()) known += ", ";
    known += name;
  }
  r.fail(col, fmt::format("unknown tracker id {} (dataset.json defines: {})", internal::quote(id), known));
}

}  // namespace

// =============================================================================================
// gyro.csv
// =============================================================================================

GyroReader::GyroReader(const std::filesystem::path& file) : csv_(csv::Reader::open(file)) { init(); }
GyroReader::GyroReader(std::istream& in, std::string file_name) : csv_(in, std::move(file_name)) { init(); }

void GyroReader::init() { csv_.read_header({.required = {"t", "wx", "wy", "wz"}}); }

bool GyroReader::next(GyroSample& out) {
  static constexpr csv::Reader::FieldKind kKinds[4] = {csv::Reader::FieldKind::number, csv::Reader::FieldKind::number,
                                                       csv::Reader::FieldKind::number, csv::Reader::FieldKind::number};
  double v[4];
  if (csv_.next_parsed(kKinds, v, nullptr)) {
    // take_row's checks, without their messages.
    if ((rows_ == 0 || v[0] > last_t_) && std::abs(v[1]) <= kMaxGyroRate && std::abs(v[2]) <= kMaxGyroRate &&
        std::abs(v[3]) <= kMaxGyroRate) {
      out.t = v[0];
      out.omega_G = Eigen::Vector3d(v[1], v[2], v[3]);
      last_t_ = v[0];
      last_line_ = csv_.line();
      ++rows_;
      return true;
    }
    csv_.split();
  } else if (!csv_.next()) {
    if (rows_ == 0) no_data_rows(csv_);
    return false;
  }
  take_row(out);
  return true;
}

void GyroReader::take_row(GyroSample& out) {
  // t strictly increasing (detail::next_increasing_t's rule and messages).
  const double t = csv_.number(0);
  if (rows_ > 0) {
    if (t == last_t_) csv_.fail(0, fmt::format("duplicate time t = {} (also on line {})", t, last_line_));
    if (t < last_t_) {
      csv_.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {}", t, last_t_, last_line_));
    }
  }
  out.t = t;
  for (std::size_t c = 1; c <= 3; ++c) {
    const double w = csv_.number(c);
    if (!(std::abs(w) <= kMaxGyroRate)) {
      csv_.fail(c, fmt::format("rate {} rad/s is beyond any gyro's range (|w| <= {:g} rad/s): a corrupted row?", w,
                               kMaxGyroRate));
    }
    out.omega_G[static_cast<Eigen::Index>(c - 1)] = w;
  }
  last_t_ = t;
  last_line_ = csv_.line();
  ++rows_;
}

GyroWriter::GyroWriter(const std::filesystem::path& file) : file_(file) {
  write_header(file_, buf_, {"t", "wx", "wy", "wz"});
}

void GyroWriter::write(const GyroSample& s) {
  check_time("GyroWriter", rows_, s.t, last_t_, /*strictly=*/true);
  if (!finite3(s.omega_G)) bad_data("GyroWriter", rows_, "rate is not finite");
  if (!(s.omega_G.cwiseAbs().maxCoeff() <= kMaxGyroRate)) {
    bad_data("GyroWriter", rows_, fmt::format("rate beyond |w| <= {:g} rad/s", kMaxGyroRate));
  }
  CsvRowWriter row(file_, buf_);
  row.append(s.t);
  row.append(s.omega_G);
  row.end_row();
  last_t_ = s.t;
  ++rows_;
}

void GyroWriter::commit() {
  if (rows_ == 0) throw std::invalid_argument("GyroWriter: no samples (a gyro file needs at least one row)");
  file_.commit();
}

void GyroWriter::stage(OutputSet& outputs) {
  if (rows_ == 0) throw std::invalid_argument("GyroWriter: no samples (a gyro file needs at least one row)");
  outputs.add(std::move(file_));
}

// =============================================================================================
// stars.csv
// =============================================================================================

StarReader::StarReader(const std::filesystem::path& file, std::span<const StarTracker> trackers)
    : csv_(csv::Reader::open(file)) {
  init(trackers);
}
StarReader::StarReader(std::istream& in, std::string file_name, std::span<const StarTracker> trackers)
    : csv_(in, std::move(file_name)) {
  init(trackers);
}

void StarReader::init(std::span<const StarTracker> trackers) {
  for (std::size_t i = 0; i < trackers.size(); ++i) {
    tracker_index_.emplace(trackers[i].id, i);
    tracker_ids_.push_back(trackers[i].id);
    tracker_sigma_.push_back(trackers[i].sigma);
  }
  csv_.read_header({.required = {"t", "tracker", "bx", "by", "bz", "rx", "ry", "rz"},
                    .optional = {"sigma", "star_id"},
                    .may_be_empty = {"star_id"}});
  sigma_col_ = csv_.column("sigma");
  star_id_col_ = csv_.column("star_id");
  kinds_ = field_kinds(csv_, {"tracker", "star_id"});
  numbers_.assign(kinds_.size(), 0.0);
  texts_.assign(kinds_.size(), std::string_view());
}

bool StarReader::read_row() {
  if (csv_.next_parsed(kinds_, numbers_.data(), texts_.data())) {
    if (take_parsed_row()) return true;
    csv_.split();
  } else if (!csv_.next()) {
    return false;
  }
  parse_row();
  return true;
}

bool StarReader::take_parsed_row() {
  // parse_row's checks, without their messages.
  const double t = numbers_[0];
  if (rows_ > 0 && t < pending_t_) return false;
  std::size_t tracker = last_tracker_;
  if (!find_tracker(texts_[1], tracker_ids_, tracker_index_, tracker)) return false;
  const double* v = numbers_.data();
  if (!surely_unit(v[2], v[3], v[4]) || !surely_unit(v[5], v[6], v[7])) return false;
  double sigma = tracker_sigma_[tracker];
  if (sigma_col_) {
    sigma = numbers_[*sigma_col_];
    if (!(sigma >= kMinStarSigma && sigma <= kMaxStarSigma)) return false;
  }
  last_tracker_ = tracker;
  pending_star_.b_S = Eigen::Vector3d(v[2], v[3], v[4]);
  pending_star_.r_I = Eigen::Vector3d(v[5], v[6], v[7]);
  pending_star_.sigma = sigma;
  if (star_id_col_) {
    pending_star_.star_id.assign(texts_[*star_id_col_]);
  } else {
    pending_star_.star_id.clear();
  }
  pending_t_ = t;
  pending_tracker_ = tracker;
  pending_line_ = csv_.line();
  ++rows_;
  return true;
}

void StarReader::parse_row() {
  const double t = csv_.number(0);
  if (rows_ > 0 && t < pending_t_) {
    csv_.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {} (t must be non-decreasing)", t,
                             pending_t_, pending_line_));
  }
  const std::size_t tracker = tracker_of_row(csv_, 1, tracker_index_);
  pending_star_.b_S = read_unit_vector(csv_, 2, "b");
  pending_star_.r_I = read_unit_vector(csv_, 5, "r");
  if (sigma_col_) {
    const double sigma = csv_.number(*sigma_col_);
    if (!(sigma >= kMinStarSigma && sigma <= kMaxStarSigma)) {
      csv_.fail(*sigma_col_, fmt::format("sigma must be in [{:g}, {:g}] rad, found {}", kMinStarSigma, kMaxStarSigma, sigma));
    }
    pending_star_.sigma = sigma;
  } else {
    pending_star_.sigma = tracker_sigma_[tracker];
  }
  if (star_id_col_) {
    pending_star_.star_id.assign(csv_.text(*star_id_col_));
  } else {
    pending_star_.star_id.clear();
  }
  pending_t_ = t;
  pending_tracker_ = tracker;
  pending_line_ = csv_.line();
  ++rows_;
}

bool StarReader::next(StarExposure& out) {
  if (!have_pending_) {
    if (at_end_) return false;
    if (!read_row()) {
      at_end_ = true;
      if (rows_ == 0) no_data_rows(csv_);
      return false;
    }
  }
  have_pending_ = false;
  out.t = pending_t_;
  out.tracker = pending_tracker_;
  out.stars.clear();
  out.stars.push_back(std::move(pending_star_));
  exposure_line_ = pending_line_;

  // One exposure per tracker and time: remember which trackers were seen at this t.
  if (!have_t_ || out.t != current_t_) {
    trackers_at_t_.clear();
    tracker_line_at_t_.clear();
    current_t_ = out.t;
    have_t_ = true;
  } else {
    for (std::size_t k = 0; k < trackers_at_t_.size(); ++k) {
      if (trackers_at_t_[k] == out.tracker) {
        throw InputError(csv_.file_name(), exposure_line_,
                         fmt::format("column 'tracker': tracker {} already has an exposure at t = {} (line {}); "
                                     "the rows of one exposure must be consecutive",
                                     internal::quote(tracker_ids_[out.tracker]), out.t, tracker_line_at_t_[k]));
      }
    }
  }
  trackers_at_t_.push_back(out.tracker);
  tracker_line_at_t_.push_back(exposure_line_);

  while (read_row()) {
    if (pending_t_ == out.t && pending_tracker_ == out.tracker) {
      out.stars.push_back(std::move(pending_star_));
      exposure_line_ = pending_line_;
      continue;
    }
    have_pending_ = true;
    return true;
  }
  at_end_ = true;
  return true;
}

StarWriter::StarWriter(const std::filesystem::path& file, std::span<const StarTracker> trackers, StarColumns columns)
    : file_(file), trackers_(checked_trackers(trackers, "StarWriter")), columns_(columns) {
  std::vector<std::string> header = {"t", "tracker", "bx", "by", "bz", "rx", "ry", "rz"};
  if (columns_.sigma) header.emplace_back("sigma");
  if (columns_.star_id) header.emplace_back("star_id");
  write_header(file_, buf_, header);
}

void StarWriter::write(const StarExposure& e) {
  const std::string w = "StarWriter";
  check_time(w, rows_, e.t, last_t_, /*strictly=*/false);
  if (e.tracker >= trackers_.size()) bad_data(w, rows_, fmt::format("tracker index {} out of range", e.tracker));
  if (e.stars.empty()) bad_data(w, rows_, "an exposure needs at least one star");
  if (rows_ == 0 || e.t != last_t_) trackers_at_t_.clear();
  if (std::find(trackers_at_t_.begin(), trackers_at_t_.end(), e.tracker) != trackers_at_t_.end()) {
    bad_data(w, rows_, fmt::format("tracker {} already has an exposure at t = {}", trackers_[e.tracker].id, e.t));
  }
  const StarTracker& tracker = trackers_[e.tracker];
  for (const StarObservation& s : e.stars) {
    check_unit_vector(w, rows_, s.b_S, "b");
    check_unit_vector(w, rows_, s.r_I, "r");
    if (!(s.sigma >= kMinStarSigma && s.sigma <= kMaxStarSigma)) {
      bad_data(w, rows_, fmt::format("sigma {} is outside [{:g}, {:g}] rad", s.sigma, kMinStarSigma, kMaxStarSigma));
    }
    if (!columns_.sigma && s.sigma != tracker.sigma) {
      bad_data(w, rows_, "sigma differs from the tracker's default but the file has no sigma column");
    }
    if (const auto p = csv::text_field_problem(s.star_id, /*allow_empty=*/true)) {
      bad_data(w, rows_, fmt::format("star_id {}: {}", internal::quote(s.star_id), *p));
    }
    if (!columns_.star_id && !s.star_id.empty()) bad_data(w, rows_, "star_id given but the file has no star_id column");
  }
  CsvRowWriter row(file_, buf_);
  for (const StarObservation& s : e.stars) {
    row.append(e.t);
    row.append(std::string_view(tracker.id));
    row.append(s.b_S);
    row.append(s.r_I);
    if (columns_.sigma) row.append(s.sigma);
    if (columns_.star_id) row.append(std::string_view(s.star_id));
    row.end_row();
  }
  trackers_at_t_.push_back(e.tracker);
  last_t_ = e.t;
  ++rows_;
}

void StarWriter::commit() {
  if (rows_ == 0) throw std::invalid_argument("StarWriter: no exposures (a stars file needs at least one row)");
  file_.commit();
}

void StarWriter::stage(OutputSet& outputs) {
  if (rows_ == 0) throw std::invalid_argument("StarWriter: no exposures (a stars file needs at least one row)");
  outputs.add(std::move(file_));
}

// =============================================================================================
// tracker_attitudes.csv
// =============================================================================================

namespace {
const char* const kAttitudeSigmaColumns[3] = {"sigma_x", "sigma_y", "sigma_z"};
}  // namespace

TrackerAttitudeReader::TrackerAttitudeReader(const std::filesystem::path& file, std::span<const StarTracker> trackers)
    : csv_(csv::Reader::open(file)) {
  init(trackers);
}
TrackerAttitudeReader::TrackerAttitudeReader(std::istream& in, std::string file_name,
                                             std::span<const StarTracker> trackers)
    : csv_(in, std::move(file_name)) {
  init(trackers);
}

void TrackerAttitudeReader::init(std::span<const StarTracker> trackers) {
  trackers_.assign(trackers.begin(), trackers.end());
  for (std::size_t i = 0; i < trackers_.size(); ++i) tracker_index_.emplace(trackers_[i].id, i);
  csv_.read_header({.required = {"t", "tracker", "qx", "qy", "qz", "qw"}, .optional = {"sigma_x", "sigma_y", "sigma_z"}});
  int present = 0;
  for (int i = 0; i < 3; ++i) {
    sigma_col_[i] = csv_.column(kAttitudeSigmaColumns[i]);
    present += sigma_col_[i] ? 1 : 0;
  }
  if (present != 0 && present != 3) {
    csv_.fail("the sigma columns sigma_x,sigma_y,sigma_z must be given all together or not at all");
  }
  kinds_ = field_kinds(csv_, {"tracker"});
  numbers_.assign(kinds_.size(), 0.0);
  texts_.assign(kinds_.size(), std::string_view());
}

bool TrackerAttitudeReader::next(TrackerAttitude& out) {
  if (csv_.next_parsed(kinds_, numbers_.data(), texts_.data())) {
    if (take_parsed_row(out)) return true;
    csv_.split();
  } else if (!csv_.next()) {
    if (rows_ == 0) no_data_rows(csv_);
    return false;
  }
  take_row(out);
  return true;
}

bool TrackerAttitudeReader::take_parsed_row(TrackerAttitude& out) {
  // take_row's checks, without their messages.
  const double t = numbers_[0];
  if (rows_ > 0 && t < last_t_) return false;
  std::size_t tracker = last_tracker_;
  if (!(tracker < trackers_.size() && trackers_[tracker].id == texts_[1])) {
    const auto it = tracker_index_.find(texts_[1]);
    if (it == tracker_index_.end()) return false;
    tracker = it->second;
  }
  const bool same_t = rows_ > 0 && t == last_t_;
  if (same_t && std::find(trackers_at_t_.begin(), trackers_at_t_.end(), tracker) != trackers_at_t_.end()) return false;
  const double* q = numbers_.data() + 2;
  if (!(std::abs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] - 1.0) <= kSureSquaredNormMargin)) return false;
  Eigen::Vector3d sigma;
  if (sigma_col_[0]) {
    for (int i = 0; i < 3; ++i) sigma[i] = numbers_[*sigma_col_[i]];
  } else {
    sigma = trackers_[tracker].attitude_sigma;
  }
  if (!attitude_sigma_valid(sigma)) return false;
  last_tracker_ = tracker;
  if (!same_t) {
    trackers_at_t_.clear();
    tracker_line_at_t_.clear();
  }
  out.t = t;
  out.tracker = tracker;
  out.q_I_S = Quaternion::from_xyzw(q[0], q[1], q[2], q[3]);
  out.cov_S = attitude_covariance(sigma);
  trackers_at_t_.push_back(tracker);
  tracker_line_at_t_.push_back(csv_.line());
  last_t_ = t;
  last_line_ = csv_.line();
  ++rows_;
  return true;
}

void TrackerAttitudeReader::take_row(TrackerAttitude& out) {
  // Time: non-decreasing, and at most one attitude per tracker and t (the rule of stars.csv's
  // exposures; two solutions of one tracker at one instant are a duplicated row).
  const double t = csv_.number(0);
  if (rows_ > 0 && t < last_t_) {
    csv_.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {} (t must be non-decreasing)", t,
                             last_t_, last_line_));
  }
  const std::size_t tracker = tracker_of_row(csv_, 1, tracker_index_);
  if (rows_ == 0 || t != last_t_) {
    trackers_at_t_.clear();
    tracker_line_at_t_.clear();
  }
  for (std::size_t k = 0; k < trackers_at_t_.size(); ++k) {
    if (trackers_at_t_[k] == tracker) {
      csv_.fail(1, fmt::format("tracker {} already has an attitude at t = {} (line {})", internal::quote(csv_.field(1)),
                               t, tracker_line_at_t_[k]));
    }
  }
  const Quaternion q = read_quaternion(csv_, 2);
  Eigen::Vector3d sigma;
  if (sigma_col_[0]) {
    for (int i = 0; i < 3; ++i) {
      const std::size_t col = *sigma_col_[i];
      const double s = csv_.number(col);
      if (!(s >= kMinStarSigma && s <= kMaxStarSigma)) {
        csv_.fail(col, fmt::format("sigma must be in [{:g}, {:g}] rad, found {}", kMinStarSigma, kMaxStarSigma, s));
      }
      sigma[i] = s;
    }
  } else {
    sigma = trackers_[tracker].attitude_sigma;
    if (!attitude_sigma_valid(sigma)) {
      const std::string key = fmt::format("star_trackers[{}].attitude_sigma", tracker);
      if ((sigma.array() == 0.0).all()) {
        csv_.fail(1, fmt::format("tracker {} declares no {} in dataset.json, and the file has no sigma_x,sigma_y,sigma_z "
                                 "columns: the attitude's sigma is unknown",
                                 internal::quote(csv_.field(1)), key));
      }
      csv_.fail(1, fmt::format("tracker {}: {} [{}, {}, {}] is not a valid default sigma (each must be in [{:g}, {:g}] rad)",
                               internal::quote(csv_.field(1)), key, sigma.x(), sigma.y(), sigma.z(), kMinStarSigma,
                               kMaxStarSigma));
    }
  }
  out.t = t;
  out.tracker = tracker;
  out.q_I_S = q;
  out.cov_S = attitude_covariance(sigma);
  trackers_at_t_.push_back(tracker);
  tracker_line_at_t_.push_back(csv_.line());
  last_t_ = t;
  last_line_ = csv_.line();
  ++rows_;
}

TrackerAttitudeWriter::TrackerAttitudeWriter(const std::filesystem::path& file, std::span<const StarTracker> trackers,
                                             TrackerAttitudeColumns columns)
    : file_(file), trackers_(checked_trackers(trackers, "TrackerAttitudeWriter")), columns_(columns) {
  std::vector<std::string> header = {"t", "tracker", "qx", "qy", "qz", "qw"};
  if (columns_.sigma) header.insert(header.end(), std::begin(kAttitudeSigmaColumns), std::end(kAttitudeSigmaColumns));
  write_header(file_, buf_, header);
}

void TrackerAttitudeWriter::write(const TrackerAttitude& a) {
  const std::string w = "TrackerAttitudeWriter";
  check_time(w, rows_, a.t, last_t_, /*strictly=*/false);
  if (a.tracker >= trackers_.size()) bad_data(w, rows_, fmt::format("tracker index {} out of range", a.tracker));
  const StarTracker& tracker = trackers_[a.tracker];
  if (rows_ == 0 || a.t != last_t_) trackers_at_t_.clear();
  if (std::find(trackers_at_t_.begin(), trackers_at_t_.end(), a.tracker) != trackers_at_t_.end()) {
    bad_data(w, rows_, fmt::format("tracker {} already has an attitude at t = {}", internal::quote(tracker.id), a.t));
  }
  check_quaternion(w, rows_, a.q_I_S);
  const Eigen::Matrix3d& c = a.cov_S;
  if (!(c(0, 1) == 0.0 && c(0, 2) == 0.0 && c(1, 0) == 0.0 && c(1, 2) == 0.0 && c(2, 0) == 0.0 && c(2, 1) == 0.0)) {
    bad_data(w, rows_, "cov_S is not diagonal (the file holds one sigma per sensor axis)");
  }
  Eigen::Vector3d sigma;
  for (Eigen::Index i = 0; i < 3; ++i) sigma[i] = std::sqrt(c(i, i));  // NaN for a negative or NaN variance
  if (!attitude_sigma_valid(sigma)) {
    bad_data(w, rows_, fmt::format("sigma [{}, {}, {}] (the square root of cov_S's diagonal) is outside [{:g}, {:g}] rad",
                                   sigma.x(), sigma.y(), sigma.z(), kMinStarSigma, kMaxStarSigma));
  }
  if (!columns_.sigma) {
    if (!attitude_sigma_valid(tracker.attitude_sigma)) {
      bad_data(w, rows_, fmt::format("tracker {} declares no attitude_sigma, but the file has no sigma columns",
                                     internal::quote(tracker.id)));
    }
    if (c != attitude_covariance(tracker.attitude_sigma)) {
      bad_data(w, rows_, "cov_S differs from the tracker's default diag(attitude_sigma^2) but the file has no sigma columns");
    }
  }
  CsvRowWriter row(file_, buf_);
  row.append(a.t);
  row.append(std::string_view(tracker.id));
  row.append(a.q_I_S);
  if (columns_.sigma) row.append(sigma);
  row.end_row();
  trackers_at_t_.push_back(a.tracker);
  last_t_ = a.t;
  ++rows_;
}

void TrackerAttitudeWriter::commit() {
  if (rows_ == 0) {
    throw std::invalid_argument("TrackerAttitudeWriter: no attitudes (a tracker attitudes file needs at least one row)");
  }
  file_.commit();
}

void TrackerAttitudeWriter::stage(OutputSet& outputs) {
  if (rows_ == 0) {
    throw std::invalid_argument("TrackerAttitudeWriter: no attitudes (a tracker attitudes file needs at least one row)");
  }
  outputs.add(std::move(file_));
}

// =============================================================================================
// truth.csv
// =============================================================================================

TruthReader::TruthReader(const std::filesystem::path& file) : csv_(csv::Reader::open(file)) { init(); }
TruthReader::TruthReader(std::istream& in, std::string file_name) : csv_(in, std::move(file_name)) { init(); }

void TruthReader::init() {
  csv_.read_header({.required = {"t", "qx", "qy", "qz", "qw"}, .optional = {"bx", "by", "bz"}});
  const char* names[3] = {"bx", "by", "bz"};
  int present = 0;
  for (int i = 0; i < 3; ++i) {
    bias_col_[i] = csv_.column(names[i]);
    present += bias_col_[i] ? 1 : 0;
  }
  if (present != 0 && present != 3) {
    csv_.fail("the bias columns bx,by,bz must be given all together or not at all");
  }
}

bool TruthReader::next(AttitudeSample& out) {
  const std::optional<double> t = next_increasing_t(csv_, rows_, last_t_, last_line_, /*rows_required=*/true);
  if (!t) return false;
  out.t = *t;
  out.q_I_B = read_quaternion(csv_, 1);
  out.bias_B = detail::optional_vector3(csv_, bias_col_);
  last_t_ = *t;
  last_line_ = csv_.line();
  ++rows_;
  return true;
}

TruthWriter::TruthWriter(const std::filesystem::path& file, bool with_bias) : file_(file), with_bias_(with_bias) {
  std::vector<std::string> header = {"t", "qx", "qy", "qz", "qw"};
  if (with_bias_) header.insert(header.end(), {"bx", "by", "bz"});
  write_header(file_, buf_, header);
}

void TruthWriter::write(const AttitudeSample& s) {
  const std::string w = "TruthWriter";
  check_time(w, rows_, s.t, last_t_, /*strictly=*/true);
  check_quaternion(w, rows_, s.q_I_B);
  if (with_bias_ != s.bias_B.has_value()) {
    bad_data(w, rows_, with_bias_ ? "no bias, but the file has bias columns" : "a bias, but the file has no bias columns");
  }
  if (s.bias_B && !finite3(*s.bias_B)) bad_data(w, rows_, "bias is not finite");
  CsvRowWriter row(file_, buf_);
  row.append(s.t);
  row.append(s.q_I_B);
  if (s.bias_B) row.append(*s.bias_B);
  row.end_row();
  last_t_ = s.t;
  ++rows_;
}

void TruthWriter::commit() {
  if (rows_ == 0) throw std::invalid_argument("TruthWriter: no samples (a truth file needs at least one row)");
  file_.commit();
}

void TruthWriter::stage(OutputSet& outputs) {
  if (rows_ == 0) throw std::invalid_argument("TruthWriter: no samples (a truth file needs at least one row)");
  outputs.add(std::move(file_));
}

}  // namespace hamilton::io
