// hamilton — the estimation pipeline behind `hamilton estimate`, `hamilton demo` and the accuracy
// benchmark: a loaded dataset in, one estimate row per output time out, with the measurement log.
//
// Internal to the program (library target hamilton_app, not installed): library users call the
// estimators directly (mekf.hpp, smoother.hpp, batch/solver.hpp); this file only fixes the choices
// the command line makes for them, so that the CLI, the demo and the benchmarks run the same code.
//
// Conventions (docs/conventions.md): q_I_B maps body to inertial, error state q = q̂ ⊗ Exp(δθ)
// (body frame, full angle), bias in the body frame [rad/s]. Rows carry the 1σ of δθ and of the
// bias, and the attitude off-diagonal covariances in the extra columns kAttitudeCovarianceColumns
// (cov_att_xy, cov_att_xz, cov_att_yz [rad²]), which `hamilton evaluate` uses for the full NEES.
#pragma once

#include <hamilton/io/dataset.hpp>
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
enum class Loss { none, huber, cauchy };

/// "mekf" | "smoother" | "batch" and back; parse_method throws std::invalid_argument otherwise.
Method parse_method(std::string_view name);
const char* to_string(Method method);

struct EstimateOptions {
  Method method = Method::mekf;
  OutputTimes at = OutputTimes::exposures;
  /// MEKF/smoother χ² gating (MekfParameters::gating); the batch solver uses loss/edit_sigma.
  bool gating = true;
  /// Batch: robust loss on the star residuals, its scale in units of the star's σ.
  Loss loss = Loss::huber;
  double loss_scale = 3.0;
  /// Batch: σ-editing threshold k (reject |r|/σ beyond k·RMS and re-solve); 0 disables.
  double edit_sigma = 4.0;
  /// Batch: window length and overlap [s] (batch::BatchOptions). Data longer than one window are
  /// solved in overlapping windows with blended joins (docs/batch.md); 0 = always one window.
  /// The default 6 h keeps a full day at ~350 MB and is faster than one 24 h window.
  double window_seconds = 21600.0;
  double window_overlap_seconds = 600.0;
  /// Batch: length of the gyro-bias segments [s] (batch::BatchOptions::bias_segment_seconds);
  /// 0 = a bias block per exposure epoch.
  double bias_segment_seconds = 0.0;
  /// Collect every star measurement's residual and verdict (for --residuals and the plots).
  bool collect_residuals = false;
};

/// One star measurement: the residual the estimator saw and what it did with it. MEKF and
/// smoother: the innovation at the filter's prediction (the smoother does not revisit gating);
/// batch: the residual at the solution.
struct StarResidual {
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
  std::vector<io::EstimateRow> rows;         ///< extra = kAttitudeCovarianceColumns, time order
  std::vector<StarResidual> residuals;   ///< when collect_residuals
  std::size_t stars_used = 0;            ///< star measurements accepted (or used to initialize)
  std::size_t stars_rejected = 0;        ///< rejected by gating, editing, or as unusable
  std::size_t reinitializations = 0;     ///< MEKF/smoother: attitude re-initializations
  std::string solver_summary;            ///< one line about the solve (iterations, cost, …)
  double estimate_seconds = 0.0;         ///< wall time of the estimator alone
};

/// Progress of a long step: stage name and fraction done in [0, 1]. Called often; the callee
/// throttles.
using ProgressFn = std::function<void(std::string_view stage, double fraction)>;

/// Runs one estimator over a loaded dataset. Throws std::invalid_argument (with a message naming
/// the problem) when the data cannot give an estimate, e.g. no exposure could initialize the
/// filter.
EstimateResult run_estimator(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress = {});

/// MEKF parameters from a dataset description (gyro model and trackers; defaults otherwise).
MekfParameters mekf_parameters(const io::DatasetInfo& info, bool gating);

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
                     const std::vector<StarResidual>& residuals);

}  // namespace hamilton::app
