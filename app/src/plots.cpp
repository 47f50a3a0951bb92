#include <hamilton/app/plots.hpp>

#include <hamilton/io/atomic_file.hpp>

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <limits>
#include <unordered_set>
#include <utility>

namespace hamilton::cli {

namespace {

using Vertex = std::pair<double, double>;

// Pixel coordinates of data far outside the domain are clamped: they are clipped anyway, and
// the clamp keeps every number in the file finite and short.
constexpr double kCoordLimit = 1e6;

double clamp_coord(double v) { return std::clamp(v, -kCoordLimit, kCoordLimit); }

void append_coord(std::string& out, double v) { fmt::format_to(std::back_inserter(out), "{:.2f}", clamp_coord(v)); }

void append_vertices(std::string& out, const std::vector<Vertex>& piece) {
  for (std::size_t i = 0; i < piece.size(); ++i) {
    if (i) out += ' ';
    append_coord(out, piece[i].first);
    out += ',';
    append_coord(out, piece[i].second);
  }
}

// Display width of a label: UTF-8 code points times an average glyph width of the 12 px font.
double text_width(std::string_view s) {
  std::size_t n = 0;
  for (const char c : s) n += (static_cast<unsigned char>(c) & 0xC0) != 0x80 ? 1 : 0;
  return 6.5 * static_cast<double>(n);
}

constexpr double kLegendRowHeight = 18.0;

struct MinMax {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    if (!std::isfinite(v)) return;
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  bool empty() const { return lo > hi; }
};

double plot_width(const Figure& f) { return std::max(1.0, f.width - kMarginLeft - kMarginRight); }

struct LegendEntry {
  enum Kind { line, dashed_line, dot, cross, band } kind;
  std::string label;
  std::string color;
  double opacity = 1.0;
};

std::vector<LegendEntry> legend_entries(const Figure& f) {
  std::vector<LegendEntry> out;
  auto add = [&out](LegendEntry e) {
    if (e.label.empty()) return;
    for (LegendEntry& o : out) {
      // Panels of one figure repeat a series per axis in the axis' color: one entry, in a neutral
      // color when the colors differ, says it.
      if (o.label == e.label && o.kind == e.kind) {
        if (o.color != e.color) o.color = "#555555";
        return;
      }
    }
    out.push_back(std::move(e));
  };
  for (const Panel& p : f.panels) {
    for (const LineSeries& s : p.lines) add({s.dashed ? LegendEntry::dashed_line : LegendEntry::line, s.label, s.color});
    for (const PointSeries& s : p.points) {
      add({s.marker == Marker::cross ? LegendEntry::cross : LegendEntry::dot, s.label, s.color});
    }
    for (const Band& b : p.bands) add({LegendEntry::band, b.label, b.color, b.opacity});
    for (const HorizontalLine& h : p.hlines) {
      add({h.dashed ? LegendEntry::dashed_line : LegendEntry::line, h.label, h.color});
    }
  }
  return out;
}

// Rows of legend entries wrapped to the figure's width: each row lists the entries' x positions.
std::vector<std::vector<std::pair<double, const LegendEntry*>>> legend_rows(const Figure& f,
                                                                             const std::vector<LegendEntry>& entries) {
  std::vector<std::vector<std::pair<double, const LegendEntry*>>> rows;
  double x = kMarginLeft;
  const double right = f.width - kMarginRight;
  for (const LegendEntry& e : entries) {
    const double w = 24.0 + text_width(e.label) + 16.0;
    if (rows.empty() || (x + w > right && x > kMarginLeft)) {
      rows.emplace_back();
      x = kMarginLeft;
    }
    rows.back().emplace_back(x, &e);
    x += w;
  }
  return rows;
}

double top_margin(std::size_t legend_row_count) {
  return kMarginTop + kLegendRowHeight * static_cast<double>(legend_row_count > 1 ? legend_row_count - 1 : 0);
}

int x_tick_target(const Figure& f) { return std::max(2, static_cast<int>(plot_width(f) / 110.0)); }
int y_tick_target(const Figure& f) { return std::max(2, static_cast<int>(f.panel_height / 45.0)); }

// The domain and ticks of an axis. An automatic domain is the nice widening of the data, and its
// ticks are that scale's own; a fixed domain keeps its bounds and shows the nice ticks inside it.
NiceScale axis_scale(const MinMax& data, const std::optional<std::pair<double, double>>& fixed, int target) {
  if (fixed) {
    NiceScale s = nice_scale(fixed->first, fixed->second, target);
    const double lo = std::min(fixed->first, fixed->second), hi = std::max(fixed->first, fixed->second);
    const double eps = 1e-9 * (hi - lo);
    std::vector<double> inside;
    for (const double t : s.ticks) {
      if (t >= lo - eps && t <= hi + eps) inside.push_back(t);
    }
    s.ticks = std::move(inside);
    s.low = lo;
    s.high = hi > lo ? hi : lo + 1.0;
    return s;
  }
  if (data.empty()) return nice_scale(0.0, 1.0, target);
  return nice_scale(data.lo, data.hi, target);
}

NiceScale x_scale(const Figure& f) {
  MinMax m;
  if (!f.x_range) {
    for (const Panel& p : f.panels) {
      for (const LineSeries& s : p.lines) for (const double v : s.x) m.add(v);
      for (const PointSeries& s : p.points) for (const double v : s.x) m.add(v);
      for (const Band& b : p.bands) for (const double v : b.x) m.add(v);
    }
  }
  return axis_scale(m, f.x_range, x_tick_target(f));
}

NiceScale y_scale(const Figure& f, const Panel& p) {
  MinMax m;
  if (!p.y_range) {
    for (const LineSeries& s : p.lines) for (const double v : s.y) m.add(v);
    for (const PointSeries& s : p.points) for (const double v : s.y) m.add(v);
    for (const Band& b : p.bands) {
      for (const double v : b.low) m.add(v);
      for (const double v : b.high) m.add(v);
    }
    for (const HorizontalLine& h : p.hlines) m.add(h.y);
  }
  return axis_scale(m, p.y_range, y_tick_target(f));
}

std::string dash_attr(bool dashed) { return dashed ? " stroke-dasharray=\"6,4\"" : ""; }

void render_band(std::string& out, const Band& b, const PlotArea& a) {
  const std::size_t n = std::min({b.x.size(), b.low.size(), b.high.size()});
  // Per pixel column: the band's outermost extent, at the column's first and last x.
  std::vector<Vertex> upper, lower;
  auto flush_piece = [&] {
    if (upper.size() >= 2) {
      std::vector<Vertex> poly = upper;
      poly.insert(poly.end(), lower.rbegin(), lower.rend());
      out += "<polygon fill=\"" + xml_escape(b.color) + "\" fill-opacity=\"" + fmt::format("{:.3f}", b.opacity) +
             "\" stroke=\"none\" points=\"";
      append_vertices(out, poly);
      out += "\"/>\n";
    }
    upper.clear();
    lower.clear();
  };
  bool open = false;
  double col = 0, x_first = 0, x_last = 0, top = 0, bottom = 0;
  auto flush_col = [&] {
    if (!open) return;
    upper.emplace_back(x_first, top);
    lower.emplace_back(x_first, bottom);
    if (x_last != x_first) {
      upper.emplace_back(x_last, top);
      lower.emplace_back(x_last, bottom);
    }
    open = false;
  };
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(b.x[i]) || !std::isfinite(b.low[i]) || !std::isfinite(b.high[i])) {
      flush_col();
      flush_piece();
      continue;
    }
    const double X = clamp_coord(a.px(b.x[i]));
    const double y_hi = clamp_coord(a.py(std::max(b.low[i], b.high[i])));
    const double y_lo = clamp_coord(a.py(std::min(b.low[i], b.high[i])));
    const double c = std::floor(X - a.left);
    if (open && c != col) flush_col();
    if (!open) {
      open = true;
      col = c;
      x_first = X;
      top = y_hi;
      bottom = y_lo;
    }
    x_last = X;
    top = std::min(top, y_hi);  // pixel y grows downwards
    bottom = std::max(bottom, y_lo);
  }
  flush_col();
  flush_piece();
}

