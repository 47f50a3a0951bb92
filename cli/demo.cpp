#include "commands.hpp"
#include <hamilton/app/pipeline.hpp>
#include <hamilton/app/progress.hpp>
#include <hamilton/app/report.hpp>

#include <hamilton/sky/catalog.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/evaluation/evaluate.hpp>
#include <hamilton/sim/simulate.hpp>

#include <fmt/core.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace hamilton::cli {

namespace {

struct DemoOptions {
  std::string out = "hamilton-demo";
  std::string scenario = "default";
  std::uint64_t seed = 1;
  bool quiet = false;
};

struct Row {
  std::string method;
  evaluation::EvaluationSummary s;
  double seconds = 0.0;
  std::size_t rejected = 0;
};

int run_demo(const DemoOptions& o) {
  namespace fs = std::filesystem;
  const fs::path out(o.out);
  const fs::path data_dir = out / "data";
  const fs::path plot_dir = out / "plots";
  Progress progress(!o.quiet);

  const auto t0 = std::chrono::steady_clock::now();
  const sim::Scenario scenario = sim::builtin_scenario(o.scenario);
  const sky::Catalog catalog = sky::Catalog::load(sky::Catalog::default_path());
  progress.update("simulating", -1.0);
  const sim::SimulatedDataset sim = sim::simulate(scenario, catalog, o.seed);
  sim::write_simulation(data_dir, scenario, sim);
  progress.done();
  const double sim_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::size_t stars = 0;
  for (const StarExposure& e : sim.exposures) stars += e.stars.size();
  fmt::print("hamilton demo — scenario '{}': {}\n", scenario.name, sim::builtin_scenario_description(scenario.name));
  fmt::print("simulated with seed {} and the {} star catalog in {:.2f} s: {} gyro samples, {} exposures, {} stars "
             "({} false)\n\n",
             o.seed, catalog.size(), sim_seconds, sim.gyro.size(), sim.exposures.size(), stars,
             sim.false_stars.size());

  const io::Dataset data = io::load_dataset(data_dir, io::TruthLoading::skip);
  fs::create_directories(plot_dir);
  std::vector<Row> rows;
  std::vector<fs::path> plots;
  for (const app::Method method : {app::Method::mekf, app::Method::smoother, app::Method::batch}) {
    app::EstimateOptions options;
    options.method = method;
    options.collect_residuals = true;
    const std::string name = app::to_string(method);
    const app::EstimateResult r =
        app::run_estimator(data, options, [&](std::string_view stage, double f) { progress.update(stage, f); });
    progress.done();
    const fs::path estimate = out / (name + ".csv");
    const fs::path residuals = out / (name + "-residuals.csv");
    app::write_estimate(estimate, data.info, r, app::OutputFormat::csv);
    app::write_residuals(residuals, data.info, r.residuals);
    const EvaluationPlots p = write_evaluation_plots(plot_dir, name, data_dir / "truth.csv", estimate, residuals);
    plots.insert(plots.end(), p.files.begin(), p.files.end());
    rows.push_back(Row{name, p.summary, r.estimate_seconds, r.stars_rejected});
  }

  // One comparison table: errors in arcsec against the simulator's truth, bias in deg/h.
  fmt::print("{:<9} {:>9} {:>9} {:>23} {:>8} {:>17} {:>19} {:>10} {:>9} {:>8}\n", "method", "RMS [\"]", "max [\"]",
             "RMS x / y / z [\"]", "NEES", "NEES 95% interval", "inside ±3σ x/y/z %", "bias [°/h]", "rejected",
             "time [s]");
  for (const Row& r : rows) {
    const evaluation::EvaluationSummary& s = r.s;
    fmt::print("{:<9} {:>9.3f} {:>9.3f} {:>7.3f} {:>7.3f} {:>7.3f} {:>8.2f}    [{:5.2f}, {:5.2f}]   {:>5.1f} {:>5.1f} {:>5.1f} "
               "{:>10.4f} {:>9} {:>8.3f}\n",
               r.method, s.rms_angle_arcsec, s.max_angle_arcsec, s.rms_axis_arcsec.x(), s.rms_axis_arcsec.y(),
               s.rms_axis_arcsec.z(), s.mean_nees_att, s.nees_interval_low, s.nees_interval_high,
               100 * s.inside_3sigma_fraction.x(), 100 * s.inside_3sigma_fraction.y(),
               100 * s.inside_3sigma_fraction.z(), s.rms_bias_error_deg_per_h.value_or(0.0), r.rejected, r.seconds);
  }
  fmt::print("\nNEES: mean attitude NEES (3 dof, full covariance); its interval assumes independent samples, "
             "which successive epochs are not.\n");
  fmt::print("dataset:   {}\nestimates: {}/{{mekf,smoother,batch}}.csv (residual logs beside them)\nplots:     {}/ "
             "({} SVG files: attitude error vs ±3σ, bias vs truth, star residuals, NEES)\n",
             data_dir.string(), out.string(), plot_dir.string(), plots.size());
  fmt::print("evaluate one yourself: hamilton evaluate {} {} --plot {}\n", data_dir.string(),
             (out / "batch.csv").string(), plot_dir.string());
  return 0;
}

}  // namespace

void add_demo(CLI::App& app, Registry& registry) {
  auto o = std::make_shared<DemoOptions>();
  CLI::App* sub = app.add_subcommand(
      "demo", "Simulate the built-in default scenario, run every estimator, compare them and plot the results");
  sub->add_option("--out", o->out, "Directory for the dataset, the estimates and the plots")->capture_default_str();
  sub->add_option("--scenario", o->scenario, "Built-in scenario (see `hamilton simulate --list`)")
      ->check(CLI::IsMember(sim::builtin_scenario_names()))
      ->capture_default_str();
  sub->add_option("--seed", o->seed, "Random seed of the simulation")->capture_default_str();
  sub->add_flag("--quiet", o->quiet, "No progress on stderr");
  sub->footer("Example:\n  hamilton demo\n  hamilton demo --scenario false-stars --out demo-outliers");
  registry[sub] = [o] { return run_demo(*o); };
}

}  // namespace hamilton::cli
