// sim::write_simulation publishes its eight files together: a failure while the dataset is being
// staged leaves every file of the previous run as it was (simulation.json included, which used to
// be published first and then described another seed than the data), and no temporaries.
#include <hamilton/sim/simulate.hpp>

#include "testing/temp_dir.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

namespace hamilton::sim {
namespace {

namespace fs = std::filesystem;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::string> list_dir(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// A small hand-made run (no catalog needed): two gyro samples, one exposure of one star.
SimulatedDataset tiny_run(std::uint64_t seed) {
  SimulatedDataset d;
  d.seed = seed;
  d.info.name = "tiny";
  d.info.epoch = "2026-03-20T00:00:00Z";
  d.info.reference_frame = "ICRF";
  d.info.truth_file = "truth.csv";
  d.info.trackers = {StarTracker{"st1", Quaternion::identity(), 1e-5}};
  d.info.gyro.arw = 1e-6;
  const double rate = 1e-3 * static_cast<double>(seed);
  d.gyro = {{0.0, Eigen::Vector3d(rate, 0, 0)}, {1.0, Eigen::Vector3d(rate, 0, 0)}};
  StarObservation s;
  s.sigma = 1e-5;
  d.exposures = {StarExposure{0.5, 0, {s}}};
  d.truth = {{0.0, Quaternion::identity(), Eigen::Vector3d(0, 0, 0)},
             {1.0, Quaternion::identity(), Eigen::Vector3d(0, 0, 0)}};
  d.schedule = {ExposureRecord{0.5, 0, ExposureStatus::ok, 1, 1.0, 1.0}};
  return d;
}

TEST(WriteSimulation, FailureWhileStagingTheDatasetPublishesNothing) {
  hamilton::testing::TempDir dir("write_simulation");
  const Scenario scenario = builtin_scenario("default");
  write_simulation(dir.path, scenario, tiny_run(1));
  const std::vector<std::string> names = list_dir(dir.path);
  ASSERT_EQ(names, (std::vector<std::string>{"calibration_truth.json", "dataset.json", "false_stars.csv", "gyro.csv",
                                             "outages.csv", "simulation.json", "stars.csv", "truth.csv"}));
  std::vector<std::string> before;
  for (const std::string& n : names) before.push_back(read_text(dir.path / n));

  // Seed 2, with a star vector the stars writer refuses: the extra files and gyro.csv are staged
  // by then, and must not be published.
  SimulatedDataset bad = tiny_run(2);
  bad.exposures[0].stars[0].r_I = Eigen::Vector3d(0, 0, 2);
  EXPECT_THROW(write_simulation(dir.path, scenario, bad), std::invalid_argument);
  EXPECT_EQ(list_dir(dir.path), names);
  for (std::size_t i = 0; i < names.size(); ++i) EXPECT_EQ(read_text(dir.path / names[i]), before[i]) << names[i];

  // The good seed-2 run replaces every file, and simulation.json names its seed.
  write_simulation(dir.path, scenario, tiny_run(2));
  EXPECT_EQ(list_dir(dir.path), names);
  EXPECT_NE(read_text(dir.path / "simulation.json").find("\"seed\": 2"), std::string::npos);
  EXPECT_NE(read_text(dir.path / "gyro.csv"), before[2]);
}

}  // namespace
}  // namespace hamilton::sim
