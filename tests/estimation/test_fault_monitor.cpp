// FaultMonitor on its own (as ground software would use it): the streaming contract (order kept,
// bounded look-ahead), no alarms on clean data, and each gyro and tracker detector on a fault
// built by hand into the compact simulator's data.
#include <hamilton/core/kinematics.hpp>
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/fault_monitor.hpp>
#include <hamilton/estimation/mekf.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "testing/random.hpp"
#include "testing/mekf_simulation.hpp"

namespace hamilton {
namespace {

FaultMonitorParameters monitor_params(const SimConfig& cfg) {
  const MekfParameters m = params_for(cfg, 1e-4);
  FaultMonitorParameters p;
  p.gyro = m.gyro;
  p.trackers = m.trackers;
  return p;
}

struct Screened {
  std::vector<ScreenedItem> out;
  std::vector<FaultEvent> events;
  std::size_t max_lag = 0;  // most input items not yet output, after confirmation
};

Screened screen(const SimData& d, FaultMonitorParameters p) {
  FaultMonitor m(std::move(p));
  Screened r;
  std::size_t in = 0, next = 0;
  for (const GyroSample& g : d.gyro) {
    while (next < d.exposures.size() && d.exposures[next].t <= g.t) {
      m.add_exposure(d.exposures[next++]);
      ++in;
    }
    m.add_gyro(g);
    ++in;
    for (ScreenedItem& i : m.take_output()) r.out.push_back(std::move(i));
    if (m.confirmed()) r.max_lag = std::max(r.max_lag, in - r.out.size());
  }
  while (next < d.exposures.size()) m.add_exposure(d.exposures[next++]);
  m.finish();
  for (ScreenedItem& i : m.take_output()) r.out.push_back(std::move(i));
  r.events = m.events();
  return r;
}

SimConfig two_trackers() {
  SimConfig c;
  c.duration = 120.0;
  c.gyro_dt = 0.1;
  c.star_dt = 1.0;
  c.omega_B = Eigen::Vector3d(0.004, -0.002, 0.006);
  c.arw = 1e-6;
  c.rrw = 1e-9;
  c.trackers = {SimTracker{Quaternion::identity(), 2e-5},
                SimTracker{from_axis_angle(Eigen::Vector3d(Eigen::Vector3d::UnitX()), 1.2), 2e-5}};
  c.simultaneous = true;
  c.stars = 6;
  return c;
}

TEST(FaultMonitor, CleanDataPassUnchangedInOrder) {
  for (unsigned seed : {1u, 2u, 3u, 4u, 5u}) {
    const SimData d = simulate(two_trackers(), seed);
    const Screened r = screen(d, monitor_params(d.cfg));
    EXPECT_TRUE(r.events.empty()) << "seed " << seed << ": " << (r.events.empty() ? "" : to_string(r.events.front().kind));
    ASSERT_EQ(r.out.size(), d.gyro.size() + d.exposures.size());
    std::size_t g = 0, e = 0;
    for (const ScreenedItem& i : r.out) {
      if (i.kind == ScreenedItem::Kind::gyro) {
        ASSERT_LT(g, d.gyro.size());
        EXPECT_EQ(i.gyro.t, d.gyro[g].t);
        EXPECT_EQ(i.gyro.omega_G, d.gyro[g].omega_G);
        EXPECT_FALSE(i.repaired);
        ++g;
      } else {
        ASSERT_LT(e, d.exposures.size());
        EXPECT_EQ(i.exposure.t, d.exposures[e].t);
        EXPECT_FALSE(i.excluded);
        // Each exposure comes out before the gyro sample that covers it, as the MEKF needs.
        EXPECT_GT(d.gyro[g].t + 1e-12, i.exposure.t);
        ++e;
      }
    }
    // Streaming: after confirmation the monitor holds at most the last gyro sample and the
    // exposures after it.
    EXPECT_LE(r.max_lag, 3u);
  }
}

TEST(FaultMonitor, SpikeRepairedFromItsNeighbours) {
  SimData d = simulate(two_trackers(), 7);
  const std::size_t k = 500;
  const Eigen::Vector3d before = d.gyro[k - 1].omega_G, after = d.gyro[k + 1].omega_G;
  d.gyro[k].omega_G = Eigen::Vector3d(0.0, 1e10, 0.0);
  const Screened r = screen(d, monitor_params(d.cfg));
  ASSERT_EQ(r.events.size(), 1u);
  EXPECT_EQ(r.events[0].kind, FaultKind::gyro_spike);
  EXPECT_EQ(r.events[0].t_first, d.gyro[k].t);
  EXPECT_FALSE(r.events[0].untrustworthy);
  for (const ScreenedItem& i : r.out) {
    if (i.kind == ScreenedItem::Kind::gyro && i.gyro.t == d.gyro[k].t) {
      EXPECT_TRUE(i.repaired);
      EXPECT_LT((i.gyro.omega_G - 0.5 * (before + after)).norm(), 1e-15);
    }
  }
}

TEST(FaultMonitor, SmallestDetectableStepFollowsFromTheNoiseModel) {
  // The threshold is √χ²₃(1 − p) · σ_Δ + α_max Δt with σ_Δ² = 2 arw²/Δt: a step 1.5× above it
  // is detected, one at half of it is not (it is left to the estimators' bias model).
  const SimConfig c = two_trackers();
  FaultMonitorParameters p = monitor_params(c);
  const double threshold = std::sqrt(chi_square_quantile(1.0 - p.false_alarm_probability, 3) * 2.0 * c.arw * c.arw / c.gyro_dt) +
                           p.max_angular_acceleration * c.gyro_dt;
  for (double factor : {1.5, 0.5}) {
    SimData d = simulate(c, 8);
    for (std::size_t k = 600; k < d.gyro.size(); ++k) d.gyro[k].omega_G.x() += factor * threshold;
    const Screened r = screen(d, p);
    bool step = false;
    for (const FaultEvent& e : r.events) step = step || (e.kind == FaultKind::gyro_step && e.t_first == d.gyro[600].t);
    EXPECT_EQ(step, factor > 1.0) << factor;
  }
}

TEST(FaultMonitor, RailInferredFromBitIdenticalRepeats) {
  SimData d = simulate(two_trackers(), 9);
  // Clip the z axis at a rail below the true rate (0.006 rad/s): every sample sits at the rail.
  const double rail = 0.0055;
  for (GyroSample& g : d.gyro) g.omega_G.z() = std::clamp(g.omega_G.z(), -rail, rail);
  const Screened r = screen(d, monitor_params(d.cfg));
  bool found = false;
  for (const FaultEvent& e : r.events) {
    if (e.kind != FaultKind::gyro_saturation) continue;
    found = true;
    EXPECT_EQ(e.t_first, d.gyro[1].t);  // the first sample only starts the clock
    EXPECT_TRUE(e.untrustworthy);
    EXPECT_GE(e.count, d.gyro.size() - 1);
  }
  EXPECT_TRUE(found);
}

TEST(FaultMonitor, FrozenTrackerIsolatedAndTheOtherKept) {
  SimData d = simulate(two_trackers(), 10);
  // Tracker 0 repeats its exposure of t = 40 s from then on (a frozen output).
  std::vector<StarObservation> frozen;
  for (StarExposure& e : d.exposures) {
    if (e.tracker != 0 || e.t < 40.0) continue;
    if (frozen.empty()) frozen = e.stars;
    e.stars = frozen;
  }
  const Screened r = screen(d, monitor_params(d.cfg));
  bool frozen_found = false, isolated = false;
  for (const FaultEvent& e : r.events) {
    EXPECT_EQ(e.tracker, std::optional<std::size_t>(0)) << to_string(e.kind);
    frozen_found = frozen_found || e.kind == FaultKind::tracker_frozen;
    isolated = isolated || e.kind == FaultKind::tracker_isolated;
  }
  EXPECT_TRUE(frozen_found);
  EXPECT_TRUE(isolated);
  for (const ScreenedItem& i : r.out) {
    if (i.kind != ScreenedItem::Kind::exposure) continue;
    if (i.exposure.tracker == 1) {
      EXPECT_FALSE(i.excluded) << i.exposure.t;
    }
    if (i.exposure.tracker == 0 && i.exposure.t >= 42.0) {
      EXPECT_TRUE(i.excluded) << i.exposure.t;
    }
  }
}

TEST(FaultMonitor, TwoTrackersAgreeingAgainstTheGyroBlameTheGyro) {
  // A sudden 0.5° attitude jump of the integration (a burst the spike test cannot see: spread
  // over five samples, each within the dynamics allowance) makes both trackers disagree with
  // the gyro but not with each other.
  SimData d = simulate(two_trackers(), 11);
  for (std::size_t k = 700; k < 705; ++k) d.gyro[k].omega_G.x() += 0.5 * std::numbers::pi / 180.0 / 0.5;
  FaultMonitorParameters p = monitor_params(d.cfg);
  p.max_angular_acceleration = 1e3;  // turns the spike/step test off
  const Screened r = screen(d, p);
  bool gyro = false;
  for (const FaultEvent& e : r.events) {
    gyro = gyro || e.kind == FaultKind::gyro_star_disagreement;
    EXPECT_NE(e.kind, FaultKind::tracker_isolated);
  }
  EXPECT_TRUE(gyro);
  for (const ScreenedItem& i : r.out) {
    if (i.kind == ScreenedItem::Kind::exposure) {
      EXPECT_FALSE(i.excluded) << i.exposure.t;
    }
  }
}

TEST(FaultMonitor, InvalidParametersThrow) {
  FaultMonitorParameters p = monitor_params(two_trackers());
  p.false_alarm_probability = 0.0;
  EXPECT_THROW(FaultMonitor{p}, MekfError);
  p = monitor_params(two_trackers());
  p.rail_repeats = 1;
  EXPECT_THROW(FaultMonitor{p}, MekfError);
  p = monitor_params(two_trackers());
  p.gyro.arw = -1.0;
  EXPECT_THROW(FaultMonitor{p}, MekfError);
}

}  // namespace
}  // namespace hamilton
