// Against the peers (issue 15, target 5): the batch solver (batch/solver.hpp, covariance at every
// epoch) side by side, in the same run and on the same data, with a textbook Ceres formulation of
// the same estimation problem written here.
//
// Data: the test simulator (tests/testing/mekf_simulation.hpp) with bench/batch_bench.cpp's
// configuration: one star tracker, 5 stars per exposure at 1 Hz (σ = 3e-5 rad ≈ 6″), a 10 Hz gyro
// (arw 5e-6 rad/√s, rrw 1e-9 rad/s^1.5), constant body rate ≈ 1 mrad/s, a mounted gyro. M minutes
// have 60 M epochs, 600 M gyro samples and 300 M stars. Data are generated outside the timed code.
//
// The textbook formulation (what a user writes from the Ceres documentation):
//   * one attitude block per epoch (a 4-vector, Eigen::Quaterniond's [x, y, z, w] storage) on
//     Ceres' own ceres::EigenQuaternionManifold, and one gyro-bias block per epoch;
//   * between consecutive epochs a, b one autodiff residual: the gyro integrated over (t_a, t_b]
//     at the bias of epoch a, Δq(b_a) = Π Exp((R_B_G ω̃_j − b_a) δt_j) (the samples' mean rates
//     over their intervals, cut at the epochs), r = 2 vec((q_a ⊗ Δq)⁻¹ ⊗ q_b) / (arw √(t_b − t_a));
//   * one autodiff residual per star: T_mᵀ (b_S − R_S_I r_I) / σ (the tangent plane of the
//     measured direction, as models.hpp's star model);
//   * the bias random walk (b_b − b_a) / (rrw √(t_b − t_a)) and a prior b_0 / σ_b on the first bias;
//   * Ceres' default Solver::Options except the linear solver (SPARSE_NORMAL_CHOLESKY, one thread,
//     like ours), initialized from the same MEKF forward pass as ours (inside the timed code);
//   * ceres::Covariance (defaults: SPARSE_QR with SuiteSparse, apply_loss_function = true, no loss
//     here) for the 3×3 attitude block of every epoch, in the manifold's tangent space.
// Its residuals are the same model as ours to first order in the bias noise inside an interval
// (our interval cost also carries the rrw share of the angle noise, ~1e-4 of arw here), so both
// must reach the same accuracy, which the benchmarks check against the simulated truth.
//
// Why the textbook covariance is O(N²): SPARSE_QR factors the Jacobian (J = QR, O(N) for this
// banded problem), then solves RᵀR x = e_i for every column i of the requested blocks: 3N
// columns, each an O(N) solve with the full-length R.
// Ours: O(N) elimination along time (docs/batch.md).
//
//   BM_PeerComparison/M   both on M minutes (M = 60: the 1 h record). Ours is timed 3 times
//                         (min), the textbook once (it takes ≥ 10× longer; one run's noise is small
//                         against it). Counters: ours_s, textbook_s (= solve + covariance),
//                         textbook_solve_s, textbook_cov_s, speedup = textbook_s / ours_s (target
//                         ≥ 5 at 1 h), rms_ours_arcsec, rms_textbook_arcsec (attitude error against
//                         the truth at the epochs), sigma_ratio (RMS of the textbook's attitude σ
//                         over ours: the two covariances agree, ≈ 1), epochs, peak_MB.
//                         The *_cpu_s counters are process CPU time (the machine may be shared;
//                         load inflates wall time, not CPU time), speedup_cpu their ratio.
//   BM_TextbookGrowth/M   the same on M = 5, 10, 20, 40, 120 minutes: the growth of each with N.
//   BM_GrowthFit          no work: least-squares slopes of log CPU time against log N over every
//                         length measured above (BM_TextbookGrowth and BM_PeerComparison):
//                         textbook_cov_exponent (→ 2 as N grows; the O(N) factorization still
//                         weighs at 5 min, so also *_from_20min), textbook_solve_exponent,
//                         ours_exponent (≈ 1). Run it with the others (it reads their results;
//                         alone it reports an error).
// Run: build-rel/bin/bench_textbook_batch (all of it takes a few minutes).
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/models.hpp>

