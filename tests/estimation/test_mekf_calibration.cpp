// In-flight calibration in the MEKF and the RTS smoother (issue 13, item 2): the shared star model
// with alignment and latency against numeric derivatives, the calibration columns of the
// transition against numeric differentiation of the propagation, a Monte Carlo consistency test
// on data simulated here (independently of the filter: the true gyro is (I + K) ω̄ + b + n, stars
// go through the true mounting, time tags are late by the latency), the plain path's identity,
// and validation.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/calibration_state.hpp>
#include <hamilton/estimation/chi_square.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/models.hpp>
#include <hamilton/estimation/smoother.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <random>
#include <string>
#include <vector>

namespace hamilton {
namespace {

Eigen::Vector3d random_unit(std::mt19937_64& gen) {
  std::normal_distribution<double> n01(0.0, 1.0);
  return Eigen::Vector3d(n01(gen), n01(gen), n01(gen)).normalized();
}

// ---------------------------------------------------------------------------------------------
// The shared star function
// ---------------------------------------------------------------------------------------------

StarObservation observation_near(const Quaternion& q_I_B, const Quaternion& q_B_S, std::mt19937_64& gen) {
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  const Eigen::Vector3d b_S = Eigen::Vector3d(u(gen), u(gen), 1.0).normalized();
  StarObservation o;
  o.b_S = b_S;
  // A catalog direction a few mrad off the one this attitude predicts: a nonzero residual.
  o.r_I = rotate(q_I_B * q_B_S * Exp(Eigen::Vector3d(2e-3 * u(gen), 2e-3 * u(gen), 2e-3 * u(gen))), b_S);
  o.sigma = 3e-5;
  return o;
}

TEST(CalibratedStarResidual, EqualsStarResidualAtZeroCalibration) {
  std::mt19937_64 gen(11);
  for (int trial = 0; trial < 50; ++trial) {
    const Quaternion q = Exp(Eigen::Vector3d(random_unit(gen) * 2.0));
    const Quaternion m = Exp(Eigen::Vector3d(random_unit(gen) * 1.5));
    const StarObservation o = observation_near(q, m, gen);
    const Eigen::Vector3d omega = 0.05 * random_unit(gen);
    const StarResidual a = star_residual(q, m, o);
    const CalibratedStarResidual b = calibrated_star_residual(q, m, Eigen::Vector3d::Zero(), 0.0, omega, o);
    // Bit for bit: the products with Exp(0) are exact.
    EXPECT_EQ(std::memcmp(a.y.data(), b.y.data(), sizeof(double) * 2), 0);
    EXPECT_EQ(std::memcmp(a.H.data(), b.H_theta.data(), sizeof(double) * 6), 0);
    EXPECT_EQ(a.sigma, b.sigma);
  }
}

TEST(CalibratedStarResidual, JacobiansMatchCentralDifferences) {
  std::mt19937_64 gen(12);
  for (int trial = 0; trial < 30; ++trial) {
    const Quaternion q = Exp(Eigen::Vector3d(random_unit(gen) * 2.0));
    const Quaternion m = Exp(Eigen::Vector3d(random_unit(gen) * 1.5));
    const Eigen::Vector3d dS = 3e-3 * random_unit(gen);
    const double dL = 0.07 * (trial % 2 == 0 ? 1.0 : -1.0);
    const Eigen::Vector3d omega = 0.04 * random_unit(gen);
    const StarObservation o = observation_near(q, m, gen);
    const CalibratedStarResidual r = calibrated_star_residual(q, m, dS, dL, omega, o);
    const double h = 1e-6;
    // H is −∂y/∂(perturbation) (StarResidual's convention: y at estimate + δ is y − H δ).
    Eigen::Matrix<double, 2, 3> Ht, HS;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d e = h * Eigen::Vector3d::Unit(i);
      Ht.col(i) = -(calibrated_star_residual(boxplus(q, e), m, dS, dL, omega, o).y -
                    calibrated_star_residual(boxplus(q, Eigen::Vector3d(-e)), m, dS, dL, omega, o).y) /
                  (2 * h);
      HS.col(i) = -(calibrated_star_residual(q, m, Eigen::Vector3d(dS + e), dL, omega, o).y -
                    calibrated_star_residual(q, m, Eigen::Vector3d(dS - e), dL, omega, o).y) /
                  (2 * h);
    }
    const double hL = 1e-4;
    const Eigen::Vector2d HL = -(calibrated_star_residual(q, m, dS, dL + hL, omega, o).y -
                                 calibrated_star_residual(q, m, dS, dL - hL, omega, o).y) /
                               (2 * hL);
    // Unit-size Jacobians; the central differences are accurate to ~1e-9 here.
    EXPECT_LT((Ht - r.H_theta).cwiseAbs().maxCoeff(), 1e-8) << trial;
    EXPECT_LT((HS - r.H_S).cwiseAbs().maxCoeff(), 1e-8) << trial;
    EXPECT_LT((HL - r.H_L).cwiseAbs().maxCoeff(), 1e-9) << trial;  // |H_L| ~ |ω| = 0.04 rad/s
    EXPECT_GT(r.H_L.norm(), 1e-3);
  }
}

TEST(GyroErrorMatrices, RateMatrixIsTheLinearMapOfTheErrorMatrix) {
  std::mt19937_64 gen(13);
  std::normal_distribution<double> n01(0.0, 1.0);
  GyroErrorVector k;
  for (int i = 0; i < 9; ++i) k[i] = n01(gen);
  const Eigen::Vector3d v = random_unit(gen);
  EXPECT_EQ(gyro_error_matrix(k)(1, 2), k[5]);
  EXPECT_LT((gyro_error_matrix(k) * v - gyro_error_rate_matrix(v) * k).cwiseAbs().maxCoeff(), 1e-14);
}

// ---------------------------------------------------------------------------------------------
// The calibration columns of the transition
// ---------------------------------------------------------------------------------------------

MekfParameters small_parameters(std::size_t trackers) {
  MekfParameters p;
  p.gyro.arw = 1e-5;
  p.gyro.rrw = 1e-8;
  p.gyro.bias_sigma = 1e-4;
  p.gyro.q_B_G = Exp(Eigen::Vector3d(0.3, -0.2, 0.5));
  for (std::size_t j = 0; j < trackers; ++j) {
    StarTracker t;
    t.id = std::to_string(j);
    t.q_B_S = j == 0 ? Quaternion::identity() : Exp(Eigen::Vector3d(0.5 * std::numbers::pi, 0.0, 0.0));
    t.sigma = 5e-5;
    p.trackers.push_back(t);
  }
  return p;
}

TEST(MekfCalibration, TransitionColumnsMatchNumericDifferentiationInK) {
  MekfParameters p = small_parameters(2);
  p.calibration.gyro = true;
  p.calibration.latency = true;
  Mekf f(p);
  const Quaternion q0 = Exp(Eigen::Vector3d(0.1, 0.7, -0.4));
  const Eigen::Vector3d b0(1e-5, -2e-5, 3e-5);
  f.add_gyro(GyroSample{0.0, Eigen::Vector3d::Zero()});
  f.initialize(0.0, q0, 1e-8 * Eigen::Matrix3d::Identity(), b0);
  // A nonzero k̂ (so that A(k̂)⁻¹ matters) through set_state.
  MekfState s = f.state();
  GyroErrorVector k_hat;
  k_hat << 2e-3, -1e-3, 5e-4, 7e-4, -3e-3, 1e-3, -6e-4, 2e-4, 1.5e-3;
  s.c.head<9>() = k_hat;
  f.set_state(s);
  std::vector<GyroSample> gyro;
  std::mt19937_64 gen(21);
  for (int i = 1; i <= 40; ++i) gyro.push_back(GyroSample{0.1 * i, 0.05 * random_unit(gen)});
  for (const GyroSample& g : gyro) f.add_gyro(g);
  const MekfState after = f.state();

  // Independent propagation of the nominal attitude with the calibrated rates at k.
  const Eigen::Matrix3d R_B_G = to_rotation_matrix(p.gyro.q_B_G);
  auto propagate_with = [&](const GyroErrorVector& k) {
    const Eigen::Matrix3d A_inv = (Eigen::Matrix3d::Identity() + gyro_error_matrix(k)).inverse();
    Quaternion q = q0;
    double t = 0.0;
    for (const GyroSample& g : gyro) {
      q = q * Exp(Eigen::Vector3d((R_B_G * A_inv * g.omega_G - b0) * (g.t - t)));
      t = g.t;
    }
    return q;
  };
  const Quaternion q_hat = propagate_with(k_hat);
  EXPECT_LT(boxminus(q_hat, after.q_I_B).norm(), 1e-12);
  Eigen::Matrix<double, 3, 9> numeric;
  const double h = 1e-6;
  for (int i = 0; i < 9; ++i) {
    GyroErrorVector kp = k_hat, km = k_hat;
    kp[i] += h;
    km[i] -= h;
    numeric.col(i) = (boxminus(propagate_with(kp), q_hat) - boxminus(propagate_with(km), q_hat)) / (2 * h);
  }
  const Eigen::MatrixXd& F = after.Phi_xc_since_epoch;
  ASSERT_EQ(F.cols(), 11);
  // |∂δθ/∂k| ~ |ω| t = 0.2 rad over the 4 s; the columns are exact for the piecewise-constant rate.
  EXPECT_LT((F.topLeftCorner(3, 9) - numeric).cwiseAbs().maxCoeff(), 1e-8) << F.topLeftCorner(3, 9) << "\n\n" << numeric;
  EXPECT_GT(numeric.cwiseAbs().maxCoeff(), 0.01);
  EXPECT_EQ(F.bottomRows(3).cwiseAbs().maxCoeff(), 0.0);
  EXPECT_EQ(F.rightCols(2).cwiseAbs().maxCoeff(), 0.0);  // latencies do not enter propagation
}

// ---------------------------------------------------------------------------------------------
// Validation and the plain path
// ---------------------------------------------------------------------------------------------

TEST(MekfCalibration, RejectsInvalidGroupsWithTheLayoutsMessage) {
  MekfParameters p = small_parameters(1);
  p.calibration.alignment = true;
  std::string expected;
  try {
    CalibrationLayout(p.calibration, 1);
  } catch (const CalibrationError& e) {
    expected = e.what();
  }
  ASSERT_FALSE(expected.empty());
  try {
    Mekf f(p);
    ADD_FAILURE() << "alignment with one tracker was accepted";
  } catch (const MekfError& e) {
    EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
  }
  MekfParameters q = small_parameters(2);
  q.calibration.latency = true;
  q.calibration.reference_tracker = 2;
  EXPECT_THROW(Mekf{q}, MekfError);
  MekfParameters r = small_parameters(2);
  r.calibration.gyro = true;
  r.gyro.calibration_prior.sigma_scale_factor[1] = 0.0;
  EXPECT_THROW(Mekf{r}, MekfError);
}

// ---------------------------------------------------------------------------------------------
// A small simulator with calibration errors, written independently of the filter
// ---------------------------------------------------------------------------------------------

struct CalTruth {
  GyroErrorVector k = GyroErrorVector::Zero();
  Eigen::Vector3d delta_S1 = Eigen::Vector3d::Zero();  // tracker 1 (tracker 0 is the reference)
  Eigen::Vector2d latency = Eigen::Vector2d::Zero();
};

struct CalData {
  std::vector<GyroSample> gyro;
  std::vector<StarExposure> exposures;  // time tags (true time + latency), increasing
  std::vector<Quaternion> q;            // true attitude at the gyro times
  std::vector<Eigen::Vector3d> bias_B;  // the bias the filter estimates, R_B_G A⁻¹ b_G, at the gyro times
  CalTruth truth;
  double dt = 0.1;
};

constexpr double kDuration = 80.0;
constexpr double kGyroDt = 0.2;

Eigen::Vector3d true_rate(double t) {
  // Maneuvers about all three axes at different periods (0.03 rad/s ≈ 1.7°/s amplitude).
  const double w = 2 * std::numbers::pi;
  return 0.03 * Eigen::Vector3d(std::sin(w * t / 40.0), std::sin(w * t / 29.0 + 1.0), std::cos(w * t / 35.0));
}

CalData simulate_calibrated(const MekfParameters& p, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  CalData d;
  d.dt = kGyroDt;
  // The calibration errors, drawn from the filter's prior (the NEES test needs it).
  const GyroCalibrationPrior& gp = p.gyro.calibration_prior;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      d.truth.k[3 * i + j] = (i == j ? gp.sigma_scale_factor[i] : gp.sigma_misalignment(i, j)) * n01(gen);
    }
  }
  for (int i = 0; i < 3; ++i) d.truth.delta_S1[i] = p.trackers[1].calibration_prior.sigma_alignment[i] * n01(gen);
  for (int j = 0; j < 2; ++j) d.truth.latency[j] = p.trackers[j].calibration_prior.sigma_latency * n01(gen);

  const Eigen::Matrix3d R_B_G = to_rotation_matrix(p.gyro.q_B_G);
  const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() + gyro_error_matrix(d.truth.k);
  // The bias the filter estimates is R_B_G A⁻¹ b_G: draw it from the filter's prior and map back.
  Eigen::Vector3d b_est(n01(gen), n01(gen), n01(gen));
  b_est *= *p.gyro.bias_sigma;
  Eigen::Vector3d b_G = A * R_B_G.transpose() * b_est;
  const double arw = p.gyro.arw, rrw = p.gyro.rrw;

  // Truth: constant rate over each gyro interval (the model mean-rate samples define).
  Quaternion q = Exp(Eigen::Vector3d(random_unit(gen) * 2.5));
  const long n = std::lround(kDuration / kGyroDt);
  std::vector<Eigen::Vector3d> rates(static_cast<std::size_t>(n) + 1, Eigen::Vector3d::Zero());
  for (long i = 0; i <= n; ++i) {
    const double t = i * kGyroDt;
    GyroSample s;
    s.t = t;
    if (i == 0) {
      s.omega_G = A * R_B_G.transpose() * true_rate(0.0) + b_G;
    } else {
      const Eigen::Vector3d w_B = true_rate(t - 0.5 * kGyroDt);
      rates[static_cast<std::size_t>(i)] = w_B;
      q = q * Exp(Eigen::Vector3d(w_B * kGyroDt));
      Eigen::Vector3d z1, z2, z3;
      for (int a = 0; a < 3; ++a) {
        z1[a] = n01(gen);
        z2[a] = n01(gen);
        z3[a] = n01(gen);
      }
      // Mean bias over the interval and the bias at its end (random walk, exact joint statistics).
      const Eigen::Vector3d mean_b = b_G + rrw * std::sqrt(kGyroDt) * (0.5 * z1 + z2 / std::sqrt(12.0));
      b_G += rrw * std::sqrt(kGyroDt) * z1;
      s.omega_G = A * (R_B_G.transpose() * w_B) + mean_b + arw / std::sqrt(kGyroDt) * z3;
    }
    d.gyro.push_back(s);
    d.q.push_back(q);
    d.bias_B.push_back(R_B_G * A.inverse() * b_G);
  }
  auto attitude_at = [&](double t) {
    const long i = std::min(n, std::max(1L, static_cast<long>(std::ceil(t / kGyroDt - 1e-12))));
    const double t0 = (i - 1) * kGyroDt;
    return d.q[static_cast<std::size_t>(i - 1)] * Exp(Eigen::Vector3d(rates[static_cast<std::size_t>(i)] * (t - t0)));
  };

  // Exposures: the trackers in turn, one exposure a second (each tracker every 2 s); tags off the
  // gyro grid.
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double sigma = p.trackers[0].sigma;
  std::vector<Quaternion> mount_true = {p.trackers[0].q_B_S, p.trackers[1].q_B_S * Exp(d.truth.delta_S1)};
  for (int e = 0;; ++e) {
    const double tag = 0.537 + 1.0 * e;
    const std::size_t j = static_cast<std::size_t>(e % 2);
    const double t_true = tag - d.truth.latency[static_cast<Eigen::Index>(j)];
    if (tag > kDuration - 0.6) break;
    if (t_true <= 0.0) continue;
    const Quaternion q_I_S = attitude_at(t_true) * mount_true[j];
    StarExposure ex;
    ex.t = tag;
    ex.tracker = j;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector3d b_true = Eigen::Vector3d(0.12 * u(gen), 0.12 * u(gen), 1.0).normalized();
      const Eigen::Vector3d e1 = b_true.cross(Eigen::Vector3d::UnitX()).normalized();
      const Eigen::Vector3d e2 = b_true.cross(e1);
      StarObservation o;
      o.r_I = rotate(q_I_S, b_true);
      o.b_S = (b_true + sigma * (n01(gen) * e1 + n01(gen) * e2)).normalized();
      ex.stars.push_back(o);
    }
    d.exposures.push_back(ex);
  }
  return d;
}

