// hamilton — reader and writer of the recorded dataset format `hamilton-dataset/1`, and of the
// estimate output file. The format is a public contract (docs/dataset-format.md describes it and
// every error the readers report). Units are SI (s, rad, rad/s); quaternions are scalar-last
// [x, y, z, w], q_A_B maps B-components to A-components (docs/conventions.md).
//
// A dataset is one directory:
//   dataset.json  metadata: format, epoch, frame, gyro model, star trackers, file names
//   gyro.csv      t,wx,wy,wz                         (GyroReader / GyroWriter)
//   stars.csv     t,tracker,bx,by,bz,rx,ry,rz[,sigma][,star_id]  (optional*; StarReader / StarWriter)
//   tracker_attitudes.csv  t,tracker,qx,qy,qz,qw[,sigma_x,sigma_y,sigma_z]
//                 (optional*; TrackerAttitudeReader / TrackerAttitudeWriter)
//   truth.csv     t,qx,qy,qz,qw[,bx,by,bz]           (optional; TruthReader / TruthWriter)
//   * a dataset has star observations, tracker attitudes, or both: at least one of the two.
//
// Reading. Every problem in an input file is thrown as hamilton::InputError whose what() is
// "FILE:LINE: message" (line 0, "FILE: message", when no line applies), naming the column where
// one applies. No other exception type escapes a reader for bad input (std::bad_alloc aside).
// The CSV readers stream: they hold one row (StarReader: one exposure and one row of look-ahead),
// so memory does not grow with the file length. Values are returned exactly as written in the
// file: unit vectors and quaternions are checked against a tolerance, not renormalized.
//
// Writing. Each file is written through AtomicFile: under its final name it is either the old
// file or the complete new one. Numbers are written in the shortest form that reads back to the
// same double, so write → read reproduces every double bit for bit. A writer refuses (throws
// std::invalid_argument, leaving no file) data its reader would reject, so whatever it writes
// can be read back. Errors of the file system are std::system_error.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <filesystem>
#include <iosfwd>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::io {

/// The value of dataset.json's "format" key this library reads and writes.
inline constexpr std::string_view kDatasetFormat = "hamilton-dataset/1";

/// Largest |‖v‖ − 1| accepted for the unit vectors b and r of stars.csv.
inline constexpr double kUnitVectorTolerance = 1e-6;
/// Largest |‖q‖ − 1| accepted for any quaternion read (dataset.json mountings, truth, tracker
/// attitudes, estimates).
inline constexpr double kQuaternionNormTolerance = 1e-6;
/// Physically meaningful ranges of the noise parameters and rates, checked by the readers (with the
/// key or line at fault) and by the writers. They are far wider than any real sensor, and narrow
/// enough that every derived quantity (σ², the discrete noise Q_d = arw²·Δt, a gyro step ω·Δt) is
/// a normal double: a σ of 1e-300 would square to zero and make a covariance singular.
///   star σ (dataset.json `sigma`, stars.csv `sigma`): [1e-10, 0.1] rad (20 µas … 5.7°); also
///     each component of a tracker attitude's σ (dataset.json `attitude_sigma`,
///     tracker_attitudes.csv `sigma_x,sigma_y,sigma_z`);
///   gyro `arw`: [1e-12, 0.1] rad/s^½ (> 0: a noiseless gyro would make the batch's gyro
///     constraints infinitely stiff);
///   gyro `rrw`: 0 (a constant bias) or [1e-16, 1e-2] rad/s^{3/2};
///   gyro `bias_sigma`: [1e-12, 1] rad/s (> 0: the bias is always estimated; a calibrated gyro
///     gives its residual bias uncertainty, e.g. 1e-7 rad/s ≈ 0.02 °/h);
///   gyro rate components (gyro.csv): |w| ≤ kMaxGyroRate.
inline constexpr double kMinStarSigma = 1e-10;
inline constexpr double kMaxStarSigma = 0.1;
inline constexpr double kMinArw = 1e-12;
inline constexpr double kMaxArw = 0.1;
inline constexpr double kMinRrw = 1e-16;
inline constexpr double kMaxRrw = 1e-2;
inline constexpr double kMinBiasSigma = 1e-12;
inline constexpr double kMaxBiasSigma = 1.0;
/// Largest |w| of a gyro rate component [rad/s] (≈ 5730 °/s, beyond every spacecraft and MEMS
/// gyro's range): a larger value is a corrupted row, reported with its line.
inline constexpr double kMaxGyroRate = 100.0;

