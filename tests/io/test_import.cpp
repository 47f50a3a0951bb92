// hamilton import (io/import.hpp): the mapping file, the time conversions against published
// values, the unit and quaternion conversions against the source attitude, every cleaning rule
// (counted and listed, or an error naming FILE:LINE), and the shipped example exports.
#include <hamilton/core/input_error.hpp>
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/io/import.hpp>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "testing/temp_dir.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>

namespace hamilton {
namespace {

namespace fs = std::filesystem;
using io::import_telemetry;
using io::ImportOptions;
using io::parse_mapping;
using testing::TempDir;

void write_file(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  f << text;
}

// A mapping for one export file `data.csv` holding gyro columns wx,wy,wz and one tracker's
// q0..q3, with the given "time" object and tracker conventions.
std::string mapping_text(const std::string& time, const std::string& unit = "rad/s",
                         const std::string& order = "scalar_last", const std::string& rotation = "q_I_S",
                         const std::string& epoch = "\"first_sample\"", const std::string& extra_tracker = "") {
  std::string s = R"({
  "format": "hamilton-import/1",
  "name": "t",
  "epoch": )";
  s.append(epoch).append(R"(,
  "reference_frame": "ICRF",
  "time": )");
  s.append(time).append(R"(,
  "gyro": { "file": "data.csv", "columns": ["wx", "wy", "wz"], "unit": ")");
  s.append(unit).append(R"(", "arw": 1e-6, "rrw": 0 },
  "trackers": [ { "id": "st1", "file": "data.csv", "columns": ["q0", "q1", "q2", "q3"], "order": ")");
  s.append(order).append(R"(", "rotation": ")").append(rotation).append(R"(", )").append(extra_tracker).append(
      R"("q_body_sensor": [0, 0, 0, 1], "attitude_sigma": [1e-5, 1e-5, 5e-5] } ]
})");
  return s;
}

const std::string kSeconds = R"({ "format": "seconds_since_epoch", "column": "t", "epoch": "2026-03-20T00:00:00Z" })";

struct Fixture {
  TempDir dir{"import"};
  fs::path csv() const { return dir.path / "data.csv"; }
  io::ImportMapping mapping(const std::string& text) const {
    write_file(dir.path / "map.json", text);
    return io::read_mapping(dir.path / "map.json");
  }
};

// "t,wx,wy,wz,q0,q1,q2,q3" rows with identity attitude and the given times.
std::string rows(std::initializer_list<double> times) {
  std::string s = "t,wx,wy,wz,q0,q1,q2,q3\n";
  for (const double t : times) s += std::to_string(t) + ",0.001,0.002,0.003,0,0,0,1\n";
  return s;
}

std::string error_of(const io::ImportMapping& m, const ImportOptions& o = {}) {
  try {
    (void)import_telemetry(m, o);
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}

// --- time conversions against published values ----------------------------------------------

TEST(ImportTime, GpsWeekSecondsMatchesPublishedUtcAcrossTheLeapSecond) {
  // The GPS epoch; GPS − UTC = 17 s until the leap second 2016-12-31T23:59:60Z, 18 s after it.
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(0, 0.0, 0), "1980-01-06T00:00:00Z");
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(1930, 0.0, 0), "2016-12-31T23:59:43Z");
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(1930, 16.5, 1), "2016-12-31T23:59:59.5Z");
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(1930, 17.0, 0), "2016-12-31T23:59:60Z");
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(1930, 17.5, 1), "2016-12-31T23:59:60.5Z");
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(1930, 18.0, 0), "2017-01-01T00:00:00Z");
  // The second GPS week rollover (1024 · 2 weeks) was at 2019-04-06T23:59:42Z.
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(2048, 0.0, 0), "2019-04-06T23:59:42Z");
  // Sub-microsecond resolution is kept far from the GPS epoch.
  EXPECT_EQ(io::gps_week_seconds_to_utc_iso(2048, 0.123456789, 9), "2019-04-06T23:59:42.123456789Z");
  EXPECT_THROW((void)io::gps_week_seconds_to_utc_iso(1930, 604800.0), std::invalid_argument);
  EXPECT_THROW((void)io::gps_week_seconds_to_utc_iso(-1, 0.0), std::invalid_argument);
}

