// dataset.json (DatasetInfo: parse, check, format, read, write) and whole datasets
// (load_dataset, write_dataset).
#include <hamilton/io/dataset.hpp>

#include "dataset_internal.hpp"
#include "json_checker.hpp"
#include <hamilton/io/file_checks.hpp>
#include <hamilton/internal/text.hpp>

#include <hamilton/internal/json_lines.hpp>
#include <hamilton/sky/earth_frames.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <initializer_list>
#include <cmath>
#include <fstream>
#include <stdexcept>
#include <utility>

namespace hamilton::io {

namespace {

using detail::Checker;
using detail::json;
using detail::Node;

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
  info.gyro.arw = c.number_in_range(c.get(gyro, "arw"), kMinArw, kMaxArw, "rad/s^0.5", false,
                                    "a noiseless gyro would make the gyro constraints infinitely stiff");
  info.gyro.rrw = c.number_in_range(c.get(gyro, "rrw"), kMinRrw, kMaxRrw, "rad/s^1.5", true,
                                    "0 means a constant bias");
  if (const auto b = c.find(gyro, "bias_sigma")) {
    info.gyro.bias_sigma =
        c.number_in_range(*b, kMinBiasSigma, kMaxBiasSigma, "rad/s", false,
                          "the bias is always estimated; for a calibrated gyro give its residual bias "
                          "uncertainty, e.g. 1e-7 rad/s = 0.02 deg/h");
  }
  if (const auto n = c.find(gyro, "scale_factor")) {
    info.gyro.calibration.scale_factor =
        c.vector3_within(*n, kMaxScaleFactor, "", "a scale-factor error of at most 10%");
  }
  if (const auto n = c.find(gyro, "misalignment")) {
    info.gyro.calibration.misalignment = c.misalignment(*n, kMaxMisalignment, "a misalignment of at most 0.1 rad");
  }
  constexpr const char* kWhySigmaK = "1 ppb to 10%";
  if (const auto n = c.find(gyro, "sigma_scale_factor")) {
    info.gyro.calibration_prior.sigma_scale_factor = Eigen::Vector3d::Constant(
        c.number_in_range(*n, kMinSigmaCalibrationK, kMaxSigmaCalibrationK, "", false, kWhySigmaK));
  }
  if (const auto n = c.find(gyro, "sigma_misalignment")) {
    info.gyro.calibration_prior.sigma_misalignment = off_diagonal_sigma(
        c.number_in_range(*n, kMinSigmaCalibrationK, kMaxSigmaCalibrationK, "", false, kWhySigmaK));
  }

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
    tracker.sigma = c.number_in_range(c.get(t, "sigma"), kMinStarSigma, kMaxStarSigma, "rad", false,
                                      "20 microarcseconds to 5.7 deg");
    if (const auto n = c.find(t, "latency")) {
      tracker.latency = c.number_within(*n, kMaxLatency, "s", "the time tag minus the true mid-exposure time");
    }
    if (const auto n = c.find(t, "sigma_alignment")) {
      tracker.calibration_prior.sigma_alignment = Eigen::Vector3d::Constant(
          c.number_in_range(*n, kMinSigmaAlignment, kMaxSigmaAlignment, "rad", false, "20 microarcseconds to 5.7 deg"));
    }
    if (const auto n = c.find(t, "sigma_latency")) {
      tracker.calibration_prior.sigma_latency =
          c.number_in_range(*n, kMinSigmaLatency, kMaxSigmaLatency, "s", false, "1 ns to 10 s");
    }
    if (const auto n = c.find(t, "attitude_sigma")) {
      tracker.attitude_sigma = c.vector3_in_range(*n, kMinStarSigma, kMaxStarSigma, "rad",
                                                  "1 sigma per sensor axis, z the boresight; 20 microarcseconds to 5.7 deg");
    }
    info.trackers.push_back(std::move(tracker));
  }

