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

// The parameter blocks of a calibrated measurement cost: the attitude (with the norm of its ambient
// vector, for to_ambient), the tracker's δ_S and its dL. Empty when Ceres hands a point the model
// cannot be evaluated at (a zero or non-finite quaternion, a non-finite calibration).
struct CalibratedBlocks {
  Quaternion q_I_B;
  double norm = 0.0;
  Eigen::Vector3d delta_S;
  double dL = 0.0;
};

std::optional<CalibratedBlocks> load_calibrated_blocks(double const* const* parameters) {
  const std::optional<Quaternion> q_I_B = load_attitude(parameters[0]);
  if (!q_I_B) return std::nullopt;
  const Eigen::Map<const Eigen::Vector3d> delta_S(parameters[1]);
  const double dL = parameters[2][0];
  if (!(delta_S.allFinite() && std::isfinite(dL))) return std::nullopt;
  return CalibratedBlocks{*q_I_B, Eigen::Map<const Eigen::Vector4d>(parameters[0]).norm(), delta_S, dL};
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

// ---- Calibrated residuals --------------------------------------------------------------------

CalibratedStarCost::CalibratedStarCost(const Quaternion& q_B_S_nominal, const StarObservation& obs,
                                       const Eigen::Vector3d& omega_B)
    : q_B_S_nominal_(q_B_S_nominal), obs_(obs), omega_B_(omega_B) {
  check_star_inputs(q_B_S_nominal, obs);
  if (!omega_B.allFinite()) throw ResidualError("calibrated star cost: the body rate must be finite");
}

bool CalibratedStarCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const std::optional<CalibratedBlocks> blocks = load_calibrated_blocks(parameters);
  if (!blocks) return false;
  const Quaternion& q_I_B = blocks->q_I_B;
  const double norm = blocks->norm;
  const Eigen::Vector3d& delta_S = blocks->delta_S;
  const double dL = blocks->dL;

  // Products with Exp(0) = [0, 0, 0, 1] are exact, so at δ_S = 0, dL = 0 this is StarCost's
  // arithmetic; renormalizing q_B_S would break that for a change of an ulp.
  const Eigen::Vector3d rot_L = -omega_B_ * dL;
  const Quaternion dq_L = Exp(rot_L);
  const Quaternion q_a = q_I_B * dq_L;
  const Quaternion q_B_S = q_B_S_nominal_ * Exp(delta_S);
  const StarResidual s = star_residual(q_a, q_B_S, obs_);
  const double inv_sigma = 1.0 / obs_.sigma;
  Eigen::Map<Eigen::Vector2d>{residuals} = s.y * inv_sigma;

  if (jacobians == nullptr) return true;
  // Every block moves q_a or q_B_S on the right. H maps a right perturbation of q_a to −δy, and
  // H R(q_B_S) one of q_B_S: H = T_mᵀ R(q_B_S)ᵀ [b_B]× = T_mᵀ [b_pred_S]× R(q_B_S)ᵀ.
  if (jacobians[0] != nullptr) {
    // q_I_B ⊗ Exp(δθ) ⊗ Exp(rot_L) = q_a ⊗ Exp(R_Lᵀ δθ).
    const Eigen::Matrix<double, 2, 3> J = -inv_sigma * s.H * to_rotation_matrix(dq_L).transpose();
    Eigen::Map<AmbientJacobian<2>>{jacobians[0]} = to_ambient<2>(J, q_I_B, norm);
  }
  if (jacobians[1] != nullptr) {
    const Eigen::Matrix<double, 2, 3> J =
        -inv_sigma * s.H * to_rotation_matrix(q_B_S) * right_jacobian(delta_S);
    Eigen::Map<Eigen::Matrix<double, 2, 3, Eigen::RowMajor>>{jacobians[1]} = J;
  }
  if (jacobians[2] != nullptr) {
    Eigen::Map<Eigen::Vector2d>{jacobians[2]} = inv_sigma * s.H * omega_B_;
  }
  return true;
}

CalibratedStarFunctor::CalibratedStarFunctor(const Quaternion& q_B_S_nominal_in, const StarObservation& obs,
                                             const Eigen::Vector3d& omega_B_in)
    : q_B_S_nominal(q_B_S_nominal_in),
      b_S(obs.b_S),
      r_I(obs.r_I),
      T_m(tangent_basis(obs.b_S)),
      sigma(obs.sigma),
      omega_B(omega_B_in) {
  check_star_inputs(q_B_S_nominal_in, obs);
  if (!omega_B_in.allFinite()) throw ResidualError("calibrated star cost: the body rate must be finite");
}

