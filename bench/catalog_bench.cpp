// Star catalog benchmarks.
//
// Compares, in the same binary and on the same inputs, the indexed cone query
// (Catalog::query_cone: cube-map cells with bounding caps, magnitude-sorted cells) against the
// reference linear scan (Catalog::query_cone_linear: every star tested, then sorted). Both return
// the identical list (tests/sky/test_catalog.cpp checks that on 1000+ cones). Cone centres
// are 1024 pre-generated uniform random directions, cycled so that successive iterations touch
// different parts of the index; every result is passed to DoNotOptimize.
// Also times loading and indexing the whole stars.dat (125 982 records).
//
// Run: build/bin/bench_catalog --benchmark_min_time=0.5   (needs data/catalog/stars.dat, or
// HAMILTON_CATALOG; scripts/setup.sh fetches it). Results are recorded in docs/catalog.md.
#include <hamilton/sky/catalog.hpp>

#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <numbers>
#include <random>
#include <vector>

namespace {

using hamilton::sky::Catalog;
using hamilton::sky::ConeQuery;

const Catalog* catalog() {
  static const std::unique_ptr<Catalog> cat = [] {
    try {
      return std::make_unique<Catalog>(Catalog::load());
    } catch (const std::exception& e) {
      std::fprintf(stderr, "bench_catalog: %s\n", e.what());
      return std::unique_ptr<Catalog>();
    }
  }();
  return cat.get();
}

std::vector<Eigen::Vector3d> centres() {
  std::mt19937_64 gen(12345);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Eigen::Vector3d> out(1024);
  for (auto& c : out) c = Eigen::Vector3d(n(gen), n(gen), n(gen)).normalized();
  return out;
}

// Arguments: half angle [deg], magnitude limit ×10.
template <bool kIndexed>
void BM_Cone(benchmark::State& state) {
  const Catalog* cat = catalog();
  if (cat == nullptr) {
    state.SkipWithError("star catalog not found");
    return;
  }
  const std::vector<Eigen::Vector3d> c = centres();
  ConeQuery q;
  q.half_angle_rad = static_cast<double>(state.range(0)) * std::numbers::pi / 180.0;
  q.max_magnitude = static_cast<double>(state.range(1)) / 10.0;
  std::vector<std::size_t> out;
  std::size_t i = 0, found = 0;
  for (auto _ : state) {
    q.center_I = c[i++ & 1023];
    if constexpr (kIndexed) {
      cat->query_cone(q, out);
    } else {
      cat->query_cone_linear(q, out);
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
    found += out.size();
  }
  state.counters["stars_per_query"] =
      benchmark::Counter(static_cast<double>(found) / static_cast<double>(state.iterations()));
}

void ConeArgs(benchmark::internal::Benchmark* b) {
  b->ArgNames({"half_deg", "mag_x10"});
  for (int h : {8, 20}) {
    for (int m : {60, 80}) b->Args({h, m});
  }
  b->Unit(benchmark::kMicrosecond);
}

BENCHMARK_TEMPLATE(BM_Cone, true)->Name("BM_ConeIndexed")->Apply(ConeArgs);
BENCHMARK_TEMPLATE(BM_Cone, false)->Name("BM_ConeLinear")->Apply(ConeArgs);

void BM_LoadCatalog(benchmark::State& state) {
  if (catalog() == nullptr) {
    state.SkipWithError("star catalog not found");
    return;
  }
  const auto path = Catalog::default_path();
  for (auto _ : state) {
    Catalog cat = Catalog::load(path);
    benchmark::DoNotOptimize(cat.stars().data());
  }
}
BENCHMARK(BM_LoadCatalog)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
