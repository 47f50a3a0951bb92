// hamilton — time scales (UTC with leap seconds, TAI, TT, UT1) and the rotation between the
// inertial frame (ECI = GCRS) and the Earth-fixed frame (ECR = ITRS), computed with ERFA
// (the IAU SOFA routines), plus pointing a gimbal at an Earth-fixed target.
//
// Frames:
//   ECI  the Geocentric Celestial Reference System (GCRS). Its axes are those of the ICRS/ICRF
//        (the dataset's "reference_frame": "ICRF"); it is NOT the mean equator and equinox of J2000
//        (EME2000), which differs from it by the frame bias, about 0.023″.
//   ECR  the International Terrestrial Reference System (ITRS), the deck's Earth-centred rotating
//        frame: z toward the conventional pole, x in the Greenwich meridian.
//
// Rotation convention (see quaternion.hpp): q_ECI_ECR maps ECR components to ECI components,
//   v_ECI = rotate(q_ECI_ECR, v_ECR),  v_ECR = transform(q_ECI_ECR, v_ECI).
// ERFA's "celestial-to-terrestrial matrix" rc2t maps GCRS components to ITRS components
// (v_ITRS = rc2t · v_GCRS); in our naming it is R_ECR_ECI, so q_ECI_ECR is the quaternion of rc2tᵀ.
//
// Model: IAU 2006 precession with IAU 2000A nutation, CIO-based (eraC2t06a): the celestial
// intermediate pole from the series (no IERS celestial pole offsets dX, dY: ≲ 0.3 mas), the Earth
// rotation angle from UT1, and polar motion from the user's EarthOrientation.
//
// Accuracy without IERS Earth orientation data (the default, EarthOrientation{} = all zero):
//   * UT1 = UTC. UTC is kept within 0.9 s of UT1, and the Earth turns at 7.2921e-5 rad/s
//     (15.04″ per second of time), so the rotation about the pole is wrong by up to
//     0.9 s × 15.04″/s = 13.5″ (6.6e-5 rad). On the equator that is up to 0.9 s × 465 m/s = 420 m;
//     seen from a LEO spacecraft ~1000 km away, a ground target is mis-pointed by up to ~0.02°.
//     Supply dut1 = UT1 − UTC (IERS Bulletin A) to remove it.
//   * No polar motion: the pole of ECR is off by up to ~0.5″ (about 15 m on the ground).
// With UT1 from a constant DUT1 the Earth rotation angle follows UTC, so it steps back by one
// second across a leap second (as UTC does), unless the caller changes dut1 there.
//
// Leap seconds come from ERFA's built-in table (the last one in the installed table is
// 2017-01-01, TAI − UTC = 37 s). Later instants use its last value: if a leap second is ever
// added after the table, UTC labels past it map to TAI instants 1 s off (durations between
// instants are unaffected).
//
// Rates: ECR turns relative to ECI at the rate of the Earth rotation angle, 7.2921150e-5 rad/s
// about the pole (plus ~1e-11 rad/s of precession–nutation). The often quoted 7.2921159e-5 rad/s
// is the sidereal rate, relative to the moving equinox, and is not a rotation rate of this frame.
//
// Nothing here prints. Bad values throw hamilton::TimeError (times) or hamilton::PointingError /
// QuaternionError (geometry), all derived from std::invalid_argument.
#pragma once

#include <hamilton/core/pointing.hpp>
#include <hamilton/core/quaternion.hpp>

#include <Eigen/Core>

#include <stdexcept>
#include <string>
#include <string_view>

