// hamilton — star catalog: parser, cube-map index, astrometry through ERFA.
#include <hamilton/sky/catalog.hpp>
#include <hamilton/core/input_error.hpp>

#include <Eigen/Geometry>
#include <erfa.h>
#include <erfam.h>
#include <fast_float/fast_float.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <numbers>
#include <stdexcept>
#include <system_error>

#ifndef HAMILTON_DEFAULT_CATALOG
#error "HAMILTON_DEFAULT_CATALOG must be defined by the build (see sky/CMakeLists.txt)"
#endif

namespace hamilton::sky {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kMasToRad = kPi / (180.0 * 3600.0 * 1000.0);

// ---- record parser ------------------------------------------------------------------------------

class RecordParser {
 public:
  RecordParser(std::string_view line, const std::string& source, std::size_t line_number)
      : line_(line), source_(source), line_number_(line_number) {}

  [[noreturn]] void fail(const std::string& message) const { throw InputError(source_, line_number_, message); }

  static std::string col(std::size_t begin, std::size_t end) {
    return "columns " + std::to_string(begin + 1) + "-" + std::to_string(end);
  }

  void expect(std::size_t pos, char c, const char* what) const {
    if (pos >= line_.size()) {
      fail(std::string(what) + ": the record ends at column " + std::to_string(line_.size()) + ", expected '" + c +
           "' at column " + std::to_string(pos + 1));
    }
    if (line_[pos] != c) {
      fail(std::string(what) + ": expected '" + c + "' at column " + std::to_string(pos + 1));
    }
  }

  int digits(std::size_t begin, std::size_t n, const char* what) const {
    int v = 0;
    for (std::size_t i = begin; i < begin + n; ++i) {
      const char c = line_[i];
      if (c < '0' || c > '9') fail(std::string(what) + " (" + col(begin, begin + n) + "): expected digits");
      v = v * 10 + (c - '0');
    }
    return v;
  }

  // A fixed-width unsigned decimal "d…d.d…d" at [begin, begin+n) with the point at begin+dot.
  // The shape is checked character by character first, so fast_float only ever sees digits and
  // one point (no "nan", "inf", exponents or signs can reach it).
  double fixed_decimal(std::size_t begin, std::size_t n, std::size_t dot, const char* what) const {
    for (std::size_t i = 0; i < n; ++i) {
      const char c = line_[begin + i];
      const bool ok = (i == dot) ? c == '.' : (c >= '0' && c <= '9');
      if (!ok) {
        fail(std::string(what) + " (" + col(begin, begin + n) + "): malformed number '" +
             std::string(line_.substr(begin, n)) + "'");
      }
    }
    return to_double(begin, n, what);
  }

  // A field whose first character is a mandatory sign ('+' or '-').
  double signed_decimal(std::size_t begin, std::size_t n, std::size_t dot, const char* what) const {
    const char s = line_[begin];
    if (s != '+' && s != '-') fail(std::string(what) + " (" + col(begin, begin + n) + "): expected a sign");
    const double v = fixed_decimal(begin + 1, n - 1, dot - 1, what);
    return s == '-' ? -v : v;
  }

  // A field "dd.dd" that may instead start with '-' ("-d.dd"), as the magnitudes are printed.
  double minus_or_digit_decimal(std::size_t begin, std::size_t n, std::size_t dot, const char* what) const {
    if (line_[begin] == '-') return -fixed_decimal(begin + 1, n - 1, dot - 1, what);
    return fixed_decimal(begin, n, dot, what);
  }

  // Right-aligned unsigned decimal with two decimals after leading blanks, e.g. "   2.07".
  double right_aligned_decimal(std::size_t begin, std::size_t n, const char* what) const {
    std::size_t first = begin;
    while (first < begin + n && line_[first] == ' ') ++first;
    const std::size_t len = begin + n - first;
    if (len < 4) fail(std::string(what) + " (" + col(begin, begin + n) + "): malformed number");
    return fixed_decimal(first, len, len - 3, what);
  }

  bool blank(std::size_t begin, std::size_t end) const {
    for (std::size_t i = begin; i < end; ++i) {
      if (line_[i] != ' ') return false;
    }
    return true;
  }

