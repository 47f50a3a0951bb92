// Time scales (UTC with leap seconds, TAI, TT, UT1) and the ECI (GCRS) <-> ECR (ITRS) rotation.
//
// Independent references used here:
//   * calendar arithmetic written in this file (days_from_civil, after H. Hinnant's public-domain
//     algorithm) for Julian dates and day counts, instead of ERFA's calendar routines;
//   * published TAI − UTC values (IERS Bulletin C) and TT − TAI = 32.184 s;
//   * the IERS 2000 closed form of the Earth rotation angle, written out below;
//   * the IAU 2006 polynomial for the celestial intermediate pole (precession part of X, Y);
//   * the equinox-based route (ERFA's bias-precession-nutation matrix and Greenwich apparent
//     sidereal time), which reaches the same frame without the CIO-based matrix under test;
//   * the IERS definition of polar motion (the CIP lies at (x_p, −y_p) in the ITRS);
//   * gimbal angles derived by hand for the deck's azimuth–elevation gimbal.
#include <hamilton/core/pointing.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/sky/earth_frames.hpp>

#include <erfa.h>
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <string>
#include <vector>

#include "testing/random.hpp"

namespace hamilton::sky {
namespace {

using testing::kRandomTrials;
using testing::Rng;
using testing::SameRotation;

constexpr double kPi = std::numbers::pi;
constexpr double kArcsec = kPi / 648000.0;
constexpr double kDay = 86400.0;

// Days since 1970-01-01 of a proleptic Gregorian date (Hinnant, "chrono-compatible low-level
// date algorithms").
std::int64_t days_from_civil(std::int64_t y, unsigned m, unsigned d) {
  y -= m <= 2 ? 1 : 0;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const auto yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m > 2 ? m - 3 : m + 9) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

// Julian date (two parts: the midnight, and the fraction) of a calendar instant on any uniform
// scale whose days have 86400 s.
struct Jd {
  double midnight;
  double fraction;
  double total() const { return midnight + fraction; }
};
Jd julian_date(int y, int mo, int d, int h, int mi, double s) {
  return Jd{2440587.5 + static_cast<double>(days_from_civil(y, static_cast<unsigned>(mo), static_cast<unsigned>(d))),
            (h * 3600.0 + mi * 60.0 + s) / kDay};
}

// IERS Conventions 2003/2010 eq. 5.15: θ(Du) = 2π(0.7790572732640 + 1.00273781191135448 Du),
// Du = JD(UT1) − 2451545.0. With the UT1 date split as midnight + fraction, midnight − 2451545.5
// is a whole number of days, i.e. whole turns of the "1·Du" term, so it is dropped before the
// multiplication to keep the precision.
double earth_rotation_angle(const Jd& ut1) {
  const double du = (ut1.midnight - 2451545.0) + ut1.fraction;
  const double turns = 0.7790572732640 + 0.5 + ut1.fraction + 0.00273781191135448 * du;
  return std::remainder(2.0 * kPi * std::fmod(turns, 1.0), 2.0 * kPi);
}

// The Earth's rotation rate relative to the celestial reference (the rate of the ERA)
// [rad per second of UT1].
constexpr double kEraRate = 2.0 * kPi * 1.00273781191135448 / kDay;
// The rate relative to the equinox of date (the sidereal rate). It is larger by the general
// precession in right ascension, ≈ 4612″ per century; the frame rotation is the ERA rate.
constexpr double kSiderealRate = 7.2921158553e-5;

double circle_distance(double x, double y) { return std::abs(std::remainder(x - y, 2.0 * kPi)); }

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// A random UTC calendar instant in [first_year, last_year], avoiding the last second of each day
// (the leap-second tests deal with those explicitly).
struct Civil {
  int y, mo, d, h, mi;
  double s;
};
Civil random_civil(Rng& rng, int first_year, int last_year) {
  static constexpr std::array<int, 12> kLen = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  Civil c{};
  c.y = static_cast<int>(std::floor(rng.uniform(first_year, last_year + 1 - 1e-9)));
  c.mo = static_cast<int>(std::floor(rng.uniform(1, 13 - 1e-9)));
  c.d = static_cast<int>(std::floor(rng.uniform(1, kLen[static_cast<std::size_t>(c.mo - 1)] + 1 - 1e-9)));
  c.h = static_cast<int>(std::floor(rng.uniform(0, 24 - 1e-9)));
  c.mi = static_cast<int>(std::floor(rng.uniform(0, 60 - 1e-9)));
  c.s = rng.uniform(0.0, 59.0);
  return c;
}

// "YYYY-MM-DDThh:mm" of a calendar instant, written without the library.
std::string minute_prefix(const Civil& c) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d", c.y, c.mo, c.d, c.h, c.mi);
  return buf;
}

// =============================================================================================
// Parsing and time scales
// =============================================================================================

TEST(Instant, ParsesTheDatasetEpochToTheRightJulianDates) {
  const Instant t = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  const Jd expected = julian_date(2026, 3, 20, 0, 0, 0.0);
  EXPECT_EQ(expected.total(), 2461119.5);  // the helper itself, against a hand count of days
  const JulianDate utc = t.utc();
  EXPECT_NEAR((utc.jd1 - expected.midnight) + (utc.jd2 - expected.fraction), 0.0, 1e-12 / kDay);
  // IERS Bulletin C: TAI − UTC = 37 s since 2017-01-01; TT − TAI = 32.184 s by definition.
  EXPECT_DOUBLE_EQ(t.tai_minus_utc(), 37.0);
  const JulianDate tai = t.tai();
  EXPECT_NEAR(((tai.jd1 - expected.midnight) + (tai.jd2 - expected.fraction)) * kDay, 37.0, 1e-9);
  const JulianDate tt = t.tt();
  EXPECT_NEAR(((tt.jd1 - expected.midnight) + (tt.jd2 - expected.fraction)) * kDay, 69.184, 1e-9);
  // jd1 is a midnight, jd2 the fraction.
  EXPECT_EQ(tai.jd1, 2461119.5);
  EXPECT_GE(tai.jd2, 0.0);
  EXPECT_LT(tai.jd2, 1.0);
}

TEST(Instant, TaiMinusUtcFollowsTheLeapSecondTable) {
  // IERS Bulletin C history.
  const std::vector<std::pair<const char*, double>> cases = {
      {"1972-01-01T00:00:00Z", 10.0}, {"1972-06-30T23:59:59Z", 10.0}, {"1972-07-01T00:00:00Z", 11.0},
      {"1999-01-01T00:00:00Z", 32.0}, {"2008-12-31T23:59:59Z", 33.0}, {"2009-01-01T00:00:00Z", 34.0},
      {"2012-07-01T00:00:00Z", 35.0}, {"2015-07-01T00:00:00Z", 36.0}, {"2016-12-31T23:59:60.5Z", 36.0},
      {"2017-01-01T00:00:00Z", 37.0}, {"2026-03-20T00:00:00Z", 37.0},
  };
  for (const auto& [text, dat] : cases) {
    EXPECT_DOUBLE_EQ(Instant::from_utc_iso(text).tai_minus_utc(), dat) << text;
  }
}

TEST(Instant, LeapSecondIsAcceptedOnlyOnLeapSecondDays) {
  for (const char* ok : {"2016-12-31T23:59:60Z", "2016-12-31T23:59:60.999999999Z", "2015-06-30T23:59:60.5Z",
                         "1972-06-30T23:59:60Z", "2008-12-31T23:59:60Z"}) {
    EXPECT_NO_THROW(Instant::from_utc_iso(ok)) << ok;
    EXPECT_EQ(Instant::utc_iso_error(ok), "") << ok;
  }
  for (const char* bad : {"2017-12-31T23:59:60Z", "2016-12-30T23:59:60Z", "2016-06-30T23:59:60Z",
                          "2026-03-20T23:59:60Z", "2016-12-31T23:58:60Z", "2016-12-31T12:00:60Z"}) {
    EXPECT_THROW(Instant::from_utc_iso(bad), TimeError) << bad;
    // The validators' form: the same message, no exception.
    std::string thrown;
    try {
      (void)Instant::from_utc_iso(bad);
    } catch (const TimeError& e) {
      thrown = e.what();
    }
    EXPECT_EQ(Instant::utc_iso_error(bad), thrown) << bad;
    EXPECT_NE(thrown, "") << bad;
  }
  EXPECT_THROW(Instant::from_utc(2017, 12, 31, 23, 59, 60.0), TimeError);
  EXPECT_NO_THROW(Instant::from_utc(2016, 12, 31, 23, 59, 60.25));
  EXPECT_THROW(Instant::from_utc(2016, 12, 31, 23, 59, 61.0), TimeError);
  try {
    Instant::from_utc_iso("2017-12-31T23:59:60Z");
    ADD_FAILURE() << "no exception";
  } catch (const TimeError& e) {
    EXPECT_NE(std::string(e.what()).find("leap second"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("2017-12-31T23:59:60Z"), std::string::npos) << e.what();
  }
}

TEST(Instant, SecondsAreCountedAcrossLeapSeconds) {
  const Instant before = Instant::from_utc_iso("2016-12-31T23:59:59Z");
  EXPECT_EQ(before.plus_seconds(1.0).to_utc_iso(0), "2016-12-31T23:59:60Z");
  EXPECT_EQ(before.plus_seconds(1.5).to_utc_iso(3), "2016-12-31T23:59:60.500Z");
  EXPECT_EQ(before.plus_seconds(2.0).to_utc_iso(0), "2017-01-01T00:00:00Z");
  EXPECT_EQ(Instant::from_utc_iso("2017-01-01T00:00:00Z").plus_seconds(-1.0).to_utc_iso(0), "2016-12-31T23:59:60Z");
  // Durations are exact to the resolution of the day fraction (1 ulp of ~1 day ≈ 1e-11 s).
  constexpr double kRes = 5e-11;
  EXPECT_NEAR(Instant::from_utc_iso("2017-01-01T00:00:00Z").seconds_since(before), 2.0, kRes);
  EXPECT_NEAR(
      Instant::from_utc_iso("2017-01-01T00:00:00Z").seconds_since(Instant::from_utc_iso("2016-12-31T00:00:00Z")),
      86401.0, kRes);
  EXPECT_NEAR(
      Instant::from_utc_iso("2016-12-31T00:00:00Z").seconds_since(Instant::from_utc_iso("2017-01-01T00:00:00Z")),
      -86401.0, kRes);
  // 1972-01-01 → 2017-01-01: the calendar days plus the 27 leap seconds (TAI − UTC 10 → 37).
  const double days = static_cast<double>(days_from_civil(2017, 1, 1) - days_from_civil(1972, 1, 1));
  EXPECT_NEAR(
      Instant::from_utc_iso("2017-01-01T00:00:00Z").seconds_since(Instant::from_utc_iso("1972-01-01T00:00:00Z")),
      days * kDay + 27.0, kRes);
  // A dataset-style offset: epoch + t for t spanning the leap second lands on the right clock time.
  const Instant epoch = Instant::from_utc_iso("2016-12-31T23:00:00Z");
  EXPECT_EQ(epoch.plus_seconds(3600.0).to_utc_iso(0), "2016-12-31T23:59:60Z");
  EXPECT_EQ(epoch.plus_seconds(7201.0).to_utc_iso(0), "2017-01-01T01:00:00Z");
}

TEST(Instant, DurationsMatchIndependentCalendarArithmeticAwayFromLeapSeconds) {
  // Inside one leap-second-free stretch (2017-01-01 to 2026-12-31), UTC differences are plain
  // calendar differences.
  Rng rng(7001);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil a = random_civil(rng, 2017, 2026);
    const Civil b = random_civil(rng, 2017, 2026);
    const Instant ta = Instant::from_utc(a.y, a.mo, a.d, a.h, a.mi, a.s);
    const Instant tb = Instant::from_utc(b.y, b.mo, b.d, b.h, b.mi, b.s);
    const Jd ja = julian_date(a.y, a.mo, a.d, a.h, a.mi, a.s);
    const Jd jb = julian_date(b.y, b.mo, b.d, b.h, b.mi, b.s);
    const double expected = (ja.midnight - jb.midnight) * kDay + (ja.fraction - jb.fraction) * kDay;
    ASSERT_NEAR(ta.seconds_since(tb), expected, 2e-7) << i;  // ~1 ulp of 3e8 s
    // plus_seconds is the inverse of seconds_since.
    ASSERT_NEAR(tb.plus_seconds(expected).seconds_since(ta), 0.0, 2e-7) << i;
  }
}

TEST(Instant, SubSecondResolution) {
  const Instant t0 = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  EXPECT_NEAR(Instant::from_utc_iso("2026-03-20T00:00:00.000000001Z").seconds_since(t0), 1e-9, 1e-11);
  EXPECT_NEAR(Instant::from_utc_iso("2026-03-20T23:59:59.999999999Z").seconds_since(t0), kDay - 1e-9, 1e-10);
  EXPECT_NEAR(t0.plus_seconds(1e-6).seconds_since(t0), 1e-6, 1e-11);
  // A long offset in many small steps agrees with one step.
  Instant t = t0;
  for (int i = 0; i < 1000; ++i) t = t.plus_seconds(86.4);
  EXPECT_NEAR(t.seconds_since(t0.plus_seconds(86400.0)), 0.0, 1e-9);
  // Offsets far larger than a day keep the sub-day part.
  EXPECT_NEAR(t0.plus_seconds(3.0e8 + 0.25).seconds_since(t0.plus_seconds(3.0e8)), 0.25, 1e-7);
}

TEST(Instant, FormatAndParseRoundTrip) {
  Rng rng(7002);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const std::string text = t.to_utc_iso(9);
    const Instant back = Instant::from_utc_iso(text);
    ASSERT_NEAR(back.seconds_since(t), 0.0, 6e-10) << text;
    ASSERT_EQ(back.to_utc_iso(9), text);
    // The formatted fields are the calendar fields we put in.
    ASSERT_EQ(text.substr(0, 16), minute_prefix(c)) << text;
  }
  EXPECT_EQ(Instant::from_utc_iso("2024-02-29T12:34:56.789Z").to_utc_iso(3), "2024-02-29T12:34:56.789Z");
  EXPECT_EQ(Instant::from_utc_iso("2024-02-29T12:34:56.789Z").to_utc_iso(0), "2024-02-29T12:34:57Z");
  EXPECT_EQ(Instant::from_utc_iso("2016-12-31T23:59:60.25Z").to_utc_iso(2), "2016-12-31T23:59:60.25Z");
  EXPECT_EQ(Instant::from_utc_iso("9999-12-31T23:59:59.5Z").to_utc_iso(1), "9999-12-31T23:59:59.5Z");
  EXPECT_EQ(Instant::from_utc_iso("1972-01-01T00:00:00Z").to_utc_iso(0), "1972-01-01T00:00:00Z");
  const Instant t = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  EXPECT_THROW(t.to_utc_iso(-1), TimeError);
  EXPECT_THROW(t.to_utc_iso(10), TimeError);
}

