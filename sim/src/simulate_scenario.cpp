// Scenarios: validation, the built-in set, and the scenario JSON format (docs/simulator.md).
#include <hamilton/core/rotation.hpp>
#include <hamilton/internal/text.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/io/file_checks.hpp>
#include <hamilton/core/input_error.hpp>
#include <hamilton/sim/simulate.hpp>

#include <hamilton/internal/json_lines.hpp>

#include <Eigen/Eigenvalues>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <numbers>
#include <stdexcept>
#include <utility>

namespace hamilton::sim {

namespace {

using json = nlohmann::json;
using ojson = nlohmann::ordered_json;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kArcsec = kDeg / 3600.0;

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

// ---------------------------------------------------------------------------------------------
// Validation (std::invalid_argument naming the field).
// ---------------------------------------------------------------------------------------------

[[noreturn]] void invalid(const std::string& field, const std::string& what) {
  throw std::invalid_argument("scenario: " + field + ": " + what);
}

void check_unit_quaternion(const Quaternion& q, const std::string& field) {
  if (!q.xyzw().allFinite() || std::abs(q.norm() - 1.0) > io::kQuaternionNormTolerance) {
    invalid(field, "must be a unit quaternion");
  }
}

// Problems with an inertia tensor, shared by the validator and the JSON reader.
std::optional<std::string> inertia_problem(const Eigen::Matrix3d& J) {
  if (!J.allFinite()) return "must be finite";
  if ((J - J.transpose()).cwiseAbs().maxCoeff() > 1e-12 * J.cwiseAbs().maxCoeff()) return "must be symmetric";
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(J);
  const Eigen::Vector3d m = eig.eigenvalues();  // ascending
  if (!(m[0] > 0.0)) return "must be positive definite";
  // A rigid body's principal moments satisfy the triangle inequality (I1 + I2 >= I3).
  if (m[0] + m[1] < m[2] * (1.0 - 1e-12)) return "principal moments violate the triangle inequality I1 + I2 >= I3";
  return std::nullopt;
}

}  // namespace

void validate_scenario(const Scenario& s) {
  if (const std::string why = sky::Instant::utc_iso_error(s.epoch); !why.empty()) invalid("epoch", why);
  if (!(s.duration > 0.0 && std::isfinite(s.duration))) invalid("duration", "must be finite and > 0");
  if (s.truth_substeps < 1 || s.truth_substeps > 10000) invalid("truth_substeps", "must be in [1, 10000]");

  const OrbitModel& o = s.orbit;
  if (!(o.altitude_m > 0.0 && o.altitude_m < 1e9)) invalid("orbit.altitude_m", "must be in (0, 1e9) m");
  if (!(o.inclination_rad >= 0.0 && o.inclination_rad <= std::numbers::pi)) invalid("orbit.inclination", "must be in [0, 180] deg");
  if (!std::isfinite(o.raan_rad)) invalid("orbit.raan", "must be finite");
  if (!std::isfinite(o.arg_latitude_rad)) invalid("orbit.arg_latitude", "must be finite");

  const AttitudeProfile& a = s.attitude;
  check_unit_quaternion(a.q0_I_B, "attitude.q_I_B");
  if (!finite(a.omega_B)) invalid("attitude.omega_B", "must be finite");
  if (a.kind == MotionKind::tumble) {
    if (const auto p = inertia_problem(a.inertia)) invalid("attitude.inertia", *p);
  }
  if (a.kind == MotionKind::slews) {
    double end = 0.0;
    for (std::size_t i = 0; i < a.slews.size(); ++i) {
      const Slew& w = a.slews[i];
      const std::string f = fmt::format("attitude.slews[{}]", i);
      if (!(w.start >= end && std::isfinite(w.start))) invalid(f + ".start", "must be finite, >= 0 and after the previous slew ends");
      if (!(w.duration > 0.0 && std::isfinite(w.duration))) invalid(f + ".duration", "must be finite and > 0");
      if (!(finite(w.axis_B) && std::abs(w.axis_B.norm() - 1.0) <= 1e-9)) invalid(f + ".axis_B", "must be a unit vector");
      if (!(w.angle > 0.0 && w.angle <= std::numbers::pi)) invalid(f + ".angle", "must be in (0, 180] deg");
      end = w.start + w.duration;
    }
  }

  const GyroSimulation& g = s.gyro;
  if (!(g.rate_hz > 0.0 && g.rate_hz <= 1e5)) invalid("gyro.rate_hz", "must be in (0, 1e5]");
  if (s.duration * g.rate_hz > 5e8) invalid("gyro.rate_hz", "duration * rate_hz exceeds 5e8 samples");
  check_unit_quaternion(g.q_B_G, "gyro.q_body_sensor");
  if (!(g.arw >= 0.0 && std::isfinite(g.arw))) invalid("gyro.arw", "must be finite and >= 0");
  if (!(g.rrw >= 0.0 && std::isfinite(g.rrw))) invalid("gyro.rrw", "must be finite and >= 0");
  if (!(g.bias_sigma >= 0.0 && std::isfinite(g.bias_sigma))) invalid("gyro.bias_sigma", "must be finite and >= 0");
  if (g.initial_bias_G && !finite(*g.initial_bias_G)) invalid("gyro.initial_bias", "must be finite");
  if (!finite(g.scale_factor) || g.scale_factor.cwiseAbs().maxCoeff() >= 0.5) invalid("gyro.scale_factor", "must be finite with |s| < 0.5");
  if (!g.misalignment.allFinite() || g.misalignment.diagonal().cwiseAbs().maxCoeff() != 0.0 ||
      g.misalignment.cwiseAbs().maxCoeff() >= 0.5) {
    invalid("gyro.misalignment", "must be finite, with zero diagonal and |m| < 0.5");
  }
  if (!(g.quantum >= 0.0 && std::isfinite(g.quantum))) invalid("gyro.quantum", "must be finite and >= 0");
  if (g.saturation && !(*g.saturation > 0.0 && std::isfinite(*g.saturation))) invalid("gyro.saturation", "must be finite and > 0");

  if (s.trackers.empty()) invalid("star_trackers", "at least one star tracker is required");
  for (std::size_t i = 0; i < s.trackers.size(); ++i) {
    const TrackerSimulation& t = s.trackers[i];
    const std::string f = fmt::format("star_trackers[{}]", i);
    if (const auto p = io::csv::text_field_problem(t.id)) invalid(f + ".id", *p);
    for (std::size_t j = 0; j < i; ++j) {
      if (s.trackers[j].id == t.id) invalid(f + ".id", fmt::format("duplicate tracker id '{}'", t.id));
    }
    check_unit_quaternion(t.q_B_S, f + ".q_body_sensor");
    if (!(t.sigma > 0.0 && t.sigma < 0.1)) invalid(f + ".sigma", "must be in (0, 0.1) rad");
    if (t.sigma_reference_magnitude && !std::isfinite(*t.sigma_reference_magnitude)) invalid(f + ".sigma_reference_magnitude", "must be finite");
    if (!(t.fov_half_angle > 0.0 && t.fov_half_angle < std::numbers::pi / 2)) invalid(f + ".fov_half_angle", "must be in (0, 90) deg");
    if (!std::isfinite(t.max_magnitude)) invalid(f + ".max_magnitude", "must be finite");
    if (t.max_stars < 1) invalid(f + ".max_stars", "must be >= 1");
    if (!(t.rate_hz > 0.0 && t.rate_hz <= 1e3)) invalid(f + ".rate_hz", "must be in (0, 1000]");
    if (s.duration * t.rate_hz > 1e8) invalid(f + ".rate_hz", "duration * rate_hz exceeds 1e8 exposures");
    if (!(t.time_offset >= 0.0 && t.time_offset < 1.0 / t.rate_hz)) invalid(f + ".time_offset", "must be in [0, 1 / rate_hz)");
    if (!(t.false_star_fraction >= 0.0 && t.false_star_fraction < 1.0)) invalid(f + ".false_star_fraction", "must be in [0, 1)");
    if (!(t.sun_exclusion >= 0.0 && t.sun_exclusion <= std::numbers::pi)) invalid(f + ".sun_exclusion", "must be in [0, 180] deg");
    if (!(t.earth_exclusion >= 0.0 && t.earth_exclusion <= std::numbers::pi)) invalid(f + ".earth_exclusion", "must be in [0, 180] deg");
    if (!(std::abs(t.latency) <= io::kMaxLatency)) invalid(f + ".latency", fmt::format("must be finite, within +-{} s", io::kMaxLatency));
    if (t.output != TrackerOutput::stars && t.output != TrackerOutput::attitude && t.output != TrackerOutput::both) {
      invalid(f + ".output", "must be stars, attitude or both");
    }
    if (!(t.alignment_error.cwiseAbs().maxCoeff() <= kMaxAlignmentError)) {
      invalid(f + ".alignment_error", "must be finite, each component within +-3600 arcsec (1 deg)");
    }
  }
  // Declared values must be ones dataset.json can hold.
  if (s.declare_calibration.value_or(false)) {
    if (!(g.scale_factor.cwiseAbs().maxCoeff() <= io::kMaxScaleFactor)) {
      invalid("gyro.scale_factor", fmt::format("must be within +-{} when declare_calibration is true (dataset.json's range)",
                                               io::kMaxScaleFactor));
    }
    if (!(g.misalignment.cwiseAbs().maxCoeff() <= io::kMaxMisalignment)) {
      invalid("gyro.misalignment", fmt::format("must be within +-{} when declare_calibration is true (dataset.json's range)",
                                               io::kMaxMisalignment));
    }
  }
}

// =============================================================================================
// Built-in scenarios
// =============================================================================================

namespace {

struct Builtin {
  const char* name;
  const char* description;
  Scenario (*make)();
};

// A mid-grade gyro (ARW ≈ 0.001 deg/√h scaled as in the format example, bias ≈ 1 deg/h) and a
// typical small star tracker (6″ per axis, 10° half-angle field, 10 stars to V 6).
GyroSimulation standard_gyro(double rate_hz) {
  GyroSimulation g;
  g.rate_hz = rate_hz;
  g.arw = 3.1623e-7;
  g.rrw = 3.1623e-10;
  g.bias_sigma = 4.8e-6;
  return g;
}

TrackerSimulation standard_tracker(const std::string& id, const Quaternion& q_B_S, double rate_hz) {
  TrackerSimulation t;
  t.id = id;
  t.q_B_S = q_B_S;
  t.sigma = 6.0 * kArcsec;
  t.fov_half_angle = 10.0 * kDeg;
  t.max_magnitude = 6.0;
  t.max_stars = 10;
  t.rate_hz = rate_hz;
  t.sun_exclusion = 30.0 * kDeg;
  t.earth_exclusion = 20.0 * kDeg;
  return t;
}

// Boresight (+z_S) tilted from −z_B (zenith when nadir pointing) by `tilt` towards +y_B
// (rotation about x_B by π + tilt) or towards +x_B (about y_B by π − tilt).
Quaternion zenith_tilted_toward_y(double tilt) { return from_axis_angle(Eigen::Vector3d::UnitX().eval(), std::numbers::pi + tilt); }
Quaternion zenith_tilted_toward_x(double tilt) { return from_axis_angle(Eigen::Vector3d::UnitY().eval(), std::numbers::pi - tilt); }

OrbitModel sso_500km(double raan_deg) {
  OrbitModel o;
  o.altitude_m = 500e3;
  o.inclination_rad = 97.4 * kDeg;
  o.raan_rad = raan_deg * kDeg;
  return o;
}

Scenario make_default() {
  Scenario s;
  s.name = "default";
  s.duration = 600.0;
  // Dawn–dusk orbit at the March equinox: the Sun is near the orbit normal (−y_B), so the two
  // zenith-side trackers never see it; 10 minutes at 10 Hz gyro, 2 × 1 Hz trackers.
  s.orbit = sso_500km(90.0);
  s.attitude.kind = MotionKind::nadir;
  s.gyro = standard_gyro(10.0);
  s.trackers.push_back(standard_tracker("st1", zenith_tilted_toward_y(30.0 * kDeg), 1.0));
  TrackerSimulation st2 = standard_tracker("st2", zenith_tilted_toward_x(-30.0 * kDeg), 1.0);
  st2.time_offset = 0.5;
  s.trackers.push_back(st2);
  return s;
}

Scenario make_inertial_hold() {
  Scenario s;
  s.name = "inertial-hold";
  s.duration = 1800.0;
  s.orbit = sso_500km(0.0);
  s.attitude.kind = MotionKind::inertial;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(1.0, 2.0, 3.0), 1.0);
  s.gyro = standard_gyro(10.0);
  s.trackers.push_back(standard_tracker("st1", Quaternion::identity(), 1.0));
  return s;
}

Scenario make_spin() {
  Scenario s;
  s.name = "spin";
  s.duration = 600.0;
  s.orbit = sso_500km(90.0);
  s.attitude.kind = MotionKind::spin;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(0.0, 1.0, 0.0), 0.3);
  s.attitude.omega_B = Eigen::Vector3d(0.2, -0.1, 0.5) * kDeg;  // ≈ 0.55 deg/s
  s.gyro = standard_gyro(20.0);
  s.trackers.push_back(standard_tracker("st1", from_axis_angle(Eigen::Vector3d(1.0, 0.0, 0.0), 0.5), 2.0));
  return s;
}

