// The single-window batch solve: problem assembly, the editing / re-preintegration passes and the
// O(N) covariance. The formulation and the reasons for each choice are in docs/batch.md.
#include "solver_internal.hpp"

#include <hamilton/core/manifold.hpp>
#include "batch/banded_covariance.hpp"
#include "batch/body_quaternion_manifold.hpp"
#include "batch/preintegration.hpp"
#include "batch/residuals.hpp"
#include "batch/segment_covariance.hpp"

#include <Eigen/Cholesky>

#include <ceres/iteration_callback.h>
#include <ceres/loss_function.h>
#include <ceres/ordered_groups.h>
#include <ceres/problem.h>
#include <ceres/solver.h>


#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>

namespace hamilton::batch::detail {
namespace {
using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

using RowMajor24 = Eigen::Matrix<double, 2, 4, Eigen::RowMajor>;
using RowMajor34 = Eigen::Matrix<double, 3, 4, Eigen::RowMajor>;
using RowMajor33 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

class ProgressCallback final : public ceres::IterationCallback {
 public:
  ProgressCallback(const BatchOptions& options, BatchProgress base) : options_(options), base_(base) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    BatchProgress p = base_;
    p.iteration = summary.iteration;
    p.cost = summary.cost;
    options_.progress(p);
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const BatchOptions& options_;
  BatchProgress base_;
};

std::unique_ptr<ceres::LossFunction> make_loss(const BatchOptions& options) {
  switch (options.loss) {
    case Loss::huber:
      return std::make_unique<ceres::HuberLoss>(options.loss_scale);
    case Loss::cauchy:
      return std::make_unique<ceres::CauchyLoss>(options.loss_scale);
    case Loss::none:
      break;
  }
  return nullptr;
}

// The state of one window's solve. Parameter storage is owned here (Ceres holds raw pointers);
// the cost functions too (the problem is rebuilt at every pass with DO_NOT_TAKE_OWNERSHIP, so a
// re-preintegration replaces only the intervals it concerns and edited stars are simply left out).
class WindowSolver {
 public:
  WindowSolver(const GyroModel& gyro, std::span<const GyroSample> samples, const PreparedData& data,
               const InitialGuess& guess, const BatchOptions& options, double bias_sigma)
      : gyro_(gyro), samples_(samples), data_(data), options_(options), loss_(make_loss(options)),
        cal_gyro_(data.calibration.groups().gyro),
        cal_star_(data.calibration.groups().alignment || data.calibration.groups().latency) {
    const std::size_t N = data.t.size();
    q_.resize(N);
    for (std::size_t k = 0; k < N; ++k) q_[k] = guess.q[k].xyzw();
    b_.assign(guess.b.begin(), guess.b.end());
    const std::size_t trackers = data.q_B_S.size();
    delta_S_.assign(trackers, Eigen::Vector3d::Zero());
    delta_L_.assign(trackers, 0.0);
    stars_.resize(data.stars.size());
    attitudes_.resize(data.attitudes.size());
    build_star_costs();
    // active_ and edit_pass_ run over the stars, then the tracker attitudes (one editing pool).
    active_.assign(data.stars.size() + data.attitudes.size(), 1);
    edit_pass_.assign(data.stars.size() + data.attitudes.size(), 0);
    const std::size_t intervals = N > 0 ? N - 1 : 0;
    if (cal_gyro_) {
      cpre_.resize(intervals);
    } else {
      pre_.resize(intervals);
    }
    gyro_costs_.resize(intervals);
    for (std::size_t k = 0; k < intervals; ++k) repreintegrate(k);
    // One prior per calibration block, on the prior σ of the layout (mean zero: the declared values).
    const CalibrationLayout& layout = data.calibration;
    const auto add_prior = [&](Eigen::Index offset, Eigen::Index size, double* block) {
      calibration_priors_.push_back({std::make_unique<CalibrationPriorCost>(data.calibration_prior_mean.segment(offset, size),
                                                                            data.calibration_prior_sigma.segment(offset, size)),
                                     block, offset, size});
    };
    if (const auto o = layout.gyro()) add_prior(*o, 9, k_.data());
    for (std::size_t t = 0; t < trackers; ++t) {
      if (const auto o = layout.alignment(t)) add_prior(*o, 3, delta_S_[t].data());
      if (const auto o = layout.latency(t)) add_prior(*o, 1, &delta_L_[t]);
    }
    // The random walk sampled at the blocks' first epochs (one block per epoch: at every epoch).
    const std::vector<std::size_t>& begin = data.segment_begin;
    for (std::size_t j = 0; j + 1 < begin.size(); ++j) {
      walks_.push_back(std::make_unique<BiasRandomWalkCost>(gyro.rrw, data.t[begin[j + 1]] - data.t[begin[j]]));
    }
    prior_ = std::make_unique<BiasPriorCost>(Eigen::Vector3d::Zero(), bias_sigma);
    // The convergence rule's reference: the initializer's covariance, inverted once (an epoch whose
    // covariance is not positive definite falls back to the Λ_jj metric).
    ref_info_.assign(N, Matrix6d::Zero());
    has_ref_.assign(N, 0);
    for (std::size_t k = 0; k < N && k < guess.has_P.size(); ++k) {
      if (!guess.has_P[k]) continue;
      const Eigen::LDLT<Matrix6d> ldlt(0.5 * (guess.P[k] + guess.P[k].transpose()));
      if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0.0).all()) continue;
      ref_info_[k] = ldlt.solve(Matrix6d::Identity());
      has_ref_[k] = 1;
    }
  }

  Eigen::Vector3d& bias_of_interval(std::size_t k) { return b_[data_.segment[k]]; }
  const Eigen::Vector3d& bias_of_interval(std::size_t k) const { return b_[data_.segment[k]]; }

  void repreintegrate(std::size_t k) {
    if (cal_gyro_) {
      cpre_[k] = preintegrate_gyro_calibrated(samples_, data_.t[k], data_.t[k + 1], bias_of_interval(k), k_, gyro_);
      if (options_.autodiff_residuals) {
        gyro_costs_[k] = make_autodiff_calibrated_gyro_interval_cost(cpre_[k]);
      } else {
        gyro_costs_[k] = std::make_unique<CalibratedGyroIntervalCost>(cpre_[k]);
      }
      return;
    }
    pre_[k] = preintegrate_gyro(samples_, data_.t[k], data_.t[k + 1], bias_of_interval(k), gyro_);
    if (options_.autodiff_residuals) {
      gyro_costs_[k] = make_autodiff_gyro_interval_cost(pre_[k]);
    } else {
      gyro_costs_[k] = std::make_unique<GyroIntervalCost>(pre_[k]);
    }
  }

