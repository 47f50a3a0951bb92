// The scaling curve's plot and fit (issue 15, target 6): reads the CSV that scripts/scaling.sh
// writes (span_s,method,wall_s,cpu_s,max_rss_kb[,exit_status]), fits a power law to wall time,
// CPU time and peak memory against the span for each method (least squares of log y on log x,
// hamilton::cli::fit_power_law), writes the log–log SVG with the project's plotting code
// (app/plots.hpp, render_loglog_svg) and prints the exponents as a Markdown table.
//
// Usage: scaling_plot [--no-wall] SCALING_CSV OUT_SVG
//   --no-wall  leave the wall-time panel out (for runs on a loaded machine at low priority, where
//              wall time measures the load, not the program; CPU time and memory do not)
// Rows whose measurements are empty (a failed run: scripts/scaling.sh leaves them empty and puts
// the exit status last) are listed as failed and left out of the fits. A malformed file is an
// error "FILE:LINE: what is wrong" with exit status 1; nothing is written then.
#include <hamilton/app/plots.hpp>

#include <fmt/core.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <exception>
#include <fstream>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <system_error>
#include <vector>

namespace {

using namespace hamilton::cli;

struct Row {
  double span_s = 0;
  std::string method;
  std::optional<double> wall_s, cpu_s, rss_kb;
  std::string status;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out(1);
  for (const char c : line) {
    if (c == ',') {
      out.emplace_back();
    } else if (c != '\r') {
      out.back() += c;
    }
  }
  return out;
}

std::string where(const std::string& file, std::size_t line) {
  std::string s = file;
  s += ':';
  s += std::to_string(line);
  s += ": ";
  return s;
}

std::optional<double> number(const std::string& text, const std::string& file, std::size_t line, const char* column) {
  if (text.empty()) return std::nullopt;
  double v = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(v) || v < 0) {
    std::string msg = where(file, line);
    msg += column;
    msg += " is not a non-negative number: '";
    msg += text;
    msg += '\'';
    throw std::runtime_error(msg);
  }
  return v;
}

std::vector<Row> read_rows(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file + ": cannot open");
  std::string line;
  std::size_t n = 0;
  if (!std::getline(in, line)) throw std::runtime_error(where(file, 1) + "empty file (expected a header)");
  ++n;
  const std::vector<std::string> header = split(line);
  const std::vector<std::string> expected = {"span_s", "method", "wall_s", "cpu_s", "max_rss_kb"};
  if (header.size() < expected.size() || !std::equal(expected.begin(), expected.end(), header.begin())) {
    throw std::runtime_error(where(file, 1) + "expected the header span_s,method,wall_s,cpu_s,max_rss_kb[,exit_status]");
  }
  std::vector<Row> rows;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> f = split(line);
    if (f.size() != header.size()) {
      throw std::runtime_error(where(file, n) + fmt::format("{} fields, the header has {}", f.size(), header.size()));
    }
    Row r;
    const std::optional<double> span = number(f[0], file, n, "span_s");
    if (!span || *span <= 0) throw std::runtime_error(where(file, n) + "span_s must be > 0");
    r.span_s = *span;
    r.method = f[1];
    if (r.method.empty()) throw std::runtime_error(where(file, n) + "empty method");
    r.wall_s = number(f[2], file, n, "wall_s");
    r.cpu_s = number(f[3], file, n, "cpu_s");
    r.rss_kb = number(f[4], file, n, "max_rss_kb");
    if (f.size() > 5) r.status = f[5];
    rows.push_back(std::move(r));
  }
  if (rows.empty()) throw std::runtime_error(where(file, n) + "no data rows");
  return rows;
}

const char* color_of(std::size_t i) {
  static const char* colors[] = {"#1f77b4", "#2ca02c", "#d62728", "#9467bd", "#ff7f0e", "#8c564b"};
  return colors[i % 6];
}

struct Quantity {
  const char* name;
  const char* y_label;
  std::optional<double> Row::*field;
  double scale;  // to the plotted unit
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  bool wall = true;
  if (!args.empty() && args.front() == "--no-wall") {
    wall = false;
    args.erase(args.begin());
  }
  if (args.size() != 2) {
    std::fprintf(stderr, "usage: scaling_plot [--no-wall] SCALING_CSV OUT_SVG\n");
    return 2;
  }
  try {
    const std::vector<Row> rows = read_rows(args[0]);
    std::vector<std::string> methods;
    for (const Row& r : rows) {
      if (std::find(methods.begin(), methods.end(), r.method) == methods.end()) methods.push_back(r.method);
    }
    const Quantity quantities[] = {{"wall time", "wall [s]", &Row::wall_s, 1.0},
                                   {"CPU time", "CPU (user+sys) [s]", &Row::cpu_s, 1.0},
                                   {"peak memory", "max RSS [MB]", &Row::rss_kb, 1.0 / 1024.0}};
    Figure fig;
    fig.title = "hamilton estimate against the record length (full-day scenario, log-log)";
    fig.x_label = "record length [h]";
    fig.panel_height = 220;
    fmt::print("| method | quantity | exponent | at the longest span | spans |\n|---|---|---|---|---|\n");
    for (const Quantity& q : quantities) {
      if (!wall && q.field == &Row::wall_s) continue;
      Panel panel;
      panel.y_label = q.y_label;
      for (std::size_t m = 0; m < methods.size(); ++m) {
        // The measurements of this method, in span order (several runs per span: all kept).
        std::multimap<double, double> points;
        for (const Row& r : rows) {
          if (r.method == methods[m] && (r.*q.field)) points.emplace(r.span_s / 3600.0, *(r.*q.field) * q.scale);
        }
        std::vector<double> x, y;
        for (const auto& [a, b] : points) {
          x.push_back(a);
          y.push_back(b);
        }
        panel.points.push_back({.label = methods[m], .x = x, .y = y, .color = color_of(m), .size = 3.0});
        // The line through the per-span minimum (the least disturbed run).
        std::map<double, double> best;
        for (const auto& [a, b] : points) {
          auto [it, inserted] = best.emplace(a, b);
          if (!inserted) it->second = std::min(it->second, b);
        }
        LineSeries line{.label = "", .x = {}, .y = {}, .color = color_of(m), .width = 1.5};
        for (const auto& [a, b] : best) {
          line.x.push_back(a);
          line.y.push_back(b);
        }
        panel.lines.push_back(line);
        const std::optional<PowerLawFit> fit = fit_power_law(x, y);
        if (fit && !best.empty()) {
          LineSeries f{.label = "least-squares power law", .x = {}, .y = {}, .color = color_of(m), .width = 1.0, .dashed = true};
          for (const double a : {best.begin()->first, best.rbegin()->first}) {
            f.x.push_back(a);
            f.y.push_back(fit->coefficient * std::pow(a, fit->exponent));
          }
          panel.lines.push_back(f);
          fmt::print("| {} | {} | {:.2f} | {:.4g} {} | {} |\n", methods[m], q.name, fit->exponent, best.rbegin()->second,
                     q.scale == 1.0 ? "s" : "MB", fit->points);
        } else {
          fmt::print("| {} | {} | (fewer than two spans) | | {} |\n", methods[m], q.name, x.size());
        }
      }
      fig.panels.push_back(std::move(panel));
    }
    for (const Row& r : rows) {
      if (!r.wall_s || !r.cpu_s || !r.rss_kb) {
        fmt::print("failed: {} at {:g} s (exit status {})\n", r.method, r.span_s, r.status.empty() ? "?" : r.status);
      }
    }
    write_loglog_svg(args[1], fig);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "scaling_plot: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
