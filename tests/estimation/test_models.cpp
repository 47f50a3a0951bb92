// The shared gyro and star-tracker models, against independent computations: the matrix
// exponential of the continuous error dynamics (Van Loan's method) for Φ and Q_d, the nonlinear
// propagation differentiated numerically for Φ, and numeric differentiation for the star Jacobian.
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/models.hpp>

#include <gtest/gtest.h>
#include <unsupported/Eigen/MatrixFunctions>

#include "testing/random.hpp"

namespace hamilton {
namespace {

using testing::numeric_jacobian;
using testing::Rng;

// Van Loan (1978): for ẋ = F x + G w, E[w wᵀ] = Qc δ, expm([[−F, G Qc Gᵀ], [0, Fᵀ]] Δt) =
// [[·, Φ⁻¹ Q_d], [0, Φᵀ]].
ErrorTransition van_loan(const Eigen::Vector3d& w, double dt, double arw, double rrw) {
  Matrix6d F = Matrix6d::Zero();
  F.topLeftCorner<3, 3>() = -skew(w);
  F.topRightCorner<3, 3>() = -Eigen::Matrix3d::Identity();
  Matrix6d GQG = Matrix6d::Zero();
  GQG.topLeftCorner<3, 3>() = arw * arw * Eigen::Matrix3d::Identity();
  GQG.bottomRightCorner<3, 3>() = rrw * rrw * Eigen::Matrix3d::Identity();
  Eigen::Matrix<double, 12, 12> M = Eigen::Matrix<double, 12, 12>::Zero();
  M.topLeftCorner<6, 6>() = -F * dt;
  M.topRightCorner<6, 6>() = GQG * dt;
  M.bottomRightCorner<6, 6>() = F.transpose() * dt;
  const Eigen::Matrix<double, 12, 12> E = M.exp();
  ErrorTransition out;
  out.Phi = E.bottomRightCorner<6, 6>().transpose();
  out.Q = out.Phi * E.topRightCorner<6, 6>();
  return out;
}

TEST(GyroErrorTransition, MatchesVanLoanForAnyRateAndInterval) {
  Rng rng(51);
  for (int n = 0; n < 300; ++n) {
    // Rates from 1e-9 to 1 rad/s (small-angle series and closed form), intervals 1 ms – 100 s.
    const Eigen::Vector3d w = rng.unit_vector() * std::pow(10.0, rng.uniform(-9, 0));
    const double dt = std::pow(10.0, rng.uniform(-3, 2));
    const double arw = 3e-7, rrw = 3e-10;
    const ErrorTransition a = gyro_error_transition(w, dt, arw, rrw);
    const ErrorTransition b = van_loan(w, dt, arw, rrw);
    EXPECT_LT((a.Phi - b.Phi).cwiseAbs().maxCoeff(), 1e-9 * std::max(1.0, dt)) << w.norm() << " " << dt;
    const double qscale = b.Q.cwiseAbs().maxCoeff();
    EXPECT_LT((a.Q - b.Q).cwiseAbs().maxCoeff(), 1e-7 * qscale) << w.norm() << " " << dt;
    EXPECT_LT((a.Q - a.Q.transpose()).cwiseAbs().maxCoeff(), 1e-12 * qscale);
    const Eigen::SelfAdjointEigenSolver<Matrix6d> es(a.Q);
    EXPECT_GT(es.eigenvalues().minCoeff(), -1e-12 * qscale);
  }
}

// Φ is the derivative of the nonlinear error propagation: start from q_true = q̂ ⊞ δθ,
// b_true = b̂ + δb, propagate both with the same gyro reading, and difference with ⊟.
TEST(GyroErrorTransition, IsTheJacobianOfTheNonlinearPropagation) {
  Rng rng(52);
  for (int n = 0; n < 200; ++n) {
    const Quaternion q_hat = rng.rotation();
    const Eigen::Vector3d b_hat = rng.gaussian(1e-3);
    const Eigen::Vector3d omega_meas = rng.gaussian(0.3);
    const double dt = rng.uniform(0.01, 2.0);
    auto propagate = [&](const Quaternion& q, const Eigen::Vector3d& b) {
      return q * Exp(Eigen::Vector3d((omega_meas - b) * dt));
    };
    const Quaternion q_hat_next = propagate(q_hat, b_hat);
    auto f = [&](const Vector6d& dx) {
      const Quaternion q_true = boxplus(q_hat, Eigen::Vector3d(dx.head<3>()));
      const Eigen::Vector3d b_true = b_hat + dx.tail<3>();
      Vector6d out;
      out.head<3>() = boxminus(propagate(q_true, b_true), q_hat_next);
      out.tail<3>() = dx.tail<3>();
      return out;
    };
    const Matrix6d Jn = numeric_jacobian<6, 6>(f, Vector6d::Zero().eval(), 1e-6);
    const ErrorTransition tr = gyro_error_transition(omega_meas - b_hat, dt, 0.0, 0.0);
    EXPECT_LT((tr.Phi - Jn).cwiseAbs().maxCoeff(), 1e-7);
    EXPECT_EQ(tr.Q, Matrix6d::Zero());
  }
}

// The lean form is the full one, bit for bit, and the full one has the documented block structure.
TEST(GyroErrorTransition, BlocksAreExactlyThoseOfTheFullTransition) {
  Rng rng(54);
  for (int n = 0; n < 2000; ++n) {
    // Both branches (series below u² = 1e-4, closed form above), zero rate and zero interval.
    Eigen::Vector3d w = Eigen::Vector3d::Zero();
    if (n % 50 != 0) w = rng.unit_vector() * std::pow(10.0, rng.uniform(-9, 0));
    const double dt = n % 37 == 0 ? 0.0 : std::pow(10.0, rng.uniform(-3, 2));
    const double arw = n % 3 == 0 ? 0.0 : 3e-7, rrw = n % 4 == 0 ? 0.0 : 3e-10;
    const ErrorTransition full = gyro_error_transition(w, dt, arw, rrw);
    const ErrorTransitionBlocks b = gyro_error_transition_blocks(w, dt, arw, rrw);
    auto block = [](const Matrix6d& M, int row, int col) -> Eigen::Matrix3d { return M.block<3, 3>(row, col); };
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    EXPECT_EQ(block(full.Phi, 0, 0), b.A);
    EXPECT_EQ(block(full.Phi, 0, 3), b.B);
    EXPECT_EQ(block(full.Phi, 3, 0), Eigen::Matrix3d::Zero());
    EXPECT_EQ(block(full.Phi, 3, 3), I);
    EXPECT_EQ(block(full.Q, 0, 0), b.Q11);
    EXPECT_EQ(b.Q11, b.Q11.transpose());
    EXPECT_EQ(block(full.Q, 0, 3), b.Q12);
    EXPECT_EQ(block(full.Q, 3, 0), b.Q12.transpose());
    EXPECT_EQ(block(full.Q, 3, 3), b.q22 * I);
    EXPECT_EQ(b.q22, rrw * rrw * dt);
  }
}

TEST(GyroErrorTransition, ZeroIntervalIsIdentity) {
  const ErrorTransition tr = gyro_error_transition(Eigen::Vector3d(0.1, 0.2, 0.3), 0.0, 1e-6, 1e-9);
  EXPECT_EQ(tr.Phi, Matrix6d::Identity());
  EXPECT_EQ(tr.Q, Matrix6d::Zero());
}

TEST(TangentBasis, OrthonormalAndRightHanded) {
  Rng rng(53);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Eigen::Vector3d b = rng.unit_vector();
    const Eigen::Matrix<double, 3, 2> T = tangent_basis(b);
    EXPECT_LT((T.transpose() * T - Eigen::Matrix2d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LT((T.transpose() * b).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_LT((T.col(0).cross(T.col(1)) - b).norm(), 1e-15);
  }
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::Matrix<double, 3, 2> T = tangent_basis(Eigen::Vector3d::Unit(axis));
    EXPECT_LT((T.transpose() * T - Eigen::Matrix2d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
  }
}

TEST(StarResidual, ZeroForAPerfectMeasurementAndJacobianMatchesNumeric) {
  Rng rng(54);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Quaternion q_I_B = rng.rotation(), q_B_S = rng.rotation();
    StarObservation obs;
    obs.r_I = rng.unit_vector();
    obs.sigma = 1e-5;
    // The deck's vector transformation, written out independently of predict_star.
    const Quaternion q_I_S = q_I_B * q_B_S;
    obs.b_S = (q_I_S.conjugate() * Quaternion::pure(obs.r_I) * q_I_S).vec();
    EXPECT_LT((predict_star(q_I_B, q_B_S, obs.r_I) - obs.b_S).norm(), 1e-14);
    EXPECT_LT(star_residual(q_I_B, q_B_S, obs).y.norm(), 1e-14);
    // Now a measurement that is off, and H against numeric differentiation of y(q̂ ⊞ δθ) = y − H δθ.
    obs.b_S = boxplus(Quaternion::identity(), rng.gaussian(1e-3)).conjugate().eigen() * obs.b_S;
    const StarResidual res = star_residual(q_I_B, q_B_S, obs);
    auto f = [&](const Eigen::Vector3d& d) { return star_residual(boxplus(q_I_B, d), q_B_S, obs).y; };
    const Eigen::Matrix<double, 2, 3> Jn = numeric_jacobian<2, 3>(f, Eigen::Vector3d::Zero().eval());
    EXPECT_LT((res.H + Jn).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_EQ(res.sigma, 1e-5);
  }
}

}  // namespace
}  // namespace hamilton