/// Ranges of the sensor calibration keys (estimation/calibration.hpp; docs/dataset-format.md,
/// "Sensor calibration"), checked by the reader with the line of the value and by the writer:
///   gyro `scale_factor` and the off-diagonal of `misalignment`: |element| ≤ 0.1 (a 10% error,
///     far beyond any gyro; it keeps I + K strictly diagonally dominant, hence invertible); the
///     diagonal of `misalignment` exactly 0 (it is the scale factor's);
///   tracker `latency`: |latency| ≤ 10 s;
///   prior σ of K (`sigma_scale_factor`, `sigma_misalignment`): [1e-9, 0.1] (1 ppb … 10%);
///   prior σ of a tracker's alignment (`sigma_alignment`): [1e-10, 0.1] rad (as a star σ);
///   prior σ of a latency (`sigma_latency`): [1e-9, 10] s.
/// The lower σ bounds keep σ² a normal double (a prior that tight says "known": declare the value).
inline constexpr double kMaxScaleFactor = 0.1;
inline constexpr double kMaxMisalignment = 0.1;
inline constexpr double kMaxLatency = 10.0;
inline constexpr double kMinSigmaCalibrationK = 1e-9;
inline constexpr double kMaxSigmaCalibrationK = 0.1;
inline constexpr double kMinSigmaAlignment = 1e-10;
inline constexpr double kMaxSigmaAlignment = 0.1;
inline constexpr double kMinSigmaLatency = 1e-9;
inline constexpr double kMaxSigmaLatency = 10.0;

/// Largest dataset.json accepted, in bytes, and deepest nesting of its arrays and objects.
inline constexpr std::size_t kMaxJsonBytes = 16 * 1024 * 1024;
inline constexpr std::size_t kMaxJsonDepth = 64;
/// Most values of dataset.json held in memory while it is parsed: the values of the keys the reader
/// knows (a valid file has a few dozen) plus the keys of every open object (for the duplicate-key
/// check). Values under unknown keys are parsed and checked but not held, so they do not count:
/// a file of kMaxJsonBytes costs a few MB to read whatever it holds under unknown keys.
inline constexpr std::size_t kMaxJsonNodes = 100000;

/// The content of dataset.json.
struct DatasetInfo {
  std::string name;                        ///< free-form name of the record
  std::string epoch;                       ///< UTC instant of t = 0, "YYYY-MM-DDThh:mm:ss[.fff]Z"
  std::string reference_frame;             ///< frame I of the catalog vectors and of the attitude
  std::string gyro_file = "gyro.csv";      ///< plain file name inside the dataset directory
  GyroModel gyro;                          ///< mounting q_B_G (default identity) and noise model
  std::vector<StarTracker> trackers;       ///< at least one; ids unique
  /// Plain file name inside the dataset directory; absent when the dataset has no star
  /// observations (then attitudes_file is set: a dataset has at least one of the two).
  std::optional<std::string> stars_file = "stars.csv";
  /// Present when the dataset has tracker attitude solutions (tracker_attitudes.csv).
  std::optional<std::string> attitudes_file;
  std::optional<std::string> truth_file;   ///< present when the dataset has truth.csv
};

