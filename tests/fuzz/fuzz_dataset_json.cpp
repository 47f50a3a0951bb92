// libFuzzer target: arbitrary bytes as dataset.json. Bad input must be an InputError; anything else
// is a bug. A document that parses must also survive format → parse unchanged (the writer accepts
// whatever the reader accepts, and the round trip is exact).
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

namespace {
bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }
bool same_quaternion(const hamilton::Quaternion& a, const hamilton::Quaternion& b) {
  return same_bits(a.x(), b.x()) && same_bits(a.y(), b.y()) && same_bits(a.z(), b.z()) && same_bits(a.w(), b.w());
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  hamilton::io::DatasetInfo info;
  try {
    info = hamilton::io::parse_dataset_info(text);
  } catch (const hamilton::InputError&) {
    return 0;
  }
  // Accepted: writing it back must work (no exception at all) and give the same content.
  const hamilton::io::DatasetInfo back = hamilton::io::parse_dataset_info(hamilton::io::format_dataset_info(info));
  bool same = back.name == info.name && back.epoch == info.epoch && back.reference_frame == info.reference_frame &&
              back.gyro_file == info.gyro_file && back.stars_file == info.stars_file &&
              back.attitudes_file == info.attitudes_file && back.truth_file == info.truth_file &&
              same_quaternion(back.gyro.q_B_G, info.gyro.q_B_G) &&
              same_bits(back.gyro.arw, info.gyro.arw) && same_bits(back.gyro.rrw, info.gyro.rrw) &&
              back.gyro.bias_sigma.has_value() == info.gyro.bias_sigma.has_value() &&
              (!info.gyro.bias_sigma || same_bits(*back.gyro.bias_sigma, *info.gyro.bias_sigma)) &&
              back.trackers.size() == info.trackers.size();
  for (std::size_t i = 0; same && i < info.trackers.size(); ++i) {
    same = back.trackers[i].id == info.trackers[i].id && same_quaternion(back.trackers[i].q_B_S, info.trackers[i].q_B_S) &&
           same_bits(back.trackers[i].sigma, info.trackers[i].sigma);
    for (int c = 0; same && c < 3; ++c) {
      same = same_bits(back.trackers[i].attitude_sigma[c], info.trackers[i].attitude_sigma[c]);
    }
  }
  if (!same) __builtin_trap();
  return 0;
}
