"""Cross-play's parts on hand-built inputs: how worlds split a pairing's episodes, which policy drives
which world, and the robustness table pooled by hand."""
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from eama.analysis.crossplay import Policy, Router, envs_per_pairing_for, robustness
from eama.utils.stats import wilson_interval


@pytest.mark.parametrize("episodes, wanted, expected", [
    (32, 8, 8), (7, 8, 7), (12, 5, 4), (7, 4, 1), (1, 8, 1), (32, 1, 1), (30, 100, 30)])
def test_envs_per_pairing_is_the_largest_divisor_not_above_the_wish(episodes, wanted, expected):
    assert envs_per_pairing_for(episodes, wanted) == expected
    assert episodes % expected == 0


class IndexModel(torch.nn.Module):
    """Acts its own index on every action dimension, and records the observations it was given."""

    def __init__(self, index: int) -> None:
        super().__init__()
        self.index, self.seen = index, []

    def act(self, obs, deterministic=True):
        self.seen.append(obs.clone())
        return (torch.full((*obs.shape[:-1], 2), float(self.index)),)


def _policy(team, i):
    return Policy(team, Path(f"r{i}"), f"m{i}-s0", f"c{i}", f"m{i}", 0, IndexModel(i))


def test_router_gives_each_world_the_actions_of_its_pairing():
    ants = [_policy("ants", i) for i in range(3)]
    bugs = [_policy("bugs", j) for j in range(2)]
    ants_of = np.array([0, 0, 2, 2, 1, 1])  # three pairings of two worlds each
    bugs_of = np.array([1, 1, 0, 0, 1, 1])
    W = len(ants_of)
    td = TensorDict({"ants": {"observation": torch.arange(W * 2 * 3.0).reshape(W, 2, 3)},
                     "bugs": {"observation": torch.arange(W * 1 * 3.0).reshape(W, 1, 3) + 100}}, batch_size=[W])
    Router(ants, bugs, ants_of, bugs_of)(td)
    assert td["ants", "action"][:, 0, 0].tolist() == ants_of.tolist()
    assert td["bugs", "action"][:, 0, 0].tolist() == bugs_of.tolist()
    assert td["ants", "action"].shape == (W, 2, 2) and td["bugs", "action"].shape == (W, 1, 2)
    # each model acted once, on its own worlds' observations only
    for i, p in enumerate(ants):
        (obs,) = p.model.seen
        torch.testing.assert_close(obs, td["ants", "observation"][torch.as_tensor(np.flatnonzero(ants_of == i))])
    assert [len(p.model.seen) for p in bugs] == [1, 1]


def _record(ants_config, bugs_config, co_trained, wins, episodes):
    return {"ants_config": ants_config, "bugs_config": bugs_config, "co_trained": co_trained,
            "wins": wins, "episodes": episodes}


def test_robustness_pools_wins_and_episodes_by_kind():
    records = [_record("mat-cur", "mat-cur", True, 20, 32), _record("mat-cur", "mat-cur", True, 10, 32),
               _record("mat-cur", "mat-cur", False, 30, 32), _record("mat-cur", "mlp-cur", False, 2, 32),
               _record("mlp-cur", "mat-cur", False, 8, 32)]
    text = robustness(records)
    lo, hi = wilson_interval(30, 64)  # the two co-trained pairings: 30 of 64
    assert f"| mat-cur | mat-cur | co-trained | {30 / 64:.2f} | {lo:.2f}-{hi:.2f} | 64 |" in text
    assert "| mat-cur | mat-cur | never met | 0.94 |" in text and "| mat-cur | mlp-cur | never met | 0.06 |" in text
    lo, hi = wilson_interval(32, 64)  # every bug the MAT ants never met: 30 + 2 of 64
    assert f"- mat-cur ants: 0.50 ({lo:.2f}-{hi:.2f}, 64 episodes)" in text
    assert "- mlp-cur ants: 0.25" in text and "co-trained" not in text.split("Against every bug")[1]


