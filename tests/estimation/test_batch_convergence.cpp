// The batch solver's speed-ups (issue 15) against references that do not use them:
//   * the smoother initialization reaches the solution of the MEKF initialization (converged far
//     tighter than the defaults) to 1e-9 rad, in fewer iterations;
//   * the convergence rule stops when it says: the reported final step is below step_tolerance,
//     a tolerance so large that any step passes stops after the first step, and the solution it
//     stops at is within step_tolerance posterior σ of the tightly converged one;
//   * windows solved two at a time on two threads give exactly (bit for bit) the sequential
//     solve, in solve_batch and through WindowedBatch::solve_next.
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/kinematics.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "testing/mekf_simulation.hpp"

namespace hamilton::batch {
namespace {

struct Problem {
  SimData d;
  GyroModel gyro;
  std::vector<StarTracker> trackers;
};

SimConfig config(double duration) {
  SimConfig cfg;
  cfg.duration = duration;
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

Problem make_problem(double duration, unsigned seed) {
  const SimConfig cfg = config(duration);
  Problem p{simulate(cfg, seed), {}, {}};
  const MekfParameters mp = params_for(cfg, 2e-5);
  p.gyro = mp.gyro;
  p.trackers = mp.trackers;
  return p;
}

BatchResult solve(const Problem& p, const BatchOptions& o) {
  return solve_batch(p.gyro, p.trackers, p.d.gyro, p.d.exposures, o);
}

// The tightly converged reference: the MEKF start, Ceres' tolerances near machine precision and
// the step rule off.
BatchOptions tight() {
  BatchOptions o;
  o.initialization = Initialization::mekf;
  o.step_tolerance = 0.0;
  o.function_tolerance = 1e-15;
  return o;
}

// The difference of two solutions in the posterior of `ref`: max over epochs of √(δᵀ P⁻¹ δ).
double posterior_distance(const BatchResult& a, const BatchResult& ref) {
  double worst = 0.0;
  for (std::size_t k = 0; k < ref.epochs.size(); ++k) {
    Vector6d d;
    d << boxminus(a.epochs[k].q_I_B, ref.epochs[k].q_I_B), a.epochs[k].bias_B - ref.epochs[k].bias_B;
    worst = std::max(worst, d.dot(ref.epochs[k].P.ldlt().solve(d)));
  }
  return std::sqrt(worst);
}

TEST(BatchConvergence, SmootherInitializationReachesTheMekfInitializedSolution) {
  const Problem p = make_problem(400, 71);
  const BatchResult ref = solve(p, tight());
  BatchOptions o;  // defaults: the smoother start and the step rule
  ASSERT_EQ(o.initialization, Initialization::smoother);
  const BatchResult r = solve(p, o);
  ASSERT_TRUE(r.converged) << r.termination;
  ASSERT_EQ(r.epochs.size(), ref.epochs.size());
  double worst_angle = 0.0, worst_bias = 0.0;
  for (std::size_t k = 0; k < r.epochs.size(); ++k) {
    worst_angle = std::max(worst_angle, boxminus(r.epochs[k].q_I_B, ref.epochs[k].q_I_B).norm());
    worst_bias = std::max(worst_bias, (r.epochs[k].bias_B - ref.epochs[k].bias_B).norm());
  }
  std::printf("smoother start: %d iterations (MEKF start, tight: %d), max difference %.3g rad, %.3g rad/s\n",
              r.iterations, ref.iterations, worst_angle, worst_bias);
  EXPECT_LT(worst_angle, 1e-9);
  EXPECT_LT(worst_bias, 1e-11);
  EXPECT_LT(r.iterations, ref.iterations);
  EXPECT_EQ(r.passes, 1);
}

TEST(BatchConvergence, TheRuleStopsWhenItSays) {
  const Problem p = make_problem(400, 72);
  const BatchResult ref = solve(p, tight());
  // Ceres' function tolerance out of the way, so that the rule is what stops every solve.
  // On this small, nearly linear problem the first step from the smoother is about 0.01 σ and
  // the second is at rounding level (LM then fails to decrease the cost): a tolerance of 0.05
  // lets the rule end it after the first.
  BatchOptions o;
  o.function_tolerance = 1e-15;
  o.step_tolerance = 0.05;
  const BatchResult r = solve(p, o);
  ASSERT_TRUE(r.converged) << r.termination;
  EXPECT_NE(r.termination.find("callback"), std::string::npos) << r.termination;
  // The reported last step (measured by the posterior) is below the tolerance, and the solution
  // is closer to the tight one than that step.
  EXPECT_GT(r.final_step, 0.0);
  EXPECT_LE(r.final_step, o.step_tolerance);
  const double distance = posterior_distance(r, ref);
  std::printf("final step %.3g posterior sigma; distance from the tight solution %.3g sigma\n", r.final_step, distance);
  EXPECT_LT(distance, o.step_tolerance);
  // A tolerance any step passes: one Ceres step (iteration 0 and one more), and no second pass.
  BatchOptions loose = o;
  loose.step_tolerance = 1e6;
  const BatchResult one = solve(p, loose);
  EXPECT_EQ(one.iterations, 2);
  EXPECT_EQ(one.passes, 1);
  EXPECT_EQ(r.iterations, 2);
  // Off: Ceres' function tolerance alone takes more iterations.
  BatchOptions off = o;
  off.step_tolerance = 0.0;
  EXPECT_GT(solve(p, off).iterations, r.iterations);
}

void expect_bit_identical(const BatchResult& a, const BatchResult& b) {
  ASSERT_EQ(a.epochs.size(), b.epochs.size());
  ASSERT_EQ(a.cross.size(), b.cross.size());
  for (std::size_t k = 0; k < a.epochs.size(); ++k) {
    EXPECT_EQ(a.epochs[k].t, b.epochs[k].t);
    EXPECT_EQ(std::memcmp(a.epochs[k].q_I_B.xyzw().data(), b.epochs[k].q_I_B.xyzw().data(), 4 * sizeof(double)), 0) << k;
    EXPECT_EQ(std::memcmp(a.epochs[k].bias_B.data(), b.epochs[k].bias_B.data(), 3 * sizeof(double)), 0) << k;
    EXPECT_EQ(std::memcmp(a.epochs[k].P.data(), b.epochs[k].P.data(), 36 * sizeof(double)), 0) << k;
  }
  for (std::size_t k = 0; k < a.cross.size(); ++k) {
    EXPECT_EQ(std::memcmp(a.cross[k].data(), b.cross[k].data(), 36 * sizeof(double)), 0) << k;
  }
  ASSERT_EQ(a.edits.size(), b.edits.size());
  for (std::size_t i = 0; i < a.edits.size(); ++i) {
    EXPECT_EQ(a.edits[i].t, b.edits[i].t);
    EXPECT_EQ(a.edits[i].index, b.edits[i].index);
    EXPECT_EQ(a.edits[i].normalized_residual, b.edits[i].normalized_residual);
  }
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.passes, b.passes);
  EXPECT_EQ(a.final_cost, b.final_cost);
  EXPECT_EQ(a.final_step, b.final_step);
  EXPECT_EQ(a.star_rms, b.star_rms);
  EXPECT_EQ(a.windows, b.windows);
}

TEST(BatchConvergence, WindowsOnTwoThreadsEqualTheSequentialSolveBitForBit) {
  Problem p = make_problem(1300, 73);
  // A few unusable stars and outliers, so that edits and invalid records are compared too.
  p.d.exposures[10].stars[0].b_S = Eigen::Vector3d(0.0, 0.0, 2.0);
  p.d.exposures[300].stars[1].b_S = rotate(from_axis_angle(Eigen::Vector3d(0, 1, 0), 1e-3), p.d.exposures[300].stars[1].b_S);
  BatchOptions o;
  o.window_seconds = 500;
  o.window_overlap_seconds = 200;
  o.loss = Loss::huber;
  o.edit_sigma = 4.0;
  const BatchResult sequential = solve(p, o);
  ASSERT_GE(sequential.windows, 3u);
  EXPECT_FALSE(sequential.edits.empty());
  o.num_threads = 2;
  const BatchResult parallel = solve(p, o);
  expect_bit_identical(parallel, sequential);

  // WindowedBatch: the windows two at a time against one at a time, chunk by chunk.
  const double t0 = p.d.exposures.front().t, t1 = p.d.exposures.back().t;
  BatchOptions one = o;
  one.num_threads = 1;
  WindowedBatch a(p.gyro, p.trackers, one, t0, t1), b(p.gyro, p.trackers, o, t0, t1);
  std::vector<BatchEpoch> ea, eb;
  for (std::size_t w = 0; w < a.windows().size(); ++w) {
    a.solve_next(p.d.gyro, p.d.exposures);
    for (const BatchEpoch& e : a.take_final().epochs) ea.push_back(e);
  }
  for (std::size_t w = 0; w < b.windows().size(); w += 2) {
    const std::size_t n = std::min<std::size_t>(2, b.windows().size() - w);
    const std::vector<WindowedBatch::WindowData> in(n, WindowedBatch::WindowData{p.d.gyro, p.d.exposures, {}});
    b.solve_next(in);
    for (const BatchEpoch& e : b.take_final().epochs) eb.push_back(e);
  }
  ASSERT_EQ(ea.size(), eb.size());
  for (std::size_t k = 0; k < ea.size(); ++k) {
    EXPECT_EQ(std::memcmp(ea[k].q_I_B.xyzw().data(), eb[k].q_I_B.xyzw().data(), 4 * sizeof(double)), 0) << k;
    EXPECT_EQ(std::memcmp(ea[k].P.data(), eb[k].P.data(), 36 * sizeof(double)), 0) << k;
  }
  EXPECT_EQ(a.summary().iterations, b.summary().iterations);
}

}  // namespace
}  // namespace hamilton::batch
