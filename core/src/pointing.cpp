#include <hamilton/core/pointing.hpp>
#include <hamilton/core/rotation.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace hamilton {

namespace {

constexpr double kPi = std::numbers::pi;

// Smallest angle [rad] allowed between a gimbal's elevation axis and its azimuth axis or boresight,
// and between a preferred half-turn axis and the vector it is perpendicular to.
constexpr double kMinSeparation = 1e-6;

// a·b − c·d with one rounding error relative to the exact result (Kahan's algorithm; error bound
// 2u, Jeannerod–Louvet–Muller, Math. Comp. 82 (2013)). The naive form loses everything when the
// two products nearly cancel, which is exactly what happens in the cross product of two nearly
// parallel or nearly antiparallel unit vectors.
double diff_of_products(double a, double b, double c, double d) {
  const double w = c * d;
  const double err = std::fma(-c, d, w);  // w − c·d, exact
  const double f = std::fma(a, b, -w);    // a·b − w, rounded once
  return f + err;
}

Eigen::Vector3d accurate_cross(const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  return {diff_of_products(u.y(), v.z(), u.z(), v.y()), diff_of_products(u.z(), v.x(), u.x(), v.z()),
          diff_of_products(u.x(), v.y(), u.y(), v.x())};
}

// |v| without under/overflow of the squares (the cross product of tiny-angle pairs can be ~1e-300).
double scaled_norm(const Eigen::Vector3d& v) {
  const double m = v.cwiseAbs().maxCoeff();
  if (m == 0.0) return 0.0;
  return m * (v / m).norm();
}

// Direction of v; v must be non-zero and finite (callers check).
Eigen::Vector3d direction(const Eigen::Vector3d& v) {
  const Eigen::Vector3d s = v / v.cwiseAbs().maxCoeff();
  return s / s.norm();
}

Eigen::Vector3d unit_or_throw(const Eigen::Vector3d& v, const char* what) {
  if (!v.allFinite()) throw PointingError(std::string(what) + " has a non-finite component");
  if (v.cwiseAbs().maxCoeff() == 0.0) throw PointingError(std::string(what) + " is the zero vector");
  return direction(v);
}

// Angle between unit vectors in [0, π], accurate at both ends (atan2, not acos).
double angle_between(const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  return std::atan2(scaled_norm(accurate_cross(u, v)), u.dot(v));
}

// Signed angle about unit n from u to v, using only their parts ⊥ n. n × u and n × v are those
// parts turned by 90° about n, and are computed accurately even when u, v are close to ±n.
double signed_angle_about(const Eigen::Vector3d& n, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  const Eigen::Vector3d p = accurate_cross(n, u);
  const Eigen::Vector3d r = accurate_cross(n, v);
  return std::atan2(n.dot(p.cross(r)), p.dot(r));
}

Quaternion half_turn(const Eigen::Vector3d& unit_axis) { return Quaternion::from_vector_scalar(unit_axis, 0.0); }

// Shared by both reorientation overloads; `antiparallel_axis` is only evaluated when needed.
template <typename AxisFn>
Quaternion reorientation_impl(const Eigen::Vector3d& from, const Eigen::Vector3d& to, AxisFn antiparallel_axis) {
  const Eigen::Vector3d a = unit_or_throw(from, "reorientation: `from`");
  const Eigen::Vector3d b = unit_or_throw(to, "reorientation: `to`");
  const Eigen::Vector3d c = accurate_cross(a, b);
  const double s = scaled_norm(c);
  const double cos_theta = a.dot(b);
  if (s == 0.0) {
    // Exactly (anti)parallel as floating-point directions: the axis is not defined by the data.
    if (cos_theta > 0.0) return Quaternion::identity();
    return half_turn(antiparallel_axis(a));
  }
  // Take the larger of sin(Θ/2), cos(Θ/2) from the half angle and the smaller from
  // sin Θ = 2 sin(Θ/2) cos(Θ/2): since s = sin Θ is accurate to a few ulps, so are both, whereas
  // cos(Θ/2) near Θ = π (or sin(Θ/2) near 0) taken from the angle would keep only absolute accuracy.
  const double half = 0.5 * std::atan2(s, cos_theta);
  double sin_half = 0.0;
  double cos_half = 0.0;
  if (cos_theta >= 0.0) {
    cos_half = std::cos(half);
    sin_half = s / (2.0 * cos_half);
  } else {
    sin_half = std::sin(half);
    cos_half = s / (2.0 * sin_half);
  }
  const Eigen::Vector3d n = direction(c);
  return Quaternion::from_vector_scalar(sin_half * n, cos_half).normalized();
}

void check_limits(const GimbalLimits& l) {
  const bool finite = std::isfinite(l.az_min) && std::isfinite(l.az_max) && std::isfinite(l.el_min) &&
                      std::isfinite(l.el_max);
  if (!finite || l.az_min > l.az_max || l.el_min > l.el_max) {
    throw PointingError("gimbal limits must be finite with az_min <= az_max and el_min <= el_max");
  }
}

}  // namespace

