// `hamilton import`: reading an export, converting its times and units, and the cleaning steps
// (import.hpp lists them). Everything is done in memory before anything is written, so a
// rejected input leaves no output.
#include <hamilton/io/import.hpp>

#include <hamilton/core/input_error.hpp>
#include <hamilton/internal/text.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/sky/earth_frames.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace hamilton::io {

namespace {

constexpr double kSecondsPerWeek = 604800.0;

// The GPS time scale starts at 1980-01-06T00:00:00Z, when TAI − UTC was 19 s; it has no leap
// seconds, so GPS = TAI − 19 s and a GPS instant is that epoch plus SI seconds.
sky::Instant gps_epoch() { return sky::Instant::from_utc(1980, 1, 6, 0, 0, 0.0); }

sky::Instant gps_instant(double week, double seconds) {
  // Two steps: week · 604800 is an exact integer, and plus_seconds keeps ~1e-11 s per step,
  // where one sum of ~1e9 s would round to ~1e-7 s.
  return gps_epoch().plus_seconds(week * kSecondsPerWeek).plus_seconds(seconds);
}

// Days since 1970-01-01 → proleptic Gregorian date (H. Hinnant's days_from_civil inverse).
void civil_from_days(std::int64_t z, int& y, int& m, int& d) {
  z += 719468;
  const std::int64_t era = (z >= 0 ? z : z - 146096) / 146097;
  const auto doe = static_cast<unsigned>(z - era * 146097);
  const unsigned yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
  const std::int64_t yy = static_cast<std::int64_t>(yoe) + era * 400;
  const unsigned doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
  const unsigned mp = (5 * doy + 2) / 153;
  d = static_cast<int>(doy - (153 * mp + 2) / 5 + 1);
  m = static_cast<int>(mp < 10 ? mp + 3 : mp - 9);
  y = static_cast<int>(yy + (m <= 2 ? 1 : 0));
}

sky::Instant unix_instant(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0 || seconds > 253402300800.0) {
    throw sky::TimeError(fmt::format("POSIX time {} is outside 1970..9999", seconds));
  }
  const double days = std::floor(seconds / 86400.0);
  double sod = seconds - days * 86400.0;
  if (sod >= 86400.0) sod = std::nextafter(86400.0, 0.0);
  int y = 0, mo = 0, d = 0;
  civil_from_days(static_cast<std::int64_t>(days), y, mo, d);
  const int h = static_cast<int>(sod / 3600.0);
  const int mi = static_cast<int>((sod - h * 3600.0) / 60.0);
  return sky::Instant::from_utc(y, mo, d, h, mi, sod - h * 3600.0 - mi * 60.0);
}

std::string number_problem(csv::NumberError e) {
  switch (e) {
    case csv::NumberError::empty:
      return "empty value";
    case csv::NumberError::syntax:
      return "not a number";
    case csv::NumberError::non_finite:
      return "NaN or infinity";
    case csv::NumberError::out_of_range:
      return "beyond the range of a double";
    case csv::NumberError::none:
      break;
  }
  return "invalid value";
}

// Thrown inside a row's conversion: the row is invalid (an error, or dropped with drop_invalid).
struct BadValue {
  std::string column;
  std::string reason;
};

double number_field(const csv::Reader& r, std::size_t col) {
  double v = 0.0;
  const std::string_view text = r.field(col);
  const csv::NumberError e = csv::parse_number(text, v);
  if (e != csv::NumberError::none) {
    throw BadValue{r.columns()[col],
                   text.empty() ? number_problem(e) : fmt::format("{}: {}", internal::quote(text), number_problem(e))};
  }
  return v;
}

// One converted row of a source. `values` are the imported numbers as written in the file (the
// duplicate test compares them), `when` the row's instant.
struct Row {
  std::size_t line;
  sky::Instant when;
  std::string time_text;
  std::vector<double> values;
  double t_ref = 0.0;  // SI seconds since the first valid row of the source (exact ties)
};

class TimeReader {
 public:
  TimeReader(const TimeMapping& m, const csv::Reader& r, std::size_t header_line)
      : m_(m), reader_(r) {
    auto need = [&](const std::string& name) {
      const std::optional<std::size_t> c = r.column(name);
      if (!c) {
        throw InputError(r.file_name(), header_line,
                         fmt::format("no column {} (the mapping's time column)", internal::quote(name)));
      }
      return *c;
    };
    if (m.format == TimeFormat::gps_week_seconds) {
      col_a_ = need(m.week_column);
      col_b_ = need(m.seconds_column);
    } else {
      col_a_ = need(m.column);
    }
    if (m.format == TimeFormat::seconds_since_epoch) epoch_ = sky::Instant::from_utc_iso(m.epoch);
  }

