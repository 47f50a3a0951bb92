// hamilton — measurement value types shared by every estimator and by the dataset layer.
//
// The estimators never know where data came from: `datasets` converts files into these types and
// results back into files. Frames follow docs/conventions.md: B body, G gyro package, S star
// tracker, I the inertial reference of the catalog. Units are SI (s, rad, rad/s).
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/estimation/calibration.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

namespace hamilton {

/// One gyro sample: the mean angular rate of the gyro frame G relative to I over the interval
/// (t_previous, t], in G components [rad/s] (equivalently the delta-angle divided by the interval).
/// The first sample of a record only marks where the data starts: its rate applies to nothing.
struct GyroSample {
  double t = 0.0;                                    ///< [s] since the dataset epoch
  Eigen::Vector3d omega_G = Eigen::Vector3d::Zero();  ///< [rad/s]
};

/// Gyro package description and noise model: ω_meas = (I + K) ω_true + b + η_v, ḃ = η_u
/// (calibration.hpp; K is `calibration`, zero unless the dataset declares it).
struct GyroModel {
  Quaternion q_B_G = Quaternion::identity();  ///< mounting: G-components → B-components
  double arw = 0.0;                           ///< σ_v, angle random walk [rad/s^½]
  double rrw = 0.0;                           ///< σ_u, rate random walk [rad/s^{3/2}]
  std::optional<double> bias_sigma;           ///< 1σ prior of each bias component [rad/s]
  /// Known scale factor and misalignment (dataset.json gyro.scale_factor, gyro.misalignment).
  /// The program applies it to each rate before any estimator sees it (apply_known_calibration;
  /// the estimators take rates as given). Default zero:
  /// an ideal gyro, the rates used as read.
  GyroCalibration calibration = {};
  /// Prior σ of K for in-flight calibration, centred on `calibration` (dataset.json
  /// gyro.sigma_scale_factor, gyro.sigma_misalignment; defaults 1000 ppm). Unused otherwise.
  GyroCalibrationPrior calibration_prior = {};
};

/// One star tracker: identifier, mounting, default per-axis line-of-sight noise, time-tag latency.
struct StarTracker {
  std::string id;                             ///< matches the `tracker` column of stars.csv
  /// Declared mounting: S-components → B-components. The true one is q_B_S ⊗ Exp(δ_S) with δ_S
  /// unknown (zero unless an estimator calibrates it).
  Quaternion q_B_S = Quaternion::identity();
  double sigma = 0.0;                         ///< default 1σ per-axis line-of-sight noise [rad]
  /// Known latency [s] (dataset.json star_trackers[].latency): the t of this tracker's rows is the
  /// true mid-exposure time plus latency. The program gives every estimator true_time(t, latency)
  /// (apply_known_latency; the estimators take times as given). Default 0: the rows' t is the
  /// true time.
  double latency = 0.0;
  /// Prior σ of δ_S and of the latency for in-flight calibration, centred on δ_S = 0 and on
  /// `latency` (dataset.json star_trackers[].sigma_alignment, sigma_latency; defaults 0.1°, 0.1 s).
  TrackerCalibrationPrior calibration_prior = {};
  /// Default 1σ per sensor axis [rad] of this tracker's attitude solutions (TrackerAttitude) whose
  /// rows give none (dataset.json star_trackers[].attitude_sigma: [σx, σy, σz], z the boresight).
  /// Zero when not declared; every component > 0 when declared.
  Eigen::Vector3d attitude_sigma = Eigen::Vector3d::Zero();
};

/// One identified star in one exposure: the measured line of sight and the catalog direction.
/// Model: b_S = transform(q_I_B ⊗ q_B_S, r_I) + noise (tangent-plane, σ per axis).
struct StarObservation {
  Eigen::Vector3d b_S = Eigen::Vector3d::UnitZ();  ///< measured unit vector, tracker frame
  Eigen::Vector3d r_I = Eigen::Vector3d::UnitZ();  ///< catalog unit vector at the observation epoch
  double sigma = 0.0;                              ///< 1σ per-axis noise [rad] (tracker default if not given)
  std::string star_id;                             ///< catalog identifier; empty when unknown
};

/// All stars one tracker saw at one time.
struct StarExposure {
  double t = 0.0;                   ///< [s] since the dataset epoch
  std::size_t tracker = 0;          ///< index into the list of StarTracker
  std::vector<StarObservation> stars;
};

/// One attitude solution of a star tracker that solves its own attitude (the dataset's
/// tracker_attitudes.csv, a tracker in "attitude" output mode, or an AEM used as a measurement).
/// Model: q_I_S = q_true_I_S ⊗ Exp(v_S), v_S ~ N(0, cov_S): the noise is a rotation vector in the
/// sensor frame S, full angle [rad]; z_S is the boresight, so the roll about it is typically the
/// largest σ. The sign of q_I_S carries no information (q ≡ −q). In B this is
/// q_I_B,meas = q_I_S ⊗ q_B_S* = q_true_I_B ⊗ Exp(R_B_S v_S).
struct TrackerAttitude {
  double t = 0.0;                                         ///< [s] since the dataset epoch
  std::size_t tracker = 0;                                ///< index into the list of StarTracker
  Quaternion q_I_S = Quaternion::identity();              ///< measured attitude of S in I (unit)
  Eigen::Matrix3d cov_S = Eigen::Matrix3d::Identity();    ///< covariance of v_S [rad²], SPD
};

/// A reference attitude sample (simulated truth or an external definitive attitude).
struct AttitudeSample {
  double t = 0.0;                             ///< [s] since the dataset epoch
  Quaternion q_I_B = Quaternion::identity();  ///< attitude of B in I
  std::optional<Eigen::Vector3d> bias_B;      ///< gyro bias, body frame [rad/s], when known
};

}  // namespace hamilton
