// The batch solver against theory and independent computations (never against its own earlier
// output):
//   * linear regime: the batch MAP estimate equals the RTS smoother over an MEKF forward pass
//     (means within 1% of σ, covariances within 1%), at the epochs and at the gyro samples;
//   * the O(N) covariance equals ceres::Covariance (dense SVD) on the same residuals at the same
//     point, for all three bias models (constant, a block per epoch, a block per segment);
//   * bias segments: the per-epoch and constant models at the two ends of the segment length, and
//     the gyro-rate bridge against the solution with extra (star-less) epochs;
//   * Monte Carlo: per-axis RMS error matches the mean σ and the mean NEES is χ²-consistent;
//   * any attitude over SO(3), either initialization: the same solution every time;
//   * 5% false stars: σ-editing (with and without a robust loss) recovers the clean accuracy and
//     names every false star;
//   * overlapping windows: no jump at the joins and the single-window solution;
//   * input errors are BatchError.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/chi_square.hpp>
#include "batch/body_quaternion_manifold.hpp"
#include "batch/preintegration.hpp"
#include "batch/residuals.hpp"
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/smoother.hpp>

#include <ceres/covariance.h>
#include <ceres/problem.h>
#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <cstdio>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "testing/random.hpp"

#include "testing/mekf_simulation.hpp"

