// The public entry points of the batch solver: validation, grouping into epochs, windows and their
// joins, initialization (MEKF or QUEST chain) and the gyro-rate bridge. No Ceres here: the Ceres
// problem lives in solver_window.cpp, so that this file compiles quickly.
#include "solver_internal.hpp"

#include <hamilton/core/manifold.hpp>
#include "batch/preintegration.hpp"
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/estimation/smoother.hpp>
#include <hamilton/estimation/wahba.hpp>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <iterator>
#include <mutex>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <utility>

namespace hamilton::batch {
namespace {

using Clock = std::chrono::steady_clock;

[[noreturn]] void fail(const std::string& why) { throw BatchError("solve_batch: " + why); }

bool finite_positive(double x) { return std::isfinite(x) && x > 0.0; }

void validate_options_impl(const BatchOptions& o) {
  if (!finite_positive(o.loss_scale)) fail("loss_scale must be finite and > 0");
  if (!(std::isfinite(o.edit_sigma) && (o.edit_sigma == 0.0 || o.edit_sigma >= 1.0))) {
    fail("edit_sigma must be 0 (no editing) or >= 1");
  }
  if (o.max_edit_passes < 1) fail("max_edit_passes must be >= 1");
  if (o.max_iterations < 1) fail("max_iterations must be >= 1");
  if (o.num_threads < 1) fail("num_threads must be >= 1");
  if (!(std::isfinite(o.window_overlap_seconds) && o.window_overlap_seconds >= 0.0)) {
    fail("window_overlap_seconds must be finite and >= 0");
  }
  if (!(std::isfinite(o.window_seconds) &&
        (o.window_seconds == 0.0 || o.window_seconds > o.window_overlap_seconds))) {
    fail("window_seconds must be 0 (one window) or longer than window_overlap_seconds");
  }
  if (!(std::isfinite(o.bias_segment_seconds) && o.bias_segment_seconds >= 0.0)) {
    fail("bias_segment_seconds must be finite and >= 0");
  }
  if (o.bias_segment_seconds > 0.0 && o.bias_model != BiasModel::random_walk) {
    fail("bias_segment_seconds applies to the random-walk bias model only");
  }
  if (o.initial_attitude) {
    if (o.initialization == Initialization::quest_chain) {
      fail("initial_attitude needs Initialization::smoother or Initialization::mekf");
    }
    if (!o.initial_attitude->q_I_B.is_unit(1e-9)) fail("initial_attitude.q_I_B must be a unit quaternion");
    const Eigen::Matrix3d& P = o.initial_attitude->P_att;
    if (!P.allFinite() || !P.isApprox(P.transpose(), 1e-9) || Eigen::LLT<Eigen::Matrix3d>(P).info() != Eigen::Success) {
      fail("initial_attitude.P_att must be finite, symmetric and positive definite");
    }
  }
  if (!finite_positive(o.repreintegration_threshold)) fail("repreintegration_threshold must be finite and > 0");
  if (!finite_positive(o.function_tolerance)) fail("function_tolerance must be finite and > 0");
  if (!(std::isfinite(o.step_tolerance) && o.step_tolerance >= 0.0)) fail("step_tolerance must be finite and >= 0");
  if (!finite_positive(o.default_bias_sigma)) fail("default_bias_sigma must be finite and > 0");
  if (o.calibration.any() && o.window_seconds != 0.0) {
    fail("calibration estimates constants shared by all the data: it needs one window (window_seconds = 0)");
  }
}

void validate_models(const GyroModel& gyro, std::span<const StarTracker> trackers, const BatchOptions& o) {
  validate_options_impl(o);
  if (gyro.bias_sigma && !finite_positive(*gyro.bias_sigma)) fail("gyro.bias_sigma must be finite and > 0");
  if (!finite_positive(gyro.arw)) fail("the gyro angle random walk (arw) must be finite and > 0");
  if (o.bias_model == BiasModel::random_walk && !finite_positive(gyro.rrw)) {
    fail("the random-walk bias model needs a finite rate random walk rrw > 0 (or use BiasModel::constant)");
  }
  if (!gyro.q_B_G.is_unit(1e-9)) fail("the gyro mounting q_B_G must be a unit quaternion");
  for (std::size_t j = 0; j < trackers.size(); ++j) {
    if (!trackers[j].q_B_S.is_unit(1e-9)) fail("tracker " + std::to_string(j) + ": mounting q_B_S must be unit");
    if (!(std::isfinite(trackers[j].sigma) && trackers[j].sigma >= 0.0)) {
      fail("tracker " + std::to_string(j) + ": sigma must be finite and >= 0");
    }
  }
  if (o.calibration.any()) {
    try {
      const CalibrationLayout layout(o.calibration, trackers.size());
      (void)layout.prior_sigma(gyro, trackers);
      if (o.calibration_prior_mean.size() != 0 &&
          (o.calibration_prior_mean.size() != layout.size() || !o.calibration_prior_mean.allFinite())) {
        fail("calibration_prior_mean must be empty or hold one finite value per calibration parameter (" +
             std::to_string(layout.size()) + ")");
      }
    } catch (const CalibrationError& e) {
      fail(e.what());
    }
  }
}

// Returns the number of stars.
std::size_t validate_exposures(std::span<const StarTracker> trackers, std::span<const StarExposure> exposures) {
  std::size_t stars = 0;
  for (const StarExposure& e : exposures) {
    if (!std::isfinite(e.t)) fail("an exposure time is not finite");
    if (e.tracker >= trackers.size()) {
      fail("an exposure at t = " + std::to_string(e.t) + " names tracker " + std::to_string(e.tracker) + " but only " +
           std::to_string(trackers.size()) + " trackers are given");
    }
    stars += e.stars.size();
  }
  return stars;
}

// Tracker attitudes are checked in full here (the star checks that edit a star as invalid have no
// counterpart: an attitude solution that is not a rotation, or has no valid covariance, is a
// reader's or caller's error).
void validate_attitudes(std::span<const StarTracker> trackers, std::span<const TrackerAttitude> attitudes) {
  for (const TrackerAttitude& a : attitudes) {
    const std::string at = "a tracker attitude at t = " + std::to_string(a.t);
    if (!std::isfinite(a.t)) fail("a tracker attitude time is not finite");
    if (a.tracker >= trackers.size()) {
      fail(at + " names tracker " + std::to_string(a.tracker) + " but only " + std::to_string(trackers.size()) +
           " trackers are given");
    }
    if (!(a.q_I_S.xyzw().allFinite() && a.q_I_S.is_unit(1e-6))) fail(at + ": q_I_S must be a unit quaternion");
    const Eigen::Matrix3d& C = a.cov_S;
    const double scale = C.cwiseAbs().maxCoeff();
    const Eigen::LLT<Eigen::Matrix3d> llt(0.5 * (C + C.transpose()));
    if (!(C.allFinite() && (C - C.transpose()).cwiseAbs().maxCoeff() <= 1e-9 * scale) || llt.info() != Eigen::Success ||
        !(Eigen::Matrix3d(llt.matrixL()).diagonal().minCoeff() > 1e-150 * std::sqrt(scale))) {
      fail(at + ": cov_S must be finite, symmetric and positive definite");
    }
  }
}

void validate_samples(std::span<const GyroSample> samples, double t_min, double t_max) {
  if (samples.size() < 2) fail("need at least two gyro samples");
  for (std::size_t i = 0; i < samples.size(); ++i) {
    if (!std::isfinite(samples[i].t) || !samples[i].omega_G.allFinite()) fail("a gyro sample is not finite");
    if (i > 0 && !(samples[i].t > samples[i - 1].t)) {
      fail("gyro time stamps must be strictly increasing (at t = " + std::to_string(samples[i].t) + ")");
    }
  }
  if (samples.front().t > t_min || samples.back().t < t_max) {
    std::ostringstream out;
    out.precision(17);
    out << "the gyro samples [" << samples.front().t << ", " << samples.back().t
        << "] s do not cover the measurements [" << t_min << ", " << t_max << "] s";
    fail(out.str());
  }
}

bool usable(const StarObservation& s) {
  return s.b_S.allFinite() && s.r_I.allFinite() && std::abs(s.b_S.norm() - 1.0) <= 1e-6 &&
         std::abs(s.r_I.norm() - 1.0) <= 1e-6 && std::isfinite(s.sigma) && s.sigma > 0.0;
}

// The window's data: epochs [first, last] of the sorted exposures.
detail::PreparedData prepare(std::span<const StarExposure* const> sorted,
                             std::span<const TrackerAttitude* const> sorted_attitudes,
                             std::span<const StarTracker> trackers, const GyroModel& gyro,
                             std::span<const GyroSample> samples, const BatchOptions& options) {
  detail::PreparedData d;
  for (const StarTracker& tr : trackers) d.q_B_S.push_back(tr.q_B_S);
  if (options.calibration.any()) {
    d.calibration = CalibrationLayout(options.calibration, trackers.size());
    d.calibration_prior_sigma = d.calibration.prior_sigma(gyro, trackers);
    d.calibration_prior_mean = options.calibration_prior_mean.size() != 0
                                   ? options.calibration_prior_mean
                                   : Eigen::VectorXd::Zero(d.calibration.size());
  }
  // The epochs: the times of both kinds, merged; times closer than kEpochMergeSeconds to an
  // epoch's first time join it (a gyro interval of 1e-7 s would carry ~1/dt information and
  // break the covariance).
  std::vector<double> times;
  for (const StarExposure* e : sorted) times.push_back(e->t);
  for (const TrackerAttitude* a : sorted_attitudes) times.push_back(a->t);
  std::sort(times.begin(), times.end());
  for (const double t : times) {
    if (d.t.empty() || !(t - d.t.back() < kEpochMergeSeconds)) d.t.push_back(t);
  }
  // The epoch of time t: the last epoch at or before it.
  const auto epoch_of = [&d](double t) {
    return static_cast<std::size_t>(std::upper_bound(d.t.begin(), d.t.end(), t) - d.t.begin()) - 1;
  };
  // A measurement off its epoch's time is moved there with the gyro rate: q_I_B(t_m) =
  // q_I_B(t_e) ⊗ Exp(ω_B (t_m − t_e)). The bias is not known yet; its share is |b|·dt < 1e-9 rad.
  const auto body_step = [&](std::size_t k, double t_m) {
    const Eigen::Vector3d omega =
        latency_body_rate(gyro, samples, d.t[k], Eigen::Matrix3d::Zero(), Eigen::Vector3d::Zero());
    return Exp(Eigen::Vector3d(omega * (t_m - d.t[k])));
  };
  for (std::size_t i = 0; i < sorted_attitudes.size(); ++i) {
    const TrackerAttitude* a = sorted_attitudes[i];
    detail::PreparedAttitude p;
    p.epoch = epoch_of(a->t);
    p.tracker = a->tracker;
    p.m = a;
    p.at_epoch = *a;
    if (a->t != d.t[p.epoch]) {
      // q_I_S(t_m) = q_I_B(t_e) ⊗ Δ ⊗ q_B_S, so q_I_B(t_e) ⊗ q_B_S = q_I_S(t_m) ⊗ q_B_S* ⊗ Δ* ⊗ q_B_S.
      const Quaternion& q_B_S = d.q_B_S[a->tracker];
      p.at_epoch.q_I_S =
          (a->q_I_S * q_B_S.conjugate() * body_step(p.epoch, a->t).conjugate() * q_B_S).normalized();
    }
    for (std::size_t j = i; j-- > 0 && sorted_attitudes[j]->t == a->t;) {
      if (sorted_attitudes[j]->tracker == a->tracker) ++p.index;
    }
    d.attitudes.push_back(p);
  }
  std::size_t next_attitude = 0;
  for (std::size_t k = 0; k < d.t.size(); ++k) {
    while (next_attitude < d.attitudes.size() && d.attitudes[next_attitude].epoch < k) ++next_attitude;
    d.attitude_begin.push_back(next_attitude);
  }
  d.attitude_begin.push_back(d.attitudes.size());
  std::size_t k_star = 0;
  for (const StarExposure* e : sorted) {
    while (k_star < d.t.size() && d.t[k_star] <= e->t) {
      d.star_begin.push_back(d.stars.size());
      ++k_star;
    }
    const StarTracker& tr = trackers[e->tracker];
    for (std::size_t i = 0; i < e->stars.size(); ++i) {
      detail::PreparedStar s;
      s.epoch = k_star - 1;
      s.tracker = e->tracker;
      s.index = i;
      s.obs = &e->stars[i];
      s.sigma = s.obs->sigma == 0.0 ? tr.sigma : s.obs->sigma;
      s.t = e->t;
      s.b_S = s.obs->b_S;
      if (e->t != d.t[s.epoch] && s.b_S.allFinite()) {
        // b_S = R_S_B Δᵀ R_B_I(t_e) r_I at t_m; at t_e: R_S_B Δ R_B_S b_S.
        const Quaternion& q_B_S = d.q_B_S[e->tracker];
        s.b_S = rotate(q_B_S.conjugate(), rotate(body_step(s.epoch, e->t), rotate(q_B_S, s.obs->b_S)));
      }
      if (usable(s.observation())) d.stars.push_back(s);
    }
  }
  while (d.star_begin.size() < d.t.size() + 1) d.star_begin.push_back(d.stars.size());
  return d;
}

// The bias block of every epoch (see BatchOptions::bias_segment_seconds); `t_origin` is the first
// exposure of all the data, so that every window uses the same segment grid.
void assign_bias_blocks(detail::PreparedData& d, const BatchOptions& o, double t_origin) {
  const std::size_t N = d.t.size();
  d.segment.assign(N, 0);
  d.segment_begin.assign(1, 0);
  if (o.bias_model == BiasModel::constant) return;
  const double T = o.bias_segment_seconds;
  double key = 0.0;
  for (std::size_t k = 0; k < N; ++k) {
    const double next = T > 0.0 ? std::floor((d.t[k] - t_origin) / T) : static_cast<double>(k);
    if (k > 0 && next != key) d.segment_begin.push_back(k);
    key = next;
    d.segment[k] = d.segment_begin.size() - 1;
  }
}

// Samples from the row at or before t0 to the row at or after t1.
std::span<const GyroSample> sample_range(std::span<const GyroSample> samples, double t0, double t1) {
  auto first = std::upper_bound(samples.begin(), samples.end(), t0,
                                [](double t, const GyroSample& s) { return t < s.t; });
  if (first != samples.begin()) --first;
  auto last = std::lower_bound(samples.begin(), samples.end(), t1,
                               [](const GyroSample& s, double t) { return s.t < t; });
  if (last != samples.end()) ++last;
  return samples.subspan(static_cast<std::size_t>(first - samples.begin()),
                         static_cast<std::size_t>(last - first));
}



}  // namespace

namespace detail {

InitialGuess initialize(const GyroModel& gyro, std::span<const StarTracker> trackers,
                        std::span<const GyroSample> samples, std::span<const StarExposure* const> exposures,
                        std::span<const TrackerAttitude* const> attitudes, const PreparedData& data,
                        const BatchOptions& options, double bias_sigma, const AttitudePrior* prior) {
  const std::size_t N = data.t.size();
  std::vector<std::optional<Quaternion>> q(N);
  std::vector<std::optional<Eigen::Vector3d>> b(N);
  InitialGuess out;

  if (options.initialization == Initialization::mekf || options.initialization == Initialization::smoother) {
    // Not when calibrating: from the smoother's (uncalibrated) start Ceres' function tolerance
    // stops at another point of the weak calibration directions (0.27 σ of attitude apart on the
    // full day with gyro,latency) than from the MEKF's; that run keeps the MEKF start until its
    // convergence is tightened (docs/batch.md, "Initialization").
    const bool smooth = options.initialization == Initialization::smoother && !options.calibration.any();
    MekfParameters p;
    p.gyro = gyro;
    p.gyro.bias_sigma = bias_sigma;
    p.trackers.assign(trackers.begin(), trackers.end());
    Mekf filter(p);
    if (prior) filter.initialize(data.t.front(), prior->q_I_B, prior->P_att);
    // The smoother keeps the filter's measurement epochs (about 1 KB each) for its backward pass.
    RtsSmoother smoother(gyro);
    std::size_t ie = 0, ia = 0;
    std::size_t k = 0;
    out.P.assign(N, Matrix6d::Zero());
    out.has_P.assign(N, 0);
    const auto take = [&](double t, const Quaternion& q_I_B, const Eigen::Vector3d& bias_B, const Matrix6d& P) {
      while (k < N && data.t[k] < t) ++k;
      if (k < N && data.t[k] == t) {
        q[k] = q_I_B;
        b[k] = bias_B;
        out.P[k] = P;
        out.has_P[k] = 1;
      }
    };
    auto drain = [&]() {
      for (const MekfEpoch& e : filter.take_epochs()) {
        if (e.kind != MekfEpoch::Kind::measurement) continue;
        if (smooth) {
          smoother.add(e);
        } else {
          take(e.t, e.q_I_B, e.bias_B, e.P);
        }
      }
    };
    for (const GyroSample& g : samples) {
      while (ie < exposures.size() && exposures[ie]->t <= g.t) filter.add_exposure(*exposures[ie++]);
      while (ia < attitudes.size() && attitudes[ia]->t <= g.t) filter.add_attitude(*attitudes[ia++]);
      filter.add_gyro(g);
      drain();
    }
    while (ie < exposures.size()) filter.add_exposure(*exposures[ie++]);
    while (ia < attitudes.size()) filter.add_attitude(*attitudes[ia++]);
    filter.finish();
    drain();
    if (smooth) {
      for (const SmoothedEpoch& e : smoother.smooth()) take(e.t, e.q_I_B, e.bias_B, e.P);
    }
  } else {
    for (std::size_t k = 0; k < N; ++k) {
      std::vector<VectorPair> pairs;
      for (std::size_t i = data.star_begin[k]; i < data.star_begin[k + 1]; ++i) {
        const PreparedStar& s = data.stars[i];
        pairs.push_back(VectorPair{rotate(data.q_B_S[s.tracker], s.b_S), s.obs->r_I, s.sigma});
      }
      if (pairs.size() >= 2) {
        try {
          q[k] = quest(pairs).q_I_B;
        } catch (const WahbaError&) {  // degenerate geometry: a tracker attitude or the gyro chain
        }
      }
      if (!q[k] && data.attitude_begin[k] < data.attitude_begin[k + 1]) {
        const PreparedAttitude& a = data.attitudes[data.attitude_begin[k]];
        q[k] = (a.at_epoch.q_I_S.normalized() * data.q_B_S[a.tracker].conjugate()).normalized();
      }
    }
  }

  // Bias: the last known value before each epoch (the first known one before it), else the prior
  // mean (zero).
  std::vector<Eigen::Vector3d> bias(N, Eigen::Vector3d::Zero());
  {
    const auto first_known = std::find_if(b.begin(), b.end(), [](const auto& x) { return x.has_value(); });
    if (first_known != b.end()) {
      Eigen::Vector3d last = **first_known;
      for (std::size_t k = 0; k < N; ++k) {
        if (b[k]) last = *b[k];
        bias[k] = last;
      }
    }
  }

  // Attitudes missing: chained by the gyro from the nearest epoch that has one.
  std::size_t anchor = N;
  for (std::size_t k = 0; k < N; ++k) {
    if (q[k]) {
      anchor = k;
      break;
    }
  }
  if (anchor == N) {
    anchor = 0;
    q[0] = Quaternion::identity();
  }
  auto delta = [&](std::size_t k) {
    return preintegrate_gyro(samples, data.t[k], data.t[k + 1], bias[k], gyro).delta_q;
  };
  for (std::size_t k = anchor; k-- > 0;) q[k] = (*q[k + 1] * delta(k).conjugate()).normalized();
  for (std::size_t k = anchor + 1; k < N; ++k) {
    if (!q[k]) q[k] = (*q[k - 1] * delta(k - 1)).normalized();
  }
  out.q.reserve(N);
  for (std::size_t k = 0; k < N; ++k) out.q.push_back(*q[k]);
  if (options.bias_model == BiasModel::random_walk) {
    // A block's guess is the mean over its epochs (the epoch's own value with a block per epoch).
    const std::size_t M = data.segment_begin.size();
    for (std::size_t j = 0; j < M; ++j) {
      const std::size_t begin = data.segment_begin[j], end = j + 1 < M ? data.segment_begin[j + 1] : N;
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (std::size_t k = begin; k < end; ++k) sum += bias[k];
      out.b.push_back(sum / static_cast<double>(end - begin));
    }
  } else {
    // The filter's last estimate has seen all the data.
    out.b = {bias.back()};
  }
  return out;
}

}  // namespace detail

void validate_options(const BatchOptions& options) { validate_options_impl(options); }

std::vector<BatchWindow> batch_windows(double t_first, double t_last, const BatchOptions& options) {
  validate_options_impl(options);
  if (!(std::isfinite(t_first) && std::isfinite(t_last) && t_first <= t_last)) {
    fail("the exposure span must be finite and not decreasing");
  }
  std::vector<BatchWindow> windows;
  if (options.window_seconds == 0.0 || t_last - t_first <= options.window_seconds) {
    windows.push_back({t_first, t_last});
    return windows;
  }
  const double W = options.window_seconds, O = options.window_overlap_seconds;
  const double n = std::ceil((t_last - t_first - O) / (W - O));
  const std::size_t count = static_cast<std::size_t>(std::max(2.0, n));
  const double step = (t_last - t_first - W) / static_cast<double>(count - 1);
  for (std::size_t w = 0; w < count; ++w) {
    const double start = t_first + static_cast<double>(w) * step;
    windows.push_back({start, w + 1 == count ? t_last : start + W});
  }
  return windows;
}

struct WindowedBatch::Impl {
  // One solved window that may still contribute to estimates not yet final.
  struct Solved {
    std::size_t w = 0;
    BatchResult r;
    std::vector<double> t;  // the window's epoch times
    std::vector<EditRecord> invalid;  // its unusable stars that it makes final (moved to pending)
  };

