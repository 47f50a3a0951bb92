// Internal to the batch solver's sources: the prepared (validated, grouped) data of one window
// and the single-window solve. Not installed; includes no Ceres.
#pragma once

#include <hamilton/estimation/batch/solver.hpp>

#include <cstddef>
#include <span>
#include <vector>

namespace hamilton::batch::detail {

/// One usable star: where it is (its epoch, tracker and index in its exposure), its observation
/// (in the caller's exposures, which outlive the window's solve: a window's data are not copied)
/// and its σ resolved (the tracker's default applied).
struct PreparedStar {
  std::size_t epoch = 0;       // index into PreparedData::t (window-local)
  std::size_t tracker = 0;
  std::size_t index = 0;       // index in its exposure
  const StarObservation* obs = nullptr;
  double sigma = 0.0;          // > 0
  double t = 0.0;              // the exposure's own time [s] (EditRecord::t; within kEpochMergeSeconds of the epoch)
  Eigen::Vector3d b_S = Eigen::Vector3d::Zero();  // obs->b_S moved to the epoch's time (== obs->b_S at the epoch's time)
  /// The observation at the epoch's time, with the resolved σ (and without its identifier).
  StarObservation observation() const { return StarObservation{b_S, obs->r_I, sigma, {}}; }
};

/// One tracker attitude solution (validated before; in the caller's span, which outlives the solve).
struct PreparedAttitude {
  std::size_t epoch = 0;       // index into PreparedData::t (window-local)
  std::size_t tracker = 0;
  std::size_t index = 0;       // rank among the attitudes of this tracker at this time (EditRecord::index)
  const TrackerAttitude* m = nullptr;  // as given (its own time m->t: EditRecord::t)
  TrackerAttitude at_epoch;    // *m moved to the epoch's time (a copy of *m at the epoch's time): what the costs use
};

/// The data of one window: epochs in increasing time, stars grouped by epoch, and the bias block
/// of every epoch. Bias block j holds epochs [segment_begin[j], segment_begin[j+1]): one block per
/// epoch (random walk, bias_segment_seconds = 0), one per segment, or one in all (constant).
struct PreparedData {
  std::vector<double> t;                       // epoch times [s]: measurement times merged within kEpochMergeSeconds
  std::vector<Quaternion> q_B_S;               // the mounting of every tracker
  std::vector<PreparedStar> stars;             // sorted by epoch
  std::vector<std::size_t> star_begin;         // stars of epoch k: [star_begin[k], star_begin[k+1])
  std::vector<PreparedAttitude> attitudes;     // sorted by epoch
  std::vector<std::size_t> attitude_begin;     // attitudes of epoch k: [attitude_begin[k], attitude_begin[k+1])
  std::vector<std::size_t> segment;            // bias block of epoch k (size N)
  std::vector<std::size_t> segment_begin;      // first epoch of each bias block (segment_begin[0] = 0)
  CalibrationLayout calibration;               // empty unless calibrating
  Eigen::VectorXd calibration_prior_sigma;     // prior σ of c (size calibration.size())
  Eigen::VectorXd calibration_prior_mean;      // prior mean of c (same size)
};

/// First guesses (one attitude per epoch, one bias per bias block).
struct InitialGuess {
  std::vector<Quaternion> q;
  std::vector<Eigen::Vector3d> b;  // size = PreparedData::segment_begin.size()
  /// The initializer's covariance of [δθ_k; δb_k] at every epoch where it has one (the smoother's
  /// smoothed P, the MEKF's filtered P), the reference of the convergence rule; empty for QUEST.
  /// has_P[k] says whether P[k] is set (an epoch propagated from a neighbour has none).
  std::vector<Matrix6d> P;
  std::vector<char> has_P;
};

/// Initialization of one window (solver.cpp). `exposures` are the window's exposures in time
/// order (valid trackers), `attitudes` likewise; `prior`, if given, starts the MEKF pass at the window's first epoch.
/// Never throws for bad data: epochs that cannot be initialized are propagated with the gyro from
/// their neighbours.
InitialGuess initialize(const GyroModel& gyro, std::span<const StarTracker> trackers,
                        std::span<const GyroSample> samples, std::span<const StarExposure* const> exposures,
                        std::span<const TrackerAttitude* const> attitudes, const PreparedData& data,
                        const BatchOptions& options, double bias_sigma, const AttitudePrior* prior);

/// Solves one window (solver_window.cpp): passes, editing, covariance. result.epochs/cross/edits
/// and the statistics are filled; timings.assembly/solve/covariance are accumulated.
void solve_window(const GyroModel& gyro, std::span<const GyroSample> samples, const PreparedData& data,
                  InitialGuess guess, const BatchOptions& options, double bias_sigma, std::size_t window,
                  std::size_t windows, BatchResult& result);

}  // namespace hamilton::batch::detail