TEST(Instant, RejectsMalformedText) {
  const std::vector<std::string> bad = {
      "",
      "2026-03-20T00:00:00",             // no Z
      "2026-03-20 00:00:00Z",            // space separator
      "2026-03-20t00:00:00Z",            // lower-case t
      "2026-03-20T00:00:00z",            // lower-case z
      "2026-3-20T00:00:00Z",             // missing leading zero
      "2026-03-20T0:00:00Z",             //
      "26-03-20T00:00:00Z",              // two-digit year
      "+2026-03-20T00:00:00Z",           //
      "2026-03-20T00:00:00.Z",           // empty fraction
      "2026-03-20T00:00:00,5Z",          // comma
      "2026-03-20T00:00:00.1234567890Z", // 10 fraction digits
      "2026-03-20T00:00:00.1e3Z",        // exponent
      "2026-03-20T00:00:00+00:00",       // offset instead of Z
      "2026-03-20T00:00:00ZZ",           //
      " 2026-03-20T00:00:00Z",           // whitespace
      "2026-03-20T00:00:00Z ",           //
      "2026-03-20T00:00Z",               // no seconds
      "2026-03-20",                      // no time
      "2026-03-20T00:00:0aZ",            //
      "2026-03-20T00:00:-1Z",            //
      "2026-02-29T00:00:00Z",            // not a leap year
      "2100-02-29T00:00:00Z",            // not a leap year either
      "2026-04-31T00:00:00Z",            // April has 30 days
      "2026-00-10T00:00:00Z",            //
      "2026-13-10T00:00:00Z",            //
      "2026-03-00T00:00:00Z",            //
      "2026-03-32T00:00:00Z",            //
      "2026-03-20T24:00:00Z",            //
      "2026-03-20T23:60:00Z",            //
      "2026-03-20T23:59:61Z",            //
      "2026-03-20T23:59:99Z",            //
      "1971-12-31T23:59:59Z",            // before 1972
      "1960-01-01T00:00:00Z",            //
      "0000-01-01T00:00:00Z",            //
      std::string("2026-03-20T00:00:00\0Z", 21),
      std::string(1000, '9'),
  };
  for (const std::string& text : bad) {
    try {
      Instant::from_utc_iso(text);
      ADD_FAILURE() << "accepted \"" << text << '"';
    } catch (const TimeError& e) {
      EXPECT_EQ(std::string(e.what()).rfind("invalid UTC time \"", 0), 0u) << e.what();
      EXPECT_LT(std::string(e.what()).size(), 300u);
    }
  }
  EXPECT_NO_THROW(Instant::from_utc_iso("2024-02-29T00:00:00Z"));
  EXPECT_NO_THROW(Instant::from_utc_iso("2000-02-29T00:00:00Z"));
  EXPECT_NO_THROW(Instant::from_utc_iso("9999-12-31T23:59:59.999999999Z"));
}

