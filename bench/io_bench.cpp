// Reading the sensor CSVs: bytes per second of the gyro and star readers (issue 15, target 1:
// >= 700 MB/s on one core), against two bounds measured in the same run on the same bytes:
//   * PageCacheRead: read() of the file in kReadBlock blocks, nothing parsed (what the kernel costs);
//   * FastFloatLoop: a bare loop that calls fast_float::from_chars on every field of the file held in
//     memory, with no checks at all (the number-parsing bound: the readers use the same parser, so
//     they cannot be faster than this).
// The readers: GyroReader, StarReader (one core each), PrefetchedStarReader (the parsing on its
// thread, the caller only takes the exposures), and GyroAndStarsInParallel (what the program does:
// the gyro on the caller's thread, the stars prefetched, merged by time; bytes = both files).
//
// Input: a gyro.csv and stars.csv of the full-day shape (10 Hz gyro, 1 Hz exposures of 8 stars,
// numbers in shortest round-trip form as the simulator writes them), written to a temporary
// directory before the timing: 864,000 gyro rows (~66 MB) and 432,000 star rows (~57 MB). Set
// HAMILTON_IO_BENCH_DIR to a dataset directory (e.g. /tmp/perf/full-day) to read its gyro.csv and
// stars.csv instead (its trackers are then taken from its dataset.json).
//
//   build-rel/bin/bench_io --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/io/prefetch.hpp>

#include <benchmark/benchmark.h>
#include <fast_float/fast_float.h>

#include <Eigen/Core>

#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <system_error>
#include <unistd.h>
#include <vector>

namespace {

namespace fs = std::filesystem;
using namespace hamilton;

struct Files {
  fs::path dir;
  bool owned = false;
  fs::path gyro, stars;
  std::vector<StarTracker> trackers;
  std::size_t gyro_bytes = 0, star_bytes = 0;

  ~Files() {
    std::error_code ec;
    if (owned) fs::remove_all(dir, ec);
  }
};

Eigen::Vector3d random_unit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  const Eigen::Vector3d v(n(rng), n(rng), n(rng));
  return v.normalized();
}

const Files& files() {
  static const std::unique_ptr<Files> f = [] {
    auto out = std::make_unique<Files>();
    if (const char* d = std::getenv("HAMILTON_IO_BENCH_DIR")) {
      out->dir = d;
      const io::DatasetInfo info = io::read_dataset_info(out->dir);
      out->gyro = out->dir / info.gyro_file;
      if (!info.stars_file) throw std::runtime_error("HAMILTON_IO_BENCH_DIR: the dataset has no stars file");
      out->stars = out->dir / *info.stars_file;
      out->trackers = info.trackers;
    } else {
      out->dir = fs::temp_directory_path() / ("hamilton-io-bench-" + std::to_string(::getpid()));
      fs::create_directories(out->dir);
      out->owned = true;
      out->gyro = out->dir / "gyro.csv";
      out->stars = out->dir / "stars.csv";
      StarTracker st;
      st.id = "st1";
      st.sigma = 2.9e-5;
      out->trackers = {st};
      std::mt19937_64 rng(1);
      std::normal_distribution<double> rate(0.0, 1e-3);
      io::GyroWriter g(out->gyro);
      GyroSample s;
      for (int i = 0; i < 864000; ++i) {
        s.t = i * 0.1;
        s.omega_G = Eigen::Vector3d(rate(rng) * 1e-3, rate(rng), rate(rng) * 1e-2);
        g.write(s);
      }
      g.commit();
      io::StarWriter w(out->stars, out->trackers, {.sigma = false, .star_id = true});
      std::uniform_int_distribution<int> id(1, 9000);
      StarExposure e;
      e.stars.resize(8);
      for (int k = 0; k < 54000; ++k) {
        e.t = k * 1.0;
        for (StarObservation& o : e.stars) {
          o.b_S = random_unit(rng);
          o.r_I = random_unit(rng);
          o.sigma = st.sigma;
          o.star_id = std::to_string(id(rng));
        }
        w.write(e);
      }
      w.commit();
    }
    out->gyro_bytes = fs::file_size(out->gyro);
    out->star_bytes = fs::file_size(out->stars);
    return out;
  }();
  return *f;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void PageCacheRead(benchmark::State& state, const fs::path& file, std::size_t bytes) {
  std::vector<char> buf(io::csv::kReadBlock);
  for (auto _ : state) {
    const int fd = ::open(file.c_str(), O_RDONLY);
    std::size_t total = 0;
    for (;;) {
      const ssize_t n = ::read(fd, buf.data(), buf.size());
      if (n <= 0) break;
      total += static_cast<std::size_t>(n);
    }
    ::close(fd);
    benchmark::DoNotOptimize(total);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * bytes));
}

