"""A PBT population's files: its round checkpoint (``populations/<slot>.pt``)
damaged, another population's, or a symlink, and a damaged ``lineage.json``.

A checkpoint the population cannot go on from is set aside with one warning
line and the population starts again, ending as the uninterrupted one: never
trained on from it, never lost. A damaged lineage is one line naming the file
(exit 2) from ``report`` and ``plot``, a ``DamagedFile`` from the API.
"""

from __future__ import annotations

import io
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from agents import get_agent, make_config
from agents.pbt import PBTCheckpoint
from sweeper import api
from sweeper.cli import main
from sweeper.results.artifacts import DamagedFile
from sweeper.results.study import SEARCH
from sweeper.run.phases import Phase
from sweeper.run.populations import train_pbt_population
from sweeper.space import parse_space
from tests.test_damaged_results import fails_in_one_line, json_file, text
from tests.test_pbt import PBT_SPACE

# Two rounds (at 300 and 600 env steps) of four members: a second or so.
# test_pbt's population, in three rounds of 300 env steps
SPACE = PBT_SPACE.replace("max_steps: 8000", "max_steps: 900").replace(
    "interval: 500", "interval: 300"
)
WIDE = SPACE.replace("hidden_size: 16", "hidden_size: 32")  # another sweep's networks


def population(sweep: Path, space_text: str = SPACE, slot: int = 0):
    """(space, agent, budget, the PBTSpec of ``slot``) of a sweep in folder ``sweep``."""
    space = parse_space(yaml.safe_load(space_text), source="pbt.yaml", default_name="pbt")
    agent, _, budget = space.setup({})
    return space, agent, budget, Phase(SEARCH, space, sweep).pbt_population(slot)


class Stop(Exception):
    pass


class StopAfterARound:
    """A trial reporter that stops the population (as a killed worker) once its first
    round's checkpoint is written."""

    def __init__(self, checkpoint: Path) -> None:
        self.checkpoint = checkpoint

    def report(self, value: float, episodes: int, steps: int) -> None:
        pass

    def should_stop(self) -> bool:
        if self.checkpoint.exists():
            raise Stop
        return False


def round_one(sweep: Path, space_text: str = SPACE, slot: int = 0) -> bytes:
    """The bytes of a population's checkpoint at its first round, as the sweeper wrote it."""
    space, agent, budget, job = population(sweep, space_text, slot)
    with pytest.raises(Stop):
        train_pbt_population(agent, space.env, budget, job, StopAfterARound(job.checkpoint))
    return job.checkpoint.read_bytes()


@pytest.fixture(scope="module")
def made(tmp_path_factory) -> dict:
    """Slot 0's uninterrupted run and its round-1 checkpoint; round-1 checkpoints of
    another sweep (wider networks) and of slot 1 of this one."""
    root = tmp_path_factory.mktemp("made")
    space, agent, budget, job = population(root / "whole")
    checkpoints = {"this": round_one(root / "cut"), "wide": round_one(root / "wide", WIDE),
                   "slot 1": round_one(root / "slot", slot=1)}  # fmt: skip
    assert torch.load(io.BytesIO(checkpoints["this"]), weights_only=True)["round"] == 1
    return {"whole": train_pbt_population(agent, space.env, budget, job), **checkpoints}


def same_run(a, b) -> bool:
    pairs = zip(a.results, b.results, strict=True)
    return a.lineage == b.lineage and all(np.array_equal(x.scores, y.scores) for x, y in pairs)


def edited(change: Callable[[dict], object]) -> Callable[[dict], bytes]:
    """This population's round-1 checkpoint, changed by ``change`` (which edits the plain
    data in place)."""

    def damage(made: dict) -> bytes:
        plain = torch.load(io.BytesIO(made["this"]), weights_only=True)
        change(plain)
        buffer = io.BytesIO()
        torch.save(plain, buffer)
        return buffer.getvalue()

    return damage


def setting(key: str, value: object) -> Callable[[dict], bytes]:
    return edited(lambda plain: plain.__setitem__(key, value))


