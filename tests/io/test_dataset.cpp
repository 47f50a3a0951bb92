// hamilton-dataset/1: the strict CSV dialect, dataset.json, the streaming readers and the atomic
// writers. Round trips are checked bit for bit; every bad input of docs/dataset-format.md is
// checked for its exact "FILE:LINE: " prefix and for a message that names the problem; number
// parsing is checked against the C library's strtod (an independent implementation).
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <bit>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <streambuf>
#include <string>
#include <system_error>
#include <unistd.h>
#include <vector>

#include "testing/random.hpp"

namespace hamilton::io {
namespace {

namespace fs = std::filesystem;
using testing::Rng;

// ---- helpers ------------------------------------------------------------------------------------

// A fresh directory under the system temporary directory, removed with everything in it.
class TempDir {
 public:
  TempDir() {
    static int counter = 0;
    std::random_device rd;
    path_ = fs::temp_directory_path() /
            ("hamilton-test-dataset-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + "-" +
             std::to_string(rd()));
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

void write_text(const fs::path& file, const std::string& text) {
  std::ofstream out(file, std::ios::binary);
  out << text;
  ASSERT_TRUE(out.good());
}

std::string read_text(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<std::string> list_dir(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

// Runs f and checks it throws an InputError whose what() starts with `prefix` ("FILE:LINE: ") and
// contains `needle`.
template <typename F>
::testing::AssertionResult FailsWith(F&& f, const std::string& prefix, const std::string& needle) {
  try {
    f();
  } catch (const InputError& e) {
    const std::string what = e.what();
    if (what.rfind(prefix, 0) != 0) {
      return ::testing::AssertionFailure() << "what() = '" << what << "' does not start with '" << prefix << "'";
    }
    if (what.find(needle) == std::string::npos) {
      return ::testing::AssertionFailure() << "what() = '" << what << "' does not mention '" << needle << "'";
    }
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw a non-InputError: " << e.what();
  }
  return ::testing::AssertionFailure() << "did not throw";
}

std::vector<GyroSample> read_gyro(const std::string& text, const std::string& name = "gyro.csv") {
  std::istringstream in(text);
  GyroReader r(in, name);
  std::vector<GyroSample> out;
  GyroSample s;
  while (r.next(s)) out.push_back(s);
  return out;
}

std::vector<StarTracker> two_trackers() {
  StarTracker a;
  a.id = "st1";
  a.sigma = 1e-5;
  StarTracker b;
  b.id = "st2";
  b.sigma = 2e-5;
  b.q_B_S = Quaternion::from_xyzw(0.0, 0.0, std::sqrt(0.5), std::sqrt(0.5));
  return {a, b};
}

std::vector<StarExposure> read_stars(const std::string& text, const std::string& name = "stars.csv") {
  const auto trackers = two_trackers();
  std::istringstream in(text);
  StarReader r(in, name, trackers);
  std::vector<StarExposure> out;
  StarExposure e;
  while (r.next(e)) out.push_back(e);
  return out;
}

std::vector<AttitudeSample> read_truth(const std::string& text, const std::string& name = "truth.csv") {
  std::istringstream in(text);
  TruthReader r(in, name);
  std::vector<AttitudeSample> out;
  AttitudeSample s;
  while (r.next(s)) out.push_back(s);
  return out;
}

std::vector<EstimateRow> read_estimates(const std::string& text, const std::string& name = "est.csv") {
  std::istringstream in(text);
  EstimateReader r(in, name);
  std::vector<EstimateRow> out;
  EstimateRow row;
  while (r.next(row)) out.push_back(row);
  return out;
}

// A finite double drawn from all bit patterns: every exponent, subnormals, both zeros.
double random_finite(std::mt19937_64& gen) {
  for (;;) {
    const double v = std::bit_cast<double>(gen());
    if (std::isfinite(v)) return v;
  }
}

// =================================================================================================
// Numbers
// =================================================================================================

TEST(CsvNumber, AcceptsTheDialectsSyntaxAndAgreesWithStrtod) {
  for (const char* text : {"0", "1", "-0.25", "1.5e-7", "1E+3", "123456789012345678901234567890", "5e-324",
                           "1.7976931348623157e308", "2.2250738585072014e-308", "0.1", ".5", "5.", "-0"}) {
    double v = 42.0;
    ASSERT_EQ(csv::parse_number(text, v), csv::NumberError::none) << text;
    EXPECT_EQ(bits(v), bits(std::strtod(text, nullptr))) << text;
  }
  double v = 0.0;
  ASSERT_EQ(csv::parse_number("-0", v), csv::NumberError::none);
  EXPECT_TRUE(std::signbit(v));
}

TEST(CsvNumber, RejectsEverythingElse) {
  using E = csv::NumberError;
  const std::pair<const char*, E> cases[] = {
      {"", E::empty},          {" 1", E::syntax},       {"1 ", E::syntax},          {"+1", E::syntax},
      {"0x10", E::syntax},     {"1e", E::syntax},       {"1.2.3", E::syntax},       {"--1", E::syntax},
      {"1,5", E::syntax},      {"abc", E::syntax},      {"1d", E::syntax},          {"nan", E::non_finite},
      {"NaN", E::non_finite},   {"inf", E::non_finite},   {"-inf", E::non_finite},     {"Infinity", E::non_finite},
      {"1e400", E::out_of_range}, {"-1e400", E::out_of_range}};
  for (const auto& [text, expected] : cases) {
    double v = 0.0;
    EXPECT_EQ(csv::parse_number(text, v), expected) << "'" << text << "'";
  }
}

// The writer's shortest form reads back to the same bits, over all kinds of doubles; strtod
// (independent of fmt and fast_float) reads it the same way.
TEST(CsvNumber, WrittenFormRoundTripsBitForBit) {
  std::mt19937_64 gen(20260320);
  for (int i = 0; i < 100000; ++i) {
    const double x = random_finite(gen);
    std::string text;
    csv::append_number(text, x);
    double y = 0.0;
    ASSERT_EQ(csv::parse_number(text, y), csv::NumberError::none) << text;
    ASSERT_EQ(bits(x), bits(y)) << text;
    ASSERT_EQ(bits(x), bits(std::strtod(text.c_str(), nullptr))) << text;
    // Shortest round trip never needs more than 17 significant digits.
    ASSERT_LE(text.size(), 24u) << text;
  }
  std::string t;
  csv::append_number(t, 0.1);
  EXPECT_EQ(t, "0.1");
}

// =================================================================================================
// The CSV dialect (through csv::Reader directly)
// =================================================================================================

csv::HeaderSpec abc_spec() {
  csv::HeaderSpec spec;
  spec.required = {"a", "b", "c"};
  spec.optional = {"d", "e"};
  return spec;
}

void read_all(const std::string& text, const csv::HeaderSpec& spec = abc_spec()) {
  std::istringstream in(text);
  csv::Reader r(in, "x.csv");
  r.read_header(spec);
  while (r.next()) {
    for (std::size_t i = 0; i < r.columns().size(); ++i) (void)r.number(i);
  }
}

TEST(CsvReader, LineNumbersFieldsAndOptionalColumnsInAnyOrder) {
  std::istringstream in("a,b,c,e,d\n1,2,3,5,4\n6,7,8,10,9\n");
  csv::Reader r(in, "x.csv");
  r.read_header(abc_spec());
  EXPECT_EQ(r.line(), 1u);
  ASSERT_EQ(r.column("d"), std::optional<std::size_t>(4));
  ASSERT_EQ(r.column("e"), std::optional<std::size_t>(3));
  EXPECT_FALSE(r.column("f").has_value());
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.line(), 2u);
  EXPECT_EQ(r.number(*r.column("d")), 4.0);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.line(), 3u);
  EXPECT_EQ(r.field(0), "6");
  EXPECT_EQ(r.number(3), 10.0);
  EXPECT_FALSE(r.next());
  EXPECT_FALSE(r.next());
}

TEST(CsvReader, CrLfLineEndsAreTolerated) {
  std::istringstream in("a,b,c\r\n1,2,3\r\n4,5,6\n");
  csv::Reader r(in, "x.csv");
  r.read_header(abc_spec());
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.number(2), 3.0);
  ASSERT_TRUE(r.next());
  EXPECT_EQ(r.number(2), 6.0);
  EXPECT_FALSE(r.next());
}

TEST(CsvReader, HeaderErrors) {
  EXPECT_TRUE(FailsWith([] { read_all(""); }, "x.csv:1: ", "empty file"));
  EXPECT_TRUE(FailsWith([] { read_all("\n"); }, "x.csv:1: ", "empty header"));
  EXPECT_TRUE(FailsWith([] { read_all("1,2,3\n"); }, "x.csv:1: ", "missing header"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b\n1,2\n"); }, "x.csv:1: ", "missing column 'c'"));
  EXPECT_TRUE(FailsWith([] { read_all("a,c,b\n"); }, "x.csv:1: ", "column 2 is 'c', expected 'b'"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,x\n"); }, "x.csv:1: ", "missing column 'c'"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c,f\n"); }, "x.csv:1: ", "unknown column 'f'"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c,d,d\n"); }, "x.csv:1: ", "duplicate column 'd'"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c,,d\n"); }, "x.csv:1: ", "empty column name"));
  EXPECT_TRUE(FailsWith([] { read_all("a, b,c\n"); }, "x.csv:1: ", "spaces"));
  EXPECT_TRUE(FailsWith([] { read_all("\xEF\xBB\xBF" "a,b,c\n"); }, "x.csv:1: ", "byte-order mark"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c"); }, "x.csv:1: ", "truncated last line"));
  csv::HeaderSpec extras = abc_spec();
  extras.allow_extra = true;
  EXPECT_NO_THROW(read_all("a,b,c,zz,d\n1,2,3,4,5\n", extras));
  EXPECT_TRUE(FailsWith([&] { read_all("a,b,c,zz,zz\n", extras); }, "x.csv:1: ", "duplicate column 'zz'"));
}

TEST(CsvReader, RecordErrors) {
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3\n1,2\n"); }, "x.csv:3: ", "wrong column count"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3,4\n"); }, "x.csv:2: ", "expected 3 fields"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3,4\n"); }, "x.csv:2: ", "found 4"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,,3\n"); }, "x.csv:2: ", "column 'b': empty field"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,\n"); }, "x.csv:2: ", "column 'c': empty field"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3\n\n4,5,6\n"); }, "x.csv:3: ", "blank line"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3\n4,5,6"); }, "x.csv:3: ", "truncated last line"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3\r"); }, "x.csv:2: ", "truncated last line"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,x,3\n"); }, "x.csv:2: ", "column 'b': not a number: \"x\""));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2, 3\n"); }, "x.csv:2: ", "column 'c': not a number"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,3\r4\n"); }, "x.csv:2: ", "column 'c': not a number"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,nan,3\n"); }, "x.csv:2: ", "column 'b': NaN/Inf"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1,2,-inf\n"); }, "x.csv:2: ", "column 'c': NaN/Inf"));
  EXPECT_TRUE(FailsWith([] { read_all("a,b,c\n1e999,2,3\n"); }, "x.csv:2: ", "column 'a': number out of the range"));
  const std::string long_line = "a,b,c\n" + std::string(csv::kMaxLineLength + 1, '1') + ",2,3\n";
  EXPECT_TRUE(FailsWith([&] { read_all(long_line); }, "x.csv:2: ", "line longer than"));
}

TEST(CsvReader, TextFields) {
  csv::HeaderSpec spec;
  spec.required = {"id", "name"};
  spec.may_be_empty = {"name"};
  auto read_text_fields = [&](const std::string& text) {
    std::istringstream in(text);
    csv::Reader r(in, "t.csv");
    r.read_header(spec);
    std::vector<std::string> got;
    while (r.next()) {
      got.emplace_back(r.text(0));
      got.emplace_back(r.text(1));
    }
    return got;
  };
  EXPECT_EQ(read_text_fields("id,name\nst1,\nst2,HIP 1234\n"),
            (std::vector<std::string>{"st1", "", "st2", "HIP 1234"}));
  EXPECT_TRUE(FailsWith([&] { read_text_fields("id,name\n,x\n"); }, "t.csv:2: ", "column 'id': empty field"));
  EXPECT_TRUE(FailsWith([&] { read_text_fields("id,name\n\"st1\",x\n"); }, "t.csv:2: ", "quoted fields"));
  EXPECT_TRUE(FailsWith([&] { read_text_fields("id,name\nst1 ,x\n"); }, "t.csv:2: ", "column 'id': has leading"));
  EXPECT_TRUE(FailsWith([&] { read_text_fields(std::string("id,name\ns\0t,x\n", 14)); }, "t.csv:2: ",
                        "control character"));
  EXPECT_EQ(csv::text_field_problem("ok"), std::nullopt);
  EXPECT_NE(csv::text_field_problem("a,b"), std::nullopt);
  EXPECT_NE(csv::text_field_problem(""), std::nullopt);
  EXPECT_EQ(csv::text_field_problem("", true), std::nullopt);
}

TEST(CsvReader, MissingFile) {
  TempDir dir;
  const fs::path file = dir / "nope.csv";
  EXPECT_TRUE(FailsWith([&] { (void)csv::Reader::open(file); }, file.string() + ": ", "file not found"));
  EXPECT_TRUE(FailsWith([&] { (void)csv::Reader::open(dir.path()); }, dir.path().string() + ": ", "is a directory"));
}

// =================================================================================================
// gyro.csv
// =================================================================================================

TEST(Gyro, RoundTripIsBitExact) {
  TempDir dir;
  std::mt19937_64 gen(7);
  std::vector<GyroSample> samples;
  double t = -1e6;
  for (int i = 0; i < 5000; ++i) {
    GyroSample s;
    // Adjacent doubles (one ulp apart) must stay distinct and increasing through the text form.
    t = (i % 3 == 0) ? std::nextafter(t, 1e300) : t + std::ldexp(1.0, static_cast<int>(gen() % 30) - 10);
    s.t = t;
    // Any bit pattern inside the rates the reader accepts (|w| ≤ kMaxGyroRate), and its ends.
    s.omega_G = Eigen::Vector3d(std::fmod(random_finite(gen), kMaxGyroRate), std::fmod(random_finite(gen), kMaxGyroRate),
                                std::fmod(random_finite(gen), kMaxGyroRate));
    if (i == 1) s.omega_G = Eigen::Vector3d(-0.0, 5e-324, -kMaxGyroRate);
    samples.push_back(s);
  }
  GyroWriter w(dir / "gyro.csv");
  for (const auto& s : samples) w.write(s);
  w.commit();
  EXPECT_EQ(list_dir(dir.path()), std::vector<std::string>{"gyro.csv"});

  GyroReader r(dir / "gyro.csv");
  GyroSample s;
  std::size_t n = 0;
  while (r.next(s)) {
    ASSERT_LT(n, samples.size());
    ASSERT_EQ(bits(s.t), bits(samples[n].t)) << n;
    for (int k = 0; k < 3; ++k) ASSERT_EQ(bits(s.omega_G[k]), bits(samples[n].omega_G[k])) << n;
    EXPECT_EQ(r.line(), n + 2);
    ++n;
  }
  EXPECT_EQ(n, samples.size());
}

