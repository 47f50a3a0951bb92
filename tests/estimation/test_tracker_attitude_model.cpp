// The tracker-attitude measurement model of models.hpp (tracker_attitude_residual and its
// calibrated twin): the residual is the noise at the truth, the analytic Jacobians are the central
// differences of the residual on the core's ⊞ (and on δ_S, dL), and the sign of the measured
// quaternion never matters.
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/models.hpp>

#include <gtest/gtest.h>

#include "testing/random.hpp"

namespace hamilton {
namespace {

using testing::numeric_jacobian;
using testing::Rng;

TrackerAttitude make_measurement(const Quaternion& q_I_S, Rng& rng) {
  TrackerAttitude m;
  m.t = 1.0;
  m.tracker = 0;
  m.q_I_S = q_I_S;
  const Eigen::Vector3d sigma(2e-5, 3e-5, 2e-4);
  const Eigen::Matrix3d Rot = to_rotation_matrix(rng.rotation());
  m.cov_S = Rot * sigma.array().square().matrix().asDiagonal() * Rot.transpose();
  return m;
}

TEST(TrackerAttitudeResidual, IsTheNoiseAtTheTruth) {
  Rng rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const Quaternion q_I_B = rng.rotation();
    const Quaternion q_B_S = rng.rotation();
    const Eigen::Vector3d v = rng.gaussian(0.3);  // large on purpose: exact, not first order
    TrackerAttitude m = make_measurement(q_I_B * q_B_S * Exp(v), rng);
    const TrackerAttitudeResidual r = tracker_attitude_residual(q_I_B, q_B_S, m);
    EXPECT_LT((r.y - v).norm(), 1e-12 * (1.0 + v.norm())) << trial;
    EXPECT_LT((r.R - m.cov_S).norm(), 1e-15);
  }
}

TEST(TrackerAttitudeResidual, SignOfTheMeasuredQuaternionNeverMatters) {
  Rng rng(12);
  for (int trial = 0; trial < testing::kRandomTrials; ++trial) {
    const Quaternion q_I_B = rng.rotation();
    const Quaternion q_B_S = rng.rotation();
    // Some residuals near π, where the short way and the long way are close.
    const double scale = trial % 4 == 0 ? 3.1 : 0.2;
    const Eigen::Vector3d v = rng.unit_vector() * rng.uniform(0.0, scale);
    TrackerAttitude m = make_measurement(q_I_B * q_B_S * Exp(v), rng);
    TrackerAttitude neg = m;
    neg.q_I_S = Quaternion::from_xyzw(-m.q_I_S.x(), -m.q_I_S.y(), -m.q_I_S.z(), -m.q_I_S.w());
    const TrackerAttitudeResidual a = tracker_attitude_residual(q_I_B, q_B_S, m);
    const TrackerAttitudeResidual b = tracker_attitude_residual(q_I_B, q_B_S, neg);
    EXPECT_EQ(a.y, b.y) << trial;
    EXPECT_EQ(a.H, b.H) << trial;
    EXPECT_LE(a.y.norm(), M_PI + 1e-12);
    // The estimate's sign does not matter either (to rounding: the product changes sign).
    const Quaternion q_neg = Quaternion::from_xyzw(-q_I_B.x(), -q_I_B.y(), -q_I_B.z(), -q_I_B.w());
    const TrackerAttitudeResidual c = tracker_attitude_residual(q_neg, q_B_S, m);
    EXPECT_LT((a.y - c.y).norm(), 1e-12) << trial;
    const CalibratedTrackerAttitudeResidual d = calibrated_tracker_attitude_residual(
        q_I_B, q_B_S, Eigen::Vector3d(1e-3, -2e-3, 5e-4), 0.02, Eigen::Vector3d(0.01, 0.02, -0.03), m);
    const CalibratedTrackerAttitudeResidual e = calibrated_tracker_attitude_residual(
        q_I_B, q_B_S, Eigen::Vector3d(1e-3, -2e-3, 5e-4), 0.02, Eigen::Vector3d(0.01, 0.02, -0.03), neg);
    EXPECT_EQ(d.y, e.y) << trial;
  }
}

TEST(TrackerAttitudeResidual, JacobianIsTheCentralDifferenceOnBoxplus) {
  Rng rng(13);
  for (int trial = 0; trial < 200; ++trial) {
    const Quaternion q_I_B = rng.rotation();
    const Quaternion q_B_S = rng.rotation();
    // Residuals up to ~1 rad: the J_l⁻¹(y) factor is tested where it differs from I.
    TrackerAttitude m = make_measurement(q_I_B * q_B_S * Exp(rng.gaussian(0.5)), rng);
    const TrackerAttitudeResidual r = tracker_attitude_residual(q_I_B, q_B_S, m);
    // y(q ⊞ δθ) = y − H δθ + O(δθ²).
    const auto f = [&](const Eigen::Vector3d& d) {
      return tracker_attitude_residual(boxplus(q_I_B, d), q_B_S, m).y;
    };
    const Eigen::Matrix3d H_num = -numeric_jacobian<3, 3>(f, Eigen::Vector3d::Zero(), 1e-6);
    EXPECT_LT((r.H - H_num).norm(), 1e-7) << trial << "\n" << r.H << "\n" << H_num;
  }
}

TEST(CalibratedTrackerAttitudeResidual, JacobiansAreTheCentralDifferences) {
  Rng rng(14);
  for (int trial = 0; trial < 200; ++trial) {
    const Quaternion q_I_B = rng.rotation();
    const Quaternion q_B_S = rng.rotation();
    const Eigen::Vector3d delta_S = rng.gaussian(0.05);
    const double dL = rng.uniform(-0.5, 0.5);
    const Eigen::Vector3d omega_B = rng.gaussian(0.1);
    TrackerAttitude m = make_measurement(q_I_B * q_B_S * Exp(rng.gaussian(0.5)), rng);
    const CalibratedTrackerAttitudeResidual r =
        calibrated_tracker_attitude_residual(q_I_B, q_B_S, delta_S, dL, omega_B, m);
    const auto f_theta = [&](const Eigen::Vector3d& d) {
      return calibrated_tracker_attitude_residual(boxplus(q_I_B, d), q_B_S, delta_S, dL, omega_B, m).y;
    };
    const auto f_S = [&](const Eigen::Vector3d& d) {
      return calibrated_tracker_attitude_residual(q_I_B, q_B_S, delta_S + d, dL, omega_B, m).y;
    };
    const auto f_L = [&](const Eigen::Matrix<double, 1, 1>& d) {
      return calibrated_tracker_attitude_residual(q_I_B, q_B_S, delta_S, dL + d[0], omega_B, m).y;
    };
    const Eigen::Matrix3d Ht = -numeric_jacobian<3, 3>(f_theta, Eigen::Vector3d::Zero());
    const Eigen::Matrix3d HS = -numeric_jacobian<3, 3>(f_S, Eigen::Vector3d::Zero());
    const Eigen::Vector3d HL = -numeric_jacobian<3, 1>(f_L, Eigen::Matrix<double, 1, 1>::Zero());
    EXPECT_LT((r.H_theta - Ht).norm(), 1e-7) << trial;
    EXPECT_LT((r.H_S - HS).norm(), 1e-7) << trial;
    EXPECT_LT((r.H_L - HL).norm(), 1e-8) << trial;
  }
}

TEST(CalibratedTrackerAttitudeResidual, IsThePlainOneBitForBitAtZeroCalibration) {
  Rng rng(15);
  for (int trial = 0; trial < 100; ++trial) {
    const Quaternion q_I_B = rng.rotation();
    const Quaternion q_B_S = rng.rotation();
    TrackerAttitude m = make_measurement(q_I_B * q_B_S * Exp(rng.gaussian(1e-4)), rng);
    const TrackerAttitudeResidual p = tracker_attitude_residual(q_I_B, q_B_S, m);
    const CalibratedTrackerAttitudeResidual c =
        calibrated_tracker_attitude_residual(q_I_B, q_B_S, Eigen::Vector3d::Zero(), 0.0, rng.gaussian(0.1), m);
    EXPECT_EQ(p.y, c.y);
    EXPECT_EQ(p.H, c.H_theta);
  }
}

TEST(CalibratedTrackerAttitudeResidual, LatencyIsTheAttitudeAtTheEarlierTime) {
  // Independent check of the latency model: at a constant rate the attitude at t − dL is
  // q(t) ⊗ Exp(−ω dL), so a measurement of the attitude at t − dL has zero residual.
  Rng rng(16);
  const Quaternion q_I_B = rng.rotation();
  const Quaternion q_B_S = rng.rotation();
  const Eigen::Vector3d omega_B(0.01, -0.02, 0.005);
  const double dL = 0.3;
  TrackerAttitude m = make_measurement(q_I_B * Exp(Eigen::Vector3d(-omega_B * dL)) * q_B_S, rng);
  const CalibratedTrackerAttitudeResidual c =
      calibrated_tracker_attitude_residual(q_I_B, q_B_S, Eigen::Vector3d::Zero(), dL, omega_B, m);
  EXPECT_LT(c.y.norm(), 1e-14);
  const TrackerAttitudeResidual p = tracker_attitude_residual(q_I_B, q_B_S, m);
  EXPECT_NEAR(p.y.norm(), omega_B.norm() * dL, 1e-12);
}

}  // namespace
}  // namespace hamilton
