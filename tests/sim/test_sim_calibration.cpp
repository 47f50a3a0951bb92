// The simulator's calibration errors (issue 13, item 7) against independent computations: the
// star directions of a latent tracker against the closed-form spin attitude at the true time
// (Eigen's angle-axis, not the core's Exp), the directions of a misaligned tracker against the
// mounting composed as matrices, the gyro samples of the calibration scenario against the true
// mean rate through (I + K), calibration_truth.json against the scenario, and the scenario JSON
// keys with their file and line.
#include <hamilton/core/input_error.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/calibration.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/sim/simulate.hpp>
#include <hamilton/sky/catalog.hpp>

#include "testing/synthetic_catalog.hpp"
#include "testing/random.hpp"
#include "testing/temp_dir.hpp"

#include <Eigen/Geometry>
#include <Eigen/QR>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

namespace hamilton::sim {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kArcsec = kDeg / 3600.0;

const sky::Catalog& synthetic_catalog() {
  static const sky::Catalog catalog = testing::make_synthetic_catalog(20260313);
  return catalog;
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

double angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

Eigen::Matrix3d angle_axis(const Eigen::Vector3d& phi) {
  const double a = phi.norm();
  return a == 0.0 ? Eigen::Matrix3d::Identity() : Eigen::AngleAxisd(a, phi / a).toRotationMatrix();
}

// A noise-free scenario with one tracker of negligible noise (σ = 1e-10 rad) and no exclusions.
Scenario quiet(MotionKind kind) {
  Scenario s;
  s.name = "cal-test";
  s.duration = 60.0;
  s.orbit.altitude_m = 35786e3;  // the Earth's disc small and far from the fields
  s.attitude.kind = kind;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(0.2, -0.7, 0.4), 1.1);
  s.gyro.rate_hz = 10.0;
  TrackerSimulation t;
  t.id = "st1";
  t.q_B_S = from_axis_angle(Eigen::Vector3d(1.0, 2.0, 3.0), 0.7);
  t.sigma = 1e-10;
  t.fov_half_angle = 10 * kDeg;
  t.max_magnitude = 6.0;
  t.max_stars = 8;
  t.rate_hz = 2.0;
  s.trackers.push_back(t);
  return s;
}

// R_I_B of a constant spin, q0 ⊗ Exp(ω t), composed as matrices.
Eigen::Matrix3d spin_attitude(const Scenario& s, double t) {
  return to_rotation_matrix(s.attitude.q0_I_B) * angle_axis(s.attitude.omega_B * t);
}

// ---------------------------------------------------------------------------------------------
// Latency
// ---------------------------------------------------------------------------------------------

// The written t is the true time plus the latency; the stars are those of the attitude at the
// true time (0.55 deg/s × 0.3 s = 10 arcmin away from those at the tag).
TEST(SimulateCalibration, LatencyMakesLateTagsOnStarsOfTheTrueTime) {
  Scenario s = quiet(MotionKind::spin);
  s.attitude.omega_B = Eigen::Vector3d(0.2, -0.1, 0.5) * kDeg;
  const double L = 0.3;
  s.trackers[0].latency = L;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 7);
  ASSERT_GT(d.exposures.size(), 100u);
  const Eigen::Matrix3d R_B_S = to_rotation_matrix(s.trackers[0].q_B_S);
  double worst_true = 0.0, least_shift = 1.0;
  for (const StarExposure& e : d.exposures) {
    const double t_true = e.t - L;
    // The true times are the schedule's, 0, 0.5, 1, …
    ASSERT_NEAR(t_true * 2.0, std::round(t_true * 2.0), 1e-12) << e.t;
    const Eigen::Matrix3d R_S_I_true = (spin_attitude(s, t_true) * R_B_S).transpose();
    const Eigen::Matrix3d R_S_I_tag = (spin_attitude(s, e.t) * R_B_S).transpose();
    double shift = 0.0;
    for (const StarObservation& o : e.stars) {
      worst_true = std::max(worst_true, angle(o.b_S, R_S_I_true * o.r_I));
      shift = std::max(shift, angle(o.b_S, R_S_I_tag * o.r_I));
    }
    least_shift = std::min(least_shift, shift);
  }
  EXPECT_LT(worst_true, 1e-8);
  EXPECT_GT(least_shift, 3e-4);  // every exposure: near the spin axis a star moves less
  // The schedule carries the tags too, in order.
  for (std::size_t i = 0; i < d.schedule.size(); ++i) {
    EXPECT_NEAR((d.schedule[i].t - L) * 2.0, static_cast<double>(i), 1e-9) << i;
  }
  // Declared in dataset.json unless the scenario says otherwise.
  EXPECT_EQ(d.info.trackers[0].latency, L);
  ASSERT_EQ(d.calibration.trackers.size(), 1u);
  EXPECT_EQ(d.calibration.trackers[0].latency, L);
  EXPECT_TRUE(d.calibration.trackers[0].latency_declared);
  s.declare_calibration = false;
  const SimulatedDataset undeclared = simulate(s, synthetic_catalog(), 7);
  EXPECT_EQ(undeclared.info.trackers[0].latency, 0.0);
  EXPECT_FALSE(undeclared.calibration.trackers[0].latency_declared);
  ASSERT_EQ(undeclared.exposures.size(), d.exposures.size());
  EXPECT_EQ(undeclared.exposures.back().t, d.exposures.back().t);
  s.declare_calibration = true;
  EXPECT_EQ(simulate(s, synthetic_catalog(), 7).info.trackers[0].latency, L);
}

