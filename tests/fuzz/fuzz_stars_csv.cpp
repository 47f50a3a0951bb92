// libFuzzer target: arbitrary bytes as stars.csv, read against two trackers "st1" and "st2".
// Bad input must be an InputError; anything else is a bug.
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::vector<hamilton::StarTracker> trackers = [] {
    std::vector<hamilton::StarTracker> t(2);
    t[0].id = "st1";
    t[0].sigma = 1e-5;
    t[1].id = "st2";
    t[1].sigma = 2e-5;
    return t;
  }();
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    hamilton::io::StarReader reader(in, "stars.csv", trackers);
    hamilton::StarExposure e;
    bool first = true;
    double last_t = 0.0;
    while (reader.next(e)) {
      // What the reader promises: non-empty exposures, known trackers, non-decreasing time,
      // unit vectors within tolerance, positive sigma.
      if (e.stars.empty() || e.tracker >= trackers.size() || !std::isfinite(e.t)) __builtin_trap();
      if (!first && !(e.t >= last_t)) __builtin_trap();
      for (const auto& s : e.stars) {
        if (!(std::abs(s.b_S.norm() - 1.0) <= 2 * hamilton::io::kUnitVectorTolerance)) __builtin_trap();
        if (!(std::abs(s.r_I.norm() - 1.0) <= 2 * hamilton::io::kUnitVectorTolerance)) __builtin_trap();
        if (!(s.sigma > 0.0) || !std::isfinite(s.sigma)) __builtin_trap();
      }
      first = false;
      last_t = e.t;
    }
  } catch (const hamilton::InputError&) {
  }
  return 0;
}
