// The batch method of the pipeline, in its own translation unit: only this file of the program
// sees the batch solver (and through its sources, Ceres).
//
// The record is read twice and never held: a first pass finds its extent (the window grid needs the
// first and last usable exposure) and runs the fault monitor, which is causal and bounded, keeping
// only what it changed (the repaired gyro samples and the excluded exposures, by position); the
// second pass reads the data window by window, screened the same way, and passes each estimate on
// as soon as no later window can change it. Memory is then that of the windows that overlap.
#include <hamilton/app/pipeline.hpp>

#include "pipeline_internal.hpp"

#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/models.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <thread>
#include <tuple>
#include <utility>

namespace hamilton::app {

namespace {

const char* stage_name(batch::BatchProgress::Stage s) {
  switch (s) {
    case batch::BatchProgress::Stage::initialization: return "batch: initializing (MEKF pass)";
    case batch::BatchProgress::Stage::solve: return "batch: solving";
    case batch::BatchProgress::Stage::covariance: return "batch: covariance";
    case batch::BatchProgress::Stage::done: return "batch: done";
  }
  return "batch";
}

}  // namespace

// What the first pass learns about the record.
struct RecordScan {
  std::size_t gyro_samples = 0;
  double gyro_first = 0.0, gyro_last = 0.0;
  std::size_t exposures = 0, attitudes = 0;
  // The exposures the batch uses (inside the gyro record, not excluded as faulty), and the tracker
  // attitudes inside the gyro record (the fault monitor screens star exposures only).
  std::size_t used_exposures = 0, used_stars = 0, used_attitudes = 0;
  double t_first = 0.0, t_last = 0.0;
  // Position in the gyro record → the repaired sample; position in the exposure stream → the fault.
  std::vector<std::pair<std::size_t, GyroSample>> repairs;
  std::vector<std::pair<std::size_t, FaultKind>> excluded;
  std::vector<FaultEvent> faults;
};

namespace {

// The first pass, in the MEKF's order (an exposure before the gyro sample whose interval contains
// it), through the fault monitor when it is on. An exposure the monitor releases was fed before a
// sample at or after its time, and that sample has been read by then: it is inside the gyro record
// exactly when its time is at most the latest sample read.
RecordScan scan_record(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                       const ProgressFn& progress) {
  RecordScan s;
  std::optional<FaultMonitor> monitor;
  if (options.fault_detection) monitor.emplace(monitor_parameters(info, options));
  double latest = -std::numeric_limits<double>::infinity();
  std::size_t gyro_out = 0, exposure_out = 0;
  const auto on_gyro = [&](const GyroSample& g, bool repaired) {
    if (repaired) s.repairs.emplace_back(gyro_out, g);
    ++gyro_out;
  };
  const auto on_exposure = [&](const StarExposure& e, bool excluded, FaultKind reason) {
    const std::size_t index = exposure_out++;
    if (excluded) {
      s.excluded.emplace_back(index, reason);
      return;
    }
    if (s.gyro_samples == 0 || e.t < s.gyro_first || e.t > latest) return;
    if (s.used_exposures == 0 && s.used_attitudes == 0) s.t_first = e.t;
    s.t_first = std::min(s.t_first, e.t);
    s.t_last = std::max(s.t_last, e.t);
    ++s.used_exposures;
    s.used_stars += e.stars.size();
  };
  // An attitude goes in before the gyro sample whose interval contains it, like an exposure, and is
  // inside the record when its time is at most the latest sample read by the end.
  std::vector<double> attitude_times;
  const auto on_attitude = [&](const TrackerAttitude& a) {
    ++s.attitudes;
    attitude_times.push_back(a.t);
  };
  std::vector<ScreenedItem> screened;  // reused: no allocation per gyro sample
  const auto drain = [&] {
    monitor->take_output(screened);
    for (ScreenedItem& item : screened) {
      if (item.kind == ScreenedItem::Kind::gyro) {
        on_gyro(item.gyro, item.repaired);
      } else {
        on_exposure(item.exposure, item.excluded, item.reason);
      }
    }
  };
  const auto add_exposure = [&](const StarExposure& e) {
    ++s.exposures;
    if (monitor) {
      monitor->add_exposure(e);
    } else {
      on_exposure(e, false, FaultKind::tracker_inconsistent);
    }
  };
  const FilterInputs::GyroSource next_gyro = in.open_gyro();
  const FilterInputs::ExposureSource next_exposure = in.open_exposures();
  const FilterInputs::AttitudeSource next_attitude = open_attitudes(in);
  StarExposure exposure;
  bool have_exposure = next_exposure(exposure);
  TrackerAttitude attitude;
  bool have_attitude = next_attitude(attitude);
  GyroSample g;
  const char* stage = monitor ? "batch: screening for sensor faults" : "batch: reading the record";
  while (next_gyro(g)) {
    if (s.gyro_samples++ == 0) s.gyro_first = g.t;
    s.gyro_last = g.t;
    latest = std::max(latest, g.t);
    while (have_exposure && exposure.t <= g.t) {
      add_exposure(exposure);
      have_exposure = next_exposure(exposure);
    }
    while (have_attitude && attitude.t <= g.t) {
      on_attitude(attitude);
      have_attitude = next_attitude(attitude);
    }
    if (monitor) {
      monitor->add_gyro(g);
      drain();
    } else {
      on_gyro(g, false);
    }
    if (progress && s.gyro_samples % 4096 == 0) {
      if (in.gyro_count > 0) {
        progress(stage, static_cast<double>(s.gyro_samples) / static_cast<double>(in.gyro_count));
      } else {
        progress(fmt::format("{}: t = {:.0f} s", stage, g.t), -1.0);
      }
    }
  }
  while (have_exposure) {
    add_exposure(exposure);
    have_exposure = next_exposure(exposure);
  }
  while (have_attitude) {
    on_attitude(attitude);
    have_attitude = next_attitude(attitude);
  }
  if (monitor) {
    monitor->finish();
    drain();
    s.faults = monitor->events();
  }
  for (const double t : attitude_times) {
    if (s.gyro_samples == 0 || t < s.gyro_first || t > latest) continue;
    if (s.used_exposures == 0 && s.used_attitudes == 0) s.t_first = t;
    s.t_first = std::min(s.t_first, t);
    s.t_last = std::max(s.t_last, t);
    ++s.used_attitudes;
  }
  if (s.gyro_samples < 2) throw std::invalid_argument("the gyro record has fewer than two samples");
  if (s.exposures == 0 && s.attitudes == 0) throw std::invalid_argument(kNoMeasurements);
  if (s.used_exposures == 0 && s.used_attitudes == 0) {
    if (s.exposures > 0 && s.excluded.size() == s.exposures) {
      throw std::invalid_argument(
          fmt::format("every star exposure was excluded as faulty ({} fault events)", s.faults.size()));
    }
    throw std::invalid_argument("no star exposure or tracker attitude lies inside the gyro record");
  }
  if (s.used_stars == 0 && s.used_attitudes == 0) {
    throw std::invalid_argument("the star exposures inside the gyro record contain no stars");
  }
  return s;
}

// The second pass: the data of each window, read once, screened as the first pass decided.
class WindowReader {
 public:
  WindowReader(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options, RecordScan& scan)
      : info_(info), options_(options), scan_(scan), next_gyro_(in.open_gyro()), next_exposure_(in.open_exposures()),
        next_attitude_(open_attitudes(in)) {
    have_exposure_ = next_exposure_(exposure_);
    have_attitude_ = next_attitude_(attitude_);
  }

