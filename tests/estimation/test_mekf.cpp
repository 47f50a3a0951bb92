// The MEKF against theory and independent computations: Farrenkopf's analytic steady state (and
// the scalar Riccati recursion iterated here), the analytic covariance growth of an inertial hold,
// χ² consistency over a Monte Carlo of an independent simulator (below), exact equivalences
// (between-sample timing, resume, rejected measurements change nothing), gap recovery, and the
// covariance staying symmetric positive definite over a simulated week.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/chi_square.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/wahba.hpp>

#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "testing/random.hpp"

#include "testing/mekf_simulation.hpp"

namespace hamilton {
namespace {

Vector6d error_of(const SimData& d, const MekfEpoch& e) {
  Vector6d x;
  x.head<3>() = boxminus(d.truth(e.t), e.q_I_B);  // q_true = q̂ ⊞ δθ
  x.tail<3>() = d.bias_at(e.t) - e.bias_B;
  return x;
}

double min_eigenvalue(const Matrix6d& P) {
  return Eigen::SelfAdjointEigenSolver<Matrix6d>(P, Eigen::EigenvaluesOnly).eigenvalues().minCoeff();
}

// ---------------------------------------------------------------------------------------------
// Farrenkopf's steady state
// ---------------------------------------------------------------------------------------------
// Single-axis discrete steady state of the attitude/bias filter with attitude measurements every
// Δt (R. L. Farrenkopf, "Analytic steady-state accuracy solutions for two common spacecraft
// attitude estimators", J. Guidance and Control 1(4), 282–284, 1978; reproduced in Markley &
// Crassidis 2014, ch. 6, and Crassidis & Junkins, "Optimal Estimation of Dynamic Systems").
// Derivation used here: with Φ = [[1, −Δt], [0, 1]], Q from σ_v, σ_u, H = [1 0], R = σ_n², the
// fixed point of the Riccati recursion with x = (pre-update attitude variance + σ_n²)/σ_n² = ξ²
// satisfies (ξ − 1/ξ)² = S_u (ξ + 1/ξ) + S_v² − S_u²/6, i.e.
//   ξ + 1/ξ = γ := S_u/2 + √(4 + S_v² + S_u²/12),   ξ = (γ + √(γ² − 4))/2,
// with S_u = σ_u Δt^{3/2}/σ_n, S_v = σ_v Δt^{1/2}/σ_n, and then
//   P_att⁺ = σ_n² (1 − ξ⁻²),  P_att⁻ = σ_n² (ξ² − 1),
//   P_bias^± = (σ_n²/Δt²) [S_u (ξ − ξ⁻¹) ± S_u²/2].
struct Steady {
  double att_pre, att_post, bias_pre, bias_post;
};

Steady farrenkopf(double sn, double sv, double su, double dt) {
  const double Su = su * std::pow(dt, 1.5) / sn, Sv = sv * std::sqrt(dt) / sn;
  const double gamma = 0.5 * Su + std::sqrt(4.0 + Sv * Sv + Su * Su / 12.0);
  const double xi = 0.5 * (gamma + std::sqrt(gamma * gamma - 4.0));
  const double s = sn * sn / (dt * dt);
  return {sn * sn * (xi * xi - 1), sn * sn * (1 - 1 / (xi * xi)), s * (Su * (xi - 1 / xi) + 0.5 * Su * Su),
          s * (Su * (xi - 1 / xi) - 0.5 * Su * Su)};
}

// The scalar Riccati recursion, iterated to its fixed point (the independent check).
Steady riccati(double sn, double sv, double su, double dt) {
  Eigen::Matrix2d P = Eigen::Matrix2d::Identity(), Phi, Q, M;
  Phi << 1, -dt, 0, 1;
  Q << sv * sv * dt + su * su * dt * dt * dt / 3, -su * su * dt * dt / 2, -su * su * dt * dt / 2, su * su * dt;
  P(0, 0) = 1e-2;
  P(1, 1) = 1e-8;
  for (int i = 0; i < 1000000; ++i) {
    M = Phi * P * Phi.transpose() + Q;
    const Eigen::Vector2d K = M.col(0) / (M(0, 0) + sn * sn);
    const Eigen::Matrix2d Pn = M - K * M.row(0);
    const bool done = ((Pn - P).cwiseAbs().array() <= 1e-15 * P.cwiseAbs().array()).all();
    P = Pn;
    if (done && i > 10) break;
  }
  M = Phi * P * Phi.transpose() + Q;
  return {M(0, 0), P(0, 0), M(1, 1), P(1, 1)};
}

TEST(MekfFarrenkopf, SteadyStateMatchesAnalyticSolution) {
  struct Case {
    double sn, sv, su, dt, gyro_dt;
  };
  for (const Case c : {Case{1e-4, 3e-5, 3e-6, 1.0, 0.1}, Case{5e-5, 1e-5, 1e-6, 0.5, 0.1},
                       Case{2e-5, 1e-6, 1e-8, 2.0, 0.25}}) {
    const Steady a = farrenkopf(c.sn, c.sv, c.su, c.dt);
    const Steady r = riccati(c.sn, c.sv, c.su, c.dt);
    // The closed form and the recursion agree (checks the derivation).
    EXPECT_NEAR(a.att_pre / r.att_pre, 1.0, 1e-9);
    EXPECT_NEAR(a.att_post / r.att_post, 1.0, 1e-9);
    EXPECT_NEAR(a.bias_pre / r.bias_pre, 1.0, 1e-7);
    EXPECT_NEAR(a.bias_post / r.bias_post, 1.0, 1e-7);

    // The filter: inertial hold (zero rate), identity tracker quaternions with per-axis σ_n.
    MekfParameters p;
    p.gyro.arw = c.sv;
    p.gyro.rrw = c.su;
    p.gyro.bias_sigma = 1e-4;
    p.trackers.push_back(StarTracker{"Q", from_axis_angle(Eigen::Vector3d(1, 2, 3).normalized(), 0.7), 0.0});
    Mekf f(p);
    const int per = static_cast<int>(std::lround(c.dt / c.gyro_dt));
    const int epochs = 6000;
    std::vector<MekfEpoch> tail;
    for (int k = 0; k <= epochs * per; ++k) {
      const double t = k * c.gyro_dt;
      if (k % per == 0) {
        TrackerAttitude m;
        m.t = t;
        m.tracker = 0;
        m.q_I_S = p.trackers[0].q_B_S;  // q_I_B = identity
        m.cov_S = c.sn * c.sn * Eigen::Matrix3d::Identity();
        f.add_attitude(m);
      }
      f.add_gyro(GyroSample{t, Eigen::Vector3d::Zero()});
      std::vector<MekfEpoch> got = f.take_epochs();
      if (!got.empty()) tail = std::move(got);
    }
    f.finish();
    std::vector<MekfEpoch> got = f.take_epochs();
    if (!got.empty()) tail = std::move(got);
    ASSERT_FALSE(tail.empty());
    const MekfEpoch& e = tail.back();
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(e.P_pred(i, i) / a.att_pre, 1.0, 0.01) << i;
      EXPECT_NEAR(e.P(i, i) / a.att_post, 1.0, 0.01) << i;
      EXPECT_NEAR(e.P_pred(i + 3, i + 3) / a.bias_pre, 1.0, 0.01) << i;
      EXPECT_NEAR(e.P(i + 3, i + 3) / a.bias_post, 1.0, 0.01) << i;
    }
    EXPECT_TRUE(e.records.size() == 1 && e.records[0].verdict == Verdict::accepted);
  }
}

// ---------------------------------------------------------------------------------------------
// Covariance growth without updates
// ---------------------------------------------------------------------------------------------
TEST(MekfGap, CovarianceGrowsAsTheAnalyticInertialHoldSolution) {
  const double sv = 2e-6, su = 3e-9, p0 = 1e-9, pb = 4e-14;
  MekfParameters p;
  p.gyro.arw = sv;
  p.gyro.rrw = su;
  p.output_gyro_samples = true;
  Mekf f(p);
  f.initialize(100.0, from_axis_angle(Eigen::Vector3d(Eigen::Vector3d::UnitZ()), 0.3), p0 * Eigen::Matrix3d::Identity(),
               Eigen::Vector3d::Zero(), pb * Eigen::Matrix3d::Identity());
  for (int k = 1; k <= 3 * 3600; ++k) f.add_gyro(GyroSample{100.0 + k, Eigen::Vector3d::Zero()});
  const std::vector<MekfEpoch> ep = f.take_epochs();
  ASSERT_EQ(ep.size(), 3u * 3600u);
  for (std::size_t i = 599; i < ep.size(); i += 600) {
    const double t = ep[i].t - 100.0;
    const double att = p0 + sv * sv * t + su * su * t * t * t / 3 + pb * t * t;
    const double cross = -pb * t - su * su * t * t / 2;
    const double bias = pb + su * su * t;
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(ep[i].P(a, a) / att, 1.0, 1e-9) << t;
      EXPECT_NEAR(ep[i].P(a, a + 3) / cross, 1.0, 1e-9) << t;
      EXPECT_NEAR(ep[i].P(a + 3, a + 3) / bias, 1.0, 1e-9) << t;
    }
    // Axes stay uncoupled in an inertial hold.
    EXPECT_NEAR(ep[i].P(0, 1), 0.0, 1e-12 * att);
  }
}

