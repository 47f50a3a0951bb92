// Selected inversion of block-tridiagonal and arrow-shaped information matrices, checked against
// independent computations: the dense inverse in long double (random SPD matrices, well- and
// ill-conditioned, N = 1…50), ceres::Covariance on small chain problems whose JᵀJ is taken from
// Ceres' own Jacobian, a covariance-form Kalman filter + RTS smoother on the project's gyro error
// model, the closed-form covariance of a random walk, and the leading-principal-minor test for
// the epoch at which a matrix stops being positive definite.
#include "batch/banded_covariance.hpp"
#include <hamilton/estimation/models.hpp>

#include <ceres/ceres.h>
#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "testing/random.hpp"

namespace hamilton::batch::detail {
namespace {

using testing::Rng;
using DenseLD = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;

template <int r, int c>
using Mat = Eigen::Matrix<double, r, c>;

// ---------------------------------------------------------------------------------------------
// Dense helpers (the reference side).

template <int n>
Eigen::MatrixXd to_dense(const BlockTridiagonal<n>& t) {
  const int N = static_cast<int>(t.diagonal.size());
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(N * n, N * n);
  for (int k = 0; k < N; ++k) a.block<n, n>(k * n, k * n) = t.diagonal[k];
  for (int k = 0; k + 1 < N; ++k) {
    a.block<n, n>(k * n, (k + 1) * n) = t.upper[k];
    a.block<n, n>((k + 1) * n, k * n) = t.upper[k].transpose();
  }
  return a;
}

template <int n, int m>
Eigen::MatrixXd to_dense(const ArrowInformation<n, m>& t) {
  const int N = static_cast<int>(t.chain.diagonal.size());
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(N * n + m, N * n + m);
  a.topLeftCorner(N * n, N * n) = to_dense(t.chain);
  for (int k = 0; k < N; ++k) {
    a.block<n, m>(k * n, N * n) = t.border[k];
    a.block<m, n>(N * n, k * n) = t.border[k].transpose();
  }
  a.bottomRightCorner<m, m>() = t.corner;
  return a;
}

// The exact inverse of the given (double) matrix, computed in extended precision so that its own
// error (≈ 1e-19 × cond) is far below the tolerance being tested.
DenseLD dense_inverse(const Eigen::MatrixXd& a) {
  const DenseLD a_ld = a.cast<long double>();
  const Eigen::LLT<DenseLD> llt(a_ld);
  EXPECT_EQ(llt.info(), Eigen::Success) << "reference matrix is not SPD";
  return llt.solve(DenseLD::Identity(a.rows(), a.cols()));
}

// Condition number of the matrix scaled to unit diagonal (the conditioning that matters for a
// Cholesky-based inverse, independent of the units of the state).
double equilibrated_condition(const Eigen::MatrixXd& a) {
  const Eigen::VectorXd s = a.diagonal().cwiseSqrt().cwiseInverse();
  const Eigen::MatrixXd scaled = s.asDiagonal() * a * s.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(scaled, Eigen::EigenvaluesOnly);
  return eig.eigenvalues().maxCoeff() / eig.eigenvalues().minCoeff();
}

// Every entry of `got` (a block at (row0, col0) of the full inverse) against the reference, in
// units of the natural scale of that entry, sqrt(Σ_ii Σ_jj): an error in correlation-coefficient
// units, meaningful whatever the units (rad, rad/s) of the two components.
template <typename Block>
::testing::AssertionResult BlockMatches(const Block& got, const DenseLD& ref, int row0, int col0, double tol) {
  for (int i = 0; i < got.rows(); ++i) {
    for (int j = 0; j < got.cols(); ++j) {
      const long double scale = std::sqrt(ref(row0 + i, row0 + i) * ref(col0 + j, col0 + j));
      const double err = static_cast<double>(std::abs(static_cast<long double>(got(i, j)) - ref(row0 + i, col0 + j)) /
                                             scale);
      if (!(err <= tol)) {
        return ::testing::AssertionFailure()
               << "entry (" << row0 + i << ", " << col0 + j << "): got " << got(i, j) << ", expected "
               << static_cast<double>(ref(row0 + i, col0 + j)) << ", relative error " << err << " > " << tol;
      }
    }
  }
  return ::testing::AssertionSuccess();
}

// ---------------------------------------------------------------------------------------------
// Random generators in LDLᵀ form: Λ = L diag(S_0 … S_{N−1} [, S_c]) Lᵀ with L unit lower
// triangular, L_{k+1,k} = G_kᵀ and (arrow) last block row [E_0ᵀ … E_{N−1}ᵀ, I]. Multiplying out,
//   Λ_{k,k}   = S_k + G_{k−1}ᵀ S_{k−1} G_{k−1},     Λ_{k,k+1} = S_k G_k,
//   Λ_{k,c}   = S_k E_k + G_{k−1}ᵀ S_{k−1} E_{k−1},  Λ_{c,c}  = S_c + Σ_k E_kᵀ S_k E_k.
// The pivots S_k are chosen directly (eigenvalues and a random rotation), so the sparsity pattern,
// definiteness (Sylvester: the leading minors are products of det S_j) and the conditioning are
// all under control. With ‖G_k‖ < 1 the entries of L⁻¹ decay away from the diagonal, so cond(Λ)
// stays of the order of the pivots' spread for every N.

template <int n>
Mat<n, n> random_matrix(std::mt19937_64& gen, double scale) {
  std::normal_distribution<double> normal(0.0, scale);
  Mat<n, n> a;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) a(i, j) = normal(gen);
  return a;
}

template <int n>
Mat<n, n> spd_with_eigenvalues(std::mt19937_64& gen, const Mat<n, 1>& eigenvalues) {
  const Eigen::HouseholderQR<Mat<n, n>> qr(random_matrix<n>(gen, 1.0));
  const Mat<n, n> U = qr.householderQ();
  return U * eigenvalues.asDiagonal() * U.transpose();
}

struct Conditioning {
  double log10_min_eigenvalue;  // pivot eigenvalues drawn log-uniformly from [10^this, 1]
  double log10_unit_spread;     // per-component unit scaling drawn from 10^[−spread, spread]
};
constexpr Conditioning kWell{-0.5, 0.0};
constexpr Conditioning kIll{-5.0, 4.0};
// The arrow's border adds conditioning of its own (cond ≈ 1e5…1e6 with this, as kIll gives the chain).
constexpr Conditioning kIllArrow{-4.0, 4.0};

template <int n>
Mat<n, n> random_pivot(std::mt19937_64& gen, Conditioning c) {
  std::uniform_real_distribution<double> uniform(c.log10_min_eigenvalue, 0.0);
  Mat<n, 1> ev;
  for (int i = 0; i < n; ++i) ev[i] = std::pow(10.0, uniform(gen));
  // Make the extreme eigenvalues appear in every pivot, so the spread is really there.
  ev[0] = std::pow(10.0, c.log10_min_eigenvalue);
  if (n > 1) ev[n - 1] = 1.0;
  return spd_with_eigenvalues<n>(gen, ev);
}

// G_k with spectral norm at most 0.6: a random matrix scaled to Frobenius norm 0.6 (≥ its spectral norm).
template <int r, int c>
Mat<r, c> random_contraction(std::mt19937_64& gen) {
  std::normal_distribution<double> normal(0.0, 1.0);
  Mat<r, c> a;
  for (int i = 0; i < r; ++i)
    for (int j = 0; j < c; ++j) a(i, j) = normal(gen);
  return a * (0.6 / a.norm());
}

template <int n>
Mat<n, 1> random_units(std::mt19937_64& gen, double spread) {
  std::uniform_real_distribution<double> uniform(-spread, spread);
  Mat<n, 1> u;
  for (int i = 0; i < n; ++i) u[i] = std::pow(10.0, uniform(gen));
  return u;
}

template <int n>
BlockTridiagonal<n> chain_from_pivots(const std::vector<Mat<n, n>>& S, const std::vector<Mat<n, n>>& G,
                                      const Mat<n, 1>& units) {
  const int N = static_cast<int>(S.size());
  BlockTridiagonal<n> t;
  for (int k = 0; k < N; ++k) {
    Mat<n, n> d = S[k];
    if (k > 0) d += G[k - 1].transpose() * S[k - 1] * G[k - 1];
    t.diagonal.push_back(units.asDiagonal() * d * units.asDiagonal());
    if (k + 1 < N) t.upper.push_back(units.asDiagonal() * (S[k] * G[k]) * units.asDiagonal());
  }
  return t;
}

template <int n, int m>
ArrowInformation<n, m> arrow_from_pivots(const std::vector<Mat<n, n>>& S, const std::vector<Mat<n, n>>& G,
                                         const std::vector<Mat<n, m>>& E, const Mat<m, m>& Sc,
                                         const Mat<n, 1>& units, const Mat<m, 1>& border_units) {
  const int N = static_cast<int>(S.size());
  ArrowInformation<n, m> a;
  a.chain = chain_from_pivots<n>(S, G, units);
  Mat<m, m> corner = Sc;
  for (int k = 0; k < N; ++k) {
    Mat<n, m> ck = S[k] * E[k];
    if (k > 0) ck += G[k - 1].transpose() * S[k - 1] * E[k - 1];
    a.border.push_back(units.asDiagonal() * ck * border_units.asDiagonal());
    corner += E[k].transpose() * S[k] * E[k];
  }
  a.corner = border_units.asDiagonal() * corner * border_units.asDiagonal();
  return a;
}

template <int n>
BlockTridiagonal<n> random_chain(std::mt19937_64& gen, int N, Conditioning c) {
  std::vector<Mat<n, n>> S(N), G(N > 0 ? N - 1 : 0);
  for (auto& s : S) s = random_pivot<n>(gen, c);
  for (auto& g : G) g = random_contraction<n, n>(gen);
  return chain_from_pivots<n>(S, G, random_units<n>(gen, c.log10_unit_spread));
}

template <int n, int m>
ArrowInformation<n, m> random_arrow(std::mt19937_64& gen, int N, Conditioning c) {
  std::vector<Mat<n, n>> S(N), G(N > 0 ? N - 1 : 0);
  std::vector<Mat<n, m>> E(N);
  for (auto& s : S) s = random_pivot<n>(gen, c);
  for (auto& g : G) g = random_contraction<n, n>(gen);
  for (auto& e : E) e = random_contraction<n, m>(gen);
  const Mat<m, m> Sc = random_pivot<m>(gen, c);
  return arrow_from_pivots<n, m>(S, G, E, Sc, random_units<n>(gen, c.log10_unit_spread),
                                 random_units<m>(gen, c.log10_unit_spread));
}

template <int n>
void ExpectChainMatchesDense(const BlockTridiagonal<n>& t, const BlockTridiagonalCovariance<n>& got, double tol) {
  const int N = static_cast<int>(t.diagonal.size());
  const DenseLD ref = dense_inverse(to_dense(t));
  ASSERT_EQ(got.diagonal.size(), t.diagonal.size());
  ASSERT_EQ(got.upper.size(), t.upper.size());
  for (int k = 0; k < N; ++k) {
    EXPECT_TRUE(BlockMatches(got.diagonal[k], ref, k * n, k * n, tol)) << "Σ_kk, k = " << k << ", N = " << N;
    EXPECT_EQ(got.diagonal[k], got.diagonal[k].transpose()) << "Σ_kk must be exactly symmetric";
  }
  for (int k = 0; k + 1 < N; ++k) {
    EXPECT_TRUE(BlockMatches(got.upper[k], ref, k * n, (k + 1) * n, tol)) << "Σ_k,k+1, k = " << k << ", N = " << N;
  }
}

template <int n, int m>
void ExpectArrowMatchesDense(const ArrowInformation<n, m>& a, const ArrowCovariance<n, m>& got, double tol) {
  const int N = static_cast<int>(a.chain.diagonal.size());
  const DenseLD ref = dense_inverse(to_dense(a));
  const std::string where = ", N = " + std::to_string(N) + ", n = " + std::to_string(n) + ", m = " + std::to_string(m);
  ASSERT_EQ(got.chain.diagonal.size(), a.chain.diagonal.size());
  ASSERT_EQ(got.chain.upper.size(), a.chain.upper.size());
  ASSERT_EQ(got.border.size(), a.border.size());
  for (int k = 0; k < N; ++k) {
    EXPECT_TRUE(BlockMatches(got.chain.diagonal[k], ref, k * n, k * n, tol)) << "Σ_kk, k = " << k << where;
    EXPECT_TRUE(BlockMatches(got.border[k], ref, k * n, N * n, tol)) << "Σ_kc, k = " << k << where;
  }
  for (int k = 0; k + 1 < N; ++k) {
    EXPECT_TRUE(BlockMatches(got.chain.upper[k], ref, k * n, (k + 1) * n, tol)) << "Σ_k,k+1, k = " << k << where;
  }
  EXPECT_TRUE(BlockMatches(got.corner, ref, N * n, N * n, tol)) << "Σ_cc" << where;
}

constexpr double kTol = 1e-10;

// ---------------------------------------------------------------------------------------------
// Against the dense inverse.

TEST(BandedCovariance, MatchesDenseInverseWellConditioned6) {
  Rng rng(101);
  for (int N = 1; N <= 50; ++N) {
    const auto t = random_chain<6>(rng.engine(), N, kWell);
    ExpectChainMatchesDense(t, banded_marginal_covariance(t), kTol);
  }
}

TEST(BandedCovariance, MatchesDenseInverseIllConditioned6) {
  Rng rng(102);
  double worst_condition = 0.0;
  for (int N = 1; N <= 50; ++N) {
    const auto t = random_chain<6>(rng.engine(), N, kIll);
    worst_condition = std::max(worst_condition, equilibrated_condition(to_dense(t)));
    ExpectChainMatchesDense(t, banded_marginal_covariance(t), kTol);
  }
  // The generator must really produce hard cases, or this test proves nothing beyond the one above.
  EXPECT_GT(worst_condition, 1e5) << "generator too easy";
  RecordProperty("worst_equilibrated_condition", std::to_string(worst_condition));
}

TEST(BandedCovariance, MatchesDenseInverseOtherBlockSizes) {
  Rng rng(103);
  for (int N : {1, 2, 3, 7, 20, 50}) {
    for (Conditioning c : {kWell, kIll}) {
      const auto t1 = random_chain<1>(rng.engine(), N, c);
      ExpectChainMatchesDense(t1, banded_marginal_covariance(t1), kTol);
      const auto t2 = random_chain<2>(rng.engine(), N, c);
      ExpectChainMatchesDense(t2, banded_marginal_covariance(t2), kTol);
      const auto t3 = random_chain<3>(rng.engine(), N, c);
      ExpectChainMatchesDense(t3, banded_marginal_covariance(t3), kTol);
    }
  }
}

// Only the symmetric part of D_k is used, as documented.
TEST(BandedCovariance, UsesTheSymmetricPartOfDiagonalBlocks) {
  Rng rng(104);
  const auto t = random_chain<6>(rng.engine(), 10, kWell);
  auto skewed = t;
  for (auto& d : skewed.diagonal) {
    const Mat<6, 6> s = random_matrix<6>(rng.engine(), 1.0);
    d += s - s.transpose();
  }
  ExpectChainMatchesDense(t, banded_marginal_covariance(skewed), kTol);
}

// N = 1: Σ = D⁻¹, here for a 2×2 block with a closed-form inverse.
TEST(BandedCovariance, SingleEpochIsTheInverse) {
  BlockTridiagonal<2> t;
  t.diagonal.push_back((Mat<2, 2>() << 4.0, 1.0, 1.0, 3.0).finished());
  const auto cov = banded_marginal_covariance(t);
  ASSERT_EQ(cov.diagonal.size(), 1U);
  EXPECT_TRUE(cov.upper.empty());
  const Mat<2, 2> expected = (Mat<2, 2>() << 3.0, -1.0, -1.0, 4.0).finished() / 11.0;
  EXPECT_LT((cov.diagonal[0] - expected).norm(), 1e-15);
  const auto sigma = standard_deviations<2>(cov.diagonal);
  EXPECT_NEAR(sigma[0][0], std::sqrt(3.0 / 11.0), 1e-15);
  EXPECT_NEAR(sigma[0][1], std::sqrt(4.0 / 11.0), 1e-15);
}

// A scalar random walk x_0 ~ N(0, p0), x_{k+1} = x_k + w_k, w_k ~ N(0, q), no measurements:
// Cov(x_j, x_k) = p0 + min(j, k) q exactly. Also runs at the length of a full day (86 400 epochs).
// This Λ is a discrete Laplacian with cond(Λ) ≈ (2N/π)² (≈ 3e9 at N = 86 400), so no inverse in
// double can do better than about eps·N² relative; that is the tolerance.
TEST(BandedCovariance, RandomWalkClosedForm) {
  for (int N : {2, 10, 1000, 86400}) {
    const double p0 = 2.0, q = 0.5;
    BlockTridiagonal<1> t;
    for (int k = 0; k < N; ++k) {
      double d = 0.0;
      if (k == 0) d += 1.0 / p0;
      if (k > 0) d += 1.0 / q;
      if (k + 1 < N) d += 1.0 / q;
      t.diagonal.push_back(Mat<1, 1>::Constant(d));
      if (k + 1 < N) t.upper.push_back(Mat<1, 1>::Constant(-1.0 / q));
    }
    const auto cov = banded_marginal_covariance(t);
    const double tol = std::numeric_limits<double>::epsilon() * std::max(1.0, static_cast<double>(N) * N);
    for (int k = 0; k < N; ++k) {
      const double expected = p0 + k * q;
      ASSERT_NEAR(cov.diagonal[k](0, 0), expected, tol * expected) << "N = " << N << ", k = " << k;
      if (k + 1 < N) {
        ASSERT_NEAR(cov.upper[k](0, 0), expected, tol * expected) << "N = " << N << ", k = " << k;
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Against a covariance-form Kalman filter and RTS smoother (a different algorithm, in long double)
// on the gyro error model the batch solver uses: attitude + random-walk bias, 6×6 blocks, star
// updates at most epochs, realistic noise levels (so Λ mixes information of ~1e10 and ~1e18).

template <typename T>
using MatT = Eigen::Matrix<T, 6, 6>;

TEST(BandedCovariance, MatchesKalmanRtsOnGyroModel) {
  Rng rng(105);
  const int N = 300;
  const double dt = 1.0, arw = 1e-6, rrw = 1e-9, sigma_star = 1e-5;
  std::vector<Mat<6, 6>> Phi(N - 1), Q(N - 1), HtRH(N);
  for (int k = 0; k + 1 < N; ++k) {
    const ErrorTransition tr = gyro_error_transition(rng.gaussian(0.01), dt, arw, rrw);
    Phi[k] = tr.Phi;
    Q[k] = tr.Q;
  }
  std::normal_distribution<double> normal(0.0, 1.0);
  for (int k = 0; k < N; ++k) {
    HtRH[k].setZero();
    if (k % 7 == 3) continue;  // epochs without stars
    for (int s = 0; s < 3; ++s) {
      Mat<2, 6> H = Mat<2, 6>::Zero();
      H.leftCols<3>() = tangent_basis(rng.unit_vector()).transpose();
      HtRH[k] += H.transpose() * H / (sigma_star * sigma_star);
    }
  }
  Mat<6, 6> P0 = Mat<6, 6>::Zero();
  P0.diagonal() << 1e-2, 1e-2, 1e-2, 1e-8, 1e-8, 1e-8;

  // Information form for the function under test.
  BlockTridiagonal<6> t;
  for (int k = 0; k < N; ++k) {
    Mat<6, 6> d = HtRH[k];
    if (k == 0) d += P0.inverse();
    if (k > 0) d += Q[k - 1].inverse();
    if (k + 1 < N) d += Phi[k].transpose() * Q[k].inverse() * Phi[k];
    t.diagonal.push_back(d);
    if (k + 1 < N) t.upper.push_back(-Phi[k].transpose() * Q[k].inverse());
  }
  const auto cov = banded_marginal_covariance(t);

  // Covariance form, long double: the filter uses HᵀR⁻¹H through the information update
  // P⁺ = (P⁻¹ + HᵀR⁻¹H)⁻¹, then RTS: C_k = P_k Φᵀ P⁻_{k+1}⁻¹, Ps_k = P_k + C_k (Ps_{k+1} − P⁻_{k+1}) C_kᵀ,
  // Cov(x_k, x_{k+1}) = C_k Ps_{k+1}.
  using LD = long double;
  std::vector<MatT<LD>> P_filt(N), P_pred(N), Ps(N), cross(N - 1);
  P_pred[0] = P0.cast<LD>();
  for (int k = 0; k < N; ++k) {
    P_filt[k] = (P_pred[k].inverse() + HtRH[k].cast<LD>()).inverse();
    P_filt[k] = (0.5L * (P_filt[k] + P_filt[k].transpose())).eval();
    if (k + 1 < N) {
      P_pred[k + 1] = Phi[k].cast<LD>() * P_filt[k] * Phi[k].cast<LD>().transpose() + Q[k].cast<LD>();
    }
  }
  Ps[N - 1] = P_filt[N - 1];
  for (int k = N - 2; k >= 0; --k) {
    const MatT<LD> C = P_filt[k] * Phi[k].cast<LD>().transpose() * P_pred[k + 1].inverse();
    Ps[k] = P_filt[k] + C * (Ps[k + 1] - P_pred[k + 1]) * C.transpose();
    cross[k] = C * Ps[k + 1];
  }
  // The RTS reference itself is accurate to ~1e-19 × cond, and the double recursion to ~1e-16 × cond.
  for (int k = 0; k < N; ++k) {
    for (int i = 0; i < 6; ++i) {
      for (int j = 0; j < 6; ++j) {
        const LD scale_d = std::sqrt(Ps[k](i, i) * Ps[k](j, j));
        ASSERT_LT(std::abs(cov.diagonal[k](i, j) - Ps[k](i, j)) / scale_d, 1e-9L) << "k = " << k;
        if (k + 1 < N) {
          const LD scale_u = std::sqrt(Ps[k](i, i) * Ps[k + 1](j, j));
          ASSERT_LT(std::abs(cov.upper[k](i, j) - cross[k](i, j)) / scale_u, 1e-9L) << "k = " << k;
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Arrow variant against the dense inverse.

TEST(ArrowCovariance, MatchesDenseInverse) {
  Rng rng(201);
  double worst_condition = 0.0;
  for (int N = 1; N <= 50; ++N) {
    for (Conditioning c : {kWell, kIllArrow}) {
      const auto a33 = random_arrow<3, 3>(rng.engine(), N, c);
      worst_condition = std::max(worst_condition, equilibrated_condition(to_dense(a33)));
      ExpectArrowMatchesDense(a33, arrow_marginal_covariance(a33), kTol);
      if (N % 7 == 1) {
        const auto a63 = random_arrow<6, 3>(rng.engine(), N, c);
        ExpectArrowMatchesDense(a63, arrow_marginal_covariance(a63), kTol);
        const auto a21 = random_arrow<2, 1>(rng.engine(), N, c);
        ExpectArrowMatchesDense(a21, arrow_marginal_covariance(a21), kTol);
        const auto a36 = random_arrow<3, 6>(rng.engine(), N, c);
        ExpectArrowMatchesDense(a36, arrow_marginal_covariance(a36), kTol);
      }
    }
  }
  EXPECT_GT(worst_condition, 1e5) << "generator too easy";
}

// With a zero border the arrow result must be the chain's band plus the inverse of the corner.
TEST(ArrowCovariance, ZeroBorderDecouples) {
  Rng rng(202);
  auto a = random_arrow<3, 3>(rng.engine(), 12, kWell);
  for (auto& c : a.border) c.setZero();
  const auto got = arrow_marginal_covariance(a);
  const auto chain = banded_marginal_covariance(a.chain);
  for (std::size_t k = 0; k < chain.diagonal.size(); ++k) {
    EXPECT_EQ(got.chain.diagonal[k], chain.diagonal[k]);
    EXPECT_TRUE(got.border[k].isZero(0.0));
  }
  EXPECT_LT((got.corner - a.corner.inverse()).norm(), 1e-12 * a.corner.inverse().norm());
}

// ---------------------------------------------------------------------------------------------
// Against ceres::Covariance: tiny problems whose JᵀJ blocks are assembled from Ceres' own Jacobian.

// r = Σ_i M_i x_i − c over any number of Euclidean parameter blocks (a quadratic cost).
class LinearResidual : public ceres::CostFunction {
 public:
  LinearResidual(std::vector<Eigen::MatrixXd> M, Eigen::VectorXd c) : M_(std::move(M)), c_(std::move(c)) {
    set_num_residuals(static_cast<int>(c_.size()));
    for (const auto& m : M_) mutable_parameter_block_sizes()->push_back(static_cast<int>(m.cols()));
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    Eigen::Map<Eigen::VectorXd> r(residuals, c_.size());
    r = -c_;
    for (std::size_t i = 0; i < M_.size(); ++i) {
      r += M_[i] * Eigen::Map<const Eigen::VectorXd>(parameters[i], M_[i].cols());
      if (jacobians != nullptr && jacobians[i] != nullptr) {
        Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
            jacobians[i], M_[i].rows(), M_[i].cols()) = M_[i];
      }
    }
    return true;
  }

 private:
  std::vector<Eigen::MatrixXd> M_;
  Eigen::VectorXd c_;
};

Eigen::MatrixXd gaussian(std::mt19937_64& gen, int rows, int cols, double sigma) {
  std::normal_distribution<double> normal(0.0, sigma);
  Eigen::MatrixXd a(rows, cols);
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) a(i, j) = normal(gen);
  return a;
}

// JᵀJ at the current parameter values, columns in the order of `blocks`.
Eigen::MatrixXd gauss_newton_information(ceres::Problem& problem, const std::vector<double*>& blocks) {
  ceres::Problem::EvaluateOptions options;
  options.parameter_blocks = blocks;
  ceres::CRSMatrix crs;
  double cost = 0.0;
  EXPECT_TRUE(problem.Evaluate(options, &cost, nullptr, nullptr, &crs));
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int row = 0; row < crs.num_rows; ++row) {
    for (int idx = crs.rows[row]; idx < crs.rows[row + 1]; ++idx) J(row, crs.cols[idx]) = crs.values[idx];
  }
  return J.transpose() * J;
}

template <int r, int c>
Mat<r, c> ceres_block(ceres::Covariance& covariance, const double* a, const double* b) {
  Eigen::Matrix<double, r, c, (c == 1 ? Eigen::ColMajor : Eigen::RowMajor)> out;
  EXPECT_TRUE(covariance.GetCovarianceBlock(a, b, out.data()));
  return out;
}

template <typename A, typename B>
::testing::AssertionResult CloseInScale(const A& got, const B& expected, const Eigen::VectorXd& sd_rows,
                                        const Eigen::VectorXd& sd_cols, double tol) {
  for (int i = 0; i < got.rows(); ++i) {
    for (int j = 0; j < got.cols(); ++j) {
      const double err = std::abs(got(i, j) - expected(i, j)) / (sd_rows[i] * sd_cols[j]);
      if (!(err <= tol)) {
        return ::testing::AssertionFailure() << "entry (" << i << ", " << j << "): " << got(i, j) << " vs ceres "
                                             << expected(i, j) << ", relative " << err;
      }
    }
  }
  return ::testing::AssertionSuccess();
}

TEST(BandedCovariance, MatchesCeresCovarianceOnChainProblem) {
  Rng rng(301);
  auto& gen = rng.engine();
  constexpr int N = 20, n = 6;
  std::vector<Mat<n, 1>> x(N);
  for (auto& xk : x) xk = gaussian(gen, n, 1, 1.0);
  ceres::Problem problem;
  for (int k = 0; k < N; ++k) problem.AddParameterBlock(x[k].data(), n);
  // A rank-4 "measurement" per epoch (like two stars constraining attitude only partially) and a
  // full-rank 6-D "process" residual between neighbours: each alone is singular, the chain is not.
  for (int k = 0; k < N; ++k) {
    problem.AddResidualBlock(new LinearResidual({gaussian(gen, 4, n, 1.0)}, gaussian(gen, 4, 1, 1.0)), nullptr,
                             x[k].data());
  }
  for (int k = 0; k + 1 < N; ++k) {
    problem.AddResidualBlock(
        new LinearResidual({gaussian(gen, n, n, 1.0), gaussian(gen, n, n, 1.0)}, gaussian(gen, n, 1, 1.0)), nullptr,
        x[k].data(), x[k + 1].data());
  }
  std::vector<double*> blocks;
  for (auto& xk : x) blocks.push_back(xk.data());
  const Eigen::MatrixXd info = gauss_newton_information(problem, blocks);

  BlockTridiagonal<n> t;
  for (int k = 0; k < N; ++k) {
    t.diagonal.push_back(info.block<n, n>(k * n, k * n));
    if (k + 1 < N) t.upper.push_back(info.block<n, n>(k * n, (k + 1) * n));
    for (int j = k + 2; j < N; ++j) ASSERT_TRUE((info.block<n, n>(k * n, j * n).isZero(0.0))) << "not a chain";
  }
  const auto cov = banded_marginal_covariance(t);

  ceres::Covariance::Options options;
  ceres::Covariance covariance(options);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int k = 0; k < N; ++k) {
    pairs.emplace_back(x[k].data(), x[k].data());
    if (k + 1 < N) pairs.emplace_back(x[k].data(), x[k + 1].data());
  }
  ASSERT_TRUE(covariance.Compute(pairs, &problem));
  for (int k = 0; k < N; ++k) {
    const Mat<n, n> ref = ceres_block<n, n>(covariance, x[k].data(), x[k].data());
    const Eigen::VectorXd sd = ref.diagonal().cwiseSqrt();
    EXPECT_TRUE(CloseInScale(cov.diagonal[k], ref, sd, sd, 1e-9)) << "k = " << k;
    if (k + 1 < N) {
      const Mat<n, n> ref_next = ceres_block<n, n>(covariance, x[k + 1].data(), x[k + 1].data());
      const Mat<n, n> ref_up = ceres_block<n, n>(covariance, x[k].data(), x[k + 1].data());
      EXPECT_TRUE(CloseInScale(cov.upper[k], ref_up, sd, Eigen::VectorXd(ref_next.diagonal().cwiseSqrt()), 1e-9))
          << "k = " << k;
    }
  }
}

TEST(ArrowCovariance, MatchesCeresCovarianceWithGlobalBlock) {
  Rng rng(302);
  auto& gen = rng.engine();
  constexpr int N = 20, n = 3, m = 3;
  std::vector<Mat<n, 1>> x(N);
  for (auto& xk : x) xk = gaussian(gen, n, 1, 1.0);
  Mat<m, 1> c = gaussian(gen, m, 1, 1.0);
  ceres::Problem problem;
  for (int k = 0; k < N; ++k) problem.AddParameterBlock(x[k].data(), n);
  problem.AddParameterBlock(c.data(), m);
  // Like the constant-bias batch problem: a rank-2 star-like residual per epoch, and a 3-D
  // gyro-like residual coupling (x_k, x_{k+1}, c).
  for (int k = 0; k < N; ++k) {
    problem.AddResidualBlock(new LinearResidual({gaussian(gen, 2, n, 1.0)}, gaussian(gen, 2, 1, 1.0)), nullptr,
                             x[k].data());
  }
  for (int k = 0; k + 1 < N; ++k) {
    problem.AddResidualBlock(new LinearResidual({gaussian(gen, n, n, 1.0), gaussian(gen, n, n, 1.0),
                                                 gaussian(gen, n, m, 1.0)},
                                                gaussian(gen, n, 1, 1.0)),
                             nullptr, x[k].data(), x[k + 1].data(), c.data());
  }
  std::vector<double*> blocks;
  for (auto& xk : x) blocks.push_back(xk.data());
  blocks.push_back(c.data());
  const Eigen::MatrixXd info = gauss_newton_information(problem, blocks);

  ArrowInformation<n, m> a;
  for (int k = 0; k < N; ++k) {
    a.chain.diagonal.push_back(info.block<n, n>(k * n, k * n));
    if (k + 1 < N) a.chain.upper.push_back(info.block<n, n>(k * n, (k + 1) * n));
    a.border.push_back(info.block<n, m>(k * n, N * n));
    for (int j = k + 2; j < N; ++j) ASSERT_TRUE((info.block<n, n>(k * n, j * n).isZero(0.0))) << "not an arrow";
  }
  a.corner = info.block<m, m>(N * n, N * n);
  const auto cov = arrow_marginal_covariance(a);

  ceres::Covariance::Options options;
  ceres::Covariance covariance(options);
  std::vector<std::pair<const double*, const double*>> pairs;
  for (int k = 0; k < N; ++k) {
    pairs.emplace_back(x[k].data(), x[k].data());
    pairs.emplace_back(x[k].data(), c.data());
    if (k + 1 < N) pairs.emplace_back(x[k].data(), x[k + 1].data());
  }
  pairs.emplace_back(c.data(), c.data());
  ASSERT_TRUE(covariance.Compute(pairs, &problem));
  const Mat<m, m> ref_cc = ceres_block<m, m>(covariance, c.data(), c.data());
  const Eigen::VectorXd sd_c = ref_cc.diagonal().cwiseSqrt();
  EXPECT_TRUE(CloseInScale(cov.corner, ref_cc, sd_c, sd_c, 1e-9));
  for (int k = 0; k < N; ++k) {
    const Mat<n, n> ref = ceres_block<n, n>(covariance, x[k].data(), x[k].data());
    const Eigen::VectorXd sd = ref.diagonal().cwiseSqrt();
    EXPECT_TRUE(CloseInScale(cov.chain.diagonal[k], ref, sd, sd, 1e-9)) << "k = " << k;
    EXPECT_TRUE(CloseInScale(cov.border[k], ceres_block<n, m>(covariance, x[k].data(), c.data()), sd, sd_c, 1e-9))
        << "k = " << k;
    if (k + 1 < N) {
      const Mat<n, n> ref_next = ceres_block<n, n>(covariance, x[k + 1].data(), x[k + 1].data());
      EXPECT_TRUE(CloseInScale(cov.chain.upper[k], ceres_block<n, n>(covariance, x[k].data(), x[k + 1].data()), sd,
                               Eigen::VectorXd(ref_next.diagonal().cwiseSqrt()), 1e-9))
          << "k = " << k;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Not positive definite: Λ = L diag(S) Lᵀ with L unit lower block-bidiagonal, so the pivots are
// S_k by construction; making S_{k0} indefinite or singular must be reported at epoch k0. The
// epoch is confirmed independently: the dense leading principal sub-matrix over epochs 0…k0−1 is
// SPD and the one over 0…k0 is not.

// The same generator as above with the pivots given; G_k random contractions, no unit scaling.
template <int n>
BlockTridiagonal<n> from_pivots(std::mt19937_64& gen, const std::vector<Mat<n, n>>& S) {
  std::vector<Mat<n, n>> G(S.size() - 1);
  for (auto& g : G) g = random_contraction<n, n>(gen);
  return chain_from_pivots<n>(S, G, Mat<n, 1>::Ones());
}

bool leading_block_is_spd(const Eigen::MatrixXd& a, int size) {
  if (size == 0) return true;
  const Eigen::LLT<Eigen::MatrixXd> llt(a.topLeftCorner(size, size));
  return llt.info() == Eigen::Success;
}

template <int n>
std::size_t failing_epoch(const BlockTridiagonal<n>& t, const BandedCovarianceOptions& options = {}) {
  try {
    banded_marginal_covariance(t, options);
  } catch (const NotPositiveDefiniteError& e) {
    EXPECT_FALSE(e.in_border());
    EXPECT_NE(std::string(e.what()).find("epoch " + std::to_string(e.block())), std::string::npos) << e.what();
    return e.block();
  }
  ADD_FAILURE() << "no NotPositiveDefiniteError";
  return std::numeric_limits<std::size_t>::max();
}

TEST(BandedCovariance, ReportsTheEpochOfAnIndefinitePivot) {
  Rng rng(401);
  auto& gen = rng.engine();
  constexpr int n = 6, N = 12;
  for (int k0 : {0, 1, 5, N - 1}) {
    std::vector<Mat<n, n>> S(N);
    for (int k = 0; k < N; ++k) {
      Mat<n, 1> ev;
      ev << 1.0, 2.0, 0.5, 3.0, 1.5, (k == k0 ? -0.3 : 0.8);
      S[k] = spd_with_eigenvalues<n>(gen, ev);
    }
    const auto t = from_pivots<n>(gen, S);
    const Eigen::MatrixXd dense = to_dense(t);
    ASSERT_TRUE(leading_block_is_spd(dense, k0 * n));
    ASSERT_FALSE(leading_block_is_spd(dense, (k0 + 1) * n));
    EXPECT_EQ(failing_epoch(t), static_cast<std::size_t>(k0));
    // It is a std::domain_error, as documented.
    EXPECT_THROW(banded_marginal_covariance(t), std::domain_error);
  }
}

TEST(BandedCovariance, ReportsASingularPivot) {
  Rng rng(402);
  auto& gen = rng.engine();
  constexpr int n = 6, N = 10, k0 = 4;
  for (double tiny : {0.0, 1e-18, -1e-18}) {
    std::vector<Mat<n, n>> S(N);
    for (int k = 0; k < N; ++k) {
      Mat<n, 1> ev;
      ev << 1.0, 2.0, 0.5, 3.0, 1.5, (k == k0 ? tiny : 0.8);
      S[k] = spd_with_eigenvalues<n>(gen, ev);
    }
    EXPECT_EQ(failing_epoch(from_pivots<n>(gen, S)), static_cast<std::size_t>(k0)) << "eigenvalue " << tiny;
  }
}

// An epoch without any information at all (zero block, no coupling): fails at that epoch.
TEST(BandedCovariance, ReportsAnUnobservedEpoch) {
  Rng rng(403);
  auto t = random_chain<3>(rng.engine(), 8, kWell);
  t.diagonal[5].setZero();
  t.upper[4].setZero();
  t.upper[5].setZero();
  EXPECT_EQ(failing_epoch(t), 5U);
}

// The tolerance is honoured: a pivot eigenvalue of 1e-10 passes the default and fails at 1e-8.
TEST(BandedCovariance, PivotToleranceIsConfigurable) {
  Rng rng(404);
  auto& gen = rng.engine();
  constexpr int n = 3, N = 6, k0 = 3;
  std::vector<Mat<n, n>> S(N);
  for (int k = 0; k < N; ++k) {
    S[k] = spd_with_eigenvalues<n>(gen, Mat<n, 1>(1.0, 2.0, k == k0 ? 1e-10 : 0.7));
  }
  const auto t = from_pivots<n>(gen, S);
  EXPECT_NO_THROW(banded_marginal_covariance(t));
  BandedCovarianceOptions strict;
  strict.pivot_tolerance = 1e-8;
  EXPECT_EQ(failing_epoch(t, strict), static_cast<std::size_t>(k0));
}

// Arrow: the epochs are fine but the border's Schur complement is not (pivot S_c indefinite), and
// an indefinite epoch inside the chain of an arrow (generator in LDLᵀ form, as above).
TEST(ArrowCovariance, ReportsBorderAndEpochFailures) {
  Rng rng(405);
  auto& gen = rng.engine();
  constexpr int n = 3, m = 3, N = 9;
  for (bool bad_border : {true, false}) {
    std::vector<Mat<n, n>> S(N), G(N - 1);
    std::vector<Mat<n, m>> E(N);
    const int k_bad = bad_border ? -1 : 6;
    for (int k = 0; k < N; ++k) {
      S[k] = spd_with_eigenvalues<n>(gen, Mat<n, 1>(1.0, 2.0, k == k_bad ? -0.5 : 0.6));
      E[k] = random_contraction<n, m>(gen);
    }
    for (auto& g : G) g = random_contraction<n, n>(gen);
    const Mat<m, m> Sc = spd_with_eigenvalues<m>(gen, Mat<m, 1>(1.0, bad_border ? -0.2 : 0.4, 2.0));
    const auto a = arrow_from_pivots<n, m>(S, G, E, Sc, Mat<n, 1>::Ones(), Mat<m, 1>::Ones());
    const Eigen::MatrixXd dense = to_dense(a);
    const int first_bad_size = bad_border ? N * n + m : (k_bad + 1) * n;
    ASSERT_TRUE(leading_block_is_spd(dense, first_bad_size - (bad_border ? m : n)));
    ASSERT_FALSE(leading_block_is_spd(dense, first_bad_size));
    try {
      arrow_marginal_covariance(a);
      ADD_FAILURE() << "no NotPositiveDefiniteError";
    } catch (const NotPositiveDefiniteError& e) {
      EXPECT_EQ(e.in_border(), bad_border) << e.what();
      EXPECT_EQ(e.block(), bad_border ? static_cast<std::size_t>(N) : static_cast<std::size_t>(k_bad)) << e.what();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Malformed input.

TEST(BandedCovariance, RejectsMalformedInput) {
  Rng rng(501);
  const auto good = random_chain<3>(rng.engine(), 5, kWell);
  EXPECT_THROW(banded_marginal_covariance(BlockTridiagonal<3>{}), BandedShapeError);
  auto short_upper = good;
  short_upper.upper.pop_back();
  EXPECT_THROW(banded_marginal_covariance(short_upper), BandedShapeError);
  auto nan_diag = good;
  nan_diag.diagonal[2](1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(banded_marginal_covariance(nan_diag), BandedShapeError);
  auto inf_upper = good;
  inf_upper.upper[1](0, 2) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(banded_marginal_covariance(inf_upper), BandedShapeError);
  for (double bad_tol : {-1e-3, 1.0, std::numeric_limits<double>::quiet_NaN()}) {
    BandedCovarianceOptions options;
    options.pivot_tolerance = bad_tol;
    EXPECT_THROW(banded_marginal_covariance(good, options), BandedShapeError);
  }
  // Shape errors are std::invalid_argument.
  EXPECT_THROW(banded_marginal_covariance(short_upper), std::invalid_argument);

  auto arrow = random_arrow<3, 3>(rng.engine(), 5, kWell);
  auto arrow_short = arrow;
  arrow_short.border.pop_back();
  EXPECT_THROW(arrow_marginal_covariance(arrow_short), BandedShapeError);
  auto arrow_nan = arrow;
  arrow_nan.corner(0, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(arrow_marginal_covariance(arrow_nan), BandedShapeError);
  auto arrow_nan_border = arrow;
  arrow_nan_border.border[3](2, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(arrow_marginal_covariance(arrow_nan_border), BandedShapeError);
}

}  // namespace
}  // namespace hamilton::batch::detail
