#include <hamilton/estimation/fault_monitor.hpp>

#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/chi_square.hpp>
#include <hamilton/estimation/models.hpp>
#include <hamilton/estimation/wahba.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <array>
#include <deque>
#include <limits>
#include <span>
#include <string>
#include <utility>

namespace hamilton {

const char* to_string(FaultKind kind) {
  switch (kind) {
    case FaultKind::initialization_unconfirmed: return "initialization unconfirmed";
    case FaultKind::tracker_catalog_echo: return "tracker catalog echo";
    case FaultKind::tracker_frozen: return "tracker frozen";
    case FaultKind::tracker_time_shift: return "tracker time shift";
    case FaultKind::tracker_inconsistent: return "tracker inconsistent";
    case FaultKind::tracker_isolated: return "tracker isolated";
    case FaultKind::gyro_star_disagreement: return "gyro star disagreement";
    case FaultKind::gyro_saturation: return "gyro saturation";
    case FaultKind::gyro_spike: return "gyro spike";
    case FaultKind::gyro_step: return "gyro step";
  }
  return "?";
}

bool any_untrustworthy(const std::vector<FaultEvent>& events) {
  return std::any_of(events.begin(), events.end(), [](const FaultEvent& e) { return e.untrustworthy; });
}

namespace {

constexpr double kUnitTolerance = 1e-6;
constexpr std::size_t kMaxHeld = std::size_t{1} << 20;  // items held before confirmation
constexpr double kMinSeparation = 0.017453292519943295;  // 1°, as the MEKF's QUEST
constexpr double kStarRateMaxGap = 10.0;                 // [s] star-derived rates over longer gaps alias

bool unit(const Eigen::Vector3d& v) { return v.allFinite() && std::abs(v.norm() - 1.0) <= kUnitTolerance; }

// dᵀ S⁻¹ d, +∞ when S is not positive definite.
double mahalanobis2(const Eigen::Vector3d& d, const Eigen::Matrix3d& S) {
  const Eigen::LLT<Eigen::Matrix3d> llt(0.5 * (S + S.transpose()));
  if (llt.info() != Eigen::Success) return std::numeric_limits<double>::infinity();
  return d.dot(llt.solve(d));
}

// ---------------------------------------------------------------------------------------------
// QUEST for the screen, bit for bit hamilton::quest() (wahba.cpp) on the screen's pairs, without
// its allocations and without the work whose result the screen never reads:
//   * the two geometry tests (λ_min/λ_max of Σ (I − vᵢvᵢᵀ) ≥ kWahbaMinRcond, a 3×3 symmetric
//     eigensolver each) and the uniqueness test (a 3×3 SVD of the profile matrix) are decisions
//     only. A cheap bound proves each of them passes, with margins many times the rounding of
//     the eigensolver and the SVD (derivations at geometry_surely_fine, unique_surely_fine);
//     when a bound cannot prove it, hamilton::quest() itself decides (and computes everything);
//   * the loss (WahbaSolution::loss) is not computed: the screen does not read it;
//   * the covariance is the same JacobiSVD<MatrixXd> of the same J, one solver object per J size
//     (and thread) kept from exposure to exposure (compute() on an allocated object of the same
//     size does not allocate; its arithmetic is that of a fresh object), and it is computed only
//     when read (Solution::P(); Solution::surely_passes proves a clean exposure's χ² test without it).
// The remaining steps (normalization with hypot, weights, profile matrix, λ_max by Newton, the
// adjugate vector and the frame turns) are wahba.cpp's expressions on the same Eigen types.
// ---------------------------------------------------------------------------------------------

constexpr std::size_t kFastQuestMaxPairs = 64;

// The bounds' margins (relative to the matrix scale); the rounding they cover is ~1e-13 at most.
constexpr double kBoundMargin = 1e-11;

// Computed G (as wahba.cpp's direction_rcond forms it) → proves its computed eigenvalue ratio
// λ̂_min/λ̂_max ≥ kWahbaMinRcond. For PSD G with λ₁ ≥ λ₂ ≥ λ₃: det = λ₁λ₂λ₃, κ (sum of the
// principal 2×2 minors) ≥ λ₁λ₂ and tr ≥ λ₁, so λ₃/λ₁ ≥ det/(κ tr). With det (cofactors) off by
// at most ~36ε tr³ and the eigensolver's eigenvalues off by ≤ ~100ε tr (backward stable), the
// condition det ≥ 4 rcond κ tr + 1e-12 tr³ leaves λ̂₃/λ̂₁ ≥ 4 rcond + 2.9e-12 > rcond.
bool geometry_surely_fine(const Eigen::Matrix3d& G) {
  const double tr = G.trace();
  if (!(tr > 0.0)) return false;
  const double kappa = G(1, 1) * G(2, 2) - G(1, 2) * G(2, 1) + G(0, 0) * G(2, 2) - G(0, 2) * G(2, 0) +
                       G(0, 0) * G(1, 1) - G(0, 1) * G(1, 0);
  const double det = G.determinant();
  return det >= 4.0 * kWahbaMinRcond * kappa * tr + 1e-12 * tr * tr * tr;
}

Eigen::Matrix3d direction_gram(const Eigen::Vector3d* v, std::size_t n) {
  Eigen::Matrix3d G = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) G += Eigen::Matrix3d::Identity() - v[i] * v[i].transpose();
  return G;
}

// Profile matrix B (scaled, Σaᵢ = 1) → proves wahba.cpp's require_unique passes:
// ŝ₂ + d̂ ŝ₃ > 1e3 ε (ŝ₁ + ŝ₂) for the singular values ŝ (descending) and d̂ = sign(det Û det V̂)
// of its JacobiSVD. The SVD is backward stable: ŝᵢ are within c ε ‖B‖ (c ~ 10) of B's, and
// d̂ = sign(det(B + E)), ‖E‖ ≤ c ε ‖B‖. With s₁ ≥ s₂ ≥ s₃: ‖adj B‖_F ≤ √3 s₁s₂, so
// s₂ ≥ ‖adj B‖_F / (√3 ‖B‖_F); |det(B + E) − det B| ≤ 3 c ε ‖B‖ s₁s₂ ≤ 3 c ε ‖B‖_F ‖adj B‖_F.
// So det B ≥ 1e-11 ‖B‖_F ‖adj B‖_F + 1e-12 ‖B‖_F³ gives d̂ = +1 and the curvature ≥ ŝ₂, and
// ‖adj B‖_F ≥ 1e-11 √3 ‖B‖_F² gives ŝ₂ ≥ 1e-11 ‖B‖_F − c ε ‖B‖ ≫ 1e3 ε · 2 ‖B‖.
bool unique_surely_fine(const Eigen::Matrix3d& B) {
  const double nB = B.norm();
  if (!(nB > 0.0) || !std::isfinite(nB)) return false;
  Eigen::Matrix3d adj;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      const int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
      adj(i, j) = B(i1, j1) * B(i2, j2) - B(i1, j2) * B(i2, j1);
    }
  }
  const double adjF = adj.norm();
  const double det = B.determinant();
  return adjF >= kBoundMargin * std::sqrt(3.0) * nB * nB && det >= kBoundMargin * nB * adjF + 1e-12 * nB * nB * nB;
}

// wahba.cpp's K-matrix parts, characteristic-polynomial slope, Newton λ_max, adjugate vector and
// frame turns, as there.
struct KParts {
  Eigen::Matrix3d S;
  double sigma = 0.0;
  Eigen::Vector3d z;
};

KParts k_parts(const Eigen::Matrix3d& B) {
  KParts k;
  k.S = B + B.transpose();
  k.sigma = B.trace();
  k.z = Eigen::Vector3d(B(1, 2) - B(2, 1), B(2, 0) - B(0, 2), B(0, 1) - B(1, 0));
  return k;
}

