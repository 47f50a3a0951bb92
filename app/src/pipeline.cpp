#include <hamilton/app/pipeline.hpp>

#include "pipeline_internal.hpp"

#include <hamilton/io/aem.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/prefetch_impl.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/estimation/smoother.hpp>
#include <hamilton/internal/shortest_double.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <deque>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <initializer_list>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <stdexcept>
#include <system_error>

namespace hamilton::app {

namespace {

// The names of an option's values, in the order the usage messages list them.
template <class E>
using NameTable = std::initializer_list<std::pair<E, const char*>>;

constexpr NameTable<Method> kMethodNames = {
    {Method::mekf, "mekf"}, {Method::smoother, "smoother"}, {Method::batch, "batch"}};
constexpr NameTable<batch::Loss> kLossNames = {
    {batch::Loss::none, "none"}, {batch::Loss::huber, "huber"}, {batch::Loss::cauchy, "cauchy"}};
constexpr NameTable<OutputTimes> kOutputTimesNames = {{OutputTimes::exposures, "exposures"}, {OutputTimes::gyro, "gyro"}};

template <class E>
E parse_name(std::string_view name, NameTable<E> names, const char* what) {
  for (const auto& [value, text] : names) {
    if (name == text) return value;
  }
  std::string expected;
  std::size_t i = 0;
  for (const auto& entry : names) {
    expected += (i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + std::string(entry.second);
    ++i;
  }
  throw std::invalid_argument(fmt::format("unknown {} '{}' (expected {})", what, name, expected));
}

template <class E>
const char* name_of(E value, NameTable<E> names) {
  for (const auto& [v, text] : names) {
    if (v == value) return text;
  }
  return "?";
}

}  // namespace

Method parse_method(std::string_view name) { return parse_name(name, kMethodNames, "method"); }
const char* to_string(Method method) { return name_of(method, kMethodNames); }
batch::Loss parse_loss(std::string_view name) { return parse_name(name, kLossNames, "loss"); }
const char* to_string(batch::Loss loss) { return name_of(loss, kLossNames); }
OutputTimes parse_output_times(std::string_view name) { return parse_name(name, kOutputTimesNames, "output times"); }
const char* to_string(OutputTimes at) { return name_of(at, kOutputTimesNames); }

batch::BatchOptions program_batch_options() {
  batch::BatchOptions o;
  o.loss = batch::Loss::huber;
  o.edit_sigma = 4.0;
  o.window_seconds = 14400.0;
  return o;
}

MekfParameters mekf_parameters(const io::DatasetInfo& info, MekfParameters base) {
  base.gyro = info.gyro;
  base.trackers = info.trackers;
  return base;
}

io::EstimateRow make_row(double t, const Quaternion& q_I_B, const Eigen::Vector3d& bias_B, const Matrix6d& P) {
  io::EstimateRow r;
  r.t = t;
  r.q_I_B = q_I_B;
  r.bias_B = bias_B;
  // A covariance that lost its last digits of positivity must not turn into a NaN σ.
  for (int i = 0; i < 3; ++i) {
    r.sigma_att[i] = std::sqrt(std::max(P(i, i), 0.0));
    r.sigma_bias_B[i] = std::sqrt(std::max(P(3 + i, 3 + i), 0.0));
  }
  r.cov_att_offdiag = Eigen::Vector3d(P(0, 1), P(0, 2), P(1, 2));
  return r;
}

namespace {

// Passes rows on, letting a later estimate at the same time replace the earlier one (the MEKF
// emits the propagated state at a gyro time before the update at that time): one row of
// look-ahead, so a row leaves only when it is final.
class RowQueue {
 public:
  RowQueue(const EstimateSink& sink, EstimateResult& result) : sink_(sink), result_(result) {}
  void push(io::EstimateRow row) {
    if (pending_ && pending_->t == row.t) {
      *pending_ = std::move(row);
      return;
    }
    flush();
    pending_ = std::move(row);
  }
  void flush() {
    if (!pending_) return;
    sink_.row(*pending_);
    ++result_.row_count;
    pending_.reset();
  }
  bool empty() const { return !pending_ && result_.row_count == 0; }

