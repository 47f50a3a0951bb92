#include <hamilton/app/progress.hpp>

#include <fmt/core.h>

#include <cstdio>
#include <utility>
#include <unistd.h>

namespace hamilton::cli {

Progress::Progress(bool enabled)
    : Progress(enabled && isatty(fileno(stderr)) != 0, stderr, [] { return Clock::now(); }) {}

Progress::Progress(bool enabled, std::FILE* out, std::function<Clock::time_point()> now)
    : enabled_(enabled), out_(out), now_(std::move(now)) {}

Progress::~Progress() { done(); }

void Progress::update(std::string_view stage, double fraction) {
  if (!enabled_) return;
  const auto now = now_();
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
    fmt::print(out_, "\r\033[K{}: {:5.1f}%  ({:.0f} s)", stage_, 100.0 * fraction, elapsed);
  } else {
    fmt::print(out_, "\r\033[K{}…  ({:.0f} s)", stage_, elapsed);
  }
  std::fflush(out_);
  shown_ = true;
}

void Progress::done() {
  if (!shown_) return;
  fmt::print(out_, "\r\033[K");
  std::fflush(out_);
  shown_ = false;
}

}  // namespace hamilton::cli
