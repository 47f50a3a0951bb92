#include <hamilton/core/rotation.hpp>
#include <hamilton/sky/earth_frames.hpp>
#include <hamilton/internal/text.hpp>

#include <erfa.h>
#include <fast_float/fast_float.h>
#include <fmt/core.h>

#include <cmath>
#include <cstddef>
#include <string>
#include <system_error>

namespace hamilton::sky {

namespace {

constexpr double kSecondsPerDay = 86400.0;
constexpr int kFirstYear = 1972;  // whole leap seconds only from here on
constexpr int kEndYear = 10000;   // exclusive: the ISO form has four year digits

// TAI two-part Julian date of a UTC midnight, computed by ERFA so that the range limits follow
// the same leap-second table as everything else.
JulianDate tai_of_utc_new_year(int year) {
  double d1 = 0.0, d2 = 0.0;
  JulianDate tai;
  eraDtf2d("UTC", year, 1, 1, 0, 0, 0.0, &d1, &d2);
  eraUtctai(d1, d2, &tai.jd1, &tai.jd2);
  return tai;
}

// Days from b to a, without forming either sum (near JD 5e6 a single double resolves only 1e-4 s).
double days_between(double a1, double a2, const JulianDate& b) { return (a1 - b.jd1) + (a2 - b.jd2); }

// Function-local statics: computed on first use, not during static initialization.
const JulianDate& min_tai() {
  static const JulianDate tai = tai_of_utc_new_year(kFirstYear);
  return tai;
}
const JulianDate& end_tai() {
  static const JulianDate tai = tai_of_utc_new_year(kEndYear);
  return tai;
}

void check_eop(const EarthOrientation& eop) {
  if (!std::isfinite(eop.dut1) || std::abs(eop.dut1) >= 1.0) {
    throw TimeError(fmt::format("DUT1 = UT1 - UTC must be finite and below 1 s in magnitude (got {} s)", eop.dut1));
  }
  constexpr double kMaxPolarMotion = 1e-5;  // rad, ≈ 2″: about 3× the largest recorded value
  for (const double p : {eop.xp, eop.yp}) {
    if (!std::isfinite(p) || std::abs(p) > kMaxPolarMotion) {
      throw TimeError(fmt::format("polar motion must be finite and at most {} rad (about 2 arcsec) per axis "
                                  "(got {} rad; Bulletin A gives arcseconds, multiply by pi/648000)",
                                  kMaxPolarMotion, p));
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Instant
// ---------------------------------------------------------------------------------------------

Instant Instant::normalized_tai(double jd1, double jd2) {
  if (!std::isfinite(jd1) || !std::isfinite(jd2)) throw TimeError("instant is not finite");
  // Move whole days into jd1 (kept at a midnight, n + 0.5) so jd2 is a small fraction with the
  // full resolution of a double; the subtractions below are exact for dates in range.
  const double a = jd1 - 0.5;
  const double whole1 = std::floor(a);
  const double f = (a - whole1) + jd2;
  const double whole2 = std::floor(f);
  double out1 = whole1 + whole2 + 0.5;
  double out2 = f - whole2;
  if (out2 >= 1.0) {  // f a hair below an integer rounds up to it
    out2 -= 1.0;
    out1 += 1.0;
  }
  if (!(days_between(out1, out2, min_tai()) >= 0.0 && days_between(out1, out2, end_tai()) < 0.0)) {
    throw TimeError("instant is outside the supported range 1972-01-01T00:00:00Z (included) to "
                    "10000-01-01T00:00:00Z (excluded)");
  }
  return Instant(out1, out2);
}

Instant Instant::from_tai(const JulianDate& tai) { return normalized_tai(tai.jd1, tai.jd2); }

Instant Instant::from_tt(const JulianDate& tt) {
  if (!std::isfinite(tt.jd1) || !std::isfinite(tt.jd2)) throw TimeError("TT date is not finite");
  double t1 = 0.0, t2 = 0.0;
  eraTttai(tt.jd1, tt.jd2, &t1, &t2);
  return normalized_tai(t1, t2);
}

namespace {

// UTC calendar fields to a TAI two-part date. Returns the reason on failure (empty on success),
// so that from_utc and from_utc_iso can each word the message around their own input.
std::string utc_fields_to_tai(int year, int month, int day, int hour, int minute, double second, double& tai1,
                              double& tai2) {
  if (year < kFirstYear || year >= kEndYear) return fmt::format("year must be in {}..{}", kFirstYear, kEndYear - 1);
  if (!std::isfinite(second) || second < 0.0) return "seconds must be finite and non-negative";
  double d1 = 0.0, d2 = 0.0;
  const int j = eraDtf2d("UTC", year, month, day, hour, minute, second, &d1, &d2);
  switch (j) {
    case -2:
      return fmt::format("month {:02d} is not in 01..12", month);
    case -3:
      return fmt::format("day {:02d} does not exist in {:04d}-{:02d}", day, year, month);
    case -4:
      return fmt::format("hour {:02d} is not in 00..23", hour);
    case -5:
      return fmt::format("minute {:02d} is not in 00..59", minute);
    default:
      break;
  }
  if (j < 0) return "not a valid date and time";
  // Status bit 2: the seconds run past the end of the day, whose length ERFA knows (86401 s on
  // a day that ends with a leap second). Bit 1 (a year beyond the leap-second table) is accepted
  // and documented in the header.
  if ((j & 2) != 0) {
    if (second >= 60.0 && second < 61.0 && hour == 23 && minute == 59) {
      return fmt::format("second 60 is a leap second, but {:04d}-{:02d}-{:02d} does not end with one", year, month,
                         day);
    }
    return "seconds must be below 60 (60 only at 23:59 on a day that ends with a leap second)";
  }
  if (eraUtctai(d1, d2, &tai1, &tai2) < 0) return "date out of range";
  return {};
}

}  // namespace

Instant Instant::from_utc(int year, int month, int day, int hour, int minute, double second) {
  double t1 = 0.0, t2 = 0.0;
  const std::string why = utc_fields_to_tai(year, month, day, hour, minute, second, t1, t2);
  if (!why.empty()) {
    throw TimeError(fmt::format("invalid UTC time {:04d}-{:02d}-{:02d} {:02d}:{:02d}:{}: {}", year, month, day, hour,
                                minute, second, why));
  }
  return normalized_tai(t1, t2);
}

Instant Instant::from_utc_iso(std::string_view text) {
  const auto fail = [&](std::string_view why) {
    return TimeError(fmt::format("invalid UTC time {}: {}", internal::quote(text), why));
  };
  constexpr std::string_view kForm = "expected YYYY-MM-DDThh:mm:ssZ or YYYY-MM-DDThh:mm:ss.fffZ";
  int year = 0, month = 0, day = 0, hour = 0, minute = 0, isec = 0;
  if (text.size() < 20 || !internal::read_digits(text, 0, 4, year) || text[4] != '-' || !internal::read_digits(text, 5, 2, month) ||
      text[7] != '-' || !internal::read_digits(text, 8, 2, day) || text[10] != 'T' || !internal::read_digits(text, 11, 2, hour) ||
      text[13] != ':' || !internal::read_digits(text, 14, 2, minute) || text[16] != ':' || !internal::read_digits(text, 17, 2, isec) ||
      text.back() != 'Z') {
    throw fail(kForm);
  }
  // Seconds with the optional fraction: "ss" or "ss.f" … "ss.fffffffff".
  const std::string_view sec_text = text.substr(17, text.size() - 18);
  if (sec_text.size() > 2) {
    if (sec_text[2] != '.' || sec_text.size() < 4) throw fail(kForm);
    if (sec_text.size() > 3 + 9) throw fail("at most 9 digits after the decimal point");
    for (std::size_t i = 3; i < sec_text.size(); ++i) {
      if (sec_text[i] < '0' || sec_text[i] > '9') throw fail(kForm);
    }
  }
  double second = 0.0;
  const auto res = fast_float::from_chars(sec_text.data(), sec_text.data() + sec_text.size(), second);
  if (res.ec != std::errc() || res.ptr != sec_text.data() + sec_text.size()) throw fail(kForm);

  if (month < 1 || month > 12) throw fail(fmt::format("month {:02d} is not in 01..12", month));
  if (hour > 23) throw fail(fmt::format("hour {:02d} is not in 00..23", hour));
  if (minute > 59) throw fail(fmt::format("minute {:02d} is not in 00..59", minute));
  if (isec > 60) throw fail(fmt::format("second {:02d} is not in 00..60", isec));
  if (isec == 60 && !(hour == 23 && minute == 59)) throw fail("second 60 (a leap second) only at 23:59");
  double t1 = 0.0, t2 = 0.0;
  const std::string why = utc_fields_to_tai(year, month, day, hour, minute, second, t1, t2);
  if (!why.empty()) throw fail(why);
  return normalized_tai(t1, t2);
}

std::string Instant::utc_iso_error(std::string_view text) {
  try {
    (void)from_utc_iso(text);
    return {};
  } catch (const TimeError& e) {
    return e.what();
  }
}

Instant Instant::plus_seconds(double seconds) const {
  if (!std::isfinite(seconds)) throw TimeError(fmt::format("time offset must be finite (got {})", seconds));
  // Whole days and the remainder separately: fmod is exact, so the day count is an exact
  // integer and only the sub-day part is rounded (to ~1e-11 s), however long the offset.
  const double rem = std::fmod(seconds, kSecondsPerDay);
  const double whole_days = (seconds - rem) / kSecondsPerDay;
  return normalized_tai(jd1_ + whole_days, jd2_ + rem / kSecondsPerDay);
}

double Instant::seconds_since(const Instant& earlier) const {
  return (jd1_ - earlier.jd1_) * kSecondsPerDay + (jd2_ - earlier.jd2_) * kSecondsPerDay;
}

JulianDate Instant::tt() const {
  JulianDate tt;
  eraTaitt(jd1_, jd2_, &tt.jd1, &tt.jd2);
  return tt;
}

JulianDate Instant::utc() const {
  JulianDate u;
  // In range by the invariant; ERFA's only failure is a year before 1960.
  if (eraTaiutc(jd1_, jd2_, &u.jd1, &u.jd2) < 0) throw TimeError("instant cannot be expressed in UTC");
  return u;
}

JulianDate Instant::ut1(double dut1) const {
  check_eop(EarthOrientation{dut1, 0.0, 0.0});
  const JulianDate u = utc();
  JulianDate r;
  if (eraUtcut1(u.jd1, u.jd2, dut1, &r.jd1, &r.jd2) < 0) throw TimeError("instant cannot be expressed in UT1");
  return r;
}

double Instant::tai_minus_utc() const {
  const JulianDate u = utc();
  int y = 0, m = 0, d = 0;
  double fd = 0.0;
  double dat = 0.0;
  if (eraJd2cal(u.jd1, u.jd2, &y, &m, &d, &fd) < 0 || eraDat(y, m, d, fd, &dat) < 0) {
    throw TimeError("instant cannot be expressed in UTC");
  }
  return dat;
}

std::string Instant::to_utc_iso(int fraction_digits) const {
  if (fraction_digits < 0 || fraction_digits > 9) {
    throw TimeError(fmt::format("fraction digits must be in 0..9 (got {})", fraction_digits));
  }
  const JulianDate u = utc();
  int y = 0, m = 0, d = 0;
  int hmsf[4] = {0, 0, 0, 0};
  if (eraD2dtf("UTC", fraction_digits, u.jd1, u.jd2, &y, &m, &d, hmsf) < 0) {
    throw TimeError("instant cannot be expressed in UTC");
  }
  std::string out = fmt::format("{:04d}-{:02d}-{:02d}T{:02d}:{:02d}:{:02d}", y, m, d, hmsf[0], hmsf[1], hmsf[2]);
  if (fraction_digits > 0) out += fmt::format(".{:0{}d}", hmsf[3], fraction_digits);
  out += 'Z';
  return out;
}

// ---------------------------------------------------------------------------------------------
// ECI (GCRS) <-> ECR (ITRS)
// ---------------------------------------------------------------------------------------------

Eigen::Matrix3d R_ECR_ECI_at(const Instant& t, const EarthOrientation& eop) {
  check_eop(eop);
  const JulianDate tt = t.tt();
  const JulianDate ut1 = t.ut1(eop.dut1);
  double rc2t[3][3];
  eraC2t06a(tt.jd1, tt.jd2, ut1.jd1, ut1.jd2, eop.xp, eop.yp, rc2t);
  Eigen::Matrix3d R;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) R(i, k) = rc2t[i][k];
  }
  return R;
}

Quaternion q_ECI_ECR_at(const Instant& t, const EarthOrientation& eop) {
  // rc2t takes GCRS components to ITRS ones (R_ECR_ECI); the transpose is R_ECI_ECR.
  return from_rotation_matrix(R_ECR_ECI_at(t, eop).transpose());
}

Eigen::Vector3d ecr_to_eci(const Instant& t, const Eigen::Vector3d& v_ECR, const EarthOrientation& eop) {
  return R_ECR_ECI_at(t, eop).transpose() * v_ECR;
}

Eigen::Vector3d eci_to_ecr(const Instant& t, const Eigen::Vector3d& v_ECI, const EarthOrientation& eop) {
  return R_ECR_ECI_at(t, eop) * v_ECI;
}

Eigen::Vector3d line_of_sight_ECI(const Instant& t, const Eigen::Vector3d& target_ECR, const Eigen::Vector3d& observer_ECI,
                                  const EarthOrientation& eop) {
  if (!target_ECR.allFinite() || !observer_ECI.allFinite()) {
    throw PointingError("line of sight: target and observer positions must be finite");
  }
  const Eigen::Vector3d los_ECI = ecr_to_eci(t, target_ECR, eop) - observer_ECI;
  if (los_ECI.isZero(0.0)) throw PointingError("line of sight: the target and the observer are at the same point");
  return los_ECI;
}

GimbalSolution solve_gimbal_angles_ecr(const TwoAxisGimbal& gimbal, const Quaternion& q_ECI_B,
                                       const Eigen::Vector3d& target_ECR, const Instant& t,
                                       const EarthOrientation& eop, const GimbalSolveOptions& options) {
  // Reject a bad direction here, before it is rotated, so the message is about the caller's input.
  if (!target_ECR.allFinite() || target_ECR.isZero(0.0)) {
    throw PointingError("gimbal target (ECR) must be a finite non-zero vector");
  }
  return solve_gimbal_angles(gimbal, q_ECI_B, ecr_to_eci(t, target_ECR, eop), options);
}

}  // namespace hamilton::sky