// ---------------------------------------------------------------------------------------------
// Gap recovery
// ---------------------------------------------------------------------------------------------
// A 3-hour gap during which the true gyro bias jumps (unmodelled): the attitude drifts ~12°,
// far outside the filter's 3σ, so every star of the first exposures after the gap fails the
// gate. Rule 2 re-initializes from QUEST on the second such exposure and the bias is re-learned.
TEST(MekfGap, RecoversFromAThreeHourGapWithABiasedGyro) {
  SimConfig cfg;
  cfg.duration = 1800 + 3 * 3600 + 1800;
  cfg.gyro_dt = 1.0;
  cfg.star_dt = 10.0;
  cfg.rrw = 1e-9;
  cfg.gap_start = 1800.0;
  cfg.gap_end = 1800.0 + 3 * 3600;
  cfg.bias_step_B = Eigen::Vector3d(2e-5, 0, -1e-5);  // ≈ 4 °/h
  const SimData d = simulate(cfg, 7);
  Mekf f(params_for(cfg, 1e-4));
  feed(f, d.gyro, d.exposures);
  const std::vector<MekfEpoch> ep = f.take_epochs();
  std::size_t first_after = 0;
  while (ep[first_after].t < cfg.gap_end) ++first_after;
  // Before the gap: consistent.
  const Vector6d e_before = error_of(d, ep[first_after - 1]);
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(e_before[i]), 4 * std::sqrt(ep[first_after - 1].P(i, i)));
  // The first exposure after the gap is rejected as a whole (star gate), and logged.
  EXPECT_FALSE(ep[first_after].reinitialized);
  for (const MeasurementRecord& r : ep[first_after].records) EXPECT_EQ(r.verdict, Verdict::rejected_star_gate);
  std::size_t logged = 0;
  for (const MeasurementRecord& r : f.rejections()) {
    if (r.t == ep[first_after].t) {
      ++logged;
      EXPECT_EQ(r.verdict, Verdict::rejected_star_gate);
      EXPECT_GT(r.nis, f.coefficients().star_gate);
      EXPECT_FALSE(r.star_id.empty());
    }
  }
  EXPECT_EQ(logged, ep[first_after].records.size());
  // The second re-initializes (no manual reset), and the filter converges again.
  EXPECT_TRUE(ep[first_after + 1].reinitialized);
  EXPECT_FALSE(ep[first_after + 1].linked);
  const MekfEpoch& end = ep.back();
  const Vector6d e_end = error_of(d, end);
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(e_end[i]), 4 * std::sqrt(end.P(i, i))) << i;
    EXPECT_LT(std::abs(e_end[i + 3]), 4 * std::sqrt(end.P(i + 3, i + 3))) << i;
  }
  EXPECT_LT(e_end.head<3>().norm(), 3e-4);
  // After the recovery nothing more is rejected.
  for (std::size_t k = first_after + 2; k < ep.size(); ++k) {
    for (const MeasurementRecord& r : ep[k].records) EXPECT_EQ(r.verdict, Verdict::accepted) << ep[k].t;
  }
}

