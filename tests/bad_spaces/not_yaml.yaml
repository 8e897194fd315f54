# expect: line 3: not valid YAML
agent: dqn
params: {lr: [0.1, 0.2}
