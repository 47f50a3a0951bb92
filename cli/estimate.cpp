#include "commands.hpp"
#include <hamilton/app/pipeline.hpp>
#include <hamilton/app/progress.hpp>

#include <hamilton/io/dataset.hpp>
#include <hamilton/core/input_error.hpp>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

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

// CLI11's PositiveNumber and NonNegativeNumber let "nan" through (every comparison with NaN is
// false); these reject it as bad usage, before any dataset is read.
const CLI::Validator kFinitePositive(
    [](const std::string& text) -> std::string {
      double x = 0.0;
      if (!CLI::detail::lexical_cast(text, x) || !std::isfinite(x) || !(x > 0.0)) return "must be a finite number > 0";
      return {};
    },
    "POSITIVE");
const CLI::Validator kFiniteNonNegative(
    [](const std::string& text) -> std::string {
      double x = 0.0;
      if (!CLI::detail::lexical_cast(text, x) || !std::isfinite(x) || !(x >= 0.0)) return "must be a finite number >= 0";
      return {};
    },
    "NONNEGATIVE");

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
  std::optional<double> gyro_range_rad_s;
};

struct Job {
  std::filesystem::path dataset;
  std::filesystem::path out;
};

// The manifest lists one dataset directory per line; blank lines and '#' comments are skipped, and
// relative paths are relative to the manifest's own directory (so a manifest travels with its data).
std::vector<std::string> read_manifest(const std::filesystem::path& file) {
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
    auto t0 = std::chrono::steady_clock::now();
    progress.update("reading " + o.dataset, -1.0);
    const io::Dataset data = io::load_dataset(job.dataset, io::TruthLoading::skip);
    o.read_seconds = seconds_since(t0);
    o.trackers = data.info.trackers;
    o.result = app::run_estimator(data, options, [&](std::string_view stage, double f) { progress.update(stage, f); });
    t0 = std::chrono::steady_clock::now();
    progress.update("writing " + o.out, -1.0);
    app::write_estimate(job.out, data.info, o.result, format);
    if (!residuals.empty()) app::write_residuals(residuals, data.info, o.result.residuals);
    o.write_seconds = seconds_since(t0);
    progress.done();
    o.ok = true;
  } catch (const std::exception& e) {
    progress.done();
    o.error = e.what();
  }
  return o;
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
  if (!c.out_dir.empty()) std::filesystem::create_directories(c.out_dir);

  app::EstimateOptions options = c.estimate;
  options.method = app::parse_method(c.method);
  options.at = app::parse_output_times(c.at);
  options.mekf.gating = !c.no_gating;
  options.batch.loss = app::parse_loss(c.loss);
  options.collect_residuals = !c.residuals.empty();
  if (c.gyro_range_rad_s) options.faults.gyro_range = *c.gyro_range_rad_s;

  Progress progress(!c.quiet && !c.json);
  std::vector<Outcome> outcomes;
  std::size_t failed = 0;
  for (const Job& job : jobs) {
    outcomes.push_back(run_one(job, options, format, c.residuals, progress));
    const Outcome& o = outcomes.back();
    if (o.ok) warn_faults(o.dataset, o.result, o.trackers);
    if (!o.ok) {
      ++failed;
      // One line per failure on stderr, whatever the output mode, so that logs of fan-out runs show it.
      fmt::print(stderr, "hamilton estimate: error: {}: {}\n", o.dataset, o.error);
    }
  }

  if (c.json) {
    // Schema: docs/cli-json.md, "estimate".
    nlohmann::json j;
    j["schema"] = "hamilton-estimate/1";
    j["method"] = c.method;
    j["at"] = c.at;
    j["format"] = c.format;
    j["failed"] = failed;
    nlohmann::json list = nlohmann::json::array();
    for (const Outcome& o : outcomes) {
      nlohmann::json d;
      d["dataset"] = o.dataset;
      d["out"] = o.out;
      d["ok"] = o.ok;
      if (!o.ok) {
        d["error"] = o.error;
      } else {
        d["rows"] = o.result.rows.size();
        d["stars_used"] = o.result.stars_used;
        d["stars_rejected"] = o.result.stars_rejected;
        d["reinitializations"] = o.result.reinitializations;
        d["summary"] = o.result.solver_summary;
        d["faults"] = faults_json(o.result, o.trackers);
        d["untrustworthy_faults"] = o.result.untrustworthy_because_of_faults();
        d["read_seconds"] = o.read_seconds;
        d["estimate_seconds"] = o.result.estimate_seconds;
        d["write_seconds"] = o.write_seconds;
      }
      list.push_back(std::move(d));
    }
    j["datasets"] = std::move(list);
    fmt::print("{}\n", j.dump(2));
  } else if (!c.quiet || several) {
    for (const Outcome& o : outcomes) {
      if (o.ok) {
        fmt::print("{}: {} → {}: {} rows; {}; read {:.2f} s, {} {:.2f} s, write {:.2f} s\n", o.dataset, c.method, o.out,
                   o.result.rows.size(), o.result.solver_summary, o.read_seconds, c.method,
                   o.result.estimate_seconds, o.write_seconds);
      } else {
        fmt::print("{}: FAILED: {}\n", o.dataset, o.error);
      }
    }
    if (several) fmt::print("{} datasets, {} ok, {} failed\n", outcomes.size(), outcomes.size() - failed, failed);
  }
  return failed == 0 ? 0 : 1;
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
  sub->add_option("--out", o->out, "Output file (one dataset)");
  sub->add_option("--out-dir", o->out_dir, "Output directory: DIR/<dataset name>.csv (or .aem) per dataset");
  sub->add_option("--at", o->at, "Output times: every exposure time, or every gyro sample time")
      ->check(CLI::IsMember({"exposures", "gyro"}))
      ->capture_default_str();
  sub->add_option("--format", o->format, "csv (docs/dataset-format.md) or aem (CCSDS AEM 2.0)")
      ->check(CLI::IsMember({"csv", "aem"}))
      ->capture_default_str();
  sub->add_option("--residuals", o->residuals, "Also write every star residual and its verdict to this CSV");
  sub->add_flag("--no-gating", o->no_gating, "MEKF/smoother: use every valid star (no chi-square gating)");
  sub->add_option("--loss", o->loss, "Batch: robust loss on star residuals")
      ->check(CLI::IsMember({"huber", "cauchy", "none"}))
      ->capture_default_str();
  sub->add_option("--loss-scale", o->estimate.batch.loss_scale, "Batch: loss scale in units of the star sigma")
      ->check(kFinitePositive)
      ->capture_default_str();
  sub->add_option("--edit-sigma", o->estimate.batch.edit_sigma, "Batch: sigma-editing threshold k (0 = off)")
      ->check(kFiniteNonNegative)
      ->capture_default_str();
  sub->add_option("--window", o->estimate.batch.window_seconds, "Batch: window length [s] for longer data (0 = one window)")
      ->check(kFiniteNonNegative)
      ->capture_default_str();
  sub->add_option("--overlap", o->estimate.batch.window_overlap_seconds, "Batch: overlap of consecutive windows [s]")
      ->check(kFiniteNonNegative)
      ->capture_default_str();
  sub->add_option("--bias-segment", o->estimate.batch.bias_segment_seconds,
                  "Batch: one gyro-bias block per segment of this length [s] (0 = one per exposure epoch)")
      ->check(kFiniteNonNegative)
      ->capture_default_str();
  sub->add_flag_function("--no-fault-detection", [o](std::int64_t) { o->estimate.fault_detection = false; },
                "Do not screen the data for sensor faults (docs/faults.md) before estimating");
  sub->add_option("--gyro-range", o->gyro_range_rad_s,
                  "Fault detection: the gyro's measurement range per axis [rad/s] (default: inferred from the data)")
      ->check(kFinitePositive);
  sub->add_flag("--quiet", o->quiet, "No progress and no summary (errors are still printed)");
  sub->add_flag("--json", o->json, "Print the summary as JSON (docs/cli-json.md)");
  sub->footer(
      "Examples:\n"
      "  hamilton simulate default --out run1\n"
      "  hamilton estimate run1 --method smoother --out run1/smoothed.csv\n"
      "  hamilton evaluate run1 run1/smoothed.csv\n"
      "  hamilton estimate day1 day2 day3 --method batch --out-dir results\n\n"
      "Exit codes: 0 every dataset succeeded, 1 at least one failed (each reported), 2 bad usage.");
  registry[sub] = [o] { return run_estimate(*o); };
}

}  // namespace hamilton::cli