void feed_all(Mekf& f, const CalData& d) {
  std::size_t ie = 0;
  for (const GyroSample& g : d.gyro) {
    while (ie < d.exposures.size() && d.exposures[ie].t <= g.t) f.add_exposure(d.exposures[ie++]);
    f.add_gyro(g);
  }
  while (ie < d.exposures.size()) f.add_exposure(d.exposures[ie++]);
  f.finish();
}

// The true attitude and filter-bias at a time on or between gyro samples (linear bias, exact
// attitude for the piecewise-constant rate).
struct TruthAt {
  Quaternion q;
  Eigen::Vector3d b;
};
TruthAt truth_at(const CalData& d, double t) {
  const std::size_t i = std::min(d.gyro.size() - 1, static_cast<std::size_t>(std::ceil(t / d.dt - 1e-9)));
  if (i == 0 || d.gyro[i].t == t) return {d.q[i], d.bias_B[i]};
  const double a = (t - d.gyro[i - 1].t) / d.dt;
  const Eigen::Vector3d w = boxminus(d.q[i], d.q[i - 1]);
  return {d.q[i - 1] * Exp(Eigen::Vector3d(a * w)), (1 - a) * d.bias_B[i - 1] + a * d.bias_B[i]};
}

Eigen::VectorXd calibration_truth(const CalibrationLayout& layout, const CalTruth& t) {
  Eigen::VectorXd c = Eigen::VectorXd::Zero(layout.size());
  if (const auto g = layout.gyro()) c.segment<9>(*g) = t.k;
  if (const auto a = layout.alignment(1)) c.segment<3>(*a) = t.delta_S1;
  for (std::size_t j = 0; j < 2; ++j) {
    if (const auto l = layout.latency(j)) c[*l] = t.latency[static_cast<Eigen::Index>(j)];
  }
  return c;
}

