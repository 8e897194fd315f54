# expect: env.kwargs.wind_power: expected a finite number, got nan
agent: dqn
sampler: random
trials: 2
env: {id: LunarLander-v3, kwargs: {enable_wind: true, wind_power: .nan}}
budget: {max_steps: 100}
