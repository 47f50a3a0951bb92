#include <hamilton/io/dataset.hpp>
#include <hamilton/internal/text.hpp>

#include <hamilton/internal/json_lines.hpp>
#include <hamilton/sky/earth_frames.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace hamilton::io {

const std::vector<std::string> kEstimateColumns = {
    "t",           "qx",          "qy",          "qz",           "qw",           "bias_x",       "bias_y",
    "bias_z",      "sigma_att_x", "sigma_att_y", "sigma_att_z",  "sigma_bias_x", "sigma_bias_y", "sigma_bias_z"};

namespace {

using json = nlohmann::json;

using internal::escape_pointer_token;

// A value of the document with its JSON pointer (for its line) and its name as users read it
// ("star_trackers[0].sigma").
struct Node {
  const json* value;
  std::string path;
  std::string name;
};

class Checker {
 public:
  Checker(std::string file, const std::map<std::string, std::size_t>& lines) : file_(std::move(file)), lines_(lines) {}

  std::size_t line_of(const Node& n) const {
    const auto it = lines_.find(n.path);
    return it == lines_.end() ? 0 : it->second;
  }
  [[noreturn]] void fail(const Node& n, const std::string& message) const {
    throw InputError(file_, line_of(n), n.name.empty() ? message : n.name + ": " + message);
  }

  std::optional<Node> find(const Node& object, const std::string& key) const {
    const auto it = object.value->find(key);
    if (it == object.value->end()) return std::nullopt;
    return Node{&*it, object.path + "/" + escape_pointer_token(key), object.name.empty() ? key : object.name + "." + key};
  }
  Node get(const Node& object, const std::string& key, const std::string& hint = "") const {
    if (auto n = find(object, key)) return *n;
    fail(object, fmt::format("missing key '{}'{}", key, hint.empty() ? "" : " (" + hint + ")"));
  }
  Node element(const Node& array, std::size_t i) const {
    return Node{&(*array.value)[i], array.path + "/" + std::to_string(i), fmt::format("{}[{}]", array.name, i)};
  }

  void expect(const Node& n, json::value_t type, const char* what) const {
    const bool ok = type == json::value_t::number_float ? n.value->is_number() : n.value->type() == type;
    if (!ok) fail(n, fmt::format("expected {}, found {}", what, type_name(*n.value)));
  }
  const json& object(const Node& n) const {
    expect(n, json::value_t::object, "an object");
    return *n.value;
  }
  std::string string(const Node& n) const {
    expect(n, json::value_t::string, "a string");
    return n.value->get<std::string>();
  }
  double number(const Node& n) const {
    expect(n, json::value_t::number_float, "a number");
    return n.value->get<double>();
  }
  double number_at_least_zero(const Node& n) const {
    const double v = number(n);
    if (!(v >= 0.0)) fail(n, fmt::format("must be >= 0, found {}", v));
    return v;
  }
  double number_positive(const Node& n) const {
    const double v = number(n);
    if (!(v > 0.0)) fail(n, fmt::format("must be > 0, found {}", v));
    return v;
  }
  Quaternion quaternion(const Node& n) const {
    expect(n, json::value_t::array, "an array [x, y, z, w]");
    if (n.value->size() != 4) fail(n, fmt::format("expected 4 numbers [x, y, z, w], found {} values", n.value->size()));
    std::array<double, 4> c{};
    for (std::size_t i = 0; i < 4; ++i) c[i] = number(element(n, i));
    const Quaternion q = Quaternion::from_xyzw(c[0], c[1], c[2], c[3]);
    const double norm = q.xyzw().stableNorm();
    if (!(std::abs(norm - 1.0) <= kQuaternionNormTolerance)) {
      fail(n, fmt::format("quaternion [x, y, z, w] must have unit norm: norm {} differs from 1 by more than {}", norm,
                          kQuaternionNormTolerance));
    }
    return q;
  }
  std::string file_name(const Node& n) const {
    const std::string f = string(n);
    if (f.empty()) fail(n, "empty file name");
    if (f == "." || f == ".." || f.find('/') != std::string::npos || f.find('\\') != std::string::npos ||
        f.find('\0') != std::string::npos) {
      fail(n, fmt::format("{} is not a plain file name (files must be in the dataset directory)", internal::quote(f)));
    }
    if (f == "dataset.json") fail(n, "a data file cannot be named dataset.json");
    return f;
  }

