# Issue 34, item 3: dqn_004_wind_template's point and seeds on
# LunarLanderCarriedWind-v3 (v3 with version 2's rule, which the document ran:
# the wind's phase carried over from one episode to the next; agents/lunar_wind.py).
# Everything else is the same; compare with
#   sweeper report dqn_004_carried_wind_template --compare dqn_004_wind_template
extends: dqn_004_wind_template
description: Diallo & Chupik's windy DQN point under the template's protocol, v2's carried wind, 5 seeds
env:
  id: LunarLanderCarriedWind-v3
