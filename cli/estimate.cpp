#include "commands.hpp"
#include <hamilton/app/pipeline.hpp>
#include <hamilton/app/progress.hpp>

#include <hamilton/io/csv.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <fstream>
#include <map>
#include <optional>
#include <utility>
#include <string>
#include <vector>

namespace hamilton::cli {

namespace {

// Numbers are read as the data files read them (io::csv::parse_number: decimal only, no hex, no
// "nan"/"inf", the whole text), so that "0x10" is not silently 16. CLI11's own PositiveNumber also
// lets "nan" through (every comparison with NaN is false).
CLI::Validator number_validator(bool (*ok)(double), const char* requirement, const char* name) {
  return CLI::Validator(
      [ok, requirement](const std::string& text) -> std::string {
        double x = 0.0;
        if (io::csv::parse_number(text, x) != io::csv::NumberError::none || !ok(x)) return requirement;
        return {};
      },
      name);
}
const CLI::Validator kFinitePositive =
    number_validator([](double x) { return x > 0.0; }, "must be a decimal number > 0", "POSITIVE");
const CLI::Validator kFiniteNonNegative =
    number_validator([](double x) { return x >= 0.0; }, "must be a decimal number >= 0", "NONNEGATIVE");
const CLI::Validator kEditSigma = number_validator([](double x) { return x == 0.0 || x >= 1.0; },
                                                   "must be 0 (no editing) or a decimal number >= 1", "K");

struct EstimateCliOptions {
  std::vector<std::string> datasets;
  std::string manifest;
  // The options are bound straight into `estimate`; the names below are parsed into it by
  // run_estimate. Their defaults are the options' own (app::EstimateOptions), written once.
  app::EstimateOptions estimate;
  std::string method = app::to_string(estimate.method);
  std::string out;
  std::string out_dir;
  std::string at = app::to_string(estimate.at);
  std::string format = "csv";
  std::string residuals;
  std::string loss = app::to_string(estimate.batch.loss);
  bool no_gating = !estimate.mekf.gating;
  bool quiet = false;
  bool json = false;
  bool accept_poor_fit = false;
  std::optional<double> gyro_range_rad_s;
  std::string calibrate;                 // --calibrate LIST (empty: none)
  std::string calibration_in, calibration_out, reference_tracker;
  bool window_given = false;             // --window on the command line (refused with --calibrate)
};

struct Job {
  std::filesystem::path dataset;
  std::filesystem::path out;
};

// The manifest lists one dataset directory per line; blank lines and '#' comments are skipped, and
// relative paths are relative to the manifest's own directory (so a manifest travels with its data).
std::vector<std::string> read_manifest(const std::filesystem::path& file) {
  io::check_regular_input(file);  // a FIFO would block the open
  std::ifstream in(file);
  if (!in) throw InputError(file.string(), 0, "cannot open the manifest");
  std::vector<std::string> dirs;
  std::string line;
  while (std::getline(in, line)) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto last = line.find_last_not_of(" \t\r");
    std::filesystem::path p(line.substr(first, last - first + 1));
    if (p.is_relative()) p = file.parent_path() / p;
    dirs.push_back(p.lexically_normal().string());
  }
  if (dirs.empty()) throw InputError(file.string(), 0, "the manifest lists no dataset directory");
  return dirs;
}

struct Outcome {
  std::string dataset;
  std::string out;
  bool ok = false;
  std::string error;
  app::EstimateResult result;
  std::vector<StarTracker> trackers;  // of the dataset, to name the sensors of faults
  io::DatasetInfo info;               // as estimated (with --calibration-in applied), for the calibration report
  double read_seconds = 0.0;
  double write_seconds = 0.0;
};

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

Outcome run_one(const Job& job, const app::EstimateOptions& options, app::OutputFormat format,
                const std::string& residuals, Progress& progress) {
  Outcome o;
  o.dataset = job.dataset.string();
  o.out = job.out.string();
  try {
    // Streams from the input files to the outputs (the MEKF in bounded memory); the outputs are
    // published together at the end. The estimate's time includes the reading and writing it
    // interleaves; read_seconds is dataset.json's.
    const auto t0 = std::chrono::steady_clock::now();
    io::DatasetInfo info;
    o.result = app::estimate_files(job.dataset, options, job.out, format, residuals,
                                   [&](std::string_view stage, double f) { progress.update(stage, f); },
                                   &o.read_seconds, &info);
    o.trackers = info.trackers;  // to name the trackers of fault reports
    o.info = info;
    o.write_seconds = std::max(0.0, seconds_since(t0) - o.read_seconds - o.result.estimate_seconds);
    progress.done();
    o.ok = true;
  } catch (const std::exception& e) {
    progress.done();
    o.error = e.what();
  }
  return o;
}

// The files a dataset directory contributes to a run: dataset.json and, when it can be read, the
// files it names (a dataset.json that cannot be read fails its own job later, with its error).
void add_dataset_inputs(std::vector<io::RunPath>& inputs, const std::filesystem::path& dir) {
  const std::string of = " of " + dir.string();
  inputs.push_back({"the dataset.json" + of, dir / "dataset.json"});
  try {
    const io::DatasetInfo info = io::read_dataset_info(dir);
    inputs.push_back({"the gyro file" + of, dir / info.gyro_file});
    if (info.stars_file) inputs.push_back({"the stars file" + of, dir / *info.stars_file});
    if (info.truth_file) inputs.push_back({"the truth file" + of, dir / *info.truth_file});
  } catch (const InputError&) {
  }
}

// Usage checks on the files of the run, before any data is read or written: every output can be
// written, and none is an input of the run or another output (compared by device and inode).
// Returns the exit code, 0 when the run may go on.
int check_run_files(const EstimateCliOptions& c, const std::vector<Job>& jobs) {
  // "-" is standard output, which only one of them can use.
  const int to_stdout = (c.out == "-") + (c.residuals == "-") + (c.json ? 1 : 0);
  if (to_stdout > 1) {
    fmt::print(
        stderr, "hamilton estimate: error: {} would all write to standard output\n",
        c.json ? (c.out == "-" ? "--out - and --json" : "--residuals - and --json") : "--out - and --residuals -");
    return 2;
  }
  std::vector<io::RunPath> outputs;
  for (const Job& job : jobs) outputs.push_back({c.out.empty() ? "the output" : "--out", job.out});
  if (!c.residuals.empty()) outputs.push_back({"--residuals", c.residuals});
  if (!c.calibration_out.empty()) outputs.push_back({"--calibration-out", c.calibration_out});
  for (const io::RunPath& out : outputs) {
    if (out.path == "-") continue;
    if (const std::optional<std::string> problem = io::output_file_problem(out.path)) {
      fmt::print(stderr, "hamilton estimate: error: {} '{}' {}; give a file name\n", out.role, out.path.string(),
                 *problem);
      return 2;
    }
  }
  std::vector<io::RunPath> inputs;
  if (!c.manifest.empty()) inputs.push_back({"--manifest", c.manifest});
  if (!c.calibration_in.empty()) inputs.push_back({"--calibration-in", c.calibration_in});
  for (const Job& job : jobs) add_dataset_inputs(inputs, job.dataset);
  if (const std::optional<std::string> conflict = io::find_output_conflict(inputs, outputs)) {
    fmt::print(stderr, "hamilton estimate: error: {}; an output must not overwrite an input or another output\n",
               *conflict);
    return 2;
  }
  return 0;
}

// The faults of one dataset as --json objects (docs/cli-json.md, docs/faults.md).
nlohmann::json faults_json(const app::EstimateResult& r, const std::vector<StarTracker>& trackers) {
  nlohmann::json list = nlohmann::json::array();
  for (const FaultEvent& e : r.faults) {
    nlohmann::json f;
    f["kind"] = to_string(e.kind);
    f["sensor"] = e.tracker ? (*e.tracker < trackers.size() ? trackers[*e.tracker].id : std::string("?")) : "gyro";
    f["t_first"] = e.t_first;
    f["t_last"] = e.t_last;
    f["count"] = e.count;
    f["untrustworthy"] = e.untrustworthy;
    f["detail"] = e.detail;
    list.push_back(std::move(f));
  }
  return list;
}

// One stderr line per fault kind and sensor, whatever the output mode: a ground pipeline that
// keeps only the exit status and stderr still sees it.
void warn_faults(const std::string& dataset, const app::EstimateResult& r, const std::vector<StarTracker>& trackers) {
  std::map<std::pair<std::string, std::string>, std::vector<const FaultEvent*>> by_kind;
  for (const FaultEvent& e : r.faults) {
    const std::string sensor =
        e.tracker ? "tracker " + (*e.tracker < trackers.size() ? trackers[*e.tracker].id : std::string("?")) : "gyro";
    by_kind[{to_string(e.kind), sensor}].push_back(&e);
  }
  for (const auto& [key, events] : by_kind) {
    std::size_t count = 0;
    bool untrustworthy = false;
    for (const FaultEvent* e : events) {
      count += e->count;
      untrustworthy = untrustworthy || e->untrustworthy;
    }
    fmt::print(stderr, "hamilton estimate: warning: {}: {} on {}: {} detection{} in {} span{}, t = {:.3f} … {:.3f} s{}{}\n",
               dataset, key.first, key.second, count, count == 1 ? "" : "s", events.size(),
               events.size() == 1 ? "" : "s", events.front()->t_first, events.back()->t_last,
               events.back()->detail.empty() ? "" : "; " + events.back()->detail,
               untrustworthy ? "; the estimate there is NOT trustworthy" : "; the faulty data were not used");
  }
}

int run_estimate(const EstimateCliOptions& c) {
  std::vector<std::string> dirs = c.datasets;
  if (!c.manifest.empty()) {
    const std::vector<std::string> listed = read_manifest(c.manifest);
    dirs.insert(dirs.end(), listed.begin(), listed.end());
  }
  if (dirs.empty()) {
    fmt::print(stderr, "hamilton estimate: error: give a dataset directory or --manifest FILE\n");
    return 2;
  }
  const bool several = dirs.size() > 1;
  if (several && !c.out.empty()) {
    fmt::print(stderr, "hamilton estimate: error: --out names one file; with several datasets use --out-dir DIR\n");
    return 2;
  }
  if (!several && c.out.empty() && c.out_dir.empty()) {
    fmt::print(stderr, "hamilton estimate: error: --out FILE (or --out-dir DIR) is required\n");
    return 2;
  }
  if (several && !c.residuals.empty()) {
    fmt::print(stderr, "hamilton estimate: error: --residuals FILE works with one dataset only\n");
    return 2;
  }
  if (several && !c.calibration_out.empty()) {
    fmt::print(stderr, "hamilton estimate: error: --calibration-out FILE works with one dataset only\n");
    return 2;
  }
  CalibrationGroups groups;
  if (!c.calibrate.empty()) {
    try {
      groups = app::parse_calibration_groups(c.calibrate);
    } catch (const std::invalid_argument& e) {
      fmt::print(stderr, "hamilton estimate: error: {}\n", e.what());
      return 2;
    }
    if (c.window_given && c.estimate.batch.window_seconds != 0.0) {
      fmt::print(stderr,
                 "hamilton estimate: error: --calibrate estimates constants shared by all the data, so the batch solves "
                 "the record as one window; --window cannot be combined with it\n");
      return 2;
    }
  } else {
    if (!c.calibration_out.empty()) {
      fmt::print(stderr, "hamilton estimate: error: --calibration-out needs --calibrate (nothing would be estimated)\n");
      return 2;
    }
    if (!c.reference_tracker.empty()) {
      fmt::print(stderr, "hamilton estimate: error: --reference-tracker applies to --calibrate only\n");
      return 2;
    }
  }
  const app::OutputFormat format = c.format == "aem" ? app::OutputFormat::aem : app::OutputFormat::csv;
  std::vector<Job> jobs;
  std::map<std::string, std::string> taken;  // output file → dataset, to refuse two datasets writing one file
  for (const std::string& d : dirs) {
    Job job{d, c.out};
    if (c.out.empty()) {
      std::string name = std::filesystem::path(d).lexically_normal().filename().string();
      if (name.empty()) name = std::filesystem::path(d).lexically_normal().parent_path().filename().string();
      job.out = std::filesystem::path(c.out_dir) / (name + (format == app::OutputFormat::aem ? ".aem" : ".csv"));
    }
    const auto [it, inserted] = taken.emplace(job.out.lexically_normal().string(), d);
    if (!inserted) {
      fmt::print(stderr, "hamilton estimate: error: datasets {} and {} would both write {}\n", it->second, d,
                 job.out.string());
      return 2;
    }
    jobs.push_back(std::move(job));
  }
  if (const int code = check_run_files(c, jobs); code != 0) return code;
  if (!c.out_dir.empty()) std::filesystem::create_directories(c.out_dir);

  // Every option is checked before any dataset is read: a bad combination is bad usage (exit 2).
  if (c.method == "batch") {
    const batch::BatchOptions& b = c.estimate.batch;
    if (b.window_seconds != 0.0 && !(b.window_seconds > b.window_overlap_seconds)) {
      fmt::print(stderr, "hamilton estimate: error: --window {} must be 0 (one window) or longer than --overlap {}\n",
                 b.window_seconds, b.window_overlap_seconds);
      return 2;
    }
    try {
      batch::validate_options(b);
    } catch (const std::invalid_argument& e) {
      fmt::print(stderr, "hamilton estimate: error: {}\n", e.what());
      return 2;
    }
  }
  app::EstimateOptions options = c.estimate;
  options.method = app::parse_method(c.method);
  options.at = app::parse_output_times(c.at);
  options.mekf.gating = !c.no_gating;
  options.batch.loss = app::parse_loss(c.loss);
  options.collect_residuals = !c.residuals.empty();
  if (c.gyro_range_rad_s) options.faults.gyro_range = *c.gyro_range_rad_s;
  options.calibration = groups;
  options.reference_tracker_id = c.reference_tracker;
  options.calibration_in = c.calibration_in;
  options.calibration_out = c.calibration_out;
  if (groups.any()) options.batch.window_seconds = 0.0;

  Progress progress(!c.quiet && !c.json);
  std::vector<Outcome> outcomes;
  std::size_t failed = 0;
  std::size_t untrusted = 0;
  for (const Job& job : jobs) {
    outcomes.push_back(run_one(job, options, format, c.residuals, progress));
    const Outcome& o = outcomes.back();
    // One line per failure or distrusted estimate on stderr, whatever the output mode (also under
    // --quiet and --json), so that the logs of fan-out runs show it.
    if (o.ok) warn_faults(o.dataset, o.result, o.trackers);
    if (!o.ok) {
      ++failed;
      fmt::print(stderr, "hamilton estimate: error: {}: {}\n", o.dataset, o.error);
    } else if (!o.result.distrust.empty()) {
      ++untrusted;
      std::string reasons;
      for (const std::string& r : o.result.distrust) reasons += (reasons.empty() ? "" : "; ") + r;
      fmt::print(stderr, "hamilton estimate: {}: {}: estimate written to {} but not trustworthy: {}\n",
                 c.accept_poor_fit ? "warning" : "error", o.dataset, o.out, reasons);
    }
  }
  // Schema: docs/cli-json.md ("ok" is false for a failed run and for a distrusted estimate unless
  // --accept-poor-fit).
  const auto trusted = [&](const Outcome& o) { return o.ok && (o.result.distrust.empty() || c.accept_poor_fit); };

  if (c.json) {
    // Schema: docs/cli-json.md, "estimate".
    nlohmann::json j;
    j["schema"] = "hamilton-estimate/1";
    j["method"] = c.method;
    j["at"] = c.at;
    j["format"] = c.format;
    j["failed"] = failed;
    j["untrustworthy"] = untrusted;
    nlohmann::json list = nlohmann::json::array();
    for (const Outcome& o : outcomes) {
      nlohmann::json d;
      d["dataset"] = o.dataset;
      d["out"] = o.out;
      d["ok"] = trusted(o);
      if (!o.ok) {
        d["error"] = o.error;
      } else {
        d["rows"] = o.result.row_count;
        d["stars_used"] = o.result.stars_used;
        d["stars_rejected"] = o.result.stars_rejected;
        d["reinitializations"] = o.result.reinitializations;
        d["summary"] = o.result.solver_summary;
        d["fit"] = {{"stars", o.result.fit.stars},
                    {"normalized_rms", o.result.fit.normalized_rms},
                    {"limit_rms", o.result.fit.limit_rms},
                    {"tested", o.result.fit.tested},
                    {"rejected", o.result.fit.rejected}};
        d["distrust"] = o.result.distrust;
        d["faults"] = faults_json(o.result, o.trackers);
        d["untrustworthy_faults"] = o.result.untrustworthy_because_of_faults();
        if (o.result.calibration) {
          // The result file's content (docs/cli-json.md, "Calibration result file").
          d["calibration"] = nlohmann::json::parse(
              io::format_calibration(app::calibration_report(o.info, *o.result.calibration, o.dataset, options.method)));
        }
        d["read_seconds"] = o.read_seconds;
        d["estimate_seconds"] = o.result.estimate_seconds;
        d["write_seconds"] = o.write_seconds;
      }
      list.push_back(std::move(d));
    }
    j["datasets"] = std::move(list);
    fmt::print("{}\n", j.dump(2));
  } else if ((!c.quiet || several) && c.out != "-" && c.residuals != "-") {  // stdout carries a file
    for (const Outcome& o : outcomes) {
      if (o.ok) {
        fmt::print("{}: {} → {}: {} rows; {}; read {:.2f} s, {} {:.2f} s, write {:.2f} s{}\n", o.dataset, c.method, o.out,
                   o.result.row_count, o.result.solver_summary, o.read_seconds, c.method,
                   o.result.estimate_seconds, o.write_seconds, o.result.distrust.empty() ? "" : "; NOT TRUSTWORTHY");
      } else {
        fmt::print("{}: FAILED: {}\n", o.dataset, o.error);
      }
    }
    if (several) {
      fmt::print("{} datasets, {} ok, {} not trustworthy, {} failed\n", outcomes.size(),
                 outcomes.size() - failed - untrusted, untrusted, failed);
    }
  }
  if (failed > 0) return 1;
  return untrusted > 0 && !c.accept_poor_fit ? 3 : 0;
}

}  // namespace

