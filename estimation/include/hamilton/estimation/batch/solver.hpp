// hamilton — the batch (fixed-interval, nonlinear least-squares) attitude and gyro-bias solver.
//
// This header does NOT include Ceres: the solver wraps Ceres in its sources, so callers (the CLI,
// the tests) see only hamilton value types. It is the batch solver's only public header; its
// building blocks (the attitude manifold, preintegration, residuals and the covariance
// elimination) are private, in estimation/src/batch/ (namespace batch::detail).
//
// Conventions (docs/conventions.md, models.hpp, exactly as the MEKF and the RTS smoother):
//   * attitude q_I_B (B relative to I; maps B-components to I-components), stored [x, y, z, w];
//   * error state x = [δθ; δb] ∈ ℝ⁶: q_true = q̂ ⊗ Exp(δθ) (body frame, full angle [rad]),
//     b_true = b̂ + δb [rad/s];
//   * gyro bias in the BODY frame: ω̂_B = R_B_G ω_G − b̂_B; gyro samples are mean rates over
//     (t_previous, t]; the first sample of a record only marks where the data starts;
//   * star model b_S = transform(q_I_B ⊗ q_B_S, r_I) + tangent-plane noise, σ per star
//     (StarObservation::sigma, or the tracker's default where it is 0);
//   * tracker attitude solutions (TrackerAttitude, measurements.hpp): q_I_S = q_I_B ⊗ q_B_S ⊗ Exp(v_S),
//     v_S ~ N(0, cov_S), through models.hpp's tracker_attitude_residual (sign of q_I_S irrelevant).
//
// The problem (docs/batch.md has the derivation and the choices):
//   * one epoch per distinct measurement time (star exposures and tracker attitudes of any
//     trackers at the same time form one epoch), with an attitude block on BodyQuaternionManifold;
//   * one GyroIntervalCost per interval between consecutive epochs (Forster preintegration with a
//     first-order bias correction; re-preintegrated when |J_b (b − b̄)| exceeds
//     BatchOptions::repreintegration_threshold);
//   * bias: one constant block, or a random walk (a block per epoch, or per segment of
//     bias_segment_seconds) with BiasRandomWalkCost between neighbours; always a BiasPriorCost on
//     the first (or only) bias block;
//   * one StarCost per star and one TrackerAttitudeCost per tracker attitude (3 residuals whitened
//     with cov_S^{-1/2}), under the same robust loss, with GMAT-style σ-editing of both in one outer
//     loop;
//   * initialization from an MEKF forward pass (default) or from per-epoch QUEST chained by the
//     gyro;
//   * covariance of [δθ; δb] at every epoch in O(N) by Gaussian elimination along time of the
//     Gauss–Newton information JᵀJ (segment_covariance.hpp; block-tridiagonal for a bias block per
//     epoch, arrow-shaped for a constant bias), assembled from the cost functions' own Jacobians at
//     the solution;
//   * optionally overlapping windows with blended joins for long data sets.
//
// Errors: invalid input or options throw BatchError (a std::invalid_argument) with a message
// that says what is wrong, before any work is done. Nothing throws inside the per-residual loops.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/estimation/calibration_state.hpp>
#include <hamilton/estimation/measurements.hpp>
#include <hamilton/estimation/models.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

