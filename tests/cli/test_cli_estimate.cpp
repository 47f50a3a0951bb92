// `hamilton estimate` end to end: the program simulates a dataset, estimates it, and the output is
// judged against the simulator's truth with the evaluation library (an independent computation:
// it reads truth.csv and the written estimate file, nothing of the estimator's internals).
#include <hamilton/core/quaternion.hpp>
#include <hamilton/io/aem.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/evaluation/evaluate.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "testing/cli_run.hpp"
#include "testing/temp_dir.hpp"

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <vector>
#include <string>
#include <sys/wait.h>

namespace hamilton {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

using testing::CliRun;
using testing::hamilton;
using testing::q;

// One simulated dataset shared by the tests of this file (simulating is the slow part).
class EstimateCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("hamilton_cli_estimate_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    data_ = root_ / "default";
    const CliRun r = hamilton("simulate default --seed 11 --out " + q(data_));
    ASSERT_EQ(r.code, 0) << r.output;
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  static fs::path root_;
  static fs::path data_;
};
fs::path EstimateCli::root_;
fs::path EstimateCli::data_;

std::set<double> exposure_times(const io::Dataset& d) {
  std::set<double> t;
  for (const StarExposure& e : d.exposures) t.insert(e.t);
  return t;
}

TEST_F(EstimateCli, MekfAndSmootherAreConsistentWithTruthAndTheSmootherIsMoreAccurate) {
  TempDir tmp("est");
  const CliRun mekf = hamilton("estimate " + q(data_) + " --method mekf --out " + q(tmp.path / "mekf.csv"));
  ASSERT_EQ(mekf.code, 0) << mekf.output;
  const CliRun rts = hamilton("estimate " + q(data_) + " --method smoother --out " + q(tmp.path / "rts.csv"));
  ASSERT_EQ(rts.code, 0) << rts.output;

  // One row per distinct exposure time (the filter initializes on the first exposure).
  const io::Dataset data = io::load_dataset(data_);
  const std::set<double> times = exposure_times(data);
  for (const char* name : {"mekf.csv", "rts.csv"}) {
    io::EstimateReader reader(tmp.path / name);
    EXPECT_EQ(reader.extra_columns(), io::kAttitudeCovarianceColumns);
    io::EstimateRow row;
    std::size_t n = 0;
    while (reader.next(row)) {
      EXPECT_TRUE(times.count(row.t)) << name << " t=" << row.t;
      ++n;
    }
    EXPECT_EQ(n, times.size()) << name;
  }

  const evaluation::EvaluationSummary f = evaluation::evaluate_estimate(data_ / "truth.csv", tmp.path / "mekf.csv");
  const evaluation::EvaluationSummary s = evaluation::evaluate_estimate(data_ / "truth.csv", tmp.path / "rts.csv");
  EXPECT_TRUE(f.full_covariance);
  for (int i = 0; i < 3; ++i) {
    // ~1200 correlated samples: loose consistency bounds (the Monte Carlo tests are the strict ones).
    EXPECT_GT(f.inside_3sigma_fraction[i], 0.95) << i;
    EXPECT_GT(s.inside_3sigma_fraction[i], 0.95) << i;
    EXPECT_LT(f.rms_axis_arcsec[i], 2.0 * f.mean_sigma_axis_arcsec[i]) << i;
    EXPECT_LT(s.rms_axis_arcsec[i], 2.0 * s.mean_sigma_axis_arcsec[i]) << i;
  }
  EXPECT_LT(s.rms_angle_arcsec, f.rms_angle_arcsec);
  ASSERT_TRUE(f.rms_bias_error_deg_per_h && s.rms_bias_error_deg_per_h);
  EXPECT_LT(*s.rms_bias_error_deg_per_h, *f.rms_bias_error_deg_per_h);
}

TEST_F(EstimateCli, BatchAgreesWithTheSmootherAndIsConsistent) {
  TempDir tmp("batch");
  ASSERT_EQ(hamilton("estimate " + q(data_) + " --quiet --method smoother --out " + q(tmp.path / "rts.csv")).code, 0);
  const CliRun b = hamilton("estimate " + q(data_) + " --method batch --out " + q(tmp.path / "batch.csv"));
  ASSERT_EQ(b.code, 0) << b.output;
  const evaluation::EvaluationSummary s = evaluation::evaluate_estimate(data_ / "truth.csv", tmp.path / "rts.csv");
  const evaluation::EvaluationSummary e = evaluation::evaluate_estimate(data_ / "truth.csv", tmp.path / "batch.csv");
  // Two independent fixed-interval methods on the same near-linear problem (docs/batch.md).
  EXPECT_NEAR(e.rms_angle_arcsec, s.rms_angle_arcsec, 0.05 * s.rms_angle_arcsec);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(e.mean_sigma_axis_arcsec[i], s.mean_sigma_axis_arcsec[i], 0.02 * s.mean_sigma_axis_arcsec[i]) << i;
    EXPECT_GT(e.inside_3sigma_fraction[i], 0.95) << i;
  }
}

