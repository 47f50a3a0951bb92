// The batch method of the pipeline, in its own translation unit: only this file of the program
// sees the batch solver (and through its sources, Ceres).
#include <hamilton/app/pipeline.hpp>

#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/models.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <map>
#include <set>
#include <tuple>

namespace hamilton::app {

namespace {

io::EstimateRow to_row(const batch::BatchEpoch& e) {
  io::EstimateRow r;
  r.t = e.t;
  r.q_I_B = e.q_I_B;
  r.bias_B = e.bias_B;
  for (int i = 0; i < 3; ++i) {
    r.sigma_att[i] = std::sqrt(std::max(e.P(i, i), 0.0));
    r.sigma_bias_B[i] = std::sqrt(std::max(e.P(3 + i, 3 + i), 0.0));
  }
  r.cov_att_offdiag = Eigen::Vector3d(e.P(0, 1), e.P(0, 2), e.P(1, 2));
  return r;
}

batch::Loss to_batch(Loss loss) {
  switch (loss) {
    case Loss::none: return batch::Loss::none;
    case Loss::huber: return batch::Loss::huber;
    case Loss::cauchy: return batch::Loss::cauchy;
  }
  return batch::Loss::none;
}

const char* stage_name(batch::BatchProgress::Stage s) {
  switch (s) {
    case batch::BatchProgress::Stage::initialization: return "batch: initializing (MEKF pass)";
    case batch::BatchProgress::Stage::solve: return "batch: solving";
    case batch::BatchProgress::Stage::covariance: return "batch: covariance";
    case batch::BatchProgress::Stage::done: return "batch: done";
  }
  return "batch";
}

// The residual of every star at the solution, with the edits marked: the solver reports what it
// left out, and this recomputes the rest with the shared measurement model.
void collect_residuals(const io::Dataset& data, const batch::BatchResult& r, EstimateResult& result) {
  std::map<std::tuple<double, std::size_t, std::size_t>, const batch::EditRecord*> edited;
  for (const batch::EditRecord& e : r.edits) edited[{e.t, e.tracker, e.index}] = &e;
  std::size_t k = 0;
  std::vector<const StarExposure*> order;
  order.reserve(data.exposures.size());
  for (const StarExposure& e : data.exposures) order.push_back(&e);
  std::stable_sort(order.begin(), order.end(), [](const StarExposure* a, const StarExposure* b) { return a->t < b->t; });
  for (const StarExposure* e : order) {
    while (k + 1 < r.epochs.size() && r.epochs[k].t < e->t) ++k;
    if (r.epochs.empty() || r.epochs[k].t != e->t) continue;
    const StarTracker& tracker = data.info.trackers.at(e->tracker);
    for (std::size_t i = 0; i < e->stars.size(); ++i) {
      StarObservation obs = e->stars[i];
      if (!(obs.sigma > 0.0)) obs.sigma = tracker.sigma;
      StarResidual s;
      s.t = e->t;
      s.tracker = e->tracker;
      s.index = i;
      s.star_id = obs.star_id;
      const auto it = edited.find({e->t, e->tracker, i});
      if (it != edited.end() && it->second->reason == batch::EditReason::invalid) {
        s.rejected = true;
        s.verdict = "invalid";
        result.residuals.push_back(std::move(s));
        continue;
      }
      const hamilton::StarResidual m = star_residual(r.epochs[k].q_I_B, tracker.q_B_S, obs);
      s.residual = m.y;
      s.sigma = m.sigma;
      s.nis = m.y.squaredNorm() / (m.sigma * m.sigma);
      s.rejected = it != edited.end();
      s.verdict = s.rejected ? "edited" : "accepted";
      result.residuals.push_back(std::move(s));
    }
  }
}

}  // namespace

EstimateResult run_batch(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress) {
  batch::BatchOptions o;
  o.loss = to_batch(options.loss);
  o.loss_scale = options.loss_scale;
  o.edit_sigma = options.edit_sigma;
  // One window when the data fit in one (windows only pay off, and only differ, for longer data).
  const double span = data.exposures.empty() ? 0.0 : data.exposures.back().t - data.exposures.front().t;
  o.window_seconds = span > options.window_seconds ? options.window_seconds : 0.0;
  o.window_overlap_seconds = options.window_overlap_seconds;
  o.bias_segment_seconds = options.bias_segment_seconds;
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
  const batch::BatchResult r =
      batch::solve_batch(data.info.gyro, data.info.trackers, data.gyro, data.exposures, o);
  EstimateResult result;
  if (options.at == OutputTimes::exposures) {
    result.rows.reserve(r.epochs.size());
    for (const batch::BatchEpoch& e : r.epochs) result.rows.push_back(to_row(e));
  } else {
    const std::vector<batch::BatchEpoch> at_gyro = batch::batch_at_gyro(data.info.gyro, data.gyro, r);
    result.rows.reserve(at_gyro.size());
    for (const batch::BatchEpoch& e : at_gyro) result.rows.push_back(to_row(e));
  }
  // Counted on the data, not summed over windows (their overlaps would count stars twice).
  std::set<std::tuple<double, std::size_t, std::size_t>> edited;
  for (const batch::EditRecord& e : r.edits) edited.insert({e.t, e.tracker, e.index});
  std::size_t total = 0;
  for (const StarExposure& e : data.exposures) total += e.stars.size();
  result.stars_rejected = edited.size();
  result.stars_used = total - std::min(total, edited.size());
  if (options.collect_residuals) collect_residuals(data, r, result);
  result.solver_summary = fmt::format(
      "{} epochs, {} stars used, {} edited; {} LM iterations in {} passes, {} window{}, star RMS {:.3f}{}", r.epochs.size(),
      result.stars_used, result.stars_rejected, r.iterations, r.passes, r.windows, r.windows == 1 ? "" : "s", r.star_rms,
      r.converged ? "" : fmt::format(" (NOT CONVERGED: {})", r.termination));
  return result;
}

}  // namespace hamilton::app