def another_generator(plain: dict) -> None:
    state = np.random.MT19937(0).state
    state["state"]["key"] = state["state"]["key"].tolist()  # plain ints, as torch.load takes
    plain["rng"] = state


def record_steps(plain: dict) -> None:
    plain["records"][0]["steps"] = 10**12


def lr_outside(plain: dict) -> None:
    plain["params"][2]["lr"] = 0.3
    plain["lineage"][-2]["params"]["lr"] = 0.3


def entry_without_member(plain: dict) -> None:
    del plain["lineage"][5]["member"]


def member_generator(plain: dict) -> None:
    plain["learners"][1]["rng"] = {}


def first_learner(change: Callable[[dict], object]) -> Callable[[dict], bytes]:
    """This population's round-1 checkpoint, its member 0's learner state changed."""
    return edited(lambda plain: change(plain["learners"][0]))


def ring_capacity(state: dict) -> None:
    state["ring"]["capacity"] = 10**13  # 400 TiB of rows, were they allocated


def ring_position(state: dict) -> None:
    state["ring"]["position"] = 10**9


def weights_float64(state: dict) -> None:
    state["nets"]["params"] = state["nets"]["params"].to(torch.float64)


def member_uinteger(state: dict) -> None:
    state["rng"]["uinteger"] = -1


def learner_lr(state: dict) -> None:
    state["config"]["lr"] = 0.5


def wide_learners(made: dict) -> bytes:
    """This population's checkpoint with the learner states of another sweep's (its
    networks twice as wide), all else its own."""
    wide = torch.load(io.BytesIO(made["wide"]), weights_only=True)
    return edited(lambda plain: plain.__setitem__("learners", wide["learners"]))(made)


CHECKPOINT_CASES = [
    pytest.param(setting("rng", {}), "damaged", "not a PBT checkpoint (rng: not a PCG64 "
                 "generator's state (", id="rng-empty"),
    pytest.param(edited(another_generator), "damaged", "not a PBT checkpoint (rng: not a PCG64 "
                 "generator's state (state must be for a PCG64 RNG)", id="rng-mt19937"),
    pytest.param(setting("round", "2"), "damaged",
                 "not a PBT checkpoint (round: expected an integer in 1..2, got '2')",
                 id="round-text"),
    pytest.param(setting("round", -3), "damaged",
                 "not a PBT checkpoint (round: expected an integer in 1..2, got -3)",
                 id="round-negative"),
    pytest.param(setting("round", 10**9), "damaged",
                 "not a PBT checkpoint (round: expected an integer in 1..2, got 1000000000)",
                 id="round-huge"),
    pytest.param(setting("params", []), "damaged",
                 "not a PBT checkpoint (params: 0 members, expected 4)", id="params-empty"),
    pytest.param(edited(lambda plain: plain["params"].pop()), "damaged",
                 "not a PBT checkpoint (params: 3 members, expected 4)", id="params-few"),
    pytest.param(edited(lr_outside), "damaged",
                 "not a PBT checkpoint (params[2]: lr: 0.3 is not in its space)",
                 id="params-outside"),
    pytest.param(edited(record_steps), "damaged", "not a PBT checkpoint (records[0]: steps: "
                 "expected 300, the round's, got 1000000000000)", id="record-steps"),
    pytest.param(edited(entry_without_member), "damaged",
                 "not a PBT checkpoint (lineage: entry 5: no 'member' in it)",
                 id="lineage-entry"),
    pytest.param(setting("lineage", [{}]), "damaged",
                 "not a PBT checkpoint (lineage: 1 entries, not rounds of 4 members)",
                 id="lineage-short"),
    pytest.param(edited(member_generator), "damaged",
                 "not a PBT checkpoint (learners[1]: rng: not a PCG64 "
                 "generator's state (state must be", id="member-rng"),
    pytest.param(first_learner(ring_capacity), "damaged", "not a PBT checkpoint (learners[0]: "
                 "ring: capacity: expected 2000, its config's buffer_size",
                 id="member-ring-capacity"),
    pytest.param(first_learner(ring_position), "damaged", "not a PBT checkpoint (learners[0]: "
                 "ring: position: expected 300 after 300 of 2000 rows",
                 id="member-ring-position"),
    pytest.param(first_learner(weights_float64), "damaged", "not a PBT checkpoint (learners[0]: "
                 "nets: params: expected a float32 tensor of shape (1, 484",
                 id="member-weights-float64"),
    pytest.param(first_learner(member_uinteger), "damaged", "not a PBT checkpoint (learners[0]: "
                 "rng: not a PCG64 generator's state (", id="member-rng-uinteger"),
    pytest.param(first_learner(learner_lr), "damaged", "not a PBT checkpoint (learners[0]: "
                 "config: not the one it trains with (lr: 0.5, expected ",
                 id="member-config-lr"),
    pytest.param(wide_learners, "damaged", "not a PBT checkpoint (learners[0]: config: not the "
                 "one it trains with (", id="learners-of-another-sweep"),
    pytest.param(lambda made: made["wide"], "foreign", "another population's checkpoint "
                 "(written for another sweep, slot or plan)", id="other-sweep-wider"),
    pytest.param(lambda made: made["slot 1"], "foreign", "another population's checkpoint "
                 "(written for another sweep, slot or plan)", id="other-slot"),
]  # fmt: skip