  // The latency model's body rate at epoch k, at the current k and bias.
  Eigen::Vector3d body_rate(std::size_t k) const {
    const Eigen::Matrix3d dK = cal_gyro_ ? gyro_error_matrix(k_) : Eigen::Matrix3d::Zero();
    return latency_body_rate(gyro_, samples_, data_.t[k], dK, b_[data_.segment[k]]);
  }

  // The star costs: plain unless a tracker group is calibrated; then every star gets the latency
  // model's rate at its epoch as it is now (rebuilt at every pass, as the rate estimate improves).
  void build_star_costs() {
    std::vector<Eigen::Vector3d> omega;
    if (cal_star_) {
      omega.resize(data_.t.size());
      for (std::size_t k = 0; k < omega.size(); ++k) omega[k] = body_rate(k);
    }
    for (std::size_t i = 0; i < data_.stars.size(); ++i) {
      const PreparedStar& s = data_.stars[i];
      const Quaternion& q_B_S = data_.q_B_S[s.tracker];
      if (cal_star_) {
        if (options_.autodiff_residuals) {
          stars_[i] = make_autodiff_calibrated_star_cost(q_B_S, s.observation(), omega[s.epoch]);
        } else {
          stars_[i] = std::make_unique<CalibratedStarCost>(q_B_S, s.observation(), omega[s.epoch]);
        }
      } else if (options_.autodiff_residuals) {
        stars_[i] = make_autodiff_star_cost(q_B_S, s.observation());
      } else {
        stars_[i] = std::make_unique<StarCost>(q_B_S, s.observation());
      }
    }
    // Tracker attitudes: the same rule (no autodiff twin: their checks are the analytic Jacobians
    // against numeric differentiation, tests/estimation/test_batch_attitude_residuals.cpp).
    for (std::size_t i = 0; i < data_.attitudes.size(); ++i) {
      const PreparedAttitude& a = data_.attitudes[i];
      const Quaternion& q_B_S = data_.q_B_S[a.tracker];
      if (cal_star_) {
        attitudes_[i] = std::make_unique<CalibratedTrackerAttitudeCost>(q_B_S, a.at_epoch, omega[a.epoch]);
      } else {
        attitudes_[i] = std::make_unique<TrackerAttitudeCost>(q_B_S, a.at_epoch);
      }
    }
  }
  // Before the next pass: the latency model's rates at the current k and bias.
  void refresh_star_rates() {
    if (cal_star_ && data_.calibration.groups().latency) build_star_costs();
  }

  // The parameter blocks of star i, in its cost's order.
  std::vector<double*> star_blocks(std::size_t i) {
    const PreparedStar& s = data_.stars[i];
    if (!cal_star_) return {q_[s.epoch].data()};
    return {q_[s.epoch].data(), delta_S_[s.tracker].data(), &delta_L_[s.tracker]};
  }
  // The parameter blocks of interval k, in its cost's order.
  std::vector<double*> interval_blocks(std::size_t k) {
    if (!cal_gyro_) return {q_[k].data(), q_[k + 1].data(), bias_of_interval(k).data()};
    return {q_[k].data(), q_[k + 1].data(), bias_of_interval(k).data(), k_.data()};
  }
  bool evaluate_star(std::size_t i, Eigen::Vector2d& r, double** jacobians) const {
    const PreparedStar& s = data_.stars[i];
    const double* params[] = {q_[s.epoch].data(), delta_S_[s.tracker].data(), &delta_L_[s.tracker]};
    return stars_[i]->Evaluate(params, r.data(), jacobians);
  }
  std::vector<double*> attitude_blocks(std::size_t i) {
    const PreparedAttitude& a = data_.attitudes[i];
    if (!cal_star_) return {q_[a.epoch].data()};
    return {q_[a.epoch].data(), delta_S_[a.tracker].data(), &delta_L_[a.tracker]};
  }
  // The whitened residual of tracker attitude i (3).
  bool evaluate_attitude(std::size_t i, Eigen::Vector3d& r, double** jacobians) const {
    const PreparedAttitude& a = data_.attitudes[i];
    const double* params[] = {q_[a.epoch].data(), delta_S_[a.tracker].data(), &delta_L_[a.tracker]};
    return attitudes_[i]->Evaluate(params, r.data(), jacobians);
  }
  // The unwhitened residual of tracker attitude i in S [rad] (EditRecord::residual).
  Eigen::Vector3d attitude_residual(std::size_t i) const {
    const PreparedAttitude& a = data_.attitudes[i];
    const Quaternion q = Quaternion::from_xyzw(q_[a.epoch][0], q_[a.epoch][1], q_[a.epoch][2], q_[a.epoch][3]).normalized();
    Eigen::Vector3d r;
    evaluate_attitude(i, r, nullptr);
    if (!cal_star_) return tracker_attitude_residual(q, data_.q_B_S[a.tracker], a.at_epoch).y;
    // The cost's whitening undone: L is lower triangular and invertible.
    return TrackerAttitudeCost(data_.q_B_S[a.tracker], a.at_epoch).sqrt_info().triangularView<Eigen::Lower>().solve(r);
  }

  // Re-preintegrates every interval whose first-order bias (and gyro-error) correction has grown
  // beyond the threshold; returns how many.
  std::size_t refresh_preintegration() {
    std::size_t count = 0;
    for (std::size_t k = 0; k < gyro_costs_.size(); ++k) {
      Eigen::Vector3d phi;
      if (cal_gyro_) {
        const CalibratedPreintegratedRotation& c = cpre_[k];
        phi = c.rotation.J_dtheta_b * (bias_of_interval(k) - c.rotation.bias_lin_B) + c.J_dtheta_k * (k_ - c.k_lin);
      } else {
        phi = pre_[k].J_dtheta_b * (bias_of_interval(k) - pre_[k].bias_lin_B);
      }
      if (phi.norm() > options_.repreintegration_threshold) {
        repreintegrate(k);
        ++count;
      }
    }
    return count;
  }

  // ρ = per-axis RMS of the whitened residual of every star (|r|/√2), then of every tracker
  // attitude (|r|/√3), at the current attitudes (and calibration): both are 1 on average for a
  // consistent model, so they share one editing pool.
  std::vector<double> normalized_residuals() const {
    std::vector<double> rho(stars_.size() + attitudes_.size());
    for (std::size_t i = 0; i < stars_.size(); ++i) {
      Eigen::Vector2d r;
      if (!evaluate_star(i, r, nullptr)) r.setConstant(std::numeric_limits<double>::max());
      rho[i] = r.norm() / std::sqrt(2.0);
    }
    for (std::size_t i = 0; i < attitudes_.size(); ++i) {
      Eigen::Vector3d r;
      if (!evaluate_attitude(i, r, nullptr)) r.setConstant(std::numeric_limits<double>::max());
      rho[stars_.size() + i] = r.norm() / std::sqrt(3.0);
    }
    return rho;
  }