  static std::string type_name(const json& v) {
    switch (v.type()) {
      case json::value_t::number_integer:
      case json::value_t::number_unsigned:
      case json::value_t::number_float:
        return "a number";
      case json::value_t::object:
        return "an object";
      case json::value_t::array:
        return "an array";
      case json::value_t::string:
        return "a string";
      case json::value_t::boolean:
        return "a boolean";
      case json::value_t::null:
        return "null";
      default:
        return v.type_name();
    }
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
  const std::map<std::string, std::size_t>& lines_;
};

DatasetInfo check_document(const json& root, const Checker& c) {
  const Node doc{&root, "", ""};
  if (!root.is_object()) c.fail(doc, fmt::format("expected a JSON object, found {}", Checker::type_name(root)));

  // The format first: a file of another format or version should be reported as that, not as
  // whatever key it happens to lack.
  const Node format = c.get(doc, "format", fmt::format("expected \"{}\"", kDatasetFormat));
  if (const std::string f = c.string(format); f != kDatasetFormat) {
    c.fail(format, fmt::format("unsupported format {}; this reader reads \"{}\"", internal::quote(f), kDatasetFormat));
  }

  DatasetInfo info;
  info.name = c.string(c.get(doc, "name"));
  const Node epoch = c.get(doc, "epoch");
  info.epoch = c.string(epoch);
  if (const std::string why = sky::Instant::utc_iso_error(info.epoch); !why.empty()) c.fail(epoch, why);
  const Node frame = c.get(doc, "reference_frame");
  info.reference_frame = c.string(frame);
  if (info.reference_frame.empty()) c.fail(frame, "empty reference frame name");

  std::vector<std::pair<std::string, Node>> files;

  const Node gyro = c.get(doc, "gyro");
  c.object(gyro);
  const Node gyro_file = c.get(gyro, "file");
  info.gyro_file = c.file_name(gyro_file);
  files.emplace_back(info.gyro_file, gyro_file);
  if (const auto q = c.find(gyro, "q_body_sensor")) info.gyro.q_B_G = c.quaternion(*q);
  info.gyro.arw = c.number_at_least_zero(c.get(gyro, "arw"));
  info.gyro.rrw = c.number_at_least_zero(c.get(gyro, "rrw"));
  if (const auto b = c.find(gyro, "bias_sigma")) info.gyro.bias_sigma = c.number_at_least_zero(*b);

  const Node trackers = c.get(doc, "star_trackers");
  c.expect(trackers, json::value_t::array, "an array");
  if (trackers.value->empty()) c.fail(trackers, "at least one star tracker is required");
  for (std::size_t i = 0; i < trackers.value->size(); ++i) {
    const Node t = c.element(trackers, i);
    c.object(t);
    StarTracker tracker;
    const Node id = c.get(t, "id");
    tracker.id = c.string(id);
    if (const auto problem = csv::text_field_problem(tracker.id)) {
      c.fail(id, fmt::format("tracker id {} cannot appear in the tracker column of a CSV file: {}",
                             internal::quote(tracker.id), *problem));
    }
    for (std::size_t j = 0; j < info.trackers.size(); ++j) {
      if (info.trackers[j].id == tracker.id) {
        c.fail(id, fmt::format("duplicate tracker id {} (also star_trackers[{}])", internal::quote(tracker.id), j));
      }
    }
    tracker.q_B_S = c.quaternion(c.get(t, "q_body_sensor"));
    tracker.sigma = c.number_positive(c.get(t, "sigma"));
    info.trackers.push_back(std::move(tracker));
  }

  const Node stars = c.get(doc, "stars");
  c.object(stars);
  const Node stars_file = c.get(stars, "file");
  info.stars_file = c.file_name(stars_file);
  files.emplace_back(info.stars_file, stars_file);

  if (const auto truth = c.find(doc, "truth")) {
    c.object(*truth);
    const Node truth_file = c.get(*truth, "file");
    info.truth_file = c.file_name(truth_file);
    files.emplace_back(*info.truth_file, truth_file);
  }
  for (std::size_t i = 0; i < files.size(); ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (files[i].first == files[j].first) {
        c.fail(files[i].second, fmt::format("file {} is also used by {}", internal::quote(files[i].first), files[j].second.name));
      }
    }
  }
  return info;
}

struct ParsedDocument {
  DatasetInfo info;
  std::map<std::string, std::size_t> lines;
};

ParsedDocument parse_document(std::string_view text, const std::string& file_name) {
  internal::LocatedJson parsed = internal::parse_located_json(text, file_name);
  ParsedDocument doc;
  doc.lines = std::move(parsed.lines);
  const Checker checker(file_name, doc.lines);
  doc.info = check_document(parsed.root, checker);
  return doc;
}

std::string read_whole_file(const std::filesystem::path& file) {
  std::error_code dir_ec;
  if (std::filesystem::is_directory(file, dir_ec)) throw InputError(file.string(), 0, "is a directory, not a file");
  std::ifstream in(file, std::ios::binary);
  if (!in.is_open()) {
    std::error_code ec;
    throw InputError(file.string(), 0, std::filesystem::exists(file, ec) ? "cannot open file" : "file not found");
  }
  std::string text;
  char chunk[65536];
  while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
    text.append(chunk, static_cast<std::size_t>(in.gcount()));
    if (text.size() > kMaxJsonBytes) {
      throw InputError(file.string(), 0, fmt::format("file larger than {} bytes", kMaxJsonBytes));
    }
  }
  if (in.bad()) throw InputError(file.string(), 0, "read error");
  return text;
}

