// Estimate-file writing: bytes per second of the number formatting and of io::EstimateWriter.
// Results, machine and the exact command: docs/bench-notes/write-monitor.md (merged into
// docs/benchmarks.md).
//
// Every case formats the same rows: 17 numbers like those of a full-day MEKF estimate (t in 0.1 s
// steps, a unit quaternion, biases ~1e-5 rad/s, σ ~1e-6 rad, covariances ~1e-13 rad²), 2^14 rows
// cycled. bytes/s (SetBytesProcessed) counts the CSV text produced.
//   BM_Format_to_chars        the current formatter, internal::write_shortest (std::to_chars,
//                             fmt's "{}" layout), into a reused char buffer: the formatting alone.
//   BM_Format_fmt_string      the previous implementation: fmt::format_to(std::back_inserter(std::string),
//                             "{}", x) per field (csv::append_number) into a reused std::string.
//   BM_Format_fmt_memory      fmt::format_to into a fmt::memory_buffer (fmt without the
//                             back_inserter overhead): the best fmt does on these numbers.
//   BM_EstimateWriter         the whole writer (checks, formatting, 1 MiB writes through the
//                             AtomicFile stream) into /dev/null, a direct write: no disk.
#include <hamilton/internal/shortest_double.hpp>
#include <hamilton/io/dataset.hpp>

#include <benchmark/benchmark.h>
#include <fmt/format.h>

#include <cstddef>
#include <iterator>
#include <random>
#include <string>
#include <vector>

namespace {

using hamilton::Quaternion;
using hamilton::io::EstimateRow;

constexpr std::size_t kRows = std::size_t{1} << 14;

std::vector<EstimateRow> make_rows() {
  std::mt19937_64 rng(1);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<EstimateRow> rows(kRows);
  for (std::size_t i = 0; i < kRows; ++i) {
    EstimateRow& r = rows[i];
    r.t = 0.1 * static_cast<double>(i);
    r.q_I_B = Quaternion::from_xyzw(n01(rng), n01(rng), n01(rng), std::abs(n01(rng)) + 0.1).normalized();
    r.bias_B = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)) * 1e-5;
    r.sigma_att = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).cwiseAbs() * 1e-6;
    r.sigma_bias_B = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)).cwiseAbs() * 1e-8;
    r.cov_att_offdiag = Eigen::Vector3d(n01(rng), n01(rng), n01(rng)) * 1e-13;
  }
  return rows;
}

template <typename F>
void for_each_field(const EstimateRow& r, F&& f) {
  f(r.t);
  for (int k = 0; k < 4; ++k) f(r.q_I_B.xyzw()[k]);
  for (int k = 0; k < 3; ++k) f(r.bias_B[k]);
  for (int k = 0; k < 3; ++k) f(r.sigma_att[k]);
  for (int k = 0; k < 3; ++k) f(r.sigma_bias_B[k]);
  for (int k = 0; k < 3; ++k) f((*r.cov_att_offdiag)[k]);
}

void BM_Format_to_chars(benchmark::State& state) {
  const std::vector<EstimateRow> rows = make_rows();
  std::vector<char> buf(kRows * 17 * (hamilton::internal::kMaxShortestChars + 1));
  std::size_t bytes = 0;
  for (auto _ : state) {
    char* o = buf.data();
    for (const EstimateRow& r : rows) {
      for_each_field(r, [&](double x) {
        o = hamilton::internal::write_shortest(o, x);
        *o++ = ',';
      });
      o[-1] = '\n';
    }
    bytes += static_cast<std::size_t>(o - buf.data());
    benchmark::DoNotOptimize(buf.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(BM_Format_to_chars)->Unit(benchmark::kMillisecond);

void BM_Format_fmt_string(benchmark::State& state) {
  const std::vector<EstimateRow> rows = make_rows();
  std::string out;
  std::size_t bytes = 0;
  for (auto _ : state) {
    out.clear();
    for (const EstimateRow& r : rows) {
      bool first = true;
      for_each_field(r, [&](double x) {
        if (!first) out += ',';
        first = false;
        fmt::format_to(std::back_inserter(out), "{}", x);
      });
      out += '\n';
    }
    bytes += out.size();
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(BM_Format_fmt_string)->Unit(benchmark::kMillisecond);

void BM_Format_fmt_memory(benchmark::State& state) {
  const std::vector<EstimateRow> rows = make_rows();
  fmt::memory_buffer out;
  std::size_t bytes = 0;
  for (auto _ : state) {
    out.clear();
    for (const EstimateRow& r : rows) {
      bool first = true;
      for_each_field(r, [&](double x) {
        if (!first) out.push_back(',');
        first = false;
        fmt::format_to(std::back_inserter(out), "{}", x);
      });
      out.push_back('\n');
    }
    bytes += out.size();
    benchmark::DoNotOptimize(out.data());
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(BM_Format_fmt_memory)->Unit(benchmark::kMillisecond);

void BM_EstimateWriter(benchmark::State& state) {
  std::vector<EstimateRow> rows = make_rows();
  // The text size of one pass (the formatter's own count).
  std::size_t pass_bytes = 0;
  char tmp[64];
  for (const EstimateRow& r : rows) {
    for_each_field(r, [&](double x) {
      pass_bytes += static_cast<std::size_t>(hamilton::internal::write_shortest(tmp, x) - tmp) + 1;
    });
  }
  std::size_t bytes = 0;
  double t0 = 0.0;
  for (auto _ : state) {
    state.PauseTiming();
    hamilton::io::EstimateWriter w(hamilton::io::AtomicFile("/dev/null"), {.cov_att_offdiag = true});
    state.ResumeTiming();
    for (EstimateRow r : rows) {
      r.t += t0;
      w.write(r);
    }
    w.commit();
    t0 += 0.1 * static_cast<double>(kRows);
    bytes += pass_bytes;
  }
  state.SetBytesProcessed(static_cast<std::int64_t>(bytes));
}
BENCHMARK(BM_EstimateWriter)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