void render_line(std::string& out, const LineSeries& s, const PlotArea& a) {
  for (const std::vector<Vertex>& piece : decimate_line(s.x, s.y, a)) {
    if (piece.size() < 2) continue;
    out += "<polyline fill=\"none\" stroke=\"" + xml_escape(s.color) + "\" stroke-width=\"" +
           fmt::format("{:.2f}", s.width) + "\" stroke-linejoin=\"round\"" + dash_attr(s.dashed) + " points=\"";
    append_vertices(out, piece);
    out += "\"/>\n";
  }
}

void render_points(std::string& out, const PointSeries& s, const PlotArea& a) {
  const std::size_t n = std::min(s.x.size(), s.y.size());
  if (!(s.size > 0 && s.size < 1e3)) return;  // a marker no one can see, or one that covers the plot
  std::unordered_set<std::uint64_t> cells;
  const std::string color = xml_escape(s.color);
  // Crosses of one series go into one path: far smaller than an element per marker.
  std::string cross_path;
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
    const double X = a.px(s.x[i]);
    const double Y = a.py(s.y[i]);
    // Outside the plot area a marker would be clipped: skip it (this also bounds the cell keys).
    if (!(X >= a.left - s.size && X <= a.left + a.width + s.size && Y >= a.top - s.size &&
          Y <= a.top + a.height + s.size)) {
      continue;
    }
    // Both offsets are ≥ 0 after the test above, so the casts are exact.
    const auto cx = static_cast<std::uint64_t>(std::floor((X - a.left + s.size + 2.0) / 2.0));
    const auto cy = static_cast<std::uint64_t>(std::floor((Y - a.top + s.size + 2.0) / 2.0));
    if (!cells.insert((cx << 32) | cy).second) continue;
    if (s.marker == Marker::dot) {
      out += "<circle cx=\"";
      append_coord(out, X);
      out += "\" cy=\"";
      append_coord(out, Y);
      out += "\" r=\"" + fmt::format("{:.2f}", s.size) + "\" fill=\"" + color + "\"/>\n";
    } else {
      const double d = s.size;
      fmt::format_to(std::back_inserter(cross_path), "M{:.2f},{:.2f}L{:.2f},{:.2f}M{:.2f},{:.2f}L{:.2f},{:.2f}", X - d,
                     Y - d, X + d, Y + d, X - d, Y + d, X + d, Y - d);
    }
  }
  if (!cross_path.empty()) {
    out += "<path fill=\"none\" stroke=\"" + color + "\" stroke-width=\"1.2\" d=\"" + cross_path + "\"/>\n";
  }
}