Scenario make_nadir_leo() {
  Scenario s;
  s.name = "nadir-leo";
  s.duration = 5700.0;  // about one orbit (94.6 min at 500 km)
  // Noon–midnight orbit: the Sun lies near the orbit plane, so st1 (close to the plane) sweeps
  // through it once per orbit and loses it for a while; st2 stays clear. Some false stars.
  s.orbit = sso_500km(0.0);
  s.attitude.kind = MotionKind::nadir;
  s.gyro = standard_gyro(10.0);
  TrackerSimulation st1 = standard_tracker("st1", zenith_tilted_toward_x(20.0 * kDeg), 1.0);
  st1.false_star_fraction = 0.02;
  TrackerSimulation st2 = standard_tracker("st2", zenith_tilted_toward_y(50.0 * kDeg), 1.0);
  st2.false_star_fraction = 0.02;
  st2.time_offset = 0.5;
  s.trackers = {st1, st2};
  return s;
}

Scenario make_slew() {
  Scenario s;
  s.name = "slew";
  s.duration = 600.0;
  s.orbit = sso_500km(90.0);
  s.attitude.kind = MotionKind::slews;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(0.0, 0.0, 1.0), 0.7);
  s.attitude.slews = {
      Slew{60.0, 60.0, Eigen::Vector3d::UnitZ(), 30.0 * kDeg},
      Slew{180.0, 120.0, Eigen::Vector3d::UnitX(), 90.0 * kDeg},
      Slew{360.0, 90.0, Eigen::Vector3d(1.0, 1.0, 0.0).normalized(), 45.0 * kDeg},
  };
  s.gyro = standard_gyro(20.0);
  s.trackers.push_back(standard_tracker("st1", Quaternion::identity(), 2.0));
  return s;
}