  // The GMAT-style edit set at the current solution: the fixed point of "RMS over the stars kept;
  // edit every star with ρ > k·RMS", started from no edits. Removing the largest residuals lowers
  // the RMS, so the edited set only grows and the iteration terminates. Returns true if it changed.
  bool update_edits(int pass) {
    const std::vector<double> rho = normalized_residuals();
    std::vector<char> keep(rho.size(), 1);
    for (int iter = 0; iter < 100; ++iter) {
      double sum = 0.0;
      std::size_t n = 0;
      for (std::size_t i = 0; i < rho.size(); ++i) {
        if (keep[i]) {
          sum += rho[i] * rho[i];
          ++n;
        }
      }
      if (n == 0) break;
      const double limit = options_.edit_sigma * std::sqrt(sum / static_cast<double>(n));
      bool changed = false;
      for (std::size_t i = 0; i < rho.size(); ++i) {
        if (keep[i] && rho[i] > limit) {
          keep[i] = 0;
          changed = true;
        }
      }
      if (!changed) break;
    }
    bool changed = false;
    for (std::size_t i = 0; i < rho.size(); ++i) {
      if (keep[i] != active_[i]) {
        changed = true;
        if (!keep[i]) edit_pass_[i] = pass;
      }
      active_[i] = keep[i];
    }
    return changed;
  }

  // The parameter blocks of the convergence rule: every attitude, every bias block, and the
  // calibration blocks of the problem. block_info_ holds each one's diagonal block Λ_jj of the
  // Gauss–Newton information (tangent space for the attitudes), in this order.
  std::size_t calibration_block_count() const { return cal_gyro_ ? 1 + 2 * delta_S_.size() : 2 * delta_S_.size(); }
  double* calibration_block(std::size_t i, int& size) {
    if (cal_gyro_) {
      if (i == 0) {
        size = 9;
        return k_.data();
      }
      --i;
    }
    size = i % 2 == 0 ? 3 : 1;
    return i % 2 == 0 ? delta_S_[i / 2].data() : &delta_L_[i / 2];
  }
  // Index of a parameter block in block_info_ (attitudes, biases, calibration), or -1.
  std::ptrdiff_t block_index(const double* p) const {
    const std::size_t N = q_.size(), M = b_.size();
    if (N > 0 && p >= q_.front().data() && p <= q_.back().data()) return (p - q_.front().data()) / 4;
    if (M > 0 && p >= b_.front().data() && p <= b_.back().data()) return static_cast<std::ptrdiff_t>(N) + (p - b_.front().data()) / 3;
    if (cal_gyro_ && p == k_.data()) return static_cast<std::ptrdiff_t>(N + M);
    const std::size_t base = N + M + (cal_gyro_ ? 1 : 0);
    for (std::size_t t = 0; t < delta_S_.size(); ++t) {
      if (p == delta_S_[t].data()) return static_cast<std::ptrdiff_t>(base + 2 * t);
      if (p == &delta_L_[t]) return static_cast<std::ptrdiff_t>(base + 2 * t + 1);
    }
    return -1;
  }
  // Adds w Jᵀ J of one residual to the diagonal blocks of its parameter blocks.
  void accumulate_block_information(const ceres::CostFunction& cost, const std::vector<double*>& blocks, bool robust) {
    const int rows = cost.num_residuals();
    const std::vector<int32_t>& sizes = cost.parameter_block_sizes();
    scratch_r_.resize(static_cast<std::size_t>(rows));
    std::size_t total = 0;
    for (const int32_t n : sizes) total += static_cast<std::size_t>(rows * n);
    scratch_j_.resize(total);
    std::vector<double*>& jac = scratch_ptr_;
    jac.resize(sizes.size());
    std::size_t at = 0;
    for (std::size_t i = 0; i < sizes.size(); ++i) {
      jac[i] = scratch_j_.data() + at;
      at += static_cast<std::size_t>(rows * sizes[i]);
    }
    if (!cost.Evaluate(blocks.data(), scratch_r_.data(), jac.data())) return;
    double w = 1.0;
    if (robust) {
      double s = 0.0;
      for (const double r : scratch_r_) s += r * r;
      w = loss_weight(s);
    }
    using Dyn = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
    for (std::size_t i = 0; i < sizes.size(); ++i) {
      const std::ptrdiff_t j = block_index(blocks[i]);
      if (j < 0) continue;
      const Eigen::Map<const Dyn> J(jac[i], rows, sizes[i]);
      if (static_cast<std::size_t>(j) < q_.size()) {
        const Eigen::Vector4d& x = q_[static_cast<std::size_t>(j)];
        const Eigen::MatrixXd Jt = J * J_boxplus_ambient(Quaternion::from_xyzw(x[0], x[1], x[2], x[3]).normalized());
        block_info_[static_cast<std::size_t>(j)] += w * Jt.transpose() * Jt;
      } else {
        block_info_[static_cast<std::size_t>(j)] += w * J.transpose() * J;
      }
    }
  }
  // Λ_jj of every block at the current point, over the residuals of the current problem.
  void compute_block_information() {
    const std::size_t N = q_.size(), M = b_.size();
    block_info_.assign(N + M + calibration_block_count(), Eigen::MatrixXd());
    for (std::size_t j = 0; j < N + M; ++j) block_info_[j] = Eigen::Matrix3d::Zero();
    for (std::size_t i = 0; i < calibration_block_count(); ++i) {
      int size = 0;
      calibration_block(i, size);
      block_info_[N + M + i] = Eigen::MatrixXd::Zero(size, size);
    }
    for (std::size_t k = 0; k < gyro_costs_.size(); ++k) accumulate_block_information(*gyro_costs_[k], interval_blocks(k), false);
    for (std::size_t k = 0; k < walks_.size(); ++k) accumulate_block_information(*walks_[k], {b_[k].data(), b_[k + 1].data()}, false);
    accumulate_block_information(*prior_, {b_[0].data()}, false);
    for (const CalibrationPrior& p : calibration_priors_) accumulate_block_information(*p.cost, {p.block}, false);
    for (std::size_t i = 0; i < stars_.size(); ++i) {
      if (active_[i]) accumulate_block_information(*stars_[i], star_blocks(i), true);
    }
    for (std::size_t i = 0; i < attitudes_.size(); ++i) {
      if (active_[stars_.size() + i]) accumulate_block_information(*attitudes_[i], attitude_blocks(i), true);
    }
  }
  // The state the step of the convergence rule is measured from.
  void snapshot() {
    q_prev_ = q_;
    b_prev_ = b_;
    c_prev_.clear();
    for (std::size_t i = 0; i < calibration_block_count(); ++i) {
      int size = 0;
      const double* x = calibration_block(i, size);
      c_prev_.insert(c_prev_.end(), x, x + size);
    }
  }
  // Whether the rule needs Λ_jj: for an epoch without a reference covariance, and for the
  // calibration blocks.
  bool needs_block_information() const {
    return calibration_block_count() > 0 || std::find(has_ref_.begin(), has_ref_.end(), 0) != has_ref_.end();
  }
  // The step from the snapshot to the current state in the rule's metric: per epoch k, the 6-vector
  // δ_k = [δθ_k; δb_s(k)] measured by the reference information P_ref,k⁻¹ (the initializer's
  // covariance), or, without one, the attitude and bias parts each by their Λ_jj; each
  // calibration block by its Λ_jj. Returns the largest √(δᵀ W δ); keeps δ_k in last_delta_.
  double block_step() {
    const std::size_t N = q_.size(), M = b_.size();
    double worst = 0.0;
    last_delta_.resize(N);
    for (std::size_t k = 0; k < N; ++k) {
      const Quaternion a = Quaternion::from_xyzw(q_prev_[k][0], q_prev_[k][1], q_prev_[k][2], q_prev_[k][3]);
      const Quaternion c = Quaternion::from_xyzw(q_[k][0], q_[k][1], q_[k][2], q_[k][3]);
      const std::size_t j = data_.segment[k];
      Vector6d d;
      d << boxminus(c, a), b_[j] - b_prev_[j];
      last_delta_[k] = d;
      if (has_ref_[k]) {
        worst = std::max(worst, d.dot(ref_info_[k] * d));
      } else {
        const Eigen::Vector3d dt = d.head<3>(), db = d.tail<3>();
        worst = std::max(worst, dt.dot(block_info_[k].topLeftCorner<3, 3>() * dt));
        worst = std::max(worst, db.dot(block_info_[N + j].topLeftCorner<3, 3>() * db));
      }
    }
    (void)M;
    std::size_t at = 0;
    for (std::size_t i = 0; i < calibration_block_count(); ++i) {
      int size = 0;
      const double* x = calibration_block(i, size);
      const Eigen::VectorXd d = Eigen::Map<const Eigen::VectorXd>(x, size) - Eigen::Map<const Eigen::VectorXd>(c_prev_.data() + at, size);
      last_c_delta_.resize(c_prev_.size());
      std::copy(d.data(), d.data() + size, last_c_delta_.begin() + static_cast<std::ptrdiff_t>(at));
      at += static_cast<std::size_t>(size);
      worst = std::max(worst, d.dot(block_info_[N + M + i] * d));
    }
    return std::sqrt(worst);
  }