  std::string trimmed(std::size_t begin, std::size_t end) const {
    while (begin < end && line_[begin] == ' ') ++begin;
    while (end > begin && line_[end - 1] == ' ') --end;
    return std::string(line_.substr(begin, end - begin));
  }

 private:
  double to_double(std::size_t begin, std::size_t n, const char* what) const {
    double v = 0.0;
    const char* first = line_.data() + begin;
    const auto r = fast_float::from_chars(first, first + n, v);
    if (r.ec != std::errc() || r.ptr != first + n || !std::isfinite(v)) {
      fail(std::string(what) + " (" + col(begin, begin + n) + "): malformed number");
    }
    return v;
  }

  std::string_view line_;
  const std::string& source_;
  std::size_t line_number_;
};

// Identical arithmetic for the indexed query and the reference scan, so both select the same set.
inline double dot3(double x, double y, double z, const Eigen::Vector3d& q) { return x * q[0] + y * q[1] + z * q[2]; }

// Accurate angle between two unit vectors (acos loses half the digits near 0).
double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

// ---- cube map ------------------------------------------------------------------------------------

constexpr int kCellsPerSide = 32;  // fine cells per face edge
constexpr int kBlockSide = 4;      // fine cells per block edge
constexpr int kBlocksPerSide = kCellsPerSide / kBlockSide;
constexpr int kCellsPerBlock = kBlockSide * kBlockSide;
constexpr int kBlocks = 6 * kBlocksPerSide * kBlocksPerSide;
constexpr int kCells = kBlocks * kCellsPerBlock;
// Added to every cap radius: covers the rounding of the cos-based star test and of the cap test.
constexpr double kCapMarginRad = 1e-6;

struct FaceCoords {
  int face;
  double s, t;  // equal-angle coordinates in [-1, 1]
};

FaceCoords face_coords(const Eigen::Vector3d& r) {
  const double ax = std::abs(r[0]), ay = std::abs(r[1]), az = std::abs(r[2]);
  int axis;
  double major, a, b;
  if (ax >= ay && ax >= az) {
    axis = 0, major = r[0], a = r[1], b = r[2];
  } else if (ay >= az) {
    axis = 1, major = r[1], a = r[2], b = r[0];
  } else {
    axis = 2, major = r[2], a = r[0], b = r[1];
  }
  const double m = std::abs(major);
  // atan makes cells of nearly equal angular size (the gnomonic tan-plane cells are 2× smaller
  // at face centres than at corners).
  return {2 * axis + (major < 0 ? 1 : 0), std::atan(a / m) * (4.0 / kPi), std::atan(b / m) * (4.0 / kPi)};
}

Eigen::Vector3d face_point(int face, double s, double t) {
  const int axis = face / 2;
  const double sign = (face % 2 == 0) ? 1.0 : -1.0;
  const double a = std::tan(s * kPi / 4.0), b = std::tan(t * kPi / 4.0);
  Eigen::Vector3d r;
  r[axis] = sign;
  r[(axis + 1) % 3] = a;
  r[(axis + 2) % 3] = b;
  return r.normalized();
}

int grid_index(double s) {
  const int i = static_cast<int>(std::floor((s + 1.0) * 0.5 * kCellsPerSide));
  return std::clamp(i, 0, kCellsPerSide - 1);
}

// Cells are numbered block by block so that each block owns a contiguous range of cells.
int cell_of(const Eigen::Vector3d& r) {
  const FaceCoords fc = face_coords(r);
  const int i = grid_index(fc.s), j = grid_index(fc.t);
  const int block = (fc.face * kBlocksPerSide + i / kBlockSide) * kBlocksPerSide + j / kBlockSide;
  return block * kCellsPerBlock + (i % kBlockSide) * kBlockSide + (j % kBlockSide);
}

void validate(const ConeQuery& q) {
  if (!q.center_I.allFinite() || q.center_I.norm() == 0.0) {
    throw std::invalid_argument("cone query: centre must be a finite non-zero vector");
  }
  if (!std::isfinite(q.half_angle_rad) || q.half_angle_rad < 0.0 || q.half_angle_rad > kPi) {
    throw std::invalid_argument("cone query: half angle must be in [0, pi] rad");
  }
  if (!std::isfinite(q.max_magnitude)) throw std::invalid_argument("cone query: magnitude limit must be finite");
}

// The reference scan sorts (magnitude, index) pairs: deliberately a different route to the order
// than the indexed query's brightness ranks, so the equality tests check both.
struct Hit {
  double v_mag;
  std::uint32_t star;
};
struct Brighter {  // a function object, so std::sort inlines the comparison
  bool operator()(const Hit& a, const Hit& b) const {
    return a.v_mag < b.v_mag || (a.v_mag == b.v_mag && a.star < b.star);
  }
};

// Per-thread scratch so repeated queries do not allocate.
std::vector<Hit>& scratch_hits() {
  thread_local std::vector<Hit> hits;
  hits.clear();
  return hits;
}
std::vector<std::uint32_t>& scratch_ranks() {
  thread_local std::vector<std::uint32_t> ranks;
  ranks.clear();
  return ranks;
}

void sort_and_trim(std::vector<Hit>& hits, const ConeQuery& q, std::vector<std::size_t>& out) {
  std::size_t n = hits.size();
  if (q.max_count && *q.max_count < n) {
    n = *q.max_count;
    std::partial_sort(hits.begin(), hits.begin() + static_cast<std::ptrdiff_t>(n), hits.end(), Brighter{});
  } else {
    std::sort(hits.begin(), hits.end(), Brighter{});
  }
  out.resize(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = hits[i].star;
}

std::string read_file(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw InputError(path.string(), 0,
                     "star catalog not found (looked at this path; set HAMILTON_CATALOG or pass a path, "
                     "or run scripts/setup.sh, which fetches it)");
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string(), 0, "cannot open star catalog for reading");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(path.string(), 0, "error while reading star catalog");
  return text;
}

void check_unit(const Eigen::Vector3d& r, const char* who) {
  if (!r.allFinite() || std::abs(r.norm() - 1.0) > 1e-9) {
    throw std::invalid_argument(std::string(who) + ": direction must be a finite unit vector");
  }
}

}  // namespace

