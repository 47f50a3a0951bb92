#include <hamilton/estimation/mekf.hpp>

#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/calibration.hpp>
#include <hamilton/estimation/chi_square.hpp>
#include <hamilton/estimation/wahba.hpp>

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <type_traits>
#include <utility>

namespace hamilton {

namespace {

constexpr std::size_t kGateTable = 64;
constexpr double kUnitTolerance = 1e-6;

bool finite3(const Eigen::Vector3d& v) { return v.allFinite(); }

bool is_unit_vector(const Eigen::Vector3d& v) {
  // |‖v‖ − 1| ≤ tol without the square root for every vector that is clearly inside or outside
  // (‖v‖² against (1 ± tol)² with a margin far above its rounding); the exact test decides the
  // rest, so the verdict is always the exact test's. NaN and ±inf fail both comparisons.
  constexpr double lo = (1.0 - kUnitTolerance) * (1.0 - kUnitTolerance) + 1e-12;
  constexpr double hi = (1.0 + kUnitTolerance) * (1.0 + kUnitTolerance) - 1e-12;
  const double n2 = v.squaredNorm();
  if (n2 >= lo && n2 <= hi) return true;
  return finite3(v) && std::abs(v.norm() - 1.0) <= kUnitTolerance;
}

bool is_unit_quaternion(const Quaternion& q) { return q.xyzw().allFinite() && q.is_unit(kUnitTolerance); }

// True when the bottom rows of Φ are exactly [0 I], the form of every product of transitions.
bool bottom_rows_are_0_I(const Matrix6d& Phi) {
  return (Phi.bottomRows<3>().array() == Matrix6d::Identity().bottomRows<3>().array()).all();
}

void symmetrize(Matrix6d& P) { P = 0.5 * (P + P.transpose()).eval(); }

double max_eigenvalue(const Eigen::Matrix3d& A) {
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A, Eigen::EigenvaluesOnly).eigenvalues().maxCoeff();
}

bool is_spd(const Eigen::MatrixXd& A) {
  if (!A.allFinite()) return false;
  const double scale = A.cwiseAbs().maxCoeff();
  if ((A - A.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return false;
  Eigen::LLT<Eigen::MatrixXd> llt(0.5 * (A + A.transpose()));
  return llt.info() == Eigen::Success;
}

void check_probability(double p, const char* name) {
  if (!(p > 0.0 && p < 1.0)) throw MekfError(std::string("MekfParameters: ") + name + " must be in (0, 1)");
}

void check_nonnegative(double v, const char* name) {
  if (!(std::isfinite(v) && v >= 0.0)) {
    throw MekfError(std::string("MekfParameters: ") + name + " must be finite and >= 0");
  }
}

// One star after validation, ready for the update and for QUEST.
struct UsableStar {
  // User-provided, so that emplace_back() does not zero the whole object before the initializers.
  UsableStar() {}
  std::size_t record = 0;  // index into the epoch's record list
  std::size_t tracker = 0;
  StarObservation obs;     // b_S, r_I and sigma (defaulted from the tracker); star_id is not copied
  Eigen::Vector3d b_B;     // measured line of sight in B: filled by Group::quest_of_stars() only
};

struct QuestResult {
  Quaternion q_I_B = Quaternion::identity();
  Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
  bool determines_well = false;
  /// outlier[i]: star i was left out as inconsistent with the others (a misidentified star).
  std::vector<bool> outlier;
};

// The stars of one exposure inside Mekf::Group::stars.
struct ExposureStars {
  std::size_t first = 0, count = 0;
};

// One tracker quaternion after validation: the measurement itself (for the update, through
// tracker_attitude_residual) and its image in B (for an initialization from it).
struct UsableAttitude {
  std::size_t record = 0;  // index into the group's record list
  TrackerAttitude m;       // q_I_S normalized, cov_S symmetrized
  Quaternion q_meas_I_B = Quaternion::identity();     // q_I_S ⊗ q_B_S* with the current mounting
  Eigen::Matrix3d R_B = Eigen::Matrix3d::Identity();  // cov_S rotated into B [rad²]
};

// At most this many processed queue entries are kept for reuse (one per exposure of a group).
constexpr std::size_t kSparePending = 16;

}  // namespace

// The reused storage behind Mekf::Group and the queue (mekf.hpp, Mekf::Workspace).
struct Mekf::Workspace {
  std::vector<UsableStar> stars;
  std::vector<ExposureStars> exposures;
  std::vector<UsableAttitude> attitudes;
  std::vector<std::size_t> accepted;  // update_with_stars: the accepted stars of one exposure
  // Queue entries already processed, with their star vectors (and the stars' strings) still
  // allocated: add_exposure() copies into them.
  std::vector<Pending> spare;
  // The plain star update: the trackers' mountings as rotation matrices R_B_S (to_rotation_matrix
  // of params_.trackers[j].q_B_S), computed at first use.
  std::vector<Eigen::Matrix3d> R_B_S;

  Pending pending_for(const StarExposure& e) {
    Pending p;
    if (!spare.empty()) {
      p = std::move(spare.back());
      spare.pop_back();
    }
    p.t = e.t;
    p.attitude.reset();
    if (p.exposure) {
      *p.exposure = e;  // copy-assignment reuses the vector's and the strings' storage
    } else {
      p.exposure = e;
    }
    return p;
  }
};

Mekf::WorkspaceHandle::~WorkspaceHandle() { delete p_; }

Mekf::Workspace& Mekf::WorkspaceHandle::get() {
  if (!p_) p_ = new Workspace;
  return *p_;
}


double MekfCoefficients::exposure_gate_for(std::size_t n_stars, double probability) const {
  if (n_stars < exposure_gate.size()) return exposure_gate[n_stars];
  return chi_square_quantile(probability, static_cast<int>(2 * n_stars));
}

const char* to_string(Verdict v) {
  switch (v) {
    case Verdict::accepted: return "accepted";
    case Verdict::used_for_initialization: return "used for initialization";
    case Verdict::rejected_star_gate: return "star gate";
    case Verdict::rejected_exposure_gate: return "exposure gate";
    case Verdict::rejected_not_initialized: return "not initialized";
    case Verdict::rejected_invalid: return "invalid";
    case Verdict::rejected_out_of_order: return "out of order";
    case Verdict::rejected_after_last_gyro: return "after last gyro sample";
  }
  return "unknown";
}

Mekf::Mekf(MekfParameters parameters) : params_(std::move(parameters)) {
  const MekfParameters& p = params_;
  check_nonnegative(p.gyro.arw, "gyro.arw");
  check_nonnegative(p.gyro.rrw, "gyro.rrw");
  if (!is_unit_quaternion(p.gyro.q_B_G)) throw MekfError("MekfParameters: gyro.q_B_G must be a unit quaternion");
  if (p.gyro.bias_sigma && !(std::isfinite(*p.gyro.bias_sigma) && *p.gyro.bias_sigma > 0.0)) {
    throw MekfError("MekfParameters: gyro.bias_sigma must be finite and > 0 when given");
  }
  if (!(std::isfinite(p.default_bias_sigma) && p.default_bias_sigma > 0.0)) {
    throw MekfError("MekfParameters: default_bias_sigma must be finite and > 0");
  }
  if (p.samples_per_step == 0) throw MekfError("MekfParameters: samples_per_step must be >= 1");
  if (p.reinit_after_rejections == 0) throw MekfError("MekfParameters: reinit_after_rejections must be >= 1");
  check_probability(p.star_gate_probability, "star_gate_probability");
  check_probability(p.exposure_gate_probability, "exposure_gate_probability");
  check_probability(p.attitude_gate_probability, "attitude_gate_probability");
  check_probability(p.consistency_probability, "consistency_probability");
  check_nonnegative(p.min_star_separation, "min_star_separation");
  if (p.min_star_separation >= 0.5 * std::numbers::pi) throw MekfError("MekfParameters: min_star_separation must be < π/2");
  check_nonnegative(p.reinit_sigma3, "reinit_sigma3");
  check_nonnegative(p.quest_sigma3_max, "quest_sigma3_max");
  for (const StarTracker& tr : p.trackers) {
    if (!is_unit_quaternion(tr.q_B_S)) throw MekfError("MekfParameters: tracker '" + tr.id + "' has a non-unit q_B_S");
    if (!(std::isfinite(tr.sigma) && tr.sigma >= 0.0)) {
      throw MekfError("MekfParameters: tracker '" + tr.id + "' sigma must be finite and >= 0");
    }
  }

  coeffs_.star_gate = chi_square_quantile(p.star_gate_probability, 2);
  coeffs_.attitude_gate = chi_square_quantile(p.attitude_gate_probability, 3);
  coeffs_.bias_sigma = p.gyro.bias_sigma.value_or(p.default_bias_sigma);
  coeffs_.R_B_G = to_rotation_matrix(p.gyro.q_B_G);
  coeffs_.exposure_gate.assign(kGateTable + 1, 0.0);
  coeffs_.consistency.assign(kGateTable + 1, 0.0);
  for (std::size_t n = 1; n <= kGateTable; ++n) {
    coeffs_.exposure_gate[n] = chi_square_quantile(p.exposure_gate_probability, static_cast<int>(2 * n));
    if (n >= 2) coeffs_.consistency[n] = chi_square_quantile(p.consistency_probability, static_cast<int>(2 * n - 3));
  }
  rate_matrix_ = coeffs_.R_B_G;
  if (p.calibration.any()) {
    try {
      cal_layout_ = CalibrationLayout(p.calibration, p.trackers.size());
      cal_prior_sigma_ = cal_layout_.prior_sigma(p.gyro, p.trackers);
    } catch (const CalibrationError& e) {
      std::string message = "MekfParameters: calibration: ";
      message += e.what();
      throw MekfError(message);
    }
    calibrating_ = true;
    const Eigen::Index n = cal_layout_.size();
    state_.c = Eigen::VectorXd::Zero(n);
    state_.P_xc = Eigen::MatrixXd::Zero(6, n);
    state_.P_cc = cal_prior_sigma_.array().square().matrix().asDiagonal();
    state_.Phi_xc_since_epoch = Eigen::MatrixXd::Zero(6, n);
    cal_scratch_ = Eigen::MatrixXd::Zero(6, n);
    trackers_cal_ = p.trackers;
  }
}

CalibrationEstimate Mekf::calibration() const {
  CalibrationEstimate e;
  if (!calibrating_) return e;
  e.layout = cal_layout_;
  e.x = state_.c;
  e.covariance = state_.P_cc;
  e.prior_sigma = cal_prior_sigma_;
  return e;
}

void Mekf::refresh_calibration() {
  if (const auto g = cal_layout_.gyro()) {
    const Eigen::Matrix3d A = Eigen::Matrix3d::Identity() + gyro_error_matrix(state_.c.segment<9>(*g));
    rate_matrix_ = coeffs_.R_B_G * A.inverse();
  }
  for (std::size_t j = 0; j < params_.trackers.size(); ++j) {
    if (const auto o = cal_layout_.alignment(j)) {
      trackers_cal_[j].q_B_S = calibrated_mounting(params_.trackers[j].q_B_S, state_.c.segment<3>(*o));
    }
  }
}

// A calibrating filter brings P_xc and the cross terms of P up to date only at measurement epochs
// (c is constant and has no process noise, so nothing is lost by deferring them). Between two
// epochs state_.P is the 6-state propagation alone, P̃ = Φ P₀ Φᵀ + Q (covariance_step), state_.P_xc
// stays X₀ (its value at the last epoch), and calibration_step only accumulates the transition's
// calibration columns F = Φ_xc since the epoch; with Φ = Φ_since_epoch the augmented transition
// [[Φ, F], [0, I]] gives
//   P_xc = Φ X₀ + F P_cc,   P = P̃ + Φ X₀ Fᵀ + F X₀ᵀ Φᵀ + F P_cc Fᵀ = P̃ + sym(P_xc Fᵀ + F (Φ X₀)ᵀ)
// (sym(M) = (M + Mᵀ)/2). current_calibrated_covariance() forms them; process_group() stores them into state_ (the
// group's updates then work on the true values, and its epoch starts the next interval with
// Φ = I, F = 0); state() and the gyro epochs report them; set_state() goes back.
namespace {

void current_calibrated_covariance(const MekfState& s, const Matrix6d& phi_T, Matrix6d& P, Eigen::MatrixXd& P_xc) {
  const Eigen::MatrixXd& F = s.Phi_xc_since_epoch;
  const Eigen::MatrixXd Y = phi_T.transpose() * s.P_xc;  // Φ X₀
  P_xc = Y;
  P_xc.noalias() += F * s.P_cc;
  Matrix6d D;
  D.noalias() = P_xc * F.transpose();
  D.noalias() += F * Y.transpose();
  P = s.P + 0.5 * (D + D.transpose());
}

}  // namespace

MekfState Mekf::state() const {
  MekfState s = state_;
  s.Phi_since_epoch = phi_T_.transpose();
  if (calibrating_ && state_.status == MekfStatus::initialized) {
    current_calibrated_covariance(state_, phi_T_, s.P, s.P_xc);
  }
  return s;
}

void Mekf::set_state(const MekfState& s) {
  if (!std::isfinite(s.t)) throw MekfError("Mekf::set_state: t must be finite");
  if (s.status == MekfStatus::initialized) {
    if (!is_unit_quaternion(s.q_I_B)) throw MekfError("Mekf::set_state: q_I_B must be a unit quaternion");
    if (!s.bias_B.allFinite()) throw MekfError("Mekf::set_state: bias_B must be finite");
    if (!is_spd(s.P)) throw MekfError("Mekf::set_state: P must be symmetric positive definite");
    if (!s.Phi_since_epoch.allFinite()) throw MekfError("Mekf::set_state: Phi_since_epoch must be finite");
  }
  if (calibrating_) {
    const Eigen::Index n = cal_layout_.size();
    if (s.c.size() != n || s.P_xc.rows() != 6 || s.P_xc.cols() != n || s.P_cc.rows() != n || s.P_cc.cols() != n ||
        s.Phi_xc_since_epoch.rows() != 6 || s.Phi_xc_since_epoch.cols() != n) {
      throw MekfError("Mekf::set_state: the calibration parts (c, P_xc, P_cc, Phi_xc_since_epoch) must have the layout's size");
    }
    if (!s.c.allFinite() || !s.Phi_xc_since_epoch.allFinite()) {
      throw MekfError("Mekf::set_state: c and Phi_xc_since_epoch must be finite");
    }
    if (!(s.Phi_xc_since_epoch.bottomRows<3>().array() == 0.0).all()) {
      throw MekfError("Mekf::set_state: the bottom rows of Phi_xc_since_epoch must be zero");
    }
    if (!is_spd(s.P_cc)) throw MekfError("Mekf::set_state: P_cc must be symmetric positive definite");
    if (s.status == MekfStatus::initialized) {
      Eigen::MatrixXd Pf(6 + n, 6 + n);
      Pf << s.P, s.P_xc, s.P_xc.transpose(), s.P_cc;
      if (!is_spd(Pf)) throw MekfError("Mekf::set_state: the augmented covariance must be symmetric positive definite");
    }
  }
  state_ = s;  // not renormalized: a resumed run must reproduce the original bit for bit
  if (calibrating_) {
    refresh_calibration();
    // Back to the deferred form (state()): X₀ = Φ⁻¹ (P_xc − F P_cc) and P̃ = P − sym(P_xc Fᵀ + F (Φ X₀)ᵀ),
    // so that the next epoch's values are the given ones propagated. Exact (nothing to undo) when
    // F = 0 and Φ = I, as after initialize() or at a measurement epoch.
    const bool at_epoch = (s.Phi_xc_since_epoch.array() == 0.0).all() && s.Phi_since_epoch == Matrix6d::Identity();
    if (s.status == MekfStatus::initialized && !at_epoch) {
      const Eigen::MatrixXd& F = s.Phi_xc_since_epoch;
      const Eigen::MatrixXd Y = s.P_xc - F * s.P_cc;  // Φ X₀
      Matrix6d D;
      D.noalias() = s.P_xc * F.transpose();
      D.noalias() += F * Y.transpose();
      state_.P = s.P - 0.5 * (D + D.transpose());
      state_.P_xc = s.Phi_since_epoch.partialPivLu().solve(Y);
    }
  }
  phi_T_ = s.Phi_since_epoch.transpose();
  phi_bottom_is_0_I_ = bottom_rows_are_0_I(s.Phi_since_epoch);
  t_last_gyro_ = s.t;
  coning_.clear();
  queue_.clear();
}

void Mekf::initialize(double t, const Quaternion& q_I_B, const Eigen::Matrix3d& P_att, const Eigen::Vector3d& bias_B,
                      const std::optional<Eigen::Matrix3d>& P_bias) {
  if (!std::isfinite(t)) throw MekfError("Mekf::initialize: t must be finite");
  if (!is_unit_quaternion(q_I_B)) throw MekfError("Mekf::initialize: q_I_B must be a unit quaternion");
  if (!bias_B.allFinite()) throw MekfError("Mekf::initialize: bias_B must be finite");
  if (!is_spd(P_att)) throw MekfError("Mekf::initialize: P_att must be symmetric positive definite");
  const Eigen::Matrix3d Pb =
      P_bias.value_or(Eigen::Matrix3d::Identity() * coeffs_.bias_sigma * coeffs_.bias_sigma);
  if (!is_spd(Pb)) throw MekfError("Mekf::initialize: P_bias must be symmetric positive definite");
  if (state_.status != MekfStatus::no_data && t < t_last_gyro_) {
    throw MekfError("Mekf::initialize: t is before the filter's current time");
  }
  MekfState s;
  s.status = MekfStatus::initialized;
  s.t = t;
  s.q_I_B = q_I_B.normalized();
  s.bias_B = bias_B;
  s.P.setZero();
  s.P.topLeftCorner<3, 3>() = 0.5 * (P_att + P_att.transpose());
  s.P.bottomRightCorner<3, 3>() = 0.5 * (Pb + Pb.transpose());
  if (calibrating_) {
    // A given attitude resets the attitude/bias part only: the calibration is kept, as in a
    // re-initialization, uncorrelated with the new attitude and bias.
    s.c = state_.c;
    s.P_cc = state_.P_cc;
    s.P_xc = Eigen::MatrixXd::Zero(6, cal_layout_.size());
    s.Phi_xc_since_epoch = Eigen::MatrixXd::Zero(6, cal_layout_.size());
  }
  std::vector<Pending> keep = std::move(queue_);
  set_state(s);
  // Measurements already queued for later times stay valid.
  for (Pending& p : keep) {
    if (p.t >= t) queue_.push_back(std::move(p));
  }
}

// ---------------------------------------------------------------------------------------------
// Input
// ---------------------------------------------------------------------------------------------

InputStatus Mekf::add_gyro(const GyroSample& sample) {
  if (!std::isfinite(sample.t) || !sample.omega_G.allFinite()) return InputStatus::ignored;
  if (state_.status == MekfStatus::no_data) {
    state_.status = MekfStatus::uninitialized;
    state_.t = sample.t;
    t_last_gyro_ = sample.t;
    // Measurements queued before the clock started: those before this sample cannot be
    // propagated to (no rate before the first sample).
    while (!queue_.empty() && queue_.front().t < sample.t) {
      const Pending p = std::move(queue_.front());
      queue_.erase(queue_.begin());
      reject_pending(p, Verdict::rejected_out_of_order);
    }
    return InputStatus::started;
  }
  if (sample.t <= t_last_gyro_) return InputStatus::ignored;
  process_queue_until(sample.t, sample.omega_G);
  propagate_to(sample.t, sample.omega_G);
  return InputStatus::processed;
}

namespace {
template <class Queue, class Item>
void insert_in_time_order(Queue& queue, Item&& item) {
  // upper_bound keeps measurements with equal time stamps in arrival order.
  auto it = std::upper_bound(queue.begin(), queue.end(), item.t,
                             [](double t, const auto& p) { return t < p.t; });
  queue.insert(it, std::forward<Item>(item));
}
}  // namespace

InputStatus Mekf::add_exposure(const StarExposure& exposure) {
  if (!std::isfinite(exposure.t) ||
      (state_.status != MekfStatus::no_data && exposure.t < t_last_gyro_)) {
    MeasurementRecord rec;
    rec.t = exposure.t;
    rec.tracker = exposure.tracker;
    rec.verdict = std::isfinite(exposure.t) ? Verdict::rejected_out_of_order : Verdict::rejected_invalid;
    for (std::size_t i = 0; i < exposure.stars.size(); ++i) {
      rec.index = i;
      rec.star_id = exposure.stars[i].star_id;
      log_rejection(rec, nullptr);
    }
    return InputStatus::rejected;
  }
  insert_in_time_order(queue_, workspace_.get().pending_for(exposure));
  return InputStatus::queued;
}

InputStatus Mekf::add_attitude(const TrackerAttitude& m) {
  if (!std::isfinite(m.t) || (state_.status != MekfStatus::no_data && m.t < t_last_gyro_)) {
    MeasurementRecord rec;
    rec.t = m.t;
    rec.kind = MeasurementKind::tracker_attitude;
    rec.tracker = m.tracker;
    rec.dof = 3;
    rec.verdict = std::isfinite(m.t) ? Verdict::rejected_out_of_order : Verdict::rejected_invalid;
    log_rejection(rec, nullptr);
    return InputStatus::rejected;
  }
  Pending p;
  p.t = m.t;
  p.attitude = m;
  insert_in_time_order(queue_, std::move(p));
  return InputStatus::queued;
}

void Mekf::finish() {
  flush_step();
  if (state_.status != MekfStatus::no_data) {
    // Groups at the current time need no further gyro data.
    process_queue_until(t_last_gyro_, Eigen::Vector3d::Zero());
  }
  for (const Pending& p : queue_) reject_pending(p, Verdict::rejected_after_last_gyro);
  queue_.clear();
}

std::vector<MekfEpoch> Mekf::take_epochs() { return std::exchange(epochs_, {}); }
std::vector<MeasurementRecord> Mekf::take_rejections() { return std::exchange(rejections_, {}); }

void Mekf::log_rejection(MeasurementRecord record, std::vector<MeasurementRecord>* epoch_records) {
  if (record.verdict != Verdict::accepted && record.verdict != Verdict::used_for_initialization) {
    rejections_.push_back(record);
  }
  if (epoch_records) epoch_records->push_back(std::move(record));
}

// ---------------------------------------------------------------------------------------------
// Propagation
// ---------------------------------------------------------------------------------------------

void Mekf::process_queue_until(double t, const Eigen::Vector3d& omega_G) {
  while (!queue_.empty() && queue_.front().t <= t) {
    const double tg = queue_.front().t;
    auto end = std::find_if(queue_.begin(), queue_.end(), [tg](const Pending& p) { return p.t != tg; });
    // The measurement lies inside the interval of the sample that ends at t: that sample's mean
    // rate is the best (and, for mean-rate data, the only) knowledge of the motion up to it.
    if (tg > t_last_gyro_) propagate_to(tg, omega_G);
    flush_step();
    // In place: nothing in process_group() touches the queue. The entries are then recycled, so
    // that the next exposures are copied into storage that exists already.
    const auto n = static_cast<std::size_t>(end - queue_.begin());
    process_group(std::span<const Pending>(queue_.data(), n));
    std::vector<Pending>& spare = workspace_.get().spare;
    for (auto it = queue_.begin(); it != end; ++it) {
      if (spare.size() < kSparePending && it->exposure) spare.push_back(std::move(*it));
    }
    queue_.erase(queue_.begin(), end);
  }
}

// propagate_to(), flush_step() and covariance_step() are in mekf_propagation.cpp.

// Logs every measurement of a queued entry that can no longer be processed.
void Mekf::reject_pending(const Pending& p, Verdict verdict) {
  MeasurementRecord rec;
  rec.t = p.t;
  rec.verdict = verdict;
  if (p.exposure) {
    rec.tracker = p.exposure->tracker;
    for (std::size_t i = 0; i < p.exposure->stars.size(); ++i) {
      rec.index = i;
      rec.star_id = p.exposure->stars[i].star_id;
      log_rejection(rec, nullptr);
    }
  } else {
    rec.kind = MeasurementKind::tracker_attitude;
    rec.tracker = p.attitude->tracker;
    rec.dof = 3;
    log_rejection(rec, nullptr);
  }
}

void Mekf::emit_gyro_epoch() {
  if (!params_.output_gyro_samples || state_.status != MekfStatus::initialized) return;
  MekfEpoch e;
  e.kind = MekfEpoch::Kind::gyro;
  e.t = state_.t;
  e.q_I_B = canonical(state_.q_I_B);
  e.bias_B = state_.bias_B;
  e.P = state_.P;
  if (calibrating_) {
    Eigen::MatrixXd P_xc;
    current_calibrated_covariance(state_, phi_T_, e.P, P_xc);
  }
  e.q_pred_I_B = e.q_I_B;
  e.bias_pred_B = e.bias_B;
  e.P_pred = e.P;
  epochs_.push_back(std::move(e));
}

// ---------------------------------------------------------------------------------------------
// Measurement update
// ---------------------------------------------------------------------------------------------

namespace {

// QUEST on the stars of one measurement time, with the tests of "determines the attitude well".
// A misidentified star among them would bias an initialization by up to the field of view, so an
// inconsistent set (χ² of the residuals at the QUEST attitude above its χ²(2n − 3) quantile) is
// cleaned first: the star with the largest normalized residual is left out and QUEST re-solved,
// while at least three stars remain (with two, neither can be singled out).
std::optional<QuestResult> quest_from_stars(const std::vector<UsableStar>& stars, const MekfParameters& params,
                                            const MekfCoefficients& coeffs,
                                            const std::vector<StarTracker>& trackers) {
  if (stars.size() < 2) return std::nullopt;
  const double sin_min = std::sin(params.min_star_separation);
  std::vector<bool> outlier(stars.size(), false);
  std::vector<VectorPair> pairs;
  pairs.reserve(stars.size());
  for (;;) {
    std::vector<std::size_t> active;
    for (std::size_t i = 0; i < stars.size(); ++i) {
      if (!outlier[i]) active.push_back(i);
    }
    bool separated = false;
    for (std::size_t a = 0; a < active.size() && !separated; ++a) {
      for (std::size_t c = a + 1; c < active.size(); ++c) {
        if (stars[active[a]].b_B.cross(stars[active[c]].b_B).norm() >= sin_min) {
          separated = true;
          break;
        }
      }
    }
    if (!separated) return std::nullopt;
    pairs.clear();
    for (std::size_t i : active) pairs.push_back(VectorPair{stars[i].b_B, stars[i].obs.r_I, stars[i].obs.sigma});
    QuestResult out;
    try {
      const WahbaSolution sol = quest(std::span<const VectorPair>(pairs));
      out.q_I_B = sol.q_I_B.normalized();
      out.P = 0.5 * (sol.P_dtheta + sol.P_dtheta.transpose());
    } catch (const std::invalid_argument&) {
      return std::nullopt;  // degenerate geometry: QUEST cannot determine the attitude
    }
    if (!out.P.allFinite() || Eigen::LLT<Eigen::Matrix3d>(out.P).info() != Eigen::Success) return std::nullopt;
    // Self-consistency: at the QUEST attitude the residuals of correct stars are χ²(2n − 3).
    double chi2 = 0.0, worst = -1.0;
    std::size_t worst_index = 0;
    for (std::size_t i : active) {
      const UsableStar& s = stars[i];
      const StarResidual r = star_residual(out.q_I_B, trackers[s.tracker].q_B_S, s.obs);
      const double e = r.y.squaredNorm() / (s.obs.sigma * s.obs.sigma);
      chi2 += e;
      if (e > worst) {
        worst = e;
        worst_index = i;
      }
    }
    const std::size_t n = active.size();
    const double limit = n < coeffs.consistency.size()
                             ? coeffs.consistency[n]
                             : chi_square_quantile(params.consistency_probability, static_cast<int>(2 * n - 3));
    if (!(chi2 <= limit) && n >= 3) {
      outlier[worst_index] = true;
      continue;
    }
    out.determines_well = chi2 <= limit && 3.0 * std::sqrt(max_eigenvalue(out.P)) <= params.quest_sigma3_max;
    out.outlier = std::move(outlier);
    return out;
  }
}

}  // namespace

namespace {

// The χ²(3) gate of one tracker quaternion with innovation y (in S) and innovation covariance S:
// the residual and NIS go into `rec`; false when the gate rejects it. `llt` holds the factor of S
// for the gain. Shared by the plain and the calibrating update.
bool attitude_gate(bool gating, double gate, const Eigen::Vector3d& y, const Eigen::Matrix3d& S,
                   MeasurementRecord& rec, Eigen::LLT<Eigen::Matrix3d>& llt) {
  llt.compute(S);
  const double nis = y.dot(llt.solve(y));
  rec.residual = y;
  rec.nis = nis;
  if (gating && !(nis <= gate)) {
    rec.verdict = Verdict::rejected_star_gate;
    return false;
  }
  return true;
}

}  // namespace

// The working data of process_group(): the group's measurements after validation, what has
// happened to them so far, and the epoch being built. The vectors are the workspace's (cleared
// here, their storage kept) and the epoch is built in place at the end of Mekf::epochs_; its
// records are the group's records.
struct Mekf::Group {
  Group(Workspace& w, MekfEpoch& e)
      : records(e.records), stars(w.stars), exposures(w.exposures), attitudes(w.attitudes), accepted(w.accepted),
        epoch(e) {
    records.clear();
    stars.clear();
    exposures.clear();
    attitudes.clear();
  }
  std::vector<MeasurementRecord>& records;  // one per measurement, in input order
  std::vector<UsableStar>& stars;
  std::vector<ExposureStars>& exposures;    // only exposures with at least one usable star
  std::vector<UsableAttitude>& attitudes;
  std::vector<std::size_t>& accepted;       // scratch of update_with_stars
  std::size_t first_attitude_update = 0;   // tracker quaternions from here on are updates
  bool considered = false;                 // a measurement was tested against the estimate
  bool any_accepted = false;               // a measurement updated the estimate
  MekfEpoch& epoch;

  // QUEST on all usable stars, computed at most once per group (it is not needed at most epochs).
  const std::optional<QuestResult>& quest_of_stars(const MekfParameters& params, const MekfCoefficients& coeffs,
                                                   const std::vector<StarTracker>& trackers) {
    if (!quest_tried) {
      // The lines of sight in B, needed only here (validation leaves them out).
      for (UsableStar& s : stars) s.b_B = rotate(trackers[s.tracker].q_B_S, s.obs.b_S);
      quest_solution = quest_from_stars(stars, params, coeffs, trackers);
      quest_tried = true;
    }
    return quest_solution;
  }

  // Verdicts of the stars of a QUEST (re-)initialization: the ones QUEST left out as inconsistent
  // are rejected like a gated star.
  void mark_quest_stars(Verdict v) {
    for (std::size_t i = 0; i < stars.size(); ++i) {
      const bool out = quest_solution && i < quest_solution->outlier.size() && quest_solution->outlier[i];
      records[stars[i].record].verdict = out ? Verdict::rejected_star_gate : v;
    }
  }

  void record_star_residuals(const Quaternion& q, const std::vector<StarTracker>& trackers) {
    for (const UsableStar& s : stars) {
      const StarResidual r = star_residual(q, trackers[s.tracker].q_B_S, s.obs);
      records[s.record].residual.head<2>() = r.y;
      records[s.record].nis = r.y.squaredNorm() / (s.obs.sigma * s.obs.sigma);
    }
  }

  // Stars used by QUEST are not used again as updates; a tracker quaternion at the same time is.
  void drop_stars() {
    stars.clear();
    exposures.clear();
  }

 private:
  std::optional<QuestResult> quest_solution;
  bool quest_tried = false;
};

void Mekf::process_group(std::span<const Pending> group) {
  // The epoch is built where it will be kept; a group that ends without one takes it back (also
  // if anything below throws, so that no half-built epoch is left behind).
  struct EpochSlot {
    std::vector<MekfEpoch>& epochs;
    bool keep = false;
    ~EpochSlot() {
      if (!keep) epochs.pop_back();
    }
  };
  MekfEpoch& epoch = epochs_.emplace_back();
  EpochSlot slot{epochs_};
  Group g(workspace_.get(), epoch);
  validate_group(group, g);
  if (g.stars.empty() && g.attitudes.empty()) {
    for (MeasurementRecord& r : g.records) log_rejection(std::move(r), nullptr);
    return;
  }
  if (state_.status != MekfStatus::initialized) {
    if (!initialize_from_group(g)) return;
  } else {
    if (calibrating_) {
      // The deferred calibration terms, now (state()): this group ends with an epoch, which resets
      // Φ and F, so the updates work on the true values from here on.
      Matrix6d P;
      Eigen::MatrixXd P_xc;
      current_calibrated_covariance(state_, phi_T_, P, P_xc);
      state_.P = P;
      state_.P_xc = std::move(P_xc);
    }
    record_prediction(g);
    reinitialize_if_uncertain(g);
  }
  update_with_stars(g);
  update_with_attitudes(g);
  reinitialize_if_diverged(g);
  emit_measurement_epoch(g);
  slot.keep = true;
}

void Mekf::validate_group(std::span<const Pending> group, Group& g) const {
  const double t = state_.t;
  g.epoch.kind = MekfEpoch::Kind::measurement;
  g.epoch.t = t;
  std::size_t n_records = 0;
  for (const Pending& p : group) n_records += p.exposure ? p.exposure->stars.size() : 1;
  g.records.reserve(n_records);
  for (const Pending& p : group) {
    if (p.exposure) {
      const StarExposure& e = *p.exposure;
      const bool tracker_ok = e.tracker < params_.trackers.size();
      ExposureStars range{g.stars.size(), 0};
      for (std::size_t i = 0; i < e.stars.size(); ++i) {
        const StarObservation& o = e.stars[i];
        // A local and a move, not emplace_back(): value-initialization would zero the record first.
        MeasurementRecord rec;
        rec.t = t;
        rec.tracker = e.tracker;
        rec.index = i;
        rec.star_id = o.star_id;
        const double sigma = o.sigma > 0.0 ? o.sigma : (tracker_ok ? params_.trackers[e.tracker].sigma : 0.0);
        rec.sigma = sigma;
        const bool ok = tracker_ok && is_unit_vector(o.b_S) && is_unit_vector(o.r_I) && std::isfinite(sigma) &&
                        sigma > 0.0;
        rec.verdict = ok ? Verdict::accepted : Verdict::rejected_invalid;
        if (ok) {
          UsableStar& s = g.stars.emplace_back();
          s.record = g.records.size();
          s.tracker = e.tracker;
          s.obs.b_S = o.b_S;
          s.obs.r_I = o.r_I;
          s.obs.sigma = sigma;
          ++range.count;
        }
        g.records.push_back(std::move(rec));
      }
      if (range.count > 0) g.exposures.push_back(range);
    } else {
      const TrackerAttitude& m = *p.attitude;
      MeasurementRecord rec;
      rec.t = t;
      rec.kind = MeasurementKind::tracker_attitude;
      rec.tracker = m.tracker;
      rec.dof = 3;
      const bool ok = m.tracker < params_.trackers.size() && is_unit_quaternion(m.q_I_S) && is_spd(m.cov_S);
      rec.verdict = ok ? Verdict::accepted : Verdict::rejected_invalid;
      if (ok) {
        const Quaternion& q_B_S = quest_trackers()[m.tracker].q_B_S;
        const Eigen::Matrix3d R_B_S = to_rotation_matrix(q_B_S);
        UsableAttitude a;
        a.record = g.records.size();
        a.m = m;
        a.m.q_I_S = m.q_I_S.normalized();
        a.m.cov_S = 0.5 * (m.cov_S + m.cov_S.transpose());
        a.q_meas_I_B = (a.m.q_I_S * q_B_S.conjugate()).normalized();
        a.R_B = R_B_S * a.m.cov_S * R_B_S.transpose();
        g.attitudes.push_back(a);
      }
      g.records.push_back(std::move(rec));
    }
  }
}

bool Mekf::initialize_from_group(Group& g) {
  const std::optional<QuestResult>& qs = g.quest_of_stars(params_, coeffs_, quest_trackers());
  if (qs) {
    state_.q_I_B = qs->q_I_B;
    state_.P.setZero();
    state_.P.topLeftCorner<3, 3>() = qs->P;
    g.mark_quest_stars(Verdict::used_for_initialization);
    g.record_star_residuals(qs->q_I_B, quest_trackers());
  } else if (!g.attitudes.empty()) {
    state_.q_I_B = g.attitudes[0].q_meas_I_B;
    state_.P.setZero();
    state_.P.topLeftCorner<3, 3>() = g.attitudes[0].R_B;
    g.records[g.attitudes[0].record].verdict = Verdict::used_for_initialization;
    g.first_attitude_update = 1;
  } else {
    for (MeasurementRecord& r : g.records) {
      if (r.verdict == Verdict::accepted) r.verdict = Verdict::rejected_not_initialized;
      log_rejection(std::move(r), nullptr);
    }
    return false;
  }
  const double bias_var = coeffs_.bias_sigma * coeffs_.bias_sigma;
  state_.status = MekfStatus::initialized;
  state_.bias_B.setZero();
  state_.P.bottomRightCorner<3, 3>() = bias_var * Eigen::Matrix3d::Identity();
  state_.rejection_streak = 0;
  g.epoch.reinitialized = true;
  g.epoch.q_pred_I_B = canonical(state_.q_I_B);
  g.epoch.bias_pred_B = state_.bias_B;
  g.epoch.P_pred = state_.P;
  if (calibrating_) {
    // The calibration is kept (its prior, or what an earlier segment learned). A QUEST attitude
    // is computed with the current mountings and no latency, so its error depends on δc: that
    // dependence goes into P and P_xc. An attitude from a tracker quaternion is taken as
    // uncorrelated with δc (docs/estimators.md).
    state_.P_xc.setZero();
    state_.Phi_xc_since_epoch.setZero();
    if (qs) correlate_quest_with_calibration(g, qs->outlier);
    record_calibration_prediction(g);
  }
  g.drop_stars();
  return true;
}

void Mekf::record_prediction(Group& g) const {
  g.epoch.q_pred_I_B = canonical(state_.q_I_B);
  g.epoch.bias_pred_B = state_.bias_B;
  g.epoch.P_pred = state_.P;
  g.epoch.Phi = phi_T_.transpose();
  g.epoch.linked = state_.has_epoch;
  if (calibrating_) record_calibration_prediction(g);
}

void Mekf::record_calibration_prediction(Group& g) const {
  MekfEpochCalibration& ec = g.epoch.calibration.emplace();
  ec.c_pred = state_.c;
  ec.P_xc_pred = state_.P_xc;
  ec.P_cc_pred = state_.P_cc;
  ec.Phi_xc = state_.Phi_xc_since_epoch;
}

void Mekf::reinitialize_if_uncertain(Group& g) {
  // λ_max ≤ trace for a positive semi-definite block: when even the trace is below the limit
  // the eigen-decomposition (a quarter of an exposure's cost) cannot change the decision.
  const Eigen::Matrix3d P_att = state_.P.topLeftCorner<3, 3>();
  const bool may_exceed = 9.0 * P_att.trace() > params_.reinit_sigma3 * params_.reinit_sigma3;
  const double sigma3 = may_exceed ? 3.0 * std::sqrt(max_eigenvalue(P_att)) : 0.0;
  if (!(sigma3 > params_.reinit_sigma3)) return;
  const std::optional<QuestResult>& qs = g.quest_of_stars(params_, coeffs_, quest_trackers());
  if (!(qs && qs->determines_well)) return;
  // The prediction is too uncertain for a linearized update; the stars alone are not. The new
  // attitude error is that of QUEST, independent of the bias error, so the cross-covariance is
  // zero; the bias and its covariance are kept.
  state_.q_I_B = qs->q_I_B;
  state_.P.topLeftCorner<3, 3>() = qs->P;
  state_.P.topRightCorner<3, 3>().setZero();
  state_.P.bottomLeftCorner<3, 3>().setZero();
  // ĉ and P_cc are kept; the attitude from QUEST is uncorrelated with the calibration, and the
  // bias–calibration correlation is dropped with it (docs/estimators.md).
  if (calibrating_) state_.P_xc.setZero();
  g.mark_quest_stars(Verdict::used_for_initialization);
  g.record_star_residuals(state_.q_I_B, quest_trackers());
  g.epoch.reinitialized = true;
  g.epoch.linked = false;
  state_.rejection_streak = 0;
  g.drop_stars();
}

namespace {

// star_residual (models.hpp) with the mounting's rotation matrix given instead of computed per
// star, and b_B = transform(q_I_B, r_I) formed once: the same expressions on the same values, so
// the same bits (tests/estimation/test_mekf_fast_path.cpp checks it).
StarResidual star_residual_with_mounting(const Quaternion& q_I_B, const Quaternion& q_B_S, const Eigen::Matrix3d& R_B_S,
                                         const StarObservation& obs) {
  const Eigen::Vector3d b_B = transform(q_I_B, obs.r_I);
  const Eigen::Vector3d b_pred_S = transform(q_B_S, b_B);
  const Eigen::Matrix<double, 3, 2> T = tangent_basis(obs.b_S);
  StarResidual out;
  out.y = T.transpose() * (obs.b_S - b_pred_S);
  out.H = T.transpose() * R_B_S.transpose() * skew(b_B);
  out.sigma = obs.sigma;
  return out;
}

}  // namespace

void Mekf::update_with_stars(Group& g) {
  if (calibrating_) {
    update_with_stars_calibrated(g);
    return;
  }
  Workspace& w = workspace_.get();
  if (w.R_B_S.size() != params_.trackers.size()) {
    w.R_B_S.clear();
    for (const StarTracker& tr : params_.trackers) w.R_B_S.push_back(to_rotation_matrix(tr.q_B_S));
  }
  // Sequential update of each exposure on a tentative copy, so that the exposure gate can undo it.
  for (const ExposureStars& ex : g.exposures) {
    Quaternion q = state_.q_I_B;
    Eigen::Vector3d b = state_.bias_B;
    Matrix6d P = state_.P;
    double nis_sum = 0.0;
    std::vector<std::size_t>& accepted = g.accepted;
    accepted.clear();
    for (std::size_t k = ex.first; k < ex.first + ex.count; ++k) {
      const UsableStar& s = g.stars[k];
      MeasurementRecord& rec = g.records[s.record];
      const StarResidual r = star_residual_with_mounting(q, params_.trackers[s.tracker].q_B_S, w.R_B_S[s.tracker], s.obs);
      const double var = s.obs.sigma * s.obs.sigma;
      // H₆ = [H 0] (stars do not see the bias), so P H₆ᵀ needs only the attitude columns of P.
      const Eigen::Matrix<double, 6, 2> PHt = P.leftCols<3>() * r.H.transpose();
      const Eigen::Matrix2d S = r.H * PHt.topRows<3>() + var * Eigen::Matrix2d::Identity();
      const Eigen::Matrix2d S_inv = S.inverse();
      const double nis = r.y.dot(S_inv * r.y);
      rec.residual.head<2>() = r.y;
      rec.nis = nis;
      g.considered = true;
      if (params_.gating && !(nis <= coeffs_.star_gate)) {
        rec.verdict = Verdict::rejected_star_gate;
        continue;
      }
      const Eigen::Matrix<double, 6, 2> K = PHt * S_inv;
      const Vector6d dx = K * r.y;
      // Joseph form L P Lᵀ + σ² K Kᵀ, L = I − K H₆, as two rank-2 corrections instead of dense
      // 6×6 products: L P = P − K (P H₆ᵀ)ᵀ (P symmetric), then (L P) Lᵀ = L P − (L P H₆ᵀ) Kᵀ.
      const Matrix6d LP = P - K * PHt.transpose();
      const Eigen::Matrix<double, 6, 2> LPHt = LP.leftCols<3>() * r.H.transpose();
      const Matrix6d N = LP - LPHt * K.transpose() + var * K * K.transpose();
      // symmetrize(N) into P, each pair once: N(i, j) + N(j, i) is the same sum in either order.
      for (int j = 0; j < 6; ++j) {
        for (int i = j; i < 6; ++i) P(i, j) = P(j, i) = 0.5 * (N(i, j) + N(j, i));
      }
      // Reset: the correction moves into the nominal state, so the next star is linearized at
      // the improved attitude.
      q = boxplus(q, Eigen::Vector3d(dx.head<3>()));
      b += dx.tail<3>();
      nis_sum += nis;
      accepted.push_back(s.record);
    }
    if (accepted.empty()) continue;
    const double gate = coeffs_.exposure_gate_for(accepted.size(), params_.exposure_gate_probability);
    if (params_.gating && !(nis_sum <= gate)) {
      for (std::size_t r : accepted) g.records[r].verdict = Verdict::rejected_exposure_gate;
      continue;
    }
    state_.q_I_B = q;
    state_.bias_B = b;
    state_.P = P;
    g.any_accepted = true;
  }
}

void Mekf::update_with_attitudes(Group& g) {
  if (calibrating_) {
    update_with_attitudes_calibrated(g);
    return;
  }
  // One tracker quaternion at a time, each linearized at the estimate the previous one left
  // (models.hpp: y = Log(q̂_I_S⁻¹ ⊗ q_meas) in S, H = J_l⁻¹(y) R_S_B over δθ, R = cov_S).
  for (std::size_t i = g.first_attitude_update; i < g.attitudes.size(); ++i) {
    const UsableAttitude& a = g.attitudes[i];
    const TrackerAttitudeResidual r = tracker_attitude_residual(state_.q_I_B, params_.trackers[a.m.tracker].q_B_S, a.m);
    const Eigen::Matrix<double, 6, 3> PHt = state_.P.leftCols<3>() * r.H.transpose();
    Eigen::LLT<Eigen::Matrix3d> llt;
    g.considered = true;
    if (!attitude_gate(params_.gating, coeffs_.attitude_gate, r.y, r.H * PHt.topRows<3>() + r.R,
                       g.records[a.record], llt)) {
      continue;
    }
    const Eigen::Matrix<double, 6, 3> K = llt.solve(PHt.transpose()).transpose();
    const Vector6d dx = K * r.y;
    Matrix6d L = Matrix6d::Identity();  // Joseph form L P Lᵀ + K R Kᵀ, L = I − K [H 0]
    L.leftCols<3>() -= K * r.H;
    state_.P = L * state_.P * L.transpose() + K * r.R * K.transpose();
    symmetrize(state_.P);
    state_.q_I_B = boxplus(state_.q_I_B, Eigen::Vector3d(dx.head<3>()));
    state_.bias_B += dx.tail<3>();
    g.any_accepted = true;
  }
}

void Mekf::reinitialize_if_diverged(Group& g) {
  if (g.considered && !g.any_accepted && !g.epoch.reinitialized) {
    const std::optional<QuestResult>& qs = g.quest_of_stars(params_, coeffs_, quest_trackers());
    if (qs && qs->determines_well) {
      if (++state_.rejection_streak >= params_.reinit_after_rejections) {
        // The filter rejects data that are consistent among themselves: it has diverged (e.g. an
        // unmodelled bias change during a gap). Restart the attitude from QUEST and give the bias
        // its prior uncertainty back so that it can be re-learned.
        const double bias_var = coeffs_.bias_sigma * coeffs_.bias_sigma;
        state_.q_I_B = qs->q_I_B;
        state_.P.setZero();
        state_.P.topLeftCorner<3, 3>() = qs->P;
        state_.P.bottomRightCorner<3, 3>() = bias_var * Eigen::Matrix3d::Identity();
        if (calibrating_) state_.P_xc.setZero();  // ĉ and P_cc kept (docs/estimators.md)
        g.mark_quest_stars(Verdict::used_for_initialization);
        g.epoch.reinitialized = true;
        g.epoch.linked = false;
        state_.rejection_streak = 0;
      }
    }
  } else if (g.any_accepted) {
    state_.rejection_streak = 0;
  }
}

void Mekf::emit_measurement_epoch(Group& g) {
  state_.has_epoch = true;
  phi_T_.setIdentity();
  phi_bottom_is_0_I_ = true;
  g.epoch.q_I_B = canonical(state_.q_I_B);
  g.epoch.bias_B = state_.bias_B;
  g.epoch.P = state_.P;
  if (calibrating_) {
    MekfEpochCalibration& ec = g.epoch.calibration ? *g.epoch.calibration : g.epoch.calibration.emplace();
    ec.c = state_.c;
    ec.P_xc = state_.P_xc;
    ec.P_cc = state_.P_cc;
    state_.Phi_xc_since_epoch.setZero();
    refresh_calibration();
  }
  // The records are the epoch's already (Group); the rejections among them are also logged.
  for (const MeasurementRecord& r : g.records) {
    if (r.verdict != Verdict::accepted && r.verdict != Verdict::used_for_initialization) rejections_.push_back(r);
  }
}

// ---------------------------------------------------------------------------------------------
// In-flight calibration: the augmented state [δθ; δb; δc] (docs/estimators.md, "In-flight
// calibration (MEKF and smoother)")
// ---------------------------------------------------------------------------------------------

namespace {

// The augmented covariance [[P, P_xc], [P_xcᵀ, P_cc]] of a calibrating filter, and back.
void assemble(const MekfState& s, Eigen::MatrixXd& Pf) {
  const Eigen::Index n = s.P_cc.rows();
  Pf.resize(6 + n, 6 + n);
  Pf.topLeftCorner<6, 6>() = s.P;
  Pf.topRightCorner(6, n) = s.P_xc;
  Pf.bottomLeftCorner(n, 6) = s.P_xc.transpose();
  Pf.bottomRightCorner(n, n) = s.P_cc;
}

void split(const Eigen::MatrixXd& Pf, MekfState& s) {
  const Eigen::Index n = s.P_cc.rows();
  s.P = Pf.topLeftCorner<6, 6>();
  s.P_xc = Pf.topRightCorner(6, n);
  s.P_cc = Pf.bottomRightCorner(n, n);
}

void symmetrize(Eigen::MatrixXd& P) { P = 0.5 * (P + P.transpose()).eval(); }

}  // namespace

void Mekf::calibration_step(const ErrorTransitionBlocks& tr, const Eigen::Vector3d& omega_hat_B) {
  // The augmented transition of a step is [[Φ, Φ_xc], [0, I]] with Φ the 6-state one (applied to
  // P̃ by covariance_step) and Φ_xc = [Γ 0; 0 0], Γ = ∂δθ(t+Δt)/∂k = −Φ_θb ∂ω_B/∂k: the gyro error
  // enters the attitude error like the bias does (δθ̇ = −[ω̂]× δθ − δb + (∂ω_B/∂k) δk, a constant
  // input over the step; Markley & Crassidis 2014 ch. 6 for the MEKF, Pittelkau 2001 for the
  // augmented calibration states). P_xc and P's cross terms follow at the next epoch from the
  // product of these transitions (state() above), so a step only accumulates its calibration
  // columns: F ← Φ F + Φ_xc. F's bottom rows are zero (set_state() checks it), so only its
  // attitude rows change: A F_θ + Γ.
  Eigen::MatrixXd& F = state_.Phi_xc_since_epoch;
  Eigen::MatrixXd& Z = cal_scratch_;
  Z.topRows<3>().noalias() = tr.A.lazyProduct(F.topRows<3>());
  F.topRows<3>() = Z.topRows<3>();
  if (const auto g = cal_layout_.gyro()) {
    // ∂ω_B/∂k = −R_B_G A(k̂)⁻¹ W(ω̄), ω̄ = A(k̂)⁻¹ ω̃_c the corrected gyro-frame rate (models.hpp),
    // recovered from the corrected body rate (the mean one of a coning step).
    const Eigen::Vector3d omega_bar_G = coeffs_.R_B_G.transpose() * (omega_hat_B + state_.bias_B);
    const Matrix39d Gam = (tr.B * rate_matrix_) * gyro_error_rate_matrix(omega_bar_G);  // −Φ_θb G
    F.block<3, 9>(0, *g) += Gam;
  }
}

void Mekf::correlate_quest_with_calibration(const Group& g, const std::vector<bool>& outlier) {
  // At the QUEST attitude q_Q the residuals of the stars it used are y_i ≈ H_θ,i δθ + H_c,i δc + v_i
  // (q_true = q_Q ⊞ δθ), and q_Q makes Σ H_θ,iᵀ y_i / σ_i² vanish, so
  //   δθ = −M δc − I_θ⁻¹ Σ H_θ,iᵀ v_i / σ_i²,   I_θ = Σ H_θ,iᵀ H_θ,i / σ_i²,   M = I_θ⁻¹ Σ H_θ,iᵀ H_c,i / σ_i²,
  // which adds M P_cc Mᵀ to QUEST's covariance (≈ I_θ⁻¹) and gives P_θc = −M P_cc.
  const Eigen::Index n = cal_layout_.size();
  const Eigen::Vector3d omega_B = rate_matrix_ * last_omega_G_ - state_.bias_B;
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  Eigen::MatrixXd HtHc = Eigen::MatrixXd::Zero(3, n);
  for (std::size_t i = 0; i < g.stars.size(); ++i) {
    if (i < outlier.size() && outlier[i]) continue;
    const UsableStar& s = g.stars[i];
    const std::optional<Eigen::Index> off_S = cal_layout_.alignment(s.tracker);
    const std::optional<Eigen::Index> off_L = cal_layout_.latency(s.tracker);
    const Eigen::Vector3d delta_S = off_S ? Eigen::Vector3d(state_.c.segment<3>(*off_S)) : Eigen::Vector3d::Zero();
    const double dL = off_L ? state_.c[*off_L] : 0.0;
    const CalibratedStarResidual r =
        calibrated_star_residual(state_.q_I_B, params_.trackers[s.tracker].q_B_S, delta_S, dL, omega_B, s.obs);
    const double w = 1.0 / (s.obs.sigma * s.obs.sigma);
    info += w * r.H_theta.transpose() * r.H_theta;
    if (off_S) HtHc.middleCols<3>(*off_S) += w * r.H_theta.transpose() * r.H_S;
    if (off_L) HtHc.col(*off_L) += w * r.H_theta.transpose() * r.H_L;
  }
  const Eigen::MatrixXd M = info.ldlt().solve(HtHc);
  const Eigen::MatrixXd MP = M * state_.P_cc;
  Eigen::Matrix3d P_att = state_.P.topLeftCorner<3, 3>() + MP * M.transpose();
  state_.P.topLeftCorner<3, 3>() = 0.5 * (P_att + P_att.transpose());
  state_.P_xc.topRows<3>() = -MP;
}

void Mekf::update_with_stars_calibrated(Group& g) {
  // As update_with_stars, over the augmented state: the same sequential per-star Joseph update,
  // gates and exposure-level undo, with H = [H_θ 0 H_c] from calibrated_star_residual.
  const Eigen::Index n = cal_layout_.size();
  const Eigen::Index N = 6 + n;
  // The body rate at the group's time, a constant of every star's latency model: the gyro sample
  // covering it, corrected with the current k̂ and b̂.
  const Eigen::Vector3d omega_B = rate_matrix_ * last_omega_G_ - state_.bias_B;
  Eigen::VectorXd c(n);
  std::vector<std::size_t> accepted;
  // The body for an augmented size NN known at compile time (the common layouts below: the
  // matrices live on the stack and the rank-4 products unroll) or Eigen::Dynamic (any layout);
  // both run the same operations in the same order.
  auto run = [&]<int NN>(std::integral_constant<int, NN>) {
    using MatN = Eigen::Matrix<double, NN, NN>;
    using MatN2 = Eigen::Matrix<double, NN, 2>;
    using MatN4 = Eigen::Matrix<double, NN, 4>;
    MatN Pf(N, N);
    MatN2 PHt(N, 2), LPHt(N, 2), K(N, 2);
    MatN4 U(N, 4), V(N, 4);
    Eigen::Matrix<double, NN, 1> dx(N);
    for (const ExposureStars& ex : g.exposures) {
      Quaternion q = state_.q_I_B;
      Eigen::Vector3d b = state_.bias_B;
      c = state_.c;
      Pf.template topLeftCorner<6, 6>() = state_.P;
      Pf.topRightCorner(6, n) = state_.P_xc;
      Pf.bottomLeftCorner(n, 6) = state_.P_xc.transpose();
      Pf.bottomRightCorner(n, n) = state_.P_cc;
      double nis_sum = 0.0;
      accepted.clear();
      for (std::size_t k = ex.first; k < ex.first + ex.count; ++k) {
        const UsableStar& s = g.stars[k];
        MeasurementRecord& rec = g.records[s.record];
        const std::optional<Eigen::Index> off_S = cal_layout_.alignment(s.tracker);
        const std::optional<Eigen::Index> off_L = cal_layout_.latency(s.tracker);
        const Eigen::Vector3d delta_S = off_S ? Eigen::Vector3d(c.segment<3>(*off_S)) : Eigen::Vector3d::Zero();
        const double dL = off_L ? c[*off_L] : 0.0;
        const CalibratedStarResidual r =
            calibrated_star_residual(q, params_.trackers[s.tracker].q_B_S, delta_S, dL, omega_B, s.obs);
        // H = [H_θ 0 H_c] has at most 7 nonzero columns (θ, this tracker's δ_S and dL), so P Hᵀ
        // is formed from those columns of P only, and the Joseph form, L P Lᵀ + σ² K Kᵀ with
        // L = I − K H, as rank-2 corrections in place (as update_with_stars does for the 6-state).
        PHt.noalias() = Pf.template leftCols<3>().lazyProduct(r.H_theta.transpose());
        if (off_S) PHt.noalias() += Pf.template middleCols<3>(6 + *off_S).lazyProduct(r.H_S.transpose());
        if (off_L) PHt.noalias() += Pf.col(6 + *off_L) * r.H_L.transpose();
        Eigen::Matrix2d HPHt = r.H_theta * PHt.template topRows<3>();
        if (off_S) HPHt += r.H_S * PHt.template middleRows<3>(6 + *off_S);
        if (off_L) HPHt += r.H_L * PHt.row(6 + *off_L);
        const double var = s.obs.sigma * s.obs.sigma;
        const Eigen::Matrix2d S = HPHt + var * Eigen::Matrix2d::Identity();
        const Eigen::Matrix2d S_inv = S.inverse();
        const double nis = r.y.dot(S_inv * r.y);
        rec.residual.head<2>() = r.y;
        rec.nis = nis;
        g.considered = true;
        if (params_.gating && !(nis <= coeffs_.star_gate)) {
          rec.verdict = Verdict::rejected_star_gate;
          continue;
        }
        K.noalias() = PHt * S_inv;
        dx.noalias() = K * r.y;
        // The Joseph form as one rank-4 correction: L P = P − K (P Hᵀ)ᵀ, and its P Hᵀ columns
        // L P Hᵀ = P Hᵀ − K (H P Hᵀ)ᵀ without forming L P; then L P Lᵀ + σ² K Kᵀ =
        // P − K (P Hᵀ)ᵀ − (L P Hᵀ − σ² K) Kᵀ = P − U Vᵀ with U = [K, L P Hᵀ − σ² K], V = [P Hᵀ, K].
        LPHt.noalias() = PHt - K * HPHt.transpose();
        U.template leftCols<2>() = K;
        U.template rightCols<2>() = LPHt - var * K;
        V.template leftCols<2>() = PHt;
        V.template rightCols<2>() = K;
        Pf.noalias() -= U.lazyProduct(V.transpose());
        for (Eigen::Index j = 0; j < N; ++j) {
          for (Eigen::Index i = j + 1; i < N; ++i) Pf(i, j) = Pf(j, i) = 0.5 * (Pf(i, j) + Pf(j, i));
        }
        // Reset: δθ into q̂, δb into b̂, δc into ĉ (c is Euclidean).
        q = boxplus(q, Eigen::Vector3d(dx.template head<3>()));
        b += dx.template segment<3>(3);
        c += dx.tail(n);
        nis_sum += nis;
        accepted.push_back(s.record);
      }
      if (accepted.empty()) continue;
      const double gate = coeffs_.exposure_gate_for(accepted.size(), params_.exposure_gate_probability);
      if (params_.gating && !(nis_sum <= gate)) {
        for (std::size_t r : accepted) g.records[r].verdict = Verdict::rejected_exposure_gate;
        continue;
      }
      state_.q_I_B = q;
      state_.bias_B = b;
      state_.c = c;
      state_.P = Pf.template topLeftCorner<6, 6>();
      state_.P_xc = Pf.topRightCorner(6, n);
      state_.P_cc = Pf.bottomRightCorner(n, n);
      g.any_accepted = true;
    }
  };
  // N = 6 + n: gyro (15), gyro and latency of one or two trackers (16, 17), and gyro, alignment
  // and latency of two trackers (20).
  switch (N) {
    case 15: run(std::integral_constant<int, 15>{}); break;
    case 16: run(std::integral_constant<int, 16>{}); break;
    case 17: run(std::integral_constant<int, 17>{}); break;
    case 20: run(std::integral_constant<int, 20>{}); break;
    default: run(std::integral_constant<int, Eigen::Dynamic>{}); break;
  }
}

void Mekf::update_with_attitudes_calibrated(Group& g) {
  // As update_with_attitudes, over the augmented state, with calibrated_tracker_attitude_residual:
  // H = [H_θ 0 H_c], H_c nonzero in this tracker's δ_S (if estimated) and dL (if estimated)
  // columns only, the latency model's rate that of the star update (the gyro sample covering the
  // group's time, corrected with k̂ and b̂).
  const Eigen::Index n = cal_layout_.size();
  const Eigen::Index N = 6 + n;
  const Eigen::Vector3d omega_B = rate_matrix_ * last_omega_G_ - state_.bias_B;
  Eigen::MatrixXd Pf;
  Eigen::MatrixXd H(3, N);
  for (std::size_t i = g.first_attitude_update; i < g.attitudes.size(); ++i) {
    const UsableAttitude& a = g.attitudes[i];
    const std::size_t tr = a.m.tracker;
    const std::optional<Eigen::Index> off_S = cal_layout_.alignment(tr);
    const std::optional<Eigen::Index> off_L = cal_layout_.latency(tr);
    const Eigen::Vector3d delta_S = off_S ? Eigen::Vector3d(state_.c.segment<3>(*off_S)) : Eigen::Vector3d::Zero();
    const double dL = off_L ? state_.c[*off_L] : 0.0;
    const CalibratedTrackerAttitudeResidual r =
        calibrated_tracker_attitude_residual(state_.q_I_B, params_.trackers[tr].q_B_S, delta_S, dL, omega_B, a.m);
    H.setZero();
    H.leftCols<3>() = r.H_theta;
    if (off_S) H.middleCols<3>(6 + *off_S) = r.H_S;
    if (off_L) H.col(6 + *off_L) = r.H_L;
    assemble(state_, Pf);
    const Eigen::MatrixXd PHt = Pf * H.transpose();
    Eigen::LLT<Eigen::Matrix3d> llt;
    g.considered = true;
    if (!attitude_gate(params_.gating, coeffs_.attitude_gate, r.y, H * PHt + r.R, g.records[a.record], llt)) continue;
    const Eigen::MatrixXd K = llt.solve(PHt.transpose()).transpose();
    const Eigen::VectorXd dx = K * r.y;
    Eigen::MatrixXd L = Eigen::MatrixXd::Identity(N, N);
    L -= K * H;
    Pf = (L * Pf * L.transpose()).eval() + K * r.R * K.transpose();
    symmetrize(Pf);
    split(Pf, state_);
    state_.q_I_B = boxplus(state_.q_I_B, Eigen::Vector3d(dx.head<3>()));
    state_.bias_B += dx.segment<3>(3);
    state_.c += dx.tail(n);
    g.any_accepted = true;
  }
}

}  // namespace hamilton