double adjugate_trace(const Eigen::Matrix3d& S) {
  return S(1, 1) * S(2, 2) - S(1, 2) * S(2, 1) + S(0, 0) * S(2, 2) - S(0, 2) * S(2, 0) + S(0, 0) * S(1, 1) -
         S(0, 1) * S(1, 0);
}

Eigen::Matrix3d turned_profile(const Eigen::Matrix3d& B, int frame) {
  if (frame == 0) return B;
  Eigen::Matrix3d Bt = -B;
  Bt.col(frame - 1) = B.col(frame - 1);
  return Bt;
}

Quaternion undo_turn(const Quaternion& q_Iprime_B, int frame) {
  if (frame == 0) return q_Iprime_B;
  Eigen::Vector3d e = Eigen::Vector3d::Zero();
  e[frame - 1] = 1.0;
  const Quaternion q_I_Iprime = Quaternion::from_vector_scalar(e, 0.0);
  return q_I_Iprime * q_Iprime_B;
}

struct CharPolySlope {
  double ab = 0.0;
  double c = 0.0;
  double operator()(double lam) const { return (4.0 * lam * lam - 2.0 * ab) * lam - c; }
};

CharPolySlope char_poly_slope(const KParts& k) {
  const double kappa = adjugate_trace(k.S);
  const double delta = k.S.determinant();
  const double a = k.sigma * k.sigma - kappa;
  const double b = k.sigma * k.sigma + k.z.squaredNorm();
  const double c = delta + k.z.dot(k.S * k.z);
  return {a + b, c};
}

Eigen::Matrix4d k_matrix(const KParts& k) {
  Eigen::Matrix4d K;
  K.topLeftCorner<3, 3>() = k.S - k.sigma * Eigen::Matrix3d::Identity();
  K.topRightCorner<3, 1>() = k.z;
  K.bottomLeftCorner<1, 3>() = k.z.transpose();
  K(3, 3) = k.sigma;
  return K;
}

double lambda_max(const KParts& k) {
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  const CharPolySlope slope_at = char_poly_slope(k);
  const Eigen::Matrix4d K = k_matrix(k);
  double lam = 1.0;
  for (int it = 0; it < 100; ++it) {
    const double slope = slope_at(lam);
    if (!(slope > 0.0)) break;
    const Eigen::Matrix4d M = lam * Eigen::Matrix4d::Identity() - K;
    const double step = Eigen::PartialPivLU<Eigen::Matrix4d>(M).determinant() / slope;
    if (!std::isfinite(step)) break;
    lam -= step;
    if (std::abs(step) <= 2.0 * kEps * std::abs(lam)) break;
  }
  return lam;
}

Eigen::Vector4d quest_vector(const KParts& k, double lam) {
  const double kappa = adjugate_trace(k.S);
  const double delta = k.S.determinant();
  const double alpha = lam * lam - k.sigma * k.sigma + kappa;
  const double beta = lam - k.sigma;
  const double gamma = (lam + k.sigma) * alpha - delta;
  const Eigen::Vector3d x = alpha * k.z + beta * (k.S * k.z) + k.S * (k.S * k.z);
  Eigen::Vector4d v;
  v << x, gamma;
  return v;
}

// wahba.cpp's information_inverse on n pairs (unit references r, weights w = (σ_min/σ)²) at
// q_I_B; false where it throws. One JacobiSVD<MatrixXd> per J size and thread, reused.
bool information_inverse(std::size_t n, const Eigen::Vector3d* r, const double* w, double sigma_min,
                         const Quaternion& q_I_B, Eigen::Matrix3d& P) {
  constexpr double kUniqueTolerance = 1e3 * std::numeric_limits<double>::epsilon();
  struct Slot {
    Eigen::MatrixXd J;
    std::unique_ptr<Eigen::JacobiSVD<Eigen::MatrixXd>> svd;
  };
  thread_local std::array<Slot, kFastQuestMaxPairs + 1> slots;
  Slot& slot = slots[n];
  if (!slot.svd) {
    slot.J.resize(3 * static_cast<Eigen::Index>(n), 3);
    slot.svd = std::make_unique<Eigen::JacobiSVD<Eigen::MatrixXd>>(slot.J.rows(), 3, Eigen::ComputeThinV);
  }
  Eigen::MatrixXd& J = slot.J;
  for (Eigen::Index i = 0; i < static_cast<Eigen::Index>(n); ++i) {
    const std::size_t k = static_cast<std::size_t>(i);
    J.middleRows<3>(3 * i) = std::sqrt(w[k]) * skew(transform(q_I_B, r[k]));
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd>& svd = slot.svd->compute(J, Eigen::ComputeThinV);
  if (svd.info() != Eigen::Success) return false;
  const Eigen::Vector3d sv = svd.singularValues();
  const double rcond_J = sv[0] > 0.0 ? sv[2] / sv[0] : 0.0;
  if (!(rcond_J > kUniqueTolerance)) return false;
  const Eigen::Matrix3d V = svd.matrixV();
  const double scale = sigma_min * sigma_min;
  const Eigen::Vector3d inv = sv.cwiseAbs2().cwiseInverse() * scale;
  const Eigen::Matrix3d Pf = V * inv.asDiagonal() * V.transpose();
  P = 0.5 * (Pf + Pf.transpose());
  return true;
}

// Largest condition numbers for which the covariance is left to be computed when needed: the
// rounding of either covariance (closed form, SVD: ~c ε cond, c ≲ 100 n) and of the χ² test is then
// ≤ ~4e-8 relative (n ≤ 16), 25 times inside kLazyMargin. (A star tracker's F: cond ≈ 2/θ² for a
// field of stars spread over θ, a few hundred; 1e5 is θ ≈ 0.26°.)
constexpr double kLazyMaxCondition = 1e5;
constexpr double kLazyMargin = 1e-6;

// For symmetric 3×3 A: true when A is surely positive definite with λ_max/λ_min ≤ max_cond,
// from λ_max ≤ tr and λ_min ≥ det/κ (κ: sum of the principal 2×2 minors; with all λ > 0).
bool surely_conditioned(const Eigen::Matrix3d& A, double max_cond, double& det, double& kappa) {
  const double tr = A.trace();
  kappa = A(1, 1) * A(2, 2) - A(1, 2) * A(2, 1) + A(0, 0) * A(2, 2) - A(0, 2) * A(2, 0) + A(0, 0) * A(1, 1) -
          A(0, 1) * A(1, 0);
  det = A.determinant();
  return tr > 0.0 && kappa > 0.0 && det > 0.0 && std::isfinite(tr * kappa) && tr * kappa <= max_cond * det;
}

// A QUEST attitude of one exposure (stars that do not fit the others removed) and its covariance
// P, which is hamilton::quest()'s P_dtheta, symmetrized. P is computed (the SVD of a 3n × 3
// matrix) only when read: the screen's pass test on a clean exposure does not need it
// (surely_passes), the rarer paths (failures, confirmation, restarts) call P().
struct Solution {
  Quaternion q_I_B = Quaternion::identity();

  const Eigen::Matrix3d& P() const {
    if (lazy_n_ > 0) {
      Eigen::Matrix3d W;
      // Cannot fail: surely_conditioned held for F, so the SVD's rcond test passes (rcond_J ≥
      // 1/√kLazyMaxCondition) and P is finite.
      information_inverse(lazy_n_, r_.data(), w_.data(), sigma_min_, q_P_, W);
      P_ = 0.5 * (W + W.transpose());
      lazy_n_ = 0;
    }
    return P_;
  }
  void set_P(const Eigen::Matrix3d& P) {
    P_ = P;
    lazy_n_ = 0;
  }

  // Sets up the lazy P for n ≤ kLazyPairs pairs; false (nothing set) when the information is not
  // surely well conditioned, or n is larger.
  // quest()'s P is that at its q, q_P (q_I_B is q_P normalized once more).
  bool set_lazy(const Quaternion& q_P, std::size_t n, const Eigen::Vector3d* r, const double* w, double sigma_min) {
    if (n > kLazyPairs) return false;
    // F = Σ wᵢ (I − b̂ᵢb̂ᵢᵀ) at q, and its closed-form inverse: the same P to ~1e-9 relative
    // (both within ~c ε cond F of the exact one), used only to prove a pass test.
    Eigen::Matrix3d F = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d b = transform(q_P, r[i]);
      F += w[i] * (Eigen::Matrix3d::Identity() - b * b.transpose());
    }
    double det = 0.0, kappa = 0.0;
    if (!surely_conditioned(F, kLazyMaxCondition, det, kappa)) return false;
    // |P| ≤ σ_min² / λ_min(F) ≤ σ_min² κ / det: finite with room.
    if (!(sigma_min * sigma_min * (kappa / det) < 1e290)) return false;
    Eigen::Matrix3d adj;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        const int i1 = (i + 1) % 3, i2 = (i + 2) % 3, j1 = (j + 1) % 3, j2 = (j + 2) % 3;
        adj(j, i) = F(i1, j1) * F(i2, j2) - F(i1, j2) * F(i2, j1);
      }
    }
    approx_P_ = (sigma_min * sigma_min / det) * adj;
    approx_P_ = 0.5 * (approx_P_ + approx_P_.transpose()).eval();
    for (std::size_t i = 0; i < n; ++i) {
      r_[i] = r[i];
      w_[i] = w[i];
    }
    sigma_min_ = sigma_min;
    q_P_ = q_P;
    lazy_n_ = n;
    return true;
  }

  // True when mahalanobis2(d, S_pred + P()) ≤ gate is certain without computing P(): with the
  // closed-form P̃ (P ≽ (1 − kLazyMargin) P̃ given the rounding above), S ≽ S_lb = S_pred +
  // (1 − kLazyMargin) P̃, so dᵀS⁻¹d ≤ dᵀS_lb⁻¹d; the LLT's rounding on S (condition ≤ kLazyMaxCondition) is
  // covered by the factor (1 + kLazyMargin). False: decide with P() (exactly as before).
  bool surely_passes(const Eigen::Vector3d& d, const Eigen::Matrix3d& S_pred, double gate) const {
    if (lazy_n_ == 0) return false;
    const Eigen::Matrix3d S_lb = S_pred + (1.0 - kLazyMargin) * approx_P_;
    double det = 0.0, kappa = 0.0;
    if (!surely_conditioned(0.5 * (S_lb + S_lb.transpose()), kLazyMaxCondition, det, kappa)) return false;
    const double m = mahalanobis2(d, S_lb);
    return m * (1.0 + kLazyMargin) <= gate;
  }

 private:
  static constexpr std::size_t kLazyPairs = 16;
  mutable Eigen::Matrix3d P_ = Eigen::Matrix3d::Identity();
  mutable std::size_t lazy_n_ = 0;  // > 0: P_ not yet computed from the fields below
  Eigen::Matrix3d approx_P_ = Eigen::Matrix3d::Identity();
  std::array<Eigen::Vector3d, kLazyPairs> r_;
  std::array<double, kLazyPairs> w_{};
  double sigma_min_ = 0.0;
  Quaternion q_P_ = Quaternion::identity();
};

