"""The committed campaigns are what their READMEs say: every run of the revision-2 campaigns was
trained in the arena whose joints hold their limits (the latest revision of its profile)."""
import json
from pathlib import Path

import pytest

from eama.envs.profiles import get_profile

ROOT = Path(__file__).resolve().parents[1]
CAMPAIGNS = sorted(p for p in (ROOT / "experiments").glob("laptop*-r2*") if p.is_dir())


def _runs(campaign: Path) -> list[Path]:
    return sorted(c.parent for c in campaign.rglob("config.json") if (c.parent / "provenance.json").is_file())


def test_there_are_revision_2_campaigns_with_runs():
    assert CAMPAIGNS and all(_runs(c) for c in CAMPAIGNS)


@pytest.mark.parametrize("campaign", CAMPAIGNS, ids=lambda p: p.name)
def test_every_run_of_a_revision_2_campaign_ran_in_the_fixed_arena(campaign):
    wrong = []
    for run in _runs(campaign):
        cfg = json.loads((run / "config.json").read_text())
        profile = get_profile(cfg["profile"])
        if cfg.get("arena_revision") != profile.revision or profile.revision < 2:
            wrong.append(f"{run.relative_to(ROOT)}: {cfg['profile']} revision {cfg.get('arena_revision')}")
    assert not wrong, wrong


def _differences(a, b, path="") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b), key=str) for d in _differences(a.get(k), b.get(k), f"{path}.{k}")]
    return [] if a == b else [path.lstrip(".")]


def test_the_compat_preset_gives_a_new_run_the_revision_2_campaigns_settings():
    """`+compat=campaign_r2` with a run's campaign command composes exactly the configuration that run
    stored (but for its folder), for every committed revision-2 3a2b run; without it, only the keys
    whose defaults changed since differ (so the sweep would refuse to pool them)."""
    from eama.schema.compose import compose_config
    from eama.schema.config import from_dict

    runs = sorted((ROOT / "experiments/laptop-r2/runs/3a2b").glob("*-s[0-9]"))
    assert len(runs) >= 16
    changed = {"algo.truncation_bootstrap", "algo.value_norm_clip", "algo.value_stats", "algo.smooth_clamp",
               *(f"teams.{t}.{a}" for t in ("ants", "bugs") for a in ("mat.obs_norm", "mlp.obs_clip"))}
    for run in runs:
        stored = from_dict(json.loads((run / "config.json").read_text())).to_dict()
        matchup, seed = run.name.rsplit("-s", 1)
        command = [f"+study={stored['study']['name']}", f"+matchup={matchup}", "scenario=3a2b", "experiment=laptop", f"seed={seed}",
                   "logger=csv", "train.update_threads=1", "logger.progress_bar=false", "logger.print_every=25",
                   "study.root=studies/laptop-r2"]
        now = compose_config([*command, "+compat=campaign_r2"]).to_dict()
        assert set(_differences(stored, now)) <= {"run_dir", "resume"}, run.name
        assert set(_differences(stored, compose_config(command).to_dict())) - {"run_dir", "resume"} == changed


def test_every_folder_holding_results_has_a_readme_that_names_its_command():
    """A campaign or run folder under experiments/ (any folder holding a run's summary.json) says in its
    README.md what was run: a `python -m eama.train` or `make train` command line."""
    folders = sorted({p.relative_to(ROOT / "experiments").parts[0] for p in (ROOT / "experiments").rglob("summary.json")})
    assert folders, "no results under experiments/"
    missing = [f for f in folders if not (ROOT / "experiments" / f / "README.md").is_file()]
    assert missing == [], f"results folders without a README.md: {missing}"
    silent = [f for f in folders if not any(cmd in (ROOT / "experiments" / f / "README.md").read_text()
                                            for cmd in ("python -m eama.train", "make train", "campaign.sh"))]
    assert silent == [], f"READMEs that name no training command: {silent}"