def test_kept_pairings_keeps_only_records_played_with_the_same_settings(tmp_path):
    import json

    from eama.analysis.crossplay import kept_pairings

    said = []
    settings = {"episodes": 32, "seed": 0}
    assert kept_pairings(tmp_path, settings, said.append) == {} and said == []  # no file: nothing to say
    path = tmp_path / "crossplay.json"
    path.write_text('{"settings": ')  # torn
    assert kept_pairings(tmp_path, settings, said.append) == {} and "unreadable" in said[-1]
    path.write_text("[1, 2]")
    assert kept_pairings(tmp_path, settings, said.append) == {} and "none recorded" in said[-1]
    rec = {"ants_run": "a-s0", "ants_digest": "x", "bugs_run": "b-s0", "bugs_digest": "y", "wins": 3}
    path.write_text(json.dumps({"settings": {"episodes": 16, "seed": 0}, "pairings": [rec]}))
    assert kept_pairings(tmp_path, settings, said.append) == {} and "episodes" in said[-1]
    path.write_text(json.dumps({"settings": settings, "pairings": [rec, {**rec, "ants_digest": ""}, "junk"]}))
    n = len(said)
    assert kept_pairings(tmp_path, settings, said.append) == {("a-s0", "x", "b-s0", "y"): rec} and len(said) == n


def test_a_cell_with_no_counted_episode_says_so():
    """Every episode of a pairing cut short by a physics reset: no rate, no division by zero."""
    text = robustness([_record("mat-cur", "mat-cur", False, 0, 0), _record("mlp-cur", "mat-cur", False, 3, 4)])
    assert "| mat-cur | mat-cur | never met | - | no episode counted | 0 |" in text
    assert "- mat-cur ants: - (no episode counted, 0 episodes)" in text and "- mlp-cur ants: 0.75" in text


def test_the_matrix_outlines_every_co_trained_pair_at_any_size(tmp_path, monkeypatch):
    """21 x 21 runs (441 cells: too many for the numbers): the 21 co-trained cells are still marked."""
    from types import SimpleNamespace

    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    from eama.analysis.crossplay_outputs import plot_matrix

    runs = [SimpleNamespace(run=f"r{k}", run_name=f"r{k}", config="mat-cur") for k in range(21)]
    records = [{"ants_run": a.run_name, "bugs_run": b.run_name, "ants_win_rate": 0.5} for a in runs for b in runs]
    figures = []
    monkeypatch.setattr(plt, "close", figures.append)
    plot_matrix(records, runs, runs, tmp_path / "m.png", "t")
    ax = figures[0].axes[0]
    boxes = [(p.get_x(), p.get_y()) for p in ax.patches if isinstance(p, Rectangle)]
    assert sorted(boxes) == [(k - 0.5, k - 0.5) for k in range(21)] and not ax.texts
    assert "outlined: co-trained pair" in ax.get_title()


def test_the_committed_campaign_keeps_its_cross_play_without_the_weights():
    """experiments/laptop-r2 keeps one run's weights: the other 20 play by their policies.json, whose digests
    (the export's, from the weights) are the ones its crossplay.json recorded when the pairings were played
    with the weights; the one run with weights gets them from its checkpoint. Every pairing is kept."""
    import json
    from pathlib import Path

    from eama.analysis.crossplay import collect_runs, kept_pairings, load_policies, play_settings

    campaign = Path(__file__).resolve().parents[1] / "experiments/laptop-r2"
    runs = collect_runs([campaign], log=lambda msg: None)
    ants, bugs, scen, arena = load_policies(runs, scenario="3a2b")
    assert len(ants) == len(bugs) == 21 and sum(p.model is not None for p in ants) == 1
    doc = json.loads((campaign / "crossplay_3a2b" / "crossplay.json").read_text())
    recorded = {(r["ants_run"], "ants"): r["ants_digest"] for r in doc["pairings"]}
    recorded.update({(r["bugs_run"], "bugs"): r["bugs_digest"] for r in doc["pairings"]})
    assert {(p.run_name, p.team): p.digest for p in ants + bugs} == recorded
    settings = play_settings(scen, arena, 32, doc["settings"]["envs_per_pairing"], 0, True, False)
    kept = kept_pairings(campaign / "crossplay_3a2b", settings, log=lambda msg: None)
    assert len(kept) == 441 and all((a.run_name, a.digest, b.run_name, b.digest) in kept for a in ants for b in bugs)


def test_a_run_without_weights_or_policies_is_named_with_where_its_weights_are(tmp_path):
    """A run folder holding neither checkpoints/last.pt nor policies.json (an export before policies.json):
    cross-play names both and the script that brings the weights back, not a bare checkpoint error."""
    import shutil
    from pathlib import Path

    from eama.analysis.crossplay import CrossplayError, load_policies

    run = tmp_path / "mat-cur_vs_mat-cur-s1"
    shutil.copytree(Path(__file__).resolve().parents[1] / "experiments/laptop-r2/runs/3a2b/mat-cur_vs_mat-cur-s1", run)
    (run / "policies.json").unlink()
    with pytest.raises(CrossplayError, match=r"has neither checkpoints/last.pt nor policies.json .*restore_weights.sh "
                                             r"<campaign folder>"):
        load_policies([run])