// =============================================================================================
// CSV rows: shared checks.
// =============================================================================================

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

// Reads columns i..i+3 as a quaternion [x, y, z, w] of unit norm.
Quaternion read_quaternion(const csv::Reader& r, std::size_t i) {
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
void check_increasing(const csv::Reader& r, std::size_t rows, double t, double last_t, std::size_t last_line) {
  if (rows == 0) return;
  if (t == last_t) r.fail(0, fmt::format("duplicate time t = {} (also on line {})", t, last_line));
  if (t < last_t) {
    r.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {}", t, last_t, last_line));
  }
}

[[noreturn]] void no_data_rows(const csv::Reader& r) {
  throw InputError(r.file_name(), r.line() + 1, "no data rows (the file has only a header)");
}

// ---- writer checks -----------------------------------------------------------------------------

[[noreturn]] void bad_data(const std::string& writer, std::size_t index, const std::string& message) {
  throw std::invalid_argument(fmt::format("{}: record {}: {}", writer, index, message));
}

bool finite3(const Eigen::Vector3d& v) { return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z()); }

void check_unit_vector(const std::string& writer, std::size_t index, const Eigen::Vector3d& v, const char* what) {
  if (!finite3(v)) bad_data(writer, index, fmt::format("{} is not finite", what));
  if (!(std::abs(v.stableNorm() - 1.0) <= kUnitVectorTolerance)) {
    bad_data(writer, index, fmt::format("{} is not a unit vector (norm {})", what, v.stableNorm()));
  }
}

void check_quaternion(const std::string& writer, std::size_t index, const Quaternion& q) {
  const Eigen::Vector4d c = q.xyzw();
  if (!(std::isfinite(c[0]) && std::isfinite(c[1]) && std::isfinite(c[2]) && std::isfinite(c[3]))) {
    bad_data(writer, index, "quaternion is not finite");
  }
  if (!(std::abs(c.stableNorm() - 1.0) <= kQuaternionNormTolerance)) {
    bad_data(writer, index, fmt::format("quaternion is not of unit norm (norm {})", c.stableNorm()));
  }
}

void check_time(const std::string& writer, std::size_t index, double t, double last_t, bool strictly) {
  if (!std::isfinite(t)) bad_data(writer, index, "t is not finite");
  if (index == 0) return;
  if (strictly ? !(t > last_t) : !(t >= last_t)) {
    bad_data(writer, index, fmt::format("t = {} is not {} the previous t = {}", t, strictly ? "after" : "at or after",
                                        last_t));
  }
}

