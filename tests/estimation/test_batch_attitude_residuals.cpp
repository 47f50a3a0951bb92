// The batch's tracker-attitude residual blocks (TrackerAttitudeCost, CalibratedTrackerAttitudeCost):
//   * analytic Jacobians vs Ceres' GradientChecker (Ridders, tangent space through
//     BodyQuaternionManifold) and vs central differences of r(q ⊞ δ) through the core's ⊞;
//   * whitening: at the truth with noise drawn from cov_S the residuals have identity covariance;
//   * the sign of the measured quaternion never matters; zero calibration is the plain cost.
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include "batch/body_quaternion_manifold.hpp"
#include "batch/residuals.hpp"
#include <hamilton/estimation/models.hpp>

#include <ceres/gradient_checker.h>
#include <ceres/numeric_diff_options.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>

#include <cmath>
#include <vector>

#include "testing/random.hpp"

namespace hamilton::batch::detail {
namespace {

using testing::Rng;
using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct Evaluation {
  Eigen::VectorXd r;
  std::vector<RowMajor> J;
};

Evaluation evaluate(const ceres::CostFunction& f, const std::vector<const double*>& blocks) {
  Evaluation out;
  out.r.resize(f.num_residuals());
  std::vector<double*> jac;
  for (std::size_t i = 0; i < blocks.size(); ++i) out.J.emplace_back(f.num_residuals(), f.parameter_block_sizes()[i]);
  for (RowMajor& J : out.J) jac.push_back(J.data());
  EXPECT_TRUE(f.Evaluate(blocks.data(), out.r.data(), jac.data()));
  return out;
}

void expect_gradient_check(const ceres::CostFunction& f, const std::vector<const ceres::Manifold*>& manifolds,
                           const std::vector<const double*>& blocks, double precision) {
  ceres::NumericDiffOptions options;
  options.ridders_relative_initial_step_size = 1e-3;
  const ceres::GradientChecker checker(&f, &manifolds, options);
  ceres::GradientChecker::ProbeResults results;
  EXPECT_TRUE(checker.Probe(blocks.data(), precision, &results)) << results.error_log;
}

template <typename F>
void expect_tangent_jacobian(F&& residual_at, const Quaternion& q, const RowMajor& J_ambient, double tol) {
  Eigen::Matrix3d Jn;
  const double h = 1e-6;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(k);
    Jn.col(k) = (residual_at(boxplus(q, d)) - residual_at(boxplus(q, Eigen::Vector3d(-d)))) / (2 * h);
  }
  const Eigen::MatrixXd Ja = J_ambient * J_boxplus_ambient(q);
  EXPECT_LT((Ja - Jn).cwiseAbs().maxCoeff(), tol * std::max(1.0, Jn.cwiseAbs().maxCoeff())) << "\n" << Ja << "\n" << Jn;
}

// Anisotropic cov_S: σ = (5″, 5″, 40″) about a random rotation of the sensor axes (so the whitening
// has off-diagonal terms).
Eigen::Matrix3d random_cov(Rng& rng) {
  const double as = 4.84813681109536e-6;
  const Eigen::Vector3d sigma(5 * as, 5 * as, 40 * as);
  const Eigen::Matrix3d Rot = to_rotation_matrix(boxplus(Quaternion::identity(), rng.gaussian(0.3)));
  return Rot * sigma.array().square().matrix().asDiagonal() * Rot.transpose();
}

TEST(TrackerAttitudeCost, JacobianMatchesGradientCheckerAndCentralDifferences) {
  Rng rng(501);
  const BodyQuaternionManifold manifold;
  for (int n = 0; n < 300; ++n) {
    const Quaternion q_true = rng.rotation(), q_B_S = rng.rotation();
    TrackerAttitude m;
    m.cov_S = random_cov(rng);
    m.q_I_S = q_true * q_B_S * Exp(rng.gaussian(1e-3));
    const Quaternion q = boxplus(q_true, rng.gaussian(0.05));
    const TrackerAttitudeCost cost(q_B_S, m);
    const std::vector<const double*> blocks = {q.data()};
    const Evaluation e = evaluate(cost, blocks);
    expect_gradient_check(cost, {&manifold}, blocks, 1e-5);  // relative per entry; entries near 0 by chance
    const auto r_at = [&](const Quaternion& x) {
      return Eigen::Vector3d(cost.sqrt_info() * Log((x * q_B_S).conjugate() * m.q_I_S));
    };
    expect_tangent_jacobian(r_at, q, e.J[0], 1e-6);
  }
}

TEST(CalibratedTrackerAttitudeCost, JacobiansMatchGradientCheckerAndCentralDifferences) {
  Rng rng(502);
  const BodyQuaternionManifold manifold;
  for (int n = 0; n < 300; ++n) {
    const Quaternion q_true = rng.rotation(), q_B_S = rng.rotation();
    TrackerAttitude m;
    m.cov_S = random_cov(rng);
    m.q_I_S = q_true * q_B_S * Exp(rng.gaussian(1e-3));
    const Quaternion q = boxplus(q_true, rng.gaussian(0.05));
    const Eigen::Vector3d omega = rng.gaussian(0.05), d_S = rng.gaussian(0.01);
    const double dL = rng.uniform(-0.3, 0.3);
    const CalibratedTrackerAttitudeCost cost(q_B_S, m, omega);
    const std::vector<const double*> blocks = {q.data(), d_S.data(), &dL};
    const Evaluation e = evaluate(cost, blocks);
    expect_gradient_check(cost, {&manifold, nullptr, nullptr}, blocks, 1e-5);
    const Eigen::Matrix3d L = TrackerAttitudeCost(q_B_S, m).sqrt_info();
    // Independent of the model code: the composition written out.
    const auto r_at = [&](const Quaternion& x, const Eigen::Vector3d& dd, double ll) {
      const Quaternion q_hat_I_S = x * Exp(Eigen::Vector3d(-omega * ll)) * q_B_S * Exp(dd);
      return Eigen::Vector3d(L * Log(q_hat_I_S.conjugate() * m.q_I_S));
    };
    expect_tangent_jacobian([&](const Quaternion& x) { return r_at(x, d_S, dL); }, q, e.J[0], 1e-6);
    const Eigen::Matrix3d Jd =
        testing::numeric_jacobian<3, 3>([&](const Eigen::Vector3d& x) { return r_at(q, x, dL); }, d_S, 1e-7);
    EXPECT_LT((e.J[1] - Jd).cwiseAbs().maxCoeff(), 1e-6 * std::max(1.0, Jd.cwiseAbs().maxCoeff()));
    const Eigen::Vector3d JL = (r_at(q, d_S, dL + 1e-6) - r_at(q, d_S, dL - 1e-6)) / 2e-6;
    EXPECT_LT((e.J[2] - RowMajor(JL)).cwiseAbs().maxCoeff(), 1e-6 * std::max(1.0, JL.cwiseAbs().maxCoeff()));
  }
}

TEST(TrackerAttitudeCost, IsWhitenedAtTheTruthAndSignFree) {
  Rng rng(503);
  const Quaternion q_B_S = rng.rotation();
  TrackerAttitude m;
  m.cov_S = random_cov(rng);
  const Eigen::Matrix3d C = Eigen::LLT<Eigen::Matrix3d>(m.cov_S).matrixL();
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const Quaternion q_true = rng.rotation();
    m.q_I_S = q_true * q_B_S * Exp(Eigen::Vector3d(C * rng.gaussian(1.0)));
    TrackerAttitude neg = m;
    neg.q_I_S = Quaternion::from_xyzw(-m.q_I_S.x(), -m.q_I_S.y(), -m.q_I_S.z(), -m.q_I_S.w());
    const TrackerAttitudeCost a(q_B_S, m), b(q_B_S, neg);
    const std::vector<const double*> blocks = {q_true.data()};
    const Evaluation ea = evaluate(a, blocks), eb = evaluate(b, blocks);
    EXPECT_LT((ea.r - eb.r).norm(), 1e-12);
    sum += ea.r * ea.r.transpose();
  }
  const Eigen::Matrix3d cov = sum / n;
  // Each entry of a sample covariance of unit-variance data has σ ≈ 1/√n (√2/√n on the diagonal).
  EXPECT_LT((cov - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 5.0 * std::sqrt(2.0 / n)) << cov;
}

TEST(CalibratedTrackerAttitudeCost, IsThePlainCostAtZeroCalibration) {
  Rng rng(504);
  for (int i = 0; i < 100; ++i) {
    const Quaternion q = rng.rotation(), q_B_S = rng.rotation();
    TrackerAttitude m;
    m.cov_S = random_cov(rng);
    m.q_I_S = q * q_B_S * Exp(rng.gaussian(1e-4));
    const Eigen::Vector3d zero = Eigen::Vector3d::Zero();
    const double dL = 0.0;
    const Evaluation a = evaluate(TrackerAttitudeCost(q_B_S, m), {q.data()});
    const Evaluation b = evaluate(CalibratedTrackerAttitudeCost(q_B_S, m, rng.gaussian(0.1)), {q.data(), zero.data(), &dL});
    EXPECT_EQ(a.r, b.r);
    EXPECT_EQ(a.J[0], b.J[0]);
  }
}

TEST(TrackerAttitudeCost, RejectsBadInput) {
  TrackerAttitude m;
  m.cov_S = 1e-10 * Eigen::Matrix3d::Identity();
  EXPECT_NO_THROW(TrackerAttitudeCost(Quaternion::identity(), m));
  TrackerAttitude bad = m;
  bad.q_I_S = Quaternion::from_xyzw(0, 0, 0, 1.1);
  EXPECT_THROW(TrackerAttitudeCost(Quaternion::identity(), bad), ResidualError);
  bad = m;
  bad.cov_S(2, 2) = -1e-10;
  EXPECT_THROW(TrackerAttitudeCost(Quaternion::identity(), bad), ResidualError);
  bad = m;
  bad.cov_S(0, 1) = 1e-11;
  EXPECT_THROW(TrackerAttitudeCost(Quaternion::identity(), bad), ResidualError);
  EXPECT_THROW(CalibratedTrackerAttitudeCost(Quaternion::identity(), m, Eigen::Vector3d(NAN, 0, 0)), ResidualError);
}

}  // namespace
}  // namespace hamilton::batch::detail