  // One Levenberg–Marquardt solve over the current problem.
  ceres::Solver::Summary solve(int pass, std::size_t window, std::size_t windows, BatchResult& result) {
    const auto t0 = Clock::now();
    ceres::Problem::Options po;
    po.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(po);
    const std::size_t N = q_.size();
    for (std::size_t k = 0; k < N; ++k) problem.AddParameterBlock(q_[k].data(), 4, &manifold_);
    for (auto& b : b_) problem.AddParameterBlock(b.data(), 3);
    if (cal_gyro_) problem.AddParameterBlock(k_.data(), 9);
    if (cal_star_) {
      // Every tracker's δ_S and dL are blocks of the star costs; those not estimated (the
      // reference's alignment, a group not requested) are held at zero.
      for (std::size_t t = 0; t < delta_S_.size(); ++t) {
        problem.AddParameterBlock(delta_S_[t].data(), 3);
        problem.AddParameterBlock(&delta_L_[t], 1);
        if (!data_.calibration.alignment(t)) problem.SetParameterBlockConstant(delta_S_[t].data());
        if (!data_.calibration.latency(t)) problem.SetParameterBlockConstant(&delta_L_[t]);
      }
    }
    for (std::size_t k = 0; k < gyro_costs_.size(); ++k) {
      problem.AddResidualBlock(gyro_costs_[k].get(), nullptr, interval_blocks(k));
    }
    for (std::size_t k = 0; k < walks_.size(); ++k) {
      problem.AddResidualBlock(walks_[k].get(), nullptr, b_[k].data(), b_[k + 1].data());
    }
    problem.AddResidualBlock(prior_.get(), nullptr, b_[0].data());
    for (const CalibrationPrior& p : calibration_priors_) problem.AddResidualBlock(p.cost.get(), nullptr, p.block);
    for (std::size_t i = 0; i < stars_.size(); ++i) {
      if (active_[i]) problem.AddResidualBlock(stars_[i].get(), loss_.get(), star_blocks(i));
    }
    for (std::size_t i = 0; i < attitudes_.size(); ++i) {
      if (active_[stars_.size() + i]) problem.AddResidualBlock(attitudes_[i].get(), loss_.get(), attitude_blocks(i));
    }
    result.timings.assembly += seconds_since(t0);

    const auto t1 = Clock::now();
    ceres::Solver::Options so;
    so.minimizer_type = ceres::TRUST_REGION;
    so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    if (options_.linear_solver == LinearSolver::sparse_schur) {
      so.linear_solver_type = ceres::SPARSE_SCHUR;
    } else {
      so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    }
    so.sparse_linear_algebra_library_type =
        ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE) ? ceres::SUITE_SPARSE
                                                                              : ceres::EIGEN_SPARSE;
    if (cal_gyro_ || cal_star_) {
      // The calibration blocks touch every interval or every star: eliminated last (constrained
      // ordering), they stay a dense border on the banded factor instead of filling it.
      auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
      for (auto& q : q_) ordering->AddElementToGroup(q.data(), 0);
      for (auto& b : b_) ordering->AddElementToGroup(b.data(), 0);
      if (cal_gyro_) ordering->AddElementToGroup(k_.data(), 1);
      if (cal_star_) {
        for (std::size_t t = 0; t < delta_S_.size(); ++t) {
          ordering->AddElementToGroup(delta_S_[t].data(), 1);
          ordering->AddElementToGroup(&delta_L_[t], 1);
        }
      }
      so.linear_solver_ordering = ordering;
    }
    so.max_num_iterations = options_.max_iterations;
    so.num_threads = options_.num_threads;
    so.function_tolerance = options_.function_tolerance;
    so.gradient_tolerance = 1e-14;
    so.parameter_tolerance = 1e-12;
    // The initial guess is close (MEKF or QUEST chain): start almost at Gauss–Newton.
    // With calibration, even that damping is too much: Levenberg–Marquardt damps by diag(JᵀJ)/radius,
    // and c is strongly correlated with the attitudes (a latency with an along-track offset, an
    // unexcited column of K with the bias), so its curvature given the rest is far below its diagonal
    // and a relative damping of 1e-8 already slows those directions to many iterations (13 instead of
    // 3 on a day of nadir pointing). The trust region still shrinks if a step fails.
    so.initial_trust_region_radius = cal_gyro_ || cal_star_ ? 1e16 : 1e8;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
    // The convergence rule (BatchOptions::step_tolerance; docs/batch.md, "Convergence").
    std::optional<StepCallback> step_rule;
    last_step_ = -1.0;
    last_delta_.clear();
    last_c_delta_.clear();
    // Not when calibrating: c is strongly correlated with the attitudes (a latency with an
    // along-track offset), so its steps along the weak directions stay large in σ for several
    // iterations while the attitude steps are already small; Ceres' tolerances decide there.
    if (options_.step_tolerance > 0.0 && !cal_gyro_ && !cal_star_) {
      const auto tb = Clock::now();
      if (needs_block_information()) compute_block_information();
      snapshot();
      result.timings.assembly += seconds_since(tb);
      step_rule.emplace(*this);
      so.update_state_every_iteration = true;
      so.callbacks.push_back(&*step_rule);
    }
    std::optional<ProgressCallback> callback;
    if (options_.progress) {
      BatchProgress base;
      base.stage = BatchProgress::Stage::solve;
      base.window = window;
      base.windows = windows;
      base.pass = pass;
      callback.emplace(options_, base);
      so.callbacks.push_back(&*callback);
    }
    ceres::Solver::Summary summary;
    ceres::Solve(so, &problem, &summary);
    result.timings.solve += seconds_since(t1);
    return summary;
  }

  void covariance(std::vector<BatchEpoch>& epochs, std::vector<Matrix6d>& cross,
                  std::optional<CalibrationEstimate>& calibration) const;
  // The calibration border's elimination (see covariance()); adds its share to cov's blocks.
  // X = T⁻¹ B (segmented_chain_covariance's right-hand side).
  CalibrationEstimate eliminate_calibration(const Eigen::MatrixXd& B, const Eigen::MatrixXd& X,
                                            const Eigen::MatrixXd& C, SegmentedChainCovariance& cov) const;
  // The estimates and their covariance blocks into the result.
  void fill_epochs(SegmentedChainCovariance& cov, std::vector<BatchEpoch>& epochs, std::vector<Matrix6d>& cross) const;

  const BatchOptions& options() const { return options_; }
  const std::vector<Eigen::Vector4d>& q() const { return q_; }
  const std::vector<Eigen::Vector3d>& b() const { return b_; }
  const std::vector<char>& active() const { return active_; }
  const std::vector<int>& edit_pass() const { return edit_pass_; }
  // IRLS weight ρ′(|r|²) of a star or attitude residual with |r|² = s (1 without a robust loss).
  double loss_weight(double s) const;
  std::size_t star_count() const { return stars_.size(); }
  Eigen::Vector3d final_attitude_residual(std::size_t i) const { return attitude_residual(i); }
  Eigen::Vector2d final_star_residual(std::size_t i) const {
    Eigen::Vector2d r;
    if (!evaluate_star(i, r, nullptr)) r.setZero();
    return r * data_.stars[i].sigma;
  }

 private:
  const GyroModel& gyro_;
  std::span<const GyroSample> samples_;
  const PreparedData& data_;
  const BatchOptions& options_;
  BodyQuaternionManifold manifold_;
  std::unique_ptr<ceres::LossFunction> loss_;
  std::vector<Eigen::Vector4d> q_;
  std::vector<Eigen::Vector3d> b_;
  std::vector<std::unique_ptr<ceres::CostFunction>> stars_;
  std::vector<std::unique_ptr<ceres::CostFunction>> attitudes_;
  std::vector<char> active_;
  std::vector<int> edit_pass_;
  std::vector<PreintegratedRotation> pre_;
  std::vector<std::unique_ptr<ceres::CostFunction>> gyro_costs_;
  std::vector<std::unique_ptr<BiasRandomWalkCost>> walks_;
  std::unique_ptr<BiasPriorCost> prior_;
  // Calibration (empty / unused unless BatchOptions::calibration asks for it).
  bool cal_gyro_ = false;
  bool cal_star_ = false;
  GyroErrorVector k_ = GyroErrorVector::Zero();
  std::vector<Eigen::Vector3d> delta_S_;  // per tracker [rad]
  std::vector<double> delta_L_;           // per tracker [s]
  std::vector<CalibratedPreintegratedRotation> cpre_;
  struct CalibrationPrior {
    std::unique_ptr<CalibrationPriorCost> cost;
    double* block;
    Eigen::Index offset;  // in c
    Eigen::Index size;
  };
  std::vector<CalibrationPrior> calibration_priors_;
  // The convergence rule's state: Λ_jj per block, the state before the last step, scratch space.
  std::vector<Eigen::MatrixXd> block_info_;
  std::vector<Eigen::Vector4d> q_prev_;
  std::vector<Eigen::Vector3d> b_prev_;
  std::vector<double> c_prev_;
  std::vector<double> scratch_r_, scratch_j_;
  std::vector<double*> scratch_ptr_;
  double last_step_ = -1.0;
  std::vector<Vector6d> last_delta_;  // per epoch, the last successful step [δθ_k; δb_s(k)]
  std::vector<double> last_c_delta_;  // the calibration blocks' last step, in calibration_block order
  std::vector<Matrix6d> ref_info_;    // P_ref,k⁻¹ where has_ref_[k]
  std::vector<char> has_ref_;

 public:
  // The last successful step measured by the posterior (docs/batch.md, "Convergence"):
  // max over the epochs of √(δ_kᵀ P_k⁻¹ δ_k), P_k the epoch's posterior covariance of [δθ; δb], and
  // for the calibration √(δcᵀ Σ_cc⁻¹ δc). −1 when no step was taken.
  double posterior_step(const std::vector<BatchEpoch>& epochs, const std::optional<CalibrationEstimate>& calibration) const {
    if (last_delta_.size() != epochs.size() || epochs.empty()) return -1.0;
    double worst = 0.0;
    for (std::size_t k = 0; k < epochs.size(); ++k) {
      const Eigen::LDLT<Matrix6d> ldlt(epochs[k].P);
      if (ldlt.info() != Eigen::Success) return HUGE_VAL;
      worst = std::max(worst, last_delta_[k].dot(ldlt.solve(last_delta_[k])));
    }
    if (calibration && !last_c_delta_.empty()) {
      const CalibrationLayout& layout = calibration->layout;
      Eigen::VectorXd dc = Eigen::VectorXd::Zero(layout.size());
      std::size_t at = 0;
      std::size_t i = 0;
      if (cal_gyro_) {
        if (const auto o = layout.gyro()) dc.segment<9>(*o) = Eigen::Map<const Eigen::Matrix<double, 9, 1>>(last_c_delta_.data());
        at += 9;
        ++i;
      }
      for (std::size_t t = 0; t < delta_S_.size(); ++t) {
        if (const auto o = layout.alignment(t)) dc.segment<3>(*o) = Eigen::Map<const Eigen::Vector3d>(last_c_delta_.data() + at);
        at += 3;
        if (const auto o = layout.latency(t)) dc[*o] = last_c_delta_[at];
        at += 1;
        i += 2;
      }
      const Eigen::LDLT<Eigen::MatrixXd> ldlt(calibration->covariance);
      if (ldlt.info() != Eigen::Success) return HUGE_VAL;
      worst = std::max(worst, dc.dot(ldlt.solve(dc)));
    }
    return std::sqrt(std::max(worst, 0.0));
  }
  // The step of the last successful iteration of the last solve (−1 before any).
  double last_step() const { return last_step_; }

 private:
  // Ends a solve at the first successful step below BatchOptions::step_tolerance (the state is
  // written back at every iteration: Solver::Options::update_state_every_iteration).
  class StepCallback final : public ceres::IterationCallback {
   public:
    explicit StepCallback(WindowSolver& s) : s_(s) {}
    ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
      if (summary.iteration == 0 || !summary.step_is_successful) return ceres::SOLVER_CONTINUE;
      s_.last_step_ = s_.block_step();
      s_.snapshot();
      return s_.last_step_ <= s_.options_.step_tolerance ? ceres::SOLVER_TERMINATE_SUCCESSFULLY : ceres::SOLVER_CONTINUE;
    }

   private:
    WindowSolver& s_;
  };
};

