// hamilton — sensor-fault injection into a simulated dataset, for testing fault detection
// (docs/faults.md). Each function changes a SimulatedDataset in place, leaving the truth, the
// schedule and the dataset description as they are, so that an estimate of the faulty data can
// be scored against the truth of the clean one. Gyro saturation needs no injection: it is part of
// the gyro model (GyroSimulation::saturation).
//
// Time windows are closed, [t0, t1] [s]; trackers are indices into SimulatedDataset::info.trackers.
#pragma once

#include <hamilton/sim/simulate.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>

namespace hamilton::sim {

/// A tracker that reports the catalog vector as its measurement (a stuck or identity output):
/// every star of the tracker's exposures in [t0, t1] gets b_S = r_I. Returns the exposures changed.
std::size_t inject_catalog_echo(SimulatedDataset& data, std::size_t tracker, double t0, double t1);

/// Rotates every measured line of sight of the tracker's exposures in [t0, t1]: b_S ← rotate(q, b_S)
/// (an exposure whose attitude is off by the rotation q; unit q). Returns the exposures changed.
std::size_t inject_tracker_rotation(SimulatedDataset& data, std::size_t tracker, double t0, double t1,
                                    const Quaternion& q);

/// Replaces every measured line of sight of the tracker's exposures in [t0, t1] by an independent
/// uniformly random direction (an entirely false exposure), drawn from std::mt19937_64(seed).
/// Returns the exposures changed.
std::size_t inject_false_exposure(SimulatedDataset& data, std::size_t tracker, double t0, double t1,
                                  std::uint64_t seed);

/// A time-stamp error of one tracker: delta [s] is added to the time of each of its exposures
/// (the data of t are labelled t + delta). Exposures that leave the gyro record are dropped; the
/// exposures stay in time order (stable). Returns the exposures kept.
std::size_t inject_time_shift(SimulatedDataset& data, std::size_t tracker, double delta);

/// A gyro spike: the sample nearest t gets the rate omega_G [rad/s]. Returns its index.
std::size_t inject_gyro_spike(SimulatedDataset& data, double t, const Eigen::Vector3d& omega_G);

/// A gyro step: delta_G [rad/s] is added to every sample at or after t. Returns the samples changed.
std::size_t inject_gyro_step(SimulatedDataset& data, double t, const Eigen::Vector3d& delta_G);

}  // namespace hamilton::sim
