#include <hamilton/estimation/smoother.hpp>

#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include <algorithm>
#include <cstdlib>
#include <limits>
#include <new>
#include <optional>
#include <type_traits>

namespace hamilton {

namespace smoother_storage {

void* allocate_smoother_block() {
  void* p = std::aligned_alloc(kSmootherBlockBytes, kSmootherBlockBytes);
  if (!p) throw std::bad_alloc();
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  // Advice only: without transparent huge pages the block is faulted in 4 KiB pages as before.
  (void)madvise(p, kSmootherBlockBytes, MADV_HUGEPAGE);
#endif
  return p;
}

void release_smoother_block(void* p) noexcept { std::free(p); }

}  // namespace smoother_storage

namespace {

struct Nominal {
  Quaternion q = Quaternion::identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Matrix6d P = Matrix6d::Zero();
};

Matrix6d tangent_transport(const Eigen::Vector3d& dtheta, bool inverse) {
  Matrix6d J = Matrix6d::Identity();
  J.topLeftCorner<3, 3>() = inverse ? right_jacobian_inverse(dtheta) : right_jacobian(dtheta);
  return J;
}

// One backward RTS step in the reset error state. `filtered` is the estimate at k (about which
// the filter's error state at k is zero-mean), `pred` the prediction at k+1 from it with the
// transition Phi, `next` the smoothed estimate at k+1.
Nominal rts_step(const Nominal& filtered, const Nominal& pred, const Matrix6d& Phi, const Nominal& next) {
  // The smoothed k+1 as a tangent vector at the prediction, with its covariance carried there:
  // next.q ⊞ ε = pred.q ⊞ (d + J_r⁻¹(d) ε) to first order in ε.
  Vector6d d;
  d.head<3>() = boxminus(next.q, pred.q);
  d.tail<3>() = next.b - pred.b;
  const Matrix6d Jin = tangent_transport(d.head<3>(), true);
  const Matrix6d P_next = Jin * next.P * Jin.transpose();
  // C = P_k Φᵀ P_pred⁻¹, from P_pred Cᵀ = Φ P_k (P_pred is SPD; LDLT tolerates poor scaling).
  const Eigen::LDLT<Matrix6d> ldlt(pred.P);
  const Matrix6d C = ldlt.solve(Phi * filtered.P).transpose();
  const Vector6d dx = C * d;
  Matrix6d P = filtered.P + C * (P_next - pred.P) * C.transpose();
  Nominal out;
  out.q = boxplus(filtered.q, Eigen::Vector3d(dx.head<3>()));
  out.b = filtered.b + dx.tail<3>();
  const Matrix6d Jout = tangent_transport(dx.head<3>(), false);
  P = Jout * P * Jout.transpose();
  out.P = 0.5 * (P + P.transpose());
  return out;
}

// Where the parts of one epoch's calibration record start (smoother.hpp, cal_stride()).
struct CalOffsets {
  explicit CalOffsets(Eigen::Index n) : P_xc(n), P_cc(7 * n), Phi_xc(7 * n + n * (n + 1) / 2) {}
  Eigen::Index c = 0, P_xc, P_cc, Phi_xc;
};

// The symmetric P_cc from its lower triangle stored by columns.
void unpack_symmetric(const double* tri, Eigen::Ref<Eigen::MatrixXd> S) {
  const Eigen::Index n = S.rows();
  for (Eigen::Index j = 0; j < n; ++j) {
    for (Eigen::Index i = j; i < n; ++i) S(i, j) = S(j, i) = *tri++;
  }
}

SmoothedEpoch to_output(double t, const Nominal& n) {
  SmoothedEpoch e;
  e.t = t;
  e.q_I_B = canonical(n.q);
  e.bias_B = n.b;
  e.P = n.P;
  return e;
}

Nominal from_output(const SmoothedEpoch& e) {
  Nominal n;
  n.q = e.q_I_B;
  n.b = e.bias_B;
  n.P = e.P;
  return n;
}

}  // namespace

RtsSmoother::RtsSmoother(GyroModel gyro, CalibrationLayout layout, Eigen::VectorXd prior_sigma)
    : gyro_(std::move(gyro)), cal_layout_(std::move(layout)), cal_prior_sigma_(std::move(prior_sigma)) {
  if (cal_prior_sigma_.size() != cal_layout_.size()) {
    throw SmootherError("RtsSmoother: prior_sigma must have one element per calibration parameter");
  }
  cal_n_ = cal_layout_.size();
  if (cal_n_ > 0) cal_blocks_ = smoother_storage::BlockArena<double>(cal_stride());
}

RtsSmoother::RtsSmoother(const Mekf& filter)
    : RtsSmoother(filter.parameters().gyro, filter.calibration().layout, filter.calibration().prior_sigma) {}

CalibrationEstimate RtsSmoother::calibration() const {
  CalibrationEstimate e;
  if (cal_n_ == 0) return e;
  e.layout = cal_layout_;
  e.prior_sigma = cal_prior_sigma_;
  if (records_.empty()) {
    e.x = Eigen::VectorXd::Zero(cal_n_);
    e.covariance = cal_prior_sigma_.array().square().matrix().asDiagonal();
    return e;
  }
  const double* base = cal_at(records_.size() - 1);
  const Eigen::Index n = cal_n_;
  const CalOffsets o(n);
  e.x = Eigen::Map<const Eigen::VectorXd>(base + o.c, n);
  e.covariance.resize(n, n);
  unpack_symmetric(base + o.P_cc, e.covariance);
  return e;
}

void RtsSmoother::add(const MekfEpoch& epoch) {
  if (epoch.kind != MekfEpoch::Kind::measurement) return;
  if (!records_.empty() && !(epoch.t > records_.back().t)) {
    throw SmootherError("RtsSmoother::add: measurement epochs must be in increasing time order");
  }
  if (cal_n_ == 0 && epoch.calibration) {
    throw SmootherError(
        "RtsSmoother::add: an epoch of a calibrating filter needs a calibrating smoother (RtsSmoother(const Mekf&))");
  }
  if (cal_n_ > 0) {
    const Eigen::Index n = cal_n_;
    const MekfEpochCalibration* c = epoch.calibration ? &*epoch.calibration : nullptr;
    if (!c || c->c.size() != n || c->P_xc.rows() != 6 || c->P_xc.cols() != n || c->P_cc.rows() != n ||
        c->P_cc.cols() != n || c->P_xc_pred.rows() != 6 || c->P_xc_pred.cols() != n || c->Phi_xc.rows() != 6 ||
        c->Phi_xc.cols() != n) {
      throw SmootherError("RtsSmoother::add: the epoch's calibration part does not match the smoother's layout");
    }
    if (!(c->Phi_xc.bottomRows<3>().array() == 0.0).all()) {
      throw SmootherError("RtsSmoother::add: the bias rows of the epoch's Phi_xc must be zero");
    }
    double* base = cal_blocks_.append();
    const CalOffsets o(n);
    Eigen::Map<Eigen::VectorXd>(base + o.c, n) = c->c;
    Eigen::Map<Eigen::MatrixXd>(base + o.P_xc, 6, n) = c->P_xc;
    double* tri = base + o.P_cc;
    for (Eigen::Index j = 0; j < n; ++j) {
      for (Eigen::Index i = j; i < n; ++i) *tri++ = c->P_cc(i, j);
    }
    Eigen::Map<Eigen::MatrixXd>(base + o.Phi_xc, 3, n) = c->Phi_xc.topRows<3>();
  }
  const bool linked = epoch.linked && !records_.empty();
  EpochRecord& r = *records_.append();  // written in place: no temporary copy of ~1 KB
  r.t = epoch.t;
  r.linked = linked;
  r.q_I_B = epoch.q_I_B;
  r.q_pred_I_B = epoch.q_pred_I_B;
  r.bias_B = epoch.bias_B;
  r.bias_pred_B = epoch.bias_pred_B;
  r.P = epoch.P;
  r.P_pred = epoch.P_pred;
  r.Phi = epoch.Phi;
}

namespace {

// The augmented nominal state and covariance of [δθ; δb; δc], for an augmented size NN known at
// compile time (the common layouts: smooth_calibrated()) or Eigen::Dynamic.
template <int NN>
struct AugNominal {
  explicit AugNominal(Eigen::Index N) : c(N - 6), P(N, N) {}
  Quaternion q = Quaternion::identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Eigen::VectorXd c;
  Eigen::Matrix<double, NN, NN> P;
};

// The work matrices of one backward step, sized once for the whole pass: the pass allocates
// nothing per epoch (and, for a fixed NN, nothing at all: everything is on the stack).
template <int NN>
struct AugWork {
  using MatN = Eigen::Matrix<double, NN, NN>;
  explicit AugWork(Eigen::Index N)
      : d(N), D(N, N), pred_P(N, N), Gx(N, 6), CxT(N, 6), Cx(6, N), CxD(6, N), P(N, N), rows(3, N), cols(N, 3),
        llt(N), ldlt(N), F(Eigen::MatrixXd::Zero(6, N - 6)), X(6, N - 6), Pcc(N - 6, N - 6) {}
  Eigen::Matrix<double, NN, 1> d;
  MatN D, pred_P;
  Eigen::Matrix<double, NN, 6> Gx, CxT;
  Eigen::Matrix<double, 6, NN> Cx, CxD;
  MatN P;
  Eigen::Matrix<double, 3, NN> rows;
  Eigen::Matrix<double, NN, 3> cols;
  Eigen::LLT<MatN> llt;
  Eigen::LDLT<MatN> ldlt;  // only when the Cholesky fails (pred_P not numerically positive definite)
  Eigen::MatrixXd F, X, Pcc;  // Φ_xc (bias rows zero), the predicted P_xc, the filtered P_cc
  Matrix6d phi_T;
};

// J P Jᵀ for J = diag(J₃, I): only the attitude rows and columns change (through w.rows, w.cols).
template <int NN>
void transport_attitude(const Eigen::Matrix3d& J3, Eigen::Matrix<double, NN, NN>& P, AugWork<NN>& w) {
  w.rows.noalias() = J3 * P.template topRows<3>();
  P.template topRows<3>() = w.rows;
  w.cols.noalias() = P.template leftCols<3>() * J3.transpose();
  P.template leftCols<3>() = w.cols;
}

// rts_step over the augmented state (the file comment of smoother.hpp): the same recursion, with
// the calibration's tangent vector Euclidean, written for the structure of a constant c. The
// augmented transition is Φₐ = [[Φ, Ψ], [0, I]] and Qₐ has no c rows, so the predicted covariance's
// c columns are those of Φₐ P_k, and the gain C = P_k Φₐᵀ P_pred⁻¹ has the c rows [0 I] exactly
// (the smoothed c is the later one: a constant). Only its 6 state rows C_x are solved for, and
// C ΔP Cᵀ is assembled from C_x ΔP: 6 right-hand sides instead of 6 + n, and no (6 + n)³ products.
// Ψ's bias rows are zero (the gyro error enters through the attitude), so only its 3 attitude rows
// Ψ_θ are used. `pred_P` is the predicted covariance, `next` the smoothed k+1 on entry and the
// smoothed k on return.
template <int NN>
void aug_rts_step(const AugNominal<NN>& filtered, const Quaternion& pred_q, const Eigen::Vector3d& pred_b,
                  const Eigen::Matrix<double, NN, NN>& pred_P, const Matrix6d& Phi,
                  const Eigen::Ref<const Eigen::MatrixXd>& Psi_att, AugNominal<NN>& next, AugWork<NN>& w) {
  const Eigen::Index N = filtered.P.rows();
  const Eigen::Index n = N - 6;
  // The calibration blocks with their size at compile time too: with a dynamic n × 6 block, the
  // product with Ψ_θ below goes through Eigen's general GEMM, whose call and packing overhead was
  // most of this step's cost.
  constexpr int NC = NN == Eigen::Dynamic ? Eigen::Dynamic : NN - 6;
  const auto Pcx = filtered.P.template block<NC, 6>(6, 0, n, 6);
  auto& d = w.d;
  d.template head<3>() = boxminus(next.q, pred_q);
  d.template segment<3>(3) = next.b - pred_b;
  d.template segment<NC>(6, n) = next.c - filtered.c;  // the predicted c is the filtered one
  auto& D = w.D;  // P_next − P_pred, P_next carried to the prediction's tangent space
  D = next.P;
  transport_attitude<NN>(right_jacobian_inverse(Eigen::Vector3d(d.template head<3>())), D, w);
  D -= pred_P;
  // The state columns of Φₐ P_k, and C_xᵀ = P_pred⁻¹ (Φₐ P_k)[:, x].
  auto& Gx = w.Gx;
  Gx.template topRows<6>().noalias() = Phi * filtered.P.template topLeftCorner<6, 6>();
  Gx.template topRows<3>().noalias() += Eigen::Map<const Eigen::Matrix<double, 3, NC>, 0, Eigen::OuterStride<>>(
                                             Psi_att.data(), 3, n, Eigen::OuterStride<>(Psi_att.outerStride())) *
                                         Pcx;
  Gx.template block<NC, 6>(6, 0, n, 6) = Pcx;
  // P_pred is a covariance: an unpivoted Cholesky, fixed size, instead of the pivoted LDLT (whose
  // pivot search and transpositions cost more than the factorization itself at this size); the
  // LDLT remains for a P_pred that is not numerically positive definite.
  w.llt.compute(pred_P);
  if (w.llt.info() == Eigen::Success) {
    // L Lᵀ Y = G by substitution, the 6 right-hand sides at once (Eigen's multi-RHS triangular
    // solve is a blocked general kernel: slow at this size).
    auto& Y = w.CxT;
    Y = Gx;
    const auto& L = w.llt.matrixLLT();  // lower triangle = L
    for (Eigen::Index i = 0; i < N; ++i) {
      for (Eigen::Index j = 0; j < i; ++j) Y.row(i) -= L(i, j) * Y.row(j);
      Y.row(i) /= L(i, i);
    }
    for (Eigen::Index i = N; i-- > 0;) {
      for (Eigen::Index j = i + 1; j < N; ++j) Y.row(i) -= L(j, i) * Y.row(j);
      Y.row(i) /= L(i, i);
    }
  } else {
    w.ldlt.compute(pred_P);
    w.CxT = w.ldlt.solve(Gx);
  }
  const auto& Cx = w.Cx;  // 6 × N
  w.Cx = w.CxT.transpose();
  const Vector6d dx = Cx * d;
  // Coefficient-based products: at these sizes Eigen's GEMM spends more in its call and packing
  // than in the arithmetic.
  w.CxD.noalias() = Cx.lazyProduct(D);  // 6 × N: the state rows of C ΔP
  auto& P = w.P;
  P = filtered.P;
  P.template topLeftCorner<6, 6>().noalias() += w.CxD.lazyProduct(Cx.transpose());
  const auto CxD_c = w.CxD.template block<6, NC>(0, 6, 6, n);
  P.template block<6, NC>(0, 6, 6, n) += CxD_c;
  P.template block<NC, 6>(6, 0, n, 6) += CxD_c.transpose();
  P.template block<NC, NC>(6, 6, n, n) += D.template block<NC, NC>(6, 6, n, n);
  next.q = boxplus(filtered.q, Eigen::Vector3d(dx.head<3>()));
  next.b = filtered.b + dx.tail<3>();
  next.c = filtered.c + d.template segment<NC>(6, n);
  transport_attitude<NN>(right_jacobian(Eigen::Vector3d(dx.head<3>())), P, w);
  next.P = 0.5 * (P + P.transpose());
}

}  // namespace

std::vector<SmoothedEpoch> RtsSmoother::smooth_calibrated() const {
  std::vector<SmoothedEpoch> out(records_.size());
  if (records_.empty()) return out;
  const Eigen::Index n = cal_n_, N = 6 + n;
  auto run = [&]<int NN>(std::integral_constant<int, NN>) {
  const CalOffsets o(n);
  auto load_filtered = [&](std::size_t k, AugNominal<NN>& a) {
    const EpochRecord& r = records_[k];
    const double* base = cal_at(k);
    a.q = r.q_I_B;
    a.b = r.bias_B;
    a.c = Eigen::Map<const Eigen::VectorXd>(base + o.c, n);
    a.P.template topLeftCorner<6, 6>() = r.P;
    a.P.topRightCorner(6, n) = Eigen::Map<const Eigen::MatrixXd>(base + o.P_xc, 6, n);
    a.P.bottomLeftCorner(n, 6) = a.P.topRightCorner(6, n).transpose();
    unpack_symmetric(base + o.P_cc, a.P.bottomRightCorner(n, n));
  };
  auto to_out = [](double t, const AugNominal<NN>& a) {
    SmoothedEpoch e;
    e.t = t;
    e.q_I_B = canonical(a.q);
    e.bias_B = a.b;
    e.P = a.P.template topLeftCorner<6, 6>();
    return e;
  };
  const std::size_t ne = records_.size();
  AugNominal<NN> next(N), filtered(N);
  AugWork<NN> w(N);
  load_filtered(ne - 1, next);
  out[ne - 1] = to_out(records_[ne - 1].t, next);
  for (std::size_t k = ne - 1; k-- > 0;) {
    const EpochRecord& r1 = records_[k + 1];
    if (!r1.linked) {
      load_filtered(k, next);
    } else {
      load_filtered(k, filtered);
      // The prediction at k+1: c is constant, so its predicted mean and P_cc are the filtered ones at k,
      // and its predicted P_xc is Φ P_xc,k + Φ_xc P_cc,k, formed here as the filter formed it
      // (mekf.cpp, current_calibrated_covariance) instead of being stored.
      const double* base1 = cal_at(k + 1);
      const Eigen::Map<const Eigen::MatrixXd> Psi_att(base1 + o.Phi_xc, 3, n);
      // The same expression types as there (Φ as the transpose of Φᵀ, dynamic F and P_cc), so that
      // Eigen evaluates the same products in the same order: the result is bit-identical.
      w.F.topRows(3) = Psi_att;
      w.Pcc = filtered.P.bottomRightCorner(n, n);
      w.phi_T = r1.Phi.transpose();
      w.X.noalias() = w.phi_T.transpose() * Eigen::Map<const Eigen::MatrixXd>(cal_at(k) + o.P_xc, 6, n);
      w.X.noalias() += w.F * w.Pcc;
      auto& pred_P = w.pred_P;
      pred_P.template topLeftCorner<6, 6>() = r1.P_pred;
      pred_P.topRightCorner(6, n) = w.X;
      pred_P.bottomLeftCorner(n, 6) = pred_P.topRightCorner(6, n).transpose();
      pred_P.bottomRightCorner(n, n) = filtered.P.bottomRightCorner(n, n);
      aug_rts_step<NN>(filtered, r1.q_pred_I_B, r1.bias_pred_B, pred_P, r1.Phi, Psi_att, next, w);
    }
    out[k] = to_out(records_[k].t, next);
  }
  };
  // The augmented size at compile time for the common layouts (as Mekf::update_with_stars_calibrated):
  // gyro (15), gyro and latency of one or two trackers (16, 17), gyro, alignment and latency of two
  // trackers (20); any other size runs the same code on dynamic matrices.
  switch (6 + cal_n_) {
    case 15: run(std::integral_constant<int, 15>{}); break;
    case 16: run(std::integral_constant<int, 16>{}); break;
    case 17: run(std::integral_constant<int, 17>{}); break;
    case 20: run(std::integral_constant<int, 20>{}); break;
    default: run(std::integral_constant<int, Eigen::Dynamic>{}); break;
  }
  return out;
}

std::vector<SmoothedEpoch> RtsSmoother::smooth() const {
  if (cal_n_ > 0) return smooth_calibrated();
  std::vector<SmoothedEpoch> out(records_.size());
  if (records_.empty()) return out;
  const std::size_t n = records_.size();
  Nominal next{records_[n - 1].q_I_B, records_[n - 1].bias_B, records_[n - 1].P};
  out[n - 1] = to_output(records_[n - 1].t, next);
  for (std::size_t k = n - 1; k-- > 0;) {
    const EpochRecord& r = records_[k];
    const EpochRecord& r1 = records_[k + 1];
    const Nominal filtered{r.q_I_B, r.bias_B, r.P};
    if (!r1.linked) {
      next = filtered;  // a segment ends here: no later information reaches it
    } else {
      next = rts_step(filtered, Nominal{r1.q_pred_I_B, r1.bias_pred_B, r1.P_pred}, r1.Phi, next);
    }
    out[k] = to_output(r.t, next);
  }
  return out;
}

namespace {

// A state of the forward pass again between two epochs, with the transition that led to it.
struct IntervalNode {
  double t = 0.0;
  Nominal x;
  Matrix6d Phi = Matrix6d::Identity();  // from the previous node
};

}  // namespace

std::size_t RtsSmoother::interval_bytes_per_sample() { return sizeof(IntervalNode) + sizeof(Nominal); }

std::vector<SmoothedEpoch> RtsSmoother::smooth_at(std::span<const GyroSample> gyro,
                                                  const std::vector<SmoothedEpoch>& smoothed) const {
  std::vector<SmoothedEpoch> out;
  std::size_t j = 0;
  smooth_at(
      [&](GyroSample& g) {
        if (j == gyro.size()) return false;
        g = gyro[j++];
        return true;
      },
      smoothed, [&](const SmoothedEpoch& e) { out.push_back(e); });
  return out;
}

void RtsSmoother::smooth_at(const std::function<bool(GyroSample&)>& next_gyro,
                            const std::vector<SmoothedEpoch>& smoothed,
                            const std::function<void(const SmoothedEpoch&)>& out) const {
  if (smoothed.size() != records_.size()) {
    throw SmootherError("RtsSmoother::smooth_at: `smoothed` must be the result of smooth()");
  }
  if (records_.empty()) return;
  const std::size_t ne = records_.size();
  // One sample of look-ahead: the sample that ends an interval also starts the next one.
  GyroSample g;
  bool have = next_gyro(g);
  while (have && g.t < records_[0].t) have = next_gyro(g);

  // The body rate of a sample: the mounting, and when calibrating the smoothed gyro error k̂.
  std::optional<Eigen::Matrix3d> rate_matrix;
  if (cal_n_ > 0) {
    if (const auto o = cal_layout_.gyro()) {
      const Eigen::VectorXd c = calibration().x;
      const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() + gyro_error_matrix(c.segment<9>(*o));
      rate_matrix = to_rotation_matrix(gyro_.q_B_G) * A.inverse();
    }
  }
  std::vector<IntervalNode> nodes;
  std::vector<Nominal> result;
  for (std::size_t k = 0; k < ne; ++k) {
    const EpochRecord& r = records_[k];
    while (have && g.t == r.t) {
      SmoothedEpoch e = smoothed[k];
      e.t = g.t;
      out(e);
      have = next_gyro(g);
    }
    const bool last = k + 1 == ne;
    const double t_end = last ? std::numeric_limits<double>::infinity() : records_[k + 1].t;
    // Only an interval that ends at a linked epoch has a backward pass, and only it needs its
    // samples held; the others get the forward prediction, passed on as it is computed.
    const bool backward = !last && records_[k + 1].linked;

    // Forward again from the filtered epoch k, sample by sample, as the MEKF did.
    nodes.clear();
    nodes.push_back(IntervalNode{r.t, Nominal{r.q_I_B, r.bias_B, r.P}, Matrix6d::Identity()});
    bool reached_end = false;
    while (have) {
      const IntervalNode& n0 = nodes.back();
      const double t1 = std::min(g.t, t_end);
      const double dt = t1 - n0.t;
      const Eigen::Vector3d w =
          (rate_matrix ? Eigen::Vector3d(*rate_matrix * g.omega_G) : rotate(gyro_.q_B_G, g.omega_G)) - n0.x.b;
      const ErrorTransition tr = gyro_error_transition(w, dt, gyro_.arw, gyro_.rrw);
      IntervalNode nd;
      nd.t = t1;
      nd.x.q = propagate(n0.x.q, w, dt);
      nd.x.b = n0.x.b;
      nd.x.P = tr.Phi * n0.x.P * tr.Phi.transpose() + tr.Q;
      nd.x.P = 0.5 * (nd.x.P + nd.x.P.transpose()).eval();
      nd.Phi = tr.Phi;
      if (t1 == t_end) {
        // The sample at or after the next epoch is not consumed: it belongs to the next interval.
        nodes.push_back(nd);
        reached_end = true;
        break;
      }
      if (backward) {
        nodes.push_back(nd);
      } else {
        out(to_output(nd.t, nd.x));
        nodes.back() = nd;
      }
      have = next_gyro(g);
    }
    if (!backward) continue;
    // nodes[1 .. m] are the gyro samples strictly inside (t_k, t_end), then t_end if reached.
    const std::size_t inside = nodes.size() - 1 - (reached_end ? 1 : 0);
    result.assign(nodes.size(), Nominal{});
    if (reached_end) {
      result.back() = from_output(smoothed[k + 1]);
      for (std::size_t s = nodes.size() - 1; s-- > 1;) {
        result[s] = rts_step(nodes[s].x, nodes[s + 1].x, nodes[s + 1].Phi, result[s + 1]);
      }
    } else {
      for (std::size_t s = 1; s < nodes.size(); ++s) result[s] = nodes[s].x;
    }
    for (std::size_t s = 1; s <= inside; ++s) out(to_output(nodes[s].t, result[s]));
  }
}

}  // namespace hamilton