double nees6(const Quaternion& q_true, const Eigen::Vector3d& b_true, const Quaternion& q, const Eigen::Vector3d& b,
             const Matrix6d& P) {
  Vector6d e;
  e.head<3>() = boxminus(q_true, q);
  e.tail<3>() = b_true - b;
  return e.dot(P.ldlt().solve(e));
}

// Two-sided 99.9% interval of the mean of `runs` χ²(dof) variables.
std::pair<double, double> mean_chi2_interval(int runs, int dof) {
  return {chi_square_quantile(0.0005, runs * dof) / runs, chi_square_quantile(0.9995, runs * dof) / runs};
}

MekfParameters monte_carlo_parameters() {
  MekfParameters p = small_parameters(2);
  p.calibration.gyro = true;
  p.calibration.alignment = true;
  p.calibration.latency = true;
  // Tighter than the defaults. The latency model takes the rate over [t_e − dL, t_e] as constant
  // (the contract, models.hpp), in error by ½ ω̇ dL²: with these maneuvers (ω̇ up to 0.0065 rad/s²)
  // a 3σ latency of 0.06 s costs 1.2e-5 rad, half the σ of an exposure's mean (5e-5/√4); with σ = 0.05 s the
  // error reaches the noise level and the calibration NEES is 35% high (measured with 120 s of
  // 10 Hz gyro and 2 exposures a second: 18.8 for 14).
  for (StarTracker& t : p.trackers) {
    t.calibration_prior.sigma_alignment = Eigen::Vector3d::Constant(1e-3);
    t.calibration_prior.sigma_latency = 0.02;
  }
  p.gyro.calibration_prior.sigma_scale_factor = Eigen::Vector3d::Constant(2e-3);
  p.gyro.calibration_prior.sigma_misalignment = off_diagonal_sigma(2e-3);
  return p;
}

