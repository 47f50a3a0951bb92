#include "commands.hpp"
#include <hamilton/app/report.hpp>

#include <hamilton/io/dataset.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/evaluation/evaluate.hpp>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace hamilton::cli {

namespace {

struct EvaluateOptions {
  std::string dataset;
  std::string estimate;
  bool json = false;
  std::string plot_dir;   // empty: no plots
  std::string residuals;  // empty: no residual plot
};

nlohmann::json vec_json(const Eigen::Vector3d& v) { return nlohmann::json::array({v.x(), v.y(), v.z()}); }

// The plots that --plot writes (app/report.hpp names them after the estimate file's stem) must not
// replace an input of the run. Returns the exit code, 0 when the run may go on.
int check_plot_files(const EvaluateOptions& o, const std::filesystem::path& truth) {
  if (o.plot_dir.empty()) return 0;
  std::vector<io::RunPath> inputs = {{"the dataset.json", std::filesystem::path(o.dataset) / "dataset.json"},
                                     {"the truth file", truth},
                                     {"the estimate FILE", o.estimate}};
  if (!o.residuals.empty()) inputs.push_back({"--residuals", o.residuals});
  std::vector<io::RunPath> outputs;
  const std::string stem = std::filesystem::path(o.estimate).stem().string();
  for (const char* kind : {"attitude-error", "bias", "residuals", "nees"}) {
    outputs.push_back({"the plot", std::filesystem::path(o.plot_dir) / (stem + "-" + kind + ".svg")});
  }
  for (const io::RunPath& out : outputs) {
    if (const std::optional<std::string> problem = io::output_file_problem(out.path)) {
      fmt::print(stderr, "hamilton evaluate: error: {} '{}' {}\n", out.role, out.path.string(), *problem);
      return 2;
    }
  }
  if (const std::optional<std::string> conflict = io::find_output_conflict(inputs, outputs)) {
    fmt::print(stderr, "hamilton evaluate: error: {}; a plot must not overwrite an input\n", *conflict);
    return 2;
  }
  return 0;
}

int run_evaluate(const EvaluateOptions& o) {
  const std::filesystem::path dir(o.dataset);
  const io::DatasetInfo info = io::read_dataset_info(dir);
  if (!info.truth_file) {
    fmt::print(stderr, "hamilton evaluate: error: {}: the dataset has no truth file to evaluate against\n",
               (dir / "dataset.json").string());
    return 1;
  }
  // Refused before anything else is read: a FIFO in place of the estimate would block.
  io::check_regular_input(o.estimate);
  if (!o.residuals.empty()) io::check_regular_input(o.residuals);
  if (const int code = check_plot_files(o, dir / *info.truth_file); code != 0) return code;
  // With plots, the evaluation behind them gives the numbers too (one pass over the files, not two).
  EvaluationPlots plots;
  if (!o.plot_dir.empty()) {
    const std::filesystem::path plot_dir(o.plot_dir);
    std::filesystem::create_directories(plot_dir);
    const std::optional<std::filesystem::path> residuals =
        o.residuals.empty() ? std::nullopt : std::optional<std::filesystem::path>(o.residuals);
    plots = write_evaluation_plots(plot_dir, std::filesystem::path(o.estimate).stem().string(), dir / *info.truth_file,
                                   o.estimate, residuals);
  } else {
    plots.summary = evaluation::evaluate_estimate(dir / *info.truth_file, o.estimate);
  }
  const evaluation::EvaluationSummary& s = plots.summary;
  if (o.json) {
    // Schema: docs/cli-json.md, "evaluate".
    nlohmann::json j;
    j["schema"] = "hamilton-evaluate/1";
    j["dataset"] = o.dataset;
    j["estimate"] = o.estimate;
    j["samples"] = s.samples;
    j["skipped_outside_truth"] = s.skipped_outside_truth;
    j["rms_angle_arcsec"] = s.rms_angle_arcsec;
    j["max_angle_arcsec"] = s.max_angle_arcsec;
    j["rms_axis_arcsec"] = vec_json(s.rms_axis_arcsec);
    j["rms_sigma_axis_arcsec"] = vec_json(s.mean_sigma_axis_arcsec);
    j["inside_3sigma_fraction"] = vec_json(s.inside_3sigma_fraction);
    j["mean_nees_attitude"] = s.mean_nees_att;
    j["nees_95_interval"] = nlohmann::json::array({s.nees_interval_low, s.nees_interval_high});
    j["nees_full_covariance"] = s.full_covariance;
    if (s.rms_bias_error_deg_per_h) {
      j["rms_bias_error_deg_per_h"] = *s.rms_bias_error_deg_per_h;
      j["rms_bias_axis_deg_per_h"] = vec_json(*s.rms_bias_axis_deg_per_h);
      j["max_bias_error_deg_per_h"] = *s.max_bias_error_deg_per_h;
    } else {
      j["rms_bias_error_deg_per_h"] = nullptr;
    }
    if (!o.plot_dir.empty()) {
      nlohmann::json files = nlohmann::json::array();
      for (const std::filesystem::path& f : plots.files) files.push_back(f.string());
      j["plots"] = files;
      j["plots_skipped"] = plots.skipped;
    }
    fmt::print("{}\n", j.dump(2));
    return 0;
  }
  fmt::print("samples                {}\n", s.samples);
  if (s.skipped_outside_truth) fmt::print("skipped (outside truth) {}\n", s.skipped_outside_truth);
  fmt::print("attitude error RMS     {:.3f} arcsec   max {:.3f} arcsec\n", s.rms_angle_arcsec, s.max_angle_arcsec);
  fmt::print("per-axis RMS           x {:.3f}  y {:.3f}  z {:.3f} arcsec\n", s.rms_axis_arcsec.x(), s.rms_axis_arcsec.y(),
             s.rms_axis_arcsec.z());
  fmt::print("per-axis reported 1σ   x {:.3f}  y {:.3f}  z {:.3f} arcsec (RMS)\n", s.mean_sigma_axis_arcsec.x(),
             s.mean_sigma_axis_arcsec.y(), s.mean_sigma_axis_arcsec.z());
  fmt::print("inside ±3σ             x {:.1f}%  y {:.1f}%  z {:.1f}%\n", 100 * s.inside_3sigma_fraction.x(),
             100 * s.inside_3sigma_fraction.y(), 100 * s.inside_3sigma_fraction.z());
  fmt::print("mean NEES (3 dof)      {:.3f}   95% interval [{:.3f}, {:.3f}] for independent samples{}\n",
             s.mean_nees_att, s.nees_interval_low, s.nees_interval_high,
             s.full_covariance ? "" : " (diagonal covariance)");
  if (s.rms_bias_error_deg_per_h) {
    fmt::print("bias error RMS         {:.5f} deg/h   max {:.5f} deg/h\n", *s.rms_bias_error_deg_per_h,
               *s.max_bias_error_deg_per_h);
  }
  for (const std::filesystem::path& f : plots.files) fmt::print("plot                   {}\n", f.string());
  for (const std::string& why : plots.skipped) fmt::print("plot skipped           {}\n", why);
  return 0;
}

}  // namespace

