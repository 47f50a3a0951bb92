// hamilton_accuracy — the accuracy benchmark: a Monte Carlo over the built-in scenarios, every
// estimator, judged against the simulator's truth, written as docs/accuracy.md.
//
// Run it with scripts/accuracy.sh (one command; it builds in Release and runs this program).
//
// What it compares against (per scenario and estimator, N independent runs, seeds 1000 … 1000+N−1):
//   * the RMS error per axis against the bound: the smoothing Cramér–Rao bound σ_CRB, here the
//     RMS over epochs and runs of the batch solver's posterior σ (the inverse Gauss–Newton
//     information JᵀJ, which is the Fisher information of this Gaussian problem at the solution);
//     the filter's own causal bound is its σ, shown beside it;
//   * the mean attitude NEES (3 dof, full covariance) over all epochs and runs, with the 95%
//     interval for N independent runs (samples within a run are correlated, so the interval is
//     that of N, not of N × epochs, independent values: the conservative choice);
//   * convergence from random initial attitudes: the scenario's true initial attitude is drawn
//     uniformly over SO(3) per run (attitude-holding scenarios), every estimator starts from its
//     lost-in-space default, and in addition the MEKF is started from a deliberately wrong
//     attitude (uniform over SO(3)) with a matching 180° covariance; a run converged when its
//     error stays within 10σ on every axis over the second half of the record (see converged());
//   * outlier rejection: recall (false stars rejected / false stars) and false-alarm rate (true
//     stars rejected / true stars) against the simulator's list of false stars;
//   * run time of the estimator alone (wall clock, this machine).
// The calibration scenario (sensor errors that dataset.json does not declare) runs the batch with
// and without in-flight calibration (--calibrate gyro,alignment,latency); its bound is the
// calibrating batch's σ, which includes the calibration's uncertainty.
// The attitude-output scenario's trackers report only their own QUEST attitudes (anisotropic σ):
// every estimator against the batch's bound on that data. `stars-vs-attitudes` is the same
// spacecraft with both outputs of the same exposures: the batch and the smoother on the stars alone
// and on the attitudes alone, against the bound of the stars (the attitude form carries the same
// information up to QUEST's linearization, so it should lose almost nothing).
#include <hamilton/core/rotation.hpp>
#include <hamilton/sky/catalog.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/evaluation/evaluate.hpp>
#include <hamilton/sim/simulate.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <hamilton/app/pipeline.hpp>

#include <CLI/CLI.hpp>
#include <fmt/core.h>
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <tuple>
#include <unistd.h>
#include <vector>

namespace {

namespace fs = std::filesystem;
using namespace hamilton;

constexpr double kArcsec = 180.0 * 3600.0 / 3.14159265358979323846;

struct Accumulator {
  std::size_t runs = 0, samples = 0, converged = 0;
  Eigen::Vector3d sum_err2 = Eigen::Vector3d::Zero();
  Eigen::Vector3d sum_sigma2 = Eigen::Vector3d::Zero();
  double sum_nees = 0.0;
  double seconds = 0.0;
  std::size_t false_total = 0, false_rejected = 0, true_total = 0, true_rejected = 0;
  std::vector<std::string> failures;
};

// Uniform over SO(3): a normalized 4-D Gaussian.
Quaternion random_rotation(std::mt19937_64& gen) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Quaternion::from_xyzw(n(gen), n(gen), n(gen), n(gen)).normalized();
}

bool holds_attitude(const sim::Scenario& s) {
  return s.attitude.kind == sim::MotionKind::inertial || s.attitude.kind == sim::MotionKind::spin ||
         s.attitude.kind == sim::MotionKind::slews || s.attitude.kind == sim::MotionKind::tumble;
}

