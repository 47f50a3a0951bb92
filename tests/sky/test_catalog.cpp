// Tests for the star catalog: the record parser (every format variant of the KStars stars.dat,
// and malformed records), the real file against published coordinates, the indexed cone query
// against the linear scan, and the ERFA astrometry against hand computations and the textbook
// aberration formula.
#include <hamilton/sky/catalog.hpp>
#include <hamilton/core/input_error.hpp>

#include "testing/random.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>

namespace hamilton::sky {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = kPi / 180.0;
constexpr double kArcsec = kPi / (180.0 * 3600.0);
constexpr double kMas = kArcsec / 1000.0;
constexpr double kC = 299792458.0;

double hms(double h, double m, double s) { return (h + m / 60.0 + s / 3600.0) * 15.0 * kDeg; }
double dms(int sign, double d, double m, double s) { return sign * (d + m / 60.0 + s / 3600.0) * kDeg; }
Eigen::Vector3d radec(double ra, double dec) {
  return {std::cos(dec) * std::cos(ra), std::cos(dec) * std::sin(ra), std::sin(dec)};
}
double angle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

// Records copied from data/catalog/stars.dat, one per layout variant found in the file
// (awk over all 125 982 records: lengths 60, 72, 81, 84+; blank or filled variability block;
// blank genitive).
const std::string kSirius =
    "064508.92 -164258.0 -000546.0-001223.100379.2 -1.4400.01A0 1            , alp CMa, Sirius";
const std::string kRigel =
    "051432.27 -081205.9 +000001.9-000000.600004.2 00.18-0.03B8 0 0.05   2.07, bet Ori, Rigel";
const std::string kNoNames = "093113.32 -570203.7 -000032.6+000006.100013.7 03.1601.54K5 0";
const std::string kVarNoNames = "071332.32 -443823.1 +000107.1+000325.300016.5 04.4201.33M5 0 0.86 140.00";
const std::string kGenitiveOnly = "143935.08 -605013.8 -003600.3+000952.100742.1 01.3500.90K1 1            , alp2Cen";
const std::string kBlankGenitive =
    "034909.74 +240312.3 +000017.8-000044.700008.6 03.62-0.07B8 1            ,        , Atlas";
const std::string kSixtySeconds = "235960.00 +625554.4 +000004.0-000002.100000.8 04.1700.13B1 0";

CatalogStar parse(const std::string& line) { return parse_catalog_record(line, 7, "mem", 3); }

TEST(CatalogRecord, DecodesEveryFieldOfSirius) {
  const CatalogStar s = parse(kSirius);
  EXPECT_EQ(s.id, 7u);
  EXPECT_NEAR(s.ra_rad, hms(6, 45, 8.92), 1e-15);
  EXPECT_NEAR(s.dec_rad, dms(-1, 16, 42, 58.0), 1e-15);
  EXPECT_NEAR(s.pm_ra_cosdec_rad_per_yr, -546.0 * kMas, 1e-20);
  EXPECT_NEAR(s.pm_dec_rad_per_yr, -1223.1 * kMas, 1e-20);
  EXPECT_NEAR(s.parallax_rad, 379.2 * kMas, 1e-20);
  EXPECT_EQ(s.v_mag, -1.44);
  EXPECT_EQ(s.b_v, 0.01);
  EXPECT_EQ(s.spectral_type, "A0");
  EXPECT_TRUE(s.multiple);
  EXPECT_FALSE(s.variability.has_value());
  EXPECT_EQ(s.genitive, "alp CMa");
  EXPECT_EQ(s.name, "Sirius");
  EXPECT_NEAR((s.r_I - radec(hms(6, 45, 8.92), dms(-1, 16, 42, 58.0))).norm(), 0.0, 1e-15);
  EXPECT_NEAR(s.r_I.norm(), 1.0, 1e-15);
}

TEST(CatalogRecord, AcceptsEveryLayoutVariant) {
  const CatalogStar rigel = parse(kRigel);
  ASSERT_TRUE(rigel.variability.has_value());
  EXPECT_EQ(rigel.variability->amplitude_mag, 0.05);
  EXPECT_EQ(rigel.variability->period_days, 2.07);
  EXPECT_EQ(rigel.b_v, -0.03);
  EXPECT_FALSE(rigel.multiple);
  EXPECT_EQ(rigel.name, "Rigel");

  const CatalogStar plain = parse(kNoNames);
  EXPECT_FALSE(plain.variability.has_value());
  EXPECT_TRUE(plain.genitive.empty());
  EXPECT_TRUE(plain.name.empty());
  EXPECT_EQ(plain.v_mag, 3.16);

  const CatalogStar var = parse(kVarNoNames);
  ASSERT_TRUE(var.variability.has_value());
  EXPECT_EQ(var.variability->period_days, 140.0);
  EXPECT_EQ(var.spectral_type, "M5");

  const CatalogStar gen = parse(kGenitiveOnly);
  EXPECT_EQ(gen.genitive, "alp2Cen");
  EXPECT_TRUE(gen.name.empty());

  const CatalogStar atlas = parse(kBlankGenitive);
  EXPECT_TRUE(atlas.genitive.empty());
  EXPECT_EQ(atlas.name, "Atlas");

  // A trailing carriage return (file copied through Windows) is tolerated.
  EXPECT_EQ(parse(kSirius + "\r").name, "Sirius");
  // Blank and unusual spectral types appear in the file ("  ", "O.", "K:").
  std::string blank_sp = kNoNames;
  blank_sp.replace(56, 2, "  ");
  EXPECT_EQ(parse(blank_sp).spectral_type, "");
}

TEST(CatalogRecord, SixtySecondsIsARoundingArtefactAndWraps) {
  // 23h59m60.00s is 24h = 0h: the file has a dozen records with 60.00 seconds.
  const CatalogStar s = parse(kSixtySeconds);
  EXPECT_GE(s.ra_rad, 0.0);
  EXPECT_LT(s.ra_rad, 1e-12);
}

::testing::AssertionResult RejectedAt(const std::string& line, const std::string& needle) {
  try {
    parse_catalog_record(line, 1, "cat.dat", 42);
  } catch (const InputError& e) {
    const std::string what = e.what();
    if (e.line() != 42 || what.rfind("cat.dat:42: ", 0) != 0) {
      return ::testing::AssertionFailure() << "bad location in '" << what << "'";
    }
    if (what.find(needle) == std::string::npos) {
      return ::testing::AssertionFailure() << "'" << what << "' does not mention '" << needle << "'";
    }
    return ::testing::AssertionSuccess();
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "wrong exception type: " << e.what();
  }
  return ::testing::AssertionFailure() << "accepted: '" << line << "'";
}

std::string with(std::string line, std::size_t pos, const std::string& text) { return line.replace(pos, text.size(), text); }

TEST(CatalogRecord, RejectsMalformedRecordsWithFileLineAndColumn) {
  EXPECT_TRUE(RejectedAt(kSirius.substr(0, 59), "too short"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 0, "24"), "RA hours"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 2, "60"), "RA minutes"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 4, "60.01"), "RA seconds"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 4, "0x.92"), "RA seconds"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 10, " "), "Dec"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 10, "+900000.0"), "90 degrees"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 13, "60"), "Dec arcminutes"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 9, "x"), "separator after RA"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 20, " "), "pmRA"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 29, "+nan0000."), "pmDec"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 38, "1e+03.0"), "parallax"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 38, "-0379.2"), "parallax"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 46, "+1.44"), "V magnitude"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 46, "inf.0"), "V magnitude"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 51, "0.010"), "B-V"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 59, "2"), "multiplicity"));
  EXPECT_TRUE(RejectedAt(kNoNames + " 0.05", "truncated"));
  EXPECT_TRUE(RejectedAt(kNoNames + "            ", "trailing blanks"));
  EXPECT_TRUE(RejectedAt(with(kRigel, 61, "0,05"), "variability amplitude"));
  EXPECT_TRUE(RejectedAt(with(kRigel, 65, "  2.0 "), "variability period"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 72, ";"), "name list"));
  // Records that end right after a ',' (found by fuzz_catalog: the ", " check read past the end).
  EXPECT_TRUE(RejectedAt(kSirius.substr(0, 73), "the record ends at column 73"));
  EXPECT_TRUE(RejectedAt(kSirius.substr(0, 82), "the record ends at column 82"));
  EXPECT_TRUE(RejectedAt(kSirius.substr(0, 78), "genitive"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 81, ";"), "long name"));
  EXPECT_TRUE(RejectedAt(kSirius.substr(0, 83), "long name"));
  EXPECT_TRUE(RejectedAt(kSirius + " ", "blanks"));
  EXPECT_TRUE(RejectedAt(kSirius + ", Aschere", "comma"));
  EXPECT_TRUE(RejectedAt(kNoNames + "            ,        ", "neither"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 85, std::string(1, '\0')), "control character at column 86"));
  EXPECT_TRUE(RejectedAt(with(kSirius, 30, "\t"), "control character"));
}

