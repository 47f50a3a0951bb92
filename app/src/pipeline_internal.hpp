// Private to the pipeline (app/src): what pipeline.cpp and pipeline_batch.cpp share.
#pragma once

#include <hamilton/app/pipeline.hpp>

namespace hamilton::app {

/// One output row from an estimate and its covariance of [δθ; δb] (body frame; rad, rad/s): the
/// 1σ of each and the attitude off-diagonal covariances. The same for every method.
io::EstimateRow make_row(double t, const Quaternion& q_I_B, const Eigen::Vector3d& bias_B, const Matrix6d& P);

/// A dataset after the fault monitor (docs/faults.md): the gyro samples (spikes repaired) and the
/// exposures it let through, the faults, and the stars of the excluded exposures (as residual-log
/// verdicts "fault: KIND", when options.collect_residuals).
struct ScreenedDataset {
  io::Dataset data;
  std::vector<FaultEvent> faults;
  std::vector<StarVerdict> excluded;
  std::size_t stars_excluded = 0;
};
ScreenedDataset screen_dataset(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress);

/// The residual-log entries of an exposure left out as a whole (by the fault monitor, or outside
/// the gyro record): every star rejected with `verdict`, σ its own or its tracker's.
std::vector<StarVerdict> rejected_exposure_verdicts(const StarExposure& exposure, const io::DatasetInfo& info,
                                                   const std::string& verdict);

/// The batch method (pipeline_batch.cpp, the only unit of the program that uses the batch solver).
EstimateResult run_batch(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress);

}  // namespace hamilton::app
