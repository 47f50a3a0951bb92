// hamilton — private helpers of io's JSON readers (dataset.json, the calibration file): a value of
// a document parsed with internal::parse_located_json, located by its JSON pointer, and the
// checks that turn a wrong value into InputError "FILE:LINE: name: what is wrong". Not
// installed; only io/src includes it.
#pragma once

#include <hamilton/core/input_error.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/internal/json_lines.hpp>
#include <hamilton/internal/text.hpp>
#include <hamilton/io/dataset.hpp>

#include <Eigen/Core>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <initializer_list>
#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace hamilton::io::detail {

using json = nlohmann::json;
using internal::escape_pointer_token;

// A value of the document with its JSON pointer (for its line) and its name as users read it
// ("star_trackers[0].sigma").
struct Node {
  const json* value;
  std::string path;
  std::string name;
};

class Checker {
 public:
  Checker(std::string file, const std::map<std::string, std::size_t>& lines) : file_(std::move(file)), lines_(lines) {}

  std::size_t line_of(const Node& n) const {
    const auto it = lines_.find(n.path);
    return it == lines_.end() ? 0 : it->second;
  }
  [[noreturn]] void fail(const Node& n, const std::string& message) const {
    throw InputError(file_, line_of(n), n.name.empty() ? message : n.name + ": " + message);
  }

  std::optional<Node> find(const Node& object, const std::string& key) const {
    const auto it = object.value->find(key);
    if (it == object.value->end()) return std::nullopt;
    return Node{&*it, object.path + "/" + escape_pointer_token(key), object.name.empty() ? key : object.name + "." + key};
  }
  Node get(const Node& object, const std::string& key, const std::string& hint = "") const {
    if (auto n = find(object, key)) return *n;
    fail(object, fmt::format("missing key '{}'{}", key, hint.empty() ? "" : " (" + hint + ")"));
  }
  Node element(const Node& array, std::size_t i) const {
    return Node{&(*array.value)[i], array.path + "/" + std::to_string(i), fmt::format("{}[{}]", array.name, i)};
  }

  void expect(const Node& n, json::value_t type, const char* what) const {
    const bool ok = type == json::value_t::number_float ? n.value->is_number() : n.value->type() == type;
    if (!ok) fail(n, fmt::format("expected {}, found {}", what, type_name(*n.value)));
  }
  const json& object(const Node& n) const {
    expect(n, json::value_t::object, "an object");
    return *n.value;
  }
  std::string string(const Node& n) const {
    expect(n, json::value_t::string, "a string");
    return n.value->get<std::string>();
  }
  double number(const Node& n) const {
    expect(n, json::value_t::number_float, "a number");
    return n.value->get<double>();
  }
  // A value in [lo, hi] [unit]; with zero_allowed also exactly 0. The message states the range
  // and the reason (`why`), so that a user with an unusual sensor knows what the limit protects.
  double number_in_range(const Node& n, double lo, double hi, const char* unit, bool zero_allowed,
                         const char* why) const {
    const double v = number(n);
    if (zero_allowed && v == 0.0) return v;
    if (!(v >= lo && v <= hi)) {
      fail(n, fmt::format("must be {}in [{:g}, {:g}]{}{} ({}), found {}", zero_allowed ? "0 or " : "", lo, hi,
                          *unit ? " " : "", unit, why, v));
    }
    return v;
  }
  // A value in [−bound, bound] [unit] (unit may be empty: dimensionless).
  double number_within(const Node& n, double bound, const char* unit, const char* why) const {
    return number_in_range(n, -bound, bound, unit, false, why);
  }
  // An array of exactly 3 numbers, each in [−bound, bound].
  Eigen::Vector3d vector3_within(const Node& n, double bound, const char* unit, const char* why) const {
    expect(n, json::value_t::array, "an array of 3 numbers");
    if (n.value->size() != 3) fail(n, fmt::format("expected an array of 3 numbers, found {} values", n.value->size()));
    Eigen::Vector3d v;
    for (std::size_t i = 0; i < 3; ++i) v[static_cast<Eigen::Index>(i)] = number_within(element(n, i), bound, unit, why);
    return v;
  }
  // An array of exactly 3 numbers, each in [lo, hi] [unit] (see number_in_range).
  Eigen::Vector3d vector3_in_range(const Node& n, double lo, double hi, const char* unit, const char* why) const {
    array_of(n, 3, "3 numbers");
    Eigen::Vector3d v;
    for (std::size_t i = 0; i < 3; ++i) {
      v[static_cast<Eigen::Index>(i)] = number_in_range(element(n, i), lo, hi, unit, false, why);
    }
    return v;
  }
  // 3 rows of 3 numbers with a zero diagonal and off-diagonal elements in [−bound, bound]
  // (dimensionless): the misalignment part of the gyro's K.
  Eigen::Matrix3d misalignment(const Node& n, double bound, const char* why) const {
    const char* shape = "3 rows of 3 numbers [[0, m_xy, m_xz], [m_yx, 0, m_yz], [m_zx, m_zy, 0]]";
    expect(n, json::value_t::array, shape);
    if (n.value->size() != 3) fail(n, fmt::format("expected {}, found {} rows", shape, n.value->size()));
    Eigen::Matrix3d m;
    for (std::size_t i = 0; i < 3; ++i) {
      const Node row = element(n, i);
      expect(row, json::value_t::array, "a row of 3 numbers");
      if (row.value->size() != 3) fail(row, fmt::format("expected a row of 3 numbers, found {} values", row.value->size()));
      for (std::size_t j = 0; j < 3; ++j) {
        const Node e = element(row, j);
        const auto r = static_cast<Eigen::Index>(i), c = static_cast<Eigen::Index>(j);
        if (i == j) {
          m(r, c) = number(e);
          if (m(r, c) != 0.0) {
            fail(e, fmt::format("the diagonal must be 0 (the diagonal of K is gyro.scale_factor), found {}", m(r, c)));
          }
        } else {
          m(r, c) = number_within(e, bound, "", why);
        }
      }
    }
    return m;
  }
  Quaternion quaternion(const Node& n) const {
    expect(n, json::value_t::array, "an array [x, y, z, w]");
    if (n.value->size() != 4) fail(n, fmt::format("expected 4 numbers [x, y, z, w], found {} values", n.value->size()));
    std::array<double, 4> c{};
    for (std::size_t i = 0; i < 4; ++i) c[i] = number(element(n, i));
    const Quaternion q = Quaternion::from_xyzw(c[0], c[1], c[2], c[3]);
    const double norm = q.xyzw().stableNorm();
    if (!(std::abs(norm - 1.0) <= kQuaternionNormTolerance)) {
      fail(n, fmt::format("quaternion [x, y, z, w] must have unit norm: norm {} differs from 1 by more than {}", norm,
                          kQuaternionNormTolerance));
    }
    return q;
  }
  std::string file_name(const Node& n) const {
    const std::string f = string(n);
    if (f.empty()) fail(n, "empty file name");
    if (f == "." || f == ".." || f.find('/') != std::string::npos || f.find('\\') != std::string::npos ||
        f.find('\0') != std::string::npos) {
      fail(n, fmt::format("{} is not a plain file name (files must be in the dataset directory)", internal::quote(f)));
    }
    if (f == "dataset.json") fail(n, "a data file cannot be named dataset.json");
    return f;
  }

