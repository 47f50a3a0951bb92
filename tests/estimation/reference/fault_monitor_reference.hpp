// The frozen reference FaultMonitor (see fault_monitor_reference.cpp): the same interface as
// hamilton::FaultMonitor, the types shared with it.
#pragma once

#include <hamilton/estimation/fault_monitor.hpp>

#include <memory>
#include <vector>

namespace hamilton::reference {

class FaultMonitor {
 public:
  explicit FaultMonitor(FaultMonitorParameters parameters);
  ~FaultMonitor();
  FaultMonitor(const FaultMonitor&) = delete;
  FaultMonitor& operator=(const FaultMonitor&) = delete;
  void add_gyro(const GyroSample& sample);
  void add_exposure(const StarExposure& exposure);
  void finish();
  std::vector<ScreenedItem> take_output();
  const std::vector<FaultEvent>& events() const;
  bool confirmed() const;
  const FaultMonitorParameters& parameters() const { return params_; }

 private:
  struct Impl;
  FaultMonitorParameters params_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hamilton::reference
