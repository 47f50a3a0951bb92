// hamilton — the sensor simulator: scenarios, true attitude trajectories, a gyro model and star
// trackers, written out as a `hamilton-dataset/1` directory (docs/simulator.md).
//
// Conventions (docs/conventions.md):
//   * q_I_B maps body (B) components to inertial (I) components; I is the ICRF (the catalog
//     frame). The orbit is expressed in the same axes (GCRS ≈ ICRF axes; precession/nutation of an
//     Earth-fixed frame play no role here).
//   * omega_B [rad/s] is the rate of B relative to I in B-components: q̇_I_B = ½ q_I_B ⊗ [omega_B, 0].
//   * A gyro sample is the MEAN rate over the interval (t_{k−1}, t_k] that ends at its time stamp,
//     in the gyro frame G (mounting q_B_G). A star tracker with mounting q_B_S sees
//     b_S = transform(q_I_B ⊗ q_B_S, r_I); its boresight is +z of S.
//   * SI units in every struct (s, rad, rad/s, m). Degrees and arcseconds appear only in the
//     scenario JSON, in keys whose names end in _deg / _arcsec.
//
// Randomness: each sensor has its own std::mt19937_64 (the gyro stream 0, tracker i stream i + 1),
// seeded through std::seed_seq from the seed given to simulate() and the stream number, so that
// changing one sensor leaves the noise of the others unchanged. Values are drawn in a fixed order
// through std::normal_distribution / std::uniform_real_distribution: the same scenario, catalog and
// seed give the same output bit for bit with the same standard library (the distributions'
// algorithms are implementation-defined, so another library gives other, equally valid, noise).
#pragma once

#include <hamilton/core/quaternion.hpp>
#include <hamilton/sky/catalog.hpp>
#include <hamilton/io/dataset.hpp>
#include <hamilton/sky/earth_frames.hpp>
#include <hamilton/estimation/calibration.hpp>
#include <hamilton/estimation/measurements.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <random>
#include <string>
#include <string_view>
#include <vector>

