// The io::Dataset of a test simulation (mekf_simulation.hpp): its gyro samples and exposures with
// the sensors the simulation used, for tests that run the program's pipeline on it.
#pragma once

#include <hamilton/io/dataset.hpp>

#include "mekf_simulation.hpp"

namespace hamilton {

inline io::Dataset dataset_of(const SimConfig& cfg, const SimData& d, double bias_sigma = 1e-4) {
  io::Dataset data;
  const MekfParameters p = params_for(cfg, bias_sigma);
  data.info.epoch = "2026-03-20T00:00:00Z";
  data.info.reference_frame = "ICRF";
  data.info.gyro = p.gyro;
  data.info.trackers = p.trackers;
  data.gyro = d.gyro;
  data.exposures = d.exposures;
  return data;
}

}  // namespace hamilton
