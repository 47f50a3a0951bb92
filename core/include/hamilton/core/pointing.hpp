// hamilton — pointing: the reorientation quaternion between two directions, the commanded attitude
// that puts a body vector on a target, and two-axis (azimuth–elevation style) gimbal pointing.
//
// Conventions: see quaternion.hpp. In particular q_A_B maps B-components to A-components,
// rotate(q_A_B, v_B) = v_A, chains compose left to right (q_A_C = q_A_B ⊗ q_B_C), and every
// angle is in radians with its sign given by the right-hand rule about the stated axis.
//
// Frames used below:
//   I    the reference frame (ECI, J2000, …).
//   B    the body (vehicle) frame; its attitude is q_I_B (the deck's Q_v; the deck names it V).
//   ABF  the gimbal base frame, fixed to the body; its mounting is q_B_ABF (the deck's Q_VABF).
//   AZ   the frame after the first (azimuth) rotation: q_ABF_AZ = rotation by az about the
//        first axis.
//   ANT  the frame after the second (elevation) rotation, i.e. the antenna/payload frame:
//        q_AZ_ANT = rotation by el about the second axis. The boresight is fixed in ANT.
//
// Source: N. Hughes, "Introduction to quaternions" (the project deck), sections "Attitude
// Change/Reorientation" and "Appendage Pointing".
#pragma once

#include <hamilton/core/quaternion.hpp>

#include <Eigen/Core>

#include <array>
#include <numbers>
#include <stdexcept>

namespace hamilton {

/// Thrown for pointing inputs that have no meaning: a zero or non-finite direction, a degenerate
/// gimbal geometry, inconsistent limits. An unreachable target is NOT an error of this kind; the
/// gimbal solver reports it through GimbalStatus::unreachable.
class PointingError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// ---------------------------------------------------------------------------------------------
// Reorientation between two directions
// ---------------------------------------------------------------------------------------------

/// The minimal (eigenaxis) rotation q that turns the direction of `from` into the direction of
/// `to`: rotate(q, from/|from|) = to/|to|.
///
/// This is the deck's Q_R with axis V_R = (V_a × V_w)/|V_a × V_w| and angle Θ_R = angle between
/// V_a and V_w, computed so that it stays accurate at every angle:
///   * the inputs are normalized (any finite non-zero length is accepted, including lengths whose
///     square would under- or overflow);
///   * the cross product is evaluated with a compensated (FMA) difference of products, so the axis
///     keeps full relative precision for directions that are nearly parallel or nearly
///     antiparallel, and the angle is atan2(|a × b|, a · b) rather than acos(a · b).
/// Result: unit, w = cos(Θ/2) ≥ 0, angle Θ ∈ [0, π], axis ⊥ both inputs.
///
/// Special cases:
///   * parallel (cross product exactly zero, a · b > 0): the identity;
///   * antiparallel (cross product exactly zero, a · b < 0): the rotation is not unique. This
///     overload returns π about perpendicular_axis(from) (see there).
/// Near-antiparallel inputs are well handled but inherently ill-conditioned: when `to` is δ rad
/// from −`from`, a perturbation ε of the inputs turns the minimal axis by about ε/δ. The result is
/// still a correct rotation taking `from` to `to`.
///
/// Throws PointingError when either input is zero or has a non-finite component.
Quaternion reorientation(const Eigen::Vector3d& from, const Eigen::Vector3d& to);

/// As reorientation(from, to), but in the exactly antiparallel case the half-turn axis is the
/// component of `preferred_axis` perpendicular to `from` (normalized), instead of
/// perpendicular_axis(from). In every other case the result is the same as the two-argument form.
/// Throws PointingError when `preferred_axis` is zero, non-finite, or within 1e-6 rad of being
/// parallel to `from` (checked always, so that the validity of a call does not depend on the data).
Quaternion reorientation(const Eigen::Vector3d& from, const Eigen::Vector3d& to, const Eigen::Vector3d& preferred_axis);

/// A unit vector perpendicular to v, chosen deterministically: v̂ × e_k normalized, where e_k is the
/// coordinate axis with the smallest |v_k| (the lowest k on ties). So perpendicular_axis(e_x) = e_z,
/// perpendicular_axis(e_y) = −e_z, perpendicular_axis(e_z) = e_y.
/// Throws PointingError for a zero or non-finite v.
Eigen::Vector3d perpendicular_axis(const Eigen::Vector3d& v);

/// The deck's reorientation step expressed in the body frame. A is the current body attitude
/// (q_I_A, the deck's Q_a), v_A a body-fixed vector (e.g. an instrument boresight) in A-components,
/// target_I the desired direction in I-components. Returns q_A_W, the minimal rotation (in A) from
/// the current attitude to the attitude W in which the body vector points at the target:
///   q_A_W = reorientation(v_A, transform(q_I_A, target_I)).
/// Its angle is the eigenaxis slew angle. q_I_A is normalized first (throws QuaternionError if it
/// cannot be); the vectors follow reorientation()'s rules.
Quaternion body_reorientation(const Quaternion& q_I_A, const Eigen::Vector3d& v_A, const Eigen::Vector3d& target_I);

/// The deck's final attitude Q_w = Q_a Q_R: q_I_W = q_I_A ⊗ body_reorientation(q_I_A, v_A,
/// target_I), normalized. Postcondition: rotate(q_I_W, v̂_A) = target̂_I.
Quaternion commanded_attitude(const Quaternion& q_I_A, const Eigen::Vector3d& v_A, const Eigen::Vector3d& target_I);

// ---------------------------------------------------------------------------------------------
// Two-axis gimbal
// ---------------------------------------------------------------------------------------------

/// Mechanical angle limits [rad], compared against the solver's wrapped angles, which lie in
/// (−π, π]. Invariant: all finite, az_min ≤ az_max, el_min ≤ el_max. The default admits everything.
struct GimbalLimits {
  double az_min = -std::numbers::pi;
  double az_max = std::numbers::pi;
  double el_min = -std::numbers::pi;
  double el_max = std::numbers::pi;