  GyroModel gyro;
  std::vector<StarTracker> trackers;
  BatchOptions options;
  double bias_sigma = 0.0;
  double t_first = 0.0;
  std::vector<BatchWindow> windows;
  std::size_t next = 0;
  std::vector<Solved> retained;     // in window order
  double final_until = -HUGE_VAL;   // the estimates before this time have been made final
  BatchChunk pending;
  BatchResult stats;
  double rms_sum = 0.0;
  std::size_t used_total = 0;
  double attitude_rms_sum = 0.0;
  std::size_t attitudes_total = 0;
  Clock::time_point started = Clock::now();

  // Joins. Every window's estimate at t is weighted by the distance from t to the nearest edge of
  // that window (an edge at an end of the data does not count: there no other window can do
  // better), u_w(t) = min(t − s_w, e_w − t) ≥ 0, and the estimates of the windows that contain t are
  // averaged with the normalized weights, in the tangent space of the heaviest one:
  // q = q_ref ⊞ Σ ŵ_w (q_w ⊟ q_ref), b = Σ ŵ_w b_w, P = Σ ŵ_w P_w. Each weight falls continuously to
  // zero at its window's edge, so the merged estimate is continuous in t whatever the windows
  // disagree on (no jump at a join), and each window counts most where it has data on both sides.
  double weight(std::size_t w, double t) const {
    const double left = windows[w].start <= windows.front().start ? HUGE_VAL : t - windows[w].start;
    const double right = windows[w].end >= windows.back().end ? HUGE_VAL : windows[w].end - t;
    const double u = std::min(left, right);
    return std::isinf(u) ? 1e300 : std::max(u, 0.0);
  }
  bool contains(std::size_t w, double t) const { return windows[w].start <= t && t <= windows[w].end; }
  static std::optional<std::size_t> local(const Solved& s, double t) {
    const auto it = std::lower_bound(s.t.begin(), s.t.end(), t);
    if (it == s.t.end() || *it != t) return std::nullopt;
    return static_cast<std::size_t>(it - s.t.begin());
  }