// ---- parsing -------------------------------------------------------------------------------------

CatalogStar parse_catalog_record(std::string_view line, std::uint32_t id, const std::string& source,
                                 std::size_t line_number) {
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  RecordParser p(line, source, line_number);
  for (std::size_t i = 0; i < line.size(); ++i) {
    const auto c = static_cast<unsigned char>(line[i]);
    if (c < 0x20 || c == 0x7f) p.fail("control character at column " + std::to_string(i + 1));
  }
  if (line.size() < 60) {
    p.fail("record too short (" + std::to_string(line.size()) + " characters; a star record has at least 60)");
  }

  CatalogStar s;
  s.id = id;

  const int ra_h = p.digits(0, 2, "RA hours");
  const int ra_m = p.digits(2, 2, "RA minutes");
  const double ra_s = p.fixed_decimal(4, 5, 2, "RA seconds");
  if (ra_h > 23) p.fail("RA hours (columns 1-2) must be 0-23");
  if (ra_m > 59) p.fail("RA minutes (columns 3-4) must be 0-59");
  if (ra_s > 60.0) p.fail("RA seconds (columns 5-9) must be at most 60");
  p.expect(9, ' ', "separator after RA");

  const char dec_sign = line[10];
  if (dec_sign != '+' && dec_sign != '-') p.fail("Dec (column 11): expected a sign");
  const int dec_d = p.digits(11, 2, "Dec degrees");
  const int dec_m = p.digits(13, 2, "Dec arcminutes");
  const double dec_s = p.fixed_decimal(15, 4, 2, "Dec arcseconds");
  if (dec_m > 59) p.fail("Dec arcminutes (columns 14-15) must be 0-59");
  if (dec_s > 60.0) p.fail("Dec arcseconds (columns 16-19) must be at most 60");
  const double dec_deg = dec_d + dec_m / 60.0 + dec_s / 3600.0;
  if (dec_deg >= 90.0) p.fail("Dec (columns 11-19) must be below 90 degrees (RA is undefined at the pole)");
  p.expect(19, ' ', "separator after Dec");

  const double pm_ra_mas = p.signed_decimal(20, 9, 7, "pmRA");
  const double pm_dec_mas = p.signed_decimal(29, 9, 7, "pmDec");
  const double plx_mas = p.fixed_decimal(38, 7, 5, "parallax");
  p.expect(45, ' ', "separator after parallax");
  s.v_mag = p.minus_or_digit_decimal(46, 5, 2, "V magnitude");
  s.b_v = p.minus_or_digit_decimal(51, 5, 2, "B-V");
  s.spectral_type = p.trimmed(56, 58);
  p.expect(58, ' ', "separator after spectral type");
  if (line[59] != '0' && line[59] != '1') p.fail("multiplicity flag (column 60): expected 0 or 1");
  s.multiple = line[59] == '1';

  if (line.size() > 60) {
    if (line.size() < 72) p.fail("variability fields (columns 61-72) truncated");
    if (!p.blank(60, 72)) {
      p.expect(60, ' ', "separator before variability amplitude");
      StarVariability v;
      v.amplitude_mag = p.fixed_decimal(61, 4, 1, "variability amplitude");
      v.period_days = p.right_aligned_decimal(65, 7, "variability period");
      s.variability = v;
    } else if (line.size() == 72) {
      p.fail("trailing blanks after the multiplicity flag without names");
    }
  }
  if (line.size() > 72) {
    p.expect(72, ',', "name list");
    p.expect(73, ' ', "name list");
    if (line.size() < 81) p.fail("genitive name (columns 75-81) truncated");
    s.genitive = p.trimmed(74, 81);
    if (line.size() > 81) {
      p.expect(81, ',', "long name");
      p.expect(82, ' ', "long name");
      if (line.size() == 83) p.fail("long name (column 84 on) is empty");
      s.name = std::string(line.substr(83));
      if (s.name.front() == ' ' || s.name.back() == ' ') p.fail("long name (column 84 on) has surrounding blanks");
      if (s.name.find(',') != std::string::npos) p.fail("long name (column 84 on) contains a comma");
    } else if (s.genitive.empty()) {
      p.fail("name list (column 73 on) has neither a genitive nor a long name");
    }
  }

  double ra = (ra_h + ra_m / 60.0 + ra_s / 3600.0) * (kPi / 12.0);
  if (ra >= 2.0 * kPi) ra -= 2.0 * kPi;  // 23h59m60.00s, a rounding artefact, is 0h
  s.ra_rad = ra;
  s.dec_rad = (dec_sign == '-' ? -dec_deg : dec_deg) * (kPi / 180.0);
  s.pm_ra_cosdec_rad_per_yr = pm_ra_mas * kMasToRad;
  s.pm_dec_rad_per_yr = pm_dec_mas * kMasToRad;
  s.parallax_rad = plx_mas * kMasToRad;
  const double cd = std::cos(s.dec_rad);
  s.r_I = Eigen::Vector3d(cd * std::cos(s.ra_rad), cd * std::sin(s.ra_rad), std::sin(s.dec_rad));
  return s;
}

