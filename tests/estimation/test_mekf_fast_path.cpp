// The plain MEKF's per-sample and per-star arithmetic against a frozen copy of the previous
// implementation (issue 15: results identical to rounding). The reference below is the code of
// Mekf::covariance_step and Mekf::update_with_stars as they were before the fast path (commit
// 40df695), written on plain matrices: the textbook products it was itself tested against
// (test_mekf.cpp, "Propagation against the dense textbook products"), the Joseph form as two rank-2
// corrections, star_residual of models.hpp. The filter must agree with it on random inputs and on
// a short simulated run to 1e-12 of the largest entry (P, Φ) and 1e-12 rad (attitude), with the
// same verdicts.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

#include "testing/mekf_simulation.hpp"
#include "testing/random.hpp"

namespace hamilton {
namespace {

// ---------------------------------------------------------------------------------------------
// The frozen reference
// ---------------------------------------------------------------------------------------------
struct RefFilter {
  Quaternion q = Quaternion::identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Matrix6d P = Matrix6d::Zero();
  Matrix6d phi_T = Matrix6d::Identity();  // Φ_since_epoch, transposed

  // Mekf::covariance_step before the fast path (bottom rows of Φ_since_epoch [0 I]).
  void covariance_step(const Eigen::Vector3d& omega_hat_B, double dt, double arw, double rrw) {
    const ErrorTransitionBlocks tr = gyro_error_transition_blocks(omega_hat_B, dt, arw, rrw);
    Eigen::Matrix<double, 6, 3> Mt;
    Mt.topRows<3>() = tr.A.transpose();
    Mt.bottomRows<3>() = tr.B.transpose();
    const Eigen::Matrix<double, 6, 3> Z = P * Mt;
    for (int j = 0; j < 3; ++j) {
      for (int i = j; i < 3; ++i) P(i, j) = P(j, i) = Mt.col(i).dot(Z.col(j)) + tr.Q11(i, j);
    }
    for (int j = 0; j < 3; ++j) {
      for (int i = 0; i < 3; ++i) P(3 + i, j) = P(j, 3 + i) = Z(3 + i, j) + tr.Q12(j, i);
    }
    for (int j = 3; j < 6; ++j) {
      P(j, j) += tr.q22;
      for (int i = j + 1; i < 6; ++i) P(i, j) = P(j, i) = 0.5 * (P(i, j) + P(j, i));
    }
    const Eigen::Matrix<double, 6, 3> G = phi_T.leftCols<3>();
    for (int j = 0; j < 3; ++j) {
      phi_T.col(j) = G.col(0) * tr.A(j, 0) + G.col(1) * tr.A(j, 1) + G.col(2) * tr.A(j, 2);
    }
    phi_T.bottomLeftCorner<3, 3>() += tr.B.transpose();
  }

  void propagate_step(const Eigen::Vector3d& omega_hat_B, double dt, double arw, double rrw) {
    q = propagate(q, omega_hat_B, dt);
    covariance_step(omega_hat_B, dt, arw, rrw);
  }

