// hamilton — the multiplicative extended Kalman filter (MEKF) for attitude and gyro bias.
//
// State and error state (docs/conventions.md, models.hpp):
//   * nominal state: attitude q_I_B (B relative to I) and gyro bias bias_B [rad/s], the bias
//     expressed in the BODY frame B: the corrected body rate is
//         ω̂_B = R_B_G ω_G − b̂_B,
//     i.e. the gyro mounting q_B_G is applied to the measurement first and the bias is subtracted
//     in B (for a gyro package whose frame G is not B, bias_B = R_B_G · bias_G);
//   * error state x = [δθ; δb] ∈ ℝ⁶ with q_true = q̂ ⊗ Exp(δθ) (body frame, full angle [rad]) and
//     b_true = b̂ + δb [rad/s]; P = E[x xᵀ] (6×6, [rad², rad²/s, rad²/s²] blocks).
//
// Processing (details and the reasons in docs/estimators.md):
//   * propagation per gyro sample: each sample's mean rate applies over its own interval
//     (t_previous, t]; the first sample only starts the clock. With samples_per_step = 1 the
//     attitude takes the exact step q ⊗ Exp(ω̂ Δt) (exact for the piecewise-constant rate that
//     mean-rate samples define); with samples_per_step > 1 several samples are combined per step
//     with the core's coning-compensated ConingIntegrator. P ← Φ P Φᵀ + Q_d with the exact Φ and
//     Q_d of gyro_error_transition().
//   * a measurement at a time between two gyro samples is processed at its own time: the state
//     is propagated to it with the rate of the gyro sample that ends the interval containing it,
//     updated, and then propagated on to that sample. Such measurements wait in a queue until
//     that gyro sample arrives.
//   * star exposures: sequential update per star (exact for uncorrelated stars), relinearized
//     after every accepted star (the correction is reset into q̂, b̂ and the next star's residual
//     is computed at the new estimate), Joseph form, symmetrized; χ² gating per star and per
//     exposure; every rejection is logged.
//   * tracker-quaternion measurements (trackers that output q_I_S): the shared model of
//     models.hpp, tracker_attitude_residual: y = Log((q̂ ⊗ q_B_S)⁻¹ ⊗ q_I_S) in S (the sign of q_I_S
//     does not matter), H = [J_l⁻¹(y) R_S_B 0], R = cov_S, Joseph form, χ²(3) gating, one at a time
//     after the stars.
//   * initialization from QUEST on the first exposure group (all exposures at the same time, of
//     any trackers) with ≥ 2 usable, non-collinear stars, or from a tracker quaternion, or given
//     by the caller; automatic re-initialization after long gaps (see MekfParameters).
//
// In-flight calibration (MekfParameters::calibration; docs/estimators.md, "In-flight calibration
// (MEKF and smoother)"): when any group is on, the error state is augmented to [δθ; δb; δc] with
// c the calibration vector of calibration_state.hpp (layout CalibrationLayout, n elements):
//   * the 6×6 P stays as it is and the filter carries P_xc (6×n) and P_cc (n×n) besides;
//   * the corrected body rate uses the current k̂: ω̂_B = R_B_G A(k̂)⁻¹ ω̃_c − b̂, A(k) = I + δK(k);
//     propagation is the 6-state one plus the columns Φ_θk = −Φ_θb ∂ω_B/∂k (δ_S and dL do not
//     enter it); c is constant: no process noise;
//   * star updates use calibrated_star_residual (models.hpp) with H over (δθ, δ_S, dL), the χ²
//     gates use the augmented innovation covariance, and the reset adds δc to ĉ;
//   * the first QUEST initialization keeps the dependence of its attitude on δc (computed with
//     the current mountings and no latency): P_θθ += M P_cc Mᵀ, P_θc = −M P_cc; a
//     re-initialization (rules 1 and 2, initialize()) resets the attitude/bias part only: ĉ and
//     P_cc are kept and P_xc is zeroed;
//   * tracker quaternions use calibrated_tracker_attitude_residual (models.hpp) with H over
//     (δθ, that tracker's δ_S if estimated, its dL if estimated), the latency rate of the stars;
//     an initialization from a tracker quaternion is taken as uncorrelated with δc.
// With no group on, none of this runs: the filter is bit for bit the plain 6-state MEKF.
//
// Errors: the constructor, set_state() and initialize() throw MekfError for invalid input. The
// per-sample functions never throw for bad data: they return an InputStatus and log
// measurement rejections as MeasurementRecords.
#pragma once

