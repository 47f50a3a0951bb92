// Time and peak memory of `hamilton estimate` against the record length: the MEKF's streaming path
// (app::estimate_files: gyro.csv and stars.csv read as the filter runs, rows written as they are
// final) over 1 h, 1 d, 7 d and 30 d, compared with the in-memory path that `hamilton estimate`
// used before (io::load_dataset + app::run_estimator + app::write_estimate; still what the demo,
// the accuracy benchmark use), which is run up to 1 d only (its memory grows with
// the record: a week takes ~0.7 GB). The smoother's streaming path shows its O(measurement epochs)
// memory (smoother.hpp), and the batch's window-by-window path its O(window) memory: flat in the
// record length, against the whole-record batch it replaced (1.47 GB for a week in issue 12).
// Results: docs/benchmarks.md, "Streaming and memory".
//
// Memory is measured two ways: `peak_heap_MB`, the high-water mark of live operator-new bytes
// during the run, from the counting operator new/delete below (exact, and independent of what
// ran before in the process), and `maxrss_MB`, the process's getrusage ru_maxrss after the run
// (a high-water mark over the whole process, so it only ever grows across cases; the benchmarks
// run in order of increasing memory, and a case's own value is meaningful when it is the largest
// so far).
//
// The datasets are synthetic, written here with io::GyroWriter / io::StarWriter in bounded
// memory (the simulator, with its truth sub-steps and catalog queries, is far slower and also
// writes truth.csv): a constant body rate, a 10 Hz gyro with white noise and a constant bias, one
// tracker with 5 stars every 10 s (σ = 5e-5 rad). 30 d is 25.9 M gyro rows (≈ 1.9 GB of CSV) in the
// system's temporary directory; every dataset is removed at exit (unless HAMILTON_BENCH_STREAM_DIR
// names a directory to keep them in). Run in Release:
//   cmake --build build --target bench_stream && build/bench/bench_stream
// or one case: --benchmark_filter='Mekf.*/86400'.
#include <hamilton/app/pipeline.hpp>
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/io/dataset.hpp>

#include <benchmark/benchmark.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <new>
#include <random>
#include <string>
#include <sys/resource.h>
#include <unistd.h>

// ---------------------------------------------------------------------------------------------
// Counting allocator: the live bytes of operator new, and their high-water mark.
// ---------------------------------------------------------------------------------------------
namespace {
std::atomic<std::size_t> g_live{0};
std::atomic<std::size_t> g_peak{0};

void* counted_alloc(std::size_t n, std::size_t align) {
  // The size is kept in a header in front of the block, so that delete knows what to subtract.
  const std::size_t header = align > sizeof(std::max_align_t) ? align : sizeof(std::max_align_t);
  void* raw = nullptr;
  if (posix_memalign(&raw, header, n + header) != 0) throw std::bad_alloc();
  auto* p = static_cast<unsigned char*>(raw) + header;
  reinterpret_cast<std::size_t*>(p)[-1] = n;
  reinterpret_cast<std::size_t*>(p)[-2] = header;
  const std::size_t live = g_live.fetch_add(n) + n;
  std::size_t peak = g_peak.load();
  while (live > peak && !g_peak.compare_exchange_weak(peak, live)) {
  }
  return p;
}
void counted_free(void* p) noexcept {
  if (p == nullptr) return;
  auto* c = static_cast<unsigned char*>(p);
  const std::size_t n = reinterpret_cast<std::size_t*>(c)[-1];
  const std::size_t header = reinterpret_cast<std::size_t*>(c)[-2];
  g_live.fetch_sub(n);
  std::free(c - header);
}
}  // namespace

