// Tests of the sensor simulator against theory and independent computations: exact kinematics
// (closed-form torque-free motion of an axisymmetric body, Kepler's circular orbit), the exact
// discrete noise statistics of the gyro model, the star-tracker geometry by brute force over the
// catalog, a low-precision solar ephemeris for the Sun exclusion, and byte-level determinism.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/sky/catalog.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/sim/simulate.hpp>
#include <hamilton/estimation/models.hpp>

#include "testing/synthetic_catalog.hpp"
#include "testing/random.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

namespace hamilton::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kArcsec = kDeg / 3600.0;

// ---------------------------------------------------------------------------------------------
// Helpers
// ---------------------------------------------------------------------------------------------

const sky::Catalog& synthetic_catalog() {
  static const sky::Catalog catalog = testing::make_synthetic_catalog(20240601);
  return catalog;
}

const sky::CatalogStar& star_by_id(const std::string& id) {
  return synthetic_catalog().stars().at(std::stoul(id) - 1);
}

// A scenario with noise-free sensors.
Scenario quiet(Scenario s) {
  s.gyro.arw = s.gyro.rrw = s.gyro.bias_sigma = 0.0;
  s.gyro.initial_bias_G.reset();
  for (TrackerSimulation& t : s.trackers) t.false_star_fraction = 0.0;
  return s;
}

struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& tag) {
    path = std::filesystem::temp_directory_path() /
           ("hamilton_sim_" + tag + "_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
};

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Angle between two directions, accurate also when small.
double angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

double sample_mean(const std::vector<double>& x) {
  double s = 0;
  for (double v : x) s += v;
  return s / static_cast<double>(x.size());
}
double sample_variance(const std::vector<double>& x) {
  const double m = sample_mean(x);
  double s = 0;
  for (double v : x) s += (v - m) * (v - m);
  return s / static_cast<double>(x.size() - 1);
}

// Low-precision Sun (Astronomical Almanac, "Low precision formulas for the Sun", ~0.01°),
// referred to the J2000 equinox by removing the general precession in longitude.
Eigen::Vector3d almanac_sun_J2000(double jd_tt) {
  const double n = jd_tt - 2451545.0;
  const double L = 280.460 + 0.9856474 * n;
  const double g = (357.528 + 0.9856003 * n) * kDeg;
  const double precession = 1.396971 * n / 36525.0;  // degrees of general precession since J2000
  const double lambda = (L + 1.915 * std::sin(g) + 0.020 * std::sin(2 * g) - precession) * kDeg;
  const double eps = 23.439291 * kDeg;
  return {std::cos(lambda), std::cos(eps) * std::sin(lambda), std::sin(eps) * std::sin(lambda)};
}

// Independent circular-orbit position from the elements (not via orbit_state).
Eigen::Vector3d kepler_position(const OrbitModel& o, double t) {
  const double a = 6378137.0 + o.altitude_m;
  const double u = o.arg_latitude_rad + std::sqrt(3.986004418e14 / (a * a * a)) * t;
  // R3(−Ω) R1(−i) [cos u, sin u, 0]
  const Eigen::Vector3d in_plane(a * std::cos(u), a * std::sin(u), 0.0);
  const Eigen::Matrix3d R1 = Eigen::AngleAxisd(o.inclination_rad, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d R3 = Eigen::AngleAxisd(o.raan_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return R3 * R1 * in_plane;
}

Scenario base_scenario(MotionKind kind) {
  Scenario s;
  s.name = "test";
  s.duration = 120.0;
  s.attitude.kind = kind;
  s.orbit.altitude_m = 500e3;
  s.gyro.rate_hz = 10.0;
  TrackerSimulation t;
  t.id = "st1";
  t.fov_half_angle = 10 * kDeg;
  t.max_magnitude = 6.0;
  t.max_stars = 8;
  t.rate_hz = 1.0;
  t.sigma = 5 * kArcsec;
  s.trackers.push_back(t);
  return s;
}

// Propagates the truth's first attitude with the simulated (noise-free) gyro, through the core's
// coning integrator, and returns the largest error angle against the truth over the run.
double max_integration_error(const SimulatedDataset& d, const Quaternion& q_B_G) {
  Quaternion q = d.truth.front().q_I_B;
  double worst = 0.0;
  std::optional<RateSample> previous;
  for (std::size_t k = 1; k < d.gyro.size(); ++k) {
    const RateSample s{rotate(q_B_G, d.gyro[k].omega_G), d.gyro[k].t - d.gyro[k - 1].t};
    q = integrate(q, std::span<const RateSample>(&s, 1), previous);
    previous = s;
    worst = std::max(worst, error_angle(q, d.truth[k].q_I_B));
  }
  return worst;
}

// ---------------------------------------------------------------------------------------------
// Scenarios
// ---------------------------------------------------------------------------------------------

TEST(SimulateScenario, BuiltinsAreValidAndRoundTripThroughJson) {
  const std::vector<std::string> names = builtin_scenario_names();
  ASSERT_EQ(names.front(), "default");
  for (const char* expected : {"inertial-hold", "spin", "nadir-leo", "slew", "tumble", "false-stars", "full-day"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  }
  for (const std::string& name : names) {
    SCOPED_TRACE(name);
    const Scenario s = builtin_scenario(name);
    EXPECT_NO_THROW(validate_scenario(s));
    EXPECT_FALSE(builtin_scenario_description(name).empty());
    const Scenario r = parse_scenario(format_scenario(s), name + ".json");
    EXPECT_EQ(r.name, s.name);
    EXPECT_EQ(r.epoch, s.epoch);
    EXPECT_EQ(r.duration, s.duration);
    EXPECT_EQ(r.attitude.kind, s.attitude.kind);
    EXPECT_EQ(r.attitude.slews.size(), s.attitude.slews.size());
    EXPECT_NEAR(r.orbit.inclination_rad, s.orbit.inclination_rad, 1e-14);
    EXPECT_TRUE(testing::SameRotation(r.attitude.q0_I_B, s.attitude.q0_I_B, 1e-14));
    EXPECT_EQ(r.gyro.arw, s.gyro.arw);
    ASSERT_EQ(r.trackers.size(), s.trackers.size());
    for (std::size_t i = 0; i < s.trackers.size(); ++i) {
      EXPECT_EQ(r.trackers[i].id, s.trackers[i].id);
      EXPECT_NEAR(r.trackers[i].sigma, s.trackers[i].sigma, 1e-18);
      EXPECT_NEAR(r.trackers[i].fov_half_angle, s.trackers[i].fov_half_angle, 1e-15);
      EXPECT_TRUE(testing::SameRotation(r.trackers[i].q_B_S, s.trackers[i].q_B_S, 1e-14));
    }
    // Default: a short nadir case with two trackers (what `hamilton demo` runs).
    if (name == "default") {
      EXPECT_EQ(s.attitude.kind, MotionKind::nadir);
      EXPECT_GE(s.duration, 600.0);
      EXPECT_LE(s.duration, 1800.0);
      EXPECT_EQ(s.trackers.size(), 2u);
    }
  }
  EXPECT_THROW(builtin_scenario("no-such"), std::invalid_argument);
}

TEST(SimulateScenario, ParsesAFullDocument) {
  const std::string text = R"({
  "name": "custom",
  "epoch": "2025-06-21T12:00:00.5Z",
  "duration": 100,
  "orbit": {"altitude_m": 700000, "inclination_deg": 51.6, "raan_deg": 10, "arg_latitude_deg": 5},
  "attitude": {"type": "slews", "q_I_B": [0, 0, 0, 1],
               "slews": [{"start": 10, "duration": 20, "axis_B": [0, 0, 2], "angle_deg": 45}]},
  "gyro": {"rate_hz": 50, "arw": 1e-6, "rrw": 1e-9, "bias_sigma": 1e-5, "initial_bias": [1e-5, 0, -1e-5],
           "scale_factor": [1e-4, 0, 0], "misalignment": [[0, 1e-4, 0], [0, 0, 0], [0, 0, 0]],
           "quantum": 1e-7, "saturation": 0.5, "q_body_sensor": [0, 0, 0.7071067811865476, 0.7071067811865476]},
  "star_trackers": [{"id": "A", "sigma_arcsec": 3, "fov_half_angle_deg": 8, "max_magnitude": 5.5,
                     "max_stars": 6, "rate_hz": 4, "time_offset": 0.1, "false_star_fraction": 0.01,
                     "sun_exclusion_deg": 40, "earth_exclusion_deg": 15, "sigma_reference_magnitude": 4}]
})";
  const Scenario s = parse_scenario(text, "custom.json");
  EXPECT_EQ(s.name, "custom");
  EXPECT_EQ(s.attitude.kind, MotionKind::slews);
  ASSERT_EQ(s.attitude.slews.size(), 1u);
  EXPECT_EQ(s.attitude.slews[0].axis_B, Eigen::Vector3d::UnitZ());
  EXPECT_DOUBLE_EQ(s.attitude.slews[0].angle, 45 * kDeg);
  EXPECT_DOUBLE_EQ(s.orbit.inclination_rad, 51.6 * kDeg);
  EXPECT_EQ(s.gyro.rate_hz, 50);
  ASSERT_TRUE(s.gyro.initial_bias_G);
  EXPECT_EQ(s.gyro.misalignment(0, 1), 1e-4);
  EXPECT_EQ(*s.gyro.saturation, 0.5);
  EXPECT_DOUBLE_EQ(s.trackers[0].sigma, 3 * kArcsec);
  EXPECT_EQ(s.trackers[0].max_stars, 6u);
  EXPECT_EQ(*s.trackers[0].sigma_reference_magnitude, 4.0);
}

// Each bad document gives an InputError naming the file and the line of the offending value.
TEST(SimulateScenario, StrictErrorsCarryFileAndLine) {
  struct Case {
    const char* text;
    std::size_t line;
    const char* fragment;
  };
  const Case cases[] = {
      {"{\n\"name\": \"x\",\n\"duraton\": 5,\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3, "unknown key"},
      {"{\n\"name\": \"x\",\n\"name\": \"y\"\n}", 3, "duplicate key"},
      {"{\n\"name\": \"x\",\n\"duration\": \"long\",\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3, "expected a number"},
      {"{\n\"name\": \"x\",\n\"duration\": -1,\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3, "duration: must be in"},
      {"{\n\"name\": \"x\"\n}", 1, "missing key 'star_trackers'"},
      {"{\n\"name\": \"x\",\n\"epoch\": \"2026-02-30T00:00:00Z\",\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3, "epoch"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\"},\n {\"id\": \"a\"}]\n}", 4, "duplicate tracker id"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\",\n \"q_body_sensor\": [0, 0, 0, 2]}]\n}", 4, "unit norm"},
      {"{\n\"name\": \"x\",\n\"attitude\": {\"type\": \"wobble\"},\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3,
       "unknown attitude type"},
      {"{\n\"name\": \"x\",\n\"attitude\": {\"type\": \"nadir\",\n \"omega_B\": [0, 0, 0]},\n\"star_trackers\": [{\"id\": "
       "\"a\"}]\n}",
       4, "unknown key"},
      {"{\n\"name\": \"x\",\n\"attitude\": {\"type\": \"slews\", \"slews\": [\n{\"start\": 0, \"duration\": 10, "
       "\"axis_B\": [1, 0, 0], \"angle_deg\": 10},\n{\"start\": 5, \"duration\": 10, \"axis_B\": [1, 0, 0], "
       "\"angle_deg\": 10}]},\n\"star_trackers\": [{\"id\": \"a\"}]\n}",
       5, "before the previous slew ends"},
      {"{\n\"name\": \"x\",\n\"attitude\": {\"type\": \"tumble\", \"omega_B\": [0, 0, 0],\n \"inertia\": [1, 1, 3]},\n"
       "\"star_trackers\": [{\"id\": \"a\"}]\n}",
       4, "triangle inequality"},
      {"{\n\"name\": \"x\",\n\"gyro\": {\"rate_hz\": 10,\n\"misalignment\": [[1, 0, 0], [0, 0, 0], [0, 0, 0]]},\n"
       "\"star_trackers\": [{\"id\": \"a\"}]\n}",
       4, "diagonal"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\", \"max_stars\": 2.5}]\n}", 3, "integer"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a,b\"}]\n}", 3, "tracker id"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [\n", 4, "invalid JSON"},
      {"[1, 2]", 1, "expected a JSON object"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.text);
    try {
      parse_scenario(c.text, "bad.json");
      ADD_FAILURE() << "no error";
    } catch (const InputError& e) {
      EXPECT_EQ(e.file(), "bad.json");
      EXPECT_EQ(e.line(), c.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.fragment), std::string::npos) << e.what();
    }
  }
  EXPECT_THROW(parse_scenario("", "empty.json"), InputError);
  EXPECT_THROW(read_scenario("/nonexistent/scenario.json"), InputError);
}

// ---------------------------------------------------------------------------------------------
// Time, orbit, Sun
// ---------------------------------------------------------------------------------------------

TEST(SimulateEphemeris, EpochToTTAndSunDirectionAgreeWithIndependentFormulas) {
  // J2000.0 is 2000-01-01T12:00:00 TT = 11:58:55.816 UTC (TT − UTC = 64.184 s then).
  const sky::JulianDate j2000 = epoch_tt("2000-01-01T11:58:55.816Z");
  EXPECT_NEAR((j2000.jd1 - 2451545.0) + j2000.jd2, 0.0, 1e-9);
  EXPECT_THROW(epoch_tt("2026-13-01T00:00:00Z"), std::invalid_argument);
  EXPECT_THROW(epoch_tt("2026-01-01 00:00:00Z"), std::invalid_argument);
  EXPECT_THROW(epoch_tt("2025-12-31T23:59:60Z"), std::invalid_argument);  // no leap second then
  EXPECT_NO_THROW(epoch_tt("2016-12-31T23:59:60.5Z"));                     // there was one here

  for (const char* epoch : {"2026-03-20T00:00:00Z", "2026-06-21T06:00:00Z", "2030-11-02T18:30:00Z"}) {
    const sky::JulianDate jd = epoch_tt(epoch);
    const double angle = std::acos(std::clamp(sun_direction_I(jd).dot(almanac_sun_J2000(jd.jd1 + jd.jd2)), -1.0, 1.0));
    EXPECT_LT(angle, 0.03 * kDeg) << epoch;
  }
}

TEST(SimulateEphemeris, CircularOrbitMatchesKepler) {
  OrbitModel o;
  o.altitude_m = 700e3;
  o.inclination_rad = 51.6 * kDeg;
  o.raan_rad = 1.0;
  o.arg_latitude_rad = 0.3;
  const double a = kEarthRadius + o.altitude_m;
  const double period = 2 * std::numbers::pi * std::sqrt(a * a * a / kEarthMu);
  EXPECT_NEAR(orbit_mean_motion(o) * period, 2 * std::numbers::pi, 1e-12);
  for (double t : {0.0, 100.0, 1234.5, period}) {
    const OrbitState s = orbit_state(o, t);
    EXPECT_LT((s.r_I - kepler_position(o, t)).norm(), 1e-6) << t;
    const Eigen::Vector3d v_num = (kepler_position(o, t + 1e-3) - kepler_position(o, t - 1e-3)) / 2e-3;
    EXPECT_LT((s.v_I - v_num).norm(), 1e-3) << t;
  }
  EXPECT_LT((orbit_state(o, period).r_I - orbit_state(o, 0).r_I).norm(), 1e-5);
}

// ---------------------------------------------------------------------------------------------
// Truth trajectories
// ---------------------------------------------------------------------------------------------

TEST(SimulateTruth, NadirLeoPointsBodyZAtTheEarthCentre) {
  const Scenario s = builtin_scenario("nadir-leo");
  const TruthTrajectory truth(s);
  const double n = std::sqrt(kEarthMu / std::pow(kEarthRadius + s.orbit.altitude_m, 3));
  for (double t = 0; t <= s.duration; t += 97.3) {
    const TruthState st = truth.at(t);
    const Eigen::Vector3d r = kepler_position(s.orbit, t);
    const Eigen::Vector3d v = (kepler_position(s.orbit, t + 1e-3) - kepler_position(s.orbit, t - 1e-3)) / 2e-3;
    const Eigen::Vector3d z_I = rotate(st.q_I_B, Eigen::Vector3d::UnitZ().eval());
    const Eigen::Vector3d x_I = rotate(st.q_I_B, Eigen::Vector3d::UnitX().eval());
    EXPECT_LT(angle(z_I, -r), 1e-12) << t;
    EXPECT_LT(angle(x_I, v), 1e-9) << t;
    EXPECT_NEAR(st.omega_B.y(), -n, 1e-15);
    // The rate agrees with the attitude's own change (finite difference of the truth).
    const Eigen::Vector3d w_num = boxminus(truth.at(t + 0.5).q_I_B, truth.at(t - std::min(t, 0.5)).q_I_B) /
                                  (0.5 + std::min(t, 0.5));
    EXPECT_LT((w_num - st.omega_B).norm(), 1e-12) << t;
  }
}

TEST(SimulateTruth, SlewsReachTheirTargetsAtRestWithContinuousRates) {
  const Scenario s = builtin_scenario("slew");
  const TruthTrajectory truth(s);
  Quaternion q_expected = s.attitude.q0_I_B;
  for (const Slew& w : s.attitude.slews) {
    SCOPED_TRACE(w.start);
    EXPECT_TRUE(testing::SameRotation(truth.at(w.start).q_I_B, q_expected, 1e-12));
    q_expected = (q_expected * from_axis_angle(w.axis_B, w.angle)).normalized();
    const TruthState end = truth.at(w.start + w.duration);
    EXPECT_TRUE(testing::SameRotation(end.q_I_B, q_expected, 1e-12));
    EXPECT_EQ(end.omega_B.norm(), 0.0);
    EXPECT_LT(truth.at(w.start + 1e-6).omega_B.norm(), 1e-9);
    EXPECT_LT(truth.at(w.start + w.duration - 1e-6).omega_B.norm(), 1e-9);
    // Peak rate of the versine profile: 2·angle/duration at mid-slew.
    EXPECT_NEAR(truth.at(w.start + w.duration / 2).omega_B.norm(), 2 * w.angle / w.duration, 1e-12);
    // Rate continuity and a bounded acceleration (the peak is 2π·angle/duration²).
    const double a_max = 2 * std::numbers::pi * w.angle / (w.duration * w.duration);
    const double h = 0.05;
    for (double t = w.start - 1.0; t < w.start + w.duration + 1.0; t += h) {
      const Eigen::Vector3d dw = truth.at(t + h).omega_B - truth.at(t).omega_B;
      ASSERT_LE(dw.norm(), a_max * h * (1 + 1e-9)) << t;
    }
    // Holding between slews.
    EXPECT_TRUE(testing::SameRotation(truth.at(w.start + w.duration + 5.0).q_I_B, q_expected, 1e-15));
  }
}

// An axisymmetric body (I1 = I2 = It) has the closed-form motion
//   q_I_B(t) = Exp(ν t Ĥ_I) ⊗ q0 ⊗ Exp(−λ t e3),  ν = |H|/It,  λ = (I3 − It)/It · ω3,
// which the RK4 truth must reproduce; for an asymmetric body H_I and the energy are conserved.
TEST(SimulateTruth, TumbleMatchesClosedFormAndConservesMomentum) {
  Scenario s = base_scenario(MotionKind::tumble);
  s.duration = 300.0;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(1.0, 2.0, -1.0), 0.8);
  s.attitude.omega_B = Eigen::Vector3d(0.03, -0.02, 0.05);
  const double It = 12.0, I3 = 20.0;
  s.attitude.inertia = Eigen::Vector3d(It, It, I3).asDiagonal();
  const TruthTrajectory truth(s);
  const Eigen::Vector3d H_B0 = s.attitude.inertia * s.attitude.omega_B;
  const Eigen::Vector3d H_I = rotate(s.attitude.q0_I_B, H_B0);
  const double nu = H_I.norm() / It;
  const double lambda = (I3 - It) / It * s.attitude.omega_B.z();
  double worst = 0;
  for (double t = 0; t <= s.duration; t += 7.31) {
    const Quaternion expected = Exp(Eigen::Vector3d(nu * t * H_I.normalized())) * s.attitude.q0_I_B *
                                Exp(Eigen::Vector3d(0, 0, -lambda * t));
    worst = std::max(worst, error_angle(truth.at(t).q_I_B, expected));
  }
  EXPECT_LT(worst, 1e-10);

  const Scenario tumble = builtin_scenario("tumble");
  const TruthTrajectory t2(tumble);
  const Eigen::Matrix3d& J = tumble.attitude.inertia;
  const TruthState y0 = t2.at(0);
  const Eigen::Vector3d H0 = rotate(y0.q_I_B, Eigen::Vector3d(J * y0.omega_B));
  const double E0 = y0.omega_B.dot(J * y0.omega_B);
  for (double t = 0; t <= tumble.duration; t += 13.7) {
    const TruthState y = t2.at(t);
    EXPECT_LT((rotate(y.q_I_B, Eigen::Vector3d(J * y.omega_B)) - H0).norm(), 1e-12 * H0.norm()) << t;
    EXPECT_NEAR(y.omega_B.dot(J * y.omega_B), E0, 1e-12 * E0) << t;
  }
}

// ---------------------------------------------------------------------------------------------
// Gyro
// ---------------------------------------------------------------------------------------------

// With the noise switched off the gyro delta-angles integrate back to the truth: exactly for a
// constant rate, to the coning integrator's accuracy otherwise.
TEST(SimulateGyro, NoiseFreeSamplesIntegrateToTheTruth) {
  struct Case {
    const char* name;
    double tolerance;
  };
  // Bounds: constant-rate motions and eigenaxis slews (fixed axis, so no coning) are exact up to
  // rounding over ~10⁴ steps. For the tumble the coning integrator's error grows as h³ per unit
  // time (kinematics.hpp): with h = 0.05 s, |ω| ≈ 0.03 rad/s, |ω̇| ≈ 4e-4 rad/s² over 600 s the
  // estimate h³|ω||ω̇|·T/12 ≈ 1e-10 rad (observed 1.1e-10); the bound leaves a factor 10.
  for (const Case c : {Case{"spin", 1e-12}, Case{"nadir-leo", 1e-12}, Case{"inertial-hold", 1e-15},
                       Case{"slew", 1e-12}, Case{"tumble", 1e-9}}) {
    SCOPED_TRACE(c.name);
    Scenario s = quiet(builtin_scenario(c.name));
    s.duration = std::min(s.duration, 600.0);
    s.trackers.resize(1);
    s.trackers[0].sun_exclusion = s.trackers[0].earth_exclusion = 0;
    const SimulatedDataset d = simulate(s, synthetic_catalog(), 1);
    ASSERT_EQ(d.gyro.size(), d.truth.size());
    EXPECT_LT(max_integration_error(d, s.gyro.q_B_G), c.tolerance);
  }
}

// The samples are mean rates (delta-angle / Δt), not rotation vectors / Δt: for the tumble, the
// sample times Δt equals ∫ω over the interval computed independently by fine quadrature.
TEST(SimulateGyro, SamplesAreMeanRatesOverTheInterval) {
  Scenario s = quiet(builtin_scenario("tumble"));
  s.duration = 20.0;
  s.gyro.q_B_G = from_axis_angle(Eigen::Vector3d(0.3, -1.0, 0.2), 0.9);
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 1);
  const TruthTrajectory truth(s);
  const Eigen::Matrix3d R_G_B = to_rotation_matrix(s.gyro.q_B_G).transpose();
  for (std::size_t k = 1; k < d.gyro.size(); k += 37) {
    const double t0 = d.gyro[k - 1].t, t1 = d.gyro[k].t;
    // Composite Simpson over 40 panels of the true rate.
    const int m = 40;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int i = 0; i <= m; ++i) {
      const double w = (i == 0 || i == m) ? 1.0 : (i % 2 ? 4.0 : 2.0);
      sum += w * truth.at(t0 + (t1 - t0) * i / m).omega_B;
    }
    const Eigen::Vector3d mean_rate_G = R_G_B * (sum / (3.0 * m));
    EXPECT_LT((d.gyro[k].omega_G - mean_rate_G).norm(), 1e-14) << k;
  }
  // The first row carries the instantaneous rate at t = 0.
  EXPECT_LT((d.gyro[0].omega_G - R_G_B * s.attitude.omega_B).norm(), 1e-15);
}

TEST(SimulateGyro, ScaleFactorMisalignmentAndMountingAreApplied) {
  Scenario s = quiet(base_scenario(MotionKind::spin));
  s.attitude.omega_B = Eigen::Vector3d(0.01, -0.02, 0.03);
  s.gyro.q_B_G = from_axis_angle(Eigen::Vector3d(1.0, 1.0, 0.0), 0.5);
  s.gyro.scale_factor = Eigen::Vector3d(1e-3, -2e-3, 5e-4);
  s.gyro.misalignment << 0, 1e-3, -2e-3, 3e-4, 0, 1e-3, -1e-3, 2e-3, 0;
  s.gyro.initial_bias_G = Eigen::Vector3d(1e-5, 2e-5, -3e-5);
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 1);
  const Eigen::Matrix3d K = Eigen::Matrix3d::Identity() + Eigen::Matrix3d(s.gyro.scale_factor.asDiagonal()) + s.gyro.misalignment;
  const Eigen::Vector3d omega_G = transform(s.gyro.q_B_G, s.attitude.omega_B);
  const Eigen::Vector3d expected = K * omega_G + *s.gyro.initial_bias_G;
  // Rounding: the mean rate is (α(t_k) − α(t_{k−1}))/Δt with |α| up to |ω|·120 s.
  for (const GyroSample& g : d.gyro) EXPECT_LT((g.omega_G - expected).norm(), 1e-13);
  // The true bias in truth.csv is the bias in B.
  EXPECT_LT((*d.truth.back().bias_B - rotate(s.gyro.q_B_G, *s.gyro.initial_bias_G)).norm(), 1e-20);
}

// ARW: the mean of white rate noise over Δt has variance σ_v²/Δt and is uncorrelated between
// samples. RRW: bias increments have variance σ_u²Δt; the interval mean of the walk deviates from
// the average of its end values with variance σ_u²Δt/12, independently of the increment.
TEST(SimulateGyro, NoiseHasTheExactDiscreteStatistics) {
  Scenario s = quiet(base_scenario(MotionKind::inertial));
  s.duration = 2000.0;
  s.gyro.rate_hz = 10.0;
  const double dt = 0.1;
  const double arw = 1e-4, rrw = 1e-5;
  for (int mode = 0; mode < 3; ++mode) {
    SCOPED_TRACE(mode);
    s.gyro.arw = mode != 1 ? arw : 0.0;
    s.gyro.rrw = mode != 0 ? rrw : 0.0;
    const SimulatedDataset d = simulate(s, synthetic_catalog(), 100 + mode);
    std::vector<double> e, de, lag_products;
    for (std::size_t k = 1; k < d.gyro.size(); ++k) {
      for (int i = 0; i < 3; ++i) {
        const double b0 = (*d.truth[k - 1].bias_B)[i], b1 = (*d.truth[k].bias_B)[i];
        e.push_back(d.gyro[k].omega_G[i] - 0.5 * (b0 + b1));  // true rate is zero
        de.push_back(b1 - b0);
      }
    }
    const double N = static_cast<double>(e.size());
    const double expected_var = (mode != 1 ? arw * arw / dt : 0.0) + (mode != 0 ? rrw * rrw * dt / 12.0 : 0.0);
    // 4σ bounds: sd of a sample variance is var·sqrt(2/N); of a mean, sqrt(var/N).
    EXPECT_NEAR(sample_variance(e) / expected_var, 1.0, 4 * std::sqrt(2.0 / N));
    EXPECT_NEAR(sample_mean(e), 0.0, 4 * std::sqrt(expected_var / N));
    double lag = 0, cross = 0;
    for (std::size_t j = 3; j < e.size(); ++j) lag += e[j] * e[j - 3];
    for (std::size_t j = 0; j < e.size(); ++j) cross += e[j] * de[j];
    EXPECT_NEAR(lag / (N - 3) / expected_var, 0.0, 4 / std::sqrt(N));
    if (mode != 0) {
      EXPECT_NEAR(sample_variance(de) / (rrw * rrw * dt), 1.0, 4 * std::sqrt(2.0 / N));
      EXPECT_NEAR(cross / N / std::sqrt(expected_var * rrw * rrw * dt), 0.0, 4 / std::sqrt(N));
    } else {
      EXPECT_EQ(sample_variance(de), 0.0);
    }
  }
}

TEST(SimulateGyro, InitialBiasIsDrawnWithBiasSigma) {
  GyroSimulation g;
  g.bias_sigma = 3e-6;
  std::mt19937_64 rng(5);
  std::vector<double> b;
  for (int i = 0; i < 4000; ++i) {
    const GyroSimulator sim(g, rng);
    for (int j = 0; j < 3; ++j) b.push_back(sim.bias_G()[j]);
  }
  EXPECT_NEAR(std::sqrt(sample_variance(b)) / g.bias_sigma, 1.0, 4 * std::sqrt(1.0 / (2.0 * 12000)));
  EXPECT_NEAR(sample_mean(b), 0.0, 4 * g.bias_sigma / std::sqrt(12000.0));
  g.initial_bias_G = Eigen::Vector3d(1, 2, 3);
  EXPECT_EQ(GyroSimulator(g, rng).bias_G(), Eigen::Vector3d(1, 2, 3));
}

TEST(SimulateGyro, QuantizationCarriesTheRemainderSoTheAngleNeverDrifts) {
  GyroSimulation g;
  g.quantum = 1e-6;
  std::mt19937_64 rng(1);
  GyroSimulator sim(g, rng);
  const double dt = 0.1;
  const Eigen::Vector3d w(1.2345678e-4, -3.3333e-5, 7.77e-7);
  Eigen::Vector3d sum_out = Eigen::Vector3d::Zero();
  for (int k = 1; k <= 20000; ++k) {
    const Eigen::Vector3d out = sim.measure(w, dt, rng);
    for (int i = 0; i < 3; ++i) {
      const double counts = out[i] * dt / g.quantum;
      ASSERT_NEAR(counts, std::round(counts), 1e-6);                    // whole quanta
      ASSERT_LE(std::abs(out[i] - w[i]), g.quantum / dt * (1 + 1e-9));  // at most one quantum off
    }
    sum_out += out * dt;
    ASSERT_LE((sum_out - w * dt * k).cwiseAbs().maxCoeff(), 0.5 * g.quantum * (1 + 1e-6)) << k;
  }
}

TEST(SimulateGyro, SaturationClipsEachAxis) {
  GyroSimulation g;
  g.saturation = 0.5;
  std::mt19937_64 rng(1);
  GyroSimulator sim(g, rng);
  const Eigen::Vector3d out = sim.measure(Eigen::Vector3d(2.0, -0.7, 0.25), 0.01, rng);
  EXPECT_EQ(out, Eigen::Vector3d(0.5, -0.5, 0.25));
  EXPECT_EQ(sim.first_sample(Eigen::Vector3d(-3.0, 0.0, 0.5)), Eigen::Vector3d(-0.5, 0.0, 0.5));
  EXPECT_THROW(sim.measure(Eigen::Vector3d::Zero(), 0.0, rng), std::invalid_argument);
}

// ---------------------------------------------------------------------------------------------
// Star trackers
// ---------------------------------------------------------------------------------------------

// A slowly spinning body far from the Earth's shadowing (exclusions wide enough that no star in
// the field can be behind the Earth), so every star choice can be checked by brute force.
Scenario star_scenario() {
  Scenario s = base_scenario(MotionKind::spin);
  s.duration = 200.0;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(0.2, 1.0, -0.4), 2.0);
  s.attitude.omega_B = Eigen::Vector3d(0.01, 0.005, -0.008);
  s.trackers[0].earth_exclusion = 12 * kDeg;
  TrackerSimulation t2 = s.trackers[0];
  t2.id = "st2";
  t2.q_B_S = from_axis_angle(Eigen::Vector3d(1.0, 0.0, 0.0), 1.2);
  t2.rate_hz = 2.0;
  t2.time_offset = 0.25;
  t2.max_stars = 5;
  t2.max_magnitude = 5.0;
  t2.sigma_reference_magnitude = 4.0;
  s.trackers.push_back(t2);
  return s;
}

TEST(SimulateStars, BrightestStarsInTheFieldWithTheRightNoise) {
  const Scenario s = star_scenario();
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 3);
  const TruthTrajectory truth(s);
  ASSERT_GT(d.exposures.size(), 300u);
  double nis_sum = 0;
  std::size_t nis_count = 0;
  for (const StarExposure& e : d.exposures) {
    const TrackerSimulation& tr = s.trackers[e.tracker];
    const Quaternion q_I_B = truth.at(e.t).q_I_B;
    // Brute force: every star brighter than the limit within the field, brightest first.
    sky::ConeQuery q;
    q.center_I = rotate((q_I_B * tr.q_B_S).normalized(), Eigen::Vector3d::UnitZ().eval());
    q.half_angle_rad = tr.fov_half_angle;
    q.max_magnitude = tr.max_magnitude;
    q.max_count = tr.max_stars;
    const std::vector<std::size_t> expected = synthetic_catalog().query_cone_linear(q);
    ASSERT_EQ(e.stars.size(), expected.size()) << e.t;
    ASSERT_LE(e.stars.size(), tr.max_stars);
    for (std::size_t i = 0; i < e.stars.size(); ++i) {
      const StarObservation& o = e.stars[i];
      const sky::CatalogStar& cs = star_by_id(o.star_id);
      EXPECT_EQ(cs.id - 1, expected[i]);
      EXPECT_LE(cs.v_mag, tr.max_magnitude);
      EXPECT_LT((o.r_I - cs.r_I).norm(), 1e-12);
      const Eigen::Vector3d b_true = transform((q_I_B * tr.q_B_S).normalized(), o.r_I);
      EXPECT_GE(b_true.z(), std::cos(tr.fov_half_angle));
      EXPECT_NEAR(o.b_S.norm(), 1.0, 1e-15);
      const double sigma = tr.sigma_reference_magnitude
                               ? tr.sigma * std::pow(10.0, 0.2 * (cs.v_mag - *tr.sigma_reference_magnitude))
                               : tr.sigma;
      EXPECT_NEAR(o.sigma, sigma, 1e-15 * sigma);
      const StarResidual r = star_residual(q_I_B, tr.q_B_S, o);
      nis_sum += r.y.squaredNorm() / (o.sigma * o.sigma);
      ++nis_count;
    }
  }
  // NIS of each star ~ χ²(2): mean 2, variance 4.
  const double mean = nis_sum / static_cast<double>(nis_count);
  EXPECT_NEAR(mean, 2.0, 4 * std::sqrt(4.0 / static_cast<double>(nis_count)));
  EXPECT_GT(nis_count, 1500u);
}