#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/estimation/calibration_state.hpp>
#include <hamilton/estimation/chi_square.hpp>  // the gates' quantiles; also reachable for callers of this header
#include <hamilton/estimation/measurements.hpp>
#include <hamilton/estimation/models.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace hamilton {

/// Thrown for an invalid filter configuration or state (non-finite or negative noise, a
/// non-symmetric or non-positive-definite covariance, an unknown tracker, …).
class MekfError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Filter parameters. Units are SI; defaults are stated with each field.
struct MekfParameters {
  /// Gyro mounting and noise (arw [rad/s^½], rrw [rad/s^{3/2}], optional bias prior [rad/s]).
  GyroModel gyro;
  /// Star trackers: mounting q_B_S and default per-axis σ [rad] for stars that give none.
  std::vector<StarTracker> trackers;
  /// 1σ of each bias component at initialization when gyro.bias_sigma is empty [rad/s].
  /// Default 1e-4 rad/s (≈ 20.6 °/h), a loose prior for tactical/navigation-grade gyros.
  double default_bias_sigma = 1e-4;
  /// Gyro samples combined per propagation step (≥ 1). 1 (default): exact step per sample.
  /// > 1: coning-compensated integration over the group (fewer covariance steps; Φ and Q_d of the
  /// group use its mean corrected rate). A measurement inside a group ends the group early.
  std::size_t samples_per_step = 1;
  /// False disables all χ² gating (every valid measurement is used).
  bool gating = true;
  /// Per-star gate: a star is rejected when its NIS exceeds the χ²(2) quantile of this
  /// probability (default 0.9999 → 18.42).
  double star_gate_probability = 0.9999;
  /// Per-exposure gate: an exposure is rejected as a whole when the sum of the NIS of its
  /// accepted stars exceeds the χ²(2n) quantile of this probability (n = accepted stars).
  double exposure_gate_probability = 0.9999;
  /// Gate of a tracker-quaternion measurement: χ²(3) quantile of this probability.
  double attitude_gate_probability = 0.9999;
  /// Stars used for QUEST must include a pair separated by at least this angle (and by at most
  /// π minus it) [rad]. Default 1° (0.0174533 rad).
  double min_star_separation = 0.017453292519943295;
  /// Re-initialization rule 1 (large uncertainty): when the predicted attitude 3σ (3·√ of the
  /// largest eigenvalue of the attitude block of P) exceeds this [rad] at a measurement time and
  /// the exposures at that time determine the attitude well (see quest_sigma3_max), the attitude
  /// is re-initialized from QUEST instead of updated. Default 0.05 rad (≈ 2.9°).
  double reinit_sigma3 = 0.05;
  /// An exposure group "determines the attitude well" when QUEST on its stars has a 3σ (largest
  /// eigenvalue of its covariance) ≤ this [rad] and its stars are self-consistent (the χ² of
  /// their residuals at the QUEST attitude is below the χ²(2n−3) quantile of
  /// consistency_probability). Default 0.01 rad.
  double quest_sigma3_max = 0.01;
  /// Probability of the self-consistency test of an exposure group. Default 0.9999.
  double consistency_probability = 0.9999;
  /// Re-initialization rule 2 (divergence): after this many consecutive measurement times at which
  /// every measurement was rejected while the stars at that time determined the attitude well,
  /// the attitude is re-initialized from QUEST at the last of them and the bias covariance is
  /// reset to its prior (the bias estimate is kept). Default 2 (so one bad exposure cannot reset
  /// the filter). ≥ 1.
  std::size_t reinit_after_rejections = 2;
  /// Emit an MekfEpoch after every propagation step (every gyro sample when samples_per_step = 1),
  /// in addition to one per measurement time. Default false.
  bool output_gyro_samples = false;
  /// In-flight calibration: the groups of c estimated as augmented constant states (see the file
  /// comment). Default: none (the plain 6-state filter). The prior of c is mean 0 (the declared
  /// values), σ = CalibrationLayout::prior_sigma(gyro, trackers), independent. The rates given to
  /// add_gyro() must have the declared gyro calibration removed (ω̃_c) and the exposure times the
  /// declared latency (calibration.hpp); the trackers' q_B_S are the declared mountings.
  CalibrationGroups calibration;
};

