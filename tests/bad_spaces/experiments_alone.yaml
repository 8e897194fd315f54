# expect: trials_per_experiment: experiments and trials_per_experiment go together
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
experiments: 20
