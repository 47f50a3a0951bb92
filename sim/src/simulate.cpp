// The simulator: orbit, Sun, truth trajectories, gyro and star-tracker models (docs/simulator.md).
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/io/atomic_file.hpp>
#include <hamilton/io/csv.hpp>
#include <hamilton/sim/simulate.hpp>
#include <hamilton/estimation/models.hpp>
#include <hamilton/estimation/wahba.hpp>

#include <erfa.h>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <system_error>
#include <utility>

namespace hamilton::sim {

// =============================================================================================
// Time
// =============================================================================================

namespace {

sky::JulianDate at_offset(const sky::JulianDate& jd0, double t) { return {jd0.jd1, jd0.jd2 + t / 86400.0}; }

// Sun relative to the Earth's centre, ICRF axes [m]. eraEpv00 gives the heliocentric Earth in
// BCRS (ICRS-aligned) axes; TT is used for TDB (they differ by < 2 ms).
Eigen::Vector3d sun_from_earth_m(const sky::JulianDate& jd) {
  double pvh[2][3];
  double pvb[2][3];
  eraEpv00(jd.jd1, jd.jd2, pvh, pvb);  // status +1 only warns that the date is outside 1900–2100
  return -kAstronomicalUnit * Eigen::Vector3d(pvh[0][0], pvh[0][1], pvh[0][2]);
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

}  // namespace


// The one UTC parser of the project (earth_frames.hpp), so that the simulator, pointing and AEM
// agree on what a UTC time is.
sky::JulianDate epoch_tt(const std::string& utc) { return sky::Instant::from_utc_iso(utc).tt(); }

Eigen::Vector3d sun_direction_I(const sky::JulianDate& jd) { return sun_from_earth_m(jd).normalized(); }

// =============================================================================================
// Orbit
// =============================================================================================

double orbit_mean_motion(const OrbitModel& orbit) {
  const double a = kEarthRadius + orbit.altitude_m;
  return std::sqrt(kEarthMu / (a * a * a));
}

OrbitState orbit_state(const OrbitModel& orbit, double t) {
  const double a = kEarthRadius + orbit.altitude_m;
  const double n = orbit_mean_motion(orbit);
  const double u = orbit.arg_latitude_rad + n * t;
  const double cO = std::cos(orbit.raan_rad), sO = std::sin(orbit.raan_rad);
  const double ci = std::cos(orbit.inclination_rad), si = std::sin(orbit.inclination_rad);
  const Eigen::Vector3d P(cO, sO, 0.0);
  const Eigen::Vector3d Q(-sO * ci, cO * ci, si);
  return {a * (std::cos(u) * P + std::sin(u) * Q), a * n * (-std::sin(u) * P + std::cos(u) * Q)};
}

// =============================================================================================
// Truth
// =============================================================================================

namespace {

// Versine slew profile s(τ) and its derivative (see Slew).
double slew_shape(double tau) { return tau - std::sin(2.0 * std::numbers::pi * tau) / (2.0 * std::numbers::pi); }
double slew_shape_rate(double tau) { return 1.0 - std::cos(2.0 * std::numbers::pi * tau); }

struct Derivative {
  Quaternion q_dot = Quaternion::from_xyzw(0, 0, 0, 0);
  Eigen::Vector3d omega_dot;
  Eigen::Vector3d alpha_dot;
};

Derivative tumble_rhs(const Quaternion& q, const Eigen::Vector3d& w, const Eigen::Matrix3d& J, const Eigen::Matrix3d& J_inv) {
  return {quaternion_derivative(q, w), J_inv * (-w.cross(J * w)), w};
}

// One classical RK4 step of (q, ω, α) for the torque-free rigid body. The quaternion is advanced
// as four numbers and renormalized once at the end of the step.
TruthState rk4_step(const TruthState& y, double h, const Eigen::Matrix3d& J, const Eigen::Matrix3d& J_inv) {
  auto shifted = [](const TruthState& s, const Derivative& d, double c) {
    TruthState o;
    o.q_I_B = s.q_I_B + c * d.q_dot;
    o.omega_B = s.omega_B + c * d.omega_dot;
    o.alpha_B = s.alpha_B + c * d.alpha_dot;
    return o;
  };
  const Derivative k1 = tumble_rhs(y.q_I_B, y.omega_B, J, J_inv);
  const TruthState y2 = shifted(y, k1, h / 2);
  const Derivative k2 = tumble_rhs(y2.q_I_B, y2.omega_B, J, J_inv);
  const TruthState y3 = shifted(y, k2, h / 2);
  const Derivative k3 = tumble_rhs(y3.q_I_B, y3.omega_B, J, J_inv);
  const TruthState y4 = shifted(y, k3, h);
  const Derivative k4 = tumble_rhs(y4.q_I_B, y4.omega_B, J, J_inv);
  TruthState out;
  out.q_I_B = (y.q_I_B + (h / 6) * (k1.q_dot + 2.0 * k2.q_dot + 2.0 * k3.q_dot + k4.q_dot)).normalized();
  out.omega_B = y.omega_B + (h / 6) * (k1.omega_dot + 2.0 * k2.omega_dot + 2.0 * k3.omega_dot + k4.omega_dot);
  out.alpha_B = y.alpha_B + (h / 6) * (k1.alpha_dot + 2.0 * k2.alpha_dot + 2.0 * k3.alpha_dot + k4.alpha_dot);
  return out;
}

// Number of gyro samples after t = 0: the largest N with N / rate ≤ duration.
std::size_t last_sample_index(double duration, double rate_hz) {
  auto n = static_cast<std::size_t>(std::floor(duration * rate_hz + 1e-9));
  while (n > 0 && static_cast<double>(n) / rate_hz > duration) --n;
  return n;
}

}  // namespace

TruthTrajectory::TruthTrajectory(const Scenario& s) {
  validate_scenario(s);
  kind_ = s.attitude.kind;
  profile_ = s.attitude;
  orbit_ = s.orbit;
  duration_ = s.duration;
  mean_motion_ = orbit_mean_motion(s.orbit);

  if (kind_ == MotionKind::nadir) {
    // Columns of R_I_B are the body axes in I: z to the Earth's centre, y against the orbit normal.
    const OrbitState o = orbit_state(s.orbit, 0.0);
    const Eigen::Vector3d z = -o.r_I.normalized();
    const Eigen::Vector3d y = -o.r_I.cross(o.v_I).normalized();
    Eigen::Matrix3d R_I_B;
    R_I_B.col(0) = y.cross(z);
    R_I_B.col(1) = y;
    R_I_B.col(2) = z;
    q_nadir0_ = from_rotation_matrix(R_I_B);
  }
  if (kind_ == MotionKind::slews) {
    Quaternion q = profile_.q0_I_B;
    Eigen::Vector3d alpha = Eigen::Vector3d::Zero();
    for (const Slew& w : profile_.slews) {
      slew_start_q_.push_back(q);
      slew_alpha0_.push_back(alpha);
      const Eigen::Vector3d phi = w.angle * w.axis_B;
      q = (q * Exp(phi)).normalized();
      alpha += phi;
    }
  }
  if (kind_ == MotionKind::tumble) {
    inertia_inv_ = profile_.inertia.inverse();
    node_rate_hz_ = s.gyro.rate_hz;
    const std::size_t n = last_sample_index(s.duration, s.gyro.rate_hz);
    nodes_.reserve(n + 1);
    TruthState y;
    y.q_I_B = profile_.q0_I_B.normalized();
    y.omega_B = profile_.omega_B;
    nodes_.push_back(y);
    for (std::size_t k = 1; k <= n; ++k) {
      const double t0 = static_cast<double>(k - 1) / node_rate_hz_;
      const double t1 = static_cast<double>(k) / node_rate_hz_;
      const double h = (t1 - t0) / static_cast<double>(s.truth_substeps);
      for (std::size_t j = 0; j < s.truth_substeps; ++j) y = rk4_step(y, h, profile_.inertia, inertia_inv_);
      nodes_.push_back(y);
    }
    step_ = 1.0 / (node_rate_hz_ * static_cast<double>(s.truth_substeps));
  }
}

TruthState TruthTrajectory::at(double t) const {
  if (!(t >= 0.0 && t <= duration_)) {
    throw std::invalid_argument(fmt::format("TruthTrajectory::at: t = {} s is outside [0, {}] s", t, duration_));
  }
  TruthState s;
  switch (kind_) {
    case MotionKind::inertial:
      s.q_I_B = profile_.q0_I_B;
      break;
    case MotionKind::spin:
      s.q_I_B = propagate(profile_.q0_I_B, profile_.omega_B, t);
      s.omega_B = profile_.omega_B;
      s.alpha_B = profile_.omega_B * t;
      break;
    case MotionKind::nadir:
      s.omega_B = Eigen::Vector3d(0.0, -mean_motion_, 0.0);
      s.q_I_B = propagate(q_nadir0_, s.omega_B, t);
      s.alpha_B = s.omega_B * t;
      break;
    case MotionKind::slews: {
      s.q_I_B = profile_.q0_I_B;
      for (std::size_t i = 0; i < profile_.slews.size(); ++i) {
        const Slew& w = profile_.slews[i];
        if (t < w.start) break;
        const double tau = std::min(1.0, (t - w.start) / w.duration);
        const Eigen::Vector3d phi = w.angle * w.axis_B;
        s.q_I_B = (slew_start_q_[i] * Exp(Eigen::Vector3d(slew_shape(tau) * phi))).normalized();
        s.alpha_B = slew_alpha0_[i] + slew_shape(tau) * phi;
        s.omega_B = tau < 1.0 ? Eigen::Vector3d(slew_shape_rate(tau) / w.duration * phi) : Eigen::Vector3d::Zero();
      }
      break;
    }
    case MotionKind::tumble: {
      auto k = static_cast<std::size_t>(std::floor(t * node_rate_hz_));
      k = std::min(k, nodes_.size() - 1);
      while (k > 0 && static_cast<double>(k) / node_rate_hz_ > t) --k;
      const double tk = static_cast<double>(k) / node_rate_hz_;
      s = nodes_[k];
      if (t > tk) {
        const auto m = static_cast<std::size_t>(std::ceil((t - tk) / step_ - 1e-9));
        const double h = (t - tk) / static_cast<double>(std::max<std::size_t>(m, 1));
        for (std::size_t j = 0; j < std::max<std::size_t>(m, 1); ++j) s = rk4_step(s, h, profile_.inertia, inertia_inv_);
      }
      break;
    }
  }
  return s;
}

Eigen::Vector3d TruthTrajectory::delta_angle(double t0, double t1) const { return at(t1).alpha_B - at(t0).alpha_B; }

// =============================================================================================
// Gyro
// =============================================================================================

GyroSimulator::GyroSimulator(const GyroSimulation& model, std::mt19937_64& rng)
    : model_(model), error_matrix_(Eigen::Matrix3d::Identity()), bias_G_(Eigen::Vector3d::Zero()) {
  error_matrix_ += model.scale_factor.asDiagonal();
  error_matrix_ += model.misalignment;
  if (model.initial_bias_G) {
    bias_G_ = *model.initial_bias_G;
  } else if (model.bias_sigma > 0.0) {
    std::normal_distribution<double> n(0.0, 1.0);
    for (int i = 0; i < 3; ++i) bias_G_[i] = model.bias_sigma * n(rng);
  }
}

Eigen::Vector3d GyroSimulator::first_sample(const Eigen::Vector3d& omega_G_true) const {
  Eigen::Vector3d w = error_matrix_ * omega_G_true + bias_G_;
  if (model_.saturation) w = w.cwiseMax(-*model_.saturation).cwiseMin(*model_.saturation);
  return w;
}

Eigen::Vector3d GyroSimulator::measure(const Eigen::Vector3d& omega_G_true, double dt, std::mt19937_64& rng) {
  if (!(dt > 0.0 && std::isfinite(dt)) || !omega_G_true.allFinite()) {
    throw std::invalid_argument("GyroSimulator::measure: dt must be finite and > 0 and the rate finite");
  }
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Vector3d bias_mean = bias_G_;
  if (model_.rrw > 0.0) {
    // The Wiener increment W(Δt) and its time integral ∫W are jointly Gaussian with variances
    // Δt, Δt³/3 and covariance Δt²/2; the mean of the walk over the interval is therefore
    // b₀ + ΔW/2 + (a part independent of ΔW with variance Δt/12), all times σ_u.
    Eigen::Vector3d z1, z2;
    for (int i = 0; i < 3; ++i) z1[i] = n(rng);
    for (int i = 0; i < 3; ++i) z2[i] = n(rng);
    const Eigen::Vector3d db = model_.rrw * std::sqrt(dt) * z1;
    bias_mean += 0.5 * db + model_.rrw * std::sqrt(dt / 12.0) * z2;
    bias_G_ += db;
  }
  Eigen::Vector3d w = error_matrix_ * omega_G_true + bias_mean;
  if (model_.arw > 0.0) {
    // The mean of white noise of density σ_v over Δt has variance σ_v²/Δt.
    for (int i = 0; i < 3; ++i) w[i] += model_.arw / std::sqrt(dt) * n(rng);
  }
  if (model_.saturation) w = w.cwiseMax(-*model_.saturation).cwiseMin(*model_.saturation);
  if (model_.quantum > 0.0) {
    for (int i = 0; i < 3; ++i) {
      const double total = w[i] * dt + carry_[i];
      const double out = std::round(total / model_.quantum) * model_.quantum;
      carry_[i] = total - out;
      w[i] = out / dt;
    }
  }
  return w;
}

// =============================================================================================
// The whole run
// =============================================================================================

namespace {

// Independent generator per sensor, so that changing one sensor does not change the noise of the
// others. seed_seq's mixing is specified by the standard, so the streams are portable.
std::mt19937_64 stream(std::uint64_t seed, std::uint32_t id) {
  std::seed_seq seq{static_cast<std::uint32_t>(seed), static_cast<std::uint32_t>(seed >> 32), id, 0x68616d69u};
  return std::mt19937_64(seq);
}

// A direction uniformly distributed inside the cone of half angle `half` about +z.
Eigen::Vector3d random_in_cone(double half, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double c = 1.0 - u(rng) * (1.0 - std::cos(half));
  const double phi = 2.0 * std::numbers::pi * u(rng);
  const double s = std::sqrt(std::max(0.0, 1.0 - c * c));
  return {s * std::cos(phi), s * std::sin(phi), c};
}

}  // namespace

std::optional<TrackerAttitude> tracker_attitude_from_stars(const StarExposure& exposure, double default_sigma,
                                                           const std::vector<std::size_t>& excluded) {
  std::vector<VectorPair> pairs;
  pairs.reserve(exposure.stars.size());
  for (std::size_t i = 0; i < exposure.stars.size(); ++i) {
    if (std::find(excluded.begin(), excluded.end(), i) != excluded.end()) continue;
    const StarObservation& s = exposure.stars[i];
    pairs.push_back(VectorPair{s.b_S, s.r_I, s.sigma > 0.0 ? s.sigma : default_sigma});
  }
  if (pairs.size() < 2) return std::nullopt;
  try {
    // S plays the body frame: QUEST's q_I_B is q_I_S, and its P_dtheta (Shuster & Oh's
    // covariance at the estimated directions) is the covariance of q_true = q ⊗ Exp(δθ). The
    // dataset's model q = q_true ⊗ Exp(v) has v = −δθ to first order: the same covariance.
    const WahbaSolution sol = quest(pairs);
    // A nearly degenerate pair (two stars a few arcseconds apart) passes QUEST's test but leaves
    // the roll σ above 0.1 rad, where the first-order covariance means nothing and which the
    // dataset format does not hold (io::kMaxStarSigma): a real tracker flags that solution too.
    if (!(sol.P_dtheta.diagonal().maxCoeff() <= io::kMaxStarSigma * io::kMaxStarSigma)) return std::nullopt;
    TrackerAttitude a;
    a.t = exposure.t;
    a.tracker = exposure.tracker;
    a.q_I_S = sol.q_I_B;
    a.cov_S = 0.5 * (sol.P_dtheta + sol.P_dtheta.transpose());
    return a;
  } catch (const WahbaError&) {
    return std::nullopt;  // degenerate geometry (e.g. two nearly coincident stars): no solution
  }
}

SimulatedDataset simulate(const Scenario& sc, const sky::Catalog& catalog, std::uint64_t seed) {
  validate_scenario(sc);
  const sky::JulianDate jd0 = epoch_tt(sc.epoch);
  const TruthTrajectory truth(sc);

  SimulatedDataset out;
  out.seed = seed;
  io::DatasetInfo& info = out.info;
  info.name = sc.name;
  info.epoch = sc.epoch;
  info.reference_frame = "ICRF";
  info.gyro.q_B_G = sc.gyro.q_B_G;
  info.gyro.arw = sc.gyro.arw;
  info.gyro.rrw = sc.gyro.rrw;
  if (sc.gyro.bias_sigma > 0.0) info.gyro.bias_sigma = sc.gyro.bias_sigma;

  // The true calibration, and what dataset.json declares of it (Scenario::declare_calibration).
  CalibrationTruth& cal = out.calibration;
  cal.gyro.scale_factor = sc.gyro.scale_factor;
  cal.gyro.misalignment = sc.gyro.misalignment;
  cal.gyro_declared = sc.declare_calibration.value_or(false);
  if (cal.gyro_declared) info.gyro.calibration = cal.gyro;
  // The mounting each tracker flies. An exactly zero error keeps the nominal quaternion itself:
  // q ⊗ Exp(0) renormalized may differ from q in the last bit, and scenarios without alignment
  // errors must give the files they gave before the errors existed.
  std::vector<Quaternion> q_B_S_true;
  for (const TrackerSimulation& t : sc.trackers) {
    TrackerCalibrationTruth tc;
    tc.id = t.id;
    tc.alignment_S = t.alignment_error;
    tc.latency = t.latency;
    tc.q_B_S_nominal = t.q_B_S;
    tc.q_B_S = (t.alignment_error.array() == 0.0).all() ? t.q_B_S : calibrated_mounting(t.q_B_S, t.alignment_error);
    tc.alignment_declared = sc.declare_calibration.value_or(false);
    tc.latency_declared = sc.declare_calibration.value_or(true);
    q_B_S_true.push_back(tc.q_B_S);
    StarTracker declared{t.id, tc.alignment_declared ? tc.q_B_S : t.q_B_S, t.sigma};
    if (tc.latency_declared) declared.latency = t.latency;
    info.trackers.push_back(std::move(declared));
    cal.trackers.push_back(std::move(tc));
  }
  info.truth_file = "truth.csv";

  // --- gyro and truth at the gyro times ---
  std::mt19937_64 gyro_rng = stream(seed, 0);
  GyroSimulator gyro(sc.gyro, gyro_rng);
  const Eigen::Matrix3d R_G_B = to_rotation_matrix(sc.gyro.q_B_G).transpose();
  const Eigen::Matrix3d R_B_G = R_G_B.transpose();
  const std::size_t n = last_sample_index(sc.duration, sc.gyro.rate_hz);
  out.gyro.reserve(n + 1);
  out.truth.reserve(n + 1);
  TruthState prev = truth.at(0.0);
  out.gyro.push_back(GyroSample{0.0, gyro.first_sample(R_G_B * prev.omega_B)});
  out.truth.push_back(AttitudeSample{0.0, canonical(prev.q_I_B), Eigen::Vector3d(R_B_G * gyro.bias_G())});
  double t_prev = 0.0;
  for (std::size_t k = 1; k <= n; ++k) {
    const double t = static_cast<double>(k) / sc.gyro.rate_hz;
    const TruthState now = truth.at(t);
    const double dt = t - t_prev;
    const Eigen::Vector3d mean_rate_G = R_G_B * ((now.alpha_B - prev.alpha_B) / dt);
    out.gyro.push_back(GyroSample{t, gyro.measure(mean_rate_G, dt, gyro_rng)});
    // Sign continuity keeps the truth file free of 2π jumps in the quaternion components.
    out.truth.push_back(AttitudeSample{t, sign_continuous(now.q_I_B, out.truth.back().q_I_B),
                                       Eigen::Vector3d(R_B_G * gyro.bias_G())});
    prev = now;
    t_prev = t;
  }

  // --- star trackers ---
  struct Slot {
    double t;    // true mid-exposure time
    std::size_t tracker;
    double tag;  // the t written: t + latency
  };
  std::vector<Slot> slots;
  for (std::size_t i = 0; i < sc.trackers.size(); ++i) {
    const TrackerSimulation& tr = sc.trackers[i];
    for (std::size_t j = 0;; ++j) {
      const double t = tr.time_offset + static_cast<double>(j) / tr.rate_hz;
      if (t > sc.duration) break;
      slots.push_back({t, i, tagged_time(t, tr.latency)});
    }
  }
  // In the order of the tags, because stars.csv is: trackers of different latencies may swap
  // exposures that are closer in true time than their latency difference. With no latency the
  // tags are the true times and the order is the one before latencies existed.
  std::stable_sort(slots.begin(), slots.end(), [](const Slot& a, const Slot& b) { return a.tag < b.tag; });

  std::vector<std::mt19937_64> rngs;
  for (std::size_t i = 0; i < sc.trackers.size(); ++i) rngs.push_back(stream(seed, static_cast<std::uint32_t>(i + 1)));
  std::vector<std::size_t> candidates;
  const std::vector<sky::CatalogStar>& stars = catalog.stars();
  // Proper motion moves a star by at most a few arcminutes over decades; query a slightly larger
  // cone, then decide membership with the direction at the epoch.
  constexpr double kQueryMargin = 5e-3;
  out.schedule.reserve(slots.size());
  for (const Slot& slot : slots) {
    const TrackerSimulation& tr = sc.trackers[slot.tracker];
    std::mt19937_64& rng = rngs[slot.tracker];
    const TruthState st = truth.at(slot.t);
    const Quaternion& q_B_S = q_B_S_true[slot.tracker];
    const Quaternion q_I_S = (st.q_I_B * q_B_S).normalized();
    const Eigen::Vector3d boresight_I = rotate(q_I_S, Eigen::Vector3d::UnitZ().eval());
    const OrbitState orbit = orbit_state(sc.orbit, slot.t);
    const sky::JulianDate jd = at_offset(jd0, slot.t);
    const Eigen::Vector3d earth_I = -orbit.r_I.normalized();
    const double earth_radius_angle = std::asin(kEarthRadius / orbit.r_I.norm());
    const Eigen::Vector3d sun_I = sun_from_earth_m(jd) - orbit.r_I;

    ExposureRecord rec;
    rec.t = slot.tag;
    rec.tracker = slot.tracker;
    rec.sun_angle = angle_between(boresight_I, sun_I);
    rec.earth_limb_angle = angle_between(boresight_I, earth_I) - earth_radius_angle;

    if (tr.sun_exclusion > 0.0 && rec.sun_angle < tr.sun_exclusion) {
      rec.status = ExposureStatus::sun_excluded;
    } else if (rec.earth_limb_angle < tr.earth_exclusion || rec.earth_limb_angle < 0.0) {
      rec.status = ExposureStatus::earth_excluded;
    } else {
      sky::ConeQuery query;
      query.center_I = boresight_I;
      query.half_angle_rad = std::min(std::numbers::pi, tr.fov_half_angle + kQueryMargin);
      query.max_magnitude = tr.max_magnitude;
      catalog.query_cone(query, candidates);
      StarExposure exposure;
      exposure.t = slot.tag;
      exposure.tracker = slot.tracker;
      const double jd_single = jd.jd1 + jd.jd2;
      const double cos_fov = std::cos(tr.fov_half_angle);
      const bool write_stars = tr.output != TrackerOutput::attitude;
      std::vector<std::size_t> false_here;  // indices of this exposure's false stars
      for (const std::size_t idx : candidates) {
        if (exposure.stars.size() >= tr.max_stars) break;
        const sky::CatalogStar& cs = stars[idx];
        const Eigen::Vector3d r_I = sky::catalog_direction_at_epoch(cs, jd_single);
        const Eigen::Vector3d b_true = predict_star(st.q_I_B, q_B_S, r_I);
        if (!(b_true.z() >= cos_fov)) continue;                           // outside the field
        if (angle_between(r_I, earth_I) < earth_radius_angle) continue;  // behind the Earth
        StarObservation obs;
        obs.r_I = r_I;
        obs.star_id = std::to_string(cs.id);
        obs.sigma = tr.sigma_reference_magnitude ? tr.sigma * std::pow(10.0, 0.2 * (cs.v_mag - *tr.sigma_reference_magnitude))
                                                 : tr.sigma;
        bool is_false = false;
        if (tr.false_star_fraction > 0.0) is_false = std::uniform_real_distribution<double>(0.0, 1.0)(rng) < tr.false_star_fraction;
        if (is_false) {
          obs.b_S = random_in_cone(tr.fov_half_angle, rng);
        } else {
          // A random rotation about an axis in the tangent plane: δ = T [σ z₁, σ z₂]ᵀ.
          std::normal_distribution<double> nd(0.0, obs.sigma);
          const double z1 = nd(rng);
          const double z2 = nd(rng);
          const Eigen::Vector3d delta = tangent_basis(b_true) * Eigen::Vector2d(z1, z2);
          obs.b_S = rotate(Exp(delta), b_true).normalized();
        }
        if (is_false) false_here.push_back(exposure.stars.size());
        exposure.stars.push_back(std::move(obs));
      }
      rec.stars = exposure.stars.size();
      if (exposure.stars.empty()) {
        rec.status = ExposureStatus::no_stars;
      } else {
        if (tr.output != TrackerOutput::stars) {
          if (std::optional<TrackerAttitude> a = tracker_attitude_from_stars(exposure, tr.sigma, false_here)) {
            // What tracker_attitudes.csv holds, one σ per sensor axis: the correlations go (a
            // tracker reports its σ per axis), the in-memory data stay what a reader loads.
            a->cov_S = Eigen::Matrix3d(a->cov_S.diagonal().asDiagonal());
            out.attitudes.push_back(*a);
            rec.attitude = true;
          }
        }
        if (write_stars) {
          for (const std::size_t i : false_here) out.false_stars.push_back(FalseStar{out.exposures.size(), i});
          out.exposures.push_back(std::move(exposure));
        }
      }
    }
    out.schedule.push_back(rec);
  }

  // The declared default σ of an attitude-output tracker (dataset.json attitude_sigma, used for
  // rows without their own): per axis, the median of the σ its solutions carry, a typical
  // exposure's. Stars-only trackers declare none, so their dataset.json is as before.
  for (std::size_t i = 0; i < sc.trackers.size(); ++i) {
    if (sc.trackers[i].output == TrackerOutput::stars) continue;
    Eigen::Vector3d median = Eigen::Vector3d::Zero();
    for (Eigen::Index k = 0; k < 3; ++k) {
      std::vector<double> v;
      for (const TrackerAttitude& a : out.attitudes) {
        if (a.tracker == i) v.push_back(std::sqrt(a.cov_S(k, k)));
      }
      if (v.empty()) break;
      const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
      std::nth_element(v.begin(), mid, v.end());
      median[k] = *mid;
    }
    if ((median.array() > 0.0).all()) info.trackers[i].attitude_sigma = median;
  }
  // The dataset names the files it has: no stars.csv when no exposure of a stars-output tracker
  // saw a star (e.g. every tracker in attitude mode), tracker_attitudes.csv only with solutions.
  if (out.exposures.empty()) info.stars_file.reset();
  if (!out.attitudes.empty()) info.attitudes_file = "tracker_attitudes.csv";
  return out;
}

// =============================================================================================
// Writing
// =============================================================================================

namespace {

nlohmann::ordered_json vec_json(const Eigen::Vector3d& v) { return nlohmann::ordered_json::array({v.x(), v.y(), v.z()}); }
nlohmann::ordered_json mat_json(const Eigen::Matrix3d& m) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  for (Eigen::Index i = 0; i < 3; ++i) rows.push_back(vec_json(m.row(i).transpose()));
  return rows;
}
nlohmann::ordered_json quat_json(const Quaternion& q) { return nlohmann::ordered_json::array({q.x(), q.y(), q.z(), q.w()}); }

// calibration_truth.json (docs/simulator.md, "calibration_truth.json").
std::string calibration_truth_json(const CalibrationTruth& c) {
  nlohmann::ordered_json j;
  j["format"] = "hamilton-calibration-truth/1";
  j["reference_tracker"] = c.trackers.empty() ? nlohmann::ordered_json() : nlohmann::ordered_json(c.trackers.front().id);
  j["gyro"] = {{"declared", c.gyro_declared},
               {"K", mat_json(c.gyro.K())},
               {"scale_factor", vec_json(c.gyro.scale_factor)},
               {"misalignment", mat_json(c.gyro.misalignment)}};
  nlohmann::ordered_json trackers = nlohmann::ordered_json::array();
  for (const TrackerCalibrationTruth& t : c.trackers) {
    trackers.push_back({{"id", t.id},
                        {"alignment", vec_json(t.alignment_S)},
                        {"latency", t.latency},
                        {"q_body_sensor", quat_json(t.q_B_S)},
                        {"q_body_sensor_nominal", quat_json(t.q_B_S_nominal)},
                        {"alignment_declared", t.alignment_declared},
                        {"latency_declared", t.latency_declared}});
  }
  j["star_trackers"] = std::move(trackers);
  return j.dump(2) + "\n";
}

const char* reason_name(ExposureStatus s) {
  switch (s) {
    case ExposureStatus::sun_excluded:
      return "sun";
    case ExposureStatus::earth_excluded:
      return "earth";
    case ExposureStatus::no_stars:
      return "no_stars";
    case ExposureStatus::ok:
      break;
  }
  return "ok";
}

}  // namespace

void write_simulation(const std::filesystem::path& dir, const Scenario& scenario, const SimulatedDataset& data) {
  if (data.exposures.empty() && data.attitudes.empty()) {
    throw std::invalid_argument("write_simulation: no exposure gave a star or an attitude (all excluded, empty "
                                "fields or too few stars); a dataset needs at least one tracker measurement");
  }
  std::filesystem::create_directories(dir);
  const std::vector<StarTracker>& trackers = data.info.trackers;

  // One set for all eight files: nothing is published until every one is complete, and
  // dataset.json, staged last by stage_dataset, is published last.
  io::OutputSet outputs;
  io::AtomicFile& false_file = outputs.stage(dir / "false_stars.csv");
  {
    std::string buf = "t,tracker,index,star_id\n";
    for (const FalseStar& f : data.false_stars) {
      const StarExposure& e = data.exposures.at(f.exposure);
      io::csv::append_number(buf, e.t);
      buf += ',' + trackers.at(e.tracker).id + ',' + std::to_string(f.star) + ',' + e.stars.at(f.star).star_id + '\n';
    }
    false_file.stream() << buf;
  }

  io::AtomicFile& outage_file = outputs.stage(dir / "outages.csv");
  {
    std::string buf = "t,tracker,reason,sun_angle,earth_limb_angle\n";
    for (const ExposureRecord& r : data.schedule) {
      if (r.status == ExposureStatus::ok) continue;
      io::csv::append_number(buf, r.t);
      buf += ',' + trackers.at(r.tracker).id + ',' + reason_name(r.status) + ',';
      io::csv::append_number(buf, r.sun_angle);
      buf += ',';
      io::csv::append_number(buf, r.earth_limb_angle);
      buf += '\n';
    }
    outage_file.stream() << buf;
  }

  io::AtomicFile& summary_file = outputs.stage(dir / "simulation.json");
  {
    nlohmann::ordered_json j;
    j["generator"] = "hamilton simulate";
    j["seed"] = data.seed;
    j["scenario"] = nlohmann::ordered_json::parse(format_scenario(scenario));
    j["gyro_samples"] = data.gyro.size();
    j["false_stars_file"] = "false_stars.csv";
    j["outages_file"] = "outages.csv";
    nlohmann::ordered_json per = nlohmann::ordered_json::array();
    for (std::size_t i = 0; i < trackers.size(); ++i) {
      std::size_t scheduled = 0, ok = 0, sun = 0, earth = 0, none = 0, nstars = 0, nfalse = 0;
      for (const ExposureRecord& r : data.schedule) {
        if (r.tracker != i) continue;
        ++scheduled;
        nstars += r.stars;
        ok += r.status == ExposureStatus::ok;
        sun += r.status == ExposureStatus::sun_excluded;
        earth += r.status == ExposureStatus::earth_excluded;
        none += r.status == ExposureStatus::no_stars;
      }
      for (const FalseStar& f : data.false_stars) nfalse += data.exposures[f.exposure].tracker == i;
      nlohmann::ordered_json entry = {{"id", trackers[i].id},
                                      {"exposures_scheduled", scheduled},
                                      {"exposures_with_stars", ok},
                                      {"sun_excluded", sun},
                                      {"earth_excluded", earth},
                                      {"no_stars", none},
                                      {"stars", nstars},
                                      {"false_stars", nfalse}};
      // Only for trackers that output attitudes, so that stars-only runs keep their summary.
      const TrackerOutput mode = i < scenario.trackers.size() ? scenario.trackers[i].output : TrackerOutput::stars;
      if (mode != TrackerOutput::stars) {
        std::size_t natt = 0;
        for (const TrackerAttitude& a : data.attitudes) natt += a.tracker == i;
        entry["output"] = mode == TrackerOutput::attitude ? "attitude" : "both";
        entry["attitudes"] = natt;
        entry["exposures_without_attitude"] = ok - natt;  // fewer than 2 true stars, or degenerate
      }
      per.push_back(std::move(entry));
    }
    j["star_trackers"] = per;
    summary_file.stream() << j.dump(2) << '\n';
  }

  // Written for every run, zero or not: a file written only for some runs would survive, stale,
  // beside the data of a later run in the same directory.
  outputs.stage(dir / "calibration_truth.json").stream() << calibration_truth_json(data.calibration);

  io::stage_dataset(outputs, dir, data.info, data.gyro, data.exposures, std::span<const TrackerAttitude>(data.attitudes),
                    std::span<const AttitudeSample>(data.truth));
  outputs.commit_all();
  // A stars or attitudes file of an earlier run that this dataset.json does not name would sit,
  // stale, beside this run's data: removed once the new dataset is published.
  const std::pair<const char*, bool> named[] = {{"stars.csv", data.info.stars_file.has_value()},
                                                 {"tracker_attitudes.csv", data.info.attitudes_file.has_value()}};
  for (const auto& [name, in_use] : named) {
    std::error_code ec;
    if (!in_use && std::filesystem::symlink_status(dir / name, ec).type() == std::filesystem::file_type::regular) {
      std::filesystem::remove(dir / name, ec);
    }
  }
}

}  // namespace hamilton::sim
