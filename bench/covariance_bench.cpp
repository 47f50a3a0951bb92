// Marginal covariances of the batch solver's chain-shaped information matrix: the O(N) selected
// inversion (batch/banded_covariance.hpp) against the two ways one would otherwise get every
// epoch's covariance block.
//
// What is compared (all for the same random chain problem: N epochs, 6-D state per epoch, a
// rank-4 "star" residual per epoch and a full 6-D "gyro" residual between neighbours, quadratic):
//   BM_Banded/N            banded_marginal_covariance on Λ's blocks (Σ_kk and Σ_k,k+1 for all k);
//                          the blocks are assembled once, outside the timing loop.
//   BM_BandedFromCeres/N   the whole path the batch solver takes: ceres::Problem::Evaluate for the
//                          CRS Jacobian, accumulation of JᵀJ into blocks, then the recursion.
//   BM_CeresCovariance/N   ceres::Covariance (default options: SPARSE_QR, SuiteSparse here) asked
//                          for the same blocks, Σ_kk and Σ_k,k+1 for all k (Compute + every
//                          GetCovarianceBlock). Registered up to N = 3000 only: it grows ~N²
//                          (measured 0.65 s at 1000, 5.8 s at 3000, so ~65 s expected at 10 000).
//   BM_DenseInverse/N      the dense route: assemble Λ (6N × 6N), Eigen LLT, Λ⁻¹, copy the blocks.
//   BM_Arrow/N             arrow_marginal_covariance for the constant-bias shape (3-D attitude per
//                          epoch plus one global 3-D bias block).
// Counter "state_MB": memory of the input blocks plus the output blocks; the recursion needs no
// other O(N) storage (its factors live in the output until overwritten). The process's peak
// resident set size is printed at exit: run one benchmark alone with --benchmark_filter to read it
// for that size (it then also contains the benchmark's own generated residual data).
#include "batch/banded_covariance.hpp"

#include <benchmark/benchmark.h>
#include <ceres/ceres.h>
#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <sys/resource.h>

#include <cstdio>
#include <memory>
#include <random>
#include <utility>
#include <vector>

namespace {

using hamilton::batch::detail::ArrowInformation;
using hamilton::batch::detail::BlockTridiagonal;
constexpr int n = 6;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Mat46 = Eigen::Matrix<double, 4, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec4 = Eigen::Matrix<double, 4, 1>;
using RowMat6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using RowMat46 = Eigen::Matrix<double, 4, 6, Eigen::RowMajor>;

template <typename M>
M gaussian(std::mt19937_64& gen, double sigma) {
  std::normal_distribution<double> normal(0.0, sigma);
  M a;
  for (int i = 0; i < a.rows(); ++i)
    for (int j = 0; j < a.cols(); ++j) a(i, j) = normal(gen);
  return a;
}

// The residuals' constant Jacobians: r_k = A_k x_k − a_k, s_k = M_k x_k + P_k x_{k+1} − c_k.
struct ChainData {
  std::vector<Mat46> A;
  std::vector<Vec4> a;
  std::vector<Mat6> M, P;
  std::vector<Vec6> c;
};

ChainData make_chain(int N, unsigned seed) {
  std::mt19937_64 gen(seed);
  ChainData d;
  for (int k = 0; k < N; ++k) {
    d.A.push_back(gaussian<Mat46>(gen, 1.0));
    d.a.push_back(gaussian<Vec4>(gen, 1.0));
  }
  for (int k = 0; k + 1 < N; ++k) {
    d.M.push_back(gaussian<Mat6>(gen, 1.0));
    // Keep the gyro-like residual "x_{k+1} ≈ something of x_k": P near the identity.
    d.P.push_back(Mat6::Identity() * 2.0 + gaussian<Mat6>(gen, 0.2));
    d.c.push_back(gaussian<Vec6>(gen, 1.0));
  }
  return d;
}

BlockTridiagonal<n> blocks_of(const ChainData& d) {
  const std::size_t N = d.A.size();
  BlockTridiagonal<n> t;
  t.diagonal.resize(N);
  t.upper.resize(N - 1);
  for (std::size_t k = 0; k < N; ++k) {
    t.diagonal[k] = d.A[k].transpose() * d.A[k];
    if (k + 1 < N) {
      t.diagonal[k] += d.M[k].transpose() * d.M[k];
      t.upper[k] = d.M[k].transpose() * d.P[k];
    }
    if (k > 0) t.diagonal[k] += d.P[k - 1].transpose() * d.P[k - 1];
  }
  return t;
}

class StarLike : public ceres::SizedCostFunction<4, 6> {
 public:
  StarLike(const Mat46& A, const Vec4& a) : A_(A), a_(a) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    Eigen::Map<Vec4> residual(r);
    residual = A_ * Eigen::Map<const Vec6>(p[0]) - a_;
    if (J != nullptr && J[0] != nullptr) {
      Eigen::Map<RowMat46> J0(J[0]);
      J0 = A_;
    }
    return true;
  }