Scenario make_tumble() {
  Scenario s;
  s.name = "tumble";
  s.duration = 600.0;
  s.orbit = sso_500km(90.0);
  s.attitude.kind = MotionKind::tumble;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(1.0, -1.0, 0.5), 0.4);
  s.attitude.omega_B = Eigen::Vector3d(1.0, 0.3, 1.5) * kDeg;
  s.attitude.inertia = Eigen::Vector3d(10.0, 15.0, 20.0).asDiagonal();
  s.attitude.inertia(0, 1) = s.attitude.inertia(1, 0) = 0.5;
  s.gyro = standard_gyro(20.0);
  s.trackers.push_back(standard_tracker("st1", Quaternion::identity(), 2.0));
  s.trackers.push_back(standard_tracker("st2", from_axis_angle(Eigen::Vector3d(1.0, 0.0, 0.0), 1.5), 2.0));
  s.trackers.back().time_offset = 0.25;
  return s;
}

Scenario make_false_stars() {
  // The default geometry with 5% false stars per tracker: the outlier tests of the estimators
  // (gating, robust loss, σ-editing) and their recall / false-alarm figures run on it.
  Scenario s = make_default();
  s.name = "false-stars";
  for (TrackerSimulation& t : s.trackers) t.false_star_fraction = 0.05;
  return s;
}

Scenario make_full_day() {
  // The scale case of the batch solver and the filter benchmarks: 24 h of nadir pointing in the
  // dawn–dusk orbit (no Sun outages), 864,000 gyro samples at 10 Hz, 86,400 exposures of one
  // tracker at 1 Hz with at most 5 stars each.
  Scenario s;
  s.name = "full-day";
  s.duration = 86400.0;
  s.orbit = sso_500km(90.0);
  s.attitude.kind = MotionKind::nadir;
  s.gyro = standard_gyro(10.0);
  TrackerSimulation st1 = standard_tracker("st1", zenith_tilted_toward_y(30.0 * kDeg), 1.0);
  st1.max_stars = 5;
  s.trackers.push_back(st1);
  return s;
}