TEST(Instant, RangeAndNonFiniteValuesAreRejected) {
  const Instant t = Instant::from_utc_iso("1972-01-01T00:00:00Z");
  EXPECT_THROW(t.plus_seconds(-1e-3), TimeError);
  EXPECT_NO_THROW(t.plus_seconds(0.0));
  EXPECT_THROW(t.plus_seconds(std::nan("")), TimeError);
  EXPECT_THROW(t.plus_seconds(INFINITY), TimeError);
  EXPECT_THROW(t.plus_seconds(1e13), TimeError);  // beyond year 9999
  const Instant end = Instant::from_utc_iso("9999-12-31T23:59:59Z");
  EXPECT_THROW(end.plus_seconds(1.0), TimeError);
  EXPECT_NO_THROW(end.plus_seconds(0.5));
  EXPECT_THROW(Instant::from_tai(JulianDate{std::nan(""), 0.0}), TimeError);
  EXPECT_THROW(Instant::from_tai(JulianDate{2400000.5, 0.0}), TimeError);  // 1858
  EXPECT_THROW(Instant::from_utc(2026, 3, 20, 0, 0, std::nan("")), TimeError);
  EXPECT_THROW(Instant::from_utc(2026, 3, 20, 0, 0, -0.5), TimeError);
  EXPECT_THROW(Instant::from_utc(10000, 1, 1, 0, 0, 0.0), TimeError);
}