  // Star observations, tracker attitudes or both: a dataset needs some attitude information.
  const std::optional<Node> stars = c.find(doc, "stars");
  const std::optional<Node> attitudes = c.find(doc, "attitudes");
  if (!stars && !attitudes) {
    c.fail(doc, "missing key 'stars' or 'attitudes' (a dataset needs star observations, tracker attitudes, or both)");
  }
  info.stars_file.reset();
  if (stars) {
    c.object(*stars);
    const Node stars_file = c.get(*stars, "file");
    info.stars_file = c.file_name(stars_file);
    files.emplace_back(*info.stars_file, stars_file);
  }
  if (attitudes) {
    c.object(*attitudes);
    const Node attitudes_file = c.get(*attitudes, "file");
    info.attitudes_file = c.file_name(attitudes_file);
    files.emplace_back(*info.attitudes_file, attitudes_file);
  }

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

// The keys check_document reads, by the JSON pointer of their object (a tracker's pointer ends in
// its index). Everything else is skipped while parsing, so an unknown key costs no memory.
bool is_known_member(std::string_view object, const std::string& key) {
  auto one_of = [&](std::initializer_list<std::string_view> keys) {
    return std::find(keys.begin(), keys.end(), key) != keys.end();
  };
  if (object.empty()) {
    return one_of({"format", "name", "epoch", "reference_frame", "gyro", "star_trackers", "stars", "attitudes", "truth"});
  }
  if (object == "/gyro") {
    return one_of({"file", "q_body_sensor", "arw", "rrw", "bias_sigma", "scale_factor", "misalignment",
                   "sigma_scale_factor", "sigma_misalignment"});
  }
  if (object == "/stars" || object == "/attitudes" || object == "/truth") return key == "file";
  constexpr std::string_view kTrackers = "/star_trackers/";
  if (object.starts_with(kTrackers) && object.size() > kTrackers.size() &&
      object.find_first_not_of("0123456789", kTrackers.size()) == std::string_view::npos) {
    return one_of({"id", "q_body_sensor", "sigma", "latency", "sigma_alignment", "sigma_latency", "attitude_sigma"});
  }
  return false;
}

ParsedDocument parse_document(std::string_view text, const std::string& file_name) {
  internal::LocatedJson parsed = internal::parse_located_json(text, file_name, is_known_member);
  ParsedDocument doc;
  doc.lines = std::move(parsed.lines);
  const Checker checker(file_name, doc.lines);
  doc.info = check_document(parsed.root, checker);
  return doc;
}

// dataset.json holds one prior σ per group, while the library holds one per element (a
// calibration result has them): a group can be written only when its elements agree. Refusing
// the others keeps the writer from silently dropping what a reader of the file would not get.
double group_sigma(const Eigen::Vector3d& sigma, const std::string& what) {
  if (!(sigma.x() == sigma.y() && sigma.y() == sigma.z())) {
    throw std::invalid_argument(fmt::format("{} = [{}, {}, {}]: dataset.json holds one sigma for the three elements",
                                            what, sigma.x(), sigma.y(), sigma.z()));
  }
  return sigma.x();
}
double group_sigma(const Eigen::Matrix3d& sigma, const std::string& what) {
  if (!(sigma.diagonal().array() == 0.0).all()) {
    throw std::invalid_argument(fmt::format("{}: the diagonal must be 0 (it is the scale factor's)", what));
  }
  const double v = sigma(0, 1);
  if (!(sigma(0, 2) == v && sigma(1, 0) == v && sigma(1, 2) == v && sigma(2, 0) == v && sigma(2, 1) == v)) {
    throw std::invalid_argument(fmt::format("{}: dataset.json holds one sigma for the six off-diagonal elements", what));
  }
  return v;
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
  const std::string text = detail::read_json_file(file);
  ParsedDocument doc = parse_document(text, file.string());
  auto check_exists = [&](const std::string& name, const std::string& pointer, const std::string& key) {
    const std::optional<std::string> problem = input_file_problem(dir / name);
    if (problem) {
      const auto it = doc.lines.find(pointer);
      const std::string quoted = internal::quote(name);
      const std::string what = *problem == "file not found"
                                   ? fmt::format("file {} not found in {}", quoted, dir.string())
                               : problem->starts_with("is a ") && *problem != "is a dangling symbolic link"
                                   ? fmt::format("{} in {} {}, not a regular file", quoted, dir.string(), *problem)
                                   : fmt::format("{} in {} {}", quoted, dir.string(), *problem);
      throw InputError(file.string(), it == doc.lines.end() ? 0 : it->second, fmt::format("{}: {}", key, what));
    }
  };
  check_exists(doc.info.gyro_file, "/gyro/file", "gyro.file");
  if (doc.info.stars_file) check_exists(*doc.info.stars_file, "/stars/file", "stars.file");
  if (doc.info.attitudes_file) check_exists(*doc.info.attitudes_file, "/attitudes/file", "attitudes.file");
  if (doc.info.truth_file) check_exists(*doc.info.truth_file, "/truth/file", "truth.file");
  return std::move(doc.info);
}

std::string format_dataset_info(const DatasetInfo& info) {
  using ojson = nlohmann::ordered_json;
  auto quat = [](const Quaternion& q) { return ojson::array({q.x(), q.y(), q.z(), q.w()}); };
  auto vec3 = [](const Eigen::Vector3d& v) { return ojson::array({v.x(), v.y(), v.z()}); };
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
  // Calibration keys only when they say something, so that a dataset without calibration is
  // written byte for byte as before the keys existed.
  const GyroCalibration& cal = info.gyro.calibration;
  if (!(cal.scale_factor.array() == 0.0).all()) gyro["scale_factor"] = vec3(cal.scale_factor);
  if (!(cal.misalignment.array() == 0.0).all()) {
    ojson rows = ojson::array();
    for (Eigen::Index i = 0; i < 3; ++i) rows.push_back(vec3(cal.misalignment.row(i).transpose()));
    gyro["misalignment"] = std::move(rows);
  }
  const GyroCalibrationPrior& gp = info.gyro.calibration_prior;
  const GyroCalibrationPrior default_gp;
  if (gp.sigma_scale_factor != default_gp.sigma_scale_factor) {
    gyro["sigma_scale_factor"] = group_sigma(gp.sigma_scale_factor, "gyro.calibration_prior.sigma_scale_factor");
  }
  if (gp.sigma_misalignment != default_gp.sigma_misalignment) {
    gyro["sigma_misalignment"] = group_sigma(gp.sigma_misalignment, "gyro.calibration_prior.sigma_misalignment");
  }
  doc["gyro"] = std::move(gyro);
  ojson trackers = ojson::array();
  for (const StarTracker& t : info.trackers) {
    ojson o;
    o["id"] = t.id;
    o["q_body_sensor"] = quat(t.q_B_S);
    o["sigma"] = t.sigma;
    if (t.latency != 0.0) o["latency"] = t.latency;
    const TrackerCalibrationPrior& tp = t.calibration_prior;
    if (tp.sigma_alignment != TrackerCalibrationPrior{}.sigma_alignment) {
      o["sigma_alignment"] = group_sigma(tp.sigma_alignment, fmt::format("star tracker {}: calibration_prior.sigma_alignment",
                                                                        internal::quote(t.id)));
    }
    if (tp.sigma_latency != TrackerCalibrationPrior{}.sigma_latency) o["sigma_latency"] = tp.sigma_latency;
    // Only when declared, so that a dataset without attitudes is written as before the key existed.
    if (!(t.attitude_sigma.array() == 0.0).all()) o["attitude_sigma"] = vec3(t.attitude_sigma);
    trackers.push_back(std::move(o));
  }
  doc["star_trackers"] = std::move(trackers);
  if (info.stars_file) doc["stars"] = ojson{{"file", *info.stars_file}};
  if (info.attitudes_file) doc["attitudes"] = ojson{{"file", *info.attitudes_file}};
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
  if (d.info.stars_file) {
    StarReader r(dir / *d.info.stars_file, d.info.trackers);
    StarExposure e;
    while (r.next(e)) d.exposures.push_back(e);
  }
  if (d.info.attitudes_file) {
    TrackerAttitudeReader r(dir / *d.info.attitudes_file, d.info.trackers);
    TrackerAttitude a;
    while (r.next(a)) d.attitudes.push_back(a);
  }
  if (d.info.truth_file && truth == TruthLoading::load) {
    TruthReader r(dir / *d.info.truth_file);
    AttitudeSample s;
    while (r.next(s)) d.truth.push_back(s);
  }
  return d;
}

void stage_dataset(OutputSet& outputs, const std::filesystem::path& dir, const DatasetInfo& info,
                   std::span<const GyroSample> gyro, std::span<const StarExposure> exposures,
                   std::span<const TrackerAttitude> attitudes, std::optional<std::span<const AttitudeSample>> truth) {
  if (info.truth_file.has_value() != truth.has_value()) {
    throw std::invalid_argument(info.truth_file ? "write_dataset: info names a truth file but no truth was given"
                                                : "write_dataset: truth given but info has no truth_file");
  }
  if (gyro.empty()) throw std::invalid_argument("write_dataset: no gyro samples");
  if (info.stars_file && exposures.empty()) throw std::invalid_argument("write_dataset: no star exposures");
  if (!info.stars_file && !exposures.empty()) {
    throw std::invalid_argument("write_dataset: star exposures given but info has no stars_file");
  }
  if (info.attitudes_file && attitudes.empty()) {
    throw std::invalid_argument("write_dataset: info names an attitudes file but no tracker attitudes were given");
  }
  if (!info.attitudes_file && !attitudes.empty()) {
    throw std::invalid_argument("write_dataset: tracker attitudes given but info has no attitudes_file");
  }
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
  TrackerAttitudeColumns attitude_columns;
  for (const TrackerAttitude& a : attitudes) {
    if (a.tracker < info.trackers.size() &&
        a.cov_S != detail::attitude_covariance(info.trackers[a.tracker].attitude_sigma)) {
      attitude_columns.sigma = true;
    }
  }

  // Every file goes to its temporary first; nothing is published until all are complete.
  {
    GyroWriter gyro_writer(dir / info.gyro_file);
    for (const GyroSample& s : gyro) gyro_writer.write(s);
    gyro_writer.stage(outputs);
  }
  if (info.stars_file) {
    StarWriter star_writer(dir / *info.stars_file, info.trackers, columns);
    for (const StarExposure& e : exposures) star_writer.write(e);
    star_writer.stage(outputs);
  }
  if (info.attitudes_file) {
    TrackerAttitudeWriter attitude_writer(dir / *info.attitudes_file, info.trackers, attitude_columns);
    for (const TrackerAttitude& a : attitudes) attitude_writer.write(a);
    attitude_writer.stage(outputs);
  }
  if (truth) {
    const bool with_bias = !truth->empty() && truth->front().bias_B.has_value();
    TruthWriter truth_writer(dir / *info.truth_file, with_bias);
    for (const AttitudeSample& s : *truth) truth_writer.write(s);
    truth_writer.stage(outputs);
  }
  // dataset.json last: OutputSet publishes it after every data file.
  outputs.stage(dir / "dataset.json").stream() << json_text;
}

void stage_dataset(OutputSet& outputs, const std::filesystem::path& dir, const DatasetInfo& info,
                   std::span<const GyroSample> gyro, std::span<const StarExposure> exposures,
                   std::optional<std::span<const AttitudeSample>> truth) {
  stage_dataset(outputs, dir, info, gyro, exposures, std::span<const TrackerAttitude>(), truth);
}

void write_dataset(const std::filesystem::path& dir, const DatasetInfo& info, std::span<const GyroSample> gyro,
                   std::span<const StarExposure> exposures, std::span<const TrackerAttitude> attitudes,
                   std::optional<std::span<const AttitudeSample>> truth) {
  OutputSet outputs;
  stage_dataset(outputs, dir, info, gyro, exposures, attitudes, truth);
  outputs.commit_all();
}

void write_dataset(const std::filesystem::path& dir, const DatasetInfo& info, std::span<const GyroSample> gyro,
                   std::span<const StarExposure> exposures, std::optional<std::span<const AttitudeSample>> truth) {
  write_dataset(dir, info, gyro, exposures, std::span<const TrackerAttitude>(), truth);
}

void write_dataset(const std::filesystem::path& dir, const Dataset& d) {
  std::optional<std::span<const AttitudeSample>> truth;
  if (d.info.truth_file) truth = std::span<const AttitudeSample>(d.truth);
  write_dataset(dir, d.info, d.gyro, d.exposures, d.attitudes, truth);
}

}  // namespace hamilton::io