/// Derived coefficients, computed once from MekfParameters (the χ² thresholds, the gyro mounting).
struct MekfCoefficients {
  double star_gate = 0.0;       ///< χ²(2) quantile of star_gate_probability
  double attitude_gate = 0.0;   ///< χ²(3) quantile of attitude_gate_probability
  double bias_sigma = 0.0;      ///< the bias prior actually used [rad/s]
  /// Rotation matrix of the gyro mounting q_B_G (ω_B = R_B_G ω_G), applied to every gyro sample.
  Eigen::Matrix3d R_B_G = Eigen::Matrix3d::Identity();
  /// exposure_gate[n] = χ²(2n) quantile of exposure_gate_probability, n = 0 … 64 (entry 0 unused).
  std::vector<double> exposure_gate;
  /// consistency[n] = χ²(2n − 3) quantile of consistency_probability, n = 0 … 64 (0, 1 unused).
  std::vector<double> consistency;
  /// Exposure gate for any n (uses the table up to 64).
  double exposure_gate_for(std::size_t n_stars, double probability) const;
};

/// Where the filter is in its life cycle (an explicit status; no NaN flags).
enum class MekfStatus {
  no_data,        ///< nothing received: the clock has not started
  uninitialized,  ///< the clock runs (gyro samples seen) but no attitude is known yet
  initialized,    ///< attitude, bias and P are valid
};

/// The complete state needed to resume a run: set_state(state()) followed by the data after state().t
/// reproduces the original run exactly (samples_per_step = 1; a calibrating filter to rounding, mekf.cpp).
struct MekfState {
  MekfStatus status = MekfStatus::no_data;
  double t = 0.0;                                      ///< [s] time of the estimate
  Quaternion q_I_B = Quaternion::identity();           ///< estimated attitude (unit)
  Eigen::Vector3d bias_B = Eigen::Vector3d::Zero();    ///< estimated bias, body frame [rad/s]
  Matrix6d P = Matrix6d::Zero();                       ///< error-state covariance, SPD when initialized
  /// Product of the error-state transitions since the last measurement epoch (for the smoother).
  Matrix6d Phi_since_epoch = Matrix6d::Identity();
  /// False until the first measurement epoch after (re-)initialization links to a previous one.
  bool has_epoch = false;
  /// Consecutive fully-rejected, well-determined measurement times (re-initialization rule 2).
  std::size_t rejection_streak = 0;
  /// In-flight calibration only (empty otherwise; set_state() requires exactly the layout's sizes
  /// when calibrating): ĉ (n), P_xc = E[[δθ; δb] δcᵀ] (6×n), P_cc (n×n, SPD, and the augmented
  /// [[P, P_xc], [P_xcᵀ, P_cc]] SPD when initialized), and the calibration columns of the
  /// augmented Φ_since_epoch (6×n; its bottom rows are zero). Not part of the state: the rate of
  /// the last gyro sample, which the latency model of an exposure at exactly state().t uses (after
  /// set_state() such an exposure sees the rate of the instance's own last sample, zero if none).
  Eigen::VectorXd c;
  Eigen::MatrixXd P_xc;
  Eigen::MatrixXd P_cc;
  Eigen::MatrixXd Phi_xc_since_epoch;
};

