// The pipeline's streaming path (app::estimate_files, run_estimator_streaming) against the
// in-memory path (io::load_dataset + run_estimator + write_estimate), and the MEKF's output times
// against a reference built here from the filter's epochs with the documented rule, not with the
// pipeline's code.
#include <hamilton/app/pipeline.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>
#include <hamilton/io/dataset.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "testing/mekf_simulation.hpp"
#include "testing/temp_dir.hpp"

namespace hamilton {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The AEM's CREATION_DATE is the wall clock: everything else must agree.
std::string without_creation_date(const std::string& aem) {
  std::istringstream in(aem);
  std::string line, out;
  while (std::getline(in, line)) {
    if (line.rfind("CREATION_DATE", 0) != 0) out += line + "\n";
  }
  return out;
}

io::DatasetInfo info_for(const SimConfig& cfg) {
  const MekfParameters p = params_for(cfg, 1e-4);
  io::DatasetInfo info;
  info.name = "stream-test";
  info.epoch = "2026-03-20T00:00:00Z";
  info.reference_frame = "ICRF";
  info.gyro = p.gyro;
  info.trackers = p.trackers;
  return info;
}

// A dataset on disk: 1 min of 5 Hz gyro, 1 Hz exposures starting at `star_offset`.
fs::path make_dataset(const fs::path& root, double star_offset, unsigned seed) {
  SimConfig cfg;
  cfg.duration = 60.0;
  cfg.star_offset = star_offset;
  cfg.trackers = {SimTracker{}, SimTracker{Quaternion::from_xyzw(0.0, std::sqrt(0.5), 0.0, std::sqrt(0.5)), 4e-5}};
  SimData d = simulate(cfg, seed);
  // The files state every star's σ (the simulator leaves 0 for "the tracker's").
  for (StarExposure& e : d.exposures) {
    for (StarObservation& o : e.stars) o.sigma = cfg.trackers[e.tracker].sigma;
  }
  const fs::path dir = root / ("ds" + std::to_string(seed));
  io::write_dataset(dir, info_for(cfg), d.gyro, d.exposures);
  return dir;
}

// The MEKF's rows by the documented rule, from the filter's own epochs: --at exposures, one row
// per measurement epoch; --at gyro, one per gyro sample time once initialized, the estimate after
// any update at that time.
std::vector<io::EstimateRow> reference_rows(const io::Dataset& data, app::OutputTimes at) {
  MekfParameters p = app::mekf_parameters(data.info);
  p.output_gyro_samples = at == app::OutputTimes::gyro;
  Mekf f(p);
  feed(f, data.gyro, data.exposures);
  std::set<double> gyro_times;
  for (const GyroSample& g : data.gyro) gyro_times.insert(g.t);
  std::map<double, io::EstimateRow> rows;
  for (const MekfEpoch& e : f.take_epochs()) {
    const bool wanted = at == app::OutputTimes::exposures ? e.kind == MekfEpoch::Kind::measurement
                                                          : gyro_times.contains(e.t);
    if (!wanted) continue;
    io::EstimateRow r;
    r.t = e.t;
    r.q_I_B = e.q_I_B;
    r.bias_B = e.bias_B;
    for (int i = 0; i < 3; ++i) r.sigma_att[i] = std::sqrt(e.P(i, i));
    rows[e.t] = r;  // a later epoch at the same time (the update) replaces the propagated one
  }
  std::vector<io::EstimateRow> out;
  for (auto& [t, r] : rows) out.push_back(r);
  return out;
}

class StreamingPipeline : public ::testing::Test {
 protected:
  testing::TempDir tmp{"stream"};
};

TEST_F(StreamingPipeline, FilesMatchTheInMemoryPathByteForByte) {
  for (const double offset : {0.0, 0.3}) {
    const fs::path dir = make_dataset(tmp.path, offset, offset == 0.0 ? 3u : 4u);
    const io::Dataset data = io::load_dataset(dir);
    for (const app::Method method : {app::Method::mekf, app::Method::smoother}) {
      for (const app::OutputTimes at : {app::OutputTimes::exposures, app::OutputTimes::gyro}) {
        SCOPED_TRACE(std::string(app::to_string(method)) + " --at " + app::to_string(at) + " offset " +
                     std::to_string(offset));
        app::EstimateOptions o;
        o.method = method;
        o.at = at;
        o.collect_residuals = true;
        const app::EstimateResult mem = app::run_estimator(data, o);
        app::write_estimate(tmp.path / "mem.csv", data.info, mem, app::OutputFormat::csv);
        app::write_residuals(tmp.path / "mem_res.csv", data.info, mem.residuals);
        app::write_estimate(tmp.path / "mem.aem", data.info, mem, app::OutputFormat::aem);

        const app::EstimateResult s =
            app::estimate_files(dir, o, tmp.path / "s.csv", app::OutputFormat::csv, tmp.path / "s_res.csv");
        (void)app::estimate_files(dir, o, tmp.path / "s.aem", app::OutputFormat::aem, {});
        EXPECT_TRUE(s.rows.empty());
        EXPECT_EQ(s.row_count, mem.rows.size());
        EXPECT_EQ(mem.row_count, mem.rows.size());
        EXPECT_EQ(s.stars_used, mem.stars_used);
        EXPECT_EQ(s.stars_rejected, mem.stars_rejected);
        EXPECT_EQ(s.solver_summary, mem.solver_summary);
        const std::string a = slurp(tmp.path / "mem.csv"), b = slurp(tmp.path / "s.csv");
        EXPECT_GT(a.size(), 1000u);
        EXPECT_TRUE(a == b);
        const std::string ra = slurp(tmp.path / "mem_res.csv"), rb = slurp(tmp.path / "s_res.csv");
        EXPECT_GT(ra.size(), 1000u);
        EXPECT_TRUE(ra == rb);
        EXPECT_EQ(without_creation_date(slurp(tmp.path / "mem.aem")), without_creation_date(slurp(tmp.path / "s.aem")));
      }
    }
  }
}

TEST_F(StreamingPipeline, MekfRowsFollowTheDocumentedOutputTimes) {
  for (const double offset : {0.0, 0.3}) {
    const fs::path dir = make_dataset(tmp.path, offset, 5u);
    const io::Dataset data = io::load_dataset(dir);
    for (const app::OutputTimes at : {app::OutputTimes::exposures, app::OutputTimes::gyro}) {
      SCOPED_TRACE(std::string("--at ") + app::to_string(at) + " offset " + std::to_string(offset));
      app::EstimateOptions o;
      o.at = at;
      const std::vector<io::EstimateRow> got = app::run_estimator(data, o).rows;
      const std::vector<io::EstimateRow> want = reference_rows(data, at);
      ASSERT_EQ(got.size(), want.size());
      for (std::size_t i = 0; i < got.size(); ++i) {
        ASSERT_EQ(got[i].t, want[i].t) << i;
        EXPECT_EQ(got[i].q_I_B.xyzw(), want[i].q_I_B.xyzw()) << i;
        EXPECT_EQ(got[i].sigma_att, want[i].sigma_att) << i;
      }
      if (at == app::OutputTimes::gyro) {
        // One row per gyro sample from the first at or after the first exposure: with the first
        // exposure at t = 0 that is the t = 0 row (the initialization), as the smoother writes it.
        const double t_first = std::ceil(data.exposures.front().t / 0.2 - 1e-9) * 0.2;
        EXPECT_NEAR(got.front().t, t_first, 1e-12);
        std::size_t expected = 0;
        for (const GyroSample& g : data.gyro) expected += g.t >= data.exposures.front().t ? 1 : 0;
        EXPECT_EQ(got.size(), expected);
        app::EstimateOptions so = o;
        so.method = app::Method::smoother;
        const std::vector<io::EstimateRow> smoothed = app::run_estimator(data, so).rows;
        ASSERT_EQ(smoothed.size(), got.size());
        for (std::size_t i = 0; i < got.size(); ++i) ASSERT_EQ(smoothed[i].t, got[i].t) << i;
        if (offset == 0.0) {
          EXPECT_EQ(got.front().t, 0.0);
          // The t = 0 row is the initialization: the filter's estimate after the first exposure.
          const std::vector<io::EstimateRow> at_exposures = reference_rows(data, app::OutputTimes::exposures);
          EXPECT_EQ(got.front().q_I_B.xyzw(), at_exposures.front().q_I_B.xyzw());
          EXPECT_LT(error_angle(got.front().q_I_B, smoothed.front().q_I_B), 1e-3);
        }
      }
    }
  }
}

TEST_F(StreamingPipeline, AnInputErrorMidwayLeavesNoOutput) {
  const fs::path dir = make_dataset(tmp.path, 0.0, 6u);
  // Break stars.csv far into the record: the filter has produced rows by then.
  std::string stars = slurp(dir / "stars.csv");
  std::size_t pos = 0;
  for (int i = 0; i < 200; ++i) {
    pos = stars.find('\n', pos);
    ASSERT_NE(pos, std::string::npos) << "stars.csv has fewer than 200 lines";
    ++pos;
  }
  stars.insert(pos, "oops\n");
  std::ofstream(dir / "stars.csv", std::ios::binary | std::ios::trunc) << stars;
  app::EstimateOptions o;
  o.collect_residuals = true;
  try {
    (void)app::estimate_files(dir, o, tmp.path / "out.csv", app::OutputFormat::csv, tmp.path / "res.csv");
    ADD_FAILURE() << "no error";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), (dir / "stars.csv").string());
    EXPECT_EQ(e.line(), 201u) << e.what();
  }
  // Neither output nor any temporary of them.
  std::vector<std::string> left;
  for (const auto& entry : fs::directory_iterator(tmp.path)) left.push_back(entry.path().filename().string());
  std::sort(left.begin(), left.end());
  EXPECT_EQ(left, (std::vector<std::string>{"ds6"}));
}