  sky::Instant read(std::string& text) const {
    const csv::Reader& r = reader_;
    const std::string& col = r.columns()[col_a_];
    try {
      switch (m_.format) {
        case TimeFormat::iso8601_utc: {
          const std::string_view f = r.field(col_a_);
          text = std::string(f);
          if (f.empty()) throw BadValue{col, "empty value"};
          return sky::Instant::from_utc_iso(f);
        }
        case TimeFormat::gps_week_seconds: {
          const double week = number_field(r, col_a_);
          const double sow = number_field(r, col_b_);
          text = fmt::format("GPS week {} s {}", week, sow);
          if (!(week >= 0 && week <= 1e5 && week == std::floor(week))) {
            throw BadValue{col, fmt::format("GPS week {} is not a whole number in [0, 100000]", week)};
          }
          if (!(sow >= 0 && sow < kSecondsPerWeek)) {
            throw BadValue{r.columns()[col_b_], fmt::format("seconds of the week {} outside [0, 604800)", sow)};
          }
          return gps_instant(week, sow);
        }
        case TimeFormat::seconds_since_epoch: {
          const double s = number_field(r, col_a_);
          text = fmt::format("{} s", s);
          return epoch_->plus_seconds(s);
        }
        case TimeFormat::unix_seconds: {
          const double s = number_field(r, col_a_);
          text = fmt::format("POSIX {}", s);
          return unix_instant(s);
        }
      }
    } catch (const sky::TimeError& e) {
      throw BadValue{col, e.what()};
    }
    throw BadValue{col, "unknown time format"};
  }

 private:
  const TimeMapping& m_;
  const csv::Reader& reader_;
  std::size_t col_a_ = 0;
  std::size_t col_b_ = 0;
  std::optional<sky::Instant> epoch_;
};

// What a source is, for the generic reading and cleaning.
struct SourceSpec {
  std::string name;
  std::filesystem::path file;
  std::vector<std::string> columns;  // every imported data column
  std::optional<double> period;
  // Converts the raw values of a row in place (units, order, normalization); throws BadValue.
  std::function<void(std::vector<double>&, SourceReport&)> check;
};

// The column names of line 1, read on their own (the CSV reader checks them again).
std::vector<std::string> header_names(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::string line;
  if (!std::getline(in, line) || line.size() > csv::kMaxLineLength) return {};
  if (!line.empty() && line.back() == '\r') line.pop_back();
  std::vector<std::string> names;
  std::size_t begin = 0;
  for (;;) {
    const std::size_t comma = line.find(',', begin);
    names.push_back(line.substr(begin, comma - begin));
    if (comma == std::string::npos) break;
    begin = comma + 1;
  }
  return names;
}

