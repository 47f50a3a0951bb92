#include "progress.hpp"

#include <fmt/core.h>

#include <cstdio>
#include <unistd.h>

namespace hamilton::cli {

Progress::Progress(bool enabled) : enabled_(enabled && isatty(fileno(stderr)) != 0) {}

Progress::~Progress() { done(); }

void Progress::update(std::string_view stage, double fraction) {
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  const std::string_view step = stage.substr(0, stage.find(':'));
  if (step != step_) {
    if (shown_) done();
    step_ = std::string(step);
    stage_start_ = now;
  }
  stage_ = std::string(stage);
  using std::chrono::milliseconds;
  if (now - stage_start_ < std::chrono::seconds(2)) return;
  if (shown_ && now - last_print_ < milliseconds(250) && fraction < 1.0) return;
  last_print_ = now;
  const double elapsed = std::chrono::duration<double>(now - stage_start_).count();
  if (fraction >= 0.0) {
    fmt::print(stderr, "\r\033[K{}: {:5.1f}%  ({:.0f} s)", stage_, 100.0 * fraction, elapsed);
  } else {
    fmt::print(stderr, "\r\033[K{}…  ({:.0f} s)", stage_, elapsed);
  }
  std::fflush(stderr);
  shown_ = true;
}

void Progress::done() {
  if (!shown_) return;
  fmt::print(stderr, "\r\033[K");
  std::fflush(stderr);
  shown_ = false;
}

}  // namespace hamilton::cli