// The sensors of the calibration scenarios: every calibration parameter has an error that
// dataset.json does not declare (declare_calibration false), sized like a good gyro and tracker
// pair after ground calibration: scale factors of a few hundred ppm, misalignments of 30–100 µrad,
// a 50″ mounting error of the second tracker (the first is the reference) and latencies of 20 and
// 50 ms. Two trackers 90° apart. The orbit is geostationary, where the Earth's disc is 8.7° in
// radius: motion about every axis in LEO would point each tracker at the Earth (68° in radius at
// 500 km) half of the time.
void add_calibration_sensors(Scenario& s) {
  s.orbit = OrbitModel{};
  s.orbit.altitude_m = 35786e3;
  s.orbit.inclination_rad = 0.0;
  s.gyro = standard_gyro(10.0);
  s.gyro.scale_factor = Eigen::Vector3d(300e-6, -200e-6, 250e-6);
  s.gyro.misalignment << 0.0, 50e-6, -30e-6,
                         80e-6, 0.0, 100e-6,
                         -60e-6, 40e-6, 0.0;
  TrackerSimulation st1 = standard_tracker("st1", from_axis_angle(Eigen::Vector3d::UnitX().eval(), 20.0 * kDeg), 1.0);
  st1.latency = 0.020;
  // Boresight near +x_B (a rotation of about 90° about y_B).
  TrackerSimulation st2 = standard_tracker("st2", from_axis_angle(Eigen::Vector3d(0.1, 1.0, 0.0), 90.0 * kDeg), 1.0);
  st2.time_offset = 0.5;
  st2.latency = 0.050;
  st2.alignment_error = Eigen::Vector3d(24.0, -32.0, 30.0) * kArcsec;  // |δ| = 50″
  s.trackers = {st1, st2};
  s.declare_calibration = false;
}

Scenario make_calibration() {
  // Agile motion about every axis, which makes every parameter observable: K multiplies the rate
  // (each column of K needs a rate about its axis, of both signs to tell it from the bias), a
  // latency looks like an attitude error of rate × latency, and an alignment error is fixed in
  // the tracker whatever the motion. 30 rest-to-rest slews of 60° in 200 s (peak rate 0.6°/s)
  // about ±x, ±y, ±z in turn, each followed by a 40 s hold.
  Scenario s;
  s.name = "calibration";
  s.duration = 7200.0;
  s.attitude.kind = MotionKind::slews;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(0.3, -0.5, 0.8), 0.9);
  const Eigen::Vector3d axes[] = {Eigen::Vector3d::UnitX(),  Eigen::Vector3d::UnitY(),  Eigen::Vector3d::UnitZ(),
                                  -Eigen::Vector3d::UnitX(), -Eigen::Vector3d::UnitY(), -Eigen::Vector3d::UnitZ()};
  for (int i = 0; i < 30; ++i) {
    s.attitude.slews.push_back(Slew{20.0 + 240.0 * i, 200.0, axes[i % 6], 60.0 * kDeg});
  }
  add_calibration_sensors(s);
  return s;
}

Scenario make_calibration_weak() {
  // The calibration scenario's sensors and errors under a slow spin about z_B (0.05°/s, one turn
  // in the 2 h): the rate about x and y is zero, so the first two columns of K are invisible, and
  // the rate about z is constant, so K ω is a constant that the bias absorbs; a latency is then a
  // constant rotation of the tracker about the spin axis, which an alignment error also is.
  Scenario s;
  s.name = "calibration-weak";
  s.duration = 7200.0;
  s.attitude.kind = MotionKind::spin;
  s.attitude.q0_I_B = from_axis_angle(Eigen::Vector3d(0.3, -0.5, 0.8), 0.9);
  s.attitude.omega_B = Eigen::Vector3d(0.0, 0.0, 0.05 * kDeg);
  add_calibration_sensors(s);
  return s;
}

Scenario make_attitude_output() {
  // Trackers that solve their own attitude: the default scenario's geometry and gyro, both
  // trackers in attitude mode (tracker_attitudes.csv, no stars.csv). With 6″ stars in a 10°
  // field the solutions have about 2″ cross-boresight and 16″ about the boresight.
  Scenario s = make_default();
  s.name = "attitude-output";
  for (TrackerSimulation& t : s.trackers) t.output = TrackerOutput::attitude;
  return s;
}

constexpr Builtin kBuiltins[] = {
    {"default", "10 min LEO nadir pointing (dawn-dusk 500 km SSO), gyro 10 Hz, 2 trackers at 1 Hz; used by `hamilton demo`",
     make_default},
    {"inertial-hold", "30 min inertial hold in LEO (500 km SSO), gyro 10 Hz, 1 tracker at 1 Hz", make_inertial_hold},
    {"spin", "10 min constant spin at 0.55 deg/s, gyro 20 Hz, 1 tracker at 2 Hz", make_spin},
    {"nadir-leo", "one orbit (95 min) nadir pointing at 500 km, 2 trackers, Sun outages, 2% false stars", make_nadir_leo},
    {"slew", "10 min: three rest-to-rest eigenaxis slews (30, 90, 45 deg), gyro 20 Hz, 1 tracker at 2 Hz", make_slew},
    {"tumble", "10 min torque-free tumble (asymmetric body, 1.8 deg/s), gyro 20 Hz, 2 trackers at 2 Hz", make_tumble},
    {"false-stars", "the default scenario with 5% false stars in both trackers", make_false_stars},
    {"full-day", "24 h nadir pointing, gyro 10 Hz, 1 tracker at 1 Hz with at most 5 stars (the scale case)",
     make_full_day},
    {"calibration",
     "2 h of 0.6 deg/s slews about every axis in GEO, 2 trackers; undeclared gyro scale factor and misalignment, tracker "
     "latencies (20, 50 ms) and a 50 arcsec mounting error (calibration_truth.json)",
     make_calibration},
    {"calibration-weak",
     "2 h slow spin (0.05 deg/s about z) in GEO, the calibration scenario's errors: K and latency mostly unobservable",
     make_calibration_weak},
    {"attitude-output",
     "the default scenario with both trackers outputting their own attitude (QUEST of their stars, with covariance) "
     "instead of stars",
     make_attitude_output},
};