void render_legend_swatch(std::string& out, const LegendEntry& e, double x, double y) {
  const std::string color = xml_escape(e.color);
  switch (e.kind) {
    case LegendEntry::line:
    case LegendEntry::dashed_line:
      out += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"{}\" stroke-width=\"2\"{}/>\n",
                         x, y, x + 18, y, color, dash_attr(e.kind == LegendEntry::dashed_line));
      break;
    case LegendEntry::dot:
      out += fmt::format("<circle cx=\"{:.2f}\" cy=\"{:.2f}\" r=\"3\" fill=\"{}\"/>\n", x + 9, y, color);
      break;
    case LegendEntry::cross:
      out += fmt::format(
          "<path fill=\"none\" stroke=\"{}\" stroke-width=\"1.5\" d=\"M{:.2f},{:.2f}L{:.2f},{:.2f}M{:.2f},{:.2f}L{:.2f},{:.2f}\"/>\n",
          color, x + 5, y - 4, x + 13, y + 4, x + 5, y + 4, x + 13, y - 4);
      break;
    case LegendEntry::band:
      out += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"18\" height=\"10\" fill=\"{}\" fill-opacity=\"{:.3f}\"/>\n",
                         x, y - 5, color, std::max(e.opacity, 0.3));
      break;
  }
}

}  // namespace

