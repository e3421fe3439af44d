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


def test_a_folder_with_an_equals_sign_and_a_scenario_of_fewer_ants(script, tmp_path, capsys):
    """A label ends at the first "=" (the folder may hold one, as a sweep's out=lr=3e-4 does); a 2-ant output
    beside 3-ant ones pads its missing ant with "-" so every number stays under its column."""
    import shutil

    import numpy as np

    odd = tmp_path / "lr=3e-4"
    shutil.copytree(_folder(RUNS[0]), odd)
    two = tmp_path / "two"
    shutil.copytree(_folder(RUNS[0]), two)
    meta = json.loads((two / "meta.json").read_text())
    meta["num_ants"], meta["scenario"] = 2, "2a1b"  # the 3v2 arrays read as two ants: only the column layout matters
    (two / "meta.json").write_text(json.dumps(meta))
    with np.load(two / "attribution_aggregate.npz", allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez(two / "attribution_aggregate.npz", **arrays)
    out = script.main([f"odd={odd}", str(odd), f"two={two}"])
    rows = [ln.strip("| ").split(" | ") for ln in out.splitlines()[2:]]
    head = out.splitlines()[0].strip("| ").split(" | ")
    assert [r[0] for r in rows] == ["odd", str(odd), "two"]
    assert rows[0][1:] == rows[1][1:]  # the same output, either way given
    assert len({len(r) for r in rows}) == 1 and rows[2][head.index("Ant2 top logit")] == "-"
    assert rows[2][head.index("8a")] == "-"  # 8a is a 3a2b claim: a 2a1b output has no number for it
