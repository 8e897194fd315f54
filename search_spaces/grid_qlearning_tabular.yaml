# Tabular Q-learning on the same binned state (Powered Landing and Diallo & Chupik tried it with
# an unbounded dictionary and ran out of memory; here the table is a dense,
# preallocated array of 8^6 x 2 x 2 x 4 float64 values = 34 MB).
extends: grid_sarsa_tabular
description: Tabular Q-learning on a binned state
source: Powered Landing, Diallo & Chupik
agent: qlearning_tabular