namespace hamilton::sim {

// =============================================================================================
// Scenario description
// =============================================================================================

/// A circular Keplerian orbit about a spherical Earth (no J2, no drag), in ICRF axes:
///   r_I(t) = a (cos u P + sin u Q),  u = u0 + n t,  n = sqrt(μ / a³),  a = R_E + altitude,
/// with P = [cos Ω, sin Ω, 0] (ascending node) and Q = [−sin Ω cos i, cos Ω cos i, sin i].
struct OrbitModel {
  double altitude_m = 500e3;        ///< height above the equatorial radius [m], > 0
  double inclination_rad = 97.4 * 3.14159265358979323846 / 180.0;  ///< i [rad], in [0, π] (default: 500 km sun-synchronous)
  double raan_rad = 0.0;            ///< Ω, right ascension of the ascending node [rad]
  double arg_latitude_rad = 0.0;    ///< u0, argument of latitude at t = 0 [rad]
};

/// Gravitational parameter of the Earth [m³/s²] (WGS-84 / IERS value).
inline constexpr double kEarthMu = 3.986004418e14;
/// Equatorial radius of the Earth [m] (WGS-84).
inline constexpr double kEarthRadius = 6378137.0;
/// Astronomical unit [m] (IAU 2012).
inline constexpr double kAstronomicalUnit = 149597870700.0;

/// Position and velocity of the spacecraft relative to the Earth's centre, ICRF axes.
struct OrbitState {
  Eigen::Vector3d r_I;  ///< [m]
  Eigen::Vector3d v_I;  ///< [m/s]
};

/// The circular orbit at t [s] since the epoch. Preconditions: a valid OrbitModel, finite t.
OrbitState orbit_state(const OrbitModel& orbit, double t);
/// Mean motion n = sqrt(μ / a³) [rad/s].
double orbit_mean_motion(const OrbitModel& orbit);

/// One rest-to-rest eigenaxis slew: starting at `start` [s] from the attitude q_s the body is at
/// then, it turns by `angle` [rad] about the fixed body axis `axis_B` in `duration` [s], reaching
/// q_s ⊗ from_axis_angle(axis_B, angle) with zero rate. The angle follows the versine profile
///   θ(τ) = angle (τ − sin(2πτ)/(2π)),  τ = (t − start)/duration ∈ [0, 1],
/// so rate ∝ 1 − cos 2πτ and acceleration ∝ sin 2πτ are continuous and vanish at both ends.
struct Slew {
  double start = 0.0;       ///< [s] ≥ 0; slews must not overlap and must be in time order
  double duration = 60.0;   ///< [s] > 0
  Eigen::Vector3d axis_B = Eigen::Vector3d::UnitZ();  ///< unit body axis (normalized when parsed)
  double angle = 0.0;       ///< [rad], in (0, π]
};

/// How the body moves.
enum class MotionKind {
  inertial,  ///< q_I_B(t) = q0 (the rate is zero)
  spin,      ///< constant body rate: q_I_B(t) = q0 ⊗ Exp(omega_B t)
  nadir,     ///< LVLH nadir pointing: +z_B to the Earth's centre, +y_B along −(orbit normal),
             ///< +x_B = y × z (the velocity direction); omega_B = [0, −n, 0]. q0 is ignored.
  slews,     ///< holds q0 except during the listed slews (closed form)
  tumble,    ///< torque-free rigid body: I ω̇ = −ω × (I ω), integrated numerically (RK4)
};

/// The true attitude motion.
struct AttitudeProfile {
  MotionKind kind = MotionKind::inertial;
  Quaternion q0_I_B = Quaternion::identity();            ///< attitude at t = 0 (not for nadir motion)
  Eigen::Vector3d omega_B = Eigen::Vector3d::Zero();     ///< spin: the rate; tumble: the initial rate [rad/s]
  Eigen::Matrix3d inertia = Eigen::Matrix3d::Identity(); ///< tumble: inertia tensor in B [kg m²], SPD
  std::vector<Slew> slews;                               ///< MotionKind::slews
};

/// The gyro package: mounting, noise and the deterministic error terms.
/// Measured mean rate over (t_{k−1}, t_k], in G, Δt = t_k − t_{k−1} (scale_factor and
/// misalignment are the K of estimation/calibration.hpp):
///   ω̃_k = sat( (I + diag(scale_factor) + misalignment) ω̄_G,k + b̄_k + n_v,k )   then quantized,
/// where ω̄_G,k = R_G_B (1/Δt) ∫ ω_B dt is the true mean rate, b̄_k the mean of the bias over the
/// interval and n_v,k ~ N(0, σ_v²/Δt) per axis (the mean of the white rate noise over Δt).
/// The bias is a random walk in G: b_k = b_{k−1} + σ_u √Δt z₁, sampled exactly together with its
/// interval mean b̄_k = b_{k−1} + (b_k − b_{k−1})/2 + σ_u √(Δt/12) z₂ (z₁, z₂ independent N(0, 1);
/// the joint law of the Wiener increment and its time integral). See docs/simulator.md.
struct GyroSimulation {
  double rate_hz = 10.0;                         ///< sample rate [Hz], > 0
  Quaternion q_B_G = Quaternion::identity();     ///< mounting of the gyro package
  double arw = 0.0;                              ///< σ_v [rad/s^½] ≥ 0
  double rrw = 0.0;                              ///< σ_u [rad/s^{3/2}] ≥ 0
  double bias_sigma = 0.0;                       ///< 1σ of each initial bias component [rad/s] ≥ 0
  std::optional<Eigen::Vector3d> initial_bias_G; ///< given initial bias [rad/s]; else drawn with bias_sigma
  /// Scale-factor errors (dimensionless), |s| < 0.5; within ±io::kMaxScaleFactor when declared.
  Eigen::Vector3d scale_factor = Eigen::Vector3d::Zero();
  /// Axis misalignment / non-orthogonality: a small matrix with zero diagonal added to the identity,
  /// |m| < 0.5; within ±io::kMaxMisalignment when declared. Whether dataset.json declares the two
  /// (as known values) is Scenario::declare_calibration's choice.
  Eigen::Matrix3d misalignment = Eigen::Matrix3d::Zero();
  /// Delta-angle quantum [rad] ≥ 0 (0: none). Each sample's delta-angle ω̃ Δt plus the carried
  /// remainder is rounded to a multiple of the quantum, and the rounding remainder is carried to
  /// the next sample, so the quantized delta-angles never drift from the unquantized sum by more
  /// than half a quantum.
  double quantum = 0.0;
  /// Saturation: each measured rate component is clipped to ±saturation [rad/s] (before
  /// quantization). Absent: no limit.
  std::optional<double> saturation;
};

/// What a star tracker outputs per exposure (scenario JSON `output`).
enum class TrackerOutput {
  stars,     ///< the identified star vectors (stars.csv); the default
  attitude,  ///< its own attitude solution q_I_S with covariance (SimulatedDataset::attitudes)
  both,      ///< the stars and the attitude solution of the same exposure
};

/// One star tracker.
struct TrackerSimulation {
  std::string id = "st1";                     ///< tracker id (a valid CSV text field, unique)
  Quaternion q_B_S = Quaternion::identity();  ///< mounting; boresight +z_S
  /// 1σ per-axis line-of-sight noise [rad] > 0 (the tracker default written to dataset.json).
  double sigma = 5e-5;
  /// If set, the noise of a star of magnitude m is sigma · 10^(0.2 (m − m_ref)) (centroid noise
  /// ∝ 1/√flux), written per star to the sigma column; if absent, every star has `sigma`.
  std::optional<double> sigma_reference_magnitude;
  double fov_half_angle = 0.15;   ///< half angle of the circular field of view [rad], in (0, π/2)
  double max_magnitude = 6.0;     ///< faint limit (inclusive) [mag]
  std::size_t max_stars = 10;     ///< the brightest this many stars in the field are reported, ≥ 1
  double rate_hz = 1.0;           ///< exposures per second [Hz] > 0
  double time_offset = 0.0;       ///< time of the first exposure [s], in [0, 1/rate_hz)
  /// Probability [0, 1) that a reported star is false: its measured direction is replaced by a
  /// uniformly random direction inside the field of view, keeping the catalog direction and id of
  /// the star it replaces (a spurious spot misidentified as that star). Listed in false_stars.csv.
  double false_star_fraction = 0.0;
  /// No exposure while the boresight is within this angle of the Sun [rad] (0: no exclusion).
  double sun_exclusion = 0.0;
  /// No exposure while the boresight is within this angle of the Earth's limb, or on the disc
  /// [rad] (0 with a disc still blocks a boresight on the disc). Stars behind the disc are never seen.
  double earth_exclusion = 0.0;
  /// Time-tag latency [s], |latency| ≤ io::kMaxLatency: the t written for an exposure is its true
  /// mid-exposure time plus latency (tagged_time; late tags for latency > 0). Unlike time_offset,
  /// which moves the true exposure times, it changes only the tag: the attitude, the stars and the
  /// exclusions are those of the true time.
  double latency = 0.0;
  /// Mounting error δ_S [rad], a rotation vector in S, each component within ±kMaxAlignmentError:
  /// the tracker flies calibrated_mounting(q_B_S, δ_S) = q_B_S ⊗ Exp(δ_S) (boresight, field and
  /// stars), while dataset.json declares q_B_S unless Scenario::declare_calibration is true.
  Eigen::Vector3d alignment_error = Eigen::Vector3d::Zero();
  /// What the tracker reports. In attitude (and both) mode each exposure's true stars, exactly
  /// the noisy vectors the stars output holds (false stars excluded), are reduced to q_I_S by
  /// QUEST, with the first-order covariance in S (tracker_attitude_from_stars). The noise draws
  /// are the same in every mode, so switching the mode changes no other value.
  TrackerOutput output = TrackerOutput::stars;
};

/// Largest component of TrackerSimulation::alignment_error [rad] (1°, 3600″): a mounting error,
/// not a different mounting.
inline constexpr double kMaxAlignmentError = 3.14159265358979323846 / 180.0;

/// Everything the simulator needs.
struct Scenario {
  std::string name = "scenario";               ///< dataset name (free form)
  std::string epoch = "2026-03-20T00:00:00Z";  ///< UTC of t = 0, "YYYY-MM-DDThh:mm:ss[.fff]Z"
  double duration = 600.0;                     ///< [s] > 0; samples at t ∈ [0, duration]
  /// Truth sub-steps per gyro interval for numerically integrated motion (MotionKind::tumble) [≥ 1].
  std::size_t truth_substeps = 10;
  OrbitModel orbit;
  AttitudeProfile attitude;
  GyroSimulation gyro;
  std::vector<TrackerSimulation> trackers;     ///< at least one
  /// Which of the simulated calibration terms dataset.json declares as known values, which every
  /// estimator then applies (docs/simulator.md, "Calibration"):
  ///   nullopt (key absent) — the behaviour from before the calibration terms: the gyro's
  ///     scale_factor and misalignment are not declared (errors the estimators are not told of),
  ///     tracker latencies are declared, alignment errors are not (dataset.json has the nominal
  ///     mounting);
  ///   true  — everything declared: K, the latencies, and the true mountings q_B_S ⊗ Exp(δ_S);
  ///   false — nothing declared: K, the latencies and the alignment errors are left to in-flight
  ///     calibration (the built-in calibration scenarios).
  std::optional<bool> declare_calibration = std::nullopt;
};

/// Checks a scenario; throws std::invalid_argument naming the field for any violation of the
/// rules documented on the fields above (and: non-finite values, epoch form, tracker ids unique).
void validate_scenario(const Scenario& scenario);

/// Names of the built-in scenarios, in a fixed order: "default", "inertial-hold", "spin",
/// "nadir-leo", "slew", "tumble", "false-stars", "full-day", "calibration", "calibration-weak",
/// "attitude-output".
std::vector<std::string> builtin_scenario_names();
/// One-line description of a built-in scenario. Throws std::invalid_argument for an unknown name.
std::string builtin_scenario_description(std::string_view name);
/// A built-in scenario. Throws std::invalid_argument for an unknown name.
Scenario builtin_scenario(std::string_view name);

/// Parses a scenario JSON document (schema in docs/simulator.md; every key except "name" optional
/// with the defaults of the structs above, unknown and duplicate keys are errors). `file_name` is
/// used in messages: every problem is an InputError "FILE:LINE: what" with the line of the
/// offending value. The result is validated.
Scenario parse_scenario(std::string_view json_text, const std::string& file_name = "scenario.json");
/// Reads and parses a scenario JSON file (InputError for a missing or unreadable file too, and for a
/// path that is not a regular file: "FILE: is a FIFO, not a regular file", checked before opening).
Scenario read_scenario(const std::filesystem::path& file);
/// The scenario as JSON that parse_scenario reads back (angles converted to degrees/arcseconds,
/// so values agree to rounding, not necessarily bit for bit).
std::string format_scenario(const Scenario& scenario);

// =============================================================================================
// Time and the Sun
// =============================================================================================

/// The epoch as a two-part Julian date in TT: Instant::from_utc_iso(utc).tt() (earth_frames.hpp:
/// YYYY-MM-DDThh:mm:ss[.f…]Z, years 1972–9999, leap seconds where ERFA's table has them).
/// Throws TimeError (a std::invalid_argument) saying what is wrong.
sky::JulianDate epoch_tt(const std::string& utc);

/// Unit vector from the Earth's centre to the Sun in ICRF at `jd` (TT, taken as TDB), from ERFA's
/// eraEpv00 (the VSOP2000-fit Earth ephemeris, heliocentric Earth position in BCRS axes).
Eigen::Vector3d sun_direction_I(const sky::JulianDate& jd);

// =============================================================================================
// Truth
// =============================================================================================

/// The true state at one time.
struct TruthState {
  Quaternion q_I_B = Quaternion::identity();
  Eigen::Vector3d omega_B = Eigen::Vector3d::Zero();  ///< [rad/s]
  /// ∫₀ᵗ omega_B dτ [rad]: the integral of the body-rate components (what an ideal rate-integrating
  /// gyro accumulates; not the rotation vector). α(t₁) − α(t₀) is the interval's delta-angle.
  Eigen::Vector3d alpha_B = Eigen::Vector3d::Zero();
};

/// The true attitude trajectory of a scenario over [0, duration]. Closed form for inertial,
/// spin, nadir and slews; for tumble the state (q, ω, α) is integrated by classical RK4 at
/// step h = 1 / (gyro rate · truth_substeps), stored at the gyro sample times, and advanced from
/// the last stored node by RK4 sub-steps of at most h for other times.
class TruthTrajectory {
 public:
  /// Builds the trajectory (validates the scenario first; throws std::invalid_argument).
  explicit TruthTrajectory(const Scenario& scenario);
  /// The state at t ∈ [0, duration]. Throws std::invalid_argument outside.
  TruthState at(double t) const;
  /// α(t1) − α(t0) = ∫ omega_B over [t0, t1] [rad].
  Eigen::Vector3d delta_angle(double t0, double t1) const;
  double duration() const { return duration_; }