TEST(Gyro, ReadsTheSpecsExample) {
  const auto g = read_gyro("t,wx,wy,wz\n0,0.001,-0.002,3e-4\n0.01,1,2,3\n");
  ASSERT_EQ(g.size(), 2u);
  EXPECT_EQ(g[0].t, 0.0);
  EXPECT_EQ(g[0].omega_G, Eigen::Vector3d(0.001, -0.002, 3e-4));
  EXPECT_EQ(g[1].t, 0.01);
}

TEST(Gyro, BadInput) {
  const std::string h = "t,wx,wy,wz\n";
  EXPECT_TRUE(FailsWith([&] { read_gyro(""); }, "gyro.csv:1: ", "empty file"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h); }, "gyro.csv:2: ", "no data rows"));
  EXPECT_TRUE(FailsWith([&] { read_gyro("0,1,2,3\n1,1,2,3\n"); }, "gyro.csv:1: ", "missing header"));
  EXPECT_TRUE(FailsWith([&] { read_gyro("t,wx,wy\n0,1,2\n"); }, "gyro.csv:1: ", "missing column 'wz'"));
  EXPECT_TRUE(FailsWith([&] { read_gyro("t,wx,wy,wz,temp\n"); }, "gyro.csv:1: ", "unknown column 'temp'"));
  EXPECT_TRUE(FailsWith([&] { read_gyro("time,wx,wy,wz\n"); }, "gyro.csv:1: ", "missing column 't'"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,3\n1,1,2\n"); }, "gyro.csv:3: ", "wrong column count"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,3\n1,1,2,3,4\n"); }, "gyro.csv:3: ", "wrong column count"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,abc,3\n"); }, "gyro.csv:2: ", "column 'wy': not a number"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,NaN\n"); }, "gyro.csv:2: ", "column 'wz': NaN/Inf"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "inf,1,2,3\n"); }, "gyro.csv:2: ", "column 't': NaN/Inf"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,3\n1,1,2,3\n1,1,2,3\n"); }, "gyro.csv:4: ",
                        "column 't': duplicate time t = 1 (also on line 3)"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,3\n1,1,2,3\n0.5,1,2,3\n"); }, "gyro.csv:4: ",
                        "column 't': time not increasing"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,3\n1,1,2,3"); }, "gyro.csv:3: ", "truncated last line"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,,3\n"); }, "gyro.csv:2: ", "column 'wy': empty field"));
  // A rate no gyro can measure is a corrupted row, reported where it is (it used to surface as
  // "quaternion cannot be normalized" deep in the filter). The limit itself is accepted.
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,1,2,3\n1,1e300,2,3\n"); }, "gyro.csv:3: ",
                        "column 'wx': rate 1e+300 rad/s is beyond any gyro's range"));
  EXPECT_TRUE(FailsWith([&] { read_gyro(h + "0,0,0,-100.5\n"); }, "gyro.csv:2: ", "column 'wz': rate -100.5 rad/s"));
  EXPECT_EQ(read_gyro(h + "0,100,-100,0\n").size(), 1u);
  TempDir dir;
  EXPECT_TRUE(FailsWith([&] { GyroReader r(dir / "gyro.csv"); }, (dir / "gyro.csv").string() + ": ",
                        "file not found"));
}

// =================================================================================================
// stars.csv
// =================================================================================================

StarObservation star(const Eigen::Vector3d& b, const Eigen::Vector3d& r, double sigma, std::string id = "") {
  StarObservation s;
  s.b_S = b;
  s.r_I = r;
  s.sigma = sigma;
  s.star_id = std::move(id);
  return s;
}

TEST(Stars, GroupsConsecutiveRowsIntoExposures) {
  const std::string text =
      "t,tracker,bx,by,bz,rx,ry,rz\n"
      "1,st1,0,0,1,1,0,0\n"
      "1,st1,0,1,0,0,1,0\n"
      "1,st2,1,0,0,0,0,1\n"
      "2,st2,0,0,1,0,0,1\n"
      "2,st1,0,0,1,0,0,1\n"
      "2,st1,0,0,-1,0,0,-1\n"
      "2,st1,1,0,0,1,0,0\n";
  const auto trackers = two_trackers();
  std::istringstream in(text);
  StarReader r(in, "stars.csv", trackers);
  StarExposure e;
  ASSERT_TRUE(r.next(e));
  EXPECT_EQ(e.t, 1.0);
  EXPECT_EQ(e.tracker, 0u);
  ASSERT_EQ(e.stars.size(), 2u);
  EXPECT_EQ(e.stars[1].b_S, Eigen::Vector3d(0, 1, 0));
  EXPECT_EQ(e.stars[0].sigma, 1e-5);  // tracker default
  EXPECT_EQ(e.stars[0].star_id, "");
  EXPECT_EQ(r.line(), 3u);
  ASSERT_TRUE(r.next(e));
  EXPECT_EQ(e.tracker, 1u);
  EXPECT_EQ(e.stars.size(), 1u);
  EXPECT_EQ(e.stars[0].sigma, 2e-5);
  ASSERT_TRUE(r.next(e));
  EXPECT_EQ(e.t, 2.0);
  EXPECT_EQ(e.tracker, 1u);
  ASSERT_TRUE(r.next(e));
  EXPECT_EQ(e.tracker, 0u);
  ASSERT_EQ(e.stars.size(), 3u);
  EXPECT_EQ(e.stars[1].r_I, Eigen::Vector3d(0, 0, -1));
  EXPECT_EQ(r.line(), 8u);
  EXPECT_FALSE(r.next(e));
  EXPECT_FALSE(r.next(e));
}

TEST(Stars, OptionalColumnsInAnyOrderAndSigmaOverride) {
  const auto a = read_stars("t,tracker,bx,by,bz,rx,ry,rz,star_id,sigma\n0,st2,0,0,1,0,0,1,HIP 7,3e-6\n0,st1,0,0,1,0,0,1,,4e-6\n");
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(a[0].stars[0].sigma, 3e-6);
  EXPECT_EQ(a[0].stars[0].star_id, "HIP 7");
  EXPECT_EQ(a[1].stars[0].sigma, 4e-6);
  EXPECT_EQ(a[1].stars[0].star_id, "");
  const auto b = read_stars("t,tracker,bx,by,bz,rx,ry,rz,sigma\n0,st2,0,0,1,0,0,1,3e-6\n");
  EXPECT_EQ(b[0].stars[0].sigma, 3e-6);
}

TEST(Stars, UnitToleranceIsAsDocumented) {
  const std::string h = "t,tracker,bx,by,bz,rx,ry,rz\n";
  // 1 + 0.9e-6 is inside the 1e-6 tolerance, 1 + 1.1e-6 is not.
  EXPECT_NO_THROW(read_stars(h + "0,st1,0,0,1.0000009,0,0,1\n"));
  EXPECT_NO_THROW(read_stars(h + "0,st1,0,0,0.9999991,0,0,1\n"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "0,st1,0,0,1.0000011,0,0,1\n"); }, "stars.csv:2: ",
                        "columns bx,by,bz: b is not a unit vector"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "0,st1,0,0,1,0.6,0.6,0.6\n"); }, "stars.csv:2: ",
                        "columns rx,ry,rz: r is not a unit vector"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "0,st1,0,0,1,0,0,1\n0,st1,0,0,0,0,0,1\n"); }, "stars.csv:3: ",
                        "columns bx,by,bz: b is the zero vector"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "0,st1,0,0,1,-0,0,0\n"); }, "stars.csv:2: ",
                        "r is the zero vector"));
}

TEST(Stars, BadInput) {
  const std::string h = "t,tracker,bx,by,bz,rx,ry,rz\n";
  const std::string row = ",st1,0,0,1,0,0,1\n";
  EXPECT_TRUE(FailsWith([&] { read_stars(""); }, "stars.csv:1: ", "empty file"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h); }, "stars.csv:2: ", "no data rows"));
  EXPECT_TRUE(FailsWith([&] { read_stars("t,tracker,bx,by,bz,rx,ry\n"); }, "stars.csv:1: ", "missing column 'rz'"));
  EXPECT_TRUE(FailsWith([&] { read_stars("t,tracker,bx,by,bz,rx,ry,rz,mag\n"); }, "stars.csv:1: ",
                        "unknown column 'mag'"));
  EXPECT_TRUE(FailsWith([&] { read_stars("t,tracker,bx,by,bz,rx,ry,rz,sigma,sigma\n"); }, "stars.csv:1: ",
                        "duplicate column 'sigma'"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "0,st3,0,0,1,0,0,1\n"); }, "stars.csv:2: ",
                        "column 'tracker': unknown tracker id \"st3\""));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "1" + row + "0.5" + row); }, "stars.csv:3: ",
                        "column 't': time not increasing"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "1" + row + "1,st2,0,0,1,0,0,1\n1" + row); }, "stars.csv:4: ",
                        "already has an exposure at t = 1 (line 2)"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "1" + row + "x" + row); }, "stars.csv:3: ", "column 't': not a number"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "1,st1,0,0,nan,0,0,1\n"); }, "stars.csv:2: ", "column 'bz': NaN/Inf"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "1,st1,0,0,1,0,0\n"); }, "stars.csv:2: ", "wrong column count"));
  EXPECT_TRUE(FailsWith([&] { read_stars(h + "1" + row + "2,st1,0,0,1,0,0,1"); }, "stars.csv:3: ",
                        "truncated last line"));
  const std::string hs = "t,tracker,bx,by,bz,rx,ry,rz,sigma\n";
  EXPECT_TRUE(FailsWith([&] { read_stars(hs + "1,st1,0,0,1,0,0,1,0\n"); }, "stars.csv:2: ",
                        "column 'sigma': sigma must be in [1e-10, 0.1] rad, found 0"));
  EXPECT_TRUE(FailsWith([&] { read_stars(hs + "1,st1,0,0,1,0,0,1,-1e-5\n"); }, "stars.csv:2: ",
                        "column 'sigma': sigma must be in [1e-10, 0.1] rad"));
  // A σ whose square underflows (it used to make a singular covariance and a silently dropped
  // exposure), and one of a radian.
  EXPECT_TRUE(FailsWith([&] { read_stars(hs + "1,st1,0,0,1,0,0,1,1e-300\n"); }, "stars.csv:2: ",
                        "column 'sigma': sigma must be in [1e-10, 0.1] rad, found 1e-300"));
  EXPECT_TRUE(FailsWith([&] { read_stars(hs + "1,st1,0,0,1,0,0,1,1\n"); }, "stars.csv:2: ", "found 1"));
  EXPECT_TRUE(FailsWith([&] { read_stars(hs + "1,st1,0,0,1,0,0,1,\n"); }, "stars.csv:2: ",
                        "column 'sigma': empty field"));
}

TEST(Stars, RoundTripIsBitExact) {
  TempDir dir;
  Rng rng(11);
  const auto trackers = two_trackers();
  std::vector<StarExposure> exposures;
  double t = 0.0;
  for (int k = 0; k < 400; ++k) {
    t += (k % 4 == 0) ? 0.0 : rng.uniform(1e-3, 0.5);
    StarExposure e;
    e.t = t;
    // Both trackers at the same t once in a while (k % 4 == 0 reuses the previous t).
    e.tracker = (k % 4 == 0 && k > 0) ? 1 - exposures.back().tracker : static_cast<std::size_t>(k % 2);
    const int n = 1 + k % 5;
    for (int i = 0; i < n; ++i) {
      e.stars.push_back(star(rng.unit_vector(), rng.unit_vector(), rng.uniform(1e-6, 1e-4),
                             i % 3 == 0 ? "" : "HIP " + std::to_string(k * 10 + i)));
    }
    exposures.push_back(e);
  }
  {
    StarWriter w(dir / "stars.csv", trackers, StarColumns{true, true});
    for (const auto& e : exposures) w.write(e);
    w.commit();
  }
  StarReader r(dir / "stars.csv", trackers);
  StarExposure e;
  std::size_t n = 0;
  while (r.next(e)) {
    ASSERT_LT(n, exposures.size());
    const StarExposure& x = exposures[n];
    ASSERT_EQ(bits(e.t), bits(x.t));
    ASSERT_EQ(e.tracker, x.tracker);
    ASSERT_EQ(e.stars.size(), x.stars.size());
    for (std::size_t i = 0; i < e.stars.size(); ++i) {
      for (int c = 0; c < 3; ++c) {
        ASSERT_EQ(bits(e.stars[i].b_S[c]), bits(x.stars[i].b_S[c]));
        ASSERT_EQ(bits(e.stars[i].r_I[c]), bits(x.stars[i].r_I[c]));
      }
      ASSERT_EQ(bits(e.stars[i].sigma), bits(x.stars[i].sigma));
      ASSERT_EQ(e.stars[i].star_id, x.stars[i].star_id);
    }
    ++n;
  }
  EXPECT_EQ(n, exposures.size());
}

TEST(Stars, WriterRefusesWhatTheReaderWouldReject) {
  TempDir dir;
  const auto trackers = two_trackers();
  auto attempt = [&](StarColumns cols, const StarExposure& e) {
    StarWriter w(dir / "stars.csv", trackers, cols);
    w.write(e);
  };
  StarExposure ok;
  ok.t = 1.0;
  ok.stars.push_back(star(Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitX(), 1e-5));
  EXPECT_NO_THROW(attempt({}, ok));
  StarExposure e = ok;
  e.stars[0].sigma = 3e-5;  // differs from the default, but no sigma column
  EXPECT_THROW(attempt({}, e), std::invalid_argument);
  EXPECT_NO_THROW(attempt({true, false}, e));
  e = ok;
  e.stars[0].b_S = Eigen::Vector3d(0, 0, 2);
  EXPECT_THROW(attempt({}, e), std::invalid_argument);
  e = ok;
  e.stars[0].star_id = "a,b";
  EXPECT_THROW(attempt({false, true}, e), std::invalid_argument);
  e = ok;
  e.stars.clear();
  EXPECT_THROW(attempt({}, e), std::invalid_argument);
  e = ok;
  e.tracker = 5;
  EXPECT_THROW(attempt({}, e), std::invalid_argument);
  {
    StarWriter w(dir / "stars.csv", trackers, {});
    w.write(ok);
    EXPECT_THROW(w.write(ok), std::invalid_argument);  // same tracker, same t
  }
  EXPECT_TRUE(list_dir(dir.path()).empty());  // nothing committed, nothing left behind
}

// =================================================================================================
// truth.csv
// =================================================================================================

