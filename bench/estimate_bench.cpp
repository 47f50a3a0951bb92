// End-to-end time of `hamilton estimate` on the built-in full-day scenario: parse the dataset,
// run the estimator, write the estimate file — exactly the program's pipeline (hamilton::app).
//
// Compared against: the target for the MEKF (a full day, 864,000 gyro samples at 10 Hz and
// 86,400 exposures with up to 5 stars, end to end in under 2 s on this 2-core machine), and, in the
// same run, the smoother on the same data. The dataset is simulated once (seed 1) into
// $TMPDIR/hamilton-bench-full-day and reused by later runs; its simulation is not timed.
#include <hamilton/sky/catalog.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/sim/simulate.hpp>

#include <hamilton/app/pipeline.hpp>

#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>
#include <unistd.h>

namespace {

namespace fs = std::filesystem;

const fs::path& full_day_dataset() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / "hamilton-bench-full-day";
    if (!fs::exists(d / "dataset.json")) {
      const hamilton::sky::Catalog catalog = hamilton::sky::Catalog::load(hamilton::sky::Catalog::default_path());
      const hamilton::sim::Scenario s = hamilton::sim::builtin_scenario("full-day");
      hamilton::sim::write_simulation(d, s, hamilton::sim::simulate(s, catalog, 1));
    }
    return d;
  }();
  return dir;
}

void end_to_end(benchmark::State& state, hamilton::app::Method method) {
  const fs::path dir = full_day_dataset();
  const fs::path out = fs::temp_directory_path() / ("hamilton-bench-estimate-" + std::to_string(::getpid()) + ".csv");
  hamilton::app::EstimateOptions options;
  options.method = method;
  std::size_t rows = 0;
  for (auto _ : state) {
    const hamilton::io::Dataset data = hamilton::io::load_dataset(dir, hamilton::io::TruthLoading::skip);
    const hamilton::app::EstimateResult r = hamilton::app::run_estimator(data, options);
    hamilton::app::write_estimate(out, data.info, r, hamilton::app::OutputFormat::csv);
    rows = r.rows.size();
  }
  state.counters["rows"] = static_cast<double>(rows);
  fs::remove(out);
}

void BM_FullDayEndToEnd_Mekf(benchmark::State& state) { end_to_end(state, hamilton::app::Method::mekf); }
void BM_FullDayEndToEnd_Smoother(benchmark::State& state) {
  end_to_end(state, hamilton::app::Method::smoother);
}
// Parsing alone, to split the end-to-end figure.
void BM_FullDayParse(benchmark::State& state) {
  const fs::path dir = full_day_dataset();
  for (auto _ : state) {
    const hamilton::io::Dataset data = hamilton::io::load_dataset(dir, hamilton::io::TruthLoading::skip);
    benchmark::DoNotOptimize(data.gyro.data());
  }
}

BENCHMARK(BM_FullDayParse)->Unit(benchmark::kSecond)->Iterations(3);
BENCHMARK(BM_FullDayEndToEnd_Mekf)->Unit(benchmark::kSecond)->Iterations(3);
BENCHMARK(BM_FullDayEndToEnd_Smoother)->Unit(benchmark::kSecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
