// The SVG plotting module and the evaluation plots: well-formed XML, data mapped to the right
// pixels, decimation that keeps every column's extremes, non-finite data skipped, nice ticks,
// escaped text, residual-reader errors as FILE:LINE, and the four plots of one synthetic run.
#include <hamilton/app/plots.hpp>
#include <hamilton/app/report.hpp>
#include <hamilton/app/pipeline.hpp>

#include <hamilton/core/manifold.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <gtest/gtest.h>

#include "testing/temp_dir.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace hamilton::cli {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

// ---- a minimal XML well-formedness check (elements, attributes, entities, one root) ----------

bool is_name_char(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == ':' || c == '.';
}

// Returns a description of the first problem, or nullopt when `s` is well-formed.
std::optional<std::string> xml_problem(const std::string& s) {
  std::vector<std::string> stack;
  std::size_t i = 0;
  bool root_seen = false;
  auto check_text = [&](std::size_t a, std::size_t b, bool attr) -> std::optional<std::string> {
    for (std::size_t k = a; k < b; ++k) {
      const char c = s[k];
      if (c == '<') return "raw '<' at " + std::to_string(k);
      if (static_cast<unsigned char>(c) < 0x20 && c != '\t' && c != '\n' && c != '\r') {
        return "control character at " + std::to_string(k);
      }
      if (attr && c == '"') return "quote in attribute at " + std::to_string(k);
      if (c == '&') {
        const std::size_t semi = s.find(';', k);
        if (semi == std::string::npos || semi > b) return "unterminated entity at " + std::to_string(k);
        const std::string ent = s.substr(k + 1, semi - k - 1);
        const bool named = ent == "amp" || ent == "lt" || ent == "gt" || ent == "quot" || ent == "apos";
        const bool numeric = ent.size() > 1 && ent[0] == '#' &&
                             std::all_of(ent.begin() + 1, ent.end(), [](char d) { return std::isdigit(static_cast<unsigned char>(d)); });
        if (!named && !numeric) return "bad entity &" + ent + "; at " + std::to_string(k);
        k = semi;
      }
    }
    return std::nullopt;
  };
  if (s.rfind("<?xml", 0) == 0) {
    i = s.find("?>");
    if (i == std::string::npos) return "unterminated XML declaration";
    i += 2;
  }
  while (i < s.size()) {
    const std::size_t lt = s.find('<', i);
    const std::size_t text_end = lt == std::string::npos ? s.size() : lt;
    if (stack.empty()) {
      for (std::size_t k = i; k < text_end; ++k) {
        if (!std::isspace(static_cast<unsigned char>(s[k]))) return "text outside the root at " + std::to_string(k);
      }
    } else if (auto p = check_text(i, text_end, false)) {
      return p;
    }
    if (lt == std::string::npos) break;
    if (s.compare(lt, 4, "<!--") == 0) {
      const std::size_t end = s.find("-->", lt);
      if (end == std::string::npos) return "unterminated comment";
      i = end + 3;
      continue;
    }
    std::size_t k = lt + 1;
    const bool closing = k < s.size() && s[k] == '/';
    if (closing) ++k;
    const std::size_t name_start = k;
    while (k < s.size() && is_name_char(s[k])) ++k;
    const std::string name = s.substr(name_start, k - name_start);
    if (name.empty()) return "empty tag name at " + std::to_string(lt);
    if (closing) {
      while (k < s.size() && std::isspace(static_cast<unsigned char>(s[k]))) ++k;
      if (k >= s.size() || s[k] != '>') return "bad closing tag at " + std::to_string(lt);
      if (stack.empty() || stack.back() != name) return "mismatched </" + name + "> at " + std::to_string(lt);
      stack.pop_back();
      i = k + 1;
      continue;
    }
    if (stack.empty() && root_seen) return "second root element at " + std::to_string(lt);
    std::vector<std::string> attrs;
    for (;;) {
      const std::size_t before = k;
      while (k < s.size() && std::isspace(static_cast<unsigned char>(s[k]))) ++k;
      if (k >= s.size()) return "unterminated tag <" + name;
      if (s[k] == '>' || s.compare(k, 2, "/>") == 0) break;
      if (k == before) return "missing space before attribute in <" + name;
      const std::size_t a = k;
      while (k < s.size() && is_name_char(s[k])) ++k;
      const std::string attr = s.substr(a, k - a);
      if (attr.empty() || k + 1 >= s.size() || s[k] != '=' || s[k + 1] != '"') {
        return "bad attribute in <" + name + "> at " + std::to_string(a);
      }
      if (std::find(attrs.begin(), attrs.end(), attr) != attrs.end()) return "duplicate attribute " + attr;
      attrs.push_back(attr);
      const std::size_t v0 = k + 2;
      const std::size_t v1 = s.find('"', v0);
      if (v1 == std::string::npos) return "unterminated attribute value";
      if (auto p = check_text(v0, v1, true)) return p;
      k = v1 + 1;
    }
    root_seen = true;
    if (s[k] == '>') {
      stack.push_back(name);
      i = k + 1;
    } else {
      i = k + 2;
    }
  }
  if (!stack.empty()) return "unclosed <" + stack.back() + ">";
  if (!root_seen) return "no root element";
  return std::nullopt;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::size_t count(const std::string& s, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t p = s.find(what); p != std::string::npos; p = s.find(what, p + what.size())) ++n;
  return n;
}