// Rule 1: a loose bias prior and a 3-hour gap right after initialization make the predicted 3σ
// huge (≈ 1 rad); the first exposure re-initializes from QUEST instead of a linearized update.
TEST(MekfGap, LargePredictedUncertaintyReinitializesFromQuest) {
  SimConfig cfg;
  cfg.duration = 3 * 3600 + 600;
  cfg.gyro_dt = 1.0;
  cfg.star_dt = 10.0;
  cfg.bias0_B = Eigen::Vector3d(5e-5, -3e-5, 4e-5);
  cfg.gap_start = 5.0;
  cfg.gap_end = 3 * 3600;
  const SimData d = simulate(cfg, 8);
  Mekf f(params_for(cfg, 1e-4));
  feed(f, d.gyro, d.exposures);
  const std::vector<MekfEpoch> ep = f.take_epochs();
  ASSERT_GT(ep.size(), 3u);
  EXPECT_TRUE(ep[0].reinitialized);  // initialization at t = 0
  EXPECT_EQ(ep[1].t, 3 * 3600.0);
  EXPECT_GT(3 * std::sqrt(ep[1].P_pred(0, 0)), f.parameters().reinit_sigma3);
  EXPECT_TRUE(ep[1].reinitialized);
  EXPECT_GT(boxminus(d.truth(ep[1].t), ep[1].q_pred_I_B).norm(), 0.3);  // the prediction was far off
  const Vector6d e1 = error_of(d, ep[1]);
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(e1[i]), 4 * std::sqrt(ep[1].P(i, i)));
  const Vector6d e_end = error_of(d, ep.back());
  for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(e_end[i]), 4 * std::sqrt(ep.back().P(i, i)));
}

// ---------------------------------------------------------------------------------------------
// Gating
// ---------------------------------------------------------------------------------------------
TEST(MekfGating, FalseStarIsRejectedLoggedAndChangesNothing) {
  SimConfig cfg;
  cfg.duration = 300;
  const SimData d = simulate(cfg, 11);
  SimData bad = d;
  StarExposure& e = bad.exposures[150];
  StarObservation fake = e.stars[1];
  fake.r_I = rotate(Exp(Eigen::Vector3d(0, 0.002, 0.0)), fake.r_I);  // ≈ 7′ off: a misidentification
  fake.star_id = "FALSE";
  e.stars.insert(e.stars.begin() + 2, fake);
  const MekfParameters p = params_for(cfg, 1e-4);
  Mekf a(p), b(p);
  feed(a, d.gyro, d.exposures);
  feed(b, bad.gyro, bad.exposures);
  ASSERT_EQ(b.rejections().size(), 1u);
  const MeasurementRecord& r = b.rejections()[0];
  EXPECT_EQ(r.t, e.t);
  EXPECT_EQ(r.tracker, 0u);
  EXPECT_EQ(r.index, 2u);
  EXPECT_EQ(r.star_id, "FALSE");
  EXPECT_EQ(r.verdict, Verdict::rejected_star_gate);
  EXPECT_GT(r.nis, 18.42);
  EXPECT_STREQ(to_string(r.verdict), "star gate");
  EXPECT_TRUE(a.rejections().empty());
  const MekfState sa = a.state(), sb = b.state();
  EXPECT_EQ(sa.q_I_B.xyzw(), sb.q_I_B.xyzw());
  EXPECT_EQ(sa.bias_B, sb.bias_B);
  EXPECT_EQ(sa.P, sb.P);
}

// A misidentified star in the very first exposure: QUEST on all its stars would start the filter
// up to the star's error away (≈ 7′ here). The initialization leaves out the inconsistent star,
// logs it, and starts exactly where QUEST on the clean stars starts.
TEST(MekfGating, FalseStarInTheInitializingExposureIsLeftOutAndLogged) {
  SimConfig cfg;
  cfg.duration = 20;
  const SimData d = simulate(cfg, 21);
  SimData bad = d;
  StarExposure& e = bad.exposures[0];
  StarObservation fake = e.stars[1];
  fake.r_I = rotate(Exp(Eigen::Vector3d(0, 0.002, 0.0)), fake.r_I);
  fake.star_id = "FALSE";
  e.stars.insert(e.stars.begin() + 3, fake);
  const MekfParameters p = params_for(cfg, 1e-4);
  Mekf a(p), b(p);
  feed(a, d.gyro, {d.exposures.front()});
  feed(b, bad.gyro, {bad.exposures.front()});
  ASSERT_EQ(b.rejections().size(), 1u);
  const MeasurementRecord& r = b.rejections()[0];
  EXPECT_EQ(r.t, e.t);
  EXPECT_EQ(r.index, 3u);
  EXPECT_EQ(r.star_id, "FALSE");
  EXPECT_EQ(r.verdict, Verdict::rejected_star_gate);
  EXPECT_TRUE(a.rejections().empty());
  // Same stars used, so the same attitude (QUEST is deterministic) up to rounding.
  EXPECT_LT(error_angle(a.state().q_I_B, b.state().q_I_B), 1e-12);
  // And the attitude is right: within 5σ of the truth at the exposure time.
  const double sigma = std::sqrt(a.state().P.topLeftCorner<3, 3>().eigenvalues().real().maxCoeff());
  EXPECT_LT(error_angle(b.state().q_I_B, d.truth(b.state().t)), 5 * sigma);
}

