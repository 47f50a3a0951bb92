// The RTS smoother against independent computations: a brute-force batch MAP smoother
// (Gauss–Newton in information form over every gyro time of a small problem, with numeric
// Jacobians) checks the reset handling and the gyro-resolution output; the smoothed covariance
// is bounded by the filtered one; a Monte Carlo checks that the smoother is more accurate than
// the filter and consistent (NEES); re-initializations split the smoothing into segments.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/chi_square.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/smoother.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "testing/random.hpp"

#include "testing/mekf_simulation.hpp"

namespace hamilton {
namespace {


Vector6d error_of(const SimData& d, double t, const Quaternion& q, const Eigen::Vector3d& b) {
  Vector6d x;
  x.head<3>() = boxminus(d.truth(t), q);
  x.tail<3>() = d.bias_at(t) - b;
  return x;
}

struct FilterAndSmoother {
  std::vector<MekfEpoch> filtered;  // measurement epochs
  std::vector<SmoothedEpoch> smoothed;
  RtsSmoother smoother;
};

FilterAndSmoother run(const SimData& d, const MekfParameters& p, const std::optional<MekfState>& init = std::nullopt) {
  Mekf f(p);
  if (init) f.set_state(*init);
  feed(f, d.gyro, d.exposures);
  FilterAndSmoother r{{}, {}, RtsSmoother(p.gyro)};
  for (MekfEpoch& e : f.take_epochs()) {
    if (e.kind != MekfEpoch::Kind::measurement) continue;
    r.smoother.add(e);
    r.filtered.push_back(std::move(e));
  }
  r.smoothed = r.smoother.smooth();
  return r;
}

// ---------------------------------------------------------------------------------------------
// Brute-force batch smoother
// ---------------------------------------------------------------------------------------------
// States X_k = (q_k, b_k) at every gyro time t_k; minimize, over all of them at once,
//   |X_0 ⊟ X_prior|²_{P0⁻¹} + Σ_k |X_{k+1} ⊟ f(X_k, ω_{k+1})|²_{Q_k⁻¹} + Σ_stars |y(q_k)/σ|²,
// with f the gyro propagation (q ⊗ Exp((R_B_G ω_G − b) Δt), b), ⊟ = (boxminus, difference), and
// the residual y of star_residual(). Gauss–Newton with numeric Jacobians of the residuals with
// respect to right perturbations X ⊞ δ; the covariance is the inverse of the information matrix
// at the optimum. Nothing of the filter or the smoother is used.
struct BatchResult {
  std::vector<Quaternion> q;
  std::vector<Eigen::Vector3d> b;
  std::vector<Matrix6d> P;
};

BatchResult batch_smoother(const SimData& d, const MekfParameters& p, const Quaternion& q_prior,
                           const Matrix6d& P0, std::vector<Quaternion> q, std::vector<Eigen::Vector3d> b) {
  const std::size_t N = d.gyro.size();
  const int n = static_cast<int>(6 * N);
  using testing::numeric_jacobian;
  auto plus = [](const Quaternion& qq, const Eigen::Vector3d& bb, const Vector6d& dx) {
    return std::make_pair(boxplus(qq, Eigen::Vector3d(dx.head<3>())), Eigen::Vector3d(bb + dx.tail<3>()));
  };
  Eigen::MatrixXd H(n, n);
  Eigen::VectorXd g(n);
  auto build = [&]() {
    H.setZero();
    g.setZero();
    // Prior on X_0.
    {
      auto r = [&](const Vector6d& dx) {
        auto [qq, bb] = plus(q[0], b[0], dx);
        Vector6d out;
        out.head<3>() = boxminus(qq, q_prior);
        out.tail<3>() = bb;  // b_prior = 0
        return out;
      };
      const Matrix6d J = numeric_jacobian<6, 6>(r, Vector6d::Zero().eval(), 1e-7);
      const Matrix6d W = P0.inverse();
      H.block<6, 6>(0, 0) += J.transpose() * W * J;
      g.segment<6>(0) += J.transpose() * W * r(Vector6d::Zero());
    }
    // Process model between consecutive gyro times.
    for (std::size_t k = 0; k + 1 < N; ++k) {
      const double dt = d.gyro[k + 1].t - d.gyro[k].t;
      const Eigen::Vector3d w_B = rotate(p.gyro.q_B_G, d.gyro[k + 1].omega_G);
      const Matrix6d Q = gyro_error_transition(w_B - b[k], dt, p.gyro.arw, p.gyro.rrw).Q;
      auto r = [&](const Eigen::Matrix<double, 12, 1>& dx) {
        auto [q0, b0] = plus(q[k], b[k], dx.head<6>());
        auto [q1, b1] = plus(q[k + 1], b[k + 1], dx.tail<6>());
        const Quaternion pred = q0 * Exp(Eigen::Vector3d((w_B - b0) * dt));
        Vector6d out;
        out.head<3>() = boxminus(q1, pred);
        out.tail<3>() = b1 - b0;
        return out;
      };
      const Eigen::Matrix<double, 6, 12> J =
          numeric_jacobian<6, 12>(r, Eigen::Matrix<double, 12, 1>::Zero().eval(), 1e-7);
      const Matrix6d W = Q.inverse();
      const int i = static_cast<int>(6 * k);
      H.block<12, 12>(i, i) += J.transpose() * W * J;
      g.segment<12>(i) += J.transpose() * W * r(Eigen::Matrix<double, 12, 1>::Zero());
    }
    // Stars, at the gyro time equal to the exposure time.
    for (const StarExposure& e : d.exposures) {
      std::size_t k = 0;
      while (d.gyro[k].t != e.t) ++k;
      const StarTracker& tr = p.trackers[e.tracker];
      for (StarObservation o : e.stars) {
        if (o.sigma <= 0.0) o.sigma = tr.sigma;
        auto r = [&](const Vector6d& dx) {
          auto [qq, bb] = plus(q[k], b[k], dx);
          return Eigen::Vector2d(star_residual(qq, tr.q_B_S, o).y / o.sigma);
        };
        const Eigen::Matrix<double, 2, 6> J = numeric_jacobian<2, 6>(r, Vector6d::Zero().eval(), 1e-7);
        const int i = static_cast<int>(6 * k);
        H.block<6, 6>(i, i) += J.transpose() * J;
        g.segment<6>(i) += J.transpose() * r(Vector6d::Zero());
      }
    }
  };
  for (int it = 0; it < 8; ++it) {
    build();
    const Eigen::VectorXd dx = -H.ldlt().solve(g);
    for (std::size_t k = 0; k < N; ++k) {
      auto [qq, bb] = plus(q[k], b[k], dx.segment<6>(static_cast<int>(6 * k)));
      q[k] = qq;
      b[k] = bb;
    }
  }
  build();
  const Eigen::MatrixXd C = H.ldlt().solve(Eigen::MatrixXd::Identity(n, n));
  BatchResult out{q, b, {}};
  for (std::size_t k = 0; k < N; ++k) out.P.push_back(C.block<6, 6>(static_cast<int>(6 * k), static_cast<int>(6 * k)));
  return out;
}

TEST(RtsSmoother, MatchesABruteForceBatchSmootherAtEpochsAndGyroSamples) {
  SimConfig cfg;
  cfg.duration = 30;
  cfg.gyro_dt = 1.0;
  cfg.star_dt = 3.0;
  cfg.stars = 3;
  cfg.arw = 1e-4;
  cfg.rrw = 1e-6;
  cfg.trackers = {SimTracker{Quaternion::identity(), 1e-4},
                  SimTracker{from_axis_angle(Eigen::Vector3d(0, 1, 0), 1.4), 1.5e-4}};
  cfg.omega_B = Eigen::Vector3d(0.02, -0.01, 0.015);
  cfg.q_B_G = from_axis_angle(Eigen::Vector3d(1, 2, 2), 0.5);
  const double sa0 = 2e-4, sb0 = 1e-5;
  std::mt19937_64 gen(5);
  std::normal_distribution<double> n01(0.0, 1.0);
  cfg.bias0_B = sb0 * Eigen::Vector3d(n01(gen), n01(gen), n01(gen));
  const SimData d = simulate(cfg, 21);
  const Quaternion q_prior = boxplus(d.truth(0.0), Eigen::Vector3d(sa0 * Eigen::Vector3d(n01(gen), n01(gen), n01(gen))));
  MekfParameters p = params_for(cfg, sb0);
  p.gating = false;
  Matrix6d P0 = Matrix6d::Zero();
  P0.topLeftCorner<3, 3>() = sa0 * sa0 * Eigen::Matrix3d::Identity();
  P0.bottomRightCorner<3, 3>() = sb0 * sb0 * Eigen::Matrix3d::Identity();

  Mekf f(p);
  f.initialize(0.0, q_prior, P0.topLeftCorner<3, 3>(), Eigen::Vector3d::Zero(), P0.bottomRightCorner<3, 3>());
  feed(f, d.gyro, d.exposures);
  RtsSmoother sm(p.gyro);
  const std::vector<MekfEpoch> ep = f.take_epochs();
  sm.add(ep);
  ASSERT_EQ(sm.size(), d.exposures.size());  // the two trackers in turn, one exposure per time
  const std::vector<SmoothedEpoch> s = sm.smooth();
  const std::vector<SmoothedEpoch> sg = sm.smooth_at(d.gyro, s);
  ASSERT_EQ(sg.size(), d.gyro.size());

  std::vector<Quaternion> q0;
  std::vector<Eigen::Vector3d> b0;
  for (const GyroSample& gs : d.gyro) {
    q0.push_back(d.truth(gs.t));
    b0.push_back(Eigen::Vector3d::Zero());
  }
  const BatchResult br = batch_smoother(d, p, q_prior, P0, q0, b0);

  // Normalized differences from the batch: the mean in units of the batch σ, the covariance
  // relative to the batch σ's.
  auto differences = [&](double t, const Quaternion& q, const Eigen::Vector3d& b, const Matrix6d& P, std::size_t k) {
    EXPECT_EQ(t, d.gyro[k].t);
    const Matrix6d& Pb = br.P[k];
    const Vector6d sd = Pb.diagonal().cwiseSqrt();
    Vector6d diff;
    diff.head<3>() = boxminus(q, br.q[k]);
    diff.tail<3>() = b - br.b[k];
    const Matrix6d rel = sd.cwiseInverse().asDiagonal() * (P - Pb) * sd.cwiseInverse().asDiagonal();
    return std::make_pair(diff.cwiseQuotient(sd).cwiseAbs().maxCoeff(), rel.cwiseAbs().maxCoeff());
  };
  double worst_mean = 0.0, worst_cov = 0.0, filter_mean = 0.0, filter_cov = 0.0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    std::size_t j = 0;
    while (d.gyro[j].t != s[k].t) ++j;
    const auto [dm, dc] = differences(s[k].t, s[k].q_I_B, s[k].bias_B, s[k].P, j);
    worst_mean = std::max(worst_mean, dm);
    worst_cov = std::max(worst_cov, dc);
    const auto [fm, fc] = differences(ep[k].t, ep[k].q_I_B, ep[k].bias_B, ep[k].P, j);
    if (k + 1 < s.size()) {
      filter_mean = std::max(filter_mean, fm);
      filter_cov = std::max(filter_cov, fc);
    } else {
      // At the last epoch the filter is the smoother.
      EXPECT_LT(fm, 0.02);
      EXPECT_LT(fc, 0.02);
    }
  }
  for (std::size_t j = 0; j < sg.size(); ++j) {
    const auto [dm, dc] = differences(sg[j].t, sg[j].q_I_B, sg[j].bias_B, sg[j].P, j);
    worst_mean = std::max(worst_mean, dm);
    worst_cov = std::max(worst_cov, dc);
  }
  std::printf("smoother - batch: mean %.2e sigma, cov %.2e; filter - batch: mean %.2f sigma, cov %.2f\n",
              worst_mean, worst_cov, filter_mean, filter_cov);
  EXPECT_LT(worst_mean, 0.01);
  EXPECT_LT(worst_cov, 0.01);
  // The comparison can tell: the filter itself is far from the batch solution before the end.
  EXPECT_GT(filter_mean, 0.3);
  EXPECT_GT(filter_cov, 0.3);
}

// ---------------------------------------------------------------------------------------------
// Covariance ordering, Monte Carlo
// ---------------------------------------------------------------------------------------------
SimConfig mc_config() {
  SimConfig cfg;
  cfg.duration = 400;
  cfg.gyro_dt = 0.2;
  cfg.star_dt = 1.0;
  cfg.stars = 3;
  cfg.arw = 3e-5;
  cfg.rrw = 2e-7;
  cfg.trackers = {SimTracker{Quaternion::identity(), 5e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(1, 0, 0), 1.5), 7e-5}};
  cfg.omega_B = Eigen::Vector3d(0.01, 0.004, -0.006);
  return cfg;
}