@pytest.mark.parametrize(("damage", "tag", "problem"), CHECKPOINT_CASES)
def test_a_checkpoint_it_cannot_go_on_from_is_set_aside_and_the_population_starts_again(
    made, tmp_path, capsys, damage, tag, problem
):
    sweep = tmp_path / "results" / "pbt"
    checkpoint = sweep / "populations" / "0.pt"
    checkpoint.parent.mkdir(parents=True)
    bad = damage(made)
    checkpoint.write_bytes(bad)
    space, agent, budget, job = population(sweep)
    trained = train_pbt_population(agent, space.env, budget, job, label="population 0")
    out = capsys.readouterr().out
    assert out.startswith(f"warning: {checkpoint}: {problem}"), out
    assert out.endswith(f"; set aside as 0.pt.{tag}, the population starts again from step "
                        "0\n") and out.count("\n") == 1, out  # fmt: skip
    assert (checkpoint.parent / f"0.pt.{tag}").read_bytes() == bad  # kept, not lost
    assert same_run(trained, made["whole"])  # from step 0, never from the bad file


@pytest.mark.parametrize(("damage", "problem"), [
    (ring_capacity, "ring: capacity: expected 2000, its config's buffer_size, got "
     "10000000000000"),
    (ring_position, "ring: position: expected 300 after 300 of 2000 rows, got 1000000000"),
    (weights_float64, "nets: params: expected a float32 tensor of shape (1, 484), got float64 "
     "of shape (1, 484)"),
    (learner_lr, "config: not the one it trains with (lr: 0.5, expected 0.0005)"),
])  # fmt: skip
def test_a_member_state_is_checked_whole_against_the_config_it_trains_with(
    made, tmp_path, damage, problem
):
    """What the warning line clips: the learner's own words, before it allocates."""
    space, agent, _, job = population(tmp_path / "pbt")
    checkpoint = PBTCheckpoint.from_plain(torch.load(io.BytesIO(made["this"]),
                                                     weights_only=True))  # fmt: skip
    configs = [make_config(agent, values) for values in job.members]
    now = checkpoint.member_configs(configs, job.plan)
    learner = get_agent(agent).learner(space.env)
    learner.member_from_plain(checkpoint.learners[0], now[0])  # as written: taken
    damage(checkpoint.learners[0])
    with pytest.raises(ValueError) as error:
        learner.member_from_plain(checkpoint.learners[0], now[0])
    assert str(error.value) == problem
    wide = torch.load(io.BytesIO(made["wide"]), weights_only=True)["learners"][0]
    with pytest.raises(ValueError, match=r"hidden_size: 32, expected 16\b"):
        learner.member_from_plain(wide, now[0])


