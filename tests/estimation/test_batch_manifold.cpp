// The batch solver's attitude manifold: Ceres' own manifold invariants (ceres/manifold_test_utils.h:
// x ⊞ 0 = x, x ⊟ x = 0, (x ⊞ δ) ⊟ x = δ, x ⊞ (y ⊟ x) = y, Plus/Minus Jacobians by Ridders' numeric
// differentiation, MinusJacobian·PlusJacobian = I, RightMultiplyByPlusJacobian) at random points and
// at the inputs that break naive code; and proof that it is not Ceres' EigenQuaternionManifold.
#include <hamilton/core/manifold.hpp>
#include "batch/body_quaternion_manifold.hpp"

#include <ceres/manifold.h>
#include <ceres/manifold_test_utils.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <vector>

#include "testing/random.hpp"

namespace hamilton::batch::detail {
namespace {

using testing::Rng;
using testing::SameRotation;

// Ceres' matchers work on ceres::Vector (dynamic Eigen vectors).
ceres::Vector ambient(const Quaternion& q) { return ceres::Vector(q.xyzw()); }
ceres::Vector tangent(const Eigen::Vector3d& d) { return ceres::Vector(d); }

// The same rotation as y, with the sign of x's hemisphere. Minus takes the short way round
// (|y ⊟ x| ≤ π), so x ⊞ (y ⊟ x) reproduces y component-wise only for dot(x, y) ≥ 0 (see
// manifold.hpp); Ceres' PlusMinusIsIdentityAt compares components.
Quaternion same_hemisphere(const Quaternion& y, const Quaternion& x) { return sign_continuous(y, x); }

constexpr double kTolerance = 1e-9;

void expect_invariants(const BodyQuaternionManifold& manifold, const Quaternion& xq, const Eigen::Vector3d& delta,
                       const Quaternion& yq) {
  using namespace ceres;  // NOLINT: the invariant macro names Ceres' matchers unqualified
  const Vector x = ambient(xq);
  const Vector d = tangent(delta);
  const Vector y = ambient(same_hemisphere(yq, xq));
  EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, d, y, kTolerance);
}

TEST(BodyQuaternionManifold, SizesAreAmbient4Tangent3) {
  const BodyQuaternionManifold m;
  EXPECT_EQ(m.AmbientSize(), 4);
  EXPECT_EQ(m.TangentSize(), 3);
}

TEST(BodyQuaternionManifold, CeresInvariantsHoldAtRandomPoints) {
  const BodyQuaternionManifold m;
  Rng rng(701);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Quaternion x = rng.rotation();
    const Quaternion y = rng.rotation();
    // Steps up to just short of π (Minus is the short way, so π itself is ambiguous), and small ones.
    const double angle = (n % 4 == 0) ? std::pow(10.0, rng.uniform(-6, -1)) : rng.uniform(0.0, std::numbers::pi - 1e-3);
    expect_invariants(m, x, angle * rng.unit_vector(), y);
  }
}

TEST(BodyQuaternionManifold, CeresInvariantsHoldAtEdgeCases) {
  const BodyQuaternionManifold m;
  Rng rng(702);
  const double pi = std::numbers::pi;
  const std::vector<Quaternion> points = {
      Quaternion::identity(),
      Quaternion::from_xyzw(0, 0, 0, -1),                 // identity, negative sign
      Quaternion::from_xyzw(0.6, 0.0, 0.8, -0.0),         // 180°, w = −0.0
      Quaternion::from_xyzw(0.0, 1.0, 0.0, 0.0),          // 180° about y
      Quaternion::from_xyzw(0.1, -0.2, 0.3, -0.9).normalized(),  // negative w
      from_axis_angle(Eigen::Vector3d(1, 2, 3), pi - 1e-3),
      from_axis_angle(Eigen::Vector3d(-3, 1, 2), pi - 1e-6),
  };
  const std::vector<double> angles = {1e-6, 0.3, pi - 1e-3, pi - 1e-6};
  for (const Quaternion& x : points) {
    for (double angle : angles) {
      expect_invariants(m, x, angle * rng.unit_vector(), rng.rotation());
    }
    expect_invariants(m, x, Eigen::Vector3d::Zero(), x);
    expect_invariants(m, x, Eigen::Vector3d::Zero(), -x);
  }
}