  /// True when both angles lie inside their closed intervals.
  bool contains(double az, double el) const {
    return az >= az_min && az <= az_max && el >= el_min && el <= el_max;
  }
};

/// A two-axis gimbal: the deck's azimuth–elevation appendage, generalized to any pair of axes and
/// any boresight.
///
/// Geometry (all unit after construction):
///   * q_B_ABF:        mounting of the gimbal base frame in the vehicle (deck: Q_VABF = Q_P90 Q_Y180);
///   * az_axis_ABF  a: first rotation axis, in ABF (deck: X_ABF); the same components in AZ;
///   * el_axis_AZ   e: second rotation axis, in AZ (deck: Y);  the same components in ANT;
///   * boresight_ANT b: the pointing direction, fixed in ANT (deck: Z).
/// Forward chain: q_ABF_AZ(az) = [sin(az/2) a, cos(az/2)], q_AZ_ANT(el) = [sin(el/2) e, cos(el/2)],
/// q_I_ANT = q_I_B ⊗ q_B_ABF ⊗ q_ABF_AZ(az) ⊗ q_AZ_ANT(el) (deck: Q_ANT = Q_v Q_VABF Q_az Q_El).
///
/// The axes need not be orthogonal and the boresight may be offset from the plane ⊥ e. The
/// constructor rejects (PointingError) zero or non-finite vectors, a mounting quaternion that cannot
/// be normalized, inconsistent limits, and degenerate geometry: a within 1e-6 rad of ±e (only one
/// degree of freedom) or b within 1e-6 rad of ±e (the elevation would not move the boresight).
class TwoAxisGimbal {
 public:
  TwoAxisGimbal(const Quaternion& q_B_ABF, const Eigen::Vector3d& az_axis_ABF, const Eigen::Vector3d& el_axis_AZ,
                const Eigen::Vector3d& boresight_ANT, const GimbalLimits& limits = {});

  /// The deck's azimuth–elevation gimbal on a given mounting: az about X_ABF, el about Y_AZ,
  /// boresight Z_ANT (at az = el = 0 the boresight is Z_ABF).
  static TwoAxisGimbal azimuth_elevation(const Quaternion& q_B_ABF, const GimbalLimits& limits = {});

  /// The deck's example mounting: Q_VABF = Q_P90 ⊗ Q_Y180, with Q_P90 = [0, sin45°, 0, cos45°]
  /// (pitch +90° about Y_B) and Q_Y180 = [0, 0, 1, 0] (yaw 180° about the pitched Z).
  static Quaternion deck_q_B_ABF();

  const Quaternion& q_B_ABF() const { return q_B_ABF_; }
  const Eigen::Vector3d& az_axis_ABF() const { return a_; }
  const Eigen::Vector3d& el_axis_AZ() const { return e_; }
  const Eigen::Vector3d& boresight_ANT() const { return b_; }
  const GimbalLimits& limits() const { return limits_; }

  /// Rotation by az [rad] about the azimuth axis (deck: Q_az). Throws QuaternionError if az is not finite.
  Quaternion q_ABF_AZ(double az) const;
  /// Rotation by el [rad] about the elevation axis (deck: Q_El). Throws QuaternionError if el is not finite.
  Quaternion q_AZ_ANT(double el) const;
  /// q_ABF_AZ(az) ⊗ q_AZ_ANT(el), normalized.
  Quaternion q_ABF_ANT(double az, double el) const;
  /// q_B_ABF ⊗ q_ABF_AZ(az) ⊗ q_AZ_ANT(el), normalized.
  Quaternion q_B_ANT(double az, double el) const;