std::vector<Row> read_source(const SourceSpec& spec, const TimeMapping& time, const ImportOptions& opt,
                             SourceReport& report) {
  report.source = spec.name;
  report.file = spec.file.string();
  report.period = spec.period.value_or(0.0);
  csv::Reader r = csv::Reader::open(spec.file);
  // Empty fields are accepted by the CSV layer in every column: in an imported column an empty
  // value is an invalid value of its row (an error, or dropped with drop_invalid), and columns the
  // mapping does not name are not read at all (one export file often feeds several sources).
  r.read_header({.required = {}, .optional = {}, .allow_extra = true, .may_be_empty = header_names(spec.file)});
  const std::size_t header_line = r.line();
  std::vector<std::size_t> cols;
  for (const std::string& name : spec.columns) {
    const std::optional<std::size_t> c = r.column(name);
    if (!c) {
      std::string have;
      for (const std::string& h : r.columns()) {
        if (!have.empty()) have += ", ";
        have += h;
      }
      throw InputError(r.file_name(), header_line,
                       fmt::format("no column {} ({} in the mapping); the header has: {}", internal::quote(name),
                                   spec.name, have));
    }
    cols.push_back(*c);
  }
  const TimeReader tr(time, r, header_line);

  std::vector<Row> rows;
  std::map<double, std::size_t> first_at;  // t_ref → index in rows
  std::optional<sky::Instant> ref;
  while (r.next()) {
    ++report.rows_read;
    std::string text;
    std::vector<double> values(cols.size());
    std::optional<sky::Instant> when;
    try {
      when = tr.read(text);
      for (std::size_t i = 0; i < cols.size(); ++i) values[i] = number_field(r, cols[i]);
      std::vector<double> converted = values;
      spec.check(converted, report);
    } catch (const BadValue& bad) {
      if (!opt.drop_invalid) r.fail(fmt::format("column {}: {}", internal::quote(bad.column), bad.reason));
      report.invalid.push_back({r.line(), bad.column, bad.reason});
      continue;
    }
    if (!ref) ref = *when;
    Row row{r.line(), *when, std::move(text), std::move(values), when->seconds_since(*ref)};
    // Step 2: a repeated time is a repeated packet when every imported value repeats too.
    if (const auto it = first_at.find(row.t_ref); it != first_at.end()) {
      const Row& orig = rows[it->second];
      for (std::size_t i = 0; i < cols.size(); ++i) {
        if (orig.values[i] != row.values[i]) {
          r.fail(fmt::format("time {} equals that of line {} ({}:{}) but column {} differs ({} there, {} here); "
                             "only an exact repeat of a row is dropped",
                             row.time_text, orig.line, r.file_name(), orig.line,
                             internal::quote(spec.columns[i]), orig.values[i], row.values[i]));
        }
      }
      report.duplicates.push_back({row.line, orig.line});
      continue;
    }
    first_at.emplace(row.t_ref, rows.size());
    rows.push_back(std::move(row));
  }
  if (report.rows_read == 0) r.fail("no data rows");
  // Step 3: order.
  for (std::size_t i = 1; i < rows.size(); ++i) {
    if (rows[i].t_ref < rows[i - 1].t_ref) {
      if (!opt.sort) {
        throw InputError(report.file, rows[i].line,
                         fmt::format("time {} is earlier than that of line {} ({}:{}, time {}): rows out of order "
                                     "(--sort sorts them)",
                                     rows[i].time_text, rows[i - 1].line, report.file, rows[i - 1].line,
                                     rows[i - 1].time_text));
      }
      report.reordered.push_back({rows[i].line, rows[i - 1].line});
    }
  }
  if (!report.reordered.empty()) {
    std::stable_sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) { return a.t_ref < b.t_ref; });
    report.sorted = true;
  }
  if (rows.empty()) {
    throw InputError(report.file, 0, fmt::format("no valid rows ({} read, {} invalid)", report.rows_read,
                                                 report.invalid.size()));
  }
  report.rows_kept = rows.size();
  return rows;
}

// Step 4, once the epoch is known.
void find_gaps(const std::vector<Row>& rows, const std::vector<double>& t, double max_gap, SourceReport& report) {
  if (rows.size() < 2) return;
  if (report.period == 0.0) {
    std::vector<double> steps;
    for (std::size_t i = 1; i < t.size(); ++i) steps.push_back(t[i] - t[i - 1]);
    std::nth_element(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(steps.size() / 2), steps.end());
    report.period = steps[steps.size() / 2];
    report.period_from_data = true;
  }
  for (std::size_t i = 1; i < t.size(); ++i) {
    const double periods = (t[i] - t[i - 1]) / report.period;
    if (periods > max_gap) report.gaps.push_back({rows[i - 1].line, rows[i].line, t[i - 1], t[i], periods});
  }
}

double rate_factor(RateUnit u) {
  switch (u) {
    case RateUnit::deg_per_s:
      return std::numbers::pi / 180.0;
    case RateUnit::deg_per_h:
      return std::numbers::pi / (180.0 * 3600.0);
    case RateUnit::rad_per_s:
      break;
  }
  return 1.0;
}

double angle_factor(AngleUnit u) {
  switch (u) {
    case AngleUnit::deg:
      return std::numbers::pi / 180.0;
    case AngleUnit::arcsec:
      return std::numbers::pi / (180.0 * 3600.0);
    case AngleUnit::rad:
      break;
  }
  return 1.0;
}

// The tracker quaternion in hamilton's convention from the columns as written.
Quaternion tracker_quaternion(const TrackerSource& s, const std::vector<double>& v) {
  const Quaternion q = s.order == QuaternionOrder::scalar_first ? Quaternion::from_wxyz(v[0], v[1], v[2], v[3])
                                                                : Quaternion::from_xyzw(v[0], v[1], v[2], v[3]);
  const Quaternion unit = q.normalized();
  return s.direction == QuaternionDirection::q_S_I ? unit.conjugate() : unit;
}

// The whole UTC second at or before `first` (as an ISO string): a readable epoch for which every
// t of the dataset is ≥ 0.
std::string epoch_before(const sky::Instant& first) {
  // Truncating the 9-digit form floors, unless those 9 digits rounded up to the next second.
  auto floor_second = [](const sky::Instant& x) { return x.to_utc_iso(9).substr(0, 19).append("Z"); };
  std::string s = floor_second(first);
  if (sky::Instant::from_utc_iso(s).seconds_since(first) > 0) s = floor_second(first.plus_seconds(-0.5));
  return s;
}

}  // namespace