TEST(CatalogText, CountsLinesIncludingCommentsAndNumbersRecords) {
  const std::string text = "# header\n#\n" + kSirius + "\n" + kNoNames + "\n# interlude\n" + kRigel + "\n";
  const Catalog cat = Catalog::parse(text, "mem");
  ASSERT_EQ(cat.size(), 3u);
  EXPECT_EQ(cat.stars()[0].id, 1u);
  EXPECT_EQ(cat.stars()[2].id, 3u);
  EXPECT_EQ(cat.stars()[2].name, "Rigel");
  // No final newline is fine too; the same text through an istream gives the same catalog.
  std::istringstream in(text.substr(0, text.size() - 1));
  EXPECT_EQ(Catalog::parse(in, "mem").stars()[2].name, "Rigel");

  try {
    Catalog::parse("# a\n" + kSirius + "\n\n" + kRigel + "\n", "f.dat");
    ADD_FAILURE() << "empty line accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.line(), 3u) << e.what();
  }
  try {
    Catalog::parse("# a\n# b\n" + kSirius + "\n" + with(kRigel, 0, "99"), "f.dat");
    ADD_FAILURE() << "bad record accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("f.dat:4: RA hours", 0), 0u) << e.what();
  }
  EXPECT_THROW(Catalog::parse("# only comments\n", "f.dat"), InputError);
  EXPECT_THROW(Catalog::parse("", "f.dat"), InputError);
}