def test_its_own_checkpoint_is_taken_and_the_population_goes_on_from_it(made, tmp_path, capsys):
    sweep = tmp_path / "results" / "pbt"
    space, agent, budget, job = population(sweep)
    job.checkpoint.parent.mkdir(parents=True)
    job.checkpoint.write_bytes(made["this"])
    trained = train_pbt_population(agent, space.env, budget, job, label="population 0")
    assert capsys.readouterr().out == ("population 0: goes on from round 1 (300 env steps of "
                                       "each member), 0.pt\n")  # fmt: skip
    assert same_run(trained, made["whole"])
    assert sorted(p.name for p in job.checkpoint.parent.iterdir()) == ["0.pt"]


@pytest.mark.parametrize("replay", ["copy", "keep"])
def test_a_member_that_copied_one_of_another_replay_size_goes_on_with_the_size_it_has(
    tmp_path, capsys, replay
):
    """A copy takes its source's buffer_size (``copy``) or keeps its own (``keep``): the
    config its state is checked against is the one it has, not its starting one."""
    text = SPACE.replace("buffer_size: 2000, ", "").replace(
        "params:\n", "params:\n  buffer_size: [1000, 2000]\n").replace(
        "pbt:\n", f"pbt:\n  replay: {replay}\n")  # fmt: skip
    plain = torch.load(io.BytesIO(round_one(tmp_path, text)), weights_only=True)
    space, agent, budget, job = population(tmp_path, text)
    copied = [(e["member"], e["copied"]) for e in plain["lineage"][4:] if e["copied"] is not None]
    sizes = [state["config"]["buffer_size"] for state in plain["learners"]]
    assert any(job.members[k]["buffer_size"] != job.members[source]["buffer_size"]
               for k, source in copied)  # fmt: skip
    assert sizes == [job.members[k if replay == "keep" else dict(copied).get(k, k)]["buffer_size"]
                     for k in range(4)]  # fmt: skip
    capsys.readouterr()
    train_pbt_population(agent, space.env, budget, job, label="population 0")
    assert capsys.readouterr().out.startswith("population 0: goes on from round 1 ")


def test_a_symlinked_checkpoint_is_set_aside_unfollowed(made, tmp_path, capsys):
    sweep, outside = tmp_path / "results" / "pbt", tmp_path / "outside"
    outside.write_text("not a checkpoint\n")
    link = sweep / "populations" / "0.pt"
    link.parent.mkdir(parents=True)
    link.symlink_to(outside)
    space, agent, budget, job = population(sweep)  # its path is no error
    trained = train_pbt_population(agent, space.env, budget, job)
    assert capsys.readouterr().out == (
        f"warning: {link}: a symlink (to {outside}), not a PBT checkpoint; not followed; set "
        "aside as 0.pt.symlink, the population starts again from step 0\n")  # fmt: skip
    assert (link.parent / "0.pt.symlink").readlink() == outside
    assert outside.read_text() == "not a checkpoint\n"  # never written through
    assert not link.is_symlink() and same_run(trained, made["whole"])


def lineage_of(sweep: Path) -> list:
    return json.loads(next(sweep.glob("trials/*")).joinpath("lineage.json").read_text())


