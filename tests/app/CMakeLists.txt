hamilton_add_test(test_app_plots test_plots.cpp LIBS hamilton::app)
hamilton_add_test(test_app_progress test_progress.cpp LIBS hamilton::app)
hamilton_add_test(test_app_pipeline_streaming test_pipeline_streaming.cpp LIBS hamilton::app)
hamilton_add_test(test_app_faults test_faults.cpp LIBS hamilton::app hamilton::sim)