TEST(MekfCalibration, MonteCarloIsConsistentAndThePlainFilterIsNot) {
  const int runs = 30;
  const MekfParameters p = monte_carlo_parameters();
  MekfParameters plain = p;
  plain.calibration = CalibrationGroups{};
  const Eigen::Index n = CalibrationLayout(p.calibration, 2).size();
  ASSERT_EQ(n, 14);
  double nees_c = 0.0, nees_f = 0.0, nees_s = 0.0, nees_s0 = 0.0, nees_plain = 0.0, nees_at = 0.0;
  int count_at = 0;
  int outside3 = 0;
  double worst_z = 0.0;
  double worst_ratio = 0.0;  // σ_post / σ_prior of the best-determined parameter, over the runs
  int determined = 0;
  for (int run = 0; run < runs; ++run) {
    const CalData d = simulate_calibrated(p, 1000u + static_cast<unsigned>(run));
    Mekf f(p);
    feed_all(f, d);
    const std::vector<MekfEpoch> epochs = f.take_epochs();
    ASSERT_GT(epochs.size(), 70u);
    const CalibrationEstimate est = f.calibration();
    const Eigen::VectorXd c_true = calibration_truth(est.layout, d.truth);
    const Eigen::VectorXd e = c_true - est.x;
    nees_c += e.dot(est.covariance.ldlt().solve(e));
    for (Eigen::Index i = 0; i < n; ++i) {
      if (std::abs(e[i]) > 3.0 * est.sigma(i)) ++outside3;
      worst_z = std::max(worst_z, std::abs(e[i]) / est.sigma(i));
      if (est.determined(i)) ++determined;
    }
    worst_ratio = std::max(worst_ratio, (est.covariance.diagonal().cwiseSqrt().cwiseQuotient(est.prior_sigma)).minCoeff());
    // The final filtered attitude and bias (the 6×6 marginal includes the calibration).
    const MekfEpoch& last = epochs.back();
    const TruthAt tl = truth_at(d, last.t);
    nees_f += nees6(tl.q, tl.b, last.q_I_B, last.bias_B, last.P);
    // The smoothed attitude and bias at the first epoch after the start-up and in the middle of
    // the run (the final epoch's smoothed estimate is the filtered one, tested above).
    RtsSmoother sm(f);
    ASSERT_TRUE(sm.calibrating());
    sm.add(epochs);
    EXPECT_EQ(sm.memory_bytes() >= epochs.size() * RtsSmoother::bytes_per_epoch(static_cast<std::size_t>(n)), true);
    const std::vector<SmoothedEpoch> smoothed = sm.smooth();
    for (const std::size_t k : {std::size_t{4}, smoothed.size() / 2}) {
      const SmoothedEpoch& se = smoothed[k];
      const TruthAt tm = truth_at(d, se.t);
      (k == 4 ? nees_s0 : nees_s) += nees6(tm.q, tm.b, se.q_I_B, se.bias_B, se.P);
    }
    // The smoothed calibration is the last filtered one.
    const CalibrationEstimate sc = sm.calibration();
    EXPECT_EQ(sc.x, est.x);
    EXPECT_EQ(sc.covariance, est.covariance);
    // The gyro-rate output with the calibrated rates, at samples inside the intervals.
    const std::vector<SmoothedEpoch> at = sm.smooth_at(d.gyro, smoothed);
    ASSERT_GT(at.size(), d.gyro.size() / 2);
    for (std::size_t i = 7; i < at.size(); i += 50) {
      const TruthAt ta = truth_at(d, at[i].t);
      nees_at += nees6(ta.q, ta.b, at[i].q_I_B, at[i].bias_B, at[i].P);
      ++count_at;
    }

    Mekf g(plain);
    feed_all(g, d);
    const std::vector<MekfEpoch> pe = g.take_epochs();
    ASSERT_FALSE(pe.empty());
    const TruthAt tp = truth_at(d, pe.back().t);
    nees_plain += nees6(tp.q, tp.b, pe.back().q_I_B, pe.back().bias_B, pe.back().P);
  }
  nees_c /= runs;
  nees_f /= runs;
  nees_s /= runs;
  nees_s0 /= runs;
  nees_at /= count_at;
  nees_plain /= runs;
  const auto [c_lo, c_hi] = mean_chi2_interval(runs, static_cast<int>(n));
  const auto [x_lo, x_hi] = mean_chi2_interval(runs, 6);
  std::printf("mean NEES over %d runs: calibration %.2f (dof %d, 99.9%% [%.2f, %.2f]); final filtered attitude+bias "
              "%.2f, smoothed at epoch 4 %.2f, mid-run %.2f (dof 6, [%.2f, %.2f]); smooth_at samples %.2f (%d); plain filter %.1f; |error| > 3σ: %d of %d; "
              "largest |error|/σ %.2f; determined %d of %d; best σ_post/σ_prior (worst run) %.3f\n",
              runs, nees_c, static_cast<int>(n), c_lo, c_hi, nees_f, nees_s0, nees_s, x_lo, x_hi, nees_at, count_at, nees_plain, outside3,
              runs * static_cast<int>(n), worst_z, determined, runs * static_cast<int>(n), worst_ratio);
  EXPECT_GT(nees_c, c_lo);
  EXPECT_LT(nees_c, c_hi);
  EXPECT_GT(nees_f, x_lo);
  EXPECT_LT(nees_f, x_hi);
  EXPECT_GT(nees_s, x_lo);
  EXPECT_LT(nees_s, x_hi);
  EXPECT_GT(nees_s0, x_lo);
  EXPECT_LT(nees_s0, x_hi);
  {
    const auto [a_lo, a_hi] = mean_chi2_interval(count_at, 6);
    EXPECT_GT(nees_at, a_lo);
    EXPECT_LT(nees_at, a_hi);
  }
  // Each normalized error is N(0, 1): of 420, 1.1 are expected beyond 3σ (P(> 5) = 0.5%), and
  // none beyond 4σ (P(any) = 2.6%).
  EXPECT_LE(outside3, 5);
  EXPECT_LT(worst_z, 4.0);
  // The data determine the calibration (else the test would only check the prior).
  EXPECT_LT(worst_ratio, 0.5);
  // Without calibration the same data give a visibly inconsistent filter.
  EXPECT_GT(nees_plain, 20.0 * x_hi);
}