TEST(ImportTime, PosixSecondsMatchPublishedValues) {
  EXPECT_EQ(io::unix_seconds_to_utc_iso(1483228800.0, 0), "2017-01-01T00:00:00Z");
  EXPECT_EQ(io::unix_seconds_to_utc_iso(1483228799.5, 1), "2016-12-31T23:59:59.5Z");
  EXPECT_EQ(io::unix_seconds_to_utc_iso(1773964800.0, 0), "2026-03-20T00:00:00Z");
  EXPECT_EQ(io::unix_seconds_to_utc_iso(951782400.0, 0), "2000-02-29T00:00:00Z");
}

TEST(ImportTime, IsoTimesAcrossALeapSecondBecomeSiSecondsSinceTheEpoch) {
  Fixture f;
  write_file(f.csv(),
             "t,wx,wy,wz,q0,q1,q2,q3\n"
             "2016-12-31T23:59:59.5Z,0,0,0,0,0,0,1\n"
             "2016-12-31T23:59:60Z,0,0,0,0,0,0,1\n"
             "2016-12-31T23:59:60.5Z,0,0,0,0,0,0,1\n"
             "2017-01-01T00:00:00Z,0,0,0,0,0,0,1\n"
             "2017-01-01T00:00:00.5Z,0,0,0,0,0,0,1\n");
  const io::ImportedDataset d = import_telemetry(
      f.mapping(mapping_text(R"({ "format": "iso8601_utc", "column": "t" })", "rad/s", "scalar_last", "q_I_S",
                             "\"2016-12-31T23:59:59Z\"")));
  ASSERT_EQ(d.gyro.size(), 5u);
  for (std::size_t i = 0; i < 5; ++i) EXPECT_NEAR(d.gyro[i].t, 0.5 * static_cast<double>(i + 1), 1e-9) << i;
  // The derived epoch of the same rows is the whole second before the first.
  const io::ImportedDataset e =
      import_telemetry(f.mapping(mapping_text(R"({ "format": "iso8601_utc", "column": "t" })")));
  EXPECT_EQ(e.info.epoch, "2016-12-31T23:59:59Z");
  EXPECT_TRUE(e.report.epoch_from_data);
}

TEST(ImportTime, ALeapSecondOnADayWithoutOneIsAnErrorAtItsLine) {
  Fixture f;
  write_file(f.csv(),
             "t,wx,wy,wz,q0,q1,q2,q3\n"
             "2016-12-30T23:59:59Z,0,0,0,0,0,0,1\n"
             "2016-12-30T23:59:60Z,0,0,0,0,0,0,1\n");
  const std::string err = error_of(f.mapping(mapping_text(R"({ "format": "iso8601_utc", "column": "t" })")));
  EXPECT_NE(err.find("data.csv:3: column \"t\""), std::string::npos) << err;
}

TEST(ImportTime, GpsColumnsGiveTheSameTimesAsIso) {
  Fixture f;
  // GPS week 1930, 16 s .. 19 s: UTC 23:59:59, 23:59:60, 00:00:00, 00:00:01.
  write_file(f.csv(),
             "week,sow,wx,wy,wz,q0,q1,q2,q3\n"
             "1930,16,0,0,0,0,0,0,1\n"
             "1930,17,0,0,0,0,0,0,1\n"
             "1930,18,0,0,0,0,0,0,1\n"
             "1930,19,0,0,0,0,0,0,1\n");
  const io::ImportedDataset d = import_telemetry(
      f.mapping(mapping_text(R"({ "format": "gps_week_seconds", "week_column": "week", "seconds_column": "sow" })",
                             "rad/s", "scalar_last", "q_I_S", "\"2016-12-31T23:59:58Z\"")));
  ASSERT_EQ(d.gyro.size(), 4u);
  for (std::size_t i = 0; i < 4; ++i) EXPECT_NEAR(d.gyro[i].t, 1.0 + static_cast<double>(i), 1e-9) << i;
}

