// hamilton — the estimation pipeline behind `hamilton estimate`, `hamilton demo` and the accuracy
// benchmark: a loaded dataset in, one estimate row per output time out, with the measurement log.
//
// Internal to the program (library target hamilton::app in app/, not installed): library users call the
// estimators directly (mekf.hpp, smoother.hpp, batch/solver.hpp); this file only fixes the choices
// the command line makes for them, so that the CLI, the demo and the benchmarks run the same code.
//
// Conventions (docs/conventions.md): q_I_B maps body to inertial, error state q = q̂ ⊗ Exp(δθ)
// (body frame, full angle), bias in the body frame [rad/s]. Rows carry the 1σ of δθ and of the
// bias, and the attitude off-diagonal covariances (EstimateRow::cov_att_offdiag, written as the
// columns cov_att_xy, cov_att_xz, cov_att_yz [rad²]), which `hamilton evaluate` uses for the full NEES.
#pragma once

#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/calibration_file.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/estimation/calibration_state.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/fault_monitor.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <cstddef>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::app {

enum class Method { mekf, smoother, batch };
enum class OutputTimes {
  exposures,  ///< one row per measurement epoch (distinct exposure time), after its update
  gyro,       ///< one row per gyro sample time (after any update at that time)
};

/// "mekf" | "smoother" | "batch" and back; parse_method throws std::invalid_argument otherwise.
Method parse_method(std::string_view name);
const char* to_string(Method method);

/// The batch solver's options as the program uses them: the library's defaults
/// (batch::BatchOptions) except for three settings, each for a reason of the program's users:
///   * loss = huber (library: none): recorded telemetry has outliers (false stars, misidentified
///     stars) that no dataset declares, and a robust loss keeps one of them from pulling an epoch;
///     a library caller who knows the data is clean may prefer plain least squares;
///   * edit_sigma = 4 (library: 0, off): the same reason; an edited star is logged, never silently
///     dropped, and σ-editing at 4×RMS leaves a consistent model's stars alone (docs/batch.md);
///   * window_seconds = 14400 (library: 0, one window): the program solves window by window in the
///     memory of one window's problem (about 1.2 KB per star in it), so a 4 h window of dense data
///     (two trackers at 1 Hz with 10 stars each: 288,000 stars) stays under 400 MB for any record
///     length, and solves faster per hour than one long window (docs/batch.md, "Memory"); a record
///     that fits in one window is still solved in one.
batch::BatchOptions program_batch_options();

/// One `--tracker-aem ID=FILE`: an AEM file used as the attitude measurements of tracker `tracker_id`.
struct TrackerAemInput {
  std::string tracker_id;
  std::filesystem::path file;
};

/// "ID=FILE" → TrackerAemInput; throws std::invalid_argument when either side is empty.
TrackerAemInput parse_tracker_aem(std::string_view text);

/// The attitude measurements of an AEM file for tracker `tracker` of `info` (see
/// EstimateOptions::tracker_aem), in time order. Throws InputError (FILE:LINE) for a bad file, a
/// frame that is not the dataset's reference frame, or overlapping segments, and
/// std::invalid_argument for an undeclared tracker or one without attitude_sigma.
std::vector<TrackerAttitude> read_tracker_aem(const io::DatasetInfo& info, const TrackerAemInput& input);