NiceScale nice_scale(double lo, double hi, int target) {
  NiceScale s;
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    lo = 0.0;
    hi = 1.0;
  }
  if (lo > hi) std::swap(lo, hi);
  if (lo == hi) {
    const double d = lo == 0.0 ? 1.0 : std::pow(10.0, std::floor(std::log10(std::abs(lo))));
    lo -= d;
    hi += d;
  }
  target = std::max(target, 2);
  const double raw = (hi / target - lo / target);  // no overflow for finite bounds
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  const double f = raw / mag;
  const double nice = f <= 1.0 ? 1.0 : f <= 2.0 ? 2.0 : f <= 5.0 ? 5.0 : 10.0;
  s.step = nice * mag;
  // Exact comparisons make the bounds cover [lo, hi] and stay within one step of it, whatever the
  // rounding of lo / step.
  double k0 = std::floor(lo / s.step);
  if ((k0 + 1) * s.step <= lo) k0 += 1;
  while (k0 * s.step > lo) k0 -= 1;
  double k1 = std::ceil(hi / s.step);
  if ((k1 - 1) * s.step >= hi) k1 -= 1;
  while (k1 * s.step < hi) k1 += 1;
  s.low = k0 * s.step;
  s.high = k1 * s.step;
  const double count = std::min(k1 - k0, 1000.0);
  for (double k = 0; k <= count; ++k) s.ticks.push_back((k0 + k) * s.step);
  return s;
}

std::string format_tick(double value, double step) {
  if (!std::isfinite(value)) return "?";
  if (std::abs(value) < std::abs(step) * 1e-6) value = 0.0;
  if (std::abs(step) < 1e-4 || std::abs(value) >= 1e6 || std::abs(step) >= 1e6) {
    return value == 0.0 ? "0" : fmt::format("{:g}", value);
  }
  const int decimals = std::max(0, -static_cast<int>(std::floor(std::log10(std::abs(step)) + 1e-9)));
  std::string text = fmt::format("{:.{}f}", value, decimals);
  if (text.find_first_not_of("-0.") == std::string::npos) text = decimals ? "0." + std::string(decimals, '0') : "0";
  return text;
}

std::string xml_escape(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    const auto u = static_cast<unsigned char>(c);
    if (u >= 0x80) {
      // Names come from file names, which need not be UTF-8; an SVG viewer rejects the whole file
      // over one bad byte, so a malformed sequence becomes '?'.
      const std::size_t len = u >= 0xC2 && u <= 0xDF ? 2 : u >= 0xE0 && u <= 0xEF ? 3 : u >= 0xF0 && u <= 0xF4 ? 4 : 0;
      bool ok = len > 0 && i + len <= text.size();
      for (std::size_t k = 1; ok && k < len; ++k) ok = (static_cast<unsigned char>(text[i + k]) & 0xC0) == 0x80;
      if (ok && len > 2) {
        const auto v = static_cast<unsigned char>(text[i + 1]);
        ok = !(u == 0xE0 && v < 0xA0) && !(u == 0xED && v >= 0xA0) && !(u == 0xF0 && v < 0x90) &&
             !(u == 0xF4 && v >= 0x90);  // overlong forms, surrogates, beyond U+10FFFF
      }
      if (ok) {
        out.append(text.substr(i, len));
        i += len - 1;
      } else {
        out += '?';
      }
      continue;
    }
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default:
        if ((static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n' && c != '\r') || c == 0x7F) {
          out += '?';
        } else {
          out += c;
        }
    }
  }
  return out;
}

std::vector<PlotArea> layout(const Figure& figure) {
  const std::vector<LegendEntry> entries = legend_entries(figure);
  const double top = top_margin(legend_rows(figure, entries).size());
  const NiceScale xs = x_scale(figure);
  std::vector<PlotArea> areas;
  for (std::size_t k = 0; k < figure.panels.size(); ++k) {
    PlotArea a;
    a.left = kMarginLeft;
    a.width = plot_width(figure);
    a.top = top + static_cast<double>(k) * (figure.panel_height + kPanelGap);
    a.height = figure.panel_height;
    a.x_min = xs.low;
    a.x_max = xs.high;
    const NiceScale ys = y_scale(figure, figure.panels[k]);
    a.y_min = ys.low;
    a.y_max = ys.high;
    areas.push_back(a);
  }
  return areas;
}

