// hamilton — the plots of `hamilton evaluate --plot DIR`: one estimator run judged against truth.
//
// Units on the plots: attitude in arcseconds, bias in degrees per hour, time in seconds since the
// dataset epoch. Errors follow evaluate.hpp: δθ = boxminus(q_true, q_est) (body frame), and the
// true bias is b_est + (b_true − b_est) at each compared estimate time.
#pragma once

#include <hamilton/evaluation/evaluate.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <filesystem>
#include <iosfwd>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace hamilton::io::csv {
class Reader;
}

namespace hamilton::cli {

/// One row of the residual log of app::write_residuals.
struct ResidualRecord {
  double t = 0.0;                                      ///< [s]
  std::string tracker;                                 ///< tracker id
  std::size_t index = 0;                               ///< star index within its exposure
  std::string star_id;                                 ///< may be empty
  Eigen::Vector2d residual = Eigen::Vector2d::Zero();  ///< tangent-plane residual [rad]
  double sigma = 0.0;                                  ///< 1σ per axis [rad], > 0
  double nis = 0.0;                                    ///< normalized innovation squared, ≥ 0
  bool rejected = false;
  std::string verdict;                                 ///< "accepted", "star gate", "edited", …
};

/// Streams a residual CSV: header exactly `t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,
/// verdict`, in the project's CSV dialect (csv.hpp). Rules: t finite and non-decreasing; tracker
/// and verdict non-empty text; index a non-negative integer; star_id text, may be empty; res_x,
/// res_y finite; sigma > 0; nis ≥ 0; rejected 0 or 1. Every problem is a hamilton::InputError
/// "FILE:LINE: message". A header without rows is valid (no star was processed).
class ResidualReader {
 public:
  explicit ResidualReader(const std::filesystem::path& file);
  ResidualReader(std::istream& in, std::string file_name);
  ResidualReader(ResidualReader&&) noexcept;
  ResidualReader& operator=(ResidualReader&&) noexcept;
  ~ResidualReader();
  bool next(ResidualRecord& out);
  /// Line of the last row returned.
  std::size_t line() const;

 private:
  void init();
  std::unique_ptr<io::csv::Reader> csv_;
  double last_t_ = 0.0;
  bool have_row_ = false;
};

/// What write_evaluation_plots did.
struct EvaluationPlots {
  std::vector<std::filesystem::path> files;  ///< written, in the order below
  std::vector<std::string> skipped;          ///< one line per plot not written, with the reason
  evaluation::EvaluationSummary summary;                 ///< of the evaluate_estimate run behind the plots
};

/// Writes into `out_dir` (which must exist):
///   NAME-attitude-error.svg  δθ per axis (3 panels) [arcsec] with the ±3σ band of the estimate;
///   NAME-bias.svg            estimated and true bias per axis [deg/h] with the estimate's ±3σ band
///                            (skipped when the truth has no bias);
///   NAME-residuals.svg       star residuals x and y [arcsec] (not normalized), accepted as dots,
///                            rejected as red crosses (skipped without `residuals_csv`);
///   NAME-nees.svg            attitude NEES per sample (3 dof) and its centered moving average, with
///                            the χ²(3) 95% band [0.2158, 9.348] of a single sample and the 95%
///                            interval of a window's mean (mean_nees_interval).
/// Runs evaluate_estimate(truth_csv, estimate_csv). Errors: InputError for bad input files,
/// std::system_error when a plot cannot be written (files already written stay).
EvaluationPlots write_evaluation_plots(const std::filesystem::path& out_dir, const std::string& name,
                                       const std::filesystem::path& truth_csv,
                                       const std::filesystem::path& estimate_csv,
                                       const std::optional<std::filesystem::path>& residuals_csv);

/// Width of the NEES moving-average window for `samples` samples: about 1/50 of them, odd, ≥ 1.
std::size_t nees_window(std::size_t samples);

}  // namespace hamilton::cli