#include <benchmark/benchmark.h>
#include <ceres/autodiff_cost_function.h>
#include <ceres/covariance.h>
#include <ceres/manifold.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <Eigen/Geometry>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "testing/mekf_simulation.hpp"

namespace {

using namespace hamilton;
using Clock = std::chrono::steady_clock;

constexpr double kArcsecPerRad = 206264.80624709636;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// CPU time of the process [s]: the machine is shared, and CPU time is what load does not inflate.
double cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double peak_rss_mb() {
  std::ifstream in("/proc/self/status");
  std::string key;
  while (in >> key) {
    if (key == "VmHWM:") {
      double kb = 0.0;
      in >> kb;
      return kb / 1024.0;
    }
  }
  return 0.0;
}

struct Data {
  SimData d;
  GyroModel gyro;
  std::vector<StarTracker> trackers;
};

// bench/batch_bench.cpp's configuration, so that the numbers compare with BM_Batch there.
SimConfig config(double seconds) {
  SimConfig c;
  c.duration = seconds;
  c.gyro_dt = 0.1;
  c.star_dt = 1.0;
  c.stars = 5;
  c.arw = 5e-6;
  c.rrw = 1e-9;
  c.trackers = {SimTracker{Quaternion::identity(), 3e-5}};
  c.omega_B = Eigen::Vector3d(0.0006, -0.0005, 0.0006);
  c.bias0_B = Eigen::Vector3d(2e-5, -1.5e-5, 1e-5);
  c.q_B_G = from_axis_angle(Eigen::Vector3d(1, 2, 2), 0.3);
  return c;
}

constexpr double kBiasSigma = 1e-4;  // the prior on the first bias, both formulations

const Data& data_for(double seconds) {
  static std::map<double, std::unique_ptr<Data>> cache;
  auto& slot = cache[seconds];
  if (!slot) {
    const SimConfig c = config(seconds);
    slot = std::make_unique<Data>(Data{simulate(c, 42), {}, {}});
    const MekfParameters p = params_for(c, kBiasSigma);
    slot->gyro = p.gyro;
    slot->trackers = p.trackers;
  }
  return *slot;
}

// What either formulation gives: the attitude at every epoch and the trace of its covariance
// (body-frame full-angle δθ, rad²; the trace is the same in any frame).
struct Solution {
  std::vector<double> t;
  std::vector<Quaternion> q_I_B;
  std::vector<double> trace_P_att;
  double solve_s = 0.0, covariance_s = 0.0, total_s = 0.0;  // wall
  double solve_cpu_s = 0.0, covariance_cpu_s = 0.0, total_cpu_s = 0.0;
};

double rms_arcsec(const SimData& d, const Solution& s) {
  double sum = 0.0;
  for (std::size_t k = 0; k < s.t.size(); ++k) sum += boxminus(d.truth(s.t[k]), s.q_I_B[k]).squaredNorm();
  return std::sqrt(sum / static_cast<double>(s.t.size())) * kArcsecPerRad;
}

Solution solve_ours(const Data& data) {
  const Clock::time_point t0 = Clock::now();
  const double c0 = cpu_now();
  const batch::BatchResult r = batch::solve_batch(data.gyro, data.trackers, data.d.gyro, data.d.exposures);
  Solution s;
  s.total_s = seconds_since(t0);
  s.total_cpu_s = cpu_now() - c0;
  s.solve_s = r.timings.initialization + r.timings.assembly + r.timings.solve;
  s.covariance_s = r.timings.covariance;
  for (const batch::BatchEpoch& e : r.epochs) {
    s.t.push_back(e.t);
    s.q_I_B.push_back(e.q_I_B);
    s.trace_P_att.push_back(e.P.topLeftCorner<3, 3>().trace());
  }
  return s;
}

// ---- The textbook formulation ---------------------------------------------------------------

// Exp of a rotation vector (full angle) as an Eigen quaternion, for ceres::Jet and double.
template <typename T>
Eigen::Quaternion<T> exp_map(const Eigen::Matrix<T, 3, 1>& phi) {
  const T theta2 = phi.squaredNorm();
  if (theta2 < T(1e-12)) {
    return Eigen::Quaternion<T>(T(1), T(0.5) * phi.x(), T(0.5) * phi.y(), T(0.5) * phi.z()).normalized();
  }
  const T theta = sqrt(theta2);
  const Eigen::Matrix<T, 3, 1> v = sin(T(0.5) * theta) / theta * phi;
  return Eigen::Quaternion<T>(cos(T(0.5) * theta), v.x(), v.y(), v.z());
}

// The gyro integrated from epoch a to epoch b at epoch a's bias, against the two attitudes.
struct GyroIntervalResidual {
  std::vector<Eigen::Vector3d> omega_B;  // R_B_G ω̃ of each piece [rad/s]
  std::vector<double> dt;                // length of each piece [s]
  double inv_sigma = 0.0;                // 1 / (arw √(t_b − t_a))
  template <typename T>
  bool operator()(const T* qa, const T* qb, const T* ba, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Qa(qa), Qb(qb);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> Ba(ba);
    Eigen::Quaternion<T> dq = Eigen::Quaternion<T>::Identity();
    for (std::size_t k = 0; k < dt.size(); ++k) dq = dq * exp_map(Eigen::Matrix<T, 3, 1>((omega_B[k].cast<T>() - Ba) * T(dt[k])));
    const Eigen::Quaternion<T> e = (Qa * dq).conjugate() * Qb;
    const T two = e.w() < T(0) ? T(-2) : T(2);  // the small-angle rotation vector, sign-free
    Eigen::Map<Eigen::Matrix<T, 3, 1>>{r} = two * T(inv_sigma) * e.vec();
    return true;
  }
};

struct BiasWalkResidual {
  double inv_sigma = 0.0;
  template <typename T>
  bool operator()(const T* ba, const T* bb, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = T(inv_sigma) * (bb[i] - ba[i]);
    return true;
  }
};

struct BiasPriorResidual {
  double inv_sigma = 0.0;
  template <typename T>
  bool operator()(const T* b, T* r) const {
    for (int i = 0; i < 3; ++i) r[i] = T(inv_sigma) * b[i];
    return true;
  }
};

struct StarResidualTextbook {
  Eigen::Matrix<double, 3, 2> T_m;
  Eigen::Vector3d b_S, r_I;
  Eigen::Quaterniond q_B_S;
  double inv_sigma = 0.0;
  template <typename T>
  bool operator()(const T* q, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> Q(q);
    const Eigen::Matrix<T, 3, 1> predicted = (Q * q_B_S.cast<T>()).conjugate() * r_I.cast<T>();
    Eigen::Map<Eigen::Matrix<T, 2, 1>>{r} = T(inv_sigma) * (T_m.transpose().cast<T>() * (b_S.cast<T>() - predicted));
    return true;
  }
};

Solution solve_textbook(const Data& data) {
  const SimData& d = data.d;
  const Clock::time_point t0 = Clock::now();
  const double c0 = cpu_now();
  // The epochs: the distinct exposure times (one tracker here: one exposure each).
  std::vector<double> t;
  for (const StarExposure& e : d.exposures) t.push_back(e.t);
  std::sort(t.begin(), t.end());
  t.erase(std::unique(t.begin(), t.end()), t.end());
  const std::size_t N = t.size();

  // Initialization: the MEKF forward pass, as ours.
  std::vector<Eigen::Vector4d> q(N, Eigen::Vector4d(0, 0, 0, 1));
  std::vector<Eigen::Vector3d> b(N, Eigen::Vector3d::Zero());
  {
    MekfParameters p;
    p.gyro = data.gyro;
    p.trackers = data.trackers;
    Mekf f(p);
    feed(f, d.gyro, d.exposures);
    std::size_t k = 0;
    for (const MekfEpoch& e : f.take_epochs()) {
      while (k < N && t[k] < e.t) ++k;
      if (k < N && t[k] == e.t) {
        q[k] = e.q_I_B.xyzw();
        b[k] = e.bias_B;
      }
    }
  }

  ceres::EigenQuaternionManifold manifold;
  ceres::Problem::Options po;
  po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(po);
  for (std::size_t k = 0; k < N; ++k) {
    problem.AddParameterBlock(q[k].data(), 4, &manifold);
    problem.AddParameterBlock(b[k].data(), 3);
  }
  // Gyro sample j holds the mean rate over (t_{j−1}, t_j]; each interval takes its overlap.
  std::size_t j = 1;
  for (std::size_t k = 0; k + 1 < N; ++k) {
    auto* cost = new GyroIntervalResidual;
    const double ta = t[k], tb = t[k + 1];
    while (j < d.gyro.size() && d.gyro[j].t <= ta) ++j;
    for (std::size_t i = j; i < d.gyro.size() && d.gyro[i - 1].t < tb; ++i) {
      const double piece = std::min(d.gyro[i].t, tb) - std::max(d.gyro[i - 1].t, ta);
      if (piece <= 0.0) continue;
      cost->omega_B.push_back(rotate(data.gyro.q_B_G, d.gyro[i].omega_G));
      cost->dt.push_back(piece);
    }
    cost->inv_sigma = 1.0 / (data.gyro.arw * std::sqrt(tb - ta));
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<GyroIntervalResidual, 3, 4, 4, 3>(cost), nullptr,
                             q[k].data(), q[k + 1].data(), b[k].data());
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BiasWalkResidual, 3, 3, 3>(
                                 new BiasWalkResidual{1.0 / (data.gyro.rrw * std::sqrt(tb - ta))}),
                             nullptr, b[k].data(), b[k + 1].data());
  }
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BiasPriorResidual, 3, 3>(
                               new BiasPriorResidual{1.0 / data.gyro.bias_sigma.value_or(kBiasSigma)}),
                           nullptr, b[0].data());
  for (const StarExposure& e : d.exposures) {
    const std::size_t k = static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), e.t) - t.begin());
    const StarTracker& tracker = data.trackers[e.tracker];
    for (const StarObservation& s : e.stars) {
      problem.AddResidualBlock(
          new ceres::AutoDiffCostFunction<StarResidualTextbook, 2, 4>(new StarResidualTextbook{
              tangent_basis(s.b_S), s.b_S, s.r_I, tracker.q_B_S.eigen(), 1.0 / (s.sigma > 0 ? s.sigma : tracker.sigma)}),
          nullptr, q[k].data());
    }
  }
  ceres::Solver::Options so;
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  Solution s;
  s.solve_s = seconds_since(t0);
  s.solve_cpu_s = cpu_now() - c0;

  const Clock::time_point t1 = Clock::now();
  const double c1 = cpu_now();
  ceres::Covariance::Options co;  // SPARSE_QR (SuiteSparse), one thread
  ceres::Covariance covariance(co);
  std::vector<std::pair<const double*, const double*>> blocks;
  blocks.reserve(N);
  for (std::size_t k = 0; k < N; ++k) blocks.emplace_back(q[k].data(), q[k].data());
  const bool ok = covariance.Compute(blocks, &problem);
  s.t = t;
  for (std::size_t k = 0; k < N; ++k) {
    s.q_I_B.push_back(Quaternion::from_xyzw(q[k][0], q[k][1], q[k][2], q[k][3]).normalized());
    double P[9] = {};
    if (!ok || !covariance.GetCovarianceBlockInTangentSpace(q[k].data(), q[k].data(), P)) {
      s.trace_P_att.push_back(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    // EigenQuaternionManifold's tangent δ is a left perturbation Exp_half(δ) ⊗ q with |δ| the half
    // angle: the full-angle covariance is 4 P, in the inertial frame; the trace is frame-free.
    s.trace_P_att.push_back(4.0 * (P[0] + P[4] + P[8]));
  }
  s.covariance_s = seconds_since(t1);
  s.covariance_cpu_s = cpu_now() - c1;
  s.total_s = seconds_since(t0);
  s.total_cpu_s = cpu_now() - c0;
  return s;
}

// RMS over the epochs of σ_textbook / σ_ours, σ = √(trace of the attitude covariance).
double sigma_ratio(const Solution& textbook, const Solution& ours) {
  double sum = 0.0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < std::min(textbook.t.size(), ours.t.size()); ++k) {
    if (textbook.t[k] != ours.t[k] || !std::isfinite(textbook.trace_P_att[k])) continue;
    sum += textbook.trace_P_att[k] / ours.trace_P_att[k];
    ++n;
  }
  return n ? std::sqrt(sum / static_cast<double>(n)) : std::numeric_limits<double>::quiet_NaN();
}

