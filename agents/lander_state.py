"""Saving and restoring the simulator state of a Gymnasium LunarLander.

Tree search must return to a state many times. A ``LanderSnapshot`` holds
everything LunarLander's ``step`` reads: the terrain, the lander's and both
legs' position, angle, velocities and awake flags, the legs' ground-contact
flags, ``game_over``, the reward shaping's previous value, the wind and
turbulence indices, the env's random generator (engine dispersion draws from
it) and the time limit's step counter.

Box2D also keeps state that cannot be read back: contacts persist between
steps (their order decides the order the solver visits them), bodies carry a
sleep timer, and with warm starting each solve starts from the last one's
impulses. Setting positions and velocities in a used world therefore does
not give one reproducible state. ``restore`` instead rebuilds the world from
scratch (LunarLander's own ``reset``), with warm starting off, then puts the
terrain and the saved state in: every restore of a snapshot is the same
fresh world, so replaying the same actions gives the same observations and
rewards exactly, in flight and on the ground (``tests/test_mcts.py``). The
restored world is a model of the real one, not a copy: without warm starting
and contact history it drifts from it slowly (about 1e-5 in the observation
per step in flight).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
from Box2D.b2 import edgeShape

BodyState = tuple[tuple[float, float], float, tuple[float, float], float, bool]
Point = tuple[float, float]


@dataclass(frozen=True)
class LanderSnapshot:
    terrain: tuple[Point, ...]  # the moon's surface points, left to right
    width: float  # the moon's bottom edge
    bodies: tuple[BodyState, ...]  # lander, left leg, right leg
    contacts: tuple[bool, bool]
    game_over: bool
    prev_shaping: float | None
    wind: tuple[int, int] | None  # (wind_idx, torque_idx) when wind is on
    rng_state: dict[str, Any]
    elapsed_steps: int | None


def _lander(env: gym.Env) -> Any:
    return env.unwrapped


def _time_limit(env: gym.Env) -> gym.wrappers.TimeLimit | None:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, gym.wrappers.TimeLimit):
            return env
        env = env.env
    return None


def _body_state(body: Any) -> BodyState:
    return (
        (body.position.x, body.position.y),
        body.angle,
        (body.linearVelocity.x, body.linearVelocity.y),
        body.angularVelocity,
        body.awake,
    )


def snapshot(env: gym.Env) -> LanderSnapshot:
    """Everything needed to put any LunarLander env in ``env``'s current state."""
    lander = _lander(env)
    polys = lander.sky_polys
    limit = _time_limit(env)
    return LanderSnapshot(
        terrain=(*(tuple(p[0]) for p in polys), tuple(polys[-1][1])),
        width=lander.moon.fixtures[0].shape.vertices[1][0],
        bodies=tuple(_body_state(b) for b in (lander.lander, *lander.legs)),
        contacts=(lander.legs[0].ground_contact, lander.legs[1].ground_contact),
        game_over=lander.game_over,
        prev_shaping=lander.prev_shaping,
        wind=(lander.wind_idx, lander.torque_idx) if lander.enable_wind else None,
        rng_state=lander.np_random.bit_generator.state,
        elapsed_steps=None if limit is None else limit._elapsed_steps,
    )


def restore(env: gym.Env, state: LanderSnapshot) -> None:
    """Put ``env`` (a LunarLander with the same kwargs) in ``state``, in a fresh world."""
    env.reset()
    lander = _lander(env)
    world = lander.world
    world.warmStarting = False
    world.ClearForces()  # reset() pushed the lander with a random force
    world.DestroyBody(lander.moon)
    lander.moon = world.CreateStaticBody(shapes=edgeShape(vertices=[(0, 0), (state.width, 0)]))
    for p1, p2 in zip(state.terrain[:-1], state.terrain[1:], strict=True):
        lander.moon.CreateEdgeFixture(vertices=[p1, p2], density=0, friction=0.1)
    height = lander.sky_polys[0][2][1]
    lander.sky_polys = [
        [p1, p2, (p2[0], height), (p1[0], height)]
        for p1, p2 in zip(state.terrain[:-1], state.terrain[1:], strict=True)
    ]
    for body, (position, angle, velocity, spin, awake) in zip(
        (lander.lander, *lander.legs), state.bodies, strict=True
    ):  # fmt: skip
        body.transform = (position, angle)
        body.linearVelocity = velocity
        body.angularVelocity = spin
        body.awake = awake
    lander.legs[0].ground_contact, lander.legs[1].ground_contact = state.contacts
    lander.game_over = state.game_over
    lander.prev_shaping = state.prev_shaping
    if state.wind is not None:
        lander.wind_idx, lander.torque_idx = state.wind
    lander.np_random.bit_generator.state = state.rng_state
    limit = _time_limit(env)
    if limit is not None and state.elapsed_steps is not None:
        limit._elapsed_steps = state.elapsed_steps
