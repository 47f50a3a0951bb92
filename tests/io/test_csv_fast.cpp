// The fast reading path of the sensor CSVs (csv::Reader::next_parsed, the readers' in-place
// parsing) and io::Prefetched:
//   * the values are those of an independent parse (a splitter written here and the C library's
//     strtod, which rounds correctly as fast_float does), bit for bit, on files with awkward but
//     valid content, read from a file (read()) and from a stream, over many read blocks;
//   * the fast path and the general path agree on everything, errors included: the same bytes read
//     through a stream that hands out a few bytes at a time (so that no record is ever whole in a
//     block and every record takes the general path, the previous implementation) give the same
//     values or the same message, on about a thousand randomly damaged files;
//   * Prefetched hands out exactly the reader's sequence, ends where it ends, rethrows its error
//     at the same item with the same message, and is destroyed cleanly at any point.
#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/io/prefetch.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <random>
#include <sstream>
#include <streambuf>
#include <string>
#include <unistd.h>
#include <vector>

namespace hamilton::io {
namespace {

namespace fs = std::filesystem;

std::uint64_t bits(double v) { return std::bit_cast<std::uint64_t>(v); }

class TempFile {
 public:
  explicit TempFile(const std::string& text) {
    static int counter = 0;
    path_ = fs::temp_directory_path() /
            ("hamilton-test-csv-fast-" + std::to_string(::getpid()) + "-" + std::to_string(counter++) + ".csv");
    std::ofstream out(path_, std::ios::binary);
    out << text;
  }
  ~TempFile() {
    std::error_code ec;
    fs::remove(path_, ec);
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

// A stream buffer over a text that hands out at most `step` bytes per read: the reader's blocks are
// then a few bytes long, no record is ever complete in one, and every record goes through the
// general path (next(), the previous implementation) instead of next_parsed().
class TrickleBuf final : public std::streambuf {
 public:
  TrickleBuf(std::string text, std::size_t step) : text_(std::move(text)), step_(step) {}

 protected:
  std::streamsize xsgetn(char* s, std::streamsize n) override {
    const std::size_t k = std::min({static_cast<std::size_t>(n), step_, text_.size() - pos_});
    std::copy_n(text_.data() + pos_, k, s);
    pos_ += k;
    return static_cast<std::streamsize>(k);
  }
  int_type underflow() override { return traits_type::eof(); }

 private:
  std::string text_;
  std::size_t step_;
  std::size_t pos_ = 0;
};

// ---- an independent parse ------------------------------------------------------------------------

// The records of a valid CSV text: lines split at '\n' (a '\r' before it dropped), fields at ','.
std::vector<std::vector<std::string>> split_records(const std::string& text) {
  std::vector<std::vector<std::string>> rows;
  std::size_t begin = 0;
  while (begin < text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(begin, end - begin);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::vector<std::string> fields;
    std::size_t b = 0;
    for (;;) {
      const std::size_t c = line.find(',', b);
      fields.push_back(line.substr(b, c == std::string::npos ? std::string::npos : c - b));
      if (c == std::string::npos) break;
      b = c + 1;
    }
    rows.push_back(fields);
    begin = end + 1;
  }
  rows.erase(rows.begin());  // the header
  return rows;
}

double ref_number(const std::string& field) {
  char* end = nullptr;
  const double v = std::strtod(field.c_str(), &end);
  EXPECT_EQ(end, field.c_str() + field.size()) << field;
  return v;
}

// ---- awkward valid content -------------------------------------------------------------------------

// A valid number close to `v` in one of many spellings (shortest, 17 and 25 significant digits,
// upper-case exponent, explicit '+' in the exponent, no leading digit, trailing zeros, -0...).
std::string spell(double v, std::mt19937_64& rng) {
  switch (rng() % 10) {
    case 0:
      return fmt::format("{}", v);
    case 1:
      return fmt::format("{:.16e}", v);
    case 2:
      return fmt::format("{:.24e}", v);
    case 3:
      return fmt::format("{:.17E}", v);
    case 4: {
      // 13 significant digits, upper-case exponent with its sign and leading zeros: "1.2E+0005".
      std::string s = fmt::format("{:.12e}", v);
      const std::size_t e = s.find('e');
      s[e] = 'E';
      return s.insert(e + 2, "00");
    }
    case 5:
      return fmt::format("{:.30f}", v);
    case 6: {
      std::string s = fmt::format("{:.20f}", v);
      if (s.rfind("0.", 0) == 0) s.erase(0, 1);  // ".123"
      if (s.rfind("-0.", 0) == 0) s.erase(1, 1);  // "-.123"
      return s;
    }
    case 7:
      return fmt::format("{}000000", fmt::format("{:.10f}", v));  // trailing zeros
    case 8:
      return v == 0.0 ? std::string("-0") : fmt::format("{}", v);
    default:
      return fmt::format("{:.40g}", v);  // up to 40 significant digits
  }
}

// A unit vector spelled with awkward numbers, |norm - 1| within the tolerance (occasionally near its
// edge, outside the fast path's margin, where the exact check decides).
std::string unit_fields(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d v(n(rng), n(rng), n(rng));
  if (rng() % 8 == 0) v[rng() % 3] = 0.0;
  v.normalize();
  if (rng() % 16 == 0) v *= 1.0 + (rng() % 2 ? 9e-7 : -9e-7);
  std::string s;
  for (int i = 0; i < 3; ++i) {
    if (i > 0) s += ',';
    s += v[i] == 0.0 && rng() % 2 ? std::string(rng() % 2 ? "-0" : "0e-5") : spell(v[i], rng);
  }
  return s;
}

std::string line_end(std::mt19937_64& rng, bool crlf) { return crlf && rng() % 2 ? "\r\n" : "\n"; }

std::string awkward_gyro(std::size_t rows, bool crlf, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::string text = "t,wx,wy,wz" + line_end(rng, crlf);
  double t = -5.0;
  for (std::size_t i = 0; i < rows; ++i) {
    t += 1e-3 * (1.0 + static_cast<double>(rng() % 1000));
    // Rates over many magnitudes, subnormals and zeros among them.
    double w[3];
    for (double& x : w) {
      switch (rng() % 6) {
        case 0:
          x = 0.0;
          break;
        case 1:
          x = u(rng) * 1e-310;
          break;
        case 2:
          x = u(rng) * 99.99;
          break;
        default:
          x = u(rng) * std::pow(10.0, -static_cast<double>(rng() % 12));
      }
    }
    std::string ts;
    // t spelled so that it parses back to itself (the reader checks t increasing on the parsed value).
    do ts = spell(t, rng);
    while (std::strtod(ts.c_str(), nullptr) != t);
    text += ts + ',' + spell(w[0], rng) + ',' + spell(w[1], rng) + ',' + spell(w[2], rng) + line_end(rng, crlf);
  }
  return text;
}

std::vector<StarTracker> three_trackers() {
  std::vector<StarTracker> t(3);
  t[0].id = "st1";
  t[0].sigma = 1e-5;
  t[0].attitude_sigma = Eigen::Vector3d(1e-5, 1e-5, 5e-5);
  t[1].id = "ST-2 (aft)";
  t[1].sigma = 2e-5;
  t[1].attitude_sigma = Eigen::Vector3d(2e-5, 2e-5, 8e-5);
  t[2].id = "\xc3\xa9toile";  // UTF-8
  t[2].sigma = 3e-5;
  t[2].attitude_sigma = Eigen::Vector3d(3e-5, 3e-5, 9e-5);
  return t;
}

// stars.csv with sigma and star_id in either order (or absent), exposures of 1-12 stars of the
// three trackers, several trackers at one t.
std::string awkward_stars(std::size_t exposures, bool crlf, int columns, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const auto trackers = three_trackers();
  std::string header = "t,tracker,bx,by,bz,rx,ry,rz";
  if (columns == 1) header += ",sigma,star_id";
  if (columns == 2) header += ",star_id,sigma";
  std::string text = header + line_end(rng, crlf);
  double t = 0.0;
  std::size_t k = 0;
  while (k < exposures) {
    t += 0.25 * static_cast<double>(1 + rng() % 8);
    std::vector<std::size_t> order = {0, 1, 2};
    std::shuffle(order.begin(), order.end(), rng);
    const std::size_t at_t = 1 + rng() % 3;
    for (std::size_t j = 0; j < at_t && k < exposures; ++j, ++k) {
      const std::size_t stars = 1 + rng() % 12;
      for (std::size_t s = 0; s < stars; ++s) {
        std::string row = fmt::format("{}", t) + ',' + trackers[order[j]].id + ',' + unit_fields(rng) + ',' +
                          unit_fields(rng);
        const std::string sigma = spell(1e-6 * static_cast<double>(1 + rng() % 90000), rng);
        const std::string id = rng() % 5 == 0 ? std::string() : "HIP " + std::to_string(rng() % 120000);
        if (columns == 1) row += ',' + sigma + ',' + id;
        if (columns == 2) row += ',' + id + ',' + sigma;
        text += row + line_end(rng, crlf);
      }
    }
  }
  return text;
}

std::string awkward_attitudes(std::size_t rows, bool crlf, bool sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const auto trackers = three_trackers();
  std::string text = std::string("t,tracker,qx,qy,qz,qw") + (sigma ? ",sigma_z,sigma_x,sigma_y" : "") + line_end(rng, crlf);
  std::normal_distribution<double> n(0.0, 1.0);
  double t = 0.0;
  std::size_t k = 0;
  while (k < rows) {
    t += 0.5;
    for (std::size_t j = 0; j < 3 && k < rows; ++j, ++k) {
      if (rng() % 3 == 0) continue;
      Eigen::Vector4d q(n(rng), n(rng), n(rng), n(rng));
      q.normalize();
      std::string row = fmt::format("{}", t) + ',' + trackers[j].id;
      for (int i = 0; i < 4; ++i) row += ',' + spell(q[i], rng);
      if (sigma) {
        for (int i = 0; i < 3; ++i) row += ',' + spell(1e-6 * static_cast<double>(1 + rng() % 90000), rng);
      }
      text += row + line_end(rng, crlf);
    }
  }
  return text;
}

// ---- reading a whole file ---------------------------------------------------------------------------

template <class Reader, class Item>
std::vector<Item> read_all(Reader& r) {
  std::vector<Item> out;
  Item item;
  while (r.next(item)) out.push_back(item);
  return out;
}

// The items of `text`, or the error message, read from a stream that hands out `step` bytes at a
// time (0: the whole text at once).
template <class Reader, class Item>
std::string outcome(const std::string& text, std::size_t step, const std::function<std::string(const Item&)>& show,
                    const std::vector<StarTracker>* trackers = nullptr) {
  TrickleBuf buf(text, step == 0 ? text.size() + 1 : step);
  std::istream in(&buf);
  std::string result;
  try {
    std::unique_ptr<Reader> r;
    if constexpr (std::is_same_v<Reader, GyroReader>) {
      r = std::make_unique<Reader>(in, "f.csv");
    } else {
      r = std::make_unique<Reader>(in, "f.csv", *trackers);
    }
    Item item;
    while (r->next(item)) result += show(item) + '@' + std::to_string(r->line()) + '\n';
  } catch (const InputError& e) {
    result += std::string("error: ") + e.what();
  }
  return result;
}

std::string show_gyro(const GyroSample& s) {
  return fmt::format("{:x} {:x} {:x} {:x}", bits(s.t), bits(s.omega_G.x()), bits(s.omega_G.y()), bits(s.omega_G.z()));
}

std::string show_exposure(const StarExposure& e) {
  std::string s = fmt::format("{:x} {}:", bits(e.t), e.tracker);
  for (const StarObservation& o : e.stars) {
    s += fmt::format(" {:x},{:x},{:x},{:x},{:x},{:x},{:x},'{}'", bits(o.b_S.x()), bits(o.b_S.y()), bits(o.b_S.z()),
                     bits(o.r_I.x()), bits(o.r_I.y()), bits(o.r_I.z()), bits(o.sigma), o.star_id);
  }
  return s;
}

std::string show_attitude(const TrackerAttitude& a) {
  std::string s = fmt::format("{:x} {}:", bits(a.t), a.tracker);
  for (int i = 0; i < 4; ++i) s += fmt::format(" {:x}", bits(a.q_I_S.xyzw()[i]));
  for (int i = 0; i < 9; ++i) s += fmt::format(" {:x}", bits(a.cov_S(i / 3, i % 3)));
  return s;
}

// =================================================================================================
// Values: bit-identical to strtod on the same fields
// =================================================================================================

TEST(CsvFastPath, GyroValuesAreThoseOfStrtod) {
  for (const bool crlf : {false, true}) {
    // ~0.5 MB: two read blocks, so records straddle a block end.
    const std::string text = awkward_gyro(6000, crlf, crlf ? 2 : 1);
    ASSERT_GT(text.size(), csv::kReadBlock);
    const auto rows = split_records(text);
    const TempFile file(text);
    GyroReader from_file(file.path());
    const auto got = read_all<GyroReader, GyroSample>(from_file);
    std::istringstream in(text);
    GyroReader from_stream(in, "g.csv");
    const auto got_stream = read_all<GyroReader, GyroSample>(from_stream);
    ASSERT_EQ(got.size(), rows.size());
    ASSERT_EQ(got_stream.size(), rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i) {
      ASSERT_EQ(bits(got[i].t), bits(ref_number(rows[i][0]))) << "row " << i << ": " << rows[i][0];
      for (int c = 0; c < 3; ++c) {
        ASSERT_EQ(bits(got[i].omega_G[c]), bits(ref_number(rows[i][1 + c]))) << "row " << i << ": " << rows[i][1 + c];
        ASSERT_EQ(bits(got_stream[i].omega_G[c]), bits(got[i].omega_G[c]));
      }
    }
  }
}

TEST(CsvFastPath, StarValuesAreThoseOfStrtod) {
  const auto trackers = three_trackers();
  for (int columns = 0; columns < 3; ++columns) {
    const bool crlf = columns == 1;
    const std::string text = awkward_stars(600, crlf, columns, 10 + columns);
    ASSERT_GT(text.size(), csv::kReadBlock);
    const auto rows = split_records(text);
    const TempFile file(text);
    StarReader r(file.path(), trackers);
    const auto got = read_all<StarReader, StarExposure>(r);
    std::size_t row = 0;
    for (const StarExposure& e : got) {
      for (const StarObservation& o : e.stars) {
        ASSERT_LT(row, rows.size());
        const auto& f = rows[row++];
        ASSERT_EQ(bits(e.t), bits(ref_number(f[0])));
        ASSERT_EQ(trackers[e.tracker].id, f[1]);
        for (int c = 0; c < 3; ++c) {
          ASSERT_EQ(bits(o.b_S[c]), bits(ref_number(f[2 + c]))) << f[2 + c];
          ASSERT_EQ(bits(o.r_I[c]), bits(ref_number(f[5 + c]))) << f[5 + c];
        }
        const std::string sigma = columns == 1 ? f[8] : columns == 2 ? f[9] : "";
        const std::string id = columns == 1 ? f[9] : columns == 2 ? f[8] : "";
        ASSERT_EQ(bits(o.sigma), bits(columns == 0 ? trackers[e.tracker].sigma : ref_number(sigma)));
        ASSERT_EQ(o.star_id, id);
      }
    }
    EXPECT_EQ(row, rows.size());
    EXPECT_EQ(got.size(), 600u);
  }
}

TEST(CsvFastPath, TrackerAttitudeValuesAreThoseOfStrtod) {
  const auto trackers = three_trackers();
  for (const bool sigma : {false, true}) {
    const std::string text = awkward_attitudes(3000, sigma, sigma, 20);
    const auto rows = split_records(text);
    const TempFile file(text);
    TrackerAttitudeReader r(file.path(), trackers);
    const auto got = read_all<TrackerAttitudeReader, TrackerAttitude>(r);
    ASSERT_EQ(got.size(), rows.size());
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const auto& f = rows[i];
      ASSERT_EQ(bits(got[i].t), bits(ref_number(f[0])));
      ASSERT_EQ(trackers[got[i].tracker].id, f[1]);
      for (int c = 0; c < 4; ++c) ASSERT_EQ(bits(got[i].q_I_S.xyzw()[c]), bits(ref_number(f[2 + c])));
      // Columns sigma_z,sigma_x,sigma_y; cov_S = diag(σ²).
      for (int c = 0; c < 3; ++c) {
        const double s = sigma ? ref_number(f[6 + (c + 1) % 3]) : trackers[got[i].tracker].attitude_sigma[c];
        ASSERT_EQ(bits(got[i].cov_S(c, c)), bits(s * s));
      }
    }
  }
}

// =================================================================================================
// The fast path against the general path, valid and damaged files
// =================================================================================================

// Damages a valid text in one of the ways a file goes wrong: a byte replaced, inserted or removed,
// a line duplicated or swapped with the next, a digit changed (which may move a time backwards or
// a vector off the unit sphere), the end cut off.
std::string damage(std::string text, std::mt19937_64& rng) {
  const std::size_t header = text.find('\n') + 1;
  if (header == 0 || header >= text.size()) return text;  // nothing after the header left to damage
  const std::size_t at = header + rng() % (text.size() - header);
  static const std::string bytes = "0123456789,.-+eE \r\n\"\tx\x7f";
  switch (rng() % 7) {
    case 0:
      text[at] = bytes[rng() % bytes.size()];
      break;
    case 1:
      text.insert(at, 1, bytes[rng() % bytes.size()]);
      break;
    case 2:
      text.erase(at, 1);
      break;
    case 3: {
      const std::size_t b = text.rfind('\n', at) + 1;
      const std::size_t e = text.find('\n', at);
      if (e != std::string::npos) text.insert(b, text.substr(b, e + 1 - b));
      break;
    }
    case 4: {
      const std::size_t b = text.rfind('\n', at) + 1;
      const std::size_t e = text.find('\n', at);
      if (e == std::string::npos) break;
      const std::size_t e2 = text.find('\n', e + 1);
      if (e2 == std::string::npos) break;
      text = text.substr(0, b) + text.substr(e + 1, e2 - e) + text.substr(b, e + 1 - b) + text.substr(e2 + 1);
      break;
    }
    case 5:
      if (std::isdigit(static_cast<unsigned char>(text[at]))) text[at] = static_cast<char>('0' + rng() % 10);
      break;
    default:
      text.resize(at);
  }
  return text;
}

template <class Reader, class Item>
void expect_paths_agree(const std::function<std::string(std::uint64_t)>& make,
                        const std::function<std::string(const Item&)>& show, int files,
                        const std::vector<StarTracker>* trackers = nullptr) {
  std::mt19937_64 rng(99);
  int errors = 0;
  for (int k = 0; k < files; ++k) {
    std::string text = make(static_cast<std::uint64_t>(k));
    const int damages = k % 4 == 0 ? 0 : 1 + static_cast<int>(rng() % 3);
    for (int d = 0; d < damages; ++d) text = damage(text, rng);
    const std::string fast = outcome<Reader, Item>(text, 0, show, trackers);
    const std::string general = outcome<Reader, Item>(text, 3, show, trackers);
    ASSERT_EQ(fast, general) << "file " << k << ":\n" << text;
    errors += fast.find("error: ") != std::string::npos ? 1 : 0;
  }
  // Most damaged files are rejected, and the valid ones are read: both paths were exercised.
  EXPECT_GT(errors, files / 3);
  EXPECT_LT(errors, files);
}

TEST(CsvFastPath, GyroFastAndGeneralPathsAgreeOnDamagedFiles) {
  expect_paths_agree<GyroReader, GyroSample>([](std::uint64_t seed) { return awkward_gyro(12, seed % 3 == 0, seed); },
                                             show_gyro, 400);
}

TEST(CsvFastPath, StarFastAndGeneralPathsAgreeOnDamagedFiles) {
  const auto trackers = three_trackers();
  expect_paths_agree<StarReader, StarExposure>(
      [](std::uint64_t seed) { return awkward_stars(4, seed % 3 == 0, static_cast<int>(seed % 3), seed); },
      show_exposure, 250, &trackers);
}

TEST(CsvFastPath, TrackerAttitudeFastAndGeneralPathsAgreeOnDamagedFiles) {
  const auto trackers = three_trackers();
  expect_paths_agree<TrackerAttitudeReader, TrackerAttitude>(
      [](std::uint64_t seed) { return awkward_attitudes(12, seed % 3 == 0, seed % 2 == 0, seed); }, show_attitude,
      400, &trackers);
}

// A bad row deep in a large file: the message and line are those of the general path.
TEST(CsvFastPath, ErrorsDeepInALargeFileNameTheirLine) {
  const auto trackers = three_trackers();
  std::string gyro = "t,wx,wy,wz\n";
  for (int i = 0; i < 50000; ++i) gyro += fmt::format("{},{},-0.25,{}\n", i * 0.1, i % 7 * 1e-3, 1e-5);
  std::string dup = gyro;
  dup += fmt::format("{},0,0,0\n", 49999 * 0.1);
  const std::string fast = outcome<GyroReader, GyroSample>(dup, 0, show_gyro);
  EXPECT_EQ(fast, (outcome<GyroReader, GyroSample>(dup, 5, show_gyro)));
  EXPECT_NE(fast.find(fmt::format("error: f.csv:50002: column 't': duplicate time t = {} (also on line 50001)",
                                  49999 * 0.1)),
            std::string::npos);

  std::string stars = "t,tracker,bx,by,bz,rx,ry,rz\n";
  for (int i = 0; i < 20000; ++i) stars += fmt::format("{},st1,0,0,1,0.6,0.8,0\n{},st1,0,1,0,1,0,0\n", i, i);
  // Exposure 19999 of st1 is on lines 40000-40001; another tracker, then st1 again at the same t.
  const std::string again = stars + "19999,ST-2 (aft),1,0,0,0,0,1\n19999,st1,1,0,0,0,0,1\n";
  const std::string s_fast = outcome<StarReader, StarExposure>(again, 0, show_exposure, &trackers);
  EXPECT_EQ(s_fast, (outcome<StarReader, StarExposure>(again, 7, show_exposure, &trackers)));
  EXPECT_NE(s_fast.find("error: f.csv:40003: column 'tracker': tracker \"st1\" already has an exposure at t = 19999 "
                        "(line 40000); the rows of one exposure must be consecutive"),
            std::string::npos)
      << s_fast.substr(s_fast.size() - 300);
}

// =================================================================================================
// Prefetched
// =================================================================================================

TEST(Prefetched, HandsOutExactlyTheReadersSequence) {
  const auto trackers = three_trackers();
  const std::string text = awkward_stars(1000, false, 1, 5);
  const TempFile file(text);
  StarReader plain(file.path(), trackers);
  std::vector<std::string> expected;
  std::vector<std::size_t> lines;
  StarExposure e;
  while (plain.next(e)) {
    expected.push_back(show_exposure(e));
    lines.push_back(plain.line());
  }
  for (const PrefetchOptions options : {PrefetchOptions{}, PrefetchOptions{1, 2}, PrefetchOptions{7, 3}}) {
    PrefetchedStarReader r(std::make_unique<StarReader>(file.path(), trackers), options);
    std::size_t n = 0;
    // Reused `out` and a fresh one in turn: the swap must not leak one item into the next.
    StarExposure reused;
    for (;;) {
      StarExposure fresh;
      StarExposure& out = n % 2 ? reused : fresh;
      if (!r.next(out)) break;
      ASSERT_LT(n, expected.size());
      ASSERT_EQ(show_exposure(out), expected[n]);
      ASSERT_EQ(r.line(), lines[n]);
      ++n;
    }
    EXPECT_EQ(n, expected.size());
    EXPECT_FALSE(r.next(reused));  // stays at the end
  }
  // The gyro as well.
  const TempFile gyro(awkward_gyro(5000, false, 3));
  GyroReader g(gyro.path());
  const auto all = read_all<GyroReader, GyroSample>(g);
  PrefetchedGyroReader pg(std::make_unique<GyroReader>(gyro.path()), {100, 2});
  GyroSample s;
  std::size_t n = 0;
  while (pg.next(s)) {
    ASSERT_LT(n, all.size());
    ASSERT_EQ(show_gyro(s), show_gyro(all[n]));
    ++n;
  }
  EXPECT_EQ(n, all.size());
}

// What a reader (plain or prefetched) hands out before its error, and the error.
template <class R>
std::pair<std::size_t, std::string> items_then_error(R& r) {
  StarExposure e;
  std::size_t n = 0;
  try {
    while (r.next(e)) ++n;
  } catch (const InputError& x) {
    return {n, x.what()};
  }
  return {n, "no error"};
}

TEST(Prefetched, AnErrorDeepInTheFileComesAtTheSameItemWithTheSameMessage) {
  const auto trackers = three_trackers();
  std::string text = awkward_stars(2000, false, 0, 8);
  // A row with a non-unit vector near the end (a row boundary found from the end).
  std::size_t at = text.size() - 1;
  for (int k = 0; k < 300; ++k) at = text.rfind('\n', at - 1);
  const std::size_t comma = text.find(',', text.find(',', at + 1) + 1);
  text.insert(comma + 1, "3");
  const TempFile file(text);
  StarReader plain(file.path(), trackers);
  const auto expected = items_then_error(plain);
  ASSERT_NE(expected.second, "no error");
  ASSERT_GT(expected.first, 1500u);
  for (const PrefetchOptions options : {PrefetchOptions{}, PrefetchOptions{1, 2}, PrefetchOptions{64, 2}}) {
    PrefetchedStarReader r(std::make_unique<StarReader>(file.path(), trackers), options);
    EXPECT_EQ(items_then_error(r), expected);
    // Asked again, it throws again.
    StarExposure e;
    EXPECT_THROW(r.next(e), InputError);
  }
  // The end without rows: "no data rows" from the first next().
  const TempFile empty("t,tracker,bx,by,bz,rx,ry,rz\n");
  PrefetchedStarReader r(std::make_unique<StarReader>(empty.path(), trackers));
  EXPECT_EQ(items_then_error(r).second, empty.path().string() + ":2: no data rows (the file has only a header)");
}

TEST(Prefetched, DestroyedAtAnyPointJoinsItsThread) {
  const auto trackers = three_trackers();
  const TempFile file(awkward_stars(1000, false, 2, 9));
  // Destroyed before the first item, with the thread still reading or waiting on a full ring; after
  // a few items; after the end; and moved from.
  for (int taken : {0, 1, 5, 100, 999, 1001}) {
    PrefetchedStarReader r(std::make_unique<StarReader>(file.path(), trackers), {4, 2});
    StarExposure e;
    for (int i = 0; i < taken; ++i) (void)r.next(e);
  }
  PrefetchedStarReader a(std::make_unique<StarReader>(file.path(), trackers));
  PrefetchedStarReader b(std::move(a));
  StarExposure e;
  ASSERT_TRUE(b.next(e));
  PrefetchedStarReader c(std::make_unique<StarReader>(file.path(), trackers));
  c = std::move(b);  // joins c's own thread, takes b's
  std::size_t n = 1;
  while (c.next(e)) ++n;
  EXPECT_EQ(n, 1000u);
}

}  // namespace
}  // namespace hamilton::io