TEST(SimulateStars, FalseStarsAreFlaggedAndInconsistent) {
  Scenario s = star_scenario();
  s.trackers[0].false_star_fraction = 0.2;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 4);
  const TruthTrajectory truth(s);
  std::set<std::pair<std::size_t, std::size_t>> flagged;
  for (const FalseStar& f : d.false_stars) flagged.insert({f.exposure, f.star});
  std::size_t total0 = 0, false0 = 0, far = 0;
  for (std::size_t k = 0; k < d.exposures.size(); ++k) {
    const StarExposure& e = d.exposures[k];
    const TrackerSimulation& tr = s.trackers[e.tracker];
    const Quaternion q_I_S = (truth.at(e.t).q_I_B * tr.q_B_S).normalized();
    for (std::size_t i = 0; i < e.stars.size(); ++i) {
      const bool is_false = flagged.count({k, i}) > 0;
      const double err = std::acos(std::clamp(e.stars[i].b_S.dot(transform(q_I_S, e.stars[i].r_I)), -1.0, 1.0));
      EXPECT_GE(e.stars[i].b_S.z(), std::cos(tr.fov_half_angle) - 1e-15);  // false ones too
      if (e.tracker == 0) {
        ++total0;
        false0 += is_false;
      } else {
        EXPECT_FALSE(is_false);
      }
      if (is_false) {
        far += err > 20 * e.stars[i].sigma;
      } else {
        EXPECT_LT(err, 6 * e.stars[i].sigma);
      }
    }
  }
  const double p = static_cast<double>(false0) / static_cast<double>(total0);
  EXPECT_NEAR(p, 0.2, 4 * std::sqrt(0.2 * 0.8 / static_cast<double>(total0)));
  EXPECT_GT(static_cast<double>(far), 0.95 * static_cast<double>(flagged.size()));
}