const Builtin& find_builtin(std::string_view name) {
  for (const Builtin& b : kBuiltins) {
    if (name == b.name) return b;
  }
  throw std::invalid_argument(fmt::format("unknown built-in scenario '{}'", name));
}

}  // namespace

std::vector<std::string> builtin_scenario_names() {
  std::vector<std::string> names;
  for (const Builtin& b : kBuiltins) names.emplace_back(b.name);
  return names;
}

std::string builtin_scenario_description(std::string_view name) { return find_builtin(name).description; }

Scenario builtin_scenario(std::string_view name) {
  Scenario s = find_builtin(name).make();
  validate_scenario(s);
  return s;
}

// =============================================================================================
// Scenario JSON
// =============================================================================================

namespace {

struct Node {
  const json* v;
  std::string path;  // JSON pointer (internal::escape_pointer_token)
  std::string name;  // as users read it: "star_trackers[0].sigma_arcsec"
};

class Reader {
 public:
  Reader(std::string file, const std::map<std::string, std::size_t>& lines) : file_(std::move(file)), lines_(lines) {}

  [[noreturn]] void fail(const Node& n, const std::string& m) const {
    const auto it = lines_.find(n.path);
    throw InputError(file_, it == lines_.end() ? 0 : it->second, n.name.empty() ? m : n.name + ": " + m);
  }
  // Rejects keys not in `allowed` (the scenario format is strict so that typos are caught).
  void only(const Node& obj, std::initializer_list<const char*> allowed) const {
    if (!obj.v->is_object()) fail(obj, "expected an object");
    for (auto it = obj.v->begin(); it != obj.v->end(); ++it) {
      if (std::none_of(allowed.begin(), allowed.end(), [&](const char* a) { return it.key() == a; })) {
        std::string list;
        for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
        fail(child(obj, it.key()), fmt::format("unknown key (allowed here: {})", list));
      }
    }
  }
  Node child(const Node& obj, const std::string& key) const {
    return Node{&(*obj.v)[key], obj.path + "/" + internal::escape_pointer_token(key),
                obj.name.empty() ? key : obj.name + "." + key};
  }
  std::optional<Node> find(const Node& obj, const std::string& key) const {
    if (!obj.v->contains(key)) return std::nullopt;
    return child(obj, key);
  }
  Node get(const Node& obj, const std::string& key) const {
    if (auto n = find(obj, key)) return *n;
    fail(obj, fmt::format("missing key '{}'", key));
  }
  Node element(const Node& arr, std::size_t i) const {
    return Node{&(*arr.v)[i], arr.path + "/" + std::to_string(i), fmt::format("{}[{}]", arr.name, i)};
  }
  std::string string(const Node& n) const {
    if (!n.v->is_string()) fail(n, "expected a string");
    return n.v->get<std::string>();
  }
  double number(const Node& n) const {
    if (!n.v->is_number()) fail(n, "expected a number");
    const double x = n.v->get<double>();
    if (!std::isfinite(x)) fail(n, "must be finite");
    return x;
  }
  // A number in [lo, hi] (open ends where the flags say so).
  double number_in(const Node& n, double lo, double hi, bool lo_open = false, bool hi_open = false) const {
    const double x = number(n);
    const bool ok = (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
    if (!ok) {
      fail(n, fmt::format("must be in {}{}, {}{}, found {}", lo_open ? "(" : "[", lo, hi, hi_open ? ")" : "]", x));
    }
    return x;
  }
  bool boolean(const Node& n) const {
    if (!n.v->is_boolean()) fail(n, "expected true or false");
    return n.v->get<bool>();
  }
  std::size_t count(const Node& n, std::size_t lo, std::size_t hi) const {
    if (!n.v->is_number_integer() || n.v->get<long long>() < static_cast<long long>(lo) ||
        n.v->get<long long>() > static_cast<long long>(hi)) {
      fail(n, fmt::format("expected an integer in [{}, {}]", lo, hi));
    }
    return static_cast<std::size_t>(n.v->get<long long>());
  }
  Eigen::Vector3d vector3(const Node& n) const {
    if (!n.v->is_array() || n.v->size() != 3) fail(n, "expected an array of 3 numbers");
    return {number(element(n, 0)), number(element(n, 1)), number(element(n, 2))};
  }
  Eigen::Vector3d unit_axis(const Node& n) const {
    const Eigen::Vector3d v = vector3(n);
    if (!(v.norm() > 0.0)) fail(n, "the axis must not be zero");
    return v.normalized();
  }
  Quaternion quaternion(const Node& n) const {
    if (!n.v->is_array() || n.v->size() != 4) fail(n, "expected an array [x, y, z, w] of 4 numbers");
    const Quaternion q = Quaternion::from_xyzw(number(element(n, 0)), number(element(n, 1)), number(element(n, 2)),
                                               number(element(n, 3)));
    if (std::abs(q.norm() - 1.0) > io::kQuaternionNormTolerance) {
      fail(n, fmt::format("quaternion [x, y, z, w] must have unit norm (within {}), norm is {}", io::kQuaternionNormTolerance,
                          q.norm()));
    }
    return q.normalized();
  }
  Eigen::Matrix3d matrix3(const Node& n) const {
    if (!n.v->is_array() || n.v->size() != 3) fail(n, "expected 3 rows of 3 numbers");
    Eigen::Matrix3d m;
    for (std::size_t i = 0; i < 3; ++i) m.row(static_cast<Eigen::Index>(i)) = vector3(element(n, i)).transpose();
    return m;
  }

 private:
  std::string file_;
  const std::map<std::string, std::size_t>& lines_;
};

Scenario read_document(const Reader& r, const Node& doc) {
  r.only(doc, {"name", "epoch", "duration", "truth_substeps", "declare_calibration", "orbit", "attitude", "gyro",
               "star_trackers"});
  Scenario s;
  s.trackers.clear();
  s.name = r.string(r.get(doc, "name"));
  if (const auto n = r.find(doc, "epoch")) {
    s.epoch = r.string(*n);
    if (const std::string why = sky::Instant::utc_iso_error(s.epoch); !why.empty()) r.fail(*n, why);
  }
  if (const auto n = r.find(doc, "duration")) s.duration = r.number_in(*n, 0.0, 1e9, true);
  if (const auto n = r.find(doc, "truth_substeps")) s.truth_substeps = r.count(*n, 1, 10000);
  if (const auto n = r.find(doc, "declare_calibration")) s.declare_calibration = r.boolean(*n);

  if (const auto o = r.find(doc, "orbit")) {
    r.only(*o, {"altitude_m", "inclination_deg", "raan_deg", "arg_latitude_deg"});
    if (const auto n = r.find(*o, "altitude_m")) s.orbit.altitude_m = r.number_in(*n, 0.0, 1e9, true, true);
    if (const auto n = r.find(*o, "inclination_deg")) s.orbit.inclination_rad = r.number_in(*n, 0.0, 180.0) * kDeg;
    if (const auto n = r.find(*o, "raan_deg")) s.orbit.raan_rad = r.number(*n) * kDeg;
    if (const auto n = r.find(*o, "arg_latitude_deg")) s.orbit.arg_latitude_rad = r.number(*n) * kDeg;
  }

  if (const auto a = r.find(doc, "attitude")) {
    if (!a->v->is_object()) r.fail(*a, "expected an object");
    const Node type = r.get(*a, "type");
    const std::string t = r.string(type);
    AttitudeProfile& p = s.attitude;
    if (t == "inertial") {
      p.kind = MotionKind::inertial;
      r.only(*a, {"type", "q_I_B"});
    } else if (t == "spin") {
      p.kind = MotionKind::spin;
      r.only(*a, {"type", "q_I_B", "omega_B"});
    } else if (t == "nadir") {
      p.kind = MotionKind::nadir;
      r.only(*a, {"type"});
    } else if (t == "slews") {
      p.kind = MotionKind::slews;
      r.only(*a, {"type", "q_I_B", "slews"});
    } else if (t == "tumble") {
      p.kind = MotionKind::tumble;
      r.only(*a, {"type", "q_I_B", "omega_B", "inertia"});
    } else {
      r.fail(type, fmt::format("unknown attitude type {} (inertial, spin, nadir, slews, tumble)", internal::quote(t)));
    }
    if (const auto n = r.find(*a, "q_I_B")) p.q0_I_B = r.quaternion(*n);
    if (const auto n = r.find(*a, "omega_B")) p.omega_B = r.vector3(*n);
    if (const auto n = r.find(*a, "inertia")) {
      if (n->v->is_array() && n->v->size() == 3 && (*n->v)[0].is_number()) {
        p.inertia = r.vector3(*n).asDiagonal();
      } else {
        p.inertia = r.matrix3(*n);
      }
      if (const auto problem = inertia_problem(p.inertia)) r.fail(*n, *problem);
    } else if (p.kind == MotionKind::tumble) {
      r.fail(*a, "missing key 'inertia' (3 principal moments or a 3x3 matrix)");
    }
    if (p.kind == MotionKind::spin && !r.find(*a, "omega_B")) r.fail(*a, "missing key 'omega_B'");
    if (p.kind == MotionKind::tumble && !r.find(*a, "omega_B")) r.fail(*a, "missing key 'omega_B'");
    if (const auto list = r.find(*a, "slews")) {
      if (!list->v->is_array()) r.fail(*list, "expected an array");
      double end = 0.0;
      for (std::size_t i = 0; i < list->v->size(); ++i) {
        const Node e = r.element(*list, i);
        r.only(e, {"start", "duration", "axis_B", "angle_deg"});
        Slew w;
        const Node start = r.get(e, "start");
        w.start = r.number_in(start, 0.0, 1e9);
        if (w.start < end) r.fail(start, fmt::format("starts before the previous slew ends (at {} s)", end));
        w.duration = r.number_in(r.get(e, "duration"), 0.0, 1e9, true);
        w.axis_B = r.unit_axis(r.get(e, "axis_B"));
        w.angle = r.number_in(r.get(e, "angle_deg"), 0.0, 180.0, true) * kDeg;
        end = w.start + w.duration;
        p.slews.push_back(w);
      }
    }
  }

  if (const auto g = r.find(doc, "gyro")) {
    r.only(*g, {"rate_hz", "q_body_sensor", "arw", "rrw", "bias_sigma", "initial_bias", "scale_factor", "misalignment",
                "quantum", "saturation"});
    GyroSimulation& m = s.gyro;
    if (const auto n = r.find(*g, "rate_hz")) m.rate_hz = r.number_in(*n, 0.0, 1e5, true);
    if (const auto n = r.find(*g, "q_body_sensor")) m.q_B_G = r.quaternion(*n);
    if (const auto n = r.find(*g, "arw")) m.arw = r.number_in(*n, 0.0, 1.0);
    if (const auto n = r.find(*g, "rrw")) m.rrw = r.number_in(*n, 0.0, 1.0);
    if (const auto n = r.find(*g, "bias_sigma")) m.bias_sigma = r.number_in(*n, 0.0, 1.0);
    if (const auto n = r.find(*g, "initial_bias")) m.initial_bias_G = r.vector3(*n);
    if (const auto n = r.find(*g, "scale_factor")) {
      m.scale_factor = r.vector3(*n);
      if (m.scale_factor.cwiseAbs().maxCoeff() >= 0.5) r.fail(*n, "scale-factor errors must be below 0.5 in magnitude");
    }
    if (const auto n = r.find(*g, "misalignment")) {
      m.misalignment = r.matrix3(*n);
      if (m.misalignment.diagonal().cwiseAbs().maxCoeff() != 0.0) r.fail(*n, "the diagonal must be zero (use scale_factor)");
      if (m.misalignment.cwiseAbs().maxCoeff() >= 0.5) r.fail(*n, "entries must be below 0.5 in magnitude");
    }
    if (const auto n = r.find(*g, "quantum")) m.quantum = r.number_in(*n, 0.0, 1.0);
    if (const auto n = r.find(*g, "saturation")) m.saturation = r.number_in(*n, 0.0, 1e3, true);
  }

  const Node trackers = r.get(doc, "star_trackers");
  if (!trackers.v->is_array() || trackers.v->empty()) r.fail(trackers, "expected a non-empty array of trackers");
  for (std::size_t i = 0; i < trackers.v->size(); ++i) {
    const Node e = r.element(trackers, i);
    r.only(e, {"id", "q_body_sensor", "sigma_arcsec", "sigma_reference_magnitude", "fov_half_angle_deg", "max_magnitude",
               "max_stars", "rate_hz", "time_offset", "false_star_fraction", "sun_exclusion_deg", "earth_exclusion_deg",
               "latency", "alignment_error_arcsec", "output"});
    TrackerSimulation t;
    const Node id = r.get(e, "id");
    t.id = r.string(id);
    if (const auto p = io::csv::text_field_problem(t.id)) r.fail(id, "cannot be a tracker id: " + *p);
    for (const TrackerSimulation& other : s.trackers) {
      if (other.id == t.id) r.fail(id, fmt::format("duplicate tracker id {}", internal::quote(t.id)));
    }
    if (const auto n = r.find(e, "q_body_sensor")) t.q_B_S = r.quaternion(*n);
    if (const auto n = r.find(e, "sigma_arcsec")) t.sigma = r.number_in(*n, 0.0, 20000.0, true, true) * kArcsec;
    if (const auto n = r.find(e, "sigma_reference_magnitude")) t.sigma_reference_magnitude = r.number(*n);
    if (const auto n = r.find(e, "fov_half_angle_deg")) t.fov_half_angle = r.number_in(*n, 0.0, 90.0, true, true) * kDeg;
    if (const auto n = r.find(e, "max_magnitude")) t.max_magnitude = r.number(*n);
    if (const auto n = r.find(e, "max_stars")) t.max_stars = r.count(*n, 1, 100000);
    if (const auto n = r.find(e, "rate_hz")) t.rate_hz = r.number_in(*n, 0.0, 1e3, true);
    if (const auto n = r.find(e, "time_offset")) {
      t.time_offset = r.number_in(*n, 0.0, 1.0 / t.rate_hz, false, true);
    }
    if (const auto n = r.find(e, "false_star_fraction")) t.false_star_fraction = r.number_in(*n, 0.0, 1.0, false, true);
    if (const auto n = r.find(e, "sun_exclusion_deg")) t.sun_exclusion = r.number_in(*n, 0.0, 180.0) * kDeg;
    if (const auto n = r.find(e, "earth_exclusion_deg")) t.earth_exclusion = r.number_in(*n, 0.0, 180.0) * kDeg;
    if (const auto n = r.find(e, "latency")) t.latency = r.number_in(*n, -io::kMaxLatency, io::kMaxLatency);
    if (const auto n = r.find(e, "alignment_error_arcsec")) {
      if (!n->v->is_array() || n->v->size() != 3) r.fail(*n, "expected an array of 3 numbers");
      for (std::size_t k = 0; k < 3; ++k) {
        t.alignment_error[static_cast<Eigen::Index>(k)] = r.number_in(r.element(*n, k), -3600.0, 3600.0) * kArcsec;
      }
    }
    if (const auto n = r.find(e, "output")) {
      const std::string mode = r.string(*n);
      if (mode == "stars") {
        t.output = TrackerOutput::stars;
      } else if (mode == "attitude") {
        t.output = TrackerOutput::attitude;
      } else if (mode == "both") {
        t.output = TrackerOutput::both;
      } else {
        r.fail(*n, fmt::format("unknown output {} (stars, attitude, both)", internal::quote(mode)));
      }
    }
    s.trackers.push_back(std::move(t));
  }
  // Limits that involve several keys.
  if (s.duration * s.gyro.rate_hz > 5e8) r.fail(doc, "duration * gyro.rate_hz exceeds 5e8 samples");
  if (s.declare_calibration.value_or(false)) {
    // Declared values are written to dataset.json, which holds smaller ones than the simulator.
    const std::optional<Node> g = r.find(doc, "gyro");
    if (s.gyro.scale_factor.cwiseAbs().maxCoeff() > io::kMaxScaleFactor) {
      r.fail(r.get(*g, "scale_factor"), fmt::format("must be within +-{} when declare_calibration is true (dataset.json's range)",
                                                    io::kMaxScaleFactor));
    }
    if (s.gyro.misalignment.cwiseAbs().maxCoeff() > io::kMaxMisalignment) {
      r.fail(r.get(*g, "misalignment"), fmt::format("must be within +-{} when declare_calibration is true (dataset.json's range)",
                                                    io::kMaxMisalignment));
    }
  }
  for (std::size_t i = 0; i < s.trackers.size(); ++i) {
    if (s.duration * s.trackers[i].rate_hz > 1e8) r.fail(r.element(trackers, i), "duration * rate_hz exceeds 1e8 exposures");
  }
  return s;
}

ojson vec_json(const Eigen::Vector3d& v) { return ojson::array({v.x(), v.y(), v.z()}); }
ojson quat_json(const Quaternion& q) { return ojson::array({q.x(), q.y(), q.z(), q.w()}); }
ojson mat_json(const Eigen::Matrix3d& m) {
  ojson rows = ojson::array();
  for (int i = 0; i < 3; ++i) rows.push_back(vec_json(m.row(i).transpose()));
  return rows;
}

}  // namespace

Scenario parse_scenario(std::string_view text, const std::string& file_name) {
  const internal::LocatedJson parsed = internal::parse_located_json(text, file_name);
  const Reader reader(file_name, parsed.lines);
  const Node doc{&parsed.root, "", ""};
  if (!parsed.root.is_object()) reader.fail(doc, "expected a JSON object");
  Scenario s = read_document(reader, doc);
  try {
    validate_scenario(s);  // a safety net: the reader above has checked every rule with its line
  } catch (const std::invalid_argument& e) {
    throw InputError(file_name, 0, e.what());
  }
  return s;
}

Scenario read_scenario(const std::filesystem::path& file) {
  io::check_regular_input(file);  // stat first: a FIFO would block the open, a directory reads as empty
  std::ifstream in(file, std::ios::binary);
  if (!in.is_open()) throw InputError(file.string(), 0, "cannot open file");
  std::string text;
  char chunk[65536];
  while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
    text.append(chunk, static_cast<std::size_t>(in.gcount()));
    if (text.size() > io::kMaxJsonBytes) throw InputError(file.string(), 0, "file too large for a scenario");
  }
  if (in.bad()) throw InputError(file.string(), 0, "read error");
  return parse_scenario(text, file.string());
}

