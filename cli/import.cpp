// `hamilton import`: an exported telemetry CSV (described by a mapping file) to a
// hamilton-dataset/1 directory, with a report of every cleaning step (docs/import.md; the --json
// report: docs/cli-json.md, "import").
#include "commands.hpp"

#include <hamilton/core/input_error.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/io/import.hpp>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace hamilton::cli {

namespace {

struct ImportCliOptions {
  std::string mapping;
  std::string out;
  bool check = false;
  bool json = false;
  io::ImportOptions clean;
};

nlohmann::json report_json(const io::ImportReport& r) {
  nlohmann::json sources = nlohmann::json::array();
  for (const io::SourceReport& s : r.sources) {
    nlohmann::json j;
    j["source"] = s.source;
    j["file"] = s.file;
    j["rows_read"] = s.rows_read;
    j["rows_kept"] = s.rows_kept;
    nlohmann::json invalid = nlohmann::json::array();
    for (const io::InvalidRow& i : s.invalid) invalid.push_back({{"line", i.line}, {"column", i.column}, {"reason", i.reason}});
    j["invalid"] = invalid;
    nlohmann::json dup = nlohmann::json::array();
    for (const io::DuplicateRow& d : s.duplicates) dup.push_back({{"line", d.line}, {"original_line", d.original_line}});
    j["duplicates"] = dup;
    nlohmann::json order = nlohmann::json::array();
    for (const io::ReorderedRow& o : s.reordered) order.push_back({{"line", o.line}, {"after_line", o.after_line}});
    j["reordered"] = order;
    j["sorted"] = s.sorted;
    j["period"] = s.period;
    j["period_from_data"] = s.period_from_data;
    nlohmann::json gaps = nlohmann::json::array();
    for (const io::Gap& g : s.gaps) {
      gaps.push_back({{"line_before", g.line_before},
                      {"line_after", g.line_after},
                      {"t_before", g.t_before},
                      {"t_after", g.t_after},
                      {"periods", g.periods}});
    }
    j["gaps"] = gaps;
    j["t_first"] = s.t_first;
    j["t_last"] = s.t_last;
    if (s.source != "gyro") j["max_norm_error"] = s.max_norm_error;
    sources.push_back(std::move(j));
  }
  return {{"epoch", r.epoch}, {"epoch_from_data", r.epoch_from_data}, {"max_gap_periods", r.max_gap_periods},
          {"sources", sources}};
}

// The files the import writes must be writable regular files and must not replace an input (the
// mapping or an export). Returns the exit code, 0 to go on.
int check_paths(const ImportCliOptions& o, const io::ImportMapping& m) {
  const std::filesystem::path dir(o.out);
  std::error_code ec;
  if (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec)) {
    fmt::print(stderr, "hamilton import: error: --out '{}' exists and is not a directory\n", o.out);
    return 2;
  }
  std::vector<io::RunPath> outputs;
  for (const char* name : {"gyro.csv", "tracker_attitudes.csv", "dataset.json"}) {
    outputs.push_back({"the output", dir / name});
  }
  for (const io::RunPath& out : outputs) {
    std::optional<std::string> problem = io::output_file_problem(out.path);
    if (!problem && std::filesystem::exists(out.path, ec)) problem = io::input_file_problem(out.path);
    if (problem) {
      fmt::print(stderr, "hamilton import: error: {} '{}' {}; a dataset is made of regular files\n", out.role,
                 out.path.string(), *problem);
      return 2;
    }
  }
  std::vector<io::RunPath> inputs{{"the mapping file", o.mapping}, {"the gyro export", m.gyro_source.file}};
  for (std::size_t k = 0; k < m.trackers.size(); ++k) {
    inputs.push_back({"the export of tracker " + m.trackers[k].id, m.tracker_sources[k].file});
  }
  if (const std::optional<std::string> conflict = io::find_output_conflict(inputs, outputs)) {
    fmt::print(stderr, "hamilton import: error: {}; an output must not overwrite an input\n", *conflict);
    return 2;
  }
  return 0;
}

