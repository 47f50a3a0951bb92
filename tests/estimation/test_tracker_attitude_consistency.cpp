// Tracker attitude solutions in the MEKF, the RTS smoother and the batch, checked against theory on
// an attitude-only simulation built here (testing/mekf_simulation.hpp for the truth and the gyro:
// constant rate, ARW and RRW; attitudes q_I_S = q_true_I_S ⊗ Exp(v_S), v_S ~ N(0, cov_S) drawn here
// with the anisotropic σ = (5″, 5″, 40″), z_S the boresight):
//   * a Monte Carlo: the mean NEES of the attitude ≈ 3 and RMS error / reported σ ≈ 1 per body axis
//     for all three estimators; smoother and batch agree to a small fraction of σ; the σ about the
//     boresight (in B) is the largest, as cov_S says;
//   * q → −q on every measurement changes nothing;
//   * the same exposures given as stars or as QUEST attitudes (with the QUEST covariance
//     (Σ σᵢ⁻² (I − bᵢbᵢᵀ))⁻¹ in S) give the batch the same σ to a few %.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/smoother.hpp>
#include <hamilton/estimation/wahba.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <utility>
#include <vector>

#include "testing/random.hpp"

#include "testing/mekf_simulation.hpp"

namespace hamilton {
namespace {

constexpr double kArcsec = 4.84813681109536e-6;

SimConfig attitude_config() {
  SimConfig c;
  c.duration = 600.0;
  c.gyro_dt = 1.0;
  c.star_dt = 4.0;
  c.stars = 0;
  c.arw = 1e-5;   // 2e-5 rad over an attitude interval: comparable with the attitude σ
  c.rrw = 1e-8;
  c.omega_B = Eigen::Vector3d(0.003, -0.002, 0.004);  // a slow slew
  c.q0_I_B = from_axis_angle(Eigen::Vector3d(0.3, -0.5, 0.8).normalized(), 1.1);
  // Boresight tilted away from every body axis, so the anisotropy is not axis-aligned in B.
  c.trackers = {SimTracker{from_axis_angle(Eigen::Vector3d(1.0, 1.0, 0.0).normalized(), 0.6), 0.0}};
  return c;
}

Eigen::Matrix3d attitude_cov() {
  const Eigen::Vector3d sigma(5 * kArcsec, 5 * kArcsec, 40 * kArcsec);
  return sigma.array().square().matrix().asDiagonal();
}

std::vector<TrackerAttitude> simulate_attitudes(const SimData& d, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Matrix3d C = Eigen::LLT<Eigen::Matrix3d>(attitude_cov()).matrixL();
  std::vector<TrackerAttitude> out;
  for (const StarExposure& e : d.exposures) {
    TrackerAttitude m;
    m.t = e.t;
    m.tracker = 0;
    m.cov_S = attitude_cov();
    const Eigen::Vector3d z(n01(gen), n01(gen), n01(gen));
    m.q_I_S = d.truth(e.t) * d.cfg.trackers[0].q_B_S * Exp(Eigen::Vector3d(C * z));
    out.push_back(m);
  }
  return out;
}

batch::BatchOptions batch_options() {
  batch::BatchOptions o;
  o.bias_model = batch::BiasModel::random_walk;
  return o;
}

struct Estimate {
  double t;
  Quaternion q;
  Eigen::Matrix3d P;
};

struct RunResult {
  std::vector<Estimate> mekf, smoother, batch;
  std::size_t rejected = 0;  // measurements the MEKF's gate rejected
};

RunResult run_all(const SimData& d, const std::vector<TrackerAttitude>& att) {
  // No gating: the batch (without editing) uses every measurement, so the filter and smoother must
  // too for the two to solve the same problem (a 0.9999 gate rejects one of ~3000 good ones).
  MekfParameters p = params_for(d.cfg, 1e-4);
  p.gating = false;
  RunResult out;
  Mekf f(p);
  feed(f, d.gyro, {}, att);
  RtsSmoother sm(f.parameters().gyro);
  out.rejected = f.rejections().size();
  for (const MekfEpoch& e : f.take_epochs()) {
    if (e.kind != MekfEpoch::Kind::measurement) continue;
    out.mekf.push_back({e.t, e.q_I_B, e.P.topLeftCorner<3, 3>()});
    sm.add(e);
  }
  for (const SmoothedEpoch& s : sm.smooth()) out.smoother.push_back({s.t, s.q_I_B, s.P.topLeftCorner<3, 3>()});
  GyroModel gyro = p.gyro;
  const batch::BatchResult b = batch::solve_batch(gyro, p.trackers, d.gyro, {}, att, batch_options());
  for (const batch::BatchEpoch& e : b.epochs) out.batch.push_back({e.t, e.q_I_B, e.P.topLeftCorner<3, 3>()});
  return out;
}

struct Stats {
  double nees_sum = 0.0;
  Eigen::Vector3d err2 = Eigen::Vector3d::Zero(), var = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  void add(const SimData& d, const Estimate& e) {
    const Eigen::Vector3d dtheta = boxminus(d.truth(e.t), e.q);  // q_true = q̂ ⊞ δθ
    nees_sum += dtheta.dot(e.P.ldlt().solve(dtheta));
    err2 += dtheta.cwiseAbs2();
    var += e.P.diagonal();
    ++n;
  }
  double nees() const { return nees_sum / static_cast<double>(n); }
  Eigen::Vector3d ratio() const { return (err2.array() / var.array()).sqrt(); }
};

TEST(TrackerAttitudeConsistency, MonteCarloNeesAndSigmaForMekfSmootherAndBatch) {
  const int runs = 20;
  Stats mekf, smoother, batch;
  double max_gap = 0.0, max_sigma_ratio_dev = 0.0, anisotropy = HUGE_VAL;
  const SimConfig cfg = attitude_config();
  const Eigen::Vector3d bore_B = rotate(cfg.trackers[0].q_B_S, Eigen::Vector3d::UnitZ());
  for (int run = 0; run < runs; ++run) {
    const SimData d = simulate(cfg, 1000 + run);
    const std::vector<TrackerAttitude> att = simulate_attitudes(d, 2000 + run);
    const RunResult r = run_all(d, att);
    ASSERT_EQ(r.mekf.size(), att.size());
    ASSERT_EQ(r.smoother.size(), att.size());
    ASSERT_EQ(r.batch.size(), att.size());
    EXPECT_EQ(r.rejected, 0U);
    for (std::size_t k = 0; k < att.size(); ++k) {
      // The filter's first epochs carry its initialization transient; 40 s are skipped.
      if (r.mekf[k].t >= 40.0) mekf.add(d, r.mekf[k]);
      smoother.add(d, r.smoother[k]);
      batch.add(d, r.batch[k]);
      // Smoother and batch: the same linear-Gaussian problem, solved two ways.
      const Eigen::Vector3d gap = boxminus(r.batch[k].q, r.smoother[k].q);
      max_gap = std::max(max_gap, std::sqrt(gap.dot(r.batch[k].P.ldlt().solve(gap))));
      for (int i = 0; i < 3; ++i) {
        max_sigma_ratio_dev =
            std::max(max_sigma_ratio_dev, std::abs(std::sqrt(r.batch[k].P(i, i) / r.smoother[k].P(i, i)) - 1.0));
      }
      // Anisotropy in B: σ along the boresight against the largest σ across it.
      const Eigen::Matrix3d& P = r.batch[k].P;
      const Eigen::Vector3d e1 = any_perpendicular(bore_B), e2 = bore_B.cross(e1);
      const double s_bore = std::sqrt(bore_B.dot(P * bore_B));
      const double s_perp = std::sqrt(std::max(e1.dot(P * e1), e2.dot(P * e2)));
      anisotropy = std::min(anisotropy, s_bore / s_perp);
    }
  }
  for (const Stats* s : {&mekf, &smoother, &batch}) {
    const char* name = s == &mekf ? "mekf" : s == &smoother ? "smoother" : "batch";
    EXPECT_GT(s->nees(), 2.4) << name;
    EXPECT_LT(s->nees(), 3.6) << name;
    for (int i = 0; i < 3; ++i) {
      EXPECT_GT(s->ratio()[i], 0.85) << name << " axis " << i;
      EXPECT_LT(s->ratio()[i], 1.15) << name << " axis " << i;
    }
    std::printf("%-8s NEES %.3f  RMS/sigma %.3f %.3f %.3f\n", name, s->nees(), s->ratio()[0], s->ratio()[1],
                s->ratio()[2]);
  }
  std::printf("smoother-batch: max gap %.3g sigma, max sigma ratio deviation %.3g; boresight/cross sigma >= %.2f\n",
              max_gap, max_sigma_ratio_dev, anisotropy);
  EXPECT_LT(max_gap, 0.05);
  EXPECT_LT(max_sigma_ratio_dev, 0.02);
  EXPECT_GT(anisotropy, 2.0);
}

Quaternion negated(const Quaternion& q) { return Quaternion::from_xyzw(-q.x(), -q.y(), -q.z(), -q.w()); }

TEST(TrackerAttitudeConsistency, NegatingEveryMeasuredQuaternionChangesNothing) {
  const SimConfig cfg = attitude_config();
  const SimData d = simulate(cfg, 77);
  const std::vector<TrackerAttitude> att = simulate_attitudes(d, 78);
  std::vector<TrackerAttitude> neg = att;
  for (TrackerAttitude& m : neg) m.q_I_S = negated(m.q_I_S);
  const RunResult a = run_all(d, att), b = run_all(d, neg);
  using Series = std::pair<const std::vector<Estimate>*, const std::vector<Estimate>*>;
  const std::vector<Series> series = {{&a.mekf, &b.mekf}, {&a.smoother, &b.smoother}, {&a.batch, &b.batch}};
  for (const auto& [x, y] : series) {
    ASSERT_EQ(x->size(), y->size());
    for (std::size_t k = 0; k < x->size(); ++k) {
      EXPECT_LT(error_angle((*x)[k].q, (*y)[k].q), 1e-12) << k;
      EXPECT_LT(((*x)[k].P - (*y)[k].P).cwiseAbs().maxCoeff(), 1e-9 * (*x)[k].P.cwiseAbs().maxCoeff()) << k;
    }
  }
}

TEST(TrackerAttitudeConsistency, QuestAttitudesCarryTheInformationOfTheirStars) {
  SimConfig cfg = attitude_config();
  cfg.stars = 6;
  cfg.trackers[0].sigma = 5 * kArcsec;
  const SimData d = simulate(cfg, 91);
  const MekfParameters p = params_for(cfg, 1e-4);
  // Each exposure as one QUEST attitude of S in I, with its first-order covariance in S.
  std::vector<TrackerAttitude> att;
  for (const StarExposure& e : d.exposures) {
    std::vector<VectorPair> pairs;
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (const StarObservation& o : e.stars) {
      const double s = p.trackers[0].sigma;
      pairs.push_back(VectorPair{o.b_S, o.r_I, s});
      info += (Eigen::Matrix3d::Identity() - o.b_S * o.b_S.transpose()) / (s * s);
    }
    TrackerAttitude m;
    m.t = e.t;
    m.q_I_S = quest(pairs).q_I_B;  // the "body" of these pairs is S
    m.cov_S = info.inverse();
    m.cov_S = 0.5 * (m.cov_S + m.cov_S.transpose()).eval();
    att.push_back(m);
  }
  const batch::BatchResult stars = batch::solve_batch(p.gyro, p.trackers, d.gyro, d.exposures, batch_options());
  const batch::BatchResult quat = batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, att, batch_options());
  ASSERT_EQ(stars.epochs.size(), quat.epochs.size());
  double worst = 0.0, worst_gap = 0.0;
  for (std::size_t k = 0; k < stars.epochs.size(); ++k) {
    for (int i = 0; i < 3; ++i) {
      worst = std::max(worst, std::abs(std::sqrt(quat.epochs[k].P(i, i) / stars.epochs[k].P(i, i)) - 1.0));
    }
    const Eigen::Vector3d gap = boxminus(quat.epochs[k].q_I_B, stars.epochs[k].q_I_B);
    const Eigen::Matrix3d P = stars.epochs[k].P.topLeftCorner<3, 3>();
    worst_gap = std::max(worst_gap, std::sqrt(gap.dot(P.ldlt().solve(gap))));
  }
  std::printf("stars vs QUEST attitudes: sigma within %.3g, estimates within %.3g sigma\n", worst, worst_gap);
  EXPECT_LT(worst, 0.03);
  EXPECT_LT(worst_gap, 0.1);
  EXPECT_EQ(quat.attitudes_used, att.size());
  EXPECT_EQ(quat.stars_used, 0U);
}

TEST(TrackerAttitudeBatch, EditsAGrossAttitudeAndReportsIt) {
  const SimConfig cfg = attitude_config();
  const SimData d = simulate(cfg, 55);
  std::vector<TrackerAttitude> att = simulate_attitudes(d, 56);
  // One solution 200″ off about the cross-boresight x_S: ρ ≈ 200/5/√3 ≈ 23.
  const std::size_t bad = 60;
  const Eigen::Vector3d offset(200 * kArcsec, 0.0, 0.0);
  att[bad].q_I_S = att[bad].q_I_S * Exp(offset);
  const MekfParameters p = params_for(cfg, 1e-4);
  batch::BatchOptions o = batch_options();
  o.edit_sigma = 3.0;
  const batch::BatchResult r = batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, att, o);
  ASSERT_EQ(r.edits.size(), 1U);
  const batch::EditRecord& e = r.edits[0];
  EXPECT_EQ(e.kind, batch::EditedMeasurement::tracker_attitude);
  EXPECT_EQ(e.t, att[bad].t);
  EXPECT_EQ(e.index, 0U);
  EXPECT_EQ(e.dof, 3);
  EXPECT_GT(e.normalized_residual, 15.0);
  // The edited solution's residual is the planted offset plus ordinary noise (σ ≤ 40″ per axis).
  EXPECT_LT((e.residual - offset).norm(), 5 * 40 * kArcsec) << e.residual.transpose() / kArcsec;
  EXPECT_EQ(r.attitudes_used, att.size() - 1);
  EXPECT_GT(r.attitude_rms, 0.8);
  EXPECT_LT(r.attitude_rms, 1.2);
}