// The part of a document after the legend (panels only).
std::string panels_part(const std::string& svg) {
  const std::size_t p = svg.find("</defs>");
  return p == std::string::npos ? std::string() : svg.substr(p);
}

// Every "points" attribute of <polyline> elements, parsed.
std::vector<std::vector<std::pair<double, double>>> polylines(const std::string& svg) {
  std::vector<std::vector<std::pair<double, double>>> out;
  for (std::size_t p = svg.find("<polyline"); p != std::string::npos; p = svg.find("<polyline", p + 1)) {
    const std::size_t a = svg.find("points=\"", p) + 8;
    const std::size_t b = svg.find('"', a);
    std::istringstream in(svg.substr(a, b - a));
    std::vector<std::pair<double, double>> v;
    std::string pair;
    while (in >> pair) {
      const std::size_t comma = pair.find(',');
      v.emplace_back(std::stod(pair.substr(0, comma)), std::stod(pair.substr(comma + 1)));
    }
    out.push_back(std::move(v));
  }
  return out;
}

void expect_valid_svg(const std::string& svg, const fs::path& file = {}) {
  const auto problem = xml_problem(svg);
  EXPECT_FALSE(problem.has_value()) << *problem;
  std::string lower = svg;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  EXPECT_EQ(lower.find("nan"), std::string::npos);
  EXPECT_EQ(lower.find("inf"), std::string::npos);
  EXPECT_NE(svg.find("<svg xmlns=\"http://www.w3.org/2000/svg\" version=\"1.1\""), std::string::npos);
  // A second opinion from libxml2 when the machine has it (not a dependency of the project).
  if (!file.empty() && std::system("command -v xmllint >/dev/null 2>&1") == 0) {
    EXPECT_EQ(std::system(("xmllint --noout '" + file.string() + "'").c_str()), 0) << file;
  }
}

TEST(XmlCheck, RejectsMalformedDocuments) {
  EXPECT_FALSE(xml_problem("<a><b x=\"1\"/>t &amp; u</a>").has_value());
  EXPECT_TRUE(xml_problem("<a><b></a>").has_value());
  EXPECT_TRUE(xml_problem("<a>x & y</a>").has_value());
  EXPECT_TRUE(xml_problem("<a x=\"<\"/>").has_value());
  EXPECT_TRUE(xml_problem("<a/><b/>").has_value());
  EXPECT_TRUE(xml_problem("<a x=\"1\" x=\"2\"/>").has_value());
}

// ---- ticks and text ---------------------------------------------------------------------------

TEST(NiceScale, CoversTheRangeWithOneTwoFiveSteps) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> exponent(-8, 8), u(-1, 1);
  for (int n = 0; n < 2000; ++n) {
    const double scale = std::pow(10.0, exponent(rng));
    const double lo = u(rng) * scale, hi = lo + std::abs(u(rng)) * scale + 1e-300;
    const int target = 2 + n % 8;
    const NiceScale s = nice_scale(lo, hi, target);
    ASSERT_LE(s.low, lo);
    ASSERT_GE(s.high, hi);
    ASSERT_LT(lo - s.low, s.step);
    ASSERT_LT(s.high - hi, s.step);
    const double mantissa = s.step / std::pow(10.0, std::floor(std::log10(s.step)));
    ASSERT_TRUE(std::abs(mantissa - 1) < 1e-9 || std::abs(mantissa - 2) < 1e-9 || std::abs(mantissa - 5) < 1e-9 ||
                std::abs(mantissa - 10) < 1e-9)
        << s.step;
    ASSERT_GE(s.ticks.size(), 2u);
    ASSERT_LE(s.ticks.size(), static_cast<std::size_t>(2 * target + 2));
    ASSERT_DOUBLE_EQ(s.ticks.front(), s.low);
    ASSERT_DOUBLE_EQ(s.ticks.back(), s.high);
    for (std::size_t k = 0; k < s.ticks.size(); ++k) {
      const double q = s.ticks[k] / s.step;
      ASSERT_NEAR(q, std::round(q), 1e-6) << "tick not a multiple of the step";
    }
  }
  const NiceScale a = nice_scale(0.0, 86400.0, 8);  // 10800 per interval rounds up to 2e4
  EXPECT_EQ(a.step, 20000.0);
  EXPECT_EQ(a.low, 0.0);
  EXPECT_EQ(a.high, 100000.0);
  EXPECT_EQ(a.ticks.size(), 6u);
  const NiceScale b = nice_scale(-3.7, 12.2, 5);
  EXPECT_EQ(b.step, 5.0);
  EXPECT_EQ(b.low, -5.0);
  EXPECT_EQ(b.high, 15.0);
  const NiceScale flat = nice_scale(7.0, 7.0, 5);
  EXPECT_LT(flat.low, 7.0);
  EXPECT_GT(flat.high, 7.0);
  const NiceScale bad = nice_scale(std::numeric_limits<double>::quiet_NaN(), 1.0, 5);
  EXPECT_EQ(bad.low, 0.0);
  EXPECT_EQ(bad.high, 1.0);
}