 private:
  Mat46 A_;
  Vec4 a_;
};

class GyroLike : public ceres::SizedCostFunction<6, 6, 6> {
 public:
  GyroLike(const Mat6& M, const Mat6& P, const Vec6& c) : M_(M), P_(P), c_(c) {}
  bool Evaluate(double const* const* p, double* r, double** J) const override {
    Eigen::Map<Vec6> residual(r);
    residual = M_ * Eigen::Map<const Vec6>(p[0]) + P_ * Eigen::Map<const Vec6>(p[1]) - c_;
    if (J != nullptr) {
      if (J[0] != nullptr) {
        Eigen::Map<RowMat6> J0(J[0]);
        J0 = M_;
      }
      if (J[1] != nullptr) {
        Eigen::Map<RowMat6> J1(J[1]);
        J1 = P_;
      }
    }
    return true;
  }

 private:
  Mat6 M_, P_;
  Vec6 c_;
};

struct CeresChain {
  std::vector<double> x;
  ceres::Problem problem;
  std::vector<double*> blocks;
};

std::unique_ptr<CeresChain> make_ceres_chain(const ChainData& d) {
  const int N = static_cast<int>(d.A.size());
  auto out = std::make_unique<CeresChain>();
  out->x.assign(static_cast<std::size_t>(N) * n, 0.0);
  for (int k = 0; k < N; ++k) {
    out->blocks.push_back(out->x.data() + static_cast<std::ptrdiff_t>(k) * n);
    out->problem.AddParameterBlock(out->blocks.back(), n);
  }
  for (int k = 0; k < N; ++k) out->problem.AddResidualBlock(new StarLike(d.A[k], d.a[k]), nullptr, out->blocks[k]);
  for (int k = 0; k + 1 < N; ++k) {
    out->problem.AddResidualBlock(new GyroLike(d.M[k], d.P[k], d.c[k]), nullptr, out->blocks[k], out->blocks[k + 1]);
  }
  return out;
}

// JᵀJ accumulated row by row from Ceres' CRS Jacobian into the band (what the batch solver does).
BlockTridiagonal<n> blocks_from_ceres(CeresChain& chain) {
  ceres::Problem::EvaluateOptions options;
  options.parameter_blocks = chain.blocks;
  ceres::CRSMatrix J;
  double cost = 0.0;
  chain.problem.Evaluate(options, &cost, nullptr, nullptr, &J);
  const std::size_t N = chain.blocks.size();
  BlockTridiagonal<n> t;
  t.diagonal.assign(N, Mat6::Zero());
  t.upper.assign(N - 1, Mat6::Zero());
  for (int row = 0; row < J.num_rows; ++row) {
    const int begin = J.rows[row], end = J.rows[row + 1];
    for (int p = begin; p < end; ++p) {
      const int ci = J.cols[p], bi = ci / n;
      for (int q = begin; q < end; ++q) {
        const int cj = J.cols[q], bj = cj / n;
        const double v = J.values[p] * J.values[q];
        if (bi == bj) {
          t.diagonal[bi](ci % n, cj % n) += v;
        } else if (bj == bi + 1) {
          t.upper[bi](ci % n, cj % n) += v;
        }
      }
    }
  }
  return t;
}

double state_megabytes(std::size_t N) {
  // Input D_k, B_k and output Σ_kk, Σ_k,k+1: four arrays of 6×6 doubles.
  return 4.0 * static_cast<double>(N) * sizeof(Mat6) / 1e6;
}

void BM_Banded(benchmark::State& state) {
  const int N = static_cast<int>(state.range(0));
  const auto t = blocks_of(make_chain(N, 1));
  for (auto _ : state) {
    auto cov = hamilton::batch::detail::banded_marginal_covariance(t);
    benchmark::DoNotOptimize(cov.diagonal.data());
    benchmark::ClobberMemory();
  }
  state.counters["state_MB"] = state_megabytes(static_cast<std::size_t>(N));
  state.counters["ns_per_epoch"] =
      benchmark::Counter(static_cast<double>(N), benchmark::Counter::kIsIterationInvariantRate |
                                                     benchmark::Counter::kInvert);
  state.SetComplexityN(N);
}
BENCHMARK(BM_Banded)->Arg(10)->Arg(100)->Arg(1000)->Arg(10000)->Arg(86400)->Unit(benchmark::kMillisecond)
    ->Complexity(benchmark::oN);