TEST(Instant, TaiAndTtFactoriesInvertTheAccessors) {
  Rng rng(7003);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    ASSERT_NEAR(Instant::from_tai(t.tai()).seconds_since(t), 0.0, 1e-9);
    ASSERT_NEAR(Instant::from_tt(t.tt()).seconds_since(t), 0.0, 1e-9);
    // Any split of the same date is the same instant.
    const JulianDate tai = t.tai();
    ASSERT_NEAR(Instant::from_tai(JulianDate{tai.jd1 + tai.jd2, 0.0}).seconds_since(t), 0.0, 1e-4);
    ASSERT_NEAR(Instant::from_tai(JulianDate{2451545.0, (tai.jd1 - 2451545.0) + tai.jd2}).seconds_since(t), 0.0,
                1e-5);
  }
}

TEST(Instant, Ut1IsUtcPlusDut1) {
  const Instant t = Instant::from_utc_iso("2026-03-20T06:00:00Z");
  const JulianDate utc = t.utc();
  for (const double dut1 : {0.0, 0.3, -0.85, 0.999}) {
    const JulianDate ut1 = t.ut1(dut1);
    EXPECT_NEAR(((ut1.jd1 - utc.jd1) + (ut1.jd2 - utc.jd2)) * kDay, dut1, 1e-9) << dut1;
  }
  EXPECT_THROW(t.ut1(1.0), TimeError);
  EXPECT_THROW(t.ut1(-1.5), TimeError);
  EXPECT_THROW(t.ut1(std::nan("")), TimeError);
}