void* operator new(std::size_t n) { return counted_alloc(n, sizeof(std::max_align_t)); }
void* operator new[](std::size_t n) { return counted_alloc(n, sizeof(std::max_align_t)); }
void* operator new(std::size_t n, std::align_val_t a) { return counted_alloc(n, static_cast<std::size_t>(a)); }
void* operator new[](std::size_t n, std::align_val_t a) { return counted_alloc(n, static_cast<std::size_t>(a)); }
void operator delete(void* p) noexcept { counted_free(p); }
void operator delete[](void* p) noexcept { counted_free(p); }
void operator delete(void* p, std::size_t) noexcept { counted_free(p); }
void operator delete[](void* p, std::size_t) noexcept { counted_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { counted_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { counted_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { counted_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { counted_free(p); }

namespace {

namespace fs = std::filesystem;
using namespace hamilton;

constexpr double kGyroRate = 10.0;
constexpr double kStarPeriod = 10.0;
constexpr int kStarsPerExposure = 5;
constexpr double kStarSigma = 5e-5;

// HAMILTON_BENCH_STREAM_DIR=DIR keeps the datasets in DIR (made if missing, never removed), e.g.
// to run `hamilton estimate` on them; otherwise they go to a temporary directory removed at exit.
const char* keep_dir() { return std::getenv("HAMILTON_BENCH_STREAM_DIR"); }

fs::path root() {
  static const fs::path r = [] {
    fs::path p = keep_dir() != nullptr
                     ? fs::path(keep_dir())
                     : fs::temp_directory_path() / ("hamilton_bench_stream_" + std::to_string(::getpid()));
    fs::create_directories(p);
    return p;
  }();
  return r;
}

struct Cleanup {
  ~Cleanup() {
    if (keep_dir() != nullptr) return;
    std::error_code ec;
    fs::remove_all(root(), ec);
  }
} g_cleanup;

// A dataset of `seconds`, generated once per process.
fs::path dataset(double seconds) {
  static std::map<double, fs::path> made;
  if (const auto it = made.find(seconds); it != made.end()) return it->second;
  const fs::path dir = root() / ("d" + std::to_string(static_cast<long>(seconds)));
  // A kept dataset is complete when its dataset.json exists (written last).
  if (keep_dir() != nullptr && fs::exists(dir / "dataset.json")) return made[seconds] = dir;
  fs::create_directories(dir);
  io::DatasetInfo info;
  info.name = "bench-stream";
  info.epoch = "2026-03-20T00:00:00Z";
  info.reference_frame = "ICRF";
  info.gyro.arw = 1e-6;
  info.gyro.rrw = 1e-9;
  info.trackers = {StarTracker{"st1", Quaternion::identity(), kStarSigma}};

  std::mt19937_64 gen(42);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u(-0.08, 0.08);
  const Eigen::Vector3d omega_B(0.001, -0.0005, 0.0008);
  const Eigen::Vector3d bias_B(3e-6, -2e-6, 1e-6);
  auto truth = [&](double t) { return Exp(Eigen::Vector3d(omega_B * t)); };

  io::GyroWriter gyro(dir / info.gyro_file);
  const long n = static_cast<long>(seconds * kGyroRate);
  const double dt = 1.0 / kGyroRate;
  for (long k = 0; k <= n; ++k) {
    GyroSample s;
    s.t = static_cast<double>(k) * dt;
    s.omega_G = omega_B + bias_B + info.gyro.arw / std::sqrt(dt) * Eigen::Vector3d(n01(gen), n01(gen), n01(gen));
    gyro.write(s);
  }
  io::StarWriter stars(dir / *info.stars_file, info.trackers, {});
  for (double t = 0.0; t <= seconds; t += kStarPeriod) {
    StarExposure e;
    e.t = t;
    const Quaternion q_I_S = truth(t);
    for (int i = 0; i < kStarsPerExposure; ++i) {
      const Eigen::Vector3d b_true = Eigen::Vector3d(u(gen), u(gen), 1.0).normalized();
      const Eigen::Vector3d e1 = b_true.cross(Eigen::Vector3d::UnitX()).normalized(), e2 = b_true.cross(e1);
      StarObservation o;
      o.r_I = rotate(q_I_S, b_true);
      o.b_S = (b_true + kStarSigma * (n01(gen) * e1 + n01(gen) * e2)).normalized();
      o.sigma = kStarSigma;
      e.stars.push_back(o);
    }
    stars.write(e);
  }
  gyro.commit();
  stars.commit();
  io::write_dataset_info(dir, info);
  made[seconds] = dir;
  return dir;
}

double maxrss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // kB on Linux
}

template <class Run>
void measure(benchmark::State& state, Run&& run) {
  const fs::path dir = dataset(static_cast<double>(state.range(0)));
  std::size_t rows = 0;
  std::size_t peak = 0;
  for (auto _ : state) {
    const std::size_t base = g_live.load();
    g_peak.store(base);
    rows = run(dir);
    peak = g_peak.load() - base;
  }
  state.counters["peak_heap_MB"] = static_cast<double>(peak) / 1e6;
  state.counters["maxrss_MB"] = maxrss_mb();
  state.counters["rows"] = static_cast<double>(rows);
  state.counters["gyro_rows"] = static_cast<double>(state.range(0)) * kGyroRate + 1;
  state.counters["gyro_rows_per_s"] =
      benchmark::Counter(static_cast<double>(state.range(0)) * kGyroRate, benchmark::Counter::kIsIterationInvariantRate);
}

app::EstimateOptions options(app::Method m, app::OutputTimes at) {
  app::EstimateOptions o;
  o.method = m;
  o.at = at;
  return o;
}

void Streaming(benchmark::State& state, app::Method m, app::OutputTimes at) {
  measure(state, [&](const fs::path& dir) {
    return app::estimate_files(dir, options(m, at), dir / "out.csv", app::OutputFormat::csv, {}).row_count;
  });
}

void InMemory(benchmark::State& state, app::Method m, app::OutputTimes at) {
  measure(state, [&](const fs::path& dir) {
    const io::Dataset data = io::load_dataset(dir, io::TruthLoading::skip);
    const app::EstimateResult r = app::run_estimator(data, options(m, at));
    app::write_estimate(dir / "out.csv", data.info, r, app::OutputFormat::csv);
    return r.rows.size();
  });
}

constexpr long kHour = 3600, kDay = 86400, kWeek = 7 * kDay, kMonth = 30 * kDay;

// In order of increasing memory, so that maxrss_MB is each case's own where it matters.
BENCHMARK_CAPTURE(Streaming, MekfExposures, app::Method::mekf, app::OutputTimes::exposures)
    ->Arg(kHour)->Arg(kDay)->Arg(kWeek)->Arg(kMonth)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(Streaming, MekfGyro, app::Method::mekf, app::OutputTimes::gyro)
    ->Arg(kHour)->Arg(kDay)->Arg(kWeek)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(Streaming, SmootherExposures, app::Method::smoother, app::OutputTimes::exposures)
    ->Arg(kHour)->Arg(kDay)->Arg(kWeek)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(Streaming, SmootherGyro, app::Method::smoother, app::OutputTimes::gyro)
    ->Arg(kHour)->Arg(kDay)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(Streaming, BatchExposures, app::Method::batch, app::OutputTimes::exposures)
    ->Arg(kHour)->Arg(kDay)->Arg(kWeek)->Arg(kMonth)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(InMemory, MekfExposures, app::Method::mekf, app::OutputTimes::exposures)
    ->Arg(kHour)->Arg(kDay)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(InMemory, MekfGyro, app::Method::mekf, app::OutputTimes::gyro)
    ->Arg(kHour)->Arg(kDay)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

// dataset.json at the size limit (kMaxJsonBytes) with its bulk under an unknown key: a flat array
// of 8 M zeros, or the same zeros spread over arrays nested 63 deep. Issue 12 measured 1.4 GB and
// 3.7 GB for these before the reader skipped unknown keys. The text itself (16 MiB) is allocated
// before the measurement.
std::string big_dataset_json(bool nested) {
  const std::string head =
      "{\"format\": \"hamilton-dataset/1\", \"name\": \"x\", \"epoch\": \"2026-03-20T00:00:00Z\",\n"
      "\"reference_frame\": \"ICRF\", \"gyro\": {\"file\": \"gyro.csv\", \"arw\": 1e-6, \"rrw\": 1e-9},\n"
      "\"star_trackers\": [{\"id\": \"st1\", \"q_body_sensor\": [0, 0, 0, 1], \"sigma\": 5e-5}],\n"
      "\"stars\": {\"file\": \"stars.csv\"},\n\"unknown\": ";
  const std::size_t room = io::kMaxJsonBytes - head.size() - 256;
  std::string body;
  body.reserve(room + 256);
  if (!nested) {
    body = "[0";
    while (body.size() + 3 < room) body += ",0";
    body += "]";
  } else {
    // 63 levels: each holds a run of zeros and the next level.
    const int levels = 63;
    const std::size_t per_level = room / static_cast<std::size_t>(levels) / 2;
    for (int l = 0; l < levels; ++l) {
      body += "[0";
      for (std::size_t i = 0; i < per_level; ++i) body += ",0";
      body += ",";
    }
    body += "0";
    body += std::string(static_cast<std::size_t>(levels), ']');
  }
  return head + body + "\n}\n";
}

void DatasetJsonUnknownKey(benchmark::State& state, bool nested) {
  const std::string text = big_dataset_json(nested);
  std::size_t peak = 0;
  for (auto _ : state) {
    const std::size_t base = g_live.load();
    g_peak.store(base);
    const io::DatasetInfo info = io::parse_dataset_info(text);
    benchmark::DoNotOptimize(info.name.data());
    peak = g_peak.load() - base;
  }
  state.counters["bytes"] = static_cast<double>(text.size());
  state.counters["peak_heap_MB"] = static_cast<double>(peak) / 1e6;
  state.counters["maxrss_MB"] = maxrss_mb();
}
BENCHMARK_CAPTURE(DatasetJsonUnknownKey, flat, false)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();
BENCHMARK_CAPTURE(DatasetJsonUnknownKey, nested63, true)->Unit(benchmark::kMillisecond)->Iterations(3)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
