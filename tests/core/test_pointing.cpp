// Pointing: the reorientation quaternion between two directions (deck, "Attitude
// Change/Reorientation") and two-axis gimbal pointing (deck, "Appendage Pointing").
//
// Independent references used here: an angle formula different from the library's
// (2·atan2(|â − b̂|, |â + b̂|)), the deck's own acos-based formulas where they are well
// conditioned, the deck's step-by-step azimuth/elevation method re-implemented below, the
// "A cos el + B sin el = C" form of the elevation equation, and hand-computed vectors.
#include <hamilton/core/pointing.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "testing/random.hpp"

namespace hamilton {
namespace {

using testing::kRandomTrials;
using testing::Rng;
using testing::SameRotation;

constexpr double kPi = std::numbers::pi;
constexpr double kEps = std::numeric_limits<double>::epsilon();

// Angle between two directions by the chord formula (not the library's atan2(|a×b|, a·b)).
double chord_angle(const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  const Eigen::Vector3d a = u.normalized();
  const Eigen::Vector3d b = v.normalized();
  return 2.0 * std::atan2((a - b).norm(), (a + b).norm());
}

// Difference of two angles on the circle, in [0, π].
double circle_distance(double x, double y) { return std::abs(std::remainder(x - y, 2.0 * kPi)); }

// A unit vector perpendicular to n (n unit), random.
Eigen::Vector3d random_perpendicular(Rng& rng, const Eigen::Vector3d& n) {
  return n.cross(rng.unit_vector()).normalized();
}

// Random length over 200 decades, so normalization of non-unit inputs is always exercised.
double random_scale(Rng& rng) { return std::pow(10.0, rng.uniform(-100.0, 100.0)); }

// =============================================================================================
// Reorientation
// =============================================================================================

TEST(Reorientation, TakesFromOntoToForRandomPairs) {
  Rng rng(101);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Eigen::Vector3d a = rng.unit_vector();
    const Eigen::Vector3d b = rng.unit_vector();
    const Quaternion q = reorientation(random_scale(rng) * a, random_scale(rng) * b);
    EXPECT_NEAR(q.norm(), 1.0, 4 * kEps);
    EXPECT_GE(q.w(), 0.0);
    EXPECT_LT((rotate(q, a) - b).norm(), 4e-15) << "trial " << i;
    // Minimal rotation: its angle is the angle between the vectors ...
    EXPECT_NEAR(rotation_angle(q), chord_angle(a, b), 1e-14) << "trial " << i;
    // ... and its axis is perpendicular to both.
    const AxisAngle aa = to_axis_angle(q);
    EXPECT_LT(std::abs(aa.axis.dot(a)), 4e-15) << "trial " << i;
    EXPECT_LT(std::abs(aa.axis.dot(b)), 4e-15) << "trial " << i;
  }
}

// The deck's formula as printed: V_R = V_a × V_w normalized, Θ_R = acos(V_a · V_w),
// Q_R = [V_R sin(Θ_R/2), cos(Θ_R/2)]. It is well conditioned away from 0 and π.
TEST(Reorientation, MatchesDeckFormulaWhereItIsWellConditioned) {
  Rng rng(102);
  int checked = 0;
  for (int i = 0; i < kRandomTrials; ++i) {
    const Eigen::Vector3d a = rng.unit_vector();
    const Eigen::Vector3d b = rng.unit_vector();
    const double theta = std::acos(std::clamp(a.dot(b), -1.0, 1.0));
    if (theta < 0.01 || theta > kPi - 0.01) continue;
    const Eigen::Vector3d v_r = a.cross(b).normalized();
    const Quaternion q_deck = Quaternion::from_vector_scalar(std::sin(theta / 2) * v_r, std::cos(theta / 2));
    EXPECT_TRUE(SameRotation(reorientation(a, b), q_deck, 1e-12)) << "trial " << i;
    ++checked;
  }
  EXPECT_GT(checked, kRandomTrials * 9 / 10);
}

TEST(Reorientation, HandExample) {
  // X onto Y: +90° about Z.
  const Quaternion q = reorientation(Eigen::Vector3d(2, 0, 0), Eigen::Vector3d(0, 0.5, 0));
  EXPECT_TRUE(SameRotation(q, Quaternion::from_xyzw(0, 0, std::sqrt(0.5), std::sqrt(0.5)), 1e-15));
}

TEST(Reorientation, ParallelGivesIdentity) {
  Rng rng(103);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Eigen::Vector3d a = rng.unit_vector();
    const Quaternion q = reorientation(a, a);
    EXPECT_EQ(q, Quaternion::identity());
    // A scaled copy normalizes to (nearly) the same float vector: at most a rounding-level rotation.
    EXPECT_LT(rotation_angle(reorientation(a, 3.0 * a)), 4 * kEps);
  }
  EXPECT_EQ(reorientation(Eigen::Vector3d::UnitZ(), 1e-300 * Eigen::Vector3d::UnitZ()), Quaternion::identity());
}