double wrap_to_pi(double x) {
  if (!std::isfinite(x)) throw PointingError("wrap_to_pi: angle is not finite");
  double y = std::remainder(x, 2.0 * kPi);  // in [−π, π]
  if (y <= -kPi) y += 2.0 * kPi;
  return y;
}

Eigen::Vector3d perpendicular_axis(const Eigen::Vector3d& v) {
  const Eigen::Vector3d a = unit_or_throw(v, "perpendicular_axis: v");
  int k = 0;
  a.cwiseAbs().minCoeff(&k);  // Eigen returns the first index of the minimum
  // The chosen axis makes an angle of at least acos(1/√3) with a, so the cross product has norm
  // ≥ √(2/3) and its direction is well conditioned.
  return direction(a.cross(Eigen::Vector3d::Unit(k)));
}

Quaternion reorientation(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  return reorientation_impl(from, to, [](const Eigen::Vector3d& a) { return perpendicular_axis(a); });
}

Quaternion reorientation(const Eigen::Vector3d& from, const Eigen::Vector3d& to, const Eigen::Vector3d& preferred_axis) {
  const Eigen::Vector3d a = unit_or_throw(from, "reorientation: `from`");
  const Eigen::Vector3d p = unit_or_throw(preferred_axis, "reorientation: `preferred_axis`");
  // (a × p) × a is the part of p ⊥ a; forming it from an accurate cross product keeps it ⊥ a to
  // rounding even when p is close to ±a, which a subtraction p − (p·a)a would not.
  const Eigen::Vector3d m = accurate_cross(a, p);
  if (scaled_norm(m) < kMinSeparation) {
    throw PointingError("reorientation: `preferred_axis` is (nearly) parallel to `from`");
  }
  const Eigen::Vector3d axis = direction(m.cross(a));
  return reorientation_impl(from, to, [&axis](const Eigen::Vector3d&) { return axis; });
}

Quaternion body_reorientation(const Quaternion& q_I_A, const Eigen::Vector3d& v_A, const Eigen::Vector3d& target_I) {
  const Eigen::Vector3d t_I = unit_or_throw(target_I, "body_reorientation: target");
  return reorientation(v_A, transform(q_I_A.normalized(), t_I));
}

Quaternion commanded_attitude(const Quaternion& q_I_A, const Eigen::Vector3d& v_A, const Eigen::Vector3d& target_I) {
  const Quaternion q_I_A_unit = q_I_A.normalized();
  return (q_I_A_unit * body_reorientation(q_I_A_unit, v_A, target_I)).normalized();
}

// ---------------------------------------------------------------------------------------------

