// Gyro preintegration, against independent computations:
//   * Δq: the core's per-sample propagate() over the same samples (and partial pieces);
//   * J_b: numeric differentiation by re-integrating at b̄ ± h;
//   * the first-order bias correction: its error is second order in δb;
//   * Σ: Monte Carlo over simulated ARW noise (including large per-sample angles, where the
//     J_r J_rᵀ factor is visible, and partial samples, where the Δt²/T factor is);
//   * Σ: the MEKF's gyro_error_transition accumulated over the interval, for a constant rate;
//   * composition: (i, m] then (m, j] composes to (i, j].
// The calibrated preintegration (J_k, the gyro scale factor / misalignment Jacobian):
//   * at k̄ = 0 it is the default preintegration bit for bit;
//   * Δq at k̄ ≠ 0: per-sample propagation of the rates corrected by an independently inverted I + K̄;
//   * J_k: numeric differentiation of the full re-preintegration at k̄ ± h e_i, at realistic rates;
//   * the joint first-order (b, k) correction: its error is second order; composition of J_k.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include "batch/preintegration.hpp"
#include <hamilton/estimation/calibration.hpp>
#include <hamilton/estimation/models.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "testing/random.hpp"

namespace hamilton::batch::detail {
namespace {

using testing::Rng;
using testing::SameRotation;

// A gyro record: row 0 starts the clock at t0; rows 1..n carry mean rates over jittered intervals
// of about dt. Rates in G: smooth-ish random body motion.
std::vector<GyroSample> random_record(Rng& rng, int n, double t0, double dt, double rate_sigma) {
  std::vector<GyroSample> rec;
  rec.push_back({t0, Eigen::Vector3d::Zero()});
  Eigen::Vector3d w = rng.gaussian(rate_sigma);
  for (int k = 1; k <= n; ++k) {
    w = 0.9 * w + rng.gaussian(0.3 * rate_sigma);
    rec.push_back({rec.back().t + dt * rng.uniform(0.8, 1.2), w});
  }
  return rec;
}

GyroModel random_gyro(Rng& rng, double arw) {
  GyroModel g;
  g.q_B_G = rng.rotation();
  g.arw = arw;
  g.rrw = 0.0;
  return g;
}

// Reference: the core's exact step per (piece of a) sample, rate of the row that ends it.
Quaternion propagate_reference(const std::vector<GyroSample>& rec, double t_i, double t_j, const Eigen::Vector3d& b,
                               const GyroModel& g) {
  Quaternion q = Quaternion::identity();
  for (std::size_t k = 1; k < rec.size(); ++k) {
    const double a = std::max(rec[k - 1].t, t_i), e = std::min(rec[k].t, t_j);
    if (e <= a) continue;
    const Eigen::Vector3d w_B = to_rotation_matrix(g.q_B_G) * rec[k].omega_G - b;
    q = propagate(q, w_B, e - a);
  }
  return q;
}

// Sample covariance of the whitened errors z = C⁻¹ δφ (Σ = C Cᵀ) against I, with a bound of
// ~5 standard errors for n samples.
void expect_whitened_identity(const std::vector<Eigen::Vector3d>& errors, const Eigen::Matrix3d& sigma) {
  const Eigen::LLT<Eigen::Matrix3d> llt(sigma);
  ASSERT_EQ(llt.info(), Eigen::Success);
  const double n = static_cast<double>(errors.size());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& e : errors) {
    const Eigen::Vector3d z = llt.matrixL().solve(e);
    mean += z / n;
    S += z * z.transpose() / n;
  }
  EXPECT_LT(mean.cwiseAbs().maxCoeff(), 5.0 / std::sqrt(n)) << mean.transpose();
  EXPECT_LT((S - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 5.0 * std::sqrt(2.0 / n)) << "\n" << S;
}

TEST(Preintegration, DeltaQEqualsPerSamplePropagation) {
  Rng rng(801);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const auto rec = random_record(rng, 20, rng.uniform(-100, 100), 0.1, 0.5);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.01);
    // Epochs at sample time stamps (whole samples) and anywhere (partial ones).
    const double t_i = (n % 2) ? rec[3].t : rng.uniform(rec[0].t, rec[5].t);
    const double t_j = (n % 2) ? rec[17].t : rng.uniform(rec[10].t, rec[20].t);
    const PreintegratedRotation p = preintegrate_gyro(rec, t_i, t_j, b, g);
    EXPECT_TRUE(SameRotation(p.delta_q, propagate_reference(rec, t_i, t_j, b, g), 1e-13));
    EXPECT_EQ(p.t_i, t_i);
    EXPECT_EQ(p.t_j, t_j);
    EXPECT_EQ(p.bias_lin_B, b);
    EXPECT_NEAR(p.delta_q.norm(), 1.0, 1e-15);
  }
}

