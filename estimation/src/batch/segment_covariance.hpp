// hamilton — marginal covariances of the batch solver's information matrix when one gyro-bias
// block is shared by a segment of consecutive epochs (BatchOptions::bias_segment_seconds), in O(N)
// time and memory.
//
// The state (units and conventions of docs/conventions.md): an attitude error δθ_k ∈ ℝ³ (body
// frame, full angle [rad]) per epoch k = 0…N−1, and a bias error δb_j ∈ ℝ³ [rad/s] per segment
// j = 0…M−1. Segment j holds the epochs [begin_j, begin_{j+1}) (begin_0 = 0, begin_M = N); epoch k
// lies in segment s(k). The factors (whitened Gauss–Newton information blocks, each symmetric PSD):
//   * star information on δθ_k alone (3×3);
//   * one gyro interval per k = 0…N−2 on (δθ_k, δθ_{k+1}, δb_{s(k)}) (9×9, in that order): the
//     interval from epoch k to k+1 uses the bias of the segment of its START epoch;
//   * one bias random walk per j = 0…M−2 on (δb_j, δb_{j+1}) (6×6, in that order);
//   * a prior on δb_0 (3×3).
// With one segment per epoch this is the block-tridiagonal case of banded_covariance.hpp, with one
// segment the arrow case; in between, neither shape applies: a bias block couples every attitude
// of its segment, and ordering by time gives a band as wide as a segment.
//
// Algorithm: Gaussian elimination along time, keeping only the "frontier" x_k = [δθ_k; δb_{s(k)}]
// (6), which separates the past from the future: the information form of the Rauch–Tung–Striebel
// smoother for a chain in which the bias is constant inside a segment. The forward and backward
// recursions are derived in docs/batch.md, "The O(N) covariance: derivations". Pivots are factored
// and tested as in banded_covariance.hpp (BandedCovarianceOptions::pivot_tolerance).
// Cost O(N) with 9×9 and 12×12 dense blocks; memory O(N): the inputs, the outputs and one 6×6
// G_k and M_k⁻¹ per epoch.
#pragma once

#include "batch/banded_covariance.hpp"

#include <Eigen/Core>

#include <cstddef>
#include <vector>

namespace hamilton::batch::detail {

/// The information of the segmented-bias chain described at the top of this header.
/// Invariants expected (BandedShapeError otherwise): N = star.size() ≥ 1; interval.size() = N − 1;
/// segment_begin strictly increasing, segment_begin[0] = 0, last entry < N (M = size ≥ 1);
/// walk.size() = M − 1; every entry finite.
struct SegmentedChainInformation {
  std::vector<Eigen::Matrix3d> star;                  ///< information on δθ_k, k = 0…N−1
  std::vector<Eigen::Matrix<double, 9, 9>> interval;  ///< on (δθ_k, δθ_{k+1}, δb_{s(k)}), k = 0…N−2
  std::vector<std::size_t> segment_begin;             ///< first epoch of each segment
  std::vector<Eigen::Matrix<double, 6, 6>> walk;      ///< on (δb_j, δb_{j+1}), j = 0…M−2
  Eigen::Matrix3d prior = Eigen::Matrix3d::Zero();    ///< information on δb_0
};

/// Blocks of Σ = Λ⁻¹ for the frontier states x_k = [δθ_k; δb_{s(k)}].
struct SegmentedChainCovariance {
  std::vector<Eigen::Matrix<double, 6, 6>> marginal;  ///< Cov(x_k), k = 0…N−1 (symmetric)
  std::vector<Eigen::Matrix<double, 6, 6>> cross;     ///< Cov(x_k, x_{k+1}), k = 0…N−2
};

/// The marginal and neighbouring cross covariances of the segmented-bias chain, exactly, in O(N).
/// Throws BandedShapeError on malformed input and NotPositiveDefiniteError with the epoch index of
/// the failed pivot (in_border() = false) when Λ is not numerically positive definite.
SegmentedChainCovariance segmented_chain_covariance(const SegmentedChainInformation& information,
                                                    const BandedCovarianceOptions& options = {});

/// The same, and besides the solution X = T⁻¹ R of T X = R for a right-hand side R of any number
/// of columns, T the information above, from the same elimination (no second factorization). R
/// and X have 3 (N + M) rows in the order [δθ_0 … δθ_{N−1}, δb_0 … δb_{M−1}] (3 each); X is
/// resized to R's shape. The covariance returned is bit for bit that of the overload above. Used
/// for the batch's calibration border (solver_window.cpp). Throws as above, and BandedShapeError
/// when R has the wrong number of rows or a non-finite entry.
SegmentedChainCovariance segmented_chain_covariance(const SegmentedChainInformation& information,
                                                    const Eigen::MatrixXd& rhs, Eigen::MatrixXd& solution,
                                                    const BandedCovarianceOptions& options = {});

}  // namespace hamilton::batch::detail
