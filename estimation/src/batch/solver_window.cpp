// The single-window batch solve: problem assembly, the editing / re-preintegration passes and the
// O(N) covariance. The formulation and the reasons for each choice are in docs/batch.md.
#include "solver_internal.hpp"

#include <hamilton/core/manifold.hpp>
#include "batch/banded_covariance.hpp"
#include "batch/body_quaternion_manifold.hpp"
#include "batch/preintegration.hpp"
#include "batch/residuals.hpp"
#include "batch/segment_covariance.hpp"

#include <ceres/iteration_callback.h>
#include <ceres/loss_function.h>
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
      : gyro_(gyro), samples_(samples), data_(data), options_(options), loss_(make_loss(options)) {
    const std::size_t N = data.t.size();
    q_.resize(N);
    for (std::size_t k = 0; k < N; ++k) q_[k] = guess.q[k].xyzw();
    b_.assign(guess.b.begin(), guess.b.end());
    stars_.reserve(data.stars.size());
    for (const PreparedStar& s : data.stars) {
      if (options.autodiff_residuals) {
        stars_.push_back(make_autodiff_star_cost(data.q_B_S[s.tracker], s.observation()));
      } else {
        stars_.push_back(std::make_unique<StarCost>(data.q_B_S[s.tracker], s.observation()));
      }
    }
    active_.assign(data.stars.size(), 1);
    edit_pass_.assign(data.stars.size(), 0);
    pre_.resize(N > 0 ? N - 1 : 0);
    gyro_costs_.resize(pre_.size());
    for (std::size_t k = 0; k < pre_.size(); ++k) repreintegrate(k);
    // The random walk sampled at the blocks' first epochs (one block per epoch: at every epoch).
    const std::vector<std::size_t>& begin = data.segment_begin;
    for (std::size_t j = 0; j + 1 < begin.size(); ++j) {
      walks_.push_back(std::make_unique<BiasRandomWalkCost>(gyro.rrw, data.t[begin[j + 1]] - data.t[begin[j]]));
    }
    prior_ = std::make_unique<BiasPriorCost>(Eigen::Vector3d::Zero(), bias_sigma);
  }

  Eigen::Vector3d& bias_of_interval(std::size_t k) { return b_[data_.segment[k]]; }
  const Eigen::Vector3d& bias_of_interval(std::size_t k) const { return b_[data_.segment[k]]; }

  void repreintegrate(std::size_t k) {
    pre_[k] = preintegrate_gyro(samples_, data_.t[k], data_.t[k + 1], bias_of_interval(k), gyro_);
    if (options_.autodiff_residuals) {
      gyro_costs_[k] = make_autodiff_gyro_interval_cost(pre_[k]);
    } else {
      gyro_costs_[k] = std::make_unique<GyroIntervalCost>(pre_[k]);
    }
  }

  // Re-preintegrates every interval whose first-order bias correction has grown beyond the
  // threshold; returns how many.
  std::size_t refresh_preintegration() {
    std::size_t count = 0;
    for (std::size_t k = 0; k < pre_.size(); ++k) {
      const Eigen::Vector3d phi_b = pre_[k].J_dtheta_b * (bias_of_interval(k) - pre_[k].bias_lin_B);
      if (phi_b.norm() > options_.repreintegration_threshold) {
        repreintegrate(k);
        ++count;
      }
    }
    return count;
  }

  // ρ = |r|/√2 of every star at the current attitudes.
  std::vector<double> normalized_residuals() const {
    std::vector<double> rho(stars_.size());
    for (std::size_t i = 0; i < stars_.size(); ++i) {
      const double* params[] = {q_[data_.stars[i].epoch].data()};
      Eigen::Vector2d r;
      if (!stars_[i]->Evaluate(params, r.data(), nullptr)) r.setConstant(std::numeric_limits<double>::max());
      rho[i] = r.norm() / std::sqrt(2.0);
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
    for (std::size_t k = 0; k < gyro_costs_.size(); ++k) {
      problem.AddResidualBlock(gyro_costs_[k].get(), nullptr, q_[k].data(), q_[k + 1].data(),
                               bias_of_interval(k).data());
    }
    for (std::size_t k = 0; k < walks_.size(); ++k) {
      problem.AddResidualBlock(walks_[k].get(), nullptr, b_[k].data(), b_[k + 1].data());
    }
    problem.AddResidualBlock(prior_.get(), nullptr, b_[0].data());
    for (std::size_t i = 0; i < stars_.size(); ++i) {
      if (active_[i]) problem.AddResidualBlock(stars_[i].get(), loss_.get(), q_[data_.stars[i].epoch].data());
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
    so.max_num_iterations = options_.max_iterations;
    so.num_threads = options_.num_threads;
    so.function_tolerance = options_.function_tolerance;
    so.gradient_tolerance = 1e-14;
    so.parameter_tolerance = 1e-12;
    // The initial guess is close (MEKF or QUEST chain): start almost at Gauss–Newton.
    so.initial_trust_region_radius = 1e8;
    so.logging_type = ceres::SILENT;
    so.minimizer_progress_to_stdout = false;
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

  void covariance(std::vector<BatchEpoch>& epochs, std::vector<Matrix6d>& cross) const;

  const BatchOptions& options() const { return options_; }
  const std::vector<Eigen::Vector4d>& q() const { return q_; }
  const std::vector<Eigen::Vector3d>& b() const { return b_; }
  const std::vector<char>& active() const { return active_; }
  const std::vector<int>& edit_pass() const { return edit_pass_; }
  // IRLS weight ρ′(|r|²) of a star residual r (1 without a robust loss).
  double star_weight(const Eigen::Vector2d& r) const;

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
  std::vector<char> active_;
  std::vector<int> edit_pass_;
  std::vector<PreintegratedRotation> pre_;
  std::vector<std::unique_ptr<ceres::CostFunction>> gyro_costs_;
  std::vector<std::unique_ptr<BiasRandomWalkCost>> walks_;
  std::unique_ptr<BiasPriorCost> prior_;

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
void WindowSolver::covariance(std::vector<BatchEpoch>& epochs, std::vector<Matrix6d>& cross) const {
  const std::size_t N = q_.size();
  SegmentedChainInformation info;
  info.star.assign(N, Eigen::Matrix3d::Zero());
  for (std::size_t i = 0; i < stars_.size(); ++i) {
    if (!active_[i]) continue;
    const std::size_t k = data_.stars[i].epoch;
    const double* params[] = {q_[k].data()};
    Eigen::Vector2d r;
    RowMajor24 J;
    double* jac[] = {J.data()};
    if (!stars_[i]->Evaluate(params, r.data(), jac)) continue;
    const Eigen::Matrix<double, 2, 3> Jt = tangent<2>(J, q_[k]);
    info.star[k] += star_weight(r) * Jt.transpose() * Jt;
  }
  info.interval.resize(gyro_costs_.size());
  for (std::size_t k = 0; k < gyro_costs_.size(); ++k) {
    const double* params[] = {q_[k].data(), q_[k + 1].data(), bias_of_interval(k).data()};
    Eigen::Vector3d r;
    RowMajor34 J0, J1;
    RowMajor33 J2;
    double* jac[] = {J0.data(), J1.data(), J2.data()};
    gyro_costs_[k]->Evaluate(params, r.data(), jac);
    Eigen::Matrix<double, 3, 9> J;  // (δθ_k, δθ_{k+1}, δb)
    J << tangent<3>(J0, q_[k]), tangent<3>(J1, q_[k + 1]), J2;
    info.interval[k] = J.transpose() * J;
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

  const SegmentedChainCovariance cov = segmented_chain_covariance(info);
  epochs.resize(N);
  for (std::size_t k = 0; k < N; ++k) {
    epochs[k].t = data_.t[k];
    epochs[k].q_I_B = canonical(Quaternion::from_xyzw(q_[k][0], q_[k][1], q_[k][2], q_[k][3]).normalized());
    epochs[k].bias_B = b_[data_.segment[k]];
    epochs[k].P = cov.marginal[k];
  }
  cross = cov.cross;
}

double WindowSolver::star_weight(const Eigen::Vector2d& r) const {
  if (!loss_) return 1.0;
  double rho[3];
  loss_->Evaluate(r.squaredNorm(), rho);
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
  for (int pass = 1;; ++pass) {
    const ceres::Solver::Summary summary = solver.solve(pass, window, windows, result);
    ++result.passes;
    result.iterations += static_cast<int>(summary.iterations.size());
    final_cost = summary.final_cost;
    if (summary.termination_type != ceres::CONVERGENCE) {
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
  }
  result.final_cost += final_cost;

  if (options.progress) {
    BatchProgress p;
    p.stage = BatchProgress::Stage::covariance;
    p.window = window;
    p.windows = windows;
    options.progress(p);
  }
  const auto tc = Clock::now();
  try {
    solver.covariance(result.epochs, result.cross);
  } catch (const NotPositiveDefiniteError& e) {
    throw BatchError(std::string("solve_batch: the data do not determine the state (") + e.what() + ")");
  }
  result.timings.covariance += seconds_since(tc);

  const std::vector<double> rho = solver.normalized_residuals();
  double sum = 0.0;
  std::size_t used = 0;
  for (std::size_t i = 0; i < rho.size(); ++i) {
    if (solver.active()[i]) {
      sum += rho[i] * rho[i];
      ++used;
    } else {
      const PreparedStar& s = data.stars[i];
      EditRecord e;
      e.t = data.t[s.epoch];
      e.tracker = s.tracker;
      e.index = s.index;
      e.star_id = s.obs->star_id;
      e.normalized_residual = rho[i];
      e.pass = solver.edit_pass()[i];
      e.reason = EditReason::sigma_edit;
      result.edits.push_back(std::move(e));
    }
  }
  result.stars_used = used;
  result.star_rms = used > 0 ? std::sqrt(sum / static_cast<double>(used)) : 0.0;
}

}  // namespace hamilton::batch::detail