int run_import(const ImportCliOptions& o) {
  if (o.out.empty() && !o.check) {
    fmt::print(stderr, "hamilton import: error: --out DIR is required (or --check to clean and report only)\n");
    return 2;
  }
  nlohmann::json j{{"schema", "hamilton-import/1"}, {"mapping", o.mapping}, {"out", o.out},
                   {"sort", o.clean.sort}, {"drop_invalid", o.clean.drop_invalid}};
  // Bad input: the message on stderr (and in the JSON), exit 1, nothing written.
  auto fail = [&](const std::string& message) {
    fmt::print(stderr, "hamilton import: error: {}\n", message);
    if (o.json) {
      j["ok"] = false;
      j["written"] = false;
      j["error"] = message;
      fmt::print("{}\n", j.dump(2));
    }
    return 1;
  };
  io::ImportedDataset data;
  try {
    const io::ImportMapping mapping = io::read_mapping(o.mapping);
    if (!o.check) {
      if (const int code = check_paths(o, mapping); code != 0) return code;
    }
    data = io::import_telemetry(mapping, o.clean);
  } catch (const InputError& e) {
    return fail(e.what());
  }
  if (!o.check) io::write_imported(o.out, data);

  if (o.json) {
    j["ok"] = true;
    j["written"] = !o.check;
    j["report"] = report_json(data.report);
    j["gyro_samples"] = data.gyro.size();
    j["attitudes"] = data.attitudes.size();
    fmt::print("{}\n", j.dump(2));
  } else {
    fmt::print("{}", io::format_import_report(data.report));
    fmt::print("dataset    {} gyro samples, {} tracker attitudes\n", data.gyro.size(), data.attitudes.size());
    fmt::print("{}\n", o.check ? std::string("wrote      nothing (--check)") : "wrote      " + o.out);
  }
  return 0;
}

}  // namespace

void add_import(CLI::App& app, Registry& registry) {
  auto o = std::make_shared<ImportCliOptions>();
  CLI::App* sub = app.add_subcommand("import", "Turn exported telemetry CSV into a dataset directory (docs/import.md)");
  sub->add_option("--mapping,-m", o->mapping, "Mapping file (JSON, hamilton-import/1): the export's files, columns, "
                                              "units, time format, trackers")
      ->required();
  sub->add_option("--out,-o", o->out, "Dataset directory to write (created if missing)");
  sub->add_flag("--sort", o->clean.sort, "Sort rows that are out of time order (listed) instead of failing");
  sub->add_flag("--drop-invalid", o->clean.drop_invalid,
                "Drop rows with NaN, inf, empty or out-of-range values (listed) instead of failing");
  sub->add_option("--max-gap", o->clean.max_gap_periods, "List time steps longer than N sample periods")
      ->check(CLI::Range(1.0, 1e9).description("a number > 1"))
      ->capture_default_str();
  sub->add_flag("--check", o->check, "Read, convert and clean, print the report, write nothing");
  sub->add_flag("--json", o->json, "Print the report as JSON (docs/cli-json.md)");
  sub->footer(
      "Examples:\n"
      "  hamilton import --mapping data/examples/import/ground_station_mapping.json --out pass1\n"
      "  hamilton import --mapping data/examples/import/obc_gps_mapping.json --out obc --sort\n\n"
      "Writes dataset.json, gyro.csv and tracker_attitudes.csv, all or nothing. Exit codes: 0 success,\n"
      "1 bad input (FILE:LINE: ..., nothing written), 2 bad usage.");
  registry[sub] = [o] {
    if (!(o->clean.max_gap_periods > 1.0)) {
      fmt::print(stderr, "hamilton import: error: --max-gap must be > 1\n");
      return 2;
    }
    return run_import(*o);
  };
}

}  // namespace hamilton::cli