/// What happened to one measurement.
enum class Verdict {
  accepted,                ///< used in an update
  used_for_initialization, ///< used by QUEST to (re-)initialize the attitude
  rejected_star_gate,      ///< NIS above the per-star (or per-quaternion) χ² gate
  rejected_exposure_gate,  ///< the exposure's summed NIS was above the χ²(2n) gate
  rejected_not_initialized,///< no attitude yet and not enough stars to initialize
  rejected_invalid,        ///< non-finite or non-unit vectors, σ ≤ 0, unknown tracker
  rejected_out_of_order,   ///< time before the filter's current time, or before the first gyro sample
  rejected_after_last_gyro,///< still waiting for a gyro sample when finish() was called
};

/// A short human-readable name of a verdict ("accepted", "star gate", …).
const char* to_string(Verdict v);

/// The kind of a measurement.
enum class MeasurementKind { star, tracker_attitude };

/// One processed measurement: the residual at the estimate it was tested against, its NIS and
/// what happened to it. Rejections are also collected in Mekf::rejections().
struct MeasurementRecord {
  double t = 0.0;                       ///< [s]
  MeasurementKind kind = MeasurementKind::star;
  std::size_t tracker = 0;              ///< tracker index
  std::size_t index = 0;                ///< index of the star in its exposure (0 for quaternions)
  std::string star_id;                  ///< catalog identifier of the star (may be empty)
  int dof = 2;                          ///< 2 for stars, 3 for tracker quaternions
  /// First `dof` entries used [rad]: a star's tangent-plane residual (StarResidual::y); a tracker
  /// quaternion's rotation vector in its sensor frame S (TrackerAttitudeResidual::y).
  Eigen::Vector3d residual = Eigen::Vector3d::Zero();
  double sigma = 0.0;                   ///< star: 1σ per axis used [rad]; quaternion: 0
  double nis = 0.0;                     ///< normalized innovation squared (0 when not computed)
  Verdict verdict = Verdict::accepted;
};

/// What a measurement epoch adds when the filter calibrates (MekfEpoch::calibration): the
/// calibration part of the augmented state after and before the update, and of the transition.
/// The augmented transition from the previous measurement epoch is [[Phi, Phi_xc], [0, I]].
struct MekfEpochCalibration {
  Eigen::VectorXd c;          ///< ĉ after the update (units of c)
  Eigen::MatrixXd P_xc;       ///< 6×n, after the update
  Eigen::MatrixXd P_cc;       ///< n×n, after the update
  Eigen::VectorXd c_pred;     ///< before the update
  Eigen::MatrixXd P_xc_pred;  ///< before the update
  Eigen::MatrixXd P_cc_pred;  ///< before the update
  Eigen::MatrixXd Phi_xc;     ///< 6×n: ∂(predicted [δθ; δb] here)/∂δc (zero bottom rows)
};

