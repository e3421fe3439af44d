"""The team-learner registry (eama/algo/registry.py) and its contract, checked for every registered
learner on batches collected at smoke size: a learner added to eama/algo/ is tested by being
registered. A toy learner registered here is the one the experiment trains and resumes with."""
import copy
import re

import pytest
import torch

from eama.algo.registry import (
    ENTRY_KEYS,
    UnknownLearnerError,
    learner_state,
    learner_step,
    make_learner,
    register_learner,
    registered_learners,
)
from eama.schema.compose import compose_config
from eama.schema.config import ConfigError
from eama.training.experiment import Experiment

LEARNERS = list(registered_learners())
RUN = ["experiment=smoke", "arch=mlp", "teams.ants.mlp.hidden=[16]", "teams.bugs.mlp.hidden=[16]"]
TEAMS = ("ants", "bugs")


def collect(run_dir) -> tuple:
    """(experiment, [batch, batch]): two batches collected at smoke size by the initial MLP policies."""
    exp = Experiment.from_overrides([*RUN, f"run_dir={run_dir}"])
    col = exp.make_collector(exp.phases[0]["stages"])
    try:
        it = iter(col)
        batches = [next(it).reshape(exp.cfg.collector.num_envs, -1).clone() for _ in range(2)]
    finally:
        col.shutdown()
        exp.close()
    return exp, batches


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    return collect(tmp_path_factory.mktemp("learners") / "r")


def _learners(exp, name, frozen=()):
    policies = {t: copy.deepcopy(exp.policies[t]) for t in TEAMS}
    return policies, {t: make_learner(name, policies[t], exp.cfg.algo, frozen=t in frozen) for t in TEAMS}


def _state(policies):
    return {t: {k: v.clone() for k, v in p.model.state_dict().items()} for t, p in policies.items()}


def _same(a, b) -> bool:
    """Deep equality of nested dicts/lists of tensors and plain values."""
    if isinstance(a, torch.Tensor):
        return isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b)
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


@pytest.mark.parametrize("name", LEARNERS)
def test_a_learner_trains_its_own_team_only(collected, name):
    exp, (batch, _) = collected
    policies, learners = _learners(exp, name, frozen=("bugs",))
    assert all(lr.team == t and lr.lr > 0 for t, lr in learners.items())
    assert (learners["ants"].frozen, learners["bugs"].frozen) == (False, True)
    before, data = _state(policies), batch.clone()
    metrics = learner_step(learners, data)
    after = _state(policies)
    assert any(not torch.equal(after["ants"][k], v) for k, v in before["ants"].items())  # the ants learned
    assert all(torch.isfinite(v).all() for v in after["ants"].values() if v.is_floating_point())
    assert _same(after["bugs"], before["bugs"])  # a frozen team is left exactly as it was
    assert metrics and all(k.startswith(("train/ants/", "time/")) and isinstance(v, float) for k, v in metrics.items())
    # Both teams learn from one batch: a learner writes only under its own team's keys.
    for key in batch.keys(True, True):
        if "ants" not in key[:2]:
            assert torch.equal(data.get(key), batch.get(key)), key
    assert all("ants" in k[:2] for k in set(data.keys(True, True)) - set(batch.keys(True, True)))


@pytest.mark.parametrize("name", LEARNERS)
def test_a_learner_resumes_from_its_state_dict(collected, name, tmp_path):
    """Its state_dict, saved as checkpoints save it (plain data, weights_only), holds all a resume needs:
    the resumed learner's next update is the uninterrupted one's, bit for bit."""
    exp, (b0, b1) = collected
    policies, learners = _learners(exp, name)
    learner_step(learners, b0.clone())
    for t in TEAMS:
        torch.save({"model_state": policies[t].model.state_dict(), **learner_state(learners[t])}, tmp_path / f"{t}.pt")
    entries = {t: torch.load(tmp_path / f"{t}.pt", weights_only=True) for t in TEAMS}
    resumed_policies, resumed = _learners(exp, name)
    for t in TEAMS:
        resumed_policies[t].model.load_state_dict(entries[t]["model_state"])
        resumed[t].load_state_dict(entries[t])
    torch.manual_seed(5)
    m1 = learner_step(learners, b1.clone())
    torch.manual_seed(5)
    m2 = learner_step(resumed, b1.clone())
    assert _same(_state(policies), _state(resumed_policies))
    assert {k: v for k, v in m1.items() if not k.startswith("time/")} == {k: v for k, v in m2.items()
                                                                           if not k.startswith("time/")}
    assert not ENTRY_KEYS & set(learner_state(learners["ants"]))


