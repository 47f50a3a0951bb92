// `hamilton estimate` on tracker attitudes (issue 14) end to end: a dataset whose only
// measurements are tracker quaternions (the simulator's attitude-output scenario: QUEST solutions
// with their own anisotropic σ) estimated by every method and judged against the simulator's
// truth; the sign of every quaternion flipped changes nothing; an AEM used as a tracker's
// measurements (`--tracker-aem`), made here from the truth with noise of a known covariance; and the
// usage and file errors of that option.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/quaternion.hpp>
#include <hamilton/evaluation/evaluate.hpp>
#include <hamilton/io/aem.hpp>
#include <hamilton/io/dataset.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "testing/cli_run.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

namespace hamilton {
namespace {

namespace fs = std::filesystem;
using testing::CliRun;
using testing::hamilton;
using testing::q;

constexpr double kArcsec = 4.84813681109536e-6;

nlohmann::json read_json(const fs::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

void write_text(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

class AttitudeCli : public ::testing::Test {
 protected:
  // The attitude-output scenario cut to 900 s, and the default scenario (stars) with seed 5.
  static void SetUpTestSuite() {
    root_ = fs::temp_directory_path() / ("hamilton_cli_attitudes_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_);
    const CliRun s = hamilton("simulate attitude-output --print-scenario", true);
    ASSERT_EQ(s.code, 0) << s.output;
    nlohmann::json scenario = nlohmann::json::parse(s.out);
    scenario["duration"] = 900.0;
    const fs::path file = root_ / "att.json";
    std::ofstream(file) << scenario.dump(2);
    attitudes_ = root_ / "att";
    const CliRun r = hamilton("simulate " + q(file) + " --seed 31 --out " + q(attitudes_));
    ASSERT_EQ(r.code, 0) << r.output;
    stars_ = root_ / "stars";
    const CliRun d = hamilton("simulate default --seed 5 --out " + q(stars_));
    ASSERT_EQ(d.code, 0) << d.output;
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(root_, ec);
  }
  static fs::path root_, attitudes_, stars_;
};
fs::path AttitudeCli::root_, AttitudeCli::attitudes_, AttitudeCli::stars_;

// The true q_I_B at t, interpolated (slerp) between the truth samples.
Quaternion truth_at(const std::vector<AttitudeSample>& truth, double t) {
  const auto it = std::lower_bound(truth.begin(), truth.end(), t,
                                   [](const AttitudeSample& a, double x) { return a.t < x; });
  if (it == truth.begin()) return it->q_I_B;
  if (it == truth.end()) return truth.back().q_I_B;
  return slerp((it - 1)->q_I_B, it->q_I_B, (t - (it - 1)->t) / (it->t - (it - 1)->t));
}

// A single run's estimates are correlated in time, so its mean NEES is not the average of
// independent χ²(3) draws; the band is for one run (the Monte Carlo of the accuracy benchmark,
// docs/accuracy.md, is the tight test). A σ understated or overstated by 2× fails it (NEES ×4, ÷4).
void expect_consistent(const fs::path& truth, const fs::path& estimate, const std::string& what) {
  const evaluation::EvaluationSummary e = evaluation::evaluate_estimate(truth, estimate);
  EXPECT_GT(e.samples, 100u) << what;
  EXPECT_GT(e.mean_nees_att, 1.2) << what;
  EXPECT_LT(e.mean_nees_att, 6.0) << what;
  // The reported σ is what the error is: RMS error / RMS σ per axis near 1.
  for (int k = 0; k < 3; ++k) {
    const double ratio = e.rms_axis_arcsec[k] / e.mean_sigma_axis_arcsec[k];
    EXPECT_GT(ratio, 0.6) << what << " axis " << k;
    EXPECT_LT(ratio, 1.6) << what << " axis " << k;
  }
}

TEST_F(AttitudeCli, AttitudeOnlyDatasetIsEstimatedConsistentlyByEveryMethod) {
  const nlohmann::json info = read_json(attitudes_ / "dataset.json");
  ASSERT_FALSE(info.contains("stars")) << info.dump();
  ASSERT_TRUE(info.contains("attitudes")) << info.dump();
  for (const std::string method : {"mekf", "smoother", "batch"}) {
    const fs::path out = root_ / ("att_" + method + ".csv");
    const fs::path res = root_ / ("att_" + method + "_res.csv");
    const CliRun r = hamilton("estimate " + q(attitudes_) + " --method " + method + " --out " + q(out) +
                                  " --residuals " + q(res) + " --json",
                              true);
    ASSERT_EQ(r.code, 0) << method << ": " << r.output;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    const nlohmann::json& d = j["datasets"][0];
    EXPECT_EQ(d["stars_used"], 0) << method;
    EXPECT_GT(d["attitudes_used"].get<int>(), 1000) << method;
    EXPECT_GT(d["fit"]["attitudes"].get<int>(), 1000) << method;
    // The fit statistic over 3 dof per attitude: near 1 for a consistent model.
    EXPECT_GT(d["fit"]["normalized_rms"].get<double>(), 0.7) << method;
    EXPECT_LT(d["fit"]["normalized_rms"].get<double>(), 1.3) << method;
    expect_consistent(attitudes_ / "truth.csv", out, method);
    // The residual log has the attitude rows, with the boresight component.
    const std::string log = read_text(res);
    EXPECT_EQ(log.rfind("t,tracker,index,star_id,res_x,res_y,sigma,nis,rejected,verdict,kind,res_z\n", 0), 0u)
        << method;
    EXPECT_NE(log.find(",attitude,"), std::string::npos) << method;
  }
}

TEST_F(AttitudeCli, TheSignOfAMeasuredQuaternionDoesNotMatter) {
  // Every other row's quaternion negated (q and −q are the same attitude).
  const fs::path flipped = root_ / "flipped";
  fs::create_directories(flipped);
  for (const auto& f : fs::directory_iterator(attitudes_)) fs::copy_file(f.path(), flipped / f.path().filename());
  const nlohmann::json info = read_json(attitudes_ / "dataset.json");
  const std::string name = info["attitudes"]["file"];
  std::istringstream in(read_text(attitudes_ / name));
  std::string line, out;
  std::getline(in, line);
  out += line + "\n";
  std::size_t row = 0;
  while (std::getline(in, line)) {
    if (row++ % 2 == 1) {
      // Columns t,tracker,qx,qy,qz,qw[,…]: negate fields 2..5.
      std::vector<std::string> fields;
      std::stringstream ss(line);
      std::string f;
      while (std::getline(ss, f, ',')) fields.push_back(f);
      ASSERT_GE(fields.size(), 6u);
      for (std::size_t k = 2; k < 6; ++k) {
        fields[k] = fields[k][0] == '-' ? fields[k].substr(1) : "-" + fields[k];
      }
      line.clear();
      for (std::size_t k = 0; k < fields.size(); ++k) line += (k ? "," : "") + fields[k];
    }
    out += line + "\n";
  }
  write_text(flipped / name, out);
  for (const std::string method : {"smoother", "batch"}) {
    const fs::path a = root_ / ("sign_a_" + method + ".csv");
    const fs::path b = root_ / ("sign_b_" + method + ".csv");
    ASSERT_EQ(hamilton("estimate " + q(attitudes_) + " --quiet --method " + method + " --out " + q(a)).code, 0);
    ASSERT_EQ(hamilton("estimate " + q(flipped) + " --quiet --method " + method + " --out " + q(b)).code, 0);
    std::vector<io::EstimateRow> ra, rb;
    io::EstimateRow row;
    for (io::EstimateReader ea(a); ea.next(row);) ra.push_back(row);
    for (io::EstimateReader eb(b); eb.next(row);) rb.push_back(row);
    ASSERT_EQ(ra.size(), rb.size()) << method;
    double worst = 0.0;
    for (std::size_t i = 0; i < ra.size(); ++i) worst = std::max(worst, error_angle(ra[i].q_I_B, rb[i].q_I_B));
    EXPECT_LT(worst, 1e-6 * kArcsec) << method;
  }
}

// The default scenario's record with a third tracker, "aem", whose measurements are an AEM of
// tracker quaternions made here from the truth: q_I_S = q_I_B ⊗ q_B_S ⊗ Exp(v), v ~ N(0, diag(σ²))
// in S, at 1 Hz.
class TrackerAemCli : public AttitudeCli {
 protected:
  static fs::path make_aem_dataset(const std::string& name, const Eigen::Vector3d& sigma, bool declare_sigma) {
    const fs::path dir = root_ / name;
    fs::create_directories(dir);
    nlohmann::json info = read_json(stars_ / "dataset.json");
    nlohmann::json tracker = info["star_trackers"][0];
    tracker["id"] = "aem";
    if (declare_sigma) tracker["attitude_sigma"] = {sigma.x(), sigma.y(), sigma.z()};
    info["star_trackers"].push_back(tracker);
    std::ofstream(dir / "dataset.json") << info.dump(2);
    for (const std::string& f :
         std::vector<std::string>{info["gyro"]["file"], info["stars"]["file"], info["truth"]["file"]}) {
      fs::copy_file(stars_ / f, dir / f);
    }
    return dir;
  }
  static fs::path make_aem(const fs::path& dir, const Eigen::Vector3d& sigma, const std::string& inertial_frame) {
    const io::Dataset d = io::load_dataset(dir);
    const Quaternion q_B_S = d.info.trackers.back().q_B_S;
    std::mt19937_64 rng(77);
    std::normal_distribution<double> n(0.0, 1.0);
    std::vector<AttitudeSample> samples;
    for (double t = 1.0; t < d.truth.back().t - 1.0; t += 1.0) {
      const Eigen::Vector3d v(sigma.x() * n(rng), sigma.y() * n(rng), sigma.z() * n(rng));
      samples.push_back({t, truth_at(d.truth, t) * q_B_S * Exp(v), std::nullopt});
    }
    io::AemWriteOptions o;
    o.inertial_frame = inertial_frame;
    o.body_frame = "STAR_TRACKER_AEM";
    const fs::path file = dir / "tracker.aem";
    std::ofstream out(file);
    io::write_aem(out, samples, d.info.epoch, o);
    return file;
  }
};

TEST_F(TrackerAemCli, AnAemIsATrackersMeasurement) {
  // More precise than the stars across the boresight, weaker about it: the estimate must use it
  // with its own covariance (consistent NEES) and gain from it (smaller error and σ).
  const Eigen::Vector3d sigma(1 * kArcsec, 1 * kArcsec, 8 * kArcsec);
  const fs::path dir = make_aem_dataset("aem_ok", sigma, true);
  const nlohmann::json info = read_json(dir / "dataset.json");
  const fs::path aem = make_aem(dir, sigma, info["reference_frame"]);
  for (const std::string method : {"mekf", "smoother", "batch"}) {
    const fs::path out = root_ / ("aem_" + method + ".csv");
    const CliRun r = hamilton("estimate " + q(dir) + " --tracker-aem aem=" + q(aem) + " --method " + method +
                                  " --out " + q(out) + " --json",
                              true);
    ASSERT_EQ(r.code, 0) << method << ": " << r.output;
    const nlohmann::json j = nlohmann::json::parse(r.out);
    EXPECT_GT(j["datasets"][0]["attitudes_used"].get<int>(), 500) << method;
    EXPECT_GT(j["datasets"][0]["stars_used"].get<int>(), 5000) << method;
    expect_consistent(dir / "truth.csv", out, method);
    const fs::path plain = root_ / ("aem_plain_" + method + ".csv");
    ASSERT_EQ(hamilton("estimate " + q(dir) + " --quiet --method " + method + " --out " + q(plain)).code, 0);
    const evaluation::EvaluationSummary with = evaluation::evaluate_estimate(dir / "truth.csv", out);
    const evaluation::EvaluationSummary without = evaluation::evaluate_estimate(dir / "truth.csv", plain);
    EXPECT_LT(with.mean_sigma_axis_arcsec.norm(), 0.9 * without.mean_sigma_axis_arcsec.norm()) << method;
    EXPECT_LT(with.rms_angle_arcsec, without.rms_angle_arcsec) << method;
  }
}

TEST_F(TrackerAemCli, BadTrackerAemUsesAreRefused) {
  const Eigen::Vector3d sigma(10 * kArcsec, 10 * kArcsec, 60 * kArcsec);
  const fs::path dir = make_aem_dataset("aem_bad", sigma, false);
  const nlohmann::json info = read_json(dir / "dataset.json");
  const fs::path aem = make_aem(dir, sigma, info["reference_frame"]);
  const fs::path out = root_ / "aem_bad.csv";
  // Usage: no '='.
  CliRun r = hamilton("estimate " + q(dir) + " --tracker-aem " + q(aem) + " --out " + q(out));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("expected ID=FILE"), std::string::npos) << r.output;
  // A tracker that dataset.json does not declare.
  r = hamilton("estimate " + q(dir) + " --tracker-aem nosuch=" + q(aem) + " --out " + q(out));
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("'nosuch' is not declared"), std::string::npos) << r.output;
  // A tracker without attitude_sigma: the AEM has no covariance.
  r = hamilton("estimate " + q(dir) + " --tracker-aem aem=" + q(aem) + " --out " + q(out));
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("declares no attitude_sigma"), std::string::npos) << r.output;
  // An AEM in another inertial frame: FILE:LINE of its segment.
  const fs::path ok = make_aem_dataset("aem_frame", sigma, true);
  const fs::path other = make_aem(ok, sigma, "EME2000_OTHER");
  r = hamilton("estimate " + q(ok) + " --tracker-aem aem=" + q(other) + " --out " + q(out));
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("tracker.aem:"), std::string::npos) << r.output;
  // The AEM must not be an output of the same run.
  r = hamilton("estimate " + q(ok) + " --tracker-aem aem=" + q(other) + " --out " + q(other));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace hamilton