// Results of every length measured, for BM_GrowthFit: epochs → CPU times [s].
struct Measured {
  double ours_s, textbook_solve_s, textbook_cov_s;
};
std::map<double, Measured>& measured() {
  static std::map<double, Measured> m;
  return m;
}

void run_comparison(benchmark::State& state) {
  const Data& data = data_for(60.0 * static_cast<double>(state.range(0)));
  Solution ours, textbook;
  for (auto _ : state) {
    double wall = std::numeric_limits<double>::infinity(), cpu = wall;
    for (int r = 0; r < 3; ++r) {
      ours = solve_ours(data);
      wall = std::min(wall, ours.total_s);
      cpu = std::min(cpu, ours.total_cpu_s);
    }
    ours.total_s = wall;
    ours.total_cpu_s = cpu;
    textbook = solve_textbook(data);
    benchmark::DoNotOptimize(textbook.q_I_B.data());
    benchmark::ClobberMemory();
  }
  state.counters["epochs"] = static_cast<double>(ours.t.size());
  state.counters["ours_s"] = ours.total_s;
  state.counters["ours_cpu_s"] = ours.total_cpu_s;
  state.counters["textbook_s"] = textbook.total_s;
  state.counters["textbook_cpu_s"] = textbook.total_cpu_s;
  state.counters["textbook_solve_cpu_s"] = textbook.solve_cpu_s;
  state.counters["textbook_cov_cpu_s"] = textbook.covariance_cpu_s;
  state.counters["speedup"] = textbook.total_s / ours.total_s;
  state.counters["speedup_cpu"] = textbook.total_cpu_s / ours.total_cpu_s;
  state.counters["rms_ours_arcsec"] = rms_arcsec(data.d, ours);
  state.counters["rms_textbook_arcsec"] = rms_arcsec(data.d, textbook);
  state.counters["sigma_ratio"] = sigma_ratio(textbook, ours);
  state.counters["peak_MB"] = peak_rss_mb();
  measured()[static_cast<double>(ours.t.size())] = {ours.total_cpu_s, textbook.solve_cpu_s, textbook.covariance_cpu_s};
}