  // Mekf::update_with_stars before the fast path, for one exposure: the verdict of each star
  // (accepted, star gate or exposure gate) into `verdicts`, the NIS into `nis`.
  void update(const StarExposure& e, const StarTracker& tracker, const MekfCoefficients& c, double exposure_probability,
              std::vector<Verdict>& verdicts, std::vector<double>& nis_out) {
    Quaternion qt = q;
    Eigen::Vector3d bt = b;
    Matrix6d Pt = P;
    double nis_sum = 0.0;
    std::vector<std::size_t> accepted;
    for (std::size_t k = 0; k < e.stars.size(); ++k) {
      StarObservation obs = e.stars[k];
      if (!(obs.sigma > 0.0)) obs.sigma = tracker.sigma;
      const StarResidual r = star_residual(qt, tracker.q_B_S, obs);
      const double var = obs.sigma * obs.sigma;
      const Eigen::Matrix<double, 6, 2> PHt = Pt.leftCols<3>() * r.H.transpose();
      const Eigen::Matrix2d S = r.H * PHt.topRows<3>() + var * Eigen::Matrix2d::Identity();
      const Eigen::Matrix2d S_inv = S.inverse();
      const double nis = r.y.dot(S_inv * r.y);
      nis_out.push_back(nis);
      if (!(nis <= c.star_gate)) {
        verdicts.push_back(Verdict::rejected_star_gate);
        continue;
      }
      verdicts.push_back(Verdict::accepted);
      const Eigen::Matrix<double, 6, 2> K = PHt * S_inv;
      const Vector6d dx = K * r.y;
      const Matrix6d LP = Pt - K * PHt.transpose();
      const Eigen::Matrix<double, 6, 2> LPHt = LP.leftCols<3>() * r.H.transpose();
      Pt = LP - LPHt * K.transpose() + var * K * K.transpose();
      Pt = 0.5 * (Pt + Pt.transpose()).eval();
      qt = boxplus(qt, Eigen::Vector3d(dx.head<3>()));
      bt += dx.tail<3>();
      nis_sum += nis;
      accepted.push_back(verdicts.size() - 1);
    }
    if (accepted.empty()) return;
    if (!(nis_sum <= c.exposure_gate_for(accepted.size(), exposure_probability))) {
      for (std::size_t i : accepted) verdicts[i] = Verdict::rejected_exposure_gate;
      return;
    }
    q = qt;
    b = bt;
    P = Pt;
  }
};

double rel(const Matrix6d& a, const Matrix6d& b) { return (a - b).cwiseAbs().maxCoeff() / b.cwiseAbs().maxCoeff(); }

Matrix6d random_covariance(testing::Rng& rng) {
  Matrix6d L = Matrix6d::Zero();
  for (int j = 0; j < 6; ++j) {
    for (int i = j; i < 6; ++i) L(i, j) = rng.uniform(-1.0, 1.0) * (i == j ? 1e-4 : 3e-5);
  }
  return L * L.transpose();
}

// A star near the predicted direction (σ-level residuals), or a misidentified one.
StarObservation random_star(testing::Rng& rng, const Quaternion& q_I_S, double sigma, bool outlier) {
  const Eigen::Vector3d b_true = Eigen::Vector3d(rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), 1.0).normalized();
  StarObservation o;
  o.r_I = rotate(q_I_S, b_true);
  o.b_S = (b_true + (outlier ? 100.0 : 1.0) * rng.gaussian(sigma)).normalized();
  o.sigma = rng.uniform(0.0, 1.0) < 0.3 ? 0.0 : sigma * rng.uniform(0.5, 2.0);  // some use the tracker's
  return o;
}

// ---------------------------------------------------------------------------------------------
// Random inputs
// ---------------------------------------------------------------------------------------------
TEST(MekfFastPath, StarUpdateEqualsTheFrozenReferenceOnRandomInputs) {
  testing::Rng rng(15);
  const double sigma = 2e-5;
  double worst_P = 0.0, worst_q = 0.0, worst_nis = 0.0;
  MekfParameters p;
  p.gyro.arw = 1e-5;
  p.gyro.rrw = 1e-8;
  p.trackers.push_back(StarTracker{"A", rng.rotation(), sigma});
  p.trackers.push_back(StarTracker{"B", rng.rotation(), 1.5 * sigma});
  Mekf f(p);
  for (int trial = 0; trial < 300; ++trial) {
    MekfState s;
    s.status = MekfStatus::initialized;
    s.t = 10.0;
    s.q_I_B = rng.rotation();
    s.bias_B = rng.gaussian(1e-4);
    s.P = random_covariance(rng);
    f.set_state(s);
    RefFilter ref;
    ref.q = s.q_I_B;
    ref.b = s.bias_B;
    ref.P = s.P;
    // One or two exposures at the filter's time, the truth 1σ-ish away from the estimate.
    const Quaternion truth = boxplus(s.q_I_B, Eigen::Vector3d(rng.gaussian(1e-4)));
    const int n_exposures = 1 + trial % 2;
    std::vector<StarExposure> exposures;
    for (int k = 0; k < n_exposures; ++k) {
      StarExposure e;
      e.t = s.t;
      e.tracker = static_cast<std::size_t>(k);
      const int n_stars = 1 + static_cast<int>(rng.uniform(0.0, 8.0));
      for (int i = 0; i < n_stars; ++i) {
        e.stars.push_back(random_star(rng, truth * p.trackers[e.tracker].q_B_S, p.trackers[e.tracker].sigma,
                                      rng.uniform(0.0, 1.0) < 0.05));
      }
      exposures.push_back(e);
      ASSERT_EQ(f.add_exposure(e), InputStatus::queued);
    }
    f.finish();
    const std::vector<MekfEpoch> epochs = f.take_epochs();
    ASSERT_EQ(epochs.size(), 1u);
    const MekfEpoch& ep = epochs[0];
    std::vector<Verdict> verdicts;
    std::vector<double> nis;
    for (const StarExposure& e : exposures) {
      ref.update(e, p.trackers[e.tracker], f.coefficients(), p.exposure_gate_probability, verdicts, nis);
    }
    ASSERT_EQ(ep.records.size(), verdicts.size());
    for (std::size_t i = 0; i < verdicts.size(); ++i) {
      EXPECT_EQ(ep.records[i].verdict, verdicts[i]) << i;
      worst_nis = std::max(worst_nis, std::abs(ep.records[i].nis - nis[i]) / std::max(nis[i], 1e-300));
    }
    worst_P = std::max(worst_P, rel(ep.P, ref.P));
    worst_q = std::max(worst_q, error_angle(ep.q_I_B, ref.q));
    EXPECT_LT(rel(ep.P, ref.P), 1e-12) << trial;
    EXPECT_LT(error_angle(ep.q_I_B, ref.q), 1e-12) << trial;
    EXPECT_LT((ep.bias_B - ref.b).norm(), 1e-12 * std::max(ref.b.norm(), 1e-6)) << trial;
    EXPECT_EQ(ep.P, ep.P.transpose());
  }
  EXPECT_LT(worst_nis, 1e-9);
  std::printf("star update vs reference: P %.3g (relative to its largest entry), q %.3g rad, NIS %.3g relative\n",
              worst_P, worst_q, worst_nis);
}

TEST(MekfFastPath, CovarianceStepEqualsTheFrozenReferenceOnRandomInputs) {
  testing::Rng rng(16);
  MekfParameters p;
  p.gyro.arw = 2e-5;
  p.gyro.rrw = 3e-8;
  p.gyro.q_B_G = rng.rotation();
  double worst_P = 0.0, worst_F = 0.0, worst_q = 0.0;
  Mekf f(p);
  MekfState s;
  s.status = MekfStatus::initialized;
  s.q_I_B = rng.rotation();
  s.bias_B = rng.gaussian(1e-3);
  s.P = random_covariance(rng);
  f.set_state(s);
  RefFilter ref;
  ref.q = s.q_I_B;
  ref.b = s.bias_B;
  ref.P = s.P;
  const Eigen::Matrix3d R_B_G = to_rotation_matrix(p.gyro.q_B_G);
  double t = 0.0;
  for (int k = 1; k <= 2000; ++k) {
    // Rates from 1e-5 to 1 rad/s and steps of 0.005–1 s: both branches of the transition.
    const Eigen::Vector3d omega_G = rng.unit_vector() * std::pow(10.0, rng.uniform(-5, 0));
    const double t_prev = t;
    t += 0.005 * std::pow(200.0, rng.uniform(0, 1));
    const double dt = t - t_prev;  // the filter's step
    ASSERT_EQ(f.add_gyro(GyroSample{t, omega_G}), InputStatus::processed);
    ref.propagate_step(R_B_G * omega_G - s.bias_B, dt, p.gyro.arw, p.gyro.rrw);
    const MekfState now = f.state();
    worst_P = std::max(worst_P, rel(now.P, ref.P));
    worst_F = std::max(worst_F, rel(now.Phi_since_epoch, Matrix6d(ref.phi_T.transpose())));
    worst_q = std::max(worst_q, error_angle(now.q_I_B, ref.q));
    ASSERT_LT(rel(now.P, ref.P), 1e-12) << k;
    ASSERT_LT(rel(now.Phi_since_epoch, Matrix6d(ref.phi_T.transpose())), 1e-12) << k;
    ASSERT_LT(error_angle(now.q_I_B, ref.q), 1e-12) << k;
    ASSERT_EQ(now.P, now.P.transpose());
    ASSERT_EQ(now.Phi_since_epoch.bottomRows<3>(), Matrix6d::Identity().bottomRows<3>());
  }
  std::printf("covariance step vs reference over 2000 steps: P %.3g, Phi %.3g (relative to the largest entry), q %.3g rad\n",
              worst_P, worst_F, worst_q);
}

// ---------------------------------------------------------------------------------------------
// A short simulated run: every measurement epoch (prediction, update, Φ since the previous epoch)
// ---------------------------------------------------------------------------------------------
TEST(MekfFastPath, ASimulatedRunEqualsTheFrozenReference) {
  SimConfig cfg;
  cfg.duration = 300.0;
  cfg.gyro_dt = 0.1;
  cfg.star_dt = 0.7;  // most exposures between two gyro samples
  cfg.star_offset = 0.35;
  cfg.q_B_G = from_axis_angle(Eigen::Vector3d(1.0, 2.0, -0.5).normalized(), 0.3);
  cfg.trackers.push_back(SimTracker{from_axis_angle(Eigen::Vector3d(Eigen::Vector3d::UnitX()), 1.4), 4e-5});
  SimData d = simulate(cfg, 7);
  // A misidentified star now and then, for the gate.
  for (std::size_t k = 3; k < d.exposures.size(); k += 17) {
    d.exposures[k].stars[1].r_I = (d.exposures[k].stars[1].r_I + Eigen::Vector3d(0.01, -0.02, 0.0)).normalized();
  }
  const MekfParameters p = params_for(cfg, 1e-4);
  Mekf f(p);
  const Eigen::Matrix3d P0 = 1e-8 * Eigen::Matrix3d::Identity();
  f.initialize(0.0, d.truth(0.0), P0);
  RefFilter ref;
  ref.q = d.truth(0.0);
  ref.P.topLeftCorner<3, 3>() = P0;
  ref.P.bottomRightCorner<3, 3>() = 1e-8 * Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d R_B_G = to_rotation_matrix(p.gyro.q_B_G);
  std::size_t ie = 0, rejected = 0, epochs_checked = 0;
  double t_last = 0.0, worst_P = 0.0, worst_F = 0.0, worst_q = 0.0, worst_b = 0.0;
  const MekfCoefficients& c = f.coefficients();
  for (std::size_t k = 1; k < d.gyro.size(); ++k) {
    const GyroSample& g = d.gyro[k];
    std::vector<MekfEpoch> epochs;
    while (ie < d.exposures.size() && d.exposures[ie].t <= g.t) f.add_exposure(d.exposures[ie++]);
    f.add_gyro(g);
    for (MekfEpoch& e : f.take_epochs()) epochs.push_back(std::move(e));
    // The reference: propagate to each exposure inside (t_last, g.t] with this sample's rate,
    // update, then on to the sample.
    std::size_t used = 0;
    for (const MekfEpoch& e : epochs) {
      if (e.t > t_last) {
        ref.propagate_step(R_B_G * g.omega_G - ref.b, e.t - t_last, p.gyro.arw, p.gyro.rrw);
        t_last = e.t;
      }
      ASSERT_LT(rel(e.P_pred, ref.P), 1e-12);
      ASSERT_LT(rel(e.Phi, Matrix6d(ref.phi_T.transpose())), 1e-12);
      worst_F = std::max(worst_F, rel(e.Phi, Matrix6d(ref.phi_T.transpose())));
      std::vector<Verdict> verdicts;
      std::vector<double> nis;
      const StarExposure& ex = d.exposures[ie - epochs.size() + used];
      ref.update(ex, p.trackers[ex.tracker], c, p.exposure_gate_probability, verdicts, nis);
      ref.phi_T.setIdentity();
      ASSERT_EQ(e.records.size(), verdicts.size());
      for (std::size_t i = 0; i < verdicts.size(); ++i) {
        if (verdicts[i] != Verdict::accepted) ++rejected;
        EXPECT_EQ(e.records[i].verdict, verdicts[i]);
      }
      worst_P = std::max(worst_P, rel(e.P, ref.P));
      worst_q = std::max(worst_q, error_angle(e.q_I_B, ref.q));
      worst_b = std::max(worst_b, (e.bias_B - ref.b).norm() / ref.b.norm());
      ASSERT_LT(rel(e.P, ref.P), 1e-12) << e.t;
      ASSERT_LT(error_angle(e.q_I_B, ref.q), 1e-12) << e.t;
      ASSERT_LT((e.bias_B - ref.b).norm(), 1e-12 * ref.b.norm()) << e.t;
      ++used;
      ++epochs_checked;
    }
    if (g.t > t_last) {
      ref.propagate_step(R_B_G * g.omega_G - ref.b, g.t - t_last, p.gyro.arw, p.gyro.rrw);
      t_last = g.t;
    }
  }
  EXPECT_GT(epochs_checked, 400u);
  EXPECT_GT(rejected, 10u);
  std::printf("simulated run, %zu epochs (%zu stars rejected): P %.3g, Phi %.3g (relative to the largest entry), "
              "q %.3g rad, bias %.3g relative\n",
              epochs_checked, rejected, worst_P, worst_F, worst_q, worst_b);
}

}  // namespace
}  // namespace hamilton