// Tangent-space Jacobian of a residual with respect to an attitude block: Ceres' own chain,
// J_tangent = J_ambient · PlusJacobian(q).
template <int Rows>
Eigen::Matrix<double, Rows, 3> tangent(const Eigen::Matrix<double, Rows, 4, Eigen::RowMajor>& J_ambient,
                                       const Eigen::Vector4d& q_xyzw) {
  const Quaternion q = Quaternion::from_xyzw(q_xyzw[0], q_xyzw[1], q_xyzw[2], q_xyzw[3]).normalized();
  return J_ambient * J_boxplus_ambient(q);
}

}  // namespace

// The Gauss–Newton information Λ = Σ Jᵀ W J at the solution, assembled factor by factor from the
// same cost functions Ceres minimized (their analytic Jacobians), then inverted along time by
// segmented_chain_covariance (exact, O(N); the block-tridiagonal and arrow shapes are its special
// cases of one bias block per epoch and one in all). A robust loss enters with its IRLS weight
// ρ′(|r|²) (1 for inliers of the Huber loss), which is the information an M-estimator actually uses
// for that star.
//
// With calibration, Λ = [[T, B], [Bᵀ, C]]: T the chain above, C the n×n information of c, B the
// coupling of every epoch's states with c. c is eliminated as an arrow border (docs/batch.md,
// "Calibration: the covariance"): Σ_cc = (C − Bᵀ T⁻¹ B)⁻¹ with X = T⁻¹ B solved along the
// chain's own elimination (O(N n)), and each epoch's marginal and cross blocks gain X_k Σ_cc X_jᵀ, the exact
// blocks of Λ⁻¹ = T⁻¹ + X Σ_cc Xᵀ.
void WindowSolver::covariance(std::vector<BatchEpoch>& epochs, std::vector<Matrix6d>& cross,
                              std::optional<CalibrationEstimate>& calibration) const {
  const std::size_t N = q_.size();
  const CalibrationLayout& layout = data_.calibration;
  const Eigen::Index n = layout.size();
  const std::size_t M = b_.size();
  // Border rows: state block order [δθ_0 … δθ_{N−1}, δb_0 … δb_{M−1}] (3 each).
  Eigen::MatrixXd B = Eigen::MatrixXd::Zero(n > 0 ? 3 * static_cast<Eigen::Index>(N + M) : 0, n);
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(n, n);
  const auto theta_row = [](std::size_t k) { return 3 * static_cast<Eigen::Index>(k); };
  const auto bias_row = [N](std::size_t j) { return 3 * static_cast<Eigen::Index>(N + j); };

  SegmentedChainInformation info;
  info.star.assign(N, Eigen::Matrix3d::Zero());
  for (std::size_t i = 0; i < stars_.size(); ++i) {
    if (!active_[i]) continue;
    const PreparedStar& s = data_.stars[i];
    const std::size_t k = s.epoch;
    Eigen::Vector2d r;
    RowMajor24 J;
    Eigen::Matrix<double, 2, 3, Eigen::RowMajor> J_S;
    Eigen::Matrix<double, 2, 1> J_L;
    double* jac[] = {J.data(), J_S.data(), J_L.data()};
    if (!evaluate_star(i, r, jac)) continue;
    const double w = loss_weight(r.squaredNorm());
    const Eigen::Matrix<double, 2, 3> Jt = tangent<2>(J, q_[k]);
    info.star[k] += w * Jt.transpose() * Jt;
    if (n == 0 || !cal_star_) continue;
    Eigen::Matrix<double, 2, Eigen::Dynamic> Jc = Eigen::Matrix<double, 2, Eigen::Dynamic>::Zero(2, n);
    if (const auto o = layout.alignment(s.tracker)) Jc.middleCols<3>(*o) = J_S;
    if (const auto o = layout.latency(s.tracker)) Jc.col(*o) = J_L;
    B.middleRows<3>(theta_row(k)) += w * Jt.transpose() * Jc;
    C += w * Jc.transpose() * Jc;
  }
  // Tracker attitudes: 3-row factors on their epoch's attitude (and on c), like the stars.
  for (std::size_t i = 0; i < attitudes_.size(); ++i) {
    if (!active_[stars_.size() + i]) continue;
    const PreparedAttitude& a = data_.attitudes[i];
    const std::size_t k = a.epoch;
    Eigen::Vector3d r;
    RowMajor34 J;
    RowMajor33 J_S;
    Eigen::Vector3d J_L;
    double* jac[] = {J.data(), J_S.data(), J_L.data()};
    if (!evaluate_attitude(i, r, jac)) continue;
    const double w = loss_weight(r.squaredNorm());
    const Eigen::Matrix3d Jt = tangent<3>(J, q_[k]);
    info.star[k] += w * Jt.transpose() * Jt;
    if (n == 0 || !cal_star_) continue;
    Eigen::Matrix<double, 3, Eigen::Dynamic> Jc = Eigen::Matrix<double, 3, Eigen::Dynamic>::Zero(3, n);
    if (const auto o = layout.alignment(a.tracker)) Jc.middleCols<3>(*o) = J_S;
    if (const auto o = layout.latency(a.tracker)) Jc.col(*o) = J_L;
    B.middleRows<3>(theta_row(k)) += w * Jt.transpose() * Jc;
    C += w * Jc.transpose() * Jc;
  }
  info.interval.resize(gyro_costs_.size());
  for (std::size_t k = 0; k < gyro_costs_.size(); ++k) {
    const double* params[] = {q_[k].data(), q_[k + 1].data(), bias_of_interval(k).data(), k_.data()};
    Eigen::Vector3d r;
    RowMajor34 J0, J1;
    RowMajor33 J2;
    Eigen::Matrix<double, 3, 9, Eigen::RowMajor> J3;
    double* jac[] = {J0.data(), J1.data(), J2.data(), J3.data()};
    gyro_costs_[k]->Evaluate(params, r.data(), jac);
    Eigen::Matrix<double, 3, 9> J;  // (δθ_k, δθ_{k+1}, δb)
    J << tangent<3>(J0, q_[k]), tangent<3>(J1, q_[k + 1]), J2;
    info.interval[k] = J.transpose() * J;
    if (const auto o = layout.gyro()) {
      const Eigen::Matrix<double, 9, 9> JtJk = J.transpose() * J3;
      B.middleRows<3>(theta_row(k)) .middleCols<9>(*o) += JtJk.topRows<3>();
      B.middleRows<3>(theta_row(k + 1)).middleCols<9>(*o) += JtJk.middleRows<3>(3);
      B.middleRows<3>(bias_row(data_.segment[k])).middleCols<9>(*o) += JtJk.bottomRows<3>();
      C.block<9, 9>(*o, *o) += J3.transpose() * J3;
    }
  }
  // The bias residuals have constant Jacobians ±I/s and I/σ; they are read from the cost
  // functions all the same, so that the information is exactly what the solver used.
  info.segment_begin = data_.segment_begin;
  for (std::size_t j = 0; j < walks_.size(); ++j) {
    const double* params[] = {b_[j].data(), b_[j + 1].data()};
    Eigen::Vector3d r;
    RowMajor33 J0, J1;
    double* jac[] = {J0.data(), J1.data()};
    walks_[j]->Evaluate(params, r.data(), jac);
    Eigen::Matrix<double, 3, 6> J;
    J << J0, J1;
    info.walk.push_back(J.transpose() * J);
  }
  {
    const double* params[] = {b_[0].data()};
    Eigen::Vector3d r;
    RowMajor33 J;
    double* jac[] = {J.data()};
    prior_->Evaluate(params, r.data(), jac);
    info.prior = J.transpose() * J;
  }
  for (const CalibrationPrior& p : calibration_priors_) {
    const double* params[] = {p.block};
    Eigen::VectorXd r(p.size);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> J(p.size, p.size);
    double* jac[] = {J.data()};
    p.cost->Evaluate(params, r.data(), jac);
    C.block(p.offset, p.offset, p.size, p.size) += J.transpose() * J;
  }

  if (n == 0) {
    SegmentedChainCovariance cov = segmented_chain_covariance(info);
    fill_epochs(cov, epochs, cross);
    return;
  }
  // X = T⁻¹ B from the chain's own elimination, along with T's band.
  Eigen::MatrixXd X;
  SegmentedChainCovariance cov = segmented_chain_covariance(info, B, X);
  info = SegmentedChainInformation{};  // not needed any more: its memory goes before the border's
  calibration = eliminate_calibration(B, X, C, cov);
  fill_epochs(cov, epochs, cross);
}