  // Makes final the estimates in [final_until, until): no window after those solved starts before
  // `until`, so every window that holds such a time has been solved (and is retained).
  void finalize(double until) {
    std::vector<double> T;
    for (const Solved& s : retained) {
      for (double t : s.t) {
        if (t >= final_until && t < until) T.push_back(t);
      }
    }
    std::sort(T.begin(), T.end());
    T.erase(std::unique(T.begin(), T.end()), T.end());
    struct Part {
      const Solved* s;
      std::size_t i;
      double u;
    };
    std::vector<Part> parts;
    for (const double t : T) {
      parts.clear();
      for (const Solved& s : retained) {
        if (!contains(s.w, t)) continue;
        if (const auto i = local(s, t)) parts.push_back({&s, *i, weight(s.w, t)});
      }
      const auto heaviest =
          std::max_element(parts.begin(), parts.end(), [](const Part& a, const Part& b) { return a.u < b.u; });
      double total = 0.0;
      for (const Part& part : parts) total += part.u;
      BatchEpoch e = heaviest->s->r.epochs[heaviest->i];
      const Quaternion q_ref = e.q_I_B;
      if (parts.size() > 1 && total > 0.0) {
        Eigen::Vector3d dtheta = Eigen::Vector3d::Zero();
        e.bias_B.setZero();
        e.P.setZero();
        for (const Part& part : parts) {
          const double a = part.u / total;
          const BatchEpoch& f = part.s->r.epochs[part.i];
          dtheta += a * boxminus(f.q_I_B, q_ref);
          e.bias_B += a * f.bias_B;
          e.P += a * f.P;
        }
        e.q_I_B = canonical(boxplus(q_ref, dtheta));
      }
      pending.epochs.push_back(e);
      // The next epoch of all the data is the first later one of a retained window: a later window
      // starts at or after `until`, and an epoch of it before that one would lie in the retained
      // window too. Its cross-covariance comes from the windows that hold both, weighted as above.
      double next_t = HUGE_VAL;
      for (const Solved& s : retained) {
        const auto it = std::upper_bound(s.t.begin(), s.t.end(), t);
        if (it != s.t.end()) next_t = std::min(next_t, *it);
      }
      Matrix6d cross = Matrix6d::Zero();
      double cross_total = 0.0;
      for (const Part& part : parts) {
        if (std::isinf(next_t) || !local(*part.s, next_t)) continue;
        const double a = std::max(part.u, 1e-300);
        cross += a * part.s->r.cross[part.i];
        cross_total += a;
      }
      if (cross_total > 0.0) cross /= cross_total;
      pending.cross_next.push_back(cross);
    }
    // Edits are taken from the window that weighs most at the edit's time.
    for (const Solved& s : retained) {
      for (const EditRecord& ed : s.r.edits) {
        if (!(ed.t >= final_until && ed.t < until)) continue;
        bool best = true;
        for (const Solved& v : retained) {
          if (v.w != s.w && contains(v.w, ed.t) &&
              (weight(v.w, ed.t) > weight(s.w, ed.t) || (weight(v.w, ed.t) == weight(s.w, ed.t) && v.w < s.w))) {
            best = false;
          }
        }
        if (best) pending.edits.push_back(ed);
      }
    }
    std::stable_sort(pending.edits.begin(), pending.edits.end(),
                     [](const EditRecord& a, const EditRecord& b) { return a.t < b.t; });
    final_until = until;
    std::erase_if(retained, [&](const Solved& s) { return windows[s.w].end < until; });
  }

