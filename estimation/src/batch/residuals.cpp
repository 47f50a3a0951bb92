#include "batch/residuals.hpp"

#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Cholesky>

#include <cmath>

namespace hamilton::batch::detail {
namespace {

template <int Rows>
using AmbientJacobian = Eigen::Matrix<double, Rows, 4, Eigen::RowMajor>;
using Jacobian33 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// The ambient Jacobian that both reproduces J_tangent through PlusJacobian and is the exact
// derivative of a residual evaluated at q/|q| (see the file comment of residuals.hpp).
template <int Rows>
AmbientJacobian<Rows> to_ambient(const Eigen::Matrix<double, Rows, 3>& J_tangent, const Quaternion& q_unit,
                                 double norm) {
  return J_tangent * J_boxminus_ambient(q_unit) / norm;
}

void check_star_inputs(const Quaternion& q_B_S, const StarObservation& obs) {
  if (!q_B_S.is_unit(1e-9)) throw ResidualError("star cost: the tracker mounting q_B_S must be unit");
  if (!(obs.b_S.allFinite() && std::abs(obs.b_S.norm() - 1.0) <= 1e-6)) {
    throw ResidualError("star cost: the measured direction b_S must be a unit vector");
  }
  if (!(obs.r_I.allFinite() && std::abs(obs.r_I.norm() - 1.0) <= 1e-6)) {
    throw ResidualError("star cost: the catalog direction r_I must be a unit vector");
  }
  if (!(std::isfinite(obs.sigma) && obs.sigma > 0.0)) throw ResidualError("star cost: sigma must be finite and > 0");
}

}  // namespace

Eigen::Matrix3d sqrt_information(const Eigen::Matrix3d& covariance) {
  if (!covariance.allFinite()) throw ResidualError("sqrt_information: the covariance must be finite");
  const double scale = covariance.cwiseAbs().maxCoeff();
  if (!((covariance - covariance.transpose()).cwiseAbs().maxCoeff() <= 1e-12 * scale)) {
    throw ResidualError("sqrt_information: the covariance must be symmetric");
  }
  const Eigen::LLT<Eigen::Matrix3d> llt(covariance);
  // LLT succeeds on some semi-definite matrices with a zero pivot; a pivot that small would make
  // L blow up, so positive definiteness is also demanded of the smallest pivot explicitly.
  const Eigen::Matrix3d C = llt.matrixL();
  if (llt.info() != Eigen::Success || !(C.diagonal().minCoeff() > 1e-150 * std::sqrt(scale))) {
    throw ResidualError("sqrt_information: the covariance must be positive definite");
  }
  return C.triangularView<Eigen::Lower>().solve(Eigen::Matrix3d::Identity());
}

// ---- StarCost --------------------------------------------------------------------------------

StarCost::StarCost(const Quaternion& q_B_S, const StarObservation& obs) : q_B_S_(q_B_S), obs_(obs) {
  check_star_inputs(q_B_S, obs);
}

bool StarCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const Eigen::Map<const Eigen::Vector4d> raw(parameters[0]);
  const double norm = raw.norm();
  const std::optional<Quaternion> q_I_B = load_attitude(parameters[0]);
  if (!q_I_B) return false;
  const StarResidual s = star_residual(*q_I_B, q_B_S_, obs_);
  const double inv_sigma = 1.0 / obs_.sigma;
  Eigen::Map<Eigen::Vector2d>{residuals} = s.y * inv_sigma;
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    // r(q ⊞ δθ) = (y − H δθ)/σ + O(δθ²).
    const Eigen::Matrix<double, 2, 3> J_r_dtheta = -inv_sigma * s.H;
    Eigen::Map<AmbientJacobian<2>>{jacobians[0]} = to_ambient<2>(J_r_dtheta, *q_I_B, norm);
  }
  return true;
}

StarFunctor::StarFunctor(const Quaternion& q_B_S_in, const StarObservation& obs)
    : q_B_S(q_B_S_in), b_S(obs.b_S), r_I(obs.r_I), T_m(tangent_basis(obs.b_S)), sigma(obs.sigma) {
  check_star_inputs(q_B_S_in, obs);
}

std::unique_ptr<ceres::CostFunction> make_autodiff_star_cost(const Quaternion& q_B_S, const StarObservation& obs) {
  return std::make_unique<ceres::AutoDiffCostFunction<StarFunctor, 2, 4>>(new StarFunctor(q_B_S, obs));
}

// ---- GyroIntervalCost ------------------------------------------------------------------------

GyroIntervalCost::GyroIntervalCost(const PreintegratedRotation& preintegrated)
    : pre_(preintegrated), L_(sqrt_information(preintegrated.covariance)) {}

