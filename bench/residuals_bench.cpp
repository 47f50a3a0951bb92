// Batch-solver residual benchmarks: the cost of one Evaluate() WITH all Jacobians — what Ceres calls
// once per residual block per iteration — for the analytic cost functions against the autodiff
// versions of the same residuals (ceres::AutoDiffCostFunction over ceres::Jet, through the core's
// templated Exp/Log/⊞/⊟/transform). Both sides produce the same numbers (test_batch_residuals).
//
//   BM_Star/analytic          StarCost::Evaluate                (residual 2, block 4)
//   BM_Star/autodiff          AutoDiffCostFunction<StarFunctor, 2, 4>
//   BM_GyroInterval/analytic  GyroIntervalCost::Evaluate        (residual 3, blocks 4, 4, 3)
//   BM_GyroInterval/autodiff  AutoDiffCostFunction<GyroIntervalFunctor, 3, 4, 4, 3>
//   BM_*/residual_only        analytic Evaluate without Jacobians (the line-search / cost-only call)
//
// Method (as bench_core): kN pre-generated random problems (fixed seed) are cycled, so no constant
// folds and no result is reused; every residual and Jacobian buffer goes through DoNotOptimize.
// Each problem owns its own cost objects (the Jacobian code must read its own data).
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/quaternion.hpp>
#include "batch/preintegration.hpp"
#include "batch/residuals.hpp"
#include <hamilton/estimation/models.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstddef>
#include <memory>
#include <random>
#include <vector>

namespace {

using hamilton::Quaternion;
namespace batch = hamilton::batch::detail;

constexpr std::size_t kN = 256;

std::mt19937_64& engine() {
  static std::mt19937_64 gen(20240611);
  return gen;
}
double gauss(double s) { return std::normal_distribution<double>(0.0, s)(engine()); }
Eigen::Vector3d gauss3(double s) { return Eigen::Vector3d(gauss(s), gauss(s), gauss(s)); }
Quaternion rotation() { return Quaternion::from_xyzw(gauss(1), gauss(1), gauss(1), gauss(1)).normalized(); }

struct StarProblem {
  Eigen::Vector4d q;
  std::unique_ptr<ceres::CostFunction> analytic, autodiff;
};

std::vector<StarProblem> make_star_problems() {
  std::vector<StarProblem> out;
  for (std::size_t n = 0; n < kN; ++n) {
    const Quaternion q = rotation(), q_B_S = rotation();
    hamilton::StarObservation obs;
    obs.r_I = gauss3(1).normalized();
    obs.b_S = (hamilton::predict_star(q, q_B_S, obs.r_I) + gauss3(1e-4)).normalized();
    obs.sigma = 1e-5;
    out.push_back({q.xyzw(), std::make_unique<batch::StarCost>(q_B_S, obs), batch::make_autodiff_star_cost(q_B_S, obs)});
  }
  return out;
}

struct GyroProblem {
  Eigen::Vector4d q_i, q_j;
  Eigen::Vector3d b;
  std::unique_ptr<ceres::CostFunction> analytic, autodiff;
};

std::vector<GyroProblem> make_gyro_problems() {
  std::vector<GyroProblem> out;
  for (std::size_t n = 0; n < kN; ++n) {
    std::vector<hamilton::GyroSample> rec = {{0.0, Eigen::Vector3d::Zero()}};
    for (int k = 1; k <= 10; ++k) rec.push_back({0.1 * k, gauss3(0.1)});
    hamilton::GyroModel g;
    g.arw = 1e-5;
    const Eigen::Vector3d b_lin = gauss3(1e-3);
    const batch::PreintegratedRotation p = batch::preintegrate_gyro(rec, 0.0, 1.0, b_lin, g);
    const Quaternion q_i = rotation();
    const Quaternion q_j = hamilton::boxplus(q_i * p.delta_q, gauss3(1e-4));
    out.push_back({q_i.xyzw(), q_j.xyzw(), b_lin + gauss3(1e-4), std::make_unique<batch::GyroIntervalCost>(p),
                   batch::make_autodiff_gyro_interval_cost(p)});
  }
  return out;
}

enum class Side { kAnalytic, kAutodiff, kResidualOnly };

void BM_Star(benchmark::State& state, Side side) {
  const std::vector<StarProblem> problems = make_star_problems();
  Eigen::Vector2d r;
  Eigen::Matrix<double, 2, 4, Eigen::RowMajor> J;
  double* jacobians[] = {J.data()};
  std::size_t i = 0;
  for (auto _ : state) {
    const StarProblem& p = problems[i];
    const double* blocks[] = {p.q.data()};
    const ceres::CostFunction& f = side == Side::kAutodiff ? *p.autodiff : *p.analytic;
    const bool ok = f.Evaluate(blocks, r.data(), side == Side::kResidualOnly ? nullptr : jacobians);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(r.data());
    benchmark::DoNotOptimize(J.data());
    benchmark::ClobberMemory();
    i = (i + 1) % kN;
  }
}

void BM_GyroInterval(benchmark::State& state, Side side) {
  const std::vector<GyroProblem> problems = make_gyro_problems();
  Eigen::Vector3d r;
  Eigen::Matrix<double, 3, 4, Eigen::RowMajor> Ji, Jj;
  Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Jb;
  double* jacobians[] = {Ji.data(), Jj.data(), Jb.data()};
  std::size_t i = 0;
  for (auto _ : state) {
    const GyroProblem& p = problems[i];
    const double* blocks[] = {p.q_i.data(), p.q_j.data(), p.b.data()};
    const ceres::CostFunction& f = side == Side::kAutodiff ? *p.autodiff : *p.analytic;
    const bool ok = f.Evaluate(blocks, r.data(), side == Side::kResidualOnly ? nullptr : jacobians);
    benchmark::DoNotOptimize(ok);
    benchmark::DoNotOptimize(r.data());
    benchmark::DoNotOptimize(Ji.data());
    benchmark::DoNotOptimize(Jj.data());
    benchmark::DoNotOptimize(Jb.data());
    benchmark::ClobberMemory();
    i = (i + 1) % kN;
  }
}

BENCHMARK_CAPTURE(BM_Star, analytic, Side::kAnalytic);
BENCHMARK_CAPTURE(BM_Star, autodiff, Side::kAutodiff);
BENCHMARK_CAPTURE(BM_Star, residual_only, Side::kResidualOnly);
BENCHMARK_CAPTURE(BM_GyroInterval, analytic, Side::kAnalytic);
BENCHMARK_CAPTURE(BM_GyroInterval, autodiff, Side::kAutodiff);
BENCHMARK_CAPTURE(BM_GyroInterval, residual_only, Side::kResidualOnly);

}  // namespace

BENCHMARK_MAIN();