TwoAxisGimbal::TwoAxisGimbal(const Quaternion& q_B_ABF, const Eigen::Vector3d& az_axis_ABF,
                             const Eigen::Vector3d& el_axis_AZ, const Eigen::Vector3d& boresight_ANT,
                             const GimbalLimits& limits)
    : q_B_ABF_(Quaternion::identity()),
      a_(unit_or_throw(az_axis_ABF, "gimbal azimuth axis")),
      e_(unit_or_throw(el_axis_AZ, "gimbal elevation axis")),
      b_(unit_or_throw(boresight_ANT, "gimbal boresight")),
      limits_(limits) {
  const auto q = q_B_ABF.try_normalized();
  if (!q) throw PointingError("gimbal mounting q_B_ABF cannot be normalized");
  q_B_ABF_ = *q;
  check_limits(limits_);
  if (scaled_norm(accurate_cross(a_, e_)) < kMinSeparation) {
    throw PointingError("gimbal: azimuth and elevation axes are (nearly) parallel");
  }
  if (scaled_norm(accurate_cross(b_, e_)) < kMinSeparation) {
    throw PointingError("gimbal: boresight is (nearly) along the elevation axis");
  }
  // The elevation axis has the same components in AZ and ANT, and the azimuth axis the same in
  // ABF and AZ, so these angles are properties of the mechanism, independent of az and el.
  alpha_ = angle_between(a_, e_);
  beta_ = angle_between(b_, e_);
  gamma0_ = signed_angle_about(e_, a_, b_);
}

TwoAxisGimbal TwoAxisGimbal::azimuth_elevation(const Quaternion& q_B_ABF, const GimbalLimits& limits) {
  return TwoAxisGimbal(q_B_ABF, Eigen::Vector3d::UnitX(), Eigen::Vector3d::UnitY(), Eigen::Vector3d::UnitZ(), limits);
}

Quaternion TwoAxisGimbal::deck_q_B_ABF() {
  const double s45 = std::sin(kPi / 4.0);
  const double c45 = std::cos(kPi / 4.0);
  const Quaternion q_P90 = Quaternion::from_xyzw(0.0, s45, 0.0, c45);
  const Quaternion q_Y180 = Quaternion::from_xyzw(0.0, 0.0, 1.0, 0.0);
  return compose(q_P90, q_Y180);
}

Quaternion TwoAxisGimbal::q_ABF_AZ(double az) const { return from_axis_angle(a_, az); }
Quaternion TwoAxisGimbal::q_AZ_ANT(double el) const { return from_axis_angle(e_, el); }
Quaternion TwoAxisGimbal::q_ABF_ANT(double az, double el) const { return compose(q_ABF_AZ(az), q_AZ_ANT(el)); }
Quaternion TwoAxisGimbal::q_B_ANT(double az, double el) const {
  return compose(q_B_ABF_, q_ABF_AZ(az), q_AZ_ANT(el));
}

Quaternion antenna_attitude(const Quaternion& q_I_B, const TwoAxisGimbal& gimbal, double az, double el) {
  return compose(q_I_B.normalized(), gimbal.q_B_ABF(), gimbal.q_ABF_AZ(az), gimbal.q_AZ_ANT(el));
}

Eigen::Vector3d boresight_I(const Quaternion& q_I_B, const TwoAxisGimbal& gimbal, double az, double el) {
  return rotate(antenna_attitude(q_I_B, gimbal, az, el), gimbal.boresight_ANT());
}