TEST(CatalogFile, MissingFileSaysWhereItLookedAndHowToFetchIt) {
  const std::string missing = "/nonexistent/hamilton/stars.dat";
  try {
    Catalog::load(missing);
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("scripts/setup.sh"), std::string::npos) << e.what();
  }
  // $HAMILTON_CATALOG overrides the compiled-in default.
  const char* old = std::getenv("HAMILTON_CATALOG");
  const std::optional<std::string> saved = old ? std::optional<std::string>(old) : std::nullopt;
  ::setenv("HAMILTON_CATALOG", missing.c_str(), 1);
  EXPECT_EQ(Catalog::default_path(), std::filesystem::path(missing));
  try {
    Catalog::load();
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("HAMILTON_CATALOG"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("scripts/setup.sh"), std::string::npos) << e.what();
  }
  if (saved) {
    ::setenv("HAMILTON_CATALOG", saved->c_str(), 1);
  } else {
    ::unsetenv("HAMILTON_CATALOG");
  }
}

// ---- the real catalog ----------------------------------------------------------------------------

class RealCatalog : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const auto path = Catalog::default_path();
    if (std::filesystem::is_regular_file(path)) catalog_ = std::make_unique<Catalog>(Catalog::load(path));
  }
  static void TearDownTestSuite() { catalog_.reset(); }
  void SetUp() override {
    if (!catalog_) {
      GTEST_SKIP() << "star catalog not found at " << Catalog::default_path()
                   << " (run scripts/setup.sh, or set HAMILTON_CATALOG)";
    }
  }
  static const Catalog& cat() { return *catalog_; }
  static const CatalogStar& named(const std::string& name) {
    for (const CatalogStar& s : cat().stars()) {
      if (s.name == name || s.genitive == name) return s;
    }
    throw std::runtime_error("no star named " + name);
  }
  static std::unique_ptr<Catalog> catalog_;
};
std::unique_ptr<Catalog> RealCatalog::catalog_;