 private:
  const EstimateSink& sink_;
  EstimateResult& result_;
  std::optional<io::EstimateRow> pending_;
};

bool is_rejection(Verdict v) { return v != Verdict::accepted && v != Verdict::used_for_initialization; }

// The epochs that one input step drained from the filter, with the gyro sample times around them:
// a measurement epoch at gyro_t or prev_gyro_t is at a gyro sample time (prev_gyro_t matters only
// after the first sample, which starts the clock and processes nothing).
struct DrainedEpochs {
  std::vector<MekfEpoch> epochs;
  /// Measurements the filter could not place in an epoch: before the first gyro sample (or the
  /// filter's time) and after the last one. They are counted and logged like every other rejection.
  std::vector<MeasurementRecord> outside;
  double prev_gyro_t = std::numeric_limits<double>::quiet_NaN();
  double gyro_t = std::numeric_limits<double>::quiet_NaN();
  bool at_gyro_time(double t) const { return t == gyro_t || t == prev_gyro_t; }
};

// The filter's rejections are also in the epochs' records, except for the measurements it could
// not place in an epoch; those are kept, the rest of the list is dropped so that it does not grow
// with the record.
void take_outside(Mekf& filter, std::vector<MeasurementRecord>& outside) {
  outside.clear();
  for (MeasurementRecord& r : filter.take_rejections()) {
    if (r.verdict == Verdict::rejected_out_of_order || r.verdict == Verdict::rejected_after_last_gyro) {
      outside.push_back(std::move(r));
    }
  }
}

}  // namespace

FaultMonitorParameters monitor_parameters(const io::DatasetInfo& info, const EstimateOptions& options) {
  FaultMonitorParameters p = options.faults;
  p.gyro = info.gyro;
  p.trackers = info.trackers;
  p.default_bias_sigma = options.mekf.default_bias_sigma;
  return p;
}

std::vector<StarVerdict> rejected_exposure_verdicts(const StarExposure& e, const io::DatasetInfo& info,
                                                   const std::string& verdict) {
  std::vector<StarVerdict> out;
  const double default_sigma = e.tracker < info.trackers.size() ? info.trackers[e.tracker].sigma : 0.0;
  for (std::size_t i = 0; i < e.stars.size(); ++i) {
    StarVerdict v;
    v.t = e.t;
    v.tracker = e.tracker;
    v.index = i;
    v.star_id = e.stars[i].star_id;
    v.sigma = e.stars[i].sigma > 0.0 ? e.stars[i].sigma : default_sigma;
    v.rejected = true;
    v.verdict = verdict;
    out.push_back(std::move(v));
  }
  return out;
}

std::vector<StarVerdict> excluded_verdicts(const StarExposure& exposure, FaultKind reason, const io::DatasetInfo& info) {
  return rejected_exposure_verdicts(exposure, info, fmt::format("fault: {}", to_string(reason)));
}

void report_faults(EstimateResult& result, std::vector<FaultEvent> faults, std::size_t stars_excluded) {
  result.faults = std::move(faults);
  result.stars_rejected += stars_excluded;
  result.stars_excluded_as_faulty = stars_excluded;
  if (result.faults.empty()) return;
  result.solver_summary += fmt::format("; {} sensor fault event{}, {} stars excluded as faulty{}", result.faults.size(),
                                       result.faults.size() == 1 ? "" : "s", stars_excluded,
                                       result.untrustworthy_because_of_faults() ? " (estimate NOT trustworthy)" : "");
  // One reason per kind and sensor: a persistent fault is many events (one per span), and a
  // reader needs what failed, where and how often, not every span.
  struct Group {
    const FaultEvent* first;
    double t_last;
    std::size_t spans, detections;
  };
  std::vector<Group> groups;
  for (const FaultEvent& f : result.faults) {
    if (!f.untrustworthy) continue;
    const auto same = std::find_if(groups.begin(), groups.end(), [&](const Group& g) {
      return g.first->kind == f.kind && g.first->tracker == f.tracker;
    });
    if (same == groups.end()) {
      groups.push_back({&f, f.t_last, 1, f.count});
    } else {
      same->t_last = std::max(same->t_last, f.t_last);
      ++same->spans;
      same->detections += f.count;
    }
  }
  for (const Group& g : groups) {
    const FaultEvent& f = *g.first;
    result.distrust.push_back(fmt::format(
        "sensor fault: {} of the {} from t = {:.3f} s to {:.3f} s ({} detection{}{}){}", to_string(f.kind),
        f.tracker ? fmt::format("tracker {}", *f.tracker) : "gyro", f.t_first, g.t_last, g.detections,
        g.detections == 1 ? "" : "s", g.spans == 1 ? "" : fmt::format(" in {} spans", g.spans),
        f.detail.empty() ? "" : ": " + f.detail));
  }
}

namespace {

// The fault monitor fed from the gyro and star readers, as one stream of screened items: the same
// calls in the same order as a loop that feeds it sample by sample, behind a Reader interface so
// that io::Prefetched can run it (reading and screening) on a thread of its own while the filter
// consumes its output on the caller's. The items, their order and the monitor's events are those
// of the single-threaded loop; what the monitor holds is read only after next() returned false.
class ScreenedStream {
 public:
  ScreenedStream(FaultMonitorParameters parameters, FilterInputs::GyroSource gyro,
                 FilterInputs::ExposureSource exposures)
      : monitor_(std::move(parameters)), next_gyro_(std::move(gyro)), next_exposure_(std::move(exposures)) {
    have_exposure_ = next_exposure_(exposure_);
    any_exposure_ = have_exposure_;
  }
  bool next(ScreenedItem& out) {
    while (index_ == buffer_.size()) {
      if (done_) return false;
      refill();
    }
    using std::swap;
    swap(out, buffer_[index_++]);
    return true;
  }
  std::size_t line() const { return 0; }
  // Valid once next() returned false.
  const FaultMonitor& monitor() const { return monitor_; }
  std::size_t gyro_samples() const { return samples_; }
  bool any_exposure() const { return any_exposure_; }