// --- units and quaternion conventions ----------------------------------------------------------

TEST(ImportConvert, RateUnits) {
  for (const auto& [unit, factor] : {std::pair{"rad/s", 1.0}, std::pair{"deg/s", std::numbers::pi / 180.0},
                                     std::pair{"deg/h", std::numbers::pi / 648000.0}}) {
    Fixture f;
    write_file(f.csv(), rows({0.0, 0.1}));
    const io::ImportedDataset d = import_telemetry(f.mapping(mapping_text(kSeconds, unit)));
    ASSERT_EQ(d.gyro.size(), 2u);
    EXPECT_DOUBLE_EQ(d.gyro[1].omega_G.x(), 0.001 * factor) << unit;
    EXPECT_DOUBLE_EQ(d.gyro[1].omega_G.z(), 0.003 * factor) << unit;
  }
}

TEST(ImportConvert, EveryQuaternionOrderAndDirectionGivesTheSourceAttitude) {
  const Quaternion q_I_S = Exp(Eigen::Vector3d(0.3, -1.1, 2.0));
  for (const char* order : {"scalar_first", "scalar_last"}) {
    for (const char* rotation : {"q_I_S", "q_S_I"}) {
      const Quaternion q = std::string(rotation) == "q_I_S" ? q_I_S : q_I_S.conjugate();
      const Eigen::Vector4d c = std::string(order) == "scalar_first" ? q.wxyz() : q.xyzw();
      Fixture f;
      std::string text = "t,wx,wy,wz,q0,q1,q2,q3\n";
      // The same attitude twice, the second with the other sign (q ≡ −q).
      for (int k = 0; k < 2; ++k) {
        const double s = k == 0 ? 1.0 : -1.0;
        text += fmt::format("{},0,0,0,{:.17g},{:.17g},{:.17g},{:.17g}\n", k, s * c[0], s * c[1], s * c[2], s * c[3]);
      }
      write_file(f.csv(), text);
      const io::ImportedDataset d = import_telemetry(f.mapping(mapping_text(kSeconds, "rad/s", order, rotation)));
      ASSERT_EQ(d.attitudes.size(), 2u);
      for (const TrackerAttitude& a : d.attitudes) {
        EXPECT_LT(error_angle(a.q_I_S, q_I_S), 1e-12) << order << " " << rotation;
      }
      // A wrong convention would not pass: the conjugate is far from the source.
      EXPECT_GT(error_angle(d.attitudes[0].q_I_S, q_I_S.conjugate()), 0.1);
    }
  }
}

TEST(ImportConvert, SigmaColumnsInArcsecBecomeTheCovariance) {
  Fixture f;
  write_file(f.csv(), "t,wx,wy,wz,q0,q1,q2,q3,sx,sy,sz\n0,0,0,0,0,0,0,1,6,6,40\n1,0,0,0,0,0,0,1,3,4,5\n");
  const io::ImportedDataset d = import_telemetry(f.mapping(
      mapping_text(kSeconds, "rad/s", "scalar_last", "q_I_S", "\"first_sample\"",
                   R"("sigma_columns": ["sx", "sy", "sz"], "sigma_unit": "arcsec", )")));
  ASSERT_EQ(d.attitudes.size(), 2u);
  const double as = std::numbers::pi / 648000.0;
  EXPECT_DOUBLE_EQ(d.attitudes[0].cov_S(2, 2), (40 * as) * (40 * as));
  EXPECT_DOUBLE_EQ(d.attitudes[1].cov_S(1, 1), (4 * as) * (4 * as));
  EXPECT_EQ(d.attitudes[1].cov_S(0, 1), 0.0);
}