// Each star of the exposure is displaced by 2.8σ in a random direction: with a per-star gate at
// 0.999999 (χ²(2) = 27.6) every star passes it, the exposure's summed NIS fails χ²(2n) at 0.9999.
TEST(MekfGating, ExposureGateRejectsAnExposureWhoseStarsEachPass) {
  SimConfig cfg;
  cfg.duration = 300;
  cfg.stars = 8;
  const SimData d = simulate(cfg, 12);
  SimData bad = d;
  StarExposure& e = bad.exposures[200];
  std::mt19937_64 gen(3);
  std::uniform_real_distribution<double> ang(0.0, 2 * M_PI);
  for (StarObservation& o : e.stars) {
    const Eigen::Vector3d e1 = any_perpendicular(o.b_S), e2 = o.b_S.cross(e1);
    const double a = ang(gen);
    o.b_S = (o.b_S + 2.8 * cfg.trackers[0].sigma * (std::cos(a) * e1 + std::sin(a) * e2)).normalized();
  }
  MekfParameters p = params_for(cfg, 1e-4);
  p.star_gate_probability = 0.999999;
  Mekf f(p), g(p);
  feed(f, bad.gyro, bad.exposures);
  SimData without = d;
  without.exposures.erase(without.exposures.begin() + 200);
  feed(g, without.gyro, without.exposures);
  std::size_t n = 0;
  double sum = 0.0;
  for (const MeasurementRecord& r : f.rejections()) {
    EXPECT_EQ(r.t, e.t);
    EXPECT_EQ(r.verdict, Verdict::rejected_exposure_gate);
    EXPECT_LT(r.nis, f.coefficients().star_gate);
    sum += r.nis;
    ++n;
  }
  EXPECT_EQ(n, 8u);
  EXPECT_GT(sum, chi_square_quantile(0.9999, 16));
  EXPECT_TRUE(same_rotation(f.state().q_I_B, g.state().q_I_B, 1e-15));
  EXPECT_LT((f.state().P - g.state().P).cwiseAbs().maxCoeff(), 1e-24);
}

// ---------------------------------------------------------------------------------------------
// Multiple trackers, initialization
// ---------------------------------------------------------------------------------------------
TEST(MekfTrackers, SimultaneousSingleStarExposuresInitializeTogether) {
  SimConfig cfg;
  cfg.duration = 400;
  cfg.stars = 1;
  cfg.simultaneous = true;
  cfg.trackers = {SimTracker{Quaternion::identity(), 3e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(Eigen::Vector3d::UnitX()), M_PI / 2), 8e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(1, 1, 0).normalized(), 2.0), 5e-5}};
  cfg.q_B_G = from_axis_angle(Eigen::Vector3d(0.3, -0.2, 0.9).normalized(), 1.1);
  cfg.omega_B = Eigen::Vector3d(0.01, -0.02, 0.005);
  const SimData d = simulate(cfg, 13);
  Mekf f(params_for(cfg, 1e-4));
  feed(f, d.gyro, d.exposures);
  const std::vector<MekfEpoch> ep = f.take_epochs();
  ASSERT_FALSE(ep.empty());
  EXPECT_EQ(ep[0].t, 0.0);
  EXPECT_TRUE(ep[0].reinitialized);
  ASSERT_EQ(ep[0].records.size(), 3u);
  for (const MeasurementRecord& r : ep[0].records) EXPECT_EQ(r.verdict, Verdict::used_for_initialization);
  // The initial covariance is QUEST's for the three stars.
  std::vector<StarExposure> first(d.exposures.begin(), d.exposures.begin() + 3);
  std::vector<StarTracker> trackers = params_for(cfg, 1e-4).trackers;
  const WahbaSolution w = quest(vector_pairs(first, trackers));
  EXPECT_TRUE(same_rotation(ep[0].q_I_B, w.q_I_B, 1e-12));
  EXPECT_LT((ep[0].P.topLeftCorner<3, 3>() - w.P_dtheta).norm(), 1e-9 * w.P_dtheta.norm());
  EXPECT_TRUE((ep[0].P.bottomRightCorner<3, 3>().isApprox(1e-8 * Eigen::Matrix3d::Identity(), 1e-12)));
  // Mountings of gyro and trackers applied: consistent to the end, nothing rejected.
  // A 0.9999 gate rejects ~1e-4 of good stars: ~0.1 of the ~1200 here.
  EXPECT_LE(f.rejections().size(), 2u);
  const Vector6d e = error_of(d, ep.back());
  for (int i = 0; i < 6; ++i) EXPECT_LT(std::abs(e[i]), 4 * std::sqrt(ep.back().P(i, i))) << i;
  // A wrong mounting is caught by the gates.
  MekfParameters wrong = params_for(cfg, 1e-4);
  wrong.trackers[1].q_B_S = wrong.trackers[1].q_B_S * Exp(Eigen::Vector3d(0.003, 0, 0));
  Mekf g(wrong);
  feed(g, d.gyro, d.exposures);
  EXPECT_GT(g.rejections().size(), 50u);
}

