// Evaluation of an estimate against truth: every statistic checked on files whose errors are
// constructed by hand, and the χ² interval against tabulated quantiles.
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/evaluation/evaluate.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "testing/random.hpp"

namespace hamilton::evaluation {
namespace {

namespace fs = std::filesystem;
constexpr double kArcsec = M_PI / 180.0 / 3600.0;

class EvaluateTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("hamilton-evaluate-" + std::to_string(::getpid()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

// Truth: constant rate about z, at 10 Hz with bias; estimates at 1 Hz, offset by a known δθ.
TEST_F(EvaluateTest, StatisticsOfAConstructedError) {
  const Eigen::Vector3d omega(0, 0, 0.01), bias(1e-6, -2e-6, 3e-6);
  const Quaternion q0 = Quaternion::from_xyzw(0.1, 0.2, 0.3, 0.9).normalized();
  {
    io::TruthWriter w(dir_ / "truth.csv", true);
    for (int k = 0; k <= 100; ++k) {
      const double t = 0.1 * k;
      w.write(AttitudeSample{t, q0 * Exp(Eigen::Vector3d(omega * t)), bias});
    }
    w.commit();
  }
  const Eigen::Vector3d dtheta(10 * kArcsec, -20 * kArcsec, 5 * kArcsec), sigma(10 * kArcsec, 10 * kArcsec, 10 * kArcsec);
  {
    io::EstimateWriter w(dir_ / "est.csv");
    for (int k = 0; k <= 10; ++k) {
      // Estimate times halfway between truth samples exercise the interpolation.
      const double t = k + (k < 10 ? 0.05 : 0.0);
      const Quaternion q_true = q0 * Exp(Eigen::Vector3d(omega * t));
      io::EstimateRow row;
      row.t = t;
      row.q_I_B = boxplus(q_true, Eigen::Vector3d(-dtheta));  // so that q_true ≈ q_est ⊞ δθ
      row.bias_B = bias - Eigen::Vector3d(1e-6, 0, 0);
      row.sigma_att = sigma;
      row.sigma_bias_B = Eigen::Vector3d::Constant(1e-6);
      w.write(row);
    }
    w.commit();
  }
  std::vector<EvaluationPoint> points;
  const EvaluationSummary s =
      evaluate_estimate(dir_ / "truth.csv", dir_ / "est.csv", [&](const EvaluationPoint& p) { points.push_back(p); });
  ASSERT_EQ(s.samples, 11u);
  ASSERT_EQ(points.size(), 11u);
  // boxminus(q ⊞ (−δ) ... ) = δ to second order in δ (1e-4 rad → 1e-8 relative).
  EXPECT_NEAR(s.rms_axis_arcsec.x(), 10, 1e-3);
  EXPECT_NEAR(s.rms_axis_arcsec.y(), 20, 1e-3);
  EXPECT_NEAR(s.rms_axis_arcsec.z(), 5, 1e-3);
  EXPECT_NEAR(s.rms_angle_arcsec, std::sqrt(100 + 400 + 25.0), 1e-3);
  EXPECT_NEAR(s.max_angle_arcsec, std::sqrt(525.0), 1e-3);
  EXPECT_NEAR(s.mean_nees_att, 1 + 4 + 0.25, 1e-4);
  EXPECT_EQ(s.inside_3sigma_fraction, Eigen::Vector3d(1, 1, 1));
  EXPECT_NEAR(s.mean_sigma_axis_arcsec.x(), 10, 1e-9);
  ASSERT_TRUE(s.rms_bias_error_deg_per_h.has_value());
  EXPECT_NEAR(*s.rms_bias_error_deg_per_h, 1e-6 * 180 / M_PI * 3600, 1e-9);
  EXPECT_FALSE(s.full_covariance);
}

TEST_F(EvaluateTest, FullCovarianceColumnsChangeTheNees) {
  {
    io::TruthWriter w(dir_ / "truth.csv", false);
    w.write(AttitudeSample{0.0, Quaternion::identity(), std::nullopt});
    w.write(AttitudeSample{1.0, Quaternion::identity(), std::nullopt});
    w.commit();
  }
  const Eigen::Vector3d d(1e-5, 1e-5, 0);
  // Correlated covariance: P = σ² [[1, ρ, 0], [ρ, 1, 0], [0, 0, 1]].
  const double s2 = 1e-10, rho = 0.5;
  {
    io::EstimateWriter w(dir_ / "est.csv", {.cov_att_offdiag = true});
    io::EstimateRow row;
    row.t = 0.5;
    row.q_I_B = Exp(Eigen::Vector3d(-d));
    row.sigma_att = Eigen::Vector3d::Constant(std::sqrt(s2));
    row.cov_att_offdiag = Eigen::Vector3d(rho * s2, 0.0, 0.0);
    w.write(row);
    w.commit();
  }
  const EvaluationSummary s = evaluate_estimate(dir_ / "truth.csv", dir_ / "est.csv");
  Eigen::Matrix3d P = s2 * Eigen::Matrix3d::Identity();
  P(0, 1) = P(1, 0) = rho * s2;
  EXPECT_TRUE(s.full_covariance);
  EXPECT_NEAR(s.mean_nees_att, d.dot(P.inverse() * d), 1e-6);
  EXPECT_FALSE(s.rms_bias_error_deg_per_h.has_value());
}

TEST_F(EvaluateTest, EstimateOutsideTheTruthSpanIsAnError) {
  {
    io::TruthWriter w(dir_ / "truth.csv", false);
    w.write(AttitudeSample{10.0, Quaternion::identity(), std::nullopt});
    w.write(AttitudeSample{11.0, Quaternion::identity(), std::nullopt});
    w.commit();
  }
  {
    io::EstimateWriter w(dir_ / "est.csv");
    io::EstimateRow row;
    row.t = 1.0;
    row.sigma_att = Eigen::Vector3d::Constant(1e-5);
    w.write(row);
    w.commit();
  }
  try {
    evaluate_estimate(dir_ / "truth.csv", dir_ / "est.csv");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("no estimate time"), std::string::npos) << e.what();
  }
}

// Tabulated χ² quantiles (e.g. NIST/SEMATECH e-Handbook, Table of Critical Values of χ²):
// χ²(30): 2.5% = 16.791, 97.5% = 46.979; χ²(300): 2.5% = 253.912, 97.5% = 349.874.
TEST(MeanNeesInterval, MatchesTabulatedQuantiles) {
  auto [lo, hi] = mean_nees_interval(10, 3);
  EXPECT_NEAR(lo, 16.791 / 10, 0.01 * 16.791 / 10);
  EXPECT_NEAR(hi, 46.979 / 10, 0.005 * 46.979 / 10);
  std::tie(lo, hi) = mean_nees_interval(100, 3);
  EXPECT_NEAR(lo, 253.912 / 100, 1e-3 * 2.54);
  EXPECT_NEAR(hi, 349.874 / 100, 1e-3 * 3.5);
}

}  // namespace
}  // namespace hamilton::evaluation