struct EstimateOptions {
  Method method = Method::mekf;
  OutputTimes at = OutputTimes::exposures;
  /// MEKF and smoother: the filter's parameters. The gyro model and the trackers are taken from
  /// the dataset by run_estimator (whatever these hold); everything else (gating, gates,
  /// re-initialization) is used as given. Library defaults.
  MekfParameters mekf;
  /// Batch: the solver's options (program_batch_options(): the library's, with the program's
  /// three differences). The window applies only to data longer than one window.
  batch::BatchOptions batch = program_batch_options();
  /// Collect every star measurement's residual and verdict (for --residuals and the plots).
  bool collect_residuals = false;
  /// Sensor-fault screening (docs/faults.md) before every method: a FaultMonitor built from the
  /// dataset's gyro model and trackers (and mekf.default_bias_sigma) with these settings; the
  /// estimator sees only what it lets through. Off: the data go to the estimator unscreened.
  bool fault_detection = true;
  /// The monitor's settings other than the sensors (which run_estimator takes from the dataset).
  FaultMonitorParameters faults;
  /// In-flight calibration (`--calibrate`; docs/calibration.md): the groups every method
  /// estimates with the attitude. reference_tracker is ignored here: the reference is the tracker
  /// named by `reference_tracker_id` (empty: the dataset's first tracker). The batch then solves the
  /// record as one window (the parameters are shared by all the data). Default: none.
  CalibrationGroups calibration;
  std::string reference_tracker_id;
  /// estimate_files only: an earlier calibration result applied to the dataset before anything
  /// else (`--calibration-in`; io::apply_calibration), and where to write this run's result
  /// (`--calibration-out`, published with the estimate). Empty: none.
  std::filesystem::path calibration_in;
  std::filesystem::path calibration_out;
  /// estimate_files only (`--tracker-aem ID=FILE`): CCSDS AEM files read as the attitude
  /// measurements of a declared tracker (TrackerAttitude), beside the dataset's own. The AEM's
  /// attitude is taken as q_I_S of that tracker: its inertial frame must be the dataset's
  /// reference_frame, the other frame is the tracker's S. σ per sensor axis is the tracker's
  /// attitude_sigma (dataset.json), which must be declared; a declared latency applies as to the
  /// tracker's other rows. Segments must not overlap in time.
  std::vector<TrackerAemInput> tracker_aem;
};

/// Whether a fit that failed without calibration suggests calibration errors, for the hint of
/// run_estimator (exposed for the tests). The hint is appended to the fit's distrust reasons when
/// no calibration group was estimated.
inline constexpr std::string_view kCalibrationHint =
    "likely cause: sensor calibration errors that dataset.json does not declare (gyro scale factor or "
    "misalignment, star-tracker alignment or latency); estimate them with --calibrate gyro,alignment,latency "
    "(docs/calibration.md)";

/// "gyro,alignment,latency" (any non-empty subset, any order, no repeats) → the groups; throws
/// std::invalid_argument naming the bad part otherwise.
CalibrationGroups parse_calibration_groups(std::string_view list);

/// The index of the reference tracker: the tracker with id `id`, or 0 for an empty id. Throws
/// std::invalid_argument (listing the ids) when no tracker has that id.
std::size_t reference_tracker_index(const io::DatasetInfo& info, const std::string& id);

/// The result file's content (io::CalibrationReport, docs/cli-json.md) for an estimate of `info`'s
/// sensors: totals from the declared values and the corrections (I + K = (I + K_declared)(I + δK),
/// latency = declared + dL, q_body_sensor = declared ⊗ Exp(δ_S)), their σ from the joint
/// covariance mapped to the totals, `determined` from σ_post ≤ kDeterminedSigmaRatio σ_prior (both
/// mapped the same way), and the correlations with |ρ| ≥ kReportedCorrelation, largest first, at
/// most kMaxReportedCorrelations.
io::CalibrationReport calibration_report(const io::DatasetInfo& info, const CalibrationEstimate& estimate,
                                         const std::string& dataset, Method method);
inline constexpr double kReportedCorrelation = 0.5;
inline constexpr std::size_t kMaxReportedCorrelations = 20;

/// "none" | "huber" | "cauchy" and back; parse_loss throws std::invalid_argument otherwise.
batch::Loss parse_loss(std::string_view name);
const char* to_string(batch::Loss loss);
/// "exposures" | "gyro" and back; parse_output_times throws std::invalid_argument otherwise.
OutputTimes parse_output_times(std::string_view name);
const char* to_string(OutputTimes at);

