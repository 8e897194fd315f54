# Racing re-runs on a smoke-sized space, in well under a minute: Diallo &
# Chupik's value-function heuristic at its paper's constants, one near them, and
# two far off, each evaluated on 3 episodes per seed. After the first 3 seeds, a
# round of 3 more goes only to the configurations not yet separated from the
# leader (Welch's t at 95%), up to 6 each; then the leader and whatever is tied
# with it get 3 fresh seeds that chose nothing (`sweeper report smoke_race`).
description: Racing re-runs and a confirmed winner, smoke-sized
source: Diallo & Chupik (the heuristic's constants)
agent: heuristic_value
sampler: grid
seed: 4
budget:
  max_episodes: 1
eval_episodes: 3
points:
  - {angle_from_x: 0.15, angle_gain: 4.0, spin_gain: 3.0, descent_offset: 0.5}
  - {angle_from_x: 0.2, angle_gain: 3.0, spin_gain: 2.0, descent_offset: 0.6}
  - {angle_from_x: 0.15, angle_gain: 4.0, spin_gain: 3.0, descent_offset: 0.05}
  - {angle_from_x: 0.15, angle_gain: 0.2, spin_gain: 0.2, descent_offset: 0.5}
leaderboard:
  top: 4
  seeds: 3
  confirm: 3
  race: {max_seeds: 6, round: 3}