/// Parses the text of a dataset.json; `file_name` is used in error messages. Checks everything
/// except that the referenced files exist (read_dataset_info does that). Unknown keys are ignored
/// (the format is extended by adding optional keys); duplicate keys are errors. Rules:
///   "format" = kDatasetFormat (checked first); "name", "epoch" (form above), "reference_frame"
///   (non-empty) strings; "gyro": {"file", "arw", "rrw", optional "q_body_sensor", optional
///   "bias_sigma", optional calibration "scale_factor" ([3 numbers]), "misalignment" (3 rows of 3
///   numbers, zero diagonal), "sigma_scale_factor", "sigma_misalignment"} (ranges above);
///   "star_trackers": non-empty array of {"id" (a valid CSV text field, unique), "q_body_sensor",
///   "sigma", optional "latency", "sigma_alignment", "sigma_latency", optional "attitude_sigma"
///   ([3 numbers], each in the star σ range)} (ranges above); "stars": {"file"} and "attitudes":
///   {"file"}, each optional but at least one of them (otherwise an error at the line of the
///   document's "{"); optional "truth": {"file"}. An absent calibration key leaves the default of
///   GyroModel / StarTracker (zero K and latency, the default prior σ). A prior σ key is one
///   value for its group: it fills every element of the per-element prior (the off-diagonal of
///   sigma_misalignment, whose diagonal stays 0).
///   Quaternions are arrays [x, y, z, w] with |‖q‖ − 1| ≤ kQuaternionNormTolerance. File names are
///   plain names (no directory part), distinct, not "dataset.json". Errors carry the line of the
///   offending value (of the enclosing object for a missing key; of the syntax error for bad JSON).
DatasetInfo parse_dataset_info(std::string_view json_text, const std::string& file_name = "dataset.json");

/// Reads DIR/dataset.json and checks that the files it references exist in DIR.
/// Throws InputError naming DIR/dataset.json (missing file, bad JSON, bad content, missing data file).
DatasetInfo read_dataset_info(const std::filesystem::path& dir);

/// The dataset.json text for `info` (keys in the order of the format description; numbers in
/// shortest round-trip form). The calibration keys are written only when they differ from their
/// defaults (a non-zero scale_factor, misalignment or latency; a prior σ other than the default),
/// so a dataset without calibration is written exactly as before they existed; likewise
/// attitude_sigma only when non-zero, "stars" and "attitudes" only when their file is set. A prior σ is
/// written as its group's one value, so its elements must be equal (the diagonal of
/// sigma_misalignment 0); per-element priors that differ (io::apply_calibration sets them) cannot
/// be written in dataset.json. Throws std::invalid_argument when `info` breaks a rule above.
std::string format_dataset_info(const DatasetInfo& info);

/// Writes DIR/dataset.json atomically. Throws std::invalid_argument for an invalid `info`.
void write_dataset_info(const std::filesystem::path& dir, const DatasetInfo& info);

// ---------------------------------------------------------------------------------------------
// Streaming readers. Each has a constructor that opens a file (error messages name the path as
// given) and one that reads from an istream (which must outlive the reader; `file_name` is used in
// messages). The constructor reads and checks the header. next() returns false at the end; a file
// with a header and no data row is an error ("FILE:2: no data rows"). line() is the line of the
// last row returned (for a StarReader: of the last row of the exposure).
// ---------------------------------------------------------------------------------------------

/// Reads gyro.csv: header `t,wx,wy,wz`, no further columns. t strictly increasing (an equal t is
/// reported as a duplicate time); w* in the gyro frame G [rad/s], finite, |w| ≤ kMaxGyroRate.
class GyroReader {
 public:
  explicit GyroReader(const std::filesystem::path& file);
  GyroReader(std::istream& in, std::string file_name);
  bool next(GyroSample& out);
  std::size_t line() const { return csv_.line(); }

 private:
  void init();
  // The checks of the current row (split into fields), each with its message.
  void take_row(GyroSample& out);
  csv::Reader csv_;
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
  std::size_t last_line_ = 0;
};

/// Reads stars.csv: header `t,tracker,bx,by,bz,rx,ry,rz`, then optionally `sigma` and `star_id` in
/// any order. Consecutive rows with the same t and tracker form one StarExposure; t is
/// non-decreasing and one tracker has at most one exposure per t (its rows must be consecutive).
/// `tracker` must be the id of one of `trackers` (StarExposure::tracker is its index there). b and
/// r must have |‖v‖ − 1| ≤ kUnitVectorTolerance (a zero vector is reported as such). `sigma`
/// [rad] in [kMinStarSigma, kMaxStarSigma] overrides the tracker's default; without the column every star gets the default.
/// `star_id` may be empty (unknown identity).
class StarReader {
 public:
  StarReader(const std::filesystem::path& file, std::span<const StarTracker> trackers);
  StarReader(std::istream& in, std::string file_name, std::span<const StarTracker> trackers);
  bool next(StarExposure& out);
  std::size_t line() const { return exposure_line_; }