/// The estimate after a measurement time (kind = measurement) or after a propagation step
/// (kind = gyro). For measurement epochs the predicted state before the update and the
/// error-state transition from the previous measurement epoch are included: the RTS smoother
/// needs exactly these.
struct MekfEpoch {
  // User-provided (not = default), so that the filter's emplace_back() does not zero the whole
  // epoch before the member initializers run (a measurable part of a measurement epoch's cost).
  MekfEpoch() {}
  enum class Kind { measurement, gyro };
  Kind kind = Kind::measurement;
  double t = 0.0;                                     ///< [s]
  Quaternion q_I_B = Quaternion::identity();          ///< estimate after the update, canonical sign
  Eigen::Vector3d bias_B = Eigen::Vector3d::Zero();   ///< [rad/s]
  Matrix6d P = Matrix6d::Zero();                      ///< after the update
  Quaternion q_pred_I_B = Quaternion::identity();     ///< before the update (prediction)
  Eigen::Vector3d bias_pred_B = Eigen::Vector3d::Zero();
  Matrix6d P_pred = Matrix6d::Zero();
  /// Φ from the updated error state of the previous measurement epoch to the predicted error
  /// state of this one (the product of the per-step transitions). Meaningful only when linked.
  Matrix6d Phi = Matrix6d::Identity();
  /// True when Phi links this epoch to the previous measurement epoch. False for the first epoch
  /// and for any epoch at which the attitude was (re-)initialized (the prior was discarded).
  bool linked = false;
  bool reinitialized = false;                         ///< the attitude was (re-)initialized here
  std::vector<MeasurementRecord> records;             ///< every measurement at this time
  /// Measurement epochs of a calibrating filter only (empty otherwise: no cost for the plain
  /// path). P and P_pred above are then the 6×6 [δθ; δb] blocks of the augmented covariance.
  std::optional<MekfEpochCalibration> calibration;
};

/// What an input function did with its argument.
enum class InputStatus {
  processed,    ///< used now (a gyro step, or a measurement processed at its time)
  queued,       ///< a measurement after the current time: waits for the gyro sample covering it
  started,      ///< the first gyro sample: started the clock
  ignored,      ///< a gyro sample not after the current time, or non-finite (nothing changed)
  rejected,     ///< a measurement that cannot be used (logged in rejections())
};

/// The MEKF. Not thread-safe; one instance per data stream.
///
/// Input order: gyro samples in increasing time; measurements in non-decreasing time, each
/// before or after the gyro samples around it (a measurement waits for the gyro sample whose
/// interval contains it). Measurements with the same time stamp form one group (one epoch).
class Mekf {
 public:
  /// Validates the parameters (throws MekfError: negative or non-finite noise or thresholds,
  /// probabilities outside (0, 1), samples_per_step = 0, a tracker with non-unit mounting or
  /// negative σ, non-unit gyro mounting).
  explicit Mekf(MekfParameters parameters);

  const MekfParameters& parameters() const { return params_; }
  const MekfCoefficients& coefficients() const { return coeffs_; }

  /// The resumable state (see MekfState). With samples_per_step > 1 it describes the end of the
  /// last completed step; gyro samples after state().t that are held in an incomplete step and
  /// queued measurements are not part of it (feed them again after set_state()).
  MekfState state() const;
  /// Replaces the state; clears the measurement queue and the coning memory. Throws MekfError for
  /// a non-finite state, non-unit quaternion, or (when initialized) a P that is not symmetric
  /// positive definite.
  void set_state(const MekfState& state);

  /// Initializes from a given attitude and covariance at time t [s] (starts the clock if needed).
  /// bias_B defaults to zero and P_bias to bias_sigma² I. Throws MekfError for invalid input.
  void initialize(double t, const Quaternion& q_I_B, const Eigen::Matrix3d& P_att,
                  const Eigen::Vector3d& bias_B = Eigen::Vector3d::Zero(),
                  const std::optional<Eigen::Matrix3d>& P_bias = std::nullopt);

  /// One gyro sample (mean rate over (t_previous, t] in G).
  InputStatus add_gyro(const GyroSample& sample);
  /// One star exposure (all stars of one tracker at one time).
  InputStatus add_exposure(const StarExposure& exposure);
  /// One tracker-quaternion measurement.
  InputStatus add_attitude(const TrackerAttitude& measurement);
  /// End of data: completes a partial coning step, processes measurements at the current time
  /// and rejects (rejected_after_last_gyro) those still waiting for a later gyro sample.
  void finish();

  /// Epochs produced since the last call (moved out, so memory stays bounded when drained).
  std::vector<MekfEpoch> take_epochs();
  /// Every rejected measurement since construction or the last take_rejections().
  const std::vector<MeasurementRecord>& rejections() const { return rejections_; }
  std::vector<MeasurementRecord> take_rejections();
  /// Measurements waiting for a gyro sample.
  std::size_t queued() const { return queue_.size(); }