TEST_F(RealCatalog, CountMagnitudeRangeAndIds) {
  // 125 982 data records (grep -vc '^#' stars.dat), V from −1.44 (Sirius) to 8.99.
  ASSERT_EQ(cat().size(), 125982u);
  double lo = 1e9, hi = -1e9;
  std::size_t with_names = 0;
  for (std::size_t k = 0; k < cat().size(); ++k) {
    const CatalogStar& s = cat().stars()[k];
    ASSERT_EQ(s.id, k + 1);
    ASSERT_NEAR(s.r_I.norm(), 1.0, 1e-15);
    ASSERT_GE(s.ra_rad, 0.0);
    ASSERT_LT(s.ra_rad, 2 * kPi);
    ASSERT_LT(std::abs(s.dec_rad), kPi / 2);
    ASSERT_GE(s.parallax_rad, 0.0);
    lo = std::min(lo, s.v_mag);
    hi = std::max(hi, s.v_mag);
    with_names += (!s.name.empty() || !s.genitive.empty()) ? 1 : 0;
  }
  EXPECT_EQ(lo, -1.44);
  EXPECT_EQ(hi, 8.99);
  EXPECT_EQ(with_names, 1617u);  // records with a name list (awk 'length > 72')
  EXPECT_EQ(cat().stars()[0].name, "Sirius");
}

struct Published {
  const char* name;
  double ra_rad, dec_rad;           // SIMBAD, ICRS, epoch J2000
  double pm_ra_mas, pm_dec_mas;     // Hipparcos (ESA 1997, SP-1200), μα* and μδ
  double plx_mas;                   // Hipparcos 1997
  double v_mag;                     // Hipparcos 1997 field H5 (Johnson V)
};

TEST_F(RealCatalog, BrightStarsMatchPublishedAstrometry) {
  const Published stars[] = {
      {"Sirius", hms(6, 45, 8.91728), dms(-1, 16, 42, 58.0171), -546.01, -1223.08, 379.21, -1.44},
      {"Canopus", hms(6, 23, 57.10988), dms(-1, 52, 41, 44.3810), 19.99, 23.67, 10.43, -0.62},
      {"Arcturus", hms(14, 15, 39.67207), dms(+1, 19, 10, 56.6730), -1093.45, -1999.40, 88.85, -0.05},
      {"Vega", hms(18, 36, 56.33635), dms(+1, 38, 47, 1.2802), 201.02, 287.46, 128.93, 0.03},
      {"Polaris", hms(2, 31, 49.09456), dms(+1, 89, 15, 50.7923), 44.22, -11.74, 7.56, 1.97},
      {"Betelgeuse", hms(5, 55, 10.30536), dms(+1, 7, 24, 25.4304), 27.33, 10.86, 7.63, 0.45},
      {"Rigel", hms(5, 14, 32.27210), dms(-1, 8, 12, 5.8981), 1.87, -0.56, 4.22, 0.18},
      {"Rigel Kentaurus", hms(14, 39, 36.49400), dms(-1, 60, 50, 2.3737), -3678.19, 481.84, 742.12, -0.01},
  };
  for (const Published& p : stars) {
    SCOPED_TRACE(p.name);
    const CatalogStar& s = named(p.name);
    // The file prints RA to 0.01 s (0.15″·cos δ) and Dec to 0.1″.
    EXPECT_LT(angle(s.r_I, radec(p.ra_rad, p.dec_rad)), 0.2 * kArcsec);
    // Proper motions and parallaxes are printed to 0.1 mas(/yr): rounding leaves ≤ 0.05.
    EXPECT_NEAR(s.pm_ra_cosdec_rad_per_yr / kMas, p.pm_ra_mas, 0.0501);
    EXPECT_NEAR(s.pm_dec_rad_per_yr / kMas, p.pm_dec_mas, 0.0501);
    EXPECT_NEAR(s.parallax_rad / kMas, p.plx_mas, 0.0501);
    EXPECT_NEAR(s.v_mag, p.v_mag, 0.005);
  }
  EXPECT_EQ(named("Sirius").genitive, "alp CMa");
  EXPECT_EQ(named("Polaris").genitive, "alp UMi");
  EXPECT_EQ(named("Betelgeuse").spectral_type, "M2");
}

// ---- cone queries ----------------------------------------------------------------------------------

::testing::AssertionResult SameResult(const Catalog& cat, const ConeQuery& q) {
  const std::vector<std::size_t> fast = cat.query_cone(q);
  const std::vector<std::size_t> ref = cat.query_cone_linear(q);
  if (fast == ref) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "indexed " << fast.size() << " vs linear " << ref.size()
                                       << " stars; centre [" << q.center_I.transpose() << "], half angle "
                                       << q.half_angle_rad / kDeg << " deg, mag <= " << q.max_magnitude;
}