TEST(MekfTrackers, OneStarAloneCannotInitialize) {
  SimConfig cfg;
  cfg.duration = 30;
  cfg.stars = 1;
  const SimData d = simulate(cfg, 14);
  MekfParameters p = params_for(cfg, 1e-4);
  p.default_bias_sigma = 3e-4;
  p.gyro.bias_sigma.reset();
  Mekf f(p);
  EXPECT_EQ(f.coefficients().bias_sigma, 3e-4);
  feed(f, d.gyro, d.exposures);
  EXPECT_EQ(f.state().status, MekfStatus::uninitialized);
  EXPECT_TRUE(f.take_epochs().empty());
  ASSERT_EQ(f.rejections().size(), d.exposures.size());
  for (const MeasurementRecord& r : f.rejections()) EXPECT_EQ(r.verdict, Verdict::rejected_not_initialized);
}

// ---------------------------------------------------------------------------------------------
// Timing
// ---------------------------------------------------------------------------------------------
// An exposure halfway between gyro samples is processed at its own time: identical to a filter
// on a gyro stream that has a sample at that time (with the rate of the interval containing it).
TEST(MekfTiming, ExposureBetweenGyroSamplesIsProcessedAtItsTime) {
  SimConfig cfg;
  cfg.duration = 200;
  cfg.gyro_dt = 1.0;
  cfg.star_dt = 10.0;
  cfg.star_offset = 0.5;
  cfg.omega_B = Eigen::Vector3d(0.02, -0.03, 0.01);
  const SimData d = simulate(cfg, 15);
  std::vector<GyroSample> dense;
  for (std::size_t k = 0; k < d.gyro.size(); ++k) {
    if (k > 0) {
      const double tm = d.gyro[k].t - 0.5;
      const bool at_exposure = std::any_of(d.exposures.begin(), d.exposures.end(),
                                           [tm](const StarExposure& e) { return e.t == tm; });
      if (at_exposure) dense.push_back(GyroSample{tm, d.gyro[k].omega_G});
    }
    dense.push_back(d.gyro[k]);
  }
  ASSERT_GT(dense.size(), d.gyro.size() + 15);
  const MekfParameters p = params_for(cfg, 1e-4);
  Mekf a(p), b(p);
  feed(a, d.gyro, d.exposures);
  feed(b, dense, d.exposures);
  const std::vector<MekfEpoch> ea = a.take_epochs(), eb = b.take_epochs();
  ASSERT_EQ(ea.size(), eb.size());
  for (std::size_t k = 0; k < ea.size(); ++k) {
    EXPECT_EQ(ea[k].t, eb[k].t);
    EXPECT_TRUE(same_rotation(ea[k].q_I_B, eb[k].q_I_B, 1e-14));
    EXPECT_LT((ea[k].P - eb[k].P).cwiseAbs().maxCoeff(), 1e-12 * ea[k].P.cwiseAbs().maxCoeff());
  }
  EXPECT_TRUE(same_rotation(a.state().q_I_B, b.state().q_I_B, 1e-14));
  EXPECT_TRUE(a.rejections().empty());
  // Processing the same exposures at the next gyro sample instead is measurably wrong. (At
  // constant rate a time shift is a constant body-frame rotation, consistent with the gyro, so
  // the gates cannot see it; the error against the truth can.)
  std::vector<StarExposure> late = d.exposures;
  for (StarExposure& e : late) e.t += 0.5;
  Mekf c(p);
  feed(c, d.gyro, late);
  const std::vector<MekfEpoch> ec = c.take_epochs();
  const double right = boxminus(d.truth(ea.back().t), ea.back().q_I_B).norm();
  const double wrong = boxminus(d.truth(ec.back().t), ec.back().q_I_B).norm();
  EXPECT_LT(right, 4 * std::sqrt(ea.back().P.topLeftCorner<3, 3>().trace()));
  EXPECT_GT(wrong, 0.4 * 0.5 * cfg.omega_B.norm());
}

// samples_per_step > 1 (coning-compensated groups) equals the exact per-sample filter when the
// rate is constant: Φ and Q_d of the group equal the composition of the per-sample ones.
TEST(MekfTiming, ConingGroupsEqualExactStepsAtConstantRate) {
  MekfParameters p;
  p.gyro.arw = 1e-5;
  p.gyro.rrw = 1e-8;
  p.output_gyro_samples = true;
  MekfParameters p4 = p;
  p4.samples_per_step = 4;
  Mekf a(p), b(p4);
  const Quaternion q0 = from_axis_angle(Eigen::Vector3d(1, 0, 1).normalized(), 0.4);
  a.initialize(0.0, q0, 1e-8 * Eigen::Matrix3d::Identity(), Eigen::Vector3d(1e-4, 0, -2e-4));
  b.initialize(0.0, q0, 1e-8 * Eigen::Matrix3d::Identity(), Eigen::Vector3d(1e-4, 0, -2e-4));
  const Eigen::Vector3d w(0.05, -0.02, 0.03);
  for (int k = 1; k <= 40; ++k) {
    a.add_gyro(GyroSample{0.1 * k, w});
    b.add_gyro(GyroSample{0.1 * k, w});
  }
  const std::vector<MekfEpoch> ea = a.take_epochs(), eb = b.take_epochs();
  ASSERT_EQ(ea.size(), 40u);
  ASSERT_EQ(eb.size(), 10u);
  for (std::size_t i = 0; i < eb.size(); ++i) {
    const MekfEpoch& x = ea[4 * i + 3];
    EXPECT_NEAR(x.t, eb[i].t, 1e-12);
    EXPECT_TRUE(same_rotation(x.q_I_B, eb[i].q_I_B, 1e-13));
    EXPECT_LT((x.P - eb[i].P).cwiseAbs().maxCoeff(), 1e-10 * x.P.cwiseAbs().maxCoeff());
  }
}