void add_estimate(CLI::App& app, Registry& registry) {
  auto o = std::make_shared<EstimateCliOptions>();
  CLI::App* sub = app.add_subcommand("estimate", "Estimate attitude and gyro bias from a recorded dataset");
  sub->add_option("datasets", o->datasets, "Dataset directories (hamilton-dataset/1), processed one after another");
  sub->add_option("--manifest", o->manifest, "File listing dataset directories, one per line ('#' comments)")
      ->check(CLI::ExistingFile);
  sub->add_option("--method", o->method, "Estimator")
      ->check(CLI::IsMember({"mekf", "smoother", "batch"}))
      ->capture_default_str();
  sub->add_option("--out", o->out, "Output file (one dataset); - for standard output");
  sub->add_option("--out-dir", o->out_dir, "Output directory: DIR/<dataset name>.csv (or .aem) per dataset");
  sub->add_option("--at", o->at, "Output times: every exposure time, or every gyro sample time")
      ->check(CLI::IsMember({"exposures", "gyro"}))
      ->capture_default_str();
  sub->add_option("--format", o->format, "csv (docs/dataset-format.md) or aem (CCSDS AEM 2.0)")
      ->check(CLI::IsMember({"csv", "aem"}))
      ->capture_default_str();
  sub->add_option("--residuals", o->residuals,
                  "Also write every star residual and its verdict to this CSV (- for stdout)");
  sub->add_flag("--no-gating", o->no_gating, "MEKF/smoother: use every valid star (no chi-square gating)");
  sub->add_option("--loss", o->loss, "Batch: robust loss on star residuals")
      ->check(CLI::IsMember({"huber", "cauchy", "none"}))
      ->capture_default_str();
  sub->add_option("--loss-scale", o->estimate.batch.loss_scale, "Batch: loss scale in units of the star sigma")
      ->check(kFinitePositive)
      ->capture_default_str();
  sub->add_option("--edit-sigma", o->estimate.batch.edit_sigma, "Batch: sigma-editing threshold k (0 = off)")
      ->check(kEditSigma)
      ->capture_default_str();
  sub->add_option_function<double>(
         "--window",
         [o](double w) {
           o->estimate.batch.window_seconds = w;
           o->window_given = true;
         },
         "Batch: window length [s] for longer data (0 = one window)")
      ->check(kFiniteNonNegative)
      ->default_str(fmt::format("{}", o->estimate.batch.window_seconds));
  sub->add_option("--overlap", o->estimate.batch.window_overlap_seconds, "Batch: overlap of consecutive windows [s]")
      ->check(kFiniteNonNegative)
      ->capture_default_str();
  sub->add_option("--bias-segment", o->estimate.batch.bias_segment_seconds,
                  "Batch: one gyro-bias block per segment of this length [s] (0 = one per exposure epoch)")
      ->check(kFiniteNonNegative)
      ->capture_default_str();
  sub->add_flag("--accept-poor-fit", o->accept_poor_fit,
                "Exit 0 even when an estimate is not trustworthy (it is still reported on stderr)");
  sub->add_flag_function("--no-fault-detection", [o](std::int64_t) { o->estimate.fault_detection = false; },
                "Do not screen the data for sensor faults (docs/faults.md) before estimating");
  sub->add_option("--gyro-range", o->gyro_range_rad_s,
                  "Fault detection: the gyro's measurement range per axis [rad/s] (default: inferred from the data)")
      ->check(kFinitePositive);
  sub->add_option("--calibrate", o->calibrate,
                  "Estimate sensor calibration with the attitude: any of gyro,alignment,latency (docs/calibration.md)");
  sub->add_option("--calibration-out", o->calibration_out,
                  "Write the calibration found (hamilton-calibration/1 JSON, docs/cli-json.md) to this file");
  sub->add_option("--calibration-in", o->calibration_in,
                  "Apply an earlier calibration result: its values become the nominal ones, its sigmas the priors");
  sub->add_option("--reference-tracker", o->reference_tracker,
                  "Calibration: the tracker whose mounting defines the body frame (default: the first in dataset.json)");
  sub->add_flag("--quiet", o->quiet, "No progress and no summary (errors are still printed)");
  sub->add_flag("--json", o->json, "Print the summary as JSON (docs/cli-json.md)");
  sub->footer(
      "Examples:\n"
      "  hamilton simulate default --out run1\n"
      "  hamilton estimate run1 --method smoother --out run1/smoothed.csv\n"
      "  hamilton evaluate run1 run1/smoothed.csv\n"
      "  hamilton estimate day1 day2 day3 --method batch --out-dir results\n\n"
      "Exit codes: 0 every dataset succeeded, 1 at least one failed (each reported), 2 bad usage,\n"
      "3 every estimate was written but at least one is not trustworthy (the fit test failed, the solve\n"
      "did not converge, or a sensor fault was detected; see docs/estimators.md; --accept-poor-fit\n"
      "gives 0)."),
  registry[sub] = [o] { return run_estimate(*o); };
}

}  // namespace hamilton::cli