void WindowSolver::fill_epochs(SegmentedChainCovariance& cov, std::vector<BatchEpoch>& epochs,
                               std::vector<Matrix6d>& cross) const {
  const std::size_t N = q_.size();
  epochs.resize(N);
  for (std::size_t k = 0; k < N; ++k) {
    epochs[k].t = data_.t[k];
    epochs[k].q_I_B = canonical(Quaternion::from_xyzw(q_[k][0], q_[k][1], q_[k][2], q_[k][3]).normalized());
    epochs[k].bias_B = b_[data_.segment[k]];
    epochs[k].P = cov.marginal[k];
  }
  cross = std::move(cov.cross);
}

CalibrationEstimate WindowSolver::eliminate_calibration(const Eigen::MatrixXd& B, const Eigen::MatrixXd& X,
                                                        const Eigen::MatrixXd& C, SegmentedChainCovariance& cov) const {
  const std::size_t N = q_.size();
  const auto theta_row = [](std::size_t k) { return 3 * static_cast<Eigen::Index>(k); };
  const auto bias_row = [N](std::size_t j) { return 3 * static_cast<Eigen::Index>(N + j); };
  Eigen::MatrixXd S = C - B.transpose() * X;
  S = 0.5 * (S + S.transpose()).eval();
  const Eigen::LDLT<Eigen::MatrixXd> s_ldlt(S);
  if (s_ldlt.info() != Eigen::Success || !s_ldlt.isPositive() || (s_ldlt.vectorD().array() <= 0.0).any()) {
    throw NotPositiveDefiniteError("the calibration's information is not positive definite", 0, true);
  }
  const Eigen::Index n = C.rows();
  Eigen::MatrixXd Sigma = s_ldlt.solve(Eigen::MatrixXd::Identity(n, n));
  Sigma = 0.5 * (Sigma + Sigma.transpose()).eval();

  const auto X_of = [&](std::size_t k) {
    Eigen::Matrix<double, 6, Eigen::Dynamic> x(6, n);
    x.topRows<3>() = X.middleRows<3>(theta_row(k));
    x.bottomRows<3>() = X.middleRows<3>(bias_row(data_.segment[k]));
    return x;
  };
  Eigen::Matrix<double, 6, Eigen::Dynamic> X_k = N > 0 ? X_of(0) : Eigen::Matrix<double, 6, Eigen::Dynamic>(6, n);
  for (std::size_t k = 0; k < N; ++k) {
    const Eigen::Matrix<double, 6, Eigen::Dynamic> XS = X_k * Sigma;
    Matrix6d P = cov.marginal[k] + XS * X_k.transpose();
    cov.marginal[k] = 0.5 * (P + P.transpose());
    if (k + 1 < N) {
      const Eigen::Matrix<double, 6, Eigen::Dynamic> X_next = X_of(k + 1);
      cov.cross[k] += XS * X_next.transpose();
      X_k = X_next;
    }
  }

  CalibrationEstimate e;
  e.layout = data_.calibration;
  e.prior_sigma = data_.calibration_prior_sigma;
  e.covariance = Sigma;
  e.x = Eigen::VectorXd::Zero(n);
  if (const auto o = e.layout.gyro()) e.x.segment<9>(*o) = k_;
  for (std::size_t t = 0; t < delta_S_.size(); ++t) {
    if (const auto o = e.layout.alignment(t)) e.x.segment<3>(*o) = delta_S_[t];
    if (const auto o = e.layout.latency(t)) e.x[*o] = delta_L_[t];
  }
  return e;
}