// At the identity a tiny step survives the round trip exactly (no large component to absorb it),
// down to √(min double): (1 ⊞ δ) ⊟ 1 = δ to relative precision.
TEST(BodyQuaternionManifold, TinyStepsRoundTripAtTheIdentity) {
  const BodyQuaternionManifold m;
  Rng rng(703);
  const Eigen::Vector4d x = Quaternion::identity().xyzw();
  for (double scale : {1e-154, 1e-100, 1e-20, 1e-10}) {
    const Eigen::Vector3d d = scale * rng.unit_vector();
    Eigen::Vector4d xp;
    Eigen::Vector3d back;
    ASSERT_TRUE(m.Plus(x.data(), d.data(), xp.data()));
    ASSERT_TRUE(m.Minus(xp.data(), x.data(), back.data()));
    EXPECT_LE((back - d).norm(), 1e-15 * d.norm()) << scale;
  }
}

// The other hemisphere: Plus(x, Minus(y, x)) is the rotation y (as −y), not a different rotation.
TEST(BodyQuaternionManifold, PlusMinusGivesTheSameRotationForEitherSign) {
  const BodyQuaternionManifold m;
  Rng rng(704);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Quaternion x = rng.rotation();
    const Quaternion y = rng.rotation();
    Eigen::Vector3d d;
    Eigen::Vector4d back;
    ASSERT_TRUE(m.Minus(y.data(), x.data(), d.data()));
    EXPECT_LE(d.norm(), std::numbers::pi + 1e-12);
    ASSERT_TRUE(m.Plus(x.data(), d.data(), back.data()));
    EXPECT_TRUE(SameRotation(Quaternion::from_xyzw(back), y, 1e-12));
    const double sign = dot(x, y) >= 0 ? 1.0 : -1.0;
    EXPECT_LT((back - sign * y.xyzw()).norm(), 1e-12);
  }
}

// The manifold is the core's ⊞/⊟, to the last bit: there is one implementation.
TEST(BodyQuaternionManifold, IsTheCoreBoxplusAndBoxminus) {
  const BodyQuaternionManifold m;
  Rng rng(705);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Quaternion x = rng.rotation();
    const Quaternion y = rng.rotation();
    const Eigen::Vector3d d = rng.gaussian(1.0);
    Eigen::Vector4d xp;
    Eigen::Vector3d ym;
    ASSERT_TRUE(m.Plus(x.data(), d.data(), xp.data()));
    ASSERT_TRUE(m.Minus(y.data(), x.data(), ym.data()));
    EXPECT_EQ(xp, boxplus(x, d).xyzw());
    EXPECT_EQ(ym, boxminus(y, x));
  }
}

TEST(BodyQuaternionManifold, PlusRefusesNonFiniteInput) {
  const BodyQuaternionManifold m;
  const Eigen::Vector4d x = Quaternion::identity().xyzw();
  const Eigen::Vector4d zero = Eigen::Vector4d::Zero();
  const Eigen::Vector3d nan_step(std::nan(""), 0, 0);
  const Eigen::Vector3d step(0.1, 0, 0);
  Eigen::Vector4d out;
  Eigen::Vector3d d;
  EXPECT_FALSE(m.Plus(x.data(), nan_step.data(), out.data()));
  EXPECT_FALSE(m.Plus(zero.data(), step.data(), out.data()));
  const Eigen::Vector4d nan_q(std::nan(""), 0, 0, 1);
  EXPECT_FALSE(m.Minus(nan_q.data(), x.data(), d.data()));
}

