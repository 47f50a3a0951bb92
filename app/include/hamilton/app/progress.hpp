// Progress lines on stderr for long steps of the hamilton program.
//
// Shown only when stderr is a terminal and --quiet is not given, and only for a step that has run
// for more than two seconds (short runs stay silent). Updates are throttled to four per second and
// overwrite one line ("\r", erase to the end of the line); done() clears it. Not thread-safe (one
// per run).
#pragma once

#include <chrono>
#include <cstdio>
#include <functional>
#include <string>
#include <string_view>

namespace hamilton::cli {

class Progress {
 public:
  using Clock = std::chrono::steady_clock;

  /// enabled = false makes every call a no-op. `enabled` is further restricted to a terminal
  /// stderr.
  explicit Progress(bool enabled);
  /// For tests: writes to `out` (whether or not it is a terminal) and reads the time from `now`.
  Progress(bool enabled, std::FILE* out, std::function<Clock::time_point()> now);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  /// Reports `fraction` ∈ [0, 1] of `stage` done (negative: unknown). The step is named by the
  /// text before the first ':' ("batch: window 2/5, iteration 3" belongs to step "batch"); a new
  /// step restarts the two-second delay, new detail within a step does not.
  void update(std::string_view stage, double fraction);
  /// Clears the progress line, if one is shown.
  void done();

 private:
  bool enabled_ = false;
  std::FILE* out_ = stderr;
  std::function<Clock::time_point()> now_;
  bool shown_ = false;
  std::string step_;   // the step the delay is measured for
  std::string stage_;  // the text shown
  Clock::time_point stage_start_{};
  Clock::time_point last_print_{};
};

}  // namespace hamilton::cli