std::vector<std::vector<Vertex>> decimate_line(const std::vector<double>& x, const std::vector<double>& y,
                                               const PlotArea& area) {
  std::vector<std::vector<Vertex>> pieces(1);
  struct Sample {
    std::size_t i;
    double X, Y;
  };
  bool open = false;
  double col = 0;
  Sample first{}, last{}, lo{}, hi{};
  auto flush_col = [&] {
    if (!open) return;
    Sample keep[4] = {first, lo, hi, last};
    std::sort(std::begin(keep), std::end(keep), [](const Sample& a, const Sample& b) { return a.i < b.i; });
    for (int k = 0; k < 4; ++k) {
      if (k > 0 && keep[k].i == keep[k - 1].i) continue;
      pieces.back().emplace_back(keep[k].X, keep[k].Y);
    }
    open = false;
  };
  const std::size_t n = std::min(x.size(), y.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (!std::isfinite(x[i]) || !std::isfinite(y[i])) {
      flush_col();
      if (!pieces.back().empty()) pieces.emplace_back();
      continue;
    }
    const Sample s{i, clamp_coord(area.px(x[i])), clamp_coord(area.py(y[i]))};
    const double c = std::floor(s.X - area.left);
    if (open && c != col) flush_col();
    if (!open) {
      open = true;
      col = c;
      first = lo = hi = s;
    }
    last = s;
    if (s.Y < lo.Y) lo = s;
    if (s.Y > hi.Y) hi = s;
  }
  flush_col();
  if (pieces.back().empty()) pieces.pop_back();
  return pieces;
}

std::string render_svg(const Figure& figure) {
  const std::vector<LegendEntry> entries = legend_entries(figure);
  const auto rows = legend_rows(figure, entries);
  const std::vector<PlotArea> areas = layout(figure);
  const double top = top_margin(rows.size());
  const double height = top + static_cast<double>(figure.panels.size()) * figure.panel_height +
                        static_cast<double>(figure.panels.size() > 0 ? figure.panels.size() - 1 : 0) * kPanelGap +
                        kMarginBottom;
  std::string out;
  out += "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"no\"?>\n";
  out += fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{0:.0f}\" height=\"{1:.0f}\" "
      "viewBox=\"0 0 {0:.0f} {1:.0f}\" font-family=\"sans-serif\" font-size=\"12\">\n",
      figure.width, height);
  out += "<title>" + xml_escape(figure.title) + "</title>\n";
  out += "<rect x=\"0\" y=\"0\" width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  out += fmt::format("<text x=\"{:.2f}\" y=\"24\" font-size=\"15\" font-weight=\"bold\" text-anchor=\"middle\">{}</text>\n",
                     figure.width / 2, xml_escape(figure.title));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const double y = 46.0 + kLegendRowHeight * static_cast<double>(r);
    for (const auto& [x, e] : rows[r]) {
      render_legend_swatch(out, *e, x, y);
      out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\">{}</text>\n", x + 24, y + 4, xml_escape(e->label));
    }
  }
  out += "<defs>\n";
  for (std::size_t k = 0; k < areas.size(); ++k) {
    const PlotArea& a = areas[k];
    out += fmt::format("<clipPath id=\"panel{}\"><rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\"/></clipPath>\n",
                       k, a.left, a.top, a.width, a.height);
  }
  out += "</defs>\n";

  const NiceScale xs = x_scale(figure);
  for (std::size_t k = 0; k < areas.size(); ++k) {
    const PlotArea& a = areas[k];
    const Panel& p = figure.panels[k];
    const bool bottom = k + 1 == areas.size();
    out += fmt::format("<g id=\"panel-{}\">\n", k);
    out += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\" fill=\"#fafafa\" stroke=\"none\"/>\n",
                       a.left, a.top, a.width, a.height);
    // Grid and ticks.
    for (const double t : xs.ticks) {
      const double X = a.px(t);
      out += fmt::format("<line x1=\"{0:.2f}\" y1=\"{1:.2f}\" x2=\"{0:.2f}\" y2=\"{2:.2f}\" stroke=\"#dddddd\"/>\n", X,
                         a.top, a.top + a.height);
      if (bottom) {
        out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"middle\">{}</text>\n", X,
                           a.top + a.height + 16, xml_escape(format_tick(t, xs.step)));
      }
    }
    const NiceScale ys = y_scale(figure, p);
    for (const double t : ys.ticks) {
      const double Y = a.py(t);
      out += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"#dddddd\"/>\n", a.left, Y,
                         a.left + a.width, Y);
      out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"end\">{}</text>\n", a.left - 6, Y + 4,
                         xml_escape(format_tick(t, ys.step)));
    }
    out += fmt::format(
        "<text transform=\"translate({:.2f},{:.2f}) rotate(-90)\" text-anchor=\"middle\">{}</text>\n", 16.0,
        a.top + a.height / 2, xml_escape(p.y_label));

    out += fmt::format("<g clip-path=\"url(#panel{})\">\n", k);
    for (const Band& b : p.bands) render_band(out, b, a);
    for (const HorizontalLine& h : p.hlines) {
      if (!std::isfinite(h.y)) continue;
      const double Y = clamp_coord(a.py(h.y));
      out += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"{}\" stroke-width=\"1.2\"{}/>\n",
                         a.left, Y, a.left + a.width, Y, xml_escape(h.color), dash_attr(h.dashed));
    }
    for (const LineSeries& s : p.lines) render_line(out, s, a);
    for (const PointSeries& s : p.points) render_points(out, s, a);
    out += "</g>\n";
    out += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\" fill=\"none\" stroke=\"#333333\"/>\n",
                       a.left, a.top, a.width, a.height);
    out += "</g>\n";
  }
  if (!areas.empty()) {
    const PlotArea& a = areas.back();
    out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"middle\">{}</text>\n", a.left + a.width / 2,
                       a.top + a.height + 36, xml_escape(figure.x_label));
  }
  out += "</svg>\n";
  return out;
}