// =============================================================================================
// ECI (GCRS) <-> ECR (ITRS)
// =============================================================================================

TEST(EarthFrames, MatrixIsARotationAndMatchesTheQuaternion) {
  Rng rng(7101);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const Eigen::Matrix3d R = R_ECR_ECI_at(t);
    ASSERT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14) << i;
    ASSERT_NEAR(R.determinant(), 1.0, 1e-14) << i;
    const Quaternion q = q_ECI_ECR_at(t);
    ASSERT_NEAR(q.norm(), 1.0, 1e-15);
    ASSERT_GE(q.w(), 0.0);
    // q_ECI_ECR is R_ECI_ECR = R_ECR_ECIᵀ.
    ASSERT_LT((to_rotation_matrix(q) - R.transpose()).cwiseAbs().maxCoeff(), 1e-14) << i;
  }
}

TEST(EarthFrames, EarthTurnsAtTheEraRateAboutThePole) {
  Rng rng(7102);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    // q_ECI_ECR(t+1) = q_ECI_ECR(t) ⊗ δ: δ is the Earth's turn in 1 s, in ECR(t) components.
    const Quaternion delta = relative(q_ECI_ECR_at(t), q_ECI_ECR_at(t.plus_seconds(1.0)));
    const AxisAngle aa = to_axis_angle(delta);
    ASSERT_NEAR(aa.angle, kEraRate, 2e-13) << i;
    // The tolerance resolves the ERA rate from the sidereal rate (which is not a rotation rate of
    // the frame: it includes the motion of the equinox along the equator).
    ASSERT_GT(std::abs(aa.angle - kSiderealRate), 5e-12);
    // The axis is the celestial intermediate pole, = ECR z without polar motion, up to the
    // pole's own motion over the rotation rate: precession 3e-12 rad/s plus the fortnightly and
    // semiannual nutation terms (≈ 5e-12 and 3e-12 rad/s), over 7.3e-5 rad/s: ≲ 1.5e-7.
    ASSERT_LT(angle_between(aa.axis, Eigen::Vector3d::UnitZ()), 1.5e-7) << i;
  }
}

TEST(EarthFrames, GreenwichMeridianRightAscensionIsTheEarthRotationAngle) {
  // The ECR x axis (Greenwich meridian, equator) is the terrestrial intermediate origin; its
  // angle from the celestial intermediate origin is the ERA, by definition. Its right ascension
  // in GCRS differs from the ERA only by the CIO locator s (< 0.1″ over this range) and by a
  // second-order term of the pole's tilt d from GCRS z: rotating the equator by d about an axis
  // in it shifts longitudes by at most d²/4. With d bounded from the IAU 2006 polynomial X
  // (2004.19″ per century) plus nutation (< 25″), the tolerance is d²/4 + 0.5″.
  Rng rng(7103);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const Jd ut1 = julian_date(c.y, c.mo, c.d, c.h, c.mi, c.s);  // UT1 = UTC (dut1 = 0)
    const double centuries = (ut1.total() - 2451545.0) / 36525.0;
    const double d = (2004.19 * std::abs(centuries) + 25.0) * kArcsec;
    const double tol = d * d / 4.0 + 0.5 * kArcsec;
    const Eigen::Vector3d x_ECI = ecr_to_eci(t, Eigen::Vector3d::UnitX());
    const double ra = std::atan2(x_ECI.y(), x_ECI.x());
    ASSERT_LT(circle_distance(ra, earth_rotation_angle(ut1)), tol) << t.to_utc_iso();
  }
  // Near J2000 the pole is within 0.1″ of GCRS z, so the agreement is to the CIO locator s.
  const Jd j2000 = julian_date(2000, 1, 1, 12, 0, 0.0);
  const Instant t = Instant::from_utc(2000, 1, 1, 12, 0, 0.0);
  const Eigen::Vector3d x_ECI = ecr_to_eci(t, Eigen::Vector3d::UnitX());
  EXPECT_LT(circle_distance(std::atan2(x_ECI.y(), x_ECI.x()), earth_rotation_angle(j2000)), 0.05 * kArcsec);
  // A 1 s error in UT1 would be 15″; the CIO and the ERA formula must agree far better.
}