 private:
  void init(std::span<const StarTracker> trackers);
  // Reads the next row into pending_*; false at the end of the file.
  bool read_row();
  // Takes the row csv_.next_parsed() read into pending_* when it passes every check (a subset of
  // parse_row's); false (nothing changed) otherwise.
  bool take_parsed_row();
  // Parses the current csv row (split into fields) into pending_*, with every check and message.
  void parse_row();

  csv::Reader csv_;
  std::map<std::string, std::size_t, std::less<>> tracker_index_;
  std::vector<std::string> tracker_ids_;
  std::size_t last_tracker_ = 0;  // index of the last tracker read: the likely one of the next row
  std::vector<csv::Reader::FieldKind> kinds_;
  std::vector<double> numbers_;
  std::vector<std::string_view> texts_;
  std::vector<double> tracker_sigma_;
  std::optional<std::size_t> sigma_col_;
  std::optional<std::size_t> star_id_col_;
  std::size_t rows_ = 0;
  bool have_pending_ = false;
  bool at_end_ = false;
  double pending_t_ = 0.0;
  std::size_t pending_tracker_ = 0;
  StarObservation pending_star_;
  std::size_t pending_line_ = 0;
  // Trackers that already had an exposure at the time of the previous exposure.
  std::vector<std::size_t> trackers_at_t_;
  std::vector<std::size_t> tracker_line_at_t_;
  double current_t_ = 0.0;
  bool have_t_ = false;
  std::size_t exposure_line_ = 0;
};

/// Reads tracker_attitudes.csv: header `t,tracker,qx,qy,qz,qw`, optionally followed by all three of
/// `sigma_x,sigma_y,sigma_z` (in any order). One row is one attitude solution q_I_S of one tracker
/// (TrackerAttitude; the noise model is documented there). Rules, each an InputError at the row:
/// t non-decreasing, and one tracker has at most one attitude per t (as stars.csv's exposures);
/// `tracker` the id of one of `trackers` (TrackerAttitude::tracker is its index there);
/// |‖q‖ − 1| ≤ kQuaternionNormTolerance (either sign: q is returned as written, not canonicalized
/// or renormalized); each σ [rad, per sensor axis, z the boresight] in [kMinStarSigma,
/// kMaxStarSigma]. Without the σ columns every row takes its tracker's attitude_sigma, and a
/// tracker that declares none (zero) is an error naming the tracker and the key. cov_S = diag(σ²).
class TrackerAttitudeReader {
 public:
  TrackerAttitudeReader(const std::filesystem::path& file, std::span<const StarTracker> trackers);
  TrackerAttitudeReader(std::istream& in, std::string file_name, std::span<const StarTracker> trackers);
  bool next(TrackerAttitude& out);
  std::size_t line() const { return csv_.line(); }
  /// Whether the file has the σ columns (otherwise every row has its tracker's default).
  bool has_sigma() const { return sigma_col_[0].has_value(); }

 private:
  void init(std::span<const StarTracker> trackers);
  // Takes the row csv_.next_parsed() read when it passes every check (a subset of take_row's);
  // false (nothing changed) otherwise.
  bool take_parsed_row(TrackerAttitude& out);
  // The checks of the current row (split into fields), each with its message.
  void take_row(TrackerAttitude& out);
  csv::Reader csv_;
  std::map<std::string, std::size_t, std::less<>> tracker_index_;
  std::vector<StarTracker> trackers_;
  std::size_t last_tracker_ = 0;
  std::vector<csv::Reader::FieldKind> kinds_;
  std::vector<double> numbers_;
  std::vector<std::string_view> texts_;
  std::optional<std::size_t> sigma_col_[3];  // all set or none
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
  std::size_t last_line_ = 0;
  // Trackers that already have an attitude at last_t_, with their lines.
  std::vector<std::size_t> trackers_at_t_;
  std::vector<std::size_t> tracker_line_at_t_;
};

