// hamilton — the residual blocks (cost functions) of the batch solver.
//
// Private to the batch solver (estimation/src/batch/, namespace batch::detail, not installed): it
// includes Ceres.
//
// Parameter blocks (all SI):
//   * attitude q_I_B: 4 doubles in OUR storage order [x, y, z, w], on BodyQuaternionManifold
//     (body_quaternion_manifold.hpp): tangent δθ with q_true = q ⊗ Exp(δθ) (body frame, full angle [rad]);
//   * gyro bias b_B: 3 doubles [rad/s] in the body frame (Euclidean).
//
// Every residual is WHITENED: at the true parameters and with measurement noise as modelled, it is
// a zero-mean vector with identity covariance, so the Ceres cost ½|r|² is ½ χ².
//
// Ambient Jacobians. Ceres asks for ∂r/∂(4 ambient numbers) of a quaternion block and forms the
// tangent Jacobian itself as J_tangent = J_ambient · PlusJacobian(q). The residuals here are
// derived in the tangent (J_tangent, right perturbation); the ambient Jacobian handed to Ceres is
//   J_ambient = J_tangent · J_boxminus_ambient(q̂) / |q|,     q̂ = q/|q|,
// which works because J_boxminus_ambient(q̂) · J_boxplus_ambient(q̂) = I₃ (core/manifold.hpp), so
// J_ambient · PlusJacobian = J_tangent exactly at a unit q. Every cost evaluates its residual at
// q̂ (not at q), so the residual is a function of the direction of q only, and J_ambient above is
// also its exact ambient derivative, off the unit sphere included (J_boxminus_ambient(q̂) q̂ = 0:
// the radial direction has no effect). That is what lets the autodiff versions, which also
// normalize first, agree with the analytic ones in the ambient space.
//
// The autodiff versions (StarFunctor, GyroIntervalFunctor) use the core's templated Exp, Log, ⊞,
// ⊟ and transform with ceres::Jet; they exist to cross-check the analytic Jacobians and to
// benchmark them (bench/residuals_bench.cpp). The solver uses the analytic costs.
#pragma once

#include <hamilton/core/manifold.hpp>
#include <hamilton/core/quaternion.hpp>
#include "batch/preintegration.hpp"
#include <hamilton/estimation/measurements.hpp>
#include <hamilton/estimation/models.hpp>

#include <ceres/cost_function.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Core>

#include <memory>
#include <optional>
#include <stdexcept>

namespace hamilton::batch::detail {

/// Thrown when a cost function cannot be built: non-positive or non-finite σ, a non-unit
/// direction or mounting, a covariance that is not symmetric positive definite, Δt ≤ 0.
class ResidualError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// The square-root information L of a symmetric positive-definite covariance Σ: lower
/// triangular with Lᵀ L = Σ⁻¹, so that L r has identity covariance when r ~ N(0, Σ).
/// L = C⁻¹ with Σ = C Cᵀ (Cholesky). Throws ResidualError unless Σ is finite, symmetric (within
/// 1e-12 relative) and positive definite.
Eigen::Matrix3d sqrt_information(const Eigen::Matrix3d& covariance);

/// A quaternion parameter block [x, y, z, w] scaled to unit norm, or nullopt if that is impossible
/// (zero or non-finite): what every cost here evaluates at.
template <typename T>
std::optional<QuaternionT<T>> load_attitude(const T* xyzw) {
  return QuaternionT<T>::from_xyzw(xyzw[0], xyzw[1], xyzw[2], xyzw[3]).try_normalized();
}

// ---------------------------------------------------------------------------------------------
// Star observation: the shared star model of models.hpp
// ---------------------------------------------------------------------------------------------

/// One identified star seen by a tracker mounted at q_B_S:
///   r = star_residual(q_I_B, q_B_S, obs).y / σ ∈ ℝ²,   σ = obs.sigma [rad],
/// with y = T_mᵀ (b_S − transform(q_I_B ⊗ q_B_S, r_I)) (models.hpp). Tangent Jacobian
///   ∂r/∂δθ = −H/σ   (H of star_residual: y(q ⊞ δθ) = y − H δθ + O(δθ²)).
/// Parameter block: q_I_B (4). Preconditions checked in the constructor (ResidualError):
/// obs.b_S and obs.r_I unit within 1e-6, q_B_S unit, obs.sigma finite and > 0.
class StarCost final : public ceres::SizedCostFunction<2, 4> {
 public:
  StarCost(const Quaternion& q_B_S, const StarObservation& obs);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  Quaternion q_B_S_;
  StarObservation obs_;
};

/// The same residual as StarCost as a templated functor for ceres::AutoDiffCostFunction<·, 2, 4>.
/// The tangent basis depends on the measurement only and is computed once, in double.
struct StarFunctor {
  StarFunctor(const Quaternion& q_B_S, const StarObservation& obs);

  template <typename T>
  bool operator()(const T* q_I_B_xyzw, T* residual) const {
    const std::optional<QuaternionT<T>> q_I_B = load_attitude(q_I_B_xyzw);
    if (!q_I_B) return false;
    const Eigen::Matrix<T, 3, 1> b_pred_S = transform(*q_I_B * q_B_S.cast<T>(), Eigen::Matrix<T, 3, 1>(r_I.cast<T>()));
    const Eigen::Matrix<T, 2, 1> y = T_m.transpose().cast<T>() * (b_S.cast<T>() - b_pred_S);
    Eigen::Map<Eigen::Matrix<T, 2, 1>>{residual} = y / T(sigma);
    return true;
  }

