// Edges of the record that used to be handled differently by the methods: star exposures outside
// the gyro record (the MEKF dropped them uncounted, the batch refused the dataset). Every method
// must now estimate from the exposures inside, count the outside stars as rejected, and log them.
#include <hamilton/app/pipeline.hpp>
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/io/dataset.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <cstddef>
#include <random>
#include <string>
#include <vector>

#include "testing/sim_dataset.hpp"

namespace hamilton {
namespace {

io::Dataset dataset_with_stars_outside_the_gyro(std::size_t& outside_stars, double& t_before, double& t_after) {
  SimConfig cfg;
  cfg.duration = 120.0;
  const SimData d = simulate(cfg, 11u);
  io::Dataset data = dataset_of(cfg, d);
  // One exposure 2 s before the first gyro sample and one 2 s after the last: the same stars as
  // their neighbours, so only their times are wrong.
  StarExposure before = data.exposures.front();
  t_before = data.gyro.front().t - 2.0;
  before.t = t_before;
  StarExposure after = data.exposures.back();
  t_after = data.gyro.back().t + 2.0;
  after.t = t_after;
  outside_stars = before.stars.size() + after.stars.size();
  data.exposures.insert(data.exposures.begin(), before);
  data.exposures.push_back(after);
  return data;
}

TEST(PipelineEdges, StarsOutsideTheGyroRecordAreCountedAndLoggedByEveryMethod) {
  std::size_t outside = 0;
  double t_before = 0.0, t_after = 0.0;
  const io::Dataset data = dataset_with_stars_outside_the_gyro(outside, t_before, t_after);
  std::size_t total = 0;
  for (const StarExposure& e : data.exposures) total += e.stars.size();
  for (const app::Method method : {app::Method::mekf, app::Method::smoother, app::Method::batch}) {
    app::EstimateOptions o;
    o.method = method;
    o.collect_residuals = true;
    const app::EstimateResult r = app::run_estimator(data, o);
    SCOPED_TRACE(app::to_string(method));
    EXPECT_FALSE(r.rows.empty());
    // Every star is accounted for: used, or rejected (the outside ones among them).
    EXPECT_EQ(r.stars_used + r.stars_rejected, total);
    EXPECT_GE(r.stars_rejected, outside);
    std::size_t logged_before = 0, logged_after = 0;
    for (const app::StarVerdict& v : r.residuals) {
      if (v.t == t_before) logged_before += v.rejected ? 1 : 0;
      if (v.t == t_after) logged_after += v.rejected ? 1 : 0;
    }
    EXPECT_EQ(logged_before + logged_after, outside);
    // No row outside the gyro record.
    EXPECT_GE(r.rows.front().t, data.gyro.front().t);
    EXPECT_LE(r.rows.back().t, data.gyro.back().t);
    EXPECT_TRUE(r.distrust.empty());
  }
}

// rrw = 0 declares a constant bias (docs/dataset-format.md): the batch solves it as one bias block
// (the random-walk model needs rrw > 0, and bias segments mean nothing for it, so --bias-segment is
// ignored), which is the solver's constant model exactly, and the estimate of the constant bias is
// within its σ of the truth.
TEST(PipelineEdges, AConstantBiasDatasetGetsTheBatchsConstantBiasModel) {
  SimConfig cfg;
  cfg.duration = 600.0;
  cfg.rrw = 0.0;
  const SimData d = simulate(cfg, 21u);
  io::Dataset data = dataset_of(cfg, d);
  ASSERT_EQ(data.info.gyro.rrw, 0.0);

  app::EstimateOptions o;
  o.method = app::Method::batch;
  o.batch = app::program_batch_options();
  o.batch.bias_segment_seconds = 30.0;
  const app::EstimateResult r = app::run_estimator(data, o);
  ASSERT_FALSE(r.rows.empty());
  EXPECT_TRUE(r.distrust.empty());

  batch::BatchOptions constant = app::program_batch_options();
  constant.bias_model = batch::BiasModel::constant;
  const batch::BatchResult ref = batch::solve_batch(data.info.gyro, data.info.trackers, data.gyro, data.exposures, constant);
  ASSERT_EQ(r.rows.size(), ref.epochs.size());
  for (std::size_t i = 0; i < r.rows.size(); ++i) {
    ASSERT_EQ(r.rows[i].q_I_B.xyzw(), ref.epochs[i].q_I_B.xyzw()) << i;
    ASSERT_EQ(r.rows[i].bias_B, r.rows.front().bias_B) << i;
    ASSERT_EQ(r.rows[i].sigma_bias_B, r.rows.front().sigma_bias_B) << i;
  }
  // The simulator's bias is constant at bias0_B when rrw = 0.
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT(std::abs(r.rows.front().bias_B[k] - cfg.bias0_B[k]), 4.0 * r.rows.front().sigma_bias_B[k]) << k;
    EXPECT_GT(r.rows.front().sigma_bias_B[k], 0.0);
  }
}

}  // namespace
}  // namespace hamilton
