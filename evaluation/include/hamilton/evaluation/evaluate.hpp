// hamilton — accuracy evaluation of an estimate against a reference attitude (truth.csv).
//
// Error definition (the estimators' error state, docs/conventions.md): at each estimate time,
//   δθ = boxminus(q_true, q_est), i.e. q_true = q_est ⊗ Exp(δθ), body frame, full angle [rad];
//   δb = b_true − b_est [rad/s].
// The truth is interpolated to the estimate time by slerp between the bracketing truth samples
// (exact at coinciding times). NEES uses the full 3×3 attitude covariance when the estimate file
// carries the optional columns cov_att_xy, cov_att_xz, cov_att_yz [rad²] (io::EstimateRow::
// cov_att_offdiag), otherwise the diagonal.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <filesystem>
#include <functional>
#include <optional>
#include <vector>

namespace hamilton::evaluation {

/// One compared sample.
struct EvaluationPoint {
  double t = 0.0;
  Eigen::Vector3d dtheta_B = Eigen::Vector3d::Zero();   ///< attitude error, body frame [rad]
  Eigen::Vector3d sigma_att = Eigen::Vector3d::Zero();  ///< the estimate's 1σ [rad]
  std::optional<Eigen::Vector3d> bias_error_B;          ///< b_true − b_est [rad/s], when truth has bias
  Eigen::Vector3d sigma_bias_B = Eigen::Vector3d::Zero(); ///< the estimate's 1σ of the bias [rad/s]
  double nees_att = 0.0;                                ///< δθᵀ P⁻¹ δθ (3 dof)
};

/// Summary statistics. Angles in arcseconds, bias in degrees per hour (the units of gyro data sheets).
struct EvaluationSummary {
  std::size_t samples = 0;
  std::size_t skipped_outside_truth = 0;  ///< estimate times outside the truth's time span
  double rms_angle_arcsec = 0.0;          ///< RMS of |δθ|
  double max_angle_arcsec = 0.0;
  Eigen::Vector3d rms_axis_arcsec = Eigen::Vector3d::Zero();
  Eigen::Vector3d mean_sigma_axis_arcsec = Eigen::Vector3d::Zero();  ///< RMS of the reported σ
  Eigen::Vector3d inside_3sigma_fraction = Eigen::Vector3d::Zero();  ///< per axis, |δθ_i| ≤ 3σ_i
  double mean_nees_att = 0.0;             ///< ideally 3
  double nees_interval_low = 0.0;         ///< 95% interval of the mean NEES for independent samples
  double nees_interval_high = 0.0;
  bool full_covariance = false;           ///< NEES used the off-diagonal columns
  std::optional<double> rms_bias_error_deg_per_h;
  std::optional<Eigen::Vector3d> rms_bias_axis_deg_per_h;
  std::optional<double> max_bias_error_deg_per_h;
};

/// Two-sided (1 − alpha) interval of mean NEES = χ²(n·dof)/n (Wilson–Hilferty approximation of
/// the χ² quantiles; accurate to < 1% for n·dof ≥ 10).
std::pair<double, double> mean_nees_interval(std::size_t n, int dof, double alpha = 0.05);

/// Compares an estimate file with truth.csv, streaming both (memory does not grow with length).
/// `on_point` (optional) receives every compared sample, e.g. for plots. Throws InputError for bad
/// files and when no estimate time lies within the truth's span.
EvaluationSummary evaluate_estimate(const std::filesystem::path& truth_csv, const std::filesystem::path& estimate_csv,
                                    const std::function<void(const EvaluationPoint&)>& on_point = {});

}  // namespace hamilton::evaluation
