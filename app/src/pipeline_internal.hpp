// Private to the pipeline (app/src): what pipeline.cpp and pipeline_batch.cpp share.
#pragma once

#include <hamilton/app/pipeline.hpp>

namespace hamilton::app {

/// One output row from an estimate and its covariance of [δθ; δb] (body frame; rad, rad/s): the
/// 1σ of each and the attitude off-diagonal covariances. The same for every method.
io::EstimateRow make_row(double t, const Quaternion& q_I_B, const Eigen::Vector3d& bias_B, const Matrix6d& P);

/// The batch method (pipeline_batch.cpp, the only unit of the program that uses the batch solver).
EstimateResult run_batch(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress);

}  // namespace hamilton::app
