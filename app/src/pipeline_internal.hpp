// Private to the pipeline (app/src): what pipeline.cpp and pipeline_batch.cpp share.
#pragma once

#include <hamilton/app/pipeline.hpp>

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace hamilton::app {

/// One output row from an estimate and its covariance of [δθ; δb] (body frame; rad, rad/s): the
/// 1σ of each and the attitude off-diagonal covariances. The same for every method.
io::EstimateRow make_row(double t, const Quaternion& q_I_B, const Eigen::Vector3d& bias_B, const Matrix6d& P);

/// The inputs of one run: the gyro record, the star exposures and the tracker attitudes, each in
/// time order, each of which can be read more than once (the smoother reads the gyro a second time
/// for its rows at gyro times; the batch reads them twice: to find the record's extent and its
/// faults, then window by window). A dataset without stars or without attitudes has a source that
/// returns nothing.
struct FilterInputs {
  using GyroSource = std::function<bool(GyroSample&)>;
  using ExposureSource = std::function<bool(StarExposure&)>;
  using AttitudeSource = std::function<bool(TrackerAttitude&)>;
  std::function<GyroSource()> open_gyro;
  std::function<ExposureSource()> open_exposures;
  std::function<AttitudeSource()> open_attitudes;
  std::size_t gyro_count = 0;  // for the progress fraction; 0 = unknown
};

/// in.open_attitudes(), or a source that returns nothing when the inputs have none.
inline FilterInputs::AttitudeSource open_attitudes(const FilterInputs& in) {
  if (in.open_attitudes) return in.open_attitudes();
  return [](TrackerAttitude&) { return false; };
}

/// The error for a record with neither star exposures nor tracker attitudes.
inline constexpr const char* kNoMeasurements = "the dataset has no measurements (no star exposures, no tracker attitudes)";

/// The fault monitor's settings for a dataset: options.faults with the dataset's sensors.
FaultMonitorParameters monitor_parameters(const io::DatasetInfo& info, const EstimateOptions& options);

/// The residual-log entries of an exposure left out as a whole (by the fault monitor, or outside
/// the gyro record): every star rejected with `verdict`, σ its own or its tracker's.
std::vector<StarVerdict> rejected_exposure_verdicts(const StarExposure& exposure, const io::DatasetInfo& info,
                                                   const std::string& verdict);
/// The same for an exposure the fault monitor excluded: verdict "fault: KIND".
std::vector<StarVerdict> excluded_verdicts(const StarExposure& exposure, FaultKind reason, const io::DatasetInfo& info);

/// The faults into the result: stars_rejected, the summary, and the distrust when a fault made
/// part of the record untrustworthy.
void report_faults(EstimateResult& result, std::vector<FaultEvent> faults, std::size_t stars_excluded);

/// What the batch's first pass over the record learns (its extent, and what the fault monitor
/// repaired or excluded); defined in pipeline_batch.cpp.
struct RecordScan;

/// One screening pass over the inputs, as run_batch's first: whether the fault monitor would leave
/// the record exactly as it is (no repair, no exclusion, no fault; true without fault detection),
/// and the pass itself, which a batch on the same inputs and options can reuse instead of
/// repeating it.
struct Screening {
  bool changes_nothing = true;
  std::shared_ptr<const RecordScan> scan;  // null without fault detection
};
Screening screen_record(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                        const ProgressFn& progress);

/// The batch method (pipeline_batch.cpp, the only unit of the program that uses the batch solver),
/// window by window from `in` to `sink` (docs/estimators.md, "Memory"). `scan`, when given, is
/// screen_record's pass over the same inputs with the same options, used instead of a new one.
EstimateResult run_batch(const io::DatasetInfo& info, const FilterInputs& in, const EstimateOptions& options,
                         const EstimateSink& sink, const ProgressFn& progress,
                         const std::shared_ptr<const RecordScan>& scan = nullptr);

}  // namespace hamilton::app