class ScreenQuest {
 public:
  // hamilton::quest(pairs) → q_I_B (normalized again, as the screen did) and P_dtheta
  // (symmetrized, finite); nothing where quest() throws WahbaError or P is not finite.
  // Precondition (the screen's usable stars): finite non-zero directions, finite σ > 0.
  std::optional<Solution> solve(std::span<const VectorPair> pairs) {
    const std::size_t n = pairs.size();
    if (n < 2 || n > kFastQuestMaxPairs) return exact(pairs);
    double sigma_min = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < n; ++i) {
      b_[i] = unit(pairs[i].b_B);
      r_[i] = unit(pairs[i].r_I);
      sigma_[i] = pairs[i].sigma;
      sigma_min = std::min(sigma_min, pairs[i].sigma);
    }
    for (std::size_t i = 0; i < n; ++i) {
      const double ratio = sigma_min / sigma_[i];
      w_[i] = ratio * ratio;
    }
    if (!geometry_surely_fine(direction_gram(b_.data(), n)) || !geometry_surely_fine(direction_gram(r_.data(), n))) {
      return exact(pairs);
    }
    double total = 0.0;
    for (std::size_t i = 0; i < n; ++i) total += w_[i];
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < n; ++i) B += (w_[i] / total) * b_[i] * r_[i].transpose();
    if (!unique_surely_fine(B)) return exact(pairs);

    const KParts k0 = k_parts(B);
    const double lam = lambda_max(k0);
    const double slope = char_poly_slope(k0)(lam);
    int frame = 0;
    Eigen::Vector4d v = quest_vector(k0, lam);
    if (v[3] < 0.25 * slope) {
      double best = v[3];
      for (int f = 1; f <= 3; ++f) {
        const Eigen::Vector4d vf = quest_vector(k_parts(turned_profile(B, f)), lam);
        if (vf[3] > best) {
          best = vf[3];
          frame = f;
          v = vf;
        }
      }
    }
    const Quaternion q_Iprime_B = Quaternion::from_xyzw(v).normalized();
    const Quaternion q = canonical(undo_turn(q_Iprime_B, frame).normalized());
    Solution out;
    out.q_I_B = q.normalized();
    if (out.set_lazy(q, n, r_.data(), w_.data(), sigma_min)) return out;
    return eager(n, sigma_min, q, out);
  }

 private:
  static Eigen::Vector3d unit(const Eigen::Vector3d& v) {
    const double n = std::hypot(std::hypot(v.x(), v.y()), v.z());
    return v / n;
  }

  std::optional<Solution> eager(std::size_t n, double sigma_min, const Quaternion& q, Solution out) {
    Eigen::Matrix3d W;
    if (!information_inverse(n, r_.data(), w_.data(), sigma_min, q, W)) return std::nullopt;
    const Eigen::Matrix3d P = 0.5 * (W + W.transpose());
    if (!P.allFinite()) return std::nullopt;
    out.set_P(P);
    return out;
  }

  static std::optional<Solution> exact(std::span<const VectorPair> pairs) {
    try {
      const WahbaSolution w = quest(pairs);
      Solution s;
      s.q_I_B = w.q_I_B.normalized();
      const Eigen::Matrix3d P = 0.5 * (w.P_dtheta + w.P_dtheta.transpose());
      if (!P.allFinite()) return std::nullopt;
      s.set_P(P);
      return s;
    } catch (const std::invalid_argument&) {
      return std::nullopt;
    }
  }

  std::array<Eigen::Vector3d, kFastQuestMaxPairs> b_, r_;
  std::array<double, kFastQuestMaxPairs> sigma_{}, w_{};
};

struct Candidate {
  std::size_t seq = 0;       // held item
  std::size_t tracker = 0;
  double t0 = 0.0;           // exposure time
  double t_cur = 0.0;        // propagated to
  Quaternion q = Quaternion::identity();
  Eigen::Matrix3d P = Eigen::Matrix3d::Zero();  // QUEST covariance carried along, plus ARW
  bool echo = false;         // a catalog echo: confirmed only by an exposure that is not one
  Quaternion q0 = Quaternion::identity();        // its own QUEST attitude and covariance
  Eigen::Matrix3d P0 = Eigen::Matrix3d::Zero();
};

struct TrackerState {
  std::size_t fail_streak = 0, pass_streak = 0;
  bool isolated = false;
  // Last QUEST solution and the reference prediction at its time (for frozen / self-consistency).
  std::optional<Solution> last;
  Quaternion last_pred = Quaternion::identity();
  double last_t = 0.0;
  // Last rate discrepancy (star-derived minus gyro-integrated motion per second) of a failure.
  std::optional<Eigen::Vector3d> last_discrepancy;
  Eigen::Matrix3d last_discrepancy_cov = Eigen::Matrix3d::Zero();
  // Last solution accepted as right (for the star-derived rate).
  std::optional<Solution> last_good;
  double last_good_t = 0.0;
};

