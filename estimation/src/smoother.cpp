#include <hamilton/estimation/smoother.hpp>

#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <limits>
#include <optional>

namespace hamilton {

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
  const double* base = cal_data_.data() + (records_.size() - 1) * cal_stride();
  const Eigen::Index n = cal_n_;
  e.x = Eigen::Map<const Eigen::VectorXd>(base, n);
  e.covariance = Eigen::Map<const Eigen::MatrixXd>(base + 7 * n, n, n);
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
    const std::size_t at = cal_data_.size();
    cal_data_.resize(at + cal_stride());
    double* base = cal_data_.data() + at;
    Eigen::Map<Eigen::VectorXd>(base, n) = c->c;
    Eigen::Map<Eigen::MatrixXd>(base + n, 6, n) = c->P_xc;
    Eigen::Map<Eigen::MatrixXd>(base + 7 * n, n, n) = c->P_cc;
    Eigen::Map<Eigen::MatrixXd>(base + 7 * n + n * n, 6, n) = c->P_xc_pred;
    Eigen::Map<Eigen::MatrixXd>(base + 13 * n + n * n, 6, n) = c->Phi_xc;
  }
  EpochRecord r;
  r.t = epoch.t;
  r.linked = epoch.linked && !records_.empty();
  r.q_I_B = epoch.q_I_B;
  r.q_pred_I_B = epoch.q_pred_I_B;
  r.bias_B = epoch.bias_B;
  r.bias_pred_B = epoch.bias_pred_B;
  r.P = epoch.P;
  r.P_pred = epoch.P_pred;
  r.Phi = epoch.Phi;
  records_.push_back(r);
}

namespace {

// The augmented nominal state and covariance of [δθ; δb; δc].
struct AugNominal {
  Quaternion q = Quaternion::identity();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  Eigen::VectorXd c;
  Eigen::MatrixXd P;
};

// J P Jᵀ for J = diag(J₃, I): only the attitude rows and columns change.
void transport_attitude(const Eigen::Matrix3d& J3, Eigen::MatrixXd& P) {
  P.topRows<3>() = (J3 * P.topRows<3>()).eval();
  P.leftCols<3>() = (P.leftCols<3>() * J3.transpose()).eval();
}

// rts_step over the augmented state (the file comment of smoother.hpp): the same recursion, with
// the calibration's tangent vector Euclidean, written for the structure of a constant c. The
// augmented transition is Φₐ = [[Φ, Ψ], [0, I]] and Qₐ has no c rows, so the predicted covariance's
// c columns are those of Φₐ P_k, and the gain C = P_k Φₐᵀ P_pred⁻¹ has the c rows [0 I] exactly
// (the smoothed c is the later one: a constant). Only its 6 state rows C_x are solved for, and
// C ΔP Cᵀ is assembled from C_x ΔP: 6 right-hand sides instead of 6 + n, and no (6 + n)³ products.
AugNominal aug_rts_step(const AugNominal& filtered, const AugNominal& pred, const Matrix6d& Phi,
                        const Eigen::Ref<const Eigen::MatrixXd>& Psi, const AugNominal& next) {
  const Eigen::Index N = filtered.P.rows();
  const Eigen::Index n = N - 6;
  Eigen::VectorXd d(N);
  d.head<3>() = boxminus(next.q, pred.q);
  d.segment<3>(3) = next.b - pred.b;
  d.tail(n) = next.c - pred.c;
  Eigen::MatrixXd D = next.P;  // P_next − P_pred, P_next carried to the prediction's tangent space
  transport_attitude(right_jacobian_inverse(Eigen::Vector3d(d.head<3>())), D);
  D -= pred.P;
  // The state columns of Φₐ P_k, and C_xᵀ = P_pred⁻¹ (Φₐ P_k)[:, x].
  Eigen::MatrixXd Gx(N, 6);
  Gx.topRows<6>().noalias() = Phi * filtered.P.topLeftCorner<6, 6>();
  Gx.topRows<6>().noalias() += Psi * filtered.P.bottomLeftCorner(n, 6);
  Gx.bottomRows(n) = filtered.P.bottomLeftCorner(n, 6);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(pred.P);
  const Eigen::MatrixXd Cx = ldlt.solve(Gx).transpose();  // 6 × N
  const Vector6d dx = Cx * d;
  const Eigen::MatrixXd CxD = Cx * D;  // 6 × N: the state rows of C ΔP
  Eigen::MatrixXd P = filtered.P;
  P.topLeftCorner<6, 6>().noalias() += CxD * Cx.transpose();
  P.topRightCorner(6, n) += CxD.rightCols(n);
  P.bottomLeftCorner(n, 6) += CxD.rightCols(n).transpose();
  P.bottomRightCorner(n, n) += D.bottomRightCorner(n, n);
  AugNominal out;
  out.q = boxplus(filtered.q, Eigen::Vector3d(dx.head<3>()));
  out.b = filtered.b + dx.tail<3>();
  out.c = filtered.c + d.tail(n);
  transport_attitude(right_jacobian(Eigen::Vector3d(dx.head<3>())), P);
  out.P = 0.5 * (P + P.transpose());
  return out;
}

}  // namespace