TEST(Truth, RoundTripWithAndWithoutBias) {
  TempDir dir;
  Rng rng(5);
  for (const bool with_bias : {false, true}) {
    std::vector<AttitudeSample> samples;
    for (int i = 0; i < 1000; ++i) {
      AttitudeSample s;
      s.t = 0.1 * i;
      s.q_I_B = rng.rotation();  // either sign of w: written as given
      if (with_bias) s.bias_B = rng.gaussian(1e-5);
      samples.push_back(s);
    }
    samples[3].q_I_B = Quaternion::from_xyzw(0.0, 0.0, 1.0, -0.0);
    const fs::path file = dir / (with_bias ? "truth_b.csv" : "truth.csv");
    TruthWriter w(file, with_bias);
    for (const auto& s : samples) w.write(s);
    w.commit();
    TruthReader r(file);
    EXPECT_EQ(r.has_bias(), with_bias);
    AttitudeSample s;
    std::size_t n = 0;
    while (r.next(s)) {
      const Eigen::Vector4d a = s.q_I_B.xyzw();
      const Eigen::Vector4d b = samples[n].q_I_B.xyzw();
      for (int c = 0; c < 4; ++c) ASSERT_EQ(bits(a[c]), bits(b[c])) << n;
      ASSERT_EQ(s.bias_B.has_value(), with_bias);
      if (with_bias) {
        for (int c = 0; c < 3; ++c) ASSERT_EQ(bits((*s.bias_B)[c]), bits((*samples[n].bias_B)[c]));
      }
      ++n;
    }
    EXPECT_EQ(n, samples.size());
  }
}

TEST(Truth, BadInput) {
  const std::string h = "t,qx,qy,qz,qw\n";
  EXPECT_NO_THROW(read_truth(h + "0,0,0,0,1.0000009\n"));
  EXPECT_NO_THROW(read_truth("t,qx,qy,qz,qw,bz,by,bx\n0,0,0,0,1,1,2,3\n"));
  EXPECT_TRUE(FailsWith([&] { read_truth(h + "0,0,0,0,1\n1,0.5,0.5,0.5,0.6\n"); }, "truth.csv:3: ",
                        "columns qx,qy,qz,qw: quaternion norm"));
  EXPECT_TRUE(FailsWith([&] { read_truth(h + "0,0,0,0,1.0000011\n"); }, "truth.csv:2: ", "quaternion norm"));
  EXPECT_TRUE(FailsWith([&] { read_truth(h + "0,0,0,0,0\n"); }, "truth.csv:2: ", "zero quaternion"));
  EXPECT_TRUE(FailsWith([&] { read_truth(h + "0,0,0,0,1\n0,0,0,0,1\n"); }, "truth.csv:3: ", "duplicate time"));
  EXPECT_TRUE(FailsWith([&] { read_truth("t,qx,qy,qz,qw,bx\n"); }, "truth.csv:1: ", "bx,by,bz must be given all together"));
  EXPECT_TRUE(FailsWith([&] { read_truth("t,qw,qx,qy,qz\n"); }, "truth.csv:1: ", "column 2 is 'qw', expected 'qx'"));
  EXPECT_TRUE(FailsWith([&] { read_truth(h); }, "truth.csv:2: ", "no data rows"));
  EXPECT_TRUE(FailsWith([&] { read_truth(h + "0,0,0,0,1\n1,0,0,0,1"); }, "truth.csv:3: ", "truncated last line"));
}

// =================================================================================================
// Estimate output
// =================================================================================================

TEST(Estimates, RoundTripCanonicalSignAndCovarianceColumns) {
  TempDir dir;
  Rng rng(3);
  std::vector<EstimateRow> rows;
  for (int i = 0; i < 1000; ++i) {
    EstimateRow r;
    r.t = 0.25 * i;
    r.q_I_B = rng.rotation();
    r.bias_B = rng.gaussian(1e-5);
    r.sigma_att = rng.gaussian(1e-5).cwiseAbs();
    r.sigma_bias_B = rng.gaussian(1e-7).cwiseAbs();
    r.cov_att_offdiag = rng.gaussian(1e-11);
    rows.push_back(r);
  }
  rows[0].q_I_B = Quaternion::from_xyzw(0.0, 0.0, 1.0, -0.0);  // w = -0.0 must come out as +0.0
  rows[1].q_I_B = Quaternion::from_xyzw(0.6, 0.0, 0.0, -0.8);
  {
    EstimateWriter w(dir / "est.csv", {.cov_att_offdiag = true});
    for (const auto& r : rows) w.write(r);
    w.commit();
  }
  const std::string text = read_text(dir / "est.csv");
  EXPECT_EQ(text.substr(0, text.find('\n')),
            "t,qx,qy,qz,qw,bias_x,bias_y,bias_z,sigma_att_x,sigma_att_y,sigma_att_z,sigma_bias_x,sigma_bias_y,"
            "sigma_bias_z,cov_att_xy,cov_att_xz,cov_att_yz");
  EstimateReader reader(dir / "est.csv");
  EXPECT_EQ(reader.extra_columns(), kAttitudeCovarianceColumns);
  EXPECT_TRUE(reader.has_cov_att_offdiag());
  EstimateRow got;
  std::size_t n = 0;
  while (reader.next(got)) {
    const EstimateRow& want = rows[n];
    // Written with qw >= 0: the same rotation, and exactly ±q.
    const Eigen::Vector4d q = want.q_I_B.xyzw();
    const Eigen::Vector4d expected = std::signbit(q[3]) ? Eigen::Vector4d(-q) : q;
    for (int c = 0; c < 4; ++c) ASSERT_EQ(bits(got.q_I_B.xyzw()[c]), bits(expected[c])) << n;
    EXPECT_FALSE(std::signbit(got.q_I_B.w()));
    EXPECT_TRUE(testing::SameRotation(got.q_I_B, want.q_I_B, 1e-15));
    for (int c = 0; c < 3; ++c) {
      ASSERT_EQ(bits(got.bias_B[c]), bits(want.bias_B[c]));
      ASSERT_EQ(bits(got.sigma_att[c]), bits(want.sigma_att[c]));
      ASSERT_EQ(bits(got.sigma_bias_B[c]), bits(want.sigma_bias_B[c]));
      ASSERT_TRUE(got.cov_att_offdiag.has_value());
      ASSERT_EQ(bits((*got.cov_att_offdiag)[c]), bits((*want.cov_att_offdiag)[c]));
    }
    ++n;
  }
  EXPECT_EQ(n, rows.size());
}

TEST(Estimates, BadInput) {
  const std::string h =
      "t,qx,qy,qz,qw,bias_x,bias_y,bias_z,sigma_att_x,sigma_att_y,sigma_att_z,sigma_bias_x,sigma_bias_y,sigma_bias_z";
  const std::string ok = "0,0,0,0,1,0,0,0,1,1,1,1,1,1\n";
  EXPECT_TRUE(read_estimates(h + "\n").empty());  // a header alone is a valid (empty) estimate file
  // Further columns are accepted (and must be numbers); the covariance needs all three of its columns,
  // in any order.
  EXPECT_FALSE(read_estimates(h + ",extra\n0,0,0,0,1,0,0,0,1,1,1,1,1,1,7\n")[0].cov_att_offdiag.has_value());
  EXPECT_FALSE(
      read_estimates(h + ",cov_att_xy,cov_att_xz\n0,0,0,0,1,0,0,0,1,1,1,1,1,1,7,8\n")[0].cov_att_offdiag.has_value());
  EXPECT_EQ(read_estimates(h + ",cov_att_yz,extra,cov_att_xy,cov_att_xz\n0,0,0,0,1,0,0,0,1,1,1,1,1,1,3,0,1,2\n")[0]
                .cov_att_offdiag,
            Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(FailsWith([&] { read_estimates(h + "\n0,0,0,0,-1,0,0,0,1,1,1,1,1,1\n"); }, "est.csv:2: ",
                        "column 'qw': qw must be >= 0"));
  EXPECT_TRUE(FailsWith([&] { read_estimates(h + "\n0,0,0,0,1,0,0,0,1,-1,1,1,1,1\n"); }, "est.csv:2: ",
                        "column 'sigma_att_y'"));
  EXPECT_TRUE(FailsWith([&] { read_estimates(h + "\n0,0,0,0,2,0,0,0,1,1,1,1,1,1\n"); }, "est.csv:2: ",
                        "quaternion norm"));
  EXPECT_TRUE(FailsWith([&] { read_estimates(h + "\n" + ok + ok); }, "est.csv:3: ", "duplicate time"));
  EXPECT_TRUE(FailsWith([&] { read_estimates(h + ",x\n0,0,0,0,1,0,0,0,1,1,1,1,1,1,y\n"); }, "est.csv:2: ",
                        "column 'x': not a number"));
  EXPECT_TRUE(FailsWith([&] { read_estimates("t,qx,qy,qz,qw\n"); }, "est.csv:1: ", "missing column 'bias_x'"));
  EXPECT_TRUE(FailsWith([&] { read_estimates(h + "\n" + ok.substr(0, ok.size() - 1)); }, "est.csv:2: ",
                        "truncated"));
  TempDir dir;
  EstimateWriter w(dir / "e.csv");
  EstimateRow r;
  r.sigma_att.x() = -1.0;
  EXPECT_THROW(w.write(r), std::invalid_argument);
  r.sigma_att.x() = 1.0;
  r.cov_att_offdiag = Eigen::Vector3d::Zero();  // the file has no covariance columns
  EXPECT_THROW(w.write(r), std::invalid_argument);
  EstimateWriter with_cov(dir / "e2.csv", {.cov_att_offdiag = true});
  r.cov_att_offdiag.reset();  // the file has covariance columns
  EXPECT_THROW(with_cov.write(r), std::invalid_argument);
  r.cov_att_offdiag = Eigen::Vector3d(0.0, std::numeric_limits<double>::quiet_NaN(), 0.0);
  EXPECT_THROW(with_cov.write(r), std::invalid_argument);
}

// =================================================================================================
// dataset.json
// =================================================================================================

DatasetInfo example_info() {
  DatasetInfo info;
  info.name = "leo-inertial-2h";
  info.epoch = "2026-03-20T00:00:00Z";
  info.reference_frame = "ICRF";
  info.gyro.arw = 3.1623e-7;
  info.gyro.rrw = 3.1623e-10;
  info.gyro.bias_sigma = 4.8e-6;
  info.trackers = two_trackers();
  info.truth_file = "truth.csv";
  return info;
}

// The specification's example, laid out so that line numbers are known.
const char* const kExampleJson =
    "{\n"                                              // 1
    "  \"format\": \"hamilton-dataset/1\",\n"          // 2
    "  \"name\": \"leo-inertial-2h\",\n"               // 3
    "  \"epoch\": \"2026-03-20T00:00:00Z\",\n"         // 4
    "  \"reference_frame\": \"ICRF\",\n"               // 5
    "  \"gyro\": {\n"                                  // 6
    "    \"file\": \"gyro.csv\",\n"                    // 7
    "    \"q_body_sensor\": [0, 0, 0, 1],\n"           // 8
    "    \"arw\": 3.1623e-7,\n"                        // 9
    "    \"rrw\": 3.1623e-10,\n"                       // 10
    "    \"bias_sigma\": 4.8e-6\n"                     // 11
    "  },\n"                                           // 12
    "  \"star_trackers\": [\n"                         // 13
    "    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5 }\n"  // 14
    "  ],\n"                                           // 15
    "  \"stars\": { \"file\": \"stars.csv\" },\n"      // 16
    "  \"truth\": { \"file\": \"truth.csv\" }\n"       // 17
    "}\n";                                             // 18

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}

TEST(DatasetJson, ReadsTheSpecsExample) {
  const DatasetInfo info = parse_dataset_info(kExampleJson);
  EXPECT_EQ(info.name, "leo-inertial-2h");
  EXPECT_EQ(info.epoch, "2026-03-20T00:00:00Z");
  EXPECT_EQ(info.reference_frame, "ICRF");
  EXPECT_EQ(info.gyro_file, "gyro.csv");
  EXPECT_EQ(info.gyro.arw, 3.1623e-7);
  EXPECT_EQ(info.gyro.rrw, 3.1623e-10);
  EXPECT_EQ(info.gyro.bias_sigma, std::optional<double>(4.8e-6));
  ASSERT_EQ(info.trackers.size(), 1u);
  EXPECT_EQ(info.trackers[0].id, "st1");
  EXPECT_EQ(info.trackers[0].sigma, 2.9e-5);
  EXPECT_EQ(info.trackers[0].q_B_S.xyzw(), Quaternion::identity().xyzw());
  EXPECT_EQ(info.stars_file, "stars.csv");
  EXPECT_EQ(info.truth_file, std::optional<std::string>("truth.csv"));
  // Optional keys: gyro mounting (identity), bias_sigma, truth. Unknown keys are ignored.
  std::string minimal = replaced(kExampleJson, "    \"q_body_sensor\": [0, 0, 0, 1],\n", "");
  minimal = replaced(minimal, ",\n    \"bias_sigma\": 4.8e-6", "");
  minimal = replaced(minimal, ",\n  \"truth\": { \"file\": \"truth.csv\" }", ",\n  \"x-notes\": [1, {\"a\": null}]");
  const DatasetInfo m = parse_dataset_info(minimal);
  EXPECT_EQ(m.gyro.q_B_G.xyzw(), Quaternion::identity().xyzw());
  EXPECT_FALSE(m.gyro.bias_sigma.has_value());
  EXPECT_FALSE(m.truth_file.has_value());
}

TEST(DatasetJson, FormatThenParseIsExact) {
  DatasetInfo info = example_info();
  Rng rng(1);
  info.gyro.q_B_G = rng.rotation();
  info.trackers[0].q_B_S = rng.rotation();
  info.gyro.arw = (0.1 + 0.2) * 1e-5;  // needs all 17 digits
  const DatasetInfo back = parse_dataset_info(format_dataset_info(info));
  EXPECT_EQ(back.name, info.name);
  EXPECT_EQ(back.epoch, info.epoch);
  EXPECT_EQ(bits(back.gyro.arw), bits(info.gyro.arw));
  EXPECT_EQ(bits(back.gyro.rrw), bits(info.gyro.rrw));
  EXPECT_EQ(bits(*back.gyro.bias_sigma), bits(*info.gyro.bias_sigma));
  for (int c = 0; c < 4; ++c) {
    EXPECT_EQ(bits(back.gyro.q_B_G.xyzw()[c]), bits(info.gyro.q_B_G.xyzw()[c]));
    EXPECT_EQ(bits(back.trackers[0].q_B_S.xyzw()[c]), bits(info.trackers[0].q_B_S.xyzw()[c]));
  }
  ASSERT_EQ(back.trackers.size(), 2u);
  EXPECT_EQ(back.trackers[1].id, "st2");
  EXPECT_EQ(back.truth_file, info.truth_file);
  // The writer refuses what the reader rejects.
  DatasetInfo bad = info;
  bad.trackers[1].id = "st1";
  EXPECT_THROW((void)format_dataset_info(bad), std::invalid_argument);
  bad = info;
  bad.gyro.arw = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW((void)format_dataset_info(bad), std::invalid_argument);
  bad = info;
  bad.stars_file = "../stars.csv";
  EXPECT_THROW((void)format_dataset_info(bad), std::invalid_argument);
}

