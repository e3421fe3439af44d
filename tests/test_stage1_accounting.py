"""experiments/scripts/stage1_accounting.py (docs/environment.md, row 28): eama's stage-1 episode
return is the telescoped sum 10 (|p_spawn|^2 - |p_end|^2) of the positions alone, because its reward
stops at an agent's elimination and its observed position freezes there; so in each world's first
episode (the previous end being the spawn) it equals the public accounting computed from positions.
The paper profile's stage-1 term is a difference of positions too, and telescopes alike."""
import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "scripts" / "stage1_accounting.py"


@pytest.mark.parametrize("profile", ["authors", "paper"])
def test_first_episodes_agree_in_both_accountings_and_later_ones_differ(profile):
    spec = importlib.util.spec_from_file_location("stage1_accounting", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.returns("2a1b", num_envs=4, steps=700, seed=0, profile=profile)
    firsts = [(e, p) for e, p, f in zip(r["eama"], r["public"], r["first"]) if f]
    later = [(e, p) for e, p, f in zip(r["eama"], r["public"], r["first"]) if not f]
    assert len(firsts) >= 3 and later  # episodes of random actions last some hundred steps
    for e, p in firsts:  # the env's summed float32 rewards against positions: equal to rounding
        assert e == pytest.approx(p, abs=1e-3 * max(1.0, abs(p)))
    assert any(abs(e - p) > 1.0 for e, p in later)  # the previous episode's end is not this one's spawn