// Latency is not time_offset: the same true times with latency 0.25 and time_offset 0 give the
// stars of time_offset 0, tagged 0.25 s late, while time_offset 0.25 moves the exposures.
TEST(SimulateCalibration, LatencyIsNotATimeOffset) {
  Scenario late = quiet(MotionKind::spin);
  late.attitude.omega_B = Eigen::Vector3d(0.0, 0.3, -0.4) * kDeg;
  late.trackers[0].latency = 0.25;
  Scenario offset = late;
  offset.trackers[0].latency = 0.0;
  offset.trackers[0].time_offset = 0.25;
  Scenario plain = late;
  plain.trackers[0].latency = 0.0;
  const SimulatedDataset a = simulate(late, synthetic_catalog(), 3);
  const SimulatedDataset b = simulate(offset, synthetic_catalog(), 3);
  const SimulatedDataset c = simulate(plain, synthetic_catalog(), 3);
  ASSERT_EQ(a.exposures.size(), c.exposures.size());
  for (std::size_t k = 0; k < a.exposures.size(); ++k) {
    EXPECT_NEAR(a.exposures[k].t, c.exposures[k].t + 0.25, 1e-12);
    ASSERT_EQ(a.exposures[k].stars.size(), c.exposures[k].stars.size());
    for (std::size_t i = 0; i < a.exposures[k].stars.size(); ++i) {
      EXPECT_EQ(a.exposures[k].stars[i].b_S, c.exposures[k].stars[i].b_S);
    }
  }
  // With the offset the tags are the same as with the latency, but the stars moved.
  ASSERT_GT(b.exposures.size(), 10u);
  EXPECT_EQ(b.exposures[3].t, a.exposures[3].t);
  EXPECT_GT(angle(b.exposures[3].stars[0].b_S, a.exposures[3].stars[0].b_S), 1e-3);
}

// Trackers of different latencies: exposures come out in the order of their tags (stars.csv's
// order), which here is not the order of their true times.
TEST(SimulateCalibration, ExposuresAreInTheOrderOfTheirTags) {
  Scenario s = quiet(MotionKind::inertial);
  s.duration = 20.0;
  s.gyro.arw = 1e-7;  // dataset.json needs a noisy gyro
  s.trackers[0].rate_hz = 1.0;
  s.trackers[0].latency = 0.7;  // tags 0.7, 1.7, …
  TrackerSimulation b = s.trackers[0];
  b.id = "st2";
  b.q_B_S = from_axis_angle(Eigen::Vector3d::UnitX().eval(), 1.2);
  b.latency = 0.0;
  b.time_offset = 0.5;  // tags 0.5, 1.5, …
  s.trackers.push_back(b);
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 11);
  ASSERT_GE(d.exposures.size(), 30u);
  for (std::size_t k = 1; k < d.exposures.size(); ++k) EXPECT_GE(d.exposures[k].t, d.exposures[k - 1].t) << k;
  EXPECT_EQ(d.exposures[0].tracker, 1u);
  EXPECT_EQ(d.exposures[0].t, 0.5);
  EXPECT_EQ(d.exposures[1].tracker, 0u);
  EXPECT_NEAR(d.exposures[1].t, 0.7, 1e-15);
  // The dataset writes and reads back.
  const testing::TempDir dir("sim_tag_order");
  write_simulation(dir.path, s, d);
  const io::Dataset back = io::load_dataset(dir.path);
  ASSERT_EQ(back.exposures.size(), d.exposures.size());
  EXPECT_EQ(back.info.trackers[0].latency, 0.7);
  EXPECT_EQ(back.info.trackers[1].latency, 0.0);
}