  bool boolean(const Node& n) const {
    expect(n, json::value_t::boolean, "true or false");
    return n.value->get<bool>();
  }
  // An array of exactly `size` values; `what` describes the expected content ("3 numbers").
  void array_of(const Node& n, std::size_t size, const std::string& what) const {
    const std::string expected = fmt::format("an array of {}", what);
    expect(n, json::value_t::array, expected.c_str());
    if (n.value->size() != size) fail(n, fmt::format("expected {}, found {} values", expected, n.value->size()));
  }
  // Fails at the first key of the object `n` (in file order) that is not in `allowed`: for the
  // formats where a misspelt key must not be silently ignored.
  void only_keys(const Node& n, std::initializer_list<std::string_view> allowed) const {
    std::optional<Node> first;
    std::string first_key;
    for (auto it = n.value->begin(); it != n.value->end(); ++it) {
      if (std::find(allowed.begin(), allowed.end(), it.key()) != allowed.end()) continue;
      Node k = *find(n, it.key());
      if (!first || line_of(k) < line_of(*first)) {
        first = std::move(k);
        first_key = it.key();
      }
    }
    if (!first) return;
    std::string list;
    for (const std::string_view a : allowed) {
      if (!list.empty()) list += ", ";
      list += a;
    }
    throw InputError(file_, line_of(*first),
                     fmt::format("{}unknown key {} (expected one of: {})", n.name.empty() ? "" : n.name + ": ",
                                 internal::quote(first_key), list));
  }

  static std::string type_name(const json& v) {
    switch (v.type()) {
      case json::value_t::number_integer:
      case json::value_t::number_unsigned:
      case json::value_t::number_float:
        return "a number";
      case json::value_t::object:
        return "an object";
      case json::value_t::array:
        return "an array";
      case json::value_t::string:
        return "a string";
      case json::value_t::boolean:
        return "a boolean";
      case json::value_t::null:
        return "null";
      default:
        return v.type_name();
    }
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
  const std::map<std::string, std::size_t>& lines_;
};

/// The whole text of a JSON input file: refused unless a regular file (check_regular_input), and
/// when larger than kMaxJsonBytes. Errors are InputError naming `file` (line 0).
std::string read_json_file(const std::filesystem::path& file);

}  // namespace hamilton::io::detail