namespace hamilton::batch {
namespace {

using detail::BodyQuaternionManifold;
using detail::GyroIntervalCost;
using detail::PreintegratedRotation;
using detail::BiasPriorCost;
using detail::BiasRandomWalkCost;
using detail::preintegrate_gyro;
using detail::StarCost;

struct Problem {
  SimData d;
  GyroModel gyro;
  std::vector<StarTracker> trackers;
};

Problem make_problem(const SimConfig& cfg, unsigned seed, double bias_sigma) {
  Problem p{simulate(cfg, seed), {}, {}};
  const MekfParameters mp = params_for(cfg, bias_sigma);
  p.gyro = mp.gyro;
  p.trackers = mp.trackers;
  return p;
}

BatchResult solve(const Problem& p, const BatchOptions& o = {}) {
  return solve_batch(p.gyro, p.trackers, p.d.gyro, p.d.exposures, o);
}

Vector6d error_of(const SimData& d, const BatchEpoch& e) {
  Vector6d x;
  x.head<3>() = boxminus(d.truth(e.t), e.q_I_B);  // q_true = q̂ ⊞ δθ
  x.tail<3>() = d.bias_at(e.t) - e.bias_B;
  return x;
}

// Max over the state of |a − b|/σ_b and max of |P_a − P_b| relative to σ_b,i σ_b,j.
std::pair<double, double> normalized_difference(const Quaternion& qa, const Eigen::Vector3d& ba, const Matrix6d& Pa,
                                                const Quaternion& qb, const Eigen::Vector3d& bb, const Matrix6d& Pb) {
  const Vector6d sd = Pb.diagonal().cwiseSqrt();
  Vector6d diff;
  diff.head<3>() = boxminus(qa, qb);
  diff.tail<3>() = ba - bb;
  const Matrix6d rel = sd.cwiseInverse().asDiagonal() * (Pa - Pb) * sd.cwiseInverse().asDiagonal();
  return {diff.cwiseQuotient(sd).cwiseAbs().maxCoeff(), rel.cwiseAbs().maxCoeff()};
}

// Every epoch of `a` equals `ref`'s: estimates within mean_tol σ, covariances within cov_tol
// (relative to ref's σ_i σ_j).
void expect_same_solution(const BatchResult& a, const BatchResult& ref, double mean_tol, double cov_tol) {
  ASSERT_EQ(a.epochs.size(), ref.epochs.size());
  for (std::size_t k = 0; k < a.epochs.size(); ++k) {
    const BatchEpoch& x = a.epochs[k];
    const BatchEpoch& y = ref.epochs[k];
    ASSERT_EQ(x.t, y.t);
    const auto [dm, dc] = normalized_difference(x.q_I_B, x.bias_B, x.P, y.q_I_B, y.bias_B, y.P);
    EXPECT_LT(dm, mean_tol) << "epoch " << k;
    EXPECT_LT(dc, cov_tol) << "epoch " << k;
  }
}

struct Smoothed {
  std::vector<SmoothedEpoch> epochs;
  std::vector<SmoothedEpoch> at_gyro;
};

Smoothed rts(const Problem& p) {
  MekfParameters mp;
  mp.gyro = p.gyro;
  mp.trackers = p.trackers;
  Mekf f(mp);
  feed(f, p.d.gyro, p.d.exposures);
  RtsSmoother sm(p.gyro);
  for (const MekfEpoch& e : f.take_epochs()) sm.add(e);
  Smoothed out;
  out.epochs = sm.smooth();
  out.at_gyro = sm.smooth_at(p.d.gyro, out.epochs);
  return out;
}

// Low noise, small errors: the linear regime in which MAP and RTS coincide. Two trackers that see
// at the same times (one epoch per time, two exposures), 0.2 s gyro, 1 s exposures.
SimConfig linear_config() {
  SimConfig cfg;
  cfg.duration = 240;
  cfg.gyro_dt = 0.2;
  cfg.star_dt = 1.0;
  cfg.stars = 3;
  cfg.arw = 2e-6;
  cfg.rrw = 2e-9;
  cfg.trackers = {SimTracker{Quaternion::identity(), 2e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(1, 0, 0), 1.4), 3e-5}};
  cfg.simultaneous = true;
  cfg.omega_B = Eigen::Vector3d(0.01, -0.004, 0.006);
  cfg.q_B_G = from_axis_angle(Eigen::Vector3d(1, 2, 2), 0.5);
  cfg.bias0_B = Eigen::Vector3d(2e-6, -1e-6, 1.5e-6);
  return cfg;
}

TEST(BatchSolver, AgreesWithTheRtsSmootherInTheLinearRegime) {
  const Problem p = make_problem(linear_config(), 11, 1e-5);
  const BatchResult r = solve(p);
  const Smoothed s = rts(p);
  ASSERT_EQ(r.epochs.size(), s.epochs.size());
  EXPECT_TRUE(r.converged) << r.termination;
  EXPECT_EQ(r.edits.size(), 0u);
  double worst_mean = 0.0, worst_cov = 0.0;
  for (std::size_t k = 0; k < r.epochs.size(); ++k) {
    const BatchEpoch& b = r.epochs[k];
    ASSERT_EQ(b.t, s.epochs[k].t);
    const auto [dm, dc] = normalized_difference(s.epochs[k].q_I_B, s.epochs[k].bias_B, s.epochs[k].P, b.q_I_B,
                                                b.bias_B, b.P);
    worst_mean = std::max(worst_mean, dm);
    worst_cov = std::max(worst_cov, dc);
  }
  std::printf("batch - RTS at epochs: mean %.2e sigma, covariance %.2e\n", worst_mean, worst_cov);
  EXPECT_LT(worst_mean, 0.01);
  EXPECT_LT(worst_cov, 0.01);

  // Between the epochs: the Gaussian bridge against the smoother's own gyro-rate recursion.
  const std::vector<BatchEpoch> g = batch_at_gyro(p.gyro, p.d.gyro, r);
  ASSERT_EQ(g.size(), s.at_gyro.size());
  worst_mean = worst_cov = 0.0;
  for (std::size_t j = 0; j < g.size(); ++j) {
    ASSERT_EQ(g[j].t, s.at_gyro[j].t);
    const auto [dm, dc] = normalized_difference(s.at_gyro[j].q_I_B, s.at_gyro[j].bias_B, s.at_gyro[j].P, g[j].q_I_B,
                                                g[j].bias_B, g[j].P);
    worst_mean = std::max(worst_mean, dm);
    worst_cov = std::max(worst_cov, dc);
  }
  std::printf("batch - RTS at gyro samples: mean %.2e sigma, covariance %.2e\n", worst_mean, worst_cov);
  EXPECT_LT(worst_mean, 0.01);
  EXPECT_LT(worst_cov, 0.01);
}

// ---------------------------------------------------------------------------------------------
// Covariance against ceres::Covariance
// ---------------------------------------------------------------------------------------------
// The same residuals as the solver (the shared cost functions, preintegrated at the solution's
// bias), assembled here into a Ceres problem at the batch solution; ceres::Covariance with a
// dense SVD then gives the reference marginals in the tangent space of BodyQuaternionManifold.
// The bias block of every epoch, computed here from the definitions in solver.hpp: one block in
// all (constant), one per epoch (segment = 0), or one per segment ⌊(t − t_0)/T⌋ that has epochs.
std::vector<std::size_t> bias_blocks(const BatchResult& r, BiasModel model, double segment) {
  std::vector<std::size_t> block(r.epochs.size(), 0);
  if (model == BiasModel::constant) return block;
  for (std::size_t k = 1; k < r.epochs.size(); ++k) {
    const bool same = segment > 0.0 && std::floor((r.epochs[k].t - r.epochs[0].t) / segment) ==
                                           std::floor((r.epochs[k - 1].t - r.epochs[0].t) / segment);
    block[k] = block[k - 1] + (same ? 0 : 1);
  }
  return block;
}

void expect_covariance_matches_ceres(const Problem& p, const BatchResult& r, BiasModel model, double segment = 0.0) {
  const std::size_t N = r.epochs.size();
  const std::vector<std::size_t> blk = bias_blocks(r, model, segment);
  std::vector<Eigen::Vector4d> q(N);
  std::vector<Eigen::Vector3d> b(blk.back() + 1);
  std::vector<double> block_start(b.size());
  for (std::size_t k = 0; k < N; ++k) q[k] = r.epochs[k].q_I_B.xyzw();
  for (std::size_t k = N; k-- > 0;) {
    b[blk[k]] = r.epochs[k].bias_B;
    block_start[blk[k]] = r.epochs[k].t;
  }
  BodyQuaternionManifold manifold;
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (auto& x : q) problem.AddParameterBlock(x.data(), 4, &manifold);
  std::vector<std::vector<const StarExposure*>> by_epoch(N);
  for (const StarExposure& e : p.d.exposures) {
    const auto it = std::find_if(r.epochs.begin(), r.epochs.end(), [&](const BatchEpoch& x) { return x.t == e.t; });
    ASSERT_NE(it, r.epochs.end());
    const std::size_t k = static_cast<std::size_t>(it - r.epochs.begin());
    for (StarObservation o : e.stars) {
      o.sigma = p.trackers[e.tracker].sigma;
      problem.AddResidualBlock(new StarCost(p.trackers[e.tracker].q_B_S, o), nullptr, q[k].data());
    }
  }
  auto bias = [&](std::size_t k) { return b[blk[k]].data(); };
  for (std::size_t k = 0; k + 1 < N; ++k) {
    const PreintegratedRotation pre =
        preintegrate_gyro(p.d.gyro, r.epochs[k].t, r.epochs[k + 1].t, Eigen::Vector3d(bias(k)[0], bias(k)[1], bias(k)[2]), p.gyro);
    problem.AddResidualBlock(new GyroIntervalCost(pre), nullptr, q[k].data(), q[k + 1].data(), bias(k));
  }
  for (std::size_t j = 0; j + 1 < b.size(); ++j) {
    problem.AddResidualBlock(new BiasRandomWalkCost(p.gyro.rrw, block_start[j + 1] - block_start[j]), nullptr,
                             b[j].data(), b[j + 1].data());
  }
  problem.AddResidualBlock(new BiasPriorCost(Eigen::Vector3d::Zero(), *p.gyro.bias_sigma), nullptr, b[0].data());

  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  ceres::Covariance cov(co);
  // Every pair among the blocks of two neighbouring epochs, each pair once.
  std::set<std::pair<const double*, const double*>> pairs;
  for (std::size_t k = 0; k < N; ++k) {
    std::vector<const double*> v = {q[k].data(), bias(k)};
    if (k + 1 < N) {
      v.push_back(q[k + 1].data());
      v.push_back(bias(k + 1));
    }
    for (const double* x : v) {
      for (const double* y : v) pairs.emplace(std::min(x, y), std::max(x, y));
    }
  }
  const std::vector<std::pair<const double*, const double*>> blocks(pairs.begin(), pairs.end());
  ASSERT_TRUE(cov.Compute(blocks, &problem));
  using RM3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  auto get = [&](const double* x, const double* y) {
    RM3 m;
    EXPECT_TRUE(cov.GetCovarianceBlockInTangentSpace(x, y, m.data()));
    return Eigen::Matrix3d(m);
  };
  double worst = 0.0;
  for (std::size_t k = 0; k < N; ++k) {
    Matrix6d P;
    P << get(q[k].data(), q[k].data()), get(q[k].data(), bias(k)), get(q[k].data(), bias(k)).transpose(),
        get(bias(k), bias(k));
    const Vector6d sd = P.diagonal().cwiseSqrt();
    const Matrix6d rel = sd.cwiseInverse().asDiagonal() * (r.epochs[k].P - P) * sd.cwiseInverse().asDiagonal();
    worst = std::max(worst, rel.cwiseAbs().maxCoeff());
    if (k + 1 < N) {
      Matrix6d C;
      C << get(q[k].data(), q[k + 1].data()), get(q[k].data(), bias(k + 1)), get(bias(k), q[k + 1].data()),
          get(bias(k), bias(k + 1));
      const Vector6d sd1 = r.epochs[k + 1].P.diagonal().cwiseSqrt();
      const Matrix6d relc = sd.cwiseInverse().asDiagonal() * (r.cross[k] - C) * sd1.cwiseInverse().asDiagonal();
      worst = std::max(worst, relc.cwiseAbs().maxCoeff());
    }
  }
  std::printf("O(N) covariance vs ceres::Covariance (%zu bias blocks): max relative difference %.2e\n", b.size(),
              worst);
  EXPECT_LT(worst, 1e-6);
}

SimConfig small_config() {
  SimConfig cfg;
  cfg.duration = 40;
  cfg.gyro_dt = 0.5;
  cfg.star_dt = 2.0;
  cfg.stars = 3;
  cfg.arw = 2e-5;
  cfg.rrw = 5e-7;
  cfg.trackers = {SimTracker{Quaternion::identity(), 5e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(0, 1, 0), 1.4), 7e-5}};
  cfg.omega_B = Eigen::Vector3d(0.02, -0.01, 0.015);
  return cfg;
}