  // One window's input, filtered to the window and sorted.
  struct Input {
    std::size_t w = 0;
    std::span<const GyroSample> samples;
    std::vector<const StarExposure*> part;
    std::vector<const TrackerAttitude*> apart;
  };
  Input select(std::size_t w, std::span<const GyroSample> samples, std::span<const StarExposure* const> given,
               std::span<const TrackerAttitude* const> given_attitudes) const {
    const BatchWindow win = windows[w];
    Input in;
    in.w = w;
    in.samples = samples;
    for (const StarExposure* e : given) {
      if (e->t >= win.start && e->t <= win.end) in.part.push_back(e);
    }
    std::stable_sort(in.part.begin(), in.part.end(), [](const auto* a, const auto* b) { return a->t < b->t; });
    for (const TrackerAttitude* a : given_attitudes) {
      if (a->t >= win.start && a->t <= win.end) in.apart.push_back(a);
    }
    std::stable_sort(in.apart.begin(), in.apart.end(), [](const auto* a, const auto* b) { return a->t < b->t; });
    return in;
  }
  double until_of(std::size_t w) const { return w + 1 < windows.size() ? windows[w + 1].start : HUGE_VAL; }

  void solve(std::span<const GyroSample> samples, std::span<const StarExposure* const> given,
             std::span<const TrackerAttitude* const> given_attitudes) {
    if (next >= windows.size()) fail("solve_next: every window has been solved");
    const std::size_t w = next++;
    const Input in = select(w, samples, given, given_attitudes);
    std::optional<Solved> solved;
    if (!in.part.empty() || !in.apart.empty()) solved = compute(in, options);
    accept(std::move(solved), until_of(w));
  }

