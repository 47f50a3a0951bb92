// The batch's epoch merge (batch::kEpochMergeSeconds, docs/batch.md "Epochs"): measurements a
// fraction of a microsecond apart share one epoch and are modelled at their own times,
// q_I_B(t_m) = q_I_B(t_e) ⊗ Exp(ω_B (t_m − t_e)).
//
// The reference is the same simulation with equal times (two simultaneous trackers' stars and a
// tracker attitude at every exposure time). The shifted case moves tracker 1's exposures and the
// attitudes off those times and re-draws them from the truth at their own time, with the same noise
// (a star: the catalogue direction that the same pixel sees at t_m; an attitude: truth(t_m) ⊗ q_B_S
// ⊗ the same Exp(v_S)), so the two data sets say the same thing about the attitude at t and the
// estimates must agree to a tiny fraction of σ. The body rate is fast (|ω| ≈ 0.54 rad/s), so that an
// uncorrected 0.9 µs shift (0.5 µrad, 0.03 σ of an epoch) would be seen.
#include <hamilton/core/manifold.hpp>
#include <hamilton/core/rotation.hpp>
#include <hamilton/estimation/batch/solver.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "testing/mekf_simulation.hpp"

namespace hamilton {
namespace {

SimConfig config() {
  SimConfig c;
  c.duration = 40.0;
  c.gyro_dt = 0.1;
  c.star_dt = 1.0;
  c.star_offset = 0.5;  // every shifted time inside the gyro record [0, 40] s
  c.stars = 5;
  c.omega_B = Eigen::Vector3d(0.3, -0.2, 0.4);
  c.q0_I_B = from_axis_angle(Eigen::Vector3d(0.3, -0.5, 0.8).normalized(), 1.1);
  c.trackers = {SimTracker{Quaternion::identity(), 5e-5},
                SimTracker{from_axis_angle(Eigen::Vector3d(1.0, 0.0, 0.0), 1.2), 5e-5}};
  c.simultaneous = true;
  return c;
}

struct Data {
  std::vector<StarExposure> exposures;
  std::vector<TrackerAttitude> attitudes;
};

// Tracker 1's exposures shifted by dt_star, the attitudes (of tracker 0's mounting) by dt_att, each
// re-drawn from the truth at its own time with the same noise.
Data shifted(const SimData& d, double dt_star, double dt_att) {
  Data out;
  std::mt19937_64 gen(77);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Eigen::Vector3d sigma_S(1e-5, 1e-5, 8e-5);
  for (StarExposure e : d.exposures) {
    const Quaternion q_B_S = d.cfg.trackers[e.tracker].q_B_S;
    if (e.tracker == 0) {
      // An attitude of tracker 0 at this exposure time (+ dt_att).
      TrackerAttitude a;
      a.t = e.t + dt_att;
      a.tracker = 0;
      a.cov_S = sigma_S.array().square().matrix().asDiagonal();
      const Eigen::Vector3d v(sigma_S.x() * n01(gen), sigma_S.y() * n01(gen), sigma_S.z() * n01(gen));
      a.q_I_S = d.truth(a.t) * q_B_S * Exp(v);
      out.attitudes.push_back(a);
    } else if (dt_star != 0.0) {
      const Quaternion q_S_I_then = (d.truth(e.t) * q_B_S).conjugate();
      e.t += dt_star;
      for (StarObservation& s : e.stars) s.r_I = rotate(d.truth(e.t) * q_B_S, rotate(q_S_I_then, s.r_I));
    }
    out.exposures.push_back(e);
  }
  return out;
}

batch::BatchResult solve(const SimData& d, const Data& data, double edit_sigma = 0.0) {
  MekfParameters p = params_for(d.cfg, 1e-4);
  batch::BatchOptions o;
  o.bias_model = batch::BiasModel::random_walk;
  o.edit_sigma = edit_sigma;
  return batch::solve_batch(p.gyro, p.trackers, d.gyro, data.exposures, data.attitudes, o);
}

// The two results: same epoch times; attitudes and biases within `frac` σ; covariances within a
// relative `rel` (Frobenius); the shifted case's covariance positive definite.
void expect_same(const batch::BatchResult& a, const batch::BatchResult& b, double frac, double rel) {
  ASSERT_EQ(a.epochs.size(), b.epochs.size());
  double worst = 0.0, worst_P = 0.0;
  for (std::size_t k = 0; k < a.epochs.size(); ++k) {
    const batch::BatchEpoch& x = a.epochs[k];
    const batch::BatchEpoch& y = b.epochs[k];
    EXPECT_EQ(x.t, y.t) << k;
    Eigen::Matrix<double, 6, 1> dx;
    dx << boxminus(x.q_I_B, y.q_I_B), y.bias_B - x.bias_B;
    const Eigen::Matrix<double, 6, 1> s = x.P.diagonal().cwiseSqrt();
    worst = std::max(worst, (dx.array() / s.array()).abs().maxCoeff());
    worst_P = std::max(worst_P, (x.P - y.P).norm() / x.P.norm());
    EXPECT_EQ(Eigen::LLT<Matrix6d>(y.P).info(), Eigen::Success) << k;
  }
  EXPECT_LT(worst, frac);
  EXPECT_LT(worst_P, rel);
  std::printf("  worst |difference| / σ = %.3g, worst relative covariance difference = %.3g\n", worst, worst_P);
}

TEST(BatchEpochMerge, MeasurementsWithinTheToleranceShareAnEpochAndMatchEqualTimes) {
  const SimData d = simulate(config(), 11);
  const batch::BatchResult ref = solve(d, shifted(d, 0.0, 0.0));
  ASSERT_EQ(ref.epochs.size(), d.exposures.size() / 2);
  // The brief's cases: attitudes 1e-7 s after the stars, two trackers' exposures 1e-9 s apart.
  const batch::BatchResult small = solve(d, shifted(d, 1e-9, 1e-7));
  expect_same(ref, small, 1e-4, 1e-6);
  // Just inside the tolerance: the uncorrected shift would be 0.03 σ; the correction leaves < 1e-3 σ.
  const double near = 0.9 * batch::kEpochMergeSeconds;
  const batch::BatchResult inside = solve(d, shifted(d, near, near));
  expect_same(ref, inside, 1e-3, 1e-5);
  EXPECT_EQ(inside.attitudes_used, ref.attitudes_used);
  EXPECT_EQ(inside.stars_used, ref.stars_used);
}

TEST(BatchEpochMerge, MeasurementBeforeTheOthersStartsTheEpoch) {
  // The attitudes 0.5 µs before the stars: the epoch is at the attitude's (earliest) time.
  const SimData d = simulate(config(), 12);
  const batch::BatchResult ref = solve(d, shifted(d, 0.0, 0.0));
  const double dt = -0.5 * batch::kEpochMergeSeconds;
  const batch::BatchResult early = solve(d, shifted(d, 0.0, dt));
  ASSERT_EQ(early.epochs.size(), ref.epochs.size());
  for (std::size_t k = 0; k < early.epochs.size(); ++k) {
    EXPECT_EQ(early.epochs[k].t, ref.epochs[k].t + dt) << k;
    // The epoch is half a microsecond earlier: compare at the reference's time via the true rate.
    const Quaternion moved = early.epochs[k].q_I_B * Exp(Eigen::Vector3d(d.cfg.omega_B * -dt));
    const double sigma = std::sqrt(ref.epochs[k].P.topLeftCorner<3, 3>().diagonal().minCoeff());
    EXPECT_LT(boxminus(ref.epochs[k].q_I_B, moved).norm(), 2e-3 * sigma) << k;
  }
}

TEST(BatchEpochMerge, EditsOfMergedMeasurementsKeepTheirOwnTimes) {
  // One attitude (1e-7 s after its epoch) and one star of tracker 1 (1e-9 s after it) made 100σ
  // wrong: both are edited, and their records carry the measurement's time, not the epoch's.
  const SimData d = simulate(config(), 14);
  Data data = shifted(d, 1e-9, 1e-7);
  TrackerAttitude& a = data.attitudes[10];
  a.q_I_S = a.q_I_S * Exp(Eigen::Vector3d(1e-3, 0.0, 0.0));
  StarExposure* e1 = nullptr;
  for (StarExposure& e : data.exposures) {
    if (e.tracker == 1 && e.t > 20.0) {
      e1 = &e;
      break;
    }
  }
  ASSERT_NE(e1, nullptr);
  const Eigen::Vector3d b = e1->stars[2].b_S;
  e1->stars[2].b_S = (b + 5e-3 * any_perpendicular(b)).normalized();
  const batch::BatchResult r = solve(d, data, 4.0);
  ASSERT_EQ(r.edits.size(), 2u);
  bool star = false, attitude = false;
  for (const batch::EditRecord& ed : r.edits) {
    if (ed.kind == batch::EditedMeasurement::tracker_attitude) {
      attitude = true;
      EXPECT_EQ(ed.t, a.t);
      EXPECT_EQ(ed.tracker, 0u);
    } else {
      star = true;
      EXPECT_EQ(ed.t, e1->t);
      EXPECT_EQ(ed.tracker, 1u);
      EXPECT_EQ(ed.index, 2u);
    }
  }
  EXPECT_TRUE(star && attitude);
  EXPECT_EQ(r.epochs.size(), d.exposures.size() / 2);
}

TEST(BatchEpochMerge, AtTheToleranceTimesAreSeparateEpochs) {
  // A time exactly kEpochMergeSeconds (or more) after an epoch starts the next one (strictly closer
  // times merge). t + 1e-6 − t rounds to either side of 1e-6, so the expected count is taken
  // from the rounded differences. A ~1 µs gyro interval is at the edge of what the covariance can
  // take: the solve must succeed with a positive definite covariance or refuse with BatchError,
  // never return a wrong covariance.
  const SimData d = simulate(config(), 13);
  const double dt = batch::kEpochMergeSeconds;
  Data data = shifted(d, 0.0, 0.0);
  std::size_t separate = 0;
  for (TrackerAttitude& a : data.attitudes) {
    const double t_star = a.t;
    a.t = t_star + dt;
    if (!(a.t - t_star < dt)) ++separate;
  }
  ASSERT_GT(separate, 0u);
  try {
    const batch::BatchResult r = solve(d, data);
    EXPECT_EQ(r.epochs.size(), d.exposures.size() / 2 + separate);
    for (const batch::BatchEpoch& e : r.epochs) {
      EXPECT_EQ(Eigen::LLT<Matrix6d>(e.P).info(), Eigen::Success) << e.t;
    }
    std::printf("  at the tolerance: solved, %zu epochs (%zu separate attitudes)\n", r.epochs.size(), separate);
  } catch (const batch::BatchError& e) {
    std::printf("  at the tolerance: refused: %s\n", e.what());
  }
}

}  // namespace
}  // namespace hamilton
