#include <hamilton/estimation/models.hpp>

#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>

#include <cmath>

namespace hamilton {

ErrorTransitionBlocks gyro_error_transition_blocks(const Eigen::Vector3d& omega_hat_B, double dt, double arw,
                                                   double rrw) {
  // This runs once per gyro sample in the MEKF, so every coefficient comes from one angle and at
  // most one sincos. With u = |ω̂|Δt, W = [ω̂]× and [φ]× = Δt W:
  //   Exp(φ)ᵀ as a matrix = I − s [φ]× + a [φ]×²,  J_r(φ) = I − a [φ]× + b [φ]×²,
  //   s = sin u/u,  a = (1 − cos u)/u²,  b = (u − sin u)/u³,
  //   c1 = (u − sin u)/|ω̂|³ = b Δt³,  c2 = (u²/2 − 1 + cos u)/|ω̂|⁴,  k = (u³/3 − 2u + 2 sin u)/|ω̂|⁵.
  // Their Taylor series in u avoid the catastrophic cancellation of the closed forms at small u
  // (the first omitted terms are below 1e-17 relative there); above, the half-angle forms
  // 1 − cos u = 2 sin²(u/2) keep a and c2 free of the cancellation in 1 − cos u.
  const Eigen::Matrix3d W = skew(omega_hat_B);
  const double w2 = omega_hat_B.squaredNorm();
  // [ω̂]×² = ω̂ω̂ᵀ − |ω̂|² I: a quarter of the multiplications of W·W.
  Eigen::Matrix3d W2 = omega_hat_B * omega_hat_B.transpose();
  W2.diagonal().array() -= w2;
  const double dt2 = dt * dt, dt3 = dt2 * dt;
  const double u2 = w2 * dt2;
  double s, a, b, c2, k;
  if (u2 < 1e-4) {
    const double u4 = u2 * u2;
    s = 1.0 - u2 / 6 + u4 / 120 - u4 * u2 / 5040;
    a = 0.5 - u2 / 24 + u4 / 720 - u4 * u2 / 40320;
    b = 1.0 / 6 - u2 / 120 + u4 / 5040 - u4 * u2 / 362880;
    c2 = dt3 * dt * (1.0 / 24 - u2 / 720 + u4 / 40320);
    k = dt3 * dt2 * (1.0 / 60 - u2 / 2520 + u4 / 181440);
  } else {
    const double w = std::sqrt(w2);
    const double u = w * dt;
    const double sh = std::sin(0.5 * u), ch = std::cos(0.5 * u);
    const double sin_u = 2.0 * sh * ch;
    s = sin_u / u;
    a = 2.0 * sh * sh / u2;
    b = (u - sin_u) / (u2 * u);
    c2 = (0.5 * u2 - 2.0 * sh * sh) / (w2 * w2);
    k = (u2 * u / 3 - 2 * u + 2 * sin_u) / (w2 * w2 * w);
  }
  const double c1 = b * dt3;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();

  ErrorTransitionBlocks out;
  out.A = I - (s * dt) * W + (a * dt2) * W2;
  out.B = -dt * (I - (a * dt) * W + (b * dt2) * W2);

  // Q_11 = σ_v² Δt I + σ_u² (Δt³/3 I + k W²),  Q_12 = −σ_u² (Δt²/2 I − c1 W + c2 W²),  Q_22 = σ_u² Δt I.
  const double sv2 = arw * arw, su2 = rrw * rrw;
  out.Q11 = (su2 * k) * W2;
  out.Q11.diagonal().array() += sv2 * dt + su2 * dt3 / 3;
  out.Q12 = (su2 * c1) * W - (su2 * c2) * W2;
  out.Q12.diagonal().array() -= su2 * 0.5 * dt2;
  out.q22 = su2 * dt;
  return out;
}

ErrorTransition gyro_error_transition(const Eigen::Vector3d& omega_hat_B, double dt, double arw, double rrw) {
  const ErrorTransitionBlocks blocks = gyro_error_transition_blocks(omega_hat_B, dt, arw, rrw);
  ErrorTransition out;
  out.Phi.setIdentity();
  out.Phi.topLeftCorner<3, 3>() = blocks.A;
  out.Phi.topRightCorner<3, 3>() = blocks.B;
  out.Q.topLeftCorner<3, 3>() = blocks.Q11;
  out.Q.topRightCorner<3, 3>() = blocks.Q12;
  out.Q.bottomLeftCorner<3, 3>() = blocks.Q12.transpose();
  out.Q.bottomRightCorner<3, 3>() = blocks.q22 * Eigen::Matrix3d::Identity();
  return out;
}

Eigen::Vector3d predict_star(const Quaternion& q_I_B, const Quaternion& q_B_S, const Eigen::Vector3d& r_I) {
  return transform(q_I_B * q_B_S, r_I);
}

Eigen::Matrix<double, 3, 2> tangent_basis(const Eigen::Vector3d& b) {
  // Build from the coordinate axis least aligned with b, so the cross product is never small.
  int axis = 0;
  b.cwiseAbs().minCoeff(&axis);
  const Eigen::Vector3d t1 = b.cross(Eigen::Vector3d::Unit(axis)).normalized();
  const Eigen::Vector3d t2 = b.cross(t1);
  Eigen::Matrix<double, 3, 2> T;
  T.col(0) = t1;
  T.col(1) = t2;
  return T;
}

StarResidual star_residual(const Quaternion& q_I_B, const Quaternion& q_B_S, const StarObservation& obs) {
  const Eigen::Vector3d b_B = transform(q_I_B, obs.r_I);
  const Eigen::Vector3d b_pred_S = transform(q_B_S, b_B);
  const Eigen::Matrix<double, 3, 2> T = tangent_basis(obs.b_S);
  StarResidual out;
  out.y = T.transpose() * (obs.b_S - b_pred_S);
  // ∂b_pred_S/∂δθ = R_S_B [b_B]× (J_transform_dtheta(q_I_B, r_I) = [b_B]×, from b_B above).
  out.H = T.transpose() * to_rotation_matrix(q_B_S).transpose() * skew(b_B);
  out.sigma = obs.sigma;
  return out;
}

TrackerAttitudeResidual tracker_attitude_residual(const Quaternion& q_I_B, const Quaternion& q_B_S,
                                                  const TrackerAttitude& m) {
  TrackerAttitudeResidual out;
  // Log picks w ≥ 0 itself, so the measured sign drops out here and nowhere else.
  out.y = Log((q_I_B * q_B_S).conjugate() * m.q_I_S);
  out.H = left_jacobian_inverse(out.y) * to_rotation_matrix(q_B_S).transpose();
  out.R = 0.5 * (m.cov_S + m.cov_S.transpose());
  return out;
}

Eigen::Matrix3d gyro_error_matrix(const GyroErrorVector& k) {
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(k.data());
}

Matrix39d gyro_error_rate_matrix(const Eigen::Vector3d& v) {
  Matrix39d W = Matrix39d::Zero();
  for (int i = 0; i < 3; ++i) W.block<1, 3>(i, 3 * i) = v.transpose();
  return W;
}

CalibratedStarResidual calibrated_star_residual(const Quaternion& q_I_B, const Quaternion& q_B_S_nominal,
                                                const Eigen::Vector3d& delta_S, double dL,
                                                const Eigen::Vector3d& omega_B, const StarObservation& obs) {
  // Products with Exp(0) = [0, 0, 0, 1] are exact, so at δ_S = 0, dL = 0 this is star_residual's
  // arithmetic; renormalizing q_B_S would break that for a change of an ulp.
  const Quaternion dq_L = Exp(Eigen::Vector3d(-omega_B * dL));
  const Quaternion q_a = q_I_B * dq_L;
  const Quaternion q_B_S = q_B_S_nominal * Exp(delta_S);
  const StarResidual s = star_residual(q_a, q_B_S, obs);
  CalibratedStarResidual out;
  out.y = s.y;
  out.sigma = s.sigma;
  out.H_theta = s.H * to_rotation_matrix(dq_L).transpose();
  out.H_S = s.H * to_rotation_matrix(q_B_S) * right_jacobian(delta_S);
  out.H_L = -(s.H * omega_B);
  return out;
}

CalibratedTrackerAttitudeResidual calibrated_tracker_attitude_residual(const Quaternion& q_I_B,
                                                                      const Quaternion& q_B_S_nominal,
                                                                      const Eigen::Vector3d& delta_S, double dL,
                                                                      const Eigen::Vector3d& omega_B,
                                                                      const TrackerAttitude& m) {
  // As calibrated_star_residual: no renormalization, so that δ_S = 0, dL = 0 is the plain arithmetic.
  const Quaternion dq_L = Exp(Eigen::Vector3d(-omega_B * dL));
  const Quaternion q_B_S = q_B_S_nominal * Exp(delta_S);
  const TrackerAttitudeResidual a = tracker_attitude_residual(q_I_B * dq_L, q_B_S, m);
  CalibratedTrackerAttitudeResidual out;
  out.y = a.y;
  out.R = a.R;
  out.H_theta = a.H * to_rotation_matrix(dq_L).transpose();
  out.H_S = left_jacobian_inverse(a.y) * right_jacobian(delta_S);
  out.H_L = -(a.H * omega_B);
  return out;
}

}  // namespace hamilton