struct Raw {
  ScreenedItem item;
  bool passthrough = false;  // a gyro sample the estimators ignore: not screened
};

}  // namespace

struct FaultMonitor::Impl {
  FaultMonitorParameters p;
  std::vector<FaultEvent> events;
  double gate1 = 0, gate2 = 0, gate3 = 0;
  std::vector<double> consistency;  // χ²(2n − 3) quantiles
  double bias_sigma = 0;
  Eigen::Matrix3d R_B_G = Eigen::Matrix3d::Identity();
  Mekf ref;
  bool confirmed = false;

  // Items after the last finalized gyro sample: a few at a time, so a vector whose prefix is erased
  // (it keeps its capacity; a deque allocated and freed a node every few samples).
  std::vector<Raw> incoming;
  std::vector<ScreenedItem> group_;  // finalize_pending's exposure group, reused
  std::deque<ScreenedItem> held;  // screened, awaiting confirmation
  std::size_t held_base = 0;      // sequence number of held.front()
  std::vector<bool> held_pending;  // parallel to held (resized lazily; see pending())
  std::vector<Candidate> candidates;
  std::vector<ScreenedItem> out;

  // Gyro history: the last finalized sample, its interval, the clock start.
  bool have_gyro = false;
  GyroSample last_gyro;
  double last_dt = 0.0;
  Eigen::Vector3d axis_max = Eigen::Vector3d::Zero();
  Eigen::Vector3d rail = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d run_value = Eigen::Vector3d::Constant(-1.0);
  std::size_t run_length[3] = {0, 0, 0};
  double run_start[3] = {0, 0, 0};
  bool gyro_suspect = false;  // a gyro fault since the last exposure group

  std::vector<TrackerState> trackers;
  // Scratch of solve(), reused.
  ScreenQuest quest_;
  std::vector<StarObservation> obs_;
  std::vector<VectorPair> pairs_;
  // Per event index: running sum of the lag estimates (time-shift events).
  std::vector<double> lag_sum;

  explicit Impl(const FaultMonitorParameters& params)
      : p(params), ref(make_reference(params)), trackers(params.trackers.size()) {
    const double prob = 1.0 - p.false_alarm_probability;
    gate1 = chi_square_quantile(prob, 1);
    gate2 = chi_square_quantile(prob, 2);
    gate3 = chi_square_quantile(prob, 3);
    consistency.assign(65, 0.0);
    for (int n = 2; n <= 64; ++n) consistency[static_cast<std::size_t>(n)] = chi_square_quantile(prob, 2 * n - 3);
    bias_sigma = p.gyro.bias_sigma.value_or(p.default_bias_sigma);
    R_B_G = to_rotation_matrix(p.gyro.q_B_G.normalized());
    if (p.gyro_range) rail.setConstant(*p.gyro_range);
  }

  static MekfParameters make_reference(const FaultMonitorParameters& params) {
    MekfParameters m;
    m.gyro = params.gyro;
    m.trackers = params.trackers;
    m.default_bias_sigma = params.default_bias_sigma;
    return m;
  }

  // ---------------------------------------------------------------------------------------------
  // Events
  // ---------------------------------------------------------------------------------------------

  FaultEvent& report(FaultKind kind, std::optional<std::size_t> tracker, double t0, double t1, std::size_t count,
                     bool untrustworthy, std::string detail = {}) {
    for (std::size_t i = events.size(); i-- > 0;) {
      FaultEvent& e = events[i];
      if (e.kind != kind || e.tracker != tracker) continue;
      if (t0 - e.t_last <= p.merge_gap) {
        e.t_last = std::max(e.t_last, t1);
        e.count += count;
        e.untrustworthy = e.untrustworthy || untrustworthy;
        if (!detail.empty()) e.detail = std::move(detail);
        return e;
      }
      break;
    }
    events.push_back(FaultEvent{kind, tracker, t0, t1, count, untrustworthy, std::move(detail)});
    lag_sum.push_back(0.0);
    return events.back();
  }

  // ---------------------------------------------------------------------------------------------
  // Star exposures: QUEST, echo
  // ---------------------------------------------------------------------------------------------

  double star_sigma(const StarExposure& e, const StarObservation& o) const {
    return o.sigma > 0.0 ? o.sigma : p.trackers[e.tracker].sigma;
  }

  bool usable(const StarExposure& e, const StarObservation& o) const {
    const double s = star_sigma(e, o);
    return unit(o.b_S) && unit(o.r_I) && std::isfinite(s) && s > 0.0;
  }

  // Every usable star (at least two) reports its catalog direction: b_S = r_I within the noise.
  bool is_echo(const StarExposure& e) const {
    if (e.tracker >= p.trackers.size()) return false;
    std::size_t n = 0;
    for (const StarObservation& o : e.stars) {
      if (!usable(e, o)) continue;
      const double s = star_sigma(e, o);
      if ((o.b_S - o.r_I).squaredNorm() / (s * s) > gate2) return false;
      ++n;
    }
    return n >= 2;
  }

  // QUEST on the exposure, dropping the worst star while the set is not self-consistent
  // (χ²(2n − 3) at the solution); nothing when fewer than two separated stars remain.
  std::optional<Solution> solve(const StarExposure& e) {
    if (e.tracker >= p.trackers.size()) return std::nullopt;
    const Quaternion& q_B_S = p.trackers[e.tracker].q_B_S;
    // obs_ and pairs_ keep their capacity (and their stars' strings) from exposure to exposure.
    std::vector<StarObservation>& obs = obs_;
    obs.clear();
    for (const StarObservation& o : e.stars) {
      if (!usable(e, o)) continue;
      obs.push_back(o);
      obs.back().sigma = star_sigma(e, o);
    }
    const double sin_min = std::sin(kMinSeparation);
    while (obs.size() >= 2) {
      bool separated = false;
      for (std::size_t i = 0; i < obs.size() && !separated; ++i) {
        for (std::size_t j = i + 1; j < obs.size(); ++j) {
          if (obs[i].b_S.cross(obs[j].b_S).norm() >= sin_min) {
            separated = true;
            break;
          }
        }
      }
      if (!separated) return std::nullopt;
      std::vector<VectorPair>& pairs = pairs_;
      pairs.clear();
      for (const StarObservation& o : obs) pairs.push_back(VectorPair{rotate(q_B_S, o.b_S), o.r_I, o.sigma});
      const std::optional<Solution> solved = quest_.solve(std::span<const VectorPair>(pairs));
      if (!solved) return std::nullopt;
      const Solution& s = *solved;
      double chi2 = 0.0, worst = -1.0;
      std::size_t worst_i = 0;
      for (std::size_t i = 0; i < obs.size(); ++i) {
        const StarResidual r = star_residual(s.q_I_B, q_B_S, obs[i]);
        const double c = r.y.squaredNorm() / (obs[i].sigma * obs[i].sigma);
        chi2 += c;
        if (c > worst) {
          worst = c;
          worst_i = i;
        }
      }
      const std::size_t n = obs.size();
      const double limit = n < consistency.size() ? consistency[n] : chi_square_quantile(1.0 - p.false_alarm_probability, static_cast<int>(2 * n - 3));
      if (chi2 <= limit) return s;
      if (n < 3) return std::nullopt;
      obs.erase(obs.begin() + static_cast<std::ptrdiff_t>(worst_i));
    }
    return std::nullopt;
  }

  // ---------------------------------------------------------------------------------------------
  // Input
  // ---------------------------------------------------------------------------------------------

  void add_gyro(const GyroSample& g) {
    Raw r;
    r.item.kind = ScreenedItem::Kind::gyro;
    r.item.gyro = g;
    const std::optional<double> t_prev = latest_gyro_time();
    r.passthrough = !(std::isfinite(g.t) && g.omega_G.allFinite()) || (t_prev && !(g.t > *t_prev));
    if (!r.passthrough) {
      // The pending sample (if any) now has its look-ahead.
      finalize_pending(&g);
    }
    incoming.push_back(std::move(r));
  }

