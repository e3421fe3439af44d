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