 private:
  MotionKind kind_;
  AttitudeProfile profile_;
  OrbitModel orbit_;
  double duration_ = 0.0;
  double mean_motion_ = 0.0;
  Quaternion q_nadir0_ = Quaternion::identity();
  std::vector<Quaternion> slew_start_q_;       // attitude at each slew's start
  std::vector<Eigen::Vector3d> slew_alpha0_;   // α at each slew's start
  // MotionKind::tumble: nodes at t = k / rate_hz
  double node_rate_hz_ = 1.0;
  double step_ = 0.0;
  std::vector<TruthState> nodes_;
  Eigen::Matrix3d inertia_inv_ = Eigen::Matrix3d::Identity();
};

// =============================================================================================
// Sensors
// =============================================================================================

/// The gyro error model of GyroSimulation, stepped one sample at a time with an external
/// generator. Draws per sample, in order: 3 bias-increment normals, 3 bias-mean normals (only when
/// rrw > 0), then 3 rate-noise normals (only when arw > 0).
class GyroSimulator {
 public:
  /// Draws the initial bias (3 normals, unless given or bias_sigma = 0).
  GyroSimulator(const GyroSimulation& model, std::mt19937_64& rng);
  /// Measured mean rate [rad/s, G] for the true mean rate omega_G_true over an interval of dt [s].
  /// Advances the bias from its value at the interval's start to its end. Throws
  /// std::invalid_argument unless dt > 0 and the inputs are finite.
  Eigen::Vector3d measure(const Eigen::Vector3d& omega_G_true, double dt, std::mt19937_64& rng);
  /// The value written in the first gyro row (whose interval has no start): the deterministic part
  /// of the model, sat((I + K) omega_G_true + b), for the instantaneous true rate. No draws, no
  /// quantization, the bias unchanged.
  Eigen::Vector3d first_sample(const Eigen::Vector3d& omega_G_true) const;
  /// The bias [rad/s, G] at the end of the last interval (at construction: the initial bias).
  const Eigen::Vector3d& bias_G() const { return bias_G_; }