// The boresight sweeps through the Sun once per turn; an exposure is excluded exactly when the
// independently computed Sun angle is inside the exclusion cone (and the Earth test likewise).
TEST(SimulateStars, SunAndEarthExclusionHappenAtTheRightGeometry) {
  Scenario s = base_scenario(MotionKind::spin);
  s.duration = 600.0;
  const sky::JulianDate jd = epoch_tt(s.epoch);
  const Eigen::Vector3d sun0 = almanac_sun_J2000(jd.jd1 + jd.jd2);
  // q0 puts +z_B on the Sun; the spin about +x_B turns the boresight once in 600 s.
  const Eigen::Vector3d x = sun0.cross(Eigen::Vector3d::UnitZ()).normalized();
  Eigen::Matrix3d R;
  R.col(0) = x;
  R.col(1) = sun0.cross(x);
  R.col(2) = sun0;
  s.attitude.q0_I_B = from_rotation_matrix(R);
  s.attitude.omega_B = Eigen::Vector3d(2 * std::numbers::pi / 600.0, 0, 0);
  s.trackers[0].sun_exclusion = 30 * kDeg;
  s.trackers[0].earth_exclusion = 10 * kDeg;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 5);
  const TruthTrajectory truth(s);
  std::size_t sun = 0, earth = 0, ok = 0;
  for (const ExposureRecord& r : d.schedule) {
    const Eigen::Vector3d boresight = rotate(truth.at(r.t).q_I_B, Eigen::Vector3d::UnitZ().eval());
    const Eigen::Vector3d pos = kepler_position(s.orbit, r.t);
    const sky::JulianDate jt{jd.jd1, jd.jd2 + r.t / 86400.0};
    const Eigen::Vector3d sun_dir = (almanac_sun_J2000(jt.jd1 + jt.jd2) * kAstronomicalUnit - pos).normalized();
    const double sun_angle = std::acos(std::clamp(boresight.dot(sun_dir), -1.0, 1.0));
    const double limb = std::acos(std::clamp(boresight.dot(-pos.normalized()), -1.0, 1.0)) - std::asin(kEarthRadius / pos.norm());
    EXPECT_NEAR(r.sun_angle, sun_angle, 0.05 * kDeg);
    EXPECT_NEAR(r.earth_limb_angle, limb, 1e-6);
    if (std::abs(sun_angle - 30 * kDeg) < 0.05 * kDeg) continue;  // too close to call
    const bool in_sun = sun_angle < 30 * kDeg;
    EXPECT_EQ(r.status == ExposureStatus::sun_excluded, in_sun) << r.t;
    if (!in_sun) {
      EXPECT_EQ(r.status == ExposureStatus::earth_excluded, limb < 10 * kDeg) << r.t;
    }
    sun += r.status == ExposureStatus::sun_excluded;
    earth += r.status == ExposureStatus::earth_excluded;
    ok += r.status == ExposureStatus::ok;
  }
  // 60° of a 360° sweep is in the Sun cone: t ∈ [0, 50] ∪ [550, 600], 102 of 601 exposures
  // (give or take the ones too close to the boundary to call).
  EXPECT_NEAR(static_cast<double>(sun), 101.0, 3.0);
  EXPECT_GT(earth, 0u);
  EXPECT_GT(ok, 100u);
  // No excluded exposure reaches the dataset.
  for (const StarExposure& e : d.exposures) {
    const auto it = std::find_if(d.schedule.begin(), d.schedule.end(), [&](const ExposureRecord& r) { return r.t == e.t; });
    ASSERT_NE(it, d.schedule.end());
    EXPECT_EQ(it->status, ExposureStatus::ok);
  }
}