TEST(Reorientation, AntiparallelUsesDocumentedAxis) {
  // perpendicular_axis: v̂ × e_k with k the smallest |v_k| (lowest k on ties).
  EXPECT_EQ(perpendicular_axis(Eigen::Vector3d::UnitX()), Eigen::Vector3d::UnitZ());
  EXPECT_EQ(perpendicular_axis(Eigen::Vector3d::UnitY()), -Eigen::Vector3d::UnitZ());
  EXPECT_EQ(perpendicular_axis(Eigen::Vector3d::UnitZ()), Eigen::Vector3d::UnitY());
  // (1, 2, 3): smallest is x, so (1,2,3)/√14 × X = (0, 3, −2)/√14, normalized (0, 3, −2)/√13.
  EXPECT_LT((perpendicular_axis(Eigen::Vector3d(1, 2, 3)) - Eigen::Vector3d(0, 3, -2) / std::sqrt(13.0)).norm(), 1e-15);

  const Quaternion qx = reorientation(Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX());
  EXPECT_TRUE(SameRotation(qx, Quaternion::from_xyzw(0, 0, 1, 0), 0.0));

  Rng rng(104);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Eigen::Vector3d a = rng.unit_vector();
    const Quaternion q = reorientation(a, -a);
    EXPECT_NEAR(rotation_angle(q), kPi, 1e-15);
    EXPECT_LT((rotate(q, a) + a).norm(), 2e-15);
    EXPECT_LT(std::abs(to_axis_angle(q).axis.dot(a)), 4 * kEps);
    // Non-unit copies of −a: not necessarily exact negatives after normalization, still a half turn.
    const Quaternion q2 = reorientation(7.0 * a, -0.1 * a);
    EXPECT_NEAR(rotation_angle(q2), kPi, 1e-15);
    EXPECT_LT((rotate(q2, a) + a).norm(), 4e-15);
  }
}

TEST(Reorientation, PreferredAxisBreaksTheAntiparallelTie) {
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  // The part of (1, 1, 0) perpendicular to X is Y: a half turn about Y.
  const Quaternion q = reorientation(x, -x, Eigen::Vector3d(1, 1, 0));
  EXPECT_TRUE(SameRotation(q, Quaternion::from_xyzw(0, 1, 0, 0), 1e-15));
  EXPECT_THROW(reorientation(x, -x, Eigen::Vector3d(-2, 0, 0)), PointingError);
  EXPECT_THROW(reorientation(x, Eigen::Vector3d::UnitY(), Eigen::Vector3d(1, 1e-9, 0)), PointingError);
  EXPECT_THROW(reorientation(x, -x, Eigen::Vector3d::Zero()), PointingError);

  Rng rng(105);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Eigen::Vector3d a = rng.unit_vector();
    const Eigen::Vector3d p = rng.unit_vector();
    const Quaternion qa = reorientation(a, -a, p);
    const Eigen::Vector3d expected_axis = (p - p.dot(a) * a).normalized();
    EXPECT_TRUE(SameRotation(qa, from_axis_angle(expected_axis, kPi), 1e-13)) << "trial " << i;
    // Away from the tie the preference is ignored.
    const Eigen::Vector3d b = rng.unit_vector();
    EXPECT_TRUE(SameRotation(reorientation(a, b, p), reorientation(a, b), 0.0));
  }
}

// Near antiparallel: acos(a·b) would lose the gap entirely at 1e-9, and a plain cross product
// would tilt the axis out of the plane ⊥ a by ~ε/gap.
TEST(Reorientation, NearlyAntiparallelKeepsPrecision) {
  Rng rng(106);
  for (double gap : {1e-3, 1e-6, 1e-9}) {
    for (int i = 0; i < kRandomTrials; ++i) {
      const Eigen::Vector3d a = rng.unit_vector();
      const Eigen::Vector3d n = random_perpendicular(rng, a);
      const Eigen::Vector3d b = rotate(from_axis_angle(n, kPi - gap), a);
      const Quaternion q = reorientation(a, b);
      EXPECT_LT((rotate(q, a) - b).norm(), 4e-15) << "gap " << gap << " trial " << i;
      EXPECT_NEAR(rotation_angle(q), kPi - gap, 2e-15) << "gap " << gap << " trial " << i;
      EXPECT_NEAR(rotation_angle(q), chord_angle(a, b), 2e-15) << "gap " << gap << " trial " << i;
      const Eigen::Vector3d axis = to_axis_angle(q).axis;
      EXPECT_LT(std::abs(axis.dot(a)), 2e-15) << "gap " << gap << " trial " << i;
      EXPECT_LT(std::abs(axis.dot(b)), 2e-15) << "gap " << gap << " trial " << i;
      // The generating axis, up to the inherent conditioning ε/gap of the minimal axis.
      EXPECT_LT((axis - n).norm(), 20 * kEps / gap) << "gap " << gap << " trial " << i;
    }
  }
}