TEST(BatchSolver, CovarianceEqualsCeresCovarianceRandomWalkBias) {
  const Problem p = make_problem(small_config(), 3, 2e-5);
  const BatchResult r = solve(p);
  expect_covariance_matches_ceres(p, r, BiasModel::random_walk);
}

TEST(BatchSolver, CovarianceEqualsCeresCovarianceConstantBias) {
  const Problem p = make_problem(small_config(), 4, 2e-5);
  BatchOptions o;
  o.bias_model = BiasModel::constant;
  const BatchResult r = solve(p, o);
  for (const BatchEpoch& e : r.epochs) EXPECT_EQ(e.bias_B, r.epochs.front().bias_B);
  expect_covariance_matches_ceres(p, r, BiasModel::constant);
}

TEST(BatchSolver, CovarianceEqualsCeresCovarianceSegmentedBias) {
  const Problem p = make_problem(small_config(), 6, 2e-5);  // epochs every 2 s
  BatchOptions o;
  o.bias_segment_seconds = 7.0;  // 3 or 4 epochs per bias block
  const BatchResult r = solve(p, o);
  EXPECT_EQ(r.bias_segment_seconds, 7.0);
  const std::vector<std::size_t> blk = bias_blocks(r, BiasModel::random_walk, 7.0);
  for (std::size_t k = 1; k < r.epochs.size(); ++k) {
    if (blk[k] == blk[k - 1]) {
      EXPECT_EQ(r.epochs[k].bias_B, r.epochs[k - 1].bias_B) << k;
    } else {
      EXPECT_NE(r.epochs[k].bias_B, r.epochs[k - 1].bias_B) << k;
    }
  }
  EXPECT_GT(blk.back() + 1, 4u);
  EXPECT_LT(blk.back() + 1, r.epochs.size() / 2);
  expect_covariance_matches_ceres(p, r, BiasModel::random_walk, 7.0);
}

