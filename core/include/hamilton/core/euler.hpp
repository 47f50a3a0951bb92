// hamilton — Euler angles: all 12 axis sequences, both directions, and Euler-angle rates ↔ body
// rates (the deck's Tables E-1 and E-2, derived afresh here).
//
// Conventions (binding; see docs/conventions.md and quaternion.hpp):
//   * A sequence is named by its axes in the order applied (1 = x, 2 = y, 3 = z). For the sequence
//     i-j-k and angles (a1, a2, a3):
//         q_I_B = axis_rotation(i, a1) ⊗ axis_rotation(j, a2) ⊗ axis_rotation(k, a3),
//     with axis_rotation(n, a) = [sin(a/2) e_n, cos(a/2)]. Equivalently R_I_B = R_i(a1) R_j(a2) R_k(a3)
//     (active right-hand rotations), and the attitude matrix of Wertz (1978), Table E-1, is
//         A = R_B_I = A_k(a3) A_j(a2) A_i(a1),   A_n(a) = R_n(a)ᵀ.
//     For `321` (yaw ψ = a1 about z, pitch θ = a2 about y, roll φ = a3 about x) the first row of
//     A is [cθ cψ, cθ sψ, −sθ].
//   * Tait–Bryan sequences (three distinct axes: 123, 132, 213, 231, 312, 321) and proper Euler
//     sequences (first axis = third axis: 121, 131, 212, 232, 313, 323).
//   * Angles are in radians, in the order applied. to_euler() returns
//         a1, a3 ∈ (−π, π],   a2 ∈ [−π/2, π/2] (Tait–Bryan)  or  a2 ∈ [0, π] (proper Euler).
//     from_euler() accepts any finite angles.
//   * Body rate: omega_B is the angular velocity of B relative to I, in B components, with
//     q̇_I_B = ½ q_I_B ⊗ [omega_B, 0].
//
// Singularities (gimbal lock). The middle angle is singular at a2 = ±π/2 (Tait–Bryan) and at
// a2 = 0 or π (proper Euler): there the first and third axes coincide (up to sign) and only the
// combination a1 + s·a3 (s = ±1) is determined. At those points to_euler() sets a3 = 0 and puts the
// whole free angle into a1 (see to_euler() for the exact rule), and reports `singular`.
//
// Errors: non-finite angles, rates or quaternions, and a zero quaternion, throw QuaternionError; an
// EulerSequence value outside the 12 enumerators, or a negative or non-finite tolerance, throws
// std::invalid_argument. Nothing here returns NaN or infinity.
//
// References: J. R. Wertz (ed.), Spacecraft Attitude Determination and Control, 1978, App. E
// (Tables E-1, E-2); E. Bernardes and S. Viollet, "Quaternion to Euler angles conversion: a direct,
// general and computationally efficient method", PLoS ONE 17(11): e0276302, 2022 (the idea behind
// to_euler(): one code path for all 12 sequences, reducing Tait–Bryan to proper Euler by a fixed
// quarter turn about the middle axis; the formulas were re-derived for this library's conventions).
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>

#include <Eigen/Core>

#include <array>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

