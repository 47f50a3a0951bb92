// hamilton — static attitude determination from simultaneous vector pairs (Wahba's problem), with
// the attitude covariance in the estimators' error state. The derivations (why the eigenvector of
// K is q_I_B as stored, the covariance and why it is evaluated at the estimate, the thresholds of
// the degeneracy and uniqueness tests) and the references are in docs/estimators.md, sections
// "Static attitude determination (Wahba's problem)" and "Static solvers: derivations".
//
// Conventions (docs/conventions.md):
//   * Measurement model: b_B = transform(q_I_B, r_I) + noise, i.e. b = A r with Wertz's attitude
//     matrix A = R_B_I = to_rotation_matrix(q_I_B)ᵀ. The noise is a small rotation of the true
//     direction in its tangent plane, 1σ = sigma [rad] about each of the two axes ⊥ b (Shuster &
//     Oh's "QUEST measurement model").
//   * Wahba's loss, the weights aᵢ = σᵢ⁻²:  L(A) = ½ Σ aᵢ |bᵢ − A rᵢ|²  (dimensionless; for
//     the model above 2 L(Â) is approximately χ² with 2n − 3 degrees of freedom).
//   * Error state as in every estimator: q_true = q_est ⊗ Exp(δθ), δθ in the body frame B, full
//     angle [rad]. P_dtheta = E[δθ δθᵀ] [rad²], body frame.
//   * With B = Σ aᵢ bᵢ rᵢᵀ, σ = tr B, S = B + Bᵀ and z = Σ aᵢ bᵢ × rᵢ, Davenport's matrix is
//     K = [[S − σI, z], [zᵀ, σ]] in the storage order [x, y, z, w]; its eigenvector for the
//     largest eigenvalue is q_I_B itself (no conjugation, no reordering; test_wahba.cpp pins this
//     with known rotations).
//   * The covariance of the optimal solvers (QUEST, q-method, SVD, ESOQ2) and of
//     wahba_covariance() is P = (Σ aᵢ (I − b̂ᵢ b̂ᵢᵀ))⁻¹ at the ESTIMATED body directions
//     b̂ᵢ = transform(q̂_I_B, rᵢ): the Cramér–Rao bound, to first order in σ.
//
// Input handling, the same for every function here:
//   * Only directions matter: b_B and r_I are normalized here (any finite non-zero length is
//     accepted). Zero, non-finite or overflowing vectors throw WahbaError.
//   * sigma must be finite and > 0, otherwise WahbaError. NaN anywhere throws WahbaError.
//   * Weights only matter relative to each other: they are scaled by σ_min² internally, so the
//     attitude does not change with a common factor on every σ and nothing overflows.
//   * Degenerate geometry throws WahbaError: fewer than two pairs, or directions that do not fix
//     all three axes. The test is on the directions alone (weights play no part), separately for
//     the measured b and the reference r: with G = Σ (I − vᵢ vᵢᵀ) over the n unit directions,
//         λ_min(G) < kWahbaMinRcond · λ_max(G),   kWahbaMinRcond = 1e-10   → degenerate.
//     Two directions must be separated (and not antiparallel) by more than about 2e-5 rad ≈ 4″.
//   * A numerically non-unique optimum throws WahbaError: with s₁ ≥ s₂ ≥ s₃ the singular values
//     of B and d = det U det V, when s₂ + d s₃ ≤ 1000 ε (s₁ + s₂) (weights spanning too many
//     decades, or grossly inconsistent pairs). Above that, the solvers' rounding error about the
//     weakest axis is at most about 6 ε (s₁ + s₂)/(s₂ + d s₃) rad. TRIAD uses no weights and
//     skips this test.
//   * Every solution is returned with the canonical sign (w ≥ 0, see canonical()).
//
// Complexity: O(n) time and memory in the number of pairs n for QUEST, the q-method, SVD, ESOQ2
// and wahba_covariance() (plus fixed 3×3 and 4×4 work); TRIAD sorts the pairs by σ
// (O(n log n)) and then searches the first usable pair (O(n²) in the worst case).
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/Core>

#include <span>
#include <stdexcept>
#include <vector>