// The two ends of the segment length: shorter than the epoch spacing is the per-epoch model
// (exactly the same problem), longer than the data is one bias block, i.e. the constant model
// (the same problem up to the first guess of the bias).
TEST(BatchSolver, SegmentsReduceToThePerEpochAndTheConstantModels) {
  const Problem p = make_problem(small_config(), 7, 2e-5);
  BatchOptions fine;
  fine.bias_segment_seconds = 1.5;  // epochs every 2 s
  expect_same_solution(solve(p, fine), solve(p), 1e-12, 1e-12);
  BatchOptions constant;
  constant.bias_model = BiasModel::constant;
  BatchOptions one;
  one.bias_segment_seconds = 1e6;
  expect_same_solution(solve(p, one), solve(p, constant), 1e-4, 1e-6);
}

// The bridge at gyro resolution for a piecewise-constant bias, against the batch solution itself
// with extra epochs: an exposure without stars at a gyro time adds an attitude block there (and
// splits one gyro interval in two) but no information, so the solution at that epoch is the
// exact conditional the bridge computes.
TEST(BatchSolver, GyroRateBridgeWithSegmentsEqualsExtraEpochs) {
  for (const double segment : {7.0, 0.0}) {
    SCOPED_TRACE(segment);
    const Problem p = make_problem(small_config(), 8, 2e-5);
    BatchOptions o;
    if (segment > 0.0) {
      o.bias_segment_seconds = segment;
    } else {
      o.bias_model = BiasModel::constant;
    }
    const BatchResult r = solve(p, o);
    const std::vector<BatchEpoch> at = batch_at_gyro(p.gyro, p.d.gyro, r);
    Problem extra = p;
    std::vector<double> probe;
    // Probes strictly inside an interval and in the segment of its start epoch: a probe before the
    // first epoch of its segment would move that segment's start (a different problem).
    std::size_t k = 0;
    for (const BatchEpoch& e : at) {
      while (k + 1 < r.epochs.size() && r.epochs[k + 1].t <= e.t) ++k;
      const bool is_epoch = r.epochs[k].t == e.t;
      const bool same_segment = segment == 0.0 || std::floor((e.t - r.epochs[0].t) / segment) ==
                                                      std::floor((r.epochs[k].t - r.epochs[0].t) / segment);
      if (!is_epoch && same_segment && probe.size() < 12 && k % 2 == 1) probe.push_back(e.t);
    }
    ASSERT_EQ(probe.size(), 12u);
    for (const double t : probe) extra.d.exposures.push_back(StarExposure{t, 0, {}});
    const BatchResult x = solve(extra, o);
    double worst_mean = 0.0, worst_cov = 0.0;
    for (const double t : probe) {
      const auto ia = std::find_if(at.begin(), at.end(), [&](const BatchEpoch& e) { return e.t == t; });
      const auto ix = std::find_if(x.epochs.begin(), x.epochs.end(), [&](const BatchEpoch& e) { return e.t == t; });
      ASSERT_NE(ix, x.epochs.end());
      const auto [dm, dc] = normalized_difference(ia->q_I_B, ia->bias_B, ia->P, ix->q_I_B, ix->bias_B, ix->P);
      worst_mean = std::max(worst_mean, dm);
      worst_cov = std::max(worst_cov, dc);
    }
    std::printf("bridge vs extra epochs (segment %.0f s): mean %.2e sigma, covariance %.2e\n", segment, worst_mean,
                worst_cov);
    EXPECT_LT(worst_mean, 1e-3);
    EXPECT_LT(worst_cov, 1e-3);
  }
}