// Windows, their overlap and bias segments from the command line: the 600 s dataset in two
// windows of 400 s, with one bias block per 10 s. The solution stays consistent and as accurate as
// the one-window, per-epoch solution; the bias is piecewise constant outside the overlap.
TEST_F(EstimateCli, BatchWindowsAndBiasSegmentsFromTheCommandLine) {
  TempDir tmp("batchwin");
  ASSERT_EQ(hamilton("estimate " + q(data_) + " --quiet --method batch --out " + q(tmp.path / "one.csv")).code, 0);
  const CliRun b = hamilton("estimate " + q(data_) + " --json --method batch --window 400 --overlap 100 --bias-segment 10 --out " +
                                q(tmp.path / "win.csv"),
                            true);
  ASSERT_EQ(b.code, 0) << b.output;
  const nlohmann::json j = nlohmann::json::parse(b.out);
  EXPECT_NE(j["datasets"][0]["summary"].get<std::string>().find("2 windows"), std::string::npos) << b.out;
  const evaluation::EvaluationSummary one = evaluation::evaluate_estimate(data_ / "truth.csv", tmp.path / "one.csv");
  const evaluation::EvaluationSummary win = evaluation::evaluate_estimate(data_ / "truth.csv", tmp.path / "win.csv");
  EXPECT_NEAR(win.rms_angle_arcsec, one.rms_angle_arcsec, 0.05 * one.rms_angle_arcsec);
  for (int i = 0; i < 3; ++i) EXPECT_GT(win.inside_3sigma_fraction[i], 0.95) << i;
  ASSERT_TRUE(win.rms_bias_error_deg_per_h && one.rms_bias_error_deg_per_h);
  EXPECT_LT(*win.rms_bias_error_deg_per_h, 1.5 * *one.rms_bias_error_deg_per_h);
  // Windows [0, 400] and [200, 600] s (evenly spaced, docs/batch.md). Outside their overlap the
  // bias changes only at 10 s boundaries (t is measured from the first exposure, at 0 s here).
  io::EstimateReader reader(tmp.path / "win.csv");
  io::EstimateRow row, prev;
  std::size_t rows = 0, changes = 0, off_grid = 0;
  while (reader.next(row)) {
    if (rows > 0 && (row.t < 200.0 || prev.t > 400.0) && row.bias_B != prev.bias_B) {
      ++changes;
      if (std::floor(row.t / 10.0) == std::floor(prev.t / 10.0)) ++off_grid;
    }
    prev = row;
    ++rows;
  }
  EXPECT_EQ(rows, 1201u);
  EXPECT_EQ(off_grid, 0u);
  EXPECT_GE(changes, 35u);  // 40 segment starts outside the overlap
}