TEST(TrackerAttitudeBatch, StarsAndAttitudesOfOneTrackerAtTheSameTimesCombine) {
  SimConfig cfg = attitude_config();
  cfg.stars = 4;
  cfg.trackers[0].sigma = 10 * kArcsec;
  cfg.duration = 200.0;
  const SimData d = simulate(cfg, 61);
  std::vector<TrackerAttitude> att = simulate_attitudes(d, 62);
  // Half the attitudes at their exposures' times, the other half 1 s later (a gyro time).
  for (std::size_t i = 1; i < att.size(); i += 2) {
    att[i].t += 1.0;
    att[i].q_I_S = d.truth(att[i].t) * cfg.trackers[0].q_B_S * Exp(boxminus(att[i].q_I_S, d.truth(att[i].t - 1.0) * cfg.trackers[0].q_B_S));
  }
  const MekfParameters p = params_for(cfg, 1e-4);
  const batch::BatchResult stars = batch::solve_batch(p.gyro, p.trackers, d.gyro, d.exposures, batch_options());
  const batch::BatchResult both = batch::solve_batch(p.gyro, p.trackers, d.gyro, d.exposures, att, batch_options());
  EXPECT_EQ(both.epochs.size(), d.exposures.size() + att.size() / 2);
  EXPECT_EQ(both.attitudes_used, att.size());
  EXPECT_EQ(both.stars_used, stars.stars_used);
  // At the shared times the attitude adds information: every σ shrinks.
  std::size_t j = 0;
  for (const batch::BatchEpoch& e : both.epochs) {
    while (j < stars.epochs.size() && stars.epochs[j].t < e.t) ++j;
    if (j == stars.epochs.size() || stars.epochs[j].t != e.t) continue;
    for (int i = 0; i < 3; ++i) EXPECT_LT(e.P(i, i), stars.epochs[j].P(i, i)) << e.t;
    EXPECT_LT(error_angle(e.q_I_B, d.truth(e.t)), 5 * std::sqrt(e.P.topLeftCorner<3, 3>().trace()));
  }
}