std::string format_scenario(const Scenario& s) {
  ojson doc;
  doc["name"] = s.name;
  doc["epoch"] = s.epoch;
  doc["duration"] = s.duration;
  doc["truth_substeps"] = s.truth_substeps;
  // The calibration keys only when set, so that the scenarios from before them are printed (and
  // recorded in simulation.json) as they were.
  if (s.declare_calibration) doc["declare_calibration"] = *s.declare_calibration;
  doc["orbit"] = {{"altitude_m", s.orbit.altitude_m},
                  {"inclination_deg", s.orbit.inclination_rad / kDeg},
                  {"raan_deg", s.orbit.raan_rad / kDeg},
                  {"arg_latitude_deg", s.orbit.arg_latitude_rad / kDeg}};
  ojson a;
  const AttitudeProfile& p = s.attitude;
  switch (p.kind) {
    case MotionKind::inertial:
      a["type"] = "inertial";
      a["q_I_B"] = quat_json(p.q0_I_B);
      break;
    case MotionKind::spin:
      a["type"] = "spin";
      a["q_I_B"] = quat_json(p.q0_I_B);
      a["omega_B"] = vec_json(p.omega_B);
      break;
    case MotionKind::nadir:
      a["type"] = "nadir";
      break;
    case MotionKind::slews: {
      a["type"] = "slews";
      a["q_I_B"] = quat_json(p.q0_I_B);
      ojson list = ojson::array();
      for (const Slew& w : p.slews) {
        list.push_back({{"start", w.start}, {"duration", w.duration}, {"axis_B", vec_json(w.axis_B)}, {"angle_deg", w.angle / kDeg}});
      }
      a["slews"] = list;
      break;
    }
    case MotionKind::tumble:
      a["type"] = "tumble";
      a["q_I_B"] = quat_json(p.q0_I_B);
      a["omega_B"] = vec_json(p.omega_B);
      a["inertia"] = mat_json(p.inertia);
      break;
  }
  doc["attitude"] = a;
  const GyroSimulation& g = s.gyro;
  ojson gj;
  gj["rate_hz"] = g.rate_hz;
  gj["q_body_sensor"] = quat_json(g.q_B_G);
  gj["arw"] = g.arw;
  gj["rrw"] = g.rrw;
  gj["bias_sigma"] = g.bias_sigma;
  if (g.initial_bias_G) gj["initial_bias"] = vec_json(*g.initial_bias_G);
  gj["scale_factor"] = vec_json(g.scale_factor);
  gj["misalignment"] = mat_json(g.misalignment);
  gj["quantum"] = g.quantum;
  if (g.saturation) gj["saturation"] = *g.saturation;
  doc["gyro"] = gj;
  ojson trackers = ojson::array();
  for (const TrackerSimulation& t : s.trackers) {
    ojson tj;
    tj["id"] = t.id;
    tj["q_body_sensor"] = quat_json(t.q_B_S);
    tj["sigma_arcsec"] = t.sigma / kArcsec;
    if (t.sigma_reference_magnitude) tj["sigma_reference_magnitude"] = *t.sigma_reference_magnitude;
    tj["fov_half_angle_deg"] = t.fov_half_angle / kDeg;
    tj["max_magnitude"] = t.max_magnitude;
    tj["max_stars"] = t.max_stars;
    tj["rate_hz"] = t.rate_hz;
    tj["time_offset"] = t.time_offset;
    tj["false_star_fraction"] = t.false_star_fraction;
    tj["sun_exclusion_deg"] = t.sun_exclusion / kDeg;
    tj["earth_exclusion_deg"] = t.earth_exclusion / kDeg;
    if (t.latency != 0.0) tj["latency"] = t.latency;
    if (!(t.alignment_error.array() == 0.0).all()) tj["alignment_error_arcsec"] = vec_json(t.alignment_error / kArcsec);
    // Only when not the default, so that stars-only scenarios print (and record) as before.
    if (t.output == TrackerOutput::attitude) tj["output"] = "attitude";
    if (t.output == TrackerOutput::both) tj["output"] = "both";
    trackers.push_back(tj);
  }
  doc["star_trackers"] = trackers;
  return doc.dump(2) + "\n";
}

}  // namespace hamilton::sim
