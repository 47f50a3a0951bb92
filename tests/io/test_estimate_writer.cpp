// The estimate file's number formatting (std::to_chars through internal::write_shortest) against
// the previous implementation, fmt's "{}", byte for byte, and against parsing back.
#include <hamilton/internal/shortest_double.hpp>
#include <hamilton/io/dataset.hpp>

#include "testing/temp_dir.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace hamilton::io {
namespace {

std::string shortest(double x) {
  char buf[internal::kMaxShortestChars + 8];
  char* end = internal::write_shortest(buf, x);
  EXPECT_LE(static_cast<std::size_t>(end - buf), internal::kMaxShortestChars);
  return std::string(buf, end);
}

// Same text as fmt, and the text parses back to the same bits (strtod, independent of both).
void expect_same_as_fmt(double x) {
  const std::string ours = shortest(x);
  const std::string theirs = fmt::format("{}", x);
  ASSERT_EQ(ours, theirs) << "bits " << std::bit_cast<std::uint64_t>(x);
  const double back = std::strtod(ours.c_str(), nullptr);
  ASSERT_EQ(std::bit_cast<std::uint64_t>(back), std::bit_cast<std::uint64_t>(x)) << ours;
}

TEST(ShortestDouble, EdgeCasesMatchFmt) {
  const double cases[] = {0.0, -0.0, 1.0, -1.0, 0.1, 0.5, 2.0, 10.0, 100000.0, 123456789.0, 1e-4, 1e-5,
                          9.9999999999999991e-5, 0.00012345, 1.48288569494972e-05, 1e15, 1e16, 9999999999999998.0,
                          1234567890123456.7, 12345678901234567.0, 1.5e16, 1e21, 1e22, 1e23, 1e100, 1e-100,
                          1.7976931348623157e308, 2.2250738585072014e-308, 2.2250738585072009e-308,
                          4.9406564584124654e-324, 1e-310, 86400.1, 43200.0, 0.3, 2.0 / 3.0, 1.0 / 3.0,
                          -1e-300, -123.456, 5e-5, 5e-4, 0.001, std::numeric_limits<double>::epsilon()};
  for (double x : cases) {
    expect_same_as_fmt(x);
    expect_same_as_fmt(-x);
  }
  EXPECT_EQ(shortest(1e-5), "1e-05");
  EXPECT_EQ(shortest(100000.0), "100000");
  EXPECT_EQ(shortest(-0.0), "-0");
  EXPECT_EQ(shortest(1e16), "1e+16");
}

TEST(ShortestDouble, RandomBitPatternsMatchFmt) {
  // Uniform over the bit patterns: every exponent, subnormals included.
  std::mt19937_64 rng(20261222);
  for (int i = 0; i < 300000; ++i) {
    const double x = std::bit_cast<double>(rng());
    if (!std::isfinite(x)) continue;
    expect_same_as_fmt(x);
  }
}

TEST(ShortestDouble, RandomValuesAtEveryDecimalExponentMatchFmt) {
  // The fixed/exponent switch and every digit count: m · 10^k for every k, m with 1–17 digits.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> mant(1.0, 10.0);
  std::uniform_int_distribution<int> digits(1, 17);
  for (int k = -325; k <= 308; ++k) {
    for (int j = 0; j < 200; ++j) {
      const double m = mant(rng);
      const double scale = std::pow(10.0, digits(rng) - 1);
      const double rounded = std::round(m * scale) / scale;  // a short mantissa (few digits)
      const double x = (j % 2 ? rounded : m) * std::pow(10.0, k);
      if (!std::isfinite(x)) continue;
      expect_same_as_fmt(x);
      // Integers and their neighbours near 2^53.
      if (j < 5) expect_same_as_fmt(std::nextafter(x, 0.0));
    }
  }
  for (std::int64_t n = -2000; n <= 2000; ++n) expect_same_as_fmt(static_cast<double>(n));
  for (int e = 0; e < 64; ++e) expect_same_as_fmt(std::ldexp(1.0, e) - 1.0);
}

// The whole file against the text the previous writer produced: fmt's "{}" per field, rows joined
// by ',' and '\n', with the header; more than one write chunk (1 MiB) of rows.
TEST(EstimateWriterFormat, FileIsByteIdenticalToFmtRows) {
  testing::TempDir dir("estimate_writer_format");
  const std::filesystem::path file = dir.path / "e.csv";
  std::mt19937_64 rng(99);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::string expected =
      "t,qx,qy,qz,qw,bias_x,bias_y,bias_z,sigma_att_x,sigma_att_y,sigma_att_z,sigma_bias_x,sigma_bias_y,"
      "sigma_bias_z,cov_att_xy,cov_att_xz,cov_att_yz\n";
  std::vector<EstimateRow> rows;
  {
    EstimateWriter w(file, {.cov_att_offdiag = true});
    double t = 0.0;
    for (int i = 0; i < 6000; ++i) {
      EstimateRow r;
      r.t = t;
      t += i % 3 == 0 ? 0.1 : 1.0;
      r.q_I_B = Quaternion::from_xyzw(n01(rng), n01(rng), n01(rng), n01(rng)).normalized();
      if (i == 7) r.q_I_B = Quaternion::identity();
      r.bias_B = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)) * 1e-5;
      r.sigma_att = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).cwiseAbs() * 1e-6;
      r.sigma_bias_B = Eigen::Vector3d(std::abs(n01(rng)) * 1e-8, 0.0, 1e-300);
      r.cov_att_offdiag = Eigen::Vector3d(n01(rng) * 1e-13, -0.0, n01(rng) * 1e-20);
      w.write(r);
      const Quaternion q = std::signbit(r.q_I_B.w()) ? -r.q_I_B : r.q_I_B;
      const double f[17] = {r.t,           q.x(),           q.y(),           q.z(),           q.w(),
                            r.bias_B.x(),  r.bias_B.y(),    r.bias_B.z(),    r.sigma_att.x(), r.sigma_att.y(),
                            r.sigma_att.z(), r.sigma_bias_B.x(), r.sigma_bias_B.y(), r.sigma_bias_B.z(),
                            r.cov_att_offdiag->x(), r.cov_att_offdiag->y(), r.cov_att_offdiag->z()};
      for (int k = 0; k < 17; ++k) {
        if (k > 0) expected += ',';
        fmt::format_to(std::back_inserter(expected), "{}", f[k]);
      }
      expected += '\n';
      rows.push_back(r);
    }
    w.commit();
  }
  ASSERT_GT(expected.size(), std::size_t{1} << 20);
  std::ifstream in(file, std::ios::binary);
  std::stringstream got;
  got << in.rdbuf();
  EXPECT_TRUE(got.str() == expected) << "sizes " << got.str().size() << " vs " << expected.size();
  // And it reads back to the same numbers (the reader checks every field).
  EstimateReader reader(file);
  EstimateRow back;
  for (const EstimateRow& r : rows) {
    ASSERT_TRUE(reader.next(back));
    EXPECT_EQ(back.t, r.t);
    EXPECT_EQ(back.bias_B, r.bias_B);
    EXPECT_EQ(back.sigma_att, r.sigma_att);
  }
  EXPECT_FALSE(reader.next(back));
}

// Nothing is published before commit: a writer dropped after many rows leaves no file.
TEST(EstimateWriterFormat, AbandonedWriterLeavesNoFile) {
  testing::TempDir dir("estimate_writer_abandon");
  const std::filesystem::path file = dir.path / "e.csv";
  {
    EstimateWriter w(file);
    EstimateRow r;
    for (int i = 0; i < 10000; ++i) {
      r.t = i;
      w.write(r);
    }
  }
  EXPECT_FALSE(std::filesystem::exists(file));
}

}  // namespace
}  // namespace hamilton::io
