// The segmented-bias chain covariance (segment_covariance.hpp) against independent computations:
// the dense inverse in long double of the assembled information (random factors, irregular
// segments), and the two special cases that banded_covariance.hpp solves by other algorithms: one
// segment per epoch (block-tridiagonal selected inversion) and one segment (arrow selected
// inversion). Errors: malformed input and the epoch of a failed pivot.
#include "batch/banded_covariance.hpp"
#include "batch/segment_covariance.hpp"

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace hamilton::batch::detail {
namespace {

template <int r, int c>
using Mat = Eigen::Matrix<double, r, c>;
using Mat6 = Mat<6, 6>;
using DenseLD = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;

// Factors shaped like the batch solver's (whitened): rank-2 star information of a few stars at
// σ ≈ 1e-5 rad, gyro intervals r = A δθ_k + B δθ_{k+1} + C δb with A ≈ −B ≈ −I/σ_g and C ≈ Δt
// times that, random walks [−I, I]/σ_w and a prior I/σ_b on the first bias.
SegmentedChainInformation random_chain(std::size_t N, std::vector<std::size_t> segment_begin, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  auto gauss = [&]<int r, int c>() {
    Mat<r, c> m;
    for (int i = 0; i < r; ++i) {
      for (int j = 0; j < c; ++j) m(i, j) = n01(gen);
    }
    return m;
  };
  SegmentedChainInformation info;
  for (std::size_t k = 0; k < N; ++k) {
    const Mat<2, 3> J = gauss.template operator()<2, 3>() / 1e-5;
    info.star.push_back(J.transpose() * J);
  }
  const double sg = 1e-6, dt = 1.0;
  for (std::size_t k = 0; k + 1 < N; ++k) {
    Mat<3, 9> J;
    J.leftCols<3>() = (-Mat<3, 3>::Identity() + 0.01 * gauss.template operator()<3, 3>()) / sg;
    J.middleCols<3>(3) = (Mat<3, 3>::Identity() + 0.01 * gauss.template operator()<3, 3>()) / sg;
    J.rightCols<3>() = dt * (Mat<3, 3>::Identity() + 0.05 * gauss.template operator()<3, 3>()) / sg;
    info.interval.push_back(J.transpose() * J);
  }
  info.segment_begin = std::move(segment_begin);
  for (std::size_t j = 0; j + 1 < info.segment_begin.size(); ++j) {
    const double sw = 1e-8 * std::sqrt(static_cast<double>(info.segment_begin[j + 1] - info.segment_begin[j]));
    Mat<3, 6> J;
    J << -Mat<3, 3>::Identity() / sw, Mat<3, 3>::Identity() / sw;
    info.walk.push_back(J.transpose() * J);
  }
  info.prior = Mat<3, 3>::Identity() / (1e-5 * 1e-5);
  return info;
}

std::size_t segment_of(const SegmentedChainInformation& info, std::size_t k) {
  return static_cast<std::size_t>(std::upper_bound(info.segment_begin.begin(), info.segment_begin.end(), k) -
                                  info.segment_begin.begin()) -
         1;
}

// Λ over [δθ_0 … δθ_{N−1}, δb_0 … δb_{M−1}], and its inverse in long double.
DenseLD dense_covariance(const SegmentedChainInformation& info) {
  const std::size_t N = info.star.size(), M = info.segment_begin.size();
  const auto th = [](std::size_t k) { return static_cast<Eigen::Index>(3 * k); };
  const auto bi = [&](std::size_t j) { return static_cast<Eigen::Index>(3 * (N + j)); };
  DenseLD L = DenseLD::Zero(static_cast<Eigen::Index>(3 * (N + M)), static_cast<Eigen::Index>(3 * (N + M)));
  for (std::size_t k = 0; k < N; ++k) L.block(th(k), th(k), 3, 3) += info.star[k].cast<long double>();
  for (std::size_t k = 0; k + 1 < N; ++k) {
    const Eigen::Index at[3] = {th(k), th(k + 1), bi(segment_of(info, k))};
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) {
        L.block(at[a], at[b], 3, 3) += info.interval[k].block<3, 3>(3 * a, 3 * b).cast<long double>();
      }
    }
  }
  for (std::size_t j = 0; j + 1 < M; ++j) {
    const Eigen::Index at[2] = {bi(j), bi(j + 1)};
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 2; ++b) L.block(at[a], at[b], 3, 3) += info.walk[j].block<3, 3>(3 * a, 3 * b).cast<long double>();
    }
  }
  L.block(bi(0), bi(0), 3, 3) += info.prior.cast<long double>();
  return L.llt().solve(DenseLD::Identity(L.rows(), L.cols()));
}