// The edit report (batch) and the rejection log (MEKF) name the simulator's false stars.
TEST_F(EstimateCli, FalseStarsAreNamedInTheResidualLog) {
  TempDir tmp("false");
  const fs::path data = tmp.path / "fs";
  ASSERT_EQ(hamilton("simulate false-stars --seed 5 --out " + q(data)).code, 0);
  std::set<std::string> truly_false;  // "t,tracker,index"
  {
    std::ifstream in(data / "false_stars.csv");
    std::string line;
    std::getline(in, line);
    while (std::getline(in, line)) truly_false.insert(line.substr(0, line.rfind(',')));
  }
  ASSERT_GT(truly_false.size(), 100u);
  for (const char* method : {"mekf", "batch"}) {
    const fs::path res = tmp.path / (std::string(method) + "-res.csv");
    const CliRun r = hamilton(std::string("estimate ") + q(data) + " --quiet --method " + method + " --out " +
                              q(tmp.path / "e.csv") + " --residuals " + q(res));
    ASSERT_EQ(r.code, 0) << r.output;
    std::ifstream in(res);
    std::string line;
    std::getline(in, line);
    std::size_t rows = 0, hits = 0, alarms = 0;
    while (std::getline(in, line)) {
      ++rows;
      // t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict
      std::vector<std::string> f;
      std::stringstream ss(line);
      for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
      ASSERT_EQ(f.size(), 10u) << line;
      if (f[8] != "1") continue;
      // The log writes t with the shortest round-trip form, as the simulator does.
      if (truly_false.count(f[0] + "," + f[1] + "," + f[2])) {
        ++hits;
      } else {
        ++alarms;
      }
    }
    const double recall = static_cast<double>(hits) / static_cast<double>(truly_false.size());
    const double false_alarm = static_cast<double>(alarms) / static_cast<double>(rows - truly_false.size());
    EXPECT_GE(recall, 0.95) << method;
    EXPECT_LE(false_alarm, 0.01) << method;
  }
}

TEST_F(EstimateCli, AtGyroGivesOneRowPerGyroSampleAfterInitialization) {
  TempDir tmp("gyro");
  const io::Dataset data = io::load_dataset(data_);
  const double t_init = *exposure_times(data).begin();
  std::set<double> gyro_times;
  for (const GyroSample& g : data.gyro) {
    if (g.t >= t_init) gyro_times.insert(g.t);
  }
  for (const char* method : {"mekf", "smoother"}) {
    const fs::path out = tmp.path / (std::string(method) + ".csv");
    const CliRun r = hamilton(std::string("estimate ") + q(data_) + " --at gyro --method " + method + " --out " + q(out));
    ASSERT_EQ(r.code, 0) << r.output;
    io::EstimateReader reader(out);
    io::EstimateRow row;
    std::size_t n = 0;
    while (reader.next(row)) {
      EXPECT_TRUE(gyro_times.count(row.t)) << method << " t=" << row.t;
      ++n;
    }
    // Rows start at the first gyro time at or after initialization.
    EXPECT_GE(n + 1, gyro_times.size()) << method;
    EXPECT_LE(n, gyro_times.size()) << method;
    const evaluation::EvaluationSummary e = evaluation::evaluate_estimate(data_ / "truth.csv", out);
    for (int i = 0; i < 3; ++i) EXPECT_GT(e.inside_3sigma_fraction[i], 0.95) << method << " axis " << i;
  }
}

TEST_F(EstimateCli, AemOutputCarriesTheSameAttitudes) {
  TempDir tmp("aem");
  ASSERT_EQ(hamilton("estimate " + q(data_) + " --quiet --out " + q(tmp.path / "e.csv")).code, 0);
  const CliRun r = hamilton("estimate " + q(data_) + " --quiet --format aem --out " + q(tmp.path / "e.aem"));
  ASSERT_EQ(r.code, 0) << r.output;
  const io::DatasetInfo info = io::read_dataset_info(data_);
  const io::AemMessage msg = io::read_aem(tmp.path / "e.aem", info.epoch);
  ASSERT_EQ(msg.segments.size(), 1u);
  const std::vector<AttitudeSample> aem = io::to_q_inertial_body(msg.segments[0], info.reference_frame);
  io::EstimateReader reader(tmp.path / "e.csv");
  io::EstimateRow row;
  std::size_t k = 0;
  while (reader.next(row)) {
    ASSERT_LT(k, aem.size());
    EXPECT_NEAR(aem[k].t, row.t, 1e-6);
    EXPECT_LT(error_angle(aem[k].q_I_B, row.q_I_B), 1e-12);
    ++k;
  }
  EXPECT_EQ(k, aem.size());
}

