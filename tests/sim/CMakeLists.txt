hamilton_add_test(test_sim_simulate test_simulate.cpp LIBS hamilton::sim)
