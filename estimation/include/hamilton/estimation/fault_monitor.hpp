// hamilton — sensor fault detection: a causal, bounded-memory screen between the sensors and any
// estimator (MEKF, RTS smoother, batch solver).
//
// The monitor is fed the same stream as the MEKF (gyro samples in increasing time, star exposures
// in non-decreasing time, each exposure before the first gyro sample after it) and hands the
// stream back, in the same order, screened:
//   * star exposures that a detector blames are marked `excluded` (with the fault kind): an
//     estimator must not use them; the others pass unchanged;
//   * a gyro sample identified as a single-sample spike is replaced by the mean of its two
//     neighbours (`repaired`); every other sample passes unchanged (saturated and stepped samples
//     are flagged through FaultEvent, since no causal repair recovers the lost rate);
//   * every detection is a FaultEvent (kind, sensor, first and last time, count), consecutive
//     detections of one kind on one sensor are merged into one event.
//
// Detectors (derivations, thresholds and the measured false-alarm rates: docs/faults.md):
//   * initialization confirmation: no exposure is released before a second, independent exposure
//     (another tracker at the same time, or a later exposure after gyro propagation; or, when
//     the gyro itself is broken, three exposures of one tracker at a constant star-derived rate)
//     agrees with it; the exposures that no other confirms are excluded (initialization_unconfirmed);
//   * catalog echo: every star of an exposure satisfies b_S ≈ r_I (a tracker that reports the
//     catalog vector as its measurement). Such an exposure never (re-)initializes the reference,
//     and it is excluded whenever it disagrees with the gyro-propagated attitude;
//   * tracker cross-checks: each exposure's QUEST attitude is tested against the reference (an
//     internal MEKF fed only the screened data, propagated by the gyro) with a χ²(3) gate on
//     S = P_ref + P_QUEST; exposures of several trackers at one time are tested pairwise. A
//     tracker that fails `isolate_after` tests in a row is isolated (all its exposures excluded)
//     until it passes `isolate_after` tests in a row. A failure is classified as frozen (the
//     attitude did not move while the gyro says it did), time shift (explained by a lag: the
//     residual is −ω̂ δ), or inconsistent;
//   * gyro versus stars: when the exposures of two trackers agree with each other but not with
//     the reference, or a single tracker fails persistently while its successive attitudes move
//     as the gyro says (or at a constant rate offset from it: a changed bias, which then replaces
//     the reference's bias), the gyro integration is blamed: the internal reference restarts from
//     the stars and a gyro_star_disagreement event is raised;
//   * gyro saturation: a component at the rail (|ω_i| ≥ gyro_range, or, when the range is not
//     given, bit-identical |ω_i| in `rail_repeats` consecutive samples at the largest value yet
//     seen on that axis), and a star-derived rate beyond the known or inferred rail;
//   * gyro spike and step: the change between consecutive samples tested against the noise of a
//     rate difference (χ²(3) on σ² = arw² (1/Δt₁ + 1/Δt₂)) plus the dynamics allowance
//     max_angular_acceleration · Δt; with one sample of look-ahead, an excursion that returns is a
//     spike (repaired), one that stays is a step.
//
// Memory: bounded by the items between two exposure groups (before confirmation, between the
// oldest candidate and now, at most max_candidates exposures back). The events list grows with
// the number of distinct faults only. Not thread-safe; one instance per data stream.
#pragma once

#include <hamilton/estimation/measurements.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace hamilton {

/// What a detector found.
enum class FaultKind {
  initialization_unconfirmed,  ///< an exposure before confirmation that no independent exposure confirmed
  tracker_catalog_echo,        ///< b_S = r_I (stuck / identity output) and inconsistent with the gyro
  tracker_frozen,              ///< the tracker's attitude did not move while the gyro says it did
  tracker_time_shift,          ///< the disagreement is a lag: residual ≈ −ω̂ δ (detail gives δ)
  tracker_inconsistent,        ///< the exposure disagrees with the reference / the other trackers
  tracker_isolated,            ///< a tracker failed isolate_after tests in a row; all its exposures excluded
  gyro_star_disagreement,      ///< the gyro integration disagrees with consistent star attitudes
  gyro_saturation,             ///< samples at the rail, or a star-derived rate beyond it
  gyro_spike,                  ///< one sample far off both neighbours (repaired)
  gyro_step,                   ///< a persistent jump of the rate beyond the dynamics allowance
};

/// "initialization unconfirmed", "tracker catalog echo", … (lower case, spaces).
const char* to_string(FaultKind kind);

