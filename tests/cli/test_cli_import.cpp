// `hamilton import` end to end: the shipped example exports become datasets that io::load_dataset
// reads back; bad input is refused with FILE:LINE and leaves the output directory as it was (not
// created, or with its old files); the --json report.
#include <hamilton/io/dataset.hpp>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "testing/cli_run.hpp"
#include "testing/temp_dir.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace hamilton {
namespace {

namespace fs = std::filesystem;
using testing::CliRun;
using testing::hamilton;
using testing::q;
using testing::TempDir;

const fs::path kExamples = HAMILTON_EXAMPLES_DIR;

std::string read_text(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

void write_text(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  f << text;
}

// The ground-station example copied into `dir`, with line `line` (1-based) of the export replaced.
void copy_ground_station(const fs::path& dir, std::size_t line = 0, const std::string& replacement = "") {
  fs::copy_file(kExamples / "ground_station_mapping.json", dir / "map.json");
  std::istringstream in(read_text(kExamples / "ground_station_pass.csv"));
  std::string out, l;
  for (std::size_t n = 1; std::getline(in, l); ++n) out.append(n == line ? replacement : l).append("\n");
  write_text(dir / "ground_station_pass.csv", out);
}

TEST(ImportCli, TheGroundStationExampleBecomesADataset) {
  TempDir t("cli_import");
  const fs::path out = t.path / "pass";
  const CliRun r = hamilton("import --mapping " + q(kExamples / "ground_station_mapping.json") + " --out " + q(out));
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("line 103 repeats line 102"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("lines 203-204"), std::string::npos) << r.output;
  const io::Dataset d = io::load_dataset(out);
  EXPECT_EQ(d.info.epoch, "2026-03-20T00:00:00Z");
  EXPECT_EQ(d.gyro.size(), 361u);
  EXPECT_EQ(d.attitudes.size(), 361u);
  EXPECT_TRUE(d.exposures.empty());
}

TEST(ImportCli, TheGpsExampleNeedsSortAndThenBecomesADataset) {
  TempDir t("cli_import");
  const fs::path out = t.path / "obc";
  const std::string map = q(kExamples / "obc_gps_mapping.json");
  CliRun r = hamilton("import --mapping " + map + " --out " + q(out));
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("obc_gyro.csv:126: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("obc_gyro.csv:125"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  r = hamilton("import --mapping " + map + " --out " + q(out) + " --sort");
  ASSERT_EQ(r.code, 0) << r.output;
  const io::Dataset d = io::load_dataset(out);
  EXPECT_EQ(d.gyro.size(), 401u);
  EXPECT_EQ(d.attitudes.size(), 162u);
  EXPECT_NEAR(d.gyro.back().t, 40.0, 1e-6);  // 40 SI seconds across the leap second
}

// From the export to an estimate in two commands: every method runs on the imported dataset, and
// the fit statistic (3 dof per tracker attitude, the σ the mapping declares) is near 1, which a
// wrong unit, quaternion order or direction would break by orders of magnitude.
TEST(ImportCli, TheImportedExamplesAreEstimatedByEveryMethod) {
  TempDir t("cli_import");
  const fs::path a = t.path / "pass";
  ASSERT_EQ(hamilton("import --mapping " + q(kExamples / "ground_station_mapping.json") + " --out " + q(a)).code, 0);
  const fs::path b = t.path / "obc";
  ASSERT_EQ(hamilton("import --mapping " + q(kExamples / "obc_gps_mapping.json") + " --sort --out " + q(b)).code, 0);
  for (const fs::path& dir : {a, b}) {
    for (const std::string method : {"mekf", "smoother", "batch"}) {
      const CliRun r = hamilton("estimate " + q(dir) + " --method " + method + " --json --out " + q(dir / (method + ".csv")), true);
      ASSERT_EQ(r.code, 0) << dir << " " << method << ": " << r.output;
      const nlohmann::json d = nlohmann::json::parse(r.out)["datasets"][0];
      EXPECT_GT(d["attitudes_used"].get<int>(), 100) << dir << " " << method;
      EXPECT_GT(d["fit"]["normalized_rms"].get<double>(), 0.7) << dir << " " << method;
      EXPECT_LT(d["fit"]["normalized_rms"].get<double>(), 1.3) << dir << " " << method;
    }
  }
}

TEST(ImportCli, BadInputIsRefusedWithFileLineAndNothingIsWritten) {
  TempDir t("cli_import");
  copy_ground_station(t.path, 50,
                      "1048,2026-03-20T00:00:09.600Z,KIR,-4.4e-04,nan,-3.7e-04,0.65,0.37,0.57,0.33");
  const fs::path out = t.path / "new";
  CliRun r = hamilton("import --mapping " + q(t.path / "map.json") + " --out " + q(out));
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("ground_station_pass.csv:50: column \"gyro_y_dps\""), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));

  // An existing dataset directory keeps its files.
  fs::create_directories(out);
  write_text(out / "dataset.json", "old");
  r = hamilton("import --mapping " + q(t.path / "map.json") + " --out " + q(out) + " --json");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_EQ(read_text(out / "dataset.json"), "old");
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 1);