// ---- Catalog -------------------------------------------------------------------------------------

std::filesystem::path Catalog::default_path() {
  if (const char* env = std::getenv("HAMILTON_CATALOG"); env != nullptr && *env != '\0') return env;
  return HAMILTON_DEFAULT_CATALOG;
}

Catalog Catalog::load() {
  const std::filesystem::path path = default_path();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    const char* env = std::getenv("HAMILTON_CATALOG");
    const std::string where = (env != nullptr && *env != '\0') ? "$HAMILTON_CATALOG" : "the built-in default path";
    throw InputError(path.string(), 0,
                     "star catalog not found (looked at " + where +
                         "); run scripts/setup.sh, which fetches it, or set HAMILTON_CATALOG to its location");
  }
  return load(path);
}

Catalog Catalog::load(const std::filesystem::path& path) { return parse(read_file(path), path.string()); }

Catalog Catalog::parse(std::istream& in, const std::string& source) {
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) throw InputError(source, 0, "error while reading star catalog");
  return parse(text, source);
}

Catalog Catalog::parse(std::string_view text, const std::string& source) {
  std::vector<CatalogStar> stars;
  stars.reserve(text.size() / 62 + 1);
  std::size_t line_number = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_number;
    if (!line.empty() && line.front() == '#') continue;
    if (line.empty() || line == "\r") throw InputError(source, line_number, "empty line");
    if (stars.size() >= std::numeric_limits<std::uint32_t>::max()) {
      throw InputError(source, line_number, "too many records");
    }
    stars.push_back(parse_catalog_record(line, static_cast<std::uint32_t>(stars.size() + 1), source, line_number));
  }
  if (stars.empty()) throw InputError(source, 0, "star catalog contains no star records");
  return Catalog(std::move(stars));
}