TEST_F(RealCatalog, IndexedQueryEqualsLinearScanOnRandomCones) {
  testing::Rng rng(20240611);
  std::size_t nonempty = 0, total = 0;
  for (int trial = 0; trial < testing::kRandomTrials; ++trial) {
    ConeQuery q;
    switch (trial % 4) {
      case 0:
        q.center_I = rng.unit_vector();
        break;
      case 1:  // near a pole
        q.center_I = radec(rng.uniform(0, 2 * kPi), (trial % 8 == 1 ? 1 : -1) * rng.uniform(80, 90) * kDeg);
        break;
      case 2:  // straddling RA = 0h/24h
        q.center_I = radec(rng.uniform(-3, 3) * kDeg, rng.uniform(-80, 80) * kDeg);
        break;
      default:  // unnormalized centre of arbitrary length
        q.center_I = rng.unit_vector() * rng.uniform(0.01, 100.0);
        break;
    }
    q.half_angle_rad = rng.uniform(1.0, 30.0) * kDeg;
    q.max_magnitude = rng.uniform(1.0, 9.5);
    if (trial % 5 == 0) q.max_count = static_cast<std::size_t>(rng.uniform(1, 50));
    ASSERT_TRUE(SameResult(cat(), q)) << "trial " << trial;
    const auto res = cat().query_cone(q);
    total += res.size();
    nonempty += res.empty() ? 0 : 1;
  }
  // The comparison is only meaningful if the cones actually hold stars.
  EXPECT_GT(nonempty, 750u);
  EXPECT_GT(total, 100000u);
}

TEST_F(RealCatalog, IndexedQueryEqualsLinearScanAtExtremes) {
  for (const Eigen::Vector3d& c : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(0, 0, -1), Eigen::Vector3d(1, 0, 0),
                                   Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(-1, 1e-12, 0)}) {
    for (double h_deg : {0.0, 1e-6, 0.5, 1.0, 45.0, 89.9, 90.0, 120.0, 179.0, 180.0}) {
      for (double m : {-2.0, 1.0, 6.0, 9.0}) {
        ConeQuery q;
        q.center_I = c;
        q.half_angle_rad = h_deg * kDeg;
        q.max_magnitude = m;
        EXPECT_TRUE(SameResult(cat(), q));
      }
    }
  }
  // A cone centred exactly on a star always finds it, even with a zero half angle.
  ConeQuery on_sirius;
  on_sirius.center_I = named("Sirius").r_I;
  on_sirius.half_angle_rad = 0.0;
  on_sirius.max_magnitude = 9.0;
  const auto res = cat().query_cone(on_sirius);
  ASSERT_FALSE(res.empty());
  EXPECT_EQ(cat().stars()[res.front()].name, "Sirius");
}

TEST_F(RealCatalog, ConeResultsAgreeWithSphericalTrigonometry) {
  // Independent of the vector code: separation from RA/Dec by the haversine formula.
  testing::Rng rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const double ra0 = rng.uniform(0, 2 * kPi), dec0 = std::asin(rng.uniform(-1, 1));
    const double h = rng.uniform(1, 30) * kDeg;
    const double mag = rng.uniform(3, 8);
    ConeQuery q;
    q.center_I = radec(ra0, dec0);
    q.half_angle_rad = h;
    q.max_magnitude = mag;
    const auto res = cat().query_cone(q);
    std::vector<char> in(cat().size(), 0);
    for (std::size_t k : res) in[k] = 1;
    for (std::size_t k = 0; k < cat().size(); ++k) {
      const CatalogStar& s = cat().stars()[k];
      const double a = std::sin((s.dec_rad - dec0) / 2), b = std::sin((s.ra_rad - ra0) / 2);
      const double sep = 2 * std::asin(std::sqrt(a * a + std::cos(dec0) * std::cos(s.dec_rad) * b * b));
      if (std::abs(sep - h) < 1e-9) continue;  // on the boundary to rounding: either answer is right
      ASSERT_EQ(in[k] != 0, sep < h && s.v_mag <= mag) << "star " << s.id << " trial " << trial;
    }
    for (std::size_t i = 1; i < res.size(); ++i) {
      ASSERT_LE(cat().stars()[res[i - 1]].v_mag, cat().stars()[res[i]].v_mag);
    }
  }
}