// ---------------------------------------------------------------------------------------------
// Alignment error
// ---------------------------------------------------------------------------------------------

TEST(SimulateCalibration, AlignmentErrorIsFlownButTheNominalMountingIsDeclared) {
  Scenario s = quiet(MotionKind::inertial);
  const Eigen::Vector3d delta = Eigen::Vector3d(100.0, -200.0, 300.0) * kArcsec;
  s.trackers[0].alignment_error = delta;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 5);
  ASSERT_GT(d.exposures.size(), 50u);
  const Eigen::Matrix3d R_I_B = to_rotation_matrix(s.attitude.q0_I_B);
  const Eigen::Matrix3d R_B_S_nominal = to_rotation_matrix(s.trackers[0].q_B_S);
  const Eigen::Matrix3d R_B_S_true = R_B_S_nominal * angle_axis(delta);
  double worst_true = 0.0, nominal_miss = 0.0;
  for (const StarExposure& e : d.exposures) {
    for (const StarObservation& o : e.stars) {
      worst_true = std::max(worst_true, angle(o.b_S, (R_I_B * R_B_S_true).transpose() * o.r_I));
      nominal_miss = std::max(nominal_miss, angle(o.b_S, (R_I_B * R_B_S_nominal).transpose() * o.r_I));
    }
  }
  EXPECT_LT(worst_true, 1e-8);
  EXPECT_GT(nominal_miss, 5e-4);
  // dataset.json has the nominal mounting, exactly; the truth has the flown one.
  EXPECT_EQ(d.info.trackers[0].q_B_S.xyzw(), s.trackers[0].q_B_S.xyzw());
  ASSERT_EQ(d.calibration.trackers.size(), 1u);
  EXPECT_FALSE(d.calibration.trackers[0].alignment_declared);
  EXPECT_EQ(d.calibration.trackers[0].alignment_S, delta);
  EXPECT_LT((to_rotation_matrix(d.calibration.trackers[0].q_B_S) - R_B_S_true).cwiseAbs().maxCoeff(), 1e-15);
  // Declared: dataset.json has the true mounting.
  s.declare_calibration = true;
  const SimulatedDataset declared = simulate(s, synthetic_catalog(), 5);
  EXPECT_LT((to_rotation_matrix(declared.info.trackers[0].q_B_S) - R_B_S_true).cwiseAbs().maxCoeff(), 1e-15);
  EXPECT_TRUE(declared.calibration.trackers[0].alignment_declared);
  // A zero error flies the nominal quaternion itself (bit for bit: old scenarios give old files).
  s.trackers[0].alignment_error = Eigen::Vector3d::Zero();
  s.declare_calibration = true;
  const SimulatedDataset none = simulate(s, synthetic_catalog(), 5);
  EXPECT_EQ(none.calibration.trackers[0].q_B_S.xyzw(), s.trackers[0].q_B_S.xyzw());
  EXPECT_EQ(none.info.trackers[0].q_B_S.xyzw(), s.trackers[0].q_B_S.xyzw());
}

// ---------------------------------------------------------------------------------------------
// The calibration scenarios
// ---------------------------------------------------------------------------------------------