namespace hamilton {

/// The 12 Euler-angle sequences. The enumerator's value spells the axes in the order applied
/// (e.g. ZYX = 321: first about z, then about the new y, then about the newest x).
enum class EulerSequence : int {
  // Tait–Bryan (three distinct axes)
  XYZ = 123,
  XZY = 132,
  YXZ = 213,
  YZX = 231,
  ZXY = 312,
  ZYX = 321,
  // Proper Euler (first axis repeated last)
  XYX = 121,
  XZX = 131,
  YXY = 212,
  YZY = 232,
  ZXZ = 313,
  ZYZ = 323,
};

/// All 12 sequences, Tait–Bryan first.
inline constexpr std::array<EulerSequence, 12> kAllEulerSequences = {
    EulerSequence::XYZ, EulerSequence::XZY, EulerSequence::YXZ, EulerSequence::YZX,
    EulerSequence::ZXY, EulerSequence::ZYX, EulerSequence::XYX, EulerSequence::XZX,
    EulerSequence::YXY, EulerSequence::YZY, EulerSequence::ZXZ, EulerSequence::ZYZ,
};

/// True for the 12 enumerators, false for any other value cast to EulerSequence.
constexpr bool is_valid(EulerSequence seq) {
  for (EulerSequence s : kAllEulerSequences) {
    if (s == seq) return true;
  }
  return false;
}

/// The three axes in the order applied. Throws std::invalid_argument for an invalid value.
constexpr std::array<Axis, 3> euler_axes(EulerSequence seq) {
  if (!is_valid(seq)) throw std::invalid_argument("not one of the 12 Euler sequences");
  const int v = static_cast<int>(seq);
  return {static_cast<Axis>(v / 100), static_cast<Axis>((v / 10) % 10), static_cast<Axis>(v % 10)};
}

/// True for the six sequences with three distinct axes (singular at a2 = ±π/2).
constexpr bool is_tait_bryan(EulerSequence seq) {
  const std::array<Axis, 3> ax = euler_axes(seq);
  return ax[0] != ax[2];
}

/// True for the six sequences whose first and third axes are the same (singular at a2 = 0, π).
constexpr bool is_proper_euler(EulerSequence seq) { return !is_tait_bryan(seq); }

/// The sequence with these axes in the order applied, or std::nullopt if they do not form one of
/// the 12 (consecutive axes must differ).
std::optional<EulerSequence> euler_sequence_from_axes(Axis first, Axis second, Axis third);

/// Three digits in the order applied, e.g. "321". Throws std::invalid_argument for an invalid value.
std::string to_string(EulerSequence seq);

/// Parses "321" or "3-2-1" (digits 1–3, optionally separated by '-'). Returns std::nullopt for
/// anything else, including sequences with equal consecutive axes such as "331".
std::optional<EulerSequence> parse_euler_sequence(std::string_view text);

/// Three Euler angles [rad], in the order applied: a1 about the first axis of the sequence, etc.
struct EulerAngles {
  double a1 = 0.0;
  double a2 = 0.0;
  double a3 = 0.0;

