// Progress lines on stderr for long steps of the hamilton program.
//
// Shown only when stderr is a terminal and --quiet is not given, and only for a step that has run
// for more than two seconds (short runs stay silent). Updates are throttled to a few per second and
// overwrite one line; done() clears it. Not thread-safe (one per run).
#pragma once

#include <chrono>
#include <string>
#include <string_view>

namespace hamilton::cli {

class Progress {
 public:
  /// enabled = false makes every call a no-op. `enabled` is further restricted to a terminal.
  explicit Progress(bool enabled);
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
  bool shown_ = false;
  std::string step_;   // the step the delay is measured for
  std::string stage_;  // the text shown
  std::chrono::steady_clock::time_point stage_start_{};
  std::chrono::steady_clock::time_point last_print_{};
};

}  // namespace hamilton::cli