// ---------------------------------------------------------------------------------------------
// Monte Carlo consistency
// ---------------------------------------------------------------------------------------------
SimConfig mc_config() {
  SimConfig cfg;
  cfg.duration = 200;
  cfg.gyro_dt = 0.5;
  cfg.star_dt = 2.0;
  cfg.stars = 3;
  cfg.arw = 3e-5;
  cfg.rrw = 2e-7;
  cfg.trackers = {SimTracker{Quaternion::identity(), 5e-5},
                  SimTracker{from_axis_angle(Eigen::Vector3d(1, 0, 0), 1.5), 7e-5}};
  cfg.omega_B = Eigen::Vector3d(0.01, 0.004, -0.006);
  return cfg;
}

void expect_monte_carlo_consistent(const BatchOptions& options, const char* label) {
  const double bias_sigma = 2e-5;
  const int runs = 50;
  std::mt19937_64 gen(91);
  std::normal_distribution<double> n01(0.0, 1.0);
  Eigen::Vector3d se = Eigen::Vector3d::Zero(), var = Eigen::Vector3d::Zero();
  double nees_sum = 0.0;
  long count = 0;
  for (int m = 0; m < runs; ++m) {
    SimConfig c = mc_config();
    // The truth is drawn from the prior the solver is given, or NEES would not be χ².
    c.bias0_B = bias_sigma * Eigen::Vector3d(n01(gen), n01(gen), n01(gen));
    c.q0_I_B = testing::Rng(3000 + m).rotation();
    const Problem p = make_problem(c, 900 + m, bias_sigma);
    const BatchResult r = solve(p, options);
    ASSERT_TRUE(r.converged) << r.termination;
    double run_nees = 0.0;
    for (const BatchEpoch& e : r.epochs) {
      const Vector6d x = error_of(p.d, e);
      se += x.head<3>().cwiseAbs2();
      var += e.P.diagonal().head<3>();
      run_nees += x.dot(e.P.ldlt().solve(x));
      ++count;
    }
    nees_sum += run_nees / static_cast<double>(r.epochs.size());
  }
  const double nees = nees_sum / runs;
  const double lo = chi_square_quantile(0.025, 6 * runs) / runs, hi = chi_square_quantile(0.975, 6 * runs) / runs;
  std::printf("batch Monte Carlo (%s): mean NEES %.3f (95%% interval [%.3f, %.3f])\n", label, nees, lo, hi);
  EXPECT_GT(nees, lo);
  EXPECT_LT(nees, hi);
  for (int i = 0; i < 3; ++i) {
    const double rms = std::sqrt(se[i] / static_cast<double>(count));
    const double sigma = std::sqrt(var[i] / static_cast<double>(count));
    std::printf("axis %d: RMS %.3e rad, mean sigma %.3e rad, ratio %.3f\n", i, rms, sigma, rms / sigma);
    EXPECT_NEAR(rms / sigma, 1.0, 0.10) << "axis " << i;
  }
}

TEST(BatchSolver, MonteCarloRmsMatchesSigmaAndNeesIsChiSquareConsistent) {
  expect_monte_carlo_consistent({}, "a bias block per epoch");
}

// Bias blocks of 10 s (5 epochs) while the truth's bias walks continuously: the variation inside a
// segment (rrw·√(10 s) ≈ 6e-7 rad/s) is small against the bias σ, so the model stays consistent.
TEST(BatchSolver, MonteCarloWithBiasSegmentsIsConsistent) {
  BatchOptions o;
  o.bias_segment_seconds = 10.0;
  expect_monte_carlo_consistent(o, "10 s bias segments");
}

