#include "commands.hpp"

#include <hamilton/sky/catalog.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/sim/simulate.hpp>

#include <fmt/core.h>

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

namespace hamilton::cli {

namespace {

struct SimulateOptions {
  std::string scenario;
  std::string out;
  std::uint64_t seed = 1;
  std::string catalog;
  bool list = false;
  bool print_scenario = false;
};

// A SCENARIO is a built-in name, else a JSON file. Something that is neither a known name nor
// looks like a path is a usage error (most likely a mistyped name), reported with the list.
std::optional<sim::Scenario> resolve(const std::string& arg, int& exit_code) {
  const std::vector<std::string> names = sim::builtin_scenario_names();
  if (std::find(names.begin(), names.end(), arg) != names.end()) return sim::builtin_scenario(arg);
  std::error_code ec;
  const bool looks_like_file = std::filesystem::exists(arg, ec) || arg.find('/') != std::string::npos ||
                               (arg.size() > 5 && arg.ends_with(".json"));
  if (!looks_like_file) {
    std::string list;
    for (const std::string& n : names) list += (list.empty() ? "" : ", ") + n;
    fmt::print(stderr, "hamilton simulate: error: unknown scenario '{}': not a built-in ({}) and no such file\n", arg,
               list);
    exit_code = 2;
    return std::nullopt;
  }
  return sim::read_scenario(arg);
}

// The files simulate writes into --out DIR (sim::write_simulation) must be writable and must not
// replace its own inputs (the scenario file, the catalog). Returns the exit code, 0 to go on.
int check_output_dir(const SimulateOptions& o) {
  const std::filesystem::path dir(o.out);
  std::error_code ec;
  if (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec)) {
    fmt::print(stderr, "hamilton simulate: error: --out '{}' exists and is not a directory\n", o.out);
    return 2;
  }
  std::vector<io::RunPath> outputs;
  for (const char* name :
       {"false_stars.csv", "outages.csv", "simulation.json", "calibration_truth.json", "gyro.csv", "stars.csv",
        "truth.csv", "dataset.json"}) {
    outputs.push_back({"the output", dir / name});
  }
  for (const io::RunPath& out : outputs) {
    // A dataset is regular files: a FIFO or a device inside DIR is refused like a directory there.
    std::optional<std::string> problem = io::output_file_problem(out.path);
    if (!problem && std::filesystem::exists(out.path, ec)) problem = io::input_file_problem(out.path);
    if (problem) {
      fmt::print(stderr, "hamilton simulate: error: {} '{}' {}; a dataset is made of regular files\n", out.role,
                 out.path.string(), *problem);
      return 2;
    }
  }
  std::vector<io::RunPath> inputs;
  if (std::filesystem::exists(o.scenario, ec)) inputs.push_back({"the scenario file", o.scenario});
  if (!o.catalog.empty()) inputs.push_back({"--catalog", o.catalog});
  if (const std::optional<std::string> conflict = io::find_output_conflict(inputs, outputs)) {
    fmt::print(stderr, "hamilton simulate: error: {}; an output must not overwrite an input\n", *conflict);
    return 2;
  }
  return 0;
}

int run_simulate(const SimulateOptions& o) {
  if (o.list) {
    std::size_t width = 0;
    for (const std::string& n : sim::builtin_scenario_names()) width = std::max(width, n.size());
    for (const std::string& n : sim::builtin_scenario_names()) {
      fmt::print("{:<{}}  {}\n", n, width, sim::builtin_scenario_description(n));
    }
    return 0;
  }
  if (o.scenario.empty()) {
    fmt::print(stderr, "hamilton simulate: error: SCENARIO is required (a built-in name, see --list, or a JSON file)\n");
    return 2;
  }
  // The files of the run are checked before the scenario is read (the scenario may be one of them).
  if (!o.print_scenario && !o.out.empty()) {
    if (const int code = check_output_dir(o); code != 0) return code;
  }
  int code = 0;
  const std::optional<sim::Scenario> scenario = resolve(o.scenario, code);
  if (!scenario) return code;
  if (o.print_scenario) {
    fmt::print("{}", sim::format_scenario(*scenario));
    return 0;
  }
  if (o.out.empty()) {
    fmt::print(stderr, "hamilton simulate: error: --out DIR is required\n");
    return 2;
  }
  // A missing catalog is reported by the loader (with where it looked); other kinds of file here.
  std::error_code ec;
  if (!o.catalog.empty() && std::filesystem::exists(o.catalog, ec)) io::check_regular_input(o.catalog);
  const sky::Catalog catalog = o.catalog.empty() ? sky::Catalog::load() : sky::Catalog::load(o.catalog);
  const sim::SimulatedDataset data = sim::simulate(*scenario, catalog, o.seed);
  sim::write_simulation(o.out, *scenario, data);

  std::size_t stars = 0;
  for (const StarExposure& e : data.exposures) stars += e.stars.size();
  std::size_t sun = 0, earth = 0, empty = 0;
  for (const sim::ExposureRecord& r : data.schedule) {
    sun += r.status == sim::ExposureStatus::sun_excluded;
    earth += r.status == sim::ExposureStatus::earth_excluded;
    empty += r.status == sim::ExposureStatus::no_stars;
  }
  fmt::print("scenario   {} ({:g} s, seed {})\n", scenario->name, scenario->duration, o.seed);
  fmt::print("gyro       {} samples at {:g} Hz\n", data.gyro.size(), scenario->gyro.rate_hz);
  fmt::print("stars      {} exposures, {} stars ({} false)\n", data.exposures.size(), stars, data.false_stars.size());
  fmt::print("outages    {} Sun, {} Earth, {} empty field (of {} scheduled)\n", sun, earth, empty, data.schedule.size());
  fmt::print("wrote      {}\n", o.out);
  return 0;
}

}  // namespace

