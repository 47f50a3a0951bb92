#include <hamilton/app/pipeline.hpp>

#include <hamilton/estimation/chi_square.hpp>

#include <string>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace hamilton::app {

namespace {

std::string measurement_count(const FitCheck& fit) {
  if (fit.attitudes == 0) return fmt::format("{} stars", fit.stars);
  if (fit.stars == 0) return fmt::format("{} tracker attitudes", fit.attitudes);
  return fmt::format("{} stars and {} tracker attitudes", fit.stars, fit.attitudes);
}

}  // namespace

std::vector<std::string> assess_fit(FitCheck& fit) {
  std::vector<std::string> reasons;
  const std::size_t dof = 2 * fit.stars + 3 * fit.attitudes;
  fit.normalized_rms = dof > 0 ? std::sqrt(fit.chi2 / static_cast<double>(dof)) : 0.0;
  // Above ~40 degrees of freedom the χ² quantile at 1 − 1e-6 is below kFitRmsLimit² · dof, so the
  // quantile is needed only for small counts; 1000 keeps its evaluation in its measured accuracy.
  double limit_ratio = kFitRmsLimit * kFitRmsLimit;
  if (dof > 0 && dof <= 1000) {
    limit_ratio = std::max(limit_ratio, chi_square_quantile(1.0 - kFitFalseAlarm, static_cast<int>(dof)) /
                                            static_cast<double>(dof));
  }
  fit.limit_rms = std::sqrt(limit_ratio);
  if (fit.stars == 0 && fit.attitudes == 0) {
    reasons.emplace_back(fmt::format("no measurement was accepted ({} tested, all rejected)", fit.tested));
  } else if (!(fit.normalized_rms <= fit.limit_rms)) {
    reasons.emplace_back(fmt::format(
        "the residuals do not fit the model: normalized residual RMS {:.3g} over {} (limit {:.3g}; the "
        "measurements' sigma or the gyro noise in dataset.json are too small, or a sensor is faulty)",
        fit.normalized_rms, measurement_count(fit), fit.limit_rms));
  }
  if (fit.tested > 0 &&
      static_cast<double>(fit.rejected) > kMaxRejectedFraction * static_cast<double>(fit.tested)) {
    reasons.emplace_back(fmt::format("{} of {} tested measurements ({:.1f} %) were rejected (limit {:.0f} %)", fit.rejected,
                                     fit.tested, 100.0 * static_cast<double>(fit.rejected) / static_cast<double>(fit.tested),
                                     100.0 * kMaxRejectedFraction));
  }
  return reasons;
}

}  // namespace hamilton::app