// ---------------------------------------------------------------------------------------------
// Any attitude, either initialization: the same solution
// ---------------------------------------------------------------------------------------------
TEST(BatchSolver, ConvergesToTheSameSolutionFromAnyAttitudeAndEitherInitialization) {
  testing::Rng rng(57);
  for (int m = 0; m < 12; ++m) {
    SimConfig c = small_config();
    c.duration = 60;
    c.q0_I_B = rng.rotation();  // uniform over SO(3), either sign of w
    c.omega_B = rng.unit_vector() * rng.uniform(0.005, 0.05);
    const Problem p = make_problem(c, 400 + static_cast<unsigned>(m), 2e-5);
    BatchOptions a, b;
    a.initialization = Initialization::mekf;
    b.initialization = Initialization::quest_chain;
    const BatchResult ra = solve(p, a), rb = solve(p, b);
    ASSERT_EQ(ra.epochs.size(), rb.epochs.size());
    double worst_diff = 0.0, worst_err = 0.0;
    for (std::size_t k = 0; k < ra.epochs.size(); ++k) {
      const auto [dm, dc] = normalized_difference(rb.epochs[k].q_I_B, rb.epochs[k].bias_B, rb.epochs[k].P,
                                                  ra.epochs[k].q_I_B, ra.epochs[k].bias_B, ra.epochs[k].P);
      worst_diff = std::max({worst_diff, dm, dc});
      const Vector6d x = error_of(p.d, ra.epochs[k]);
      worst_err = std::max(worst_err, x.cwiseQuotient(ra.epochs[k].P.diagonal().cwiseSqrt()).cwiseAbs().maxCoeff());
      EXPECT_GE(ra.epochs[k].q_I_B.w(), 0.0);  // canonical sign
    }
    EXPECT_LT(worst_diff, 1e-3) << "run " << m;
    EXPECT_LT(worst_err, 5.0) << "run " << m;
  }
}

// A wrong a-priori attitude with a covariance that admits it, 0.3° off (σ 0.5°: the filter's
// update corrects it) or anywhere on SO(3) (σ 90°, up to 180° off: the filter re-initializes from
// QUEST, rule 1 of docs/estimators.md): the batch solution is the one started from QUEST.
TEST(BatchSolver, AnyAPrioriAttitudeGivesTheSameSolution) {
  testing::Rng rng(58);
  for (int m = 0; m < 12; ++m) {
    SimConfig c = small_config();
    c.duration = 60;
    c.q0_I_B = rng.rotation();
    const Problem p = make_problem(c, 500 + static_cast<unsigned>(m), 2e-5);
    BatchOptions o;
    if (m % 2 == 0) {  // anywhere, up to 180° off (the filter's consistency test re-initializes)
      o.initial_attitude = AttitudePrior{rng.rotation(), std::pow(std::numbers::pi / 2, 2) * Eigen::Matrix3d::Identity()};
    } else {  // 0.3° off with a 0.5° σ (3σ below MekfParameters::reinit_sigma3: the update corrects it)
      const Quaternion off = c.q0_I_B * Exp(Eigen::Vector3d(rng.unit_vector() * (0.3 * std::numbers::pi / 180)));
      o.initial_attitude = AttitudePrior{off, std::pow(0.5 * std::numbers::pi / 180, 2) * Eigen::Matrix3d::Identity()};
    }
    const BatchResult from_prior = solve(p, o);
    EXPECT_TRUE(from_prior.converged) << "run " << m << ": " << from_prior.termination;
    SCOPED_TRACE(m);
    expect_same_solution(from_prior, solve(p), 1e-3, 1e-3);
  }
}

TEST(BatchSolver, LargeBiasIsRepreintegratedAndRecovered) {
  SimConfig c = small_config();
  c.duration = 100;
  c.bias0_B = Eigen::Vector3d(4e-4, -3e-4, 5e-4);  // ≈ 100 °/h, far from the zero initial guess
  const Problem p = make_problem(c, 8, 1e-3);
  BatchOptions o;
  o.initialization = Initialization::quest_chain;  // starts from zero bias
  const BatchResult r = solve(p, o);
  EXPECT_TRUE(r.converged) << r.termination;
  EXPECT_GE(r.repreintegrations, 1);
  for (const BatchEpoch& e : r.epochs) {
    const Vector6d x = error_of(p.d, e);
    EXPECT_LT(x.cwiseQuotient(e.P.diagonal().cwiseSqrt()).cwiseAbs().maxCoeff(), 5.0) << e.t;
  }
  // After the last re-preintegration the linearization point is the solution: the result is the
  // one obtained when starting from the MEKF (which estimates the bias on its way).
  const BatchResult m = solve(p);
  for (std::size_t k = 0; k < r.epochs.size(); ++k) {
    const auto [dm, dc] = normalized_difference(r.epochs[k].q_I_B, r.epochs[k].bias_B, r.epochs[k].P,
                                                m.epochs[k].q_I_B, m.epochs[k].bias_B, m.epochs[k].P);
    EXPECT_LT(dm, 0.01) << k;
    EXPECT_LT(dc, 0.01) << k;
  }
}

// ---------------------------------------------------------------------------------------------
// False stars: robust loss and σ-editing
// ---------------------------------------------------------------------------------------------
double attitude_rms(const SimData& d, const BatchResult& r) {
  double s = 0.0;
  for (const BatchEpoch& e : r.epochs) s += boxminus(d.truth(e.t), e.q_I_B).squaredNorm();
  return std::sqrt(s / static_cast<double>(r.epochs.size()));
}

