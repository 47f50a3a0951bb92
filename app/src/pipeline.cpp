#include <hamilton/app/pipeline.hpp>

#include "pipeline_internal.hpp"

#include <hamilton/io/aem.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/estimation/smoother.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <iterator>
#include <initializer_list>
#include <string>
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
  o.window_seconds = 21600.0;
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

// Appends a row, letting a later estimate at the same time replace the earlier one (the MEKF emits
// the propagated state at a gyro time before the update at that time).
void push_row(std::vector<io::EstimateRow>& rows, io::EstimateRow row) {
  if (!rows.empty() && rows.back().t == row.t) {
    rows.back() = std::move(row);
  } else {
    rows.push_back(std::move(row));
  }
}

bool is_rejection(Verdict v) { return v != Verdict::accepted && v != Verdict::used_for_initialization; }

// Runs the MEKF over the dataset in time order. `on_epochs` receives the epochs as they are drained
// (bounded memory for long records).
template <typename OnEpochs>
void run_mekf(const io::Dataset& data, const MekfParameters& params, const ProgressFn& progress, OnEpochs&& on_epochs) {
  Mekf filter(params);
  const std::vector<GyroSample>& gyro = data.gyro;
  const std::vector<StarExposure>& exposures = data.exposures;
  std::size_t next = 0;
  const std::size_t report_every = 4096;
  for (std::size_t k = 0; k < gyro.size(); ++k) {
    // A measurement waits in the filter for the gyro sample whose interval contains it.
    while (next < exposures.size() && exposures[next].t <= gyro[k].t) filter.add_exposure(exposures[next++]);
    filter.add_gyro(gyro[k]);
    if (k % report_every == 0) {
      on_epochs(filter.take_epochs());
      if (progress) progress("filtering", static_cast<double>(k) / static_cast<double>(gyro.size()));
    }
  }
  while (next < exposures.size()) filter.add_exposure(exposures[next++]);
  filter.finish();
  on_epochs(filter.take_epochs());
  if (progress) progress("filtering", 1.0);
}

void collect_records(const MekfEpoch& e, const io::DatasetInfo& info, EstimateResult& result, bool keep) {
  for (const MeasurementRecord& m : e.records) {
    if (m.kind != MeasurementKind::star) continue;
    const bool rejected = is_rejection(m.verdict);
    ++(rejected ? result.stars_rejected : result.stars_used);
    if (!keep) continue;
    StarVerdict s;
    s.t = m.t;
    s.tracker = m.tracker;
    s.index = m.index;
    s.star_id = m.star_id;
    s.residual = m.residual.head<2>();
    s.sigma = m.sigma;
    s.nis = m.nis;
    s.rejected = rejected;
    s.verdict = to_string(m.verdict);
    result.residuals.push_back(std::move(s));
  }
  (void)info;
}