void BM_BandedFromCeres(benchmark::State& state) {
  const int N = static_cast<int>(state.range(0));
  const auto chain = make_ceres_chain(make_chain(N, 1));
  for (auto _ : state) {
    auto cov = hamilton::batch::detail::banded_marginal_covariance(blocks_from_ceres(*chain));
    benchmark::DoNotOptimize(cov.diagonal.data());
    benchmark::ClobberMemory();
  }
  state.SetComplexityN(N);
}
BENCHMARK(BM_BandedFromCeres)->Arg(100)->Arg(1000)->Arg(10000)->Arg(86400)->Unit(benchmark::kMillisecond);

void BM_CeresCovariance(benchmark::State& state) {
  const int N = static_cast<int>(state.range(0));
  const auto chain = make_ceres_chain(make_chain(N, 1));
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int k = 0; k < N; ++k) {
    pairs.emplace_back(chain->blocks[k], chain->blocks[k]);
    if (k + 1 < N) pairs.emplace_back(chain->blocks[k], chain->blocks[k + 1]);
  }
  Mat6 block;
  for (auto _ : state) {
    ceres::Covariance::Options options;
    ceres::Covariance covariance(options);
    if (!covariance.Compute(pairs, &chain->problem)) state.SkipWithError("ceres::Covariance::Compute failed");
    double trace = 0.0;
    for (const auto& pr : pairs) {
      covariance.GetCovarianceBlock(pr.first, pr.second, block.data());
      trace += block(0, 0);
    }
    benchmark::DoNotOptimize(trace);
  }
  state.SetComplexityN(N);
}
BENCHMARK(BM_CeresCovariance)->Arg(100)->Arg(300)->Arg(1000)->Arg(3000)->Unit(benchmark::kMillisecond)
    ->Iterations(1);

void BM_DenseInverse(benchmark::State& state) {
  const int N = static_cast<int>(state.range(0));
  const auto t = blocks_of(make_chain(N, 1));
  for (auto _ : state) {
    Eigen::MatrixXd dense = Eigen::MatrixXd::Zero(N * n, N * n);
    for (int k = 0; k < N; ++k) dense.block<n, n>(k * n, k * n) = t.diagonal[k];
    for (int k = 0; k + 1 < N; ++k) {
      dense.block<n, n>(k * n, (k + 1) * n) = t.upper[k];
      dense.block<n, n>((k + 1) * n, k * n) = t.upper[k].transpose();
    }
    const Eigen::MatrixXd inverse = dense.llt().solve(Eigen::MatrixXd::Identity(N * n, N * n));
    std::vector<Mat6> diag(N);
    for (int k = 0; k < N; ++k) diag[k] = inverse.block<n, n>(k * n, k * n);
    benchmark::DoNotOptimize(diag.data());
    benchmark::ClobberMemory();
  }
  state.SetComplexityN(N);
}
BENCHMARK(BM_DenseInverse)->Arg(10)->Arg(30)->Arg(100)->Arg(200)->Unit(benchmark::kMillisecond);

void BM_Arrow(benchmark::State& state) {
  constexpr int na = 3, m = 3;
  const int N = static_cast<int>(state.range(0));
  std::mt19937_64 gen(2);
  // Λ = JᵀJ of r_k = A_k θ_k (rank 2) and s_k = M_k θ_k + P_k θ_{k+1} + C_k b (3-D).
  ArrowInformation<na, m> a;
  a.chain.diagonal.assign(N, Eigen::Matrix3d::Zero());
  a.chain.upper.assign(N - 1, Eigen::Matrix3d::Zero());
  a.border.assign(N, Eigen::Matrix3d::Zero());
  a.corner.setZero();
  for (int k = 0; k < N; ++k) {
    const auto A = gaussian<Eigen::Matrix<double, 2, 3>>(gen, 1.0);
    a.chain.diagonal[k] += A.transpose() * A;
    if (k + 1 < N) {
      const auto M = gaussian<Eigen::Matrix3d>(gen, 1.0);
      const Eigen::Matrix3d P = 2.0 * Eigen::Matrix3d::Identity() + gaussian<Eigen::Matrix3d>(gen, 0.2);
      const auto C = gaussian<Eigen::Matrix3d>(gen, 1.0);
      a.chain.diagonal[k] += M.transpose() * M;
      a.chain.diagonal[k + 1] += P.transpose() * P;
      a.chain.upper[k] += M.transpose() * P;
      a.border[k] += M.transpose() * C;
      a.border[k + 1] += P.transpose() * C;
      a.corner += C.transpose() * C;
    }
  }
  for (auto _ : state) {
    auto cov = hamilton::batch::detail::arrow_marginal_covariance(a);
    benchmark::DoNotOptimize(cov.chain.diagonal.data());
    benchmark::ClobberMemory();
  }
  state.SetComplexityN(N);
}
BENCHMARK(BM_Arrow)->Arg(1000)->Arg(10000)->Arg(86400)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  std::printf("peak resident set size: %.1f MB\n", static_cast<double>(usage.ru_maxrss) / 1024.0);
  return 0;
}