void add_evaluate(CLI::App& app, Registry& registry) {
  auto o = std::make_shared<EvaluateOptions>();
  CLI::App* sub = app.add_subcommand("evaluate", "Compare an estimate file with the dataset's truth.csv");
  sub->add_option("DIR", o->dataset, "Dataset directory (hamilton-dataset/1) with a truth file")->required();
  sub->add_option("FILE", o->estimate, "Estimate CSV written by `hamilton estimate`")->required();
  sub->add_flag("--json", o->json, "Print the report as JSON (schema: docs/cli-json.md)");
  CLI::Option* plot = sub->add_option("--plot", o->plot_dir,
                                      "Write SVG plots (attitude error, bias, residuals, NEES) into this directory, "
                                      "created if missing; named after FILE's stem");
  sub->add_option("--residuals", o->residuals, "Residual CSV from `hamilton estimate --residuals`, for the residual plot")
      ->needs(plot);
  sub->footer(
      "Errors: δθ = boxminus(q_true, q_est) in the body frame; NEES uses the full attitude\n"
      "covariance when the estimate has cov_att_* columns.\n\n"
      "Example:\n  hamilton evaluate out/leo est.csv --json\n"
      "  hamilton evaluate out/leo est.csv --plot plots --residuals res.csv");
  registry[sub] = [o] { return run_evaluate(*o); };
}

}  // namespace hamilton::cli