TEST(BatchSolver, FalseStarsAreEditedAndNamedAndTheCleanAccuracyIsKept) {
  SimConfig c = small_config();
  c.duration = 300;
  c.star_dt = 1.0;
  c.stars = 4;
  const Problem clean = make_problem(c, 17, 2e-5);
  // 5% of the stars replaced by false ones: a measured direction somewhere in the field of view
  // that belongs to no catalog star (a misidentification), tagged in the star id.
  Problem bad = clean;
  std::mt19937_64 gen(23);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::set<std::pair<double, std::size_t>> planted;  // (t, index)
  std::size_t total = 0;
  for (StarExposure& e : bad.d.exposures) {
    for (std::size_t i = 0; i < e.stars.size(); ++i, ++total) {
      if (u(gen) >= 0.05) continue;
      e.stars[i].b_S = Eigen::Vector3d(0.24 * u(gen) - 0.12, 0.24 * u(gen) - 0.12, 1.0).normalized();
      e.stars[i].star_id = "FALSE" + std::to_string(planted.size());
      planted.emplace(e.t, i);
    }
  }
  ASSERT_GT(planted.size(), 30u);
  const double rms_clean = attitude_rms(clean.d, solve(clean));

  for (const Loss loss : {Loss::none, Loss::huber, Loss::cauchy}) {
    BatchOptions o;
    o.loss = loss;
    o.edit_sigma = 3.0;
    const BatchResult r = solve(bad, o);
    EXPECT_TRUE(r.converged) << r.termination;
    std::set<std::pair<double, std::size_t>> edited;
    std::size_t good_edited = 0;
    for (const EditRecord& e : r.edits) {
      EXPECT_EQ(e.reason, EditReason::sigma_edit);
      EXPECT_GE(e.pass, 1);
      edited.emplace(e.t, e.index);
      if (e.star_id.rfind("FALSE", 0) != 0) ++good_edited;
      if (e.star_id.rfind("FALSE", 0) == 0) {
        EXPECT_GT(e.normalized_residual, 100.0);
      }
    }
    for (const auto& f : planted) EXPECT_TRUE(edited.count(f)) << "false star at t = " << f.first << " not edited";
    EXPECT_LE(good_edited, total / 200) << "too many good stars edited";
    const double rms = attitude_rms(bad.d, r);
    std::printf("loss %d: %zu edits (%zu planted, %zu good), RMS %.3e vs clean %.3e, star RMS %.3f\n",
                static_cast<int>(loss), r.edits.size(), planted.size(), good_edited, rms, rms_clean, r.star_rms);
    EXPECT_LT(rms, 1.10 * rms_clean);
    EXPECT_NEAR(r.star_rms, 1.0, 0.1);
  }
  // A robust loss alone (no editing) already keeps the false stars from pulling the solution.
  BatchOptions cauchy;
  cauchy.loss = Loss::cauchy;
  cauchy.loss_scale = 2.0;
  EXPECT_LT(attitude_rms(bad.d, solve(bad, cauchy)), 1.10 * rms_clean);
}

// ---------------------------------------------------------------------------------------------
// Windows
// ---------------------------------------------------------------------------------------------
TEST(BatchSolver, OverlappingWindowsJoinWithoutJumpsAndMatchTheSingleWindow) {
  SimConfig c = mc_config();
  c.duration = 1600;
  c.gyro_dt = 0.5;
  c.star_dt = 2.0;
  const Problem p = make_problem(c, 31, 2e-5);
  const BatchResult single = solve(p);
  BatchOptions o;
  o.window_seconds = 600;
  o.window_overlap_seconds = 300;
  const BatchResult w = solve(p, o);
  EXPECT_EQ(w.windows, 5u);
  ASSERT_EQ(w.epochs.size(), single.epochs.size());
  ASSERT_EQ(w.cross.size(), single.cross.size());
  double worst_diff = 0.0, worst_jump = 0.0;
  for (std::size_t k = 0; k < w.epochs.size(); ++k) {
    ASSERT_EQ(w.epochs[k].t, single.epochs[k].t);
    const auto [dm, dc] = normalized_difference(w.epochs[k].q_I_B, w.epochs[k].bias_B, w.epochs[k].P,
                                                single.epochs[k].q_I_B, single.epochs[k].bias_B, single.epochs[k].P);
    worst_diff = std::max(worst_diff, dm);
    if (k + 1 < w.epochs.size()) {
      // A jump is a change between neighbouring epochs that the single-window solution does not
      // have: the step of the windowed solution minus the step of the single one, in σ.
      Vector6d step_w, step_s;
      step_w << boxminus(w.epochs[k + 1].q_I_B, w.epochs[k].q_I_B), w.epochs[k + 1].bias_B - w.epochs[k].bias_B;
      step_s << boxminus(single.epochs[k + 1].q_I_B, single.epochs[k].q_I_B),
          single.epochs[k + 1].bias_B - single.epochs[k].bias_B;
      const Vector6d sd = single.epochs[k].P.diagonal().cwiseSqrt();
      const Vector6d jr = (step_w - step_s).cwiseQuotient(sd).cwiseAbs();
      worst_jump = std::max(worst_jump, jr.maxCoeff());
    }
  }
  std::printf("windows: max difference from one window %.3f sigma, max jump %.3f sigma\n", worst_diff, worst_jump);
  EXPECT_LT(worst_diff, 1.0);
  EXPECT_LT(worst_jump, 0.1);
  // The bridge still works across the joins.
  EXPECT_EQ(batch_at_gyro(p.gyro, p.d.gyro, w).size(), batch_at_gyro(p.gyro, p.d.gyro, single).size());
}