TEST(Preintegration, PartialIntervalsUseTheRateOfTheRowThatEndsThem) {
  const std::vector<GyroSample> rec = {
      {0.0, Eigen::Vector3d(9, 9, 9)},  // starts the clock: its rate applies to nothing
      {1.0, Eigen::Vector3d(0.1, 0, 0)},
      {2.0, Eigen::Vector3d(0, 0.2, 0)},
      {3.0, Eigen::Vector3d(0, 0, 0.3)},
  };
  GyroModel g;  // identity mounting
  g.arw = 1e-3;
  const Eigen::Vector3d b = Eigen::Vector3d::Zero();
  // (0.25, 0.75]: inside row 1's interval.
  PreintegratedRotation p = preintegrate_gyro(rec, 0.25, 0.75, b, g);
  EXPECT_EQ(p.intervals, 1u);
  EXPECT_TRUE(SameRotation(p.delta_q, axis_rotation(Axis::X, 0.05), 1e-15));
  // The piece's rate error is the whole sample's, N(0, σ²/1 s), over 0.5 s: σ² · 0.25 s² / 1 s.
  EXPECT_NEAR(p.covariance(0, 0), 1e-6 * 0.25, 1e-18);
  // (0.5, 2.25]: half of row 1, all of row 2, a quarter of row 3.
  p = preintegrate_gyro(rec, 0.5, 2.25, b, g);
  EXPECT_EQ(p.intervals, 3u);
  const Quaternion expected = axis_rotation(Axis::X, 0.05) * axis_rotation(Axis::Y, 0.2) * axis_rotation(Axis::Z, 0.075);
  EXPECT_TRUE(SameRotation(p.delta_q, expected, 1e-15));
  // Epochs exactly at time stamps: whole samples only.
  p = preintegrate_gyro(rec, 1.0, 3.0, b, g);
  EXPECT_EQ(p.intervals, 2u);
  EXPECT_TRUE(SameRotation(p.delta_q, axis_rotation(Axis::Y, 0.2) * axis_rotation(Axis::Z, 0.3), 1e-15));
  // The first row's time is usable as t_i; the last row's as t_j.
  p = preintegrate_gyro(rec, 0.0, 3.0, b, g);
  EXPECT_EQ(p.intervals, 3u);
}

TEST(Preintegration, RejectsBadInput) {
  Rng rng(802);
  auto rec = random_record(rng, 10, 0.0, 0.1, 0.1);
  GyroModel g;
  g.arw = 1e-4;
  const Eigen::Vector3d b = Eigen::Vector3d::Zero();
  EXPECT_THROW(preintegrate_gyro(rec, 0.5, 0.5, b, g), PreintegrationError);
  EXPECT_THROW(preintegrate_gyro(rec, 0.6, 0.5, b, g), PreintegrationError);
  EXPECT_THROW(preintegrate_gyro(rec, -0.01, 0.5, b, g), PreintegrationError);        // before the record
  EXPECT_THROW(preintegrate_gyro(rec, 0.1, rec.back().t + 1e-9, b, g), PreintegrationError);  // after it
  EXPECT_THROW(preintegrate_gyro(rec, std::nan(""), 0.5, b, g), PreintegrationError);
  EXPECT_THROW(preintegrate_gyro(rec, 0.1, 0.5, Eigen::Vector3d(std::nan(""), 0, 0), g), PreintegrationError);
  EXPECT_THROW(preintegrate_gyro(std::vector<GyroSample>{}, 0.1, 0.5, b, g), PreintegrationError);
  GyroModel bad = g;
  bad.arw = -1.0;
  EXPECT_THROW(preintegrate_gyro(rec, 0.1, 0.5, b, bad), PreintegrationError);
  bad = g;
  bad.q_B_G = Quaternion::from_xyzw(0, 0, 0, 2);
  EXPECT_THROW(preintegrate_gyro(rec, 0.1, 0.5, b, bad), PreintegrationError);
  auto nan_rate = rec;
  nan_rate[3].omega_G.x() = std::numeric_limits<double>::infinity();
  EXPECT_THROW(preintegrate_gyro(nan_rate, 0.0, rec.back().t, b, g), PreintegrationError);
  auto unsorted = rec;
  unsorted[4].t = unsorted[2].t;
  EXPECT_THROW(preintegrate_gyro(unsorted, 0.0, rec.back().t, b, g), PreintegrationError);
  RotationPreintegrator pre(0.0, b, 1e-4);
  EXPECT_THROW(pre.add(Eigen::Vector3d::Zero(), 0.0), PreintegrationError);
  EXPECT_THROW(pre.add(Eigen::Vector3d::Zero(), 0.2, 0.1), PreintegrationError);
}