ImportedDataset import_telemetry(const ImportMapping& m, const ImportOptions& opt) {
  if (!(opt.max_gap_periods > 1.0) || !std::isfinite(opt.max_gap_periods)) {
    throw std::invalid_argument(fmt::format("max_gap_periods must be a finite number > 1, got {}", opt.max_gap_periods));
  }
  if (m.trackers.size() != m.tracker_sources.size() || m.trackers.empty()) {
    throw std::invalid_argument("ImportMapping: one tracker source per tracker, at least one");
  }
  ImportedDataset out;
  const std::size_t n_sources = 1 + m.trackers.size();
  out.report.sources.resize(n_sources);
  out.report.max_gap_periods = opt.max_gap_periods;
  std::vector<std::vector<Row>> rows(n_sources);

  const double rate_k = rate_factor(m.gyro_source.unit);
  SourceSpec gyro{"gyro", m.gyro_source.file,
                  {m.gyro_source.columns.begin(), m.gyro_source.columns.end()},
                  m.gyro_source.period,
                  [&](std::vector<double>& v, SourceReport&) {
                    for (std::size_t i = 0; i < 3; ++i) {
                      if (!(std::abs(v[i] * rate_k) <= kMaxGyroRate)) {
                        throw BadValue{m.gyro_source.columns[i],
                                       fmt::format("rate {} is beyond {} rad/s (a corrupted value)", v[i], kMaxGyroRate)};
                      }
                    }
                  }};
  rows[0] = read_source(gyro, m.time, opt, out.report.sources[0]);

  for (std::size_t k = 0; k < m.trackers.size(); ++k) {
    const TrackerSource& s = m.tracker_sources[k];
    SourceSpec spec{"tracker " + m.trackers[k].id, s.file, {s.columns.begin(), s.columns.end()}, s.period, {}};
    if (s.sigma_columns) spec.columns.insert(spec.columns.end(), s.sigma_columns->begin(), s.sigma_columns->end());
    const double tol = m.quaternion_norm_tolerance;
    const double sigma_k = angle_factor(s.sigma_unit);
    spec.check = [&s, tol, sigma_k](std::vector<double>& v, SourceReport& rep) {
      const double norm = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]);
      if (!(std::abs(norm - 1.0) <= tol)) {
        throw BadValue{s.columns[0], fmt::format("quaternion norm {} differs from 1 by more than {}", norm, tol)};
      }
      for (std::size_t i = 4; i < v.size(); ++i) {
        const double sigma = v[i] * sigma_k;
        if (!(sigma >= kMinStarSigma && sigma <= kMaxStarSigma)) {
          throw BadValue{(*s.sigma_columns)[i - 4],
                         fmt::format("sigma {} is outside [{:g}, {:g}] rad", v[i], kMinStarSigma, kMaxStarSigma)};
        }
      }
      rep.max_norm_error = std::max(rep.max_norm_error, std::abs(norm - 1.0));
    };
    rows[k + 1] = read_source(spec, m.time, opt, out.report.sources[k + 1]);
  }

  // The epoch: given, or the second at or before the earliest kept row of any source.
  std::string epoch_text;
  if (m.epoch) {
    epoch_text = *m.epoch;
  } else {
    sky::Instant first = rows[0].front().when;
    for (const std::vector<Row>& r : rows) {
      if (r.front().when.seconds_since(first) < 0) first = r.front().when;
    }
    epoch_text = epoch_before(first);
    out.report.epoch_from_data = true;
  }
  out.report.epoch = epoch_text;
  const sky::Instant epoch = sky::Instant::from_utc_iso(epoch_text);

  for (std::size_t k = 0; k < n_sources; ++k) {
    SourceReport& rep = out.report.sources[k];
    std::vector<double> t;
    t.reserve(rows[k].size());
    // Rounded to the nanosecond: the instants resolve ~1e-11 s, so the rounding loses nothing
    // real, and a time written 00:00:00.200Z becomes the double nearest 0.2 instead of
    // 0.1999999999999988 (the two-part Julian date's rounding).
    for (const Row& r : rows[k]) t.push_back(std::round(r.when.seconds_since(epoch) * 1e9) / 1e9);
    for (std::size_t i = 1; i < t.size(); ++i) {
      // Distinct instants less than half a nanosecond apart become equal times of the dataset.
      if (!(t[i] > t[i - 1])) {
        throw InputError(rep.file, rows[k][i].line,
                         fmt::format("time {} cannot be told from that of line {} in seconds since the epoch {}",
                                     rows[k][i].time_text, rows[k][i - 1].line, epoch_text));
      }
    }
    rep.t_first = t.front();
    rep.t_last = t.back();
    find_gaps(rows[k], t, opt.max_gap_periods, rep);
    if (k == 0) {
      for (std::size_t i = 0; i < t.size(); ++i) {
        const std::vector<double>& v = rows[k][i].values;
        out.gyro.push_back({t[i], Eigen::Vector3d(v[0], v[1], v[2]) * rate_k});
      }
    } else {
      const TrackerSource& s = m.tracker_sources[k - 1];
      const StarTracker& tracker = m.trackers[k - 1];
      const double sigma_k = angle_factor(s.sigma_unit);
      for (std::size_t i = 0; i < t.size(); ++i) {
        const std::vector<double>& v = rows[k][i].values;
        TrackerAttitude a;
        a.t = t[i];
        a.tracker = k - 1;
        a.q_I_S = tracker_quaternion(s, v);
        const Eigen::Vector3d sigma =
            s.sigma_columns ? Eigen::Vector3d(v[4], v[5], v[6]) * sigma_k : tracker.attitude_sigma;
        a.cov_S = sigma.cwiseAbs2().asDiagonal();
        out.attitudes.push_back(a);
      }
    }
  }
  std::stable_sort(out.attitudes.begin(), out.attitudes.end(), [](const TrackerAttitude& a, const TrackerAttitude& b) {
    return a.t < b.t || (a.t == b.t && a.tracker < b.tracker);
  });

  DatasetInfo& info = out.info;
  info.name = m.name;
  info.epoch = epoch_text;
  info.reference_frame = m.reference_frame;
  info.gyro_file = "gyro.csv";
  info.gyro = m.gyro;
  info.trackers = m.trackers;
  info.stars_file.reset();  // attitude solutions only: the export has no star vectors
  info.attitudes_file = "tracker_attitudes.csv";
  return out;
}