// ---------------------------------------------------------------------------------------------
// Propagation against the dense textbook products
// ---------------------------------------------------------------------------------------------
// The covariance step uses the block structure of Φ and Q_d, keeps Φ_since_epoch transposed and
// applies the gyro mounting as a matrix: the result must be P ← Φ P Φᵀ + Q_d, F ← Φ F and
// q ← q ⊗ Exp(ω̂ Δt) with the dense 6×6 matrices of gyro_error_transition() and ω̂ from the
// mounting quaternion, to rounding. Both forms of Φ_since_epoch are covered: bottom rows [0 I]
// (every product of transitions) and a general one given to set_state().
TEST(MekfPropagation, EqualsTheDenseProductsForAnyPAndPhiSinceEpoch) {
  testing::Rng rng(71);
  MekfParameters p;
  p.gyro.arw = 2e-5;
  p.gyro.rrw = 3e-8;
  p.gyro.q_B_G = rng.rotation();
  p.output_gyro_samples = true;
  for (const bool general_phi : {false, true}) {
    Mekf f(p);
    MekfState s;
    s.status = MekfStatus::initialized;
    s.q_I_B = rng.rotation();
    s.bias_B = rng.gaussian(1e-3);
    Matrix6d L = Matrix6d::Zero();
    for (int j = 0; j < 6; ++j) {
      for (int i = j; i < 6; ++i) L(i, j) = rng.uniform(-1.0, 1.0) * (i == j ? 1e-3 : 3e-4);
    }
    s.P = L * L.transpose();  // full cross-covariances
    if (general_phi) {
      for (int i = 0; i < 36; ++i) s.Phi_since_epoch(i) = rng.uniform(-1.0, 1.0);
    }
    f.set_state(s);
    Quaternion q = s.q_I_B;
    Matrix6d P = s.P, F = s.Phi_since_epoch;
    double t = 0.0;
    for (int k = 1; k <= 400; ++k) {
      // Rates from 1e-4 to 1 rad/s and steps of 0.01–1 s: both branches of the transition.
      const Eigen::Vector3d omega_G = rng.unit_vector() * std::pow(10.0, rng.uniform(-4, 0));
      const double dt = std::pow(10.0, rng.uniform(-2, 0));
      t += dt;
      ASSERT_EQ(f.add_gyro(GyroSample{t, omega_G}), InputStatus::processed);
      const Eigen::Vector3d omega_hat_B = rotate(p.gyro.q_B_G, omega_G) - s.bias_B;
      const ErrorTransition tr = gyro_error_transition(omega_hat_B, dt, p.gyro.arw, p.gyro.rrw);
      q = propagate(q, omega_hat_B, dt);
      P = tr.Phi * P * tr.Phi.transpose() + tr.Q;
      F = tr.Phi * F;
      const MekfState now = f.state();
      EXPECT_TRUE(testing::SameRotation(now.q_I_B, q, 1e-13)) << k;
      EXPECT_EQ(now.bias_B, s.bias_B);
      EXPECT_LT((now.P - P).cwiseAbs().maxCoeff(), 1e-12 * P.cwiseAbs().maxCoeff()) << k;
      EXPECT_EQ(now.P, now.P.transpose());
      EXPECT_LT((now.Phi_since_epoch - F).cwiseAbs().maxCoeff(), 1e-12 * F.cwiseAbs().maxCoeff()) << k;
      if (!general_phi) {
        EXPECT_EQ(now.Phi_since_epoch.bottomRows<3>(), Matrix6d::Identity().bottomRows<3>());
      }
    }
    const std::vector<MekfEpoch> epochs = f.take_epochs();
    ASSERT_EQ(epochs.size(), 400u);
    EXPECT_EQ(epochs.back().P, f.state().P);
    // Resuming from state() continues with the same Φ_since_epoch, bit for bit.
    Mekf g(p);
    g.set_state(f.state());
    const GyroSample next{t + 0.1, Eigen::Vector3d(0.01, -0.02, 0.03)};
    f.add_gyro(next);
    g.add_gyro(next);
    EXPECT_EQ(f.state().Phi_since_epoch, g.state().Phi_since_epoch);
    EXPECT_EQ(f.state().P, g.state().P);
  }
}

