"""experiments/scripts/attribution_table.py on the committed revision-2 attribution outputs: each ant's top
logit as the attribution run's own summary.txt printed it, and each claim's number as the committed
report computed it."""
import importlib.util
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "experiments" / "scripts" / "attribution_table.py"
CAMPAIGN = ROOT / "experiments" / "laptop-r2"
RUNS = [f"mat-cur_vs_mat-cur-s{s}" for s in range(3)]


def _folder(run: str) -> Path:
    return CAMPAIGN / "attribution" / run / "aggregate"


pytestmark = pytest.mark.skipif(not all(_folder(r).is_dir() for r in RUNS),
                                reason="experiments/laptop-r2/attribution is not in this checkout")


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("attribution_table", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_table_matches_the_summaries_and_the_report(script, capsys):
    out = script.main([f"{run}={_folder(run)}" for run in RUNS])
    assert capsys.readouterr().out.strip() == out
    lines = [ln for ln in out.splitlines() if ln.startswith("| mat-cur")]
    head = out.splitlines()[0].strip("| ").split(" | ")
    assert head[:4] == ["output", "Ant0 top logit", "Ant1 top logit", "Ant2 top logit"]
    report = json.loads((CAMPAIGN / "report" / "report.json").read_text())
    for run, line in zip(RUNS, lines, strict=True):
        cells = dict(zip(head, line.strip("| ").split(" | ")))
        assert cells["output"] == run
        printed = re.findall(r"^Ant\d: Stage 1 top (w_\d\d)", (_folder(run) / "summary.txt").read_text(), re.M)
        assert [cells[f"Ant{a} top logit"] for a in range(3)] == printed
        for cid in ("8a", "10a", "10b", "10c", "5.5a"):
            [c] = [c for c in report["claims"] if c["id"] == cid and c["subject"] == run]
            assert float(cells[cid]) == c["value"], (run, cid)


def test_a_case_output_or_a_missing_folder_is_refused_in_one_line(script, capsys):
    case = CAMPAIGN / "attribution" / RUNS[0] / "case"
    for arg, words in ((f"x={case}", "is a 'case' output"), ("x=/no/such/folder", "is not a folder")):
        with pytest.raises(SystemExit) as err:
            script.main([arg])
        assert err.value.code == 2 and words in capsys.readouterr().err.strip().splitlines()[-1]