std::string gps_week_seconds_to_utc_iso(std::int64_t week, double seconds, int fraction_digits) {
  if (week < 0 || !(seconds >= 0 && seconds < kSecondsPerWeek)) {
    throw std::invalid_argument(fmt::format("GPS week {} seconds {}: week must be ≥ 0 and seconds in [0, 604800)",
                                            week, seconds));
  }
  return gps_instant(static_cast<double>(week), seconds).to_utc_iso(fraction_digits);
}

std::string unix_seconds_to_utc_iso(double seconds, int fraction_digits) {
  return unix_instant(seconds).to_utc_iso(fraction_digits);
}

std::string format_import_report(const ImportReport& report) {
  std::string s = fmt::format("epoch      {}{}\n", report.epoch,
                              report.epoch_from_data ? " (the whole second at or before the first sample)" : "");
  for (const SourceReport& r : report.sources) {
    s += fmt::format("{}  ({})\n", r.source, r.file);
    s += fmt::format("  rows read            {}\n", r.rows_read);
    s += fmt::format("  invalid, dropped     {}\n", r.invalid.size());
    for (const InvalidRow& i : r.invalid) s += fmt::format("    line {}: column {}: {}\n", i.line, i.column, i.reason);
    s += fmt::format("  duplicates, dropped  {}\n", r.duplicates.size());
    for (const DuplicateRow& d : r.duplicates) s += fmt::format("    line {} repeats line {}\n", d.line, d.original_line);
    s += fmt::format("  out of order, sorted {}\n", r.reordered.size());
    for (const ReorderedRow& o : r.reordered) {
      s += fmt::format("    line {} is earlier than line {} before it\n", o.line, o.after_line);
    }
    s += fmt::format("  gaps                 {} (steps > {:g} periods of {:g} s{})\n", r.gaps.size(),
                     report.max_gap_periods, r.period, r.period_from_data ? ", the median step" : "");
    for (const Gap& g : r.gaps) {
      s += fmt::format("    lines {}-{}: t {:.3f} s to {:.3f} s ({:.1f} periods)\n", g.line_before, g.line_after,
                       g.t_before, g.t_after, g.periods);
    }
    if (r.source != "gyro") s += fmt::format("  largest |norm - 1|   {:.3g} (normalized)\n", r.max_norm_error);
    s += fmt::format("  rows kept            {}  (t {:.3f} s to {:.3f} s)\n", r.rows_kept, r.t_first, r.t_last);
  }
  return s;
}

}  // namespace hamilton::io