TEST_F(EstimateCli, ResidualLogListsEveryStarWithItsVerdict) {
  TempDir tmp("res");
  const CliRun r = hamilton("estimate " + q(data_) + " --quiet --out " + q(tmp.path / "e.csv") + " --residuals " +
                         q(tmp.path / "res.csv"));
  ASSERT_EQ(r.code, 0) << r.output;
  const io::Dataset data = io::load_dataset(data_);
  std::size_t stars = 0;
  for (const StarExposure& e : data.exposures) stars += e.stars.size();
  std::ifstream in(tmp.path / "res.csv");
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict");
  std::size_t rows = 0, rejected = 0;
  while (std::getline(in, line)) {
    ++rows;
    if (line.find(",1,") != std::string::npos && line.find("accepted") == std::string::npos) ++rejected;
  }
  EXPECT_EQ(rows, stars);
  // The default scenario has no false stars: the gate (0.9999 per star) rejects almost nothing.
  EXPECT_LT(rejected, stars / 100 + 2);
}

TEST_F(EstimateCli, SeveralDatasetsAndAManifestWithOneFailureReportEachAndExitOne) {
  TempDir tmp("multi");
  // A second copy with a corrupted gyro record: its failure must not stop the others.
  const fs::path bad = tmp.path / "bad";
  fs::copy(data_, bad, fs::copy_options::recursive);
  {
    std::ofstream g(bad / "gyro.csv", std::ios::app);
    g << "1e9,not-a-number,0,0\n";
  }
  const fs::path manifest = tmp.path / "list.txt";
  {
    std::ofstream m(manifest);
    m << "# datasets\n" << data_.string() << "\n\nbad\n";  // relative to the manifest's directory
  }
  const fs::path outdir = tmp.path / "out";
  const CliRun r = hamilton("estimate --manifest " + q(manifest) + " --out-dir " + q(outdir) + " --json", true);
  EXPECT_EQ(r.code, 1) << r.output;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["schema"], "hamilton-estimate/1");
  EXPECT_EQ(j["failed"], 1);
  ASSERT_EQ(j["datasets"].size(), 2u);
  EXPECT_TRUE(j["datasets"][0]["ok"].get<bool>());
  EXPECT_FALSE(j["datasets"][1]["ok"].get<bool>());
  EXPECT_NE(j["datasets"][1]["error"].get<std::string>().find("gyro.csv:"), std::string::npos)
      << j["datasets"][1]["error"];
  EXPECT_TRUE(fs::exists(outdir / "default.csv"));
  EXPECT_FALSE(fs::exists(outdir / "bad.csv"));
  // Nothing half-written: only the successful output is in the directory.
  std::size_t files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(outdir)) ++files;
  EXPECT_EQ(files, 1u);

  // The same on the command line, with the text summary.
  const CliRun t = hamilton("estimate " + q(data_) + " " + q(bad) + " --out-dir " + q(tmp.path / "out2"));
  EXPECT_EQ(t.code, 1);
  EXPECT_NE(t.output.find("2 datasets, 1 ok, 0 not trustworthy, 1 failed"), std::string::npos) << t.output;
  EXPECT_NE(t.output.find("gyro.csv:"), std::string::npos) << t.output;
}