void put_header(AtomicFile& file, const std::string& header) { file.stream() << header << '\n'; }

void put(AtomicFile& file, std::string& buf) {
  file.stream().write(buf.data(), static_cast<std::streamsize>(buf.size()));
  buf.clear();
}

void append_vec(std::string& buf, const Eigen::Vector3d& v) {
  fmt::format_to(std::back_inserter(buf), ",{},{},{}", v.x(), v.y(), v.z());
}

std::vector<StarTracker> checked_trackers(std::span<const StarTracker> trackers) {
  for (std::size_t i = 0; i < trackers.size(); ++i) {
    if (const auto p = csv::text_field_problem(trackers[i].id)) {
      throw std::invalid_argument(fmt::format("StarWriter: tracker {} id {}: {}", i, internal::quote(trackers[i].id), *p));
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (trackers[j].id == trackers[i].id) {
        throw std::invalid_argument(fmt::format("StarWriter: duplicate tracker id {}", internal::quote(trackers[i].id)));
      }
    }
  }
  return {trackers.begin(), trackers.end()};
}

}  // namespace

// =============================================================================================
// dataset.json
// =============================================================================================

DatasetInfo parse_dataset_info(std::string_view json_text, const std::string& file_name) {
  return parse_document(json_text, file_name).info;
}

DatasetInfo read_dataset_info(const std::filesystem::path& dir) {
  const std::filesystem::path file = dir / "dataset.json";
  const std::string text = read_whole_file(file);
  ParsedDocument doc = parse_document(text, file.string());
  auto check_exists = [&](const std::string& name, const std::string& pointer, const std::string& key) {
    std::error_code ec;
    if (!std::filesystem::is_regular_file(dir / name, ec)) {
      const auto it = doc.lines.find(pointer);
      throw InputError(file.string(), it == doc.lines.end() ? 0 : it->second,
                       fmt::format("{}: file {} not found in {}", key, internal::quote(name), dir.string()));
    }
  };
  check_exists(doc.info.gyro_file, "/gyro/file", "gyro.file");
  check_exists(doc.info.stars_file, "/stars/file", "stars.file");
  if (doc.info.truth_file) check_exists(*doc.info.truth_file, "/truth/file", "truth.file");
  return std::move(doc.info);
}

std::string format_dataset_info(const DatasetInfo& info) {
  using ojson = nlohmann::ordered_json;
  auto quat = [](const Quaternion& q) { return ojson::array({q.x(), q.y(), q.z(), q.w()}); };
  ojson doc;
  doc["format"] = kDatasetFormat;
  doc["name"] = info.name;
  doc["epoch"] = info.epoch;
  doc["reference_frame"] = info.reference_frame;
  ojson gyro;
  gyro["file"] = info.gyro_file;
  gyro["q_body_sensor"] = quat(info.gyro.q_B_G);
  gyro["arw"] = info.gyro.arw;
  gyro["rrw"] = info.gyro.rrw;
  if (info.gyro.bias_sigma) gyro["bias_sigma"] = *info.gyro.bias_sigma;
  doc["gyro"] = std::move(gyro);
  ojson trackers = ojson::array();
  for (const StarTracker& t : info.trackers) {
    ojson o;
    o["id"] = t.id;
    o["q_body_sensor"] = quat(t.q_B_S);
    o["sigma"] = t.sigma;
    trackers.push_back(std::move(o));
  }
  doc["star_trackers"] = std::move(trackers);
  doc["stars"] = ojson{{"file", info.stars_file}};
  if (info.truth_file) doc["truth"] = ojson{{"file", *info.truth_file}};
  std::string text;
  try {
    // NaN and Inf come out as null, and invalid UTF-8 in a name would throw: both are rejected
    // below or here.
    text = doc.dump(2) + "\n";
  } catch (const nlohmann::json::exception& e) {
    throw std::invalid_argument(std::string("DatasetInfo cannot be written as JSON: ") + e.what());
  }
  // The writer accepts exactly what the reader accepts: check the text with the reader itself.
  try {
    (void)parse_document(text, "dataset.json");
  } catch (const InputError& e) {
    throw std::invalid_argument("invalid DatasetInfo: " + e.message());
  }
  return text;
}

