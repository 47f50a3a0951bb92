// hamilton — import of exported telemetry CSV into a hamilton-dataset/1 directory
// (`hamilton import`; the user's guide with worked examples is docs/import.md).
//
// A mapping file (JSON, format kImportMappingFormat) says where the gyro rates and the star
// trackers' attitude quaternions are in the export (file, column names), in which units and
// quaternion order and direction, how times are written, and the dataset-level facts the export
// does not hold (name, epoch, reference frame, noise model, mountings). import_telemetry reads the
// exports, converts them to the dataset's conventions (SI, scalar-last, q_I_S, seconds since the
// epoch), cleans them, and returns the dataset in memory with a report of every cleaning step;
// write_imported writes it atomically. Nothing is written by import_telemetry, so input that is
// rejected leaves no output.
//
// Conversions:
//   * rates: deg/s, deg/h or rad/s → rad/s (× π/180, × π/648000, × 1); the gyro frame is kept
//     (the mounting q_B_G goes into dataset.json).
//   * quaternions: the four columns are read in the declared order (scalar_first: w, x, y, z;
//     scalar_last: x, y, z, w); a q_S_I is conjugated to q_I_S; the result is normalized (the
//     norm must be within quaternion_norm_tolerance of 1, else the row is invalid).
//   * per-row attitude σ (optional columns): rad, deg or arcsec → rad; cov_S = diag(σ²).
//   * times → sky instants → SI seconds since the dataset epoch, leap seconds counted (TAI − UTC
//     from ERFA's table), rounded to the nanosecond: iso8601_utc ("YYYY-MM-DDThh:mm:ss[.f]Z", second 60 only inside a real
//     leap second, which is then converted exactly); gps_week_seconds (GPS = TAI − 19 s: the GPS
//     epoch 1980-01-06T00:00:00Z plus week·604800 + seconds SI seconds; no rollover: full
//     weeks); seconds_since_epoch (SI seconds after a given UTC epoch); unix_seconds (POSIX time,
//     days of exactly 86400 s: a leap second cannot be written in it, and a POSIX value inside
//     one is read as the first second of the next day).
//
// Cleaning, per source (the gyro, each tracker), in this order; every step is counted and every
// affected row listed with its line in the ImportReport:
//   1. invalid values (not a number, NaN, inf, empty, a time that is not a valid instant, a rate
//      beyond kMaxGyroRate, a quaternion norm off by more than the tolerance, σ ≤ 0): an
//      InputError "FILE:LINE: column 'C': …", or with ImportOptions::drop_invalid the row is
//      dropped and listed;
//   2. exact duplicates (same time and the same value in every imported column; columns the
//      mapping does not name are not compared): dropped and listed with the line they repeat; a
//      row with the time of an earlier row and a different value is an InputError naming both
//      lines;
//   3. order: a row earlier than the row before it is an InputError naming both lines, or with
//      ImportOptions::sort listed and the source sorted by time (stable);
//   4. gaps: a time step longer than max_gap_periods sample periods is listed (not an error).
//      The period is the mapping's "period", or the median step of the source.
// Errors of the CSV itself (a line with the wrong number of fields, a blank line, a missing
// column) are InputError whatever the options.
#pragma once