TEST(NiceScale, TickLabelsAreShort) {
  EXPECT_EQ(format_tick(0.1 + 0.2, 0.1), "0.3");
  EXPECT_EQ(format_tick(-1e-17, 0.5), "0.0");
  EXPECT_EQ(format_tick(-0.0, 1.0), "0");
  EXPECT_EQ(format_tick(20000.0, 10000.0), "20000");
  EXPECT_EQ(format_tick(0.25, 0.05), "0.25");
  EXPECT_EQ(format_tick(3e-6, 1e-6), "3e-06");
}

TEST(Svg, TextIsEscaped) {
  EXPECT_EQ(xml_escape("a<b & \"c\" 'd' >"), "a&lt;b &amp; &quot;c&quot; &apos;d&apos; &gt;");
  EXPECT_EQ(xml_escape(std::string("x\x01y\x7f", 4)), "x?y?");
  EXPECT_EQ(xml_escape("δθ ±3σ 𝛿"), "δθ ±3σ 𝛿");
  // Each byte of a malformed sequence is one '?': 0xFF; 0xC3 before 'x'; 0xE2 0x82 before 'b';
  // the surrogate 0xED 0xA0 0x80.
  EXPECT_EQ(xml_escape("a\xff\xc3x\xe2\x82" "b\xed\xa0\x80"), "a??x??b???");
  Figure f;
  f.title = "<script>&\"'";
  f.x_label = "t & u [s]";
  Panel p;
  p.y_label = "a < b";
  p.lines.push_back({.label = "x</text>", .x = {0, 1}, .y = {0, 1}});
  f.panels.push_back(p);
  const std::string svg = render_svg(f);
  expect_valid_svg(svg);
  EXPECT_EQ(svg.find("<script>"), std::string::npos);
  EXPECT_NE(svg.find("&lt;script&gt;&amp;&quot;&apos;"), std::string::npos);
  EXPECT_NE(svg.find("x&lt;/text&gt;"), std::string::npos);
}

// ---- coordinates ------------------------------------------------------------------------------

TEST(Svg, KnownPointLandsAtItsPixel) {
  Figure f;
  f.width = 1000;  // plot area 900 px wide
  f.panel_height = 200;
  f.x_range = {{0.0, 100.0}};
  Panel p;
  p.y_range = {{-10.0, 10.0}};
  p.points.push_back({.label = "p", .x = {25.0}, .y = {5.0}});
  f.panels.push_back(p);
  f.panels.push_back(p);  // second panel: same point, 216 px lower
  const std::vector<PlotArea> areas = layout(f);
  ASSERT_EQ(areas.size(), 2u);
  EXPECT_EQ(areas[0].left, kMarginLeft);
  EXPECT_EQ(areas[0].top, kMarginTop);
  EXPECT_EQ(areas[0].width, 1000 - kMarginLeft - kMarginRight);
  EXPECT_EQ(areas[1].top, kMarginTop + 200 + kPanelGap);
  // By hand: x = 80 + 25/100 · 900 = 305; y = 64 + 200 − (5 + 10)/20 · 200 = 114 (and 330 below).
  const std::string svg = panels_part(render_svg(f));
  EXPECT_NE(svg.find("<circle cx=\"305.00\" cy=\"114.00\""), std::string::npos) << svg;
  EXPECT_NE(svg.find("<circle cx=\"305.00\" cy=\"330.00\""), std::string::npos) << svg;
  EXPECT_EQ(count(svg, "<circle"), 2u);

  Figure g;
  g.width = 1000;
  g.x_range = {{0.0, 100.0}};
  Panel q;
  q.y_range = {{0.0, 1.0}};
  q.lines.push_back({.label = "", .x = {0.0, 50.0, 100.0}, .y = {0.0, 1.0, 0.5}});
  g.panels.push_back(q);
  const auto lines = polylines(panels_part(render_svg(g)));
  ASSERT_EQ(lines.size(), 1u);
  ASSERT_EQ(lines[0].size(), 3u);
  const double top = layout(g)[0].top;  // no legend entries: still one row of margin
  EXPECT_DOUBLE_EQ(lines[0][0].first, 80.0);
  EXPECT_DOUBLE_EQ(lines[0][0].second, top + 200.0);
  EXPECT_DOUBLE_EQ(lines[0][1].first, 530.0);
  EXPECT_DOUBLE_EQ(lines[0][1].second, top);
  EXPECT_DOUBLE_EQ(lines[0][2].first, 980.0);
  EXPECT_DOUBLE_EQ(lines[0][2].second, top + 100.0);
}

// ---- decimation -------------------------------------------------------------------------------