 private:
  void refill() {
    if (next_gyro_(sample_)) {
      ++samples_;
      add_exposures_until(sample_.t);
      monitor_.add_gyro(sample_);
    } else {
      add_exposures_until(std::numeric_limits<double>::infinity());
      monitor_.finish();
      done_ = true;
    }
    monitor_.take_output(buffer_);
    index_ = 0;
  }
  void add_exposures_until(double t) {
    while (have_exposure_ && exposure_.t <= t) {
      monitor_.add_exposure(exposure_);
      have_exposure_ = next_exposure_(exposure_);
    }
  }
  FaultMonitor monitor_;
  FilterInputs::GyroSource next_gyro_;
  FilterInputs::ExposureSource next_exposure_;
  GyroSample sample_;
  StarExposure exposure_;
  bool have_exposure_ = false;
  bool any_exposure_ = false;
  bool done_ = false;
  std::size_t samples_ = 0;
  std::vector<ScreenedItem> buffer_;
  std::size_t index_ = 0;
};

// The one MEKF loop of the program: every gyro sample and every star exposure passes here, in
// time order (an exposure goes in before the gyro sample whose interval contains it, where it
// waits in the filter), first through the fault monitor when fault detection is on (which hands
// the same stream back, screened, with a bounded lag), and the filter's epochs are drained after
// every step, so nothing accumulates. Exposures the monitor excluded go to `on_excluded`; the
// monitor's events to `faults`. Checks of the whole input (enough samples, some exposure) come at
// the end.
template <typename OnEpochs, typename OnExcluded>
void run_mekf(const io::DatasetInfo& info, const MekfParameters& params, const EstimateOptions& options,
              const FilterInputs& in, const ProgressFn& progress, OnEpochs&& on_epochs, OnExcluded&& on_excluded,
              std::vector<FaultEvent>& faults, std::optional<CalibrationEstimate>& calibration,
              bool& screening_changed) {
  Mekf filter(params);
  // Opened, and their first items read, in the order gyro, stars, attitudes (as the errors in
  // their headers are reported).
  std::unique_ptr<ScreenedStream> screened;
  FilterInputs::GyroSource next_gyro;
  FilterInputs::ExposureSource next_exposure;
  StarExposure exposure;
  bool have_exposure = false;
  if (options.fault_detection) {
    FaultMonitorParameters monitor = monitor_parameters(info, options);
    FilterInputs::GyroSource gyro = in.open_gyro();
    screened = std::make_unique<ScreenedStream>(std::move(monitor), std::move(gyro), in.open_exposures());
  } else {
    next_gyro = in.open_gyro();
    next_exposure = in.open_exposures();
    have_exposure = next_exposure(exposure);
  }
  const FilterInputs::AttitudeSource next_attitude = open_attitudes(in);
  TrackerAttitude attitude;
  bool have_attitude = next_attitude(attitude);
  DrainedEpochs drained;
  std::size_t k = 0;
  const std::size_t report_every = 4096;
  const auto report = [&](double t) {
    if (++k % report_every == 0 && progress) {
      if (in.gyro_count > 0) {
        progress("filtering", static_cast<double>(k) / static_cast<double>(in.gyro_count));
      } else {
        progress(fmt::format("filtering: t = {:.0f} s", t), -1.0);
      }
    }
  };
  const auto use_gyro = [&](const GyroSample& g) {
    filter.add_gyro(g);
    drained.prev_gyro_t = drained.gyro_t;
    drained.gyro_t = g.t;
    drained.epochs = filter.take_epochs();
    take_outside(filter, drained.outside);
    if (!drained.epochs.empty() || !drained.outside.empty()) on_epochs(drained);
  };
  // Tracker attitudes go to the filter directly: the fault monitor screens star exposures, and the
  // filter's queue keeps every measurement in time order whatever the monitor's lag.
  const auto add_attitudes_until = [&](double t) {
    while (have_attitude && attitude.t <= t) {
      filter.add_attitude(attitude);
      have_attitude = next_attitude(attitude);
    }
  };
  screening_changed = false;
  bool any_measurement = have_attitude || have_exposure;
  if (screened) {
    // Reading and screening on a second thread when there is a second core (the monitor runs a
    // filter of its own, as costly as this one); the items are the same either way.
    ScreenedStream& stream = *screened;
    std::optional<io::Prefetched<ScreenedStream, ScreenedItem>> ahead;
    if (std::thread::hardware_concurrency() >= 2) ahead.emplace(std::move(screened), io::PrefetchOptions{256, 8});
    ScreenedItem item;
    while (ahead ? ahead->next(item) : stream.next(item)) {
      if (item.kind == ScreenedItem::Kind::gyro) {
        add_attitudes_until(item.gyro.t);
        screening_changed = screening_changed || item.repaired;
        use_gyro(item.gyro);
        report(item.gyro.t);
      } else {
        add_attitudes_until(item.exposure.t);
        if (item.excluded) {
          screening_changed = true;
          on_excluded(item);
        } else {
          filter.add_exposure(item.exposure);
        }
      }
    }
    add_attitudes_until(std::numeric_limits<double>::infinity());
    k = stream.gyro_samples();
    any_measurement = any_measurement || stream.any_exposure();
    faults = stream.monitor().events();
    screening_changed = screening_changed || !faults.empty();
  } else {
    GyroSample sample;
    while (next_gyro(sample)) {
      while (have_exposure && exposure.t <= sample.t) {
        filter.add_exposure(exposure);
        have_exposure = next_exposure(exposure);
      }
      add_attitudes_until(sample.t);
      use_gyro(sample);
      report(sample.t);
    }
    while (have_exposure) {
      filter.add_exposure(exposure);
      have_exposure = next_exposure(exposure);
    }
    add_attitudes_until(std::numeric_limits<double>::infinity());
  }
  filter.finish();
  drained.epochs = filter.take_epochs();
  take_outside(filter, drained.outside);
  drained.prev_gyro_t = drained.gyro_t;
  if (!drained.epochs.empty() || !drained.outside.empty()) on_epochs(drained);
  if (filter.calibrating()) calibration = filter.calibration();
  if (k < 2) throw std::invalid_argument("the gyro record has fewer than two samples");
  if (!any_measurement) throw std::invalid_argument(kNoMeasurements);
  if (progress) progress("filtering", 1.0);
}

void collect_records(const std::vector<MeasurementRecord>& records, const EstimateOptions& options,
                     const EstimateSink& sink, EstimateResult& result) {
  for (const MeasurementRecord& m : records) {
    const bool attitude = m.kind == MeasurementKind::tracker_attitude;
    if (m.kind != MeasurementKind::star && !attitude) continue;
    const bool rejected = is_rejection(m.verdict);
    if (attitude) {
      ++(rejected ? result.attitudes_rejected : result.attitudes_used);
    } else {
      ++(rejected ? result.stars_rejected : result.stars_used);
    }
    // The fit test counts the measurements whose innovation was tested against the model.
    const bool gated = m.verdict == Verdict::rejected_star_gate || m.verdict == Verdict::rejected_exposure_gate;
    if (m.verdict == Verdict::accepted || gated) ++result.fit.tested;
    if (gated) ++result.fit.rejected;
    if (m.verdict == Verdict::accepted) {
      ++(attitude ? result.fit.attitudes : result.fit.stars);
      result.fit.chi2 += m.nis;
    }
    if (!options.collect_residuals) continue;
    StarVerdict s;
    s.t = m.t;
    s.tracker = m.tracker;
    s.index = m.index;
    s.star_id = m.star_id;
    s.residual = m.residual.head<2>();
    s.attitude = attitude;
    s.residual_z = attitude ? m.residual.z() : 0.0;
    s.sigma = m.sigma;
    s.nis = m.nis;
    s.rejected = rejected;
    s.verdict = to_string(m.verdict);
    if (sink.residual) {
      sink.residual(s);
    } else {
      result.residuals.push_back(std::move(s));
    }
  }
}

// The MEKF, or the smoother over its forward pass, from `in` to `sink`. For the smoother,
// `proceed` (when given) is asked after the forward pass, before any row is written, whether the
// fault monitor changed anything (a repair, an exclusion, a fault); if it answers false the run
// stops there, `completed` is false and the result is empty.
EstimateResult run_filter_or_smoother(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                                      const EstimateSink& sink, const ProgressFn& progress,
                                      const std::function<bool(bool)>& proceed = {}, bool* completed = nullptr) {
  if (completed) *completed = true;
  EstimateResult result;
  MekfParameters params = mekf_parameters(info, options.mekf);
  const bool smoother = options.method == Method::smoother;
  params.output_gyro_samples = !smoother && options.at == OutputTimes::gyro;
  params.calibration = options.calibration;
  // A calibrating filter's epochs carry the augmented state: the smoother over it.
  RtsSmoother rts = options.calibration.any()
                        ? RtsSmoother(params.gyro, CalibrationLayout(params.calibration, params.trackers.size()),
                                      CalibrationLayout(params.calibration, params.trackers.size())
                                          .prior_sigma(params.gyro, params.trackers))
                        : RtsSmoother(params.gyro);
  std::optional<CalibrationEstimate> filtered_calibration;
  RowQueue rows(sink, result);
  std::size_t measurement_epochs = 0;
  std::vector<FaultEvent> faults;
  bool screening_changed = false;
  std::size_t stars_excluded = 0;
  const auto on_excluded = [&](const ScreenedItem& item) {
    stars_excluded += item.exposure.stars.size();
    if (!options.collect_residuals) return;
    for (StarVerdict& v : excluded_verdicts(item.exposure, item.reason, info)) {
      if (sink.residual) {
        sink.residual(v);
      } else {
        result.residuals.push_back(std::move(v));
      }
    }
  };
  run_mekf(info, params, options, in, progress, [&](const DrainedEpochs& drained) {
    collect_records(drained.outside, options, sink, result);
    for (const MekfEpoch& e : drained.epochs) {
      if (e.kind == MekfEpoch::Kind::measurement) {
        ++measurement_epochs;
        // The first initialization is not a re-initialization.
        if (e.reinitialized && measurement_epochs > 1) ++result.reinitializations;
        collect_records(e.records, options, sink, result);
      }
      if (smoother) {
        rts.add(e);
        continue;
      }
      // With --at gyro only gyro sample times are output times. A measurement between two samples
      // gives two epochs at its own time (the propagation to it, then the update), neither of
      // which is a row; a measurement at a sample time replaces that time's propagated row, or is
      // the row itself when there is none (at the initialization: the filter emits gyro epochs
      // only once initialized).
      if (options.at == OutputTimes::gyro && !drained.at_gyro_time(e.t)) continue;
      rows.push(make_row(e.t, e.q_I_B, e.bias_B, e.P));
    }
  }, on_excluded, faults, filtered_calibration, screening_changed);
  if (proceed && !proceed(screening_changed)) {
    if (completed) *completed = false;
    return EstimateResult{};
  }
  if (measurement_epochs == 0 || (smoother ? rts.size() == 0 : rows.empty())) {
    throw std::invalid_argument(
        "no measurement could initialize the filter (need an exposure with at least two usable, "
        "non-collinear stars, or a usable tracker attitude, inside the gyro record)");
  }
  if (smoother) {
    if (progress) progress("smoothing", 0.0);
    const std::vector<SmoothedEpoch> smoothed = rts.smooth();
    if (options.at == OutputTimes::exposures) {
      for (const SmoothedEpoch& s : smoothed) rows.push(make_row(s.t, s.q_I_B, s.bias_B, s.P));
    } else {
      rts.smooth_at(in.open_gyro(), smoothed,
                    [&](const SmoothedEpoch& s) { rows.push(make_row(s.t, s.q_I_B, s.bias_B, s.P)); });
    }
    if (progress) progress("smoothing", 1.0);
  }
  rows.flush();
  // The smoother's calibration is the filter's final one (constants: docs/estimators.md).
  result.calibration = smoother && rts.calibrating() ? std::optional<CalibrationEstimate>(rts.calibration())
                                                     : filtered_calibration;
  result.distrust = assess_fit(result.fit);
  result.solver_summary = fmt::format(
      "{} measurement epochs, {} stars used, {} rejected, {} re-initializations, normalized NIS RMS {:.3f}",
      measurement_epochs, result.stars_used, result.stars_rejected + stars_excluded, result.reinitializations,
      result.fit.normalized_rms);
  if (result.attitudes_used + result.attitudes_rejected > 0) {
    result.solver_summary +=
        fmt::format("; {} tracker attitudes used, {} rejected", result.attitudes_used, result.attitudes_rejected);
  }
  report_faults(result, std::move(faults), stars_excluded);
  return result;
}

template <class T>
std::function<bool(T&)> from_vector(const std::vector<T>& items) {
  return [&items, i = std::size_t{0}](T& out) mutable {
    if (i == items.size()) return false;
    out = items[i++];
    return true;
  };
}

}  // namespace

namespace {

// The declared latencies move exposure (and tracker attitude) times by different amounts per
// tracker, so the corrected stream is re-sorted: an item is released once no later one can come
// before it (the file is in tagged-time order, so a later row's corrected time is at least the latest
// tag read minus the largest latency). Ties keep the file order.
template <class Item>
class LatencyCorrected {
 public:
  LatencyCorrected(std::function<bool(Item&)> source, std::vector<double> latencies)
      : source_(std::move(source)), latencies_(std::move(latencies)),
        max_latency_(*std::max_element(latencies_.begin(), latencies_.end())) {}