TEST(Reorientation, NearlyParallelAndTinyAngles) {
  Rng rng(107);
  for (double angle : {1e-3, 1e-6, 1e-9}) {
    for (int i = 0; i < kRandomTrials; ++i) {
      const Eigen::Vector3d a = rng.unit_vector();
      const Eigen::Vector3d n = random_perpendicular(rng, a);
      const Eigen::Vector3d b = rotate(from_axis_angle(n, angle), a);
      const Quaternion q = reorientation(a, b);
      EXPECT_LT((rotate(q, a) - b).norm(), 4e-15);
      EXPECT_NEAR(rotation_angle(q), chord_angle(a, b), 2e-15);
      const Eigen::Vector3d axis = to_axis_angle(q).axis;
      EXPECT_LT(std::abs(axis.dot(a)), 2e-15) << "angle " << angle;
      EXPECT_LT(std::abs(axis.dot(b)), 2e-15) << "angle " << angle;
    }
  }
  // Angles far below ε survive only in components that are exactly zero in `from`: hand cases.
  // Expected q = [sin(ε/2) n, cos(ε/2)] = [(ε/2) n, 1] to double precision. (Compared by components:
  // rotation_angle() squares |vec| and so underflows below ~1e-154.)
  for (double eps_angle : {1e-154, 1e-200, 1e-300}) {
    // X → (1, ε, 0): ε about +Z.
    const Quaternion q1 = reorientation(Eigen::Vector3d::UnitX(), Eigen::Vector3d(1, eps_angle, 0));
    EXPECT_EQ(q1.x(), 0.0);
    EXPECT_EQ(q1.y(), 0.0);
    EXPECT_NEAR(q1.z() / (eps_angle / 2), 1.0, 1e-15);
    EXPECT_EQ(q1.w(), 1.0);
    // −3Z → (3ε, 0, −3): (−Z) × (εX − Z) = −ε Y, so ε about −Y.
    const Quaternion q2 = reorientation(Eigen::Vector3d(0, 0, -3), Eigen::Vector3d(3 * eps_angle, 0, -3));
    EXPECT_EQ(q2.x(), 0.0);
    EXPECT_NEAR(q2.y() / (-eps_angle / 2), 1.0, 1e-15);
    EXPECT_EQ(q2.z(), 0.0);
    EXPECT_EQ(q2.w(), 1.0);
    // The antiparallel counterpart: X × (−X + εY) = εZ, so X → (−1, ε, 0) is π − ε about +Z:
    // q = [sin(π/2 − ε/2) Z, cos(π/2 − ε/2)] = [Z, ε/2].
    const Quaternion q3 = reorientation(Eigen::Vector3d::UnitX(), Eigen::Vector3d(-1, eps_angle, 0));
    EXPECT_EQ(q3.x(), 0.0);
    EXPECT_EQ(q3.y(), 0.0);
    EXPECT_NEAR(q3.z(), 1.0, 1e-16);
    EXPECT_NEAR(q3.w() / (eps_angle / 2), 1.0, 1e-15);
    EXPECT_LT((rotate(q3, Eigen::Vector3d::UnitX()) - Eigen::Vector3d(-1, eps_angle, 0)).norm(), 1e-16);
  }
}

TEST(Reorientation, RejectsZeroAndNonFinite) {
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_THROW(reorientation(Eigen::Vector3d::Zero(), x), PointingError);
  EXPECT_THROW(reorientation(x, Eigen::Vector3d::Zero()), PointingError);
  EXPECT_THROW(reorientation(Eigen::Vector3d(nan, 0, 0), x), PointingError);
  EXPECT_THROW(reorientation(x, Eigen::Vector3d(0, inf, 0)), PointingError);
  EXPECT_THROW(perpendicular_axis(Eigen::Vector3d::Zero()), PointingError);
  // Lengths whose squares under/overflow are still directions.
  EXPECT_TRUE(SameRotation(reorientation(Eigen::Vector3d(1e-200, 0, 0), Eigen::Vector3d(0, 1e200, 0)),
                           reorientation(x, Eigen::Vector3d::UnitY()), 0.0));
}

// The deck's commanded-attitude use: boresight v_A in the current body frame A (attitude q_I_A),
// target in I; Q_w = Q_a Q_R with Q_R expressed in A.
TEST(CommandedAttitude, PutsTheBodyVectorOnTheTargetWithTheEigenaxisSlew) {
  Rng rng(108);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Quaternion q_I_A = rng.rotation();  // either sign of w
    const Eigen::Vector3d v_A = rng.unit_vector();
    const Eigen::Vector3d t_I = rng.unit_vector();
    const Quaternion q_I_W = commanded_attitude(q_I_A, 5.0 * v_A, 0.2 * t_I);
    EXPECT_LT((rotate(q_I_W, v_A) - t_I).norm(), 1e-14) << "trial " << i;
    // The slew angle is the angle between where the vector points now and the target.
    EXPECT_NEAR(error_angle(q_I_A, q_I_W), chord_angle(rotate(q_I_A, v_A), t_I), 1e-13) << "trial " << i;
    // Q_R in the body frame: its axis is perpendicular to the body vector.
    const Quaternion q_A_W = body_reorientation(q_I_A, v_A, t_I);
    EXPECT_TRUE(SameRotation(q_I_A * q_A_W, q_I_W, 1e-14));
    EXPECT_LT(std::abs(to_axis_angle(q_A_W).axis.dot(v_A)), 1e-14);

    // The deck's formulas with V_a = v_A and V_w = the target in the current body frame.
    const Eigen::Vector3d v_w = (q_I_A.conjugate() * Quaternion::pure(t_I) * q_I_A).vec();
    const double theta = std::acos(std::clamp(v_A.dot(v_w), -1.0, 1.0));
    if (theta > 0.01 && theta < kPi - 0.01) {
      const Eigen::Vector3d v_r = v_A.cross(v_w).normalized();
      const Quaternion q_r = Quaternion::from_vector_scalar(std::sin(theta / 2) * v_r, std::cos(theta / 2));
      EXPECT_TRUE(SameRotation(q_I_W, q_I_A * q_r, 1e-12)) << "trial " << i;
    }
  }
}