TEST_F(RealCatalog, MaxCountKeepsTheBrightestPrefix) {
  ConeQuery q;
  q.center_I = named("Betelgeuse").r_I;
  q.half_angle_rad = 10 * kDeg;
  q.max_magnitude = 7.0;
  const auto all = cat().query_cone(q);
  ASSERT_GT(all.size(), 50u);
  // Betelgeuse (V 0.45) is the brightest star within 10° of itself (Rigel is 18.6° away).
  EXPECT_EQ(cat().stars()[all[0]].name, "Betelgeuse");
  for (std::size_t k : {std::size_t{0}, std::size_t{1}, std::size_t{5}, std::size_t{20}, all.size(), all.size() + 7}) {
    q.max_count = k;
    const auto some = cat().query_cone(q);
    ASSERT_EQ(some.size(), std::min(k, all.size()));
    EXPECT_TRUE(std::equal(some.begin(), some.end(), all.begin())) << "max_count " << k;
  }
}

TEST(CatalogQuery, SyntheticStarsOnCubeEdgesCornersAndPoles) {
  // Stars placed where the cube map has its seams, plus a dense random field; the index must
  // still return exactly what the linear scan returns.
  std::vector<CatalogStar> stars;
  const auto add = [&stars](const Eigen::Vector3d& v, double mag) {
    CatalogStar s;
    s.id = static_cast<std::uint32_t>(stars.size() + 1);
    s.r_I = v.normalized();
    s.v_mag = mag;
    stars.push_back(s);
  };
  for (int sx = -1; sx <= 1; ++sx) {
    for (int sy = -1; sy <= 1; ++sy) {
      for (int sz = -1; sz <= 1; ++sz) {
        if (sx || sy || sz) add(Eigen::Vector3d(sx, sy, sz), 1.0 + 0.1 * (sx + sy + sz));
      }
    }
  }
  testing::Rng rng(99);
  for (int k = 0; k < 20000; ++k) add(rng.unit_vector(), std::round(rng.uniform(0, 9) * 10) / 10);  // many ties
  const Catalog cat(stars);
  for (int trial = 0; trial < testing::kRandomTrials; ++trial) {
    ConeQuery q;
    q.center_I = trial % 2 ? rng.unit_vector() : cat.stars()[trial % 26].r_I;
    q.half_angle_rad = rng.uniform(0, 40) * kDeg;
    q.max_magnitude = rng.uniform(0, 9);
    if (trial % 3 == 0) q.max_count = trial % 17;
    ASSERT_TRUE(SameResult(cat, q)) << "trial " << trial;
  }
}

TEST(CatalogQuery, RejectsInvalidQueriesAndStars) {
  const Catalog cat(std::vector<CatalogStar>{CatalogStar{}});
  ConeQuery q;
  q.half_angle_rad = 0.1;
  EXPECT_NO_THROW(cat.query_cone(q));
  ConeQuery bad = q;
  bad.center_I = Eigen::Vector3d::Zero();
  EXPECT_THROW(cat.query_cone(bad), std::invalid_argument);
  EXPECT_THROW(cat.query_cone_linear(bad), std::invalid_argument);
  bad = q;
  bad.center_I[0] = std::nan("");
  EXPECT_THROW(cat.query_cone(bad), std::invalid_argument);
  bad = q;
  bad.half_angle_rad = -1e-9;
  EXPECT_THROW(cat.query_cone(bad), std::invalid_argument);
  bad.half_angle_rad = kPi + 1e-9;
  EXPECT_THROW(cat.query_cone(bad), std::invalid_argument);
  bad = q;
  bad.max_magnitude = std::numeric_limits<double>::infinity();
  EXPECT_THROW(cat.query_cone(bad), std::invalid_argument);

  CatalogStar s;
  s.r_I = Eigen::Vector3d(1, 1, 0);
  EXPECT_THROW(Catalog{std::vector<CatalogStar>{s}}, std::invalid_argument);
  s.r_I = Eigen::Vector3d::UnitX();
  s.v_mag = std::nan("");
  EXPECT_THROW(Catalog{std::vector<CatalogStar>{s}}, std::invalid_argument);
}

// ---- astrometry -----------------------------------------------------------------------------------

constexpr double kJulianYear = 365.25;

