#include "batch/preintegration.hpp"

#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>

#include <algorithm>
#include <iterator>
#include <cmath>
#include <string>

namespace hamilton::batch::detail {

Quaternion PreintegratedRotation::corrected(const Eigen::Vector3d& bias_B) const {
  return boxplus(delta_q, Eigen::Vector3d(J_dtheta_b * (bias_B - bias_lin_B)));
}

RotationPreintegrator::RotationPreintegrator(double t_i, const Eigen::Vector3d& bias_lin_B, double arw)
    : arw_(arw) {
  if (!std::isfinite(t_i)) throw PreintegrationError("preintegration: the start epoch must be finite");
  if (!bias_lin_B.allFinite()) throw PreintegrationError("preintegration: the bias linearization point must be finite");
  if (!(std::isfinite(arw) && arw >= 0.0)) {
    throw PreintegrationError("preintegration: the angle random walk must be finite and >= 0");
  }
  out_.t_i = t_i;
  out_.t_j = t_i;
  out_.bias_lin_B = bias_lin_B;
}

void RotationPreintegrator::add(const Eigen::Vector3d& omega_meas_B, double dt, double sample_dt) {
  if (!(std::isfinite(dt) && dt > 0.0)) throw PreintegrationError("preintegration: a sub-interval must be > 0 s");
  if (!(std::isfinite(sample_dt) && sample_dt >= dt)) {
    throw PreintegrationError("preintegration: a sub-interval cannot be longer than its sample's interval");
  }
  if (!omega_meas_B.allFinite()) throw PreintegrationError("preintegration: gyro rates must be finite");
  const Eigen::Vector3d phi = (omega_meas_B - out_.bias_lin_B) * dt;
  const Quaternion dq = Exp(phi);
  const Eigen::Matrix3d dR_T = to_rotation_matrix(dq).transpose();
  const Eigen::Matrix3d Jr = right_jacobian(phi);
  // Both recursions move the accumulated quantity into the body frame at the end of the step
  // (the ΔR_kᵀ factor) before the new step's own contribution is added.
  // The sample's rate error has variance σ_v²/sample_dt and acts over dt: variance σ_v² dt²/sample_dt.
  const double noise = arw_ * arw_ * dt * (dt / sample_dt);
  out_.covariance = dR_T * out_.covariance * dR_T.transpose() + noise * (Jr * Jr.transpose());
  out_.covariance = 0.5 * (out_.covariance + out_.covariance.transpose()).eval();
  out_.J_dtheta_b = dR_T * out_.J_dtheta_b - dt * Jr;
  out_.delta_q = (out_.delta_q * dq).normalized();
  elapsed_ += dt;
  out_.t_j = out_.t_i + elapsed_;
  ++out_.intervals;
}

PreintegratedRotation preintegrate_gyro(std::span<const GyroSample> samples, double t_i, double t_j,
                                        const Eigen::Vector3d& bias_lin_B, const GyroModel& gyro) {
  if (!(std::isfinite(t_i) && std::isfinite(t_j) && t_j > t_i)) {
    throw PreintegrationError("preintegrate_gyro: need finite epochs with t_j > t_i (got " + std::to_string(t_i) +
                              ", " + std::to_string(t_j) + ")");
  }
  if (!gyro.q_B_G.is_unit(1e-9)) throw PreintegrationError("preintegrate_gyro: the gyro mounting q_B_G must be unit");
  const auto by_time = [](const GyroSample& s, double t) { return s.t < t; };
  // First row whose time stamp is after t_i: its interval (t_{k−1}, t_k] contains t_i.
  const auto first = std::upper_bound(samples.begin(), samples.end(), t_i,
                                      [](double t, const GyroSample& s) { return t < s.t; });
  // First row whose time stamp is at or after t_j: it ends the last sub-interval.
  const auto last = std::lower_bound(samples.begin(), samples.end(), t_j, by_time);
  if (first == samples.begin() || last == samples.end() || last < first) {
    throw PreintegrationError("preintegrate_gyro: the gyro samples do not cover (" + std::to_string(t_i) + ", " +
                              std::to_string(t_j) + "]: need a row at or before t_i and one at or after t_j");
  }
  // The binary searches assumed sorted stamps; verify it over the rows actually used.
  for (auto it = first; it <= last; ++it) {
    if (!(std::isfinite(it->t) && it->t > std::prev(it)->t)) {
      throw PreintegrationError("preintegrate_gyro: gyro time stamps must be finite and strictly increasing (at t = " +
                                std::to_string(it->t) + ")");
    }
  }
  RotationPreintegrator pre(t_i, bias_lin_B, gyro.arw);
  for (auto it = first; it <= last; ++it) {
    const double start = std::max(std::prev(it)->t, t_i);
    const double end = std::min(it->t, t_j);
    pre.add(rotate(gyro.q_B_G, it->omega_G), end - start, it->t - std::prev(it)->t);
  }
  PreintegratedRotation out = pre.result();
  // t_i + Σ dt can differ from t_j by rounding; the epochs are the caller's.
  out.t_j = t_j;
  return out;
}

}  // namespace hamilton::batch::detail