TEST_F(EstimateCli, BadInputAndBadUsageGiveClearErrorsAndLeaveNoFile) {
  TempDir tmp("err");
  const fs::path out = tmp.path / "e.csv";
  // Bad usage: exit 2.
  EXPECT_EQ(hamilton("estimate " + q(data_)).code, 2);                                  // no --out
  EXPECT_EQ(hamilton("estimate " + q(data_) + " --method kalman --out " + q(out)).code, 2);
  EXPECT_EQ(hamilton("estimate " + q(data_) + " --at sometimes --out " + q(out)).code, 2);
  EXPECT_EQ(hamilton("estimate " + q(data_) + " " + q(data_) + " --out " + q(out)).code, 2);
  EXPECT_EQ(hamilton("estimate --out " + q(out)).code, 2);
  // Numbers that are not finite, or out of range, are bad usage too (CLI11's own checks pass NaN).
  // Numbers are read as the data files read them: decimal only (0x10 is not 16).
  for (const char* bad_number : {"--bias-segment nan", "--bias-segment -1", "--loss-scale nan", "--loss-scale 0",
                                 "--window inf", "--edit-sigma nan", "--overlap -5", "--loss-scale 0x10",
                                 "--edit-sigma 0.5", "--window 1e3x"}) {
    const CliRun r = hamilton("estimate " + q(data_) + " --method batch " + bad_number + " --out " + q(out));
    EXPECT_EQ(r.code, 2) << bad_number << ": " << r.output;
    EXPECT_NE(r.output.find("must be "), std::string::npos) << bad_number << ": " << r.output;
    EXPECT_NE(r.output.find("decimal number"), std::string::npos) << bad_number << ": " << r.output;
  }
  // Option combinations are checked before any data is read: a dataset that does not exist still
  // gives exit 2 for the options, not 1 for the dataset.
  {
    const CliRun r = hamilton("estimate " + q(tmp.path / "nowhere") + " --method batch --window 60 --out " + q(out));
    EXPECT_EQ(r.code, 2) << r.output;
    EXPECT_NE(r.output.find("--window 60 must be 0 (one window) or longer than --overlap 600"), std::string::npos)
        << r.output;
  }
  EXPECT_FALSE(fs::exists(out));
  // Bad input: exit 1, FILE:LINE message, no output file.
  const fs::path bad = tmp.path / "bad";
  fs::copy(data_, bad, fs::copy_options::recursive);
  {
    std::ofstream s(bad / "stars.csv", std::ios::app);
    s << "1e9,unknown-tracker,1,0,0,1,0,0\n";
  }
  const CliRun r = hamilton("estimate " + q(bad) + " --out " + q(out));
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.output.find("stars.csv:"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  const CliRun missing = hamilton("estimate " + q(tmp.path / "nowhere") + " --out " + q(out));
  EXPECT_EQ(missing.code, 1);
  EXPECT_NE(missing.output.find("dataset.json"), std::string::npos) << missing.output;
  EXPECT_FALSE(fs::exists(out));
  // An existing output survives a failed run byte for byte.
  {
    std::ofstream o(out);
    o << "previous\n";
  }
  EXPECT_EQ(hamilton("estimate " + q(bad) + " --out " + q(out)).code, 1);
  std::ifstream in(out);
  std::stringstream content;
  content << in.rdbuf();
  EXPECT_EQ(content.str(), "previous\n");
}

// A dataset.json whose star σ is 580 times too small (5e-8 rad declared, 2.9e-5 rad simulated): every
// method writes its estimate, but none may exit 0 with it (it used to: "NOT CONVERGED" with "ok": true,
// and a star RMS of 5481).
TEST_F(EstimateCli, AnEstimateTheModelRejectsExitsThreeWithItsReasons) {
  TempDir tmp("poor");
  const fs::path bad = tmp.path / "bad";
  fs::copy(data_, bad, fs::copy_options::recursive);
  {
    std::ifstream in(bad / "dataset.json");
    std::stringstream text;
    text << in.rdbuf();
    nlohmann::json j = nlohmann::json::parse(text.str());
    for (auto& t : j["star_trackers"]) t["sigma"] = 5e-8;
    std::ofstream(bad / "dataset.json") << j.dump(2);
  }
  for (const char* method : {"mekf", "batch"}) {
    const fs::path out = tmp.path / (std::string(method) + ".csv");
    // --quiet silences the summary, not the distrust.
    const CliRun r = hamilton("estimate " + q(bad) + " --method " + method + " --window 0 --quiet --out " + q(out));
    EXPECT_EQ(r.code, 3) << method << ": " << r.output;
    EXPECT_TRUE(fs::exists(out)) << method;  // the estimate is still written
    EXPECT_NE(r.output.find("but not trustworthy"), std::string::npos) << method << ": " << r.output;
    // The fit test or the rejected fraction (the fault monitor may isolate the trackers whose stars
    // the model rejects, which leaves the filter few stars, almost all rejected).
    EXPECT_TRUE(r.output.find("the residuals do not fit the model") != std::string::npos ||
                r.output.find("tested measurements") != std::string::npos)
        << method << ": " << r.output;
  }
  const CliRun j = hamilton("estimate " + q(bad) + " --method smoother --json --out " + q(tmp.path / "s.csv"), true);
  EXPECT_EQ(j.code, 3) << j.output;
  const nlohmann::json doc = nlohmann::json::parse(j.out);
  EXPECT_EQ(doc["untrustworthy"], 1);
  EXPECT_FALSE(doc["datasets"][0]["ok"].get<bool>());
  EXPECT_FALSE(doc["datasets"][0]["distrust"].empty());
  const nlohmann::json& fit = doc["datasets"][0]["fit"];
  EXPECT_TRUE(fit["normalized_rms"].get<double>() > fit["limit_rms"].get<double>() ||
              fit["rejected"].get<double>() > 0.25 * fit["tested"].get<double>())
      << fit.dump();
  // --accept-poor-fit: exit 0 for a user who wants the file anyway, still with the warning.
  const CliRun a = hamilton("estimate " + q(bad) + " --accept-poor-fit --quiet --out " + q(tmp.path / "a.csv"));
  EXPECT_EQ(a.code, 0) << a.output;
  EXPECT_NE(a.output.find("warning"), std::string::npos) << a.output;
  // The clean dataset passes the same test with every method (no false alarm; its normalized RMS
  // is within a few percent of 1, the theory's value).
  for (const char* method : {"mekf", "batch"}) {
    const CliRun c = hamilton("estimate " + q(data_) + " --method " + method + " --json --out " +
                              q(tmp.path / (std::string("clean-") + method + ".csv")), true);
    EXPECT_EQ(c.code, 0) << method << ": " << c.output;
    const nlohmann::json cj = nlohmann::json::parse(c.out);
    EXPECT_NEAR(cj["datasets"][0]["fit"]["normalized_rms"].get<double>(), 1.0, 0.05) << method;
    EXPECT_TRUE(cj["datasets"][0]["distrust"].empty()) << method;
  }
}

TEST_F(EstimateCli, HelpShowsAnExample) {
  const CliRun r = hamilton("estimate --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.output.find("Example"), std::string::npos);
  EXPECT_NE(r.output.find("--method"), std::string::npos);
}

}  // namespace
}  // namespace hamilton

