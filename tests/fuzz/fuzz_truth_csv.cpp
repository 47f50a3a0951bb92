// libFuzzer target: arbitrary bytes as truth.csv, and the same bytes as an estimate file (the two
// quaternion-carrying CSV readers). Bad input must be an InputError; anything else is a bug.
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  {
    std::istringstream in(text);
    try {
      hamilton::io::TruthReader reader(in, "truth.csv");
      hamilton::AttitudeSample s;
      while (reader.next(s)) {
        if (!(std::abs(s.q_I_B.norm() - 1.0) <= 2 * hamilton::io::kQuaternionNormTolerance)) __builtin_trap();
        if (s.bias_B.has_value() != reader.has_bias()) __builtin_trap();
        if (s.bias_B && !s.bias_B->allFinite()) __builtin_trap();
      }
    } catch (const hamilton::InputError&) {
    }
  }
  {
    std::istringstream in(text);
    try {
      hamilton::io::EstimateReader reader(in, "estimate.csv");
      hamilton::io::EstimateRow r;
      while (reader.next(r)) {
        if (!(std::abs(r.q_I_B.norm() - 1.0) <= 2 * hamilton::io::kQuaternionNormTolerance)) __builtin_trap();
        if (r.q_I_B.w() < 0.0 || r.sigma_att.minCoeff() < 0.0 || r.sigma_bias_B.minCoeff() < 0.0) __builtin_trap();
        if (r.cov_att_offdiag.has_value() != reader.has_cov_att_offdiag()) __builtin_trap();
        if (r.cov_att_offdiag && !r.cov_att_offdiag->allFinite()) __builtin_trap();
      }
    } catch (const hamilton::InputError&) {
    }
  }
  return 0;
}
