# expect: objective: expected one of eval, train_last100, train_best100, got 'best'
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
objective: best