namespace hamilton {

/// Smallest accepted λ_min/λ_max of Σ (I − vᵢvᵢᵀ) over the measured, and over the reference,
/// directions (unweighted; see the header comment).
inline constexpr double kWahbaMinRcond = 1e-10;

/// One vector pair: unit measured direction in the body frame and unit reference direction in I,
/// with the 1σ per-axis measurement noise [rad]. Model: b_B = transform(q_I_B, r_I) + noise ⊥ b.
/// Non-unit directions are normalized by the solvers; sigma must be finite and > 0.
struct VectorPair {
  Eigen::Vector3d b_B;  ///< measured direction, body frame
  Eigen::Vector3d r_I;  ///< reference (catalog) direction, inertial frame
  double sigma;         ///< 1σ per tangent axis [rad]; weight aᵢ = σᵢ⁻²
};

/// Result of a static solver: attitude, covariance of δθ in the body frame [rad²], Wahba loss.
struct WahbaSolution {
  Quaternion q_I_B;          ///< canonical sign (w ≥ 0)
  Eigen::Matrix3d P_dtheta;  ///< E[δθ δθᵀ], q_true = q_I_B ⊗ Exp(δθ); symmetric positive definite
  double loss;               ///< ½ Σ σᵢ⁻² |bᵢ − transform(q_I_B, rᵢ)|² over ALL given pairs (≥ 0;
                             ///< +∞ only if a residual exceeds its σ by ~1e154)
};

/// Bad input or degenerate geometry (see the header comment for the exact rules).
class WahbaError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// TRIAD (Black 1964; covariance from Shuster & Oh 1981). Uses two pairs only:
/// pairs are ranked by sigma, ties by position in `pairs` (earlier first); the pair (i, j), i
/// before j in that ranking, is the first one in lexicographic order whose two measured and two
/// reference directions pass the degeneracy test. Pair i is the anchor: transform(q_I_B, r_i) = b_i exactly, and the plane of
/// (b_i, b_j) is matched. Not optimal for Wahba's loss unless the data are exact (or σ_i/σ_j → 0).
/// P_dtheta is TRIAD's own first-order covariance (Shuster & Oh), with b̂ = transform(q̂, r):
///   P = σᵢ² I + |b̂ᵢ × b̂ⱼ|⁻² [ (σⱼ² − σᵢ²) b̂ᵢ b̂ᵢᵀ + σᵢ² (b̂ᵢ·b̂ⱼ)(b̂ᵢ b̂ⱼᵀ + b̂ⱼ b̂ᵢᵀ) ],
/// which is never smaller than the optimal two-pair covariance. `loss` is over all given pairs.
WahbaSolution triad(std::span<const VectorPair> pairs);

/// Shuster's QUEST: λ_max of K by Newton's method on its characteristic polynomial from
/// λ₀ = Σ aᵢ (the value from an LU determinant of λI − K, the slope from Shuster's coefficients),
/// then the eigenvector from the adjugate [adj(ρI − S) z, det(ρI − S)], ρ = λ + σ (Shuster & Oh),
/// without any eigen-decomposition. Valid for every attitude: when |w| would fall below ½ the
/// reference frame is first turned by 180° about x, y or z (the method of sequential rotations),
/// and the turn is undone. Why the value is not taken from the coefficients, and how the turn is
/// chosen: docs/estimators.md, "Static attitude determination (Wahba's problem)".
WahbaSolution quest(std::span<const VectorPair> pairs);

/// Davenport's q-method: the eigenvector of K for its largest eigenvalue (symmetric eigensolver).
/// Robust for every attitude; the reference solution of the tests.
WahbaSolution davenport_q(std::span<const VectorPair> pairs);

/// Markley's SVD method: B = U Σ Vᵀ, A = U diag(1, 1, det U det V) Vᵀ, q_I_B from Aᵀ = R_I_B.
/// Does not use the K matrix, so it also checks the quaternion mapping of the others.
WahbaSolution svd_method(std::span<const VectorPair> pairs);

/// Mortari's ESOQ2: λ_max as in QUEST, then the rotation axis as the null vector of the 3×3
/// M = (λ − σ)((λ + σ)I − S) − z zᵀ (largest cross product of two rows) and the angle from
/// q ∝ [(λ − σ) e, zᵀe]. That form loses precision near a ZERO rotation, so the reference frame
/// is first turned by 180° about the axis (none, x, y, z) that maximizes λ − σ in the new frame.
WahbaSolution esoq2(std::span<const VectorPair> pairs);

/// P = (Σ σᵢ⁻² (I − b̂ᵢ b̂ᵢᵀ))⁻¹ [rad²] in the body frame, b̂ᵢ = transform(q_I_B, r̂ᵢ) (the
/// estimated body directions; see the header comment). The b_B of the pairs are not used, but all
/// inputs are validated. Throws WahbaError for bad input, for degenerate reference directions
/// (one vector, collinear vectors: the b̂ have the geometry of the r) and for a weighted information
/// whose square root [√aᵢ [b̂ᵢ]×] has a condition number above 1/(1000 ε) (P is computed from it,
/// to relative accuracy ~ε·that condition). q_I_B must be finite and
/// non-zero (it is normalized).
Eigen::Matrix3d wahba_covariance(std::span<const VectorPair> pairs, const Quaternion& q_I_B);

/// The vector pairs of one exposure of one tracker: b_B = rotate(tracker.q_B_S, star.b_S),
/// r_I = star.r_I, sigma = star.sigma, or tracker.sigma where star.sigma is 0 ("not given").
/// No validation here (the solvers validate; a negative or NaN star sigma is kept and rejected there). Precondition: tracker.q_B_S unit.
std::vector<VectorPair> vector_pairs(const StarExposure& exposure, const StarTracker& tracker);

/// The pairs of several simultaneous exposures (e.g. several tracker heads at one time),
/// concatenated in order; exposure.tracker indexes `trackers`. Throws WahbaError for an index out
/// of range. Does not check that the times agree.
std::vector<VectorPair> vector_pairs(std::span<const StarExposure> exposures, std::span<const StarTracker> trackers);

}  // namespace hamilton
