// hamilton — the gyro and star-tracker models shared by the MEKF, the RTS smoother and the batch
// solver. One implementation each, used by all estimators (docs/architecture.md).
//
// Error state (docs/conventions.md): x = [δθ; δb] ∈ ℝ⁶,
//   q_true = q_est ⊗ Exp(δθ)   (δθ in the body frame B, full angle [rad]),
//   b_true = b_est + δb        (gyro bias in B [rad/s]).
// Gyro model: ω_meas = ω_true + b + η_v, ḃ = η_u, with E[η_v η_vᵀ] = σ_v² I δ(t), E[η_u η_uᵀ] = σ_u² I δ(t)
// (σ_v = arw [rad/s^½], σ_u = rrw [rad/s^{3/2}]). With ω̂ = ω_meas − b̂ the error dynamics are
//   δθ̇ = −[ω̂]× δθ − δb − η_v,   δḃ = η_u.
// References: F. L. Markley, J. L. Crassidis, "Fundamentals of Spacecraft Attitude Determination
// and Control", Springer 2014, §6.2.4 (MEKF) and eqs. (6.83)–(6.86) for the discrete process noise.
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/Core>

namespace hamilton {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

/// Discrete-time error-state transition over one interval of constant corrected rate.
struct ErrorTransition {
  Matrix6d Phi;  ///< x(t+Δt) = Φ x(t) + w
  Matrix6d Q;    ///< E[w wᵀ]: symmetric positive semi-definite
};

/// The exact transition Φ(Δt) and process noise Q_d(Δt) of the error state for a constant corrected
/// body rate ω̂_B [rad/s] over Δt [s] (not a first-order approximation; valid for any Δt ≥ 0 and
/// any rate, with series forms for small |ω̂|Δt):
///   Φ = [[Exp(ω̂Δt)ᵀ, −Δt J_r(ω̂Δt)], [0, I]],
///   Q_11 = σ_v² Δt I + σ_u² (Δt³/3 I + k [ω̂]×²), Q_12 = −σ_u² ∫₀^Δt s J_r(ω̂ s) ds, Q_22 = σ_u² Δt I.
/// Preconditions: Δt ≥ 0, arw ≥ 0, rrw ≥ 0.
ErrorTransition gyro_error_transition(const Eigen::Vector3d& omega_hat_B, double dt, double arw, double rrw);

/// The same transition as its nonzero 3×3 blocks, for callers that use the structure (the MEKF
/// does, once per gyro sample):
///   Φ = [[A, B], [0, I]],   Q_d = [[Q11, Q12], [Q12ᵀ, q22 I]].
/// Every block is bit-identical to the corresponding block of gyro_error_transition() for the
/// same arguments (that function assembles its 6×6 matrices from these). Preconditions as there.
struct ErrorTransitionBlocks {
  Eigen::Matrix3d A;    ///< Exp(ω̂Δt)ᵀ = ∂δθ(t+Δt)/∂δθ(t)
  Eigen::Matrix3d B;    ///< −Δt J_r(ω̂Δt) = ∂δθ(t+Δt)/∂δb(t) [s]
  Eigen::Matrix3d Q11;  ///< attitude block of Q_d [rad²], symmetric
  Eigen::Matrix3d Q12;  ///< attitude–bias block of Q_d [rad²/s]
  double q22 = 0.0;     ///< bias block Q22 = q22 I, q22 = σ_u² Δt [rad²/s²]
};
ErrorTransitionBlocks gyro_error_transition_blocks(const Eigen::Vector3d& omega_hat_B, double dt, double arw,
                                                   double rrw);

/// The line of sight a tracker with mounting q_B_S would see for catalog direction r_I at attitude
/// q_I_B: b_S = transform(q_I_B ⊗ q_B_S, r_I). Preconditions: unit quaternions.
Eigen::Vector3d predict_star(const Quaternion& q_I_B, const Quaternion& q_B_S, const Eigen::Vector3d& r_I);

/// An orthonormal basis [t₁ t₂] of the plane perpendicular to the unit vector b (so that [t₁ t₂ b] is
/// right-handed). Deterministic and continuous except where b is close to the axis it is built from.
Eigen::Matrix<double, 3, 2> tangent_basis(const Eigen::Vector3d& b);

/// The star-vector measurement in the tangent plane of the measured direction (the QUEST
/// measurement model of Shuster & Oh, 1981, reduced to its two informative dimensions):
///   y = T_mᵀ (b_meas − b_pred(q̂)) ≈ H δθ + v,   v ~ N(0, σ² I₂),
/// with T_m = tangent_basis(b_meas). The basis depends on the measurement only, so H is the exact
/// derivative of y with respect to δθ at δθ = 0 (with a minus sign: y(q̂ ⊞ δθ) = y − H δθ + …),
/// for the filter (innovation) and the batch solver (residual) alike.
struct StarResidual {
  Eigen::Vector2d y;                   ///< innovation / residual [rad]
  Eigen::Matrix<double, 2, 3> H;       ///< ∂y_true/∂δθ: y ≈ H δθ for q_true = q̂ ⊞ δθ
  double sigma = 0.0;                  ///< 1σ per axis [rad]
};

/// The residual of one observed star at attitude q_I_B for a tracker mounted at q_B_S.
/// Preconditions: obs.b_S and obs.r_I unit, obs.sigma > 0.
StarResidual star_residual(const Quaternion& q_I_B, const Quaternion& q_B_S, const StarObservation& obs);

/// The attitude solution of a tracker (TrackerAttitude) as a residual in the sensor frame S:
///   q̂_I_S = q_I_B ⊗ q_B_S,   y = Log(q̂_I_S⁻¹ ⊗ q_I_S,meas) ∈ ℝ³ [rad],   E[y yᵀ] = cov_S at the truth.
/// With the measurement model q_I_S,meas = q_true_I_S ⊗ Exp(v_S) (measurements.hpp), y is exactly v_S
/// at the true attitude, so R = cov_S with no rotation. Log takes the short way (|y| ≤ π, w ≥ 0), so
/// q_I_S,meas and −q_I_S,meas give the same y, bit for bit: the sign of the measured quaternion never
/// matters. Sign convention of StarResidual: y ≈ H δθ + v for q_true = q_I_B ⊞ δθ, and y at
/// q_I_B ⊞ δθ is y − H δθ to first order, with the exact derivative at y (not only at y = 0):
///   q_I_B ⊗ Exp(δθ) ⊗ q_B_S = q̂_I_S ⊗ Exp(R_S_B δθ),   Log(Exp(−e) ⊗ Exp(y)) = y − J_l⁻¹(y) e + O(e²),
///   H = J_l⁻¹(y) R_S_B,   R_S_B = R(q_B_S)ᵀ.
/// (J_l⁻¹ is core/manifold.hpp's left_jacobian_inverse; H → R_S_B as y → 0.)
/// Preconditions: unit quaternions; m.cov_S symmetric positive definite (not checked here).
struct TrackerAttitudeResidual {
  Eigen::Vector3d y;   ///< residual / innovation in S [rad]
  Eigen::Matrix3d H;   ///< ∂y_true/∂δθ (right perturbation of q_I_B, body frame)
  Eigen::Matrix3d R;   ///< covariance of y's noise: m.cov_S symmetrized [rad²]
};
TrackerAttitudeResidual tracker_attitude_residual(const Quaternion& q_I_B, const Quaternion& q_B_S,
                                                  const TrackerAttitude& m);

// ---------------------------------------------------------------------------------------------
// In-flight calibration (calibration.hpp, calibration_state.hpp): the gyro error k and the star
// model with a tracker's alignment error δ_S and remaining latency dL. Shared by the MEKF, the RTS
// smoother and the batch solver (estimation/src/batch/preintegration.hpp, residuals.hpp), so that
// every estimator uses one model.
// ---------------------------------------------------------------------------------------------

/// The remaining gyro error δK as a parameter vector k ∈ ℝ⁹, row-major: k[3i + j] = δK(i, j)
/// (dimensionless; calibration_state.hpp).
using GyroErrorVector = Eigen::Matrix<double, 9, 1>;
/// A 3×9 Jacobian with respect to k.
using Matrix39d = Eigen::Matrix<double, 3, 9>;

/// δK(k): element (i, j) is k[3 i + j].
Eigen::Matrix3d gyro_error_matrix(const GyroErrorVector& k);
/// W(v) = blockdiag(vᵀ, vᵀ, vᵀ) (3×9), so that gyro_error_matrix(dk) v = W(v) dk for every dk.
/// With A(k) = I + δK(k) and the body rate ω_B = R_B_G A(k)⁻¹ ω̃_c − b, d(A⁻¹) = −A⁻¹ dA A⁻¹ gives
///   ∂ω_B/∂k = −R_B_G A(k̄)⁻¹ W(ω̄_c),   ω̄_c = A(k̄)⁻¹ ω̃_c   [rad/s].
Matrix39d gyro_error_rate_matrix(const Eigen::Vector3d& v);

/// The star residual with a tracker's calibration (the model of the batch's CalibratedStarCost,
/// estimation/src/batch/residuals.hpp):
///   q_a      = q_I_B ⊗ Exp(−ω_B dL)          the attitude at the true exposure time t_e − dL,
///   q_B_S    = q_B_S,nominal ⊗ Exp(δ_S)      the true mounting (not renormalized: unit to rounding),
///   y        = star_residual(q_a, q_B_S, obs).y   [rad].
/// ω_B [rad/s] is the corrected body rate at t_e, a constant of the measurement (the model is exact
/// for a constant rate over [t_e − dL, t_e]; an error δω of it enters as the product δω dL).
/// The Jacobians follow StarResidual's sign convention (y ≈ H δ for the true value = estimate + δ;
/// y at estimate + δ is y − H δ to first order). With H the star_residual H at (q_a, q_B_S) and
/// R_L = R(Exp(−ω_B dL)):
///   H_theta = H R_Lᵀ                     right perturbation of q_I_B: q_I_B ⊗ Exp(δθ) ⊗ Exp(−ω_B dL)
///                                        = q_a ⊗ Exp(R_Lᵀ δθ)                       [1]
///   H_S     = H R(q_B_S) J_r(δ_S)        δ_S Euclidean: Exp(δ_S + ε) = Exp(δ_S) Exp(J_r(δ_S) ε) [1]
///   H_L     = −H ω_B                     exact in dL: Exp(−ω(dL + ε)) = Exp(−ω dL) Exp(−ω ε)  [rad/s]
/// (H maps a right perturbation of q_a to −δy, H R(q_B_S) one of q_B_S; Markley & Crassidis 2014
/// §6.2 for the tangent-plane star model.) At δ_S = 0 and dL = 0 the products with Exp(0) are exact,
/// so y and H_theta equal star_residual(q_I_B, q_B_S_nominal, obs)'s y and H bit for bit.
/// Preconditions: those of star_residual; q_B_S_nominal unit; δ_S, dL and ω_B finite.
struct CalibratedStarResidual {
  Eigen::Vector2d y;                   ///< innovation / residual [rad]
  Eigen::Matrix<double, 2, 3> H_theta; ///< ∂y_true/∂δθ (right perturbation of q_I_B)
  Eigen::Matrix<double, 2, 3> H_S;     ///< ∂y_true/∂δ_S (sensor frame S)
  Eigen::Vector2d H_L;                 ///< ∂y_true/∂dL [rad/s]
  double sigma = 0.0;                  ///< 1σ per axis [rad]
};
CalibratedStarResidual calibrated_star_residual(const Quaternion& q_I_B, const Quaternion& q_B_S_nominal,
                                                const Eigen::Vector3d& delta_S, double dL,
                                                const Eigen::Vector3d& omega_B, const StarObservation& obs);

/// The tracker-attitude residual with a tracker's calibration (the model of the batch's
/// CalibratedTrackerAttitudeCost), with the latency and alignment models of
/// calibrated_star_residual:
///   q_a   = q_I_B ⊗ Exp(−ω_B dL),   q_B_S = q_B_S,nominal ⊗ Exp(δ_S),
///   y     = tracker_attitude_residual(q_a, q_B_S, m).y   [rad, S].
/// With H the tracker_attitude_residual H at (q_a, q_B_S) (= J_l⁻¹(y) R(q_B_S)ᵀ) and
/// R_L = R(Exp(−ω_B dL)):
///   H_theta = H R_Lᵀ                     q_I_B ⊗ Exp(δθ) ⊗ Exp(−ω_B dL) = q_a ⊗ Exp(R_Lᵀ δθ)   [1]
///   H_S     = J_l⁻¹(y) J_r(δ_S)          q_B_S is the last factor of q̂_I_S: Exp(δ_S + ε) =
///                                        Exp(δ_S) Exp(J_r(δ_S) ε) perturbs q̂_I_S on the right [1]
///   H_L     = −H ω_B                     Exp(−ω(dL + ε)) = Exp(−ω dL) Exp(−ω ε)             [rad/s]
/// At δ_S = 0 and dL = 0 the products with Exp(0) are exact, so y and H_theta equal
/// tracker_attitude_residual(q_I_B, q_B_S_nominal, m)'s bit for bit. Preconditions: those of
/// tracker_attitude_residual; δ_S, dL and ω_B finite.
struct CalibratedTrackerAttitudeResidual {
  Eigen::Vector3d y;        ///< residual / innovation in S [rad]
  Eigen::Matrix3d H_theta;  ///< ∂y_true/∂δθ
  Eigen::Matrix3d H_S;      ///< ∂y_true/∂δ_S
  Eigen::Vector3d H_L;      ///< ∂y_true/∂dL [rad/s]
  Eigen::Matrix3d R;        ///< m.cov_S symmetrized [rad²]
};
CalibratedTrackerAttitudeResidual calibrated_tracker_attitude_residual(const Quaternion& q_I_B,
                                                                      const Quaternion& q_B_S_nominal,
                                                                      const Eigen::Vector3d& delta_S, double dL,
                                                                      const Eigen::Vector3d& omega_B,
                                                                      const TrackerAttitude& m);

}  // namespace hamilton
