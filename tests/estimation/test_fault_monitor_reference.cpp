// The optimized FaultMonitor against the frozen previous implementation
// (reference/fault_monitor_reference.cpp) on the same streams, clean and with each kind of fault:
// every output item (order, exclusion, repair, reason, the gyro values bit for bit) and every
// event (kind, sensor, times, count, trust, detail text) must be identical.
#include <hamilton/core/manifold.hpp>
#include <hamilton/estimation/fault_monitor.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "estimation/reference/fault_monitor_reference.hpp"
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

SimConfig two_trackers(double duration = 150.0) {
  SimConfig c;
  c.duration = duration;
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

void expect_same_item(const ScreenedItem& a, const ScreenedItem& b, std::size_t k) {
  ASSERT_EQ(a.kind, b.kind) << "item " << k;
  EXPECT_EQ(a.excluded, b.excluded) << "item " << k;
  EXPECT_EQ(a.repaired, b.repaired) << "item " << k;
  EXPECT_EQ(a.reason, b.reason) << "item " << k;
  if (a.kind == ScreenedItem::Kind::gyro) {
    EXPECT_EQ(std::memcmp(&a.gyro.t, &b.gyro.t, sizeof(double)), 0) << "item " << k;
    EXPECT_EQ(std::memcmp(a.gyro.omega_G.data(), b.gyro.omega_G.data(), 3 * sizeof(double)), 0) << "item " << k;
  } else {
    EXPECT_EQ(a.exposure.t, b.exposure.t) << "item " << k;
    EXPECT_EQ(a.exposure.tracker, b.exposure.tracker) << "item " << k;
    ASSERT_EQ(a.exposure.stars.size(), b.exposure.stars.size()) << "item " << k;
    for (std::size_t i = 0; i < a.exposure.stars.size(); ++i) {
      EXPECT_EQ(a.exposure.stars[i].b_S, b.exposure.stars[i].b_S);
      EXPECT_EQ(a.exposure.stars[i].r_I, b.exposure.stars[i].r_I);
    }
  }
}

// Feeds both monitors the same stream (the MEKF's order) and compares everything they hand back.
// Returns the number of events (so that a scenario can check that it has faults at all).
std::size_t compare(const SimData& d, const FaultMonitorParameters& p) {
  FaultMonitor fast(p);
  reference::FaultMonitor ref(p);
  std::size_t next = 0, k = 0;
  std::vector<ScreenedItem> a;  // the reusing take_output (the pipeline's), against the returning one
  const auto drain = [&] {
    fast.take_output(a);
    const std::vector<ScreenedItem> b = ref.take_output();
    EXPECT_EQ(a.size(), b.size()) << "after " << k << " items";
    for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) expect_same_item(a[i], b[i], k + i);
    k += a.size();
    EXPECT_EQ(fast.confirmed(), ref.confirmed());
  };
  for (const GyroSample& g : d.gyro) {
    while (next < d.exposures.size() && d.exposures[next].t <= g.t) {
      fast.add_exposure(d.exposures[next]);
      ref.add_exposure(d.exposures[next]);
      ++next;
    }
    fast.add_gyro(g);
    ref.add_gyro(g);
    drain();
  }
  while (next < d.exposures.size()) {
    fast.add_exposure(d.exposures[next]);
    ref.add_exposure(d.exposures[next]);
    ++next;
  }
  fast.finish();
  ref.finish();
  drain();
  const std::vector<FaultEvent>& ea = fast.events();
  const std::vector<FaultEvent>& eb = ref.events();
  EXPECT_EQ(ea.size(), eb.size());
  for (std::size_t i = 0; i < std::min(ea.size(), eb.size()); ++i) {
    EXPECT_EQ(ea[i].kind, eb[i].kind) << i;
    EXPECT_EQ(ea[i].tracker, eb[i].tracker) << i;
    EXPECT_EQ(ea[i].t_first, eb[i].t_first) << i;
    EXPECT_EQ(ea[i].t_last, eb[i].t_last) << i;
    EXPECT_EQ(ea[i].count, eb[i].count) << i;
    EXPECT_EQ(ea[i].untrustworthy, eb[i].untrustworthy) << i;
    EXPECT_EQ(ea[i].detail, eb[i].detail) << i;
  }
  return ea.size();
}