/// Reads truth.csv: header `t,qx,qy,qz,qw`, optionally followed by all three of `bx,by,bz` (in
/// any order). t strictly increasing; q = q_I_B with |‖q‖ − 1| ≤ kQuaternionNormTolerance;
/// b = gyro bias [rad/s] (AttitudeSample::bias is set exactly when the columns exist).
class TruthReader {
 public:
  explicit TruthReader(const std::filesystem::path& file);
  TruthReader(std::istream& in, std::string file_name);
  bool next(AttitudeSample& out);
  std::size_t line() const { return csv_.line(); }
  bool has_bias() const { return bias_col_[0].has_value(); }

 private:
  void init();
  csv::Reader csv_;
  std::optional<std::size_t> bias_col_[3];
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
  std::size_t last_line_ = 0;
};

// ---------------------------------------------------------------------------------------------
// Streaming writers. write() appends one record; commit() publishes the file (see AtomicFile).
// stage(set) instead makes the same checks as commit() and hands the unpublished file to an
// OutputSet, which publishes it together with other files (the writer is then done).
// A writer destroyed without commit() leaves nothing behind. Invalid data → std::invalid_argument.
// ---------------------------------------------------------------------------------------------

/// Writes gyro.csv. Requires finite values with |w| ≤ kMaxGyroRate, t strictly increasing, and at least one sample before
/// commit().
class GyroWriter {
 public:
  explicit GyroWriter(const std::filesystem::path& file);
  void write(const GyroSample& sample);
  void commit();
  void stage(OutputSet& outputs);

 private:
  AtomicFile file_;
  std::string buf_;
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
};

/// Which optional columns a StarWriter emits.
struct StarColumns {
  bool sigma = false;    ///< write each star's sigma; without it every sigma must equal its tracker's
  bool star_id = false;  ///< write star_id; without it every star_id must be empty
};

/// Writes stars.csv. Requires: tracker index valid, t non-decreasing, at most one exposure per
/// tracker and t, at least one star per exposure, finite values, b and r unit within
/// kUnitVectorTolerance, sigma in [kMinStarSigma, kMaxStarSigma], star_id a valid text field (may be empty), at least one
/// exposure before commit().
class StarWriter {
 public:
  StarWriter(const std::filesystem::path& file, std::span<const StarTracker> trackers, StarColumns columns);
  void write(const StarExposure& exposure);
  void commit();
  void stage(OutputSet& outputs);

 private:
  AtomicFile file_;
  std::vector<StarTracker> trackers_;
  StarColumns columns_;
  std::string buf_;
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
  std::vector<std::size_t> trackers_at_t_;
};

/// Which optional columns a TrackerAttitudeWriter emits.
struct TrackerAttitudeColumns {
  /// write sigma_x,sigma_y,sigma_z; without them every row's cov_S must be its tracker's default
  /// diag(attitude_sigma²) (exactly, as the reader computes it), and that tracker must declare one
  bool sigma = false;
};

/// Writes tracker_attitudes.csv (header `t,tracker,qx,qy,qz,qw`, then `sigma_x,sigma_y,sigma_z`
/// when `columns.sigma`). Requires what the reader checks: tracker index valid, t finite and
/// non-decreasing, at most one attitude per tracker and t, a finite q with
/// |‖q‖ − 1| ≤ kQuaternionNormTolerance (written as given, either sign), a diagonal cov_S (the file
/// holds one σ per axis; off-diagonal elements exactly 0) whose σ = √diag are in [kMinStarSigma,
/// kMaxStarSigma], and at least one row before commit(). The file holds σ = √cov_S(i,i): a cov_S
/// the reader produced (diag(σ²)) is written back bit for bit; another diagonal reads back as
/// (√c)², within an ulp of c.
class TrackerAttitudeWriter {
 public:
  TrackerAttitudeWriter(const std::filesystem::path& file, std::span<const StarTracker> trackers,
                        TrackerAttitudeColumns columns = {});
  void write(const TrackerAttitude& attitude);
  void commit();
  void stage(OutputSet& outputs);

 private:
  AtomicFile file_;
  std::vector<StarTracker> trackers_;
  TrackerAttitudeColumns columns_;
  std::string buf_;
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
  std::vector<std::size_t> trackers_at_t_;
};

