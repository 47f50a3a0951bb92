#include <hamilton/estimation/calibration.hpp>

#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/LU>

namespace hamilton {

Eigen::Matrix3d GyroCalibration::K() const {
  Eigen::Matrix3d k = misalignment;
  k.diagonal() += scale_factor;
  return k;
}

bool GyroCalibration::is_zero() const {
  return (scale_factor.array() == 0.0).all() && (misalignment.array() == 0.0).all();
}

Eigen::Matrix3d correction_matrix(const GyroCalibration& calibration) {
  if (calibration.is_zero()) return Eigen::Matrix3d::Identity();
  return (Eigen::Matrix3d::Identity() + calibration.K()).inverse();
}

Eigen::Vector3d corrected_rate(const GyroCalibration& calibration, const Eigen::Vector3d& omega_measured_G) {
  // An ideal gyro must leave a rate bit for bit as read (even the sign of a zero), so that a
  // dataset without calibration keys gives exactly the estimates it gave before they existed.
  if (calibration.is_zero()) return omega_measured_G;
  return correction_matrix(calibration) * omega_measured_G;
}

Quaternion calibrated_mounting(const Quaternion& q_B_S_nominal, const Eigen::Vector3d& delta_S) {
  return boxplus(q_B_S_nominal, delta_S);
}

double true_time(double t_tagged, double latency) { return t_tagged - latency; }

double tagged_time(double t_true, double latency) { return t_true + latency; }

void apply_known_calibration(const GyroCalibration& calibration, GyroSample& sample) {
  sample.omega_G = corrected_rate(calibration, sample.omega_G);
}

void apply_known_latency(double latency, StarExposure& exposure) { exposure.t = true_time(exposure.t, latency); }

}  // namespace hamilton