void add_simulate(CLI::App& app, Registry& registry) {
  auto opts = std::make_shared<SimulateOptions>();
  CLI::App* sub = app.add_subcommand("simulate", "Simulate gyro and star-tracker data into a dataset directory");
  sub->add_option("SCENARIO", opts->scenario, "Built-in scenario name (see --list) or a scenario JSON file");
  sub->add_option("--out,-o", opts->out, "Dataset directory to write (created if missing)");
  sub->add_option("--seed", opts->seed, "Random seed, 0 to 2^64-1 in decimal (same seed, same files)")
      ->check(CLI::Validator(
          [](const std::string& text) -> std::string {
            // CLI11 would turn "-1" into 2^64-1 and saturate out-of-range values; a seed must be
            // exactly the number written.
            std::uint64_t v = 0;
            const char* end = text.data() + text.size();
            const auto [ptr, ec] = std::from_chars(text.data(), end, v, 10);
            if (text.empty() || ec != std::errc() || ptr != end) return "must be a decimal integer from 0 to 2^64-1";
            return {};
          },
          "SEED"))
      ->capture_default_str();
  sub->add_option("--catalog", opts->catalog,
                  "Star catalog file (default: $HAMILTON_CATALOG or data/catalog/stars.dat)");
  sub->add_flag("--list", opts->list, "List the built-in scenarios and exit");
  sub->add_flag("--print-scenario", opts->print_scenario,
                "Print the scenario as JSON (a starting point for your own file) and exit");
  sub->footer(
      "Examples:\n"
      "  hamilton simulate default --out run1 --seed 7\n"
      "  hamilton simulate default --print-scenario > my.json   # edit, then:\n"
      "  hamilton simulate my.json --out run2\n\n"
      "Writes dataset.json, gyro.csv, stars.csv, truth.csv, plus false_stars.csv, outages.csv,\n"
      "simulation.json and calibration_truth.json (docs/simulator.md). Exit codes: 0 success,\n"
      "1 bad input or failure, 2 bad usage.");
  registry[sub] = [opts] { return run_simulate(*opts); };
}

}  // namespace hamilton::cli