/// Writes truth.csv, with the bias columns when `with_bias` (then every sample must have a bias;
/// otherwise none may). Requires t strictly increasing, finite values, unit quaternions within
/// kQuaternionNormTolerance, at least one sample before commit(). Quaternions are written as given.
class TruthWriter {
 public:
  TruthWriter(const std::filesystem::path& file, bool with_bias);
  void write(const AttitudeSample& sample);
  void commit();
  void stage(OutputSet& outputs);

 private:
  AtomicFile file_;
  bool with_bias_;
  std::string buf_;
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
};

// ---------------------------------------------------------------------------------------------
// Whole datasets in memory (tests, small tools). Built on the streaming readers and writers.
// ---------------------------------------------------------------------------------------------

struct Dataset {
  DatasetInfo info;
  std::vector<GyroSample> gyro;
  std::vector<StarExposure> exposures;      ///< empty when info.stars_file is not set
  std::vector<TrackerAttitude> attitudes;  ///< empty when info.attitudes_file is not set
  std::vector<AttitudeSample> truth;       ///< empty when info.truth_file is not set
};

/// What load_dataset reads besides dataset.json, the gyro and the stars.
enum class TruthLoading { load, skip };

/// Reads dataset.json and every file it references (stars and tracker attitudes when named); with TruthLoading::skip the truth file is not
/// read (an estimator does not need it, and it is usually the largest file), and `truth` stays
/// empty.
Dataset load_dataset(const std::filesystem::path& dir, TruthLoading truth = TruthLoading::load);

/// Writes a complete dataset into `dir` (created if missing): every data file and dataset.json,
/// published together through an OutputSet (stage_dataset, then commit_all): all files are written
/// to temporaries first and published only when all of them are complete, dataset.json last (the
/// old dataset.json is removed before the first rename, so a crash midway leaves a dataset that is
/// visibly incomplete, never one that mixes two runs); invalid data leaves the directory as it was. `truth` must be given exactly
/// when info.truth_file is set; `exposures` must be non-empty exactly when info.stars_file is set,
/// `attitudes` exactly when info.attitudes_file is set. The stars file gets a sigma column when
/// some star's sigma differs from its tracker's default, and a star_id column when some star has
/// an id; the attitudes file gets its σ columns when some row's cov_S is not its tracker's default
/// diag(attitude_sigma²) (or the tracker declares none). The overload without `attitudes` writes
/// none (info.attitudes_file must then be unset).
void write_dataset(const std::filesystem::path& dir, const DatasetInfo& info, std::span<const GyroSample> gyro,
                   std::span<const StarExposure> exposures, std::span<const TrackerAttitude> attitudes,
                   std::optional<std::span<const AttitudeSample>> truth = std::nullopt);
void write_dataset(const std::filesystem::path& dir, const DatasetInfo& info, std::span<const GyroSample> gyro,
                   std::span<const StarExposure> exposures,
                   std::optional<std::span<const AttitudeSample>> truth = std::nullopt);
void write_dataset(const std::filesystem::path& dir, const Dataset& dataset);

/// write_dataset without the commit: checks the data and stages the data files, then dataset.json,
/// at the end of `outputs` (the caller may stage files of its own before, and must publish with
/// outputs.commit_all(), which renames dataset.json last). Creates `dir` if missing.
void stage_dataset(OutputSet& outputs, const std::filesystem::path& dir, const DatasetInfo& info,
                   std::span<const GyroSample> gyro, std::span<const StarExposure> exposures,
                   std::span<const TrackerAttitude> attitudes,
                   std::optional<std::span<const AttitudeSample>> truth = std::nullopt);
void stage_dataset(OutputSet& outputs, const std::filesystem::path& dir, const DatasetInfo& info,
                   std::span<const GyroSample> gyro, std::span<const StarExposure> exposures,
                   std::optional<std::span<const AttitudeSample>> truth = std::nullopt);

// ---------------------------------------------------------------------------------------------
// Estimate output: one row per estimated epoch.
// Header `t,qx,qy,qz,qw,bias_x,bias_y,bias_z,sigma_att_x,sigma_att_y,sigma_att_z,sigma_bias_x,
// sigma_bias_y,sigma_bias_z`, optionally followed by `cov_att_xy,cov_att_xz,cov_att_yz`, then
// (reading only) any further uniquely named numeric columns.
// ---------------------------------------------------------------------------------------------

