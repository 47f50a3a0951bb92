# hamilton::evaluation: accuracy and consistency of an estimate against the truth.
hamilton_add_library(evaluation
  SOURCES src/evaluate.cpp
  PUBLIC hamilton::io hamilton::estimation)