TEST(RtsSmoother, SmoothedCovarianceIsBoundedByTheFilteredOne) {
  const SimConfig cfg = mc_config();
  const SimData d = simulate(cfg, 31);
  const FilterAndSmoother r = run(d, params_for(cfg, 2e-5));
  ASSERT_EQ(r.smoothed.size(), r.filtered.size());
  for (std::size_t k = 0; k < r.smoothed.size(); ++k) {
    const Matrix6d D = r.filtered[k].P - r.smoothed[k].P;
    const double scale = r.filtered[k].P.diagonal().maxCoeff();
    const double lmin = Eigen::SelfAdjointEigenSolver<Matrix6d>(D, Eigen::EigenvaluesOnly).eigenvalues().minCoeff();
    EXPECT_GT(lmin, -1e-9 * scale) << k;
    if (k + 2 < r.smoothed.size()) {
      EXPECT_LT(r.smoothed[k].P.trace(), r.filtered[k].P.trace()) << k;  // strictly better before the end
    }
  }
  const SmoothedEpoch& last = r.smoothed.back();
  EXPECT_EQ(last.P, r.filtered.back().P);
  EXPECT_EQ(last.bias_B, r.filtered.back().bias_B);
  EXPECT_TRUE(same_rotation(last.q_I_B, r.filtered.back().q_I_B, 0.0));
}