std::unique_ptr<ceres::CostFunction> make_autodiff_calibrated_star_cost(const Quaternion& q_B_S_nominal,
                                                                        const StarObservation& obs,
                                                                        const Eigen::Vector3d& omega_B) {
  return std::make_unique<ceres::AutoDiffCostFunction<CalibratedStarFunctor, 2, 4, 3, 1>>(
      new CalibratedStarFunctor(q_B_S_nominal, obs, omega_B));
}

CalibratedGyroIntervalCost::CalibratedGyroIntervalCost(const CalibratedPreintegratedRotation& preintegrated)
    : pre_(preintegrated), L_(sqrt_information(preintegrated.rotation.covariance)) {}

bool CalibratedGyroIntervalCost::Evaluate(double const* const* parameters, double* residuals,
                                          double** jacobians) const {
  const double norm_i = Eigen::Map<const Eigen::Vector4d>(parameters[0]).norm();
  const double norm_j = Eigen::Map<const Eigen::Vector4d>(parameters[1]).norm();
  const std::optional<Quaternion> q_i = load_attitude(parameters[0]);
  const std::optional<Quaternion> q_j = load_attitude(parameters[1]);
  if (!q_i || !q_j) return false;
  const Eigen::Map<const Eigen::Vector3d> b(parameters[2]);
  const Eigen::Map<const GyroErrorVector> k(parameters[3]);
  if (!(b.allFinite() && k.allFinite())) return false;

  const PreintegratedRotation& p = pre_.rotation;
  const Eigen::Vector3d phi = p.J_dtheta_b * (b - p.bias_lin_B) + pre_.J_dtheta_k * (k - pre_.k_lin);
  const Quaternion dq_c = boxplus(p.delta_q, phi);
  const Eigen::Vector3d e = boxminus(*q_j, *q_i * dq_c);
  Eigen::Map<Eigen::Vector3d>{residuals} = L_ * e;

  if (jacobians == nullptr) return true;
  // As GyroIntervalCost; k moves φ exactly as the bias does, through J_k instead of J_b.
  const Eigen::Matrix3d J_e_pred = J_boxminus_q0(e);
  if (jacobians[0] != nullptr) {
    const Eigen::Matrix3d J_e_dtheta_i = J_e_pred * to_rotation_matrix(dq_c).transpose();
    Eigen::Map<AmbientJacobian<3>>{jacobians[0]} = to_ambient<3>(L_ * J_e_dtheta_i, *q_i, norm_i);
  }
  if (jacobians[1] != nullptr) {
    const Eigen::Matrix3d J_e_dtheta_j = J_boxminus_q1(e);
    Eigen::Map<AmbientJacobian<3>>{jacobians[1]} = to_ambient<3>(L_ * J_e_dtheta_j, *q_j, norm_j);
  }
  if (jacobians[2] == nullptr && jacobians[3] == nullptr) return true;
  const Eigen::Matrix3d J_e_phi = J_e_pred * J_boxplus_dtheta(phi);
  if (jacobians[2] != nullptr) {
    Eigen::Map<Jacobian33>{jacobians[2]} = L_ * J_e_phi * p.J_dtheta_b;
  }
  if (jacobians[3] != nullptr) {
    Eigen::Map<Eigen::Matrix<double, 3, 9, Eigen::RowMajor>>{jacobians[3]} = L_ * J_e_phi * pre_.J_dtheta_k;
  }
  return true;
}

CalibratedGyroIntervalFunctor::CalibratedGyroIntervalFunctor(const CalibratedPreintegratedRotation& preintegrated)
    : delta_q(preintegrated.rotation.delta_q),
      J_dtheta_b(preintegrated.rotation.J_dtheta_b),
      bias_lin_B(preintegrated.rotation.bias_lin_B),
      J_dtheta_k(preintegrated.J_dtheta_k),
      k_lin(preintegrated.k_lin),
      L(sqrt_information(preintegrated.rotation.covariance)) {}

std::unique_ptr<ceres::CostFunction> make_autodiff_calibrated_gyro_interval_cost(
    const CalibratedPreintegratedRotation& preintegrated) {
  return std::make_unique<ceres::AutoDiffCostFunction<CalibratedGyroIntervalFunctor, 3, 4, 4, 3, 9>>(
      new CalibratedGyroIntervalFunctor(preintegrated));
}

// ---- Tracker attitudes ----------------------------------------------------------------------