TEST(MekfCalibration, ReinitializationKeepsTheCalibrationAndZeroesTheCrossCovariance) {
  MekfParameters p = monte_carlo_parameters();
  p.reinit_sigma3 = 1e-9;  // re-initialization rule 1 at every epoch after the first
  const CalData d = simulate_calibrated(p, 78);
  Mekf f(p);
  feed_all(f, d);
  const std::vector<MekfEpoch> epochs = f.take_epochs();
  int reinit = 0;
  for (std::size_t i = 1; i < epochs.size(); ++i) {
    const MekfEpoch& e = epochs[i];
    ASSERT_TRUE(e.calibration.has_value());
    if (!e.reinitialized) continue;
    ++reinit;
    EXPECT_FALSE(e.linked);
    // The stars went to QUEST, so nothing updated c: ĉ and P_cc are the prediction's, P_xc is zero.
    EXPECT_EQ(e.calibration->c, e.calibration->c_pred);
    EXPECT_EQ(e.calibration->P_cc, e.calibration->P_cc_pred);
    EXPECT_EQ(e.calibration->P_xc.cwiseAbs().maxCoeff(), 0.0);
    EXPECT_GT(e.calibration->P_xc_pred.cwiseAbs().maxCoeff(), 0.0);
  }
  EXPECT_GT(reinit, 50);
  // Every epoch its own segment: the smoother returns the filtered estimates.
  RtsSmoother sm(f);
  sm.add(epochs);
  const std::vector<SmoothedEpoch> s = sm.smooth();
  ASSERT_EQ(s.size(), epochs.size());
  EXPECT_EQ(s[10].P, epochs[10].P);
}