TEST(ImportConvert, WithoutSigmaColumnsTheTrackersAttitudeSigmaIsUsed) {
  Fixture f;
  write_file(f.csv(), rows({0.0}));
  const io::ImportedDataset d = import_telemetry(f.mapping(mapping_text(kSeconds)));
  ASSERT_EQ(d.attitudes.size(), 1u);
  EXPECT_DOUBLE_EQ(d.attitudes[0].cov_S(2, 2), 5e-5 * 5e-5);
  EXPECT_DOUBLE_EQ(d.info.trackers[0].attitude_sigma.x(), 1e-5);
}

// --- cleaning ------------------------------------------------------------------------------------

TEST(ImportClean, ExactDuplicatesAreDroppedAndListed) {
  Fixture f;
  write_file(f.csv(), rows({0.0, 0.1, 0.1, 0.2, 0.1}));  // line 4 repeats 3; line 6 repeats 3 (late)
  const io::ImportedDataset d = import_telemetry(f.mapping(mapping_text(kSeconds)));
  const io::SourceReport& g = d.report.sources[0];
  EXPECT_EQ(g.rows_read, 5u);
  EXPECT_EQ(g.rows_kept, 3u);
  ASSERT_EQ(g.duplicates.size(), 2u);
  EXPECT_EQ(g.duplicates[0].line, 4u);
  EXPECT_EQ(g.duplicates[0].original_line, 3u);
  EXPECT_EQ(g.duplicates[1].line, 6u);
  EXPECT_EQ(g.duplicates[1].original_line, 3u);
  EXPECT_EQ(d.gyro.size(), 3u);
  EXPECT_TRUE(g.reordered.empty());  // a dropped repeat is not an order problem
}

TEST(ImportClean, EqualTimeWithDifferentValuesNamesBothLines) {
  Fixture f;
  write_file(f.csv(), "t,wx,wy,wz,q0,q1,q2,q3\n0,0,0,0,0,0,0,1\n1,0.5,0,0,0,0,0,1\n1,0.6,0,0,0,0,0,1\n");
  const std::string err = error_of(f.mapping(mapping_text(kSeconds)), {.sort = true, .drop_invalid = true});
  EXPECT_NE(err.find("data.csv:4:"), std::string::npos) << err;
  EXPECT_NE(err.find("data.csv:3"), std::string::npos) << err;
  EXPECT_NE(err.find("\"wx\""), std::string::npos) << err;
}

TEST(ImportClean, OutOfOrderIsAnErrorNamingBothLinesOrSortedAndListed) {
  Fixture f;
  write_file(f.csv(), rows({0.0, 0.2, 0.1, 0.3}));
  const io::ImportMapping m = f.mapping(mapping_text(kSeconds));
  const std::string err = error_of(m);
  EXPECT_NE(err.find("data.csv:4:"), std::string::npos) << err;
  EXPECT_NE(err.find("data.csv:3"), std::string::npos) << err;
  const io::ImportedDataset d = import_telemetry(m, {.sort = true});
  const io::SourceReport& g = d.report.sources[0];
  ASSERT_EQ(g.reordered.size(), 1u);
  EXPECT_EQ(g.reordered[0].line, 4u);
  EXPECT_EQ(g.reordered[0].after_line, 3u);
  EXPECT_TRUE(g.sorted);
  ASSERT_EQ(d.gyro.size(), 4u);
  for (std::size_t i = 1; i < 4; ++i) EXPECT_GT(d.gyro[i].t, d.gyro[i - 1].t);
}