  // Several consecutive windows at once, up to options.num_threads at a time, each window's solve
  // on one thread with one Ceres thread: the same computation as one after the other, so the
  // results do not depend on the threads. The results are taken in window order.
  void solve_group(const std::vector<Input>& inputs) {
    if (inputs.size() == 1) {
      std::optional<Solved> solved;
      if (!inputs[0].part.empty() || !inputs[0].apart.empty()) solved = compute(inputs[0], options);
      accept(std::move(solved), until_of(inputs[0].w));
      return;
    }
    BatchOptions one = options;
    one.num_threads = 1;
    std::mutex progress_mutex;
    if (options.progress) {
      one.progress = [this, &progress_mutex](const BatchProgress& p) {
        const std::lock_guard<std::mutex> lock(progress_mutex);
        options.progress(p);
      };
    }
    std::vector<std::optional<Solved>> out(inputs.size());
    std::vector<std::exception_ptr> errors(inputs.size());
    const auto run = [&](std::size_t i) {
      try {
        if (!inputs[i].part.empty() || !inputs[i].apart.empty()) out[i] = compute(inputs[i], one);
      } catch (...) {
        errors[i] = std::current_exception();
      }
    };
    const std::size_t threads = std::max<std::size_t>(1, static_cast<std::size_t>(options.num_threads));
    for (std::size_t begin = 0; begin < inputs.size(); begin += threads) {
      const std::size_t end = std::min(inputs.size(), begin + threads);
      std::vector<std::thread> workers;
      for (std::size_t i = begin + 1; i < end; ++i) workers.emplace_back(run, i);
      run(begin);
      for (std::thread& t : workers) t.join();
    }
    for (const std::exception_ptr& e : errors) {
      if (e) std::rethrow_exception(e);
    }
    for (std::size_t i = 0; i < inputs.size(); ++i) accept(std::move(out[i]), until_of(inputs[i].w));
  }

  // Makes a solved window's results part of the whole (in window order), then the estimates before
  // `until` final.
  void accept(std::optional<Solved> solved, double until) {
    if (solved) {
      for (EditRecord& r : solved->invalid) pending.edits.push_back(std::move(r));
      solved->invalid.clear();
      const BatchResult& o = solved->r;
      ++stats.windows;
      stats.iterations += o.iterations;
      stats.passes += o.passes;
      stats.repreintegrations += o.repreintegrations;
      stats.final_cost += o.final_cost;
      stats.final_step = std::max(stats.final_step, o.final_step);
      stats.stars_used += o.stars_used;
      rms_sum += o.star_rms * o.star_rms * static_cast<double>(o.stars_used);
      used_total += o.stars_used;
      stats.attitudes_used += o.attitudes_used;
      attitude_rms_sum += o.attitude_rms * o.attitude_rms * static_cast<double>(o.attitudes_used);
      attitudes_total += o.attitudes_used;
      if (!o.converged) {
        stats.converged = false;
        stats.termination = o.termination;
      } else if (stats.converged) {
        stats.termination = o.termination;
      }
      stats.timings.initialization += o.timings.initialization;
      stats.timings.assembly += o.timings.assembly;
      stats.timings.solve += o.timings.solve;
      stats.timings.covariance += o.timings.covariance;
      if (o.calibration) stats.calibration = o.calibration;  // one window when calibrating
      retained.push_back(std::move(*solved));
    }
    finalize(until);
  }