// Every field after the header through fast_float (a text field is skipped to its ','), no checks.
void FastFloatLoop(benchmark::State& state, const fs::path& file) {
  const std::string text = slurp(file);
  for (auto _ : state) {
    const char* p = text.data() + text.find('\n') + 1;
    const char* const e = text.data() + text.size();
    double sum = 0.0;
    while (p < e) {
      double v;
      const auto r = fast_float::from_chars(p, e, v);
      if (r.ec == std::errc()) {
        sum += v;
        p = r.ptr;
      } else {
        while (p < e && *p != ',' && *p != '\n') ++p;
      }
      ++p;
    }
    benchmark::DoNotOptimize(sum);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * text.size()));
}

void BM_PageCacheRead_Gyro(benchmark::State& state) { PageCacheRead(state, files().gyro, files().gyro_bytes); }
void BM_PageCacheRead_Stars(benchmark::State& state) { PageCacheRead(state, files().stars, files().star_bytes); }
void BM_FastFloatLoop_Gyro(benchmark::State& state) { FastFloatLoop(state, files().gyro); }
void BM_FastFloatLoop_Stars(benchmark::State& state) { FastFloatLoop(state, files().stars); }

void BM_GyroReader(benchmark::State& state) {
  for (auto _ : state) {
    io::GyroReader r(files().gyro);
    GyroSample s;
    double sum = 0.0;
    while (r.next(s)) sum += s.omega_G.x();
    benchmark::DoNotOptimize(sum);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * files().gyro_bytes));
}

void BM_StarReader(benchmark::State& state) {
  for (auto _ : state) {
    io::StarReader r(files().stars, files().trackers);
    StarExposure e;
    std::size_t n = 0;
    while (r.next(e)) n += e.stars.size();
    benchmark::DoNotOptimize(n);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * files().star_bytes));
}

void BM_PrefetchedStarReader(benchmark::State& state) {
  for (auto _ : state) {
    io::PrefetchedStarReader r(std::make_unique<io::StarReader>(files().stars, files().trackers));
    StarExposure e;
    std::size_t n = 0;
    while (r.next(e)) n += e.stars.size();
    benchmark::DoNotOptimize(n);
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations() * files().star_bytes));
}

// The program's pattern (app::inputs_from_files and the MEKF loop): exposures taken in time order
// between gyro samples.
void BM_GyroAndStarsInParallel(benchmark::State& state) {
  for (auto _ : state) {
    io::GyroReader g(files().gyro);
    io::PrefetchedStarReader stars(std::make_unique<io::StarReader>(files().stars, files().trackers));
    StarExposure e;
    bool have = stars.next(e);
    GyroSample s;
    std::size_t n = 0;
    while (g.next(s)) {
      while (have && e.t <= s.t) {
        n += e.stars.size();
        have = stars.next(e);
      }
    }
    while (have) {
      n += e.stars.size();
      have = stars.next(e);
    }
    benchmark::DoNotOptimize(n);
  }
  state.SetBytesProcessed(
      static_cast<std::int64_t>(state.iterations() * (files().gyro_bytes + files().star_bytes)));
}

BENCHMARK(BM_PageCacheRead_Gyro)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PageCacheRead_Stars)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FastFloatLoop_Gyro)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FastFloatLoop_Stars)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_GyroReader)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StarReader)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_PrefetchedStarReader)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_GyroAndStarsInParallel)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
