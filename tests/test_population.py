"""Population training: K agents at once, each exactly as if it trained alone."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from agents import Budget, EnvSpec, make_config
from agents.base import Checkpoints
from agents.dqn import DQNLearner, train, train_population
from agents.population import CheckpointGroup, Population

ENV = EnvSpec("LunarLander-v3")
BUDGET = Budget(max_steps=1500)


def tiny(**values):
    base = {"learning_starts": 200, "buffer_size": 2000, "hidden_size": 32, "batch_size": 32}
    return make_config("dqn", {**base, **values})


def same_run(a, b) -> bool:
    return (
        np.array_equal(a.scores, b.scores)
        and np.array_equal(a.losses, b.losses, equal_nan=True)
        and all(torch.equal(a.weights[k], b.weights[k]) for k in a.weights)
    )


def test_an_agent_trains_the_same_alone_and_beside_any_neighbours():
    agent = tiny(lr=1e-3, gamma=0.99)
    alone = train(agent, ENV, seed=5, budget=BUDGET)
    # B shares A's group (same shapes, other lr and gamma); C has its own group;
    # D is a Double DQN with Huber loss in A's group; E is in A's group but starts
    # learning later and updates its target every 3 steps, so for a while A
    # learns without it and the group steps only some of its agents.
    beside_b = train_population([agent, tiny(lr=5e-4, gamma=0.9)], [5, 6], ENV, BUDGET)[0]
    beside_c = train_population([tiny(hidden_size=64), agent], [7, 5], ENV, BUDGET)[1]
    beside_d = train_population([agent, tiny(double=True, loss="huber")], [5, 8], ENV, BUDGET)[0]
    late = tiny(learning_starts=300, target_update_interval=3)
    beside_e = train_population([agent, late], [5, 9], ENV, BUDGET)[0]
    assert same_run(alone, beside_b)
    assert same_run(alone, beside_c)
    assert same_run(alone, beside_d)
    assert same_run(alone, beside_e)
    assert not np.array_equal(alone.scores, train(agent, ENV, seed=6, budget=BUDGET).scores)


class PruneAfter:
    """A reporter that asks for a stop after ``episodes`` episodes."""

    def __init__(self, episodes: int) -> None:
        self.episodes, self.seen = episodes, 0

    def report(self, value: float, episodes: int, steps: int) -> None:
        self.seen = episodes

    def should_stop(self) -> bool:
        return self.seen >= self.episodes


def test_an_agent_that_stops_early_leaves_and_the_rest_go_on():
    a, b, c = tiny(lr=1e-3), tiny(lr=5e-4), tiny(lr=1e-4)
    finished = []
    results = train_population(
        [a, b, c],
        [1, 2, 3],
        ENV,
        BUDGET,
        reporters=[PruneAfter(2), None, PruneAfter(4)],
        on_finish=lambda k, r: finished.append(k),
    )
    assert [r.stop_reason for r in results] == ["pruned", "max_steps", "pruned"]
    assert results[0].episodes == 2 and results[2].episodes == 4
    assert finished == [0, 2, 1]  # each reported the moment it stopped
    assert same_run(results[1], train(b, ENV, seed=2, budget=BUDGET))


def test_diverging_agent_is_stopped_and_its_neighbour_is_not():
    # Adam moves each weight by about lr a step whatever the gradient, so 1e8
    # overflows the Q-values within two steps. (At 1e4 the squared gradients
    # overflow first, the update stalls and the losses stay finite near 1e28.)
    exploding = tiny(lr=1e8, gamma=1.0, learning_starts=64, train_every=1)
    calm = tiny(lr=1e-3)
    results = train_population([exploding, calm], [1, 2], ENV, Budget(max_steps=3000))
    assert results[0].stop_reason == "diverged" and results[0].steps < 3000
    assert results[1].stop_reason == "max_steps"
    assert same_run(results[1], train(calm, ENV, seed=2, budget=Budget(max_steps=3000)))


@pytest.mark.parametrize("double", [False, True])
def test_population_results_come_back_in_agent_order(double):
    configs = [tiny(lr=lr, double=double) for lr in (1e-3, 5e-4, 1e-4)]
    results = train_population(configs, [1, 2, 3], ENV, Budget(max_steps=400))
    solo = [
        train(c, ENV, seed=s, budget=Budget(max_steps=400))
        for c, s in zip(configs, [1, 2, 3], strict=True)
    ]
    assert all(same_run(r, s) for r, s in zip(results, solo, strict=True))


def test_an_agent_admitted_mid_run_trains_bitwise_as_alone_while_a_neighbour_leaves():
    subject = tiny(lr=1e-3, gamma=0.99)
    alone = train(subject, ENV, seed=5, budget=BUDGET)
    population = Population(DQNLearner(ENV), ENV)
    # Two agents train for 700 ticks: one in the subject's group, one in a group
    # of its own. The first leaves while the subject trains (its budget is
    # 1000 steps); a third joins the subject's group later still.
    early = population.admit(tiny(lr=5e-4), 1, Budget(max_steps=1000))
    population.admit(tiny(hidden_size=64), 2, BUDGET)
    for _ in range(700):
        population.step()
    assert population.steps[early] == 700
    member = population.admit(subject, 5, BUDGET)
    for _ in range(400):
        population.step()
    assert early not in population.steps and population.steps[member] == 400
    population.admit(tiny(lr=1e-4, double=True), 3, BUDGET)
    results = population.run()
    assert results[early].steps == 1000
    assert results[member].stop_reason == "max_steps"
    assert same_run(results[member], alone)


def feed(learner, streams, ticks):
    """Drive a learner with made-up transitions, each member's from its own
    generator (``streams``: member -> generator); the actions are its own."""
    members = np.array(sorted(streams))
    for _ in range(ticks):
        draws = [(g.normal(size=8), g.normal(), g.random() < 0.02, g.normal(size=8))
                 for g in (streams[k] for k in members)]  # fmt: skip
        obs, rewards, terminated, next_obs = (np.array(column, dtype=np.float32)
                                              for column in zip(*draws, strict=True))  # fmt: skip
        actions = learner.act(members, obs)
        learner.observe(members, obs, actions, rewards, next_obs, terminated)
        for row, k in enumerate(members):
            if terminated[row]:
                learner.end_episode(int(k))


def test_an_exported_member_goes_on_bit_for_bit_in_another_population():
    config = tiny(lr=1e-3, double=True, train_every=1, target_update_interval=7)
    whole = DQNLearner(ENV)
    whole.admit(0, config, 11)
    feed(whole, {0: np.random.default_rng(0)}, 900)
    stream = np.random.default_rng(0)
    first = DQNLearner(ENV)
    first.admit(0, config, 11)
    feed(first, {0: stream}, 500)
    state = first.export_member(0)
    first.release(np.array([0]))  # the copy owns everything it needs
    second = DQNLearner(ENV)
    second.admit(3, tiny(lr=5e-4), 12)  # a neighbour in its group, already training
    neighbour = np.random.default_rng(1)
    feed(second, {3: neighbour}, 50)
    second.import_member(4, state)
    feed(second, {3: neighbour, 4: stream}, 400)  # the rest of the imported one's stream
    assert all(
        torch.equal(a, b)
        for a, b in zip(whole.weights(0).values(), second.weights(4).values(), strict=True)
    )
    ours, theirs = whole.export_member(0), second.export_member(4)
    assert torch.equal(ours.nets.target, theirs.nets.target)
    assert torch.equal(ours.nets.exp_avg_sq, theirs.nets.exp_avg_sq)
    assert ours.nets.adam_steps == theirs.nets.adam_steps == 900 - 199
    assert (ours.steps, ours.episodes, ours.epsilon) == (theirs.steps, theirs.episodes,
                                                         theirs.epsilon)  # fmt: skip
    assert np.array_equal(ours.ring.rows, theirs.ring.rows)


class Judge:
    """A group's reporter: records each checkpoint it is asked about, stops at ``at``."""

    def __init__(self, at: int) -> None:
        self.at, self.asked = at, []

    def report(self, value: float, episodes: int, steps: int) -> None:
        pass

    def should_stop(self) -> bool:
        return False

    def checkpoint(self, steps: int, score: float) -> bool:
        self.asked.append((steps, score))
        return steps >= self.at