Catalog::Catalog(std::vector<CatalogStar> stars) : stars_(std::move(stars)) {
  if (stars_.size() >= std::numeric_limits<std::uint32_t>::max()) {
    throw std::invalid_argument("Catalog: too many stars");
  }
  for (const CatalogStar& s : stars_) {
    check_unit(s.r_I, "Catalog");
    if (!std::isfinite(s.v_mag)) throw std::invalid_argument("Catalog: magnitudes must be finite");
  }
  build_index();
}

void Catalog::build_index() {
  std::vector<int> cell(stars_.size());
  std::vector<std::uint32_t> count(kCells + 1, 0);
  for (std::size_t k = 0; k < stars_.size(); ++k) {
    cell[k] = cell_of(stars_[k].r_I);
    ++count[static_cast<std::size_t>(cell[k]) + 1];
  }
  cell_begin_.assign(kCells + 1, 0);
  for (int c = 0; c < kCells; ++c) cell_begin_[c + 1] = cell_begin_[c] + count[c + 1];

  rank_to_star_.resize(stars_.size());
  for (std::size_t k = 0; k < stars_.size(); ++k) rank_to_star_[k] = static_cast<std::uint32_t>(k);
  std::sort(rank_to_star_.begin(), rank_to_star_.end(), [this](std::uint32_t a, std::uint32_t b) {
    return stars_[a].v_mag < stars_[b].v_mag || (stars_[a].v_mag == stars_[b].v_mag && a < b);
  });
  std::vector<std::uint32_t> rank(stars_.size());
  for (std::size_t r = 0; r < rank_to_star_.size(); ++r) rank[rank_to_star_[r]] = static_cast<std::uint32_t>(r);

  entries_.resize(stars_.size());
  std::vector<std::uint32_t> fill(cell_begin_.begin(), cell_begin_.end() - 1);
  for (std::size_t k = 0; k < stars_.size(); ++k) {
    const Eigen::Vector3d& r = stars_[k].r_I;
    entries_[fill[cell[k]]++] = Entry{r[0], r[1], r[2], stars_[k].v_mag, rank[k]};
  }
  for (int c = 0; c < kCells; ++c) {
    std::sort(entries_.begin() + cell_begin_[c], entries_.begin() + cell_begin_[c + 1],
              [](const Entry& a, const Entry& b) { return a.rank < b.rank; });
  }

  // Caps: a geometric centre, and the radius measured on the stars actually present, so the
  // pruning is exact whatever the cell geometry.
  const auto make_cap = [this](const Eigen::Vector3d& centre, std::uint32_t begin, std::uint32_t end) {
    double r = 0.0;
    for (std::uint32_t e = begin; e < end; ++e) {
      r = std::max(r, angle_between(centre, Eigen::Vector3d(entries_[e].x, entries_[e].y, entries_[e].z)));
    }
    r = std::min(r + kCapMarginRad, kPi);
    return Cap{centre[0], centre[1], centre[2], r, std::cos(r), std::sin(r)};
  };
  cell_caps_.resize(kCells);
  block_caps_.resize(kBlocks);
  block_min_mag_.assign(kBlocks, std::numeric_limits<double>::infinity());
  const double cell_w = 2.0 / kCellsPerSide;
  for (int face = 0; face < 6; ++face) {
    for (int bi = 0; bi < kBlocksPerSide; ++bi) {
      for (int bj = 0; bj < kBlocksPerSide; ++bj) {
        const int block = (face * kBlocksPerSide + bi) * kBlocksPerSide + bj;
        const double s0 = -1.0 + bi * kBlockSide * cell_w, t0 = -1.0 + bj * kBlockSide * cell_w;
        for (int ci = 0; ci < kBlockSide; ++ci) {
          for (int cj = 0; cj < kBlockSide; ++cj) {
            const int c = block * kCellsPerBlock + ci * kBlockSide + cj;
            const Eigen::Vector3d centre =
                face_point(face, s0 + (ci + 0.5) * cell_w, t0 + (cj + 0.5) * cell_w);
            cell_caps_[c] = make_cap(centre, cell_begin_[c], cell_begin_[c + 1]);
          }
        }
        const double half = kBlockSide * cell_w * 0.5;
        const std::uint32_t b0 = cell_begin_[block * kCellsPerBlock];
        const std::uint32_t b1 = cell_begin_[(block + 1) * kCellsPerBlock];
        block_caps_[block] = make_cap(face_point(face, s0 + half, t0 + half), b0, b1);
        for (std::uint32_t e = b0; e < b1; ++e) block_min_mag_[block] = std::min(block_min_mag_[block], entries_[e].v_mag);
      }
    }
  }
}