TEST(MekfCalibration, PlainSmootherRefusesCalibratingEpochs) {
  const MekfParameters p = monte_carlo_parameters();
  const CalData d = simulate_calibrated(p, 79);
  Mekf f(p);
  feed_all(f, d);
  const std::vector<MekfEpoch> epochs = f.take_epochs();
  RtsSmoother plain(p.gyro);
  EXPECT_THROW(plain.add(epochs.front()), SmootherError);
  EXPECT_EQ(RtsSmoother::bytes_per_epoch(0), RtsSmoother::bytes_per_epoch());
  EXPECT_EQ(RtsSmoother::bytes_per_epoch(14), RtsSmoother::bytes_per_epoch() + 8 * (10 * 14 + 14 * 15 / 2));
}

TEST(MekfCalibration, PlainPathIsBitIdenticalToTheDefaultParameters) {
  const MekfParameters p = monte_carlo_parameters();
  const CalData d = simulate_calibrated(p, 77);
  MekfParameters a = small_parameters(2);
  MekfParameters b = a;
  b.calibration = CalibrationGroups{};
  b.calibration.reference_tracker = 1;  // irrelevant with no group on
  Mekf fa(a), fb(b);
  EXPECT_FALSE(fb.calibrating());
  EXPECT_EQ(fb.calibration().layout.size(), 0);
  feed_all(fa, d);
  feed_all(fb, d);
  const std::vector<MekfEpoch> ea = fa.take_epochs(), eb = fb.take_epochs();
  ASSERT_EQ(ea.size(), eb.size());
  for (std::size_t i = 0; i < ea.size(); ++i) {
    EXPECT_EQ(std::memcmp(ea[i].q_I_B.xyzw().data(), eb[i].q_I_B.xyzw().data(), 4 * sizeof(double)), 0);
    EXPECT_EQ(std::memcmp(ea[i].P.data(), eb[i].P.data(), sizeof(Matrix6d)), 0);
    EXPECT_EQ(std::memcmp(ea[i].bias_B.data(), eb[i].bias_B.data(), 3 * sizeof(double)), 0);
    EXPECT_FALSE(eb[i].calibration.has_value());
  }
  EXPECT_TRUE(fb.state().c.size() == 0);
}

// ---------------------------------------------------------------------------------------------
// The fast kernels (fixed-size matrices for the common sizes, structure of a constant c) against
// dense references written here: the augmented RTS with full (6 + n)² matrices and an LU solve,
// and the sequential Joseph update with the full H. Layouts with n = 14 (fixed-size path) and
// n = 2 (latency only: the dynamic path).
// ---------------------------------------------------------------------------------------------

struct DenseAug {
  Quaternion q = Quaternion::identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Eigen::VectorXd c;
  Eigen::MatrixXd P;
};

Eigen::MatrixXd dense_covariance(const Matrix6d& P, const Eigen::MatrixXd& P_xc, const Eigen::MatrixXd& P_cc) {
  const Eigen::Index n = P_cc.rows();
  Eigen::MatrixXd A(6 + n, 6 + n);
  A << P, P_xc, P_xc.transpose(), P_cc;
  return A;
}

