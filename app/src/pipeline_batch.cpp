// The batch method of the pipeline, in its own translation unit: only this file of the program
// sees the batch solver (and through its sources, Ceres).
#include <hamilton/app/pipeline.hpp>

#include "pipeline_internal.hpp"

#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/models.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <iterator>
#include <span>
#include <map>
#include <set>
#include <tuple>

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

// The residual of every star at the solution, with the edits marked: the solver reports what it
// left out, and this recomputes the rest with the shared measurement model. The fit test's
// statistic is accumulated on the way; the log itself is kept only when `keep`.
void collect_residuals(const io::DatasetInfo& info, std::span<const StarExposure> exposures, const batch::BatchResult& r,
                       EstimateResult& result, bool keep) {
  std::map<std::tuple<double, std::size_t, std::size_t>, const batch::EditRecord*> edited;
  for (const batch::EditRecord& e : r.edits) edited[{e.t, e.tracker, e.index}] = &e;
  std::size_t k = 0;
  std::vector<const StarExposure*> order;
  order.reserve(exposures.size());
  for (const StarExposure& e : exposures) order.push_back(&e);
  std::stable_sort(order.begin(), order.end(), [](const StarExposure* a, const StarExposure* b) { return a->t < b->t; });
  for (const StarExposure* e : order) {
    while (k + 1 < r.epochs.size() && r.epochs[k].t < e->t) ++k;
    if (r.epochs.empty() || r.epochs[k].t != e->t) continue;
    const StarTracker& tracker = info.trackers.at(e->tracker);
    for (std::size_t i = 0; i < e->stars.size(); ++i) {
      StarObservation obs = e->stars[i];
      if (!(obs.sigma > 0.0)) obs.sigma = tracker.sigma;
      StarVerdict s;
      s.t = e->t;
      s.tracker = e->tracker;
      s.index = i;
      s.star_id = obs.star_id;
      const auto it = edited.find({e->t, e->tracker, i});
      if (it != edited.end() && it->second->reason == batch::EditReason::invalid) {
        s.rejected = true;
        s.verdict = "invalid";
        if (keep) result.residuals.push_back(std::move(s));
        continue;
      }
      const StarResidual m = star_residual(r.epochs[k].q_I_B, tracker.q_B_S, obs);
      s.residual = m.y;
      s.sigma = m.sigma;
      s.nis = m.y.squaredNorm() / (m.sigma * m.sigma);
      s.rejected = it != edited.end();
      s.verdict = s.rejected ? "edited" : "accepted";
      ++result.fit.tested;
      if (s.rejected) {
        ++result.fit.rejected;
      } else {
        ++result.fit.stars;
        result.fit.chi2 += s.nis;
      }
      if (keep) result.residuals.push_back(std::move(s));
    }
  }
}

}  // namespace

EstimateResult run_batch(const io::Dataset& data, const EstimateOptions& options, const ProgressFn& progress) {
  batch::BatchOptions o = options.batch;
  // One window when the data fit in one (windows only pay off, and only differ, for longer data).
  // Exposures outside the gyro record cannot be propagated to: they are left out, counted and
  // logged (verdict "outside gyro record"), as the MEKF rejects them.
  const double t_first = data.gyro.front().t, t_last = data.gyro.back().t;
  const auto outside = [&](const StarExposure& e) { return e.t < t_first || e.t > t_last; };
  std::vector<StarExposure> inside_copy;
  std::vector<StarVerdict> outside_log;
  std::size_t outside_stars = 0;
  if (std::any_of(data.exposures.begin(), data.exposures.end(), outside)) {
    for (const StarExposure& e : data.exposures) {
      if (!outside(e)) {
        inside_copy.push_back(e);
        continue;
      }
      outside_stars += e.stars.size();
      if (!options.collect_residuals) continue;
      for (StarVerdict& v : rejected_exposure_verdicts(e, data.info, "outside gyro record")) {
        outside_log.push_back(std::move(v));
      }
    }
    if (inside_copy.empty()) throw std::invalid_argument("no star exposure lies inside the gyro record");
  }
  const std::span<const StarExposure> exposures =
      inside_copy.empty() ? std::span<const StarExposure>(data.exposures) : std::span<const StarExposure>(inside_copy);
  const double span = exposures.back().t - exposures.front().t;
  if (!(span > o.window_seconds)) o.window_seconds = 0.0;
  // rrw = 0 declares a constant bias (docs/dataset-format.md); the random-walk model needs rrw > 0.
  if (data.info.gyro.rrw == 0.0) o.bias_model = batch::BiasModel::constant;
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
      batch::solve_batch(data.info.gyro, data.info.trackers, data.gyro, exposures, o);
  EstimateResult result;
  if (options.at == OutputTimes::exposures) {
    result.rows.reserve(r.epochs.size());
    for (const batch::BatchEpoch& e : r.epochs) result.rows.push_back(make_row(e.t, e.q_I_B, e.bias_B, e.P));
  } else {
    const std::vector<batch::BatchEpoch> at_gyro = batch::batch_at_gyro(data.info.gyro, data.gyro, r);
    result.rows.reserve(at_gyro.size());
    for (const batch::BatchEpoch& e : at_gyro) result.rows.push_back(make_row(e.t, e.q_I_B, e.bias_B, e.P));
  }
  // Counted on the data, not summed over windows (their overlaps would count stars twice).
  std::set<std::tuple<double, std::size_t, std::size_t>> edited;
  for (const batch::EditRecord& e : r.edits) edited.insert({e.t, e.tracker, e.index});
  std::size_t total = 0;
  for (const StarExposure& e : exposures) total += e.stars.size();
  result.stars_rejected = edited.size() + outside_stars;
  result.stars_used = total - std::min(total, edited.size());
  collect_residuals(data.info, exposures, r, result, options.collect_residuals);
  if (!outside_log.empty()) {
    result.residuals.insert(result.residuals.end(), std::make_move_iterator(outside_log.begin()),
                            std::make_move_iterator(outside_log.end()));
    std::stable_sort(result.residuals.begin(), result.residuals.end(),
                     [](const StarVerdict& a, const StarVerdict& b) { return a.t < b.t; });
  }
  result.distrust = assess_fit(result.fit);
  if (!r.converged) result.distrust.insert(result.distrust.begin(), "the batch solve did not converge: " + r.termination);
  result.solver_summary = fmt::format(
      "{} epochs, {} stars used, {} edited; {} LM iterations in {} passes, {} window{}, star RMS {:.3f}{}", r.epochs.size(),
      result.stars_used, result.stars_rejected, r.iterations, r.passes, r.windows, r.windows == 1 ? "" : "s", r.star_rms,
      r.converged ? "" : fmt::format(" (NOT CONVERGED: {})", r.termination));
  return result;
}

}  // namespace hamilton::app