std::vector<std::size_t> Catalog::query_cone(const ConeQuery& query) const {
  std::vector<std::size_t> out;
  query_cone(query, out);
  return out;
}

void Catalog::query_cone(const ConeQuery& query, std::vector<std::size_t>& out) const {
  validate(query);
  std::vector<std::uint32_t>& ranks = scratch_ranks();
  const Eigen::Vector3d q = query.center_I.normalized();
  const double h = query.half_angle_rad;
  const bool whole_sky = h >= kPi;
  const double cos_h = std::cos(h), sin_h = std::sin(h);
  const double limit = query.max_magnitude;
  // A cap of radius R around c can hold a star within h of q only if angle(q, c) <= h + R,
  // i.e. q·c >= cos(h + R) (always true when h + R >= π).
  const auto may_overlap = [&](const Cap& cap) {
    if (whole_sky || h + cap.r >= kPi) return true;
    return dot3(cap.x, cap.y, cap.z, q) >= cos_h * cap.cos_r - sin_h * cap.sin_r;
  };
  for (int block = 0; block < kBlocks; ++block) {
    if (block_min_mag_[block] > limit || !may_overlap(block_caps_[block])) continue;
    for (int c = block * kCellsPerBlock; c < (block + 1) * kCellsPerBlock; ++c) {
      const std::uint32_t begin = cell_begin_[c], end = cell_begin_[c + 1];
      if (begin == end || entries_[begin].v_mag > limit || !may_overlap(cell_caps_[c])) continue;
      for (std::uint32_t e = begin; e < end && entries_[e].v_mag <= limit; ++e) {
        const Entry& en = entries_[e];
        if (whole_sky || dot3(en.x, en.y, en.z, q) >= cos_h) ranks.push_back(en.rank);
      }
    }
  }
  // Brightness ranks are unique integers: sorting them orders the result by (v_mag, index).
  std::size_t n = ranks.size();
  if (query.max_count && *query.max_count < n) {
    n = *query.max_count;
    std::partial_sort(ranks.begin(), ranks.begin() + static_cast<std::ptrdiff_t>(n), ranks.end());
  } else {
    std::sort(ranks.begin(), ranks.end());
  }
  out.resize(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = rank_to_star_[ranks[i]];
}

std::vector<std::size_t> Catalog::query_cone_linear(const ConeQuery& query) const {
  std::vector<std::size_t> out;
  query_cone_linear(query, out);
  return out;
}

void Catalog::query_cone_linear(const ConeQuery& query, std::vector<std::size_t>& out) const {
  validate(query);
  std::vector<Hit>& hits = scratch_hits();
  const Eigen::Vector3d q = query.center_I.normalized();
  const bool whole_sky = query.half_angle_rad >= kPi;
  const double cos_h = std::cos(query.half_angle_rad);
  for (std::size_t k = 0; k < stars_.size(); ++k) {
    const CatalogStar& s = stars_[k];
    if (s.v_mag <= query.max_magnitude && (whole_sky || dot3(s.r_I[0], s.r_I[1], s.r_I[2], q) >= cos_h)) {
      hits.push_back(Hit{s.v_mag, static_cast<std::uint32_t>(k)});
    }
  }
  sort_and_trim(hits, query, out);
}

// ---- astrometry ----------------------------------------------------------------------------------

Eigen::Vector3d catalog_direction_at_epoch(const CatalogStar& star, double jd_tt) {
  if (!std::isfinite(jd_tt)) throw std::invalid_argument("catalog_direction_at_epoch: epoch must be finite");
  const double cos_dec = std::cos(star.dec_rad);
  if (!(cos_dec > 0.0) || !std::isfinite(star.ra_rad) || !std::isfinite(star.pm_ra_cosdec_rad_per_yr) ||
      !std::isfinite(star.pm_dec_rad_per_yr) || !std::isfinite(star.parallax_rad) || star.parallax_rad < 0.0) {
    throw std::invalid_argument("catalog_direction_at_epoch: star has a non-finite field or lies at a pole");
  }
  // ERFA wants dα/dt, not μα* = cos δ · dα/dt, and the parallax in arcseconds.
  const double pm_ra_dadt = star.pm_ra_cosdec_rad_per_yr / cos_dec;
  const double px_arcsec = star.parallax_rad / ERFA_DAS2R;
  double ra2 = 0, dec2 = 0, pmr2 = 0, pmd2 = 0, px2 = 0, rv2 = 0;
  // Two-part dates keep the interval exact: (J2000, 0) → (J2000, jd − J2000).
  const int status = eraPmsafe(star.ra_rad, star.dec_rad, pm_ra_dadt, star.pm_dec_rad_per_yr, px_arcsec, 0.0,
                               ERFA_DJ00, 0.0, ERFA_DJ00, jd_tt - ERFA_DJ00, &ra2, &dec2, &pmr2, &pmd2, &px2, &rv2);
  // Status 1 (parallax raised to keep the velocity sane) and 2 (excessive velocity) are warnings
  // about the distance model, which affects the direction only at the µas level here.
  if (status < 0 || (status & 4) != 0) {
    throw std::domain_error("catalog_direction_at_epoch: ERFA eraPmsafe failed for star " + std::to_string(star.id));
  }
  double p[3];
  eraS2c(ra2, dec2, p);
  return Eigen::Vector3d(p[0], p[1], p[2]);
}

Eigen::Vector3d apply_parallax(const Eigen::Vector3d& r_I, double parallax_rad,
                               const Eigen::Vector3d& observer_position_I_m) {
  check_unit(r_I, "apply_parallax");
  if (!std::isfinite(parallax_rad) || parallax_rad < 0.0 || !observer_position_I_m.allFinite()) {
    throw std::invalid_argument("apply_parallax: parallax must be finite and >= 0, position finite");
  }
  // Star at distance au/ϖ along r_I (small-angle: ϖ < 4e-6 rad for every real star).
  return (r_I - (parallax_rad / ERFA_DAU) * observer_position_I_m).normalized();
}

Eigen::Vector3d apply_aberration(const Eigen::Vector3d& r_I, const Eigen::Vector3d& observer_velocity_I_mps) {
  check_unit(r_I, "apply_aberration");
  if (!observer_velocity_I_mps.allFinite()) throw std::invalid_argument("apply_aberration: velocity must be finite");
  const Eigen::Vector3d beta = observer_velocity_I_mps / ERFA_CMPS;
  const double b2 = beta.squaredNorm();
  if (!(b2 < 1.0)) throw std::invalid_argument("apply_aberration: speed must be below the speed of light");
  double pnat[3] = {r_I[0], r_I[1], r_I[2]};
  double v[3] = {beta[0], beta[1], beta[2]};
  double ppr[3];
  eraAb(pnat, v, 1.0, std::sqrt(1.0 - b2), ppr);
  return Eigen::Vector3d(ppr[0], ppr[1], ppr[2]);
}

Eigen::Vector3d apparent_direction(const CatalogStar& star, double jd_tt, const Eigen::Vector3d& observer_velocity_I_mps,
                                   const Eigen::Vector3d& observer_position_I_m) {
  const Eigen::Vector3d r_epoch = catalog_direction_at_epoch(star, jd_tt);
  const Eigen::Vector3d r_obs = apply_parallax(r_epoch, star.parallax_rad, observer_position_I_m);
  return apply_aberration(r_obs, observer_velocity_I_mps);
}

}  // namespace hamilton::sky
