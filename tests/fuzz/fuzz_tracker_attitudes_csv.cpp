// libFuzzer target: arbitrary bytes as tracker_attitudes.csv, read against two trackers, "st1"
// with a default attitude σ and "st2" without. Bad input must be an InputError; anything else is
// a bug.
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
    t[0].attitude_sigma = Eigen::Vector3d(1e-5, 1e-5, 8e-5);
    t[1].id = "st2";
    t[1].sigma = 2e-5;
    return t;
  }();
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    hamilton::io::TrackerAttitudeReader reader(in, "tracker_attitudes.csv", trackers);
    hamilton::TrackerAttitude a;
    bool first = true;
    double last_t = 0.0;
    while (reader.next(a)) {
      // What the reader promises: known trackers, finite non-decreasing time, a unit quaternion
      // within tolerance, a diagonal covariance with σ in the star σ range.
      if (a.tracker >= trackers.size() || !std::isfinite(a.t)) __builtin_trap();
      if (!first && !(a.t >= last_t)) __builtin_trap();
      if (!(std::abs(a.q_I_S.norm() - 1.0) <= 2 * hamilton::io::kQuaternionNormTolerance)) __builtin_trap();
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
          const double c = a.cov_S(i, j);
          if (i != j && c != 0.0) __builtin_trap();
          if (i == j && !(c >= hamilton::io::kMinStarSigma * hamilton::io::kMinStarSigma &&
                          c <= hamilton::io::kMaxStarSigma * hamilton::io::kMaxStarSigma)) {
            __builtin_trap();
          }
        }
      }
      first = false;
      last_t = a.t;
    }
  } catch (const hamilton::InputError&) {
  }
  return 0;
}