  void add_exposure(const StarExposure& e) {
    Raw r;
    r.item.kind = ScreenedItem::Kind::exposure;
    r.item.exposure = e;
    incoming.push_back(std::move(r));
  }

  void finish() {
    finalize_pending(nullptr);
    // Exposures after the last gyro sample: no gyro covers them; the estimators reject them.
    for (Raw& r : incoming) release_or_hold(std::move(r.item), false);
    incoming.clear();
    if (!confirmed) {
      for (const Candidate& c : candidates) exclude_held(c, FaultKind::initialization_unconfirmed);
      candidates.clear();
    }
    release_prefix(true);
  }

  std::optional<double> latest_gyro_time() const {
    for (auto it = incoming.rbegin(); it != incoming.rend(); ++it) {
      if (it->item.kind == ScreenedItem::Kind::gyro && !it->passthrough) return it->item.gyro.t;
    }
    if (have_gyro) return last_gyro.t;
    return std::nullopt;
  }

  // Screens the pending gyro sample (the first non-passthrough sample in `incoming`) with `next`
  // as look-ahead, then the exposures before it, then the sample itself.
  void finalize_pending(const GyroSample* next) {
    auto pending = std::find_if(incoming.begin(), incoming.end(), [](const Raw& r) {
      return r.item.kind == ScreenedItem::Kind::gyro && !r.passthrough;
    });
    if (pending == incoming.end()) return;
    ScreenedItem g = std::move(pending->item);  // erased below
    const std::size_t before = static_cast<std::size_t>(pending - incoming.begin());
    const double dt = have_gyro ? g.gyro.t - last_gyro.t : 0.0;
    if (have_gyro) screen_rate(g, dt, next);
    // Exposures (and passthrough samples) before the pending sample, grouped by time.
    std::vector<ScreenedItem>& group = group_;
    group.clear();
    for (std::size_t i = 0; i < before; ++i) {
      Raw& r = incoming[i];
      if (r.item.kind == ScreenedItem::Kind::gyro) {
        flush_group(group, g);
        release_or_hold(std::move(r.item), false);
        continue;
      }
      if (!group.empty() && group.front().exposure.t != r.item.exposure.t) flush_group(group, g);
      group.push_back(std::move(r.item));
    }
    flush_group(group, g);
    incoming.erase(incoming.begin(), incoming.begin() + static_cast<std::ptrdiff_t>(before) + 1);
    const GyroSample sample = g.gyro;
    process_gyro(std::move(g));
    last_gyro = sample;
    last_dt = dt;
    have_gyro = true;
  }

  // ---------------------------------------------------------------------------------------------
  // Gyro screening: spike, step, saturation
  // ---------------------------------------------------------------------------------------------

  double rate_variance(double dt) const { return dt > 0.0 ? p.gyro.arw * p.gyro.arw / dt : 0.0; }

  // Largest change of the mean rate between two samples the noise and the dynamics explain.
  double allowed_change(double var_a, double var_b, double span) const {
    return std::sqrt(gate3 * (var_a + var_b)) + p.max_angular_acceleration * span;
  }

  void screen_rate(ScreenedItem& g, double dt, const GyroSample* next) {
    const Eigen::Vector3d& prev = last_gyro.omega_G;
    const Eigen::Vector3d w = g.gyro.omega_G;
    const double var_prev = last_dt > 0.0 ? rate_variance(last_dt) : rate_variance(dt);
    const double var = rate_variance(dt);
    // Mean rates of adjacent intervals: their true values differ by at most α_max times the
    // distance between the interval midpoints.
    const bool jump_in = (w - prev).norm() > allowed_change(var_prev, var, 0.5 * (last_dt + dt));
    if (jump_in) {
      bool returns = false;
      bool stays = next == nullptr;
      if (next && next->omega_G.allFinite() && next->t > g.gyro.t) {
        const double dt_next = next->t - g.gyro.t;
        const double var_next = rate_variance(dt_next);
        const bool jump_out = (next->omega_G - w).norm() > allowed_change(var, var_next, 0.5 * (dt + dt_next));
        returns = jump_out && (next->omega_G - prev).norm() <= allowed_change(var_prev, var_next, 0.5 * (last_dt + dt_next) + dt);
        stays = !jump_out;
        if (returns) {
          g.gyro.omega_G = 0.5 * (prev + next->omega_G);
          g.repaired = true;
          g.reason = FaultKind::gyro_spike;
          report(FaultKind::gyro_spike, std::nullopt, g.gyro.t, g.gyro.t, 1, false,
                 fmt_rate("sample replaced by the mean of its neighbours; |Δω| = ", (w - prev).norm()));
        }
      }
      if (!returns) {
        gyro_suspect = true;
        report(FaultKind::gyro_step, std::nullopt, g.gyro.t, g.gyro.t, 1, true,
               fmt_rate(stays ? "rate jump |Δω| = " : "erratic rate, |Δω| = ", (w - prev).norm()));
      }
    }
    screen_saturation(g);
  }