TEST(DatasetJson, BadContentNamesTheLine) {
  const std::string j = kExampleJson;
  auto fails = [](const std::string& text, const std::string& prefix, const std::string& needle) {
    return FailsWith([&] { (void)parse_dataset_info(text); }, prefix, needle);
  };
  EXPECT_TRUE(fails(replaced(j, "hamilton-dataset/1", "hamilton-dataset/2"), "dataset.json:2: ",
                    "unsupported format \"hamilton-dataset/2\""));
  EXPECT_TRUE(fails(replaced(j, "  \"format\": \"hamilton-dataset/1\",\n", ""), "dataset.json:1: ",
                    "missing key 'format'"));
  EXPECT_TRUE(fails(replaced(j, "\"hamilton-dataset/1\"", "1"), "dataset.json:2: ", "format: expected a string"));
  EXPECT_TRUE(fails(replaced(j, "    \"arw\": 3.1623e-7,\n", ""), "dataset.json:6: ", "gyro: missing key 'arw'"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-7", "\"3e-7\""), "dataset.json:9: ", "gyro.arw: expected a number, found a string"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-7", "-3.1623e-7"), "dataset.json:9: ",
                    "gyro.arw: must be in [1e-12, 0.1] rad/s^0.5"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-10", "-1"), "dataset.json:10: ", "gyro.rrw: must be 0 or in [1e-16, 0.01]"));
  EXPECT_TRUE(fails(replaced(j, "4.8e-6", "-4.8e-6"), "dataset.json:11: ", "gyro.bias_sigma: must be in [1e-12, 1]"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma\": 2.9e-5", "\"sigma\": -2.9e-5"), "dataset.json:14: ",
                    "star_trackers[0].sigma: must be in [1e-10, 0.1] rad"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma\": 2.9e-5", "\"sigma\": 0"), "dataset.json:14: ", "found 0"));
  // Values whose derived quantities are not normal doubles: σ² underflows, arw² · Δt overflows. Both
  // used to fail far from their key (a silently dropped exposure; "EstimateWriter: record 1").
  EXPECT_TRUE(fails(replaced(j, "\"sigma\": 2.9e-5", "\"sigma\": 1e-300"), "dataset.json:14: ",
                    "star_trackers[0].sigma: must be in [1e-10, 0.1] rad (20 microarcseconds to 5.7 deg), found 1e-300"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-7", "1e308"), "dataset.json:9: ", "gyro.arw: must be in [1e-12, 0.1]"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-7", "0"), "dataset.json:9: ", "a noiseless gyro"));
  // bias_sigma 0 (a "known" bias) is reported at its key, with what to give instead.
  EXPECT_TRUE(fails(replaced(j, "4.8e-6", "0"), "dataset.json:11: ",
                    "gyro.bias_sigma: must be in [1e-12, 1] rad/s (the bias is always estimated"));
  // rrw = 0 declares a constant bias and is valid.
  EXPECT_EQ(parse_dataset_info(replaced(j, "3.1623e-10", "0")).gyro.rrw, 0.0);
  EXPECT_TRUE(fails(replaced(j, "[0, 0, 0, 1],\n    \"arw\"", "[0, 0, 0, 1.1],\n    \"arw\""), "dataset.json:8: ",
                    "gyro.q_body_sensor: quaternion [x, y, z, w] must have unit norm"));
  EXPECT_TRUE(fails(replaced(j, "[0, 0, 0, 1],\n    \"arw\"", "[0, 0, 1],\n    \"arw\""), "dataset.json:8: ",
                    "expected 4 numbers"));
  EXPECT_TRUE(fails(replaced(j, "[0, 0, 0, 1],\n    \"arw\"", "[0, 0, 0, \"1\"],\n    \"arw\""), "dataset.json:8: ",
                    "gyro.q_body_sensor[3]: expected a number"));
  EXPECT_TRUE(fails(replaced(j, "\"q_body_sensor\": [0, 0, 0, 1], \"sigma\"", "\"q_body_sensor\": [0, 0, 0, 0], \"sigma\""),
                    "dataset.json:14: ", "star_trackers[0].q_body_sensor: quaternion"));
  EXPECT_TRUE(fails(replaced(j, "    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5 }\n",
                             "    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5 },\n"
                             "    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5 }\n"),
                    "dataset.json:15: ", "star_trackers[1].id: duplicate tracker id \"st1\""));
  EXPECT_TRUE(fails(replaced(j, "\"id\": \"st1\"", "\"id\": \"st,1\""), "dataset.json:14: ", "cannot appear in the tracker column"));
  EXPECT_TRUE(fails(replaced(j, "\"star_trackers\": [\n    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5 }\n  ]",
                             "\"star_trackers\": [\n  ]"),
                    "dataset.json:13: ", "at least one star tracker"));
  EXPECT_TRUE(fails(replaced(j, "2026-03-20T00:00:00Z", "2026-02-30T00:00:00Z"), "dataset.json:4: ",
                    "epoch: invalid UTC time \"2026-02-30T00:00:00Z\": day 30 does not exist in 2026-02"));
  EXPECT_TRUE(fails(replaced(j, "2026-03-20T00:00:00Z", "2026-03-20 00:00:00"), "dataset.json:4: ",
                    "expected YYYY-MM-DDThh:mm:ssZ"));
  // Second 60 only where UTC has a leap second (ERFA's table).
  EXPECT_TRUE(fails(replaced(j, "2026-03-20T00:00:00Z", "2026-06-30T23:59:60Z"), "dataset.json:4: ", "leap second"));
  EXPECT_NO_THROW((void)parse_dataset_info(replaced(j, "2026-03-20T00:00:00Z", "2016-12-31T23:59:60.25Z")));
  EXPECT_TRUE(fails(replaced(j, "\"file\": \"truth.csv\"", "\"file\": \"gyro.csv\""), "dataset.json:17: ",
                    "file \"gyro.csv\" is also used by gyro.file"));
  EXPECT_TRUE(fails(replaced(j, "\"file\": \"stars.csv\"", "\"file\": \"data/stars.csv\""), "dataset.json:16: ",
                    "not a plain file name"));
  EXPECT_TRUE(fails(replaced(j, "\"stars\": { \"file\": \"stars.csv\" }", "\"stars\": { }"), "dataset.json:16: ",
                    "stars: missing key 'file'"));
  EXPECT_TRUE(fails(replaced(j, "\"stars\": { \"file\": \"stars.csv\" }", "\"stars\": \"stars.csv\""), "dataset.json:16: ",
                    "stars: expected an object"));
  EXPECT_TRUE(fails("[1, 2]\n", "dataset.json:1: ", "expected a JSON object"));
}

// ---- sensor calibration keys (issue 13) ---------------------------------------------------------

// A dataset.json with every calibration key, laid out so that line numbers are known.
const char* const kCalibratedJson =
    "{\n"                                                                          // 1
    "  \"format\": \"hamilton-dataset/1\",\n"                                      // 2
    "  \"name\": \"calibrated\",\n"                                                // 3
    "  \"epoch\": \"2026-03-20T00:00:00Z\",\n"                                     // 4
    "  \"reference_frame\": \"ICRF\",\n"                                           // 5
    "  \"gyro\": {\n"                                                              // 6
    "    \"file\": \"gyro.csv\",\n"                                                // 7
    "    \"arw\": 3.1623e-7,\n"                                                    // 8
    "    \"rrw\": 3.1623e-10,\n"                                                   // 9
    "    \"scale_factor\": [3e-4, -2e-4, 2.5e-4],\n"                               // 10
    "    \"misalignment\": [\n"                                                    // 11
    "      [0, 5e-5, -3e-5],\n"                                                    // 12
    "      [8e-5, 0, 1e-4],\n"                                                     // 13
    "      [-6e-5, 4e-5, 0]\n"                                                     // 14
    "    ],\n"                                                                     // 15
    "    \"sigma_scale_factor\": 5e-4,\n"                                          // 16
    "    \"sigma_misalignment\": 2e-4\n"                                           // 17
    "  },\n"                                                                       // 18
    "  \"star_trackers\": [\n"                                                     // 19
    "    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5,\n"  // 20
    "      \"latency\": 0.02, \"sigma_alignment\": 1e-4, \"sigma_latency\": 0.01 },\n"  // 21
    "    { \"id\": \"st2\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5,\n"  // 22
    "      \"latency\": -0.05 }\n"                                                 // 23
    "  ],\n"                                                                       // 24
    "  \"stars\": { \"file\": \"stars.csv\" }\n"                                   // 25
    "}\n";                                                                         // 26

// The keys the calibration added; none may appear in a dataset.json that declares nothing.
const char* const kCalibrationKeys[] = {"\"scale_factor\"",       "\"misalignment\"", "\"sigma_scale_factor\"",
                                        "\"sigma_misalignment\"", "\"latency\"",      "\"sigma_alignment\"",
                                        "\"sigma_latency\""};

std::size_t occurrences(const std::string& text, const std::string& needle) {
  std::size_t n = 0;
  for (std::size_t pos = text.find(needle); pos != std::string::npos; pos = text.find(needle, pos + 1)) ++n;
  return n;
}

TEST(DatasetJsonCalibration, ReadsEveryKey) {
  const DatasetInfo info = parse_dataset_info(kCalibratedJson);
  const GyroCalibration& c = info.gyro.calibration;
  EXPECT_EQ(c.scale_factor, Eigen::Vector3d(3e-4, -2e-4, 2.5e-4));
  Eigen::Matrix3d m;
  m << 0, 5e-5, -3e-5, 8e-5, 0, 1e-4, -6e-5, 4e-5, 0;
  EXPECT_EQ(c.misalignment, m);
  // A prior σ key fills every element of its group (the misalignment's diagonal stays 0).
  EXPECT_EQ(info.gyro.calibration_prior.sigma_scale_factor, Eigen::Vector3d::Constant(5e-4));
  EXPECT_EQ(info.gyro.calibration_prior.sigma_misalignment, off_diagonal_sigma(2e-4));
  EXPECT_EQ(info.gyro.calibration_prior.sigma_misalignment(1, 1), 0.0);
  ASSERT_EQ(info.trackers.size(), 2u);
  EXPECT_EQ(info.trackers[0].latency, 0.02);
  EXPECT_EQ(info.trackers[0].calibration_prior.sigma_alignment, Eigen::Vector3d::Constant(1e-4));
  EXPECT_EQ(info.trackers[0].calibration_prior.sigma_latency, 0.01);
  EXPECT_EQ(info.trackers[1].latency, -0.05);
  // st2 gives no prior: the defaults (0.1 deg, 0.1 s).
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(info.trackers[1].calibration_prior.sigma_alignment[i], 0.1 * 3.14159265358979 / 180.0, 1e-15);
  }
  EXPECT_EQ(info.trackers[1].calibration_prior.sigma_latency, 0.1);
  // The specification's example declares nothing: an ideal gyro, no latency, default priors.
  const DatasetInfo plain = parse_dataset_info(kExampleJson);
  EXPECT_EQ(plain.gyro.calibration.scale_factor, Eigen::Vector3d::Zero());
  EXPECT_EQ(plain.gyro.calibration.misalignment, Eigen::Matrix3d::Zero());
  EXPECT_EQ(plain.gyro.calibration_prior.sigma_scale_factor, Eigen::Vector3d::Constant(1e-3));
  EXPECT_EQ(plain.gyro.calibration_prior.sigma_misalignment, off_diagonal_sigma(1e-3));
  EXPECT_EQ(plain.trackers[0].latency, 0.0);
  EXPECT_EQ(plain.trackers[0].calibration_prior.sigma_latency, 0.1);
  // Limits are inclusive, and a −0 on the diagonal is a zero.
  const DatasetInfo edge = parse_dataset_info(
      replaced(replaced(replaced(kCalibratedJson, "[3e-4, -2e-4, 2.5e-4]", "[0.1, -0.1, 0]"), "[0, 5e-5, -3e-5]",
                        "[-0.0, 0.1, -0.1]"),
               "\"latency\": 0.02", "\"latency\": -10"));
  EXPECT_EQ(edge.gyro.calibration.scale_factor, Eigen::Vector3d(0.1, -0.1, 0));
  EXPECT_EQ(edge.gyro.calibration.misalignment(0, 2), -0.1);
  EXPECT_EQ(edge.trackers[0].latency, -10.0);
}

TEST(DatasetJsonCalibration, FormatThenParseIsExactAndWritesOnlyWhatIsSet) {
  // Nothing declared: not one calibration key is written, and the text is what it was before the
  // keys existed (the specification's example read and written back).
  const std::string plain = format_dataset_info(example_info());
  for (const char* key : kCalibrationKeys) EXPECT_EQ(plain.find(key), std::string::npos) << key;
  EXPECT_EQ(format_dataset_info(parse_dataset_info(plain)), plain);

  // Every key set, with values that need all 17 digits: read back bit for bit.
  DatasetInfo info = example_info();
  Rng rng(13);
  for (int i = 0; i < 3; ++i) info.gyro.calibration.scale_factor[i] = rng.uniform(-0.1, 0.1);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) info.gyro.calibration.misalignment(i, j) = i == j ? 0.0 : rng.uniform(-0.1, 0.1);
  }
  info.gyro.calibration_prior.sigma_scale_factor.setConstant((0.1 + 0.2) * 1e-4);
  info.gyro.calibration_prior.sigma_misalignment = off_diagonal_sigma(rng.uniform(1e-6, 1e-3));
  info.trackers[0].latency = rng.uniform(-1.0, 1.0);
  info.trackers[0].calibration_prior.sigma_alignment.setConstant(rng.uniform(1e-6, 1e-3));
  info.trackers[1].calibration_prior.sigma_latency = rng.uniform(1e-3, 1.0);
  const std::string text = format_dataset_info(info);
  const DatasetInfo back = parse_dataset_info(text);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(bits(back.gyro.calibration.scale_factor[i]), bits(info.gyro.calibration.scale_factor[i])) << i;
    for (int j = 0; j < 3; ++j) {
      EXPECT_EQ(bits(back.gyro.calibration.misalignment(i, j)), bits(info.gyro.calibration.misalignment(i, j))) << i << j;
    }
  }
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(bits(back.gyro.calibration_prior.sigma_scale_factor[i]), bits(info.gyro.calibration_prior.sigma_scale_factor[i]));
    EXPECT_EQ(bits(back.trackers[0].calibration_prior.sigma_alignment[i]),
              bits(info.trackers[0].calibration_prior.sigma_alignment[i]));
    for (int j = 0; j < 3; ++j) {
      EXPECT_EQ(bits(back.gyro.calibration_prior.sigma_misalignment(i, j)),
                bits(info.gyro.calibration_prior.sigma_misalignment(i, j)));
    }
  }
  EXPECT_EQ(bits(back.trackers[0].latency), bits(info.trackers[0].latency));
  EXPECT_EQ(back.trackers[1].latency, 0.0);
  EXPECT_EQ(back.trackers[0].calibration_prior.sigma_latency, 0.1);
  EXPECT_EQ(bits(back.trackers[1].calibration_prior.sigma_latency), bits(info.trackers[1].calibration_prior.sigma_latency));
  EXPECT_EQ(format_dataset_info(back), text);
  // Each key appears only where it was set: one latency, one sigma_alignment, one sigma_latency.
  EXPECT_EQ(occurrences(text, "\"latency\""), 1u);
  EXPECT_EQ(occurrences(text, "\"sigma_alignment\""), 1u);
  EXPECT_EQ(occurrences(text, "\"sigma_latency\""), 1u);
  // A scale factor alone writes no misalignment, and the other way round.
  DatasetInfo only_sf = example_info();
  only_sf.gyro.calibration.scale_factor.y() = 1e-4;
  const std::string sf_text = format_dataset_info(only_sf);
  EXPECT_NE(sf_text.find("\"scale_factor\""), std::string::npos);
  EXPECT_EQ(sf_text.find("\"misalignment\""), std::string::npos);
  EXPECT_EQ(parse_dataset_info(sf_text).gyro.calibration.scale_factor, Eigen::Vector3d(0, 1e-4, 0));
  DatasetInfo only_m = example_info();
  only_m.gyro.calibration.misalignment(2, 1) = -3e-5;
  const std::string m_text = format_dataset_info(only_m);
  EXPECT_EQ(m_text.find("\"scale_factor\""), std::string::npos);
  EXPECT_EQ(parse_dataset_info(m_text).gyro.calibration.misalignment, only_m.gyro.calibration.misalignment);

  // The writer refuses what the reader rejects.
  auto refused = [](DatasetInfo bad) {
    try {
      (void)format_dataset_info(bad);
    } catch (const std::invalid_argument&) {
      return true;
    }
    return false;
  };
  DatasetInfo bad = info;
  bad.gyro.calibration.misalignment(1, 1) = 1e-6;
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.gyro.calibration.scale_factor.z() = 0.2;
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.gyro.calibration.misalignment(0, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.trackers[1].latency = std::numeric_limits<double>::infinity();
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.trackers[1].latency = 10.5;
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.gyro.calibration_prior.sigma_misalignment = off_diagonal_sigma(0.0);
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.trackers[0].calibration_prior.sigma_alignment.setConstant(-1e-4);
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.trackers[0].calibration_prior.sigma_latency = 1e-300;
  EXPECT_TRUE(refused(bad));
  // dataset.json holds one σ per group: elements that differ cannot be written, nor a non-zero
  // diagonal of the misalignment σ.
  bad = info;
  bad.gyro.calibration_prior.sigma_scale_factor.z() = 2e-4;
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.gyro.calibration_prior.sigma_misalignment(2, 0) = 2e-4;
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.gyro.calibration_prior.sigma_misalignment(1, 1) = bad.gyro.calibration_prior.sigma_misalignment(0, 1);
  EXPECT_TRUE(refused(bad));
  bad = info;
  bad.trackers[1].calibration_prior.sigma_alignment.y() = 2e-4;
  EXPECT_TRUE(refused(bad));
}

