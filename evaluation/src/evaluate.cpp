#include <hamilton/evaluation/evaluate.hpp>

#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/input_error.hpp>

#include <Eigen/Cholesky>

#include <algorithm>
#include <cmath>

namespace hamilton::evaluation {

namespace {

constexpr double kArcsecPerRad = 180.0 / M_PI * 3600.0;
constexpr double kDegPerHourPerRadPerSec = 180.0 / M_PI * 3600.0;

double chi2_quantile_wilson_hilferty(double k, double z) {
  const double a = 2.0 / (9.0 * k);
  const double c = 1.0 - a + z * std::sqrt(a);
  return k * c * c * c;
}

}  // namespace

std::pair<double, double> mean_nees_interval(std::size_t n, int dof, double alpha) {
  const double k = static_cast<double>(n) * dof;
  if (k <= 0) return {0.0, 0.0};
  // Standard normal quantile for 1 − alpha/2 by a rational approximation (Abramowitz & Stegun 26.2.23).
  const double p = alpha / 2.0;
  const double t = std::sqrt(-2.0 * std::log(p));
  const double z = t - (2.515517 + 0.802853 * t + 0.010328 * t * t) / (1.0 + 1.432788 * t + 0.189269 * t * t +
                                                                        0.001308 * t * t * t);
  return {chi2_quantile_wilson_hilferty(k, -z) / static_cast<double>(n),
          chi2_quantile_wilson_hilferty(k, z) / static_cast<double>(n)};
}

EvaluationSummary evaluate_estimate(const std::filesystem::path& truth_csv, const std::filesystem::path& estimate_csv,
                                    const std::function<void(const EvaluationPoint&)>& on_point) {
  io::TruthReader truth(truth_csv);
  io::EstimateReader estimate(estimate_csv);

  EvaluationSummary s;
  s.full_covariance = estimate.has_cov_att_offdiag();
  AttitudeSample before, after;
  // before's bias as a plain flag and vector: g++ 12 -O3 reports a false maybe-uninitialized for
  // arithmetic on a copied optional<Eigen::Vector3d>.
  bool before_has_bias = false;
  Eigen::Vector3d before_bias = Eigen::Vector3d::Zero();
  bool have_before = false, have_after = truth.next(after);
  double sum_angle2 = 0, sum_nees = 0;
  Eigen::Vector3d sum_axis2 = Eigen::Vector3d::Zero(), sum_sigma2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d inside = Eigen::Vector3d::Zero(), sum_bias2 = Eigen::Vector3d::Zero();
  double max_bias = 0;
  bool bias_known = truth.has_bias();

  io::EstimateRow row;
  while (estimate.next(row)) {
    // Advance the truth so that before.t ≤ row.t ≤ after.t.
    while (have_after && after.t < row.t) {
      before = after;
      before_has_bias = after.bias_B.has_value();
      if (before_has_bias) before_bias = *after.bias_B;
      have_before = true;
      have_after = truth.next(after);
    }
    // A plain flag and vector rather than std::optional: g++ 12 reports a false maybe-uninitialized
    // for optional<Eigen::Vector3d> here.
    Quaternion ref_q = Quaternion::identity();
    bool ref_has_bias = false;
    Eigen::Vector3d ref_bias = Eigen::Vector3d::Zero();
    if (have_after && after.t == row.t) {
      ref_q = after.q_I_B;
      if (after.bias_B) {
        ref_has_bias = true;
        ref_bias = *after.bias_B;
      }
    } else if (have_before && have_after) {
      const double f = (row.t - before.t) / (after.t - before.t);
      ref_q = slerp(before.q_I_B, after.q_I_B, f);
      if (before_has_bias && after.bias_B) {
        ref_has_bias = true;
        ref_bias = (1 - f) * before_bias + f * *after.bias_B;
      }
    } else {
      ++s.skipped_outside_truth;
      continue;
    }

    EvaluationPoint p;
    p.t = row.t;
    p.dtheta_B = boxminus(ref_q, row.q_I_B);
    p.sigma_att = row.sigma_att;
    p.sigma_bias_B = row.sigma_bias_B;
    Eigen::Matrix3d P = row.sigma_att.cwiseAbs2().asDiagonal();
    if (row.cov_att_offdiag) {
      const Eigen::Vector3d& c = *row.cov_att_offdiag;  // (xy, xz, yz)
      P(0, 1) = P(1, 0) = c.x();
      P(0, 2) = P(2, 0) = c.y();
      P(1, 2) = P(2, 1) = c.z();
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(P);
    if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || ldlt.vectorD().minCoeff() <= 0) {
      throw InputError(estimate_csv.string(), estimate.line(), "attitude covariance is not positive definite");
    }
    p.nees_att = p.dtheta_B.dot(ldlt.solve(p.dtheta_B));
    if (ref_has_bias) {
      p.bias_error_B = ref_bias - row.bias_B;
    } else {
      bias_known = false;
    }

    ++s.samples;
    const double angle = p.dtheta_B.norm();
    sum_angle2 += angle * angle;
    s.max_angle_arcsec = std::max(s.max_angle_arcsec, angle * kArcsecPerRad);
    sum_axis2 += p.dtheta_B.cwiseAbs2();
    sum_sigma2 += p.sigma_att.cwiseAbs2();
    for (int i = 0; i < 3; ++i) inside[i] += std::abs(p.dtheta_B[i]) <= 3 * p.sigma_att[i] ? 1 : 0;
    sum_nees += p.nees_att;
    if (p.bias_error_B) {
      sum_bias2 += p.bias_error_B->cwiseAbs2();
      max_bias = std::max(max_bias, p.bias_error_B->norm());
    }
    if (on_point) on_point(p);
  }
  if (s.samples == 0) {
    throw InputError(estimate_csv.string(), 0, "no estimate time lies within the time span of " + truth_csv.string());
  }
  const double n = static_cast<double>(s.samples);
  s.rms_angle_arcsec = std::sqrt(sum_angle2 / n) * kArcsecPerRad;
  s.rms_axis_arcsec = (sum_axis2 / n).cwiseSqrt() * kArcsecPerRad;
  s.mean_sigma_axis_arcsec = (sum_sigma2 / n).cwiseSqrt() * kArcsecPerRad;
  s.inside_3sigma_fraction = inside / n;
  s.mean_nees_att = sum_nees / n;
  std::tie(s.nees_interval_low, s.nees_interval_high) = mean_nees_interval(s.samples, 3);
  if (bias_known) {
    s.rms_bias_axis_deg_per_h = (sum_bias2 / n).cwiseSqrt() * kDegPerHourPerRadPerSec;
    s.rms_bias_error_deg_per_h = std::sqrt(sum_bias2.sum() / n) * kDegPerHourPerRadPerSec;
    s.max_bias_error_deg_per_h = max_bias * kDegPerHourPerRadPerSec;
  }
  return s;
}

}  // namespace hamilton::evaluation