  /// Whether the filter calibrates (MekfParameters::calibration.any()).
  bool calibrating() const { return calibrating_; }
  /// The current calibration estimate: x = ĉ, covariance = P_cc, the prior σ and the layout.
  /// Without calibration: an empty estimate (layout.size() == 0).
  CalibrationEstimate calibration() const;

 private:
  struct Pending {
    double t = 0.0;
    std::optional<StarExposure> exposure;
    std::optional<TrackerAttitude> attitude;
  };

  void propagate_to(double t, const Eigen::Vector3d& omega_G);
  void flush_step();
  void covariance_step(const Eigen::Vector3d& omega_hat_B, double dt);
  // The calibration part of one propagation step (mekf.cpp; only when calibrating): called by
  // covariance_step() after the 6×6 step, with that step's blocks.
  void calibration_step(const ErrorTransitionBlocks& tr, const Eigen::Vector3d& omega_hat_B);
  // After every measurement epoch: A(k̂)⁻¹ into rate_matrix_ and ĉ's mountings into trackers_cal_.
  void refresh_calibration();
  const std::vector<StarTracker>& quest_trackers() const { return calibrating_ ? trackers_cal_ : params_.trackers; }
  void process_queue_until(double t, const Eigen::Vector3d& omega_G);

  // One measurement group (every measurement with one time stamp), processed at state_.t, which
  // equals that time stamp. process_group() runs the steps below in this order; each step works
  // on the Group (defined in mekf.cpp: the records, the usable stars and tracker quaternions, the
  // epoch being built, and QUEST on the group's stars, computed at most once).
  struct Group;
  void process_group(std::span<const Pending> group);
  /// Validation: gives every measurement a MeasurementRecord, in input order (verdict accepted or
  /// rejected_invalid), and collects the usable stars (rotated into B, σ defaulted from their
  /// tracker) and tracker quaternions (in B, with the noise covariance rotated into B). Changes no
  /// state. Precondition: state_.t is the group's time; g is empty.
  void validate_group(std::span<const Pending> group, Group& g) const;
  /// First initialization, for a filter that is not initialized: from QUEST on the group's stars,
  /// else from the first usable tracker quaternion (the others are then updates). Sets the
  /// attitude, bias 0, P (attitude block from the measurement, bias block bias_sigma² I) and the
  /// epoch's prediction; the stars used are not updated with again. Returns false when neither is
  /// possible: then every record has been logged (accepted ones as rejected_not_initialized) and
  /// the group is finished. Precondition: the group has a usable star or tracker quaternion.
  bool initialize_from_group(Group& g);
  /// For an initialized filter: the prediction before the update (state, P, Φ since the previous
  /// epoch, linked) into the epoch.
  void record_prediction(Group& g) const;
  void record_calibration_prediction(Group& g) const;
  /// Re-initialization rule 1 (MekfParameters::reinit_sigma3): when the predicted attitude 3σ is
  /// above the limit and the group's stars determine the attitude well, the attitude and its
  /// covariance are replaced by QUEST's (bias, bias covariance kept, cross-covariance zero) and
  /// the stars are not updated with. Precondition: initialized, record_prediction() done.
  void reinitialize_if_uncertain(Group& g);
  /// Sequential star updates, exposure by exposure, each on a tentative copy of the state so that
  /// the exposure gate can undo it: per-star χ²(2) gate, Joseph form, reset after every accepted
  /// star; the records get the residual, NIS and verdict. Precondition: initialized.
  void update_with_stars(Group& g);
  /// Tracker-quaternion updates (tracker_attitude_residual, χ²(3) gate, Joseph form), in input
  /// order, after the stars, each relinearized at the estimate the previous one left.
  /// Precondition: initialized.
  void update_with_attitudes(Group& g);
  /// Re-initialization rule 2 (MekfParameters::reinit_after_rejections): counts groups in which
  /// every tested measurement was rejected while the stars determine the attitude well, and at
  /// the limit restarts the attitude from QUEST with the bias covariance reset to its prior. Any
  /// accepted measurement resets the count. Precondition: the updates are done.
  void reinitialize_if_diverged(Group& g);
  /// Completes the epoch with the updated state, starts a new Φ_since_epoch, logs every record
  /// (rejections also into rejections_) and appends the epoch to epochs_. Last step.
  void emit_measurement_epoch(Group& g);
  /// update_with_stars / update_with_attitudes over the augmented state (calibrating only).
  void update_with_stars_calibrated(Group& g);
  void update_with_attitudes_calibrated(Group& g);
  /// After a first QUEST initialization of a calibrating filter: the dependence of the QUEST
  /// attitude on δc into P and P_xc (mekf.cpp).
  void correlate_quest_with_calibration(const Group& g, const std::vector<bool>& outlier);

