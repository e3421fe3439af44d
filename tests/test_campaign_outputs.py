"""experiments/scripts/campaign_outputs.sh, its commands as it gives them (a PYTHON that records its arguments):
cross-play, the attribution of each finished MAT-vs-MAT run not attributed yet (seed 0's case too), the export
of the final policies' outputs only, the report with the options given."""
import os
import shlex
import subprocess
from pathlib import Path

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "scripts" / "campaign_outputs.sh"


def _run(tmp_path: Path, root: Path, env: dict[str, str] | None = None) -> list[list[str]]:
    log = tmp_path / "calls.txt"
    fake = tmp_path / "python"
    fake.write_text(f'#!/usr/bin/env bash\nprintf "%q " "$@" >> {shlex.quote(str(log))}\necho >> {shlex.quote(str(log))}\n')
    fake.chmod(0o755)
    run = subprocess.run(["bash", str(SCRIPT), str(root), str(tmp_path / "dest"), "baseline=b"], capture_output=True,
                         text=True, env={**os.environ, "PYTHON": str(fake), **(env or {})})
    assert run.returncode == 0, run.stderr
    return [shlex.split(line) for line in log.read_text().splitlines()]


def test_the_commands_it_gives(tmp_path):
    root = tmp_path / "root"
    for name, finished in (("mat-cur_vs_mat-cur-s0", True), ("mat-cur_vs_mat-cur-s1", True),
                           ("mat-cur_vs_mat-cur-s2", False), ("mlp-cur_vs_mat-cur-s0", True)):
        (root / "runs" / "3a2b" / name).mkdir(parents=True)
        if finished:
            (root / "runs" / "3a2b" / name / "summary.json").write_text("{}")
    done = root / "attribution" / "mat-cur_vs_mat-cur-s1" / "aggregate"
    done.mkdir(parents=True)
    (done / "meta.json").write_text("{}")
    calls = _run(tmp_path, root)
    dest = str(tmp_path / "dest")
    assert [c[:2] for c in calls] == [["-m", "eama.crossplay"], ["-m", "eama.attribute"], ["-m", "eama.attribute"],
                                      ["-m", "eama.results"], ["-m", "eama.report"]]
    assert f"out={dest}/crossplay_3a2b" in calls[0] and "episodes=32" in calls[0]
    s0 = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    assert {c[c.index("-m") + 1] + " " + next(a for a in c if a.startswith("mode=")) for c in calls[1:3]} == {
        "eama.attribute mode=aggregate", "eama.attribute mode=case"}
    assert all(f"checkpoint={s0}" in c for c in calls[1:3])  # s1 attributed already, s2 unfinished, MLP ants none
    assert calls[3][2:] == [f"root={root}", f"dest={dest}", "weights=mat-cur_vs_mat-cur-s0", "case_stage3=false",
                            "attribution=final"]
    assert calls[4][2:] == [f"paths={dest}", f"out={dest}/report", "baseline=b"]
    (tmp_path / "second").mkdir()
    again = _run(tmp_path / "second", root, {"ATTRIBUTION": "all", "WEIGHTS": "none"})
    assert again[-2][-2:] == ["case_stage3=false", "attribution=all"] and "weights=none" in again[-2]
