# expect: params.epsilon_decay.choices[1]: expected a finite number, got inf
agent: dqn
trials: 2
budget: {max_steps: 100}
params:
  epsilon_decay: [0.995, .inf]