void write_svg(const std::filesystem::path& file, const Figure& figure) {
  const std::string text = render_svg(figure);
  io::AtomicFile out(file);
  out.stream().write(text.data(), static_cast<std::streamsize>(text.size()));
  out.commit();
}

// ---- log–log plots ------------------------------------------------------------------------------

namespace {

// log10 of a positive finite value; NaN otherwise, so that the linear code paths treat a value
// that has no place on a log axis like a missing one.
double log_or_nan(double v) {
  return std::isfinite(v) && v > 0.0 ? std::log10(v) : std::numeric_limits<double>::quiet_NaN();
}

void log_in_place(std::vector<double>& v) {
  for (double& x : v) x = log_or_nan(x);
}

// The decade exponents [floor(min), ceil(max)] of the (already log10) values; a single decade
// when there are no values or they are all one power of ten.
std::pair<double, double> decade_domain(const MinMax& m) {
  if (m.empty()) return {0.0, 1.0};
  double lo = std::floor(m.lo), hi = std::ceil(m.hi);
  if (hi <= lo) hi = lo + 1.0;
  return {lo, hi};
}

std::optional<std::pair<double, double>> log_range(const std::optional<std::pair<double, double>>& r) {
  if (!r) return std::nullopt;
  const double a = log_or_nan(std::min(r->first, r->second)), b = log_or_nan(std::max(r->first, r->second));
  if (!std::isfinite(a) || !std::isfinite(b) || !(b > a)) return std::nullopt;
  return std::make_pair(a, b);
}

// The figure with every coordinate replaced by its log10 and fixed domains on whole decades, so
// that layout() and the linear renderers draw it on log axes.
Figure log_figure(const Figure& figure) {
  Figure f = figure;
  MinMax xs;
  for (Panel& p : f.panels) {
    MinMax ys;
    for (LineSeries& s : p.lines) {
      log_in_place(s.x);
      log_in_place(s.y);
      for (const double v : s.x) xs.add(v);
      for (const double v : s.y) ys.add(v);
    }
    for (PointSeries& s : p.points) {
      log_in_place(s.x);
      log_in_place(s.y);
      for (const double v : s.x) xs.add(v);
      for (const double v : s.y) ys.add(v);
    }
    for (Band& b : p.bands) {
      log_in_place(b.x);
      log_in_place(b.low);
      log_in_place(b.high);
      for (const double v : b.x) xs.add(v);
      for (const double v : b.low) ys.add(v);
      for (const double v : b.high) ys.add(v);
    }
    for (HorizontalLine& h : p.hlines) {
      h.y = log_or_nan(h.y);
      ys.add(h.y);
    }
    const auto fixed = log_range(p.y_range);
    p.y_range = fixed ? *fixed : decade_domain(ys);
  }
  const auto fixed = log_range(figure.x_range);
  f.x_range = fixed ? *fixed : decade_domain(xs);
  return f;
}

struct LogTicks {
  std::vector<double> major;  // decade exponents inside the domain
  std::vector<double> minor;  // log10(m · 10^k), m = 2 … 9, inside the domain
};

LogTicks log_ticks(double lo, double hi) {
  LogTicks t;
  const double eps = 1e-9 * (hi - lo);
  for (double k = std::ceil(lo - eps); k <= hi + eps; k += 1.0) t.major.push_back(k);
  if (hi - lo <= 4.0 + eps) {
    for (double k = std::floor(lo); k < hi; k += 1.0) {
      for (int m = 2; m <= 9; ++m) {
        const double v = k + std::log10(static_cast<double>(m));
        if (v > lo + eps && v < hi - eps) t.minor.push_back(v);
      }
    }
  }
  return t;
}

std::string decade_label(double k) {
  const int e = static_cast<int>(std::lround(k));
  if (e >= -4 && e <= 5) {
    const double v = std::pow(10.0, e);
    return format_tick(v, v);
  }
  return fmt::format("1e{}", e);
}

}  // namespace