  bool next(Item& out) {
    for (;;) {
      if (!held_.empty() && (done_ || held_.front().t <= latest_tag_ - max_latency_)) {
        out = std::move(held_.front());
        held_.pop_front();
        return true;
      }
      if (done_) return false;
      Item e;
      if (!source_(e)) {
        done_ = true;
        continue;
      }
      latest_tag_ = e.t;
      if (e.tracker < latencies_.size()) e.t = true_time(e.t, latencies_[e.tracker]);
      const auto at = std::upper_bound(held_.begin(), held_.end(), e.t,
                                       [](double t, const Item& x) { return t < x.t; });
      held_.insert(at, std::move(e));
    }
  }

 private:
  std::function<bool(Item&)> source_;
  std::vector<double> latencies_;
  double max_latency_;
  double latest_tag_ = -std::numeric_limits<double>::infinity();
  bool done_ = false;
  std::deque<Item> held_;
};

template <class Item>
std::function<std::function<bool(Item&)>()> latency_corrected(std::function<std::function<bool(Item&)>()> open,
                                                              const std::vector<double>& latencies) {
  return [open = std::move(open), latencies]() -> std::function<bool(Item&)> {
    auto corrected = std::make_shared<LatencyCorrected<Item>>(open(), latencies);
    return [corrected](Item& e) { return corrected->next(e); };
  };
}

// The known sensor calibration of the dataset (docs/dataset-format.md, "Sensor calibration"),
// applied to the inputs before the fault monitor and any estimator see them: every method then uses
// the same corrected data. Nothing is wrapped when nothing is declared.
FilterInputs with_known_calibration(FilterInputs in, const io::DatasetInfo& info) {
  if (!info.gyro.calibration.is_zero()) {
    in.open_gyro = [open = std::move(in.open_gyro), calibration = info.gyro.calibration]() -> FilterInputs::GyroSource {
      return [next = open(), calibration](GyroSample& g) {
        if (!next(g)) return false;
        apply_known_calibration(calibration, g);
        return true;
      };
    };
  }
  std::vector<double> latencies;
  for (const StarTracker& t : info.trackers) latencies.push_back(t.latency);
  if (std::any_of(latencies.begin(), latencies.end(), [](double l) { return l != 0.0; })) {
    in.open_exposures = latency_corrected<StarExposure>(std::move(in.open_exposures), latencies);
    in.open_attitudes = latency_corrected<TrackerAttitude>(std::move(in.open_attitudes), latencies);
  }
  return in;
}

FilterInputs inputs_in_memory(const io::Dataset& data) {
  FilterInputs in;
  in.open_gyro = [&data] { return from_vector(data.gyro); };
  in.open_exposures = [&data] { return from_vector(data.exposures); };
  in.open_attitudes = [&data] { return from_vector(data.attitudes); };
  in.gyro_count = data.gyro.size();
  return in;
}

// Two time-ordered attitude streams as one; at equal times the first stream's item comes first.
FilterInputs::AttitudeSource merged(FilterInputs::AttitudeSource a, FilterInputs::AttitudeSource b) {
  struct State {
    FilterInputs::AttitudeSource a, b;
    TrackerAttitude next_a, next_b;
    bool have_a = false, have_b = false;
  };
  auto st = std::make_shared<State>();
  st->a = std::move(a);
  st->b = std::move(b);
  st->have_a = st->a(st->next_a);
  st->have_b = st->b(st->next_b);
  return [st](TrackerAttitude& out) {
    if (!st->have_a && !st->have_b) return false;
    if (st->have_a && (!st->have_b || st->next_a.t <= st->next_b.t)) {
      out = st->next_a;
      st->have_a = st->a(st->next_a);
    } else {
      out = st->next_b;
      st->have_b = st->b(st->next_b);
    }
    return true;
  };
}

// The dataset's files, with `extra_attitudes` (time order; from --tracker-aem) beside its own.
// The star and tracker-attitude files are read ahead on threads of their own (io::Prefetched: the
// same items, end and errors at the same point) while the caller reads the gyro, so the files are
// parsed in parallel.
FilterInputs inputs_from_files(const std::filesystem::path& dir, const io::DatasetInfo& info,
                               const std::vector<TrackerAttitude>& extra_attitudes) {
  FilterInputs in;
  in.open_gyro = [path = dir / info.gyro_file]() -> FilterInputs::GyroSource {
    auto reader = std::make_shared<io::GyroReader>(path);
    return [reader](GyroSample& g) { return reader->next(g); };
  };
  if (info.stars_file) {
    in.open_exposures = [path = dir / *info.stars_file, &info]() -> FilterInputs::ExposureSource {
      auto reader = std::make_shared<io::PrefetchedStarReader>(std::make_unique<io::StarReader>(path, info.trackers));
      return [reader](StarExposure& e) { return reader->next(e); };
    };
  } else {
    in.open_exposures = [] { return FilterInputs::ExposureSource([](StarExposure&) { return false; }); };
  }
  in.open_attitudes = [&info, &extra_attitudes, path = info.attitudes_file ? dir / *info.attitudes_file
                                                                           : std::filesystem::path()]() {
    FilterInputs::AttitudeSource own = [](TrackerAttitude&) { return false; };
    if (!path.empty()) {
      auto reader = std::make_shared<io::PrefetchedTrackerAttitudeReader>(
          std::make_unique<io::TrackerAttitudeReader>(path, info.trackers));
      own = [reader](TrackerAttitude& a) { return reader->next(a); };
    }
    if (extra_attitudes.empty()) return own;
    return merged(std::move(own), from_vector(extra_attitudes));
  };
  return in;
}

// The dataset with an estimated calibration applied as its declared values: the corrections c
// become part of the totals (K: I + K' = (I + K)(I + δK); latency + dL; mounting ⊗ Exp(δ_S)).
io::DatasetInfo with_calibration_applied(io::DatasetInfo info, const CalibrationEstimate& c) {
  if (c.layout.gyro()) {
    const Eigen::Matrix3d K = (Eigen::Matrix3d::Identity() + info.gyro.calibration.K()) *
                                  (Eigen::Matrix3d::Identity() + c.delta_K()) -
                              Eigen::Matrix3d::Identity();
    info.gyro.calibration.scale_factor = K.diagonal();
    info.gyro.calibration.misalignment = K - Eigen::Matrix3d(K.diagonal().asDiagonal());
  }
  for (std::size_t t = 0; t < info.trackers.size(); ++t) {
    info.trackers[t].q_B_S = calibrated_mounting(info.trackers[t].q_B_S, c.delta_S(t));
    info.trackers[t].latency += c.delta_latency(t);
  }
  return info;
}

// c₁ then c₂ (c₂ estimated about the values c₁ moved to) as one correction about the original
// declared values: δK = (I + δK₁)(I + δK₂) − I, δ_S = Log(Exp(δ_S1) Exp(δ_S2)), dL = dL₁ + dL₂.
// The covariance is c₂'s (its Jacobian in c₂ is the identity to within |c₁|, ~1e-3).
CalibrationEstimate compose(const CalibrationEstimate& c1, CalibrationEstimate c2) {
  if (const auto o = c2.layout.gyro()) {
    const Eigen::Matrix3d dK = (Eigen::Matrix3d::Identity() + c1.delta_K()) * (Eigen::Matrix3d::Identity() + c2.delta_K()) -
                               Eigen::Matrix3d::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int j = 0; j < 3; ++j) c2.x[*o + 3 * r + j] = dK(r, j);
    }
  }
  for (std::size_t t = 0; t < c2.layout.trackers(); ++t) {
    if (const auto o = c2.layout.alignment(t)) c2.x.segment<3>(*o) = Log(Exp(c1.delta_S(t)) * Exp(c2.delta_S(t)));
    if (const auto o = c2.layout.latency(t)) c2.x[*o] = c1.delta_latency(t) + c2.delta_latency(t);
  }
  return c2;
}

// The batch with calibration and fault screening. The fault monitor's cross-checks (tracker
// against tracker, stars against the gyro, time shifts) see exactly the signatures of calibration
// errors, so screening the uncalibrated data would exclude the very information that determines
// the calibration. The record is therefore calibrated first without screening (the robust loss and
// σ-editing still guard against outliers), the result is applied as the declared values, and the
// screened record is solved again with the prior moved back to the original declared values
// (prior mean −c₁). The second solve determines the result and its covariance. A record that the
// monitor leaves untouched at the declared values is solved once.
EstimateResult run_method(const io::DatasetInfo& info, const FilterInputs& corrected, const EstimateOptions& options,
                          const EstimateSink& sink, const ProgressFn& progress) {
  return options.method == Method::batch ? run_batch(info, corrected, options, sink, progress)
                                         : run_filter_or_smoother(info, corrected, options, sink, progress);
}

EstimateResult run_calibrating(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                               const EstimateSink& sink, const ProgressFn& progress) {
  // When the screening finds nothing at the declared values, the calibration cannot change what it
  // screens out: one run, as without fault detection, and the screening is done once. The batch
  // takes the screening pass as its own first pass. The filters screen in their own run (the
  // monitor reads and screens on a second thread beside the calibrating filter) and decide at its
  // end: when the monitor changed nothing, that run is the result. Until then what the run gives
  // the sink is held, since the run may be discarded: the smoother's residuals (it writes no row
  // before its backward pass), and the MEKF's rows and residuals (with --calibrate its memory is
  // therefore that of its output rows, not bounded as without).
  const FilterInputs corrected = with_known_calibration(in, info);
  if (options.method == Method::smoother || options.method == Method::mekf) {
    std::vector<io::EstimateRow> held_rows;
    std::vector<StarVerdict> held;
    bool passing = false;
    EstimateSink holding = sink;
    holding.row = [&](const io::EstimateRow& r) {
      if (passing) {
        sink.row(r);
      } else {
        held_rows.push_back(r);
      }
    };
    if (sink.residual) {
      holding.residual = [&](const StarVerdict& v) {
        if (passing) {
          sink.residual(v);
        } else {
          held.push_back(v);
        }
      };
    }
    bool completed = false;
    EstimateResult once = run_filter_or_smoother(
        info, corrected, options, holding, progress,
        [&](bool changed) {
          if (changed) return false;
          for (const io::EstimateRow& r : held_rows) sink.row(r);
          for (const StarVerdict& v : held) sink.residual(v);
          held_rows = {};
          held = {};
          passing = true;
          return true;
        },
        &completed);
    if (completed) return once;
  } else if (const Screening screening = screen_record(info, corrected, options, progress); screening.changes_nothing) {
    return run_batch(info, corrected, options, sink, progress, screening.scan);
  }
  EstimateOptions first = options;
  first.fault_detection = false;
  first.collect_residuals = false;
  first.at = OutputTimes::exposures;
  const EstimateSink discard{[](const io::EstimateRow&) {}, {}};
  const EstimateResult r1 = run_method(info, with_known_calibration(in, info), first, discard, progress);
  if (!r1.calibration) throw std::logic_error("the calibrating estimator returned no calibration");
  const io::DatasetInfo moved = with_calibration_applied(info, *r1.calibration);
  EstimateOptions second = options;
  // The batch's prior goes back to the original declared values exactly (to first order); the
  // filters' prior is centred on c₁ instead, a shift of c₁'s posterior size against prior σ that
  // are hundreds of times larger.
  second.batch.calibration_prior_mean = -r1.calibration->x;
  EstimateResult r2 = run_method(moved, with_known_calibration(in, moved), second, sink, progress);
  if (!r2.calibration) throw std::logic_error("the calibrating estimator returned no calibration");
  r2.calibration = compose(*r1.calibration, std::move(*r2.calibration));
  r2.solver_summary += "; calibrated in two runs (the second screened for faults with the first run's calibration)";
  return r2;
}

EstimateResult run_inputs(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                          const EstimateSink& sink, const ProgressFn& progress) {
  const auto start = std::chrono::steady_clock::now();
  const FilterInputs corrected = with_known_calibration(in, info);
  EstimateOptions resolved = options;
  if (options.calibration.any()) {
    resolved.calibration.reference_tracker = reference_tracker_index(info, options.reference_tracker_id);
    try {
      (void)CalibrationLayout(resolved.calibration, info.trackers.size()).prior_sigma(info.gyro, info.trackers);
    } catch (const CalibrationError& e) {
      throw std::invalid_argument(e.what());
    }
  }
  EstimateResult result;
  if (resolved.calibration.any() && resolved.fault_detection) {
    result = run_calibrating(info, in, resolved, sink, progress);
  } else {
    result = run_method(info, corrected, resolved, sink, progress);
  }
  // A fit that fails without calibration: the most common cause on real telemetry is a sensor
  // error that dataset.json does not declare, and the fix is one option away.
  FitCheck fit = result.fit;
  bool poor = !assess_fit(fit).empty();
  const std::size_t stars = result.stars_used + result.stars_rejected;
  if (stars > 0 && static_cast<double>(result.stars_excluded_as_faulty) > kMaxRejectedFraction * static_cast<double>(stars)) {
    result.distrust.push_back(fmt::format(
        "{} of {} stars ({:.1f} %) were excluded as faulty (limit {:.0f} %): a sensor that disagrees with the others "
        "for most of the record is more likely miscalibrated than faulty",
        result.stars_excluded_as_faulty, stars,
        100.0 * static_cast<double>(result.stars_excluded_as_faulty) / static_cast<double>(stars),
        100.0 * kMaxRejectedFraction));
    poor = true;
  }
  if (!options.calibration.any() && poor) result.distrust.emplace_back(kCalibrationHint);
  result.estimate_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace

EstimateResult run_estimator(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress) {
  if (data.gyro.size() < 2) throw std::invalid_argument("the gyro record has fewer than two samples");
  if (data.exposures.empty() && data.attitudes.empty()) throw std::invalid_argument(kNoMeasurements);
  std::vector<io::EstimateRow> rows;
  const EstimateSink sink{[&rows](const io::EstimateRow& r) { rows.push_back(r); }, {}};
  EstimateResult result = run_inputs(data.info, inputs_in_memory(data), options, sink, progress);
  result.rows = std::move(rows);
  return result;
}

EstimateResult run_estimator_streaming(const std::filesystem::path& dir, const io::DatasetInfo& info,
                                       const EstimateOptions& options, const EstimateSink& sink,
                                       const ProgressFn& progress) {
  std::vector<TrackerAttitude> aem;
  for (const TrackerAemInput& input : options.tracker_aem) {
    std::vector<TrackerAttitude> more = read_tracker_aem(info, input);
    std::vector<TrackerAttitude> both;
    both.reserve(aem.size() + more.size());
    std::merge(aem.begin(), aem.end(), more.begin(), more.end(), std::back_inserter(both),
               [](const TrackerAttitude& a, const TrackerAttitude& b) { return a.t < b.t; });
    aem = std::move(both);
  }
  return run_inputs(info, inputs_from_files(dir, info, aem), options, sink, progress);
}

TrackerAemInput parse_tracker_aem(std::string_view text) {
  const std::size_t eq = text.find('=');
  if (eq == std::string_view::npos || eq == 0 || eq + 1 == text.size()) {
    std::string message = "--tracker-aem: expected ID=FILE, got '";
    message.append(text);
    message += '\'';
    throw std::invalid_argument(message);
  }
  return TrackerAemInput{std::string(text.substr(0, eq)), std::filesystem::path(std::string(text.substr(eq + 1)))};
}

std::vector<TrackerAttitude> read_tracker_aem(const io::DatasetInfo& info, const TrackerAemInput& input) {
  std::size_t tracker = info.trackers.size();
  for (std::size_t i = 0; i < info.trackers.size(); ++i) {
    if (info.trackers[i].id == input.tracker_id) tracker = i;
  }
  if (tracker == info.trackers.size()) {
    std::string message = "--tracker-aem: tracker '";
    message += input.tracker_id;
    message += "' is not declared in dataset.json (star_trackers[].id)";
    throw std::invalid_argument(message);
  }
  const Eigen::Vector3d sigma = info.trackers[tracker].attitude_sigma;
  if (!(sigma.minCoeff() > 0.0)) {
    std::string message = "--tracker-aem: tracker '";
    message += input.tracker_id;
    message += "' declares no attitude_sigma in dataset.json (the AEM carries no covariance)";
    throw std::invalid_argument(message);
  }
  const io::AemMessage message = io::read_aem(input.file, info.epoch);
  std::vector<TrackerAttitude> out;
  double last = -std::numeric_limits<double>::infinity();
  for (const io::AemSegment& segment : message.segments) {
    const std::vector<AttitudeSample> samples = io::to_q_inertial_body(segment, info.reference_frame);
    // Overlapping segments would give the same instants twice, counted as independent measurements.
    if (!samples.empty() && !(samples.front().t > last)) {
      throw InputError(segment.source, segment.meta_line,
                       "this segment starts at or before the end of the previous one: segments used as "
                       "measurements must not overlap in time");
    }
    for (const AttitudeSample& s : samples) {
      TrackerAttitude a;
      // The epoch difference through two-part Julian dates carries ~1e-10 s of rounding: to the
      // nanosecond, an AEM epoch written for the time of a CSV row (t = 1.0) is that row's time
      // exactly, not an epoch a fraction of a nanosecond away (which the batch would have to
      // bridge with a gyro interval of that length).
      a.t = std::round(s.t * 1e9) / 1e9;
      a.tracker = tracker;
      a.q_I_S = s.q_I_B;  // the AEM's non-inertial frame is the tracker's S
      a.cov_S = sigma.cwiseAbs2().asDiagonal();
      out.push_back(a);
      last = s.t;
    }
  }
  return out;
}

namespace {

std::vector<AttitudeSample> aem_samples(const std::vector<io::EstimateRow>& rows) {
  std::vector<AttitudeSample> samples;
  samples.reserve(rows.size());
  for (const io::EstimateRow& r : rows) samples.push_back({r.t, r.q_I_B, r.bias_B});
  return samples;
}

io::AemWriteOptions aem_options(const io::DatasetInfo& info) {
  io::AemWriteOptions o;
  o.inertial_frame = info.reference_frame;
  o.header_comments = {"hamilton estimate of q_I_B (REF_FRAME_A = inertial, REF_FRAME_B = body)"};
  return o;
}

template <class F>
auto as_input_error(const std::filesystem::path& path, F&& f) {
  try {
    return f();
  } catch (const std::system_error& e) {
    throw InputError(path.string(), 0, e.what());
  }
}

// "-" is the program's name for standard output.
io::AtomicFile open_output(const std::filesystem::path& path) {
  return path == "-" ? io::AtomicFile::standard_output() : io::AtomicFile(path);
}

}  // namespace

void stage_estimate(io::OutputSet& outputs, const std::filesystem::path& path, const io::DatasetInfo& info,
                    const EstimateResult& result, OutputFormat format) {
  as_input_error(path, [&] {
    if (format == OutputFormat::aem) {
      // Formatted before the file is staged: invalid rows leave nothing behind.
      std::string text;
      try {
        text = io::format_aem(aem_samples(result.rows), info.epoch, aem_options(info));
      } catch (const std::invalid_argument& e) {
        throw InputError(path.string(), 0, e.what());
      }
      outputs.add(open_output(path)).stream().write(text.data(), static_cast<std::streamsize>(text.size()));
      return;
    }
    io::EstimateWriter writer(open_output(path), {.cov_att_offdiag = true});
    for (const io::EstimateRow& r : result.rows) writer.write(r);
    writer.stage(outputs);
  });
}

void write_estimate(const std::filesystem::path& path, const io::DatasetInfo& info, const EstimateResult& result,
                    OutputFormat format) {
  io::OutputSet outputs;
  stage_estimate(outputs, path, info, result, format);
  commit_outputs(outputs, path);
}

ResidualWriter::ResidualWriter(const std::filesystem::path& path, const io::DatasetInfo& info, bool attitude_columns)
    : path_(path), attitude_columns_(attitude_columns), file_(as_input_error(path, [&] { return open_output(path); })) {
  for (const StarTracker& t : info.trackers) tracker_ids_.push_back(t.id);
  file_.stream() << (attitude_columns_ ? "t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict,kind,res_z\n"
                                       : "t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict\n");
}

namespace {

// The residual log goes to its file in writes of about this size (as the estimate file does).
constexpr std::size_t kResidualChunk = std::size_t{1} << 20;

char* put_number(char* out, double value) { return internal::write_shortest(out, value); }
char* put_number(char* out, std::size_t value) { return std::to_chars(out, out + 24, value).ptr; }
char* put_text(char* out, std::string_view text) {
  std::memcpy(out, text.data(), text.size());
  return out + text.size();
}

}  // namespace

void ResidualWriter::write(const StarVerdict& s) {
  static const std::string kUnknown = "?";
  const std::string& tracker = s.tracker < tracker_ids_.size() ? tracker_ids_[s.tracker] : kUnknown;
  if (!attitude_columns_ && s.attitude) {
    throw std::logic_error("a tracker attitude in a residual log without attitude columns");
  }
  // Formerly fmt "{},{},…" per row: std::to_chars gives the same bytes (write_shortest), into
  // line_, which collects rows until kResidualChunk.
  const std::size_t max_row = 7 * (internal::kMaxShortestChars + 1) + 2 * 24 + tracker.size() + s.star_id.size() +
                              s.verdict.size() + 16;
  const std::size_t used = line_.size();
  line_.resize(used + max_row);
  char* const begin = line_.data() + used;
  char* o = begin;
  o = put_number(o, s.t);
  *o++ = ',';
  o = put_text(o, tracker);
  *o++ = ',';
  o = put_number(o, s.index);
  *o++ = ',';
  o = put_text(o, s.star_id);
  *o++ = ',';
  o = put_number(o, s.residual.x());
  *o++ = ',';
  o = put_number(o, s.residual.y());
  *o++ = ',';
  o = put_number(o, s.sigma);
  *o++ = ',';
  o = put_number(o, s.nis);
  *o++ = ',';
  *o++ = s.rejected ? '1' : '0';
  *o++ = ',';
  o = put_text(o, s.verdict);
  if (attitude_columns_) {
    *o++ = ',';
    o = put_text(o, s.attitude ? "attitude" : "star");
    *o++ = ',';
    o = put_number(o, s.residual_z);
  }
  *o++ = '\n';
  line_.resize(used + static_cast<std::size_t>(o - begin));
  if (line_.size() >= kResidualChunk) {
    file_.stream().write(line_.data(), static_cast<std::streamsize>(line_.size()));
    line_.clear();
  }
}

void ResidualWriter::commit() {
  io::OutputSet outputs;
  stage(outputs);
  commit_outputs(outputs, path_);
}

void ResidualWriter::stage(io::OutputSet& outputs) {
  as_input_error(path_, [&] {
    file_.stream().write(line_.data(), static_cast<std::streamsize>(line_.size()));
    line_.clear();
    outputs.add(std::move(file_));
  });
}

void stage_residuals(io::OutputSet& outputs, const std::filesystem::path& path, const io::DatasetInfo& info,
                     const std::vector<StarVerdict>& residuals) {
  const bool attitudes = info.attitudes_file.has_value() ||
                         std::any_of(residuals.begin(), residuals.end(), [](const StarVerdict& s) { return s.attitude; });
  ResidualWriter writer(path, info, attitudes);
  for (const StarVerdict& s : residuals) writer.write(s);
  writer.stage(outputs);
}

void write_residuals(const std::filesystem::path& path, const io::DatasetInfo& info,
                     const std::vector<StarVerdict>& residuals) {
  io::OutputSet outputs;
  stage_residuals(outputs, path, info, residuals);
  commit_outputs(outputs, path);
}

void commit_outputs(io::OutputSet& outputs, const std::filesystem::path& name) {
  as_input_error(name, [&] { outputs.commit_all(); });
}

EstimateResult estimate_files(const std::filesystem::path& dir, const EstimateOptions& options,
                              const std::filesystem::path& out, OutputFormat format,
                              const std::filesystem::path& residuals, const ProgressFn& progress,
                              double* read_seconds, io::DatasetInfo* info_out) {
  const auto t0 = std::chrono::steady_clock::now();
  if (progress) progress("reading " + dir.string(), -1.0);
  // All or nothing: every output is complete before any is published, the residual log first and
  // the estimate (the run's index file) last.
  io::OutputSet outputs;
  io::DatasetInfo info = io::read_dataset_info(dir);
  if (!options.calibration_in.empty()) {
    io::apply_calibration(io::read_calibration(options.calibration_in), info, options.calibration_in.string());
  }
  if (read_seconds) *read_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (info_out) *info_out = info;
  // Every output goes to its temporary as the rows come.
  std::optional<io::EstimateWriter> csv;
  std::vector<AttitudeSample> aem;
  if (format == OutputFormat::csv) {
    as_input_error(out, [&] { csv.emplace(open_output(out), io::EstimateColumns{.cov_att_offdiag = true}); });
  }
  std::optional<ResidualWriter> log;
  if (!residuals.empty()) log.emplace(residuals, info, info.attitudes_file.has_value() || !options.tracker_aem.empty());
  EstimateSink sink;
  sink.row = [&](const io::EstimateRow& r) {
    if (csv) {
      as_input_error(out, [&] { csv->write(r); });
    } else {
      aem.push_back({r.t, r.q_I_B, r.bias_B});
    }
  };
  if (log) sink.residual = [&](const StarVerdict& s) { log->write(s); };
  EstimateResult result = run_estimator_streaming(dir, info, options, sink, progress);
  if (progress) progress("writing " + out.string(), -1.0);
  if (log) log->stage(outputs);
  if (!options.calibration_out.empty()) {
    if (!result.calibration) throw std::invalid_argument("--calibration-out: no calibration was estimated (give --calibrate)");
    const io::CalibrationReport report = calibration_report(info, *result.calibration, dir.string(), options.method);
    as_input_error(options.calibration_out, [&] { io::stage_calibration(outputs, options.calibration_out, report); });
  }
  if (csv) {
    as_input_error(out, [&] { csv->stage(outputs); });
  } else {
    std::string text;
    try {
      text = io::format_aem(aem, info.epoch, aem_options(info));
    } catch (const std::invalid_argument& e) {
      throw InputError(out.string(), 0, e.what());
    }
    as_input_error(out, [&] {
      outputs.add(open_output(out)).stream().write(text.data(), static_cast<std::streamsize>(text.size()));
    });
  }
  commit_outputs(outputs, out);
  return result;
}

}  // namespace hamilton::app
