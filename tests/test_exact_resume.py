"""A stopped and resumed training is the run that was never stopped, epoch for epoch (eama/training/carry.py):
the same metrics and the same final weights, checked against an uninterrupted run of the same config;
a checkpoint without the episodes in flight (one written before) still resumes, with new episodes."""
import math

import pytest
import torch

from eama.storage.checkpoint import load_checkpoint, read_file, save_checkpoint
from eama.storage.metrics_log import read_metrics
from eama.training.experiment import Experiment
from tests.conftest import SMALL_MODELS
from tests.test_callbacks import StopAfter  # the callback that asks for a stop at an epoch

# 12-step rings and 8 worlds: at the stops below, agents are out of episodes still running
RUN = ["experiment=smoke", *SMALL_MODELS, "arch=mat", "logger=csv", "train.epochs=6", "eval.every=2",
       "env.arena.episode_steps=12", "collector.num_envs=8"]


def _values(run):
    """{metric: {epoch: value}} but the timings, which differ between any two runs."""
    return {k: dict(v) for k, v in read_metrics(run).items() if not k.startswith("time/")}


def _differing(a, b):
    """The epochs at which any metric of `a` differs from `b` (NaN equal to NaN)."""
    same = lambda x, y: x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))  # noqa: E731
    return sorted({e for k, row in a.items() for e, v in row.items() if not same(v, b.get(k, {}).get(e, "missing"))})


def _weights(run):
    ck = load_checkpoint(run / "checkpoints" / "last.pt")
    return {t: ck["teams"][t]["model_state"] for t in ("ants", "bugs")}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    run = tmp_path_factory.mktemp("whole") / "r"
    Experiment.from_overrides([*RUN, f"run_dir={run}"]).run()
    return run


def test_a_run_stopped_twice_and_resumed_trains_the_same_epochs_and_weights(uninterrupted, tmp_path):
    run = tmp_path / "r"
    # epochs 2 and 5: mid-stage in each of the two curriculum stages (3 epochs each), 2 right after a mid-stage
    # evaluation; both with an agent out of a running episode (its frozen state, rank, first elimination carried)
    Experiment.from_overrides([*RUN, f"run_dir={run}"], callbacks=[StopAfter(2)]).run()
    for stop, phase in ((5, 0), (None, 1)):
        held = load_checkpoint(run / "checkpoints" / "last.pt")["carry"]
        assert held["phase_index"] == phase and held["epoch"] == (2 if phase == 0 else 5)
        assert (~held["env"]["alive"]).any() and any(v.any() for v in held["stats"]["first_out"].values())
        Experiment.from_overrides([f"resume={run}"], callbacks=[StopAfter(stop)] if stop else []).run()
    whole, resumed = _values(uninterrupted), _values(run)
    assert sorted(whole) == sorted(resumed) and len(whole["collection/ants/reward"]) == 6
    assert _differing(whole, resumed) == []
    for team, state in _weights(uninterrupted).items():
        assert all(torch.equal(state[k], _weights(run)[team][k]) for k in state), team
    # a finished phase carries nothing on (the next starts new episodes), nor does a finished run
    assert load_checkpoint(run / "checkpoints" / "stage1.pt")["carry"] is None
    assert load_checkpoint(run / "checkpoints" / "last.pt")["carry"] is None


def test_a_checkpoint_without_the_episodes_in_flight_resumes_with_new_ones(uninterrupted, tmp_path):
    run = tmp_path / "r"
    Experiment.from_overrides([*RUN, f"run_dir={run}"], callbacks=[StopAfter(2)]).run()
    last = run / "checkpoints" / "last.pt"
    ck = read_file(last)
    del ck["carry"]  # as checkpoints written before carried nothing
    save_checkpoint(ck, last)
    Experiment.from_overrides([f"resume={run}"]).run()
    differing = _differing(_values(uninterrupted), _values(run))
    assert differing and differing[0] == 3  # epochs 1 and 2 as before, then new episodes


def test_the_worlds_go_on_from_their_episode_state_step_for_step():
    from eama.envs import make_env

    short = {"arena__episode_steps": 24}  # a ring that shrinks fast: agents out within the steps below
    a, b = make_env("2a1b", num_envs=3, seed=0, **short), make_env("2a1b", num_envs=3, seed=5, **short)
    try:
        td = a.reset()
        b.reset()
        g = torch.Generator().manual_seed(1)
        for _ in range(60):  # into the episodes, until an agent is out of an episode that goes on
            td = a.rand_action(td)
            td = a.step_and_maybe_reset(td)[1]
            if (~a.alive[~a.ended]).any():
                break
        assert (~a.alive[~a.ended]).any()
        b.load_episode_state(a.episode_state())
        tb = b.observe()
        for _ in range(8):
            act = {t: torch.rand(3, a.team_sizes[t], a.act_dims[t], generator=g) * 2 - 1 for t in a.team_sizes}
            for env in (a, b):
                step = env.observe()
                for t, x in act.items():
                    step[t, "action"] = x
                out = env.step(step)["next"]
                if env is a:
                    ta = out
                else:
                    tb = out
            assert all(torch.equal(ta[t, "observation"], tb[t, "observation"]) for t in a.team_sizes)
            assert torch.equal(ta["done"], tb["done"]) and torch.equal(ta["ants", "reward"], tb["ants", "reward"])
        c = make_env("3a2b", num_envs=3, seed=0)
        with pytest.raises(ValueError, match=r"episode state of physics shape \(3, \d+\) does not fit this env's"):
            c.load_episode_state(a.episode_state())
        c.close()
    finally:
        a.close()
        b.close()


def test_collectors_that_cannot_carry_are_left_alone():
    from eama.training import carry

    class Elsewhere:  # a multi-process collector: its envs live in the workers
        env = None

    counters = {"phase_index": 0, "phase_epoch": 1, "epoch": 1}
    assert carry.capture(Elsewhere(), None, counters, 3) is None
    assert carry.restore(Elsewhere(), None, {"phase_index": 0, "epoch": 1}, counters) is False


def test_a_carry_goes_only_with_its_own_epoch_of_a_phase_in_training():
    from eama.training import carry

    held = {"phase_index": 1, "epoch": 5}
    assert carry.current(held, {"phase_index": 1, "phase_epoch": 2, "epoch": 5}) is held
    assert carry.current(held, {"phase_index": 1, "phase_epoch": 3, "epoch": 6}) is None  # saved a batch later
    assert carry.current(held, {"phase_index": 2, "phase_epoch": 0, "epoch": 5}) is None  # the phase has ended
    assert carry.current({"phase_index": 1}, {"phase_index": 1, "phase_epoch": 2, "epoch": 5}) is None  # unstamped


def test_a_collector_without_the_carrier_this_torchrl_has_is_said_not_silent():
    from eama.training import carry

    class NoCarrier:
        class env:  # noqa: N801 (an env that can give its worlds)
            episode_state = None

    with pytest.warns(RuntimeWarning, match="has no _carrier TensorDict; a resume starts new episodes"):
        assert carry.capture(NoCarrier(), None, {"phase_index": 0, "phase_epoch": 1, "epoch": 1}, 3) is None
