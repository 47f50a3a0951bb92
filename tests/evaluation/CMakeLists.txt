hamilton_add_test(test_evaluation_evaluate test_evaluate.cpp LIBS hamilton::evaluation)