// Second-half convergence test on the compared samples: every sample of the second half of the
// record within 10σ on every axis. A run that did not converge (or diverged) is off by many σ for
// long stretches; a correct one exceeds 10σ with probability ~1e-23 per sample. Tighter per-sample
// bounds (5σ) or an RMS(δθ/σ) ≤ 2 test fail correct runs: ~10⁴ samples × 3 axes, and smoothed
// errors so correlated in time that a 10 min record holds only a few independent values.
bool converged(const std::vector<evaluation::EvaluationPoint>& points) {
  if (points.empty()) return false;
  const double t_half = 0.5 * (points.front().t + points.back().t);
  for (const evaluation::EvaluationPoint& p : points) {
    if (p.t < t_half) continue;
    for (int i = 0; i < 3; ++i) {
      if (!(std::abs(p.dtheta_B[i]) <= 10.0 * p.sigma_att[i])) return false;
    }
  }
  return true;
}

struct Context {
  fs::path tmp;
  const sky::Catalog* catalog = nullptr;
};

void accumulate(Accumulator& a, const std::vector<evaluation::EvaluationPoint>& points) {
  ++a.runs;
  for (const evaluation::EvaluationPoint& p : points) {
    a.sum_err2 += p.dtheta_B.cwiseAbs2();
    a.sum_sigma2 += p.sigma_att.cwiseAbs2();
    a.sum_nees += p.nees_att;
    ++a.samples;
  }
  if (converged(points)) ++a.converged;
}

std::vector<evaluation::EvaluationPoint> evaluate_rows(const Context& c, const fs::path& truth, const io::DatasetInfo& info,
                                           const app::EstimateResult& r) {
  const fs::path est = c.tmp / "estimate.csv";
  app::write_estimate(est, info, r, app::OutputFormat::csv);
  std::vector<evaluation::EvaluationPoint> points;
  evaluation::evaluate_estimate(truth, est, [&](const evaluation::EvaluationPoint& p) { points.push_back(p); });
  return points;
}

// The MEKF from a wrong attitude with a matching (180°) covariance.
app::EstimateResult mekf_from_wrong_attitude(const io::Dataset& data, const Quaternion& q_wrong) {
  MekfParameters p = app::mekf_parameters(data.info);
  Mekf f(p);
  const double s = std::numbers::pi;  // 1σ of each axis: the whole sphere
  f.initialize(data.gyro.front().t, q_wrong, s * s * Eigen::Matrix3d::Identity());
  app::EstimateResult r;
  std::size_t next = 0;
  auto drain = [&] {
    for (const MekfEpoch& e : f.take_epochs()) {
      if (e.kind != MekfEpoch::Kind::measurement) continue;
      io::EstimateRow row;
      row.t = e.t;
      row.q_I_B = e.q_I_B;
      row.bias_B = e.bias_B;
      for (int i = 0; i < 3; ++i) {
        row.sigma_att[i] = std::sqrt(e.P(i, i));
        row.sigma_bias_B[i] = std::sqrt(e.P(3 + i, 3 + i));
      }
      row.cov_att_offdiag = Eigen::Vector3d(e.P(0, 1), e.P(0, 2), e.P(1, 2));
      if (r.rows.empty() || r.rows.back().t < row.t) r.rows.push_back(row);
    }
  };
  for (const GyroSample& g : data.gyro) {
    while (next < data.exposures.size() && data.exposures[next].t <= g.t) f.add_exposure(data.exposures[next++]);
    f.add_gyro(g);
  }
  f.finish();
  drain();
  return r;
}

// The scenario with every tracker reporting its stars and its own attitude from them.
sim::Scenario both_outputs(sim::Scenario s) {
  for (sim::TrackerSimulation& t : s.trackers) t.output = sim::TrackerOutput::both;
  return s;
}

