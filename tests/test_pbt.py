"""Population-based training: exploit, explore, lineage, checkpoints and resume."""

from __future__ import annotations

import io
import json
import os
import signal

import numpy as np
import pandas as pd
import pytest
import torch

from agents import Budget, EnvSpec, make_config
from agents.dqn import DQNLearner
from agents.pbt import (
    Mutable,
    PBTCheckpoint,
    PBTPlan,
    member_schedule,
    pairs,
    replay_schedule,  # fmt: skip
    schedule_changes,
    train_pbt,
)
from agents.population import Population
from sweeper import api
from tests.test_faults import busy_worker, start, wait_for
from tests.test_ux import check_png

ENV = EnvSpec("LunarLander-v3")
LRS = (1e-4, 5e-4, 1e-3, 5e-3)
MUTABLES = (Mutable("lr", choices=LRS), Mutable("gamma", low=0.9, high=0.999),
            Mutable("batch_size", choices=(16, 32)))  # fmt: skip


def tiny(**values):
    base = {"learning_starts": 100, "buffer_size": 2000, "hidden_size": 16, "batch_size": 16}
    return make_config("dqn", {**base, **values})


def population(seeds=(1, 2, 3, 4)):
    return [tiny(lr=LRS[k % 4], gamma=0.95 + 0.01 * k) for k in range(len(seeds))], list(seeds)


def plan(seed: int = 3, **changes) -> PBTPlan:
    return PBTPlan(**{"interval": 400, "mutables": MUTABLES, "eval_episodes": 2, "seed": seed,
                      **changes})  # fmt: skip


def run(seed: int = 3, **kwargs):
    configs, seeds = population()
    return train_pbt(DQNLearner(ENV), configs, seeds, ENV, Budget(max_steps=1600), plan(seed),
                     **kwargs)  # fmt: skip


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def same_results(a, b) -> bool:
    return all(np.array_equal(x.scores, y.scores) and same_weights(x.weights, y.weights)
               for x, y in zip(a.results, b.results, strict=True))  # fmt: skip


def test_exploit_copies_a_members_whole_state_and_the_two_then_act_and_learn_alike():
    learner = DQNLearner(ENV)
    engine = Population(learner, ENV)
    for config, seed in ((tiny(lr=1e-3), 1), (tiny(lr=5e-4, gamma=0.9), 2)):
        engine.admit(config, seed, Budget(max_steps=10_000))
    for _ in range(600):
        engine.step()
    learner.inherit(1, 0, {}, "copy")
    source, copy = learner.export_member(0), learner.export_member(1)
    assert copy.config == source.config  # lr and gamma came with the state
    for name in ("params", "target", "exp_avg", "exp_avg_sq"):
        assert torch.equal(getattr(copy.nets, name), getattr(source.nets, name))
    assert copy.nets.adam_steps == source.nets.adam_steps > 0
    assert np.array_equal(copy.ring.rows, source.ring.rows) and copy.ring.size == 600
    for name in ("epsilon", "steps", "episodes", "loss_sum", "loss_count"):
        assert getattr(copy, name) == getattr(source, name)
    assert copy.rng != source.rng  # its own generator: it does not draw as its source does
    # Given the same draws and the same transitions, the two act and learn bitwise alike.
    learner.rngs[1].bit_generator.state = learner.rngs[0].bit_generator.state
    env = ENV.make()
    obs = env.reset(seed=9)[0]
    members = np.array([0, 1])
    for _ in range(300):
        actions = learner.act(members, np.stack([obs, obs]))
        assert actions[0] == actions[1]
        next_obs, reward, terminated, truncated, _ = env.step(int(actions[0]))
        learner.observe(members, np.stack([obs, obs]), actions, np.float32([reward] * 2),
                        np.stack([next_obs, next_obs]), np.float32([terminated] * 2))  # fmt: skip
        obs = env.reset()[0] if terminated or truncated else next_obs
    assert same_weights(learner.weights(0), learner.weights(1))
    assert learner.export_member(1).nets.adam_steps > source.nets.adam_steps