std::vector<PlotArea> loglog_layout(const Figure& figure) { return layout(log_figure(figure)); }

std::string render_loglog_svg(const Figure& figure) {
  const Figure lf = log_figure(figure);
  const std::vector<LegendEntry> entries = legend_entries(lf);
  const auto rows = legend_rows(lf, entries);
  const std::vector<PlotArea> areas = layout(lf);
  const double top = top_margin(rows.size());
  const double height = top + static_cast<double>(lf.panels.size()) * lf.panel_height +
                        static_cast<double>(lf.panels.size() > 0 ? lf.panels.size() - 1 : 0) * kPanelGap +
                        kMarginBottom;
  std::string out;
  out += "<?xml version=\"1.0\" encoding=\"UTF-8\" standalone=\"no\"?>\n";
  out += fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\" width=\"{0:.0f}\" height=\"{1:.0f}\" "
      "viewBox=\"0 0 {0:.0f} {1:.0f}\" font-family=\"sans-serif\" font-size=\"12\">\n",
      lf.width, height);
  out += "<title>" + xml_escape(lf.title) + "</title>\n";
  out += "<rect x=\"0\" y=\"0\" width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  out += fmt::format("<text x=\"{:.2f}\" y=\"24\" font-size=\"15\" font-weight=\"bold\" text-anchor=\"middle\">{}</text>\n",
                     lf.width / 2, xml_escape(lf.title));
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const double y = 46.0 + kLegendRowHeight * static_cast<double>(r);
    for (const auto& [x, e] : rows[r]) {
      render_legend_swatch(out, *e, x, y);
      out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\">{}</text>\n", x + 24, y + 4, xml_escape(e->label));
    }
  }
  out += "<defs>\n";
  for (std::size_t k = 0; k < areas.size(); ++k) {
    const PlotArea& a = areas[k];
    out += fmt::format("<clipPath id=\"panel{}\"><rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\"/></clipPath>\n",
                       k, a.left, a.top, a.width, a.height);
  }
  out += "</defs>\n";
  for (std::size_t k = 0; k < areas.size(); ++k) {
    const PlotArea& a = areas[k];
    const Panel& p = lf.panels[k];
    const bool bottom = k + 1 == areas.size();
    const LogTicks xt = log_ticks(a.x_min, a.x_max), yt = log_ticks(a.y_min, a.y_max);
    out += fmt::format("<g id=\"panel-{}\">\n", k);
    out += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\" fill=\"#fafafa\" stroke=\"none\"/>\n",
                       a.left, a.top, a.width, a.height);
    for (const double t : xt.minor) {
      out += fmt::format("<line x1=\"{0:.2f}\" y1=\"{1:.2f}\" x2=\"{0:.2f}\" y2=\"{2:.2f}\" stroke=\"#eeeeee\"/>\n", a.px(t),
                         a.top, a.top + a.height);
    }
    for (const double t : yt.minor) {
      out += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"#eeeeee\"/>\n", a.left,
                         a.py(t), a.left + a.width, a.py(t));
    }
    for (const double t : xt.major) {
      const double X = a.px(t);
      out += fmt::format("<line x1=\"{0:.2f}\" y1=\"{1:.2f}\" x2=\"{0:.2f}\" y2=\"{2:.2f}\" stroke=\"#cccccc\"/>\n", X,
                         a.top, a.top + a.height);
      if (bottom) {
        out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"middle\">{}</text>\n", X,
                           a.top + a.height + 16, xml_escape(decade_label(t)));
      }
    }
    for (const double t : yt.major) {
      const double Y = a.py(t);
      out += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"#cccccc\"/>\n", a.left, Y,
                         a.left + a.width, Y);
      out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"end\">{}</text>\n", a.left - 6, Y + 4,
                         xml_escape(decade_label(t)));
    }
    out += fmt::format(
        "<text transform=\"translate({:.2f},{:.2f}) rotate(-90)\" text-anchor=\"middle\">{}</text>\n", 16.0,
        a.top + a.height / 2, xml_escape(p.y_label));
    out += fmt::format("<g clip-path=\"url(#panel{})\">\n", k);
    for (const Band& b : p.bands) render_band(out, b, a);
    for (const HorizontalLine& h : p.hlines) {
      if (!std::isfinite(h.y)) continue;
      const double Y = clamp_coord(a.py(h.y));
      out += fmt::format("<line x1=\"{:.2f}\" y1=\"{:.2f}\" x2=\"{:.2f}\" y2=\"{:.2f}\" stroke=\"{}\" stroke-width=\"1.2\"{}/>\n",
                         a.left, Y, a.left + a.width, Y, xml_escape(h.color), dash_attr(h.dashed));
    }
    for (const LineSeries& s : p.lines) render_line(out, s, a);
    for (const PointSeries& s : p.points) render_points(out, s, a);
    out += "</g>\n";
    out += fmt::format("<rect x=\"{:.2f}\" y=\"{:.2f}\" width=\"{:.2f}\" height=\"{:.2f}\" fill=\"none\" stroke=\"#333333\"/>\n",
                       a.left, a.top, a.width, a.height);
    out += "</g>\n";
  }
  if (!areas.empty()) {
    const PlotArea& a = areas.back();
    out += fmt::format("<text x=\"{:.2f}\" y=\"{:.2f}\" text-anchor=\"middle\">{}</text>\n", a.left + a.width / 2,
                       a.top + a.height + 36, xml_escape(lf.x_label));
  }
  out += "</svg>\n";
  return out;
}