TEST(EarthFrames, AgreesWithTheEquinoxBasedRoute) {
  // Equinox-based: v_TOD = NPB · v_GCRS (true equator and equinox of date), and the Greenwich
  // meridian lies at the Greenwich apparent sidereal time from the equinox. TT and UT1 are built
  // here from the calendar (2017–2026: TAI − UTC = 37 s, TT = UTC + 69.184 s, UT1 = UTC).
  Rng rng(7104);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 2017, 2026);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const Jd ut1 = julian_date(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const Jd tt{ut1.midnight, ut1.fraction + 69.184 / kDay};
    double npb[3][3];
    eraPnm06a(tt.midnight, tt.fraction, npb);
    const double gast = eraGst06a(ut1.midnight, ut1.fraction, tt.midnight, tt.fraction);
    const Eigen::Vector3d x_GCRS = ecr_to_eci(t, Eigen::Vector3d::UnitX());
    Eigen::Vector3d x_TOD = Eigen::Vector3d::Zero();
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) x_TOD[r] += npb[r][k] * x_GCRS[k];
    }
    // The only term of the CIO-based matrix that the equinox route leaves out is the TIO locator
    // s′ = −47 µas per century (in the polar-motion matrix even when x_p = y_p = 0).
    const double centuries = (tt.total() - 2451545.0) / 36525.0;
    const double tol = 47e-6 * kArcsec * std::abs(centuries) * 1.01 + 1e-12;
    ASSERT_LT(circle_distance(std::atan2(x_TOD.y(), x_TOD.x()), gast), tol) << t.to_utc_iso();
    ASSERT_LT(std::abs(x_TOD.z()), 1e-12);  // on the true equator
    // The pole of ECR is the true pole of date.
    const Eigen::Vector3d z_GCRS = ecr_to_eci(t, Eigen::Vector3d::UnitZ());
    Eigen::Vector3d z_TOD = Eigen::Vector3d::Zero();
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) z_TOD[r] += npb[r][k] * z_GCRS[k];
    }
    ASSERT_LT(angle_between(z_TOD, Eigen::Vector3d::UnitZ()), 1e-12);
  }
}

TEST(EarthFrames, PoleFollowsTheIau2006PrecessionPolynomial) {
  // X, Y of the CIP in GCRS (IAU 2006, precession part, arcsec; Capitaine & Wallace 2006):
  //   X = −0.016617 + 2004.191898 T − 0.4297829 T² − 0.19861834 T³
  //   Y = −0.006951 − 0.025896 T − 22.4072747 T² + 0.00190059 T³
  // Nutation adds up to Δψ sin ε ≈ 7″ to X and Δε ≈ 10″ to Y: tolerance 12″. In 2026 X ≈ 525″,
  // so a transposed matrix or a wrong sign is far outside.
  Rng rng(7105);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const JulianDate tt = t.tt();
    const double T = ((tt.jd1 - 2451545.0) + tt.jd2) / 36525.0;
    const double X = (-0.016617 + T * (2004.191898 + T * (-0.4297829 + T * -0.19861834))) * kArcsec;
    const double Y = (-0.006951 + T * (-0.025896 + T * (-22.4072747 + T * 0.00190059))) * kArcsec;
    const Eigen::Vector3d z_ECI = ecr_to_eci(t, Eigen::Vector3d::UnitZ());
    ASSERT_NEAR(z_ECI.x(), X, 12.0 * kArcsec) << t.to_utc_iso();
    ASSERT_NEAR(z_ECI.y(), Y, 12.0 * kArcsec) << t.to_utc_iso();
  }
}

TEST(EarthFrames, Dut1ShiftsTheEarthRotationAngleOnly) {
  Rng rng(7106);
  for (int i = 0; i < 200; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const double dut1 = rng.uniform(-0.9, 0.9);
    // UT1 ahead by dut1 is the Earth dut1 seconds further on; precession in that time is ~1e-12 rad.
    EXPECT_TRUE(SameRotation(q_ECI_ECR_at(t, EarthOrientation{dut1, 0.0, 0.0}), q_ECI_ECR_at(t.plus_seconds(dut1)),
                             1e-11));
    EXPECT_NEAR(error_angle(q_ECI_ECR_at(t, EarthOrientation{dut1, 0.0, 0.0}), q_ECI_ECR_at(t)),
                std::abs(dut1) * kEraRate, 1e-11);
  }
  // The 13.5″ worst case quoted in the header: DUT1 = 0.9 s.
  const Instant t = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  EXPECT_NEAR(error_angle(q_ECI_ECR_at(t, EarthOrientation{0.9, 0.0, 0.0}), q_ECI_ECR_at(t)) / kArcsec, 13.54, 0.01);
}