TEST(TrackerAttitudeBatch, RejectsInvalidAttitudes) {
  const SimConfig cfg = attitude_config();
  const SimData d = simulate(cfg, 71);
  const std::vector<TrackerAttitude> good = simulate_attitudes(d, 72);
  const MekfParameters p = params_for(cfg, 1e-4);
  auto solve = [&](const std::vector<TrackerAttitude>& a) {
    return batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, a, batch_options());
  };
  std::vector<TrackerAttitude> a = good;
  a[3].tracker = 1;
  EXPECT_THROW(solve(a), batch::BatchError);
  a = good;
  a[3].q_I_S = Quaternion::from_xyzw(0, 0, 0.5, 0.5);
  EXPECT_THROW(solve(a), batch::BatchError);
  a = good;
  a[3].cov_S(1, 1) = 0.0;
  EXPECT_THROW(solve(a), batch::BatchError);
  a = good;
  a[3].cov_S(0, 2) = 1e-12;
  EXPECT_THROW(solve(a), batch::BatchError);
  a = good;
  a.back().t = d.gyro.back().t + 1.0;  // not covered by the gyro
  EXPECT_THROW(solve(a), batch::BatchError);
  EXPECT_THROW(solve({}), batch::BatchError);  // no measurement at all
}

TEST(TrackerAttitudeCalibration, MekfAndBatchEstimateATrackerAlignmentFromItsAttitudes) {
  // The calibrated model: two trackers give attitudes at the same times; tracker 1 is truly mounted
  // at q_B_S ⊗ Exp(δ_S). Tracker 0 is the reference, so δ_S of tracker 1 is determined (its latency,
  // at a constant rate, would not be: a shift along the trajectory fits the gyro too). A short
  // Monte Carlo checks the estimates against their σ.
  const double as = kArcsec;
  const Eigen::Vector3d delta_true(100 * as, -50 * as, 200 * as);
  SimConfig cfg = attitude_config();
  cfg.duration = 200.0;
  cfg.trackers.push_back(SimTracker{from_axis_angle(Eigen::Vector3d(0.0, 1.0, 0.2).normalized(), -0.9), 0.0});
  cfg.simultaneous = true;
  const int runs = 8;
  double z2_mekf = 0.0, z2_batch = 0.0;
  std::mt19937_64 gen(900);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Matrix3d C = Eigen::LLT<Eigen::Matrix3d>(attitude_cov()).matrixL();
  for (int run = 0; run < runs; ++run) {
    const SimData d = simulate(cfg, 500 + run);
    std::vector<TrackerAttitude> att;
    for (const StarExposure& e : d.exposures) {
      TrackerAttitude m;
      m.t = e.t;
      m.tracker = e.tracker;
      m.cov_S = attitude_cov();
      Quaternion q_B_S = cfg.trackers[e.tracker].q_B_S;
      if (e.tracker == 1) q_B_S = q_B_S * Exp(delta_true);
      m.q_I_S = d.truth(e.t) * q_B_S * Exp(Eigen::Vector3d(C * Eigen::Vector3d(n01(gen), n01(gen), n01(gen))));
      att.push_back(m);
    }
    MekfParameters p = params_for(cfg, 1e-4);
    p.calibration.alignment = true;
    Mekf f(p);
    feed(f, d.gyro, {}, att);
    const CalibrationEstimate cm = f.calibration();
    ASSERT_EQ(cm.x.size(), 3);
    batch::BatchOptions o = batch_options();
    o.calibration.alignment = true;
    const batch::BatchResult b = batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, att, o);
    ASSERT_TRUE(b.calibration.has_value());
    const CalibrationEstimate& cb = *b.calibration;
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT(cb.sigma(i), 0.2 * cb.prior_sigma[i]) << i;
      EXPECT_NEAR(cb.sigma(i) / cm.sigma(i), 1.0, 0.1) << i;
      z2_mekf += std::pow((cm.x[i] - delta_true[i]) / cm.sigma(i), 2);
      z2_batch += std::pow((cb.x[i] - delta_true[i]) / cb.sigma(i), 2);
    }
    if (run == 0) {
      // Without the alignment model the same data are inconsistent with the attitude σ.
      const batch::BatchResult plain = batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, att, batch_options());
      EXPECT_GT(plain.attitude_rms, 2.0);
      EXPECT_LT(b.attitude_rms, 1.3);
      std::printf("alignment: attitude RMS %.2f without, %.2f with calibration\n", plain.attitude_rms, b.attitude_rms);
    }
  }
  // Σ z² over 8 runs × 3 components is χ²(24): 99.9 % below 51.2.
  std::printf("alignment: chi2(24) of the estimates: MEKF %.2f, batch %.2f\n", z2_mekf, z2_batch);
  EXPECT_LT(z2_mekf, 51.2);
  EXPECT_LT(z2_batch, 51.2);
  EXPECT_GT(z2_batch, 8.6);  // 0.1 % below: the σ is not too large either
}

