# expect: pruner.n_warmup_steps: no checkpoint is at or past it, so the median pruner could never stop a trial (the last is at 9000 of budget.max_steps 10000); expected at most 9000, got 50000
agent: dqn
sampler: random
trials: 3
budget: {max_steps: 10000}
pruner: {name: median, interval_steps: 1000, n_warmup_steps: 50000}