TEST_F(RealCatalog, ProperMotionOver26YearsMatchesLinearRaDecMotion) {
  // Hand computation: α(t) = α0 + (μα*/cos δ0)·t, δ(t) = δ0 + μδ·t. The neglected second-order
  // term (an RA line is a small circle, not a great circle) is ≈ ½ (μα* t)² tan δ: below 1 mas for
  // these stars over 26 years (Sirius 0.15 mas, Arcturus 0.7 mas, Polaris 0.25 mas).
  const double years = 26.0;
  for (const char* name : {"Sirius", "Arcturus", "Procyon", "Vega", "Polaris", "Canopus"}) {
    SCOPED_TRACE(name);
    const CatalogStar& s = named(name);
    const Eigen::Vector3d r = catalog_direction_at_epoch(s, kJ2000JulianDate + years * kJulianYear);
    const double ra = s.ra_rad + s.pm_ra_cosdec_rad_per_yr / std::cos(s.dec_rad) * years;
    const double dec = s.dec_rad + s.pm_dec_rad_per_yr * years;
    EXPECT_NEAR(r.norm(), 1.0, 1e-15);
    EXPECT_LT(angle(r, radec(ra, dec)), 0.01 * kArcsec);
  }
  // Sirius's 26-year displacement, explicitly: √(546.0² + 1223.1²) mas/yr × 26 yr = 34.825″.
  EXPECT_NEAR(angle(catalog_direction_at_epoch(named("Sirius"), kJ2000JulianDate + 26 * kJulianYear),
                    named("Sirius").r_I) / kArcsec,
              std::hypot(546.0, 1223.1) * 26 / 1000, 0.005);
}

TEST_F(RealCatalog, ProperMotionFollowsTheGreatCircleOfTheTangentVelocity) {
  // With zero radial velocity the star moves uniformly in a straight line perpendicular to r0,
  // so r(t) ∝ r0 + t·(μα* ê + μδ n̂), ê = east, n̂ = north. This also holds for α Cen A, whose
  // 96″ in 26 years make the RA/Dec-linear form above wrong by 0.04″ (½ (μα* t)² tan δ).
  testing::Rng rng(17);
  for (const char* name : {"Rigel Kentaurus", "alp2Cen", "Arcturus", "Sirius", "Polaris", "Procyon"}) {
    SCOPED_TRACE(name);
    const CatalogStar& s = named(name);
    const Eigen::Vector3d east(-std::sin(s.ra_rad), std::cos(s.ra_rad), 0.0);
    const Eigen::Vector3d north = s.r_I.cross(east);
    for (int k = 0; k < 50; ++k) {
      const double years = rng.uniform(-100, 100);
      const Eigen::Vector3d expected =
          (s.r_I + years * (s.pm_ra_cosdec_rad_per_yr * east + s.pm_dec_rad_per_yr * north)).normalized();
      const Eigen::Vector3d r = catalog_direction_at_epoch(s, kJ2000JulianDate + years * kJulianYear);
      ASSERT_LT(angle(r, expected), 1e-4 * kArcsec) << years << " years";
    }
  }
}

TEST_F(RealCatalog, AtTheCatalogEpochNothingMoves) {
  for (const char* name : {"Sirius", "Polaris", "Rigel Kentaurus"}) {
    const CatalogStar& s = named(name);
    EXPECT_LT(angle(catalog_direction_at_epoch(s, kJ2000JulianDate), s.r_I), 1e-14);
    EXPECT_LT(angle(apparent_direction(s, kJ2000JulianDate, Eigen::Vector3d::Zero()), s.r_I), 1e-14);
  }
  // Zero parallax (1374 records) works: the star just moves on the sky.
  CatalogStar far = named("Sirius");
  far.parallax_rad = 0.0;
  const Eigen::Vector3d r = catalog_direction_at_epoch(far, kJ2000JulianDate + 10 * kJulianYear);
  EXPECT_NEAR(angle(r, far.r_I), std::hypot(546.0, 1223.1) * 10 * kMas, 1e-3 * kArcsec);
  EXPECT_THROW(catalog_direction_at_epoch(far, std::nan("")), std::invalid_argument);
}