// The dense reference's Cov(x_a, x_b), x_k = [δθ_k; δb_{s(k)}].
Mat6 dense_block(const DenseLD& S, const SegmentedChainInformation& info, std::size_t a, std::size_t b) {
  const std::size_t N = info.star.size();
  const Eigen::Index ia[2] = {static_cast<Eigen::Index>(3 * a), static_cast<Eigen::Index>(3 * (N + segment_of(info, a)))};
  const Eigen::Index ib[2] = {static_cast<Eigen::Index>(3 * b), static_cast<Eigen::Index>(3 * (N + segment_of(info, b)))};
  Mat6 out;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 2; ++c) out.block<3, 3>(3 * r, 3 * c) = S.block(ia[r], ib[c], 3, 3).cast<double>();
  }
  return out;
}

// max |A − B| / sqrt(diag_a diag_b), with the σ of the reference's marginals.
double relative(const Mat6& A, const Mat6& B, const Mat<6, 1>& sa, const Mat<6, 1>& sb) {
  return (sa.cwiseInverse().asDiagonal() * (A - B) * sb.cwiseInverse().asDiagonal()).cwiseAbs().maxCoeff();
}

void expect_matches_dense(const SegmentedChainInformation& info, double tol) {
  const SegmentedChainCovariance c = segmented_chain_covariance(info);
  const DenseLD S = dense_covariance(info);
  const std::size_t N = info.star.size();
  ASSERT_EQ(c.marginal.size(), N);
  ASSERT_EQ(c.cross.size(), N - 1);
  double worst = 0.0;
  for (std::size_t k = 0; k < N; ++k) {
    const Mat6 P = dense_block(S, info, k, k);
    const Mat<6, 1> s = P.diagonal().cwiseSqrt();
    worst = std::max(worst, relative(c.marginal[k], P, s, s));
    EXPECT_EQ(c.marginal[k], c.marginal[k].transpose());
    if (k + 1 < N) {
      const Mat<6, 1> s1 = dense_block(S, info, k + 1, k + 1).diagonal().cwiseSqrt();
      worst = std::max(worst, relative(c.cross[k], dense_block(S, info, k, k + 1), s, s1));
    }
  }
  EXPECT_LT(worst, tol);
}

TEST(SegmentedChainCovariance, MatchesDenseInverseWithIrregularSegments) {
  expect_matches_dense(random_chain(17, {0, 1, 4, 5, 11, 16}, 1), 1e-9);
  expect_matches_dense(random_chain(30, {0, 10, 20}, 2), 1e-9);
  expect_matches_dense(random_chain(8, {0, 7}, 3), 1e-9);  // the last segment holds one epoch
}

TEST(SegmentedChainCovariance, SingleEpochIsTheInverse) {
  SegmentedChainInformation info = random_chain(1, {0}, 4);
  info.star[0] += Mat<3, 3>::Identity() * 1e9;  // one epoch's stars alone must determine δθ
  expect_matches_dense(info, 1e-12);
}

// One segment per epoch: the block-tridiagonal case, solved by banded_marginal_covariance.
TEST(SegmentedChainCovariance, OneSegmentPerEpochEqualsTheBlockTridiagonalSelectedInversion) {
  const std::size_t N = 25;
  std::vector<std::size_t> begin(N);
  for (std::size_t k = 0; k < N; ++k) begin[k] = k;
  const SegmentedChainInformation info = random_chain(N, begin, 5);
  BlockTridiagonal<6> t;
  t.diagonal.assign(N, Mat6::Zero());
  t.upper.assign(N - 1, Mat6::Zero());
  for (std::size_t k = 0; k < N; ++k) t.diagonal[k].topLeftCorner<3, 3>() += info.star[k];
  t.diagonal[0].bottomRightCorner<3, 3>() += info.prior;
  for (std::size_t k = 0; k + 1 < N; ++k) {
    const Mat<9, 9>& I = info.interval[k];  // (θ_k, θ_{k+1}, b_k)
    const int xk[6] = {0, 1, 2, 6, 7, 8};   // x_k = [θ_k; b_k] inside I
    for (int a = 0; a < 6; ++a) {
      for (int b = 0; b < 6; ++b) t.diagonal[k](a, b) += I(xk[a], xk[b]);
      for (int b = 0; b < 3; ++b) t.upper[k](a, b) += I(xk[a], 3 + b);
    }
    t.diagonal[k + 1].topLeftCorner<3, 3>() += I.block<3, 3>(3, 3);
    const Mat6& W = info.walk[k];
    t.diagonal[k].bottomRightCorner<3, 3>() += W.topLeftCorner<3, 3>();
    t.diagonal[k + 1].bottomRightCorner<3, 3>() += W.bottomRightCorner<3, 3>();
    t.upper[k].bottomRightCorner<3, 3>() += W.topRightCorner<3, 3>();
  }
  const BlockTridiagonalCovariance<6> ref = banded_marginal_covariance(t);
  const SegmentedChainCovariance c = segmented_chain_covariance(info);
  double worst = 0.0;
  for (std::size_t k = 0; k < N; ++k) {
    const Mat<6, 1> s = ref.diagonal[k].diagonal().cwiseSqrt();
    worst = std::max(worst, relative(c.marginal[k], ref.diagonal[k], s, s));
    if (k + 1 < N) {
      const Mat<6, 1> s1 = ref.diagonal[k + 1].diagonal().cwiseSqrt();
      worst = std::max(worst, relative(c.cross[k], ref.upper[k], s, s1));
    }
  }
  EXPECT_LT(worst, 1e-9);
}