TEST(ImportClean, GapsLongerThanTheLimitAreListed) {
  Fixture f;
  write_file(f.csv(), rows({0.0, 1.0, 2.0, 3.0, 7.0, 8.0, 10.5}));
  const io::ImportMapping m = f.mapping(mapping_text(kSeconds));
  const io::ImportedDataset d = import_telemetry(m);  // limit 3 periods, period = median = 1 s
  const io::SourceReport& g = d.report.sources[0];
  EXPECT_TRUE(g.period_from_data);
  EXPECT_NEAR(g.period, 1.0, 1e-9);
  ASSERT_EQ(g.gaps.size(), 1u);
  EXPECT_EQ(g.gaps[0].line_before, 5u);
  EXPECT_EQ(g.gaps[0].line_after, 6u);
  EXPECT_NEAR(g.gaps[0].periods, 4.0, 1e-9);
  EXPECT_EQ(d.gyro.size(), 7u);  // listed, not dropped
  EXPECT_EQ(import_telemetry(m, {.max_gap_periods = 2.0}).report.sources[0].gaps.size(), 2u);
  EXPECT_EQ(import_telemetry(m, {.max_gap_periods = 5.0}).report.sources[0].gaps.size(), 0u);
  EXPECT_THROW((void)import_telemetry(m, {.max_gap_periods = 1.0}), std::invalid_argument);
}

TEST(ImportClean, InvalidValuesAreErrorsAtTheirLineOrDroppedAndListed) {
  struct Case {
    std::string row;
    std::string column;
  };
  for (const Case& c : {Case{"1,nan,0,0,0,0,0,1", "wx"}, Case{"1,0,inf,0,0,0,0,1", "wy"},
                        Case{"1,0,0,,0,0,0,1", "wz"}, Case{"1,0,0,200,0,0,0,1", "wz"},
                        Case{"1,0,0,0,0,0,0,1.1", "q0"}, Case{"1,0,0,0,0,0,0,x", "q3"},
                        Case{"-inf,0,0,0,0,0,0,1", "t"}}) {
    Fixture f;
    write_file(f.csv(), "t,wx,wy,wz,q0,q1,q2,q3\n0,0,0,0,0,0,0,1\n" + c.row + "\n2,0,0,0,0,0,0,1\n");
    const io::ImportMapping m = f.mapping(mapping_text(kSeconds));
    const std::string err = error_of(m);
    EXPECT_NE(err.find("data.csv:3: column \"" + c.column + "\""), std::string::npos) << c.row << ": " << err;
    const io::ImportedDataset d = import_telemetry(m, {.drop_invalid = true});
    // The row is invalid for the gyro, the tracker or both (the time), never silently kept.
    std::size_t listed = 0;
    for (const io::SourceReport& s : d.report.sources) {
      for (const io::InvalidRow& i : s.invalid) {
        EXPECT_EQ(i.line, 3u);
        EXPECT_EQ(i.column, c.column);
        ++listed;
      }
      EXPECT_EQ(s.rows_kept + s.invalid.size(), s.rows_read);
    }
    EXPECT_GE(listed, 1u) << c.row;
  }
}

TEST(ImportClean, ASourceWithNoValidRowIsAnError) {
  Fixture f;
  write_file(f.csv(), "t,wx,wy,wz,q0,q1,q2,q3\n0,nan,0,0,0,0,0,1\n");
  EXPECT_NE(error_of(f.mapping(mapping_text(kSeconds)), {.drop_invalid = true}).find("no valid rows"),
            std::string::npos);
}

// --- the mapping file ---------------------------------------------------------------------------

