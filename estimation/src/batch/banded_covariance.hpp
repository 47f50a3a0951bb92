// hamilton — marginal covariances of a block-tridiagonal (optionally arrow-shaped) information
// matrix in O(N) time and memory, by "selected inversion": only the blocks of Λ⁻¹ inside the
// band of Λ are formed, never the dense N·n × N·n inverse. The derivation (block LDLᵀ forward
// pass, Takahashi's identity and the backward recursion, the arrow variant by the Schur complement
// of the chain) and the reasons for the numerical choices are in docs/batch.md, "The O(N)
// covariance: derivations".
//
// Where this is used: the batch solver's Gauss–Newton information Λ = JᵀJ at the solution, with
// one state block per star-exposure epoch k = 0…N−1 in epoch order.
//   * Random-walk bias: x_k = [δθ_k; δb_k] ∈ ℝ⁶ (δθ in the body frame, full angle [rad], bias error
//     [rad/s]; the error state of docs/conventions.md). Gyro-interval residuals couple (k, k+1),
//     star residuals touch one k, so Λ is block-tridiagonal with 6×6 blocks.
//   * Constant bias: x_k = δθ_k ∈ ℝ³ plus one global bias block c = δb ∈ ℝ³. Every gyro residual
//     also touches c, so Λ is block-tridiagonal plus a dense border ("arrow" shape).
// The covariance blocks returned are those of Λ⁻¹ in the same units and ordering as the state,
// so their square-rooted diagonals are the 1σ of attitude [rad] and bias [rad/s] at every epoch.
// This header knows nothing about Ceres: the caller assembles the blocks of Λ.
//
// Notation (block indices, each block n×n unless said otherwise):
//   Λ_{k,k}   = D_k                  k = 0…N−1    (symmetric)
//   Λ_{k,k+1} = B_k,  Λ_{k+1,k} = B_kᵀ  k = 0…N−2
//   all other Λ_{j,k} = 0.
// Arrow variant, state ordered [x_0 … x_{N−1}, c], c ∈ ℝᵐ:
//   Λ = [[T, C], [Cᵀ, A]],  T block-tridiagonal as above, C = [C_0; …; C_{N−1}] (C_k: n×m),
//   A: m×m symmetric.
//
// Cost: O(N n³) time for the chain, O(N (n³ + n² m + n m²) + m³) for the arrow; memory O(N n²)
// (plus O(N n m) for the arrow): the inputs and the outputs.
//
// Pivots and accuracy: only the symmetric parts of D_k and A are used. Every pivot (the
// information S_k of x_k given epochs 0…k, and the border's Schur complement) is factored by
// Cholesky after scaling to unit diagonal. A pivot is rejected as not positive definite
// (NotPositiveDefiniteError) when (a) a diagonal entry is not positive, (b) a diagonal entry of
// S_k is below `pivot_tolerance` times the same entry of D_k (the elimination cancelled all but
// the last few digits), (c) the Cholesky factorization fails, or (d) its reciprocal condition
// estimate is below `pivot_tolerance`. Each output block is symmetrized. The achievable accuracy
// is that of any Cholesky-based inverse: roughly eps × cond(Λ) relative (in units of
// sqrt(Σ_ii Σ_jj)), cond taken after diagonal scaling.
#pragma once

#include <Eigen/Core>

#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

