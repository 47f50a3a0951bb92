// The mapping file of `hamilton import` (hamilton-import/1): parsed with the strict located JSON
// of dataset.json, so that every error names the line of the value at fault.
#include <hamilton/io/import.hpp>

#include "json_checker.hpp"
#include <hamilton/core/input_error.hpp>
#include <hamilton/internal/json_lines.hpp>
#include <hamilton/internal/text.hpp>
#include <hamilton/sky/earth_frames.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <set>
#include <string>

namespace hamilton::io {

namespace {

using detail::Checker;
using detail::json;
using detail::Node;

// One of `names` (the spelling in the file), returned as its index.
std::size_t choice(const Checker& c, const Node& n, std::initializer_list<std::string_view> names) {
  const std::string v = c.string(n);
  std::size_t i = 0;
  std::string list;
  for (const std::string_view name : names) {
    if (v == name) return i;
    ++i;
    if (!list.empty()) list += ", ";
    list += '"';
    list += name;
    list += '"';
  }
  c.fail(n, fmt::format("{} is not one of {}", internal::quote(v), list));
}

std::string column_name(const Checker& c, const Node& n) {
  const std::string v = c.string(n);
  if (v.empty()) c.fail(n, "empty column name");
  return v;
}

template <std::size_t N>
std::array<std::string, N> columns(const Checker& c, const Node& n) {
  c.array_of(n, N, fmt::format("{} column names", N));
  std::array<std::string, N> out;
  for (std::size_t i = 0; i < N; ++i) out[i] = column_name(c, c.element(n, i));
  for (std::size_t i = 0; i < N; ++i) {
    for (std::size_t j = 0; j < i; ++j) {
      if (out[i] == out[j]) c.fail(c.element(n, i), fmt::format("column {} is named twice", internal::quote(out[i])));
    }
  }
  return out;
}

// A file named in the mapping: relative names are relative to the mapping's directory (so a
// mapping and its exports can be moved together).
std::filesystem::path data_file(const Checker& c, const Node& n, const std::filesystem::path& base) {
  const std::string f = c.string(n);
  if (f.empty()) c.fail(n, "empty file name");
  const std::filesystem::path p(f);
  return p.is_absolute() ? p : base / p;
}

std::string utc_epoch(const Checker& c, const Node& n) {
  const std::string v = c.string(n);
  if (const std::string problem = sky::Instant::utc_iso_error(v); !problem.empty()) c.fail(n, problem);
  return v;
}

std::optional<double> period(const Checker& c, const Node& object) {
  const std::optional<Node> n = c.find(object, "period");
  if (!n) return std::nullopt;
  return c.number_in_range(*n, 1e-6, 1e6, "s", false, "the nominal sample period");
}

constexpr const char* kSigmaWhy = "as a tracker's sigma in dataset.json";

}  // namespace

ImportMapping parse_mapping(std::string_view json_text, const std::string& file_name,
                            const std::filesystem::path& base_dir) {
  const internal::LocatedJson doc = internal::parse_located_json(json_text, file_name);
  const Checker c(file_name, doc.lines);
  const Node root{&doc.root, "", ""};
  c.object(root);
  // The format first: a file of another kind is named as such before its keys are judged.
  const std::string format = c.string(c.get(root, "format", std::string(kImportMappingFormat)));
  if (format != kImportMappingFormat) {
    c.fail(c.get(root, "format"),
           fmt::format("expected {}, found {}", internal::quote(kImportMappingFormat), internal::quote(format)));
  }
  c.only_keys(root, {"format", "name", "epoch", "reference_frame", "time", "quaternion_norm_tolerance", "gyro",
                     "trackers"});
  ImportMapping m;
  m.name = c.string(c.get(root, "name"));
  {
    const Node e = c.get(root, "epoch", "a UTC instant YYYY-MM-DDThh:mm:ssZ, or \"first_sample\"");
    if (c.string(e) != "first_sample") m.epoch = utc_epoch(c, e);
  }
  m.reference_frame = c.string(c.get(root, "reference_frame"));
  if (m.reference_frame.empty()) c.fail(c.get(root, "reference_frame"), "must not be empty");
  if (const std::optional<Node> n = c.find(root, "quaternion_norm_tolerance")) {
    m.quaternion_norm_tolerance = c.number_in_range(*n, 1e-9, 0.1, "", false, "largest |norm - 1| accepted");
  }

  // time
  {
    const Node t = c.get(root, "time");
    c.object(t);
    m.time.format = static_cast<TimeFormat>(
        choice(c, c.get(t, "format"), {"iso8601_utc", "gps_week_seconds", "seconds_since_epoch", "unix_seconds"}));
    switch (m.time.format) {
      case TimeFormat::gps_week_seconds:
        c.only_keys(t, {"format", "week_column", "seconds_column"});
        m.time.week_column = column_name(c, c.get(t, "week_column"));
        m.time.seconds_column = column_name(c, c.get(t, "seconds_column"));
        if (m.time.week_column == m.time.seconds_column) c.fail(c.get(t, "seconds_column"), "same column as week_column");
        break;
      case TimeFormat::seconds_since_epoch:
        c.only_keys(t, {"format", "column", "epoch"});
        m.time.column = column_name(c, c.get(t, "column"));
        m.time.epoch = utc_epoch(c, c.get(t, "epoch", "the UTC instant of time 0"));
        break;
      case TimeFormat::iso8601_utc:
      case TimeFormat::unix_seconds:
        c.only_keys(t, {"format", "column"});
        m.time.column = column_name(c, c.get(t, "column"));
        break;
    }
  }

  // gyro
  {
    const Node g = c.get(root, "gyro");
    c.object(g);
    c.only_keys(g, {"file", "columns", "unit", "period", "q_body_sensor", "arw", "rrw", "bias_sigma"});
    m.gyro_source.file = data_file(c, c.get(g, "file"), base_dir);
    m.gyro_source.columns = columns<3>(c, c.get(g, "columns"));
    m.gyro_source.unit = static_cast<RateUnit>(choice(c, c.get(g, "unit"), {"rad/s", "deg/s", "deg/h"}));
    m.gyro_source.period = period(c, g);
    if (const std::optional<Node> q = c.find(g, "q_body_sensor")) m.gyro.q_B_G = c.quaternion(*q);
    m.gyro.arw = c.number_in_range(c.get(g, "arw"), kMinArw, kMaxArw, "rad/s^0.5", false,
                                   "angle random walk, as in dataset.json");
    m.gyro.rrw = c.number_in_range(c.get(g, "rrw"), kMinRrw, kMaxRrw, "rad/s^1.5", true,
                                   "rate random walk, as in dataset.json");
    if (const std::optional<Node> b = c.find(g, "bias_sigma")) {
      m.gyro.bias_sigma = c.number_in_range(*b, kMinBiasSigma, kMaxBiasSigma, "rad/s", false, "as in dataset.json");
    }
  }

  // trackers
  {
    const Node list = c.get(root, "trackers");
    c.expect(list, json::value_t::array, "an array of trackers");
    if (list.value->empty()) c.fail(list, "at least one tracker is needed");
    std::set<std::string> ids;
    for (std::size_t i = 0; i < list.value->size(); ++i) {
      const Node n = c.element(list, i);
      c.object(n);
      c.only_keys(n, {"id", "file", "columns", "order", "rotation", "sigma_columns", "sigma_unit", "period",
                      "q_body_sensor", "attitude_sigma", "sigma"});
      StarTracker tr;
      TrackerSource src;
      const Node id = c.get(n, "id");
      tr.id = c.string(id);
      if (const std::optional<std::string> problem = csv::text_field_problem(tr.id)) {
        c.fail(id, fmt::format("{} cannot be a tracker id: {}", internal::quote(tr.id), *problem));
      }
      if (!ids.insert(tr.id).second) c.fail(id, fmt::format("tracker id {} is used twice", internal::quote(tr.id)));
      src.file = data_file(c, c.get(n, "file"), base_dir);
      src.columns = columns<4>(c, c.get(n, "columns"));
      src.order = static_cast<QuaternionOrder>(choice(c, c.get(n, "order"), {"scalar_first", "scalar_last"}));
      src.direction = static_cast<QuaternionDirection>(choice(c, c.get(n, "rotation"), {"q_I_S", "q_S_I"}));
      if (const std::optional<Node> s = c.find(n, "sigma_columns")) src.sigma_columns = columns<3>(c, *s);
      if (const std::optional<Node> u = c.find(n, "sigma_unit")) {
        if (!src.sigma_columns) c.fail(*u, "sigma_unit without sigma_columns");
        src.sigma_unit = static_cast<AngleUnit>(choice(c, *u, {"rad", "deg", "arcsec"}));
      } else if (src.sigma_columns) {
        c.fail(n, "sigma_columns needs sigma_unit (\"rad\", \"deg\" or \"arcsec\")");
      }
      src.period = period(c, n);
      tr.q_B_S = c.quaternion(c.get(n, "q_body_sensor", "the mounting q_B_S, [x, y, z, w]"));
      const Node as = c.get(n, "attitude_sigma", "1-sigma per sensor axis [rad], [x, y, z], z the boresight");
      c.array_of(as, 3, "3 numbers [rad]");
      for (std::size_t k = 0; k < 3; ++k) {
        tr.attitude_sigma[static_cast<Eigen::Index>(k)] =
            c.number_in_range(c.element(as, k), kMinStarSigma, kMaxStarSigma, "rad", false, kSigmaWhy);
      }
      // dataset.json needs a line-of-sight σ for every tracker; an attitude-only tracker has
      // none of its own, and its cross-boresight attitude σ is the closest meaning.
      tr.sigma = tr.attitude_sigma.x();
      if (const std::optional<Node> s = c.find(n, "sigma")) {
        tr.sigma = c.number_in_range(*s, kMinStarSigma, kMaxStarSigma, "rad", false, kSigmaWhy);
      }
      m.trackers.push_back(std::move(tr));
      m.tracker_sources.push_back(std::move(src));
    }
  }
  return m;
}

ImportMapping read_mapping(const std::filesystem::path& file) {
  const std::string text = detail::read_json_file(file);
  return parse_mapping(text, file.string(), file.parent_path());
}

}  // namespace hamilton::io