/// One measurement (a star, or a tracker attitude when `attitude`): the residual the estimator saw
/// and what it did with it. MEKF and smoother: the innovation at the filter's prediction (the
/// smoother does not revisit gating); batch: the residual at the solution. A tracker attitude's
/// residual is the rotation vector Log(q̂_I_S⁻¹ ⊗ q_I_S) in S [rad] (x, y in `residual`, z, the
/// boresight, in `residual_z`), with sigma 0 (its covariance is per axis) and nis over 3 dof.
struct StarVerdict {
  double t = 0.0;                                    ///< [s]
  std::size_t tracker = 0;                           ///< index into DatasetInfo::trackers
  std::size_t index = 0;                             ///< star index within its exposure
  std::string star_id;
  Eigen::Vector2d residual = Eigen::Vector2d::Zero(); ///< tangent-plane residual [rad]
  double sigma = 0.0;                                ///< 1σ per axis [rad]
  double nis = 0.0;                                  ///< residualᵀ S⁻¹ residual (MEKF) or |r/σ|² (batch)
  bool rejected = false;
  std::string verdict;                               ///< "accepted", "star gate", "edited", …
  bool attitude = false;                             ///< a tracker attitude (index 0, no star_id)
  double residual_z = 0.0;                           ///< attitude only: the boresight component [rad]
};

/// The fit test: whether the estimator's measurements agree with its model (docs/estimators.md,
/// "When an estimate is not trustworthy"). Statistic: T = Σ NIS over the accepted stars (MEKF and
/// smoother: the filter's innovation NIS, each χ²(2) under the model, independent; batch:
/// Σ |r/σ|² at the solution, whose expectation is below 2n because the fit absorbs part of the
/// noise, so the test is conservative there), dof = 2n, normalized RMS √(T/dof) ≈ 1 for a
/// consistent model. The fit is rejected when T exceeds
///   max(χ²_dof quantile at 1 − kFitFalseAlarm, kFitRmsLimit² · dof),
/// i.e. when the model's σ are understated by more than kFitRmsLimit (the χ² quantile alone would
/// reject, at dof ~ 10⁵, a σ only 3 % too small, which leaves the estimate usable). Also rejected:
/// more than kMaxRejectedFraction of the tested stars rejected (gates, σ-editing), or no star at
/// all accepted.
struct FitCheck {
  std::size_t stars = 0;            ///< accepted stars in T (2 dof each)
  std::size_t attitudes = 0;        ///< accepted tracker attitudes in T (3 dof each; NIS χ²(3))
  double chi2 = 0.0;                ///< T
  double normalized_rms = 0.0;      ///< √(T / dof), dof = 2·stars + 3·attitudes; 0 without any
  double limit_rms = 0.0;           ///< the rejection threshold of normalized_rms
  std::size_t tested = 0;           ///< stars that were tested: accepted + rejected by a gate or edit
  std::size_t rejected = 0;         ///< of those, rejected
};
/// Probability that the fit test rejects a consistent model with few stars.
inline constexpr double kFitFalseAlarm = 1e-6;
/// The normalized residual RMS above which a fit is rejected, whatever the number of stars.
inline constexpr double kFitRmsLimit = 1.5;
/// Largest fraction of the tested stars that may be rejected (gates of a consistent model reject
/// 1e-4 of them; trackers' false and misidentified stars are at most a few percent).
inline constexpr double kMaxRejectedFraction = 0.25;

/// Completes `fit` (normalized_rms, limit_rms) and returns the reasons it fails (empty: passes).
std::vector<std::string> assess_fit(FitCheck& fit);