  void log_rejection(MeasurementRecord record, std::vector<MeasurementRecord>* epoch_records);
  void reject_pending(const Pending& p, Verdict verdict);
  void emit_gyro_epoch();

  MekfParameters params_;
  MekfCoefficients coeffs_;
  MekfState state_;
  // Φ_since_epoch is kept here, transposed (the per-sample product vectorizes better that way);
  // state_.Phi_since_epoch is stale and state() fills it in.
  Matrix6d phi_T_ = Matrix6d::Identity();
  // The bottom rows of Φ_since_epoch are exactly [0 I]. Propagation never changes those rows, so
  // this is decided where the matrix is set: in set_state() and at measurement epochs.
  bool phi_bottom_is_0_I_ = true;
  double t_last_gyro_ = 0.0;       // time of the last gyro sample used (≥ state_.t)
  ConingIntegrator coning_;        // samples_per_step > 1: the step in progress since state_.t
  std::vector<Pending> queue_;     // measurements after t_last_gyro_, in time order
  std::vector<MekfEpoch> epochs_;
  std::vector<MeasurementRecord> rejections_;
  // The matrix of the corrected body rate ω̂_B = rate_matrix_ ω − b̂: R_B_G, or R_B_G A(k̂)⁻¹ when
  // the gyro is calibrated (exactly coeffs_.R_B_G otherwise, so the plain path is unchanged).
  Eigen::Matrix3d rate_matrix_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d last_omega_G_ = Eigen::Vector3d::Zero();  // rate of the last gyro sample used
  // In-flight calibration (empty unless calibrating_).
  bool calibrating_ = false;
  CalibrationLayout cal_layout_;
  Eigen::VectorXd cal_prior_sigma_;
  std::vector<StarTracker> trackers_cal_;  // trackers with the mountings q_B_S ⊗ Exp(δ̂_S)
  Eigen::MatrixXd cal_scratch_;            // 6×n, propagation workspace

  // Working storage of the measurement path (mekf.cpp: the group's usable stars and their
  // precomputed terms, recycled queue entries), kept between calls so that a measurement epoch
  // allocates nothing but its output. It holds no state: a copy of the filter starts with an
  // empty one, and it is created at first use.
  struct Workspace;
  class WorkspaceHandle {
   public:
    WorkspaceHandle() = default;
    WorkspaceHandle(const WorkspaceHandle&) {}
    WorkspaceHandle(WorkspaceHandle&& other) noexcept : p_(std::exchange(other.p_, nullptr)) {}
    WorkspaceHandle& operator=(const WorkspaceHandle&) { return *this; }
    WorkspaceHandle& operator=(WorkspaceHandle&& other) noexcept {
      std::swap(p_, other.p_);
      return *this;
    }
    ~WorkspaceHandle();
    Workspace& get();

   private:
    Workspace* p_ = nullptr;
  };
  WorkspaceHandle workspace_;
};

}  // namespace hamilton