TEST(SimulateStars, NadirLookingTrackerIsAlwaysBlockedByTheEarth) {
  Scenario s = quiet(builtin_scenario("default"));
  s.duration = 60.0;
  s.trackers[1].q_B_S = Quaternion::identity();  // +z_S = +z_B = nadir
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 6);
  for (const ExposureRecord& r : d.schedule) {
    EXPECT_EQ(r.status == ExposureStatus::earth_excluded, r.tracker == 1);
    if (r.tracker == 1) {
      EXPECT_NEAR(r.earth_limb_angle, -std::asin(kEarthRadius / (kEarthRadius + 500e3)), 1e-9);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Output
// ---------------------------------------------------------------------------------------------

TEST(SimulateOutput, SameSeedSameBytesAndTheDatasetReadsBack) {
  Scenario s = builtin_scenario("default");
  s.duration = 120.0;
  s.trackers[0].false_star_fraction = 0.05;
  const TempDir a("a"), b("b"), c("c");
  const SimulatedDataset da = simulate(s, synthetic_catalog(), 42);
  write_simulation(a.path, s, da);
  write_simulation(b.path, s, simulate(s, synthetic_catalog(), 42));
  write_simulation(c.path, s, simulate(s, synthetic_catalog(), 43));
  for (const char* f : {"dataset.json", "gyro.csv", "stars.csv", "truth.csv", "false_stars.csv", "outages.csv",
                        "simulation.json"}) {
    SCOPED_TRACE(f);
    ASSERT_TRUE(std::filesystem::exists(a.path / f));
    EXPECT_EQ(slurp(a.path / f), slurp(b.path / f));
  }
  EXPECT_NE(slurp(a.path / "gyro.csv"), slurp(c.path / "gyro.csv"));
  EXPECT_NE(slurp(a.path / "stars.csv"), slurp(c.path / "stars.csv"));

  const io::Dataset r = io::load_dataset(a.path);
  EXPECT_EQ(r.info.name, "default");
  EXPECT_EQ(r.info.trackers.size(), 2u);
  ASSERT_EQ(r.gyro.size(), da.gyro.size());
  EXPECT_EQ(r.gyro.size(), 1201u);
  for (std::size_t k = 0; k < r.gyro.size(); ++k) {
    ASSERT_EQ(r.gyro[k].t, da.gyro[k].t);
    ASSERT_EQ(r.gyro[k].omega_G, da.gyro[k].omega_G);
  }
  ASSERT_EQ(r.truth.size(), da.truth.size());
  for (std::size_t k = 0; k < r.truth.size(); ++k) {
    ASSERT_EQ(r.truth[k].q_I_B, da.truth[k].q_I_B);
    ASSERT_EQ(*r.truth[k].bias_B, *da.truth[k].bias_B);
  }
  ASSERT_EQ(r.exposures.size(), da.exposures.size());
  for (std::size_t k = 0; k < r.exposures.size(); ++k) {
    ASSERT_EQ(r.exposures[k].t, da.exposures[k].t);
    ASSERT_EQ(r.exposures[k].tracker, da.exposures[k].tracker);
    ASSERT_EQ(r.exposures[k].stars.size(), da.exposures[k].stars.size());
    for (std::size_t i = 0; i < r.exposures[k].stars.size(); ++i) {
      ASSERT_EQ(r.exposures[k].stars[i].b_S, da.exposures[k].stars[i].b_S);
      ASSERT_EQ(r.exposures[k].stars[i].star_id, da.exposures[k].stars[i].star_id);
    }
  }
  // false_stars.csv lists exactly the flagged stars.
  std::ifstream in(a.path / "false_stars.csv");
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "t,tracker,index,star_id");
  std::size_t rows = 0;
  while (std::getline(in, line)) ++rows;
  EXPECT_EQ(rows, da.false_stars.size());
  EXPECT_GT(rows, 0u);
  // The recorded scenario in simulation.json reads back as a scenario.
  EXPECT_NE(slurp(a.path / "simulation.json").find("\"seed\": 42"), std::string::npos);
}

TEST(SimulateOutput, RealCatalogDefaultScenario) {
  const std::filesystem::path path = sky::Catalog::default_path();
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "no catalog at " << path << " (scripts/setup.sh fetches it)";
  const sky::Catalog catalog = sky::Catalog::load(path);
  Scenario s = builtin_scenario("default");
  s.duration = 60.0;
  const SimulatedDataset d = simulate(s, catalog, 1);
  std::size_t stars = 0;
  for (const StarExposure& e : d.exposures) stars += e.stars.size();
  EXPECT_EQ(d.exposures.size(), d.schedule.size());  // the default has no outages
  EXPECT_GE(static_cast<double>(stars) / static_cast<double>(d.exposures.size()), 4.0);
}

}  // namespace
}  // namespace hamilton::sim