namespace hamilton::sky {

/// A bad time value: malformed or out-of-range ISO-8601 text, a leap second on a day without
/// one, a non-finite offset, an instant outside the supported range, bad Earth orientation values.
/// what() is a complete sentence fragment naming the problem (and the offending text where there
/// is one); it carries no file or line: readers that parse a file catch it and rethrow it as
/// hamilton::InputError with their position.
class TimeError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A two-part Julian date jd1 + jd2 [days] on some time scale, in ERFA's convention: the split
/// keeps the precision that a single double would lose (10 ps instead of 40 µs). For UTC it is
/// ERFA's quasi Julian date, in which a day with a leap second is 86401 SI seconds long.
struct JulianDate {
  double jd1 = 0.0;
  double jd2 = 0.0;
};

/// An instant of time. Stored as a two-part TAI Julian date, so that durations are plain SI
/// seconds with leap seconds counted, and every other scale is one ERFA call away.
///
/// Invariant: finite, and within the supported range 1972-01-01T00:00:00Z (the start of UTC
/// with whole leap seconds) ≤ instant < 10000-01-01T00:00:00Z. Every factory and plus_seconds()
/// checks it and throws TimeError otherwise. jd1 is a TAI midnight (n + 0.5), jd2 ∈ [0, 1).
class Instant {
 public:
  /// Parses a UTC instant written strictly as "YYYY-MM-DDThh:mm:ssZ" or "YYYY-MM-DDThh:mm:ss.fZ"
  /// with 1 to 9 fraction digits: every field has its leading zeros, 'T' and 'Z' are upper case,
  /// no spaces, no time-zone offsets. hh ≤ 23, mm ≤ 59, ss ≤ 59, except that ss = 60 is the
  /// leap second and is accepted only at 23:59 on a day that ends with one (e.g. 2016-12-31).
  /// Throws TimeError naming the problem and quoting the text.
  static Instant from_utc_iso(std::string_view text);
  /// Empty when from_utc_iso accepts `text`; otherwise its TimeError message (for validators that
  /// report the problem at their own file and line).
  static std::string utc_iso_error(std::string_view text);

  /// A UTC calendar instant; the same rules as from_utc_iso (second ∈ [0, 60), or [60, 61) at
  /// 23:59 on a leap-second day). Throws TimeError.
  static Instant from_utc(int year, int month, int day, int hour, int minute, double second);

  /// From a two-part TAI Julian date (any split). Throws TimeError if not finite or outside the
  /// supported range.
  static Instant from_tai(const JulianDate& tai);

  /// From a two-part TT Julian date (TT = TAI + 32.184 s). Throws TimeError as from_tai.
  static Instant from_tt(const JulianDate& tt);

  /// This instant plus `seconds` SI seconds (negative goes back). Leap seconds count like any
  /// other second: 2016-12-31T23:59:59Z plus 1 s is 2016-12-31T23:59:60Z, plus 2 s is
  /// 2017-01-01T00:00:00Z. This is how a dataset's t [s since epoch] becomes an instant.
  /// Resolution: about 1e-11 s plus the rounding of `seconds` itself. Throws TimeError for a
  /// non-finite offset or a result outside the supported range.
  Instant plus_seconds(double seconds) const;

  /// SI seconds from `earlier` to this instant (negative when this one is earlier), leap
  /// seconds counted. Exact to about 1e-11 s for spans of days, 1 ulp of the result beyond.
  double seconds_since(const Instant& earlier) const;

  /// International Atomic Time.
  JulianDate tai() const { return JulianDate{jd1_, jd2_}; }
  /// Terrestrial Time, TT = TAI + 32.184 s exactly (eraTaitt).
  JulianDate tt() const;
  /// UTC as ERFA's quasi Julian date (eraTaiutc); on a leap-second day its fraction advances by
  /// 1/86401 per SI second.
  JulianDate utc() const;
  /// UT1 = UTC + dut1 (eraUtcut1), dut1 = UT1 − UTC [s]. Throws TimeError unless |dut1| < 1 s.
  JulianDate ut1(double dut1 = 0.0) const;

  /// TAI − UTC [s] at this instant (10 s at 1972-01-01, 37 s from 2017-01-01).
  double tai_minus_utc() const;

  /// "YYYY-MM-DDThh:mm:ss[.f]Z" with `fraction_digits` ∈ [0, 9] decimals, rounded (a leap second
  /// shows as ss = 60); from_utc_iso() reads it back. Throws TimeError for fraction_digits
  /// outside [0, 9].
  std::string to_utc_iso(int fraction_digits = 3) const;

 private:
  Instant(double jd1, double jd2) : jd1_(jd1), jd2_(jd2) {}
  // Puts any split into the canonical one and checks the invariant.
  static Instant normalized_tai(double jd1, double jd2);

