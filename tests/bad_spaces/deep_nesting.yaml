# expect: line 5: nested deeper than 32 levels
agent: dqn
trials: 2
budget: {max_steps: 1000}
fixed: {lr: [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]]}
