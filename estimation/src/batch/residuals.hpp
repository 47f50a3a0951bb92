// hamilton — the residual blocks (cost functions) of the batch solver.
//
// Private to the batch solver (estimation/src/batch/, namespace batch::detail, not installed): it
// includes Ceres.
//
// Parameter blocks (all SI):
//   * attitude q_I_B: 4 doubles in OUR storage order [x, y, z, w], on BodyQuaternionManifold
//     (body_quaternion_manifold.hpp): tangent δθ with q_true = q ⊗ Exp(δθ) (body frame, full angle [rad]);
//   * gyro bias b_B: 3 doubles [rad/s] in the body frame (Euclidean);
//   * calibration (Euclidean, each one constant block for the span): the remaining gyro error
//     k ∈ ℝ⁹ (row-major δK, dimensionless, preintegration.hpp); per tracker the alignment error
//     δ_S ∈ ℝ³ (rotation vector in S [rad]: q_B_S = q_B_S,nominal ⊗ Exp(δ_S)) and the remaining
//     latency dL ∈ ℝ [s] (a row placed at t_e = tag − declared latency was truly taken at t_e − dL).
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
// The autodiff versions (StarFunctor, GyroIntervalFunctor and their Calibrated* twins) use the core's templated Exp, Log, ⊞,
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

#include <hamilton/estimation/calibration.hpp>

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
// Calibrated residuals (in-flight calibration; docs/batch.md, "Calibration residuals")
// ---------------------------------------------------------------------------------------------

/// A star seen by a tracker whose alignment error δ_S and remaining latency dL are estimated:
///   q_a      = q_I_B ⊗ Exp(−ω_B dL)              (the attitude at the true exposure time)
///   q_B_S    = q_B_S,nominal ⊗ Exp(δ_S)          (not renormalized: unit to rounding)
///   b_pred_S = transform(q_B_S, transform(q_a, r_I))
///   r        = T_mᵀ (b_S − b_pred_S) / σ = star_residual(q_a, q_B_S, obs).y / σ ∈ ℝ².
/// q_I_B is the attitude block of the exposure's epoch t_e; the true time is t_e − dL. ω_B [rad/s]
/// is the body rate at t_e, a constant of the residual (from the gyro, bias-corrected); with
/// q(t_e − dL) = q(t_e) ⊗ Exp(−∫ ω) the model is exact for a constant rate and in error by
/// ½ ω̇ dL² + O(dL³) [rad] otherwise, and an error δω of the given rate enters as δω dL, a product
/// of two small errors. At δ_S = 0, dL = 0 the residual is StarCost's, bit for bit.
/// Tangent Jacobians (H of star_residual at (q_a, q_B_S), R_L = R(Exp(−ω_B dL))):
///   ∂r/∂δθ  = −H R_Lᵀ / σ               (right perturbation of q_I_B)
///   ∂r/∂δ_S = −H R(q_B_S) J_r(δ_S) / σ  (δ_S is Euclidean: Exp(δ_S + ε) = Exp(δ_S) Exp(J_r(δ_S) ε))
///   ∂r/∂dL  =  H ω_B / σ                (exact: Exp(−ω(dL + ε)) = Exp(−ω dL) Exp(−ω ε))
/// Parameter blocks: q_I_B (4), δ_S (3) [rad], dL (1) [s]. Preconditions (ResidualError): those
/// of StarCost for q_B_S_nominal and obs, and a finite omega_B.
class CalibratedStarCost final : public ceres::SizedCostFunction<2, 4, 3, 1> {
 public:
  CalibratedStarCost(const Quaternion& q_B_S_nominal, const StarObservation& obs, const Eigen::Vector3d& omega_B);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  Quaternion q_B_S_nominal_;
  StarObservation obs_;
  Eigen::Vector3d omega_B_;
};

/// The same residual as CalibratedStarCost as a templated functor for
/// ceres::AutoDiffCostFunction<·, 2, 4, 3, 1>.
struct CalibratedStarFunctor {
  CalibratedStarFunctor(const Quaternion& q_B_S_nominal, const StarObservation& obs, const Eigen::Vector3d& omega_B);