def test_keep_replay_takes_the_networks_and_keeps_the_members_own_memory():
    learner = DQNLearner(ENV)
    engine = Population(learner, ENV)
    for config, seed in ((tiny(lr=1e-3), 1), (tiny(lr=5e-4), 2)):
        engine.admit(config, seed, Budget(max_steps=10_000))
    for _ in range(300):
        engine.step()
    own = learner.export_member(1).ring
    learner.inherit(1, 0, {"lr": 5e-3}, "keep")
    after = learner.export_member(1)
    assert np.array_equal(after.ring.rows, own.rows) and after.ring.size == own.size == 300
    assert torch.equal(after.nets.params, learner.export_member(0).nets.params)
    assert after.config.lr == 5e-3 and learner.configs[0].lr == 1e-3


def test_a_member_never_takes_weights_of_another_shape():
    learner = DQNLearner(ENV)
    engine = Population(learner, ENV)
    engine.admit(tiny(hidden_size=16), 1, Budget(max_steps=100))
    engine.admit(tiny(hidden_size=32), 2, Budget(max_steps=100))
    with pytest.raises(ValueError, match="cannot take weights of shape"):
        learner.inherit(1, 0, {})
    with pytest.raises(ValueError, match="buffer_size cannot change"):
        learner.inherit(1, 0, {"buffer_size": 500})
    # truncation selection pairs members of one shape only
    scores = {0: 1.0, 1: 2.0, 2: 3.0, 3: 4.0, 4: 5.0, 5: 6.0}
    shapes = {0: "a", 1: "b", 2: "a", 3: "b", 4: "a", 5: "b"}
    chosen = pairs(scores, shapes, 0.34, np.random.default_rng(0))
    assert sorted(chosen) == [(0, 4), (1, 5)]


def test_the_lineage_records_what_each_member_trains_with_carried_hyperparameters_included():
    configs, seeds = population()  # four gammas, never mutated here: carried with a copy
    learner = DQNLearner(ENV)
    checked = []

    def on_round(checkpoint):  # the record against what the learner trains with
        for k, params in enumerate(checkpoint.params):
            assert params == {"lr": learner.configs[k].lr, "gamma": learner.configs[k].gamma}
        checked.append(checkpoint.round)

    only_lr = plan(mutables=(Mutable("lr", choices=LRS),), carried=("gamma",))
    result = train_pbt(learner, configs, seeds, ENV, Budget(max_steps=1600), only_lr,
                       on_round=on_round)  # fmt: skip
    assert checked == [1, 2, 3]
    at = {(e["steps"], e["member"]): e for e in result.lineage}
    copies = [e for e in result.lineage if e["copied"] is not None]
    assert copies
    for e in copies:  # before this round's copies, the source trained with its last params
        source = max(s for (s, m) in at if m == e["copied"] and s < e["steps"])
        assert e["params"]["gamma"] == at[source, e["copied"]]["params"]["gamma"]


def test_mutation_stays_inside_the_space():
    ranges = (Mutable("lr", choices=LRS), Mutable("gamma", low=0.9, high=0.999),
              Mutable("lr_log", low=1e-5, high=1e-2, log=True),
              Mutable("width", low=8, high=40, integer=True),
              Mutable("batch", low=32, high=250, integer=True, step=32))  # fmt: skip
    explorer = PBTPlan(interval=1, mutables=ranges)
    neighbour = PBTPlan(interval=1, mutables=ranges[:1], resample_probability=0.0)
    rng = np.random.default_rng(0)
    params = {"lr": 1e-3, "gamma": 0.99, "lr_log": 1e-3, "width": 16, "batch": 64}
    moved = set()
    for _ in range(3000):
        params = explorer.explore(params, rng)
        assert params["lr"] in LRS
        assert 0.9 <= params["gamma"] <= 0.999 and 1e-5 <= params["lr_log"] <= 1e-2
        assert isinstance(params["width"], int) and 8 <= params["width"] <= 40
        assert params["batch"] in range(32, 251, 32)  # on its grid, never above high
        step = neighbour.explore(params, rng)["lr"]
        moved.add(abs(LRS.index(step) - LRS.index(params["lr"])))
    assert moved == {1}  # without resampling a choice moves to a neighbour, never further
    small = Mutable("train_every", low=1, high=8, integer=True)
    assert {small.perturb(2, (0.8,), rng), small.perturb(2, (1.2,), rng)} == {1, 3}
    assert small.perturb(1, (0.8,), rng) == 1  # at its bound
    assert params["gamma"] in (0.9, 0.999) or 0.9 < params["gamma"] < 0.999