#include <hamilton/estimation/measurements.hpp>
#include <hamilton/io/dataset.hpp>

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::io {

/// The value of the mapping file's "format" key.
inline constexpr std::string_view kImportMappingFormat = "hamilton-import/1";
/// Default of ImportOptions::max_gap_periods.
inline constexpr double kDefaultMaxGapPeriods = 3.0;
/// Default largest |‖q‖ − 1| of an exported quaternion (4 printed decimals still pass).
inline constexpr double kDefaultImportNormTolerance = 1e-3;

/// How the export writes times (mapping "time.format").
enum class TimeFormat { iso8601_utc, gps_week_seconds, seconds_since_epoch, unix_seconds };
/// Units of the gyro columns (mapping "gyro.unit": "rad/s", "deg/s", "deg/h").
enum class RateUnit { rad_per_s, deg_per_s, deg_per_h };
/// Units of the optional σ columns of a tracker (mapping "sigma_unit": "rad", "deg", "arcsec").
enum class AngleUnit { rad, deg, arcsec };
/// Order of the four quaternion columns (mapping "order": "scalar_first" = w,x,y,z;
/// "scalar_last" = x,y,z,w).
enum class QuaternionOrder { scalar_first, scalar_last };
/// What the exported quaternion maps (mapping "rotation"): "q_I_S" maps sensor components to
/// inertial ones (hamilton's convention for the tracker attitude); "q_S_I" the inverse.
enum class QuaternionDirection { q_I_S, q_S_I };

/// Where and how times are written; the same for every file of the export.
struct TimeMapping {
  TimeFormat format = TimeFormat::iso8601_utc;
  std::string column;          ///< the time column (all formats but gps_week_seconds)
  std::string week_column;     ///< gps_week_seconds: the GPS week (a whole number ≥ 0, no rollover)
  std::string seconds_column;  ///< gps_week_seconds: seconds of the week, in [0, 604800)
  std::string epoch;           ///< seconds_since_epoch: the UTC instant of 0 (ISO-8601 UTC)
};

/// The gyro columns of the export.
struct GyroSource {
  std::filesystem::path file;             ///< resolved against the mapping file's directory
  std::array<std::string, 3> columns;     ///< rate about the gyro's x, y, z
  RateUnit unit = RateUnit::rad_per_s;
  std::optional<double> period;           ///< nominal sample period [s]; default the median step
};

/// The attitude columns of one star tracker.
struct TrackerSource {
  std::filesystem::path file;                          ///< resolved like GyroSource::file
  std::array<std::string, 4> columns;                  ///< in the order `order`
  QuaternionOrder order = QuaternionOrder::scalar_last;
  QuaternionDirection direction = QuaternionDirection::q_I_S;
  std::optional<std::array<std::string, 3>> sigma_columns;  ///< per-row 1σ about x, y, z
  AngleUnit sigma_unit = AngleUnit::rad;
  std::optional<double> period;                        ///< as GyroSource::period
};

/// A parsed mapping file. `trackers[i]` (id, mounting, default σ) goes into dataset.json and
/// `tracker_sources[i]` says where its attitudes are.
struct ImportMapping {
  std::string name;                       ///< dataset name
  std::optional<std::string> epoch;       ///< dataset epoch (UTC ISO); nullopt: "first_sample"
  std::string reference_frame;            ///< the frame I of the quaternions
  TimeMapping time;
  GyroSource gyro_source;
  GyroModel gyro;                         ///< mounting q_B_G, arw, rrw, bias_sigma
  std::vector<TrackerSource> tracker_sources;
  std::vector<StarTracker> trackers;      ///< id, q_B_S, sigma, attitude_sigma (all > 0)
  double quaternion_norm_tolerance = kDefaultImportNormTolerance;
};

/// Parses the text of a mapping file (docs/import.md, "The mapping file"); `file_name` names it
/// in errors, and file names in it are resolved against `base_dir`. Strict JSON (as dataset.json:
/// no comments, no duplicate keys) and unknown keys are errors, so that a misspelt key is not
/// ignored. Throws InputError "FILE:LINE: key: what is wrong".
ImportMapping parse_mapping(std::string_view json_text, const std::string& file_name,
                            const std::filesystem::path& base_dir);
/// Reads a mapping file; its files are relative to its directory.
ImportMapping read_mapping(const std::filesystem::path& file);

/// The cleaning choices of `hamilton import`.
struct ImportOptions {
  bool sort = false;          ///< sort out-of-order rows (listed) instead of failing
  bool drop_invalid = false;  ///< drop rows with invalid values (listed) instead of failing
  double max_gap_periods = kDefaultMaxGapPeriods;  ///< list steps longer than this × period (> 1)
};

/// A row dropped because it repeats an earlier one exactly.
struct DuplicateRow {
  std::size_t line = 0;
  std::size_t original_line = 0;
};
/// A row dropped for an invalid value (only with drop_invalid).
struct InvalidRow {
  std::size_t line = 0;
  std::string column;  ///< the first bad column
  std::string reason;
};
/// A row that came earlier in time than the row before it (only with sort).
struct ReorderedRow {
  std::size_t line = 0;
  std::size_t after_line = 0;  ///< the row before it in the file, whose time is later
};
/// A step between two consecutive kept rows (in time) longer than max_gap_periods periods.
struct Gap {
  std::size_t line_before = 0;
  std::size_t line_after = 0;
  double t_before = 0.0;  ///< [s] since the dataset epoch
  double t_after = 0.0;
  double periods = 0.0;   ///< (t_after − t_before) / period
};

/// What was done to one source.
struct SourceReport {
  std::string source;          ///< "gyro" or "tracker ID"
  std::string file;            ///< the file as resolved
  std::size_t rows_read = 0;   ///< data rows in the file
  std::size_t rows_kept = 0;   ///< rows in the dataset
  std::vector<InvalidRow> invalid;
  std::vector<DuplicateRow> duplicates;
  std::vector<ReorderedRow> reordered;
  bool sorted = false;         ///< the rows were sorted (some were reordered)
  double period = 0.0;         ///< [s] used for the gap test
  bool period_from_data = false;  ///< the median step (no "period" in the mapping)
  std::vector<Gap> gaps;
  double t_first = 0.0;        ///< [s] since the dataset epoch
  double t_last = 0.0;
  double max_norm_error = 0.0; ///< trackers: largest |‖q‖ − 1| before normalization
};

struct ImportReport {
  std::string epoch;           ///< the dataset epoch written
  bool epoch_from_data = false;  ///< derived from the first sample ("first_sample")
  double max_gap_periods = kDefaultMaxGapPeriods;  ///< the gap limit used
  std::vector<SourceReport> sources;  ///< the gyro, then the trackers in mapping order
};

/// A converted and cleaned export: everything write_imported writes, and the report.
struct ImportedDataset {
  DatasetInfo info;
  std::vector<GyroSample> gyro;
  std::vector<TrackerAttitude> attitudes;  ///< ordered by t, then tracker
  ImportReport report;
};

/// Reads, converts and cleans the export named by `mapping`. Writes nothing. Throws InputError
/// "FILE:LINE: …" for rejected input (see the file comment), std::invalid_argument for invalid
/// options (max_gap_periods not > 1).
ImportedDataset import_telemetry(const ImportMapping& mapping, const ImportOptions& options = {});

/// Writes `data` into `dir` (created if missing) as a hamilton-dataset/1: dataset.json, gyro.csv
/// and tracker_attitudes.csv, staged in one OutputSet (stage_dataset) and published together by
/// commit_all, dataset.json last: the directory holds either the previous files or all the new
/// ones. Throws std::invalid_argument for data the dataset writers refuse, std::system_error for
/// file system errors (nothing is published then).
void write_imported(const std::filesystem::path& dir, const ImportedDataset& data);

/// The report as text, one line per step and one indented line per listed row.
std::string format_import_report(const ImportReport& report);

/// The UTC instant ("YYYY-MM-DDThh:mm:ss.fffffffffZ", `fraction_digits` decimals) of GPS week
/// `week` (full weeks since 1980-01-06, no rollover) and `seconds` of the week, with TAI − UTC
/// from ERFA (GPS = TAI − 19 s). Throws std::invalid_argument for week < 0 or seconds outside
/// [0, 604800).
std::string gps_week_seconds_to_utc_iso(std::int64_t week, double seconds, int fraction_digits = 9);
/// The UTC instant of a POSIX time [s since 1970-01-01T00:00:00Z, 86400 s per day].
std::string unix_seconds_to_utc_iso(double seconds, int fraction_digits = 9);

}  // namespace hamilton::io