namespace hamilton::batch {

/// Thrown for unusable input (no exposures, gyro samples that do not cover the exposures, a
/// tracker index out of range, non-positive noise) or bad options, and when the data do not
/// determine the state (a singular information matrix).
class BatchError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// How the gyro bias b_B is modelled.
enum class BiasModel {
  constant,     ///< one bias block for the whole window (rrw is ignored)
  random_walk,  ///< a bias block per epoch, tied by the random walk ḃ = η_u (needs rrw > 0)
};

/// Robust loss applied to each star residual (2-vector, whitened). s = |r|² (a χ²(2) variable).
enum class Loss {
  none,    ///< ρ(s) = s (plain least squares)
  huber,   ///< ceres::HuberLoss(loss_scale): quadratic for |r| ≤ loss_scale, linear beyond
  cauchy,  ///< ceres::CauchyLoss(loss_scale): ρ(s) = a² log(1 + s/a²)
};

/// How the first guess of every attitude and bias block is obtained.
enum class Initialization {
  /// The MEKF forward pass followed by the RTS smoother's backward pass (hamilton::RtsSmoother) over
  /// the window's data (default): the smoother solves nearly the batch's own problem (the same
  /// models, with gating instead of the robust loss and the bias walk at the gyro rate), so the
  /// batch from it needs one or two Gauss–Newton steps. When calibrating (BatchOptions::calibration)
  /// the MEKF start is used instead, and the step rule is off (docs/batch.md, "Initialization").
  smoother,
  mekf,         ///< the MEKF forward pass (hamilton::Mekf with gating) at every epoch
  quest_chain,  ///< QUEST on the stars of every epoch; epochs without a usable QUEST solution are
                ///< propagated with the gyro from the nearest epoch that has one; bias = prior mean
};

/// An a-priori attitude for the MEKF initialization (e.g. the on-board solution from telemetry):
/// the forward pass starts from it at the first exposure instead of from QUEST. A wrong prior
/// with a covariance that admits it is corrected by the stars or detected by the filter's
/// consistency test and re-initialized (docs/estimators.md); either way the batch solution is the
/// same. q_I_B must be unit; P_att [rad²] symmetric positive definite (body-frame δθ).
struct AttitudePrior {
  Quaternion q_I_B = Quaternion::identity();
  Eigen::Matrix3d P_att = Eigen::Matrix3d::Identity();
};

/// Sparse linear solver used inside Levenberg–Marquardt (see docs/batch.md for measurements).
enum class LinearSolver {
  sparse_normal_cholesky,  ///< Cholesky of JᵀJ with a fill-reducing ordering (default: O(N) here)
  sparse_schur,            ///< eliminates the attitude blocks first, then a sparse Cholesky
};

/// What the progress callback receives (for a CLI progress bar). Called from the solving thread.
struct BatchProgress {
  enum class Stage { initialization, solve, covariance, done };
  Stage stage = Stage::initialization;
  std::size_t window = 0;     ///< 0-based window index
  std::size_t windows = 1;    ///< number of windows
  int pass = 0;               ///< σ-editing pass (0 = first solve)
  int iteration = 0;          ///< Levenberg–Marquardt iteration within the pass
  double cost = 0.0;          ///< current Ceres cost ½ Σ ρ(|r|²) (dimensionless)
};

/// Options. All defaults are usable for star trackers at the arcsecond level and navigation or
/// tactical gyros.
struct BatchOptions {
  /// Bias model. Default random_walk (the MEKF's model).
  BiasModel bias_model = BiasModel::random_walk;
  /// Length of the bias segments of the random-walk model [s]; 0 (default) gives one bias block per
  /// epoch. With T > 0 the bias is piecewise constant: epoch k belongs to segment
  /// ⌊(t_k − t_first)/T⌋ (t_first = the first measurement of all the data, so that windows share the
  /// grid; segments without epochs are skipped), each segment has one bias block, the gyro
  /// interval from epoch k to k+1 uses the block of epoch k's segment, and consecutive blocks are
  /// tied by a BiasRandomWalkCost over the time between their first epochs (the random walk
  /// sampled at the segment starts). A T shorter than every epoch spacing gives exactly the
  /// per-epoch model. Fewer bias blocks make the problem smaller; the price is the bias's
  /// variation inside a segment, ≈ rrw·√T per axis, which must stay small against its σ.
  /// Must be finite and ≥ 0; T > 0 requires BiasModel::random_walk.
  double bias_segment_seconds = 0.0;
  /// 1σ of each component of the prior on the first bias block [rad/s], prior mean zero. Used when
  /// GyroModel::bias_sigma is empty. Default 1e-4 rad/s, the MEKF's default_bias_sigma.
  double default_bias_sigma = 1e-4;
  /// Robust loss on the star residuals. Default none.
  Loss loss = Loss::none;
  /// Scale a of the robust loss, in units of the whitened residual (σ). Must be > 0. Default 3.
  double loss_scale = 3.0;
  /// σ-editing multiplier k: a star is edited (left out) when its normalized residual
  /// ρ = |r|/√2 (per-axis RMS of the whitened residual) exceeds k times the RMS of ρ over the
  /// stars kept. 0 (default) disables editing. Must be 0 or ≥ 1.
  double edit_sigma = 0.0;
  /// Maximum number of re-solves of the editing loop (≥ 1). Default 10.
  int max_edit_passes = 10;
  /// Initialization method. Default mekf.
  Initialization initialization = Initialization::smoother;
  /// With Initialization::smoother or mekf: start the forward pass of the first window from this
  /// attitude at its first exposure time (later windows start from QUEST). Empty (default): QUEST.
  std::optional<AttitudePrior> initial_attitude;
  /// Window length [s]; 0 (default) solves all data in one window. Must be 0 or > the overlap.
  double window_seconds = 0.0;
  /// Overlap of consecutive windows [s] (≥ 0); the joins are blended across it. Default 600 s.
  double window_overlap_seconds = 600.0;
  /// Levenberg–Marquardt iterations per solve (≥ 1). Default 50.
  int max_iterations = 50;
  /// The convergence rule (docs/batch.md, "Convergence"): a solve stops after the first
  /// Levenberg–Marquardt step δ whose every block is below step_tolerance in the information metric
  /// of that block, max_blocks √(δ_jᵀ Λ_jj δ_j) ≤ step_tolerance, where Λ_jj is the block's diagonal
  /// block of the Gauss–Newton information JᵀJ at the start of the solve (an attitude block: δθ_k,
  /// 3×3; a bias block: δb_j, 3×3). Since the posterior's marginal information of a block is at most
  /// Λ_jj (Σ_jj ⪰ Λ_jj⁻¹), such a step moves every attitude and bias by less than step_tolerance of
  /// its own posterior σ in every direction. Ceres' function tolerance (function_tolerance) and
  /// max_iterations stop it too, whichever comes first. 0 disables the rule. Must be finite and ≥ 0.
  /// NOTE: the attitude and bias steps are in fact measured by the initializer's covariance where it
  /// has one (the smoothed or filtered P of the epoch) and by Λ_jj only where it has none; after the
  /// covariance the last step is measured again by the posterior (BatchResult::final_step), and a
  /// window whose step is above the tolerance by that measure is solved once more.
  /// Default 1e-2 (the step after it is about a hundred times smaller again: docs/batch.md).
  double step_tolerance = 1e-2;
  /// Threads (≥ 1). Windows (window_seconds > 0) are solved up to this many at a time, each on one
  /// thread, with results that do not depend on the thread count or the scheduling (each window's
  /// solve is the same sequential computation); one window alone gives Ceres this many threads for
  /// its residual evaluation. Default 1.
  int num_threads = 1;
  /// Linear solver. Default sparse_normal_cholesky.
  LinearSolver linear_solver = LinearSolver::sparse_normal_cholesky;
  /// Re-preintegrate an interval (at the current bias) when its first-order bias correction
  /// |J_b (b − b̄)| exceeds this [rad], and solve again. Must be > 0. Default 1e-4 rad.
  double repreintegration_threshold = 1e-4;
  /// Relative cost-decrease tolerance of the solver (Ceres function_tolerance). Default 1e-12.
  double function_tolerance = 1e-12;
  /// Use the autodiff (ceres::Jet) versions of the star and gyro-interval residuals instead of the
  /// analytic ones (same residuals; for cross-checks and bench/batch_bench.cpp). Default false.
  bool autodiff_residuals = false;
  /// In-flight calibration (calibration_state.hpp; docs/batch.md, "Calibration"): the groups
  /// estimated with the attitude, as constant parameter blocks of the same problem, with their
  /// Gaussian priors (GyroModel::calibration_prior, StarTracker::calibration_prior). Default none.
  /// The parameters are shared by all the data, so calibrating needs one window
  /// (window_seconds = 0). With the gyro group the intervals carry the first-order Jacobian J_k of
  /// the preintegration in k (re-preintegrated like the bias, at the same threshold); with
  /// alignment or latency every star is a CalibratedStarCost, with the body rate at its epoch
  /// taken from the gyro row that covers it, corrected with the current k and bias at each pass.
  CalibrationGroups calibration;
  /// The prior mean of c (calibration_state.hpp's layout for `calibration` and these trackers);
  /// empty (default): zero, the declared values. A caller that has moved the nominal values by an
  /// earlier estimate c₁ (applied as declared values) gives −c₁ here, so that the prior stays the
  /// one about the original declared values (to first order in c₁). The parameter blocks start at 0.
  Eigen::VectorXd calibration_prior_mean;
  /// Optional progress callback; empty by default.
  std::function<void(const BatchProgress&)> progress;
};

/// Measurement times closer than this [s] share one epoch (docs/batch.md, "Epochs"). Times are
/// grouped in increasing order: an epoch starts at the earliest time not yet assigned and takes
/// every time t with t − t_epoch < kEpochMergeSeconds (strictly; a time exactly this far after the
/// epoch starts the next one), so |t_m − t_epoch| < kEpochMergeSeconds for every measurement. A
/// measurement at t_m in the epoch at t_e is modelled at its own time: q_I_B(t_m) = q_I_B(t_e) ⊗
/// Exp(ω_B (t_m − t_e)), ω_B the gyro rate at t_e (latency_body_rate with the nominal model and zero
/// bias; the bias's share |b|·1 µs is below 1e-9 rad for |b| ≤ 1e-3 rad/s). Without the merge two
/// measurements 1e-7 s apart make a gyro interval whose information (~1/dt) swamps the rest and
/// the covariance fails to cancellation. Data without such close times are unaffected.
inline constexpr double kEpochMergeSeconds = 1e-6;

/// The estimate at one time.
struct BatchEpoch {
  double t = 0.0;                                     ///< [s] the epoch's (earliest) measurement time
  Quaternion q_I_B = Quaternion::identity();          ///< attitude, canonical sign (w ≥ 0)
  Eigen::Vector3d bias_B = Eigen::Vector3d::Zero();   ///< gyro bias in B [rad/s]
  /// Covariance of [δθ; δb] about (q_I_B, bias_B) [rad², rad²/s, rad²/s²], symmetric PSD. When
  /// calibrating it is the marginal of the joint posterior: it includes the calibration's uncertainty.
  Matrix6d P = Matrix6d::Zero();
};

/// Why a star was left out of the final solution.
enum class EditReason {
  sigma_edit,  ///< normalized residual above edit_sigma × RMS
  invalid,     ///< unusable data (non-unit or non-finite vectors, σ ≤ 0): never used
};

/// Which kind of measurement an EditRecord is about.
enum class EditedMeasurement {
  star,              ///< one star of a StarExposure
  tracker_attitude,  ///< one TrackerAttitude
};

/// One star or tracker attitude left out of the final solution. A measurement is identified by
/// (kind, t, tracker, index); every measurement without a record was used.
struct EditRecord {
  double t = 0.0;                   ///< exposure / attitude time [s]
  std::size_t tracker = 0;          ///< tracker index
  /// Star: index of the star in its exposure. Tracker attitude: its rank among the attitudes of the
  /// same tracker at the same t, in input order (0 for the usual one per tracker and time).
  std::size_t index = 0;
  std::string star_id;              ///< catalog identifier (may be empty; empty for attitudes)
  /// ρ at the final solution: the per-axis RMS of the whitened residual, |r|/√2 for a star,
  /// |r|/√3 for a tracker attitude (σ units; 0 if invalid).
  double normalized_residual = 0.0;
  int pass = 0;                     ///< editing pass from which on it was left out (1-based; 0 if invalid)
  EditReason reason = EditReason::sigma_edit;
  EditedMeasurement kind = EditedMeasurement::star;
  /// The residual at the final solution, unwhitened [rad], first `dof` entries used: a star's
  /// tangent-plane y (StarResidual::y, dof 2), a tracker attitude's rotation vector in S
  /// (TrackerAttitudeResidual::y with the calibration if estimated, dof 3). Zero if invalid.
  Eigen::Vector3d residual = Eigen::Vector3d::Zero();
  int dof = 2;
};

/// Wall-clock time spent in each stage [s].
struct BatchTimings {
  double initialization = 0.0;  ///< MEKF or QUEST chain
  double assembly = 0.0;        ///< preintegration and problem construction (all passes)
  double solve = 0.0;           ///< Ceres (all passes)
  double covariance = 0.0;      ///< information assembly and selected inversion
  double total = 0.0;
};

/// The result of solve_batch.
struct BatchResult {
  /// One estimate per distinct measurement time (star exposures and tracker attitudes), in time order.
  std::vector<BatchEpoch> epochs;
  /// cross[k] = Cov([δθ_k; δb_k], [δθ_{k+1}; δb_{k+1}]) (6×6), k = 0 … N−2: the joint
  /// (block-tridiagonal) posterior used by batch_at_gyro. With windows, inside an overlap it is the
  /// same weighted mean of the windows' entries as the estimates (an approximation: the exact joint
  /// across windows is not formed); zero if no window holds both epochs.
  std::vector<Matrix6d> cross;
  /// Every star and tracker attitude left out of the final solution (σ-edited or invalid), in time
  /// order. A program that logs residuals evaluates the kept ones at the epochs' estimates with
  /// star_residual / tracker_attitude_residual (models.hpp); the edited ones carry theirs.
  std::vector<EditRecord> edits;
  BiasModel bias_model = BiasModel::random_walk;  ///< the model used
  double bias_segment_seconds = 0.0;    ///< the bias segment length used (0: a bias block per epoch)
  int iterations = 0;                   ///< Levenberg–Marquardt iterations, all passes and windows
  int passes = 0;                       ///< solves (editing and re-preintegration passes), all windows
  int repreintegrations = 0;            ///< passes caused by re-preintegration
  /// The last step taken by the last solve of each window measured by the posterior, max over the
  /// windows: max_k √(δ_kᵀ P_k⁻¹ δ_k), δ_k = [δθ_k; δb_k], P_k the epoch's posterior covariance
  /// (docs/batch.md, "Convergence"). At most step_tolerance for a window whose last solve the rule
  /// ended; a solve that Ceres' function tolerance ended first declined a further step it did not
  /// measure, and its last step taken may be larger.
  double final_step = 0.0;
  double final_cost = 0.0;              ///< Ceres cost ½ Σ ρ(|r|²) at the end (sum over windows)
  std::size_t stars_used = 0;           ///< star residuals in the final solution(s)
  double star_rms = 0.0;                ///< RMS of ρ over the stars used (≈ 1 for a consistent model)
  std::size_t attitudes_used = 0;       ///< tracker-attitude residuals in the final solution(s)
  double attitude_rms = 0.0;            ///< RMS of ρ = |r|/√3 over the attitudes used (≈ 1 if consistent)
  std::size_t windows = 1;              ///< number of windows solved
  /// With BatchOptions::calibration: the estimated corrections c and their joint posterior
  /// covariance, computed from the same Gauss–Newton information as the epochs' (the calibration
  /// is eliminated from the chain as an arrow border: docs/batch.md). Empty otherwise.
  std::optional<CalibrationEstimate> calibration;
  bool converged = true;                ///< every solve ended by a convergence test (the step rule or Ceres' tolerances)
  std::string termination;              ///< Ceres' message of the last solve that did not converge, else of the last solve
  BatchTimings timings;
};

/// Checks the options alone (no data needed), as solve_batch does first: throws BatchError naming
/// the option (loss_scale > 0, edit_sigma 0 or ≥ 1, window_seconds 0 or longer than
/// window_overlap_seconds, …). A program calls it before reading any data, so that a bad option is
/// reported as bad usage at once.
void validate_options(const BatchOptions& options);

/// Solves the batch problem over all exposures (see the file comment). `trackers` is indexed by
/// StarExposure::tracker; `samples` must be in strictly increasing time order and cover every
/// exposure (a row at or before the first exposure time and one at or after the last);
/// `exposures` may come in any order. Preconditions checked (BatchError): at least one exposure
/// with at least one star in total; gyro.arw > 0; gyro.rrw > 0 for random_walk; options in range;
/// tracker indices valid; unit mountings.
BatchResult solve_batch(const GyroModel& gyro, std::span<const StarTracker> trackers,
                        std::span<const GyroSample> samples, std::span<const StarExposure> exposures,
                        const BatchOptions& options = {});

/// solve_batch over star exposures and tracker attitude solutions together (either may be empty,
/// not both; a tracker may give both at the same time). The epochs are the distinct times of both
/// kinds; the gyro must cover all of them. Each attitude is checked (BatchError): finite t, tracker
/// index valid, q_I_S unit (within 1e-6), cov_S finite, symmetric (1e-9 relative) and positive
/// definite. With the calibration groups alignment / latency an attitude's residual models its
/// tracker's δ_S and dL (CalibratedTrackerAttitudeCost). `options` is not defaulted here, so that
/// a call with `{}` as its fifth argument stays the stars-only one.
BatchResult solve_batch(const GyroModel& gyro, std::span<const StarTracker> trackers,
                        std::span<const GyroSample> samples, std::span<const StarExposure> exposures,
                        std::span<const TrackerAttitude> attitudes, const BatchOptions& options);

/// One window of the batch: the measurements (exposures, attitudes) with start ≤ t ≤ end [s] are solved together.
struct BatchWindow {
  double start = 0.0;
  double end = 0.0;
};

/// The windows solve_batch uses for exposures from t_first to t_last [s] (t_first ≤ t_last): one
/// window [t_first, t_last] when options.window_seconds is 0 or the span fits in one; else
/// n = max(2, ⌈(t_last − t_first − O) / (W − O)⌉) windows of the full length W, evenly spaced, the
/// first starting at t_first and the last ending at t_last, so that consecutive ones overlap by at
/// least O = window_overlap_seconds and none is short (a short window estimates the bias poorly at
/// its join). Starts increase strictly. Windows that hold no exposure (a gap in the data longer than
/// W − O) are skipped by the solver. Throws BatchError for invalid options.
std::vector<BatchWindow> batch_windows(double t_first, double t_last, const BatchOptions& options);

/// The final estimates of a run of consecutive epochs (WindowedBatch::take_final).
struct BatchChunk {
  /// Epochs in time order; each epoch is final (no later window changes it).
  std::vector<BatchEpoch> epochs;
  /// cross_next[k] = Cov(x_k, x_next), the cross-covariance of epoch k with the epoch that follows it
  /// in time, which may be in the next chunk (same size as epochs); zero for the last epoch of all
  /// data and where no window holds both.
  std::vector<Matrix6d> cross_next;
  /// The stars and tracker attitudes left out of the final solution at these epochs' times, in time order.
  std::vector<EditRecord> edits;
};

/// The batch solved window by window, for data read window by window: memory is bounded by the
/// windows that overlap (their data and Ceres problems), not by the record. solve_batch is this
/// class over data in memory, so the two give the same estimates.
///
/// Protocol: for w = 0 … windows().size() − 1 in order, call solve_next() with window w's data,
/// then take_final() for the estimates that the later windows no longer change: after window w,
/// those before windows()[w + 1].start (all of them after the last window). The joins are blended as
/// documented on BatchResult::cross and in docs/batch.md. Not thread-safe.
class WindowedBatch {
 public:
  /// `t_first`, `t_last`: the first and last measurement time of all the data, exposures and tracker
  /// attitudes (they fix the window grid and the bias-segment grid). Throws BatchError for invalid models or options (the rules of
  /// solve_batch) or a non-finite or decreasing span.
  WindowedBatch(const GyroModel& gyro, std::span<const StarTracker> trackers, const BatchOptions& options,
                double t_first, double t_last);
  ~WindowedBatch();
  WindowedBatch(const WindowedBatch&) = delete;
  WindowedBatch& operator=(const WindowedBatch&) = delete;