  // Geometry constants used by the solver (see pointing.cpp): angle a–e, angle b–e in [0, π], and
  // the signed angle γ0 about e from the part of a ⊥ e to the part of b ⊥ e, in [−π, π].
  double angle_az_el() const { return alpha_; }
  double angle_boresight_el() const { return beta_; }
  double offset_angle() const { return gamma0_; }

 private:
  Quaternion q_B_ABF_;
  Eigen::Vector3d a_;
  Eigen::Vector3d e_;
  Eigen::Vector3d b_;
  GimbalLimits limits_;
  double alpha_ = 0.0;
  double beta_ = 0.0;
  double gamma0_ = 0.0;
};

/// The antenna (payload) attitude q_I_ANT = q_I_B ⊗ q_B_ABF ⊗ q_ABF_AZ(az) ⊗ q_AZ_ANT(el),
/// normalized (deck: Q_ANT = Q_v Q_VABF Q_az Q_El). q_I_B must be normalizable.
Quaternion antenna_attitude(const Quaternion& q_I_B, const TwoAxisGimbal& gimbal, double az, double el);

/// The boresight in I-components: rotate(antenna_attitude(q_I_B, gimbal, az, el), boresight_ANT).
Eigen::Vector3d boresight_I(const Quaternion& q_I_B, const TwoAxisGimbal& gimbal, double az, double el);

/// Outcome of the inverse problem.
enum class GimbalStatus {
  ok,            ///< two solutions (equal when the target lies on the edge of the reachable set).
  singular,      ///< target along ±azimuth axis: az is undetermined; az = the supplied hint.
  unreachable,   ///< no (az, el) puts the boresight on the target; the angles are all zero.
};

/// One gimbal solution [rad], both wrapped to (−π, π].
struct GimbalAngles {
  double az = 0.0;
  double el = 0.0;
  bool within_limits = false;  ///< gimbal.limits().contains(az, el).
};

/// Both solutions of the inverse problem. When status is unreachable the angles are zero and not
/// within limits; otherwise angles[0] is the solution with the smaller |el| (the "elevation minus"
/// root on ties, see pointing.cpp), angles[1] the other one. For the deck's orthogonal gimbal
/// the pair is (az, el) with |el| ≤ π/2 and (az + π, π − el), wrapped.
struct GimbalSolution {
  GimbalStatus status = GimbalStatus::unreachable;
  std::array<GimbalAngles, 2> angles{};
  /// Angle [rad] between the azimuth axis and the target, τ ∈ [0, π]; the target is reachable when
  /// |α − β| ≤ τ ≤ min(α + β, 2π − α − β), α = angle_az_el(), β = angle_boresight_el().
  double target_from_az_axis = 0.0;

  bool reachable() const { return status != GimbalStatus::unreachable; }
};

/// Tolerances and the singular-case choice of the inverse solver.
struct GimbalSolveOptions {
  /// az returned when the target is within `singular_tolerance` of ±azimuth axis (e.g. the
  /// previous command, so the gimbal does not move needlessly). Wrapped to (−π, π].
  double az_if_singular = 0.0;
  /// [rad] Targets this close to ±a are reported singular. The pointing error of the returned
  /// solutions is then at most 2·singular_tolerance.
  double singular_tolerance = 1e-12;
  /// [rad] Targets outside the reachable band by at most this much are moved onto its edge
  /// (pointing error ≤ reach_tolerance) instead of being reported unreachable.
  double reach_tolerance = 1e-12;
};

/// Gimbal angles that put the boresight on target_B (body components, any finite non-zero length).
/// Both solutions of a·R(e, el) b = a·t with az the signed angle about a taking the resulting
/// boresight onto the target. Throws PointingError for a zero or non-finite target or negative
/// tolerances; an unreachable target gives status unreachable (no exception, no NaN).
GimbalSolution solve_gimbal_angles_B(const TwoAxisGimbal& gimbal, const Eigen::Vector3d& target_B,
                                     const GimbalSolveOptions& options = {});

/// As solve_gimbal_angles_B for a target in I-components, with body attitude q_I_B (normalized
/// first): the deck's Step 1 (V_TABF = Q_E2ABF* V_ECI Q_E2ABF with Q_E2ABF = Q_v Q_VABF) followed by
/// the general solution.
GimbalSolution solve_gimbal_angles(const TwoAxisGimbal& gimbal, const Quaternion& q_I_B, const Eigen::Vector3d& target_I,
                                   const GimbalSolveOptions& options = {});

/// x wrapped to (−π, π]. x must be finite.
double wrap_to_pi(double x);

}  // namespace hamilton