TEST(CatalogAstrometry, AberrationPerpendicularIsVOverCAndZeroAlongVelocity) {
  const double v = 7500.0;  // spacecraft orbital speed
  const double beta = v / kC;
  EXPECT_NEAR(beta / kArcsec, 5.16, 0.005);
  testing::Rng rng(5);
  for (int trial = 0; trial < testing::kRandomTrials; ++trial) {
    const Eigen::Vector3d vhat = rng.unit_vector();
    const Eigen::Vector3d perp = vhat.cross(rng.unit_vector()).normalized();
    const Eigen::Vector3d app = apply_aberration(perp, v * vhat);
    // Exactly: cos θ' = β for θ = 90°, so the shift is asin β = β + β³/6 (β³ ~ 1e-14).
    ASSERT_NEAR(angle(app, perp), beta, 1e-12);
    ASSERT_GT((app - perp).dot(vhat), 0.0);  // towards the velocity
    ASSERT_LT(angle(apply_aberration(vhat, v * vhat), vhat), 1e-15);
    ASSERT_LT(angle(apply_aberration(-vhat, v * vhat), -vhat), 1e-15);
  }
}

TEST(CatalogAstrometry, AberrationMatchesTheRelativisticAndFirstOrderFormulas) {
  // Earth's orbital velocity plus a LEO spacecraft: |v| up to ≈ 37.5 km/s.
  testing::Rng rng(11);
  for (int trial = 0; trial < testing::kRandomTrials; ++trial) {
    const Eigen::Vector3d u = rng.unit_vector();
    const Eigen::Vector3d vel = rng.unit_vector() * 29780.0 + rng.unit_vector() * 7500.0;
    const Eigen::Vector3d b = vel / kC;
    const Eigen::Vector3d app = apply_aberration(u, vel);
    ASSERT_NEAR(app.norm(), 1.0, 1e-15);
    // Special relativity, in the plane of u and v: cos θ' = (cos θ + β) / (1 + β cos θ).
    const double beta = b.norm();
    const Eigen::Vector3d bhat = b / beta;
    const double cos_t = u.dot(bhat);
    const double cos_t_app = (cos_t + beta) / (1 + beta * cos_t);
    const double theta_app = std::acos(cos_t_app);
    ASSERT_NEAR(angle(app, bhat), theta_app, 1e-11) << "trial " << trial;  // eraAb's 2e-8·β solar term
    ASSERT_LT(std::abs(app.dot(u.cross(bhat))), 1e-15);                    // stays in the plane
    // First order (Bradley): Δu = β − (u·β) u, good to O(β²) ≈ 1.6e-8 rad.
    const Eigen::Vector3d first = (u + b - u.dot(b) * u).normalized();
    ASSERT_LT(angle(app, first), 2 * beta * beta);
  }
  EXPECT_THROW(apply_aberration(Eigen::Vector3d::UnitX(), Eigen::Vector3d(kC, 0, 0)), std::invalid_argument);
  EXPECT_THROW(apply_aberration(Eigen::Vector3d(2, 0, 0), Eigen::Vector3d::Zero()), std::invalid_argument);
  EXPECT_THROW(apply_aberration(Eigen::Vector3d::UnitX(), Eigen::Vector3d(std::nan(""), 0, 0)),
               std::invalid_argument);
}

TEST(CatalogAstrometry, ParallaxShiftForAnObserverOneAuAway) {
  constexpr double kAu = 149597870700.0;
  const double plx = 742.1 * kMas;  // α Cen A in the file
  testing::Rng rng(3);
  for (int trial = 0; trial < testing::kRandomTrials; ++trial) {
    const Eigen::Vector3d r = rng.unit_vector();
    const Eigen::Vector3d d = r.cross(rng.unit_vector()).normalized();
    const Eigen::Vector3d seen = apply_parallax(r, plx, kAu * d);
    // Seen from 1 au off the line of sight the star moves by atan(ϖ) away from the displacement.
    ASSERT_NEAR(angle(seen, r), std::atan(plx), 1e-15);
    ASSERT_LT((seen - r).dot(d), 0.0);
    // Displacement along the line of sight changes nothing.
    ASSERT_LT(angle(apply_parallax(r, plx, kAu * r), r), 1e-15);
  }
  EXPECT_EQ(apply_parallax(Eigen::Vector3d::UnitY(), 0.0, Eigen::Vector3d(kAu, 0, 0)), Eigen::Vector3d::UnitY());
  EXPECT_THROW(apply_parallax(Eigen::Vector3d::UnitY(), -1e-9, Eigen::Vector3d::Zero()), std::invalid_argument);
}

}  // namespace
}  // namespace hamilton::sky
