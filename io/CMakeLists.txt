# hamilton::io: the hamilton-dataset/1 format (dataset.json, the sensor CSVs, the estimate file),
# strict CSV, CCSDS AEM, and atomic file replacement. Threads: io::Prefetched reads a file ahead on
# a thread of its own.
find_package(Threads REQUIRED)
hamilton_add_library(io
  SOURCES src/csv.cpp src/atomic_file.cpp src/file_checks.cpp src/dataset_json.cpp src/sensor_csv.cpp src/estimate_file.cpp src/json_lines.cpp src/json_checker.cpp src/calibration_file.cpp src/aem.cpp src/aem_parse.cpp src/aem_write.cpp src/import_mapping.cpp src/import_clean.cpp src/import_write.cpp src/prefetch.cpp
  PUBLIC hamilton::estimation
  PRIVATE hamilton::sky Threads::Threads FastFloat::fast_float nlohmann_json::nlohmann_json fmt::fmt PkgConfig::ERFA
          $<BUILD_INTERFACE:hamilton::internal>)