  /// [a1, a2, a3].
  Eigen::Vector3d vector() const { return {a1, a2, a3}; }
  /// From [a1, a2, a3].
  static EulerAngles from_vector(const Eigen::Vector3d& v) { return {v[0], v[1], v[2]}; }
};

/// q_I_B = axis_rotation(i, a1) ⊗ axis_rotation(j, a2) ⊗ axis_rotation(k, a3) for the sequence
/// i-j-k. Any finite angles are accepted (no range restriction); non-finite angles throw
/// QuaternionError. The result is unit (normalized) and its sign is that of the product — it is
/// not canonicalized, so that it is a smooth function of the angles; apply canonical() for w ≥ 0.
Quaternion from_euler(EulerSequence seq, const EulerAngles& angles);

/// Default for to_euler()'s `singular_tol` [rad]: the middle angle is treated as singular when it
/// is within this of its singular value. The quaternion round trip error at a flagged rotation is
/// at most this (see to_euler()); exact singular angles passed through from_euler() land within a
/// few 1e-16 of the singular value, so they are flagged.
inline constexpr double kEulerSingularTolerance = 1e-12;

/// Result of to_euler(): the angles and whether the rotation is at (within the tolerance of) the
/// gimbal-lock singularity of the sequence.
struct EulerDecomposition {
  EulerAngles angles;
  bool singular = false;
};

/// Euler angles of q_I_B for the sequence: angles in the documented ranges
/// (a1, a3 ∈ (−π, π]; a2 ∈ [−π/2, π/2] Tait–Bryan, [0, π] proper) such that
/// from_euler(seq, angles) is the same rotation as q_I_B. Away from gimbal lock they are unique;
/// at it, the convention below picks one.
///
/// q_I_B need not be exactly unit (it is normalized first); q and −q give identical angles.
/// A zero or non-finite q, or one whose squared norm overflows, throws QuaternionError; a
/// negative or non-finite tolerance throws std::invalid_argument.
///
/// Method: every sequence is reduced to a proper Euler sequence (Tait–Bryan by right-multiplying
/// with a quarter turn about the middle axis), whose quaternion components factor as
/// cos(β/2)·[cos σ, sin σ] and sin(β/2)·[cos δ, sin δ] with σ = (a1 + a3')/2, δ = (a1 − a3')/2,
/// where β and a3' are the middle and third angles of that proper sequence (β = a2, a3' = a3 for
/// proper; β = a2 + π/2, a3' = −ε a3 for Tait–Bryan, ε as below).
/// All three angles then come from atan2 of well-conditioned pairs — no asin/acos — so they are
/// accurate to a few 1e-16 rad everywhere, including next to the singularity; the Tait–Bryan a2
/// is moreover accurate relative to itself when small (tiny rotations). Near the identity a
/// proper sequence is itself near-singular: its a1 and a3 are then large and nearly cancel.
/// w = −0.0 gives the same angles as w = +0.0, and no returned angle is −0.0.
///
/// Singular convention: when the middle angle is within `singular_tol` of a singular value, it
/// is set exactly to that value (±π/2 Tait–Bryan; 0 or π proper), a3 = 0, a1 carries the free
/// angle, and `singular` is true. The free angle is the combination a1 + s·a3 that the rotation
/// determines, with s = e_i · (R_j(a2) e_k) = ±1 (first axis vs the third axis carried by the middle
/// rotation): s = +1 for proper at a2 = 0 and −1 at a2 = π; for Tait–Bryan s = +ε at a2 = +π/2
/// and −ε at a2 = −π/2, where ε = +1 for the cyclic orders (123, 231, 312) and −1 otherwise
/// (e.g. 321 at +90° pitch gives a1 = ψ − φ, at −90° a1 = ψ + φ). The quaternion round-trip
/// error of a flagged rotation equals its distance from the singular middle angle, so it is at
/// most `singular_tol`; unflagged rotations round-trip to a few ulps.
EulerDecomposition to_euler(EulerSequence seq, const Quaternion& q_I_B, double singular_tol = kEulerSingularTolerance);

/// The matrix M(a2, a3) with omega_B = M · [ȧ1, ȧ2, ȧ3] (the inverse of Wertz Table E-2). For the
/// axes i-j-k in the order applied (k = i for proper sequences), column 3 is e_k, column 2 is
/// A_k(a3) e_j, column 1 is A_k(a3) A_j(a2) e_i: each Euler rate about its own axis, in B.
/// Always defined; det M = ±cos a2 (Tait–Bryan) or ±sin a2 (proper), so it is singular exactly
/// at gimbal lock. a1 does not enter. Non-finite angles throw QuaternionError.
Eigen::Matrix3d euler_rate_matrix(EulerSequence seq, const EulerAngles& angles);

/// omega_B [rad/s] from the Euler angles [rad] and their rates [rad/s]. Always defined.
/// Non-finite input throws QuaternionError.
Eigen::Vector3d body_rates_from_euler_rates(EulerSequence seq, const EulerAngles& angles,
                                            const Eigen::Vector3d& euler_rates);

/// Default for euler_rates_from_body_rates()'s `singular_tol`: the threshold on |cos a2|
/// (Tait–Bryan) or |sin a2| (proper). At 1e-9 the rates are still accurate to about 1e-7 relative
/// for angles known to machine precision.
inline constexpr double kEulerRateSingularTolerance = 1e-9;

/// [ȧ1, ȧ2, ȧ3] [rad/s] from the Euler angles [rad] and omega_B [rad/s] (Wertz Table E-2).
/// Returns std::nullopt at the singularity, i.e. when |cos a2| ≤ singular_tol (Tait–Bryan) or
/// |sin a2| ≤ singular_tol (proper), and also if the rates would overflow; otherwise the finite
/// inverse of body_rates_from_euler_rates(). Never returns inf or NaN. Non-finite input throws
/// QuaternionError; a negative or non-finite tolerance throws std::invalid_argument.
std::optional<Eigen::Vector3d> euler_rates_from_body_rates(EulerSequence seq, const EulerAngles& angles,
                                                           const Eigen::Vector3d& omega_B,
                                                           double singular_tol = kEulerRateSingularTolerance);

}  // namespace hamilton