void write_dataset_info(const std::filesystem::path& dir, const DatasetInfo& info) {
  const std::string text = format_dataset_info(info);
  AtomicFile file(dir / "dataset.json");
  file.stream() << text;
  file.commit();
}

// =============================================================================================
// gyro.csv
// =============================================================================================

GyroReader::GyroReader(const std::filesystem::path& file) : csv_(csv::Reader::open(file)) { init(); }
GyroReader::GyroReader(std::istream& in, std::string file_name) : csv_(in, std::move(file_name)) { init(); }

void GyroReader::init() { csv_.read_header({.required = {"t", "wx", "wy", "wz"}}); }

bool GyroReader::next(GyroSample& out) {
  if (!csv_.next()) {
    if (rows_ == 0) no_data_rows(csv_);
    return false;
  }
  const double t = csv_.number(0);
  check_increasing(csv_, rows_, t, last_t_, last_line_);
  out.t = t;
  out.omega_G = Eigen::Vector3d(csv_.number(1), csv_.number(2), csv_.number(3));
  last_t_ = t;
  last_line_ = csv_.line();
  ++rows_;
  return true;
}

GyroWriter::GyroWriter(const std::filesystem::path& file) : file_(file) { put_header(file_, "t,wx,wy,wz"); }

void GyroWriter::write(const GyroSample& s) {
  check_time("GyroWriter", rows_, s.t, last_t_, /*strictly=*/true);
  if (!finite3(s.omega_G)) bad_data("GyroWriter", rows_, "rate is not finite");
  fmt::format_to(std::back_inserter(buf_), "{}", s.t);
  append_vec(buf_, s.omega_G);
  buf_ += '\n';
  put(file_, buf_);
  last_t_ = s.t;
  ++rows_;
}

void GyroWriter::commit() {
  if (rows_ == 0) throw std::invalid_argument("GyroWriter: no samples (a gyro file needs at least one row)");
  file_.commit();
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
    tracker_sigma_.push_back(trackers[i].sigma);
  }
  csv_.read_header({.required = {"t", "tracker", "bx", "by", "bz", "rx", "ry", "rz"},
                    .optional = {"sigma", "star_id"},
                    .may_be_empty = {"star_id"}});
  sigma_col_ = csv_.column("sigma");
  star_id_col_ = csv_.column("star_id");
}

void StarReader::parse_row() {
  const double t = csv_.number(0);
  if (rows_ > 0 && t < pending_t_) {
    csv_.fail(0, fmt::format("time not increasing: t = {} after t = {} on line {} (t must be non-decreasing)", t,
                             pending_t_, pending_line_));
  }
  const std::string_view id = csv_.text(1);
  const auto it = tracker_index_.find(id);
  if (it == tracker_index_.end()) {
    std::string known;
    std::size_t n = 0;
    for (const auto& [name, index] : tracker_index_) {
      if (n++ == 8) {
        known += ", ...";
        break;
      }
      known += (known.empty() ? "" : ", ") + name;
    }
    csv_.fail(1, fmt::format("unknown tracker id {} (dataset.json defines: {})", internal::quote(id), known));
  }
  pending_star_.b_S = read_unit_vector(csv_, 2, "b");
  pending_star_.r_I = read_unit_vector(csv_, 5, "r");
  if (sigma_col_) {
    const double sigma = csv_.number(*sigma_col_);
    if (!(sigma > 0.0)) csv_.fail(*sigma_col_, fmt::format("sigma must be > 0, found {}", sigma));
    pending_star_.sigma = sigma;
  } else {
    pending_star_.sigma = tracker_sigma_[it->second];
  }
  if (star_id_col_) {
    pending_star_.star_id.assign(csv_.text(*star_id_col_));
  } else {
    pending_star_.star_id.clear();
  }
  pending_t_ = t;
  pending_tracker_ = it->second;
  pending_line_ = csv_.line();
  ++rows_;
}

