# expect: budget.steps: unknown key; expected one of
agent: dqn
trials: 2
budget: {steps: 100}
