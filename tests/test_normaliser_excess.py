"""experiments/scripts/normaliser_excess.py: the standardised inputs a trained run's policies see, read
through each team's own normaliser, only live agents counted."""
import importlib.util
from pathlib import Path

import torch
from tensordict import TensorDict

from eama.models.normalization import RunningNorm

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "experiments" / "scripts" / "normaliser_excess.py"
RUN = ROOT / "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s0"


def _module():
    spec = importlib.util.spec_from_file_location("normaliser_excess", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_recorder_standardises_live_agents_only():
    norm = RunningNorm(2)
    norm.update(torch.tensor([[0.0, 1.0], [2.0, 3.0]]))  # mean (1, 2), var (1, 1)
    rec = _module().Recorder({"ants": norm})
    obs = torch.tensor([[[13.0, 2.0], [100.0, 100.0]]])  # [1 world, 2 agents, 2]; the second is out
    td = TensorDict({"ants": TensorDict({"observation": obs, "info": {"alive": torch.tensor([[[True], [False]]])}},
                                        [1, 2])}, [1])
    assert rec(td) is td
    (z,) = rec.z["ants"]
    torch.testing.assert_close(z, torch.tensor([[12.0, 0.0]]) / torch.sqrt(torch.tensor(1 + 1e-5)))


def test_a_committed_run_is_measured_in_its_training_arena():
    mod = _module()
    r = mod.excess(str(RUN), episodes=2, num_envs=2, seed=0, bound=5.0)
    assert mod.excess(str(RUN), episodes=2, num_envs=2, seed=0, bound=5.0) == r  # the seed fixes the episodes
    for team in ("ants", "bugs"):
        v = r[team]
        assert v["agent_steps"] > 0 and 0 <= v["values_over"] <= v["steps_over"] <= 1
        assert (v["max_z"] > 5.0) == (v["steps_over"] > 0)
