// libFuzzer target for the AEM reader: any byte string must give either a message that satisfies
// the reader's documented invariants or a hamilton::InputError; anything else is a bug.
#include <hamilton/io/aem.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    const hamilton::io::AemMessage msg = hamilton::io::parse_aem_string(text, "fuzz.aem", "2000-01-01T00:00:00Z");
    if (msg.segments.empty()) __builtin_trap();
    for (const hamilton::io::AemSegment& seg : msg.segments) {
      if (seg.records.empty() || !(seg.start_t <= seg.stop_t)) __builtin_trap();
      double previous = -INFINITY;
      for (const hamilton::io::AemRecord& r : seg.records) {
        if (!std::isfinite(r.t) || !(r.t > previous) || r.t < seg.start_t || r.t > seg.stop_t) __builtin_trap();
        if (!r.q_A_B.is_unit(1e-12)) __builtin_trap();
        previous = r.t;
      }
      // Both frame roles: exactly one succeeds per name, and samples stay unit.
      for (const std::string& frame : {seg.metadata.ref_frame_a, seg.metadata.ref_frame_b}) {
        const auto samples = hamilton::io::to_q_inertial_body(seg, frame);
        if (samples.size() != seg.records.size()) __builtin_trap();
        for (const auto& s : samples) {
          if (!s.q_I_B.is_unit(1e-12)) __builtin_trap();
        }
      }
    }
  } catch (const hamilton::InputError&) {
  }
  return 0;
}