TEST(Preintegration, BiasJacobianMatchesReintegration) {
  Rng rng(803);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const auto rec = random_record(rng, 15, 0.0, 0.2, 0.8);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.02);
    const double t_i = rng.uniform(rec[0].t, rec[2].t), t_j = rng.uniform(rec[12].t, rec[15].t);
    const PreintegratedRotation p = preintegrate_gyro(rec, t_i, t_j, b, g);
    auto dtheta = [&](const Eigen::Vector3d& bb) {
      return boxminus(preintegrate_gyro(rec, t_i, t_j, bb, g).delta_q, p.delta_q);
    };
    const Eigen::Matrix3d Jn = testing::numeric_jacobian<3, 3>(dtheta, b, 1e-6);
    EXPECT_LT((p.J_dtheta_b - Jn).cwiseAbs().maxCoeff(), 1e-7 * (1.0 + Jn.cwiseAbs().maxCoeff())) << "\n"
                                                                                                   << p.J_dtheta_b << "\n"
                                                                                                   << Jn;
  }
}

// Δq(b̄ + δb) ≈ Δq(b̄) ⊗ Exp(J_b δb): the error of the correction falls with |δb|², and the
// correction removes almost all of the first-order change.
TEST(Preintegration, FirstOrderBiasCorrectionHasSecondOrderError) {
  Rng rng(804);
  for (int n = 0; n < 200; ++n) {
    const auto rec = random_record(rng, 30, 0.0, 0.1, 0.5);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.01);
    const PreintegratedRotation p = preintegrate_gyro(rec, rec[0].t, rec.back().t, b, g);
    const Eigen::Vector3d u = rng.unit_vector();
    auto correction_error = [&](double s) {
      const Eigen::Vector3d db = s * u;
      const Quaternion exact = preintegrate_gyro(rec, rec[0].t, rec.back().t, b + db, g).delta_q;
      return error_angle(p.corrected(b + db), exact);
    };
    const double e1 = correction_error(2e-3), e2 = correction_error(1e-3);
    EXPECT_GT(e1 / e2, 3.6) << e1 << " " << e2;
    EXPECT_LT(e1 / e2, 4.4) << e1 << " " << e2;
    const Eigen::Vector3d db = 2e-3 * u;
    const double uncorrected = error_angle(p.delta_q, preintegrate_gyro(rec, rec[0].t, rec.back().t, b + db, g).delta_q);
    EXPECT_NEAR(uncorrected, (p.J_dtheta_b * db).norm(), 0.05 * uncorrected);
    EXPECT_LT(e1, 0.05 * uncorrected);
  }
}

// The gyro's measured mean rate carries η ~ N(0, σ²/T_k I) per sample of length T_k (the true rate
// is constant over each sample: the model mean-rate samples define).
std::vector<GyroSample> add_arw(Rng& rng, const std::vector<GyroSample>& clean, double arw) {
  std::vector<GyroSample> noisy = clean;
  for (std::size_t k = 1; k < noisy.size(); ++k) {
    noisy[k].omega_G += rng.gaussian(arw / std::sqrt(noisy[k].t - noisy[k - 1].t));
  }
  return noisy;
}