struct EstimateResult {
  /// With cov_att_offdiag, time order. Empty when the rows went to an EstimateSink instead
  /// (run_estimator_streaming, estimate_files); row_count counts them either way.
  std::vector<io::EstimateRow> rows;
  std::size_t row_count = 0;             ///< rows produced (written to the sink, or in `rows`)
  std::vector<StarVerdict> residuals;   ///< when collect_residuals (and no sink took them)
  std::size_t stars_used = 0;            ///< star measurements accepted (or used to initialize)
  std::size_t stars_rejected = 0;        ///< rejected by gating, editing, or as unusable
  std::size_t attitudes_used = 0;        ///< tracker attitudes accepted (or used to initialize)
  std::size_t attitudes_rejected = 0;    ///< tracker attitudes rejected (gate, editing, unusable, outside)
  std::size_t reinitializations = 0;     ///< MEKF/smoother: attitude re-initializations
  std::string solver_summary;            ///< one line about the solve (iterations, cost, …)
  FitCheck fit;                          ///< the fit test's statistic (see FitCheck)
  /// Why the estimate is not trustworthy (the fit test, a solve that did not converge, a detected
  /// fault); empty when it is. `hamilton estimate` exits 3 when this is not empty.
  std::vector<std::string> distrust;
  /// Sensor faults the monitor found (time order of first detection). The stars of excluded
  /// exposures are counted in stars_rejected and logged in `residuals` with verdict "fault: KIND".
  std::vector<FaultEvent> faults;
  /// Stars of exposures the monitor excluded as faulty (also counted in stars_rejected). When they
  /// are more than kMaxRejectedFraction of all stars, the estimate is distrusted: a sensor that the
  /// others disagree with for most of the record is more likely miscalibrated than faulty.
  std::size_t stars_excluded_as_faulty = 0;
  /// True when a fault made part of the record untrustworthy (any FaultEvent::untrustworthy):
  /// the estimate was written but must not be relied on (exit status 3 of `hamilton estimate`).
  bool untrustworthy_because_of_faults() const { return any_untrustworthy(faults); }
  double estimate_seconds = 0.0;         ///< wall time of the estimator alone
  /// With EstimateOptions::calibration: what the estimator found (corrections about the dataset's
  /// declared values, with their joint covariance). Empty otherwise.
  std::optional<CalibrationEstimate> calibration;
};

/// Progress of a long step: stage name and fraction done in [0, 1]. Called often; the callee
/// throttles.
using ProgressFn = std::function<void(std::string_view stage, double fraction)>;

/// Runs one estimator over a loaded dataset. Throws std::invalid_argument (with a message naming
/// the problem) when the data cannot give an estimate, e.g. no exposure could initialize the
/// filter. The MEKF and the smoother run the same loop as run_estimator_streaming (the rows are
/// identical); this one collects the rows and residuals in the result.
///
/// Rows of the MEKF (docs/estimators.md, "Output times"): with OutputTimes::exposures one per
/// measurement epoch, after its update; with OutputTimes::gyro one per gyro sample time from the
/// first one at or after the initialization on, the estimate after any update at that time (so
/// the first row is the initialization itself when the first exposure is at a gyro sample time,
/// as with the smoother and the batch).
EstimateResult run_estimator(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress = {});

/// Where a streaming run sends its output, each in time order as it is produced.
struct EstimateSink {
  std::function<void(const io::EstimateRow&)> row;  ///< required
  /// Star residuals and verdicts (only when options.collect_residuals); empty: collected in
  /// EstimateResult::residuals instead.
  std::function<void(const StarVerdict&)> residual;
};

/// The MEKF or the smoother over the dataset in `dir` (described by `info`, from
/// io::read_dataset_info(dir)), reading gyro.csv and stars.csv with the streaming readers,
/// interleaved in time order, and passing every row to the sink as soon as it is final. Memory:
/// MEKF: bounded, whatever the record length (a few MB: the readers' one row, the filter state,
/// one row of look-ahead); smoother: O(measurement epochs) (smoother.hpp; the gyro record is read
/// twice, for the forward pass and for the rows at gyro times, and never held). Input errors
/// (InputError) surface when the reading reaches them, possibly after rows went to the sink.
/// Batch: the record is read twice (its extent and faults, then window by window) and never held;
/// memory is that of one window's problem (docs/estimators.md, "Memory"), each row goes to the sink
/// once no later window can change it. Throws in the cases of run_estimator.
EstimateResult run_estimator_streaming(const std::filesystem::path& dir, const io::DatasetInfo& info,
                                       const EstimateOptions& options, const EstimateSink& sink,
                                       const ProgressFn& progress = {});

/// `base` with the gyro model and the trackers of a dataset description.
MekfParameters mekf_parameters(const io::DatasetInfo& info, MekfParameters base = {});

enum class OutputFormat { csv, aem };