TEST(DatasetJsonCalibration, BadValuesNameTheLine) {
  const std::string j = kCalibratedJson;
  ASSERT_NO_THROW((void)parse_dataset_info(j));
  auto fails = [](const std::string& text, const std::string& prefix, const std::string& needle) {
    return FailsWith([&] { (void)parse_dataset_info(text); }, prefix, needle);
  };
  // gyro.scale_factor: shape, type, range.
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[3e-4, -2e-4]"), "dataset.json:10: ",
                    "gyro.scale_factor: expected an array of 3 numbers, found 2 values"));
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[3e-4, -2e-4, 2.5e-4, 0]"), "dataset.json:10: ",
                    "found 4 values"));
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "3e-4"), "dataset.json:10: ",
                    "gyro.scale_factor: expected an array of 3 numbers, found a number"));
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[3e-4, \"-2e-4\", 2.5e-4]"), "dataset.json:10: ",
                    "gyro.scale_factor[1]: expected a number, found a string"));
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[3e-4, null, 2.5e-4]"), "dataset.json:10: ",
                    "gyro.scale_factor[1]: expected a number, found null"));
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[0.2, -2e-4, 2.5e-4]"), "dataset.json:10: ",
                    "gyro.scale_factor[0]: must be in [-0.1, 0.1] (a scale-factor error of at most 10%), found 0.2"));
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[3e-4, -2e-4, -0.1000001]"), "dataset.json:10: ",
                    "gyro.scale_factor[2]: must be in [-0.1, 0.1]"));
  // A non-finite value cannot be written in JSON: a number beyond a double is invalid JSON.
  EXPECT_TRUE(fails(replaced(j, "[3e-4, -2e-4, 2.5e-4]", "[3e-4, 1e999, 2.5e-4]"), "dataset.json:10: ", "invalid JSON"));
  // gyro.misalignment: the diagonal, the range, the shape.
  EXPECT_TRUE(fails(replaced(j, "[8e-5, 0, 1e-4]", "[8e-5, 1e-6, 1e-4]"), "dataset.json:13: ",
                    "gyro.misalignment[1][1]: the diagonal must be 0 (the diagonal of K is gyro.scale_factor), found 1e-06"));
  EXPECT_TRUE(fails(replaced(j, "[-6e-5, 4e-5, 0]", "[-6e-5, 4e-5, -2e-4]"), "dataset.json:14: ",
                    "gyro.misalignment[2][2]: the diagonal must be 0"));
  EXPECT_TRUE(fails(replaced(j, "[-6e-5, 4e-5, 0]", "[-0.2, 4e-5, 0]"), "dataset.json:14: ",
                    "gyro.misalignment[2][0]: must be in [-0.1, 0.1] (a misalignment of at most 0.1 rad), found -0.2"));
  EXPECT_TRUE(fails(replaced(j, "[0, 5e-5, -3e-5]", "[0, 5e-5]"), "dataset.json:12: ",
                    "gyro.misalignment[0]: expected a row of 3 numbers, found 2 values"));
  EXPECT_TRUE(fails(replaced(j, "[0, 5e-5, -3e-5]", "5e-5"), "dataset.json:12: ",
                    "gyro.misalignment[0]: expected a row of 3 numbers, found a number"));
  EXPECT_TRUE(fails(replaced(j, ",\n      [-6e-5, 4e-5, 0]", ""), "dataset.json:11: ",
                    "gyro.misalignment: expected 3 rows of 3 numbers [[0, m_xy, m_xz], [m_yx, 0, m_yz], [m_zx, m_zy, 0]], "
                    "found 2 rows"));
  EXPECT_TRUE(fails(replaced(j, "[0, 5e-5, -3e-5]", "[\"0\", 5e-5, -3e-5]"), "dataset.json:12: ",
                    "gyro.misalignment[0][0]: expected a number, found a string"));
  EXPECT_TRUE(fails(replaced(j, "[0, 5e-5, -3e-5]", "[0, true, -3e-5]"), "dataset.json:12: ",
                    "gyro.misalignment[0][1]: expected a number, found a boolean"));
  EXPECT_TRUE(fails(replaced(j, "[\n      [0, 5e-5, -3e-5],\n      [8e-5, 0, 1e-4],\n      [-6e-5, 4e-5, 0]\n    ]", "\"none\""),
                    "dataset.json:11: ", "gyro.misalignment: expected 3 rows of 3 numbers"));
  // The prior sigmas of K.
  EXPECT_TRUE(fails(replaced(j, "\"sigma_scale_factor\": 5e-4", "\"sigma_scale_factor\": 0"), "dataset.json:16: ",
                    "gyro.sigma_scale_factor: must be in [1e-09, 0.1] (1 ppb to 10%), found 0"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_scale_factor\": 5e-4", "\"sigma_scale_factor\": -5e-4"), "dataset.json:16: ",
                    "found -0.0005"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_misalignment\": 2e-4", "\"sigma_misalignment\": 0.5"), "dataset.json:17: ",
                    "gyro.sigma_misalignment: must be in [1e-09, 0.1]"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_misalignment\": 2e-4", "\"sigma_misalignment\": [2e-4]"), "dataset.json:17: ",
                    "gyro.sigma_misalignment: expected a number, found an array"));
  // Tracker latency and its priors.
  EXPECT_TRUE(fails(replaced(j, "\"latency\": 0.02", "\"latency\": 11"), "dataset.json:21: ",
                    "star_trackers[0].latency: must be in [-10, 10] s (the time tag minus the true mid-exposure time), found 11"));
  EXPECT_TRUE(fails(replaced(j, "\"latency\": -0.05", "\"latency\": -10.5"), "dataset.json:23: ",
                    "star_trackers[1].latency: must be in [-10, 10] s"));
  EXPECT_TRUE(fails(replaced(j, "\"latency\": 0.02", "\"latency\": \"20 ms\""), "dataset.json:21: ",
                    "star_trackers[0].latency: expected a number, found a string"));
  EXPECT_TRUE(fails(replaced(j, "\"latency\": -0.05", "\"latency\": 1e400"), "dataset.json:23: ", "invalid JSON"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_alignment\": 1e-4", "\"sigma_alignment\": 0"), "dataset.json:21: ",
                    "star_trackers[0].sigma_alignment: must be in [1e-10, 0.1] rad (20 microarcseconds to 5.7 deg), found 0"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_alignment\": 1e-4", "\"sigma_alignment\": 0.2"), "dataset.json:21: ",
                    "found 0.2"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_latency\": 0.01", "\"sigma_latency\": 0"), "dataset.json:21: ",
                    "star_trackers[0].sigma_latency: must be in [1e-09, 10] s (1 ns to 10 s), found 0"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_latency\": 0.01", "\"sigma_latency\": 20"), "dataset.json:21: ", "found 20"));
  EXPECT_TRUE(fails(replaced(j, "\"sigma_latency\": 0.01", "\"sigma_latency\": {}"), "dataset.json:21: ",
                    "expected a number, found an object"));
  // Duplicates, at the line of the repeated key.
  EXPECT_TRUE(fails(replaced(j, "      \"latency\": -0.05 }", "      \"latency\": -0.05,\n \"latency\": 0 }"),
                    "dataset.json:24: ", "duplicate key \"latency\""));
  EXPECT_TRUE(fails(replaced(j, "    \"sigma_misalignment\": 2e-4\n", "    \"sigma_misalignment\": 2e-4,\n    \"scale_factor\": [0, 0, 0]\n"),
                    "dataset.json:18: ", "duplicate key \"scale_factor\""));
}

