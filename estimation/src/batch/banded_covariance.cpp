// Selected inversion of block-tridiagonal and arrow-shaped SPD matrices; the derivation is in the
// header. Storage is reused so that the peak memory is the input plus the output: during the
// forward pass the output's diagonal blocks hold the inverse Cholesky factors X_k (S_k⁻¹ = X_kᵀX_k)
// and its upper blocks hold G_k; the backward pass overwrites them in place with Σ_{k,k}, Σ_{k,k+1}.
// The segmented-bias chain (segment_covariance.hpp) shares the pivot factorization and its tests.
#include "batch/banded_covariance.hpp"
#include "batch/segment_covariance.hpp"

#include <Eigen/Cholesky>

#include <sstream>

namespace hamilton::batch::detail {
namespace {

template <int r, int c>
using Mat = Eigen::Matrix<double, r, c>;

template <int k>
Mat<k, k> symmetric_part(const Mat<k, k>& a) {
  return 0.5 * (a + a.transpose());
}

[[noreturn]] void fail_pd(const char* function, std::size_t block, bool in_border, const std::string& why) {
  std::ostringstream out;
  out << function << ": the information matrix is not positive definite ";
  if (in_border) {
    out << "(Schur complement of the border block, after all " << block << " epochs): ";
  } else {
    out << "at epoch " << block << ": ";
  }
  out << why;
  throw NotPositiveDefiniteError(out.str(), block, in_border);
}

// A factor X of the inverse of a pivot S (already symmetric), S⁻¹ = XᵀX with X = L⁻¹ for the
// Cholesky factor S = L Lᵀ (so X is lower triangular). The pivot arose from eliminating earlier
// blocks out of a diagonal block whose diagonal was `origin`. It is scaled to unit diagonal before
// the factorization so that the condition test measures near-singularity, not the mix of units
// (rad next to rad/s) in the state. Keeping the factor, rather than S⁻¹ itself, lets every later
// product be formed as a Gram matrix (WᵀW with W = X B), which is what makes the Schur complements
// as accurate as a dense Cholesky factorization: forming Bᵀ S⁻¹ B with an explicit S⁻¹ loses a
// further factor cond(S) in accuracy.
template <int k>
Mat<k, k> checked_inverse_factor(const Mat<k, k>& S, const Mat<k, 1>& origin, double tol, const char* function,
                                 std::size_t block, bool in_border) {
  const Mat<k, 1> d = S.diagonal();
  for (int i = 0; i < k; ++i) {
    if (!(d[i] > 0.0) || !std::isfinite(d[i])) {
      std::ostringstream why;
      why << "pivot diagonal entry " << i << " is " << d[i] << " (must be > 0)";
      fail_pd(function, block, in_border, why.str());
    }
    // A diagonal entry that elimination reduced to a few ulps of the original is rounding noise: the
    // true value may just as well be zero or negative.
    if (d[i] < tol * origin[i]) {
      std::ostringstream why;
      why << "pivot diagonal entry " << i << " = " << d[i] << " is below " << tol << " times the diagonal "
          << origin[i] << " of the information it came from (lost to cancellation)";
      fail_pd(function, block, in_border, why.str());
    }
  }
  const Mat<k, 1> s = d.cwiseSqrt().cwiseInverse();
  const Mat<k, k> scaled = s.asDiagonal() * S * s.asDiagonal();
  const Eigen::LLT<Mat<k, k>> llt(scaled);
  if (llt.info() != Eigen::Success) {
    fail_pd(function, block, in_border, "Cholesky factorization of the pivot failed");
  }
  const double rcond = llt.rcond();
  if (!(rcond >= tol)) {
    std::ostringstream why;
    why << "pivot is numerically singular (reciprocal condition " << rcond << " < " << tol << ")";
    fail_pd(function, block, in_border, why.str());
  }
  // S = D⁻¹ L̃ L̃ᵀ D⁻¹ with D = diag(s), so L = D⁻¹ L̃ and X = L⁻¹ = L̃⁻¹ D.
  Mat<k, k> X = s.asDiagonal();
  llt.matrixL().solveInPlace(X);
  return X;
}

template <typename M>
bool all_finite(const M& a) {
  return a.array().isFinite().all();
}

template <int n>
void validate_chain(const BlockTridiagonal<n>& info, const BandedCovarianceOptions& options,
                    const char* function) {
  const std::size_t N = info.diagonal.size();
  auto shape_error = [&](const std::string& why) { throw BandedShapeError(std::string(function) + ": " + why); };
  if (!(options.pivot_tolerance >= 0.0 && options.pivot_tolerance < 1.0)) {
    shape_error("pivot_tolerance must lie in [0, 1)");
  }
  if (N == 0) shape_error("no diagonal blocks (N must be at least 1)");
  if (info.upper.size() != N - 1) {
    shape_error("expected " + std::to_string(N - 1) + " off-diagonal blocks for " + std::to_string(N) +
                " diagonal blocks, got " + std::to_string(info.upper.size()));
  }
  for (std::size_t k = 0; k < N; ++k) {
    if (!all_finite(info.diagonal[k])) shape_error("diagonal block " + std::to_string(k) + " is not finite");
  }
  for (std::size_t k = 0; k + 1 < N; ++k) {
    if (!all_finite(info.upper[k])) shape_error("off-diagonal block " + std::to_string(k) + " is not finite");
  }
}

// Forward pass: out.diagonal[k] = X_k (S_k⁻¹ = X_kᵀ X_k), out.upper[k] = G_k = S_k⁻¹ B_k.
template <int n>
void factor_chain(const BlockTridiagonal<n>& info, double tol, const char* function,
                  BlockTridiagonalCovariance<n>& out) {
  const std::size_t N = info.diagonal.size();
  out.diagonal.resize(N);
  out.upper.resize(N - 1);
  Mat<n, n> S = symmetric_part<n>(info.diagonal[0]);
  for (std::size_t k = 0;; ++k) {
    const Mat<n, n>& X = out.diagonal[k] = checked_inverse_factor<n>(S, info.diagonal[k].diagonal(), tol, function,
                                                                     k, false);
    if (k + 1 == N) break;
    const Mat<n, n> W = X * info.upper[k];  // L_k⁻¹ B_k
    out.upper[k] = X.transpose() * W;
    S = symmetric_part<n>(info.diagonal[k + 1]) - W.transpose() * W;
    S = symmetric_part<n>(S);
  }
}

// Backward pass (Takahashi recursion), in place on the factors left by factor_chain.
template <int n>
void select_inverse(BlockTridiagonalCovariance<n>& out) {
  const std::size_t N = out.diagonal.size();
  {
    const Mat<n, n> X = out.diagonal[N - 1];
    out.diagonal[N - 1] = symmetric_part<n>(X.transpose() * X);
  }
  for (std::size_t k = N - 1; k-- > 0;) {
    const Mat<n, n> G = out.upper[k];
    const Mat<n, n> X = out.diagonal[k];
    const Mat<n, n> G_sigma = G * out.diagonal[k + 1];
    out.upper[k] = -G_sigma;
    // S_k⁻¹ + G Σ_{k+1} Gᵀ: both terms are PSD, so the sum never cancels.
    out.diagonal[k] = symmetric_part<n>(X.transpose() * X + G_sigma * G.transpose());
  }
}

template <int n>
void check_output_finite(const BlockTridiagonalCovariance<n>& out, const char* function) {
  for (std::size_t k = 0; k < out.diagonal.size(); ++k) {
    if (!all_finite(out.diagonal[k]) || (k + 1 < out.diagonal.size() && !all_finite(out.upper[k]))) {
      fail_pd(function, k, false, "the covariance overflowed (the information is too close to singular)");
    }
  }
}

}  // namespace

template <int n>
BlockTridiagonalCovariance<n> banded_marginal_covariance(const BlockTridiagonal<n>& information,
                                                         const BandedCovarianceOptions& options) {
  static constexpr const char* kFunction = "banded_marginal_covariance";
  validate_chain(information, options, kFunction);
  BlockTridiagonalCovariance<n> out;
  factor_chain(information, options.pivot_tolerance, kFunction, out);
  select_inverse(out);
  check_output_finite(out, kFunction);
  return out;
}

template <int n, int m>
ArrowCovariance<n, m> arrow_marginal_covariance(const ArrowInformation<n, m>& information,
                                                const BandedCovarianceOptions& options) {
  static constexpr const char* kFunction = "arrow_marginal_covariance";
  validate_chain(information.chain, options, kFunction);
  const std::size_t N = information.chain.diagonal.size();
  if (information.border.size() != N) {
    throw BandedShapeError(std::string(kFunction) + ": expected " + std::to_string(N) + " border blocks, got " +
                           std::to_string(information.border.size()));
  }
  for (std::size_t k = 0; k < N; ++k) {
    if (!all_finite(information.border[k])) {
      throw BandedShapeError(std::string(kFunction) + ": border block " + std::to_string(k) + " is not finite");
    }
  }
  if (!all_finite(information.corner)) {
    throw BandedShapeError(std::string(kFunction) + ": corner block is not finite");
  }

  ArrowCovariance<n, m> out;
  factor_chain(information.chain, options.pivot_tolerance, kFunction, out.chain);
  const auto& X = out.chain.diagonal;      // X_k (S_k⁻¹ = X_kᵀ X_k) until select_inverse runs
  const auto& G = out.chain.upper;         // G_k until select_inverse runs
  auto& W = out.border;                    // Y_k, then W_k, then Σ_{k,c}

  // Y = L⁻¹ C (L_{k+1,k} = G_kᵀ), and the Schur complement A − Σ_k Y_kᵀ S_k⁻¹ Y_k, formed as
  // A − Σ_k V_kᵀ V_k with V_k = X_k Y_k (a sum of Gram terms, as in the chain's forward pass).
  W.resize(N);
  Mat<m, m> schur = symmetric_part<m>(information.corner);
  for (std::size_t k = 0; k < N; ++k) {
    W[k] = information.border[k];
    if (k > 0) W[k] -= G[k - 1].transpose() * W[k - 1];
  }
  for (std::size_t k = 0; k < N; ++k) {
    const Mat<n, m> V = X[k] * W[k];
    schur -= V.transpose() * V;
    W[k] = X[k].transpose() * V;  // S_k⁻¹ Y_k
  }
  schur = symmetric_part<m>(schur);
  // Back substitution with Lᵀ: W = T⁻¹ C.
  for (std::size_t k = N - 1; k-- > 0;) W[k] -= G[k] * W[k + 1];

  {
    const Mat<m, m> Xc = checked_inverse_factor<m>(schur, information.corner.diagonal(), options.pivot_tolerance,
                                                   kFunction, N, true);
    out.corner = symmetric_part<m>(Xc.transpose() * Xc);
  }
  select_inverse(out.chain);  // now out.chain holds the band of T⁻¹

  const Mat<m, m>& P = out.corner;
  for (std::size_t k = 0; k < N; ++k) {
    const Mat<n, m> WP = W[k] * P;
    out.chain.diagonal[k] = symmetric_part<n>(out.chain.diagonal[k] + WP * W[k].transpose());
    if (k + 1 < N) out.chain.upper[k] += WP * W[k + 1].transpose();
    W[k] = -WP;  // W[k + 1] is still T⁻¹ C for the next step
  }
  check_output_finite(out.chain, kFunction);
  for (std::size_t k = 0; k < N; ++k) {
    if (!all_finite(out.border[k])) {
      fail_pd(kFunction, k, false, "the covariance overflowed (the information is too close to singular)");
    }
  }
  return out;
}

namespace {

using Mat6 = Mat<6, 6>;

// One forward elimination step of the segmented chain. Z = E + 6: the joint information `z` is
// ordered [e; r] with e the E eliminated variables and r = x_{k+1} = [δθ_{k+1}; δb_{s(k+1)}].
// `origin` holds, for every z entry, its diagonal before any elimination (for the cancellation
// test); returns Y_{k+1} and fills the conditional e = G r + ε, Cov ε = M⁻¹, and the origin of
// the new frontier.
template <int E>
Mat6 eliminate(const Mat<E + 6, E + 6>& z, const Mat<E + 6, 1>& origin, double tol, std::size_t k,
               Mat<E, 6>& G, Mat<E, E>& Minv, Mat<6, 1>& frontier_origin) {
  static constexpr const char* kFunction = "segmented_chain_covariance";
  const Mat<E, E> M = symmetric_part<E>(z.template topLeftCorner<E, E>());
  const Mat<E, E> X = checked_inverse_factor<E>(M, origin.template head<E>(), tol, kFunction, k, false);
  const Mat<E, 6> W = X * z.template topRightCorner<E, 6>();
  Minv = symmetric_part<E>(X.transpose() * X);
  G = -(X.transpose() * W);
  frontier_origin = origin.template tail<6>();
  return symmetric_part<6>(symmetric_part<6>(z.template bottomRightCorner<6, 6>()) - W.transpose() * W);
}

void validate_segmented(const SegmentedChainInformation& info, const BandedCovarianceOptions& options) {
  auto shape_error = [](const std::string& why) {
    throw BandedShapeError("segmented_chain_covariance: " + why);
  };
  if (!(options.pivot_tolerance >= 0.0 && options.pivot_tolerance < 1.0)) {
    shape_error("pivot_tolerance must lie in [0, 1)");
  }
  const std::size_t N = info.star.size();
  if (N == 0) shape_error("no epochs (N must be at least 1)");
  if (info.interval.size() != N - 1) {
    shape_error("expected " + std::to_string(N - 1) + " interval blocks for " + std::to_string(N) + " epochs, got " +
                std::to_string(info.interval.size()));
  }
  const std::vector<std::size_t>& sb = info.segment_begin;
  if (sb.empty() || sb.front() != 0) shape_error("segment_begin must start with epoch 0");
  for (std::size_t j = 1; j < sb.size(); ++j) {
    if (!(sb[j] > sb[j - 1] && sb[j] < N)) {
      shape_error("segment_begin must be strictly increasing and below N (entry " + std::to_string(j) + ")");
    }
  }
  if (info.walk.size() + 1 != sb.size()) {
    shape_error("expected " + std::to_string(sb.size() - 1) + " random-walk blocks for " +
                std::to_string(sb.size()) + " segments, got " + std::to_string(info.walk.size()));
  }
  for (std::size_t k = 0; k < N; ++k) {
    if (!all_finite(info.star[k])) shape_error("star block " + std::to_string(k) + " is not finite");
  }
  for (std::size_t k = 0; k + 1 < N; ++k) {
    if (!all_finite(info.interval[k])) shape_error("interval block " + std::to_string(k) + " is not finite");
  }
  for (std::size_t j = 0; j < info.walk.size(); ++j) {
    if (!all_finite(info.walk[j])) shape_error("random-walk block " + std::to_string(j) + " is not finite");
  }
  if (!all_finite(info.prior)) shape_error("prior block is not finite");
}

}  // namespace

namespace {

// The elimination of segmented_chain_covariance, with an optional right-hand side solved along:
// with the frontier's linear term h (6 × m), each step's h_r ← h_r + Gᵀ h_e (G = −M⁻¹ z_er) and
// its conditional mean M⁻¹ h_e kept in the rows of the state it eliminates; the backward pass
// then gives x_e = M⁻¹ h_e + G x_r. `rhs` null: exactly the covariance alone.
SegmentedChainCovariance segmented_chain_elimination(const SegmentedChainInformation& info,
                                                     const BandedCovarianceOptions& options, const Eigen::MatrixXd* rhs,
                                                     Eigen::MatrixXd* solution) {
  validate_segmented(info, options);
  const double tol = options.pivot_tolerance;
  const std::size_t N = info.star.size();
  // new_segment[k]: epoch k + 1 starts a segment (the step from k eliminates δθ_k and δb_{s(k)}).
  std::vector<char> new_segment(N, 0);
  for (std::size_t j = 1; j < info.segment_begin.size(); ++j) new_segment[info.segment_begin[j] - 1] = 1;

  SegmentedChainCovariance out;
  // During the forward pass out.marginal[k] holds M_k⁻¹ (top-left E×E) and out.cross[k] holds G_k
  // (top E rows); the backward pass overwrites both in place.
  out.marginal.assign(N, Mat6::Zero());
  out.cross.assign(N - 1, Mat6::Zero());

  Mat6 Y = Mat6::Zero();
  Y.topLeftCorner<3, 3>() = info.star[0];
  Y.bottomRightCorner<3, 3>() = info.prior;
  Mat<6, 1> origin = Y.diagonal();
  std::size_t segment = 0;
  // Right-hand side: X's rows of δθ_k and δb_j (3 each).
  const auto theta_row = [](std::size_t k) { return 3 * static_cast<Eigen::Index>(k); };
  const auto bias_row = [N](std::size_t j) { return 3 * static_cast<Eigen::Index>(N + j); };
  Eigen::MatrixXd h, h_next;  // the frontier's linear term (6 × m)
  if (rhs) {
    const Eigen::Index m = rhs->cols();
    solution->resize(rhs->rows(), m);
    h.resize(6, m);
    h.topRows<3>() = rhs->middleRows<3>(theta_row(0));
    h.bottomRows<3>() = rhs->middleRows<3>(bias_row(0));
    h_next.resize(6, m);
  }
  for (std::size_t k = 0; k + 1 < N; ++k) {
    const Mat<9, 9>& I = info.interval[k];  // (δθ_k, δθ_{k+1}, δb_{s(k)})
    if (!new_segment[k]) {
      // z = [δθ_k | δθ_{k+1}, δb_j]: the interval's own order.
      Mat<9, 9> z = I;
      z.topLeftCorner<3, 3>() += Y.topLeftCorner<3, 3>();
      z.block<3, 3>(0, 6) += Y.topRightCorner<3, 3>();
      z.block<3, 3>(6, 0) += Y.bottomLeftCorner<3, 3>();
      z.bottomRightCorner<3, 3>() += Y.bottomRightCorner<3, 3>();
      z.block<3, 3>(3, 3) += info.star[k + 1];
      Mat<9, 1> zo = z.diagonal();
      zo.head<3>() += origin.head<3>() - Y.diagonal().head<3>();
      zo.tail<3>() += origin.tail<3>() - Y.diagonal().tail<3>();
      Mat<3, 6> G;
      Mat<3, 3> Minv;
      Y = eliminate<3>(z, zo, tol, k, G, Minv, origin);
      out.cross[k].topRows<3>() = G;
      out.marginal[k].topLeftCorner<3, 3>() = Minv;
      if (rhs) {
        // e = δθ_k, r = (δθ_{k+1}, δb_j): h_e the frontier's attitude rows, h_r the new epoch's
        // right-hand side and the frontier's bias rows.
        solution->middleRows<3>(theta_row(k)).noalias() = Minv * h.topRows<3>();
        h_next.topRows<3>() = rhs->middleRows<3>(theta_row(k + 1));
        h_next.bottomRows<3>() = h.bottomRows<3>();
        h_next.noalias() += G.transpose() * h.topRows<3>();
        h.swap(h_next);
      }
    } else {
      // z = [δθ_k, δb_j | δθ_{k+1}, δb_{j+1}].
      Mat<12, 12> z = Mat<12, 12>::Zero();
      z.topLeftCorner<6, 6>() = Y;
      const int map[9] = {0, 1, 2, 6, 7, 8, 3, 4, 5};
      for (int a = 0; a < 9; ++a) {
        for (int b = 0; b < 9; ++b) z(map[a], map[b]) += I(a, b);
      }
      z.block<3, 3>(3, 3) += info.walk[segment].topLeftCorner<3, 3>();
      z.block<3, 3>(3, 9) += info.walk[segment].topRightCorner<3, 3>();
      z.block<3, 3>(9, 3) += info.walk[segment].bottomLeftCorner<3, 3>();
      z.block<3, 3>(9, 9) += info.walk[segment].bottomRightCorner<3, 3>();
      z.block<3, 3>(6, 6) += info.star[k + 1];
      Mat<12, 1> zo = z.diagonal();
      zo.head<6>() += origin - Y.diagonal();
      Mat<6, 6> G;
      Mat<6, 6> Minv;
      Y = eliminate<6>(z, zo, tol, k, G, Minv, origin);
      out.cross[k] = G;
      out.marginal[k] = Minv;
      if (rhs) {
        // e = (δθ_k, δb_j), the whole frontier; r = (δθ_{k+1}, δb_{j+1}), both new.
        h_next.noalias() = Minv * h;
        solution->middleRows<3>(theta_row(k)) = h_next.topRows<3>();
        solution->middleRows<3>(bias_row(segment)) = h_next.bottomRows<3>();
        h_next.topRows<3>() = rhs->middleRows<3>(theta_row(k + 1));
        h_next.bottomRows<3>() = rhs->middleRows<3>(bias_row(segment + 1));
        h_next.noalias() += G.transpose() * h;
        h.swap(h_next);
      }
      ++segment;
    }
  }
  {
    const Mat6 X = checked_inverse_factor<6>(Y, origin, tol, "segmented_chain_covariance", N - 1, false);
    out.marginal[N - 1] = symmetric_part<6>(X.transpose() * X);
    if (rhs) {
      h_next.noalias() = out.marginal[N - 1] * h;
      solution->middleRows<3>(theta_row(N - 1)) = h_next.topRows<3>();
      solution->middleRows<3>(bias_row(segment)) = h_next.bottomRows<3>();
    }
  }
  // x_r of the step being undone (the frontier after it: δθ_{k+1} and its segment's bias).
  Eigen::MatrixXd x_r;
  if (rhs) {
    x_r.resize(6, rhs->cols());
    x_r.topRows<3>() = solution->middleRows<3>(theta_row(N - 1));
    x_r.bottomRows<3>() = solution->middleRows<3>(bias_row(segment));
  }
  for (std::size_t k = N - 1; k-- > 0;) {
    const Mat6& S = out.marginal[k + 1];  // Σ_{k+1} = Cov(r)
    if (rhs) {
      // Before the covariance pass overwrites G (out.cross[k]).
      if (!new_segment[k]) {
        solution->middleRows<3>(theta_row(k)).noalias() += out.cross[k].topRows<3>() * x_r;
        x_r.topRows<3>() = solution->middleRows<3>(theta_row(k));  // the bias rows stay δb_j
      } else {
        --segment;
        h_next.topRows<3>() = solution->middleRows<3>(theta_row(k));
        h_next.bottomRows<3>() = solution->middleRows<3>(bias_row(segment));
        h_next.noalias() += out.cross[k] * x_r;
        solution->middleRows<3>(theta_row(k)) = h_next.topRows<3>();
        solution->middleRows<3>(bias_row(segment)) = h_next.bottomRows<3>();
        x_r = h_next;
      }
    }
    if (!new_segment[k]) {
      const Mat<3, 6> G = out.cross[k].topRows<3>();
      const Mat<3, 6> GS = G * S;                     // Cov(δθ_k, x_{k+1})
      const Mat<3, 3> cov_e = out.marginal[k].topLeftCorner<3, 3>() + GS * G.transpose();
      Mat6 P;
      P.topLeftCorner<3, 3>() = cov_e;
      P.topRightCorner<3, 3>() = GS.rightCols<3>();   // the bias is δb_{s(k+1)} = δb_{s(k)}
      P.bottomLeftCorner<3, 3>() = GS.rightCols<3>().transpose();
      P.bottomRightCorner<3, 3>() = S.bottomRightCorner<3, 3>();
      out.marginal[k] = symmetric_part<6>(P);
      out.cross[k].topRows<3>() = GS;
      out.cross[k].bottomRows<3>() = S.bottomRows<3>();
    } else {
      const Mat6 G = out.cross[k];
      const Mat6 GS = G * S;
      out.marginal[k] = symmetric_part<6>(out.marginal[k] + GS * G.transpose());
      out.cross[k] = GS;
    }
  }
  for (std::size_t k = 0; k < N; ++k) {
    if (!all_finite(out.marginal[k]) || (k + 1 < N && !all_finite(out.cross[k]))) {
      fail_pd("segmented_chain_covariance", k, false,
              "the covariance overflowed (the information is too close to singular)");
    }
  }
  if (rhs && !solution->allFinite()) {
    fail_pd("segmented_chain_covariance", N, false, "the solution overflowed (the information is too close to singular)");
  }
  return out;
}

}  // namespace

SegmentedChainCovariance segmented_chain_covariance(const SegmentedChainInformation& info,
                                                    const BandedCovarianceOptions& options) {
  return segmented_chain_elimination(info, options, nullptr, nullptr);
}

SegmentedChainCovariance segmented_chain_covariance(const SegmentedChainInformation& info, const Eigen::MatrixXd& rhs,
                                                    Eigen::MatrixXd& solution, const BandedCovarianceOptions& options) {
  const Eigen::Index rows = 3 * static_cast<Eigen::Index>(info.star.size() + info.segment_begin.size());
  if (rhs.rows() != rows) {
    throw BandedShapeError("segmented_chain_covariance: the right-hand side has " + std::to_string(rhs.rows()) +
                           " rows, expected 3 (N + M) = " + std::to_string(rows));
  }
  if (!rhs.allFinite()) throw BandedShapeError("segmented_chain_covariance: the right-hand side is not finite");
  return segmented_chain_elimination(info, options, &rhs, &solution);
}

#define HAMILTON_INSTANTIATE_BANDED(n)                                                            \
  template BlockTridiagonalCovariance<n> banded_marginal_covariance<n>(const BlockTridiagonal<n>&, \
                                                                       const BandedCovarianceOptions&);
#define HAMILTON_INSTANTIATE_ARROW(n, m)                                                       \
  template ArrowCovariance<n, m> arrow_marginal_covariance<n, m>(const ArrowInformation<n, m>&, \
                                                                 const BandedCovarianceOptions&);
HAMILTON_INSTANTIATE_BANDED(1)
HAMILTON_INSTANTIATE_BANDED(2)
HAMILTON_INSTANTIATE_BANDED(3)
HAMILTON_INSTANTIATE_BANDED(6)
HAMILTON_INSTANTIATE_ARROW(1, 1)
HAMILTON_INSTANTIATE_ARROW(1, 3)
HAMILTON_INSTANTIATE_ARROW(1, 6)
HAMILTON_INSTANTIATE_ARROW(2, 1)
HAMILTON_INSTANTIATE_ARROW(2, 3)
HAMILTON_INSTANTIATE_ARROW(2, 6)
HAMILTON_INSTANTIATE_ARROW(3, 1)
HAMILTON_INSTANTIATE_ARROW(3, 3)
HAMILTON_INSTANTIATE_ARROW(3, 6)
HAMILTON_INSTANTIATE_ARROW(6, 1)
HAMILTON_INSTANTIATE_ARROW(6, 3)
HAMILTON_INSTANTIATE_ARROW(6, 6)
#undef HAMILTON_INSTANTIATE_BANDED
#undef HAMILTON_INSTANTIATE_ARROW

}  // namespace hamilton::batch::detail