  // Reads on until the buffers hold every measurement up to `end` and a gyro sample at or after it.
  void read_to(double end) {
    while (have_exposure_ && exposure_.t <= end) take_exposure();
    while (have_attitude_ && attitude_.t <= end) take_attitude();
    while (!gyro_done_ && (gyro_.empty() || gyro_.back().t < end)) {
      GyroSample g;
      if (!next_gyro_(g)) {
        gyro_done_ = true;
        break;
      }
      if (repair_ < scan_.repairs.size() && scan_.repairs[repair_].first == gyro_index_) g = scan_.repairs[repair_++].second;
      ++gyro_index_;
      gyro_.push_back(g);
    }
  }
  void read_all() {
    while (have_exposure_) take_exposure();
    while (have_attitude_) take_attitude();
  }

  // Drops the exposures before `t` and the gyro samples before the last one at or before
  // `gyro_t` (≤ t).
  void forget_before(double t, double gyro_t) {
    std::erase_if(exposures_, [t](const StarExposure& e) { return e.t < t; });
    std::erase_if(attitudes_, [t](const TrackerAttitude& a) { return a.t < t; });
    const auto keep =
        std::upper_bound(gyro_.begin(), gyro_.end(), gyro_t, [](double x, const GyroSample& g) { return x < g.t; });
    if (keep != gyro_.begin()) gyro_.erase(gyro_.begin(), std::prev(keep));
  }