bool StarReader::next(StarExposure& out) {
  if (!have_pending_) {
    if (at_end_) return false;
    if (!csv_.next()) {
      at_end_ = true;
      if (rows_ == 0) no_data_rows(csv_);
      return false;
    }
    parse_row();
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
                                     internal::quote(csv_.field(1)), out.t, tracker_line_at_t_[k]));
      }
    }
  }
  trackers_at_t_.push_back(out.tracker);
  tracker_line_at_t_.push_back(exposure_line_);

  while (csv_.next()) {
    parse_row();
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
    : file_(file), trackers_(checked_trackers(trackers)), columns_(columns) {
  std::string header = "t,tracker,bx,by,bz,rx,ry,rz";
  if (columns_.sigma) header += ",sigma";
  if (columns_.star_id) header += ",star_id";
  put_header(file_, header);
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
    if (!(s.sigma > 0.0) || !std::isfinite(s.sigma)) bad_data(w, rows_, fmt::format("sigma {} is not > 0", s.sigma));
    if (!columns_.sigma && s.sigma != tracker.sigma) {
      bad_data(w, rows_, "sigma differs from the tracker's default but the file has no sigma column");
    }
    if (const auto p = csv::text_field_problem(s.star_id, /*allow_empty=*/true)) {
      bad_data(w, rows_, fmt::format("star_id {}: {}", internal::quote(s.star_id), *p));
    }
    if (!columns_.star_id && !s.star_id.empty()) bad_data(w, rows_, "star_id given but the file has no star_id column");
  }
  for (const StarObservation& s : e.stars) {
    fmt::format_to(std::back_inserter(buf_), "{},{}", e.t, tracker.id);
    append_vec(buf_, s.b_S);
    append_vec(buf_, s.r_I);
    if (columns_.sigma) fmt::format_to(std::back_inserter(buf_), ",{}", s.sigma);
    if (columns_.star_id) {
      buf_ += ',';
      buf_ += s.star_id;
    }
    buf_ += '\n';
  }
  put(file_, buf_);
  trackers_at_t_.push_back(e.tracker);
  last_t_ = e.t;
  ++rows_;
}

void StarWriter::commit() {
  if (rows_ == 0) throw std::invalid_argument("StarWriter: no exposures (a stars file needs at least one row)");
  file_.commit();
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
  if (!csv_.next()) {
    if (rows_ == 0) no_data_rows(csv_);
    return false;
  }
  const double t = csv_.number(0);
  check_increasing(csv_, rows_, t, last_t_, last_line_);
  out.t = t;
  out.q_I_B = read_quaternion(csv_, 1);
  if (bias_col_[0]) {
    out.bias = Eigen::Vector3d(csv_.number(*bias_col_[0]), csv_.number(*bias_col_[1]), csv_.number(*bias_col_[2]));
  } else {
    out.bias.reset();
  }
  last_t_ = t;
  last_line_ = csv_.line();
  ++rows_;
  return true;
}

TruthWriter::TruthWriter(const std::filesystem::path& file, bool with_bias) : file_(file), with_bias_(with_bias) {
  put_header(file_, with_bias_ ? "t,qx,qy,qz,qw,bx,by,bz" : "t,qx,qy,qz,qw");
}

void TruthWriter::write(const AttitudeSample& s) {
  const std::string w = "TruthWriter";
  check_time(w, rows_, s.t, last_t_, /*strictly=*/true);
  check_quaternion(w, rows_, s.q_I_B);
  if (with_bias_ != s.bias.has_value()) {
    bad_data(w, rows_, with_bias_ ? "no bias, but the file has bias columns" : "a bias, but the file has no bias columns");
  }
  if (s.bias && !finite3(*s.bias)) bad_data(w, rows_, "bias is not finite");
  fmt::format_to(std::back_inserter(buf_), "{},{},{},{},{}", s.t, s.q_I_B.x(), s.q_I_B.y(), s.q_I_B.z(), s.q_I_B.w());
  if (s.bias) append_vec(buf_, *s.bias);
  buf_ += '\n';
  put(file_, buf_);
  last_t_ = s.t;
  ++rows_;
}