TEST(RtsSmoother, MonteCarloSmootherIsMoreAccurateAndConsistent) {
  const SimConfig base = mc_config();
  const double bias_sigma = 2e-5;
  const int runs = 40;
  std::mt19937_64 gen(77);
  std::normal_distribution<double> n01(0.0, 1.0);
  Eigen::Vector3d se_f = Eigen::Vector3d::Zero(), se_s = Eigen::Vector3d::Zero(), var_s = Eigen::Vector3d::Zero();
  double nees_sum = 0.0, nees3_sum = 0.0;
  long count = 0;
  for (int m = 0; m < runs; ++m) {
    SimConfig c = base;
    c.bias0_B = bias_sigma * Eigen::Vector3d(n01(gen), n01(gen), n01(gen));
    c.q0_I_B = testing::Rng(2000 + m).rotation();
    const SimData d = simulate(c, 700 + m);
    const FilterAndSmoother r = run(d, params_for(c, bias_sigma));
    double run_nees = 0.0, run_nees3 = 0.0;
    for (std::size_t k = 0; k < r.smoothed.size(); ++k) {
      const SmoothedEpoch& s = r.smoothed[k];
      const MekfEpoch& f = r.filtered[k];
      const Vector6d xs = error_of(d, s.t, s.q_I_B, s.bias_B);
      const Vector6d xf = error_of(d, f.t, f.q_I_B, f.bias_B);
      se_s += xs.head<3>().cwiseAbs2();
      se_f += xf.head<3>().cwiseAbs2();
      var_s += s.P.diagonal().head<3>();
      run_nees += xs.dot(s.P.ldlt().solve(xs));
      run_nees3 += xs.head<3>().dot(s.P.topLeftCorner<3, 3>().ldlt().solve(xs.head<3>()));
      ++count;
    }
    nees_sum += run_nees / static_cast<double>(r.smoothed.size());
    nees3_sum += run_nees3 / static_cast<double>(r.smoothed.size());
  }
  const double m6 = nees_sum / runs, m3 = nees3_sum / runs;
  std::printf("smoother NEES6 %.4f NEES3 %.4f\n", m6, m3);
  EXPECT_GT(m6, chi_square_quantile(0.025, 6 * runs) / runs);
  EXPECT_LT(m6, chi_square_quantile(0.975, 6 * runs) / runs);
  EXPECT_GT(m3, chi_square_quantile(0.025, 3 * runs) / runs);
  EXPECT_LT(m3, chi_square_quantile(0.975, 3 * runs) / runs);
  for (int i = 0; i < 3; ++i) {
    const double rms_s = std::sqrt(se_s[i] / count), rms_f = std::sqrt(se_f[i] / count);
    const double sigma_s = std::sqrt(var_s[i] / count);
    std::printf("axis %d rms filter %.3e smoother %.3e sigma %.3e\n", i, rms_f, rms_s, sigma_s);
    EXPECT_LT(rms_s, 0.9 * rms_f) << i;
    EXPECT_NEAR(rms_s / sigma_s, 1.0, 0.10) << i;
  }
}