TEST(DatasetJson, BadJsonNamesTheLine) {
  const std::string j = kExampleJson;
  auto fails = [](const std::string& text, const std::string& prefix, const std::string& needle) {
    return FailsWith([&] { (void)parse_dataset_info(text); }, prefix, needle);
  };
  EXPECT_TRUE(fails("", "dataset.json:1: ", "empty file"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-10,", "3.1623e-10"), "dataset.json:11: ", "invalid JSON"));
  EXPECT_TRUE(fails(replaced(j, "  \"truth\"", "  truth"), "dataset.json:17: ", "invalid JSON"));
  // The closing brace is missing: the input ends on line 18 (after line 17's line break).
  EXPECT_TRUE(fails(j.substr(0, j.size() - 2), "dataset.json:18: ", "unexpected end of input"));
  EXPECT_TRUE(fails(replaced(j, "3.1623e-7", "1e999"), "dataset.json:9: ", "invalid JSON"));
  EXPECT_TRUE(fails(replaced(j, "    \"rrw\"", "    \"arw\": 1,\n    \"rrw\""), "dataset.json:10: ",
                    "duplicate key \"arw\""));
  EXPECT_TRUE(fails(std::string(100, '[') + std::string(100, ']'), "dataset.json:1: ", "nested deeper"));
}

// Unknown keys are parsed (syntax, depth, duplicates) but not built: a file at the size limit
// whose bulk is under an unknown key reads like the small file (peak memory: bench/stream_bench,
// docs/benchmarks.md).
TEST(DatasetJson, UnknownKeysAreSkippedNotBuilt) {
  const std::string j = kExampleJson;
  const DatasetInfo expected = parse_dataset_info(j);
  auto same = [&](const DatasetInfo& info) {
    return info.name == expected.name && info.trackers.size() == expected.trackers.size() &&
           info.gyro.arw == expected.gyro.arw && info.truth_file == expected.truth_file;
  };
  // A flat array of 8 million values, filling the file up to the limit.
  std::string big = "  \"extra\": [0";
  const std::size_t room = kMaxJsonBytes - j.size() - 64;
  big.reserve(room + 16);
  while (big.size() + 2 < room) big += ",0";
  big += "],\n";
  const std::string with_big = replaced(j, "  \"name\"", big + "  \"name\"");
  ASSERT_LE(with_big.size(), kMaxJsonBytes);
  ASSERT_GT(with_big.size(), kMaxJsonBytes - 1024);
  EXPECT_TRUE(same(parse_dataset_info(with_big)));
  // Nesting under unknown keys up to the limit of 64 levels in all: 63 under the root object, 61
  // inside a tracker (root, star_trackers, the tracker).
  auto nested = [](int levels) {
    return "\"deep\": " + std::string(static_cast<std::size_t>(levels), '[') + "1" +
           std::string(static_cast<std::size_t>(levels), ']') + ", ";
  };
  EXPECT_TRUE(same(parse_dataset_info(replaced(j, "  \"name\"", "  " + nested(63) + "\n  \"name\""))));
  EXPECT_TRUE(same(parse_dataset_info(replaced(j, "{ \"id\": \"st1\", ", "{ " + nested(61) + "\"id\": \"st1\", "))));
  EXPECT_TRUE(FailsWith(
      [&] { (void)parse_dataset_info(replaced(j, "{ \"id\": \"st1\", ", "{ " + nested(62) + "\"id\": \"st1\", ")); },
      "dataset.json:14: ", "nested deeper than 64 levels"));
  const std::string too_deep = "\"deep\": " + std::string(64, '[') + "1" + std::string(64, ']') + ", ";
  EXPECT_TRUE(FailsWith([&] { (void)parse_dataset_info(replaced(j, "  \"name\"", "  " + too_deep + "\n  \"name\"")); },
                        "dataset.json:3: ", "nested deeper than 64 levels"));
  // Skipped members are still strict JSON, and their keys must be unique.
  auto fails = [](const std::string& text, const std::string& prefix, const std::string& needle) {
    return FailsWith([&] { (void)parse_dataset_info(text); }, prefix, needle);
  };
  EXPECT_TRUE(fails(replaced(j, "  \"name\"", "  \"x\": {\"a\": 1,\n \"b\": 2,\n \"a\": 3},\n  \"name\""), "dataset.json:5: ",
                    "duplicate key \"a\""));
  EXPECT_TRUE(fails(replaced(j, "  \"name\"", "  \"x\": 1,\n  \"x\": [],\n  \"name\""), "dataset.json:4: ",
                    "duplicate key \"x\""));
  EXPECT_TRUE(fails(replaced(j, "\"file\": \"stars.csv\"", "\"file\": \"stars.csv\", \"u\": [1, 2,\n 3,]"),
                    "dataset.json:17: ", "invalid JSON"));
  EXPECT_TRUE(fails(replaced(j, "  \"name\"", "  \"x\": {\"a\": 1,\n \"b\": 2}, \"name\": 1, \"name\""), "dataset.json:4: ",
                    "duplicate key \"name\""));
}

// The values the reader holds are capped: a known key's value, or an unknown object's keys.
TEST(DatasetJson, HeldValuesAreCapped) {
  const std::string j = kExampleJson;
  std::string many = "[0";
  for (std::size_t i = 0; i < kMaxJsonNodes; ++i) many += ",0";
  many += "]";
  EXPECT_TRUE(FailsWith([&] { (void)parse_dataset_info(replaced(j, "\"leo-inertial-2h\"", many)); }, "dataset.json:3: ",
                        fmt::format("more than {} values to hold", kMaxJsonNodes)));
  std::string keys = "{\n";
  for (std::size_t i = 0; i <= kMaxJsonNodes; ++i) keys += fmt::format("\"k{}\": 0,\n", i);
  keys += "\"end\": 0}";
  const std::string text = replaced(j, "  \"name\"", "  \"unknown\": " + keys + ",\n  \"name\"");
  try {
    (void)parse_dataset_info(text);
    ADD_FAILURE() << "no error";
  } catch (const hamilton::InputError& e) {
    EXPECT_NE(std::string(e.what()).find(fmt::format("more than {} values to hold", kMaxJsonNodes)), std::string::npos)
        << e.what();
    // Held before the unknown object's keys: the root object, the value of "format" and the key
    // "unknown" (3 values). Its keys start on line 4, one a line, so key m (1-based) is on line
    // 3 + m, and the limit is passed at 3 + m = kMaxJsonNodes + 1.
    EXPECT_EQ(e.line(), 3 + (kMaxJsonNodes - 2));
  }
  // Skipped values that are not object keys are not held: an array of more values than the cap
  // under an unknown key parses.
  EXPECT_NO_THROW((void)parse_dataset_info(replaced(j, "  \"name\"", "  \"unknown\": " + many + ",\n  \"name\"")));
}

TEST(DatasetJson, FilesOnDisk) {
  TempDir dir;
  const std::string json_file = (dir / "dataset.json").string();
  EXPECT_TRUE(FailsWith([&] { (void)read_dataset_info(dir.path()); }, json_file + ": ", "file not found"));
  write_text(dir / "dataset.json", kExampleJson);
  write_text(dir / "gyro.csv", "t,wx,wy,wz\n0,0,0,0\n");
  write_text(dir / "stars.csv", "t,tracker,bx,by,bz,rx,ry,rz\n0,st1,0,0,1,0,0,1\n");
  EXPECT_TRUE(FailsWith([&] { (void)read_dataset_info(dir.path()); }, json_file + ":17: ",
                        "truth.file: file \"truth.csv\" not found"));
  fs::remove(dir / "gyro.csv");
  EXPECT_TRUE(FailsWith([&] { (void)read_dataset_info(dir.path()); }, json_file + ":7: ",
                        "gyro.file: file \"gyro.csv\" not found"));
  write_text(dir / "gyro.csv", "t,wx,wy,wz\n0,0,0,0\n");
  write_text(dir / "truth.csv", "t,qx,qy,qz,qw\n0,0,0,0,1\n");
  const Dataset d = load_dataset(dir.path());
  EXPECT_EQ(d.gyro.size(), 1u);
  EXPECT_EQ(d.exposures.size(), 1u);
  EXPECT_EQ(d.truth.size(), 1u);
  // Errors inside a data file name that file.
  write_text(dir / "stars.csv", "t,tracker,bx,by,bz,rx,ry,rz\n0,st9,0,0,1,0,0,1\n");
  EXPECT_TRUE(FailsWith([&] { (void)load_dataset(dir.path()); }, (dir / "stars.csv").string() + ":2: ",
                        "unknown tracker id \"st9\""));
}

// =================================================================================================
// Whole datasets and atomicity
// =================================================================================================

Dataset random_dataset(unsigned seed) {
  Rng rng(seed);
  Dataset d;
  d.info = example_info();
  for (int i = 0; i < 2000; ++i) {
    GyroSample s;
    s.t = 0.01 * i;
    s.omega_G = rng.gaussian(1e-3);
    d.gyro.push_back(s);
  }
  for (int k = 0; k < 100; ++k) {
    StarExposure e;
    e.t = 0.2 * k;
    e.tracker = static_cast<std::size_t>(k % 2);
    for (int i = 0; i < 4; ++i) {
      e.stars.push_back(star(rng.unit_vector(), rng.unit_vector(), d.info.trackers[e.tracker].sigma));
    }
    d.exposures.push_back(e);
  }
  for (int i = 0; i < 200; ++i) {
    AttitudeSample s;
    s.t = 0.1 * i;
    s.q_I_B = rng.rotation();
    s.bias_B = rng.gaussian(1e-5);
    d.truth.push_back(s);
  }
  return d;
}

TEST(WholeDataset, WriteThenLoadIsExact) {
  TempDir dir;
  const Dataset d = random_dataset(9);
  write_dataset(dir.path() / "ds", d);
  EXPECT_EQ(list_dir(dir.path() / "ds"), (std::vector<std::string>{"dataset.json", "gyro.csv", "stars.csv", "truth.csv"}));
  // No optional star columns were needed: every sigma is the tracker's and there are no ids.
  const std::string stars = read_text(dir.path() / "ds" / "stars.csv");
  EXPECT_EQ(stars.substr(0, stars.find('\n')), "t,tracker,bx,by,bz,rx,ry,rz");
  const Dataset back = load_dataset(dir.path() / "ds");
  ASSERT_EQ(back.gyro.size(), d.gyro.size());
  for (std::size_t i = 0; i < d.gyro.size(); ++i) {
    ASSERT_EQ(bits(back.gyro[i].t), bits(d.gyro[i].t));
    for (int c = 0; c < 3; ++c) ASSERT_EQ(bits(back.gyro[i].omega_G[c]), bits(d.gyro[i].omega_G[c]));
  }
  ASSERT_EQ(back.exposures.size(), d.exposures.size());
  for (std::size_t k = 0; k < d.exposures.size(); ++k) {
    ASSERT_EQ(back.exposures[k].stars.size(), d.exposures[k].stars.size());
    for (std::size_t i = 0; i < d.exposures[k].stars.size(); ++i) {
      for (int c = 0; c < 3; ++c) {
        ASSERT_EQ(bits(back.exposures[k].stars[i].b_S[c]), bits(d.exposures[k].stars[i].b_S[c]));
        ASSERT_EQ(bits(back.exposures[k].stars[i].r_I[c]), bits(d.exposures[k].stars[i].r_I[c]));
      }
      ASSERT_EQ(bits(back.exposures[k].stars[i].sigma), bits(d.exposures[k].stars[i].sigma));
    }
  }
  ASSERT_EQ(back.truth.size(), d.truth.size());
  for (std::size_t i = 0; i < d.truth.size(); ++i) {
    for (int c = 0; c < 4; ++c) ASSERT_EQ(bits(back.truth[i].q_I_B.xyzw()[c]), bits(d.truth[i].q_I_B.xyzw()[c]));
  }
}

TEST(WholeDataset, InvalidDataLeavesThePreviousDatasetUntouched) {
  TempDir dir;
  write_dataset(dir.path(), random_dataset(1));
  const auto before_names = list_dir(dir.path());
  std::vector<std::string> before;
  for (const auto& n : before_names) before.push_back(read_text(dir / n));

  Dataset bad = random_dataset(2);
  bad.exposures[90].stars[2].r_I *= 2.0;  // fails after the whole gyro file was written
  EXPECT_THROW(write_dataset(dir.path(), bad), std::invalid_argument);
  bad = random_dataset(2);
  bad.truth.back().q_I_B = Quaternion::from_xyzw(0, 0, 0, 0);
  EXPECT_THROW(write_dataset(dir.path(), bad), std::invalid_argument);

  EXPECT_EQ(list_dir(dir.path()), before_names);  // no temporaries left
  for (std::size_t i = 0; i < before_names.size(); ++i) EXPECT_EQ(read_text(dir / before_names[i]), before[i]);
}

TEST(AtomicFileTest, CommitPublishesAndReplaces) {
  TempDir dir;
  const fs::path target = dir / "out.txt";
  {
    AtomicFile f(target);
    f.stream() << "first\n";
    EXPECT_FALSE(fs::exists(target));  // not visible before commit
    EXPECT_TRUE(fs::exists(f.temporary_path()));
    EXPECT_EQ(f.temporary_path().parent_path(), dir.path());
    f.commit();
    EXPECT_TRUE(f.committed());
  }
  EXPECT_EQ(read_text(target), "first\n");
  {
    AtomicFile f(target);
    f.stream() << "second\n";
    f.commit();
  }
  EXPECT_EQ(read_text(target), "second\n");
  EXPECT_EQ(list_dir(dir.path()), std::vector<std::string>{"out.txt"});
}

TEST(AtomicFileTest, TwoWritersGetDistinctTemporaries) {
  TempDir dir;
  AtomicFile a(dir / "x");
  AtomicFile b(dir / "x");
  EXPECT_NE(a.temporary_path(), b.temporary_path());
}

TEST(AtomicFileTest, FailureMidwayLeavesNoFileAndKeepsTheOldOne) {
  TempDir dir;
  const fs::path target = dir / "gyro.csv";
  write_text(target, "old content\n");
  // An exception thrown by the caller's own code while writing (e.g. from a data source).
  struct SourceFailed {};
  try {
    GyroWriter w(target);
    for (int i = 0;; ++i) {
      if (i == 100000) throw SourceFailed{};  // well past the 64 KiB buffer: data is on disk
      w.write(GyroSample{static_cast<double>(i), Eigen::Vector3d(1, 2, 3)});
    }
  } catch (const SourceFailed&) {
  }
  EXPECT_EQ(read_text(target), "old content\n");
  EXPECT_EQ(list_dir(dir.path()), std::vector<std::string>{"gyro.csv"});
  // Invalid data midway.
  {
    GyroWriter w(target);
    for (int i = 0; i < 50000; ++i) w.write(GyroSample{static_cast<double>(i), Eigen::Vector3d(1, 2, 3)});
    EXPECT_THROW(w.write(GyroSample{1.0, Eigen::Vector3d(1, 2, 3)}), std::invalid_argument);
    EXPECT_THROW(w.write(GyroSample{1e9, Eigen::Vector3d(1, std::nan(""), 3)}), std::invalid_argument);
  }
  EXPECT_EQ(read_text(target), "old content\n");
  EXPECT_EQ(list_dir(dir.path()), std::vector<std::string>{"gyro.csv"});
  // A writer with no data refuses to commit (its reader would reject the file).
  {
    GyroWriter w(target);
    EXPECT_THROW(w.commit(), std::invalid_argument);
  }
  EXPECT_EQ(read_text(target), "old content\n");
  EXPECT_EQ(list_dir(dir.path()), std::vector<std::string>{"gyro.csv"});
}

TEST(AtomicFileTest, MissingDirectoryIsASystemError) {
  TempDir dir;
  EXPECT_THROW(AtomicFile(dir / "no" / "such" / "file"), std::system_error);
  EXPECT_THROW(GyroWriter(dir / "nope" / "gyro.csv"), std::system_error);
  EXPECT_TRUE(list_dir(dir.path()).empty());
}

// =================================================================================================
// Streaming: readers hold O(1) state
// =================================================================================================

// Produces a gyro file of `rows` rows on demand, one line at a time, and counts how many lines
// it has handed out. Nothing is ever materialized, so a reader that buffered more than its one
// read block (csv::kReadBlock bytes) ahead would show up as lines handed out long before the
// samples that contain them are returned.
class GeneratedGyro final : public std::streambuf {
 public:
  explicit GeneratedGyro(std::size_t rows) : rows_(rows) {}
  std::size_t lines_handed_out() const { return lines_; }

 protected:
  int_type underflow() override {
    if (lines_ > rows_) return traits_type::eof();
    if (lines_ == 0) {
      line_ = "t,wx,wy,wz\n";
    } else {
      line_.clear();
      const std::size_t i = lines_ - 1;
      // Row i: t = i/1000 s, w = (i mod 7, -1, 0.5) rad/s; all exactly representable or short.
      line_ = std::to_string(i) + "e-3," + std::to_string(i % 7) + ",-1,0.5\n";
    }
    ++lines_;
    setg(line_.data(), line_.data(), line_.data() + line_.size());
    return traits_type::to_int_type(line_[0]);
  }

 private:
  std::size_t rows_;
  std::size_t lines_ = 0;
  std::string line_;
};

TEST(Streaming, GyroReaderReadsAtMostOneBlockAheadOverTwoMillionRows) {
  constexpr std::size_t kRows = 2'000'000;
  GeneratedGyro source(kRows);
  std::istream in(&source);
  GyroReader reader(in, "generated.csv");
  GyroSample s;
  std::size_t n = 0;
  std::size_t max_ahead = 0;
  double sum = 0.0;
  while (reader.next(s)) {
    ++n;
    // Lines handed out so far: the header, n rows, and at most one read block of further lines.
    max_ahead = std::max(max_ahead, source.lines_handed_out() - (n + 1));
    sum += s.omega_G.x();
    if (n == kRows) {
      EXPECT_EQ(bits(s.t), bits(std::strtod("1999999e-3", nullptr)));
    }
  }
  EXPECT_EQ(n, kRows);
  // The shortest row ("0e-3,0,-1,0.5\n") has 14 bytes, so one block holds at most kReadBlock / 14
  // lines (+1 partial). A reader that held the file would be ~2e6 lines ahead.
  EXPECT_LE(max_ahead, csv::kReadBlock / 14 + 1);
  EXPECT_GT(max_ahead, 0u);
  // Σ (i mod 7) over i < 2e6: 285714 full cycles of 21, plus 0+1 for the last two rows.
  EXPECT_EQ(sum, 285714.0 * 21.0 + 1.0);
}

TEST(Streaming, StarReaderLooksAheadAtMostOneBlock) {
  // 200000 exposures of 3 stars each, generated on demand.
  class GeneratedStars final : public std::streambuf {
   public:
    std::size_t lines = 0;

   protected:
    int_type underflow() override {
      if (lines > 600000) return traits_type::eof();
      line_ = lines == 0 ? std::string("t,tracker,bx,by,bz,rx,ry,rz\n")
                         : std::to_string((lines - 1) / 3) + ",st" + std::to_string(1 + (lines - 1) / 3 % 2) +
                               ",0,0,1,1,0,0\n";
      ++lines;
      setg(line_.data(), line_.data(), line_.data() + line_.size());
      return traits_type::to_int_type(line_[0]);
    }

   private:
    std::string line_;
  } source;
  std::istream in(&source);
  const auto trackers = two_trackers();
  StarReader reader(in, "generated.csv", trackers);
  StarExposure e;
  std::size_t n = 0;
  while (reader.next(e)) {
    ++n;
    ASSERT_EQ(e.stars.size(), 3u);
    ASSERT_EQ(e.t, static_cast<double>(n - 1));
    // Header + 3n rows of the exposures returned + the look-ahead row + at most one read block
    // (rows have ≥ 21 bytes: "0,st1,0,0,1,1,0,0\n" is 18, later times are longer).
    ASSERT_LE(source.lines, 1 + 3 * n + 2 + csv::kReadBlock / 18 + 1);
  }
  EXPECT_EQ(n, 200000u);
}

TEST(Streaming, LargeGyroFileOnDisk) {
  TempDir dir;
  constexpr std::size_t kRows = 2'000'000;
  const auto start = std::chrono::steady_clock::now();
  {
    GyroWriter w(dir / "gyro.csv");
    GyroSample s;
    for (std::size_t i = 0; i < kRows; ++i) {
      s.t = static_cast<double>(i) * 0.005;
      s.omega_G = Eigen::Vector3d(static_cast<double>(i % 100) * 1e-3, -0.25, 0.5);
      w.write(s);
    }
    w.commit();
  }
  GyroReader r(dir / "gyro.csv");
  GyroSample s;
  std::size_t n = 0;
  double sum = 0.0;
  while (r.next(s)) {
    ASSERT_EQ(bits(s.t), bits(static_cast<double>(n) * 0.005));
    sum += s.omega_G.z();
    ++n;
  }
  EXPECT_EQ(n, kRows);
  EXPECT_EQ(sum, 0.5 * static_cast<double>(kRows));
  EXPECT_EQ(r.line(), kRows + 1);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RecordProperty("seconds", std::to_string(seconds));
}


// =================================================================================================
// tracker_attitudes.csv (issue 14) and datasets with tracker attitudes
// =================================================================================================

// two_trackers(), st1 declaring a default attitude σ (roll about the boresight the largest), st2 none.
std::vector<StarTracker> attitude_trackers() {
  std::vector<StarTracker> t = two_trackers();
  t[0].attitude_sigma = Eigen::Vector3d(1e-5, 2e-5, 9e-5);
  return t;
}

// diag(σ²), computed here independently of the library.
Eigen::Matrix3d diag_sq(const Eigen::Vector3d& s) {
  Eigen::Matrix3d c = Eigen::Matrix3d::Zero();
  c(0, 0) = s.x() * s.x();
  c(1, 1) = s.y() * s.y();
  c(2, 2) = s.z() * s.z();
  return c;
}

TrackerAttitude attitude(double t, std::size_t tracker, const Quaternion& q, const Eigen::Vector3d& sigma) {
  TrackerAttitude a;
  a.t = t;
  a.tracker = tracker;
  a.q_I_S = q;
  a.cov_S = diag_sq(sigma);
  return a;
}

std::vector<TrackerAttitude> read_attitudes(const std::string& text, const std::string& name = "tracker_attitudes.csv") {
  const auto trackers = attitude_trackers();
  std::istringstream in(text);
  TrackerAttitudeReader r(in, name, trackers);
  std::vector<TrackerAttitude> out;
  TrackerAttitude a;
  while (r.next(a)) out.push_back(a);
  return out;
}

::testing::AssertionResult SameBits(const TrackerAttitude& a, const TrackerAttitude& b) {
  if (bits(a.t) != bits(b.t)) return ::testing::AssertionFailure() << "t " << a.t << " vs " << b.t;
  if (a.tracker != b.tracker) return ::testing::AssertionFailure() << "tracker " << a.tracker << " vs " << b.tracker;
  for (int c = 0; c < 4; ++c) {
    if (bits(a.q_I_S.xyzw()[c]) != bits(b.q_I_S.xyzw()[c])) return ::testing::AssertionFailure() << "q[" << c << "]";
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (bits(a.cov_S(i, j)) != bits(b.cov_S(i, j))) return ::testing::AssertionFailure() << "cov(" << i << j << ")";
    }
  }
  return ::testing::AssertionSuccess();
}

TEST(TrackerAttitudes, ReadsRowsDefaultsSigmaAndKeepsTheSignOfQ) {
  const double h = std::sqrt(0.5);
  const std::string text =
      "t,tracker,qx,qy,qz,qw\n"
      "1,st1,0,0,0,1\n"
      "1.5,st1,0,0,-0.7071067811865476,-0.7071067811865476\n"
      "1.5,st1x,0,0,0,1\n";
  // Rows 2 and 3 only (row 4 has an unknown tracker): −q is accepted and returned as written.
  const auto trackers = attitude_trackers();
  std::istringstream in(text);
  TrackerAttitudeReader r(in, "tracker_attitudes.csv", trackers);
  EXPECT_FALSE(r.has_sigma());
  TrackerAttitude a;
  ASSERT_TRUE(r.next(a));
  EXPECT_EQ(r.line(), 2u);
  EXPECT_EQ(a.t, 1.0);
  EXPECT_EQ(a.tracker, 0u);
  EXPECT_EQ(a.q_I_S.xyzw(), Eigen::Vector4d(0, 0, 0, 1));
  EXPECT_EQ(a.cov_S, diag_sq(trackers[0].attitude_sigma));  // the tracker's default, diag(σ²)
  ASSERT_TRUE(r.next(a));
  EXPECT_EQ(r.line(), 3u);
  EXPECT_EQ(a.q_I_S.xyzw(), Eigen::Vector4d(0, 0, -0.7071067811865476, -0.7071067811865476));
  EXPECT_LT(a.q_I_S.w(), 0.0);
  EXPECT_NEAR(a.q_I_S.z(), -h, 1e-16);
  EXPECT_TRUE(FailsWith([&] { r.next(a); }, "tracker_attitudes.csv:4: ", "unknown tracker id \"st1x\""));

  // σ columns in any order override the default; st2 (no default) is fine with them.
  const auto b = read_attitudes(
      "t,tracker,qx,qy,qz,qw,sigma_z,sigma_x,sigma_y\n"
      "0,st2,0,0,0,1,3e-4,1e-6,2e-6\n"
      "0,st1,0,0,0,-1,0.1,1e-10,5e-5\n");
  ASSERT_EQ(b.size(), 2u);
  EXPECT_EQ(b[0].tracker, 1u);
  EXPECT_EQ(b[0].cov_S, diag_sq(Eigen::Vector3d(1e-6, 2e-6, 3e-4)));
  EXPECT_EQ(b[1].cov_S, diag_sq(Eigen::Vector3d(1e-10, 5e-5, 0.1)));  // both ends of the range
  EXPECT_EQ(b[1].q_I_S.w(), -1.0);
  // Two trackers at one time, in either order.
  EXPECT_EQ(read_attitudes("t,tracker,qx,qy,qz,qw,sigma_x,sigma_y,sigma_z\n"
                           "2,st1,0,0,0,1,1e-5,1e-5,1e-5\n2,st2,0,0,0,1,1e-5,1e-5,1e-5\n"
                           "3,st2,0,0,0,1,1e-5,1e-5,1e-5\n3,st1,0,0,0,1,1e-5,1e-5,1e-5\n")
                .size(),
            4u);
}

TEST(TrackerAttitudes, BadInput) {
  const std::string f = "tracker_attitudes.csv:";
  const std::string h = "t,tracker,qx,qy,qz,qw\n";
  const std::string hs = "t,tracker,qx,qy,qz,qw,sigma_x,sigma_y,sigma_z\n";
  const std::string ok = ",st1,0,0,0,1\n";
  // Norm tolerance 1e-6, either side.
  EXPECT_NO_THROW(read_attitudes(h + "0,st1,0,0,0,1.0000009\n"));
  EXPECT_NO_THROW(read_attitudes(h + "0,st1,0,0,0,-0.9999991\n"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0" + ok + "1,st1,0,0,0,1.0000011\n"); }, f + "3: ",
                        "columns qx,qy,qz,qw: quaternion norm 1.000001"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0,st1,0.5,0.5,0.5,0.4\n"); }, f + "2: ", "quaternion norm 0.95393"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0,st1,0,-0,0,0\n"); }, f + "2: ", "zero quaternion"));
  // σ: > 0, in the star σ range, every column checked.
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "0,st1,0,0,0,1,1e-5,0,1e-5\n"); }, f + "2: ",
                        "column 'sigma_y': sigma must be in [1e-10, 0.1] rad, found 0"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "0,st1,0,0,0,1,-1e-5,1e-5,1e-5\n"); }, f + "2: ",
                        "column 'sigma_x': sigma must be in [1e-10, 0.1] rad, found -1e-05"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "0,st1,0,0,0,1,1e-5,1e-5,0.2\n"); }, f + "2: ",
                        "column 'sigma_z': sigma must be in [1e-10, 0.1] rad, found 0.2"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "0,st1,0,0,0,1,1e-5,1e-300,1e-5\n"); }, f + "2: ", "found 1e-300"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "0,st1,0,0,0,1,1e-5,,1e-5\n"); }, f + "2: ",
                        "column 'sigma_y': empty field"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "0,st1,0,0,0,1,1e-5,nan,1e-5\n"); }, f + "2: ",
                        "column 'sigma_y': NaN/Inf"));
  // Tracker id declared; time non-decreasing; one attitude per tracker and time.
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0" + ok + "0,st3,0,0,0,1\n"); }, f + "3: ",
                        "column 'tracker': unknown tracker id \"st3\" (dataset.json defines: st1, st2)"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "1" + ok + "0.5" + ok); }, f + "3: ",
                        "column 't': time not increasing: t = 0.5 after t = 1 on line 2 (t must be non-decreasing)"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(hs + "1,st1,0,0,0,1,1e-5,1e-5,1e-5\n1,st2,0,0,0,1,1e-5,1e-5,1e-5\n"
                                                  "1,st1,0,0,0,1,1e-5,1e-5,1e-5\n"); },
                        f + "4: ", "column 'tracker': tracker \"st1\" already has an attitude at t = 1 (line 2)"));
  // A row without σ takes its tracker's default; st2 declares none.
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0" + ok + "1,st2,0,0,0,1\n"); }, f + "3: ",
                        "column 'tracker': tracker \"st2\" declares no star_trackers[1].attitude_sigma in dataset.json"));
  // Header and dialect.
  EXPECT_TRUE(FailsWith([&] { read_attitudes(""); }, f + "1: ", "empty file"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h); }, f + "2: ", "no data rows"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes("t,tracker,qx,qy,qz,qw,sigma_x,sigma_z\n"); }, f + "1: ",
                        "the sigma columns sigma_x,sigma_y,sigma_z must be given all together or not at all"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes("t,tracker,qx,qy,qz,qw,sigma\n"); }, f + "1: ", "unknown column 'sigma'"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes("t,tracker,qw,qx,qy,qz\n"); }, f + "1: ", "column 3 is 'qw', expected 'qx'"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0,st1,0,0,0\n"); }, f + "2: ", "wrong column count"));
  EXPECT_TRUE(FailsWith([&] { read_attitudes(h + "0" + ok + "1,st1,0,0,0,1"); }, f + "3: ", "truncated last line"));
  TempDir dir;
  const auto trackers = attitude_trackers();
  EXPECT_TRUE(FailsWith([&] { TrackerAttitudeReader r(dir / "a.csv", trackers); }, (dir / "a.csv").string() + ": ",
                        "file not found"));
}