  const std::vector<GyroSample>& gyro() const { return gyro_; }
  const std::vector<StarExposure>& exposures() const { return exposures_; }
  const std::vector<TrackerAttitude>& attitudes() const { return attitudes_; }
  // The log entries of the exposures left out as a whole (excluded as faulty, outside the gyro
  // record), in file order, until taken.
  std::vector<StarVerdict>& left_out() { return left_out_; }
  std::size_t stars_excluded() const { return stars_excluded_; }
  std::size_t stars_outside() const { return stars_outside_; }
  std::size_t attitudes_outside() const { return attitudes_outside_; }

 private:
  void take_exposure() {
    const std::size_t index = exposure_index_++;
    if (excluded_ < scan_.excluded.size() && scan_.excluded[excluded_].first == index) {
      const FaultKind reason = scan_.excluded[excluded_++].second;
      stars_excluded_ += exposure_.stars.size();
      if (options_.collect_residuals) append(excluded_verdicts(exposure_, reason, info_));
    } else if (exposure_.t < scan_.gyro_first || exposure_.t > scan_.gyro_last) {
      // Cannot be propagated to: left out, counted and logged, as the MEKF rejects them.
      stars_outside_ += exposure_.stars.size();
      if (options_.collect_residuals) append(rejected_exposure_verdicts(exposure_, info_, "outside gyro record"));
    } else {
      // The reader grows the list by doubling; a window holds hundreds of thousands of stars.
      exposure_.stars.shrink_to_fit();
      exposures_.push_back(std::move(exposure_));
    }
    have_exposure_ = next_exposure_(exposure_);
  }
  void take_attitude() {
    if (attitude_.t < scan_.gyro_first || attitude_.t > scan_.gyro_last) {
      ++attitudes_outside_;
      if (options_.collect_residuals) {
        StarVerdict v;
        v.t = attitude_.t;
        v.tracker = attitude_.tracker;
        v.attitude = true;
        v.rejected = true;
        v.verdict = "outside gyro record";
        left_out_.push_back(std::move(v));
      }
    } else {
      attitudes_.push_back(attitude_);
    }
    have_attitude_ = next_attitude_(attitude_);
  }
  void append(std::vector<StarVerdict> verdicts) {
    for (StarVerdict& v : verdicts) left_out_.push_back(std::move(v));
  }

  const io::DatasetInfo& info_;
  const EstimateOptions& options_;
  RecordScan& scan_;
  FilterInputs::GyroSource next_gyro_;
  FilterInputs::ExposureSource next_exposure_;
  FilterInputs::AttitudeSource next_attitude_;
  StarExposure exposure_;
  bool have_exposure_ = false;
  TrackerAttitude attitude_;
  bool have_attitude_ = false;
  bool gyro_done_ = false;
  std::size_t gyro_index_ = 0, exposure_index_ = 0, repair_ = 0, excluded_ = 0;
  std::vector<GyroSample> gyro_;
  std::vector<StarExposure> exposures_;
  std::vector<TrackerAttitude> attitudes_;
  std::vector<StarVerdict> left_out_;
  std::size_t stars_excluded_ = 0, stars_outside_ = 0, attitudes_outside_ = 0;
};

// Passes the final estimates on: rows, the residual of every star at the solution (the solver
// reports what it left out; this recomputes the rest with the shared measurement model), the fit
// test's statistic and the counts.
class ChunkWriter {
 public:
  ChunkWriter(const io::DatasetInfo& info, const EstimateOptions& options, const EstimateSink& sink,
              EstimateResult& result, batch::BiasModel bias_model, double bias_segment_seconds)
      : info_(info), options_(options), sink_(sink), result_(result), bias_model_(bias_model),
        bias_segment_seconds_(bias_segment_seconds) {}