// The scenario is the one of the issue: 2 h, rates up to 0.6 deg/s of both signs about every
// axis, two trackers with different boresights, errors in every parameter, none declared.
TEST(SimulateCalibration, CalibrationScenarioHasTheIssuesErrorsAndMotion) {
  const Scenario s = builtin_scenario("calibration");
  EXPECT_EQ(s.duration, 7200.0);
  ASSERT_EQ(s.declare_calibration, std::optional<bool>(false));
  EXPECT_EQ(s.gyro.scale_factor, Eigen::Vector3d(300e-6, -200e-6, 250e-6));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (i == j) {
        EXPECT_EQ(s.gyro.misalignment(i, j), 0.0);
      } else {
        EXPECT_GE(std::abs(s.gyro.misalignment(i, j)), 30e-6) << i << j;
        EXPECT_LE(std::abs(s.gyro.misalignment(i, j)), 100e-6) << i << j;
      }
    }
  }
  ASSERT_EQ(s.trackers.size(), 2u);
  EXPECT_EQ(s.trackers[0].alignment_error, Eigen::Vector3d::Zero());  // the reference
  EXPECT_NEAR(s.trackers[1].alignment_error.norm() / kArcsec, 50.0, 1e-9);
  EXPECT_EQ(s.trackers[0].latency, 0.020);
  EXPECT_EQ(s.trackers[1].latency, 0.050);
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  EXPECT_GT(angle(rotate(s.trackers[0].q_B_S, z), rotate(s.trackers[1].q_B_S, z)), 45.0 * kDeg);
  const TruthTrajectory truth(s);
  Eigen::Vector3d most = Eigen::Vector3d::Zero(), least = Eigen::Vector3d::Zero();
  for (double t = 0.0; t <= s.duration; t += 0.5) {
    const Eigen::Vector3d w = truth.at(t).omega_B / kDeg;
    most = most.cwiseMax(w);
    least = least.cwiseMin(w);
  }
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(most[i], 0.6, 0.01) << i;
    EXPECT_NEAR(least[i], -0.6, 0.01) << i;
  }
}

// calibration_truth.json holds the scenario's values; dataset.json declares none of them.
TEST(SimulateCalibration, CalibrationTruthFileHoldsTheScenarioAndDatasetJsonNone) {
  Scenario s = builtin_scenario("calibration");
  s.duration = 120.0;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 1);
  const testing::TempDir dir("sim_calibration_truth");
  write_simulation(dir.path, s, d);
  const nlohmann::json j = nlohmann::json::parse(slurp(dir.path / "calibration_truth.json"));
  EXPECT_EQ(j.at("format"), "hamilton-calibration-truth/1");
  EXPECT_EQ(j.at("reference_tracker"), "st1");
  const nlohmann::json& g = j.at("gyro");
  EXPECT_EQ(g.at("declared"), false);
  for (int r = 0; r < 3; ++r) {
    EXPECT_EQ(g.at("scale_factor").at(r).get<double>(), s.gyro.scale_factor[r]);
    for (int c = 0; c < 3; ++c) {
      const double k = r == c ? s.gyro.scale_factor[r] : s.gyro.misalignment(r, c);
      EXPECT_EQ(g.at("K").at(r).at(c).get<double>(), k) << r << c;
      EXPECT_EQ(g.at("misalignment").at(r).at(c).get<double>(), s.gyro.misalignment(r, c)) << r << c;
    }
  }
  const nlohmann::json& trackers = j.at("star_trackers");
  ASSERT_EQ(trackers.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    SCOPED_TRACE(i);
    const TrackerSimulation& t = s.trackers[i];
    const nlohmann::json& o = trackers.at(i);
    EXPECT_EQ(o.at("id"), t.id);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(o.at("alignment").at(c).get<double>(), t.alignment_error[c]);
    EXPECT_EQ(o.at("latency").get<double>(), t.latency);
    EXPECT_EQ(o.at("alignment_declared"), false);
    EXPECT_EQ(o.at("latency_declared"), false);
    const auto q = [](const nlohmann::json& a) {
      return Quaternion::from_xyzw(a.at(0).get<double>(), a.at(1).get<double>(), a.at(2).get<double>(), a.at(3).get<double>());
    };
    EXPECT_EQ(q(o.at("q_body_sensor_nominal")).xyzw(), t.q_B_S.xyzw());
    const Eigen::Matrix3d R_true = to_rotation_matrix(t.q_B_S) * angle_axis(t.alignment_error);
    EXPECT_LT((to_rotation_matrix(q(o.at("q_body_sensor"))) - R_true).cwiseAbs().maxCoeff(), 1e-15);
  }
  // dataset.json: an ideal gyro, no latency, the nominal mountings.
  const std::string text = slurp(dir.path / "dataset.json");
  for (const char* key : {"\"scale_factor\"", "\"misalignment\"", "\"latency\""}) {
    EXPECT_EQ(text.find(key), std::string::npos) << key;
  }
  const io::DatasetInfo info = io::read_dataset_info(dir.path);
  EXPECT_TRUE(info.gyro.calibration.is_zero());
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(info.trackers[i].latency, 0.0);
    EXPECT_EQ(info.trackers[i].q_B_S.xyzw(), s.trackers[i].q_B_S.xyzw());
  }
}