void check_monte_carlo(Rng& rng, const std::vector<GyroSample>& clean, const GyroModel& g, const Eigen::Vector3d& b,
                       double t_i, double t_j, int trials) {
  const PreintegratedRotation ref = preintegrate_gyro(clean, t_i, t_j, b, g);
  std::vector<Eigen::Vector3d> errors;
  for (int n = 0; n < trials; ++n) {
    const PreintegratedRotation noisy = preintegrate_gyro(add_arw(rng, clean, g.arw), t_i, t_j, b, g);
    errors.push_back(boxminus(noisy.delta_q, ref.delta_q));
  }
  expect_whitened_identity(errors, ref.covariance);
}

TEST(Preintegration, CovarianceMatchesMonteCarlo) {
  Rng rng(805);
  const auto rec = random_record(rng, 40, 0.0, 0.1, 0.5);
  const GyroModel g = random_gyro(rng, 1e-3);
  check_monte_carlo(rng, rec, g, rng.gaussian(0.01), rec[0].t, rec.back().t, 2000);
  check_monte_carlo(rng, rec, g, rng.gaussian(0.01), 0.5 * (rec[2].t + rec[3].t), 0.3 * rec[30].t + 0.7 * rec[31].t,
                    2000);
}

// With 2 rad per sample about a fixed axis, J_r J_rᵀ shrinks the variance across the axis to
// 2(1 − cos 2)/4 ≈ 0.71 of the variance along it; Monte Carlo must see that (an isotropic σ²Δt I
// would be off by 1.4 across the axis).
TEST(Preintegration, CovarianceMatchesMonteCarloForLargeAnglesPerSample) {
  Rng rng(806);
  std::vector<GyroSample> rec = {{0.0, Eigen::Vector3d::Zero()}};
  const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
  for (int k = 1; k <= 5; ++k) rec.push_back({k * 1.0, 2.0 * axis});
  GyroModel g;
  g.arw = 1e-4;
  const PreintegratedRotation p = preintegrate_gyro(rec, 0.0, 5.0, Eigen::Vector3d::Zero(), g);
  const double along = axis.dot(p.covariance * axis);
  const Eigen::Vector3d perp = axis.unitOrthogonal();
  EXPECT_NEAR(along, 5e-8, 1e-20);
  EXPECT_NEAR(perp.dot(p.covariance * perp), 5e-8 * 2 * (1 - std::cos(2.0)) / 4, 1e-20);
  check_monte_carlo(rng, rec, g, Eigen::Vector3d::Zero(), 0.0, 5.0, 2000);
}

// An interval inside one sample of 1 s: the rate error is that of the whole sample, so 0.3 s of
// it has variance σ² · 0.09 s, not σ² · 0.3 s.
TEST(Preintegration, CovarianceMatchesMonteCarloForAPartialSample) {
  Rng rng(807);
  const std::vector<GyroSample> rec = {{0.0, Eigen::Vector3d::Zero()}, {1.0, Eigen::Vector3d(0.1, 0.2, -0.1)}};
  GyroModel g;
  g.arw = 1e-3;
  const PreintegratedRotation p = preintegrate_gyro(rec, 0.4, 0.7, Eigen::Vector3d::Zero(), g);
  EXPECT_NEAR(p.covariance.trace() / 3, 1e-6 * 0.09, 1e-6 * 0.09 * 1e-3);
  check_monte_carlo(rng, rec, g, Eigen::Vector3d::Zero(), 0.4, 0.7, 2000);
}

// The MEKF and the preintegration share the noise model: for a constant rate and zero RRW, Σ equals
// the attitude block of P ← Φ P Φᵀ + Q_d (gyro_error_transition, P0 = 0). They differ only by the
// intra-sample noise model (σ²Δt J_r J_rᵀ vs σ²Δt I, relative |φ_k|²/12), which halving the
// sample interval must shrink four-fold.
TEST(Preintegration, CovarianceMatchesTheMekfPropagation) {
  Rng rng(808);
  for (int n = 0; n < 50; ++n) {
    const Eigen::Vector3d w = rng.gaussian(0.05);
    const Eigen::Vector3d b = rng.gaussian(1e-3);
    const double arw = 1e-4, T = 10.0;
    auto difference = [&](int samples) {
      const double dt = T / samples;
      RotationPreintegrator pre(0.0, b, arw);
      Matrix6d P = Matrix6d::Zero();
      const ErrorTransition tr = gyro_error_transition(w - b, dt, arw, 0.0);
      for (int k = 0; k < samples; ++k) {
        pre.add(w, dt);
        P = tr.Phi * P * tr.Phi.transpose() + tr.Q;
      }
      const Eigen::Matrix3d mekf = P.topLeftCorner<3, 3>();
      EXPECT_TRUE(SameRotation(pre.result().delta_q, Exp(Eigen::Vector3d((w - b) * T)), 1e-12));
      return (pre.result().covariance - mekf).cwiseAbs().maxCoeff() / mekf.cwiseAbs().maxCoeff();
    };
    const double d1 = difference(100), d2 = difference(200);
    const double phi2 = std::pow((w - b).norm() * T / 100, 2);
    EXPECT_LT(d1, phi2 / 12 * (1 + 1e-6) + 1e-13);
    if (phi2 > 1e-8) {
      EXPECT_NEAR(d1 / d2, 4.0, 0.1) << d1 << " " << d2;
    }
  }
}