std::string machine() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) return line.substr(line.find(':') + 2);
  }
  return "unknown CPU";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hamilton accuracy benchmark: Monte Carlo over the built-in scenarios (writes docs/accuracy.md)"};
  int runs = 20;
  std::vector<std::string> scenarios = {"default", "false-stars", "inertial-hold", "spin", "slew", "tumble",
                                        "nadir-leo", "calibration", "attitude-output", "stars-vs-attitudes"};
  std::string out = "docs/accuracy.md";
  std::string command = "scripts/accuracy.sh";
  app.add_option("--runs", runs, "Monte Carlo runs per scenario")->check(CLI::PositiveNumber)->capture_default_str();
  app.add_option("--scenarios", scenarios, "Built-in scenarios")->delimiter(',')->capture_default_str();
  app.add_option("--out", out, "Markdown report to write")->capture_default_str();
  app.add_option("--command", command, "The command line to state in the report")->capture_default_str();
  CLI11_PARSE(app, argc, argv);

  try {
    const sky::Catalog catalog = sky::Catalog::load(sky::Catalog::default_path());
    Context c;
    c.catalog = &catalog;
    c.tmp = fs::temp_directory_path() / ("hamilton-accuracy-" + std::to_string(::getpid()));
    fs::create_directories(c.tmp);
    const auto wall0 = std::chrono::steady_clock::now();

    std::ostringstream md;
    const std::time_t now = std::time(nullptr);
    char date[64];
    std::strftime(date, sizeof date, "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
    md << "# Accuracy benchmark\n\n";
    md << fmt::format("Generated {} by `{}` ({} runs per scenario, seeds 1000 … {}) on {} ({} cores). "
                      "Every number below comes from that run; rerun the command to reproduce it.\n\n",
                      date, command, runs, 1000 + runs - 1, machine(), std::thread::hardware_concurrency());
    md << "How to read it (the definitions are in `bench/accuracy.cpp`):\n\n"
          "* **RMS x/y/z**: attitude error per body axis [arcsec], pooled over all epochs of all runs.\n"
          "* **σ**: the estimator's own 1σ, RMS over the same epochs; **CRB**: the smoothing Cramér–Rao bound "
          "(the batch solver's posterior σ, the inverse Fisher information JᵀJ at the solution). A filter cannot "
          "reach the smoothing bound; a consistent estimator has RMS ≈ its σ.\n"
          "* **NEES**: mean attitude NEES (3 dof, full covariance) over all epochs and runs; ideal 3. The 95% "
          "interval is that of the mean of N independent runs (epochs within a run are correlated).\n"
          "* **conv.**: runs whose error stays within 10σ on every axis over the whole second half of the "
          "record (a run that did not converge is off by many σ; a correct, consistent one fails with probability ~1e-23 per sample). "
          "For attitude-holding scenarios the true initial attitude is uniform over SO(3) in every run; "
          "`mekf (wrong init)` starts the MEKF from a uniformly random wrong attitude with a 180° 1σ "
          "covariance (the filter detects the large uncertainty and re-initializes from QUEST).\n"
          "* **recall / false alarms**: rejected false stars / false stars, and rejected true stars / true "
          "stars (MEKF and smoother: χ² gating; batch: σ-editing at 4·RMS with a Huber loss).\n"
          "* **time**: the estimator alone per run, mean [s].\n"
          "* `calibration`: the batch without and with `--calibrate gyro,alignment,latency` (the errors are not "
          "declared); the CRB there is the calibrating batch's σ (docs/calibration.md).\n"
          "* `attitude-output`: trackers that report only their own attitude q_I_S (QUEST of their stars, "
          "anisotropic σ: the roll about the boresight is the weak axis); `stars-vs-attitudes`: the same exposures "
          "as stars alone and as attitudes alone, both against the stars' bound.\n\n";

    for (const std::string& name : scenarios) {
      const bool versus = name == "stars-vs-attitudes";
      const sim::Scenario base = versus ? both_outputs(sim::builtin_scenario("attitude-output")) : sim::builtin_scenario(name);
      std::map<std::string, Accumulator> acc;
      // The calibration scenario's errors are not declared: the batch with and without estimating
      // them, the calibrated one giving the bound.
      const bool calibrating = name == "calibration";
      const bool attitude_only = name == "attitude-output";
      const std::vector<std::string> methods =
          calibrating    ? std::vector<std::string>{"batch", "batch --calibrate"}
          : versus       ? std::vector<std::string>{"batch (stars)", "batch (attitudes)", "smoother (stars)",
                                                    "smoother (attitudes)"}
          : attitude_only ? std::vector<std::string>{"mekf", "smoother", "batch"}
                          : std::vector<std::string>{"mekf", "smoother", "batch", "mekf (wrong init)"};
      const std::string bound_method = calibrating ? "batch --calibrate" : versus ? "batch (stars)" : "batch";
      Eigen::Vector3d crb_sum = Eigen::Vector3d::Zero();
      std::size_t crb_n = 0;
      std::size_t skipped = 0;
      for (int run = 0; run < runs; ++run) {
        const std::uint64_t seed = 1000 + static_cast<std::uint64_t>(run);
        std::mt19937_64 gen(seed * 7919 + 17);
        sim::Scenario s = base;
        if (holds_attitude(s)) s.attitude.q0_I_B = random_rotation(gen);
        const sim::SimulatedDataset sim = sim::simulate(s, catalog, seed);
        std::size_t star_count = sim.attitudes.size();
        for (const StarExposure& e : sim.exposures) star_count += e.stars.size();
        if (star_count < 10) {
          // A random attitude can keep every tracker on the Sun or the Earth: nothing to estimate.
          ++skipped;
          continue;
        }
        io::Dataset data;
        data.info = sim.info;
        data.gyro = sim.gyro;
        data.exposures = sim.exposures;
        data.attitudes = sim.attitudes;
        const fs::path truth = c.tmp / "truth.csv";
        {
          io::TruthWriter w(truth, true);
          for (const AttitudeSample& a : sim.truth) w.write(a);
          w.commit();
        }
        std::set<std::tuple<double, std::size_t, std::size_t>> is_false;
        for (const sim::FalseStar& f : sim.false_stars) {
          const StarExposure& e = sim.exposures[f.exposure];
          is_false.insert({e.t, e.tracker, f.star});
        }
        std::size_t total_stars = 0;
        for (const StarExposure& e : sim.exposures) total_stars += e.stars.size();
        for (const std::string& m : methods) {
          Accumulator& a = acc[m];
          app::EstimateResult r;
          const auto t0 = std::chrono::steady_clock::now();
          try {
            if (m == "mekf (wrong init)") {
              r = mekf_from_wrong_attitude(data, random_rotation(gen));
            } else if (versus) {
              // One output of the same exposures: the stars or the attitudes.
              io::Dataset one = data;
              const bool stars = m.find("(stars)") != std::string::npos;
              (stars ? one.attitudes.clear() : one.exposures.clear());
              app::EstimateOptions o;
              o.method = app::parse_method(m.substr(0, m.find(' ')));
              o.collect_residuals = true;
              r = app::run_estimator(one, o);
            } else {
              app::EstimateOptions o;
              o.method = m == "batch --calibrate" ? app::Method::batch : app::parse_method(m);
              if (m == "batch --calibrate") o.calibration = CalibrationGroups{true, true, true, 0};
              o.collect_residuals = true;
              r = app::run_estimator(data, o);
            }
          } catch (const std::exception& e) {
            // A failed run counts as not converged; its message goes into the report.
            ++a.runs;
            a.failures.push_back(fmt::format("seed {}: {}", seed, e.what()));
            continue;
          }
          a.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          const std::vector<evaluation::EvaluationPoint> points = evaluate_rows(c, truth, data.info, r);
          accumulate(a, points);
          if (m == bound_method) {
            for (const evaluation::EvaluationPoint& p : points) crb_sum += p.sigma_att.cwiseAbs2();
            crb_n += points.size();
          }
          // Star rejections: not for the MEKF started by hand, nor for a run on the attitudes alone.
          if (m != "mekf (wrong init)" && m.find("(attitudes)") == std::string::npos) {
            a.false_total += is_false.size();
            a.true_total += total_stars - is_false.size();
            for (const app::StarVerdict& sr : r.residuals) {
              if (!sr.rejected) continue;
              if (is_false.count({sr.t, sr.tracker, sr.index})) {
                ++a.false_rejected;
              } else {
                ++a.true_rejected;
              }
            }
          }
        }
        fmt::print(stderr, "\r{}: run {}/{} ", name, run + 1, runs);
      }
      fmt::print(stderr, "\n");
      const Eigen::Vector3d crb = (crb_sum / static_cast<double>(std::max<std::size_t>(crb_n, 1))).cwiseSqrt() * kArcsec;
      const std::size_t used = std::max<std::size_t>(static_cast<std::size_t>(runs) - skipped, 1);
      const auto [lo, hi] = evaluation::mean_nees_interval(used, 3);
      md << fmt::format("## `{}` — {}\n\n", name,
                        versus ? "the attitude-output spacecraft with both outputs of every exposure: the stars alone "
                                 "and the trackers' QUEST attitudes alone (CRB: the batch on the stars)"
                               : sim::builtin_scenario_description(name));
      md << fmt::format("CRB x/y/z: {:.3f} / {:.3f} / {:.3f} arcsec. NEES 95% interval for {} runs: [{:.2f}, {:.2f}].\n\n",
                        crb.x(), crb.y(), crb.z(), used, lo, hi);
      md << "| estimator | RMS x / y / z [″] | σ x / y / z [″] | RMS / CRB (worst axis) | NEES | conv. | recall | false alarms | time [s] |\n";
      md << "|---|---|---|---|---|---|---|---|---|\n";
      for (const std::string& m : methods) {
        const Accumulator& a = acc[m];
        const double n = static_cast<double>(std::max<std::size_t>(a.samples, 1));
        const Eigen::Vector3d rms = (a.sum_err2 / n).cwiseSqrt() * kArcsec;
        const Eigen::Vector3d sig = (a.sum_sigma2 / n).cwiseSqrt() * kArcsec;
        const double ratio = (rms.array() / crb.array()).maxCoeff();
        const std::string recall =
            m == "mekf (wrong init)" || a.false_total == 0
                ? "–"
                : fmt::format("{:.1f}%", 100.0 * static_cast<double>(a.false_rejected) / static_cast<double>(a.false_total));
        const std::string alarms =
            m == "mekf (wrong init)" || a.true_total == 0
                ? "–"
                : fmt::format("{:.3f}%", 100.0 * static_cast<double>(a.true_rejected) / static_cast<double>(a.true_total));
        md << fmt::format("| {} | {:.3f} / {:.3f} / {:.3f} | {:.3f} / {:.3f} / {:.3f} | {:.2f} | {:.2f} | {}/{} | {} | {} | {:.3f} |\n",
                          m, rms.x(), rms.y(), rms.z(), sig.x(), sig.y(), sig.z(), ratio, a.sum_nees / n, a.converged,
                          a.runs, recall, alarms, a.seconds / static_cast<double>(std::max<std::size_t>(a.runs, 1)));
      }
      if (skipped > 0) {
        md << fmt::format("\n{} of {} runs had fewer than 10 stars in total (a random attitude kept the trackers on the "
                          "Sun or the Earth) and were skipped.\n", skipped, runs);
      }
      for (const std::string& m : methods) {
        for (const std::string& f : acc[m].failures) md << fmt::format("\n{} failed: {}\n", m, f);
      }
      md << "\n";
    }
    const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    md << fmt::format("Total wall time of the benchmark: {:.0f} s.\n", total);
    std::error_code ec;
    fs::remove_all(c.tmp, ec);
    std::ofstream f(out + ".tmp");
    f << md.str();
    f.close();
    if (!f) throw std::runtime_error("cannot write " + out + ".tmp");
    fs::rename(out + ".tmp", out);
    fmt::print("{}", md.str());
    return 0;
  } catch (const std::exception& e) {
    fmt::print(stderr, "hamilton_accuracy: error: {}\n", e.what());
    return 1;
  }
}
