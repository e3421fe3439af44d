"""experiments/scripts/crossplay_groups.py on a hand-made crossplay.json: the wins matrix and each ants group's
pooled win rate against never-met bugs, by the bugs' group, checked by hand."""
import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "scripts" / "crossplay_groups.py"


def _module():
    spec = importlib.util.spec_from_file_location("crossplay_groups", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _rec(ants, bugs, wins, cfg):
    return {"ants_run": ants, "bugs_run": bugs, "wins": wins, "episodes": 10, "co_trained": ants == bugs,
            "ants_config": cfg}


RUNS = {"mat-cur_vs_mat-cur-s0": "mat-cur", "mlp-cur_vs_mat-cur-s0": "mlp-cur", "4x-mat-cur_vs_mat-cur-s0": "mat-cur"}
WINS = {("mat-cur_vs_mat-cur-s0", "mat-cur_vs_mat-cur-s0"): 5, ("mat-cur_vs_mat-cur-s0", "mlp-cur_vs_mat-cur-s0"): 7,
        ("mat-cur_vs_mat-cur-s0", "4x-mat-cur_vs_mat-cur-s0"): 3, ("mlp-cur_vs_mat-cur-s0", "mat-cur_vs_mat-cur-s0"): 2,
        ("mlp-cur_vs_mat-cur-s0", "mlp-cur_vs_mat-cur-s0"): 6, ("mlp-cur_vs_mat-cur-s0", "4x-mat-cur_vs_mat-cur-s0"): 1,
        ("4x-mat-cur_vs_mat-cur-s0", "mat-cur_vs_mat-cur-s0"): 9, ("4x-mat-cur_vs_mat-cur-s0", "mlp-cur_vs_mat-cur-s0"): 8,
        ("4x-mat-cur_vs_mat-cur-s0", "4x-mat-cur_vs_mat-cur-s0"): 4}


def test_groups_pool_the_never_met_pairings_by_budget_and_config():
    mod = _module()
    records = [_rec(a, b, w, RUNS[a]) for (a, b), w in WINS.items()]
    g = mod.groups(records, "4x-", ("1x", "4x"))
    assert g["1x", "mat-cur", "1x"] == [7, 10] and g["1x", "mat-cur", "4x"] == [3, 10]  # co-trained 5 left out
    assert g["1x", "mat-cur", "all"] == [10, 20] and g["1x", "mlp-cur", "all"] == [3, 20]
    assert g["4x", "mat-cur", "1x"] == [17, 20] and ("4x", "mat-cur", "4x") not in g
    text = mod.tables({"pairings": records})
    assert "| 1x mat s0 | **5** | 7 | 3 |" in text and "| 4x mat s0 | 9 | 8 | **4** |" in text
    assert "| 1x mat-cur | 0.70 [0.40, 0.89] (10) | 0.30 [0.11, 0.60] (10) | 0.50 [0.30, 0.70] (20) |" in text
    assert "| 4x mat-cur | 0.85 [0.64, 0.95] (20) | - | 0.85 [0.64, 0.95] (20) |" in text


def test_a_folder_without_crossplay_json_is_named(tmp_path):
    with pytest.raises(SystemExit, match=r"crossplay.json: not readable .*expected a folder eama.crossplay wrote"):
        _module().main([str(tmp_path)])
    (tmp_path / "crossplay.json").write_text(json.dumps({"settings": {}}))
    with pytest.raises(SystemExit, match=r"not readable \(no pairings list\)"):
        _module().main([str(tmp_path)])
    (tmp_path / "crossplay.json").write_text(json.dumps({"pairings": []}))
    with pytest.raises(SystemExit):  # argparse's usage error, on stderr
        _module().main([str(tmp_path), "--labels", "1x"])