double WindowSolver::loss_weight(double s) const {
  if (!loss_) return 1.0;
  double rho[3];
  loss_->Evaluate(s, rho);
  return rho[1];
}

void solve_window(const GyroModel& gyro, std::span<const GyroSample> samples, const PreparedData& data,
                  InitialGuess guess, const BatchOptions& options, double bias_sigma, std::size_t window,
                  std::size_t windows, BatchResult& result) {
  auto t0 = Clock::now();
  WindowSolver solver(gyro, samples, data, guess, options, bias_sigma);
  result.timings.assembly += seconds_since(t0);

  const bool editing = options.edit_sigma > 0.0;
  // Editing before the first solve, at the initial guess: the MEKF's gated estimate is already
  // close, so gross outliers are removed before they can pull an unrobust first solution.
  if (editing) solver.update_edits(1);
  // Re-preintegration passes are bounded separately: each one only refines the linearization of
  // the bias correction, which converges in one or two.
  const int max_passes = std::max(1, options.max_edit_passes) + 3;
  int repre_passes = 0;
  double final_cost = 0.0;
  int last_pass = 0;
  bool stopped_by_rule = false;
  for (int pass = 1;; ++pass) {
    const ceres::Solver::Summary summary = solver.solve(pass, window, windows, result);
    ++result.passes;
    result.iterations += static_cast<int>(summary.iterations.size());
    final_cost = summary.final_cost;
    last_pass = pass;
    stopped_by_rule = summary.termination_type == ceres::USER_SUCCESS;
    if (summary.termination_type != ceres::CONVERGENCE && summary.termination_type != ceres::USER_SUCCESS) {
      result.converged = false;
      result.termination = summary.message;
    } else if (result.converged) {
      result.termination = summary.message;
    }
    if (pass >= max_passes) break;
    const auto ta = Clock::now();
    const std::size_t refreshed = solver.refresh_preintegration();
    result.timings.assembly += seconds_since(ta);
    bool again = false;
    if (refreshed > 0 && repre_passes < 3) {
      ++repre_passes;
      ++result.repreintegrations;
      again = true;
    }
    if (editing && pass < options.max_edit_passes && solver.update_edits(pass + 1)) again = true;
    if (!again) break;
    solver.refresh_star_rates();
  }

  if (options.progress) {
    BatchProgress p;
    p.stage = BatchProgress::Stage::covariance;
    p.window = window;
    p.windows = windows;
    options.progress(p);
  }
  const auto covariance = [&] {
    const auto tc = Clock::now();
    try {
      solver.covariance(result.epochs, result.cross, result.calibration);
    } catch (const NotPositiveDefiniteError& e) {
      throw BatchError(std::string("solve_batch: the data do not determine the state (") + e.what() + ")");
    }
    result.timings.covariance += seconds_since(tc);
  };
  covariance();
  // The rule checked against the posterior itself: the reference covariance of the iterations is
  // the initializer's (or Λ_jj), which can differ from the batch's own. If the last step is above
  // the tolerance by the posterior's measure, one more solve from here (it starts at the solution,
  // so it stops after one small step) and its covariance.
  double posterior_step = solver.posterior_step(result.epochs, result.calibration);
  if (options.step_tolerance > 0.0 && stopped_by_rule && posterior_step > options.step_tolerance) {
    const ceres::Solver::Summary summary = solver.solve(++last_pass, window, windows, result);
    ++result.passes;
    result.iterations += static_cast<int>(summary.iterations.size());
    final_cost = summary.final_cost;
    covariance();
    posterior_step = solver.posterior_step(result.epochs, result.calibration);
  }
  result.final_step = std::max(result.final_step, posterior_step);
  result.final_cost += final_cost;

  const std::vector<double> rho = solver.normalized_residuals();
  double sum = 0.0;
  std::size_t used = 0;
  const std::size_t S = solver.star_count();
  double att_sum = 0.0;
  std::size_t att_used = 0;
  for (std::size_t i = S; i < rho.size(); ++i) {
    if (solver.active()[i]) {
      att_sum += rho[i] * rho[i];
      ++att_used;
      continue;
    }
    const PreparedAttitude& a = data.attitudes[i - S];
    EditRecord e;
    e.t = a.m->t;  // its own time (the program's residual log matches it)
    e.tracker = a.tracker;
    e.index = a.index;
    e.normalized_residual = rho[i];
    e.pass = solver.edit_pass()[i];
    e.reason = EditReason::sigma_edit;
    e.kind = EditedMeasurement::tracker_attitude;
    e.residual = solver.final_attitude_residual(i - S);
    e.dof = 3;
    result.edits.push_back(std::move(e));
  }
  result.attitudes_used = att_used;
  result.attitude_rms = att_used > 0 ? std::sqrt(att_sum / static_cast<double>(att_used)) : 0.0;
  for (std::size_t i = 0; i < S; ++i) {
    if (solver.active()[i]) {
      sum += rho[i] * rho[i];
      ++used;
    } else {
      const PreparedStar& s = data.stars[i];
      EditRecord e;
      e.t = s.t;
      e.tracker = s.tracker;
      e.index = s.index;
      e.star_id = s.obs->star_id;
      e.normalized_residual = rho[i];
      e.pass = solver.edit_pass()[i];
      e.reason = EditReason::sigma_edit;
      e.residual.head<2>() = solver.final_star_residual(i);
      result.edits.push_back(std::move(e));
    }
  }
  result.stars_used = used;
  result.star_rms = used > 0 ? std::sqrt(sum / static_cast<double>(used)) : 0.0;
}

}  // namespace hamilton::batch::detail