  template <typename T>
  bool operator()(const T* q_I_B_xyzw, const T* delta_S, const T* latency, T* residual) const {
    const std::optional<QuaternionT<T>> q_I_B = load_attitude(q_I_B_xyzw);
    if (!q_I_B) return false;
    const Eigen::Matrix<T, 3, 1> rot_L = -omega_B.cast<T>() * latency[0];
    const QuaternionT<T> q_a = *q_I_B * Exp(rot_L);
    const Eigen::Matrix<T, 3, 1> d_S(delta_S[0], delta_S[1], delta_S[2]);
    const QuaternionT<T> q_B_S = q_B_S_nominal.cast<T>() * Exp(d_S);
    const Eigen::Matrix<T, 3, 1> b_B = transform(q_a, Eigen::Matrix<T, 3, 1>(r_I.cast<T>()));
    const Eigen::Matrix<T, 3, 1> b_pred_S = transform(q_B_S, b_B);
    const Eigen::Matrix<T, 2, 1> y = T_m.transpose().cast<T>() * (b_S.cast<T>() - b_pred_S);
    Eigen::Map<Eigen::Matrix<T, 2, 1>>{residual} = y / T(sigma);
    return true;
  }

  Quaternion q_B_S_nominal;
  Eigen::Vector3d b_S;
  Eigen::Vector3d r_I;
  Eigen::Matrix<double, 3, 2> T_m;
  double sigma;
  Eigen::Vector3d omega_B;
};

/// ceres::AutoDiffCostFunction over CalibratedStarFunctor (residual 2; blocks 4, 3, 1).
std::unique_ptr<ceres::CostFunction> make_autodiff_calibrated_star_cost(const Quaternion& q_B_S_nominal,
                                                                        const StarObservation& obs,
                                                                        const Eigen::Vector3d& omega_B);

/// GyroIntervalCost with the remaining gyro error k as a fourth block (preintegration.hpp):
///   φ    = J_b (b − b̄) + J_k (k − k̄),   Δq_c = Δq_ij(b̄, k̄) ⊗ Exp(φ)
///   e    = boxminus(q_j, q_i ⊗ Δq_c),    r = L e,   L = sqrt_information(Σ_ij)
/// Tangent Jacobians: those of GyroIntervalCost with φ in place of φ_b, and
///   ∂e/∂k = −J_l⁻¹(e) J_r(φ) J_k.
/// Parameter blocks: q_I_B at t_i (4), q_I_B at t_j (4), bias b_B (3), k (9). At k = k̄ it is
/// GyroIntervalCost on preintegrated.rotation (bit for bit when k̄ = 0). Throws ResidualError if
/// Σ_ij is not positive definite.
class CalibratedGyroIntervalCost final : public ceres::SizedCostFunction<3, 4, 4, 3, 9> {
 public:
  explicit CalibratedGyroIntervalCost(const CalibratedPreintegratedRotation& preintegrated);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;
  const CalibratedPreintegratedRotation& preintegrated() const { return pre_; }
  /// L = sqrt_information(Σ_ij): the whitening applied to e.
  const Eigen::Matrix3d& sqrt_info() const { return L_; }

 private:
  CalibratedPreintegratedRotation pre_;
  Eigen::Matrix3d L_;
};

/// The same residual as CalibratedGyroIntervalCost as a templated functor for
/// ceres::AutoDiffCostFunction<·, 3, 4, 4, 3, 9>.
struct CalibratedGyroIntervalFunctor {
  explicit CalibratedGyroIntervalFunctor(const CalibratedPreintegratedRotation& preintegrated);

  template <typename T>
  bool operator()(const T* q_i_xyzw, const T* q_j_xyzw, const T* bias_B, const T* k, T* residual) const {
    const std::optional<QuaternionT<T>> q_i = load_attitude(q_i_xyzw);
    const std::optional<QuaternionT<T>> q_j = load_attitude(q_j_xyzw);
    if (!q_i || !q_j) return false;
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> b(bias_B);
    const Eigen::Map<const Eigen::Matrix<T, 9, 1>> kk(k);
    const Eigen::Matrix<T, 3, 1> phi =
        J_dtheta_b.cast<T>() * (b - bias_lin_B.cast<T>()) + J_dtheta_k.cast<T>() * (kk - k_lin.cast<T>());
    const QuaternionT<T> dq_c = boxplus(delta_q.cast<T>(), phi);
    const Eigen::Matrix<T, 3, 1> e = boxminus(*q_j, *q_i * dq_c);
    Eigen::Map<Eigen::Matrix<T, 3, 1>>{residual} = L.cast<T>() * e;
    return true;
  }

  Quaternion delta_q;
  Eigen::Matrix3d J_dtheta_b;
  Eigen::Vector3d bias_lin_B;
  Matrix39d J_dtheta_k;
  GyroErrorVector k_lin;
  Eigen::Matrix3d L;
};