TEST(TrackerAttitudes, RoundTripIsBitExact) {
  TempDir dir;
  Rng rng(14);
  const auto trackers = attitude_trackers();
  for (const bool with_sigma : {true, false}) {
    std::vector<TrackerAttitude> rows;
    double t = 0.0;
    for (int k = 0; k < 500; ++k) {
      // Without σ columns only st1 (the tracker with a default) and its default σ.
      const std::size_t tracker = with_sigma ? static_cast<std::size_t>(k % 2) : 0;
      if (!(with_sigma && k % 2 == 1)) t += rng.uniform(1e-3, 0.5);  // st2 shares st1's time
      Quaternion q = rng.rotation();
      if (k % 3 == 0) q = Quaternion::from_xyzw(-q.x(), -q.y(), -q.z(), -q.w());  // both signs, written as given
      const Eigen::Vector3d sigma = with_sigma ? Eigen::Vector3d(rng.uniform(1e-7, 1e-3), rng.uniform(1e-7, 1e-3),
                                                                 rng.uniform(1e-6, 1e-2))
                                               : trackers[0].attitude_sigma;
      rows.push_back(attitude(t, tracker, q, sigma));
    }
    const fs::path file = dir / (with_sigma ? "a_sigma.csv" : "a.csv");
    {
      TrackerAttitudeWriter w(file, trackers, {.sigma = with_sigma});
      for (const auto& a : rows) w.write(a);
      w.commit();
    }
    const std::string text = read_text(file);
    EXPECT_EQ(text.substr(0, text.find('\n')), with_sigma ? "t,tracker,qx,qy,qz,qw,sigma_x,sigma_y,sigma_z"
                                                          : "t,tracker,qx,qy,qz,qw");
    TrackerAttitudeReader r(file, trackers);
    EXPECT_EQ(r.has_sigma(), with_sigma);
    TrackerAttitude a;
    std::size_t n = 0;
    while (r.next(a)) {
      ASSERT_LT(n, rows.size());
      ASSERT_TRUE(SameBits(a, rows[n])) << n;
      EXPECT_EQ(r.line(), n + 2);
      ++n;
    }
    EXPECT_EQ(n, rows.size());
  }
}

TEST(TrackerAttitudes, WriterRefusesWhatTheReaderWouldReject) {
  TempDir dir;
  const auto trackers = attitude_trackers();
  auto attempt = [&](TrackerAttitudeColumns cols, const TrackerAttitude& a) {
    TrackerAttitudeWriter w(dir / "a.csv", trackers, cols);
    w.write(a);
  };
  const TrackerAttitude ok = attitude(1.0, 0, Quaternion::identity(), trackers[0].attitude_sigma);
  EXPECT_NO_THROW(attempt({}, ok));
  EXPECT_NO_THROW(attempt({.sigma = true}, ok));
  TrackerAttitude a = ok;
  a.cov_S(2, 2) *= 2.0;  // not the default, and no σ columns
  EXPECT_THROW(attempt({}, a), std::invalid_argument);
  EXPECT_NO_THROW(attempt({.sigma = true}, a));
  a = ok;
  a.tracker = 1;  // st2 has no default
  EXPECT_THROW(attempt({}, a), std::invalid_argument);
  EXPECT_NO_THROW(attempt({.sigma = true}, a));
  a = ok;
  a.tracker = 2;
  EXPECT_THROW(attempt({.sigma = true}, a), std::invalid_argument);
  a = ok;
  a.q_I_S = Quaternion::from_xyzw(0, 0, 0, 1.0000011);
  EXPECT_THROW(attempt({.sigma = true}, a), std::invalid_argument);
  a.q_I_S = Quaternion::from_xyzw(0, 0, 0, std::numeric_limits<double>::quiet_NaN());
  EXPECT_THROW(attempt({.sigma = true}, a), std::invalid_argument);
  a = ok;
  a.cov_S(0, 1) = a.cov_S(1, 0) = 1e-12;  // the file holds a diagonal only
  EXPECT_THROW(attempt({.sigma = true}, a), std::invalid_argument);
  for (const double v : {0.0, -1e-10, 0.04, std::numeric_limits<double>::infinity(), 1e-300}) {
    a = ok;
    a.cov_S(1, 1) = v;  // σ 0, NaN, 0.2 rad, ∞, 1e-150
    EXPECT_THROW(attempt({.sigma = true}, a), std::invalid_argument) << v;
  }
  a = ok;
  a.t = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(attempt({.sigma = true}, a), std::invalid_argument);
  {
    TrackerAttitudeWriter w(dir / "a.csv", trackers, {.sigma = true});
    w.write(ok);
    TrackerAttitude other = ok;
    other.tracker = 1;
    EXPECT_NO_THROW(w.write(other));             // another tracker at the same t
    EXPECT_THROW(w.write(ok), std::invalid_argument);  // same tracker, same t
    other.t = 0.5;
    EXPECT_THROW(w.write(other), std::invalid_argument);  // time going back
  }
  {
    TrackerAttitudeWriter w(dir / "a.csv", trackers);
    EXPECT_THROW(w.commit(), std::invalid_argument);  // no rows
  }
  std::vector<StarTracker> dup = trackers;
  dup[1].id = "st1";
  EXPECT_THROW((TrackerAttitudeWriter{dir / "a.csv", dup}), std::invalid_argument);
  EXPECT_TRUE(list_dir(dir.path()).empty());  // nothing committed, nothing left behind
}