  // `chunk` holds the estimates of [previous until, until); `data` every exposure of that span
  // (and later ones), `gyro` the samples from the previous chunk's last epoch on.
  void write(const batch::BatchChunk& chunk, double until, WindowReader& data) {
    epochs_ += chunk.epochs.size();
    write_rows(chunk, data.gyro());
    std::map<std::tuple<double, std::size_t, std::size_t>, const batch::EditRecord*> edit_of, attitude_edit_of;
    for (const batch::EditRecord& e : chunk.edits) {
      (e.kind == batch::EditedMeasurement::star ? edit_of : attitude_edit_of)[{e.t, e.tracker, e.index}] = &e;
    }
    std::vector<StarVerdict> log;
    std::size_t k = 0, stars = 0;
    for (const StarExposure& e : data.exposures()) {
      if (e.t >= until) break;
      stars += e.stars.size();
      // Its epoch: the last at or before it, within batch::kEpochMergeSeconds (merged times).
      while (k + 1 < chunk.epochs.size() && chunk.epochs[k + 1].t <= e.t) ++k;
      if (chunk.epochs.empty() || !(e.t >= chunk.epochs[k].t && e.t - chunk.epochs[k].t < batch::kEpochMergeSeconds)) continue;
      verdicts(e, attitude_at_exposure(chunk.epochs[k], e.tracker, data.gyro()), edit_of, log);
    }
    // Counted once per star, as the map's keys are.
    result_.stars_rejected += edit_of.size();
    result_.stars_used += stars - std::min(stars, edit_of.size());
    // Tracker attitudes: the rank among those of the same tracker and time is the edit's index.
    k = 0;
    std::map<std::pair<double, std::size_t>, std::size_t> rank;
    for (const TrackerAttitude& a : data.attitudes()) {
      if (a.t >= until) break;
      const std::size_t index = rank[{a.t, a.tracker}]++;
      // Its epoch: the last at or before it, within batch::kEpochMergeSeconds (merged times).
      while (k + 1 < chunk.epochs.size() && chunk.epochs[k + 1].t <= a.t) ++k;
      if (chunk.epochs.empty() || !(a.t >= chunk.epochs[k].t && a.t - chunk.epochs[k].t < batch::kEpochMergeSeconds)) continue;
      attitude_verdict(a, index, chunk.epochs[k], data.gyro(), attitude_edit_of, log);
    }
    if (!options_.collect_residuals) return;
    std::vector<StarVerdict>& left_out = data.left_out();
    const auto later = std::stable_partition(left_out.begin(), left_out.end(), [until](const StarVerdict& v) { return v.t < until; });
    log.insert(log.end(), std::make_move_iterator(left_out.begin()), std::make_move_iterator(later));
    left_out.erase(left_out.begin(), later);
    std::stable_sort(log.begin(), log.end(), [](const StarVerdict& a, const StarVerdict& b) { return a.t < b.t; });
    for (StarVerdict& v : log) {
      if (sink_.residual) {
        sink_.residual(v);
      } else {
        result_.residuals.push_back(std::move(v));
      }
    }
  }

