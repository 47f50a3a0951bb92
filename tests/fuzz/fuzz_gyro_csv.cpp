// libFuzzer target: arbitrary bytes as gyro.csv. Bad input must be an InputError; anything else
// (another exception, a crash, a sanitizer report, a sample that breaks the reader's guarantees)
// is a bug.
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    hamilton::io::GyroReader reader(in, "gyro.csv");
    hamilton::GyroSample s;
    bool first = true;
    double last_t = 0.0;
    while (reader.next(s)) {
      // What the reader promises: finite values, strictly increasing time.
      if (!std::isfinite(s.t) || !s.omega_G.allFinite()) __builtin_trap();
      if (!first && !(s.t > last_t)) __builtin_trap();
      first = false;
      last_t = s.t;
    }
  } catch (const hamilton::InputError&) {
  }
  return 0;
}