// Zero rate: J_r = I, so the two models coincide exactly: σ² T I.
TEST(Preintegration, CovarianceForZeroRateIsArwSquaredTimesT) {
  RotationPreintegrator pre(0.0, Eigen::Vector3d(0.01, 0, 0), 2e-4);
  for (int k = 0; k < 10; ++k) pre.add(Eigen::Vector3d(0.01, 0, 0), 0.5);
  EXPECT_LT((pre.result().covariance - 4e-8 * 5.0 * Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-22);
  EXPECT_LT((pre.result().J_dtheta_b + 5.0 * Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff(), 1e-14);
}

// (i, m] ∘ (m, j] = (i, j]: Δq_ij = Δq_im Δq_mj, J_ij = R_mjᵀ J_im + J_mj, and — for m at a sample
// time stamp — Σ_ij = R_mjᵀ Σ_im R_mj + Σ_mj.
TEST(Preintegration, ComposesOverASplitEpoch) {
  Rng rng(809);
  for (int n = 0; n < testing::kRandomTrials; ++n) {
    const auto rec = random_record(rng, 12, 0.0, 0.1, 0.7);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.01);
    const double t_i = rng.uniform(rec[0].t, rec[2].t), t_j = rng.uniform(rec[10].t, rec[12].t);
    const bool at_stamp = n % 2 == 0;
    const double t_m = at_stamp ? rec[6].t : rng.uniform(rec[5].t, rec[6].t);
    const PreintegratedRotation ij = preintegrate_gyro(rec, t_i, t_j, b, g);
    const PreintegratedRotation im = preintegrate_gyro(rec, t_i, t_m, b, g);
    const PreintegratedRotation mj = preintegrate_gyro(rec, t_m, t_j, b, g);
    const Eigen::Matrix3d R_mj = to_rotation_matrix(mj.delta_q);
    EXPECT_TRUE(SameRotation(ij.delta_q, im.delta_q * mj.delta_q, 1e-13));
    EXPECT_LT((ij.J_dtheta_b - (R_mj.transpose() * im.J_dtheta_b + mj.J_dtheta_b)).cwiseAbs().maxCoeff(), 1e-13);
    const Eigen::Matrix3d composed = R_mj.transpose() * im.covariance * R_mj + mj.covariance;
    if (at_stamp) {
      EXPECT_LT((ij.covariance - composed).cwiseAbs().maxCoeff(), 1e-12 * ij.covariance.norm());
    } else {
      // Splitting sample 6 into pieces a and b gives each its own share σ²a²/T and σ²b²/T and drops
      // their correlation: the whole has σ²(a + b)²/T. To first order in the small per-piece angles
      // the missing part has trace 2ab σ²/T per axis (the trace is invariant under the rotations).
      const double T = rec[6].t - rec[5].t, a = t_m - rec[5].t, bb = rec[6].t - t_m;
      const double expected = 3 * 2 * a * bb * g.arw * g.arw / T;
      EXPECT_NEAR((ij.covariance - composed).trace(), expected, 1e-2 * expected);
    }
  }
}

// ---- gyro scale factor and misalignment (J_k) ------------------------------------------------

GyroErrorVector random_k(Rng& rng, double sigma) {
  GyroErrorVector k;
  for (int i = 0; i < 9; i += 3) k.segment<3>(i) = rng.gaussian(sigma);
  return k;
}

// A realistic record: 10 Hz, about 0.6°/s about every gyro axis (slowly varying), over 0 … 12 s.
std::vector<GyroSample> realistic_record(Rng& rng) {
  const double rate = 0.6 * std::numbers::pi / 180.0;
  std::vector<GyroSample> rec = {{0.0, Eigen::Vector3d::Zero()}};
  const Eigen::Vector3d sign(1.0, -1.0, 1.0);
  for (int k = 1; k <= 120; ++k) {
    const double t = 0.1 * k;
    rec.push_back({t, Eigen::Vector3d(rate * sign.array() * (1.0 + 0.2 * std::sin(0.3 * t))) + rng.gaussian(1e-5)});
  }
  return rec;
}

TEST(CalibratedPreintegration, AtZeroKIsTheDefaultBitForBit) {
  Rng rng(851);
  for (int n = 0; n < 200; ++n) {
    const auto rec = random_record(rng, 20, rng.uniform(-100, 100), 0.1, 0.5);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.01);
    const double t_i = rng.uniform(rec[0].t, rec[5].t), t_j = rng.uniform(rec[10].t, rec[20].t);
    const PreintegratedRotation d = preintegrate_gyro(rec, t_i, t_j, b, g);
    const CalibratedPreintegratedRotation c = preintegrate_gyro_calibrated(rec, t_i, t_j, b, GyroErrorVector::Zero(), g);
    EXPECT_EQ(c.rotation.delta_q.xyzw(), d.delta_q.xyzw());
    EXPECT_EQ(c.rotation.covariance, d.covariance);
    EXPECT_EQ(c.rotation.J_dtheta_b, d.J_dtheta_b);
    EXPECT_EQ(c.rotation.t_i, d.t_i);
    EXPECT_EQ(c.rotation.t_j, d.t_j);
    EXPECT_EQ(c.rotation.intervals, d.intervals);
    EXPECT_EQ(c.k_lin, GyroErrorVector::Zero());
    EXPECT_GT(c.J_dtheta_k.cwiseAbs().maxCoeff(), 0.0);
  }
}