EstimateResult run_filter_or_smoother(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress) {
  EstimateResult result;
  MekfParameters params = mekf_parameters(data.info, options.mekf);
  const bool smoother = options.method == Method::smoother;
  params.output_gyro_samples = !smoother && options.at == OutputTimes::gyro;
  RtsSmoother rts(params.gyro);
  std::size_t measurement_epochs = 0;
  run_mekf(data, params, progress, [&](std::vector<MekfEpoch> epochs) {
    for (const MekfEpoch& e : epochs) {
      if (e.kind == MekfEpoch::Kind::measurement) {
        ++measurement_epochs;
        // The first initialization is not a re-initialization.
        if (e.reinitialized && measurement_epochs > 1) ++result.reinitializations;
        collect_records(e, data.info, result, options.collect_residuals);
      }
      if (smoother) {
        rts.add(e);
        continue;
      }
      const bool wanted = options.at == OutputTimes::exposures ? e.kind == MekfEpoch::Kind::measurement
                                                                : true;
      // With --at gyro a measurement epoch between two gyro samples is not an output time, but one
      // at a gyro time replaces that time's propagated row.
      if (!wanted) continue;
      if (options.at == OutputTimes::gyro && e.kind == MekfEpoch::Kind::measurement &&
          (result.rows.empty() || result.rows.back().t != e.t)) {
        continue;
      }
      push_row(result.rows, make_row(e.t, e.q_I_B, e.bias_B, e.P));
    }
  });
  if (measurement_epochs == 0 || (smoother ? rts.size() == 0 : result.rows.empty())) {
    throw std::invalid_argument(
        "no star exposure could initialize the filter (need an exposure with at least two usable, "
        "non-collinear stars inside the gyro record)");
  }
  if (smoother) {
    if (progress) progress("smoothing", 0.0);
    const std::vector<SmoothedEpoch> smoothed = rts.smooth();
    if (options.at == OutputTimes::exposures) {
      result.rows.reserve(smoothed.size());
      for (const SmoothedEpoch& s : smoothed) push_row(result.rows, make_row(s.t, s.q_I_B, s.bias_B, s.P));
    } else {
      const std::vector<SmoothedEpoch> at_gyro = rts.smooth_at(data.gyro, smoothed);
      result.rows.reserve(at_gyro.size());
      for (const SmoothedEpoch& s : at_gyro) push_row(result.rows, make_row(s.t, s.q_I_B, s.bias_B, s.P));
    }
    if (progress) progress("smoothing", 1.0);
  }
  result.solver_summary = fmt::format("{} measurement epochs, {} stars used, {} rejected, {} re-initializations",
                                      measurement_epochs, result.stars_used, result.stars_rejected,
                                      result.reinitializations);
  return result;
}

}  // namespace

ScreenedDataset screen_dataset(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress) {
  FaultMonitorParameters p = options.faults;
  p.gyro = data.info.gyro;
  p.trackers = data.info.trackers;
  p.default_bias_sigma = options.mekf.default_bias_sigma;
  FaultMonitor monitor(p);
  ScreenedDataset s;
  s.data.info = data.info;
  s.data.gyro.reserve(data.gyro.size());
  s.data.exposures.reserve(data.exposures.size());
  const auto drain = [&] {
    for (ScreenedItem& item : monitor.take_output()) {
      if (item.kind == ScreenedItem::Kind::gyro) {
        s.data.gyro.push_back(item.gyro);
        continue;
      }
      if (!item.excluded) {
        s.data.exposures.push_back(std::move(item.exposure));
        continue;
      }
      const StarExposure& e = item.exposure;
      const double default_sigma = e.tracker < data.info.trackers.size() ? data.info.trackers[e.tracker].sigma : 0.0;
      for (std::size_t i = 0; i < e.stars.size(); ++i) {
        ++s.stars_excluded;
        if (!options.collect_residuals) continue;
        StarVerdict v;
        v.t = e.t;
        v.tracker = e.tracker;
        v.index = i;
        v.star_id = e.stars[i].star_id;
        v.sigma = e.stars[i].sigma > 0.0 ? e.stars[i].sigma : default_sigma;
        v.rejected = true;
        v.verdict = fmt::format("fault: {}", to_string(item.reason));
        s.excluded.push_back(std::move(v));
      }
    }
  };
  // The order the MEKF needs (and run_mekf uses): each exposure before the gyro sample covering it.
  std::size_t next = 0;
  for (std::size_t k = 0; k < data.gyro.size(); ++k) {
    while (next < data.exposures.size() && data.exposures[next].t <= data.gyro[k].t) monitor.add_exposure(data.exposures[next++]);
    monitor.add_gyro(data.gyro[k]);
    if (k % 4096 == 0) {
      drain();
      if (progress) progress("screening for sensor faults", static_cast<double>(k) / static_cast<double>(data.gyro.size()));
    }
  }
  while (next < data.exposures.size()) monitor.add_exposure(data.exposures[next++]);
  monitor.finish();
  drain();
  s.faults = monitor.events();
  return s;
}

