// The hamilton program's subcommands. Each add_* registers a CLI11 subcommand and the function
// that runs it; the function returns the process exit code (0 success, 1 bad input or failure,
// 2 bad usage; see docs/dataset-format.md).
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <map>

namespace hamilton::cli {

using Runner = std::function<int()>;
using Registry = std::map<const CLI::App*, Runner>;

/// `hamilton demo`: the main job on its built-in default.
void add_demo(CLI::App& app, Registry& registry);
void add_point(CLI::App& app, Registry& registry);  // `hamilton point`: gimbal angles for an ECI/ECR target
/// `hamilton evaluate DIR FILE`: accuracy of an estimate against the dataset's truth.csv.
void add_evaluate(CLI::App& app, Registry& registry);
/// `hamilton estimate DIR... --method mekf|smoother|batch --out FILE`: run an estimator on datasets.
void add_estimate(CLI::App& app, Registry& registry);
/// `hamilton simulate SCENARIO --out DIR [--seed N]`: the sensor simulator (docs/simulator.md).
void add_simulate(CLI::App& app, Registry& registry);
/// `hamilton import --mapping MAP.json --out DIR`: exported telemetry CSV to a dataset (docs/import.md).
void add_import(CLI::App& app, Registry& registry);

}  // namespace hamilton::cli