TEST(SimulateCalibration, DeclaredCalibrationIsWrittenToDatasetJson) {
  Scenario s = builtin_scenario("calibration");
  s.duration = 60.0;
  s.declare_calibration = true;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 1);
  EXPECT_TRUE(d.calibration.gyro_declared);
  const testing::TempDir dir("sim_calibration_declared");
  write_simulation(dir.path, s, d);
  const io::DatasetInfo info = io::read_dataset_info(dir.path);
  EXPECT_EQ(info.gyro.calibration.scale_factor, s.gyro.scale_factor);
  EXPECT_EQ(info.gyro.calibration.misalignment, s.gyro.misalignment);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(info.trackers[i].latency, s.trackers[i].latency);
    const Eigen::Matrix3d R_true = to_rotation_matrix(s.trackers[i].q_B_S) * angle_axis(s.trackers[i].alignment_error);
    EXPECT_LT((to_rotation_matrix(info.trackers[i].q_B_S) - R_true).cwiseAbs().maxCoeff(), 1e-15);
  }
  const nlohmann::json j = nlohmann::json::parse(slurp(dir.path / "calibration_truth.json"));
  EXPECT_EQ(j.at("gyro").at("declared"), true);
  EXPECT_EQ(j.at("star_trackers").at(1).at("alignment_declared"), true);
  EXPECT_EQ(j.at("star_trackers").at(1).at("latency_declared"), true);
  // Declared values must fit dataset.json's ranges.
  s.gyro.scale_factor.x() = 0.2;
  EXPECT_THROW(validate_scenario(s), std::invalid_argument);
  s.declare_calibration = false;
  EXPECT_NO_THROW(validate_scenario(s));
}

// The simulator's gyro model is the calibration model's: the quiet calibration scenario's samples,
// corrected by (I + K)⁻¹, are the true mean rates plus (I + K)⁻¹ b.
TEST(SimulateCalibration, CorrectedSamplesAreTheTrueMeanRatePlusTheCorrectedBias) {
  Scenario s = builtin_scenario("calibration");
  s.duration = 300.0;
  s.gyro.arw = s.gyro.rrw = s.gyro.bias_sigma = 0.0;
  s.gyro.q_B_G = from_axis_angle(Eigen::Vector3d(0.5, 0.1, -1.0), 0.4);
  const Eigen::Vector3d b(2e-5, -1e-5, 3e-5);
  s.gyro.initial_bias_G = b;
  const SimulatedDataset d = simulate(s, synthetic_catalog(), 1);
  const TruthTrajectory truth(s);
  const Eigen::Matrix3d R_G_B = to_rotation_matrix(s.gyro.q_B_G).transpose();
  const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() + d.calibration.gyro.K();
  const Eigen::Vector3d bias_seen = A.colPivHouseholderQr().solve(b);
  double worst = 0.0, uncorrected = 0.0;
  for (std::size_t k = 1; k < d.gyro.size(); ++k) {
    const double dt = d.gyro[k].t - d.gyro[k - 1].t;
    const Eigen::Vector3d mean_rate = R_G_B * truth.delta_angle(d.gyro[k - 1].t, d.gyro[k].t) / dt;
    worst = std::max(worst, (corrected_rate(d.calibration.gyro, d.gyro[k].omega_G) - mean_rate - bias_seen).norm());
    uncorrected = std::max(uncorrected, (d.gyro[k].omega_G - mean_rate - b).norm());
  }
  EXPECT_LT(worst, 1e-15);
  EXPECT_GT(uncorrected, 1e-7);  // K ω of 300 ppm at 0.6 deg/s is about 3e-6 rad/s
}