/// One fault: consecutive detections of one kind on one sensor, merged.
struct FaultEvent {
  FaultKind kind = FaultKind::tracker_inconsistent;
  /// The tracker index (into the trackers of the parameters), or empty for the gyro.
  std::optional<std::size_t> tracker;
  double t_first = 0.0;     ///< [s] first detection
  double t_last = 0.0;      ///< [s] last detection
  std::size_t count = 0;    ///< detections (exposures or gyro samples)
  /// True when the estimate over [t_first, t_last] (and possibly after) cannot be trusted: the
  /// fault affected data that no screen removed (gyro saturation, step, gyro–star disagreement).
  /// False when the faulty data were excluded or repaired before any estimator saw them.
  bool untrustworthy = false;
  std::string detail;       ///< human-readable specifics (sizes, the lag, the rail value)
};

/// True when any event is untrustworthy.
bool any_untrustworthy(const std::vector<FaultEvent>& events);

/// Monitor parameters. Units SI.
struct FaultMonitorParameters {
  /// Gyro mounting and noise, trackers (mounting, default σ): as for the MEKF.
  GyroModel gyro;
  std::vector<StarTracker> trackers;
  /// Bias prior 1σ when gyro.bias_sigma is empty [rad/s] (as MekfParameters::default_bias_sigma).
  double default_bias_sigma = 1e-4;
  /// False-alarm probability of each single test on fault-free data (every χ² gate is the
  /// quantile of 1 − this). Default 1e-7.
  double false_alarm_probability = 1e-7;
  /// The gyro's measurement range per axis [rad/s] when known; empty: inferred from repeats.
  std::optional<double> gyro_range;
  /// Bit-identical |ω_i| in this many consecutive samples at the axis maximum mark a rail (≥ 2).
  std::size_t rail_repeats = 3;
  /// Largest angular acceleration the vehicle can have [rad/s²]: a sample-to-sample rate change
  /// above the noise by more than this × Δt is a spike or step. Default 0.05 rad/s² (2.9 °/s²).
  double max_angular_acceleration = 0.05;
  /// Consecutive failed tests that isolate a tracker, and passed tests that restore it (≥ 1).
  std::size_t isolate_after = 3;
  /// Unconfirmed initialization candidates kept at most (≥ 1); older ones are excluded.
  std::size_t max_candidates = 4;
  /// Two detections of one kind on one sensor at most this far apart [s] form one event.
  double merge_gap = 30.0;
};

/// One item of the screened stream.
struct ScreenedItem {
  enum class Kind { gyro, exposure };
  Kind kind = Kind::gyro;
  GyroSample gyro;             ///< kind == gyro (repaired value when repaired)
  StarExposure exposure;       ///< kind == exposure
  bool excluded = false;       ///< exposure: must not be used
  bool repaired = false;       ///< gyro: the value was replaced
  FaultKind reason = FaultKind::tracker_inconsistent;  ///< why, when excluded or repaired
};

class FaultMonitor {
 public:
  /// Throws MekfError for invalid parameters (the MEKF's rules, plus probabilities in (0, 1),
  /// rail_repeats ≥ 2, isolate_after ≥ 1, max_candidates ≥ 1, non-negative finite allowances).
  explicit FaultMonitor(FaultMonitorParameters parameters);
  ~FaultMonitor();
  FaultMonitor(const FaultMonitor&) = delete;
  FaultMonitor& operator=(const FaultMonitor&) = delete;

  /// Input, in the MEKF's order. Non-finite gyro samples and samples not after the previous one
  /// are passed on unchanged (the estimator ignores them).
  void add_gyro(const GyroSample& sample);
  void add_exposure(const StarExposure& exposure);
  /// End of data: screens what is still held (the last sample has no look-ahead; candidates that
  /// were never confirmed are excluded).
  void finish();

  /// The screened items since the last call, in input order (moved out).
  std::vector<ScreenedItem> take_output();
  /// The same into `out` (its previous content discarded): a caller that passes the same vector
  /// at every step allocates nothing once the buffers have grown (the monitor keeps the other
  /// buffer). Use this one in a loop over every gyro sample.
  void take_output(std::vector<ScreenedItem>& out);
  /// Every fault so far (the last event of a kind may still grow).
  const std::vector<FaultEvent>& events() const;
  /// True once an initialization has been confirmed.
  bool confirmed() const;
  const FaultMonitorParameters& parameters() const { return params_; }

 private:
  struct Impl;
  FaultMonitorParameters params_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hamilton