def test_the_same_seed_gives_the_same_lineage_and_scores():
    first, again, other = run(), run(), run(seed=4)
    assert first.lineage == again.lineage and same_results(first, again)
    assert other.lineage != first.lineage  # the plan's seed drives whom to copy and how
    rounds = {entry["steps"] for entry in first.lineage}
    assert rounds == {0, 400, 800, 1200}
    copies = [e for e in first.lineage if e["copied"] is not None]
    assert len(copies) == 3  # one of four members (quantile 0.25) at each of three rounds
    for entry in copies:
        assert entry["params"]["lr"] in LRS and entry["copied"] != entry["member"]
    assert [r.steps for r in first.results] == [1600] * 4


def test_a_member_that_never_copied_replays_bit_for_bit_alone_from_its_schedule():
    """The replay cuts episodes and resets envs at the rounds exactly as the population
    did: a member whose state is its own all along, replayed on its own seed with
    no population around it, trains the same run."""
    first = run()
    budget = Budget(max_steps=1600)
    configs, seeds = population()
    never = [k for k in range(4) if member_schedule(first.lineage, 4, k) == (
        k, [first.lineage[0 * 4 + k]["params"]] * 4)]  # fmt: skip
    assert never  # three copies in three rounds: at least one member kept its own state
    for k in never:
        engine = Population(DQNLearner(ENV), ENV)
        engine.admit(configs[k], seeds[k], budget, schedule=replay_schedule([], 400, budget,
                                                                            seeds[k]))  # fmt: skip
        replayed = engine.run()[0]
        assert np.array_equal(replayed.scores, first.results[k].scores)
        assert same_weights(replayed.weights, first.results[k].weights)