  // The calibration found (one window when calibrating, so it is known before any row is final):
  // the residual log uses the calibrated mountings and latencies, the rows at gyro times the
  // calibrated rates.
  void set_calibration(const std::optional<CalibrationEstimate>& calibration) {
    calibration_ = calibration;
    mounting_.clear();
    for (std::size_t t = 0; t < info_.trackers.size(); ++t) {
      mounting_.push_back(calibration_ ? calibrated_mounting(info_.trackers[t].q_B_S, calibration_->delta_S(t))
                                       : info_.trackers[t].q_B_S);
    }
    if (calibration_ && calibration_->layout.gyro()) {
      const Eigen::Matrix3d dK = calibration_->delta_K();
      gyro_correction_ = GyroCalibration{dK.diagonal(), dK - Eigen::Matrix3d(dK.diagonal().asDiagonal())};
    } else {
      gyro_correction_.reset();
    }
  }

  std::size_t epochs() const { return epochs_; }
  // The earliest gyro time the next chunk's rows need: its bridge at gyro times starts at the
  // last epoch written.
  double gyro_needed_from(double until) const {
    return previous_ && options_.at == OutputTimes::gyro ? std::min(previous_->t, until) : until;
  }

 private:
  void row(const batch::BatchEpoch& e) {
    sink_.row(make_row(e.t, e.q_I_B, e.bias_B, e.P));
    ++result_.row_count;
  }

  void write_rows(const batch::BatchChunk& chunk, const std::vector<GyroSample>& given) {
    // With an estimated δK the bridge integrates the corrected rates, as the solve did.
    std::vector<GyroSample> corrected;
    if (gyro_correction_ && options_.at == OutputTimes::gyro) {
      corrected = given;
      for (GyroSample& g : corrected) apply_known_calibration(*gyro_correction_, g);
    }
    const std::vector<GyroSample>& gyro = gyro_correction_ && options_.at == OutputTimes::gyro ? corrected : given;
    for (std::size_t k = 0; k < chunk.epochs.size(); ++k) {
      const batch::BatchEpoch& e = chunk.epochs[k];
      if (options_.at == OutputTimes::exposures) {
        row(e);
        continue;
      }
      // At gyro times: the bridge from the previous epoch (possibly of the previous chunk) to this one.
      if (previous_) {
        between_.clear();
        batch::batch_at_gyro_between(info_.gyro, gyro, bias_model_, bias_segment_seconds_, *previous_, e,
                                     previous_cross_, between_);
        for (const batch::BatchEpoch& b : between_) row(b);
      }
      if (batch::is_sample_time(gyro, e.t)) row(e);
      previous_ = e;
      previous_cross_ = chunk.cross_next[k];
    }
  }

  void verdicts(const StarExposure& e, const Quaternion& q_I_B,
                const std::map<std::tuple<double, std::size_t, std::size_t>, const batch::EditRecord*>& edit_of,
                std::vector<StarVerdict>& log) {
    const StarTracker& tracker = info_.trackers.at(e.tracker);
    for (std::size_t i = 0; i < e.stars.size(); ++i) {
      StarObservation obs = e.stars[i];
      if (!(obs.sigma > 0.0)) obs.sigma = tracker.sigma;
      StarVerdict s;
      s.t = e.t;
      s.tracker = e.tracker;
      s.index = i;
      s.star_id = obs.star_id;
      const auto it = edit_of.find({e.t, e.tracker, i});
      if (it != edit_of.end() && it->second->reason == batch::EditReason::invalid) {
        s.rejected = true;
        s.verdict = "invalid";
        if (options_.collect_residuals) log.push_back(std::move(s));
        continue;
      }
      const StarResidual m = star_residual(q_I_B, mounting_.empty() ? tracker.q_B_S : mounting_[e.tracker], obs);
      s.residual = m.y;
      s.sigma = m.sigma;
      s.nis = m.y.squaredNorm() / (m.sigma * m.sigma);
      s.rejected = it != edit_of.end();
      s.verdict = s.rejected ? "edited" : "accepted";
      ++result_.fit.tested;
      if (s.rejected) {
        ++result_.fit.rejected;
      } else {
        ++result_.fit.stars;
        result_.fit.chi2 += s.nis;
      }
      if (options_.collect_residuals) log.push_back(std::move(s));
    }
  }

