hamilton_add_test(test_io_dataset test_dataset.cpp LIBS hamilton::io fmt::fmt)
hamilton_add_test(test_io_calibration_file test_calibration_file.cpp LIBS hamilton::io fmt::fmt)
hamilton_add_test(test_io_aem test_aem.cpp LIBS hamilton::io)
hamilton_add_test(test_io_atomic_file test_atomic_file.cpp LIBS hamilton::io)
hamilton_add_test(test_io_import test_import.cpp LIBS hamilton::io fmt::fmt)
target_compile_definitions(test_io_import PRIVATE HAMILTON_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/data/examples/import")
hamilton_add_test(test_io_estimate_writer test_estimate_writer.cpp LIBS hamilton::io hamilton::internal fmt::fmt)
# The fast path of the sensor readers against strtod and the general path; io::Prefetched.
hamilton_add_test(test_io_csv_fast test_csv_fast.cpp LIBS hamilton::io fmt::fmt)