TEST(CalibratedPreintegration, ErrorMatrixAndRateMatrixAgree) {
  Rng rng(852);
  for (int n = 0; n < 100; ++n) {
    const GyroErrorVector k = random_k(rng, 1.0);
    const Eigen::Vector3d v = rng.gaussian(1.0);
    const Eigen::Matrix3d K = gyro_error_matrix(k);
    EXPECT_EQ(K(0, 1), k[1]);
    EXPECT_EQ(K(1, 0), k[3]);
    EXPECT_EQ(K(2, 1), k[7]);
    EXPECT_LT((K * v - gyro_error_rate_matrix(v) * k).cwiseAbs().maxCoeff(), 1e-14);
  }
}

// Δq at k̄ uses the exact (I + K̄)⁻¹: the core's per-sample steps on the corrected rates.
TEST(CalibratedPreintegration, DeltaQUsesTheExactInverse) {
  Rng rng(853);
  for (int n = 0; n < 200; ++n) {
    const auto rec = random_record(rng, 20, 0.0, 0.1, 0.5);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.01);
    const GyroErrorVector k = random_k(rng, 0.05);
    GyroCalibration cal;
    cal.scale_factor = Eigen::Vector3d(k[0], k[4], k[8]);
    cal.misalignment = gyro_error_matrix(k);
    cal.misalignment.diagonal().setZero();
    std::vector<GyroSample> corrected = rec;
    for (GyroSample& s : corrected) s.omega_G = corrected_rate(cal, s.omega_G);
    const double t_i = rng.uniform(rec[0].t, rec[5].t), t_j = rng.uniform(rec[10].t, rec[20].t);
    const CalibratedPreintegratedRotation c = preintegrate_gyro_calibrated(rec, t_i, t_j, b, k, g);
    EXPECT_TRUE(SameRotation(c.rotation.delta_q, propagate_reference(corrected, t_i, t_j, b, g), 1e-13));
    EXPECT_EQ(c.k_lin, k);
  }
}

