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

#include <hamilton/io/dataset.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/fault_monitor.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <cstddef>
#include <filesystem>
#include <functional>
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
///   * window_seconds = 21600 (library: 0, one window): a full day of data at 6 h windows stays at
///     ~350 MB and solves faster than one 24 h window (docs/batch.md, docs/benchmarks.md); a
///     record that fits in one window is still solved in one (run_estimator).
batch::BatchOptions program_batch_options();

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
};

/// "none" | "huber" | "cauchy" and back; parse_loss throws std::invalid_argument otherwise.
batch::Loss parse_loss(std::string_view name);
const char* to_string(batch::Loss loss);
/// "exposures" | "gyro" and back; parse_output_times throws std::invalid_argument otherwise.
OutputTimes parse_output_times(std::string_view name);
const char* to_string(OutputTimes at);

/// One star measurement: the residual the estimator saw and what it did with it. MEKF and
/// smoother: the innovation at the filter's prediction (the smoother does not revisit gating);
/// batch: the residual at the solution.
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
};

struct EstimateResult {
  std::vector<io::EstimateRow> rows;     ///< with cov_att_offdiag, time order
  std::vector<StarVerdict> residuals;   ///< when collect_residuals
  std::size_t stars_used = 0;            ///< star measurements accepted (or used to initialize)
  std::size_t stars_rejected = 0;        ///< rejected by gating, editing, or as unusable
  std::size_t reinitializations = 0;     ///< MEKF/smoother: attitude re-initializations
  std::string solver_summary;            ///< one line about the solve (iterations, cost, …)
  /// Sensor faults the monitor found (time order of first detection). The stars of excluded
  /// exposures are counted in stars_rejected and logged in `residuals` with verdict "fault: KIND".
  std::vector<FaultEvent> faults;
  /// True when a fault made part of the record untrustworthy (any FaultEvent::untrustworthy):
  /// the estimate was written but must not be relied on (exit status 3 of `hamilton estimate`).
  bool untrustworthy_because_of_faults() const { return any_untrustworthy(faults); }
  double estimate_seconds = 0.0;         ///< wall time of the estimator alone
};

/// Progress of a long step: stage name and fraction done in [0, 1]. Called often; the callee
/// throttles.
using ProgressFn = std::function<void(std::string_view stage, double fraction)>;

/// Runs one estimator over a loaded dataset. Throws std::invalid_argument (with a message naming
/// the problem) when the data cannot give an estimate, e.g. no exposure could initialize the
/// filter.
EstimateResult run_estimator(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress = {});

/// `base` with the gyro model and the trackers of a dataset description.
MekfParameters mekf_parameters(const io::DatasetInfo& info, MekfParameters base = {});

enum class OutputFormat { csv, aem };

/// Writes the rows atomically: CSV in the estimate format of docs/dataset-format.md (with the
/// attitude covariance columns), or a CCSDS AEM 2.0 of q_I_B (REF_FRAME_A = the dataset's
/// reference frame, epochs from its UTC epoch). Throws InputError(path, 0, …) on failure, leaving
/// any previous file intact.
void write_estimate(const std::filesystem::path& path, const io::DatasetInfo& info, const EstimateResult& result,
                    OutputFormat format);

/// Writes the residual log atomically as CSV:
/// `t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict` (tracker as its id; radians).
void write_residuals(const std::filesystem::path& path, const io::DatasetInfo& info,
                     const std::vector<StarVerdict>& residuals);

}  // namespace hamilton::app
