#include "batch/body_quaternion_manifold.hpp"

#include <hamilton/core/manifold.hpp>
#include <hamilton/core/quaternion.hpp>

#include <Eigen/Core>

namespace hamilton::batch::detail {
namespace {

using RowMajor43 = Eigen::Matrix<double, 4, 3, Eigen::RowMajor>;
using RowMajor34 = Eigen::Matrix<double, 3, 4, Eigen::RowMajor>;

Quaternion load(const double* xyzw) { return Quaternion::from_xyzw(xyzw[0], xyzw[1], xyzw[2], xyzw[3]); }

}  // namespace

bool BodyQuaternionManifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  const Eigen::Map<const Eigen::Vector4d> xv(x);
  const Eigen::Map<const Eigen::Vector3d> d(delta);
  // Ceres treats a false return as a failed step and backs off; an exception would unwind through
  // its evaluators instead, so bad numbers are answered here rather than by boxplus' throw.
  if (!xv.allFinite() || !d.allFinite()) return false;
  try {
    Eigen::Map<Eigen::Vector4d>{x_plus_delta} = boxplus(load(x), Eigen::Vector3d(d)).xyzw();
  } catch (const QuaternionError&) {  // x is zero or overflows: not a point of the manifold
    return false;
  }
  return true;
}

bool BodyQuaternionManifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<RowMajor43>{jacobian} = J_boxplus_ambient(load(x));
  return true;
}

bool BodyQuaternionManifold::RightMultiplyByPlusJacobian(const double* x, const int num_rows,
                                                         const double* ambient_matrix,
                                                         double* tangent_matrix) const {
  // Ceres' default goes through a dynamically sized Jacobian; the fixed 4×3 product avoids the heap.
  using Ambient = Eigen::Matrix<double, Eigen::Dynamic, 4, Eigen::RowMajor>;
  using Tangent = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
  const Eigen::Matrix<double, 4, 3> J = J_boxplus_ambient(load(x));
  Eigen::Map<Tangent>(tangent_matrix, num_rows, 3).noalias() =
      Eigen::Map<const Ambient>(ambient_matrix, num_rows, 4) * J;
  return true;
}

bool BodyQuaternionManifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  const Eigen::Map<const Eigen::Vector4d> yv(y), xv(x);
  if (!yv.allFinite() || !xv.allFinite()) return false;
  Eigen::Map<Eigen::Vector3d>{y_minus_x} = boxminus(load(y), load(x));
  return true;
}

bool BodyQuaternionManifold::MinusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<RowMajor34>{jacobian} = J_boxminus_ambient(load(x));
  return true;
}

}  // namespace hamilton::batch::detail
