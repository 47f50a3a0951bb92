#include <hamilton/app/report.hpp>
#include <hamilton/internal/text.hpp>

#include <hamilton/app/plots.hpp>

#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/evaluation/evaluate.hpp>

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <utility>

namespace hamilton::cli {

namespace {

constexpr double kArcsecPerRad = 180.0 / M_PI * 3600.0;
constexpr double kDegPerHourPerRadPerSec = 180.0 / M_PI * 3600.0;

// χ²(3) quantiles at 0.025 and 0.975: where one sample of a consistent 3-dof NEES falls 95% of
// the time.
constexpr double kChi2Dof3Low = 0.2158;
constexpr double kChi2Dof3High = 9.348;

const char* const kAxisName[3] = {"x", "y", "z"};
const char* const kAxisColor[3] = {"#d62728", "#2ca02c", "#1f77b4"};

const std::vector<std::string> kResidualColumns = {"t",     "tracker", "index", "star_id",  "res_x",
                                                   "res_y", "sigma",   "nis",   "rejected", "verdict"};

// Centered moving average; near the ends the window is truncated to the samples that exist, so
// every output is the mean of real samples.
std::vector<double> moving_average(const std::vector<double>& v, std::size_t window) {
  std::vector<double> prefix(v.size() + 1, 0.0);
  for (std::size_t i = 0; i < v.size(); ++i) prefix[i + 1] = prefix[i] + v[i];
  std::vector<double> out(v.size());
  const std::size_t half = window / 2;
  for (std::size_t i = 0; i < v.size(); ++i) {
    const std::size_t a = i >= half ? i - half : 0;
    const std::size_t b = std::min(v.size(), i + half + 1);
    out[i] = (prefix[b] - prefix[a]) / static_cast<double>(b - a);
  }
  return out;
}

// Three panels (x, y, z) over t, each with an empty band and an empty line in the axis colour,
// labelled "<quantity><axis> [<unit>]".
Figure per_axis_figure(std::string title, const char* quantity, const char* unit, const char* band_label,
                       const char* line_label, double line_width) {
  Figure fig;
  fig.title = std::move(title);
  fig.x_label = "t [s]";
  fig.panels.resize(3);
  for (int i = 0; i < 3; ++i) {
    Panel& p = fig.panels[static_cast<std::size_t>(i)];
    p.y_label = fmt::format("{}{} [{}]", quantity, kAxisName[i], unit);
    p.bands.push_back({.label = band_label, .x = {}, .low = {}, .high = {}, .color = kAxisColor[i], .opacity = 0.2});
    p.lines.push_back(
        {.label = line_label, .x = {}, .y = {}, .color = kAxisColor[i], .width = line_width, .dashed = false});
  }
  return fig;
}

}  // namespace

// ---------------------------------------------------------------------------------------------

ResidualReader::ResidualReader(const std::filesystem::path& file)
    : csv_(std::make_unique<io::csv::Reader>(io::csv::Reader::open(file))) {
  init();
}

ResidualReader::ResidualReader(std::istream& in, std::string file_name)
    : csv_(std::make_unique<io::csv::Reader>(in, std::move(file_name))) {
  init();
}

ResidualReader::ResidualReader(ResidualReader&&) noexcept = default;
ResidualReader& ResidualReader::operator=(ResidualReader&&) noexcept = default;
ResidualReader::~ResidualReader() = default;

void ResidualReader::init() {
  csv_->read_header({.required = kResidualColumns, .optional = {}, .allow_extra = false, .may_be_empty = {"star_id"}});
}

std::size_t ResidualReader::line() const { return csv_->line(); }

bool ResidualReader::next(ResidualRecord& out) {
  io::csv::Reader& r = *csv_;
  if (!r.next()) return false;
  out.t = r.number(0);
  if (have_row_ && out.t < last_t_) {
    r.fail(0, fmt::format("time goes backwards ({} after {})", out.t, last_t_));
  }
  out.tracker = std::string(r.text(1));
  const double index = r.number(2);
  // 2^53: beyond it a double no longer holds every integer.
  if (index < 0 || index != std::floor(index) || index > 9007199254740992.0) {
    r.fail(2, "must be a non-negative integer");
  }
  out.index = static_cast<std::size_t>(index);
  out.star_id = r.field(3).empty() ? std::string() : std::string(r.text(3));
  out.residual = Eigen::Vector2d(r.number(4), r.number(5));
  out.sigma = r.number(6);
  if (!(out.sigma > 0)) r.fail(6, "must be > 0");
  out.nis = r.number(7);
  if (out.nis < 0) r.fail(7, "must be >= 0");
  const std::string_view rejected = r.field(8);
  if (rejected != "0" && rejected != "1") r.fail(8, "must be 0 or 1, not " + internal::quote(rejected));
  out.rejected = rejected == "1";
  out.verdict = std::string(r.text(9));
  last_t_ = out.t;
  have_row_ = true;
  return true;
}

// ---------------------------------------------------------------------------------------------

std::size_t nees_window(std::size_t samples) {
  const std::size_t w = std::max<std::size_t>(1, samples / 50);
  return w % 2 == 1 ? w : w + 1;
}

EvaluationPlots write_evaluation_plots(const std::filesystem::path& out_dir, const std::string& name,
                                       const std::filesystem::path& truth_csv,
                                       const std::filesystem::path& estimate_csv,
                                       const std::optional<std::filesystem::path>& residuals_csv) {
  EvaluationPlots result;

  // The attitude error figure is filled while evaluating; the rest is kept per point for the
  // figures that need the estimate file again.
  Figure att = per_axis_figure("Attitude error of " + name + " against truth, with the estimate's ±3σ", "δθ",
                               "arcsec", "±3σ (estimate)", "δθ = q_true ⊟ q_est", 1.0);
  std::vector<double> t_points, nees;
  std::vector<Eigen::Vector3d> bias_error;
  bool all_have_bias = true;
  result.summary = evaluation::evaluate_estimate(truth_csv, estimate_csv, [&](const evaluation::EvaluationPoint& e) {
    t_points.push_back(e.t);
    nees.push_back(e.nees_att);
    for (std::size_t i = 0; i < 3; ++i) {
      Band& b = att.panels[i].bands[0];
      LineSeries& l = att.panels[i].lines[0];
      const double three_sigma = 3.0 * e.sigma_att[static_cast<Eigen::Index>(i)] * kArcsecPerRad;
      b.x.push_back(e.t);
      b.low.push_back(-three_sigma);
      b.high.push_back(three_sigma);
      l.x.push_back(e.t);
      l.y.push_back(e.dtheta_B[static_cast<Eigen::Index>(i)] * kArcsecPerRad);
    }
    if (e.bias_error_B) {
      bias_error.push_back(*e.bias_error_B);
    } else {
      all_have_bias = false;
    }
  });
  const std::filesystem::path att_file = out_dir / (name + "-attitude-error.svg");
  write_svg(att_file, att);
  result.files.push_back(att_file);
  att = Figure{};  // its series can be as long as the run

  // Bias: the estimate over every row of the file, the truth where it was compared.
  if (all_have_bias && bias_error.size() == t_points.size()) {
    Figure fig = per_axis_figure("Gyro bias of " + name + ": estimate (±3σ) and truth", "b", "deg/h", "estimate ±3σ",
                                 "estimate", 1.2);
    for (Panel& p : fig.panels) {
      p.lines.push_back({.label = "truth", .x = {}, .y = {}, .color = "#000000", .width = 1.0, .dashed = true});
    }
    io::EstimateReader est(estimate_csv);
    io::EstimateRow row;
    std::size_t j = 0;
    while (est.next(row)) {
      for (std::size_t i = 0; i < 3; ++i) {
        const auto a = static_cast<Eigen::Index>(i);
        const double b = row.bias_B[a] * kDegPerHourPerRadPerSec;
        const double s3 = 3.0 * row.sigma_bias_B[a] * kDegPerHourPerRadPerSec;
        Panel& p = fig.panels[i];
        p.bands[0].x.push_back(row.t);
        p.bands[0].low.push_back(b - s3);
        p.bands[0].high.push_back(b + s3);
        p.lines[0].x.push_back(row.t);
        p.lines[0].y.push_back(b);
        // Compared points are a subsequence of the rows, in the same (strictly increasing) order.
        if (j < t_points.size() && t_points[j] == row.t) {
          p.lines[1].x.push_back(row.t);
          p.lines[1].y.push_back((row.bias_B[a] + bias_error[j][a]) * kDegPerHourPerRadPerSec);
        }
      }
      if (j < t_points.size() && t_points[j] == row.t) ++j;
    }
    const std::filesystem::path file = out_dir / (name + "-bias.svg");
    write_svg(file, fig);
    result.files.push_back(file);
  } else {
    result.skipped.push_back(name + "-bias.svg: the truth has no bias");
  }
  bias_error = {};

  if (residuals_csv) {
    Figure fig;
    fig.x_label = "t [s]";
    fig.panels.resize(2);
    std::size_t accepted = 0, rejected = 0;
    for (std::size_t k = 0; k < 2; ++k) {
      Panel& p = fig.panels[k];
      p.y_label = fmt::format("residual {} [arcsec]", kAxisName[k]);
      p.hlines.push_back({.label = "", .y = 0.0, .color = "#555555", .dashed = false});
      p.points.push_back({.label = "accepted", .x = {}, .y = {}, .color = "#1f77b4", .marker = Marker::dot, .size = 1.2});
      p.points.push_back({.label = "rejected", .x = {}, .y = {}, .color = "#d62728", .marker = Marker::cross, .size = 3.0});
    }
    ResidualReader reader(*residuals_csv);
    ResidualRecord r;
    while (reader.next(r)) {
      (r.rejected ? rejected : accepted) += 1;
      for (std::size_t k = 0; k < 2; ++k) {
        PointSeries& s = fig.panels[k].points[r.rejected ? 1 : 0];
        s.x.push_back(r.t);
        s.y.push_back(r.residual[static_cast<Eigen::Index>(k)] * kArcsecPerRad);
      }
    }
    for (std::size_t k = 0; k < 2; ++k) {
      fig.panels[k].points[0].label = fmt::format("accepted ({})", accepted);
      fig.panels[k].points[1].label = fmt::format("rejected ({})", rejected);
    }
    fig.title = "Star residuals of " + name + " (tangent plane, arcsec; not normalized)";
    const std::filesystem::path file = out_dir / (name + "-residuals.svg");
    write_svg(file, fig);
    result.files.push_back(file);
  } else {
    result.skipped.push_back(name + "-residuals.svg: no residual file given (--residuals)");
  }

  {
    const std::size_t window = nees_window(nees.size());
    const auto [lo, hi] = evaluation::mean_nees_interval(window, 3);
    Figure fig;
    fig.title = fmt::format("Attitude NEES of {} (3 dof): run mean {:.3f}, 95% interval if independent [{:.3f}, {:.3f}]", name,
                            result.summary.mean_nees_att, result.summary.nees_interval_low,
                            result.summary.nees_interval_high);
    fig.x_label = "t [s]";
    fig.panels.resize(1);
    Panel& p = fig.panels[0];
    p.y_label = "NEES [-]";
    const double t0 = t_points.front(), t1 = t_points.back();
    p.bands.push_back({.label = "χ²(3) 95% band of one sample",
                       .x = {t0, t1},
                       .low = {kChi2Dof3Low, kChi2Dof3Low},
                       .high = {kChi2Dof3High, kChi2Dof3High},
                       .color = "#2ca02c",
                       .opacity = 0.15});
    p.hlines.push_back({.label = fmt::format("95% interval of a {}-sample mean", window), .y = lo, .color = "#9467bd", .dashed = true});
    p.hlines.push_back({.label = "", .y = hi, .color = "#9467bd", .dashed = true});
    p.hlines.push_back({.label = "expected mean (3)", .y = 3.0, .color = "#555555", .dashed = false});
    std::vector<double> avg = moving_average(nees, window);
    p.lines.push_back({.label = "NEES per sample", .x = t_points, .y = std::move(nees), .color = "#aaaaaa", .width = 0.8, .dashed = false});
    p.lines.push_back({.label = fmt::format("moving average ({} samples)", window),
                       .x = std::move(t_points),
                       .y = std::move(avg),
                       .color = "#000000",
                       .width = 1.5,
                       .dashed = false});
    const std::filesystem::path file = out_dir / (name + "-nees.svg");
    write_svg(file, fig);
    result.files.push_back(file);
  }
  return result;
}

}  // namespace hamilton::cli