TEST(FaultMonitorAgainstReference, CleanData) {
  for (unsigned seed : {1u, 2u, 3u}) {
    EXPECT_EQ(compare(simulate(two_trackers(), seed), monitor_params(two_trackers())), 0u);
  }
  // One tracker, exposures in turn, the defaults of the compact simulator.
  SimConfig one;
  one.duration = 200.0;
  EXPECT_EQ(compare(simulate(one, 4), monitor_params(one)), 0u);
}

TEST(FaultMonitorAgainstReference, GyroSpikeStepAndRail) {
  SimData d = simulate(two_trackers(), 7);
  d.gyro[500].omega_G = Eigen::Vector3d(0.0, 1e10, 0.0);           // spike
  for (std::size_t k = 800; k < d.gyro.size(); ++k) d.gyro[k].omega_G.x() += 0.02;  // step
  EXPECT_GT(compare(d, monitor_params(d.cfg)), 0u);
  SimData r = simulate(two_trackers(), 9);
  for (GyroSample& g : r.gyro) g.omega_G.z() = std::clamp(g.omega_G.z(), -0.0055, 0.0055);  // rail
  EXPECT_GT(compare(r, monitor_params(r.cfg)), 0u);
  FaultMonitorParameters known = monitor_params(r.cfg);
  known.gyro_range = 0.0055;  // the star-derived rate check against a known range
  EXPECT_GT(compare(r, known), 0u);
}

TEST(FaultMonitorAgainstReference, FrozenEchoAndInconsistentTrackers) {
  SimData d = simulate(two_trackers(), 10);
  std::vector<StarObservation> frozen;
  for (StarExposure& e : d.exposures) {
    if (e.tracker == 0 && e.t >= 40.0 && e.t < 90.0) {  // frozen, then back
      if (frozen.empty()) frozen = e.stars;
      e.stars = frozen;
    }
    if (e.tracker == 1 && e.t >= 100.0 && e.t < 110.0) {  // catalog echo
      for (StarObservation& o : e.stars) o.b_S = o.r_I;
    }
    if (e.tracker == 1 && e.t >= 120.0) {  // 0.05° off: inconsistent
      const Quaternion turn = Exp(Eigen::Vector3d(0.0, 0.05 * std::numbers::pi / 180.0, 0.0));
      for (StarObservation& o : e.stars) o.b_S = rotate(turn, o.b_S);
    }
  }
  EXPECT_GT(compare(d, monitor_params(d.cfg)), 0u);
}

TEST(FaultMonitorAgainstReference, GyroBlamedAndBiasChange) {
  SimData d = simulate(two_trackers(), 11);
  for (std::size_t k = 700; k < 705; ++k) d.gyro[k].omega_G.x() += 0.5 * std::numbers::pi / 180.0 / 0.5;
  FaultMonitorParameters p = monitor_params(d.cfg);
  p.max_angular_acceleration = 1e3;
  EXPECT_GT(compare(d, p), 0u);
  // One tracker with a bias change of 3e-4 rad/s (a slow drift the step test does not see).
  SimConfig one = two_trackers();
  one.trackers.resize(1);
  SimData b = simulate(one, 12);
  for (std::size_t k = 600; k < b.gyro.size(); ++k) b.gyro[k].omega_G.y() += 3e-4;
  EXPECT_GT(compare(b, monitor_params(one)), 0u);
}

TEST(FaultMonitorAgainstReference, UnconfirmedInitializationAndBadStars) {
  SimData d = simulate(two_trackers(), 13);
  // The first exposures of tracker 0 are off by 2° (nothing confirms them), some later stars are
  // outliers (QUEST drops them), one exposure has collinear stars, one too few.
  const Quaternion turn = Exp(Eigen::Vector3d(0.035, 0.0, 0.0));
  for (StarExposure& e : d.exposures) {
    if (e.tracker == 0 && e.t < 3.5) {
      for (StarObservation& o : e.stars) o.b_S = rotate(turn, o.b_S);
    }
    if (e.t > 30.0 && e.t < 40.0 && !e.stars.empty()) e.stars[0].b_S = rotate(turn, e.stars[0].b_S);
    if (e.t == 50.0 && e.stars.size() > 2) {
      for (StarObservation& o : e.stars) o = e.stars[0];
    }
    if (e.t == 60.0) e.stars.resize(1);
  }
  EXPECT_GT(compare(d, monitor_params(d.cfg)), 0u);
}

}  // namespace
}  // namespace hamilton