  Quaternion q_B_S;
  Eigen::Vector3d b_S;
  Eigen::Vector3d r_I;
  Eigen::Matrix<double, 3, 2> T_m;
  double sigma;
};

/// ceres::AutoDiffCostFunction over StarFunctor (residual 2, block q_I_B 4). Same preconditions
/// as StarCost.
std::unique_ptr<ceres::CostFunction> make_autodiff_star_cost(const Quaternion& q_B_S, const StarObservation& obs);

// ---------------------------------------------------------------------------------------------
// Gyro interval: the preintegrated rotation between two attitude blocks
// ---------------------------------------------------------------------------------------------

/// The preintegrated gyro rotation between the attitudes at t_i and t_j (preintegration.hpp):
///   Δq_c(b) = Δq_ij(b̄) ⊗ Exp(J_b (b − b̄))                      (first-order bias correction)
///   e       = boxminus(q_j, q_i ⊗ Δq_c) = Log(Δq_c* ⊗ q_i* ⊗ q_j) ∈ ℝ³ [rad]
///   r       = L e,   L = sqrt_information(Σ_ij)
/// e is the body-frame (at t_j) rotation from the predicted to the estimated q_j; e ~ N(0, Σ_ij).
/// Tangent Jacobians (right perturbation of q_i, q_j; φ_b = J_b (b − b̄)):
///   ∂e/∂δθ_j = J_r⁻¹(e)
///   ∂e/∂δθ_i = −J_l⁻¹(e) R(Δq_c)ᵀ
///   ∂e/∂b    = −J_l⁻¹(e) J_r(φ_b) J_b
/// Parameter blocks: q_I_B at t_i (4), q_I_B at t_j (4), bias b_B over the interval (3). With a
/// random-walk bias the bias block is the one of the interval (e.g. the bias at t_i, tied to its
/// neighbours by BiasRandomWalkCost); with a constant-bias model every interval shares one block.
/// Throws ResidualError if Σ_ij is not positive definite (e.g. arw = 0).
class GyroIntervalCost final : public ceres::SizedCostFunction<3, 4, 4, 3> {
 public:
  explicit GyroIntervalCost(const PreintegratedRotation& preintegrated);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;
  const PreintegratedRotation& preintegrated() const { return pre_; }
  /// L = sqrt_information(Σ_ij): the whitening applied to e.
  const Eigen::Matrix3d& sqrt_info() const { return L_; }

 private:
  PreintegratedRotation pre_;
  Eigen::Matrix3d L_;
};

/// The same residual as GyroIntervalCost as a templated functor for
/// ceres::AutoDiffCostFunction<·, 3, 4, 4, 3>.
struct GyroIntervalFunctor {
  explicit GyroIntervalFunctor(const PreintegratedRotation& preintegrated);

  template <typename T>
  bool operator()(const T* q_i_xyzw, const T* q_j_xyzw, const T* bias_B, T* residual) const {
    const std::optional<QuaternionT<T>> q_i = load_attitude(q_i_xyzw);
    const std::optional<QuaternionT<T>> q_j = load_attitude(q_j_xyzw);
    if (!q_i || !q_j) return false;
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> b(bias_B);
    const Eigen::Matrix<T, 3, 1> phi_b = J_dtheta_b.cast<T>() * (b - bias_lin_B.cast<T>());
    const QuaternionT<T> dq_c = boxplus(delta_q.cast<T>(), phi_b);
    const Eigen::Matrix<T, 3, 1> e = boxminus(*q_j, *q_i * dq_c);
    Eigen::Map<Eigen::Matrix<T, 3, 1>>{residual} = L.cast<T>() * e;
    return true;
  }

  Quaternion delta_q;
  Eigen::Matrix3d J_dtheta_b;
  Eigen::Vector3d bias_lin_B;
  Eigen::Matrix3d L;
};

/// ceres::AutoDiffCostFunction over GyroIntervalFunctor (residual 3; blocks 4, 4, 3).
std::unique_ptr<ceres::CostFunction> make_autodiff_gyro_interval_cost(const PreintegratedRotation& preintegrated);

// ---------------------------------------------------------------------------------------------
// Bias residuals
// ---------------------------------------------------------------------------------------------

/// The bias random walk ḃ = η_u between two bias blocks dt apart:
///   r = (b_j − b_i) / (σ_u √dt),   ∂r/∂b_j = I/(σ_u √dt) = −∂r/∂b_i.
/// Parameter blocks: b_i (3), b_j (3). rrw = σ_u [rad/s^{3/2}], dt [s]. Throws ResidualError
/// unless rrw > 0 and dt > 0 (both finite). For a constant-bias model use one bias block and no
/// BiasRandomWalkCost.
class BiasRandomWalkCost final : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  BiasRandomWalkCost(double rrw, double dt);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  double inv_sigma_;
};

/// A Gaussian prior on one bias block, N(b_prior, σ² I):
///   r = (b − b_prior) / σ,   ∂r/∂b = I/σ.
/// Parameter block: b (3). σ [rad/s] finite and > 0 (ResidualError otherwise).
class BiasPriorCost final : public ceres::SizedCostFunction<3, 3> {
 public:
  BiasPriorCost(const Eigen::Vector3d& b_prior_B, double sigma);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  Eigen::Vector3d b_prior_B_;
  double inv_sigma_;
};

}  // namespace hamilton::batch::detail