namespace hamilton::batch::detail {

/// A symmetric positive-definite block-tridiagonal matrix Λ with N diagonal blocks of size n.
/// Invariants expected by the functions below: diagonal.size() = N ≥ 1,
/// upper.size() = N − 1 (empty when N = 1), every entry finite.
template <int n>
struct BlockTridiagonal {
  using Block = Eigen::Matrix<double, n, n>;
  std::vector<Block> diagonal;  ///< D_k = Λ_{k,k}; only its symmetric part (D_k + D_kᵀ)/2 is used
  std::vector<Block> upper;     ///< B_k = Λ_{k,k+1} (row block k, column block k+1); Λ_{k+1,k} = B_kᵀ
};

/// The blocks of Σ = Λ⁻¹ inside the band of a BlockTridiagonal Λ.
template <int n>
struct BlockTridiagonalCovariance {
  using Block = Eigen::Matrix<double, n, n>;
  std::vector<Block> diagonal;  ///< Σ_{k,k}, k = 0…N−1: marginal covariance of x_k (symmetric)
  std::vector<Block> upper;     ///< Σ_{k,k+1}, k = 0…N−2: cross-covariance of x_k and x_{k+1}
};

/// An arrow-shaped SPD matrix: a block-tridiagonal part over the epochs plus a dense border block c
/// of size m that couples to every epoch, in the state order [x_0 … x_{N−1}, c]:
///   Λ = [[T, C], [Cᵀ, A]].
/// Invariants expected: border.size() = chain.diagonal.size() = N ≥ 1, every entry finite.
template <int n, int m>
struct ArrowInformation {
  BlockTridiagonal<n> chain;                          ///< T
  std::vector<Eigen::Matrix<double, n, m>> border;    ///< C_k = Λ_{k,c} (n×m), k = 0…N−1
  Eigen::Matrix<double, m, m> corner;                 ///< A = Λ_{c,c}; only its symmetric part is used
};

/// The blocks of Σ = Λ⁻¹ for an ArrowInformation Λ: the band over the epochs, every epoch's
/// cross-covariance with the border block, and the border block's own covariance.
template <int n, int m>
struct ArrowCovariance {
  BlockTridiagonalCovariance<n> chain;               ///< Σ_{k,k} and Σ_{k,k+1}
  std::vector<Eigen::Matrix<double, n, m>> border;   ///< Σ_{k,c}, k = 0…N−1
  Eigen::Matrix<double, m, m> corner;                ///< Σ_{c,c} (symmetric)
};

/// Tuning of the positive-definiteness test applied to every pivot (criteria at the top of this header).
struct BandedCovarianceOptions {
  /// A pivot whose (unit-diagonal-scaled) reciprocal condition estimate, or whose diagonal relative
  /// to the diagonal of Λ it came from, falls below this is reported as not positive definite.
  /// Must lie in [0, 1). The default, 1000 × machine epsilon, accepts anything whose inverse still
  /// has about three significant digits.
  double pivot_tolerance = 2.220446049250313e-13;
};

/// Thrown when the blocks have inconsistent sizes, contain a non-finite entry, or the options are
/// out of range.
class BandedShapeError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// Thrown when Λ is not (numerically) positive definite. block() is the epoch index k whose pivot
/// failed (the first epoch k for which the leading principal sub-matrix over epochs 0…k is found
/// not positive definite), or, when in_border() is true, the border's Schur complement failed (the
/// epochs are positive definite, but the full arrow matrix is not); then block() = N.
class NotPositiveDefiniteError : public std::domain_error {
 public:
  NotPositiveDefiniteError(const std::string& what, std::size_t block, bool in_border)
      : std::domain_error(what), block_(block), in_border_(in_border) {}
  std::size_t block() const noexcept { return block_; }
  bool in_border() const noexcept { return in_border_; }

 private:
  std::size_t block_;
  bool in_border_;
};

/// The diagonal and first off-diagonal blocks of Λ⁻¹ for a block-tridiagonal SPD Λ, in O(N n³)
/// time and O(N n²) memory. Throws BandedShapeError on malformed input and
/// NotPositiveDefiniteError (a std::domain_error) carrying the epoch index if a pivot fails.
/// Instantiated for n ∈ {1, 2, 3, 6}.
template <int n>
BlockTridiagonalCovariance<n> banded_marginal_covariance(const BlockTridiagonal<n>& information,
                                                         const BandedCovarianceOptions& options = {});

/// The same for an arrow-shaped Λ (block-tridiagonal plus a dense border of size m), exactly, in
/// O(N (n³ + n² m + n m²) + m³) time and O(N (n² + n m)) memory. Same errors as above; a failure of
/// the border's Schur complement is reported with in_border() = true.
/// Instantiated for (n, m) ∈ {1, 2, 3, 6} × {1, 3, 6}.
template <int n, int m>
ArrowCovariance<n, m> arrow_marginal_covariance(const ArrowInformation<n, m>& information,
                                                const BandedCovarianceOptions& options = {});

/// The 1σ of every component of x_k: the square roots of the diagonals of the Σ_{k,k} blocks
/// (units of the state: rad for δθ, rad/s for δb). Precondition: the blocks are covariances
/// (non-negative diagonals), as returned above.
template <int n>
std::vector<Eigen::Matrix<double, n, 1>> standard_deviations(
    const std::vector<Eigen::Matrix<double, n, n>>& covariance_blocks) {
  std::vector<Eigen::Matrix<double, n, 1>> sigma;
  sigma.reserve(covariance_blocks.size());
  for (const auto& block : covariance_blocks) sigma.push_back(block.diagonal().cwiseSqrt());
  return sigma;
}

}  // namespace hamilton::batch::detail
