// A compact attitude-data simulator for the MEKF and smoother tests, written independently of the
// filter code; shared by test_mekf.cpp and test_smoother.cpp, which include it after the headers
// it needs (its helpers live in an anonymous namespace: each test program has its own copy).
#pragma once

namespace hamilton {
namespace {

// ---------------------------------------------------------------------------------------------
// A compact simulator, written independently of the filter: truth at constant body rate,
// a gyro with ARW, RRW and bias (exact discrete statistics of the mean rate over each interval),
// star trackers with tangent-plane line-of-sight noise. Shared by test_mekf.cpp and test_smoother.cpp.
// ---------------------------------------------------------------------------------------------
struct SimTracker {
  Quaternion q_B_S = Quaternion::identity();
  double sigma = 5e-5;
};

struct SimConfig {
  double duration = 600.0;
  double gyro_dt = 0.2;
  double star_dt = 1.0;
  double star_offset = 0.0;  // first exposure time
  Eigen::Vector3d omega_B = Eigen::Vector3d(0.002, -0.001, 0.0015);
  Quaternion q0_I_B = Quaternion::identity();
  Eigen::Vector3d bias0_B = Eigen::Vector3d(2e-5, -1e-5, 1.5e-5);
  double arw = 1e-5, rrw = 1e-8;
  Quaternion q_B_G = Quaternion::identity();
  std::vector<SimTracker> trackers = {SimTracker{}};
  int stars = 5;
  double fov_half = 0.12;        // [rad]
  bool simultaneous = false;     // all trackers at each exposure time, else in turn
  double gap_start = -1.0, gap_end = -1.0;  // no exposures in [gap_start, gap_end)
  Eigen::Vector3d bias_step_B = Eigen::Vector3d::Zero();  // added to the true bias at gap_start
};

struct SimData {
  std::vector<GyroSample> gyro;
  std::vector<StarExposure> exposures;
  std::vector<double> bias_t;              // true bias at the gyro times
  std::vector<Eigen::Vector3d> bias_B;
  SimConfig cfg;
  Quaternion truth(double t) const { return cfg.q0_I_B * Exp(Eigen::Vector3d(cfg.omega_B * t)); }
  Eigen::Vector3d bias_at(double t) const {
    // Linear interpolation between gyro times (for error evaluation only).
    auto it = std::lower_bound(bias_t.begin(), bias_t.end(), t);
    if (it == bias_t.begin()) return bias_B.front();
    if (it == bias_t.end()) return bias_B.back();
    const std::size_t i = static_cast<std::size_t>(it - bias_t.begin());
    const double a = (t - bias_t[i - 1]) / (bias_t[i] - bias_t[i - 1]);
    return (1 - a) * bias_B[i - 1] + a * bias_B[i];
  }
};

inline Eigen::Vector3d any_perpendicular(const Eigen::Vector3d& b) {
  const Eigen::Vector3d a = std::abs(b.x()) < 0.6 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return b.cross(a).normalized();
}

inline SimData simulate(const SimConfig& cfg, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  SimData d;
  d.cfg = cfg;
  const Eigen::Matrix3d R_G_B = to_rotation_matrix(cfg.q_B_G).transpose();
  Eigen::Vector3d b = cfg.bias0_B;
  const long n = std::lround(cfg.duration / cfg.gyro_dt);
  bool stepped = false;
  for (long k = 0; k <= n; ++k) {
    const double t = k * cfg.gyro_dt;
    GyroSample s;
    s.t = t;
    if (k == 0) {
      s.omega_G = R_G_B * (cfg.omega_B + b);  // only marks the start
    } else {
      const double dt = cfg.gyro_dt;
      Eigen::Vector3d z1, z2, z3;
      for (int i = 0; i < 3; ++i) {
        z1[i] = n01(gen);
        z2[i] = n01(gen);
        z3[i] = n01(gen);
      }
      // Mean bias over the interval and the bias at its end, jointly Gaussian:
      // ∫W = Δt^{3/2}(z1/2 + z2/√12), W(Δt) = Δt^{1/2} z1.
      const Eigen::Vector3d mean_bias = b + cfg.rrw * std::sqrt(dt) * (0.5 * z1 + z2 / std::sqrt(12.0));
      b += cfg.rrw * std::sqrt(dt) * z1;
      s.omega_G = R_G_B * (cfg.omega_B + mean_bias + cfg.arw / std::sqrt(dt) * z3);
    }
    if (!stepped && cfg.gap_start >= 0 && t >= cfg.gap_start) {
      b += cfg.bias_step_B;
      stepped = true;
    }
    d.gyro.push_back(s);
    d.bias_t.push_back(t);
    d.bias_B.push_back(b);
  }
  int turn = 0;
  for (double t = cfg.star_offset; t <= cfg.duration + 1e-9; t += cfg.star_dt) {
    if (cfg.gap_start >= 0 && t >= cfg.gap_start && t < cfg.gap_end) continue;
    const Quaternion q_I_B = d.truth(t);
    for (std::size_t j = 0; j < cfg.trackers.size(); ++j) {
      if (!cfg.simultaneous && j != static_cast<std::size_t>(turn) % cfg.trackers.size()) continue;
      StarExposure e;
      e.t = t;
      e.tracker = j;
      const Quaternion q_I_S = q_I_B * cfg.trackers[j].q_B_S;
      for (int i = 0; i < cfg.stars; ++i) {
        const Eigen::Vector3d b_true_S =
            Eigen::Vector3d(cfg.fov_half * u(gen), cfg.fov_half * u(gen), 1.0).normalized();
        const Eigen::Vector3d e1 = any_perpendicular(b_true_S), e2 = b_true_S.cross(e1);
        StarObservation o;
        o.r_I = rotate(q_I_S, b_true_S);
        const double sg = cfg.trackers[j].sigma;
        o.b_S = (b_true_S + sg * (n01(gen) * e1 + n01(gen) * e2)).normalized();
        o.sigma = 0.0;  // use the tracker default
        o.star_id = std::to_string(i).insert(0, 1, 'S');  // not "S" + …: g++ 12 -O3 false -Wrestrict (PR 105329)
        e.stars.push_back(o);
      }
      d.exposures.push_back(e);
    }
    ++turn;
  }
  return d;
}

inline MekfParameters params_for(const SimConfig& cfg, double bias_sigma) {
  MekfParameters p;
  p.gyro.q_B_G = cfg.q_B_G;
  p.gyro.arw = cfg.arw;
  p.gyro.rrw = cfg.rrw;
  p.gyro.bias_sigma = bias_sigma;
  for (std::size_t j = 0; j < cfg.trackers.size(); ++j) {
    p.trackers.push_back(StarTracker{std::to_string(j).insert(0, 1, 'T'), cfg.trackers[j].q_B_S, cfg.trackers[j].sigma});
  }
  return p;
}

// Feeds everything in time order (measurements before the gyro sample that covers them).
inline void feed(Mekf& f, const std::vector<GyroSample>& gyro, const std::vector<StarExposure>& exposures,
          const std::vector<TrackerAttitude>& attitudes = {}) {
  std::size_t ie = 0, ia = 0;
  for (const GyroSample& g : gyro) {
    while (ie < exposures.size() && exposures[ie].t <= g.t) f.add_exposure(exposures[ie++]);
    while (ia < attitudes.size() && attitudes[ia].t <= g.t) f.add_attitude(attitudes[ia++]);
    f.add_gyro(g);
  }
  while (ie < exposures.size()) f.add_exposure(exposures[ie++]);
  while (ia < attitudes.size()) f.add_attitude(attitudes[ia++]);
  f.finish();
}

}  // namespace
}  // namespace hamilton