  const std::vector<BatchWindow>& windows() const;
  /// The index of the window solve_next() solves next (windows().size() when all are done).
  std::size_t next_window() const;

  /// Solves the next window. `exposures` (any order) must include every exposure of the data with
  /// start ≤ t ≤ end of the window (others are ignored); `samples` (strictly increasing) must cover
  /// them: a sample at or before the first and one at or after the last. A window without exposures
  /// is skipped. Throws BatchError for invalid data (the rules of solve_batch, per window) or when
  /// every window has been solved.
  /// `attitudes` (any order): as `exposures`, for tracker attitude solutions (solve_batch's rules).
  void solve_next(std::span<const GyroSample> samples, std::span<const StarExposure> exposures,
                  std::span<const TrackerAttitude> attitudes = {});

  /// One window's data for the several-window solve_next (the spans as for the one-window form).
  struct WindowData {
    std::span<const GyroSample> samples;
    std::span<const StarExposure> exposures;
    std::span<const TrackerAttitude> attitudes;
  };
  /// Solves the next windows.size() windows, up to BatchOptions::num_threads of them at a time,
  /// each on its own thread: the same results, bit for bit, as solve_next() on each in order (each
  /// window's solve is the same sequential computation; it runs with one Ceres thread, and
  /// progress callbacks are serialized). The data of all of them must stay alive until it returns.
  /// Throws as solve_next() would for the first window that fails (no window is then accepted).
  void solve_next(std::span<const WindowData> windows);