  double jd1_ = 0.0;
  double jd2_ = 0.0;
};

/// The Earth orientation parameters that the IERS measures and ERFA cannot predict.
/// Default: all zero (see the accuracy notes at the top of this header).
struct EarthOrientation {
  /// UT1 − UTC [s] (IERS Bulletin A "DUT1"). UTC keeps |UT1 − UTC| < 0.9 s; values with
  /// |dut1| ≥ 1 s are rejected.
  double dut1 = 0.0;
  /// Polar motion x_p, y_p [rad]: the position of the celestial intermediate pole in the ITRS
  /// (IERS Bulletin A, given there in arcseconds: multiply by π/648000). Recorded values stay
  /// below 0.6″ (3e-6 rad); |x_p|, |y_p| > 1e-5 rad (≈ 2″) are rejected as a likely unit mistake.
  double xp = 0.0;
  double yp = 0.0;
};

/// R_ECR_ECI at instant t: v_ECR = R · v_ECI. This is ERFA's celestial-to-terrestrial matrix
/// rc2t (eraC2t06a with TT from t and UT1 = UTC + eop.dut1). A proper rotation to rounding
/// (|RᵀR − I| ~ 1e-16). Cost: one IAU 2000A nutation series (~1400 terms), 0.1–0.3 ms; call it
/// once per instant and reuse the result for many vectors. Throws TimeError for invalid `eop`.
Eigen::Matrix3d R_ECR_ECI_at(const Instant& t, const EarthOrientation& eop = {});

/// q_ECI_ECR at instant t (maps ECR components to ECI components), the quaternion of
/// R_ECR_ECI_at(t, eop)ᵀ, unit with w ≥ 0. Throws TimeError for invalid `eop`.
Quaternion q_ECI_ECR_at(const Instant& t, const EarthOrientation& eop = {});

/// v_ECI = rotate(q_ECI_ECR_at(t, eop), v_ECR). Any vector (direction or position). Each call
/// evaluates the model; for many vectors at one instant take q_ECI_ECR_at once.
Eigen::Vector3d ecr_to_eci(const Instant& t, const Eigen::Vector3d& v_ECR, const EarthOrientation& eop = {});

/// v_ECR = transform(q_ECI_ECR_at(t, eop), v_ECI). Any vector (direction or position).
Eigen::Vector3d eci_to_ecr(const Instant& t, const Eigen::Vector3d& v_ECI, const EarthOrientation& eop = {});

/// The line of sight in ECI components from a spacecraft at `observer_ECI` to an Earth-fixed
/// point at `target_ECR` (both positions [m], geocentric): ecr_to_eci(t, target_ECR) − observer_ECI.
/// Geometric only: light time (≲ 10 ms from LEO to the ground, so ≲ 5 m of Earth rotation) and
/// aberration from the spacecraft's velocity (up to v/c ≈ 5″ in LEO) are neglected.
/// Throws PointingError when the two points coincide or a component is not finite.
Eigen::Vector3d line_of_sight_ECI(const Instant& t, const Eigen::Vector3d& target_ECR, const Eigen::Vector3d& observer_ECI,
                                  const EarthOrientation& eop = {});

/// Gimbal angles that put the boresight on a direction given in ECR components (e.g. a line of
/// sight computed in ECR, or the direction of an Earth-fixed axis), at instant t, for a vehicle
/// with attitude q_ECI_B (the vehicle frame B is the V of pointing.hpp):
///   solve_gimbal_angles(gimbal, q_ECI_B, ecr_to_eci(t, target_ECR, eop), options).
/// The direction may have any finite non-zero length. Throws PointingError for a zero or
/// non-finite target, QuaternionError for a q_ECI_B that cannot be normalized, TimeError for
/// invalid `eop`. An unreachable target is reported by the status, as in solve_gimbal_angles.
GimbalSolution solve_gimbal_angles_ecr(const TwoAxisGimbal& gimbal, const Quaternion& q_ECI_B,
                                       const Eigen::Vector3d& target_ECR, const Instant& t,
                                       const EarthOrientation& eop = {}, const GimbalSolveOptions& options = {});

}  // namespace hamilton::sky