@pytest.mark.parametrize("bad", ["symlink", "rng-empty"])
def test_a_sweep_sets_a_bad_checkpoint_aside_in_one_line_and_finishes_the_population(
    made, write_space, results, capfd, bad
):
    path = write_space(SPACE, name="pbt")
    checkpoint = results / "pbt" / "populations" / "0.pt"  # before the sweep's first run
    checkpoint.parent.mkdir(parents=True)
    outside = results.parent / "passwd"
    outside.write_text("root:x:0:0\n")
    if bad == "symlink":
        checkpoint.symlink_to(outside)
    else:
        checkpoint.write_bytes(setting("rng", {})(made))
    assert main(["run", str(path), "--results", str(results), "--workers", "1"]) == 0
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err and "failed" not in out, out + err
    assert out.count(f"warning: {checkpoint}: ") == 1, out
    assert "the population starts again from step 0" in out and "1/1 trials finished" in out
    assert outside.read_text() == "root:x:0:0\n"
    assert lineage_of(results / "pbt") == made["whole"].lineage
    assert len(list(checkpoint.parent.glob("0.pt.*"))) == 1


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished PBT sweep, ``<tmp>/results/pbt``, plots drawn."""
    results = tmp_path_factory.mktemp("finished") / "results"
    space = results.parent / "pbt.yaml"
    space.write_text(SPACE)
    assert main(["run", str(space), "--results", str(results), "--workers", "1"]) == 0
    return results / "pbt"


@pytest.fixture
def sweep(finished: Path, tmp_path: Path) -> Path:
    """A copy of the finished PBT sweep to damage."""
    folder = tmp_path / "results" / "pbt"
    shutil.copytree(finished, folder)
    return folder


def lineage_edited(change: Callable[[list], object]) -> Callable[[Path], None]:
    def edit(path: Path) -> None:
        lineage = json.loads(path.read_text())
        change(lineage)
        path.write_text(json.dumps(lineage))

    return edit


def steps_as_text(lineage: list) -> None:
    lineage[0]["steps"] = "0"


def without_member(lineage: list) -> None:
    del lineage[5]["member"]


def without_lr(lineage: list) -> None:
    del lineage[6]["params"]["lr"]


def from_round_one(key: str, value: object) -> Callable[[Path], None]:
    """``lineage.json`` with ``key`` (a dotted ``params.name`` for a hyperparameter) set to
    ``value`` in every entry from round 1 on."""

    def change(lineage: list) -> None:
        for entry in lineage[4:]:
            if key.startswith("params."):
                entry["params"][key.removeprefix("params.")] = value
            else:
                entry[key] = value

    return lineage_edited(change)


LINEAGE_CASES = [
    pytest.param(json_file([1, 2, 3]), "3 entries, not rounds of 4 members", id="numbers"),
    pytest.param(json_file([1, 2, 3, 4]), "entry 0: expected an entry of steps, member, score, "
                 "params, copied, got int", id="four-numbers"),
    pytest.param(json_file([{}]), "1 entries, not rounds of 4 members", id="one-empty"),
    pytest.param(json_file([{}] * 4), "entry 0: no 'steps' in it", id="empty-entries"),
    pytest.param(lineage_edited(steps_as_text), "entry 0: steps: expected a non-negative "
                 "integer, got '0'", id="steps-text"),
    pytest.param(lineage_edited(without_member), "entry 5: no 'member' in it",
                 id="no-member"),
    pytest.param(lineage_edited(without_lr), "entry 6: params: expected batch_size, gamma, lr, "
                 "got batch_size, gamma", id="no-lr"),
    pytest.param(from_round_one("steps", 10**400), "entry 4: steps: expected an env step "
                 "below 2**63, got 1000000", id="steps-huge"),
    pytest.param(from_round_one("score", 10**400), "entry 4: score: expected a finite number "
                 "or none, got 1000000", id="score-huge"),
    pytest.param(from_round_one("params.lr", "abc"), "entry 4: params: lr: 'abc' is not in "
                 "its space", id="lr-text"),
    pytest.param(from_round_one("params.lr", [1, 2]), "entry 4: params: lr: expected a "
                 "number, text or a boolean, got [1, 2]", id="lr-list"),
    pytest.param(from_round_one("params.lr", {}), "entry 4: params: lr: expected a number, "
                 "text or a boolean, got {}", id="lr-dict"),
    pytest.param(from_round_one("params.lr", None), "entry 4: params: lr: expected a number, "
                 "text or a boolean, got None", id="lr-null"),
    pytest.param(json_file({"steps": 0}), "expected an array, got an object", id="object"),
    pytest.param(text, "not JSON (", id="text"),
]  # fmt: skip


@pytest.mark.parametrize(("damage", "problem"), LINEAGE_CASES)
def test_a_damaged_lineage_is_one_line_from_report_and_a_damaged_file_from_the_api(
    sweep, capsys, damage, problem
):
    path = next(sweep.glob("trials/*")) / "lineage.json"
    damage(path)
    err = fails_in_one_line(capsys, "report", "pbt", "--results", str(sweep.parent))
    assert f"{path}: {problem}" in err
    with pytest.raises(DamagedFile, match="^" + str(path).replace(".", r"\.")) as error:
        api.open_sweep("pbt", sweep.parent).lineage(0)
    assert error.value.problem.startswith(problem)


@pytest.mark.parametrize(("damage", "problem"), [
    case for case in LINEAGE_CASES
    if case.id in ("four-numbers", "no-member", "no-lr", "steps-huge", "score-huge", "lr-text",
                   "lr-list")
])  # fmt: skip
def test_a_damaged_lineage_is_one_line_from_plot(sweep, capsys, damage, problem):
    shutil.rmtree(sweep / "plots")  # else up-to-date pictures are kept, their files unread
    path = next(sweep.glob("trials/*")) / "lineage.json"
    damage(path)
    err = fails_in_one_line(capsys, "plot", "pbt", "--results", str(sweep.parent))
    assert f"{path}: {problem}" in err


def members_edited(key: str, value: object) -> Callable[[Path], None]:
    """``result.json`` with ``key`` of every member's summary set to ``value``."""

    def edit(path: Path) -> None:
        result = json.loads(path.read_text())
        for member in result["members"]:
            member[key] = value
        path.write_text(json.dumps(result))

    return edit


