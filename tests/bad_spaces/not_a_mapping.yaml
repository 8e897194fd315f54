# expect: space: expected a mapping
- agent
- dqn