// The augmented RTS of docs/estimators.md with every matrix dense: C = P_k Φₐᵀ P_pred⁻¹ over all
// 6 + n rows, the prediction's c part taken from the epoch (c_pred, P_cc_pred) as stored by the filter.
std::vector<DenseAug> dense_augmented_rts(const std::vector<MekfEpoch>& epochs) {
  std::vector<const MekfEpoch*> m;
  for (const MekfEpoch& e : epochs) {
    if (e.kind == MekfEpoch::Kind::measurement) m.push_back(&e);
  }
  std::vector<DenseAug> out(m.size());
  auto filtered = [&](std::size_t k) {
    const MekfEpochCalibration& c = *m[k]->calibration;
    return DenseAug{m[k]->q_I_B, m[k]->bias_B, c.c, dense_covariance(m[k]->P, c.P_xc, c.P_cc)};
  };
  out.back() = filtered(m.size() - 1);
  for (std::size_t k = m.size() - 1; k-- > 0;) {
    const DenseAug f = filtered(k);
    const MekfEpoch& e1 = *m[k + 1];
    if (!e1.linked) {
      out[k] = f;
      continue;
    }
    const MekfEpochCalibration& c1 = *e1.calibration;
    const Eigen::Index n = f.c.size(), N = 6 + n;
    Eigen::MatrixXd Phi = Eigen::MatrixXd::Identity(N, N);
    Phi.topLeftCorner<6, 6>() = e1.Phi;
    Phi.topRightCorner(6, n) = c1.Phi_xc;
    const Eigen::MatrixXd P_pred = dense_covariance(e1.P_pred, c1.P_xc_pred, c1.P_cc_pred);
    const Eigen::MatrixXd C = P_pred.fullPivLu().solve(Phi * f.P).transpose();
    const DenseAug& s1 = out[k + 1];
    Eigen::VectorXd d(N);
    d.head<3>() = boxminus(s1.q, e1.q_pred_I_B);
    d.segment<3>(3) = s1.b - e1.bias_pred_B;
    d.tail(n) = s1.c - c1.c_pred;
    Eigen::MatrixXd Jin = Eigen::MatrixXd::Identity(N, N);
    Jin.topLeftCorner<3, 3>() = right_jacobian_inverse(Eigen::Vector3d(d.head<3>()));
    const Eigen::VectorXd dx = C * d;
    Eigen::MatrixXd P = f.P + C * (Jin * s1.P * Jin.transpose() - P_pred) * C.transpose();
    Eigen::MatrixXd J = Eigen::MatrixXd::Identity(N, N);
    J.topLeftCorner<3, 3>() = right_jacobian(Eigen::Vector3d(dx.head<3>()));
    P = J * P * J.transpose();
    out[k] = DenseAug{boxplus(f.q, Eigen::Vector3d(dx.head<3>())), f.b + dx.segment<3>(3), f.c + dx.tail(n),
                      0.5 * (P + P.transpose())};
  }
  return out;
}

MekfParameters latency_only_parameters() {
  MekfParameters p = monte_carlo_parameters();
  p.calibration.gyro = false;
  p.calibration.alignment = false;
  return p;
}

TEST(MekfCalibration, CalibratingSmootherMatchesADenseAugmentedRts) {
  for (const MekfParameters& p : {monte_carlo_parameters(), latency_only_parameters()}) {
    const CalData d = simulate_calibrated(p, 91);
    Mekf f(p);
    feed_all(f, d);
    const std::vector<MekfEpoch> epochs = f.take_epochs();
    RtsSmoother sm(f);
    sm.add(epochs);
    const std::vector<SmoothedEpoch> s = sm.smooth();
    const std::vector<DenseAug> ref = dense_augmented_rts(epochs);
    ASSERT_EQ(s.size(), ref.size());
    ASSERT_GT(s.size(), 70u);
    double worst_q = 0.0, worst_b = 0.0, worst_P = 0.0;
    for (std::size_t k = 0; k < s.size(); ++k) {
      const Eigen::Vector3d att_sigma = ref[k].P.diagonal().head<3>().cwiseSqrt();
      // Attitude and bias against the reference, relative to their σ (the scale of the
      // smoother's corrections), and P relative to its norm.
      worst_q = std::max(worst_q, boxminus(s[k].q_I_B, ref[k].q).norm() / att_sigma.minCoeff());
      worst_b = std::max(worst_b, ((s[k].bias_B - ref[k].b).array() /
                                   ref[k].P.diagonal().segment<3>(3).cwiseSqrt().array()).abs().maxCoeff());
      worst_P = std::max(worst_P, (s[k].P - ref[k].P.topLeftCorner<6, 6>()).norm() / ref[k].P.topLeftCorner<6, 6>().norm());
    }
    EXPECT_LT(worst_q, 1e-10);
    EXPECT_LT(worst_b, 1e-10);
    EXPECT_LT(worst_P, 1e-10);
    // The comparison is not vacuous: smoothing changed the filtered estimates by far more.
    double changed = 0.0;
    for (std::size_t k = 0; k + 1 < s.size(); ++k) {
      changed = std::max(changed, (s[k].P - epochs[k].P).norm() / epochs[k].P.norm());
    }
    EXPECT_GT(changed, 1e-3);
    // A constant: its smoothed value over the last segment is the last filtered one, calibration().
    const CalibrationEstimate c = sm.calibration();
    // (The latency-only filter meets unmodelled gyro errors and re-initializes now and then: its
    // segments are shorter, but most epochs are still linked.)
    std::size_t last_segment = 0, linked = 0;
    for (std::size_t k = 1; k < epochs.size(); ++k) {
      if (!epochs[k].linked) last_segment = k;
      if (epochs[k].linked) ++linked;
    }
    EXPECT_GT(linked, epochs.size() / 2);
    ASSERT_LT(last_segment + 1, ref.size());
    for (std::size_t k = last_segment; k < ref.size(); ++k) {
      EXPECT_LT((ref[k].c - c.x).norm(), 1e-10 * c.x.norm()) << k;
    }
  }
}