// ---------------------------------------------------------------------------------------------
// Segments at re-initializations; memory
// ---------------------------------------------------------------------------------------------
TEST(RtsSmoother, ReinitializationStartsANewSegment) {
  SimConfig cfg;
  cfg.duration = 1200 + 3 * 3600 + 1200;
  cfg.gyro_dt = 1.0;
  cfg.star_dt = 10.0;
  cfg.rrw = 1e-9;
  cfg.gap_start = 1200.0;
  cfg.gap_end = 1200.0 + 3 * 3600;
  cfg.bias_step_B = Eigen::Vector3d(2e-5, 0, -1e-5);
  const SimData d = simulate(cfg, 41);
  const FilterAndSmoother r = run(d, params_for(cfg, 1e-4));
  std::size_t reinit = 0;
  for (std::size_t k = 1; k < r.filtered.size(); ++k) {
    if (r.filtered[k].reinitialized) reinit = k;
  }
  ASSERT_GT(reinit, 2u);
  EXPECT_FALSE(r.smoother.record(reinit).linked);
  // The epoch before the re-initialization ends a segment: smoothed = filtered there.
  EXPECT_EQ(r.smoothed[reinit - 1].P, r.filtered[reinit - 1].P);
  // Inside each segment the smoother still smooths, and stays consistent with the truth.
  for (std::size_t k : {std::size_t{10}, reinit + 10}) {
    EXPECT_LT(r.smoothed[k].P.trace(), r.filtered[k].P.trace());
    const Vector6d x = error_of(d, r.smoothed[k].t, r.smoothed[k].q_I_B, r.smoothed[k].bias_B);
    for (int i = 0; i < 3; ++i) EXPECT_LT(std::abs(x[i]), 4 * std::sqrt(r.smoothed[k].P(i, i))) << k;
  }
}