def test_a_group_is_judged_once_a_checkpoint_on_its_score_and_stops_together():
    """One trial's seeds (``CheckpointGroup``): evaluated each, the group's reporter
    asked once with their score, and stopped all at once; their own reporters are
    never asked, and a member outside the group trains on."""
    judge = Judge(at=600)
    group = CheckpointGroup(judge, score=lambda scores: float(np.median(scores)))
    own = [Judge(at=0) for _ in range(3)]
    plan = Checkpoints((300, 600, 900), episodes=1, seed=3)
    population = Population(DQNLearner(ENV), ENV)
    members = [population.admit(tiny(), seed, BUDGET, own[i], plan, group=group)
               for i, seed in enumerate((1, 2, 3))]  # fmt: skip
    outsider = population.admit(tiny(), 4, BUDGET, Judge(at=10**6), plan)
    results = population.run()
    assert [steps for steps, _ in judge.asked] == [300, 600]
    for steps, score in judge.asked:
        values = [dict(results[m].checkpoints)[steps] for m in members]
        assert score == float(np.median(values))
    assert all(results[m].stop_reason == "pruned" and results[m].steps == 600 for m in members)
    assert all(not o.asked for o in own)
    assert results[outsider].steps == 1500 and results[outsider].stop_reason == "max_steps"