TEST(EarthFrames, ConstantDut1RepeatsTheLeapSecond) {
  // With UT1 = UTC + constant, the Earth angle follows the UTC clock, which reads 23:59:60.5
  // and then 00:00:00.5 one SI second later: both mean the same UT1, so the same rotation.
  const Instant a = Instant::from_utc_iso("2016-12-31T23:59:60.5Z");
  const Instant b = a.plus_seconds(1.0);
  EXPECT_EQ(b.to_utc_iso(1), "2017-01-01T00:00:00.5Z");
  EXPECT_TRUE(SameRotation(q_ECI_ECR_at(a), q_ECI_ECR_at(b), 1e-10));
  // Supplying the real DUT1 jump (+1 s at the leap second) keeps the rotation smooth.
  const Quaternion before = q_ECI_ECR_at(a, EarthOrientation{-0.4, 0.0, 0.0});
  const Quaternion after = q_ECI_ECR_at(b, EarthOrientation{0.6, 0.0, 0.0});
  EXPECT_NEAR(error_angle(before, after), kEraRate, 1e-11);
}

TEST(EarthFrames, PolarMotionPutsTheCipAtXpMinusYpInItrs) {
  Rng rng(7107);
  for (int i = 0; i < 200; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const EarthOrientation eop{0.0, rng.uniform(-0.6, 0.6) * kArcsec, rng.uniform(-0.6, 0.6) * kArcsec};
    // The CIP does not depend on polar motion; in ITRS it lies at (x_p, −y_p) (IERS Conventions 5.4.1).
    const Eigen::Vector3d cip_ECI = ecr_to_eci(t, Eigen::Vector3d::UnitZ());
    const Eigen::Vector3d cip_ECR(eop.xp, -eop.yp, 1.0);
    EXPECT_LT(angle_between(ecr_to_eci(t, cip_ECR.normalized(), eop), cip_ECI), 1e-12) << i;
    // The whole frame moves by the polar motion angle (plus s′ ≈ 47 µas per century, negligible).
    EXPECT_NEAR(error_angle(q_ECI_ECR_at(t, eop), q_ECI_ECR_at(t)), std::hypot(eop.xp, eop.yp), 1e-11);
  }
}

TEST(EarthFrames, RoundTripsAndVectorHelpersAgree) {
  Rng rng(7108);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const Eigen::Vector3d v_ECR = rng.gaussian(7e6);
    const Eigen::Vector3d v_ECI = ecr_to_eci(t, v_ECR);
    ASSERT_LT((eci_to_ecr(t, v_ECI) - v_ECR).norm(), 1e-15 * 8 * v_ECR.norm()) << i;
    ASSERT_NEAR(v_ECI.norm(), v_ECR.norm(), 1e-15 * 8 * v_ECR.norm());
    const Quaternion q = q_ECI_ECR_at(t);
    ASSERT_LT((rotate(q, v_ECR) - v_ECI).norm(), 1e-15 * 8 * v_ECR.norm()) << i;
    ASSERT_LT((transform(q, v_ECI) - v_ECR).norm(), 1e-15 * 8 * v_ECR.norm()) << i;
  }
}

TEST(EarthFrames, RejectsBadEarthOrientation) {
  const Instant t = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  EXPECT_THROW(q_ECI_ECR_at(t, EarthOrientation{1.0, 0.0, 0.0}), TimeError);
  EXPECT_THROW(q_ECI_ECR_at(t, EarthOrientation{std::nan(""), 0.0, 0.0}), TimeError);
  EXPECT_THROW(q_ECI_ECR_at(t, EarthOrientation{0.0, 0.3, 0.0}), TimeError);  // 0.3 rad: arcsec/rad mix-up
  EXPECT_THROW(q_ECI_ECR_at(t, EarthOrientation{0.0, 0.0, INFINITY}), TimeError);
  EXPECT_THROW(ecr_to_eci(t, Eigen::Vector3d::UnitX(), EarthOrientation{0.0, 2e-5, 0.0}), TimeError);
  EXPECT_NO_THROW(q_ECI_ECR_at(t, EarthOrientation{-0.99, 1e-5, -1e-5}));
}

// =============================================================================================
// Pointing at Earth-fixed targets
// =============================================================================================

// The deck's gimbal with identity mounting: az about x, el about y, boresight z, so the
// boresight in B is R_x(az) R_y(el) e_z = (sin el, −sin az cos el, cos az cos el) (by hand).
Eigen::Vector3d deck_boresight_B(double az, double el) {
  return {std::sin(el), -std::sin(az) * std::cos(el), std::cos(az) * std::cos(el)};
}