void expect_k_jacobian_matches_reintegration(const std::vector<GyroSample>& rec, double t_i, double t_j,
                                             const Eigen::Vector3d& b, const GyroErrorVector& k_lin,
                                             const GyroModel& g) {
  const CalibratedPreintegratedRotation p = preintegrate_gyro_calibrated(rec, t_i, t_j, b, k_lin, g);
  auto dtheta = [&](const GyroErrorVector& k) {
    return boxminus(preintegrate_gyro_calibrated(rec, t_i, t_j, b, k, g).rotation.delta_q, p.rotation.delta_q);
  };
  const Matrix39d Jn = testing::numeric_jacobian<3, 9>(dtheta, k_lin, 1e-6);
  EXPECT_LT((p.J_dtheta_k - Jn).cwiseAbs().maxCoeff(), 1e-7 * Jn.cwiseAbs().maxCoeff()) << "\n"
                                                                                        << p.J_dtheta_k << "\n"
                                                                                        << Jn;
  // J_b is unchanged in form at k̄ ≠ 0 (the bias is removed after the correction).
  auto dtheta_b = [&](const Eigen::Vector3d& bb) {
    return boxminus(preintegrate_gyro_calibrated(rec, t_i, t_j, bb, k_lin, g).rotation.delta_q, p.rotation.delta_q);
  };
  const Eigen::Matrix3d Jbn = testing::numeric_jacobian<3, 3>(dtheta_b, b, 1e-6);
  EXPECT_LT((p.rotation.J_dtheta_b - Jbn).cwiseAbs().maxCoeff(), 1e-7 * Jbn.cwiseAbs().maxCoeff());
}

// 10 s intervals at 10 Hz and 0.6°/s with partial first and last samples, at K̄ = 0, at a
// realistic K̄ (1000 ppm) and at a large one (5%, where A⁻¹ ≠ I is visible in ∂ω/∂k).
TEST(CalibratedPreintegration, GyroErrorJacobianMatchesReintegrationAtRealisticRates) {
  Rng rng(854);
  for (int n = 0; n < 30; ++n) {
    const auto rec = realistic_record(rng);
    const GyroModel g = random_gyro(rng, 1e-5);
    const Eigen::Vector3d b = rng.gaussian(1e-5);
    const double t_i = rng.uniform(0.5, 1.5);
    const double t_j = t_i + 10.0;
    const double k_sigma = n % 3 == 0 ? 0.0 : (n % 3 == 1 ? 1e-3 : 0.05);
    expect_k_jacobian_matches_reintegration(rec, t_i, t_j, b, random_k(rng, k_sigma), g);
  }
}

TEST(CalibratedPreintegration, GyroErrorJacobianMatchesReintegrationForFastMotion) {
  Rng rng(855);
  for (int n = 0; n < 200; ++n) {
    const auto rec = random_record(rng, 15, 0.0, 0.2, 0.8);
    const GyroModel g = random_gyro(rng, 1e-4);
    const double t_i = rng.uniform(rec[0].t, rec[2].t), t_j = rng.uniform(rec[12].t, rec[15].t);
    expect_k_jacobian_matches_reintegration(rec, t_i, t_j, rng.gaussian(0.02), random_k(rng, 0.05), g);
  }
}

// Δq(b̄ + δb, k̄ + δk) ≈ Δq(b̄, k̄) ⊗ Exp(J_b δb + J_k δk): second-order error in (δb, δk).
TEST(CalibratedPreintegration, FirstOrderCorrectionHasSecondOrderError) {
  Rng rng(856);
  for (int n = 0; n < 200; ++n) {
    const bool realistic = n % 2 == 0;
    const auto rec = realistic ? realistic_record(rng) : random_record(rng, 30, 0.0, 0.1, 0.5);
    const double t_i = realistic ? 0.55 : rec[0].t, t_j = realistic ? 10.55 : rec.back().t;
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(realistic ? 1e-5 : 1e-2);
    const GyroErrorVector k_lin = random_k(rng, 1e-3);
    const CalibratedPreintegratedRotation p = preintegrate_gyro_calibrated(rec, t_i, t_j, b, k_lin, g);
    const GyroErrorVector u = random_k(rng, 1.0).normalized();
    const Eigen::Vector3d ub = rng.unit_vector() * (n % 4 < 2 ? 0.0 : 1e-3);  // half of them: k alone
    auto correction_error = [&](double s) {
      const GyroErrorVector k = k_lin + s * u;
      const Eigen::Vector3d bb = b + s * ub;
      const Quaternion exact = preintegrate_gyro_calibrated(rec, t_i, t_j, bb, k, g).rotation.delta_q;
      return error_angle(p.corrected(bb, k), exact);
    };
    const double e1 = correction_error(2e-3), e2 = correction_error(1e-3);
    EXPECT_GT(e1 / e2, 3.6) << e1 << " " << e2;
    EXPECT_LT(e1 / e2, 4.4) << e1 << " " << e2;
    const GyroErrorVector dk = 2e-3 * u;
    const Eigen::Vector3d db = 2e-3 * ub;
    const double uncorrected =
        error_angle(p.rotation.delta_q, preintegrate_gyro_calibrated(rec, t_i, t_j, b + db, k_lin + dk, g).rotation.delta_q);
    EXPECT_NEAR(uncorrected, (p.rotation.J_dtheta_b * db + p.J_dtheta_k * dk).norm(), 0.05 * uncorrected);
    EXPECT_LT(e1, 0.05 * uncorrected);
  }
}