// The weak scenario: the calibration errors under a slow single-axis spin.
TEST(SimulateCalibration, WeakScenarioRunsWithSlowSingleAxisMotion) {
  const Scenario s = builtin_scenario("calibration-weak");
  const Scenario strong = builtin_scenario("calibration");
  EXPECT_EQ(s.declare_calibration, std::optional<bool>(false));
  EXPECT_EQ(s.gyro.scale_factor, strong.gyro.scale_factor);
  EXPECT_EQ(s.gyro.misalignment, strong.gyro.misalignment);
  ASSERT_EQ(s.trackers.size(), 2u);
  EXPECT_EQ(s.trackers[1].alignment_error, strong.trackers[1].alignment_error);
  const TruthTrajectory truth(s);
  double fastest = 0.0;
  for (double t = 0.0; t <= s.duration; t += 10.0) {
    const Eigen::Vector3d w = truth.at(t).omega_B;
    EXPECT_EQ(w.x(), 0.0);
    EXPECT_EQ(w.y(), 0.0);
    fastest = std::max(fastest, w.norm());
  }
  EXPECT_LT(fastest, 0.1 * kDeg);
  Scenario shorter = s;
  shorter.duration = 900.0;
  const SimulatedDataset d = simulate(shorter, synthetic_catalog(), 2);
  EXPECT_GT(d.exposures.size(), 900u);
  EXPECT_TRUE(d.info.gyro.calibration.is_zero());
  EXPECT_EQ(d.info.trackers[0].latency, 0.0);
  const testing::TempDir dir("sim_calibration_weak");
  write_simulation(dir.path, shorter, d);
  EXPECT_NO_THROW((void)io::load_dataset(dir.path));
}

// ---------------------------------------------------------------------------------------------
// Scenario JSON
// ---------------------------------------------------------------------------------------------

TEST(SimulateScenarioCalibration, NewKeysAreParsedAndRoundTrip) {
  const std::string text = R"({
  "name": "cal",
  "declare_calibration": true,
  "gyro": {"scale_factor": [1e-4, -2e-4, 0], "misalignment": [[0, 5e-5, 0], [0, 0, 0], [-3e-5, 0, 0]]},
  "star_trackers": [{"id": "a", "latency": 0.025},
                    {"id": "b", "latency": -0.5, "alignment_error_arcsec": [10, -20, 30.5]}]
})";
  const Scenario s = parse_scenario(text, "cal.json");
  EXPECT_EQ(s.declare_calibration, std::optional<bool>(true));
  EXPECT_EQ(s.trackers[0].latency, 0.025);
  EXPECT_EQ(s.trackers[0].alignment_error, Eigen::Vector3d::Zero());
  EXPECT_EQ(s.trackers[1].latency, -0.5);
  EXPECT_NEAR(s.trackers[1].alignment_error.x(), 10 * kArcsec, 1e-20);
  EXPECT_NEAR(s.trackers[1].alignment_error.y(), -20 * kArcsec, 1e-20);
  EXPECT_NEAR(s.trackers[1].alignment_error.z(), 30.5 * kArcsec, 1e-20);
  EXPECT_FALSE(parse_scenario(R"({"name": "x", "declare_calibration": false, "star_trackers": [{"id": "a"}]})")
                   .declare_calibration.value());
  EXPECT_FALSE(parse_scenario(R"({"name": "x", "star_trackers": [{"id": "a"}]})").declare_calibration.has_value());

  for (const Scenario& original : {s, builtin_scenario("calibration"), builtin_scenario("calibration-weak")}) {
    SCOPED_TRACE(original.name);
    const Scenario r = parse_scenario(format_scenario(original), "rt.json");
    EXPECT_EQ(r.declare_calibration, original.declare_calibration);
    EXPECT_EQ(r.gyro.scale_factor, original.gyro.scale_factor);
    EXPECT_EQ(r.gyro.misalignment, original.gyro.misalignment);
    ASSERT_EQ(r.trackers.size(), original.trackers.size());
    for (std::size_t i = 0; i < r.trackers.size(); ++i) {
      EXPECT_EQ(r.trackers[i].latency, original.trackers[i].latency);
      EXPECT_LT((r.trackers[i].alignment_error - original.trackers[i].alignment_error).norm(), 1e-19);
    }
  }
  // Scenarios without the keys print without them (simulation.json records them as before).
  const std::string plain = format_scenario(builtin_scenario("default"));
  for (const char* key : {"declare_calibration", "latency", "alignment_error_arcsec"}) {
    EXPECT_EQ(plain.find(key), std::string::npos) << key;
  }
}

