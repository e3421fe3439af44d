"""End to end from a real smoke training: `python -m eama.attribute` (in-process main) on the run's
checkpoint, for the ants' and the bugs' MAT, in the arena the checkpoint was trained in."""
import json
from pathlib import Path

import numpy as np
import pytest

from eama.attribute import main
from eama.attribution.runner import load_npz
from eama.storage.checkpoint import load_checkpoint


@pytest.fixture
def run_dir(smoke_run):
    return Path(smoke_run("arch=mat", "scenario=3a2b", "logger=csv", "eval.video=false")["run_dir"])


def test_single_mode_on_a_trained_checkpoint_uses_its_arena(run_dir, tmp_path, capsys):
    ck = load_checkpoint(run_dir)
    T = ck["config"]["env"]["arena"]["episode_steps"]
    assert T == 16  # the smoke preset's short episodes (the default arena has 1000 steps)
    out = tmp_path / "single"
    main([f"checkpoint={run_dir}", "mode=single", "step=2", "episodes=8", "steps=4", f"out={out}",
          "progress=false", "deletion_random=2"])
    arrays, meta = load_npz(out / "attribution_single.npz")
    assert meta["env_overrides"] == {"profile": "authors", "revision": 2, "arena__episode_steps": 16}
    assert meta["checkpoint_path"].endswith("last.pt")
    assert arrays["stage1"].shape == (3, 8, 1, 3, 3) and arrays["stage3_via_q"].shape == (1, 3, 3, 16, 156)
    assert {"stage1.png", "stage2.png", "stage2_abs.png", "stage3_Ant0.png", "stage3_Ant2.png", "summary.txt",
            "meta.json"} <= {p.name for p in out.iterdir()}
    # the observed ring radius is the checkpoint's arena: R(t) = R0 (1 - t / T) with T = 16, R0 = 4.5
    from eama.envs import observation_layout
    r_idx = [e.index for e in observation_layout(3, 2, "ants", 0) if e.source[0] == "radius"]
    np.testing.assert_allclose(arrays["sample_obs"][:, :, r_idx], 4.5 * (1 - 2 / T), rtol=1e-5)
    assert json.loads((out / "meta.json").read_text())["config"]["episodes"] == 8
    assert "deletion check k=1" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="every episode ended before it"):  # 16-step episodes never reach 20
        main([f"checkpoint={run_dir}", "mode=single", "step=20", "episodes=2", f"out={tmp_path / 'x'}",
              "progress=false"])


def test_bugs_mat_aggregate_on_a_trained_checkpoint(run_dir, tmp_path):
    out = tmp_path / "bugs"
    main([f"checkpoint={run_dir / 'checkpoints' / 'last.pt'}", "team=bugs", "mode=aggregate", "episodes=6",
          "keep_every=1", "steps=16", f"out={out}", "progress=false", "deletion_random=2", "dtype=float64",
          "rule=gausslegendre"])
    arrays, meta = load_npz(out / "attribution_aggregate.npz")
    assert meta["agents"] == ["Bug0", "Bug1"] and meta["config"]["team"] == "bugs"
    assert arrays["stage1"].shape == (2, 12, 1, 2, 2)  # bugs: 2 agents, 12 action dims
    assert arrays["stage3_via_q"].shape == (1, 2, 2, 16, 156)
    assert max(meta["episode_lengths"]) <= 16  # the checkpoint's 16-step arena
    assert "left out of the Stage-3 means" in meta["subsampling"]
    assert meta["diagnostics"]["stage3_samples_at_baseline_left_out"] == 6  # one t=0 row per episode
    d = meta["diagnostics"]
    assert d["stage1_completeness_max_abs_err"] <= 1e-9 + 1e-6 * d["stage1_max_abs_gap"]
    assert d["stage3_completeness_max_abs_err_of_mean"] <= 1e-4 * d["stage3_max_abs_gap_of_mean"] + 1e-12
    assert {"stage1.png", "stage3_Bug0.png", "stage3_Bug1.png"} <= {p.name for p in out.iterdir()}
    assert "Bug1: " in (out / "summary.txt").read_text()