// ---------------------------------------------------------------------------------------------
// State get/set
// ---------------------------------------------------------------------------------------------
TEST(MekfState, ResumeFromAStoredStateGivesIdenticalResults) {
  SimConfig cfg;
  cfg.duration = 400;
  cfg.trackers.push_back(SimTracker{from_axis_angle(Eigen::Vector3d(Eigen::Vector3d::UnitY()), 1.2), 7e-5});
  const SimData d = simulate(cfg, 16);
  const MekfParameters p = params_for(cfg, 1e-4);
  Mekf full(p);
  feed(full, d.gyro, d.exposures);
  const std::vector<MekfEpoch> ef = full.take_epochs();

  const double t_split = 200.0;
  std::vector<GyroSample> g1, g2;
  std::vector<StarExposure> e1, e2;
  for (const GyroSample& g : d.gyro) (g.t <= t_split ? g1 : g2).push_back(g);
  for (const StarExposure& e : d.exposures) (e.t < t_split ? e1 : e2).push_back(e);
  Mekf first(p);
  std::size_t ie = 0;
  for (const GyroSample& g : g1) {
    while (ie < e1.size() && e1[ie].t <= g.t) first.add_exposure(e1[ie++]);
    first.add_gyro(g);
  }
  const MekfState saved = first.state();
  EXPECT_EQ(saved.status, MekfStatus::initialized);
  EXPECT_EQ(saved.t, t_split);
  std::vector<MekfEpoch> er = first.take_epochs();
  Mekf second(p);
  second.set_state(saved);
  feed(second, g2, e2);
  for (MekfEpoch& e : second.take_epochs()) er.push_back(std::move(e));
  ASSERT_EQ(er.size(), ef.size());
  for (std::size_t k = 0; k < ef.size(); ++k) {
    EXPECT_EQ(er[k].t, ef[k].t);
    EXPECT_EQ(er[k].q_I_B.xyzw(), ef[k].q_I_B.xyzw());
    EXPECT_EQ(er[k].bias_B, ef[k].bias_B);
    EXPECT_EQ(er[k].P, ef[k].P);
    EXPECT_EQ(er[k].Phi, ef[k].Phi);
  }
}

TEST(MekfState, InvalidInputIsReportedNotUsed) {
  MekfParameters bad;
  bad.gyro.arw = -1.0;
  EXPECT_THROW(Mekf{bad}, MekfError);
  MekfParameters bad2;
  bad2.star_gate_probability = 1.0;
  EXPECT_THROW(Mekf{bad2}, MekfError);
  MekfParameters bad3;
  bad3.samples_per_step = 0;
  EXPECT_THROW(Mekf{bad3}, MekfError);
  // A gate probability outside (0, 1) is the filter's own parameter error (MekfError), caught
  // before any χ² quantile is computed.
  for (double prob : {0.0, 1.0, std::numeric_limits<double>::quiet_NaN()}) {
    for (double MekfParameters::*field :
         {&MekfParameters::star_gate_probability, &MekfParameters::exposure_gate_probability,
          &MekfParameters::attitude_gate_probability, &MekfParameters::consistency_probability}) {
      MekfParameters bad4;
      bad4.*field = prob;
      EXPECT_THROW(Mekf{bad4}, MekfError) << prob;
    }
  }

  MekfParameters p;
  p.gyro.arw = 1e-5;
  p.trackers.push_back(StarTracker{"A", Quaternion::identity(), 1e-4});
  Mekf f(p);
  MekfState s;
  s.status = MekfStatus::initialized;
  s.P = Matrix6d::Identity();
  s.P(0, 0) = -1.0;
  EXPECT_THROW(f.set_state(s), MekfError);
  s.P = Matrix6d::Identity();
  s.P(0, 1) = 0.5;  // not symmetric
  EXPECT_THROW(f.set_state(s), MekfError);
  EXPECT_THROW(f.initialize(0.0, Quaternion::identity(), -Eigen::Matrix3d::Identity()), MekfError);

  f.initialize(0.0, Quaternion::identity(), 1e-6 * Eigen::Matrix3d::Identity());
  EXPECT_EQ(f.add_gyro(GyroSample{1.0, Eigen::Vector3d(NAN, 0, 0)}), InputStatus::ignored);
  EXPECT_EQ(f.add_gyro(GyroSample{0.0, Eigen::Vector3d::Zero()}), InputStatus::ignored);
  StarExposure e;
  e.t = 0.5;
  e.tracker = 0;
  StarObservation o;
  o.b_S = Eigen::Vector3d(0, 0, 2);  // not unit
  e.stars.push_back(o);
  o.b_S = Eigen::Vector3d::UnitZ();
  o.sigma = -1.0;  // falls back to the tracker's σ: valid
  e.stars.push_back(o);
  StarExposure unknown = e;
  unknown.tracker = 5;
  EXPECT_EQ(f.add_exposure(e), InputStatus::queued);
  EXPECT_EQ(f.add_exposure(unknown), InputStatus::queued);
  EXPECT_EQ(f.add_gyro(GyroSample{1.0, Eigen::Vector3d::Zero()}), InputStatus::processed);
  StarExposure old = e;
  old.t = 0.2;
  EXPECT_EQ(f.add_exposure(old), InputStatus::rejected);
  const auto& rj = f.rejections();
  ASSERT_EQ(rj.size(), 5u);
  EXPECT_EQ(rj[0].verdict, Verdict::rejected_invalid);
  EXPECT_EQ(rj[0].index, 0u);
  EXPECT_EQ(rj[1].verdict, Verdict::rejected_invalid);  // unknown tracker
  EXPECT_EQ(rj[2].verdict, Verdict::rejected_invalid);
  EXPECT_EQ(rj[3].verdict, Verdict::rejected_out_of_order);
  EXPECT_EQ(rj[4].verdict, Verdict::rejected_out_of_order);
  StarExposure later = e;
  later.t = 7.0;
  f.add_exposure(later);
  f.finish();
  EXPECT_EQ(f.rejections().back().verdict, Verdict::rejected_after_last_gyro);
  EXPECT_TRUE(f.state().P.allFinite());
}