TEST(BatchSolver, SchurAndNormalCholeskyGiveTheSameSolution) {
  const Problem p = make_problem(small_config(), 12, 2e-5);
  BatchOptions o;
  o.linear_solver = LinearSolver::sparse_schur;
  expect_same_solution(solve(p, o), solve(p), 1e-4, 1e-6);
}

TEST(BatchSolver, AutodiffResidualsGiveTheSameSolution) {
  const Problem p = make_problem(small_config(), 14, 2e-5);
  BatchOptions o;
  o.autodiff_residuals = true;
  expect_same_solution(solve(p, o), solve(p), 1e-4, 1e-6);
}

TEST(BatchSolver, ReportsProgress) {
  const Problem p = make_problem(small_config(), 13, 2e-5);
  BatchOptions o;
  std::vector<BatchProgress::Stage> stages;
  o.progress = [&](const BatchProgress& pr) { stages.push_back(pr.stage); };
  solve(p, o);
  ASSERT_FALSE(stages.empty());
  EXPECT_EQ(stages.front(), BatchProgress::Stage::initialization);
  EXPECT_EQ(stages.back(), BatchProgress::Stage::done);
  EXPECT_NE(std::find(stages.begin(), stages.end(), BatchProgress::Stage::solve), stages.end());
}

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------
TEST(BatchSolver, RejectsUnusableInputWithBatchError) {
  const Problem p = make_problem(small_config(), 5, 2e-5);
  EXPECT_THROW(solve_batch(p.gyro, p.trackers, p.d.gyro, {}, {}), BatchError);
  // Gyro not covering the exposures.
  const std::vector<GyroSample> short_gyro(p.d.gyro.begin(), p.d.gyro.begin() + 20);
  EXPECT_THROW(solve_batch(p.gyro, p.trackers, short_gyro, p.d.exposures, {}), BatchError);
  // Unknown tracker.
  std::vector<StarExposure> bad = p.d.exposures;
  bad[3].tracker = 7;
  EXPECT_THROW(solve_batch(p.gyro, p.trackers, p.d.gyro, bad, {}), BatchError);
  // Options.
  BatchOptions o;
  o.loss_scale = 0.0;
  EXPECT_THROW(solve(p, o), BatchError);
  o = {};
  o.edit_sigma = 0.5;
  EXPECT_THROW(solve(p, o), BatchError);
  o = {};
  o.window_seconds = 10;
  o.window_overlap_seconds = 20;
  EXPECT_THROW(solve(p, o), BatchError);
  o = {};
  o.initial_attitude = AttitudePrior{Quaternion::identity(), -Eigen::Matrix3d::Identity()};
  EXPECT_THROW(solve(p, o), BatchError);
  o.initial_attitude = AttitudePrior{Quaternion::from_xyzw(0, 0, 0, 1.1), Eigen::Matrix3d::Identity()};
  EXPECT_THROW(solve(p, o), BatchError);
  o.initial_attitude->P_att = Eigen::Matrix3d::Identity();
  o.initialization = Initialization::quest_chain;
  EXPECT_THROW(solve(p, o), BatchError);
  o = {};
  o.bias_segment_seconds = -1.0;
  EXPECT_THROW(solve(p, o), BatchError);
  o.bias_segment_seconds = std::nan("");
  EXPECT_THROW(solve(p, o), BatchError);
  o.bias_segment_seconds = 10.0;
  o.bias_model = BiasModel::constant;  // segments belong to the random walk
  EXPECT_THROW(solve(p, o), BatchError);
  // Random walk without rrw.
  Problem q = p;
  q.gyro.rrw = 0.0;
  EXPECT_THROW(solve(q), BatchError);
  BatchOptions c;
  c.bias_model = BiasModel::constant;
  EXPECT_NO_THROW(solve(q, c));
  // Invalid stars are reported, not fatal.
  std::vector<StarExposure> nan_star = p.d.exposures;
  nan_star[2].stars[1].b_S = Eigen::Vector3d(0, 0, 2);
  const BatchResult r = solve_batch(p.gyro, p.trackers, p.d.gyro, nan_star, {});
  ASSERT_EQ(r.edits.size(), 1u);
  EXPECT_EQ(r.edits[0].reason, EditReason::invalid);
  EXPECT_EQ(r.edits[0].t, nan_star[2].t);
  EXPECT_EQ(r.edits[0].index, 1u);
}

}  // namespace
}  // namespace hamilton::batch