TEST(CommandedAttitude, HandExamplesAndSignEdgeCases) {
  // Identity attitude, body X onto inertial Y: +90° about Z.
  const Quaternion q = commanded_attitude(Quaternion::identity(), Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY());
  EXPECT_TRUE(SameRotation(q, Quaternion::from_xyzw(0, 0, std::sqrt(0.5), std::sqrt(0.5)), 1e-15));
  // 180° about Z with w = −0.0 and the same attitude with w < 0 component sign flipped:
  // body X points at −X; commanding it onto −X needs no slew.
  for (const Quaternion& q_I_A : {Quaternion::from_xyzw(0, 0, 1, -0.0), Quaternion::from_xyzw(0, 0, -1, 0.0)}) {
    const Quaternion q_I_W = commanded_attitude(q_I_A, Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitX());
    EXPECT_TRUE(SameRotation(q_I_W, q_I_A, 1e-15));
  }
  // Negative w, general: 120° about (1,1,1) written with w < 0.
  const Quaternion q_neg = -from_axis_angle(Eigen::Vector3d(1, 1, 1), 2 * kPi / 3);
  ASSERT_LT(q_neg.w(), 0.0);
  // That rotation takes X → Y; commanding body X onto Y from it: body X is at Y already.
  EXPECT_TRUE(SameRotation(commanded_attitude(q_neg, Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()), q_neg, 1e-15));
  EXPECT_THROW(commanded_attitude(Quaternion::from_xyzw(0, 0, 0, 0), Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY()),
               QuaternionError);
  EXPECT_THROW(commanded_attitude(Quaternion::identity(), Eigen::Vector3d::UnitX(), Eigen::Vector3d::Zero()),
               PointingError);
}

// =============================================================================================
// Gimbal: the deck's example
// =============================================================================================

// The deck's printed quaternions: Q_P90 = [0, sin45, 0, cos45], Q_Y180 = [0, 0, 1, 0].
Quaternion deck_q_P90() { return Quaternion::from_xyzw(0.0, std::sin(kPi / 4), 0.0, std::cos(kPi / 4)); }
Quaternion deck_q_Y180() { return Quaternion::from_xyzw(0.0, 0.0, 1.0, 0.0); }
Quaternion deck_q_az(double az) { return Quaternion::from_xyzw(std::sin(az / 2), 0.0, 0.0, std::cos(az / 2)); }
Quaternion deck_q_el(double el) { return Quaternion::from_xyzw(0.0, std::sin(el / 2), 0.0, std::cos(el / 2)); }

