"""A stopped and resumed training is the run that was never stopped, epoch for epoch (eama/training/carry.py):
the same metrics and the same final weights, checked against an uninterrupted run of the same config;
a checkpoint without the episodes in flight (one written before) still resumes, with new episodes."""
import math

import pytest
import torch

from eama.storage.checkpoint import load_checkpoint, read_file, save_checkpoint
from eama.storage.metrics_log import read_metrics
from eama.training.callbacks import Callback
from eama.training.experiment import Experiment
from tests.conftest import SMALL_MODELS

RUN = ["experiment=smoke", *SMALL_MODELS, "arch=mat", "logger=csv", "train.epochs=6", "eval.every=2"]


class StopAt(Callback):
    def __init__(self, epoch):
        self.epoch = epoch

    def on_batch_end(self, exp, data, metrics):
        if exp.counters["epoch"] == self.epoch:
            exp.request_stop(f"stop at {self.epoch}")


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
    # epoch 1 and 4: mid-stage in each of the two curriculum stages (3 epochs each), one after a mid-stage evaluation
    Experiment.from_overrides([*RUN, f"run_dir={run}"], callbacks=[StopAt(1)]).run()
    assert load_checkpoint(run / "checkpoints" / "last.pt")["carry"]["phase_index"] == 0
    Experiment.from_overrides([f"resume={run}"], callbacks=[StopAt(4)]).run()
    Experiment.from_overrides([f"resume={run}"]).run()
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
    Experiment.from_overrides([*RUN, f"run_dir={run}"], callbacks=[StopAt(1)]).run()
    last = run / "checkpoints" / "last.pt"
    ck = read_file(last)
    del ck["carry"]  # as checkpoints written before carried nothing
    save_checkpoint(ck, last)
    Experiment.from_overrides([f"resume={run}"]).run()
    differing = _differing(_values(uninterrupted), _values(run))
    assert differing and differing[0] == 2  # epoch 1 as before, then new episodes


def test_the_worlds_go_on_from_their_episode_state_step_for_step():
    from eama.envs import make_env

    a, b = make_env("2a1b", num_envs=3, seed=0), make_env("2a1b", num_envs=3, seed=5)
    try:
        td = a.reset()
        b.reset()
        g = torch.Generator().manual_seed(1)
        for _ in range(20):  # into the episodes (a ring that shrinks, agents out)
            td = a.rand_action(td)
            td = a.step_and_maybe_reset(td)[1]
        b.load_episode_state(a.episode_state())
        tb = b.observe()
        for _ in range(20):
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

    assert carry.capture(Elsewhere(), None, 0) is None
    assert carry.restore(Elsewhere(), None, {"phase_index": 0}, 0) is False
