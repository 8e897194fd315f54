# expect: pruner.min_resource: not a setting of the median pruner; its settings: eval_episodes, n_startup_trials, n_warmup_steps, interval_steps, n_min_trials
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 1000}
pruner: {name: median, min_resource: 100}