// Derivation (a, e, b, t unit; t = target in ABF):
//
// A rotation about a leaves the component along a unchanged, so the elevation must satisfy
//     a · u(el) = a · t,   u(el) = R(e, el) b,
// after which az is the signed angle about a from u⊥ to t⊥ (their parts ⊥ a; they have equal
// length because the a-components and the norms agree).
//
// Split a and b into parts along and across e: a · u(el) = cos α cos β + sin α sin β cos(γ0 + el),
// with α = ∠(a, e), β = ∠(b, e), γ0 the signed angle about e from a⊥e to b⊥e (rotating b about e
// by el advances that angle by el). With a · t = cos τ this is the spherical law of cosines in the
// triangle (a, e, u): γ = γ0 + el is the angle at e, so
//     γ0 + el = ±γ*,   cos γ* = (cos τ − cos α cos β)/(sin α sin β),
// i.e. the deck form A cos el + B sin el = C with A² + B² = sin²α sin²β. Real roots exist iff
//     |α − β| ≤ τ ≤ min(α + β, 2π − α − β)      (the reachable band of the boresight).
// acos of that ratio loses half the digits near its ends (targets near the band's edges or near
// ±a), so γ* comes from the haversine form, which is accurate everywhere:
//     tan²(γ*/2) = sin((τ−α+β)/2) sin((τ+α−β)/2) / [sin((α+β−τ)/2) sin((α+β+τ)/2)].
// For the deck gimbal (α = β = π/2, γ0 = −π/2) this gives el = π/2 ∓ τ, i.e. el = asin(a · t) and
// π − el, the deck's Step 3 and its mirror solution (az + π, π − el).
GimbalSolution solve_gimbal_angles_B(const TwoAxisGimbal& gimbal, const Eigen::Vector3d& target_B,
                                     const GimbalSolveOptions& options) {
  if (!(options.singular_tolerance >= 0.0) || !(options.reach_tolerance >= 0.0) ||
      !std::isfinite(options.singular_tolerance) || !std::isfinite(options.reach_tolerance) ||
      !std::isfinite(options.az_if_singular)) {
    throw PointingError("gimbal solve options: tolerances must be finite and >= 0, az_if_singular finite");
  }
  const Eigen::Vector3d t = direction(transform(gimbal.q_B_ABF(), unit_or_throw(target_B, "gimbal target")));
  const Eigen::Vector3d& a = gimbal.az_axis_ABF();
  const Eigen::Vector3d& b = gimbal.boresight_ANT();
  const double alpha = gimbal.angle_az_el();
  const double beta = gimbal.angle_boresight_el();

  GimbalSolution out;
  const double tau = angle_between(a, t);
  out.target_from_az_axis = tau;
  const double lo = std::abs(alpha - beta);
  const double hi = std::min(alpha + beta, 2.0 * kPi - alpha - beta);
  if (tau < lo - options.reach_tolerance || tau > hi + options.reach_tolerance) {
    out.status = GimbalStatus::unreachable;
    return out;
  }
  const double tc = std::clamp(tau, lo, hi);
  // Each product is ≥ 0 once τ is in the band; max() only removes rounding below zero.
  const double sin2 = std::max(0.0, std::sin(0.5 * (tc - alpha + beta)) * std::sin(0.5 * (tc + alpha - beta)));
  const double cos2 = std::max(0.0, std::sin(0.5 * (alpha + beta - tc)) * std::sin(0.5 * (alpha + beta + tc)));
  const double gamma_star = 2.0 * std::atan2(std::sqrt(sin2), std::sqrt(cos2));

  const bool singular = std::min(tau, kPi - tau) <= options.singular_tolerance;
  out.status = singular ? GimbalStatus::singular : GimbalStatus::ok;

  // Root order: "minus" (−γ*) first, then "plus"; then the smaller |el| is moved to the front.
  out.angles[0].el = wrap_to_pi(-gamma_star - gimbal.offset_angle());
  out.angles[1].el = wrap_to_pi(gamma_star - gimbal.offset_angle());
  for (GimbalAngles& s : out.angles) {
    if (singular) {
      s.az = wrap_to_pi(options.az_if_singular);
    } else {
      // u is the boresight in AZ; q_ABF_AZ(az) turns it about a (same components in ABF and AZ),
      // so az is the angle about a that carries u onto t.
      const Eigen::Vector3d u = rotate(gimbal.q_AZ_ANT(s.el), b);
      s.az = wrap_to_pi(signed_angle_about(a, u, t));
    }
    s.within_limits = gimbal.limits().contains(s.az, s.el);
  }
  if (std::abs(out.angles[1].el) < std::abs(out.angles[0].el)) std::swap(out.angles[0], out.angles[1]);
  return out;
}

GimbalSolution solve_gimbal_angles(const TwoAxisGimbal& gimbal, const Quaternion& q_I_B, const Eigen::Vector3d& target_I,
                                   const GimbalSolveOptions& options) {
  const Eigen::Vector3d t_I = unit_or_throw(target_I, "gimbal target");
  return solve_gimbal_angles_B(gimbal, transform(q_I_B.normalized(), t_I), options);
}

}  // namespace hamilton