  // A tracker attitude at the solution, with the shared model (the calibrated one when the tracker's
  // alignment or latency was estimated): kept ones enter the fit test with NIS = yᵀ R⁻¹ y (3 dof).
  void attitude_verdict(const TrackerAttitude& a, std::size_t index, const batch::BatchEpoch& epoch,
                        const std::vector<GyroSample>& gyro,
                        const std::map<std::tuple<double, std::size_t, std::size_t>, const batch::EditRecord*>& edit_of,
                        std::vector<StarVerdict>& log) {
    StarVerdict s;
    s.t = a.t;
    s.tracker = a.tracker;
    s.index = index;
    s.attitude = true;
    const auto it = edit_of.find({a.t, a.tracker, index});
    if (it != edit_of.end() && it->second->reason == batch::EditReason::invalid) {
      ++result_.attitudes_rejected;
      s.rejected = true;
      s.verdict = "invalid";
      if (options_.collect_residuals) log.push_back(std::move(s));
      return;
    }
    const StarTracker& tracker = info_.trackers.at(a.tracker);
    const Quaternion q_I_B = attitude_at_exposure(epoch, a.tracker, gyro);
    const TrackerAttitudeResidual m =
        tracker_attitude_residual(q_I_B, mounting_.empty() ? tracker.q_B_S : mounting_[a.tracker], a);
    s.residual = m.y.head<2>();
    s.residual_z = m.y.z();
    s.nis = m.y.dot(m.R.ldlt().solve(m.y));
    s.rejected = it != edit_of.end();
    s.verdict = s.rejected ? "edited" : "accepted";
    ++result_.fit.tested;
    if (s.rejected) {
      ++result_.fit.rejected;
      ++result_.attitudes_rejected;
    } else {
      ++result_.fit.attitudes;
      ++result_.attitudes_used;
      result_.fit.chi2 += s.nis;
    }
    if (options_.collect_residuals) log.push_back(std::move(s));
  }

  // The attitude at the exposure's true time: the epoch's, moved back by the estimated remaining
  // latency dL with the body rate of the gyro row that covers the epoch (the batch's latency model,
  // docs/batch.md).
  Quaternion attitude_at_exposure(const batch::BatchEpoch& epoch, std::size_t tracker,
                                  const std::vector<GyroSample>& gyro) const {
    if (!calibration_ || !calibration_->layout.latency(tracker) || gyro.empty()) return epoch.q_I_B;
    const Eigen::Vector3d omega_B =
        latency_body_rate(info_.gyro, gyro, epoch.t, calibration_->delta_K(), epoch.bias_B);
    return epoch.q_I_B * Exp(Eigen::Vector3d(-omega_B * calibration_->delta_latency(tracker)));
  }