bool GyroIntervalCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const double norm_i = Eigen::Map<const Eigen::Vector4d>(parameters[0]).norm();
  const double norm_j = Eigen::Map<const Eigen::Vector4d>(parameters[1]).norm();
  const std::optional<Quaternion> q_i = load_attitude(parameters[0]);
  const std::optional<Quaternion> q_j = load_attitude(parameters[1]);
  if (!q_i || !q_j) return false;
  const Eigen::Map<const Eigen::Vector3d> b(parameters[2]);
  if (!b.allFinite()) return false;

  const Eigen::Vector3d phi_b = pre_.J_dtheta_b * (b - pre_.bias_lin_B);
  const Quaternion dq_c = boxplus(pre_.delta_q, phi_b);
  const Eigen::Vector3d e = boxminus(*q_j, *q_i * dq_c);
  Eigen::Map<Eigen::Vector3d>{residuals} = L_ * e;

  if (jacobians == nullptr) return true;
  // q_i ⊗ Exp(δ) ⊗ Δq_c = (q_i ⊗ Δq_c) ⊗ Exp(R(Δq_c)ᵀ δ): a right perturbation of the predicted
  // q_j; the bias moves it by Exp(φ_b + J_b ε) = Exp(φ_b) ⊗ Exp(J_r(φ_b) J_b ε).
  const Eigen::Matrix3d J_e_pred = J_boxminus_q0(e);
  if (jacobians[0] != nullptr) {
    const Eigen::Matrix3d J_e_dtheta_i = J_e_pred * to_rotation_matrix(dq_c).transpose();
    Eigen::Map<AmbientJacobian<3>>{jacobians[0]} = to_ambient<3>(L_ * J_e_dtheta_i, *q_i, norm_i);
  }
  if (jacobians[1] != nullptr) {
    const Eigen::Matrix3d J_e_dtheta_j = J_boxminus_q1(e);
    Eigen::Map<AmbientJacobian<3>>{jacobians[1]} = to_ambient<3>(L_ * J_e_dtheta_j, *q_j, norm_j);
  }
  if (jacobians[2] != nullptr) {
    const Eigen::Matrix3d J_e_b = J_e_pred * J_boxplus_dtheta(phi_b) * pre_.J_dtheta_b;
    Eigen::Map<Jacobian33>{jacobians[2]} = L_ * J_e_b;
  }
  return true;
}

GyroIntervalFunctor::GyroIntervalFunctor(const PreintegratedRotation& preintegrated)
    : delta_q(preintegrated.delta_q),
      J_dtheta_b(preintegrated.J_dtheta_b),
      bias_lin_B(preintegrated.bias_lin_B),
      L(sqrt_information(preintegrated.covariance)) {}

std::unique_ptr<ceres::CostFunction> make_autodiff_gyro_interval_cost(const PreintegratedRotation& preintegrated) {
  return std::make_unique<ceres::AutoDiffCostFunction<GyroIntervalFunctor, 3, 4, 4, 3>>(
      new GyroIntervalFunctor(preintegrated));
}

// ---- Bias residuals --------------------------------------------------------------------------

BiasRandomWalkCost::BiasRandomWalkCost(double rrw, double dt) {
  if (!(std::isfinite(rrw) && rrw > 0.0 && std::isfinite(dt) && dt > 0.0)) {
    throw ResidualError("bias random walk cost: need finite rrw > 0 and dt > 0");
  }
  inv_sigma_ = 1.0 / (rrw * std::sqrt(dt));
}

bool BiasRandomWalkCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> b_i(parameters[0]), b_j(parameters[1]);
  Eigen::Map<Eigen::Vector3d>{residuals} = inv_sigma_ * (b_j - b_i);
  if (jacobians != nullptr) {
    if (jacobians[0] != nullptr) Eigen::Map<Jacobian33>{jacobians[0]} = -inv_sigma_ * Eigen::Matrix3d::Identity();
    if (jacobians[1] != nullptr) Eigen::Map<Jacobian33>{jacobians[1]} = inv_sigma_ * Eigen::Matrix3d::Identity();
  }
  return true;
}

BiasPriorCost::BiasPriorCost(const Eigen::Vector3d& b_prior_B, double sigma) : b_prior_B_(b_prior_B) {
  if (!b_prior_B.allFinite()) throw ResidualError("bias prior cost: the prior mean must be finite");
  if (!(std::isfinite(sigma) && sigma > 0.0)) throw ResidualError("bias prior cost: sigma must be finite and > 0");
  inv_sigma_ = 1.0 / sigma;
}

bool BiasPriorCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const Eigen::Map<const Eigen::Vector3d> b(parameters[0]);
  Eigen::Map<Eigen::Vector3d>{residuals} = inv_sigma_ * (b - b_prior_B_);
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    Eigen::Map<Jacobian33>{jacobians[0]} = inv_sigma_ * Eigen::Matrix3d::Identity();
  }
  return true;
}

}  // namespace hamilton::batch::detail