def test_a_replayed_schedule_trains_with_each_rounds_hyperparameters_from_its_step_on():
    first = run()
    budget = Budget(max_steps=1600)
    configs, _ = population()
    copied = {e["member"] for e in first.lineage if e["copied"] is not None}
    for k in copied:
        who, params = member_schedule(first.lineage, 4, k)
        assert params[-1] == first.lineage[3 * 4 + k]["params"]  # where it ended
        changes = schedule_changes(params)
        assert changes and all(r in (1, 2, 3) for r, _ in changes)
        learner = DQNLearner(ENV)
        engine = Population(learner, ENV)
        engine.admit(configs[who], 99, budget,
                     schedule=replay_schedule(changes, 400, budget, 99))  # fmt: skip
        while engine.running:
            engine.step()
            steps = engine.steps.get(0)
            if steps is None:
                break
            now = {name: getattr(learner.configs[0], name) for name in params[0]}
            assert now == params[min(steps // 400, 3)], (k, steps)


def test_a_schedule_outside_the_budgets_rounds_is_refused():
    with pytest.raises(ValueError, match=r"rounds must be in 1\.\.3"):
        replay_schedule([(4, {"lr": 1e-3})], 400, Budget(max_steps=1600), 0)


class Kill(Exception):
    pass


class KillAfter:
    """A member reporter that raises (as a killed worker stops) at its ``episodes``-th
    episode end."""

    def __init__(self, episodes: int) -> None:
        self.episodes = episodes
        self.seen = 0

    def report(self, value: float, episodes: int, steps: int) -> None:
        self.seen = episodes

    def should_stop(self) -> bool:
        if self.seen >= self.episodes:
            raise Kill
        return False


def test_a_population_resumed_from_its_last_round_ends_as_the_uninterrupted_one():
    whole = run()
    saved: list[bytes] = []

    def keep(checkpoint: PBTCheckpoint) -> None:  # through bytes, as the sweeper writes it
        buffer = io.BytesIO()
        torch.save(checkpoint.to_plain(), buffer)
        saved.append(buffer.getvalue())

    # Member 0 has ended about 12 episodes by round 2 (800 steps); stop between rounds.
    killer = KillAfter(len(whole.results[0].scores) * 2 // 3)
    with pytest.raises(Kill):
        run(reporters=[killer, None, None, None], on_round=keep)
    assert 1 <= len(saved) < 3
    plain = torch.load(io.BytesIO(saved[-1]), weights_only=True)
    resumed = run(resume=PBTCheckpoint.from_plain(plain))
    assert resumed.lineage == whole.lineage and same_results(resumed, whole)


PBT_SPACE = """\
agent: dqn
sampler: pbt
trials: 1
seed: 3
budget: {max_steps: 8000}
eval_episodes: 3
fixed: {learning_starts: 100, buffer_size: 2000, hidden_size: 16}
params:
  lr: [0.0001, 0.0005, 0.001, 0.005]
  gamma: {low: 0.9, high: 0.999}
  batch_size: [16, 32]
pbt:
  population: 4
  interval: 500
  eval_episodes: 2
leaderboard: {top: 0}
"""


def member_files(folder):
    trial = next(folder.glob("trials/*"))
    lineage = json.loads((trial / "lineage.json").read_text())
    scores = [np.load(trial / "members" / str(k) / "scores.npy") for k in range(4)]
    return lineage, scores, json.loads((trial / "result.json").read_text())


def test_gamma_is_mutated_only_when_named():
    import yaml

    from sweeper.space import parse_space

    def mutated(**pbt):
        data = {**yaml.safe_load(PBT_SPACE), "pbt": {"interval": 500, **pbt}}
        space = parse_space(data, source="pbt.yaml", default_name="pbt")
        return [m.name for m in space.pbt.plan.mutables]

    assert mutated() == ["lr", "batch_size"]  # gamma is kept: copied, never moved
    assert mutated(mutate=["gamma", "lr"]) == ["gamma", "lr"]


def test_a_killed_pbt_worker_is_retried_from_the_last_round_with_the_same_lineage(
    write_space, results
):
    path = write_space(PBT_SPACE, name="pbt_kill")
    whole = write_space(PBT_SPACE, name="pbt_whole")
    from sweeper.cli import main

    assert main(["run", str(whole), "--results", str(results), "--workers", "1"]) == 0
    folder = results / "pbt_kill"
    process = start(path, results)
    checkpoint = folder / "populations" / "0.pt"

    def holder() -> int | None:
        return busy_worker(folder, "pbt_kill", process.pid) if checkpoint.exists() else None

    wait_for(lambda: holder() is not None, process)
    os.kill(holder(), signal.SIGKILL)  # past its first round, mid-interval
    out, _ = process.communicate(timeout=300)
    assert process.returncode == 0, out
    assert "died (exit code -9)" in out and "goes on from round" in out, out
    assert not checkpoint.exists()  # the finished trial's files say it all
    lineage, scores, result = member_files(folder)
    lineage_whole, scores_whole, result_whole = member_files(results / "pbt_whole")
    assert lineage == lineage_whole
    assert all(np.array_equal(a, b) for a, b in zip(scores, scores_whole, strict=True))
    assert result["best_member"] == result_whole["best_member"]
    assert result["objective"] == result_whole["objective"]


def test_a_pbt_sweep_writes_every_member_and_reports_the_best_members_schedule(
    write_space, results, capsys
):
    from sweeper.cli import main

    space = PBT_SPACE.replace("max_steps: 8000", "max_steps: 1500")
    path = write_space(space.replace("top: 0", "top: 2, seeds: 2"), name="pbt")
    assert main(["run", str(path), "--results", str(results), "--workers", "1"]) == 0
    lineage, scores, result = member_files(results / "pbt")
    best = result["best_member"]
    assert result["objective"] == max(m["eval_mean"] for m in result["members"])
    assert result["members"][best]["eval_mean"] == result["objective"]
    assert len(lineage) == 4 * 3 and all(len(s) > 0 for s in scores)
    out = capsys.readouterr().out
    assert f"best member {best}'s schedule" in out
    check_png(results / "pbt" / "plots" / "lineage.png")
    frame = api.open_sweep("pbt", results).lineage(0)
    assert len(frame) == len(lineage) and {"steps", "member", "score", "copied", "lr"} <= set(frame)
    assert frame.loc[frame["copied"] >= 0, "steps"].min() == 500  # copies only at rounds
    trial = next((results / "pbt").glob("trials/*"))
    for k in range(4):  # each member's config is what it trained with last, carried gamma too
        config = json.loads((trial / "members" / str(k) / "config.json").read_text())["config"]
        last = [e for e in lineage if e["member"] == k][-1]["params"]
        assert {name: config[name] for name in last} == last and "gamma" in last
    assert main(["replay", "pbt", "--trial", "0", "--member", "2", "--episodes", "1",
                 "--results", str(results)]) == 0  # fmt: skip
    # the leaderboard replays the two best members' schedules, each on two fresh seeds
    assert "PBT members' schedules, each replayed from scratch with 2 fresh seeds" in out
    board = pd.read_csv(results / "pbt" / "leaderboard.csv")
    best_two = sorted(result["members"], key=lambda m: (-m["objective"], m["member"]))[:2]
    assert list(board["Search trial"]) == [m["label"] for m in best_two]
    assert list(board["Search"]) == [m["objective"] for m in best_two]
    assert list(board["Runs"]) == [2, 2]
    for m, row in zip(best_two, board.itertuples(), strict=True):
        assert (row.lr, row.batch_size) == (m["end"]["lr"], m["end"]["batch_size"])
    replays = [json.loads(f.read_text()) for f in (results / "pbt").glob("reruns/*/config.json")]
    assert len(replays) == 4
    member_seeds = {json.loads((trial / "members" / str(k) / "config.json").read_text())["seed"]
                    for k in range(4)}  # fmt: skip
    for replay in replays:
        m = next(m for m in best_two if m["label"] == replay["replays"])
        who, params = member_schedule(lineage, 4, m["member"])
        start = result["members"][who]["start"]  # every searched value of whom it goes back to
        assert {name: replay["config"][name] for name in start} == start
        assert {name: start[name] for name in params[0]} == params[0]
        rounds = replay["schedule"]["rounds"]
        assert [r[0] for r in rounds] == [500, 1000]
        assert [r[2] for r in rounds] == [dict(schedule_changes(params)).get(r, {}) for r in (1, 2)]
        assert replay["seed"] not in member_seeds


@pytest.mark.parametrize("damage", [b"not a checkpoint", b"PK\x03\x04truncated"])
def test_a_damaged_checkpoint_is_set_aside_and_the_population_starts_again(
    damage, write_space, results, capfd
):
    from sweeper.cli import main

    short = PBT_SPACE.replace("max_steps: 8000", "max_steps: 1500")
    clean, hurt = write_space(short, name="clean"), write_space(short, name="hurt")
    assert main(["run", str(clean), "--results", str(results), "--workers", "1"]) == 0
    checkpoint = results / "hurt" / "populations" / "0.pt"  # before the sweep's first run
    checkpoint.parent.mkdir(parents=True)
    checkpoint.write_bytes(damage)
    capfd.readouterr()
    assert main(["run", str(hurt), "--results", str(results), "--workers", "1"]) == 0
    out = capfd.readouterr().out
    assert f"warning: {checkpoint}: not a PBT checkpoint (" in out
    assert "the population starts again from step 0" in out
    assert (checkpoint.parent / "0.pt.damaged").read_bytes() == damage  # kept, not lost
    assert member_files(results / "hurt")[0] == member_files(results / "clean")[0]


@pytest.mark.parametrize("changes, reason", [
    ({"hidden_size": 32}, "changes its network or replay memory at env step 400: hidden_size"),
    ({"buffer_size": 500}, "changes its network or replay memory at env step 400: buffer_size"),
    ({"lr": -1.0}, "lr"),
])  # fmt: skip
def test_a_replay_whose_schedule_the_agent_cannot_take_fails_its_own_trial(tmp_path, changes,
                                                                           reason):  # fmt: skip
    """A schedule read from a damaged study fails its trial at admission, in one
    line, and leaves no files, rather than stop the engine mid-tick."""
    from agents.base import Schedule
    from sweeper.run.trial import TrialFailed, TrialSpec, run_trial

    spec = TrialSpec("dqn", {"learning_starts": 100, "buffer_size": 2000, "hidden_size": 16},
                     ENV, Budget(max_steps=1600), seed=1, eval_seed=2, eval_episodes=1,
                     schedule=Schedule(((400, 5, changes),)))  # fmt: skip
    with pytest.raises(TrialFailed, match=reason):
        run_trial(spec, tmp_path / "trial")
    assert not (tmp_path / "trial").exists()