  // --drop-invalid drops and lists the row.
  r = hamilton("import --mapping " + q(t.path / "map.json") + " --out " + q(out) + " --drop-invalid");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("line 50: column gyro_y_dps"), std::string::npos) << r.output;
  EXPECT_EQ(io::load_dataset(out).gyro.size(), 360u);
}

TEST(ImportCli, JsonReport) {
  TempDir t("cli_import");
  CliRun r = hamilton("import --check --json --mapping " + q(kExamples / "ground_station_mapping.json"), true);
  ASSERT_EQ(r.code, 0) << r.output;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["schema"], "hamilton-import/1");
  EXPECT_EQ(j["ok"], true);
  EXPECT_EQ(j["written"], false);
  const nlohmann::json& g = j["report"]["sources"][0];
  EXPECT_EQ(g["source"], "gyro");
  EXPECT_EQ(g["rows_read"], 362);
  EXPECT_EQ(g["rows_kept"], 361);
  EXPECT_EQ(g["duplicates"][0]["line"], 103);
  EXPECT_EQ(g["duplicates"][0]["original_line"], 102);
  EXPECT_EQ(g["gaps"].size(), 1u);
  EXPECT_EQ(j["report"]["sources"][1]["source"], "tracker st1");

  copy_ground_station(t.path, 60, "");
  r = hamilton("import --json --mapping " + q(t.path / "map.json") + " --out " + q(t.path / "x"), true);
  EXPECT_EQ(r.code, 1) << r.output;
  const nlohmann::json e = nlohmann::json::parse(r.out);
  EXPECT_EQ(e["ok"], false);
  EXPECT_NE(e["error"].get<std::string>().find("ground_station_pass.csv:60: "), std::string::npos) << e.dump();
  EXPECT_FALSE(fs::exists(t.path / "x"));
}

TEST(ImportCli, UsageErrors) {
  TempDir t("cli_import");
  const std::string map = q(kExamples / "ground_station_mapping.json");
  EXPECT_EQ(hamilton("import --out " + q(t.path / "x")).code, 2);
  EXPECT_EQ(hamilton("import --mapping " + map).code, 2);  // neither --out nor --check
  EXPECT_EQ(hamilton("import --mapping " + map + " --check --max-gap 0.5").code, 2);
  write_text(t.path / "file", "");
  const CliRun r = hamilton("import --mapping " + map + " --out " + q(t.path / "file"));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("is not a directory"), std::string::npos) << r.output;
  // A mapping that is not a mapping: bad input at its line.
  write_text(t.path / "m.json", "{\n  \"format\": \"hamilton-import/1\",\n  \"nme\": 1\n}\n");
  const CliRun m = hamilton("import --check --mapping " + q(t.path / "m.json"));
  EXPECT_EQ(m.code, 1) << m.output;
  EXPECT_NE(m.output.find("m.json:3: unknown key \"nme\""), std::string::npos) << m.output;
}

}  // namespace
}  // namespace hamilton