std::vector<SmoothedEpoch> RtsSmoother::smooth_calibrated() const {
  std::vector<SmoothedEpoch> out(records_.size());
  if (records_.empty()) return out;
  const Eigen::Index n = cal_n_, N = 6 + n;
  const std::size_t stride = cal_stride();
  auto filtered_at = [&](std::size_t k) {
    const EpochRecord& r = records_[k];
    const double* base = cal_data_.data() + k * stride;
    AugNominal a;
    a.q = r.q_I_B;
    a.b = r.bias_B;
    a.c = Eigen::Map<const Eigen::VectorXd>(base, n);
    a.P.resize(N, N);
    a.P.topLeftCorner<6, 6>() = r.P;
    a.P.topRightCorner(6, n) = Eigen::Map<const Eigen::MatrixXd>(base + n, 6, n);
    a.P.bottomLeftCorner(n, 6) = a.P.topRightCorner(6, n).transpose();
    a.P.bottomRightCorner(n, n) = Eigen::Map<const Eigen::MatrixXd>(base + 7 * n, n, n);
    return a;
  };
  auto to_out = [](double t, const AugNominal& a) {
    SmoothedEpoch e;
    e.t = t;
    e.q_I_B = canonical(a.q);
    e.bias_B = a.b;
    e.P = a.P.topLeftCorner<6, 6>();
    return e;
  };
  const std::size_t ne = records_.size();
  AugNominal next = filtered_at(ne - 1);
  out[ne - 1] = to_out(records_[ne - 1].t, next);
  for (std::size_t k = ne - 1; k-- > 0;) {
    const EpochRecord& r1 = records_[k + 1];
    AugNominal filtered = filtered_at(k);
    if (!r1.linked) {
      next = std::move(filtered);
    } else {
      // The prediction at k+1: c is constant, so its predicted mean and P_cc are the filtered ones at k.
      const double* base1 = cal_data_.data() + (k + 1) * stride;
      AugNominal pred;
      pred.q = r1.q_pred_I_B;
      pred.b = r1.bias_pred_B;
      pred.c = filtered.c;
      pred.P = filtered.P;
      pred.P.topLeftCorner<6, 6>() = r1.P_pred;
      pred.P.topRightCorner(6, n) = Eigen::Map<const Eigen::MatrixXd>(base1 + 7 * n + n * n, 6, n);
      pred.P.bottomLeftCorner(n, 6) = pred.P.topRightCorner(6, n).transpose();
      next = aug_rts_step(filtered, pred, r1.Phi, Eigen::Map<const Eigen::MatrixXd>(base1 + 13 * n + n * n, 6, n), next);
    }
    out[k] = to_out(records_[k].t, next);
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