// One segment: the arrow case (constant bias), solved by arrow_marginal_covariance.
TEST(SegmentedChainCovariance, OneSegmentEqualsTheArrowSelectedInversion) {
  const std::size_t N = 25;
  const SegmentedChainInformation info = random_chain(N, {0}, 6);
  ArrowInformation<3, 3> a;
  a.chain.diagonal = info.star;
  a.chain.upper.assign(N - 1, Mat<3, 3>::Zero());
  a.border.assign(N, Mat<3, 3>::Zero());
  a.corner = info.prior;
  for (std::size_t k = 0; k + 1 < N; ++k) {
    const Mat<9, 9>& I = info.interval[k];
    a.chain.diagonal[k] += I.block<3, 3>(0, 0);
    a.chain.diagonal[k + 1] += I.block<3, 3>(3, 3);
    a.chain.upper[k] += I.block<3, 3>(0, 3);
    a.border[k] += I.block<3, 3>(0, 6);
    a.border[k + 1] += I.block<3, 3>(3, 6);
    a.corner += I.block<3, 3>(6, 6);
  }
  const ArrowCovariance<3, 3> ref = arrow_marginal_covariance(a);
  const SegmentedChainCovariance c = segmented_chain_covariance(info);
  double worst = 0.0;
  for (std::size_t k = 0; k < N; ++k) {
    Mat6 P;
    P << ref.chain.diagonal[k], ref.border[k], ref.border[k].transpose(), ref.corner;
    const Mat<6, 1> s = P.diagonal().cwiseSqrt();
    worst = std::max(worst, relative(c.marginal[k], P, s, s));
    if (k + 1 < N) {
      Mat6 C;
      C << ref.chain.upper[k], ref.border[k], ref.border[k + 1].transpose(), ref.corner;
      Mat6 P1;
      P1 << ref.chain.diagonal[k + 1], ref.border[k + 1], ref.border[k + 1].transpose(), ref.corner;
      worst = std::max(worst, relative(c.cross[k], C, s, P1.diagonal().cwiseSqrt()));
    }
  }
  EXPECT_LT(worst, 1e-9);
}

TEST(SegmentedChainCovariance, ReportsTheEpochOfAnUndeterminedState) {
  // Epoch 6 has no stars and its intervals carry no information: δθ_6 is undetermined.
  SegmentedChainInformation info = random_chain(12, {0, 3, 9}, 7);
  info.star[6].setZero();
  info.interval[5].setZero();
  info.interval[6].setZero();
  try {
    (void)segmented_chain_covariance(info);
    FAIL() << "expected NotPositiveDefiniteError";
  } catch (const NotPositiveDefiniteError& e) {
    EXPECT_EQ(e.block(), 6u) << e.what();
    EXPECT_FALSE(e.in_border());
  }
}

TEST(SegmentedChainCovariance, RejectsMalformedInput) {
  const SegmentedChainInformation good = random_chain(6, {0, 2, 4}, 8);
  auto expect_shape_error = [](const SegmentedChainInformation& info, const char* what) {
    EXPECT_THROW((void)segmented_chain_covariance(info), BandedShapeError) << what;
  };
  {
    SegmentedChainInformation b;
    expect_shape_error(b, "no epochs");
  }
  {
    SegmentedChainInformation b = good;
    b.interval.pop_back();
    expect_shape_error(b, "interval count");
  }
  {
    SegmentedChainInformation b = good;
    b.segment_begin = {1, 2, 4};
    expect_shape_error(b, "first segment not at epoch 0");
  }
  {
    SegmentedChainInformation b = good;
    b.segment_begin = {0, 4, 2};
    expect_shape_error(b, "segments not increasing");
  }
  {
    SegmentedChainInformation b = good;
    b.segment_begin = {0, 2, 6};
    b.walk.resize(2);
    expect_shape_error(b, "segment beyond the last epoch");
  }
  {
    SegmentedChainInformation b = good;
    b.walk.pop_back();
    expect_shape_error(b, "walk count");
  }
  {
    SegmentedChainInformation b = good;
    b.star[3](0, 0) = std::nan("");
    expect_shape_error(b, "non-finite star block");
  }
  {
    BandedCovarianceOptions o;
    o.pivot_tolerance = 1.0;
    EXPECT_THROW((void)segmented_chain_covariance(good, o), BandedShapeError);
  }
}

}  // namespace
}  // namespace hamilton::batch::detail