TEST(EarthPointing, BodyAlignedWithEcrGivesHandAngles) {
  const Instant t = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  const TwoAxisGimbal gimbal = TwoAxisGimbal::azimuth_elevation(Quaternion::identity());
  const double az = 30.0 * kPi / 180.0, el = 20.0 * kPi / 180.0;
  // Vehicle axes = ECR axes at t, so an ECR direction is also the vehicle-frame direction.
  const GimbalSolution sol =
      solve_gimbal_angles_ecr(gimbal, q_ECI_ECR_at(t), 5.0 * deck_boresight_B(az, el), t);
  ASSERT_EQ(sol.status, GimbalStatus::ok);
  EXPECT_NEAR(sol.angles[0].az, az, 1e-12);
  EXPECT_NEAR(sol.angles[0].el, el, 1e-12);
  // The other branch: (az + π, π − el), wrapped.
  EXPECT_NEAR(sol.angles[1].az, az - kPi, 1e-12);
  EXPECT_NEAR(sol.angles[1].el, kPi - el, 1e-12);
  // With identity attitude instead, the same ECR direction is a different body direction.
  const GimbalSolution other = solve_gimbal_angles_ecr(gimbal, Quaternion::identity(), deck_boresight_B(az, el), t);
  EXPECT_GT(std::abs(other.angles[0].az - az), 1e-3);
}

TEST(EarthPointing, BothSolutionsPutTheBoresightOnTheEcrTarget) {
  Rng rng(7201);
  for (int i = 0; i < kRandomTrials; ++i) {
    const Civil c = random_civil(rng, 1972, 2100);
    const Instant t = Instant::from_utc(c.y, c.mo, c.d, c.h, c.mi, c.s);
    const Quaternion q_ECI_B = rng.rotation();
    const TwoAxisGimbal gimbal = TwoAxisGimbal::azimuth_elevation(rng.rotation());
    const Eigen::Vector3d target_ECR = rng.unit_vector() * std::pow(10.0, rng.uniform(-3, 8));
    const GimbalSolution sol = solve_gimbal_angles_ecr(gimbal, q_ECI_B, target_ECR, t);
    ASSERT_TRUE(sol.reachable());
    for (const GimbalAngles& a : sol.angles) {
      // Forward chain to ECI, then to ECR with the frame rotation, then compare directions.
      const Eigen::Vector3d b_ECR = eci_to_ecr(t, boresight_I(q_ECI_B, gimbal, a.az, a.el));
      ASSERT_LT(angle_between(b_ECR, target_ECR), 1e-9) << i;
    }
  }
}

TEST(EarthPointing, LineOfSightFromAnOrbitingObserver) {
  const Instant t = Instant::from_utc_iso("2026-03-20T12:00:00Z");
  const Eigen::Vector3d station_ECR(6378137.0, 0.0, 0.0);  // on the equator at Greenwich
  // Directly above the station, 500 km up: the line of sight is straight down.
  const Eigen::Vector3d observer_ECI = ecr_to_eci(t, Eigen::Vector3d(6878137.0, 0.0, 0.0));
  const Eigen::Vector3d los_ECI = line_of_sight_ECI(t, station_ECR, observer_ECI);
  EXPECT_NEAR(los_ECI.norm(), 500000.0, 1e-6);
  EXPECT_LT(angle_between(eci_to_ecr(t, los_ECI), -Eigen::Vector3d::UnitX()), 1e-12);
  EXPECT_THROW(line_of_sight_ECI(t, station_ECR, ecr_to_eci(t, station_ECR)), PointingError);
  EXPECT_THROW(line_of_sight_ECI(t, Eigen::Vector3d(NAN, 0, 0), observer_ECI), PointingError);
  EXPECT_THROW(line_of_sight_ECI(t, station_ECR, Eigen::Vector3d(0, INFINITY, 0)), PointingError);
  // Pointing the deck gimbal (vehicle aligned with ECR) along it: straight down −x is el = −90°.
  const GimbalSolution sol = solve_gimbal_angles(TwoAxisGimbal::azimuth_elevation(Quaternion::identity()),
                                                 q_ECI_ECR_at(t), los_ECI);
  ASSERT_TRUE(sol.reachable());
  EXPECT_NEAR(sol.angles[0].el, -kPi / 2.0, 1e-6);
}

TEST(EarthPointing, RejectsBadTargets) {
  const Instant t = Instant::from_utc_iso("2026-03-20T00:00:00Z");
  const TwoAxisGimbal gimbal = TwoAxisGimbal::azimuth_elevation(Quaternion::identity());
  EXPECT_THROW(solve_gimbal_angles_ecr(gimbal, Quaternion::identity(), Eigen::Vector3d::Zero(), t), PointingError);
  EXPECT_THROW(solve_gimbal_angles_ecr(gimbal, Quaternion::identity(), Eigen::Vector3d(NAN, 1, 0), t), PointingError);
  EXPECT_THROW(solve_gimbal_angles_ecr(gimbal, Quaternion::from_xyzw(0, 0, 0, 0), Eigen::Vector3d::UnitX(), t),
               QuaternionError);
}

}  // namespace
}  // namespace hamilton::sky