TEST(RtsSmoother, StoresOnlyMeasurementEpochsWithBoundedSizeAndRejectsDisorder) {
  // Three 6×6 matrices, two nominal states and the time: ~1 KB per epoch, whatever the gyro rate.
  EXPECT_LE(RtsSmoother::bytes_per_epoch(), 1024u);
  EXPECT_GE(RtsSmoother::bytes_per_epoch(), (3 * 36 + 2 * 7 + 1) * sizeof(double));
  SimConfig cfg = mc_config();
  cfg.duration = 100;
  cfg.gyro_dt = 0.1;  // 10 Hz gyro, 1 Hz stars
  const SimData d = simulate(cfg, 51);
  MekfParameters p = params_for(cfg, 2e-5);
  p.output_gyro_samples = true;
  Mekf f(p);
  feed(f, d.gyro, d.exposures);
  RtsSmoother sm(p.gyro);
  const std::vector<MekfEpoch> ep = f.take_epochs();
  EXPECT_GT(ep.size(), 1000u);
  sm.add(ep);
  EXPECT_EQ(sm.size(), d.exposures.size());
  EXPECT_THROW(sm.add(ep.front()), SmootherError);
}

// After the last exposure smooth_at passes on the forward prediction, one sample at a time: it
// must be the filter's own prediction at every later gyro sample (the MEKF's propagation code, an
// independent implementation of the same exact step). The stream overload gives what the span
// overload gives, without holding the samples after the last epoch.
TEST(RtsSmoother, SmoothAtAfterTheLastEpochIsTheFiltersPrediction) {
  SimConfig cfg;
  cfg.duration = 60.0;
  cfg.gap_start = 30.0;  // no exposures after 30 s
  cfg.gap_end = 1e9;
  const SimData d = simulate(cfg, 8);
  MekfParameters p = params_for(cfg, 1e-4);
  p.output_gyro_samples = true;
  Mekf f(p);
  feed(f, d.gyro, d.exposures);
  RtsSmoother sm(p.gyro);
  std::vector<MekfEpoch> predicted;
  double t_last = 0.0;
  for (const MekfEpoch& e : f.take_epochs()) {
    sm.add(e);
    if (e.kind == MekfEpoch::Kind::measurement) {
      t_last = e.t;
      predicted.clear();
    } else if (e.t > t_last) {
      predicted.push_back(e);
    }
  }
  ASSERT_GT(predicted.size(), 100u);
  const std::vector<SmoothedEpoch> s = sm.smooth();
  const std::vector<SmoothedEpoch> all = sm.smooth_at(d.gyro, s);
  std::vector<SmoothedEpoch> streamed;
  std::size_t j = 0, pulled = 0;
  sm.smooth_at(
      [&](GyroSample& g) {
        if (j == d.gyro.size()) return false;
        g = d.gyro[j++];
        ++pulled;
        return true;
      },
      s, [&](const SmoothedEpoch& e) { streamed.push_back(e); });
  EXPECT_EQ(pulled, d.gyro.size());
  ASSERT_EQ(streamed.size(), all.size());
  for (std::size_t k = 0; k < all.size(); ++k) {
    ASSERT_EQ(streamed[k].t, all[k].t);
    EXPECT_EQ(streamed[k].q_I_B.xyzw(), all[k].q_I_B.xyzw());
    EXPECT_EQ(streamed[k].P, all[k].P);
  }
  ASSERT_GE(all.size(), predicted.size());
  const std::size_t first = all.size() - predicted.size();
  EXPECT_EQ(all[first - 1].t, t_last);
  for (std::size_t k = 0; k < predicted.size(); ++k) {
    const SmoothedEpoch& a = all[first + k];
    const MekfEpoch& e = predicted[k];
    ASSERT_EQ(a.t, e.t);
    EXPECT_LT(error_angle(a.q_I_B, e.q_I_B), 1e-12) << k;
    EXPECT_LT((a.bias_B - e.bias_B).norm(), 1e-15) << k;
    EXPECT_LT((a.P - e.P).norm(), 1e-9 * e.P.norm()) << k;
  }
}

}  // namespace
}  // namespace hamilton
