"""LunarLander-v3 with LunarLander-v2's wind: the wind carries over from one episode to the next.

LunarLander's wind and turbulence follow ``tanh(sin(0.02 i) + sin(0.01 pi i))``
of a step index ``i`` that grows by one at every step the lander is in the
air. Version 2 drew the two indices once, when the env was built, so each
episode met the wind where the previous one had left it; version 3 draws them
afresh at every reset (Gymnasium issue 954), so that consecutive episodes are
independent. Diallo & Chupik ran version 2.

``CarriedWindLunarLander`` is version 3 with version 2's rule: the indices
drawn at the first reset (from the env's own seeded generator, where version 2
used numpy's global one, so a run stays reproducible) are then carried over
from episode to episode. Everything else is version 3's. Registered as
``LunarLanderCarriedWind-v3`` (wind on by default) when ``agents`` is imported,
so a space selects it with ``env: {id: LunarLanderCarriedWind-v3}``.
"""

from __future__ import annotations

from typing import Any

from gymnasium.envs.box2d.lunar_lander import LunarLander

ENV_ID = "LunarLanderCarriedWind-v3"


class CarriedWindLunarLander(LunarLander):
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        carried = getattr(self, "wind_idx", None), getattr(self, "torque_idx", None)
        observation, info = super().reset(seed=seed, options=options)
        if self.enable_wind and None not in carried:
            self.wind_idx, self.torque_idx = carried
        return observation, info