// A dataset.json with tracker attitudes and no stars, laid out so that line numbers are known.
const char* const kAttitudesJson =
    "{\n"                                                                            // 1
    "  \"format\": \"hamilton-dataset/1\",\n"                                        // 2
    "  \"name\": \"attitudes\",\n"                                                   // 3
    "  \"epoch\": \"2026-03-20T00:00:00Z\",\n"                                       // 4
    "  \"reference_frame\": \"ICRF\",\n"                                             // 5
    "  \"gyro\": { \"file\": \"gyro.csv\", \"arw\": 3.1623e-7, \"rrw\": 3.1623e-10 },\n"  // 6
    "  \"star_trackers\": [\n"                                                       // 7
    "    { \"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5,\n"    // 8
    "      \"attitude_sigma\": [1e-5, 1.5e-5, 8e-5] },\n"                            // 9
    "    { \"id\": \"st2\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 2.9e-5 }\n"   // 10
    "  ],\n"                                                                         // 11
    "  \"attitudes\": { \"file\": \"tracker_attitudes.csv\" }\n"                     // 12
    "}\n";                                                                           // 13

TEST(DatasetJsonAttitudes, StarsAttitudesOrBoth) {
  const DatasetInfo a = parse_dataset_info(kAttitudesJson);
  EXPECT_FALSE(a.stars_file.has_value());
  EXPECT_EQ(a.attitudes_file, std::optional<std::string>("tracker_attitudes.csv"));
  EXPECT_EQ(a.trackers[0].attitude_sigma, Eigen::Vector3d(1e-5, 1.5e-5, 8e-5));
  EXPECT_EQ(a.trackers[1].attitude_sigma, Eigen::Vector3d::Zero());  // not declared
  const std::string attitudes_line = "  \"attitudes\": { \"file\": \"tracker_attitudes.csv\" }\n";
  const DatasetInfo both = parse_dataset_info(
      replaced(kAttitudesJson, attitudes_line, std::string("  \"stars\": { \"file\": \"stars.csv\" },\n").append(attitudes_line)));
  EXPECT_EQ(both.stars_file, std::optional<std::string>("stars.csv"));
  EXPECT_EQ(both.attitudes_file, a.attitudes_file);
  // Stars only (the specification's example): as before, no attitudes.
  const DatasetInfo stars = parse_dataset_info(kExampleJson);
  EXPECT_EQ(stars.stars_file, std::optional<std::string>("stars.csv"));
  EXPECT_FALSE(stars.attitudes_file.has_value());
  EXPECT_EQ(stars.trackers[0].attitude_sigma, Eigen::Vector3d::Zero());
  // Neither: an error at the document's "{".
  auto fails = [](const std::string& text, const std::string& prefix, const std::string& needle) {
    return FailsWith([&] { (void)parse_dataset_info(text); }, prefix, needle);
  };
  EXPECT_TRUE(fails(replaced(kAttitudesJson, std::string("  ],\n").append(attitudes_line), "  ]\n"), "dataset.json:1: ",
                    "missing key 'stars' or 'attitudes'"));
  EXPECT_TRUE(fails(replaced(kExampleJson, "  \"stars\": { \"file\": \"stars.csv\" },\n", ""), "dataset.json:1: ",
                    "missing key 'stars' or 'attitudes' (a dataset needs star observations, tracker attitudes, or both)"));
  // The attitudes key and attitude_sigma, each error at its line.
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "{ \"file\": \"tracker_attitudes.csv\" }", "{ }"), "dataset.json:12: ",
                    "attitudes: missing key 'file'"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "{ \"file\": \"tracker_attitudes.csv\" }", "\"a.csv\""), "dataset.json:12: ",
                    "attitudes: expected an object"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "\"tracker_attitudes.csv\"", "\"gyro.csv\""), "dataset.json:12: ",
                    "attitudes.file: file \"gyro.csv\" is also used by gyro.file"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "\"tracker_attitudes.csv\"", "\"x/a.csv\""), "dataset.json:12: ",
                    "not a plain file name"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "[1e-5, 1.5e-5, 8e-5]", "[1e-5, 0, 8e-5]"), "dataset.json:9: ",
                    "star_trackers[0].attitude_sigma[1]: must be in [1e-10, 0.1] rad"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "[1e-5, 1.5e-5, 8e-5]", "[1e-5, 1.5e-5, 0.2]"), "dataset.json:9: ",
                    "star_trackers[0].attitude_sigma[2]: must be in [1e-10, 0.1] rad"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "[1e-5, 1.5e-5, 8e-5]", "[1e-5, 1.5e-5]"), "dataset.json:9: ",
                    "star_trackers[0].attitude_sigma: expected an array of 3 numbers, found 2 values"));
  EXPECT_TRUE(fails(replaced(kAttitudesJson, "[1e-5, 1.5e-5, 8e-5]", "1e-5"), "dataset.json:9: ",
                    "star_trackers[0].attitude_sigma: expected an array of 3 numbers, found a number"));
}

TEST(DatasetJsonAttitudes, FormatThenParseIsExact) {
  // A dataset without attitudes is written without any of the new keys.
  const std::string plain = format_dataset_info(example_info());
  EXPECT_EQ(plain.find("attitude"), std::string::npos);
  EXPECT_NE(plain.find("\"stars\""), std::string::npos);

  DatasetInfo info = example_info();
  info.stars_file.reset();
  info.attitudes_file = "att.csv";
  info.trackers[1].attitude_sigma = Eigen::Vector3d((0.1 + 0.2) * 1e-5, 1e-10, 0.1);  // 17 digits; the ends
  const std::string text = format_dataset_info(info);
  EXPECT_EQ(text.find("\"stars\""), std::string::npos);
  EXPECT_EQ(occurrences(text, "\"attitude_sigma\""), 1u);  // st1 declares none
  const DatasetInfo back = parse_dataset_info(text);
  EXPECT_FALSE(back.stars_file.has_value());
  EXPECT_EQ(back.attitudes_file, info.attitudes_file);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(bits(back.trackers[1].attitude_sigma[i]), bits(info.trackers[1].attitude_sigma[i])) << i;
    EXPECT_EQ(back.trackers[0].attitude_sigma[i], 0.0);
  }
  EXPECT_EQ(format_dataset_info(back), text);
  // The writer refuses what the reader rejects.
  DatasetInfo bad = info;
  bad.attitudes_file.reset();  // neither stars nor attitudes
  EXPECT_THROW((void)format_dataset_info(bad), std::invalid_argument);
  bad = info;
  bad.trackers[1].attitude_sigma.y() = 0.0;  // partly declared
  EXPECT_THROW((void)format_dataset_info(bad), std::invalid_argument);
  bad = info;
  bad.attitudes_file = "gyro.csv";
  EXPECT_THROW((void)format_dataset_info(bad), std::invalid_argument);
}

// random_dataset(seed) with tracker attitudes: st1 mostly at its default σ, st2 with its own.
Dataset random_dataset_with_attitudes(unsigned seed, bool with_stars) {
  Dataset d = random_dataset(seed);
  Rng rng(seed + 100);
  d.info.trackers[0].attitude_sigma = Eigen::Vector3d(1e-5, 1e-5, 6e-5);
  d.info.attitudes_file = "tracker_attitudes.csv";
  if (!with_stars) {
    d.info.stars_file.reset();
    d.exposures.clear();
  }
  for (int k = 0; k < 60; ++k) {
    const std::size_t tracker = static_cast<std::size_t>(k % 2);
    const Eigen::Vector3d sigma = tracker == 0 ? d.info.trackers[0].attitude_sigma
                                               : Eigen::Vector3d(rng.uniform(1e-6, 1e-4), rng.uniform(1e-6, 1e-4),
                                                                 rng.uniform(1e-5, 1e-3));
    d.attitudes.push_back(attitude(0.5 * static_cast<double>(k / 2), tracker, rng.rotation(), sigma));
  }
  return d;
}

void expect_same_attitudes(const std::vector<TrackerAttitude>& a, const std::vector<TrackerAttitude>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) ASSERT_TRUE(SameBits(a[i], b[i])) << i;
}

TEST(WholeDatasetAttitudes, AttitudesOnlyAndBothWriteThenLoadExactly) {
  TempDir dir;
  for (const bool with_stars : {false, true}) {
    const Dataset d = random_dataset_with_attitudes(21, with_stars);
    const fs::path ds = dir.path() / (with_stars ? "both" : "attitudes");
    write_dataset(ds, d);
    std::vector<std::string> expected = {"dataset.json", "gyro.csv"};
    if (with_stars) expected.push_back("stars.csv");
    expected.insert(expected.end(), {"tracker_attitudes.csv", "truth.csv"});
    EXPECT_EQ(list_dir(ds), expected);
    // st2's σ differ from its (absent) default: the σ columns are written.
    const std::string text = read_text(ds / "tracker_attitudes.csv");
    EXPECT_EQ(text.substr(0, text.find('\n')), "t,tracker,qx,qy,qz,qw,sigma_x,sigma_y,sigma_z");
    const Dataset back = load_dataset(ds);
    EXPECT_EQ(back.info.stars_file, d.info.stars_file);
    EXPECT_EQ(back.info.attitudes_file, d.info.attitudes_file);
    EXPECT_EQ(back.exposures.size(), d.exposures.size());
    expect_same_attitudes(back.attitudes, d.attitudes);
    EXPECT_EQ(back.gyro.size(), d.gyro.size());
    EXPECT_EQ(back.truth.size(), d.truth.size());
  }
}

TEST(WholeDatasetAttitudes, DefaultSigmaIsNotWritten) {
  TempDir dir;
  Dataset d = random_dataset_with_attitudes(22, false);
  std::erase_if(d.attitudes, [](const TrackerAttitude& a) { return a.tracker == 1; });
  write_dataset(dir.path(), d);
  const std::string text = read_text(dir / "tracker_attitudes.csv");
  EXPECT_EQ(text.substr(0, text.find('\n')), "t,tracker,qx,qy,qz,qw");
  const Dataset back = load_dataset(dir.path());
  expect_same_attitudes(back.attitudes, d.attitudes);
  EXPECT_EQ(back.attitudes[0].cov_S, diag_sq(Eigen::Vector3d(1e-5, 1e-5, 6e-5)));
}

TEST(WholeDatasetAttitudes, StarsOnlyDatasetIsUnchanged) {
  TempDir dir;
  const Dataset d = random_dataset(23);
  write_dataset(dir.path(), d);
  EXPECT_EQ(list_dir(dir.path()), (std::vector<std::string>{"dataset.json", "gyro.csv", "stars.csv", "truth.csv"}));
  EXPECT_EQ(read_text(dir / "dataset.json").find("attitude"), std::string::npos);
  // The old overloads (no attitudes argument) write the same files.
  TempDir dir2;
  write_dataset(dir2.path(), d.info, d.gyro, d.exposures, std::span<const AttitudeSample>(d.truth));
  for (const char* f : {"dataset.json", "gyro.csv", "stars.csv", "truth.csv"}) {
    EXPECT_EQ(read_text(dir2 / f), read_text(dir / f)) << f;
  }
  const Dataset back = load_dataset(dir.path());
  EXPECT_EQ(back.info.stars_file, std::optional<std::string>("stars.csv"));
  EXPECT_FALSE(back.info.attitudes_file.has_value());
  EXPECT_TRUE(back.attitudes.empty());
  EXPECT_EQ(back.exposures.size(), d.exposures.size());
}

TEST(WholeDatasetAttitudes, FilesAndDataMustAgree) {
  TempDir dir;
  const Dataset d = random_dataset_with_attitudes(24, true);
  const std::span<const AttitudeSample> truth(d.truth);
  // Attitudes given, but info has no attitudes_file; and the reverse.
  DatasetInfo no_file = d.info;
  no_file.attitudes_file.reset();
  EXPECT_THROW(write_dataset(dir.path(), no_file, d.gyro, d.exposures, d.attitudes, truth), std::invalid_argument);
  EXPECT_THROW(write_dataset(dir.path(), d.info, d.gyro, d.exposures, truth), std::invalid_argument);
  // Stars likewise: exposures without stars_file, stars_file without exposures.
  DatasetInfo no_stars = d.info;
  no_stars.stars_file.reset();
  EXPECT_THROW(write_dataset(dir.path(), no_stars, d.gyro, d.exposures, d.attitudes, truth), std::invalid_argument);
  EXPECT_THROW(write_dataset(dir.path(), d.info, d.gyro, {}, d.attitudes, truth), std::invalid_argument);
  // Bad attitude data (checked like the reader) leaves nothing behind.
  Dataset bad = d;
  bad.attitudes[40].q_I_S = Quaternion::from_xyzw(0, 0, 0, 2);
  EXPECT_THROW(write_dataset(dir.path(), bad), std::invalid_argument);
  bad = d;
  bad.attitudes[41].cov_S(0, 0) = 0.0;
  EXPECT_THROW(write_dataset(dir.path(), bad), std::invalid_argument);
  bad = d;
  bad.attitudes[42].tracker = 9;
  EXPECT_THROW(write_dataset(dir.path(), bad), std::invalid_argument);
  EXPECT_TRUE(list_dir(dir.path()).empty());

  // On disk: a missing attitudes file is reported at its key; an error inside it names the file.
  write_text(dir / "dataset.json", kAttitudesJson);
  write_text(dir / "gyro.csv", "t,wx,wy,wz\n0,0,0,0\n");
  const std::string json_file = (dir / "dataset.json").string();
  EXPECT_TRUE(FailsWith([&] { (void)read_dataset_info(dir.path()); }, json_file + ":12: ",
                        "attitudes.file: file \"tracker_attitudes.csv\" not found"));
  write_text(dir / "tracker_attitudes.csv", "t,tracker,qx,qy,qz,qw\n0,st1,0,0,0,1\n1,st2,0,0,0,1\n");
  EXPECT_TRUE(FailsWith([&] { (void)load_dataset(dir.path()); }, (dir / "tracker_attitudes.csv").string() + ":3: ",
                        "tracker \"st2\" declares no star_trackers[1].attitude_sigma in dataset.json"));
  write_text(dir / "tracker_attitudes.csv", "t,tracker,qx,qy,qz,qw\n0,st1,0,0,0,1\n1,st1,0,0,0,-1\n");
  const Dataset loaded = load_dataset(dir.path());
  EXPECT_TRUE(loaded.exposures.empty());
  ASSERT_EQ(loaded.attitudes.size(), 2u);
  EXPECT_EQ(loaded.attitudes[1].q_I_S.w(), -1.0);
  EXPECT_EQ(loaded.attitudes[1].cov_S, diag_sq(Eigen::Vector3d(1e-5, 1.5e-5, 8e-5)));
}

}  // namespace
}  // namespace hamilton::io