  /// The estimates made final by the windows solved so far and not taken yet (moved out).
  BatchChunk take_final();

  /// The statistics of the windows solved so far, as in BatchResult (epochs, cross, edits empty;
  /// windows counts the windows that held exposures).
  BatchResult summary() const;

 private:
  friend BatchResult solve_batch(const GyroModel&, std::span<const StarTracker>, std::span<const GyroSample>,
                                 std::span<const StarExposure>, std::span<const TrackerAttitude>,
                                 const BatchOptions&);
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Estimates at the gyro sample times t with result.epochs.front().t ≤ t ≤ result.epochs.back().t
/// (samples at an epoch time get that epoch), by the exact Gaussian bridge between the two
/// neighbouring epochs k, k+1: with the error-state transitions of gyro_error_transition (the
/// MEKF's exact Φ, Q_d) from k to t (Φ₁, Q₁) and from t to k+1 (Φ₂, Q₂), the state at t given
/// x_k and x_{k+1} is Gaussian with
///   K = Q₁ Φ₂ᵀ (Φ₂ Q₁ Φ₂ᵀ + Q₂)⁺,  x_t = (I − K Φ₂) Φ₁ x_k + K x_{k+1} + ε,  Cov ε = Q₁ − K Φ₂ Q₁,
/// evaluated about the gyro propagation of epoch k, and the joint posterior of (x_k, x_{k+1})
/// (result.epochs[k].P, result.cross[k], result.epochs[k+1].P) gives the mean and covariance.
/// This is the RTS smoother at gyro resolution. With a piecewise-constant bias (constant model, or
/// bias_segment_seconds > 0) the bias over the interval is epoch k's block: the bridge has no
/// bias noise (rrw = 0) and ends at (δθ_{k+1}, epoch k's bias), whose joint with x_k is read from
/// the same blocks; the estimates inside the interval carry epoch k's bias. `gyro` and `samples` must be those given to
/// solve_batch. Throws BatchError if the result is empty or inconsistent.
std::vector<BatchEpoch> batch_at_gyro(const GyroModel& gyro, std::span<const GyroSample> samples,
                                      const BatchResult& result);

/// batch_at_gyro for one interval between consecutive epochs a and b (a.t < b.t) with their
/// cross-covariance `cross` = Cov(x_a, x_b), for results taken chunk by chunk: appends the
/// estimates at the gyro sample times strictly between a.t and b.t to `out`. `bias_model` and
/// `bias_segment_seconds` are the result's; `samples` must cover [a.t, b.t].
void batch_at_gyro_between(const GyroModel& gyro, std::span<const GyroSample> samples, BiasModel bias_model,
                           double bias_segment_seconds, const BatchEpoch& a, const BatchEpoch& b,
                           const Matrix6d& cross, std::vector<BatchEpoch>& out);

/// True when some sample of `samples` (increasing) is at exactly t.
bool is_sample_time(std::span<const GyroSample> samples, double t);

}  // namespace hamilton::batch