  const io::DatasetInfo& info_;
  const EstimateOptions& options_;
  const EstimateSink& sink_;
  std::optional<CalibrationEstimate> calibration_;
  std::vector<Quaternion> mounting_;
  std::optional<GyroCalibration> gyro_correction_;
  EstimateResult& result_;
  batch::BiasModel bias_model_;
  double bias_segment_seconds_;
  std::optional<batch::BatchEpoch> previous_;
  Matrix6d previous_cross_ = Matrix6d::Zero();
  std::vector<batch::BatchEpoch> between_;
  std::size_t epochs_ = 0;
};

}  // namespace

Screening screen_record(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                        const ProgressFn& progress) {
  Screening s;
  if (!options.fault_detection) return s;
  auto scan = std::make_shared<const RecordScan>(scan_record(info, in, options, progress));
  s.changes_nothing = scan->repairs.empty() && scan->excluded.empty() && scan->faults.empty();
  s.scan = std::move(scan);
  return s;
}

EstimateResult run_batch(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                         const EstimateSink& sink, const ProgressFn& progress,
                         const std::shared_ptr<const RecordScan>& given_scan) {
  batch::BatchOptions o = options.batch;
  // rrw = 0 declares a constant bias (docs/dataset-format.md); the random-walk model and its
  // segments need rrw > 0.
  if (info.gyro.rrw == 0.0) {
    o.bias_model = batch::BiasModel::constant;
    o.bias_segment_seconds = 0.0;
  }
  batch::validate_options(o);
  if (progress) {
    o.progress = [&progress](const batch::BatchProgress& p) {
      // The solve has no known length: report the iteration in the stage name.
      if (p.stage == batch::BatchProgress::Stage::solve) {
        progress(fmt::format("batch: window {}/{}, pass {}, iteration {}, cost {:.6g}", p.window + 1, p.windows,
                             p.pass, p.iteration, p.cost),
                 static_cast<double>(p.window) / static_cast<double>(p.windows));
      } else {
        progress(stage_name(p.stage), -1.0);
      }
    };
  }
  if (options.calibration.any()) {
    // The calibration is shared by all the data: one window (docs/batch.md, "Calibration").
    o.calibration = options.calibration;
    o.window_seconds = 0.0;
  }
  // The first pass, unless the caller's screening already made it on these inputs.
  RecordScan scan = given_scan ? *given_scan : scan_record(info, in, options, progress);
  // Two windows at a time on a machine with two cores or more (each on its own thread, with results
  // that do not depend on it: batch::WindowedBatch::solve_next). The memory is then that of two
  // windows' problems. One window keeps one thread, so that its result never depends on Ceres'
  // threaded evaluation.
  if (o.num_threads == 1 && batch::batch_windows(scan.t_first, scan.t_last, o).size() > 1) {
    o.num_threads = std::clamp(static_cast<int>(std::thread::hardware_concurrency()), 1, 2);
  }
  batch::WindowedBatch solver(info.gyro, info.trackers, o, scan.t_first, scan.t_last);
  const std::vector<batch::BatchWindow>& windows = solver.windows();
  EstimateResult result;
  WindowReader data(info, in, options, scan);
  ChunkWriter writer(info, options, sink, result, o.bias_model, o.bias_segment_seconds);
  const std::size_t group = static_cast<std::size_t>(std::max(1, o.num_threads));
  for (std::size_t w = 0; w < windows.size();) {
    const std::size_t n = std::min(group, windows.size() - w);
    data.read_to(windows[w + n - 1].end);
    if (n == 1) {
      solver.solve_next(data.gyro(), data.exposures(), data.attitudes());
    } else {
      const std::vector<batch::WindowedBatch::WindowData> inputs(
          n, batch::WindowedBatch::WindowData{data.gyro(), data.exposures(), data.attitudes()});
      solver.solve_next(inputs);
    }
    w += n;
    if (o.calibration.any()) writer.set_calibration(solver.summary().calibration);
    const double until = w < windows.size() ? windows[w].start : std::numeric_limits<double>::infinity();
    if (w == windows.size()) data.read_all();
    writer.write(solver.take_final(), until, data);
    if (w < windows.size()) data.forget_before(until, writer.gyro_needed_from(until));
  }
  if (writer.epochs() == 0) throw std::invalid_argument("the batch produced no estimate");
  const batch::BatchResult r = solver.summary();
  result.stars_rejected += data.stars_outside();
  result.attitudes_rejected += data.attitudes_outside();
  result.distrust = assess_fit(result.fit);
  if (!r.converged) result.distrust.insert(result.distrust.begin(), "the batch solve did not converge: " + r.termination);
  result.solver_summary = fmt::format(
      "{} epochs, {} stars used, {} edited; {} LM iterations in {} passes, {} window{}, star RMS {:.3f}{}",
      writer.epochs(), result.stars_used, result.stars_rejected, r.iterations, r.passes, r.windows,
      r.windows == 1 ? "" : "s", r.star_rms, r.converged ? "" : fmt::format(" (NOT CONVERGED: {})", r.termination));
  if (result.attitudes_used + result.attitudes_rejected > 0) {
    result.solver_summary += fmt::format("; {} tracker attitudes used, {} edited or left out, attitude RMS {:.3f}",
                                         result.attitudes_used, result.attitudes_rejected, r.attitude_rms);
  }
  report_faults(result, std::move(scan.faults), data.stars_excluded());
  result.calibration = r.calibration;
  return result;
}

}  // namespace hamilton::app