/// ceres::AutoDiffCostFunction over CalibratedGyroIntervalFunctor (residual 3; blocks 4, 4, 3, 9).
std::unique_ptr<ceres::CostFunction> make_autodiff_calibrated_gyro_interval_cost(
    const CalibratedPreintegratedRotation& preintegrated);

// ---------------------------------------------------------------------------------------------
// Tracker attitude solutions: the shared model of models.hpp (tracker_attitude_residual)
// ---------------------------------------------------------------------------------------------

/// One attitude solution q_I_S of a tracker mounted at q_B_S (TrackerAttitude):
///   y = tracker_attitude_residual(q_I_B, q_B_S, m).y = Log((q_I_B ⊗ q_B_S)⁻¹ ⊗ q_I_S) ∈ ℝ³ [rad, S],
///   r = L y,   L = sqrt_information(cov_S)   (Lᵀ L = cov_S⁻¹: r has identity covariance).
/// Tangent Jacobian ∂r/∂δθ = −L H, H = J_l⁻¹(y) R(q_B_S)ᵀ (y(q ⊞ δθ) = y − H δθ + O(δθ²)). The sign of
/// q_I_S does not matter (Log takes the short way). Parameter block: q_I_B (4). Preconditions
/// (ResidualError): q_B_S and m.q_I_S unit within 1e-6, m.cov_S symmetric (within 1e-9 relative;
/// symmetrized) and positive definite.
class TrackerAttitudeCost final : public ceres::SizedCostFunction<3, 4> {
 public:
  TrackerAttitudeCost(const Quaternion& q_B_S, const TrackerAttitude& m);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;
  /// L = sqrt_information(cov_S).
  const Eigen::Matrix3d& sqrt_info() const { return L_; }

 private:
  Quaternion q_B_S_;
  TrackerAttitude m_;
  Eigen::Matrix3d L_;
};

/// TrackerAttitudeCost with the tracker's alignment error δ_S and remaining latency dL
/// (calibrated_tracker_attitude_residual, the models of CalibratedStarCost):
///   q_a = q_I_B ⊗ Exp(−ω_B dL),   q_B_S = q_B_S,nominal ⊗ Exp(δ_S),   r = L Log((q_a ⊗ q_B_S)⁻¹ ⊗ q_I_S).
/// Tangent Jacobians (H_theta, H_S, H_L of calibrated_tracker_attitude_residual):
///   ∂r/∂δθ = −L H_theta,   ∂r/∂δ_S = −L H_S,   ∂r/∂dL = −L H_L.
/// Parameter blocks: q_I_B (4), δ_S (3) [rad], dL (1) [s]. At δ_S = 0, dL = 0 it is
/// TrackerAttitudeCost, bit for bit. Preconditions: those of TrackerAttitudeCost, ω_B finite.
class CalibratedTrackerAttitudeCost final : public ceres::SizedCostFunction<3, 4, 3, 1> {
 public:
  CalibratedTrackerAttitudeCost(const Quaternion& q_B_S_nominal, const TrackerAttitude& m,
                                const Eigen::Vector3d& omega_B);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  Quaternion q_B_S_nominal_;
  TrackerAttitude m_;
  Eigen::Matrix3d L_;
  Eigen::Vector3d omega_B_;
};

/// A Gaussian prior on one Euclidean calibration block of size n ≥ 1 (k: 9, δ_S: 3, dL: 1),
/// independent per element, N(x_prior_i, σ_i²):
///   r_i = (x_i − x_prior_i) / σ_i,   ∂r/∂x = diag(1/σ_i).
/// Parameter block: x (n). Throws ResidualError unless the sizes agree, n ≥ 1, x_prior is finite
/// and every σ_i is finite and > 0. Units are the block's.
class CalibrationPriorCost final : public ceres::CostFunction {
 public:
  CalibrationPriorCost(const Eigen::VectorXd& x_prior, const Eigen::VectorXd& sigma);
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override;

 private:
  Eigen::VectorXd x_prior_;
  Eigen::VectorXd inv_sigma_;
};

/// The prior σ of each element of k for GyroCalibrationPrior: sigma_scale_factor[i] at δK(i,i)
/// (k[0], k[4], k[8]), sigma_misalignment(r,c) at k[3r+c] elsewhere (dimensionless).
GyroErrorVector gyro_error_prior_sigma(const GyroCalibrationPrior& prior);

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