@pytest.mark.parametrize(("damage", "problem"), [
    pytest.param(members_edited("eval_mean", "abc"), "members[0]: eval_mean: expected a finite "
                 "number or none, got 'abc'", id="eval-mean-text"),
    pytest.param(members_edited("copies", "x"), "members[0]: copies: expected a non-negative "
                 "integer, got 'x'", id="copies-text"),
    pytest.param(members_edited("member", "zz"), "members[0]: member: expected 0, got 'zz'",
                 id="member-text"),
    pytest.param(members_edited("end", {"lr": [1]}), "members[0]: end: not member 0's "
                 "hyperparameters of its last round in lineage.json", id="end-list"),
])  # fmt: skip
def test_a_damaged_population_result_is_one_line_from_report_and_a_damaged_file_from_the_api(
    sweep, capsys, damage, problem
):
    path = next(sweep.glob("trials/*")) / "result.json"
    damage(path)
    err = fails_in_one_line(capsys, "report", "pbt", "--results", str(sweep.parent))
    assert f"{path}: {problem}" in err
    with pytest.raises(DamagedFile, match="^" + str(path).replace(".", r"\.")) as error:
        api.open_sweep("pbt", sweep.parent).lineage(0)
    assert error.value.problem.startswith(problem)


# test_pbt's population mutating a text and a boolean hyperparameter (and batch_size)
CHOICES = SPACE.replace("  lr: [0.0001, 0.0005, 0.001, 0.005]\n",
                        "  loss: [mse, huber]\n  double: [true, false]\n")  # fmt: skip


def test_a_population_mutating_text_and_boolean_hyperparameters_runs_and_draws_its_lineage(
    write_space, results, capfd
):
    path = write_space(CHOICES, name="pbt")
    assert main(["run", str(path), "--results", str(results), "--workers", "1"]) == 0
    out, err = capfd.readouterr()
    assert "Traceback" not in out + err and "lineage.png" in out, out + err
    assert (results / "pbt" / "plots" / "lineage.png").stat().st_size > 0
    lineage = lineage_of(results / "pbt")
    assert {e["params"]["loss"] for e in lineage} <= {"mse", "huber"}
    assert {type(e["params"]["double"]) for e in lineage} == {bool}
    assert main(["plot", "pbt", "--results", str(results)]) == 0  # from its files, again
    assert main(["report", "pbt", "--results", str(results)]) == 0


def test_a_population_whose_folder_is_elsewhere_is_said_so_in_the_report(sweep, capsys):
    trial = next(sweep.glob("trials/*"))
    shutil.rmtree(trial)  # as a sweep read on a machine that has its storage, not its files
    assert main(["report", "pbt", "--results", str(sweep.parent)]) == 0
    out = capsys.readouterr().out
    assert f"population 0 (#0): its files cannot be read here (no folder {trial})" in out
