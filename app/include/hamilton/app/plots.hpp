// hamilton — a small SVG plotting module for the program's reports (no external plotting library).
//
// A Figure is a title, a legend and one or more Panels stacked vertically that share one x axis
// (tick labels and the x label are drawn under the bottom panel only). A Panel holds shaded bands,
// horizontal reference lines, line series and point series, drawn in that order (bands beneath).
//
// Legend: one entry per distinct (label, kind of mark) over all panels, in order of appearance;
// series with an empty label are not listed. An entry shared by series of different colors (one
// per axis, say) is drawn in grey.
//
// Coordinates. Data are mapped linearly to SVG user units (1 unit = 1 px): x from the figure's x
// domain onto [PlotArea::left, PlotArea::left + width], y from the panel's domain onto
// [top + height, top] (up is larger). Domains are widened to "nice" tick bounds (nice_scale), so
// the first tick is at or below the smallest value and the last at or above the largest.
//
// Long series. Lines and bands are decimated for drawing, per pixel column: of all the samples that
// fall into one column the first, the minimum, the maximum and the last are kept (in data order),
// so the envelope of the data, and any single spike, stays visible; a line never has more than
// 4 vertices per column. Points are thinned to one marker per 2×2 px cell (the first one in data
// order, drawn at its exact position). Non-finite values are skipped: a NaN or ±Inf breaks a line or
// a band into separate pieces, and a point with a non-finite coordinate is not drawn. Nothing
// non-finite is ever written to the file. Memory: the series are held in memory (linear in their
// length); rendering adds O(number of columns) per series.
//
// Output is standalone SVG 1.1 (one file, no scripts, no external references); every text is
// XML-escaped. Files are written atomically (hamilton::AtomicFile).
#pragma once

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::cli {

/// A polyline through (x[i], y[i]). Precondition: x.size() == y.size(), x non-decreasing
/// (the decimation assumes time order).
struct LineSeries {
  std::string label;           ///< legend text; empty: not in the legend
  std::vector<double> x, y;
  std::string color = "#1f77b4";  ///< any SVG color
  double width = 1.0;          ///< stroke width [px]
  bool dashed = false;
};

/// How a point is drawn: `dot` a small filled circle, `cross` an "×" (used for rejected data).
enum class Marker { dot, cross };

/// Markers at (x[i], y[i]), in any order. Precondition: x.size() == y.size().
struct PointSeries {
  std::string label;
  std::vector<double> x, y;
  std::string color = "#1f77b4";
  Marker marker = Marker::dot;
  double size = 1.5;  ///< dot radius, or half the width of a cross [px]; in (0, 1000), else not drawn
};

/// The region between low[i] and high[i] over x[i], shaded (e.g. ±3σ).
/// Precondition: x, low, high of equal size, x non-decreasing.
struct Band {
  std::string label;
  std::vector<double> x, low, high;
  std::string color = "#1f77b4";
  double opacity = 0.2;  ///< fill opacity in [0, 1]
};

/// A horizontal line across the panel at y (a reference value, e.g. a χ² bound).
struct HorizontalLine {
  std::string label;
  double y = 0.0;
  std::string color = "#555555";
  bool dashed = true;
};

struct Panel {
  std::string y_label;  ///< with its unit, e.g. "δθx [arcsec]"
  std::vector<Band> bands;
  std::vector<HorizontalLine> hlines;
  std::vector<LineSeries> lines;
  std::vector<PointSeries> points;
  /// Fixed y domain (low < high, finite); otherwise the finite data values and the reference lines
  /// decide it. Data outside the domain are clipped at the panel's edge.
  std::optional<std::pair<double, double>> y_range;
};

struct Figure {
  std::string title;
  std::string x_label;  ///< with its unit, e.g. "t [s]"
  std::vector<Panel> panels;
  /// Fixed x domain; otherwise the finite x values of all panels decide it.
  std::optional<std::pair<double, double>> x_range;
  double width = 960.0;         ///< whole picture [px]; > kMarginLeft + kMarginRight
  double panel_height = 200.0;  ///< plot area of one panel [px]; > 0
};

/// Layout constants (user units = px). The plot area of panel k (0 = top) is
/// left = kMarginLeft, width = Figure::width − kMarginLeft − kMarginRight,
/// top = kMarginTop + k · (panel_height + kPanelGap), height = panel_height, for a legend of one
/// row (each further row of a wrapped legend moves the panels down by 18 px; layout() says where).
inline constexpr double kMarginLeft = 80.0;
inline constexpr double kMarginRight = 20.0;
inline constexpr double kMarginTop = 64.0;  // title and legend
inline constexpr double kPanelGap = 16.0;
inline constexpr double kMarginBottom = 48.0;  // x tick labels and x label

/// Where one panel's data land.
struct PlotArea {
  double left = 0, top = 0, width = 0, height = 0;
  double x_min = 0, x_max = 1;  ///< data domain mapped onto [left, left + width]
  double y_min = 0, y_max = 1;  ///< data domain mapped onto [top + height, top]
  double px(double x) const { return left + (x - x_min) / (x_max - x_min) * width; }
  double py(double y) const { return top + height - (y - y_min) / (y_max - y_min) * height; }
};

/// A tick step of 1, 2 or 5 × 10^k and the domain widened to whole steps.
struct NiceScale {
  double low = 0, high = 1, step = 0.2;
  std::vector<double> ticks;  ///< low, low + step, …, high (values rounded to the step's decimals)
};

/// About `target` (≥ 2) intervals covering [lo, hi]. lo > hi is swapped; lo == hi is widened by
/// one unit of its magnitude (±1 for 0); non-finite bounds give [0, 1].
NiceScale nice_scale(double lo, double hi, int target = 5);

/// A tick label: as many decimals as `step` needs, no "-0", exponent form beyond 1e6 or below 1e-4.
std::string format_tick(double value, double step);

/// `text` with & < > " ' as entities; control characters invalid in XML 1.0 (all below 0x20 but
/// tab and line breaks, and 0x7F) and each malformed UTF-8 sequence replaced by '?'.
std::string xml_escape(std::string_view text);

/// The layout of every panel of `figure` (domains as render_svg uses them).
std::vector<PlotArea> layout(const Figure& figure);

/// Decimates a line for drawing in `area`: the pixel-space vertices of each piece (a piece ends at
/// a sample with a non-finite x or y). Of the samples in one pixel column (floor(px − left)) the
/// first, the minimum, the maximum and the last are kept, in data order, without repeats.
std::vector<std::vector<std::pair<double, double>>> decimate_line(const std::vector<double>& x,
                                                                  const std::vector<double>& y,
                                                                  const PlotArea& area);

/// The complete SVG document.
std::string render_svg(const Figure& figure);

/// Writes render_svg(figure) to `file` atomically. Errors: std::system_error naming the file.
void write_svg(const std::filesystem::path& file, const Figure& figure);

// ---- log–log plots (power laws: time and memory against the record length) -------------------
//
// render_loglog_svg draws a Figure with both axes logarithmic (base 10). Every value is mapped
// through log10 first, then exactly as render_svg maps it; a value that is not > 0 (or not finite)
// is treated like a non-finite one: it breaks a line or a band, and a point there is not drawn.
// Domains are widened to whole decades (the data in [3, 300] give 1 … 1000); a fixed x_range /
// y_range (low < high, both > 0) is used as given. Major ticks, grid lines and labels at every
// decade (10^k labelled as a plain number for −4 ≤ k ≤ 5, else "1e<k>"), light grid lines at
// 2…9 × 10^k when the axis spans at most 4 decades. A power law y = c xᵖ is a straight line of
// pixel slope p × (pixels per y decade) / (pixels per x decade). Same document rules as
// render_svg (standalone SVG 1.1, escaped text, nothing non-finite written).

/// Where the data of each panel land on log axes: PlotArea in log10 units (x_min, x_max, y_min,
/// y_max are decade exponents), so area.px(std::log10(x)) is the pixel of x.
std::vector<PlotArea> loglog_layout(const Figure& figure);

/// The complete SVG document of `figure` on log–log axes.
std::string render_loglog_svg(const Figure& figure);

/// Writes render_loglog_svg(figure) to `file` atomically. Errors: std::system_error naming the file.
void write_loglog_svg(const std::filesystem::path& file, const Figure& figure);

/// y = coefficient · x^exponent fitted by least squares of log y on log x.
struct PowerLawFit {
  double exponent = 0.0;
  double coefficient = 0.0;
  std::size_t points = 0;  ///< pairs used
};

/// The fit over the pairs (x[i], y[i]) with both finite and > 0 (others are ignored); nullopt when
/// fewer than two distinct x remain. Precondition: x.size() == y.size().
std::optional<PowerLawFit> fit_power_law(const std::vector<double>& x, const std::vector<double>& y);

}  // namespace hamilton::cli