// The program's batch reads the record window by window and passes each estimate on once no later
// window can change it; the reference is the solver's whole-record API (batch::solve_batch and
// batch_at_gyro over the data in memory, which merges the same windows at the end). The record has
// exposures before the gyro record (left out) and a gap in the exposures longer than a window
// (windows without data, a join across the gap), so every part of the reading is exercised.
TEST_F(StreamingPipeline, BatchWindowByWindowMatchesTheWholeRecordSolve) {
  SimConfig cfg;
  cfg.duration = 1500.0;
  cfg.gap_start = 500.0;
  cfg.gap_end = 1000.0;
  cfg.trackers = {SimTracker{}, SimTracker{Quaternion::from_xyzw(0.0, std::sqrt(0.5), 0.0, std::sqrt(0.5)), 4e-5}};
  SimData d = simulate(cfg, 11u);
  for (StarExposure& e : d.exposures) {
    for (StarObservation& o : e.stars) o.sigma = cfg.trackers[e.tracker].sigma;
  }
  // The gyro record starts at 10.1 s: the exposures before it cannot be propagated to.
  std::vector<GyroSample> gyro;
  for (const GyroSample& g : d.gyro) {
    if (g.t >= 10.1) gyro.push_back(g);
  }
  const fs::path dir = tmp.path / "batch";
  io::write_dataset(dir, info_for(cfg), gyro, d.exposures);
  const io::Dataset data = io::load_dataset(dir);
  std::vector<StarExposure> inside;
  std::size_t stars = 0;
  for (const StarExposure& e : data.exposures) {
    stars += e.stars.size();
    if (e.t >= data.gyro.front().t && e.t <= data.gyro.back().t) inside.push_back(e);
  }
  ASSERT_LT(inside.size(), data.exposures.size());

  app::EstimateOptions o;
  o.method = app::Method::batch;
  o.batch = app::program_batch_options();
  o.batch.window_seconds = 240.0;
  o.batch.window_overlap_seconds = 60.0;
  o.fault_detection = false;
  o.collect_residuals = true;
  const batch::BatchResult ref = batch::solve_batch(data.info.gyro, data.info.trackers, data.gyro, inside, o.batch);
  ASSERT_GT(ref.windows, 4u);
  const std::vector<batch::BatchWindow> grid = batch::batch_windows(inside.front().t, inside.back().t, o.batch);
  ASSERT_GT(grid.size(), ref.windows) << "no window falls in the gap";
  for (const app::OutputTimes at : {app::OutputTimes::exposures, app::OutputTimes::gyro}) {
    SCOPED_TRACE(std::string("--at ") + app::to_string(at));
    o.at = at;
    const std::vector<batch::BatchEpoch> want =
        at == app::OutputTimes::exposures ? ref.epochs : batch::batch_at_gyro(data.info.gyro, data.gyro, ref);
    const app::EstimateResult mem = app::run_estimator(data, o);
    ASSERT_EQ(mem.rows.size(), want.size());
    for (std::size_t i = 0; i < want.size(); ++i) {
      ASSERT_EQ(mem.rows[i].t, want[i].t) << i;
      ASSERT_EQ(mem.rows[i].q_I_B.xyzw(), want[i].q_I_B.xyzw()) << i;
      ASSERT_EQ(mem.rows[i].bias_B, want[i].bias_B) << i;
      for (int k = 0; k < 3; ++k) ASSERT_EQ(mem.rows[i].sigma_att[k], std::sqrt(want[i].P(k, k))) << i;
    }
    // Every star is counted once: used, edited or left out.
    EXPECT_EQ(mem.stars_used + mem.stars_rejected, stars);
    EXPECT_EQ(mem.residuals.size(), stars);
    EXPECT_TRUE(std::is_sorted(mem.residuals.begin(), mem.residuals.end(),
                               [](const app::StarVerdict& a, const app::StarVerdict& b) { return a.t < b.t; }));
    std::size_t outside = 0;
    for (const app::StarVerdict& v : mem.residuals) outside += v.verdict == "outside gyro record" ? 1 : 0;
    EXPECT_EQ(outside, stars - [&] {
      std::size_t n = 0;
      for (const StarExposure& e : inside) n += e.stars.size();
      return n;
    }());
    // And the files, streamed from disk, are those of the rows in memory.
    app::write_estimate(tmp.path / "mem.csv", data.info, mem, app::OutputFormat::csv);
    app::write_residuals(tmp.path / "mem_res.csv", data.info, mem.residuals);
    const app::EstimateResult s =
        app::estimate_files(dir, o, tmp.path / "s.csv", app::OutputFormat::csv, tmp.path / "s_res.csv");
    EXPECT_EQ(s.row_count, mem.rows.size());
    EXPECT_EQ(s.solver_summary, mem.solver_summary);
    EXPECT_TRUE(slurp(tmp.path / "mem.csv") == slurp(tmp.path / "s.csv"));
    EXPECT_TRUE(slurp(tmp.path / "mem_res.csv") == slurp(tmp.path / "s_res.csv"));
  }
}

}  // namespace
}  // namespace hamilton