@pytest.mark.parametrize("name", LEARNERS)
def test_reset_optimizer_is_a_fresh_start(collected, name):
    exp, (batch, _) = collected
    _, learners = _learners(exp, name)
    learner_step(learners, batch.clone())
    learners["ants"].reset_optimizer()
    _, fresh = _learners(exp, name)
    assert _same(learner_state(learners["ants"]), learner_state(fresh["ants"]))


def test_an_unknown_learner_names_the_registered_ones():
    names = re.escape(str(list(registered_learners())))  # whatever is registered (a learner of yours too)
    assert "ppo" in registered_learners()  # the built-in one
    with pytest.raises(ConfigError, match=rf"algo.name='nope' unknown; expected one of {names}") as err:
        compose_config(["algo.name=nope"])
    assert "\n" not in str(err.value)
    with pytest.raises(UnknownLearnerError, match=rf"unknown learner algo.name='nope'; expected one of {names}"):
        make_learner("nope", None, None)


def test_the_experiment_trains_and_resumes_with_the_named_learner(tmp_path, restore_registries):
    from eama.algo.ppo import TeamPPO

    calls = []

    class CountingPPO(TeamPPO):  # PPO as it is, counting the loop's calls
        def prepare(self, data):
            calls.append(("prepare", self.team))
            return super().prepare(data)

        def train(self, data):
            calls.append(("train", self.team))
            return super().train(data)

    register_learner("toy_counting_ppo", CountingPPO)
    run = tmp_path / "r"
    exp = Experiment.from_overrides([*RUN, "algo.name=toy_counting_ppo", "curriculum=none", f"run_dir={run}"])
    assert all(type(lr) is CountingPPO for lr in exp.trainers.values())
    summary = exp.run()
    assert calls == [("prepare", "ants"), ("prepare", "bugs"), ("train", "ants"), ("train", "bugs")] * 2  # 2 epochs
    from eama.storage.checkpoint import load_checkpoint

    ck = load_checkpoint(summary["checkpoint"])
    assert ck["config"]["algo"]["name"] == "toy_counting_ppo"
    resumed = Experiment.from_overrides([f"resume={run}"])
    try:
        assert all(type(lr) is CountingPPO for lr in resumed.trainers.values())
        assert [resumed.trainers[t].lr for t in TEAMS] == [ck["teams"][t]["lr"] for t in TEAMS]
    finally:
        resumed.close()


def test_configs_written_before_the_registry_name_ppo():
    """A stored config without algo.name (or with the only name there was) builds PPO learners."""
    import json
    from pathlib import Path

    from eama.algo.ppo import TeamPPO
    from eama.schema.config import from_dict

    old = json.loads((Path(__file__).resolve().parent.parent / "experiments" / "laptop-2a1b" / "mat-authors-s0"
                      / "config.json").read_text())
    assert old["algo"]["name"] == "ppo" and from_dict(old).algo.name == "ppo"
    del old["algo"]["name"]
    cfg = from_dict(old)
    assert cfg.algo.name == "ppo"
    from eama.models import make_team_policy

    pol = make_team_policy("mlp", "ants", {"obs_dim": 4, "act_dim": 2, "n_agents": 1}, hidden=[4])
    assert type(make_learner(cfg.algo.name, pol, cfg.algo)) is TeamPPO