  static std::string fmt_rate(const char* what, double rate) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%s%.6g rad/s", what, rate);
    return buf;
  }

  void screen_saturation(const ScreenedItem& g) {
    const Eigen::Vector3d a = g.gyro.omega_G.cwiseAbs();
    bool saturated = false;
    std::size_t count = 1;
    double t0 = g.gyro.t;
    for (int i = 0; i < 3; ++i) {
      if (a[i] >= rail[i]) {
        saturated = true;
        continue;
      }
      if (p.gyro_range) continue;
      // Inferred rail: a noisy measurement never repeats bit for bit; a clipped one does.
      if (a[i] > 0.0 && a[i] == run_value[i]) {
        ++run_length[i];
      } else {
        run_value[i] = a[i];
        run_length[i] = 1;
        run_start[i] = g.gyro.t;
      }
      if (run_length[i] >= p.rail_repeats && a[i] >= axis_max[i]) {
        rail[i] = a[i];
        saturated = true;
        count = std::max(count, run_length[i]);
        t0 = std::min(t0, run_start[i]);
      }
    }
    axis_max = axis_max.cwiseMax(a);
    if (saturated) {
      gyro_suspect = true;
      report(FaultKind::gyro_saturation, std::nullopt, t0, g.gyro.t, count, true,
             fmt_rate("samples at the rail ", rail.minCoeff()));
    }
  }

  // ---------------------------------------------------------------------------------------------
  // Gyro sample into the reference / the candidates
  // ---------------------------------------------------------------------------------------------

  void process_gyro(ScreenedItem g) {
    if (!confirmed) {
      if (have_gyro) {
        for (Candidate& c : candidates) propagate_candidate(c, g.gyro, g.gyro.t);
      } else {
        for (Candidate& c : candidates) c.t_cur = std::max(c.t_cur, g.gyro.t);
      }
    }
    release_or_hold(std::move(g), false);
  }

  void propagate_candidate(Candidate& c, const GyroSample& g, double t_to) const {
    const double from = std::max(c.t_cur, last_gyro.t);
    const double dt = t_to - from;
    if (!(dt > 0.0)) return;
    const Eigen::Vector3d phi = R_B_G * g.omega_G * dt;
    const Eigen::Matrix3d A = to_rotation_matrix(Exp(phi)).transpose();
    c.q = (c.q * Exp(phi)).normalized();
    c.P = A * c.P * A.transpose() + p.gyro.arw * p.gyro.arw * dt * Eigen::Matrix3d::Identity();
    c.t_cur = t_to;
  }

  // The candidate's attitude at t and its covariance including the unknown bias (isotropic
  // σ_b² τ² + σ_u² τ³/3 over the time τ since its exposure).
  std::pair<Quaternion, Eigen::Matrix3d> candidate_at(const Candidate& c, const GyroSample& g, double t) const {
    Candidate k = c;
    if (t > k.t_cur && have_gyro) propagate_candidate(k, g, t);
    const double tau = std::max(0.0, t - c.t0);
    const double extra = bias_sigma * bias_sigma * tau * tau + p.gyro.rrw * p.gyro.rrw * tau * tau * tau / 3.0;
    return {k.q, k.P + extra * Eigen::Matrix3d::Identity()};
  }

  // ---------------------------------------------------------------------------------------------
  // Release / hold
  // ---------------------------------------------------------------------------------------------

  // Feeds a screened item to the reference filter (when it may use it) and to the output.
  void release(ScreenedItem item) {
    if (item.kind == ScreenedItem::Kind::gyro) {
      ref.add_gyro(item.gyro);
      ref.take_epochs();
      ref.take_rejections();
    } else if (!item.excluded && ref.state().status == MekfStatus::initialized) {
      ref.add_exposure(item.exposure);
    }
    out.push_back(std::move(item));
  }

  void release_or_hold(ScreenedItem item, bool pending) {
    if (confirmed || (held.empty() && !pending)) {
      release(std::move(item));
      return;
    }
    held.push_back(std::move(item));
    held_pending.push_back(pending);
  }

  std::size_t hold(ScreenedItem item) {
    held.push_back(std::move(item));
    held_pending.push_back(true);
    return held_base + held.size() - 1;
  }

  void exclude_held(const Candidate& c, FaultKind why) {
    if (c.echo) why = FaultKind::tracker_catalog_echo;
    const std::size_t i = c.seq - held_base;
    held[i].excluded = true;
    held[i].reason = why;
    held_pending[i] = false;
    report(why, c.tracker, c.t0, c.t0, 1, false,
           c.echo ? "every star equals its catalog direction, and no independent exposure confirmed it"
                  : "no independent exposure confirmed this attitude");
  }

  // Releases held items up to the first one still pending (all when `all`).
  void release_prefix(bool all) {
    while (!held.empty() && (all || !held_pending.front())) {
      ScreenedItem item = std::move(held.front());
      held.pop_front();
      held_pending.erase(held_pending.begin());
      ++held_base;
      release(std::move(item));
    }
  }

  // ---------------------------------------------------------------------------------------------
  // Exposure groups
  // ---------------------------------------------------------------------------------------------

  void flush_group(std::vector<ScreenedItem>& group, const ScreenedItem& g) {
    if (group.empty()) return;
    const double t = group.front().exposure.t;
    if ((!have_gyro && t < g.gyro.t) || (have_gyro && t < last_gyro.t) || t > g.gyro.t) {
      // Before the gyro record (or not covered): nothing to check against; the estimators
      // handle (reject) these themselves.
      for (ScreenedItem& e : group) release_or_hold(std::move(e), false);
    } else if (!confirmed) {
      confirm(group, g.gyro, t);
    } else {
      check(group, g.gyro, t);
    }
    group.clear();
    gyro_suspect = false;
  }

  void confirm(std::vector<ScreenedItem>& group, const GyroSample& g, double t) {
    struct Entry {
      std::size_t seq;
      std::size_t tracker;
      Solution s;
      bool echo;
    };
    std::vector<Entry> entries;
    for (ScreenedItem& e : group) {
      const std::size_t tracker = e.exposure.tracker;
      const bool echo = is_echo(e.exposure);
      const std::optional<Solution> s = solve(e.exposure);
      if (!s) {
        e.excluded = true;
        e.reason = FaultKind::initialization_unconfirmed;
        report(e.reason, tracker, t, t, 1, false, "no consistent attitude before initialization");
        release_or_hold(std::move(e), false);
        continue;
      }
      entries.push_back(Entry{hold(std::move(e)), tracker, *s, echo});
    }
    // The best agreeing pair: an entry with an older candidate, or two trackers at this time.
    double best = std::numeric_limits<double>::infinity();
    std::optional<std::size_t> best_entry;
    // Index of the agreeing older candidate or same-time entry; kNone when absent (a plain index:
    // g++ 12 -O3 misreports optional<size_t> here as maybe-uninitialized).
    constexpr std::size_t kNone = std::numeric_limits<std::size_t>::max();
    std::size_t anchor_candidate = kNone, anchor_entry = kNone;
    for (std::size_t i = 0; i < entries.size(); ++i) {
      for (std::size_t c = 0; c < candidates.size(); ++c) {
        if (entries[i].echo && candidates[c].echo) continue;
        const auto [q, P] = candidate_at(candidates[c], g, t);
        const double m = mahalanobis2(boxminus(entries[i].s.q_I_B, q), P + entries[i].s.P());
        if (m <= gate3 && m < best) {
          best = m;
          best_entry = i;
          anchor_candidate = c;
          anchor_entry = kNone;
        }
      }
      for (std::size_t k = 0; k < entries.size(); ++k) {
        if (k == i || entries[k].tracker == entries[i].tracker || (entries[i].echo && entries[k].echo)) continue;
        const double m = mahalanobis2(boxminus(entries[i].s.q_I_B, entries[k].s.q_I_B), entries[i].s.P() + entries[k].s.P());
        if (m <= gate3 && m < best) {
          best = m;
          best_entry = i;
          anchor_candidate = kNone;
          anchor_entry = k;
        }
      }
    }
    // Without a gyro match: three exposures of one tracker with a constant star-derived rate
    // (within the noise and the dynamics allowance) confirm each other without the gyro, which
    // may be the broken sensor (saturated or stepped from the start).
    std::optional<std::pair<std::size_t, std::size_t>> triple;
    if (!best_entry) {
      for (std::size_t i = 0; i < entries.size() && !triple; ++i) {
        if (entries[i].echo) continue;
        for (std::size_t c2 = candidates.size(); c2-- > 0 && !triple;) {
          const Candidate& b = candidates[c2];
          if (b.echo || b.tracker != entries[i].tracker || !(t > b.t0)) continue;
          for (std::size_t c1 = c2; c1-- > 0;) {
            const Candidate& a = candidates[c1];
            if (a.echo || a.tracker != b.tracker || !(b.t0 > a.t0)) continue;
            const double t12 = b.t0 - a.t0, t23 = t - b.t0;
            const Eigen::Vector3d dw = boxminus(b.q0, a.q0) / t12 - boxminus(entries[i].s.q_I_B, b.q0) / t23;
            const Eigen::Matrix3d C = (a.P0 + b.P0) / (t12 * t12) + (b.P0 + entries[i].s.P()) / (t23 * t23) +
                                      2.0 * b.P0 / (t12 * t23);
            const double lmax = C.trace();
            if (dw.norm() <= std::sqrt(gate3 * lmax) + p.max_angular_acceleration * 0.5 * (t12 + t23)) {
              triple = std::make_pair(c1, c2);
              best_entry = i;
              break;
            }
          }
        }
      }
    }
    if (!best_entry) {
      for (const Entry& e : entries) {
        Candidate c;
        c.seq = e.seq;
        c.tracker = e.tracker;
        c.t0 = c.t_cur = t;
        c.q = e.s.q_I_B;
        c.P = e.s.P();
        c.echo = e.echo;
        c.q0 = e.s.q_I_B;
        c.P0 = e.s.P();
        candidates.push_back(c);
      }
      while (candidates.size() > p.max_candidates || (held.size() > kMaxHeld && !candidates.empty())) {
        exclude_held(candidates.front(), FaultKind::initialization_unconfirmed);
        candidates.erase(candidates.begin());
      }
      release_prefix(false);
      return;
    }
    // Confirmed. Everything that agrees with the anchor's attitude at t is trusted; the rest of the
    // held exposures are excluded. The reference starts at the earliest trusted exposure.
    const Solution& confirming = entries[*best_entry].s;
    std::vector<bool> trusted_candidate(candidates.size(), false);
    std::optional<std::size_t> first;  // index into candidates of the earliest trusted
    for (std::size_t c = 0; c < candidates.size(); ++c) {
      const auto [q, P] = candidate_at(candidates[c], g, t);
      const bool ok = triple ? (c == triple->first || c == triple->second)
                             : anchor_candidate == c ||
                                   mahalanobis2(boxminus(q, confirming.q_I_B), P + confirming.P()) <= gate3;
      trusted_candidate[c] = ok;
      if (ok && !first) first = c;
    }
    for (std::size_t c = 0; c < candidates.size(); ++c) {
      if (!trusted_candidate[c]) exclude_held(candidates[c], FaultKind::initialization_unconfirmed);
    }
    std::vector<bool> trusted_entry(entries.size(), false);
    for (std::size_t i = 0; i < entries.size(); ++i) {
      trusted_entry[i] = i == *best_entry || anchor_entry == i ||
                         (!triple && mahalanobis2(boxminus(entries[i].s.q_I_B, confirming.q_I_B), entries[i].s.P() + confirming.P()) <= gate3);
      if (!trusted_entry[i]) {
        ScreenedItem& item = held[entries[i].seq - held_base];
        item.excluded = true;
        item.reason = FaultKind::tracker_inconsistent;
        report(FaultKind::tracker_inconsistent, entries[i].tracker, t, t, 1, false,
               "disagrees with the confirmed initial attitude");
      }
    }
    // The reference starts from the earliest trusted exposure: replay the held items into it.
    std::size_t init_seq = 0;
    Quaternion init_q = Quaternion::identity();
    Eigen::Matrix3d init_P = Eigen::Matrix3d::Identity();
    double init_t = t;
    if (first) {
      init_seq = candidates[*first].seq;
      init_q = candidates[*first].q0;
      init_P = candidates[*first].P0;
      init_t = candidates[*first].t0;
    } else {
      const std::size_t i = anchor_entry != kNone ? std::min(anchor_entry, *best_entry) : *best_entry;
      init_seq = entries[i].seq;
      init_q = entries[i].s.q_I_B;
      init_P = entries[i].s.P();
      init_t = t;
    }
    confirmed = true;
    std::fill(held_pending.begin(), held_pending.end(), false);
    while (!held.empty()) {
      ScreenedItem item = std::move(held.front());
      const std::size_t seq = held_base;
      held.pop_front();
      held_pending.erase(held_pending.begin());
      ++held_base;
      if (seq == init_seq) {
        ref.initialize(init_t, init_q, init_P);
        out.push_back(std::move(item));
        continue;
      }
      release(std::move(item));
    }
    candidates.clear();
    for (std::size_t i = 0; i < entries.size(); ++i) {
      if (!trusted_entry[i]) continue;
      TrackerState& ts = trackers[entries[i].tracker];
      ts.last = ts.last_good = entries[i].s;
      ts.last_t = ts.last_good_t = t;
      ts.last_pred = confirming.q_I_B;
    }
  }

  void check(std::vector<ScreenedItem>& group, const GyroSample& g, double t) {
    // The reference prediction at t: its state at the last gyro sample, stepped with this
    // interval's rate.
    const MekfState s = ref.state();
    if (s.status != MekfStatus::initialized) {
      for (ScreenedItem& e : group) release(std::move(e));
      return;
    }
    const double dt = std::max(0.0, t - s.t);
    const Eigen::Vector3d w_hat = R_B_G * g.omega_G - s.bias_B;
    const Quaternion q_pred = (s.q_I_B * Exp(Eigen::Vector3d(w_hat * dt))).normalized();
    const Eigen::Matrix3d P_pred = s.P.topLeftCorner<3, 3>() -
                                   dt * (s.P.topRightCorner<3, 3>() + s.P.bottomLeftCorner<3, 3>()) +
                                   dt * dt * s.P.bottomRightCorner<3, 3>() +
                                   p.gyro.arw * p.gyro.arw * dt * Eigen::Matrix3d::Identity();

    struct Test {
      std::optional<Solution> sol;
      bool echo = false;
      bool pass = true;
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
    };
    std::vector<Test> tests(group.size());
    bool any_pass = false;
    std::vector<std::size_t> fails;
    for (std::size_t i = 0; i < group.size(); ++i) {
      Test& k = tests[i];
      if (group[i].exposure.tracker >= p.trackers.size()) continue;
      k.echo = is_echo(group[i].exposure);
      k.sol = solve(group[i].exposure);
      if (!k.sol) continue;
      k.d = boxminus(k.sol->q_I_B, q_pred);
      if (k.sol->surely_passes(k.d, P_pred, gate3)) {
        k.pass = true;  // k.S is read only after a failure
      } else {
        k.S = P_pred + k.sol->P();
        k.pass = mahalanobis2(k.d, k.S) <= gate3;
      }
      if (k.pass) {
        any_pass = true;
      } else {
        fails.push_back(i);
      }
    }

    // The gyro is blamed when the stars agree among themselves but not with the integration.
    std::optional<std::size_t> blame_gyro_from;
    if (!fails.empty() && !any_pass) {
      for (std::size_t a = 0; a < fails.size() && !blame_gyro_from; ++a) {
        const Test& ta = tests[fails[a]];
        if (ta.echo) continue;
        if (gyro_suspect) blame_gyro_from = fails[a];
        for (std::size_t b = a + 1; b < fails.size() && !blame_gyro_from; ++b) {
          const Test& tb = tests[fails[b]];
          if (tb.echo || group[fails[a]].exposure.tracker == group[fails[b]].exposure.tracker) continue;
          if (mahalanobis2(boxminus(ta.sol->q_I_B, tb.sol->q_I_B), ta.sol->P() + tb.sol->P()) <= gate3) {
            blame_gyro_from = fails[a];
          }
        }
      }
    }

    std::optional<Eigen::Vector3d> new_bias;
    for (std::size_t i = 0; i < group.size(); ++i) {
      ScreenedItem& e = group[i];
      Test& k = tests[i];
      if (e.exposure.tracker >= p.trackers.size()) {
        release(std::move(e));
        continue;
      }
      TrackerState& ts = trackers[e.exposure.tracker];
      const std::size_t tracker = e.exposure.tracker;
      if (!k.sol) {
        if (ts.isolated) exclude(e, FaultKind::tracker_isolated, t, false, {});
        release(std::move(e));
        continue;
      }
      bool blame_tracker = !k.pass;
      FaultKind kind = FaultKind::tracker_inconsistent;
      std::string detail;
      double lag = 0.0;
      if (!k.pass && !blame_gyro_from) {
        // Classify the failure.
        const bool recent = ts.last && t - ts.last_t <= 60.0 && t > ts.last_t;
        bool self_consistent = false;
        std::optional<Eigen::Vector3d> bias_offset;
        if (k.echo) {
          kind = FaultKind::tracker_catalog_echo;
          detail = "every star equals its catalog direction";
        } else if (recent) {
          const Eigen::Vector3d moved_star = boxminus(k.sol->q_I_B, ts.last->q_I_B);
          const Eigen::Vector3d moved_gyro = boxminus(q_pred, ts.last_pred);
          const Eigen::Matrix3d C = k.sol->P() + ts.last->P();
          const double tau = t - ts.last_t;
          const Eigen::Matrix3d C_gyro = C + (p.gyro.arw * p.gyro.arw * tau) * Eigen::Matrix3d::Identity() +
                                         tau * tau * s.P.bottomRightCorner<3, 3>();
          if (mahalanobis2(moved_star, C) <= gate3 && mahalanobis2(moved_gyro, C) > gate3) {
            kind = FaultKind::tracker_frozen;
            detail = "the attitude did not move while the gyro says it did";
          }
          self_consistent = mahalanobis2(moved_star - moved_gyro, C_gyro) <= gate3;
          // A changed gyro bias: the stars move at a constant rate offset from the gyro's.
          const Eigen::Vector3d r = (moved_star - moved_gyro) / tau;
          const Eigen::Matrix3d Cr = C_gyro / (tau * tau);
          if (ts.last_discrepancy && mahalanobis2(r, Cr) > gate3 &&
              mahalanobis2(r - *ts.last_discrepancy, Cr + ts.last_discrepancy_cov) <= gate3) {
            bias_offset = r;
          }
          ts.last_discrepancy = r;
          ts.last_discrepancy_cov = Cr;
        }
        if (kind == FaultKind::tracker_inconsistent) {
          // A lag δ makes the measured attitude q(t − δ) = q(t) ⊗ Exp(−ω̂ δ).
          const Eigen::LLT<Eigen::Matrix3d> llt(0.5 * (k.S + k.S.transpose()));
          const Eigen::Vector3d Siw = llt.solve(w_hat);
          const double info = w_hat.dot(Siw);
          if (info > 0.0 && std::isfinite(info)) {
            lag = -Siw.dot(k.d) / info;
            const Eigen::Vector3d rest = k.d + w_hat * lag;
            if (mahalanobis2(rest, k.S) <= gate2 && lag * lag * info > gate1) {
              kind = FaultKind::tracker_time_shift;
            }
          }
        }
        if (kind == FaultKind::tracker_inconsistent && (self_consistent || bias_offset) && !any_pass &&
            ts.fail_streak + 1 >= p.isolate_after && only_tracker_recently(tracker, t)) {
          // One tracker, persistently off the integration but moving as the gyro says (or at a
          // constant rate offset from it: a changed bias): the integration is the likelier culprit.
          blame_gyro_from = i;
          blame_tracker = false;
          if (bias_offset) new_bias = s.bias_B - *bias_offset;
        }
      }
      if (blame_gyro_from && *blame_gyro_from == i) {
        restart_reference(t, *k.sol, new_bias.value_or(s.bias_B));
        ts.last_discrepancy.reset();
        report(FaultKind::gyro_star_disagreement, std::nullopt, t, t, 1, true,
               "star attitudes agree among themselves but not with the gyro integration; reference restarted");
        blame_tracker = false;
        star_rate_check(ts, *k.sol, t);
        ts.last_good = k.sol;
        ts.last_good_t = t;
      } else if (blame_gyro_from) {
        blame_tracker = false;  // agrees with the exposure the reference restarted from
      }
      ts.last = k.sol;
      ts.last_t = t;
      ts.last_pred = q_pred;
      if (blame_tracker) {
        ts.pass_streak = 0;
        ++ts.fail_streak;
        if (kind == FaultKind::tracker_time_shift) {
          FaultEvent& ev = report(kind, tracker, t, t, 1, false);
          const std::size_t idx = static_cast<std::size_t>(&ev - events.data());
          lag_sum[idx] += lag;
          char buf[96];
          std::snprintf(buf, sizeof buf, "time stamps late by %.6g s on average", lag_sum[idx] / static_cast<double>(ev.count));
          ev.detail = buf;
          e.excluded = true;
          e.reason = kind;
        } else {
          exclude(e, kind, t, false, detail);
        }
        if (!ts.isolated && ts.fail_streak >= p.isolate_after) {
          ts.isolated = true;
          report(FaultKind::tracker_isolated, tracker, t, t, 1, false,
                 "failed every cross-check in a row; its exposures are excluded until it agrees again");
        }
      } else {
        ts.fail_streak = 0;
        if (k.pass) ts.last_discrepancy.reset();
        if (ts.isolated) {
          if (++ts.pass_streak >= p.isolate_after) {
            ts.isolated = false;
          } else {
            exclude(e, FaultKind::tracker_isolated, t, false, {});
          }
        }
        if (!e.excluded && !(blame_gyro_from && *blame_gyro_from == i)) {
          if (k.pass) star_rate_check(ts, *k.sol, t);
          ts.last_good = k.sol;
          ts.last_good_t = t;
        }
      }
      const bool used_for_restart = blame_gyro_from && *blame_gyro_from == i;
      if (used_for_restart) {
        out.push_back(std::move(e));  // its attitude is the reference now
      } else {
        release(std::move(e));
      }
    }
  }

  bool only_tracker_recently(std::size_t tracker, double t) const {
    for (std::size_t i = 0; i < trackers.size(); ++i) {
      if (i == tracker) continue;
      if (trackers[i].last_good && t - trackers[i].last_good_t <= 60.0 && !trackers[i].isolated) return false;
    }
    return true;
  }

  void exclude(ScreenedItem& e, FaultKind kind, double t, bool untrustworthy, std::string detail) {
    e.excluded = true;
    e.reason = kind;
    report(kind, e.exposure.tracker, t, t, 1, untrustworthy, std::move(detail));
  }

  void restart_reference(double t, const Solution& s, const Eigen::Vector3d& bias_B) {
    ref.initialize(t, s.q_I_B, s.P(), bias_B);
  }

  // The rate the star attitudes imply, against the gyro's (known or inferred) range.
  void star_rate_check(const TrackerState& ts, const Solution& s, double t) {
    if (!ts.last_good || !(t > ts.last_good_t) || t - ts.last_good_t > kStarRateMaxGap) return;
    if (!std::isfinite(rail.maxCoeff()) && !std::isfinite(rail.minCoeff())) return;
    const double tau = t - ts.last_good_t;
    const Eigen::Vector3d w_B = boxminus(s.q_I_B, ts.last_good->q_I_B) / tau;
    // The true rate the stars imply, in G; the reading adds the bias, bounded by its prior (the
    // reference's estimate may have absorbed the clipped rate).
    const Eigen::Vector3d w_G = R_B_G.transpose() * w_B;
    const double sd = std::sqrt((s.P().trace() + ts.last_good->P().trace()) * gate1) / tau + std::sqrt(gate1) * bias_sigma;
    for (int i = 0; i < 3; ++i) {
      if (std::isfinite(rail[i]) && std::abs(w_G[i]) > rail[i] + sd) {
        report(FaultKind::gyro_saturation, std::nullopt, ts.last_good_t, t, 1, true,
               fmt_rate("star-derived rate beyond the gyro range: ", std::abs(w_G[i])));
        return;
      }
    }
  }
};

