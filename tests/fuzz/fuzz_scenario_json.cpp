// libFuzzer target: arbitrary bytes as a simulator scenario (JSON). Bad input must be an
// InputError (FILE:LINE); anything else is a bug. An accepted scenario must be valid and survive
// format → parse with the same content.
#include <hamilton/core/input_error.hpp>
#include <hamilton/sim/simulate.hpp>

#include <cstddef>
#include <cstdint>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  hamilton::sim::Scenario s;
  try {
    s = hamilton::sim::parse_scenario(text, "fuzz.json");
  } catch (const hamilton::InputError&) {
    return 0;
  }
  hamilton::sim::validate_scenario(s);  // an accepted scenario is valid: throwing here is a bug
  const hamilton::sim::Scenario back = hamilton::sim::parse_scenario(hamilton::sim::format_scenario(s), "back.json");
  const bool same = back.name == s.name && back.epoch == s.epoch && back.duration == s.duration &&
                    back.attitude.kind == s.attitude.kind && back.attitude.slews.size() == s.attitude.slews.size() &&
                    back.trackers.size() == s.trackers.size() && back.gyro.arw == s.gyro.arw &&
                    back.gyro.rate_hz == s.gyro.rate_hz;
  if (!same) __builtin_trap();
  return 0;
}