namespace hamilton {
namespace {

// `hamilton demo`: every estimator in one table, the plots, and numbers that an independent
// `hamilton evaluate` of the files it wrote reproduces.
TEST(DemoCli, PrintsTheComparisonTableAndWritesThePlots) {
  TempDir tmp("demo");
  const fs::path out = tmp.path / "demo";
  const CliRun r = hamilton("demo --quiet --out " + q(out), true);
  ASSERT_EQ(r.code, 0) << r.output;
  std::map<std::string, double> rms;
  std::istringstream lines(r.out);
  for (std::string line; std::getline(lines, line);) {
    for (const char* m : {"mekf", "smoother", "batch"}) {
      const std::string name = m;
      if (line.rfind(name + " ", 0) == 0) rms[name] = std::stod(line.substr(name.size()));
    }
  }
  ASSERT_EQ(rms.size(), 3u) << r.out;
  EXPECT_EQ(hamilton("demo --quiet --scenario no-such --out " + q(tmp.path / "x")).code, 2);
  EXPECT_LT(rms["smoother"], rms["mekf"]);
  EXPECT_LT(rms["batch"], rms["mekf"]);
  for (const char* m : {"mekf", "smoother", "batch"}) {
    const CliRun e = hamilton("evaluate " + q(out / "data") + " " + q(out / (std::string(m) + ".csv")) + " --json", true);
    ASSERT_EQ(e.code, 0) << e.output;
    const nlohmann::json j = nlohmann::json::parse(e.out);
    EXPECT_NEAR(j["rms_angle_arcsec"].get<double>(), rms[m], 0.0005 + 1e-9) << m;  // the table prints 3 decimals
    for (const char* kind : {"attitude-error", "bias", "residuals", "nees"}) {
      const fs::path svg = out / "plots" / (std::string(m) + "-" + kind + ".svg");
      EXPECT_TRUE(fs::exists(svg)) << svg;
      EXPECT_GT(fs::file_size(svg), 1000u) << svg;
    }
  }
}

}  // namespace
}  // namespace hamilton