// The calibrating star update against a dense sequential Joseph update (full H = [H_θ 0 H_c],
// L P Lᵀ + σ² K Kᵀ with N × N products), started from each epoch's stored prediction and using
// exactly the stars the filter accepted.
TEST(MekfCalibration, CalibratedStarUpdateMatchesADenseJosephUpdate) {
  for (const MekfParameters& p : {monte_carlo_parameters(), latency_only_parameters()}) {
    const CalData d = simulate_calibrated(p, 92);
    Mekf f(p);
    feed_all(f, d);
    const std::vector<MekfEpoch> epochs = f.take_epochs();
    const CalibrationLayout& layout = f.calibration().layout;
    const Eigen::Index n = layout.size(), N = 6 + n;
    const Eigen::Matrix3d R_B_G = to_rotation_matrix(p.gyro.q_B_G);
    std::size_t ie = 0, compared = 0, stars = 0;
    double worst_q = 0.0, worst_P = 0.0, worst_c = 0.0, worst_y = 0.0;
    for (const MekfEpoch& e : epochs) {
      while (ie < d.exposures.size() && d.exposures[ie].t < e.t) ++ie;
      if (e.kind != MekfEpoch::Kind::measurement || !e.linked || e.reinitialized) continue;
      ASSERT_LT(ie, d.exposures.size());
      const StarExposure& ex = d.exposures[ie];
      ASSERT_EQ(ex.t, e.t);
      const MekfEpochCalibration& ec = *e.calibration;
      // The latency model's rate: the gyro sample covering the exposure, corrected with the
      // prediction's k̂ and b̂.
      const auto g = std::find_if(d.gyro.begin(), d.gyro.end(), [&](const GyroSample& s) { return s.t >= e.t; });
      ASSERT_NE(g, d.gyro.end());
      Eigen::Matrix3d rate = R_B_G;
      if (const auto o = layout.gyro()) {
        rate = R_B_G * (Eigen::Matrix3d::Identity() + gyro_error_matrix(ec.c_pred.segment<9>(*o))).inverse();
      }
      const Eigen::Vector3d omega_B = rate * g->omega_G - e.bias_pred_B;
      Quaternion q = e.q_pred_I_B;
      Eigen::Vector3d b = e.bias_pred_B;
      Eigen::VectorXd c = ec.c_pred;
      Eigen::MatrixXd P = dense_covariance(e.P_pred, ec.P_xc_pred, ec.P_cc_pred);
      for (const MeasurementRecord& r : e.records) {
        if (r.verdict != Verdict::accepted) continue;
        StarObservation obs = ex.stars[r.index];
        if (!(obs.sigma > 0.0)) obs.sigma = p.trackers[ex.tracker].sigma;
        const auto off_S = layout.alignment(ex.tracker);
        const auto off_L = layout.latency(ex.tracker);
        const CalibratedStarResidual res = calibrated_star_residual(
            q, p.trackers[ex.tracker].q_B_S, off_S ? Eigen::Vector3d(c.segment<3>(*off_S)) : Eigen::Vector3d::Zero(),
            off_L ? c[*off_L] : 0.0, omega_B, obs);
        worst_y = std::max(worst_y, (res.y - r.residual.head<2>()).norm() / obs.sigma);
        Eigen::MatrixXd H = Eigen::MatrixXd::Zero(2, N);
        H.leftCols<3>() = res.H_theta;
        if (off_S) H.middleCols<3>(6 + *off_S) = res.H_S;
        if (off_L) H.col(6 + *off_L) = res.H_L;
        const double var = obs.sigma * obs.sigma;
        const Eigen::MatrixXd S = H * P * H.transpose() + var * Eigen::MatrixXd::Identity(2, 2);
        const Eigen::MatrixXd K = P * H.transpose() * S.inverse();
        const Eigen::MatrixXd L = Eigen::MatrixXd::Identity(N, N) - K * H;
        P = L * P * L.transpose() + var * K * K.transpose();
        P = 0.5 * (P + P.transpose()).eval();
        const Eigen::VectorXd dx = K * res.y;
        q = boxplus(q, Eigen::Vector3d(dx.head<3>()));
        b += dx.segment<3>(3);
        c += dx.tail(n);
        ++stars;
      }
      const Eigen::MatrixXd Pf = dense_covariance(e.P, ec.P_xc, ec.P_cc);
      worst_q = std::max(worst_q, boxminus(e.q_I_B, q).norm() / std::sqrt(e.P.diagonal().head<3>().minCoeff()));
      worst_c = std::max(worst_c, ((ec.c - c).array() / Pf.diagonal().tail(n).cwiseSqrt().array()).abs().maxCoeff());
      worst_P = std::max(worst_P, (Pf - P).norm() / Pf.norm());
      ++compared;
    }
    EXPECT_GT(compared, 60u);
    EXPECT_GT(stars, compared);
    EXPECT_LT(worst_y, 1e-10);
    EXPECT_LT(worst_q, 1e-10);
    EXPECT_LT(worst_c, 1e-10);
    EXPECT_LT(worst_P, 1e-10);
  }
}

}  // namespace
}  // namespace hamilton