  // Solves one window (a pure function of its input and the configuration: safe to run for
  // several windows at once). `opt` is `options`, or its copy for a group.
  Solved compute(const Input& in, const BatchOptions& opt) const {
    const std::size_t w = in.w;
    const std::vector<const StarExposure*>& part = in.part;
    const std::vector<const TrackerAttitude*>& apart = in.apart;
    const std::span<const GyroSample> samples = in.samples;
    const double until = until_of(w);
    // What finalize() has made final before this window: everything before its start.
    const double from = w == 0 ? -HUGE_VAL : windows[w].start;
    double t_min = HUGE_VAL, t_max = -HUGE_VAL;
    if (!part.empty()) {
      t_min = part.front()->t;
      t_max = part.back()->t;
    }
    if (!apart.empty()) {
      t_min = std::min(t_min, apart.front()->t);
      t_max = std::max(t_max, apart.back()->t);
    }
    validate_samples(samples, t_min, t_max);
    Solved solved;
    // Unusable stars are reported once, by the window that makes their time final.
    for (const StarExposure* e : part) {
      if (!(e->t >= from && e->t < until)) continue;
      for (std::size_t i = 0; i < e->stars.size(); ++i) {
        StarObservation s = e->stars[i];
        if (s.sigma == 0.0) s.sigma = trackers[e->tracker].sigma;
        if (usable(s)) continue;
        EditRecord r;
        r.t = e->t;
        r.tracker = e->tracker;
        r.index = i;
        r.star_id = s.star_id;
        r.reason = EditReason::invalid;
        solved.invalid.push_back(std::move(r));
      }
    }
    detail::PreparedData data = prepare(part, apart, trackers, gyro, samples, opt);
    assign_bias_blocks(data, opt, t_first);
    const std::span<const GyroSample> range = sample_range(samples, data.t.front(), data.t.back());
    if (opt.progress) {
      BatchProgress p;
      p.stage = BatchProgress::Stage::initialization;
      p.window = w;
      p.windows = windows.size();
      opt.progress(p);
    }
    const auto ti = Clock::now();
    const AttitudePrior* prior = w == 0 && opt.initial_attitude ? &*opt.initial_attitude : nullptr;
    detail::InitialGuess guess = detail::initialize(gyro, trackers, range, part, apart, data, opt, bias_sigma, prior);
    solved.r.timings.initialization += std::chrono::duration<double>(Clock::now() - ti).count();

    solved.w = w;
    solved.r.bias_model = opt.bias_model;
    solved.r.bias_segment_seconds = opt.bias_segment_seconds;
    // Ceres' own threads only for a problem of one window (its threaded evaluation sums the cost in
    // an order that depends on the scheduling).
    BatchOptions single;
    const BatchOptions* use = &opt;
    if (windows.size() > 1 && opt.num_threads > 1) {
      single = opt;
      single.num_threads = 1;
      use = &single;
    }
    detail::solve_window(gyro, range, data, std::move(guess), *use, bias_sigma, w, windows.size(), solved.r);
    solved.t = std::move(data.t);
    return solved;
  }
};

WindowedBatch::WindowedBatch(const GyroModel& gyro, std::span<const StarTracker> trackers, const BatchOptions& options,
                             double t_first, double t_last)
    : impl_(std::make_unique<Impl>()) {
  validate_models(gyro, trackers, options);
  Impl& m = *impl_;
  m.windows = batch_windows(t_first, t_last, options);
  m.gyro = gyro;
  m.trackers.assign(trackers.begin(), trackers.end());
  m.options = options;
  m.bias_sigma = gyro.bias_sigma ? *gyro.bias_sigma : options.default_bias_sigma;
  m.t_first = t_first;
  m.stats.bias_model = options.bias_model;
  m.stats.bias_segment_seconds = options.bias_segment_seconds;
  m.stats.windows = 0;
}

WindowedBatch::~WindowedBatch() = default;

const std::vector<BatchWindow>& WindowedBatch::windows() const { return impl_->windows; }
std::size_t WindowedBatch::next_window() const { return impl_->next; }

void WindowedBatch::solve_next(std::span<const GyroSample> samples, std::span<const StarExposure> exposures,
                               std::span<const TrackerAttitude> attitudes) {
  validate_exposures(impl_->trackers, exposures);
  validate_attitudes(impl_->trackers, attitudes);
  std::vector<const StarExposure*> given;
  given.reserve(exposures.size());
  for (const StarExposure& e : exposures) given.push_back(&e);
  std::vector<const TrackerAttitude*> given_attitudes;
  given_attitudes.reserve(attitudes.size());
  for (const TrackerAttitude& a : attitudes) given_attitudes.push_back(&a);
  impl_->solve(samples, given, given_attitudes);
}

void WindowedBatch::solve_next(std::span<const WindowData> data) {
  Impl& m = *impl_;
  if (m.next + data.size() > m.windows.size()) fail("solve_next: more windows given than remain");
  std::vector<Impl::Input> inputs;
  // The pointers of every window's exposures, kept alive for the group's solve.
  std::vector<std::vector<const StarExposure*>> given(data.size());
  std::vector<std::vector<const TrackerAttitude*>> given_attitudes(data.size());
  for (std::size_t i = 0; i < data.size(); ++i) {
    validate_exposures(m.trackers, data[i].exposures);
    validate_attitudes(m.trackers, data[i].attitudes);
    for (const StarExposure& e : data[i].exposures) given[i].push_back(&e);
    for (const TrackerAttitude& a : data[i].attitudes) given_attitudes[i].push_back(&a);
    inputs.push_back(m.select(m.next + i, data[i].samples, given[i], given_attitudes[i]));
  }
  m.solve_group(inputs);
  m.next += data.size();
}

BatchChunk WindowedBatch::take_final() { return std::exchange(impl_->pending, BatchChunk{}); }

BatchResult WindowedBatch::summary() const {
  const Impl& m = *impl_;
  BatchResult r;
  r.bias_model = m.stats.bias_model;
  r.bias_segment_seconds = m.stats.bias_segment_seconds;
  r.iterations = m.stats.iterations;
  r.passes = m.stats.passes;
  r.repreintegrations = m.stats.repreintegrations;
  r.final_cost = m.stats.final_cost;
  r.final_step = m.stats.final_step;
  r.stars_used = m.stats.stars_used;
  r.star_rms = m.used_total > 0 ? std::sqrt(m.rms_sum / static_cast<double>(m.used_total)) : 0.0;
  r.attitudes_used = m.stats.attitudes_used;
  r.attitude_rms =
      m.attitudes_total > 0 ? std::sqrt(m.attitude_rms_sum / static_cast<double>(m.attitudes_total)) : 0.0;
  r.windows = m.stats.windows;
  r.converged = m.stats.converged;
  r.termination = m.stats.termination;
  r.calibration = m.stats.calibration;
  r.timings = m.stats.timings;
  r.timings.total = std::chrono::duration<double>(Clock::now() - m.started).count();
  return r;
}

BatchResult solve_batch(const GyroModel& gyro, std::span<const StarTracker> trackers,
                        std::span<const GyroSample> samples, std::span<const StarExposure> exposures,
                        const BatchOptions& options) {
  return solve_batch(gyro, trackers, samples, exposures, std::span<const TrackerAttitude>(), options);
}

BatchResult solve_batch(const GyroModel& gyro, std::span<const StarTracker> trackers,
                        std::span<const GyroSample> samples, std::span<const StarExposure> exposures,
                        std::span<const TrackerAttitude> attitudes, const BatchOptions& options) {
  validate_models(gyro, trackers, options);
  if (exposures.empty() && attitudes.empty()) fail("no star exposures and no tracker attitudes");
  if (validate_exposures(trackers, exposures) == 0 && attitudes.empty()) fail("the exposures contain no stars");
  validate_attitudes(trackers, attitudes);
  std::vector<const StarExposure*> sorted;
  sorted.reserve(exposures.size());
  for (const StarExposure& e : exposures) sorted.push_back(&e);
  std::stable_sort(sorted.begin(), sorted.end(), [](const auto* a, const auto* b) { return a->t < b->t; });
  std::vector<const TrackerAttitude*> sorted_attitudes;
  sorted_attitudes.reserve(attitudes.size());
  for (const TrackerAttitude& a : attitudes) sorted_attitudes.push_back(&a);
  std::stable_sort(sorted_attitudes.begin(), sorted_attitudes.end(),
                   [](const auto* a, const auto* b) { return a->t < b->t; });
  double t_first = HUGE_VAL, t_last = -HUGE_VAL;
  if (!sorted.empty()) {
    t_first = sorted.front()->t;
    t_last = sorted.back()->t;
  }
  if (!sorted_attitudes.empty()) {
    t_first = std::min(t_first, sorted_attitudes.front()->t);
    t_last = std::max(t_last, sorted_attitudes.back()->t);
  }
  validate_samples(samples, t_first, t_last);

  WindowedBatch solver(gyro, trackers, options, t_first, t_last);
  BatchResult result;
  const auto take = [&] {
    BatchChunk c = solver.take_final();
    result.epochs.insert(result.epochs.end(), c.epochs.begin(), c.epochs.end());
    result.cross.insert(result.cross.end(), c.cross_next.begin(), c.cross_next.end());
    result.edits.insert(result.edits.end(), std::make_move_iterator(c.edits.begin()),
                        std::make_move_iterator(c.edits.end()));
  };
  // Windows in groups of num_threads, each group solved at once (WindowedBatch::solve_next).
  WindowedBatch::Impl& impl = *solver.impl_;
  std::vector<WindowedBatch::Impl::Input> group;
  const std::size_t per_group = static_cast<std::size_t>(options.num_threads);
  for (const BatchWindow& win : solver.windows()) {
    const auto lo = std::lower_bound(sorted.begin(), sorted.end(), win.start,
                                     [](const auto* e, double t) { return e->t < t; });
    const auto hi = std::upper_bound(sorted.begin(), sorted.end(), win.end,
                                     [](double t, const auto* e) { return t < e->t; });
    const std::span<const StarExposure* const> part(sorted.data() + (lo - sorted.begin()),
                                                    static_cast<std::size_t>(hi - lo));
    const auto alo = std::lower_bound(sorted_attitudes.begin(), sorted_attitudes.end(), win.start,
                                      [](const auto* a, double t) { return a->t < t; });
    const auto ahi = std::upper_bound(sorted_attitudes.begin(), sorted_attitudes.end(), win.end,
                                      [](double t, const auto* a) { return t < a->t; });
    const std::span<const TrackerAttitude* const> apart(sorted_attitudes.data() + (alo - sorted_attitudes.begin()),
                                                        static_cast<std::size_t>(ahi - alo));
    double t0 = HUGE_VAL, t1 = -HUGE_VAL;
    if (!part.empty()) {
      t0 = part.front()->t;
      t1 = part.back()->t;
    }
    if (!apart.empty()) {
      t0 = std::min(t0, apart.front()->t);
      t1 = std::max(t1, apart.back()->t);
    }
    const std::span<const GyroSample> range =
        part.empty() && apart.empty() ? std::span<const GyroSample>() : sample_range(samples, t0, t1);
    group.push_back(impl.select(impl.next + group.size(), range, part, apart));
    if (group.size() == per_group || impl.next + group.size() == impl.windows.size()) {
      impl.solve_group(group);
      impl.next += group.size();
      group.clear();
      take();
    }
  }
  std::vector<BatchEpoch> epochs = std::move(result.epochs);
  std::vector<Matrix6d> cross = std::move(result.cross);
  std::vector<EditRecord> edits = std::move(result.edits);
  result = solver.summary();
  result.epochs = std::move(epochs);
  result.cross = std::move(cross);
  if (!result.cross.empty()) result.cross.pop_back();
  result.edits = std::move(edits);
  if (options.progress) {
    BatchProgress p;
    p.stage = BatchProgress::Stage::done;
    p.window = solver.windows().size() - 1;
    p.windows = solver.windows().size();
    p.cost = result.final_cost;
    options.progress(p);
  }
  return result;
}

namespace {

// Pseudo-inverse of a PSD 6×6 matrix after scaling to unit diagonal (the units of the attitude and
// bias parts differ by many decades); exactly singular directions (the bias of the constant model,
// whose process noise is zero) are dropped.
Matrix6d psd_pseudo_inverse(const Matrix6d& S) {
  Vector6d d = S.diagonal();
  for (int i = 0; i < 6; ++i) d[i] = d[i] > 0.0 ? 1.0 / std::sqrt(d[i]) : 0.0;
  const Matrix6d scaled = d.asDiagonal() * S * d.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(0.5 * (scaled + scaled.transpose()));
  const Vector6d lambda = eig.eigenvalues();
  const double tol = 1e-12 * std::max(1.0, lambda.cwiseAbs().maxCoeff());
  Vector6d inv;
  for (int i = 0; i < 6; ++i) inv[i] = lambda[i] > tol ? 1.0 / lambda[i] : 0.0;
  const Matrix6d pinv = eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose();
  return d.asDiagonal() * pinv * d.asDiagonal();
}

}  // namespace

bool is_sample_time(std::span<const GyroSample> samples, double t) {
  const auto it =
      std::lower_bound(samples.begin(), samples.end(), t, [](const GyroSample& g, double x) { return g.t < x; });
  return it != samples.end() && it->t == t;
}

void batch_at_gyro_between(const GyroModel& gyro, std::span<const GyroSample> samples, BiasModel bias_model,
                           double bias_segment_seconds, const BatchEpoch& a, const BatchEpoch& b,
                           const Matrix6d& cross, std::vector<BatchEpoch>& out) {
  // Piecewise-constant bias: the bias over the interval is epoch a's block (see the header).
  const bool piecewise = bias_model == BiasModel::constant || bias_segment_seconds > 0.0;
  const double rrw = piecewise ? 0.0 : gyro.rrw;
  struct Step {
    double t_end;
    Matrix6d Phi, Q;
    Quaternion q_nominal;  // at t_end
    bool sample;           // t_end is a sample time stamp
  };
  const double ta = a.t, tb = b.t;
  const auto first =
      std::upper_bound(samples.begin(), samples.end(), ta, [](double t, const GyroSample& s) { return t < s.t; });
  const auto last =
      std::lower_bound(samples.begin(), samples.end(), tb, [](const GyroSample& s, double t) { return s.t < t; });
  if (!(ta < tb) || first == samples.begin() || last == samples.end()) {
    throw BatchError("batch_at_gyro: the gyro samples do not cover the epochs");
  }
  std::vector<Step> steps;
  Quaternion q = a.q_I_B;
  for (auto it = first; it <= last; ++it) {
    const double start = std::max(std::prev(it)->t, ta);
    const double end = std::min(it->t, tb);
    const Eigen::Vector3d omega_hat = rotate(gyro.q_B_G, it->omega_G) - a.bias_B;
    const ErrorTransition tr = gyro_error_transition(omega_hat, end - start, gyro.arw, rrw);
    q = (q * Exp(Eigen::Vector3d(omega_hat * (end - start)))).normalized();
    steps.push_back(Step{end, tr.Phi, tr.Q, q, it->t < tb});
  }
  const std::size_t M = steps.size();
  // Backward products from each boundary to t_b: Φ₂, Q₂.
  std::vector<Matrix6d> Phi2(M + 1), Q2(M + 1);
  Phi2[M].setIdentity();
  Q2[M].setZero();
  for (std::size_t j = M; j-- > 0;) {
    Phi2[j] = Phi2[j + 1] * steps[j].Phi;
    Q2[j] = Phi2[j + 1] * steps[j].Q * Phi2[j + 1].transpose() + Q2[j + 1];
  }
  Vector6d dvec;
  dvec.head<3>() = boxminus(b.q_I_B, steps.back().q_nominal);
  Eigen::Matrix<double, 12, 12> joint;
  joint << a.P, cross, cross.transpose(), b.P;
  if (piecewise) {
    // The bridge ends at (δθ_b, δb of epoch a): replace the end's bias rows and columns by the
    // start's (for one block per segment the two are the same variable inside a segment).
    joint.block<12, 3>(0, 9) = joint.block<12, 3>(0, 3);
    joint.block<3, 12>(9, 0) = joint.block<3, 12>(3, 0);
    dvec.tail<3>().setZero();
  } else {
    dvec.tail<3>() = b.bias_B - a.bias_B;
  }
  Matrix6d F = Matrix6d::Identity(), QF = Matrix6d::Zero();
  for (std::size_t j = 0; j + 1 < M; ++j) {  // boundaries 1 … M−1 (interior)
    F = steps[j].Phi * F;
    QF = steps[j].Phi * QF * steps[j].Phi.transpose() + steps[j].Q;
    if (!steps[j].sample) continue;
    const Matrix6d& P2 = Phi2[j + 1];
    const Matrix6d S = P2 * QF * P2.transpose() + Q2[j + 1];
    const Matrix6d K = QF * P2.transpose() * psd_pseudo_inverse(S);
    Eigen::Matrix<double, 6, 12> AB;
    AB << (Matrix6d::Identity() - K * P2) * F, K;
    const Vector6d mean = K * dvec;
    BatchEpoch e;
    e.t = steps[j].t_end;
    e.q_I_B = canonical(boxplus(steps[j].q_nominal, Eigen::Vector3d(mean.head<3>())));
    e.bias_B = a.bias_B + mean.tail<3>();
    Matrix6d P = AB * joint * AB.transpose() + QF - K * P2 * QF;
    e.P = 0.5 * (P + P.transpose());
    out.push_back(e);
  }
}

std::vector<BatchEpoch> batch_at_gyro(const GyroModel& gyro, std::span<const GyroSample> samples,
                                      const BatchResult& result) {
  const std::vector<BatchEpoch>& ep = result.epochs;
  if (ep.empty()) throw BatchError("batch_at_gyro: the result has no epochs");
  if (result.cross.size() + 1 != ep.size()) throw BatchError("batch_at_gyro: result.cross must have N - 1 entries");
  std::vector<BatchEpoch> out;
  for (std::size_t k = 0; k + 1 < ep.size(); ++k) {
    if (is_sample_time(samples, ep[k].t)) out.push_back(ep[k]);
    batch_at_gyro_between(gyro, samples, result.bias_model, result.bias_segment_seconds, ep[k], ep[k + 1],
                          result.cross[k], out);
  }
  if (is_sample_time(samples, ep.back().t)) out.push_back(ep.back());
  return out;
}

}  // namespace hamilton::batch