// Ceres' EigenQuaternionManifold has the same storage order but perturbs on the LEFT with a HALF
// angle: Plus_E(x, δ) = Exp(2δ) ⊗ x. Since Exp(v) ⊗ x = x ⊗ Exp(R(x)ᵀ v), it equals ours at
// δ' = 2 R(x)ᵀ δ, and differs from ours at δ by the angle between the two steps.
TEST(BodyQuaternionManifold, IsNotCeresEigenQuaternionManifold) {
  const BodyQuaternionManifold ours;
  const ceres::EigenQuaternionManifold theirs;
  Rng rng(706);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Quaternion x = rng.rotation();
    const Eigen::Vector3d d = rng.gaussian(0.3);
    Eigen::Vector4d p_ours, p_theirs, p_mapped;
    ASSERT_TRUE(ours.Plus(x.data(), d.data(), p_ours.data()));
    ASSERT_TRUE(theirs.Plus(x.data(), d.data(), p_theirs.data()));
    const Eigen::Vector3d d_mapped = 2.0 * to_rotation_matrix(x).transpose() * d;
    ASSERT_TRUE(ours.Plus(x.data(), d_mapped.data(), p_mapped.data()));
    const Quaternion qo = Quaternion::from_xyzw(p_ours), qt = Quaternion::from_xyzw(p_theirs);
    EXPECT_TRUE(SameRotation(Quaternion::from_xyzw(p_mapped), qt, 1e-12));
    // The two steps x ⊗ Exp(δ) and x ⊗ Exp(2R(x)ᵀδ) differ by the rotation Log(Exp(δ)* ⊗ Exp(2R(x)ᵀδ)).
    const double expected = error_angle(Exp(d), Exp(d_mapped));
    EXPECT_NEAR(error_angle(qo, qt), expected, 1e-10);
  }
  // A concrete case: x = 90° about z, δ = 0.1 rad about x. Ours turns about the body x axis,
  // theirs by 0.2 rad about the inertial x axis, which is the body's −y axis.
  const Quaternion x = axis_rotation(Axis::Z, std::numbers::pi / 2);
  const Eigen::Vector3d d(0.1, 0, 0);
  Eigen::Vector4d p_ours, p_theirs;
  ASSERT_TRUE(ours.Plus(x.data(), d.data(), p_ours.data()));
  ASSERT_TRUE(theirs.Plus(x.data(), d.data(), p_theirs.data()));
  EXPECT_TRUE(SameRotation(Quaternion::from_xyzw(p_ours), x * axis_rotation(Axis::X, 0.1), 1e-15));
  EXPECT_TRUE(SameRotation(Quaternion::from_xyzw(p_theirs), x * axis_rotation(Axis::Y, -0.2), 1e-15));
  EXPECT_GT(error_angle(Quaternion::from_xyzw(p_ours), Quaternion::from_xyzw(p_theirs)), 0.2);
}

// The Jacobians are the core's (their numeric correctness is in the invariants above).
TEST(BodyQuaternionManifold, JacobiansAreTheCoreAmbientJacobians) {
  const BodyQuaternionManifold m;
  Rng rng(707);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const Quaternion x = rng.rotation();
    Eigen::Matrix<double, 4, 3, Eigen::RowMajor> Jp;
    Eigen::Matrix<double, 3, 4, Eigen::RowMajor> Jm;
    ASSERT_TRUE(m.PlusJacobian(x.data(), Jp.data()));
    ASSERT_TRUE(m.MinusJacobian(x.data(), Jm.data()));
    const Eigen::Matrix<double, 4, 3> Jp_col = Jp;
    const Eigen::Matrix<double, 3, 4> Jm_col = Jm;
    EXPECT_EQ(Jp_col, J_boxplus_ambient(x));
    EXPECT_EQ(Jm_col, J_boxminus_ambient(x));
    EXPECT_LT((Jm * Jp - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-15);
  }
}

}  // namespace
}  // namespace hamilton::batch::detail
