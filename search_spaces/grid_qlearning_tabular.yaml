# Tabular Q-learning on the same binned state (seeds 003 and 004 tried it with
# an unbounded dictionary and ran out of memory; here the table is a dense,
# preallocated array of 8^6 x 2 x 2 x 4 float64 values = 34 MB).
extends: grid_sarsa_tabular
description: Tabular Q-learning on a binned state
source: seeds 003, 004
agent: qlearning_tabular