void write_loglog_svg(const std::filesystem::path& file, const Figure& figure) {
  const std::string text = render_loglog_svg(figure);
  io::AtomicFile out(file);
  out.stream().write(text.data(), static_cast<std::streamsize>(text.size()));
  out.commit();
}

std::optional<PowerLawFit> fit_power_law(const std::vector<double>& x, const std::vector<double>& y) {
  // Centred sums: the slope of log y on log x without the cancellation of the raw-moment formula.
  std::vector<std::pair<double, double>> v;
  for (std::size_t i = 0; i < std::min(x.size(), y.size()); ++i) {
    const double lx = log_or_nan(x[i]), ly = log_or_nan(y[i]);
    if (std::isfinite(lx) && std::isfinite(ly)) v.emplace_back(lx, ly);
  }
  if (v.size() < 2) return std::nullopt;
  double mx = 0.0, my = 0.0;
  for (const auto& [a, b] : v) {
    mx += a;
    my += b;
  }
  mx /= static_cast<double>(v.size());
  my /= static_cast<double>(v.size());
  double sxx = 0.0, sxy = 0.0;
  for (const auto& [a, b] : v) {
    sxx += (a - mx) * (a - mx);
    sxy += (a - mx) * (b - my);
  }
  if (!(sxx > 0.0)) return std::nullopt;
  PowerLawFit f;
  f.exponent = sxy / sxx;
  f.coefficient = std::pow(10.0, my - f.exponent * mx);
  f.points = v.size();
  return f;
}

}  // namespace hamilton::cli