 private:
  GyroSimulation model_;
  Eigen::Matrix3d error_matrix_;
  Eigen::Vector3d bias_G_;
  Eigen::Vector3d carry_ = Eigen::Vector3d::Zero();  // quantization remainder [rad]
};

/// Why an exposure produced no stars.
enum class ExposureStatus {
  ok,              ///< at least one star was reported
  sun_excluded,    ///< boresight within sun_exclusion of the Sun
  earth_excluded,  ///< boresight within earth_exclusion of the limb or on the disc
  no_stars,        ///< nothing brighter than the limit in the field
};

/// One scheduled exposure and its outcome.
struct ExposureRecord {
  double t = 0.0;
  std::size_t tracker = 0;
  ExposureStatus status = ExposureStatus::ok;
  std::size_t stars = 0;              ///< stars reported (true and false)
  double sun_angle = 0.0;             ///< boresight–Sun angle [rad]
  double earth_limb_angle = 0.0;      ///< boresight–Earth-centre angle minus the disc radius [rad]
  bool attitude = false;              ///< an attitude solution was output (attitude / both mode)
};

/// A false star: star `star` of exposure `exposure` (indices into SimulatedDataset::exposures and
/// its stars; so only of trackers whose output includes stars).
struct FalseStar {
  std::size_t exposure = 0;
  std::size_t star = 0;
};

/// The true calibration of one tracker (calibration_truth.json).
struct TrackerCalibrationTruth {
  std::string id;
  Eigen::Vector3d alignment_S = Eigen::Vector3d::Zero();  ///< δ_S [rad], rotation vector in S
  double latency = 0.0;                                   ///< [s]: tag − true mid-exposure time
  Quaternion q_B_S_nominal = Quaternion::identity();      ///< TrackerSimulation::q_B_S
  Quaternion q_B_S = Quaternion::identity();              ///< true mounting, q_B_S_nominal ⊗ Exp(δ_S)
  bool alignment_declared = false;  ///< dataset.json's q_body_sensor is the true q_B_S (else the nominal)
  bool latency_declared = false;    ///< dataset.json's latency is `latency` (else absent: 0)
};

/// The true values of every calibration parameter of a run, and which dataset.json declares.
/// The first tracker is the reference of in-flight calibration (calibration.hpp).
struct CalibrationTruth {
  GyroCalibration gyro = {};   ///< the scenario's scale_factor and misalignment
  bool gyro_declared = false;  ///< dataset.json declares `gyro` (else it declares an ideal gyro)
  std::vector<TrackerCalibrationTruth> trackers = {};  ///< in the order of the scenario's trackers
};

/// A tracker's own attitude solution from the identified stars of one exposure: the stars' b_S
/// (in S) and r_I as vector pairs with their σ (the tracker's `default_sigma` where a star's σ
/// is 0), solved by the project's QUEST (wahba.hpp) with S as the body frame. cov_S is the
/// first-order attitude covariance of Shuster & Oh (1981, "Three-axis attitude determination
/// from vector observations", J. Guidance Control 4(1)), P_S = (Σᵢ σᵢ⁻² (I − b̂ᵢb̂ᵢᵀ))⁻¹ at the
/// estimated directions b̂ᵢ = transform(q_I_S, rᵢ): the narrow field makes the roll about the
/// boresight z_S several times less certain than the two cross axes. Stars whose index is in
/// `excluded` (sorted or not) are left out. nullopt when fewer than two stars remain, QUEST
/// reports a degenerate geometry (WahbaError), or a σ exceeds io::kMaxStarSigma (0.1 rad: a
/// nearly degenerate pair, beyond first order and the dataset format's range). The result has t, tracker of the exposure and
/// q_I_S with the canonical sign.
std::optional<TrackerAttitude> tracker_attitude_from_stars(const StarExposure& exposure, double default_sigma,
                                                           const std::vector<std::size_t>& excluded = {});

/// The simulator's output.
struct SimulatedDataset {
  io::DatasetInfo info;
  std::vector<GyroSample> gyro;            ///< t_k = k / rate_hz, k = 0 … ⌊duration · rate⌋
  /// Exposures with at least one star of the trackers whose output includes stars, time order.
  std::vector<StarExposure> exposures;
  /// Attitude solutions of the trackers whose output includes the attitude, in the order of the
  /// time tags (t is the tag, as in exposures; tracker indexes info.trackers). cov_S is the
  /// diagonal of tracker_attitude_from_stars' covariance (σ² per sensor axis), what
  /// tracker_attitudes.csv holds.
  std::vector<TrackerAttitude> attitudes;
  /// True q_I_B at every gyro time, with the true bias at that time, rotated to B
  /// (rotate(q_B_G, b_G)), the frame in which the estimators estimate it.
  std::vector<AttitudeSample> truth;
  std::vector<FalseStar> false_stars;
  /// Every scheduled exposure, in the order of the time tags (ExposureRecord::t is the tag, the
  /// true time plus the tracker's latency, as in stars.csv).
  std::vector<ExposureRecord> schedule;
  std::uint64_t seed = 0;
  CalibrationTruth calibration = {};       ///< the true calibration (calibration_truth.json)
};

/// Runs a scenario. Star directions r_I are the catalog directions at the exposure epoch
/// (catalog_direction_at_epoch: proper motion, no parallax or aberration), which is what the
/// dataset's r columns mean; the simulated b_S are consistent with them. Each exposure is taken
/// at its true time through the true mounting and tagged with tagged_time(t, latency); the
/// exposures are in the order of their tags. Row 0 of the gyro (whose interval has no start)
/// carries the instantaneous true rate at t = 0 through the same error model. A tracker in
/// attitude or both mode adds one TrackerAttitude per exposure that tracker_attitude_from_stars
/// solves (its true stars; the declared info.trackers[i].attitude_sigma is the per-axis median
/// of its rows' σ); info.stars_file is unset when no exposure was kept, info.attitudes_file set
/// when there are solutions. Throws std::invalid_argument for an invalid scenario.
SimulatedDataset simulate(const Scenario& scenario, const sky::Catalog& catalog, std::uint64_t seed);

/// Writes `data` into `dir` through write_dataset (dataset.json, gyro.csv, stars.csv when
/// data.info.stars_file is set, tracker_attitudes.csv when data.info.attitudes_file is set — as
/// simulate() sets them: stars of stars/both-mode trackers, solutions of attitude/both-mode ones —
/// and truth.csv), plus `false_stars.csv` (`t,tracker,index,star_id`: index 0-based within the exposure),
/// `outages.csv` (`t,tracker,reason,sun_angle,earth_limb_angle`, reason ∈ sun|earth|no_stars),
/// `simulation.json` (scenario, seed, counts) and `calibration_truth.json` (data.calibration;
/// format in docs/simulator.md; written for every run, so that a directory never holds the truth
/// of another run). All eight files are published together as one
/// io::OutputSet: each is written to a temporary, and only when all are complete are they renamed,
/// the extra files first and dataset.json last (an old dataset.json is removed before the first
/// rename, so a crash midway leaves a directory without dataset.json, visibly incomplete; a
/// failure before the renames leaves the directory as it was). After publishing, a regular file
/// stars.csv or tracker_attitudes.csv that dataset.json does not name (an earlier run's) is
/// removed. Throws std::invalid_argument when the dataset cannot be written (e.g. no exposure had
/// a star and no tracker an attitude) and std::system_error on I/O errors.
void write_simulation(const std::filesystem::path& dir, const Scenario& scenario, const SimulatedDataset& data);

}  // namespace hamilton::sim
