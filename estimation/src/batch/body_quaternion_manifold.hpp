// hamilton — the attitude manifold of the batch solver, as a ceres::Manifold.
//
// Private to the batch solver (estimation/src/batch/, namespace batch::detail, not installed): it
// includes Ceres, and no installed header does, so Ceres types never reach the library's users.
//
// Parameter block: the attitude q_I_B stored in OUR order [x, y, z, w] (AmbientSize 4), i.e. the
// memory of hamilton::Quaternion::data(). Tangent: δθ ∈ ℝ³ in the body frame B, full angle [rad]
// (TangentSize 3). The operations are exactly the core's ⊞ / ⊟ (core/manifold.hpp), so a batch
// covariance means what the MEKF covariance means:
//
//   Plus(x, δ)     = boxplus(x, δ)  = x ⊗ Exp(δ)       (RIGHT perturbation, full angle)
//   Minus(y, x)    = boxminus(y, x) = Log(x* ⊗ y),      |Minus| ≤ π
//   PlusJacobian   = J_boxplus_ambient(x)   (4×3)  = ½ L(x)[:, 0:3]
//   MinusJacobian  = J_boxminus_ambient(x)  (3×4)  = 2 L(x)[:, 0:3]ᵀ,   MinusJacobian · PlusJacobian = I₃
//
// This is NOT Ceres' QuaternionManifold (w-first storage) nor EigenQuaternionManifold: both of
// those perturb on the LEFT, Plus(x, δ) = Exp(δ) ⊗ x, i.e. with δ in the inertial frame. The two
// agree only when δ is rotated by R(x): Exp(δ) ⊗ x = x ⊗ Exp(R(x)ᵀ δ). Do not mix them.
//
// Double cover: Minus takes the short way (|Minus(y, x)| ≤ π), so Plus(x, Minus(y, x)) is the
// rotation y with the sign of the hemisphere of x: it returns y itself when dot(x, y) ≥ 0 and −y
// (the same rotation) otherwise. Ceres' own quaternion manifolds instead return y with its sign
// for every y, at the price of tangent vectors up to 2π; a solver never notices the difference.
//
// Preconditions: x and y are unit quaternions (Ceres keeps them so through Plus, which
// normalizes). Plus and Minus return false (they do not throw) for a non-finite input, Plus also
// for a zero x.
#pragma once

#include <ceres/manifold.h>

namespace hamilton::batch::detail {

/// ceres::Manifold for q_I_B in storage order [x, y, z, w] with the core's right-perturbation,
/// full-angle ⊞ / ⊟ (see the file comment). Stateless; one instance may be shared by every
/// attitude block of a problem (give the problem a non-owning pointer, or let it own one each).
class BodyQuaternionManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 4; }
  int TangentSize() const override { return 3; }

  /// x_plus_delta = x ⊗ Exp(δ), normalized. False if x or δ is not finite, or x is zero.
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  /// Row-major 4×3: J_boxplus_ambient(x).
  bool PlusJacobian(const double* x, double* jacobian) const override;
  /// tangent_matrix (num_rows×3) = ambient_matrix (num_rows×4) · PlusJacobian(x), row-major.
  bool RightMultiplyByPlusJacobian(const double* x, int num_rows, const double* ambient_matrix,
                                   double* tangent_matrix) const override;
  /// y_minus_x = Log(x* ⊗ y) ∈ ℝ³, |·| ≤ π. Independent of the scale and sign of y and x.
  /// False if y or x is not finite.
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  /// Row-major 3×4: J_boxminus_ambient(x).
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

}  // namespace hamilton::batch::detail
