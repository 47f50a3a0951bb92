#include <hamilton/sim/faults.hpp>

#include <hamilton/core/quaternion.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace hamilton::sim {

namespace {

void check_tracker(const SimulatedDataset& data, std::size_t tracker) {
  if (tracker >= data.info.trackers.size()) throw std::invalid_argument("fault injection: unknown tracker index");
}

template <class F>
std::size_t for_exposures(SimulatedDataset& data, std::size_t tracker, double t0, double t1, F&& change) {
  check_tracker(data, tracker);
  std::size_t n = 0;
  for (StarExposure& e : data.exposures) {
    if (e.tracker != tracker || e.t < t0 || e.t > t1) continue;
    for (StarObservation& o : e.stars) change(o);
    ++n;
  }
  return n;
}

}  // namespace

std::size_t inject_catalog_echo(SimulatedDataset& data, std::size_t tracker, double t0, double t1) {
  return for_exposures(data, tracker, t0, t1, [](StarObservation& o) { o.b_S = o.r_I; });
}

std::size_t inject_tracker_rotation(SimulatedDataset& data, std::size_t tracker, double t0, double t1,
                                    const Quaternion& q) {
  const Quaternion u = q.normalized();
  return for_exposures(data, tracker, t0, t1, [&](StarObservation& o) { o.b_S = rotate(u, o.b_S).normalized(); });
}

std::size_t inject_false_exposure(SimulatedDataset& data, std::size_t tracker, double t0, double t1,
                                  std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  return for_exposures(data, tracker, t0, t1, [&](StarObservation& o) {
    Eigen::Vector3d v;
    do {
      v = Eigen::Vector3d(n(rng), n(rng), n(rng));
    } while (v.norm() < 1e-6);
    o.b_S = v.normalized();
  });
}

std::size_t inject_time_shift(SimulatedDataset& data, std::size_t tracker, double delta) {
  check_tracker(data, tracker);
  if (!std::isfinite(delta)) throw std::invalid_argument("fault injection: the time shift must be finite");
  const double first = data.gyro.empty() ? 0.0 : data.gyro.front().t;
  const double last = data.gyro.empty() ? 0.0 : data.gyro.back().t;
  std::vector<StarExposure> kept;
  kept.reserve(data.exposures.size());
  for (StarExposure& e : data.exposures) {
    if (e.tracker == tracker) {
      e.t += delta;
      if (e.t < first || e.t > last) continue;
    }
    kept.push_back(std::move(e));
  }
  std::stable_sort(kept.begin(), kept.end(), [](const StarExposure& a, const StarExposure& b) { return a.t < b.t; });
  data.exposures = std::move(kept);
  return static_cast<std::size_t>(std::count_if(data.exposures.begin(), data.exposures.end(),
                                                [&](const StarExposure& e) { return e.tracker == tracker; }));
}

std::size_t inject_gyro_spike(SimulatedDataset& data, double t, const Eigen::Vector3d& omega_G) {
  if (data.gyro.empty()) throw std::invalid_argument("fault injection: no gyro samples");
  std::size_t best = 0;
  for (std::size_t k = 1; k < data.gyro.size(); ++k) {
    if (std::abs(data.gyro[k].t - t) < std::abs(data.gyro[best].t - t)) best = k;
  }
  data.gyro[best].omega_G = omega_G;
  return best;
}

std::size_t inject_gyro_step(SimulatedDataset& data, double t, const Eigen::Vector3d& delta_G) {
  std::size_t n = 0;
  for (GyroSample& g : data.gyro) {
    if (g.t < t) continue;
    g.omega_G += delta_G;
    ++n;
  }
  return n;
}

}  // namespace hamilton::sim
