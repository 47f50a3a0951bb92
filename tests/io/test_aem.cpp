// CCSDS AEM writer/reader: the quaternion mapping pinned against the standard's own example
// (504.0-B-2 annex F2.2, a +90° turn about Z) with hand-written files, round trips over every
// direction/order/frame-role combination, leap-second epochs, and bad input reported at FILE:LINE.
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/io/aem.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "testing/random.hpp"

namespace hamilton::io {
namespace {

using testing::Rng;
using testing::SameRotation;

constexpr const char* kEpoch = "2026-03-20T00:00:00Z";
const double kS = std::sqrt(0.5);

// The standard's example: frame B is frame A turned +90° about Z, so B's X axis is A's Y axis,
// and the vector with A-coordinates [1, 0, 0] has B-coordinates [0, −1, 0].
void ExpectBodyIsInertialTurned90AboutZ(const Quaternion& q_I_B) {
  const Eigen::Vector3d x_body_in_inertial = rotate(q_I_B, Eigen::Vector3d::UnitX());
  EXPECT_TRUE(x_body_in_inertial.isApprox(Eigen::Vector3d(0, 1, 0), 1e-12)) << x_body_in_inertial.transpose();
  const Eigen::Vector3d v_B = transform(q_I_B, Eigen::Vector3d(1, 0, 0));
  EXPECT_TRUE(v_B.isApprox(Eigen::Vector3d(0, -1, 0), 1e-12)) << v_B.transpose();
}

std::string Header(const char* version) {
  return std::string("CCSDS_AEM_VERS = ") + version + "\nCREATION_DATE = 2026-03-20T00:00:00\nORIGINATOR = TEST\n";
}

// ------------------------------------------------------------------------------------------------
// Time tags
// ------------------------------------------------------------------------------------------------

TEST(CcsdsTime, LeapSecondDayIs86401Seconds) {
  // 2016-12-31 ended with a leap second (TAI − UTC went from 36 s to 37 s).
  const auto a = ccsds::parse_time("2016-12-31T00:00:00Z");
  const auto b = ccsds::parse_time("2017-01-01T00:00:00Z");
  EXPECT_NEAR(ccsds::seconds_between(a, b), 86401.0, 1e-9);
  const auto c = ccsds::parse_time("2017-01-01T00:00:00");
  const auto d = ccsds::parse_time("2017-01-02T00:00:00");
  EXPECT_NEAR(ccsds::seconds_between(c, d), 86400.0, 1e-9);
}

TEST(CcsdsTime, FormatsTheLeapSecondAs60) {
  const auto t0 = ccsds::parse_time("2016-12-31T23:59:58Z");
  EXPECT_EQ(ccsds::format_utc(t0, 3), "2016-12-31T23:59:58.000");
  EXPECT_EQ(ccsds::format_utc(ccsds::add_seconds(t0, 1.0), 3), "2016-12-31T23:59:59.000");
  EXPECT_EQ(ccsds::format_utc(ccsds::add_seconds(t0, 2.0), 3), "2016-12-31T23:59:60.000");
  EXPECT_EQ(ccsds::format_utc(ccsds::add_seconds(t0, 2.5), 3), "2016-12-31T23:59:60.500");
  EXPECT_EQ(ccsds::format_utc(ccsds::add_seconds(t0, 3.0), 3), "2017-01-01T00:00:00.000");
  EXPECT_EQ(ccsds::format_utc(ccsds::add_seconds(t0, 3.0), 0), "2017-01-01T00:00:00");
  // A day without a leap second has no :60, so the same offsets roll over a second earlier.
  const auto n0 = ccsds::parse_time("2017-12-31T23:59:58Z");
  EXPECT_EQ(ccsds::format_utc(ccsds::add_seconds(n0, 2.0), 3), "2018-01-01T00:00:00.000");
}

TEST(CcsdsTime, ParsesBothCodesAndOtherTimeSystems) {
  const auto cal = ccsds::parse_time("2016-12-31T23:59:60.25");
  const auto doy = ccsds::parse_time("2016-366T23:59:60.25Z");
  EXPECT_NEAR(ccsds::seconds_between(cal, doy), 0.0, 1e-9);
  EXPECT_NEAR(ccsds::seconds_between(ccsds::parse_time("2026-01-01T00:00:00"), ccsds::parse_time("2026-079T00:00:00")),
              78 * 86400.0, 1e-9);  // day 79 of 2026 is 20 March
  // From 2017-01-01: TAI = UTC + 37 s, GPS = TAI − 19 s = UTC + 18 s, TT = TAI + 32.184 s.
  const auto utc = ccsds::parse_time("2020-06-01T12:00:00", "UTC");
  EXPECT_NEAR(ccsds::seconds_between(utc, ccsds::parse_time("2020-06-01T12:00:37", "TAI")), 0.0, 1e-9);
  EXPECT_NEAR(ccsds::seconds_between(utc, ccsds::parse_time("2020-06-01T12:00:18", "GPS")), 0.0, 1e-9);
  EXPECT_NEAR(ccsds::seconds_between(utc, ccsds::parse_time("2020-06-01T12:01:09.184", "TT")), 0.0, 1e-9);
}

TEST(CcsdsTime, RejectsMalformedTimes) {
  for (const char* bad : {"2016-12-31", "2016-12-31T23:59", "2016-12-31 23:59:59", "16-12-31T00:00:00",
                          "2016-13-01T00:00:00", "2016-02-30T00:00:00", "2016-367T00:00:00", "2015-366T00:00:00",
                          "2016-12-31T24:00:00", "2016-12-31T23:60:00", "2016-12-30T23:59:60",
                          "2016-12-31T23:59:59.", "2016-12-31T23:59:59.5x", "2016-12-31T23:59:59ZZ",
                          "2016-1-31T00:00:00", "1959-12-31T00:00:00", ""}) {
    EXPECT_THROW(ccsds::parse_time(bad), std::invalid_argument) << bad;
  }
  EXPECT_THROW(ccsds::parse_time("2016-12-31T23:59:60", "TAI"), std::invalid_argument);
  EXPECT_THROW(ccsds::parse_time("2016-12-31T00:00:00Z", "TAI"), std::invalid_argument);
  EXPECT_THROW(ccsds::parse_time("2016-12-31T00:00:00", "TDB"), std::invalid_argument);
}

// ------------------------------------------------------------------------------------------------
// Hand-written files: the mapping against the standard, not against our own writer
// ------------------------------------------------------------------------------------------------

TEST(AemReader, Version2ExampleQuaternionFromInertialToBody) {
  // 504.0-B-2 F2.2: the quaternion "from A to B" of a +90° turn about Z is (0, 0, 0.7071, 0.7071).
  const std::string text = Header("2.0") +
                           "META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = ICRF\n"
                           "REF_FRAME_B = SC_BODY_1\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-03-20T00:00:00\n"
                           "STOP_TIME = 2026-03-20T00:00:10\nATTITUDE_TYPE = QUATERNION\nMETA_STOP\nDATA_START\n"
                           "2026-03-20T00:00:00 0.0 0.0 0.7071067811865476 0.7071067811865476\nDATA_STOP\n";
  const AemMessage msg = parse_aem_string(text, "f22.aem", kEpoch);
  const auto samples = to_q_inertial_body(msg.segments.at(0), "ICRF");
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_EQ(samples[0].t, 0.0);
  ExpectBodyIsInertialTurned90AboutZ(samples[0].q_I_B);
}

TEST(AemReader, Version2BodyAsFrameA) {
  // Body is A, inertial is B: the quaternion from body to inertial carries the body axes onto the
  // inertial axes, a −90° turn about Z: (0, 0, −0.7071, 0.7071). Same physical attitude as above.
  const std::string text = Header("2.0") +
                           "META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = SC_BODY_1\n"
                           "REF_FRAME_B = ICRF\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-03-20T00:00:00\n"
                           "STOP_TIME = 2026-03-20T00:00:10\nATTITUDE_TYPE = QUATERNION\nMETA_STOP\nDATA_START\n"
                           "2026-03-20T00:00:05 0.0 0.0 -0.7071067811865476 0.7071067811865476\nDATA_STOP\n";
  const AemMessage msg = parse_aem_string(text, "bodya.aem", kEpoch);
  const auto samples = to_q_inertial_body(msg.segments.at(0), "icrf");  // names match case-insensitively
  ASSERT_EQ(samples.size(), 1u);
  EXPECT_NEAR(samples[0].t, 5.0, 1e-9);
  ExpectBodyIsInertialTurned90AboutZ(samples[0].q_I_B);
}

TEST(AemReader, Version1AllDirectionOrderAndRoleCombinationsByHand) {
  // Same attitude (body = inertial turned +90° about Z) written the eight AEM 1.0 ways. For each,
  // the stored quaternion is the one "from X to Y" for ATTITUDE_DIR = X2Y, worked out by hand:
  //   from inertial to body: (0, 0, +s, s);  from body to inertial: (0, 0, −s, s).
  struct Case {
    const char* a;
    const char* b;
    const char* dir;
    const char* type;
    const char* data;
  };
  const Case cases[] = {
      {"EME2000", "SC_BODY_1", "A2B", "LAST", "0 0 0.70710678 0.70710678"},    // I→B, QC last
      {"EME2000", "SC_BODY_1", "A2B", "FIRST", "0.70710678 0 0 0.70710678"},   // I→B, QC first
      {"EME2000", "SC_BODY_1", "B2A", "LAST", "0 0 -0.70710678 0.70710678"},   // B→I
      {"EME2000", "SC_BODY_1", "B2A", "FIRST", "0.70710678 0 0 -0.70710678"},  // B→I
      {"SC_BODY_1", "EME2000", "A2B", "LAST", "0 0 -0.70710678 0.70710678"},   // B→I
      {"SC_BODY_1", "EME2000", "A2B", "FIRST", "0.70710678 0 0 -0.70710678"},  // B→I
      {"SC_BODY_1", "EME2000", "B2A", "LAST", "0 0 0.70710678 0.70710678"},    // I→B
      {"SC_BODY_1", "EME2000", "B2A", "FIRST", "0.70710678 -0 -0 0.70710678"}, // I→B, signed zeros
  };
  for (const Case& c : cases) {
    const std::string text = Header("1.0") + "META_START\nOBJECT_NAME = SAT\nOBJECT_ID = 2026-001A\nREF_FRAME_A = " +
                             c.a + "\nREF_FRAME_B = " + c.b + "\nATTITUDE_DIR = " + c.dir +
                             "\nTIME_SYSTEM = UTC\nSTART_TIME = 2026-03-20T00:00:00\nSTOP_TIME = 2026-03-20T00:00:00\n"
                             "ATTITUDE_TYPE = QUATERNION\nQUATERNION_TYPE = " +
                             c.type + "\nMETA_STOP\nDATA_START\n2026-03-20T00:00:00 " + c.data + "\nDATA_STOP\n";
    SCOPED_TRACE(std::string(c.a) + " " + c.b + " " + c.dir + " " + c.type);
    const AemMessage msg = parse_aem_string(text, "v1.aem", kEpoch);
    ExpectBodyIsInertialTurned90AboutZ(to_q_inertial_body(msg.segments.at(0), "EME2000").at(0).q_I_B);
  }
}

TEST(AemWriter, DataLinesMatchHandDerivedValues) {
  // +90° about Z, by hand: (0, 0, sin 45°, cos 45°) = (0, 0, √½, √½).
  const std::vector<AttitudeSample> samples = {{0.0, Quaternion::from_xyzw(0, 0, kS, kS), std::nullopt}};
  AemWriteOptions o;
  o.creation_date = "2026-03-20T00:00:00";
  // AEM 2.0, A = ICRF, B = body: the quaternion from inertial to body, Q1 Q2 Q3 QC.
  std::string text = format_aem(samples, kEpoch, o);
  EXPECT_NE(text.find("\n2026-03-20T00:00:00.000000 0.000000000000000 0.000000000000000 0.707106781186548 "
                      "0.707106781186548\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("REF_FRAME_A = ICRF\nREF_FRAME_B = SC_BODY_1\n"), std::string::npos) << text;
  // AEM 1.0, body as A, B2A (so from inertial B to body A, again +90°), QC first.
  o.version = AemVersion::v1_0;
  o.body_is_frame_a = true;
  o.attitude_dir = AemAttitudeDir::b2a;
  o.quaternion_order = AemQuaternionOrder::scalar_first;
  text = format_aem(samples, kEpoch, o);
  EXPECT_NE(text.find("\n2026-03-20T00:00:00.000000 0.707106781186548 0.000000000000000 0.000000000000000 "
                      "0.707106781186548\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("REF_FRAME_A = SC_BODY_1\nREF_FRAME_B = ICRF\nATTITUDE_DIR = B2A\n"), std::string::npos);
  EXPECT_NE(text.find("QUATERNION_TYPE = FIRST\n"), std::string::npos);
  // AEM 1.0, body as A, A2B: from body to inertial, −90°; QC ≥ 0 keeps Q3 negative.
  o.attitude_dir = AemAttitudeDir::a2b;
  o.quaternion_order = AemQuaternionOrder::scalar_last;
  text = format_aem(samples, kEpoch, o);
  EXPECT_NE(text.find(" 0.000000000000000 0.000000000000000 -0.707106781186548 0.707106781186548\n"),
            std::string::npos)
      << text;
}

// ------------------------------------------------------------------------------------------------
// Round trips
// ------------------------------------------------------------------------------------------------

std::vector<AttitudeSample> TestSeries(unsigned seed) {
  Rng rng(seed);
  std::vector<AttitudeSample> s;
  double t = 0.0;
  auto add = [&](const Quaternion& q) {
    s.push_back({t, q, std::nullopt});
    t += std::round(rng.uniform(0.001, 100.0) * 1e6) / 1e6;  // whole microseconds: printed exactly
  };
  add(Quaternion::identity());
  add(Quaternion::from_xyzw(0, 0, 0, -1));
  add(Quaternion::from_xyzw(1, 0, 0, -0.0));
  add(Quaternion::from_xyzw(0, 0, 1, 0));
  for (double gap : {1e-3, 1e-6}) {
    const Eigen::Vector3d axis = rng.unit_vector();
    add(from_axis_angle(axis, M_PI - gap));
    add(from_axis_angle(axis, -(M_PI - gap)));
  }
  add(from_axis_angle(Eigen::Vector3d(rng.unit_vector()), 1e-154));
  for (int i = 0; i < testing::kRandomTrials; ++i) {
    Quaternion q = rng.rotation();
    if (q.w() > 0 && i % 2 == 0) q = -q;  // negative w on purpose
    add(q);
  }
  return s;
}

struct Combo {
  AemVersion version;
  AemQuaternionOrder order;
  AemAttitudeDir dir;
  bool body_is_a;
};

TEST(AemRoundTrip, EveryCombinationGivesBackTheSameAttitude) {
  std::vector<Combo> combos;
  for (bool body_is_a : {false, true}) {
    combos.push_back({AemVersion::v2_0, AemQuaternionOrder::scalar_last, AemAttitudeDir::a2b, body_is_a});
    for (auto order : {AemQuaternionOrder::scalar_first, AemQuaternionOrder::scalar_last}) {
      for (auto dir : {AemAttitudeDir::a2b, AemAttitudeDir::b2a}) {
        combos.push_back({AemVersion::v1_0, order, dir, body_is_a});
      }
    }
  }
  ASSERT_EQ(combos.size(), 10u);
  unsigned seed = 100;
  for (const Combo& c : combos) {
    SCOPED_TRACE(::testing::Message() << "v" << (c.version == AemVersion::v1_0 ? 1 : 2) << " first="
                                      << (c.order == AemQuaternionOrder::scalar_first) << " b2a="
                                      << (c.dir == AemAttitudeDir::b2a) << " body_is_a=" << c.body_is_a);
    const auto series = TestSeries(seed++);
    AemWriteOptions o;
    o.version = c.version;
    o.quaternion_order = c.order;
    o.attitude_dir = c.dir;
    o.body_is_frame_a = c.body_is_a;
    o.creation_date = "2026-03-21T12:00:00";
    const std::string text = format_aem(series, kEpoch, o);
    const AemMessage msg = parse_aem_string(text, "rt.aem", kEpoch);
    ASSERT_EQ(msg.segments.size(), 1u);
    const AemSegment& seg = msg.segments[0];
    EXPECT_EQ(seg.metadata.ref_frame_a, c.body_is_a ? "SC_BODY_1" : "ICRF");
    EXPECT_EQ(seg.metadata.attitude_dir, c.dir);
    EXPECT_EQ(seg.metadata.quaternion_order, c.order);
    const auto back = to_q_inertial_body(seg, "ICRF");
    ASSERT_EQ(back.size(), series.size());
    double worst = 0.0;
    for (std::size_t i = 0; i < series.size(); ++i) {
      worst = std::max(worst, error_angle(series[i].q_I_B, back[i].q_I_B));
      ASSERT_NEAR(back[i].t, series[i].t, 1e-8) << i;
      // The frame-role helper and the raw record agree with the definition of q_A_B.
      const Quaternion q_A_B = seg.records[i].q_A_B;
      ASSERT_TRUE(SameRotation(c.body_is_a ? q_A_B.conjugate() : q_A_B, series[i].q_I_B, 1e-13)) << i;
    }
    EXPECT_LT(worst, 1e-13);
    EXPECT_EQ(seg.start_t, series.front().t);
    EXPECT_NEAR(seg.stop_t, series.back().t, 1e-8);
  }
}

TEST(AemRoundTrip, EpochsAcrossALeapSecond) {
  std::vector<AttitudeSample> s;
  for (int i = 0; i < 5; ++i) s.push_back({0.5 * i, Quaternion::identity(), std::nullopt});
  AemWriteOptions o;
  o.creation_date = "2017-01-01T00:00:00";
  o.time_fraction_digits = 3;
  const std::string text = format_aem(s, "2016-12-31T23:59:59Z", o);
  for (const char* e : {"2016-12-31T23:59:59.000 ", "2016-12-31T23:59:59.500 ", "2016-12-31T23:59:60.000 ",
                        "2016-12-31T23:59:60.500 ", "2017-01-01T00:00:00.000 "}) {
    EXPECT_NE(text.find(std::string("\n") + e), std::string::npos) << e << "\n" << text;
  }
  const auto back = to_q_inertial_body(parse_aem_string(text, "leap.aem", "2016-12-31T23:59:59Z").segments.at(0), "ICRF");
  ASSERT_EQ(back.size(), 5u);
  for (int i = 0; i < 5; ++i) EXPECT_NEAR(back[static_cast<std::size_t>(i)].t, 0.5 * i, 1e-9);
}

TEST(AemReader, SegmentsCommentsBlankLinesLineEndsAndOptionalKeywords) {
  const std::string text =
      "\r\n  \r\nCCSDS_AEM_VERS = 1.0\r\nCOMMENT made by hand\r\nCOMMENT\r\nCREATION_DATE = 2026-079T00:00:00Z\r\n"
      "ORIGINATOR = NASA/JPL\r\n\r\nMETA_START\r\nCOMMENT first segment\r\nOBJECT_NAME = MARS GLOBAL SURVEYOR\r\n"
      "OBJECT_ID = 1996-062A\r\nCENTER_NAME = mars barycenter\r\nREF_FRAME_A = EME2000\r\nREF_FRAME_B = SC_BODY_1\r\n"
      "ATTITUDE_DIR = a2b\r\nTIME_SYSTEM = utc\r\nSTART_TIME = 2026-03-20T00:00:00\r\n"
      "USEABLE_START_TIME = 2026-03-20T00:00:01\r\nUSEABLE_STOP_TIME = 2026-03-20T00:00:02\r\n"
      "STOP_TIME = 2026-03-20T00:00:03\r\nATTITUDE_TYPE = quaternion\r\nQUATERNION_TYPE = last\r\n"
      "INTERPOLATION_METHOD = hermite\r\nINTERPOLATION_DEGREE = +7\r\nMETA_STOP\r\n\r\nDATA_START\r\n"
      "COMMENT data comment\r\n\r\n2026-03-20T00:00:00 0 0 0 1\r\n  2026-03-20T00:00:03.000\t+0.0  0.0 -0.0 -1.0e0  \r\n"
      "DATA_STOP\r\n\nMETA_START\nOBJECT_NAME = MARS GLOBAL SURVEYOR\nOBJECT_ID = 1996-062A\n"
      "REF_FRAME_A = SC BODY 1\nREF_FRAME_B = EME2000\nATTITUDE_DIR = B2A\nTIME_SYSTEM = TAI\n"
      "START_TIME = 2026-079T00:00:37\nSTOP_TIME = 2026-079T00:01:37\nATTITUDE_TYPE = QUATERNION/DERIVATIVE\n"
      "QUATERNION_TYPE = FIRST\nMETA_STOP\nDATA_START\n"
      "2026-079T00:01:37 0.70710678 0 0 0.70710678 0.1 0.2 0.3 0.4\nDATA_STOP";  // no final newline
  const AemMessage msg = parse_aem_string(text, "multi.aem", kEpoch);
  EXPECT_EQ(msg.header.version, AemVersion::v1_0);
  ASSERT_EQ(msg.header.comments.size(), 2u);
  EXPECT_EQ(msg.header.comments[0], "made by hand");
  EXPECT_EQ(msg.header.comments[1], "");
  EXPECT_EQ(msg.header.originator, "NASA/JPL");
  ASSERT_EQ(msg.segments.size(), 2u);
  const AemSegment& s0 = msg.segments[0];
  EXPECT_EQ(s0.meta_line, 9u);
  EXPECT_EQ(s0.metadata.comments, std::vector<std::string>{"first segment"});
  EXPECT_EQ(s0.metadata.object_name, "MARS GLOBAL SURVEYOR");
  EXPECT_EQ(s0.metadata.interpolation_degree, 7);
  EXPECT_NEAR(*s0.useable_start_t, 1.0, 1e-9);
  EXPECT_NEAR(*s0.useable_stop_t, 2.0, 1e-9);
  EXPECT_EQ(s0.data_comments, std::vector<std::string>{"data comment"});
  ASSERT_EQ(s0.records.size(), 2u);
  EXPECT_EQ(s0.records[1].line, 32u);
  EXPECT_NEAR(s0.records[1].t, 3.0, 1e-9);
  EXPECT_TRUE(SameRotation(s0.records[1].q_A_B, Quaternion::identity(), 0.0));
  // Second segment: TAI time tags (TAI = UTC + 37 s), body as A named with blanks for '_',
  // B2A + FIRST + derivative columns kept raw.
  const AemSegment& s1 = msg.segments[1];
  EXPECT_NEAR(s1.start_t, 0.0, 1e-9);
  ASSERT_EQ(s1.records.size(), 1u);
  EXPECT_NEAR(s1.records[0].t, 60.0, 1e-9);
  EXPECT_EQ(s1.records[0].extra_count, 4);
  EXPECT_EQ(s1.records[0].extra[3], 0.4);
  // File: from EME2000 (B) to body (A) = +90° about Z (hand value), i.e. q_I_B of the F2.2 example.
  ExpectBodyIsInertialTurned90AboutZ(to_q_inertial_body(s1, "EME2000").at(0).q_I_B);
  EXPECT_THROW(to_q_inertial_body(s1, "ICRF"), InputError);
}

TEST(AemFile, WritesAtomicallyAndReadsBack) {
  const auto dir = std::filesystem::temp_directory_path() / ("hamilton_aem_test_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const auto path = dir / "out.aem";
  const auto series = TestSeries(7);
  AemWriteOptions o;
  o.creation_date = "2026-03-20T00:00:00";
  write_aem_file(path, series, kEpoch, o);
  const auto back = to_q_inertial_body(read_aem(path, kEpoch).segments.at(0), "ICRF");
  ASSERT_EQ(back.size(), series.size());
  for (std::size_t i = 0; i < back.size(); ++i) ASSERT_TRUE(SameRotation(back[i].q_I_B, series[i].q_I_B, 1e-13));
  // Bad arguments: nothing is written and the existing file stays as it was.
  const auto before = std::filesystem::file_size(path);
  std::vector<AttitudeSample> bad = series;
  bad[3].t = bad[2].t;
  EXPECT_THROW(write_aem_file(path, bad, kEpoch, o), std::invalid_argument);
  EXPECT_EQ(std::filesystem::file_size(path), before);
  // No temporary left behind.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    (void)e;
    ++files;
  }
  EXPECT_EQ(files, 1);
  // Unwritable location → InputError naming the file.
  try {
    write_aem_file(dir / "missing" / "x.aem", series, kEpoch, o);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), (dir / "missing" / "x.aem").string());
    EXPECT_EQ(e.line(), 0u);
  }
  EXPECT_THROW(read_aem(dir / "nope.aem", kEpoch), InputError);
  std::filesystem::remove_all(dir);
}

// ------------------------------------------------------------------------------------------------
// Bad input: FILE:LINE and a message that says what is wrong
// ------------------------------------------------------------------------------------------------

// A valid AEM 2.0 file, one item per line so that tests can aim at line numbers:
//  1 CCSDS_AEM_VERS   5 OBJECT_NAME   9 TIME_SYSTEM  13 META_STOP   16 second data line
//  2 CREATION_DATE    6 OBJECT_ID    10 START_TIME   14 DATA_START  17 DATA_STOP
//  3 ORIGINATOR       7 REF_FRAME_A  11 STOP_TIME    15 first data line
//  4 META_START       8 REF_FRAME_B  12 ATTITUDE_TYPE
std::vector<std::string> GoodLines() {
  return {"CCSDS_AEM_VERS = 2.0",
          "CREATION_DATE = 2026-03-20T00:00:00",
          "ORIGINATOR = TEST",
          "META_START",
          "OBJECT_NAME = SAT",
          "OBJECT_ID = 2026-001A",
          "REF_FRAME_A = ICRF",
          "REF_FRAME_B = SC_BODY_1",
          "TIME_SYSTEM = UTC",
          "START_TIME = 2026-03-20T00:00:00",
          "STOP_TIME = 2026-03-20T00:01:00",
          "ATTITUDE_TYPE = QUATERNION",
          "META_STOP",
          "DATA_START",
          "2026-03-20T00:00:00 0 0 0 1",
          "2026-03-20T00:00:10 0 0 0.6 0.8",
          "DATA_STOP"};
}

std::string Join(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

void ExpectError(const std::string& text, std::size_t line, const std::string& fragment) {
  try {
    parse_aem_string(text, "bad.aem", kEpoch);
    ADD_FAILURE() << "no error; expected line " << line << " '" << fragment << "'\n" << text;
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "bad.aem");
    EXPECT_EQ(e.line(), line) << e.what();
    EXPECT_NE(std::string(e.what()).find(fragment), std::string::npos) << e.what();
    if (line > 0) {
      EXPECT_EQ(std::string(e.what()).rfind("bad.aem:" + std::to_string(line) + ": ", 0), 0u) << e.what();
    }
  }
}

TEST(AemReaderErrors, GoodFileParses) { EXPECT_EQ(parse_aem_string(Join(GoodLines()), "ok", kEpoch).segments.size(), 1u); }

TEST(AemReaderErrors, ReportsFileLineAndCause) {
  struct Case {
    std::size_t line;  // 1-based line to replace (0: insert nothing, use `edit` only)
    std::string replacement;
    std::size_t error_line;
    std::string fragment;
  };
  const Case cases[] = {
      {5, "OBJECT_NAMES = SAT", 5, "OBJECT_NAMES: not an AEM 2.0 metadata keyword"},
      {8, "ATTITUDE_DIR = A2B", 8, "AEM 2.0 removed it"},
      {12, "QUATERNION_TYPE = LAST", 12, "AEM 2.0 removed it"},
      {3, "ORIGINATR = TEST", 3, "ORIGINATR: not an AEM 2.0 header keyword"},
      {3, "ORIGINATOR =", 3, "ORIGINATOR: empty value"},
      {6, "object_id = X", 6, "is not a keyword"},
      {6, "OBJECT_NAME = OTHER", 6, "OBJECT_NAME: duplicate keyword"},
      {6, "", 12, "lacks the mandatory OBJECT_ID"},
      {11, "", 12, "lacks the mandatory STOP_TIME"},
      {2, "", 3, "lacks the mandatory CREATION_DATE"},
      {1, "CCSDS_AEM_VERS = 3.0", 1, "unsupported version"},
      {1, "CCSDS_OEM_VERS = 2.0", 1, "must be CCSDS_AEM_VERS"},
      {16, "2026-03-20T00:00:10 0 0 0.6 0.7", 16, "quaternion norm"},
      {16, "2026-03-20T00:00:00 0 0 0.6 0.8", 16, "not after the previous"},
      {16, "2026-03-19T23:59:59 0 0 0.6 0.8", 16, "not after the previous"},
      {16, "2026-03-20T00:00:10 0 0 0.6", 16, "needs 5 fields (EPOCH Q1 Q2 Q3 QC), found 4"},
      {16, "2026-03-20T00:00:10 0 0 0.6 0.8 0", 16, "found 6"},
      {16, "2026-03-20T00:00:10 0 0 x 0.8", 16, "Q3: 'x' is not a finite number"},
      {16, "2026-03-20T00:00:10 0 0 nan 0.8", 16, "Q3: 'nan' is not a finite number"},
      {16, "2026-03-20T00:00:10 0 0 0.6 inf", 16, "QC: 'inf'"},
      {16, "2026-03-20X00:00:10 0 0 0.6 0.8", 16, "EPOCH: bad time"},
      {16, "2026-03-20T00:00:1 0 0 0.6 0.8", 16, "EPOCH: bad time"},
      {16, "2026-03-20T00:01:01 0 0 0.6 0.8", 16, "outside START_TIME..STOP_TIME"},
      {15, "2026-03-19T23:59:59 0 0 0 1", 15, "outside START_TIME..STOP_TIME"},
      {10, "START_TIME = 2026-03-20T00:02:00", 11, "STOP_TIME is before START_TIME"},
      {10, "START_TIME = 2026-03-20T25:00:00", 10, "START_TIME: bad time"},
      {10, "START_TIME = 2026-03-20T23:59:60", 10, "seconds = 60 only in UTC"},
      {9, "TIME_SYSTEM = TDB", 9, "TIME_SYSTEM: 'TDB' is not supported"},
      {12, "ATTITUDE_TYPE = EULER_ANGLE", 12, "not supported here"},
      {12, "ATTITUDE_TYPE = QUATERNION/RATE", 12, "not an AEM 2.0 attitude type"},
      {8, "REF_FRAME_B = icrf", 8, "the same frame as REF_FRAME_A"},
      {16, "COMMENT between data lines", 16, "COMMENT is not allowed between data lines"},
      {6, "COMMENT late", 6, "COMMENT is allowed in metadata only before the first keyword"},
      {16, "OBJECT_NAME = X", 16, "keyword inside a data block"},
      {17, "", 0, "missing DATA_STOP"},
      {14, "DATA_BEGIN", 14, "expected DATA_START"},
      {13, "META_END", 13, "expected a metadata keyword or META_STOP"},
      {2, "CREATION_DATE = yesterday", 2, "CREATION_DATE: bad time"},
      {16, std::string("2026-03-20T00:00:10 0 0 0.6\x01 0.8"), 16, "byte 0x01 is not printable ASCII"},
      {16, std::string("2026-03-20T00:00:10 0 0 0.6 0.8 ") + std::string(300, '0'), 16, "longer than 254"},
  };
  for (const Case& c : cases) {
    auto lines = GoodLines();
    if (c.replacement.empty()) {
      lines.erase(lines.begin() + static_cast<long>(c.line) - 1);
    } else {
      lines[c.line - 1] = c.replacement;
    }
    SCOPED_TRACE(c.replacement.empty() ? "delete line " + std::to_string(c.line) : c.replacement.substr(0, 60));
    // Deleting DATA_STOP leaves the block open at EOF: reported at the last line read.
    ExpectError(Join(lines), c.error_line == 0 ? lines.size() : c.error_line, c.fragment);
  }
}

TEST(AemReaderErrors, StructuralProblems) {
  ExpectError("", 0, "empty file");
  ExpectError("\n  \n", 0, "empty file");
  ExpectError(Header("2.0"), 3, "expected META_START");
  ExpectError(Header("2.0") + "COMMENT too late\n", 4, "right after CCSDS_AEM_VERS");
  ExpectError(Join(GoodLines()) + "COMMENT trailing\n", 18, "COMMENT is not allowed after DATA_STOP");
  ExpectError(Join(GoodLines()) + "garbage\n", 18, "expected META_START or the end of the file");
  auto lines = GoodLines();
  lines.erase(lines.begin() + 14, lines.begin() + 16);  // no data lines
  ExpectError(Join(lines), 15, "no data lines");
  // AEM 1.0 needs ATTITUDE_DIR and QUATERNION_TYPE.
  lines = GoodLines();
  lines[0] = "CCSDS_AEM_VERS = 1.0";
  ExpectError(Join(lines), 13, "lacks the mandatory ATTITUDE_DIR");
  lines.insert(lines.begin() + 8, "ATTITUDE_DIR = UP");
  ExpectError(Join(lines), 9, "neither A2B nor B2A");
  lines[8] = "ATTITUDE_DIR = B2A";
  ExpectError(Join(lines), 14, "lacks the mandatory QUATERNION_TYPE");
  lines.insert(lines.begin() + 13, "QUATERNION_TYPE = MIDDLE");
  ExpectError(Join(lines), 14, "neither FIRST nor LAST");
  lines[13] = "QUATERNION_TYPE = FIRST";
  EXPECT_NO_THROW(parse_aem_string(Join(lines), "v1", kEpoch));
  lines.insert(lines.begin() + 3, "MESSAGE_ID = 12");
  ExpectError(Join(lines), 4, "MESSAGE_ID: not an AEM 1.0 header keyword");
  // Unit tolerance is an option.
  lines = GoodLines();
  lines[15] = "2026-03-20T00:00:10 0 0 0.6 0.8001";
  EXPECT_NO_THROW(parse_aem_string(Join(lines), "tol", kEpoch, AemReadOptions{1e-3}));
  ExpectError(Join(lines), 16, "quaternion norm");
  // A bad reference epoch is the caller's mistake, not the file's.
  EXPECT_THROW(parse_aem_string(Join(GoodLines()), "x", "not a time"), std::invalid_argument);
}

TEST(AemWriterErrors, RejectsBadArguments) {
  const std::vector<AttitudeSample> one = {{0.0, Quaternion::identity(), std::nullopt}};
  AemWriteOptions o;
  o.creation_date = "2026-03-20T00:00:00";
  EXPECT_NO_THROW(format_aem(one, kEpoch, o));
  auto expect_bad = [&](const std::vector<AttitudeSample>& s, const AemWriteOptions& opt) {
    EXPECT_THROW(format_aem(s, kEpoch, opt), std::invalid_argument);
  };
  expect_bad({}, o);
  AemWriteOptions b = o;
  b.attitude_dir = AemAttitudeDir::b2a;  // not in 2.0
  expect_bad(one, b);
  b = o;
  b.quaternion_order = AemQuaternionOrder::scalar_first;
  expect_bad(one, b);
  b = o;
  b.object_name = "Mixed Case";
  expect_bad(one, b);
  b = o;
  b.body_frame = "ICRF";
  expect_bad(one, b);
  b = o;
  b.interpolation_method = "LAGRANGE";  // without degree
  expect_bad(one, b);
  b = o;
  b.start_t = 1.0;  // after the only sample
  expect_bad(one, b);
  b = o;
  b.creation_date = "2026-03-20";
  expect_bad(one, b);
  expect_bad({{0.0, Quaternion::from_xyzw(0, 0, 0, 2), std::nullopt}}, o);
  expect_bad({{0.0, Quaternion::identity(), std::nullopt}, {0.0000001, Quaternion::identity(), std::nullopt}}, o);
  expect_bad({{std::nan(""), Quaternion::identity(), std::nullopt}}, o);
  EXPECT_THROW(format_aem(one, "2026-03-20", o), std::invalid_argument);
}

}  // namespace
}  // namespace hamilton::io