/// The 14 columns every estimate file starts with.
extern const std::vector<std::string> kEstimateColumns;
/// The optional columns of the off-diagonal attitude covariance [rad²], in the order written.
extern const std::vector<std::string> kAttitudeCovarianceColumns;

/// One row of an estimate file. Frames: bias_B and sigma_bias_B are body-frame components (the
/// frame in which the estimators estimate the gyro bias); sigma_att and cov_att_offdiag describe
/// the attitude error δθ of q_true = q_est ⊗ Exp(δθ), which is a body-frame vector by definition
/// (docs/conventions.md), so they carry no suffix.
struct EstimateRow {
  double t = 0.0;                                           ///< [s] since the dataset epoch
  Quaternion q_I_B = Quaternion::identity();                ///< estimated attitude; file has qw ≥ 0
  Eigen::Vector3d bias_B = Eigen::Vector3d::Zero();         ///< estimated gyro bias [rad/s]
  Eigen::Vector3d sigma_att = Eigen::Vector3d::Zero();      ///< 1σ of δθ per axis [rad]
  Eigen::Vector3d sigma_bias_B = Eigen::Vector3d::Zero();   ///< 1σ of the bias per axis [rad/s]
  /// Off-diagonal elements (xy, xz, yz) of the 3×3 covariance of δθ [rad²], whose diagonal is
  /// sigma_att²: the columns cov_att_xy, cov_att_xz, cov_att_yz. Absent when the file has no
  /// such columns (the covariance is then known only as diagonal).
  std::optional<Eigen::Vector3d> cov_att_offdiag;
};

/// Which optional columns an EstimateWriter emits.
struct EstimateColumns {
  bool cov_att_offdiag = false;  ///< kAttitudeCovarianceColumns; then every row must carry them
};

/// Writes an estimate file: kEstimateColumns, then kAttitudeCovarianceColumns when
/// `columns.cov_att_offdiag`. Requires t strictly increasing, finite values,
/// |‖q‖ − 1| ≤ kQuaternionNormTolerance, sigmas ≥ 0, and cov_att_offdiag present in a row exactly
/// when the file has its columns. The quaternion is written with qw ≥ 0 (negated when w < 0 or w
/// is −0.0: the same rotation). A file with no rows is valid.
class EstimateWriter {
 public:
  explicit EstimateWriter(const std::filesystem::path& file, EstimateColumns columns = {});
  /// Writes into a file the caller opened (e.g. AtomicFile::standard_output()).
  explicit EstimateWriter(AtomicFile file, EstimateColumns columns = {});
  void write(const EstimateRow& row);
  void commit();
  void stage(OutputSet& outputs);

 private:
  AtomicFile file_;
  EstimateColumns columns_;
  std::string buf_;
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
};

/// Reads an estimate file with the same checks as EstimateWriter (and qw ≥ 0; −0.0 accepted).
/// Every column after the 14 standard ones is read as a number. EstimateRow::cov_att_offdiag is
/// set when all three kAttitudeCovarianceColumns are present (in any order, anywhere after the
/// standard columns); other further columns are checked but not returned. A header without rows
/// is valid.
class EstimateReader {
 public:
  explicit EstimateReader(const std::filesystem::path& file);
  EstimateReader(std::istream& in, std::string file_name);
  /// Names of the columns after the 14 standard ones, in file order.
  const std::vector<std::string>& extra_columns() const { return extra_columns_; }
  /// Whether the rows carry cov_att_offdiag (the file has all three covariance columns).
  bool has_cov_att_offdiag() const { return cov_col_[0].has_value(); }
  bool next(EstimateRow& out);
  std::size_t line() const { return csv_.line(); }

 private:
  void init();
  csv::Reader csv_;
  std::vector<std::string> extra_columns_;
  std::optional<std::size_t> cov_col_[3];  // all set or none
  std::size_t rows_ = 0;
  double last_t_ = 0.0;
  std::size_t last_line_ = 0;
};

}  // namespace hamilton::io