TEST(ImportMapping, ErrorsNameTheLineOfTheValue) {
  auto err = [](const std::string& text) {
    try {
      (void)parse_mapping(text, "map.json", ".");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  std::string t = mapping_text(kSeconds, "deg/min");
  EXPECT_NE(err(t).find("map.json:7: gyro.unit: \"deg/min\" is not one of"), std::string::npos) << err(t);
  t = mapping_text(kSeconds, "rad/s", "wxyz");
  EXPECT_NE(err(t).find("map.json:8: trackers[0].order"), std::string::npos) << err(t);
  t = mapping_text(R"({ "format": "gps_week_seconds", "column": "t" })");
  EXPECT_NE(err(t).find("map.json:6: time: unknown key \"column\""), std::string::npos) << err(t);
  t = mapping_text(kSeconds, "rad/s", "scalar_last", "q_I_S", "\"2016-12-30T23:59:60Z\"");
  EXPECT_NE(err(t).find("map.json:4: epoch:"), std::string::npos) << err(t);
  t = mapping_text(kSeconds);
  t.replace(t.find("hamilton-import/1"), 17, "hamilton-dataset/1");
  EXPECT_NE(err(t).find("map.json:2: format: expected \"hamilton-import/1\""), std::string::npos) << err(t);
}

TEST(ImportMapping, AMissingColumnIsReportedAtTheHeader) {
  Fixture f;
  write_file(f.csv(), "t,wx,wy,omega_z,q0,q1,q2,q3\n0,0,0,0,0,0,0,1\n");
  const std::string err = error_of(f.mapping(mapping_text(kSeconds)));
  EXPECT_NE(err.find("data.csv:1: no column \"wz\""), std::string::npos) << err;
}

// --- the shipped example exports -----------------------------------------------------------------

TEST(ImportExamples, GroundStationPass) {
  const io::ImportMapping m = io::read_mapping(fs::path(HAMILTON_EXAMPLES_DIR) / "ground_station_mapping.json");
  const io::ImportedDataset d = import_telemetry(m);
  EXPECT_EQ(d.info.epoch, "2026-03-20T00:00:00Z");
  for (const io::SourceReport& s : d.report.sources) {
    EXPECT_EQ(s.rows_read, 362u);
    ASSERT_EQ(s.duplicates.size(), 1u);  // the packet received twice
    EXPECT_EQ(s.duplicates[0].line, 103u);
    ASSERT_EQ(s.gaps.size(), 1u);  // the 8 s drop-out
    EXPECT_NEAR(s.gaps[0].t_before, 40.0, 1e-9);
    EXPECT_NEAR(s.gaps[0].t_after, 48.2, 1e-9);
  }
  // The simulated record is on a 0.2 s grid from the epoch.
  for (const GyroSample& g : d.gyro) EXPECT_NEAR(std::remainder(g.t, 0.2), 0.0, 1e-9) << g.t;
  // deg/s became rad/s: the nadir pitch rate of a 500 km orbit, 2π / 5677 s = 1.107e-3 rad/s.
  EXPECT_NEAR(d.gyro[10].omega_G.y(), -1.107e-3, 2e-5);
}

TEST(ImportExamples, ObcGpsAcrossTheLeapSecondNeedsSort) {
  const io::ImportMapping m = io::read_mapping(fs::path(HAMILTON_EXAMPLES_DIR) / "obc_gps_mapping.json");
  const std::string err = error_of(m);
  EXPECT_NE(err.find("obc_gyro.csv:126:"), std::string::npos) << err;
  const io::ImportedDataset d = import_telemetry(m, {.sort = true});
  EXPECT_EQ(d.report.sources[0].reordered.size(), 2u);
  ASSERT_EQ(d.gyro.size(), 401u);
  // The record starts 20 s before the leap second and lasts 40 SI seconds: a leap second lost or
  // counted twice would shift every later sample by 1 s off the 0.1 s grid's count.
  for (std::size_t i = 0; i < d.gyro.size(); ++i) EXPECT_NEAR(d.gyro[i].t, 0.1 * static_cast<double>(i), 1e-6) << i;
  EXPECT_EQ(d.attitudes.size(), 162u);
}


TEST(ImportExamples, TheImportedDatasetIsWrittenAtomicallyAndLoadsBack) {
  const io::ImportMapping m = io::read_mapping(fs::path(HAMILTON_EXAMPLES_DIR) / "obc_gps_mapping.json");
  const io::ImportedDataset d = import_telemetry(m, {.sort = true});
  TempDir dir("import_write");
  const fs::path out = dir.path / "obc";
  io::write_imported(out, d);
  const io::Dataset back = io::load_dataset(out);
  EXPECT_FALSE(back.info.stars_file.has_value());
  ASSERT_TRUE(back.info.attitudes_file.has_value());
  EXPECT_EQ(back.info.epoch, "2016-12-31T23:59:40Z");
  ASSERT_EQ(back.gyro.size(), d.gyro.size());
  for (std::size_t i = 0; i < d.gyro.size(); ++i) {
    EXPECT_EQ(back.gyro[i].t, d.gyro[i].t);
    EXPECT_EQ(back.gyro[i].omega_G, d.gyro[i].omega_G);
  }
  ASSERT_EQ(back.attitudes.size(), d.attitudes.size());
  for (std::size_t i = 0; i < d.attitudes.size(); ++i) {
    EXPECT_EQ(back.attitudes[i].t, d.attitudes[i].t);
    EXPECT_EQ(back.attitudes[i].tracker, d.attitudes[i].tracker);
    EXPECT_LT(error_angle(back.attitudes[i].q_I_S, d.attitudes[i].q_I_S), 1e-15);
    // The export's per-row sigma (6, 6, 40 arcsec) is kept, not replaced by the declared default.
    EXPECT_NEAR(std::sqrt(back.attitudes[i].cov_S(2, 2)), 40.0 * std::numbers::pi / 648000.0, 1e-18);
  }
}


// The imported attitudes agree with the imported rates (example 1: one tracker, q_S_I scalar-first
// and deg/s in the export) and with each other (example 2: two trackers): an independent check of
// the conventions, since a conjugation or an order mix-up would put the body's motion in the wrong
// frame. Noise: (6, 6, 40) arcsec per tracker axis; over 10 s the body turns 0.64°.
TEST(ImportExamples, TheImportedAttitudesAgreeWithTheRatesAndWithEachOther) {
  constexpr double kArcsec = std::numbers::pi / 648000.0;
  {
    const io::ImportedDataset d =
        import_telemetry(io::read_mapping(fs::path(HAMILTON_EXAMPLES_DIR) / "ground_station_mapping.json"));
    const Quaternion q_B_S = d.info.trackers[0].q_B_S;
    ASSERT_EQ(d.attitudes.size(), d.gyro.size());
    for (const bool conjugated : {false, true}) {
      auto body = [&](std::size_t i) {
        const Quaternion q = conjugated ? d.attitudes[i].q_I_S.conjugate() : d.attitudes[i].q_I_S;
        return q * q_B_S.conjugate();
      };
      double worst = 0.0;
      for (std::size_t i = 0; i + 50 < 200; i += 25) {
        ASSERT_EQ(d.attitudes[i + 50].t, d.gyro[i + 50].t);
        Quaternion q = body(i);
        for (std::size_t j = i + 1; j <= i + 50; ++j) q = propagate(q, d.gyro[j].omega_G, d.gyro[j].t - d.gyro[j - 1].t);
        worst = std::max(worst, error_angle(q, body(i + 50)));
      }
      if (conjugated) {
        EXPECT_GT(worst, 3000 * kArcsec);  // the test would see a wrong convention
      } else {
        EXPECT_LT(worst, 3 * std::sqrt(2.0) * 40 * kArcsec);
      }
    }
  }
  {
    const io::ImportedDataset d = import_telemetry(
        io::read_mapping(fs::path(HAMILTON_EXAMPLES_DIR) / "obc_gps_mapping.json"), {.sort = true});
    const Quaternion m1 = d.info.trackers[0].q_B_S, m2 = d.info.trackers[1].q_B_S;
    ASSERT_EQ(d.attitudes.size() % 2, 0u);
    for (std::size_t i = 0; i < d.attitudes.size(); i += 2) {
      const TrackerAttitude& a = d.attitudes[i];
      const TrackerAttitude& b = d.attitudes[i + 1];
      ASSERT_EQ(a.t, b.t);
      ASSERT_EQ(a.tracker, 0u);
      ASSERT_EQ(b.tracker, 1u);
      EXPECT_LT(error_angle(a.q_I_S * m1.conjugate(), b.q_I_S * m2.conjugate()), 3 * std::sqrt(2.0) * 40 * kArcsec)
          << a.t;
    }
  }
}

}  // namespace
}  // namespace hamilton