TEST(Decimation, ASingleSpikeInAMillionPointsIsDrawn) {
  const std::size_t n = 1'000'000;
  Figure f;
  f.x_range = {{0.0, static_cast<double>(n)}};
  Panel p;
  LineSeries s{.label = "", .x = std::vector<double>(n), .y = std::vector<double>(n, 0.0)};
  for (std::size_t i = 0; i < n; ++i) s.x[i] = static_cast<double>(i);
  s.y[654'321] = 1000.0;
  s.y[123'456] = -10.0;
  p.lines.push_back(std::move(s));
  f.panels.push_back(std::move(p));
  const PlotArea a = layout(f)[0];
  EXPECT_EQ(a.y_min, -500.0);  // nice_scale(-10, 1000, 4): step 500
  EXPECT_EQ(a.y_max, 1000.0);
  const std::string svg = render_svg(f);
  expect_valid_svg(svg);
  const auto lines = polylines(panels_part(svg));
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_LE(lines[0].size(), 4 * static_cast<std::size_t>(a.width + 1));
  double top = 1e9, bottom = -1e9;
  for (const auto& [x, y] : lines[0]) {
    top = std::min(top, y);
    bottom = std::max(bottom, y);
  }
  EXPECT_NEAR(top, a.py(1000.0), 0.006);
  EXPECT_NEAR(bottom, a.py(-10.0), 0.006);
  EXPECT_LT(svg.size(), 200'000u);
}

TEST(Decimation, KeepsEachColumnsMinimumAndMaximum) {
  std::mt19937_64 rng(3);
  std::normal_distribution<double> noise(0, 1);
  const std::size_t n = 200'000;
  std::vector<double> x(n), y(n);
  for (std::size_t i = 0; i < n; ++i) {
    x[i] = 1e-3 * static_cast<double>(i);
    y[i] = noise(rng);
  }
  PlotArea a;
  a.left = 50;
  a.top = 10;
  a.width = 300;
  a.height = 100;
  a.x_min = 0;
  a.x_max = 200;
  a.y_min = -6;
  a.y_max = 6;
  const auto pieces = decimate_line(x, y, a);
  ASSERT_EQ(pieces.size(), 1u);
  // The extremes per column, computed independently.
  std::vector<double> col_min(300, 1e9), col_max(300, -1e9), got_min(300, 1e9), got_max(300, -1e9);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<std::size_t>(std::floor(a.px(x[i]) - a.left));
    col_min[c] = std::min(col_min[c], a.py(y[i]));
    col_max[c] = std::max(col_max[c], a.py(y[i]));
  }
  for (const auto& [X, Y] : pieces[0]) {
    const auto c = static_cast<std::size_t>(std::floor(X - a.left));
    got_min[c] = std::min(got_min[c], Y);
    got_max[c] = std::max(got_max[c], Y);
  }
  for (std::size_t c = 0; c < 300; ++c) {
    ASSERT_EQ(got_min[c], col_min[c]) << c;
    ASSERT_EQ(got_max[c], col_max[c]) << c;
  }
  EXPECT_LE(pieces[0].size(), 4u * 300u);
  // Vertices stay in data order.
  EXPECT_TRUE(std::is_sorted(pieces[0].begin(), pieces[0].end(),
                             [](const auto& p, const auto& q) { return p.first < q.first; }));
}

TEST(Decimation, NonFiniteValuesAreSkipped) {
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  Figure f;
  Panel p;
  p.lines.push_back({.label = "l", .x = {0, 1, 2, 3, 4, 5, 6}, .y = {0, 1, nan, 2, 3, inf, 4}});
  p.points.push_back({.label = "", .x = {0, nan, 2, 3}, .y = {1, 1, -inf, 2}});
  p.bands.push_back({.label = "", .x = {0, 1, 2, 3, 4}, .low = {-1, -1, nan, -1, -1}, .high = {1, 1, 1, 1, 1}});
  p.hlines.push_back({.label = "", .y = nan});
  f.panels.push_back(p);
  const PlotArea a = layout(f)[0];
  EXPECT_EQ(a.y_min, -2.0);  // nice_scale(-1, 4, 4): step 2
  EXPECT_EQ(a.y_max, 4.0);
  EXPECT_EQ(a.x_min, 0.0);
  EXPECT_EQ(a.x_max, 6.0);
  const std::string svg = render_svg(f);
  expect_valid_svg(svg);
  const std::string body = panels_part(svg);
  const auto lines = polylines(body);
  ASSERT_EQ(lines.size(), 2u);  // {0,1} and {3,4}; the lone 6 is a piece of one vertex (not drawn)
  EXPECT_EQ(lines[0].size(), 2u);
  EXPECT_EQ(lines[1].size(), 2u);
  EXPECT_EQ(count(body, "<circle"), 2u);
  EXPECT_EQ(count(body, "<polygon"), 2u);
}

// ---- the residual reader ----------------------------------------------------------------------

const std::string kHeader = "t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict\n";

std::string reader_error(const std::string& text) {
  std::istringstream in(text);
  try {
    ResidualReader r(in, "res.csv");
    ResidualRecord rec;
    while (r.next(rec)) {
    }
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

TEST(ResidualReader, ReadsWhatWriteResidualsWrites) {
  TempDir dir("plots_res");
  io::DatasetInfo info;
  info.trackers = {{.id = "st1", .q_B_S = Quaternion::identity(), .sigma = 1e-5},
                   {.id = "st2", .q_B_S = Quaternion::identity(), .sigma = 1e-5}};
  std::vector<app::StarVerdict> in;
  in.push_back({.t = 0.5, .tracker = 1, .index = 3, .star_id = "", .residual = {1e-6, -2e-6}, .sigma = 1e-5, .nis = 0.1,
                .rejected = false, .verdict = "accepted"});
  in.push_back({.t = 0.5, .tracker = 0, .index = 0, .star_id = "HIP 1", .residual = {3e-4, 0.0}, .sigma = 1e-5,
                .nis = 900.0, .rejected = true, .verdict = "star gate"});
  app::write_residuals(dir.path / "r.csv", info, in);
  ResidualReader r(dir.path / "r.csv");
  ResidualRecord rec;
  ASSERT_TRUE(r.next(rec));
  EXPECT_EQ(rec.tracker, "st2");
  EXPECT_EQ(rec.index, 3u);
  EXPECT_EQ(rec.star_id, "");
  EXPECT_EQ(rec.residual, Eigen::Vector2d(1e-6, -2e-6));
  EXPECT_FALSE(rec.rejected);
  EXPECT_EQ(r.line(), 2u);
  ASSERT_TRUE(r.next(rec));
  EXPECT_EQ(rec.star_id, "HIP 1");
  EXPECT_TRUE(rec.rejected);
  EXPECT_EQ(rec.verdict, "star gate");
  EXPECT_EQ(rec.nis, 900.0);
  EXPECT_FALSE(r.next(rec));
}

TEST(ResidualReader, ErrorsNameFileAndLine) {
  const std::string ok = "1,st1,0,,1e-6,2e-6,1e-5,0.1,0,accepted\n";
  EXPECT_EQ(reader_error(kHeader + ok), "");
  EXPECT_EQ(reader_error(kHeader), "");
  EXPECT_EQ(reader_error(kHeader + ok + "2,st1,0,,1e-6,2e-6,1e-5,0.1,2,accepted\n").rfind("res.csv:3: ", 0), 0u)
      << reader_error(kHeader + ok + "2,st1,0,,1e-6,2e-6,1e-5,0.1,2,accepted\n");
  EXPECT_NE(reader_error(kHeader + ok + "0.5,st1,0,,1e-6,2e-6,1e-5,0.1,0,accepted\n").find("res.csv:3: "),
            std::string::npos);
  EXPECT_NE(reader_error(kHeader + ok + "0.5,st1,0,,1e-6,2e-6,1e-5,0.1,0,accepted\n").find("backwards"),
            std::string::npos);
  EXPECT_EQ(reader_error(kHeader + "1,st1,1.5,,1e-6,2e-6,1e-5,0.1,0,accepted\n").rfind("res.csv:2: ", 0), 0u);
  EXPECT_EQ(reader_error(kHeader + "1,st1,-1,,1e-6,2e-6,1e-5,0.1,0,accepted\n").rfind("res.csv:2: ", 0), 0u);
  EXPECT_EQ(reader_error(kHeader + "1,st1,0,,1e-6,2e-6,0,0.1,0,accepted\n").rfind("res.csv:2: ", 0), 0u);
  EXPECT_EQ(reader_error(kHeader + "1,st1,0,,1e-6,2e-6,1e-5,-1,0,accepted\n").rfind("res.csv:2: ", 0), 0u);
  EXPECT_EQ(reader_error(kHeader + "1,st1,0,,nan,2e-6,1e-5,0.1,0,accepted\n").rfind("res.csv:2: ", 0), 0u);
  EXPECT_EQ(reader_error(kHeader + "1,st1,0,,1e-6,2e-6,1e-5,0.1,0\n").rfind("res.csv:2: ", 0), 0u);
  EXPECT_EQ(reader_error(kHeader + ok + ok + "1,st1,0,,1e-6,2e-6,1e-5,0.1,0,\n").rfind("res.csv:4: ", 0), 0u);
  EXPECT_EQ(reader_error("t,tracker,index\n1,a,0\n").rfind("res.csv:1: ", 0), 0u)
      << reader_error("t,tracker,index\n1,a,0\n");
  try {
    ResidualReader r(fs::path("/nonexistent/r.csv"));
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("/nonexistent/r.csv", 0), 0u);
  }
}

// ---- the evaluation plots ---------------------------------------------------------------------

struct Synthetic {
  fs::path truth, estimate, residuals;
};

// N estimate rows at 1 s against truth at 0.5 s; δθ, σ and the bias error known per row.
Synthetic write_synthetic(const fs::path& dir, std::size_t n, bool with_bias) {
  Synthetic s{dir / "truth.csv", dir / "est.csv", dir / "res.csv"};
  io::TruthWriter truth(s.truth, with_bias);
  for (std::size_t k = 0; k <= 2 * n; ++k) {
    const double t = 0.5 * static_cast<double>(k);
    AttitudeSample a;
    a.t = t;
    a.q_I_B = boxplus(Quaternion::identity(), Eigen::Vector3d(0.01 * t, -0.002 * t, 0.3));
    if (with_bias) a.bias_B = Eigen::Vector3d(1e-5, -2e-5, 3e-5);
    truth.write(a);
  }
  truth.commit();
  io::EstimateWriter est(s.estimate);
  for (std::size_t k = 0; k < n; ++k) {
    const double t = static_cast<double>(k);
    const Quaternion q_true = boxplus(Quaternion::identity(), Eigen::Vector3d(0.01 * t, -0.002 * t, 0.3));
    const Eigen::Vector3d dtheta(1e-5 * std::sin(t), 2e-5 * std::cos(t), -1e-5);
    io::EstimateRow row;
    row.t = t;
    row.q_I_B = boxplus(q_true, -dtheta);
    row.bias_B = Eigen::Vector3d(1.1e-5, -2e-5, 2.9e-5);
    row.sigma_att = Eigen::Vector3d(1e-5, 1e-5, 2e-5);
    row.sigma_bias_B = Eigen::Vector3d(1e-6, 1e-6, 1e-6);
    est.write(row);
  }
  est.commit();
  io::DatasetInfo info;
  info.trackers = {{.id = "st1", .q_B_S = Quaternion::identity(), .sigma = 1e-5}};
  std::vector<app::StarVerdict> res;
  for (std::size_t k = 0; k < n; ++k) {
    // Far enough apart (≥ 2 px) that thinning keeps every marker.
    const double r = 1e-5 * (static_cast<double>(k % 7) - 3.0);
    res.push_back({.t = static_cast<double>(k), .tracker = 0, .index = 0, .star_id = "", .residual = {r, -r},
                   .sigma = 1e-5, .nis = 1.0, .rejected = k % 5 == 4, .verdict = k % 5 == 4 ? "star gate" : "accepted"});
  }
  app::write_residuals(s.residuals, info, res);
  return s;
}

TEST(EvaluationPlots, WritesTheFourPlots) {
  TempDir dir("plots_eval");
  const std::size_t n = 40;
  const Synthetic s = write_synthetic(dir.path, n, true);
  const EvaluationPlots plots = write_evaluation_plots(dir.path, "run", s.truth, s.estimate, s.residuals);
  ASSERT_EQ(plots.files.size(), 4u);
  EXPECT_TRUE(plots.skipped.empty());
  EXPECT_EQ(plots.files[0], dir.path / "run-attitude-error.svg");
  EXPECT_EQ(plots.files[1], dir.path / "run-bias.svg");
  EXPECT_EQ(plots.files[2], dir.path / "run-residuals.svg");
  EXPECT_EQ(plots.files[3], dir.path / "run-nees.svg");
  for (const fs::path& f : plots.files) {
    SCOPED_TRACE(f.string());
    ASSERT_TRUE(fs::exists(f));
    expect_valid_svg(read_text(f), f);
  }
  // No temporaries left behind.
  std::size_t entries = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path)) ++entries;
  EXPECT_EQ(entries, 3u + 4u);

  // Attitude error: per axis one line of n samples (each in its own pixel column) and one band.
  {
    const std::string body = panels_part(read_text(plots.files[0]));
    const auto lines = polylines(body);
    ASSERT_EQ(lines.size(), 3u);
    for (const auto& l : lines) EXPECT_EQ(l.size(), n);
    EXPECT_EQ(count(body, "<polygon"), 3u);
    // z: δθ = −1e-5 rad = −2.0627 arcsec at every sample; all at one pixel height.
    for (const auto& v : lines[2]) EXPECT_NEAR(v.second, lines[2][0].second, 0.011);
  }
  // Bias: estimate and truth per axis.
  {
    const std::string body = panels_part(read_text(plots.files[1]));
    const auto lines = polylines(body);
    ASSERT_EQ(lines.size(), 6u);
    for (const auto& l : lines) EXPECT_EQ(l.size(), n);
    EXPECT_EQ(count(body, "<polygon"), 3u);
  }
  // Residuals: 32 accepted and 8 rejected per axis panel.
  {
    const std::string text = read_text(plots.files[2]);
    EXPECT_NE(text.find("accepted (32)"), std::string::npos);
    EXPECT_NE(text.find("rejected (8)"), std::string::npos);
    const std::string body = panels_part(text);
    EXPECT_EQ(count(body, "<circle"), 2u * 32u);
    // Each cross is two strokes: "M…L…M…L…".
    EXPECT_EQ(count(body, "M"), 2u * 8u * 2u);
  }
  // NEES: per-sample line and moving average, the χ² band, the window's interval and 3.
  {
    const std::string body = panels_part(read_text(plots.files[3]));
    const auto lines = polylines(body);
    ASSERT_EQ(lines.size(), 2u);
    EXPECT_EQ(lines[0].size(), n);
    EXPECT_EQ(lines[1].size(), n);
    EXPECT_EQ(count(body, "<polygon"), 1u);
    EXPECT_EQ(nees_window(n), 1u);
    EXPECT_EQ(lines[0], lines[1]);  // a window of one sample is the sample
  }
}

TEST(EvaluationPlots, SkipsWhatItCannotDraw) {
  TempDir dir("plots_skip");
  const Synthetic s = write_synthetic(dir.path, 10, false);
  const EvaluationPlots plots = write_evaluation_plots(dir.path, "x", s.truth, s.estimate, std::nullopt);
  ASSERT_EQ(plots.files.size(), 2u);
  EXPECT_EQ(plots.files[0].filename(), "x-attitude-error.svg");
  EXPECT_EQ(plots.files[1].filename(), "x-nees.svg");
  ASSERT_EQ(plots.skipped.size(), 2u);
  EXPECT_NE(plots.skipped[0].find("bias"), std::string::npos);
  EXPECT_NE(plots.skipped[1].find("residual"), std::string::npos);
  EXPECT_FALSE(fs::exists(dir.path / "x-bias.svg"));
  EXPECT_FALSE(fs::exists(dir.path / "x-residuals.svg"));
}

TEST(EvaluationPlots, BadResidualFileIsAnInputError) {
  TempDir dir("plots_bad");
  const Synthetic s = write_synthetic(dir.path, 10, true);
  {
    std::ofstream out(dir.path / "bad.csv");
    out << kHeader << "1,st1,0,,1e-6,2e-6,1e-5,0.1,yes,accepted\n";
  }
  try {
    write_evaluation_plots(dir.path, "x", s.truth, s.estimate, dir.path / "bad.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind((dir.path / "bad.csv").string() + ":2: ", 0), 0u) << e.what();
  }
}

TEST(NeesWindow, IsOddAndAboutOneFiftieth) {
  EXPECT_EQ(nees_window(0), 1u);
  EXPECT_EQ(nees_window(49), 1u);
  EXPECT_EQ(nees_window(100), 3u);
  EXPECT_EQ(nees_window(86400), 1729u);
}

// ---- log–log plots and the power-law fit --------------------------------------------------------

// The x positions of the centred texts (the bottom panel's tick labels, then the x label), by text.
std::vector<std::pair<std::string, double>> x_tick_labels(const std::string& svg) {
  std::vector<std::pair<std::string, double>> out;
  for (std::size_t p = svg.find("<text x=\""); p != std::string::npos; p = svg.find("<text x=\"", p + 1)) {
    const std::size_t close = svg.find('>', p);
    const std::string tag = svg.substr(p, close - p);
    if (tag.find("text-anchor=\"middle\"") == std::string::npos) continue;
    const std::size_t end = svg.find("</text>", close);
    out.emplace_back(svg.substr(close + 1, end - close - 1), std::stod(tag.substr(9)));
  }
  return out;
}

std::string circle_at(double x, double y) {
  char buf[80];
  std::snprintf(buf, sizeof buf, "<circle cx=\"%.2f\" cy=\"%.2f\"", x, y);
  return buf;
}

TEST(LogLog, APowerLawIsAStraightLineOfItsExponentsSlope) {
  Figure f;
  f.x_label = "span [h]";
  Panel p;
  p.y_label = "t [s]";
  LineSeries s;
  s.label = "t = 0.5 h^1.5";
  for (double x = 1.0; x <= 168.0; x *= 1.3) {
    s.x.push_back(x);
    s.y.push_back(0.5 * std::pow(x, 1.5));
  }
  p.lines.push_back(s);
  f.panels.push_back(p);
  const std::string svg = render_loglog_svg(f);
  expect_valid_svg(svg);
  // Decades: x in [1, 146.2] (1.3¹⁹) → 1 … 1000; y in [0.5, 884] → 0.1 … 1000.
  const auto labels = x_tick_labels(panels_part(svg));
  std::vector<std::string> names;
  for (const auto& [name, x] : labels) names.push_back(name);
  ASSERT_GE(names.size(), 4u);
  EXPECT_EQ(std::vector<std::string>(names.begin(), names.begin() + 4), (std::vector<std::string>{"1", "10", "100", "1000"}));
  // Equal spacing of the decades (a log axis), from the rendered labels.
  const double decade_px_x = labels[1].second - labels[0].second;
  EXPECT_NEAR(labels[2].second - labels[1].second, decade_px_x, 0.01);
  EXPECT_NEAR(labels[3].second - labels[2].second, decade_px_x, 0.01);
  const std::vector<PlotArea> areas = loglog_layout(f);
  ASSERT_EQ(areas.size(), 1u);
  EXPECT_DOUBLE_EQ(areas[0].x_min, 0.0);
  EXPECT_DOUBLE_EQ(areas[0].x_max, 3.0);
  EXPECT_DOUBLE_EQ(areas[0].y_min, -1.0);
  EXPECT_DOUBLE_EQ(areas[0].y_max, 3.0);
  const double decade_px_y = areas[0].height / 4.0;
  // Every drawn vertex is on one straight line of slope −1.5 · decade_px_y / decade_px_x (pixel y
  // grows downwards), through x = 1 at the first label.
  const auto lines = polylines(panels_part(svg));
  ASSERT_EQ(lines.size(), 1u);
  ASSERT_GE(lines[0].size(), 10u);
  const double slope = -1.5 * decade_px_y / decade_px_x;
  const auto [x0, y0] = lines[0].front();
  EXPECT_NEAR(x0, labels[0].second, 0.01);
  for (const auto& [x, y] : lines[0]) EXPECT_NEAR(y, y0 + slope * (x - x0), 0.02);
}

TEST(LogLog, NonPositiveValuesBreakTheLineAndFixedRangesAreKept) {
  Figure f;
  f.x_range = {{1.0, 1e4}};
  Panel p;
  p.y_range = {{1e-3, 1e3}};
  p.lines.push_back({.label = "", .x = {1, 10, 100, 1000, 1e4}, .y = {1, 2, 0.0, 4, 5}});
  p.points.push_back({.label = "", .x = {10, -1, 100}, .y = {1, 1, -5}});
  p.hlines.push_back({.label = "", .y = -1.0});
  f.panels.push_back(p);
  const std::string svg = render_loglog_svg(f);
  expect_valid_svg(svg);
  const auto lines = polylines(panels_part(svg));
  ASSERT_EQ(lines.size(), 2u);  // (1, 10) and (1000, 10⁴): the zero breaks it
  EXPECT_EQ(lines[0].size(), 2u);
  EXPECT_EQ(lines[1].size(), 2u);
  EXPECT_EQ(count(panels_part(svg), "<circle"), 1u);  // only (10, 1)
  const PlotArea a = loglog_layout(f)[0];
  EXPECT_DOUBLE_EQ(a.x_min, 0.0);
  EXPECT_DOUBLE_EQ(a.x_max, 4.0);
  EXPECT_DOUBLE_EQ(a.y_min, -3.0);
  EXPECT_DOUBLE_EQ(a.y_max, 3.0);
  // The point (10, 1) by hand: a quarter of the width, half the height.
  EXPECT_NE(svg.find(circle_at(a.left + a.width / 4, a.top + a.height / 2)), std::string::npos);
  for (const char* label : {">0.001<", ">0.01<", ">0.1<", ">1<", ">10<", ">100<", ">1000<", ">10000<"}) {
    EXPECT_NE(svg.find(label), std::string::npos) << label;
  }
}

TEST(LogLog, FarDecadesAreLabelledWithAnExponent) {
  Figure f;
  Panel p;
  p.points.push_back({.label = "", .x = {1e-9, 1e9}, .y = {1e7, 1e8}});
  f.panels.push_back(p);
  const std::string svg = render_loglog_svg(f);
  expect_valid_svg(svg);
  for (const char* label : {">1e-9<", ">1e-5<", ">0.0001<", ">100000<", ">1e6<", ">1e9<", ">1e7<", ">1e8<"}) {
    EXPECT_NE(svg.find(label), std::string::npos) << label;
  }
}

TEST(PowerLaw, RecoversAnExactLawAndMatchesAnIndependentLeastSquares) {
  const std::vector<double> x = {3600, 21600, 86400, 259200, 604800};
  std::vector<double> y;
  for (const double v : x) y.push_back(2e-5 * std::pow(v, 1.07));
  const auto exact = fit_power_law(x, y);
  ASSERT_TRUE(exact.has_value());
  EXPECT_NEAR(exact->exponent, 1.07, 1e-12);
  EXPECT_NEAR(exact->coefficient / 2e-5, 1.0, 1e-10);
  EXPECT_EQ(exact->points, 5u);
  // Scattered data: against the normal equations of [1 ln x] β = ln y solved by Eigen-free
  // Cramer's rule in natural logarithms (the fit works in log10; the slope is the same).
  const std::vector<double> ys = {0.09, 0.41, 1.9, 5.2, 13.0};
  double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double a = std::log(x[i]), b = std::log(ys[i]);
    n += 1;
    sx += a;
    sy += b;
    sxx += a * a;
    sxy += a * b;
  }
  const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
  const double intercept = (sy - slope * sx) / n;
  const auto fit = fit_power_law(x, ys);
  ASSERT_TRUE(fit.has_value());
  EXPECT_NEAR(fit->exponent, slope, 1e-9);
  EXPECT_NEAR(std::log(fit->coefficient), intercept, 1e-8);
}

TEST(PowerLaw, IgnoresUnusablePairsAndNeedsTwoDistinctX) {
  const auto fit = fit_power_law({1, 0, 10, -3, 100, std::numeric_limits<double>::quiet_NaN()}, {2, 5, 20, 5, 200, 1});
  ASSERT_TRUE(fit.has_value());
  EXPECT_EQ(fit->points, 3u);
  EXPECT_NEAR(fit->exponent, 1.0, 1e-12);
  EXPECT_NEAR(fit->coefficient, 2.0, 1e-12);
  EXPECT_FALSE(fit_power_law({5, 5, 5}, {1, 2, 3}).has_value());
  EXPECT_FALSE(fit_power_law({5}, {1}).has_value());
  EXPECT_FALSE(fit_power_law({}, {}).has_value());
}

}  // namespace
}  // namespace hamilton::cli