void BM_PeerComparison(benchmark::State& state) { run_comparison(state); }
void BM_TextbookGrowth(benchmark::State& state) { run_comparison(state); }

// Least-squares slope of log y against log x over the points with x ≥ x_min.
double log_log_slope(const std::map<double, Measured>& m, double Measured::*field, double x_min) {
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (const auto& [x, v] : m) {
    if (x < x_min) continue;
    const double lx = std::log(x), ly = std::log(v.*field);
    n += 1;
    sx += lx;
    sy += ly;
    sxx += lx * lx;
    sxy += lx * ly;
  }
  return n >= 2 ? (n * sxy - sx * sy) / (n * sxx - sx * sx) : std::numeric_limits<double>::quiet_NaN();
}

void BM_GrowthFit(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(measured().size());
  if (measured().size() < 2) {
    state.SkipWithError("run it with BM_TextbookGrowth and BM_PeerComparison (it fits their results)");
    return;
  }
  const std::map<double, Measured>& m = measured();
  state.counters["lengths"] = static_cast<double>(m.size());
  state.counters["ours_exponent"] = log_log_slope(m, &Measured::ours_s, 0.0);
  state.counters["textbook_solve_exponent"] = log_log_slope(m, &Measured::textbook_solve_s, 0.0);
  state.counters["textbook_cov_exponent"] = log_log_slope(m, &Measured::textbook_cov_s, 0.0);
  // From 20 min on, where the 3N column solves dominate the O(N) factorization.
  state.counters["textbook_cov_exponent_from_20min"] = log_log_slope(m, &Measured::textbook_cov_s, 1200.0);
  state.counters["ours_exponent_from_20min"] = log_log_slope(m, &Measured::ours_s, 1200.0);
}

}  // namespace

BENCHMARK(BM_TextbookGrowth)->Arg(5)->Arg(10)->Arg(20)->Arg(40)->Arg(120)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK(BM_PeerComparison)->Arg(60)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(1);
BENCHMARK(BM_GrowthFit)->Iterations(1);

BENCHMARK_MAIN();