FaultMonitor::FaultMonitor(FaultMonitorParameters parameters) : params_(std::move(parameters)) {
  const auto bad = [](const char* what) { throw MekfError(std::string("FaultMonitor: ") + what); };
  if (!(params_.false_alarm_probability > 0.0 && params_.false_alarm_probability < 1.0)) {
    bad("false_alarm_probability must be in (0, 1)");
  }
  if (params_.gyro_range && !(*params_.gyro_range > 0.0 && std::isfinite(*params_.gyro_range))) {
    bad("gyro_range must be finite and > 0");
  }
  if (params_.rail_repeats < 2) bad("rail_repeats must be >= 2");
  if (!(params_.max_angular_acceleration >= 0.0 && std::isfinite(params_.max_angular_acceleration))) {
    bad("max_angular_acceleration must be finite and >= 0");
  }
  if (params_.isolate_after < 1) bad("isolate_after must be >= 1");
  if (params_.max_candidates < 1) bad("max_candidates must be >= 1");
  if (!(params_.merge_gap >= 0.0)) bad("merge_gap must be >= 0");
  impl_ = std::make_unique<Impl>(params_);  // the reference MEKF validates the rest
}

FaultMonitor::~FaultMonitor() = default;

void FaultMonitor::add_gyro(const GyroSample& sample) { impl_->add_gyro(sample); }
void FaultMonitor::add_exposure(const StarExposure& exposure) { impl_->add_exposure(exposure); }
void FaultMonitor::finish() { impl_->finish(); }
bool FaultMonitor::confirmed() const { return impl_->confirmed; }
const std::vector<FaultEvent>& FaultMonitor::events() const { return impl_->events; }

void FaultMonitor::take_output(std::vector<ScreenedItem>& out) {
  out.clear();
  out.swap(impl_->out);  // both keep their capacity
}

std::vector<ScreenedItem> FaultMonitor::take_output() {
  std::vector<ScreenedItem> out = std::move(impl_->out);
  impl_->out.clear();
  return out;
}

}  // namespace hamilton
