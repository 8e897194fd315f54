"""Exploration schedules and the replay ring."""

from __future__ import annotations

import numpy as np
import pytest

from agents.replay import Generators, ReplayRing
from agents.schedules import EpsilonSchedule


def test_exponential_decays_per_episode_and_stops_at_the_floor():
    schedule = EpsilonSchedule("exponential", start=1.0, minimum=0.01, decay=0.995, decay_steps=1)
    assert schedule.value(0, 0) == 1.0
    assert schedule.value(1, 999) == pytest.approx(0.995)  # steps do not matter
    assert schedule.value(100, 0) == pytest.approx(0.995**100)
    assert schedule.value(918, 0) == pytest.approx(0.995**918)  # 0.01004, just above 0.01
    assert schedule.value(919, 0) == 0.01 and schedule.value(5000, 0) == 0.01


def test_linear_reaches_the_minimum_after_decay_steps_and_stays():
    schedule = EpsilonSchedule("linear", start=1.0, minimum=0.1, decay=1.0, decay_steps=1000)
    assert schedule.value(0, 0) == 1.0
    assert schedule.value(7, 500) == pytest.approx(0.55)  # episodes do not matter
    assert schedule.value(0, 1000) == pytest.approx(0.1)
    assert schedule.value(0, 10**6) == pytest.approx(0.1)


def _add(ring: ReplayRing, agents: list[int], value: float) -> None:
    n = len(agents)
    obs = np.full((n, 2), value, dtype=np.float32)
    ring.add(np.array(agents), obs, np.full(n, int(value)), np.full(n, value), obs + 1, np.zeros(n))


def test_ring_wraps_around_overwriting_the_oldest():
    ring = ReplayRing([3], obs_dim=2)
    for value in range(5):
        _add(ring, [0], float(value))
    assert ring.size[0] == 3 and ring.member(0).position == 2
    # rows 0 and 1 were overwritten by transitions 3 and 4; row 2 still holds 2
    assert ring.member(0).column("rewards").tolist() == [3.0, 4.0, 2.0]
    assert ring.member(0).column("next_obs")[:, 0].tolist() == [4.0, 5.0, 3.0]
    assert ring.member(0).column("actions").tolist() == [3.0, 4.0, 2.0]


def test_members_keep_their_own_capacity_and_join_and_leave():
    ring = ReplayRing([2, 4], obs_dim=2)
    for value in range(5):
        _add(ring, [0, 1], float(value))
    assert ring.size.tolist() == [2, 4]
    assert sorted(ring.member(0).column("rewards").tolist()) == [3.0, 4.0]
    assert sorted(ring.member(1).column("rewards").tolist()) == [1.0, 2.0, 3.0, 4.0]
    ring.join(5, 3)  # a late member: ids need not be contiguous
    _add(ring, [1, 5], 9.0)
    assert ring.size.tolist() == [2, 4, 0, 0, 0, 1]
    ring.leave(0)
    assert ring.size[0] == 0 and 0 not in ring.rings
    assert sorted(ring.member(1).column("rewards").tolist()) == [2.0, 3.0, 4.0, 9.0]


def test_sampling_draws_only_stored_transitions_with_each_agents_generator():
    ring = ReplayRing([100, 100], obs_dim=2)
    for value in range(10):
        _add(ring, [0], float(value))  # agent 0 holds 10, agent 1 holds 3
    for value in range(3):
        _add(ring, [1], float(100 + value))
    rngs = [np.random.default_rng(0), np.random.default_rng(1)]
    batch = ring.sample(np.array([0, 1]), 64, Generators.of(rngs))
    assert batch.obs.shape == (2, 64, 2) and batch.actions.shape == (2, 64)
    assert set(batch.rewards[0].tolist()) <= set(map(float, range(10)))
    assert set(batch.rewards[1].tolist()) <= {100.0, 101.0, 102.0}
    # rows stay aligned: next_obs is obs + 1 in every sampled transition
    assert np.array_equal(batch.next_obs, batch.obs + 1)
    # sampling agent 0 alone leaves agent 1's generator where it was
    untouched = np.random.default_rng(1)
    untouched.integers(0, 3, size=64)
    ring.sample(np.array([0]), 64, Generators.of(rngs))
    assert rngs[1].integers(1 << 30) == untouched.integers(1 << 30)


@pytest.mark.parametrize("stored", [1, 2, 7, 300])
def test_a_sample_is_numpys_take_of_the_generators_own_integers(stored):
    # The compiled sample draws what rng.integers(0, size, size=B) draws, from the
    # Generator's own state: a twin generator doing it in numpy, with Python draws
    # of 32-bit words in between (which share the bit generator's half-word
    # buffer), stays in step; a ring of one row draws nothing.
    ring = ReplayRing([300, 300], obs_dim=2)
    for value in range(stored):
        _add(ring, [0, 1], float(value))
    rows = ring.member(1).rows[:stored]
    rngs, twin = [np.random.default_rng(5), np.random.default_rng(6)], np.random.default_rng(6)
    for draw in range(20):
        batch = ring.sample(np.array([1]), 33, Generators.of(rngs))
        expected = np.take(rows, twin.integers(0, stored, size=33), axis=0)
        assert batch.rows[0].tobytes() == expected.tobytes(), f"draw {draw}"
        assert rngs[1].integers(1 << 20) == twin.integers(1 << 20)
    assert rngs[1].bit_generator.state == twin.bit_generator.state
    assert rngs[0].bit_generator.state == np.random.default_rng(5).bit_generator.state


def test_sampling_an_empty_ring_is_an_error():
    ring = ReplayRing([5], obs_dim=1)
    with pytest.raises(ValueError, match="empty replay buffer"):
        ring.sample(np.array([0]), 4, Generators.of([np.random.default_rng(0)]))


def test_the_compiled_replay_passes_refuse_what_they_would_read_out_of_bounds():
    # add_rows and sample_rows index without bounds checks: the Python side refuses
    # inputs of the wrong shape and agents the generator table does not cover.
    ring = ReplayRing([4, 4], obs_dim=2)
    with pytest.raises(ValueError, match=r"expected an array of shape \(2, 2\), got \(1, 2\)"):
        ring.add(np.array([0, 1]), np.zeros((1, 2)), np.zeros(2), np.zeros(2), np.zeros((2, 2)),
                 np.zeros(2))  # fmt: skip
    assert ring.size.tolist() == [0, 0]  # nothing stored
    _add(ring, [0, 1], 1.0)
    with pytest.raises(ValueError, match="not all in the 1 generators given"):
        ring.sample(np.array([0, 1]), 4, Generators.of([np.random.default_rng(0)]))


def test_a_replay_ring_refuses_to_be_copied_with_its_addresses():
    # A copy would draw into the original's rings through the addresses it holds.
    import copy
    import pickle

    ring = ReplayRing([4], obs_dim=2)
    for attempt in (copy.deepcopy, copy.copy, pickle.dumps):
        with pytest.raises(TypeError, match="cannot be pickled or copied"):
            attempt(ring)
