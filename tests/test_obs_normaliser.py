"""The observation normaliser as the authors ran it (docs/training.md, "Observation normalisation"):
the public MLP's rl_games normaliser clamps the standardised value to +-5; the public MAT builds one and
never applies it, feeding raw observations to its encoder's LayerNorm. profile=authors sets both; the
paper profile and every stored run without the keys keep eama's earlier normaliser (applied, no clamp)."""
import json
import math
from pathlib import Path

import pytest
import torch

from eama.models import build_model
from eama.models.normalization import RunningNorm
from eama.schema.compose import compose_config
from eama.schema.config import from_dict
from eama.storage.checkpoint import load_checkpoint, team_model

ROOT = Path(__file__).resolve().parents[1]
R2 = ROOT / "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s0"


def _constant_feature_norm(**kw) -> RunningNorm:
    """Feature 0 never varied in training (always 0: var 0); feature 1 did (values 0 and 2: mean 1, var 1)."""
    norm = RunningNorm(2, **kw)
    norm.update(torch.tensor([[0.0, 0.0], [0.0, 2.0]]))
    return norm


def test_the_clamp_bounds_a_first_firing_and_leaves_the_rest_alone():
    x = torch.tensor([[1.0, 3.0], [-1.0, 1.5]])
    # By hand: feature 0 maps to +-1/sqrt(0 + 1e-5) = +-316.2; feature 1 to (3 - 1)/sqrt(1 + 1e-5) ~ 2.0, 0.5.
    free = _constant_feature_norm()(x)
    assert free[0, 0].item() == pytest.approx(1 / math.sqrt(1e-5)) and free[1, 0].item() == pytest.approx(-316.2, abs=0.1)
    clamped = _constant_feature_norm(clip=5.0)(x)
    torch.testing.assert_close(clamped[:, 0], torch.tensor([5.0, -5.0]))
    torch.testing.assert_close(clamped[:, 1], free[:, 1])  # inside the bound: untouched
    raw = _constant_feature_norm(active=False)
    torch.testing.assert_close(raw(x), x)  # statistics kept, not applied
    assert raw.mean.tolist() == [0.0, 1.0]
    # the inverse map: the unclamped z back to the data, a z past the bound clamped first (by hand: 5 * 1 + 1)
    free_norm = _constant_feature_norm()
    torch.testing.assert_close(free_norm.destandardize(free_norm.standardize(x)), x)
    back = _constant_feature_norm(clip=5.0).destandardize(torch.tensor([[0.0, 9.0]]))
    assert back[0, 1].item() == pytest.approx(5.0 * math.sqrt(1 + 1e-5) + 1.0) and back[0, 0].item() == 0.0
    with pytest.raises(ValueError, match=r"clip must be a finite number > 0 or None, got 0"):
        RunningNorm(2, clip=0)


def test_the_authors_profile_sets_the_public_normalisers_and_the_paper_profile_keeps_eamas():
    authors, paper = compose_config([]).to_dict()["teams"], compose_config(["profile=paper"]).to_dict()["teams"]
    for team in ("ants", "bugs"):
        assert (authors[team]["mat"]["obs_norm"], authors[team]["mlp"]["obs_clip"]) == (False, 5.0)
        assert (paper[team]["mat"]["obs_norm"], paper[team]["mlp"]["obs_clip"]) == (True, None)


def test_a_mat_without_its_normaliser_sees_the_same_input_whatever_the_statistics():
    kw = dict(obs_dim=5, act_dim=2, n_agents=3)
    torch.manual_seed(0)
    raw, normed = build_model("mat", {**kw, "obs_norm": False}), build_model("mat", kw)
    normed.load_state_dict(raw.state_dict())
    obs = torch.randn(4, 3, 5) * 3 + 1
    before = raw.encoder.attention_input(obs)
    torch.testing.assert_close(before, normed.encoder.attention_input(obs))  # fresh statistics: mean 0, var 1
    for m in (raw, normed):
        m.obs_norm.update(torch.randn(64, 5) * 10 + 4)
    torch.testing.assert_close(raw.encoder.attention_input(obs), before)
    assert not torch.allclose(normed.encoder.attention_input(obs), before)
    assert raw.model_kwargs()["obs_norm"] is False and build_model("mat", raw.model_kwargs()).obs_norm.active is False


def test_an_mlp_with_the_clamp_bounds_its_input_and_fails_a_bad_bound_in_one_line():
    pol = build_model("mlp", dict(obs_dim=2, act_dim=1, n_agents=1, obs_clip=5.0))
    pol.obs_norm.load_state_dict(_constant_feature_norm().state_dict())
    assert pol.obs_norm(torch.tensor([[1.0, 1.0]]))[0, 0].item() == 5.0
    from eama.schema.config import ConfigError

    with pytest.raises(ConfigError, match=r"teams.ants.mlp.obs_clip must be a number > 0 or null \(no clamp\), got -1.0"):
        compose_config(["teams.ants.mlp.obs_clip=-1"]).validate()


def test_stored_runs_without_the_keys_rebuild_with_the_normaliser_they_trained_with():
    """A committed revision-2 run (before the keys): its config and its checkpoint's model_kwargs say
    nothing, and both read back as applied and unclamped, so it evaluates and resumes as it trained."""
    stored = json.loads((R2 / "config.json").read_text())
    assert "obs_norm" not in json.dumps(stored) and "obs_clip" not in json.dumps(stored)
    teams = from_dict(stored).to_dict()["teams"]
    assert teams["ants"]["mat"]["obs_norm"] is True and teams["ants"]["mlp"]["obs_clip"] is None
    ck = load_checkpoint(R2 / "checkpoints" / "last.pt")
    assert "obs_norm" not in ck["teams"]["ants"]["model_kwargs"]
    model, _ = team_model(ck, "ants")
    assert model.obs_norm.active and model.obs_norm.clip is None


@pytest.mark.parametrize("obs_norm", [True, False])
def test_init_from_a_stored_run_compares_a_missing_key_as_what_it_built(obs_norm):
    """The committed run's model_kwargs lack obs_norm: it built a standardising MAT, so it loads into a
    config with obs_norm=true and is refused, naming the key, by one with obs_norm=false."""
    from eama.models import make_team_policy
    from eama.storage.checkpoint import CheckpointError, load_team_weights

    entry = load_checkpoint(R2 / "checkpoints" / "last.pt")["teams"]["ants"]
    kw = {k: v for k, v in entry["model_kwargs"].items() if k not in ("obs_dim", "act_dim", "n_agents")}
    dims = {k: entry["model_kwargs"][k] for k in ("obs_dim", "act_dim", "n_agents")}
    pol = make_team_policy("mat", "ants", dims, **kw, obs_norm=obs_norm)
    if obs_norm:
        load_team_weights(pol, entry, "ants")
        torch.testing.assert_close(pol.model.obs_norm.mean, entry["model_state"]["obs_norm.mean"])
    else:
        with pytest.raises(CheckpointError, match=r"checkpoint model differs from this config's \(checkpoint, config\): "
                                                  r"\{'obs_norm': \(True, False\)\}"):
            load_team_weights(pol, entry, "ants")