TEST(TrackerAttitudeBatch, WindowsOverAttitudesAgreeWithOneWindow) {
  const SimConfig cfg = attitude_config();
  const SimData d = simulate(cfg, 81);
  const std::vector<TrackerAttitude> att = simulate_attitudes(d, 82);
  const MekfParameters p = params_for(cfg, 1e-4);
  const batch::BatchResult one = batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, att, batch_options());
  batch::BatchOptions o = batch_options();
  o.window_seconds = 300.0;
  o.window_overlap_seconds = 100.0;
  const batch::BatchResult win = batch::solve_batch(p.gyro, p.trackers, d.gyro, {}, att, o);
  ASSERT_GT(win.windows, 1U);
  ASSERT_EQ(win.epochs.size(), one.epochs.size());
  EXPECT_EQ(win.cross.size() + 1, win.epochs.size());
  double worst = 0.0;
  for (std::size_t k = 0; k < one.epochs.size(); ++k) {
    const Eigen::Vector3d gap = boxminus(win.epochs[k].q_I_B, one.epochs[k].q_I_B);
    const Eigen::Matrix3d P = one.epochs[k].P.topLeftCorner<3, 3>();
    worst = std::max(worst, std::sqrt(gap.dot(P.ldlt().solve(gap))));
  }
  // Windows lose the information beyond their ends (docs/batch.md, joins): a fraction of σ.
  std::printf("windows vs one window: worst %.3g sigma (%zu windows)\n", worst, win.windows);
  EXPECT_LT(worst, 0.5);
}

}  // namespace
}  // namespace hamilton