EstimateResult run_estimator(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress) {
  if (data.gyro.size() < 2) throw std::invalid_argument("the gyro record has fewer than two samples");
  if (data.exposures.empty()) throw std::invalid_argument("the dataset has no star exposures");
  const auto start = std::chrono::steady_clock::now();
  if (!options.fault_detection) {
    EstimateResult result = options.method == Method::batch ? run_batch(data, options, progress)
                                                            : run_filter_or_smoother(data, options, progress);
    result.estimate_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return result;
  }
  ScreenedDataset screened = screen_dataset(data, options, progress);
  if (screened.data.exposures.empty()) {
    throw std::invalid_argument(fmt::format("every star exposure was excluded as faulty ({} fault events)",
                                            screened.faults.size()));
  }
  EstimateResult result = options.method == Method::batch ? run_batch(screened.data, options, progress)
                                                          : run_filter_or_smoother(screened.data, options, progress);
  result.faults = std::move(screened.faults);
  result.stars_rejected += screened.stars_excluded;
  if (options.collect_residuals && !screened.excluded.empty()) {
    result.residuals.insert(result.residuals.end(), std::make_move_iterator(screened.excluded.begin()),
                            std::make_move_iterator(screened.excluded.end()));
    std::stable_sort(result.residuals.begin(), result.residuals.end(),
                     [](const StarVerdict& a, const StarVerdict& b) { return a.t < b.t; });
  }
  if (!result.faults.empty()) {
    result.solver_summary += fmt::format("; {} sensor fault event{}, {} stars excluded as faulty{}", result.faults.size(),
                                         result.faults.size() == 1 ? "" : "s", screened.stars_excluded,
                                         result.untrustworthy_because_of_faults() ? " (estimate NOT trustworthy)" : "");
  }
  result.estimate_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

void write_estimate(const std::filesystem::path& path, const io::DatasetInfo& info, const EstimateResult& result,
                    OutputFormat format) {
  if (format == OutputFormat::aem) {
    std::vector<AttitudeSample> samples;
    samples.reserve(result.rows.size());
    for (const io::EstimateRow& r : result.rows) samples.push_back({r.t, r.q_I_B, r.bias_B});
    io::AemWriteOptions o;
    o.inertial_frame = info.reference_frame;
    o.header_comments = {"hamilton estimate of q_I_B (REF_FRAME_A = inertial, REF_FRAME_B = body)"};
    try {
      io::write_aem_file(path, samples, info.epoch, o);
    } catch (const std::invalid_argument& e) {
      throw InputError(path.string(), 0, e.what());
    }
    return;
  }
  try {
    io::EstimateWriter writer(path, {.cov_att_offdiag = true});
    for (const io::EstimateRow& r : result.rows) writer.write(r);
    writer.commit();
  } catch (const std::system_error& e) {
    throw InputError(path.string(), 0, e.what());
  }
}

void write_residuals(const std::filesystem::path& path, const io::DatasetInfo& info,
                     const std::vector<StarVerdict>& residuals) {
  try {
    io::AtomicFile file(path);
    std::ostream& out = file.stream();
    out << "t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict\n";
    std::string line;
    for (const StarVerdict& s : residuals) {
      line.clear();
      const std::string& tracker = s.tracker < info.trackers.size() ? info.trackers[s.tracker].id : "?";
      fmt::format_to(std::back_inserter(line), "{},{},{},{},{},{},{},{},{},{}\n", s.t, tracker, s.index, s.star_id,
                     s.residual.x(), s.residual.y(), s.sigma, s.nis, s.rejected ? 1 : 0, s.verdict);
      out << line;
    }
    file.commit();
  } catch (const std::system_error& e) {
    throw InputError(path.string(), 0, e.what());
  }
}

}  // namespace hamilton::app