// ---------------------------------------------------------------------------------------------
// Long runs and consistency
// ---------------------------------------------------------------------------------------------
// A simulated week of 1 Hz gyro and 0.1 Hz star exposures: P stays symmetric positive definite
// (checked every 6 hours and at the end) and the estimate stays consistent.
TEST(MekfLongRun, CovarianceStaysSymmetricPositiveDefiniteOverAWeek) {
  SimConfig cfg;
  cfg.duration = 7 * 86400.0;
  cfg.gyro_dt = 1.0;
  cfg.star_dt = 10.0;
  cfg.stars = 3;
  cfg.omega_B = Eigen::Vector3d(0.0, 0.0011, 0.0);  // roughly orbit rate
  cfg.rrw = 3e-10;
  const SimData d = simulate(cfg, 17);
  Mekf f(params_for(cfg, 1e-4));
  std::size_t ie = 0, checks = 0;
  double next_check = 6 * 3600.0;
  MekfEpoch last;
  for (const GyroSample& g : d.gyro) {
    while (ie < d.exposures.size() && d.exposures[ie].t <= g.t) f.add_exposure(d.exposures[ie++]);
    f.add_gyro(g);
    if (g.t >= next_check) {
      const MekfState s = f.state();
      EXPECT_EQ(s.P, s.P.transpose());
      EXPECT_GT(min_eigenvalue(s.P), 0.0);
      next_check += 6 * 3600.0;
      ++checks;
      std::vector<MekfEpoch> got = f.take_epochs();
      if (!got.empty()) last = got.back();
    }
  }
  f.finish();
  EXPECT_EQ(checks, 28u);
  const MekfState s = f.state();
  EXPECT_EQ(s.P, s.P.transpose());
  EXPECT_GT(min_eigenvalue(s.P), 0.0);
  std::vector<MekfEpoch> got = f.take_epochs();
  if (!got.empty()) last = got.back();
  EXPECT_EQ(last.t, cfg.duration);
  const Vector6d e = error_of(d, last);
  for (int i = 0; i < 6; ++i) EXPECT_LT(std::abs(e[i]), 5 * std::sqrt(last.P(i, i))) << i;
  // A 0.9999 gate rejects ~1e-4 of good stars: ~18 of the ~181k here.
  const double expected = 1e-4 * 3.0 * static_cast<double>(d.exposures.size());
  EXPECT_LT(static_cast<double>(f.rejections().size()), 3 * expected + 10);
}

// Monte Carlo: 50 runs of a two-tracker scenario; the filter's NEES and its actual errors.
TEST(MekfConsistency, MonteCarloNeesAndRmsMatchTheCovariance) {
  SimConfig cfg;
  cfg.duration = 600;
  cfg.gyro_dt = 0.2;
  cfg.star_dt = 1.0;
  cfg.stars = 4;
  cfg.arw = 2e-5;
  cfg.rrw = 1e-7;
  cfg.trackers = {SimTracker{Quaternion::identity(), 4e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(1, 0, 0), 1.5), 6e-5}};
  cfg.omega_B = Eigen::Vector3d(0.01, 0.004, -0.006);
  const double bias_sigma = 2e-5;
  const int runs = 50;
  std::mt19937_64 gen(99);
  std::normal_distribution<double> n01(0.0, 1.0);
  double nees6_sum = 0.0, nees3_sum = 0.0, nis_sum = 0.0;
  long nis_count = 0;
  Eigen::Vector3d sq_err = Eigen::Vector3d::Zero(), var = Eigen::Vector3d::Zero();
  long count = 0;
  for (int r = 0; r < runs; ++r) {
    SimConfig c = cfg;
    c.bias0_B = bias_sigma * Eigen::Vector3d(n01(gen), n01(gen), n01(gen));  // drawn from the prior
    c.q0_I_B = testing::Rng(1000 + r).rotation();
    const SimData d = simulate(c, 500 + r);
    Mekf f(params_for(c, bias_sigma));
    feed(f, d.gyro, d.exposures);
    double run6 = 0.0, run3 = 0.0;
    int n = 0;
    for (const MekfEpoch& e : f.take_epochs()) {
      for (const MeasurementRecord& rec : e.records) {
        if (rec.verdict == Verdict::accepted) {
          nis_sum += rec.nis;
          ++nis_count;
        }
      }
      const Vector6d x = error_of(d, e);
      run6 += x.dot(e.P.ldlt().solve(x));
      run3 += x.head<3>().dot(e.P.topLeftCorner<3, 3>().ldlt().solve(x.head<3>()));
      sq_err += x.head<3>().cwiseAbs2();
      var += e.P.diagonal().head<3>();
      ++n;
      ++count;
    }
    nees6_sum += run6 / n;
    nees3_sum += run3 / n;
  }
  // The mean over runs of each run's time-averaged NEES, against the 95% interval of χ²(M n)/M.
  const double m6 = nees6_sum / runs, m3 = nees3_sum / runs;
  std::printf("NEES6 %.4f NEES3 %.4f NIS %.4f over %ld\n", m6, m3, nis_sum / nis_count, nis_count);
  // The innovations of a consistent filter are white: their mean NIS against χ²(2N)/N.
  EXPECT_GT(nis_sum, chi_square_quantile(0.025, static_cast<int>(2 * nis_count)));
  EXPECT_LT(nis_sum, chi_square_quantile(0.975, static_cast<int>(2 * nis_count)));
  EXPECT_GT(m6, chi_square_quantile(0.025, 6 * runs) / runs);
  EXPECT_LT(m6, chi_square_quantile(0.975, 6 * runs) / runs);
  EXPECT_GT(m3, chi_square_quantile(0.025, 3 * runs) / runs);
  EXPECT_LT(m3, chi_square_quantile(0.975, 3 * runs) / runs);
  for (int i = 0; i < 3; ++i) {
    const double rms = std::sqrt(sq_err[i] / count), sigma = std::sqrt(var[i] / count);
    std::printf("axis %d rms/sigma %.4f\n", i, rms / sigma);
    EXPECT_NEAR(rms / sigma, 1.0, 0.10) << "axis " << i << " rms " << rms << " sigma " << sigma;
  }
}

}  // namespace
}  // namespace hamilton