TEST(DeckGimbal, MountingQuaternionByHand) {
  // [0, s, 0, s] ⊗ [0, 0, 1, 0] with s = √½:
  //   w = s·0 − (0, s, 0)·(0, 0, 1) = 0
  //   v = s(0, 0, 1) + 0·(0, s, 0) + (0, s, 0) × (0, 0, 1) = (0, 0, s) + (s, 0, 0) = (s, 0, s).
  const double s = std::sqrt(0.5);
  const Quaternion expected = Quaternion::from_xyzw(s, 0.0, s, 0.0);
  EXPECT_TRUE(SameRotation(TwoAxisGimbal::deck_q_B_ABF(), expected, 1e-15));
  EXPECT_TRUE(SameRotation(deck_q_P90() * deck_q_Y180(), expected, 1e-15));
  // A half turn about (1, 0, 1)/√2 maps X_ABF → Z_B, Y_ABF → −Y_B, Z_ABF → X_B (v' = 2(n·v)n − v).
  const Quaternion q_B_ABF = TwoAxisGimbal::deck_q_B_ABF();
  EXPECT_LT((rotate(q_B_ABF, Eigen::Vector3d::UnitX()) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-15);
  EXPECT_LT((rotate(q_B_ABF, Eigen::Vector3d::UnitY()) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-15);
  EXPECT_LT((rotate(q_B_ABF, Eigen::Vector3d::UnitZ()) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
}

TEST(DeckGimbal, ForwardChainHandValues) {
  const TwoAxisGimbal g = TwoAxisGimbal::azimuth_elevation(TwoAxisGimbal::deck_q_B_ABF());
  const Quaternion id = Quaternion::identity();
  // az = el = 0: boresight Z_ABF = X_B = X_ECI with identity vehicle attitude.
  EXPECT_LT((boresight_I(id, g, 0, 0) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
  EXPECT_LT((boresight_I(id, g, 0, 0) - rotate(TwoAxisGimbal::deck_q_B_ABF(), Eigen::Vector3d::UnitZ())).norm(), 1e-15);
  // az = +90°: Z turns about X_ABF to −Y_ABF = +Y_B.
  EXPECT_LT((boresight_I(id, g, kPi / 2, 0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
  // el = +90°: Z turns about Y to +X_ABF = +Z_B.
  EXPECT_LT((boresight_I(id, g, 0, kPi / 2) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-15);
  // Vehicle yawed +90° about Z_B: X_B → Y_ECI.
  const Quaternion q_I_B = from_axis_angle(Eigen::Vector3d(0, 0, 1), kPi / 2);
  EXPECT_LT((boresight_I(q_I_B, g, 0, 0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
}

TEST(DeckGimbal, ForwardChainIsDeckProduct) {
  const TwoAxisGimbal g = TwoAxisGimbal::azimuth_elevation(TwoAxisGimbal::deck_q_B_ABF());
  Rng rng(201);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Quaternion q_v = rng.rotation();
    const double az = rng.uniform(-2 * kPi, 2 * kPi);
    const double el = rng.uniform(-2 * kPi, 2 * kPi);
    // Q_ANT = Q_v Q_VABF Q_az Q_El, all from the deck's printed forms.
    const Quaternion q_ant = q_v * deck_q_P90() * deck_q_Y180() * deck_q_az(az) * deck_q_el(el);
    EXPECT_TRUE(SameRotation(antenna_attitude(q_v, g, az, el), q_ant, 1e-14));
    EXPECT_TRUE(SameRotation(g.q_ABF_AZ(az), deck_q_az(az), 1e-15));
    EXPECT_TRUE(SameRotation(g.q_AZ_ANT(el), deck_q_el(el), 1e-15));
    EXPECT_TRUE(SameRotation(g.q_B_ANT(az, el), deck_q_P90() * deck_q_Y180() * deck_q_az(az) * deck_q_el(el), 1e-14));
  }
}

// The deck's method as written (Steps 1–3), implemented here without the library's solver.
struct DeckAzEl {
  double az;
  double el;
};
DeckAzEl deck_method(const Quaternion& q_v, const Eigen::Vector3d& v_eci) {
  // Step 1: Q_E2ABF = Q_v Q_VABF, V_TABF = Q_E2ABF* V_ECI Q_E2ABF.
  const Quaternion q_e2abf = q_v * deck_q_P90() * deck_q_Y180();
  const Eigen::Vector3d v_tabf = (q_e2abf.conjugate() * Quaternion::pure(v_eci) * q_e2abf).vec().normalized();
  const Eigen::Vector3d v_az = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d z_abf = Eigen::Vector3d::UnitZ();
  // Step 2: V1 = V_TABF × V_AZ, V2 = V_AZ × V1 (both normalized); |Θ_AZ| = acos(V2 · Z_ABF), positive
  // when turning Z_ABF onto V2 is a right-handed turn about V_AZ.
  const Eigen::Vector3d v1 = v_tabf.cross(v_az).normalized();
  const Eigen::Vector3d v2 = v_az.cross(v1).normalized();
  double az = std::acos(std::clamp(v2.dot(z_abf), -1.0, 1.0));
  if (z_abf.cross(v2).dot(v_az) < 0) az = -az;
  // Step 3: Θ_EL = acos(V2 · V_TABF). Q_El turns Z toward +X (R_y(el) Z = (sin el, 0, cos el)), so the
  // elevation is positive when the target lies on the +V_AZ side of the Y–Z plane.
  double el = std::acos(std::clamp(v2.dot(v_tabf), -1.0, 1.0));
  if (v_tabf.dot(v_az) < 0) el = -el;
  return {az, el};
}

double pointing_error(const Quaternion& q_I_B, const TwoAxisGimbal& g, const GimbalAngles& s, const Eigen::Vector3d& t_I) {
  const Eigen::Vector3d b = boresight_I(q_I_B, g, s.az, s.el);
  const Eigen::Vector3d t = t_I.normalized();
  return std::atan2(b.cross(t).norm(), b.dot(t));
}

TEST(DeckGimbal, SolverMatchesDeckMethodAndBothSolutionsPoint) {
  const TwoAxisGimbal g = TwoAxisGimbal::azimuth_elevation(TwoAxisGimbal::deck_q_B_ABF());
  Rng rng(202);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Quaternion q_I_B = rng.rotation();
    const Eigen::Vector3d t_I = rng.unit_vector();
    const GimbalSolution sol = solve_gimbal_angles(g, q_I_B, 3.0 * t_I);
    ASSERT_EQ(sol.status, GimbalStatus::ok) << "trial " << i;
    const DeckAzEl deck = deck_method(q_I_B, t_I);
    EXPECT_LT(circle_distance(sol.angles[0].az, deck.az), 1e-9) << "trial " << i;
    EXPECT_LT(circle_distance(sol.angles[0].el, deck.el), 1e-9) << "trial " << i;
    // The mirror solution of an orthogonal az–el gimbal: (az + π, π − el).
    EXPECT_LT(circle_distance(sol.angles[1].az, deck.az + kPi), 1e-9) << "trial " << i;
    EXPECT_LT(circle_distance(sol.angles[1].el, kPi - deck.el), 1e-9) << "trial " << i;
    for (const GimbalAngles& s : sol.angles) {
      EXPECT_LT(pointing_error(q_I_B, g, s, t_I), 1e-12) << "trial " << i;
      EXPECT_GT(s.az, -kPi);
      EXPECT_LE(s.az, kPi);
      EXPECT_GT(s.el, -kPi);
      EXPECT_LE(s.el, kPi);
      EXPECT_TRUE(s.within_limits);
    }
    // Distinct: they differ by π in azimuth.
    EXPECT_GT(circle_distance(sol.angles[0].az, sol.angles[1].az), 3.0);
    // The I-frame and V-frame entry points agree.
    const GimbalSolution sol_v = solve_gimbal_angles_B(g, transform(q_I_B, t_I));
    EXPECT_LT(circle_distance(sol_v.angles[0].az, sol.angles[0].az), 1e-12);
    EXPECT_LT(circle_distance(sol_v.angles[0].el, sol.angles[0].el), 1e-12);
  }
}

TEST(DeckGimbal, SingularWhenTargetIsAlongTheAzimuthAxis) {
  const TwoAxisGimbal g = TwoAxisGimbal::azimuth_elevation(TwoAxisGimbal::deck_q_B_ABF());
  Rng rng(203);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Quaternion q_I_B = rng.rotation();
    const Quaternion q_I_ABF = q_I_B * g.q_B_ABF();
    const double hint = rng.uniform(-4.0, 4.0);
    GimbalSolveOptions opt;
    opt.az_if_singular = hint;
    for (double sign : {1.0, -1.0}) {
      const Eigen::Vector3d t_I = rotate(q_I_ABF, Eigen::Vector3d(sign, 0, 0));
      const GimbalSolution sol = solve_gimbal_angles(g, q_I_B, t_I, opt);
      ASSERT_EQ(sol.status, GimbalStatus::singular);
      for (const GimbalAngles& s : sol.angles) {
        EXPECT_EQ(s.az, wrap_to_pi(hint));
        EXPECT_NEAR(s.el, sign * kPi / 2, 1e-12);  // a double root: both solutions coincide
        EXPECT_LT(pointing_error(q_I_B, g, s, t_I), 1e-12);
      }
      // Just inside the singular band and just outside it.
      const Eigen::Vector3d off = Eigen::Vector3d(0, 0.6, 0.8);
      const Eigen::Vector3d t_in = rotate(q_I_ABF, Eigen::Vector3d(sign, 0, 0) + 1e-13 * off);
      const GimbalSolution s_in = solve_gimbal_angles(g, q_I_B, t_in, opt);
      EXPECT_EQ(s_in.status, GimbalStatus::singular);
      for (const GimbalAngles& s : s_in.angles) EXPECT_LT(pointing_error(q_I_B, g, s, t_in), 1e-12);
      for (double d : {1e-6, 1e-9, 1e-11}) {
        const Eigen::Vector3d t_near = rotate(q_I_ABF, Eigen::Vector3d(sign, 0, 0) + d * off);
        const GimbalSolution s_near = solve_gimbal_angles(g, q_I_B, t_near, opt);
        EXPECT_EQ(s_near.status, GimbalStatus::ok) << d;
        for (const GimbalAngles& s : s_near.angles) EXPECT_LT(pointing_error(q_I_B, g, s, t_near), 1e-12) << d;
      }
    }
  }
}

TEST(DeckGimbal, LimitsFlagSolutions) {
  GimbalLimits lim;
  lim.el_min = -kPi / 2;
  lim.el_max = kPi / 2;
  lim.az_min = 0.0;
  const TwoAxisGimbal g = TwoAxisGimbal::azimuth_elevation(TwoAxisGimbal::deck_q_B_ABF(), lim);
  Rng rng(204);
  int first_ok = 0;
  for (int i = 0; i < kRandomTrials; ++i) {
    const Quaternion q_I_B = rng.rotation();
    const GimbalSolution sol = solve_gimbal_angles(g, q_I_B, rng.unit_vector());
    ASSERT_TRUE(sol.reachable());
    for (const GimbalAngles& s : sol.angles) {
      const bool inside = s.az >= 0.0 && s.el >= -kPi / 2 && s.el <= kPi / 2;
      EXPECT_EQ(s.within_limits, inside);
    }
    // The mirror solution always has |el| ≥ π/2, so only the first can be inside the el limits,
    // and of az, az + π exactly one is ≥ 0 (generically).
    EXPECT_FALSE(sol.angles[1].within_limits && std::abs(sol.angles[1].el) < kPi / 2);
    first_ok += sol.angles[0].within_limits ? 1 : 0;
  }
  EXPECT_GT(first_ok, kRandomTrials / 4);
  EXPECT_LT(first_ok, 3 * kRandomTrials / 4);
  GimbalLimits bad;
  bad.el_min = 1.0;
  bad.el_max = 0.0;
  EXPECT_THROW(TwoAxisGimbal::azimuth_elevation(Quaternion::identity(), bad), PointingError);
  bad = GimbalLimits{};
  bad.az_max = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(TwoAxisGimbal::azimuth_elevation(Quaternion::identity(), bad), PointingError);
}

// =============================================================================================
// Gimbal: general (non-orthogonal, offset) geometry
// =============================================================================================

// Independent form of the elevation equation: a · R(e, el) b = K + A cos el + B sin el with
// K = (a·e)(e·b), A = a·b − K, B = a·(e × b) (Rodrigues' formula dotted with a).
struct ElevationEquation {
  double K, A, B;
  double at(double el) const { return K + A * std::cos(el) + B * std::sin(el); }
  double amplitude() const { return std::hypot(A, B); }
};
ElevationEquation elevation_equation(const Eigen::Vector3d& a, const Eigen::Vector3d& e, const Eigen::Vector3d& b) {
  const double K = a.dot(e) * e.dot(b);
  return {K, a.dot(b) - K, a.dot(e.cross(b))};
}

TwoAxisGimbal random_gimbal(Rng& rng) {
  for (;;) {
    const Eigen::Vector3d a = rng.unit_vector();
    const Eigen::Vector3d e = rng.unit_vector();
    const Eigen::Vector3d b = rng.unit_vector();
    if (a.cross(e).norm() < 0.05 || b.cross(e).norm() < 0.05) continue;
    return TwoAxisGimbal(rng.rotation(), 2.0 * a, 0.5 * e, 3.0 * b);
  }
}

TEST(GeneralGimbal, ReachableTargetsAreHitByBothSolutionsAndOthersAreReported) {
  Rng rng(301);
  int reachable = 0;
  int unreachable = 0;
  for (int i = 0; i < kRandomTrials; ++i) {
    const TwoAxisGimbal g = random_gimbal(rng);
    const ElevationEquation eq = elevation_equation(g.az_axis_ABF(), g.el_axis_AZ(), g.boresight_ANT());
    for (int j = 0; j < 4; ++j) {
      const Quaternion q_I_B = rng.rotation();
      const Eigen::Vector3d t_I = rng.unit_vector();
      const Eigen::Vector3d t_ABF = transform(q_I_B * g.q_B_ABF(), t_I);
      const double c = g.az_axis_ABF().dot(t_ABF) - eq.K;
      const double margin = eq.amplitude() - std::abs(c);  // > 0 inside the band
      const GimbalSolution sol = solve_gimbal_angles(g, q_I_B, t_I);
      if (margin < -1e-9) {
        EXPECT_EQ(sol.status, GimbalStatus::unreachable) << "trial " << i;
        for (const GimbalAngles& s : sol.angles) {
          EXPECT_EQ(s.az, 0.0);
          EXPECT_EQ(s.el, 0.0);
          EXPECT_FALSE(s.within_limits);
        }
        ++unreachable;
        continue;
      }
      if (margin < 1e-9) continue;  // too close to the edge to classify independently
      ASSERT_EQ(sol.status, GimbalStatus::ok) << "trial " << i;
      ++reachable;
      for (const GimbalAngles& s : sol.angles) {
        EXPECT_LT(pointing_error(q_I_B, g, s, t_I), 1e-12) << "trial " << i;
        EXPECT_NEAR(eq.at(s.el), eq.K + c, 1e-12) << "trial " << i;
      }
      EXPECT_LE(std::abs(sol.angles[0].el), std::abs(sol.angles[1].el));
      if (margin > 1e-6) {
        EXPECT_GT(circle_distance(sol.angles[0].el, sol.angles[1].el), 1e-4) << "trial " << i;
      }
    }
  }
  EXPECT_GT(reachable, kRandomTrials);
  EXPECT_GT(unreachable, kRandomTrials / 4);
}

TEST(GeneralGimbal, TargetsOnTheEdgeOfTheBandGiveADoubleRoot) {
  Rng rng(302);
  for (int i = 0; i < kRandomTrials; ++i) {
    const TwoAxisGimbal g = random_gimbal(rng);
    const ElevationEquation eq = elevation_equation(g.az_axis_ABF(), g.el_axis_AZ(), g.boresight_ANT());
    // The extremes of K + A cos el + B sin el are at el = atan2(B, A) (max) and that + π (min).
    const double el_edge = std::atan2(eq.B, eq.A) + (i % 2 == 0 ? 0.0 : kPi);
    const double az = rng.uniform(-kPi, kPi);
    const Quaternion q_I_B = rng.rotation();
    const Eigen::Vector3d t_I = boresight_I(q_I_B, g, az, el_edge);
    const GimbalSolution sol = solve_gimbal_angles(g, q_I_B, t_I);
    ASSERT_EQ(sol.status, GimbalStatus::ok) << "trial " << i;
    for (const GimbalAngles& s : sol.angles) {
      EXPECT_LT(pointing_error(q_I_B, g, s, t_I), 1e-12) << "trial " << i;
      // A double root is only determined to about √ε.
      EXPECT_LT(circle_distance(s.el, el_edge), 1e-6) << "trial " << i;
      EXPECT_LT(circle_distance(s.az, az), 1e-6) << "trial " << i;
    }
  }
}

TEST(GeneralGimbal, RoundTripFromRandomAngles) {
  Rng rng(303);
  for (int i = 0; i < kRandomTrials; ++i) {
    const TwoAxisGimbal g = random_gimbal(rng);
    const Quaternion q_I_B = rng.rotation();
    const double az = rng.uniform(-kPi, kPi);
    const double el = rng.uniform(-kPi, kPi);
    const Eigen::Vector3d t_I = boresight_I(q_I_B, g, az, el);
    const GimbalSolution sol = solve_gimbal_angles(g, q_I_B, t_I);
    ASSERT_TRUE(sol.reachable()) << "trial " << i;
    // The commanded pair is one of the two solutions (unless the target is within 1e-6 of an edge
    // or of the azimuth axis, where angles are ill-determined).
    const double tau = sol.target_from_az_axis;
    const double lo = std::abs(g.angle_az_el() - g.angle_boresight_el());
    const double hi = std::min(g.angle_az_el() + g.angle_boresight_el(), 2 * kPi - g.angle_az_el() - g.angle_boresight_el());
    if (tau - lo < 1e-4 || hi - tau < 1e-4 || tau < 1e-4 || kPi - tau < 1e-4) continue;
    const bool found = std::any_of(sol.angles.begin(), sol.angles.end(), [&](const GimbalAngles& s) {
      return circle_distance(s.az, az) < 1e-9 && circle_distance(s.el, el) < 1e-9;
    });
    EXPECT_TRUE(found) << "trial " << i;
  }
}

TEST(GeneralGimbal, RejectsDegenerateGeometryAndBadInput) {
  const Quaternion id = Quaternion::identity();
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX();
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  EXPECT_THROW(TwoAxisGimbal(id, x, -2 * x, z), PointingError);                             // a ∥ e
  EXPECT_THROW(TwoAxisGimbal(id, x, y, Eigen::Vector3d(0, 1, 1e-9)), PointingError);        // b ∥ e
  EXPECT_THROW(TwoAxisGimbal(id, Eigen::Vector3d::Zero(), y, z), PointingError);
  EXPECT_THROW(TwoAxisGimbal(id, x, y, Eigen::Vector3d(0, 0, std::nan(""))), PointingError);
  EXPECT_THROW(TwoAxisGimbal(Quaternion::from_xyzw(0, 0, 0, 0), x, y, z), PointingError);
  const TwoAxisGimbal g(Quaternion::from_xyzw(0, 0, 0, 2), x, y, z);  // mounting is normalized
  EXPECT_TRUE(SameRotation(g.q_B_ABF(), id, 0.0));
  EXPECT_THROW(solve_gimbal_angles_B(g, Eigen::Vector3d::Zero()), PointingError);
  EXPECT_THROW(solve_gimbal_angles(g, id, Eigen::Vector3d(std::nan(""), 0, 1)), PointingError);
  GimbalSolveOptions opt;
  opt.reach_tolerance = -1.0;
  EXPECT_THROW(solve_gimbal_angles_B(g, z, opt), PointingError);
  EXPECT_THROW(antenna_attitude(id, g, std::numeric_limits<double>::infinity(), 0.0), QuaternionError);
  EXPECT_THROW(wrap_to_pi(std::nan("")), PointingError);
  EXPECT_EQ(wrap_to_pi(-kPi), kPi);
  EXPECT_EQ(wrap_to_pi(kPi), kPi);
  EXPECT_NEAR(wrap_to_pi(3 * kPi / 2), -kPi / 2, 1e-15);
}

// A hand-checkable offset geometry: az about Z, el about X, boresight 30° off the plane ⊥ e.
TEST(GeneralGimbal, OffsetBoresightBandByHand) {
  // b = (cos 60°, 0, sin 60°): 60° from the el axis X, so β = 60°; α = ∠(Z, X) = 90°.
  // Reachable band: |α − β| = 30° ≤ τ ≤ α + β = 150° from the az axis Z.
  const Eigen::Vector3d b(0.5, 0.0, std::sqrt(3.0) / 2);
  const TwoAxisGimbal g(Quaternion::identity(), Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitX(), b);
  EXPECT_NEAR(g.angle_az_el(), kPi / 2, 1e-15);
  EXPECT_NEAR(g.angle_boresight_el(), kPi / 3, 1e-15);
  const auto target_at = [](double tau) { return Eigen::Vector3d(std::sin(tau), 0.0, std::cos(tau)); };
  const double deg = kPi / 180;
  EXPECT_EQ(solve_gimbal_angles_B(g, target_at(29.9 * deg)).status, GimbalStatus::unreachable);
  EXPECT_EQ(solve_gimbal_angles_B(g, target_at(150.1 * deg)).status, GimbalStatus::unreachable);
  EXPECT_EQ(solve_gimbal_angles_B(g, Eigen::Vector3d(0, 0, 1)).status, GimbalStatus::unreachable);
  for (double tau_deg : {30.0, 30.1, 60.0, 90.0, 120.0, 149.9, 150.0}) {
    const Eigen::Vector3d t = target_at(tau_deg * deg);
    const GimbalSolution sol = solve_gimbal_angles_B(g, t);
    ASSERT_EQ(sol.status, GimbalStatus::ok) << tau_deg;
    EXPECT_NEAR(sol.target_from_az_axis, tau_deg * deg, 1e-15);
    for (const GimbalAngles& s : sol.angles) {
      const Eigen::Vector3d bore = rotate(g.q_ABF_ANT(s.az, s.el), b);
      EXPECT_LT(std::atan2(bore.cross(t).norm(), bore.dot(t)), 1e-12) << tau_deg;
    }
  }
  // τ = 90°: R_x(el) b = (0.5, −(√3/2) sin el, (√3/2) cos el), so Z · R_x(el) b = 0 gives el = ±90°.
  const GimbalSolution s90 = solve_gimbal_angles_B(g, target_at(kPi / 2));
  EXPECT_NEAR(std::abs(s90.angles[0].el), kPi / 2, 1e-15);
  EXPECT_NEAR(std::abs(s90.angles[1].el), kPi / 2, 1e-15);
  EXPECT_NEAR(s90.angles[0].el, -s90.angles[1].el, 1e-15);
}

}  // namespace
}  // namespace hamilton