// (i, m] ∘ (m, j]: J_k,ij = R_mjᵀ J_k,im + J_k,mj, like J_b.
TEST(CalibratedPreintegration, GyroErrorJacobianComposesOverASplitEpoch) {
  Rng rng(857);
  for (int n = 0; n < 200; ++n) {
    const auto rec = random_record(rng, 12, 0.0, 0.1, 0.7);
    const GyroModel g = random_gyro(rng, 1e-4);
    const Eigen::Vector3d b = rng.gaussian(0.01);
    const GyroErrorVector k = random_k(rng, 0.02);
    const double t_i = rng.uniform(rec[0].t, rec[2].t), t_j = rng.uniform(rec[10].t, rec[12].t);
    const double t_m = rng.uniform(rec[5].t, rec[6].t);
    const auto ij = preintegrate_gyro_calibrated(rec, t_i, t_j, b, k, g);
    const auto im = preintegrate_gyro_calibrated(rec, t_i, t_m, b, k, g);
    const auto mj = preintegrate_gyro_calibrated(rec, t_m, t_j, b, k, g);
    const Eigen::Matrix3d R_mj = to_rotation_matrix(mj.rotation.delta_q);
    EXPECT_LT((ij.J_dtheta_k - (R_mj.transpose() * im.J_dtheta_k + mj.J_dtheta_k)).cwiseAbs().maxCoeff(), 1e-13);
  }
}

TEST(CalibratedPreintegration, RejectsBadInput) {
  Rng rng(858);
  const auto rec = random_record(rng, 10, 0.0, 0.1, 0.1);
  GyroModel g;
  g.arw = 1e-4;
  const Eigen::Vector3d b = Eigen::Vector3d::Zero();
  GyroErrorVector k = GyroErrorVector::Zero();
  EXPECT_NO_THROW(preintegrate_gyro_calibrated(rec, 0.1, 0.5, b, k, g));
  EXPECT_THROW(preintegrate_gyro_calibrated(rec, 0.5, 0.5, b, k, g), PreintegrationError);
  EXPECT_THROW(preintegrate_gyro_calibrated(rec, -0.01, 0.5, b, k, g), PreintegrationError);
  k[5] = std::nan("");
  EXPECT_THROW(preintegrate_gyro_calibrated(rec, 0.1, 0.5, b, k, g), PreintegrationError);
  k = GyroErrorVector::Zero();
  k[0] = k[4] = k[8] = -1.0;  // I + K = 0
  EXPECT_THROW(preintegrate_gyro_calibrated(rec, 0.1, 0.5, b, k, g), PreintegrationError);
  k = GyroErrorVector::Zero();
  EXPECT_THROW(CalibratedRotationPreintegrator(0.0, b, k, Quaternion::from_xyzw(0, 0, 0, 2), 1e-4), PreintegrationError);
  EXPECT_THROW(CalibratedRotationPreintegrator(0.0, b, k, Quaternion::identity(), -1.0), PreintegrationError);
  CalibratedRotationPreintegrator pre(0.0, b, k, Quaternion::identity(), 1e-4);
  EXPECT_THROW(pre.add(Eigen::Vector3d::Zero(), 0.0), PreintegrationError);
  EXPECT_THROW(pre.add(Eigen::Vector3d(std::nan(""), 0, 0), 0.1), PreintegrationError);
  EXPECT_EQ(pre.result().rotation.intervals, 0u);
}

}  // namespace
}  // namespace hamilton::batch::detail