namespace {

// The measurement with q_I_S normalized and cov_S symmetrized, after the checks of the header.
TrackerAttitude checked_attitude(const Quaternion& q_B_S, const TrackerAttitude& m) {
  if (!q_B_S.is_unit(1e-9)) throw ResidualError("tracker attitude cost: the tracker mounting q_B_S must be unit");
  if (!(m.q_I_S.xyzw().allFinite() && m.q_I_S.is_unit(1e-6))) {
    throw ResidualError("tracker attitude cost: the measured q_I_S must be a unit quaternion");
  }
  const double scale = m.cov_S.cwiseAbs().maxCoeff();
  if (!(m.cov_S.allFinite() && (m.cov_S - m.cov_S.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale)) {
    throw ResidualError("tracker attitude cost: cov_S must be finite and symmetric");
  }
  TrackerAttitude out = m;
  out.q_I_S = m.q_I_S.normalized();
  out.cov_S = 0.5 * (m.cov_S + m.cov_S.transpose());
  return out;
}

}  // namespace

TrackerAttitudeCost::TrackerAttitudeCost(const Quaternion& q_B_S, const TrackerAttitude& m)
    : q_B_S_(q_B_S), m_(checked_attitude(q_B_S, m)), L_(sqrt_information(m_.cov_S)) {}

bool TrackerAttitudeCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const double norm = Eigen::Map<const Eigen::Vector4d>(parameters[0]).norm();
  const std::optional<Quaternion> q_I_B = load_attitude(parameters[0]);
  if (!q_I_B) return false;
  const TrackerAttitudeResidual a = tracker_attitude_residual(*q_I_B, q_B_S_, m_);
  Eigen::Map<Eigen::Vector3d>{residuals} = L_ * a.y;
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    const Eigen::Matrix3d J = -L_ * a.H;
    Eigen::Map<AmbientJacobian<3>>{jacobians[0]} = to_ambient<3>(J, *q_I_B, norm);
  }
  return true;
}

CalibratedTrackerAttitudeCost::CalibratedTrackerAttitudeCost(const Quaternion& q_B_S_nominal, const TrackerAttitude& m,
                                                             const Eigen::Vector3d& omega_B)
    : q_B_S_nominal_(q_B_S_nominal),
      m_(checked_attitude(q_B_S_nominal, m)),
      L_(sqrt_information(m_.cov_S)),
      omega_B_(omega_B) {
  if (!omega_B.allFinite()) throw ResidualError("calibrated tracker attitude cost: the body rate must be finite");
}

bool CalibratedTrackerAttitudeCost::Evaluate(double const* const* parameters, double* residuals,
                                             double** jacobians) const {
  const std::optional<CalibratedBlocks> blocks = load_calibrated_blocks(parameters);
  if (!blocks) return false;
  const Quaternion& q_I_B = blocks->q_I_B;
  const double norm = blocks->norm;
  const CalibratedTrackerAttitudeResidual a =
      calibrated_tracker_attitude_residual(q_I_B, q_B_S_nominal_, blocks->delta_S, blocks->dL, omega_B_, m_);
  Eigen::Map<Eigen::Vector3d>{residuals} = L_ * a.y;
  if (jacobians == nullptr) return true;
  if (jacobians[0] != nullptr) {
    const Eigen::Matrix3d J = -L_ * a.H_theta;
    Eigen::Map<AmbientJacobian<3>>{jacobians[0]} = to_ambient<3>(J, q_I_B, norm);
  }
  if (jacobians[1] != nullptr) Eigen::Map<Jacobian33>{jacobians[1]} = -L_ * a.H_S;
  if (jacobians[2] != nullptr) Eigen::Map<Eigen::Vector3d>{jacobians[2]} = -L_ * a.H_L;
  return true;
}

CalibrationPriorCost::CalibrationPriorCost(const Eigen::VectorXd& x_prior, const Eigen::VectorXd& sigma)
    : x_prior_(x_prior) {
  if (x_prior.size() < 1 || x_prior.size() != sigma.size()) {
    throw ResidualError("calibration prior cost: the prior and its sigmas must have the same size >= 1");
  }
  if (!x_prior.allFinite()) throw ResidualError("calibration prior cost: the prior mean must be finite");
  if (!(sigma.allFinite() && (sigma.array() > 0.0).all())) {
    throw ResidualError("calibration prior cost: every sigma must be finite and > 0");
  }
  inv_sigma_ = sigma.cwiseInverse();
  const int n = static_cast<int>(x_prior.size());
  set_num_residuals(n);
  mutable_parameter_block_sizes()->push_back(n);
}

bool CalibrationPriorCost::Evaluate(double const* const* parameters, double* residuals, double** jacobians) const {
  const Eigen::Index n = x_prior_.size();
  const Eigen::Map<const Eigen::VectorXd> x(parameters[0], n);
  Eigen::Map<Eigen::VectorXd>(residuals, n) = inv_sigma_.cwiseProduct(x - x_prior_);
  if (jacobians != nullptr && jacobians[0] != nullptr) {
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> J(jacobians[0], n, n);
    J.setZero();
    J.diagonal() = inv_sigma_;
  }
  return true;
}

GyroErrorVector gyro_error_prior_sigma(const GyroCalibrationPrior& prior) {
  GyroErrorVector sigma;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      sigma[3 * r + c] = r == c ? prior.sigma_scale_factor[r] : prior.sigma_misalignment(r, c);
    }
  }
  return sigma;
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