TEST(SimulateScenarioCalibration, BadValuesCarryFileAndLine) {
  struct Case {
    const char* text;
    std::size_t line;
    const char* fragment;
  };
  const Case cases[] = {
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\",\n \"latency\": 11}]\n}", 4,
       "star_trackers[0].latency: must be in [-10, 10]"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\",\n \"latency\": \"20 ms\"}]\n}", 4, "expected a number"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\",\n \"latency_ms\": 20}]\n}", 4, "unknown key"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\",\n \"alignment_error_arcsec\": [1, 2]}]\n}", 4,
       "alignment_error_arcsec: expected an array of 3 numbers"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\", \"alignment_error_arcsec\": [1,\n 2,\n 4000]}]\n}", 5,
       "star_trackers[0].alignment_error_arcsec[2]: must be in [-3600, 3600]"},
      {"{\n\"name\": \"x\",\n\"star_trackers\": [{\"id\": \"a\", \"alignment_error_arcsec\": [1, null, 3]}]\n}", 3,
       "alignment_error_arcsec[1]: expected a number"},
      {"{\n\"name\": \"x\",\n\"declare_calibration\": \"yes\",\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3,
       "declare_calibration: expected true or false"},
      {"{\n\"name\": \"x\",\n\"declare_calibration\": 1,\n\"star_trackers\": [{\"id\": \"a\"}]\n}", 3,
       "expected true or false"},
      {"{\n\"name\": \"x\",\n\"declare_calibration\": true,\n\"gyro\": {\n\"scale_factor\": [0.2, 0, 0]},\n"
       "\"star_trackers\": [{\"id\": \"a\"}]\n}",
       5, "gyro.scale_factor: must be within +-0.1 when declare_calibration is true"},
      {"{\n\"name\": \"x\",\n\"gyro\": {\n\"misalignment\": [[0, 0.3, 0], [0, 0, 0], [0, 0, 0]]},\n"
       "\"declare_calibration\": true,\n\"star_trackers\": [{\"id\": \"a\"}]\n}",
       4, "gyro.misalignment: must be within +-0.1"},
      {"{\n\"name\": \"x\",\n\"declare_calibration\": true,\n\"declare_calibration\": false,\n"
       "\"star_trackers\": [{\"id\": \"a\"}]\n}",
       4, "duplicate key"},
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
  // Undeclared, the simulator's larger range applies.
  EXPECT_NO_THROW(parse_scenario("{\"name\": \"x\", \"gyro\": {\"scale_factor\": [0.2, 0, 0]},"
                                 " \"star_trackers\": [{\"id\": \"a\"}]}"));
  // The validator checks the C++ values the same way.
  Scenario s = quiet(MotionKind::inertial);
  s.trackers[0].latency = std::nan("");
  EXPECT_THROW(validate_scenario(s), std::invalid_argument);
  s.trackers[0].latency = -10.5;
  EXPECT_THROW(validate_scenario(s), std::invalid_argument);
  s.trackers[0].latency = 0.0;
  s.trackers[0].alignment_error = Eigen::Vector3d(0.0, 0.02, 0.0);  // > 1 deg
  EXPECT_THROW(validate_scenario(s), std::invalid_argument);
  s.trackers[0].alignment_error = Eigen::Vector3d(0.0, 0.0, std::numeric_limits<double>::infinity());
  EXPECT_THROW(validate_scenario(s), std::invalid_argument);
}

}  // namespace
}  // namespace hamilton::sim