/// Writes the rows atomically: CSV in the estimate format of docs/dataset-format.md (with the
/// attitude covariance columns), or a CCSDS AEM 2.0 of q_I_B (REF_FRAME_A = the dataset's
/// reference frame, epochs from its UTC epoch). Throws InputError(path, 0, …) on failure, leaving
/// any previous file intact. The path "-" writes to standard output. Symbolic links, devices and
/// FIFOs are handled as io::AtomicFile handles them.
void write_estimate(const std::filesystem::path& path, const io::DatasetInfo& info, const EstimateResult& result,
                    OutputFormat format);

/// Writes the residual log atomically as CSV:
/// `t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict` (tracker as its id; radians),
/// followed by `kind,res_z` when the dataset has tracker attitudes or a row is one: kind "star" or
/// "attitude"; an attitude's residual is (res_x, res_y, res_z) in S, its sigma 0.
/// "-" as for write_estimate.
void write_residuals(const std::filesystem::path& path, const io::DatasetInfo& info,
                     const std::vector<StarVerdict>& residuals);

/// write_estimate and write_residuals without the commit: each formats its file completely and
/// stages it at the end of `outputs`, to be published with the other outputs of the run by
/// commit_outputs (stage the residuals first and the estimate last: the estimate is the run's
/// index file, io::OutputSet). Same errors as the write_ functions; on an error nothing of this
/// file is staged.
void stage_estimate(io::OutputSet& outputs, const std::filesystem::path& path, const io::DatasetInfo& info,
                    const EstimateResult& result, OutputFormat format);
void stage_residuals(io::OutputSet& outputs, const std::filesystem::path& path, const io::DatasetInfo& info,
                     const std::vector<StarVerdict>& residuals);
/// outputs.commit_all(), with a file-system error thrown as InputError(name, 0, …) (`name`: the
/// output to name in the message, normally the index file).
void commit_outputs(io::OutputSet& outputs, const std::filesystem::path& name);

/// The residual log of write_residuals, one row at a time: the rows go to the AtomicFile's
/// temporary as they come and appear under `path` at commit(). Destroyed without commit(), it
/// leaves nothing. File-system errors are InputError(path, 0, …).
class ResidualWriter {
 public:
  /// `attitude_columns`: append `kind,res_z` (see write_residuals); needed when any row is a
  /// tracker attitude.
  ResidualWriter(const std::filesystem::path& path, const io::DatasetInfo& info, bool attitude_columns);
  void write(const StarVerdict& s);
  void commit();
  /// Adds the log, complete, to `outputs` (to be published with the run's other outputs) instead
  /// of commit().
  void stage(io::OutputSet& outputs);

 private:
  std::filesystem::path path_;
  std::vector<std::string> tracker_ids_;
  bool attitude_columns_ = false;
  io::AtomicFile file_;
  std::string line_;
};

/// `hamilton estimate` for one dataset directory: reads dataset.json, runs the estimator and
/// writes `out` (and the residual log to `residuals` unless it is empty), every output staged in
/// its temporary and published only when all are complete (one io::OutputSet: the residual log
/// first, the estimate, the run's index file, last). "-" names standard output. The MEKF and the
/// smoother stream from the input files to the outputs (run_estimator_streaming): the CSV
/// estimate and the residual log are written row by row, so the MEKF's memory does not grow with
/// the record. The AEM's header states START_TIME and STOP_TIME (the first and last epoch)
/// before the data, so an AEM is formatted at the end from the rows kept as AttitudeSamples
/// (about 80 bytes each). The batch streams too, window by window (run_estimator_streaming).
/// Returns the result without rows; `read_seconds` gets the time spent reading dataset.json, and
/// `info` the dataset.json it read (to name trackers in reports).
EstimateResult estimate_files(const std::filesystem::path& dir, const EstimateOptions& options,
                              const std::filesystem::path& out, OutputFormat format,
                              const std::filesystem::path& residuals, const ProgressFn& progress = {},
                              double* read_seconds = nullptr, io::DatasetInfo* info = nullptr);

}  // namespace hamilton::app
