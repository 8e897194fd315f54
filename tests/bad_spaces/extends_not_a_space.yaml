# expect: not_a_mapping.yaml is not a search space (expected a mapping of space keys, got a list)
extends: not_a_mapping
agent: dqn