void TruthWriter::commit() {
  if (rows_ == 0) throw std::invalid_argument("TruthWriter: no samples (a truth file needs at least one row)");
  file_.commit();
}

// =============================================================================================
// Whole datasets
// =============================================================================================

Dataset load_dataset(const std::filesystem::path& dir, TruthLoading truth) {
  Dataset d;
  d.info = read_dataset_info(dir);
  {
    GyroReader r(dir / d.info.gyro_file);
    GyroSample s;
    while (r.next(s)) d.gyro.push_back(s);
  }
  {
    StarReader r(dir / d.info.stars_file, d.info.trackers);
    StarExposure e;
    while (r.next(e)) d.exposures.push_back(e);
  }
  if (d.info.truth_file && truth == TruthLoading::load) {
    TruthReader r(dir / *d.info.truth_file);
    AttitudeSample s;
    while (r.next(s)) d.truth.push_back(s);
  }
  return d;
}

void write_dataset(const std::filesystem::path& dir, const DatasetInfo& info, std::span<const GyroSample> gyro,
                   std::span<const StarExposure> exposures, std::optional<std::span<const AttitudeSample>> truth) {
  if (info.truth_file.has_value() != truth.has_value()) {
    throw std::invalid_argument(info.truth_file ? "write_dataset: info names a truth file but no truth was given"
                                                : "write_dataset: truth given but info has no truth_file");
  }
  if (gyro.empty()) throw std::invalid_argument("write_dataset: no gyro samples");
  if (exposures.empty()) throw std::invalid_argument("write_dataset: no star exposures");
  if (truth && truth->empty()) throw std::invalid_argument("write_dataset: no truth samples");
  const std::string json_text = format_dataset_info(info);
  std::filesystem::create_directories(dir);

  StarColumns columns;
  for (const StarExposure& e : exposures) {
    for (const StarObservation& s : e.stars) {
      if (e.tracker < info.trackers.size() && s.sigma != info.trackers[e.tracker].sigma) columns.sigma = true;
      if (!s.star_id.empty()) columns.star_id = true;
    }
  }

  // Every file goes to its temporary first; nothing is published until all are complete.
  GyroWriter gyro_writer(dir / info.gyro_file);
  for (const GyroSample& s : gyro) gyro_writer.write(s);
  StarWriter star_writer(dir / info.stars_file, info.trackers, columns);
  for (const StarExposure& e : exposures) star_writer.write(e);
  std::optional<TruthWriter> truth_writer;
  if (truth) {
    const bool with_bias = !truth->empty() && truth->front().bias.has_value();
    truth_writer.emplace(dir / *info.truth_file, with_bias);
    for (const AttitudeSample& s : *truth) truth_writer->write(s);
  }
  AtomicFile json_file(dir / "dataset.json");
  json_file.stream() << json_text;

  gyro_writer.commit();
  star_writer.commit();
  if (truth_writer) truth_writer->commit();
  json_file.commit();
}

void write_dataset(const std::filesystem::path& dir, const Dataset& d) {
  std::optional<std::span<const AttitudeSample>> truth;
  if (d.info.truth_file) truth = std::span<const AttitudeSample>(d.truth);
  write_dataset(dir, d.info, d.gyro, d.exposures, truth);
}

// =============================================================================================
// Estimate output
// =============================================================================================

EstimateWriter::EstimateWriter(const std::filesystem::path& file, std::vector<std::string> extra_columns)
    : file_(file), extra_count_(extra_columns.size()) {
  std::string header;
  for (const std::string& c : kEstimateColumns) header += (header.empty() ? "" : ",") + c;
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
    header += ',' + c;
  }
  put_header(file_, header);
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
  fmt::format_to(std::back_inserter(buf_), "{},{},{},{},{}", r.t, q.x(), q.y(), q.z(), q.w());
  append_vec(buf_, r.bias);
  append_vec(buf_, r.sigma_att);
  append_vec(buf_, r.sigma_bias);
  for (const double v : r.extra) fmt::format_to(std::back_inserter(buf_), ",{}", v);
  buf_ += '\n';
  put(file_, buf_);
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
