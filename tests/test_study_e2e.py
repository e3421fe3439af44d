"""A smoke study end to end: sweep (submitit's local executor) -> kill and resume -> report -> cross-play,
with the formation metrics of the evaluation episodes; and the bad inputs of each tool."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from eama.storage.metrics_log import read_metrics
from eama.training.experiment import Experiment

ROOT = Path(__file__).resolve().parent.parent
SMALL = ["teams.ants.mat.d_model=16", "teams.bugs.mat.d_model=16", "teams.ants.mat.d_ff=32", "teams.bugs.mat.d_ff=32",
         "teams.ants.mlp.hidden=[32]", "teams.bugs.mlp.hidden=[32]"]


def _train(*args):
    return subprocess.run([sys.executable, "-m", "eama.train", "-m", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    root = tmp_path_factory.mktemp("studies")
    # 1. One study, two jobs in parallel through submitit's local executor (as on SLURM with submitit_slurm).
    r = _train("+study=arch_ablation", "experiment=smoke", "scenario=2a1b", "seed=0", f"study.root={root}",
               "hydra/launcher=submitit_local", *SMALL)
    assert r.returncode == 0, r.stderr[-3000:]
    # 2. Another study whose sweep is killed: one of its jobs dies in epoch 3 (after its epoch-2 checkpoint) ...
    from eama.schema.compose import compose_config
    from eama.studies.sweep import run_study_job

    robust = ["+study=arch_robustness", "experiment=smoke", "scenario=2a1b", "seed=0", f"study.root={root}",
              "train.epochs=4", *SMALL]
    real_log = Experiment.log

    def dying_log(self, metrics, phase):
        if self.counters["epoch"] == 3 and "time/collect_s" in metrics:
            raise KeyboardInterrupt
        real_log(self, metrics, phase)

    Experiment.log = dying_log
    try:
        with pytest.raises(KeyboardInterrupt):
            run_study_job(compose_config([*robust, "+matchup=mat-cur_vs_mat-cur"]))
    finally:
        Experiment.log = real_log
    killed = root / "runs" / "2a1b" / "mat-cur_vs_mat-cur-s0"
    assert not (killed / "summary.json").exists() and (killed / "checkpoints" / "last.pt").is_file()
    # ... and the same command is run again: it resumes the killed run and starts the one never begun.
    r2 = _train(*robust)
    assert r2.returncode == 0, r2.stderr[-3000:]
    return {"root": root, "sweep": r, "resume": r2, "robust": robust}


def test_sigterm_stops_the_sweep_after_its_epoch_and_the_same_command_resumes(tmp_path):
    """SIGTERM (a scheduler's warning, eama/utils/signals.py): the run in progress ends its epoch, writes last.pt
    and no summary, the sweep starts no further job and exits 143; the same command resumes that epoch."""
    import signal
    import time

    import torch

    root = tmp_path / "studies"
    args = ["+study=arch_ablation", "experiment=smoke", "scenario=2a1b", "seed=0", f"study.root={root}",
            "train.epochs=12", *SMALL]
    pool = root / "runs" / "2a1b"

    def logged(run):
        try:
            return max((e for e, _ in read_metrics(run).get("time/collect_s", [])), default=0)
        except (OSError, ValueError, KeyError):  # not there yet, or a line being written
            return 0

    p = subprocess.Popen([sys.executable, "-m", "eama.train", "-m", *args], cwd=ROOT, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 240
    while time.time() < deadline and p.poll() is None and not any(logged(r) >= 2 for r in pool.glob("*-s0")):
        time.sleep(0.05)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=240)
    assert p.returncode == 128 + signal.SIGTERM, err[-3000:]
    assert "SIGTERM received: stopping after this epoch" in err
    (run,) = pool.glob("*-s0")  # the sweep's second job never started
    assert not (run / "summary.json").exists()
    epoch = logged(run)
    assert 2 <= epoch < 12
    ck = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert ck["counters"]["epoch"] == epoch  # stopped at an epoch's end: nothing trained is lost
    again = _train(*args)
    assert again.returncode == 0, again.stderr[-3000:]
    assert f"resuming {run.resolve()}/checkpoints/last.pt at epoch {epoch} " in again.stderr
    assert "dropped" not in again.stderr  # no row was logged after the checkpoint
    assert len([r for r in pool.glob("*-s0") if (r / "summary.json").is_file()]) == 2


def test_sweep_places_every_run_once_and_records_its_code(campaign):
    root = campaign["root"]
    pool = root / "runs" / "2a1b"
    assert sorted(p.name for p in pool.iterdir() if not p.name.startswith(".")) == [
        "mat-cur_vs_mat-cur-s0", "mat-cur_vs_mlp-cur-s0", "mlp-cur_vs_mat-cur-s0", "mlp-cur_vs_mlp-cur-s0"]
    assert "Submitit 'local' sweep output dir" in campaign["sweep"].stdout
    for study, runs in (("arch_ablation", ["mat-cur_vs_mlp-cur-s0", "mlp-cur_vs_mlp-cur-s0"]),
                        ("arch_robustness", ["mat-cur_vs_mat-cur-s0", "mlp-cur_vs_mat-cur-s0"])):
        folder = root / study / "2a1b"
        assert (folder / "study.json").is_file()
        for name in runs:
            assert (folder / name).is_symlink() and (folder / name).resolve() == (pool / name).resolve()
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    for run in pool.glob("*-s0"):
        summary = json.loads((run / "summary.json").read_text())
        assert summary["code"]["commit"] == head and "dirty" in summary["code"]
        # Formation metrics of the evaluation episodes are logged as eval/formation/*.
        m = read_metrics(run)
        assert {"eval/formation/spacing", "eval/formation/coverage", "eval/formation/multi_contact",
                "eval/formation/joint_push", "eval/formation/episodes"} <= set(m)


def test_killed_sweep_resumes_and_nothing_runs_twice(campaign):
    from eama.schema.compose import compose_config
    from eama.studies.sweep import run_study_job

    root = campaign["root"]
    killed = root / "runs" / "2a1b" / "mat-cur_vs_mat-cur-s0"
    err = campaign["resume"].stderr
    assert "mat-cur_vs_mat-cur-s0: resuming from checkpoints/last.pt" in err
    assert "mlp-cur_vs_mat-cur-s0: starting" in err
    epochs = [e for e, _ in read_metrics(killed)["train/ants/loss_objective"]]
    assert epochs == [1, 2, 3, 4]  # epoch 3 was logged again after the resume, once
    assert [s["start_epoch"] for s in json.loads((killed / "provenance.json").read_text())["sessions"]] == [0, 2]
    # A third time: every job is finished and skipped, nothing is written.
    before = {p: p.stat().st_mtime_ns for p in killed.rglob("*") if p.is_file()}
    for matchup in ("mat-cur_vs_mat-cur", "mlp-cur_vs_mat-cur"):
        s = run_study_job(compose_config([*campaign["robust"], f"+matchup={matchup}"]))
        assert s["skipped"] == "finished"
    assert {p: p.stat().st_mtime_ns for p in killed.rglob("*") if p.is_file()} == before


def test_report_figures_claims_and_formation(campaign, tmp_path):
    from eama.report import main

    doc = main(["paths=" + str(campaign["root"]), "out=" + str(tmp_path / "rep")])
    for key in ("stage1_2a1b", "stage2_2a1b", "report", "json"):
        assert Path(doc["files"][key]).is_file()
    claims = {c["id"]: c for c in doc["claims"]}
    assert set(claims) == {"12e", "12f", "12g", "12h", "12i", "13d", "13e", "13f", "13g", "13h", "13i"}  # 2a1b architecture
    for c in claims.values():  # smoke budget: never judged against the paper, but measured
        assert c["verdict"] == "not comparable" and "budget" in c["note"] and c["seeds"] == 1
        assert c["frames"] > 0 and c["value"] == c["value"]
        if c["metric"] == "stage2_win_rate":  # deterministic evaluation beside the training rate: k/n of 2 episodes
            assert c["eval"].endswith("/2)")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "## The paper's claims" in md and "Formation metrics" in md and "deterministic eval win rate" in md
    cond = {(c["study"], c["condition"]): c for c in doc["conditions"]}
    mat = cond[("arch_ablation", "MAT ants")]
    assert mat["eval_episodes"] == 2 and mat["formation"]["spacing"][0] > 0
    # 13d / 13f by hand: the training win rate over the last 10% of stage 2 (smoke: 2 epochs, stage 2 is epoch 2),
    # of the one seed's MAT / MLP ants against MLP bugs; judged, the paper's ~0.9 / ~0.35 +- 0.1.
    runs = campaign["root"] / "runs" / "2a1b"
    for cid, run in (("13d", "mat-cur_vs_mlp-cur-s0"), ("13f", "mlp-cur_vs_mlp-cur-s0")):
        [rate] = [v for e, v in read_metrics(runs / run)["collection/ants_win_rate"] if e == 2]
        assert claims[cid]["value"] == pytest.approx(rate), cid
    assert claims["13h"]["value"] == pytest.approx(claims["13d"]["value"] - claims["13f"]["value"])  # the gap
    judged = main(["paths=" + str(campaign["root"] / "arch_ablation"), "out=" + str(tmp_path / "rep2"), "judge_any_budget=true"])
    verdicts = {c["id"]: c["verdict"] for c in judged["claims"]}
    for cid, paper in (("13d", 0.9), ("13f", 0.35)):
        assert verdicts[cid] == ("agree" if abs(claims[cid]["value"] - paper) <= 0.1 else "disagree"), cid
    assert set(verdicts.values()) <= {"agree", "disagree"}


def test_crossplay_every_ants_policy_against_every_bugs_policy(campaign, tmp_path):
    from eama.crossplay import main

    res = main(["paths=" + str(campaign["root"]), "episodes=2", "envs_per_pairing=2", "bootstrap=20",
                "out=" + str(tmp_path / "xp")])
    assert len(res["ants"]) == len(res["bugs"]) == 4 and len(res["records"]) == 16  # the shared run counted once
    assert all(r["episodes"] == 2 and r["wins"] + r["draws"] + r["losses"] == 2 for r in res["records"])
    assert sum(r["co_trained"] for r in res["records"]) == 4
    assert all(r["ants_win_rate"] == r["wins"] / r["episodes"] for r in res["records"])
    for key in ("matrix", "ratings_md", "ratings_png", "robustness", "csv", "json"):
        assert Path(res["files"][key]).is_file()
    from PIL import Image

    for key in ("matrix", "ratings_png"):  # written for git: palette PNGs
        with Image.open(res["files"][key]) as im:
            assert im.mode == "P", key
    ratings = Path(res["files"]["ratings_md"]).read_text()
    assert ratings.count("| ants |") == 4 and ratings.count("| bugs |") == 4 and "Side term h" in ratings
    assert "never met" in Path(res["files"]["robustness"]).read_text()


def test_crossplay_plays_only_the_pairings_it_has_not_played(campaign, tmp_path, capsys):
    """A pairing already in --out with the same policies and settings is kept; new policies, other
    settings or --fresh play again."""
    from eama.crossplay import main

    args = ["episodes=2", "envs_per_pairing=2", "bootstrap=5", "out=" + str(tmp_path / "xp")]
    part = main(["paths=" + str(campaign["root"] / "arch_ablation"), *args])  # 2 runs: 2 ants x 2 bugs
    assert (part["played"], part["kept"]) == (4, 0)
    whole = main(["paths=" + str(campaign["root"]), *args])
    assert (whole["played"], whole["kept"]) == (12, 4) and len(whole["records"]) == 16
    first = {(r["ants_run"], r["bugs_run"]): r for r in part["records"]}
    assert [r for r in whole["records"] if (r["ants_run"], r["bugs_run"]) in first] == list(first.values())
    again = main(["paths=" + str(campaign["root"]), *args])
    assert (again["played"], again["kept"]) == (0, 16) and again["records"] == whole["records"]
    capsys.readouterr()
    narrower = main(["paths=" + str(campaign["root"] / "arch_ablation"), *args])  # out= then holds these 4 only: said so
    assert (narrower["played"], narrower["kept"]) == (0, 4) and "12 pairing(s) in" in capsys.readouterr().err
    assert main(["paths=" + str(campaign["root"]), *args, "seed=1"])["played"] == 16
    assert main(["paths=" + str(campaign["root"] / "arch_ablation"), *args, "seed=1", "fresh=true"])["played"] == 4


def test_crossplay_replays_a_changed_policy_and_keeps_the_batches_a_crash_spared(campaign, tmp_path, monkeypatch):
    """The weights are part of a pairing's key: one run's ants changed replay exactly that ants' row.
    crossplay.json is written after each batch: a call that dies in its second batch keeps the first."""
    import torch

    import eama.envs
    from eama.crossplay import main

    root = tmp_path / "studies"
    shutil.copytree(campaign["root"], root, symlinks=True)
    args = ["episodes=2", "envs_per_pairing=2", "bootstrap=5", "out=" + str(tmp_path / "xp")]
    assert main(["paths=" + str(root), *args])["played"] == 16
    ck_path = root / "runs" / "2a1b" / "mlp-cur_vs_mlp-cur-s0" / "checkpoints" / "last.pt"
    ck = torch.load(ck_path, weights_only=False)
    state = ck["teams"]["ants"]["model_state"]
    name = next(k for k, v in state.items() if v.is_floating_point())
    state[name] = state[name] + 1e-3
    torch.save(ck, ck_path)
    again = main(["paths=" + str(root), *args])
    assert (again["played"], again["kept"]) == (4, 12)  # the changed ants against the 4 bugs
    # two pairings per batch (4 worlds of 2); the second batch dies
    real, calls = eama.envs.make_env, []

    def dying(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("killed in batch 2")
        return real(*a, **k)

    monkeypatch.setattr(eama.envs, "make_env", dying)
    part = ["paths=" + str(root / "arch_ablation"), "episodes=2", "envs_per_pairing=2", "bootstrap=5",
            "max_worlds=4", "out=" + str(tmp_path / "xp2")]
    with pytest.raises(RuntimeError, match="killed in batch 2"):
        main(part)
    saved = json.loads((tmp_path / "xp2" / "crossplay.json").read_text())
    assert saved["complete"] is False and len(saved["pairings"]) == 2
    monkeypatch.setattr(eama.envs, "make_env", real)
    resumed = main(part)
    assert (resumed["played"], resumed["kept"]) == (2, 2)
    assert json.loads((tmp_path / "xp2" / "crossplay.json").read_text())["complete"] is True


def test_weights_digest_tells_weights_apart_not_copies():
    import copy

    import torch

    from eama.analysis.crossplay import weights_digest

    a = torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.Tanh(), torch.nn.Linear(2, 1))
    b = copy.deepcopy(a)
    assert weights_digest(a) == weights_digest(b)
    with torch.no_grad():
        b[2].bias.add_(1e-6)
    assert weights_digest(a) != weights_digest(b)
    c = torch.nn.Sequential(torch.nn.Linear(3, 2), torch.nn.Tanh(), torch.nn.Linear(2, 1))
    c.load_state_dict({k: v.double().float() for k, v in a.state_dict().items()})
    assert weights_digest(c) == weights_digest(a)


def test_bad_inputs_name_what_is_wrong(campaign, tmp_path):
    from eama.analysis.crossplay import CrossplayError, collect_runs, load_policies
    from eama.analysis.data import ReportError, load_run
    from eama.report import main as report_main

    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(SystemExit, match="holds no study"):
        report_main(["paths=" + str(empty)])
    with pytest.raises(CrossplayError, match="holds no runs"):
        collect_runs([empty])
    # A run with a metric missing.
    run = tmp_path / "broken"
    shutil.copytree(campaign["root"] / "runs" / "2a1b" / "mat-cur_vs_mlp-cur-s0", run)
    lines = (run / "metrics.csv").read_text().splitlines()
    (run / "metrics.csv").write_text("\n".join(x for x in lines if ",collection/ants_win_rate," not in x) + "\n")
    with pytest.raises(ReportError, match=r"broken.*has no collection/ants_win_rate in epochs 2-2"):
        load_run(run)
    # A run whose stage 1 finished no episode has no stage-1 reward: said so, not blamed on old code.
    shutil.rmtree(run)
    shutil.copytree(campaign["root"] / "runs" / "2a1b" / "mat-cur_vs_mlp-cur-s0", run)
    kept = [x for x in (run / "metrics.csv").read_text().splitlines() if "episode_reward," not in x]  # none logged
    kept = [(x.rsplit(",", 1)[0] + ",0" if ",collection/episodes_finished," in x else x) for x in kept]
    (run / "metrics.csv").write_text("\n".join(kept) + "\n")
    with pytest.raises(ReportError, match=r"broken.*no episode finished in any of them"):
        load_run(run)
    # A config.json this code cannot read, a study.json cut short: errors naming the file.
    cfg = json.loads((run / "config.json").read_text())
    cfg["train"]["new_knob"] = 1
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ReportError, match=r"run '.*broken': .*new_knob"):
        load_run(run)
    study = tmp_path / "study"
    shutil.copytree(campaign["root"] / "arch_ablation" / "2a1b", study, ignore=shutil.ignore_patterns("report*"))
    text = (study / "study.json").read_text()
    (study / "study.json").write_text(text[: len(text) // 2])
    with pytest.raises(SystemExit, match=r"study.json: not valid JSON"):
        report_main(["paths=" + str(study)])
    (study / "study.json").write_text(json.dumps({k: v for k, v in json.loads(text).items() if k != "pool"}))
    with pytest.raises(SystemExit, match=r"study.json: lacks pool"):
        report_main(["paths=" + str(study)])
    # Runs of two scenarios in one cross-play.
    other = Experiment.from_overrides(["experiment=smoke", "scenario=3a1b", "arch=mlp", f"run_dir={tmp_path / 'x3a1b'}",
                                       "eval.episodes=0", *SMALL])
    other.run()
    runs = collect_runs([campaign["root"] / "arch_ablation" / "2a1b", tmp_path / "x3a1b"])
    with pytest.raises(CrossplayError, match=r"different scenarios cannot meet: (2a1b|3a1b) .*(3a1b|2a1b)"):
        load_policies(runs)
    # Each scenario's pool names its runs alike (experiments/laptop-r1/runs/2a1b/X-s0 and runs/3a2b/X-s0): a root
    # holding both plays one scenario with --scenario, however the names coincide.
    twin = tmp_path / "pool3a1b" / "mat-cur_vs_mlp-cur-s0"
    shutil.copytree(tmp_path / "x3a1b", twin)
    both = collect_runs([campaign["root"] / "arch_ablation" / "2a1b", twin.parent])
    assert sorted(r.name for r in both).count("mat-cur_vs_mlp-cur-s0") == 2
    ants, _, scen, _ = load_policies(both, scenario="2a1b")
    assert scen == "2a1b" and sorted(p.run_name for p in ants) == ["mat-cur_vs_mlp-cur-s0", "mlp-cur_vs_mlp-cur-s0"]
    ants, _, scen, _ = load_policies(both, scenario="3a1b")
    assert scen == "3a1b" and [p.run for p in ants] == [twin]
    # A study job whose folder holds a run with other settings.
    r = _train(*campaign["robust"][:-len(SMALL)], "train.epochs=6", *SMALL)
    assert r.returncode != 0 and "holds a run made with other settings (train.epochs: 4 there, 6 now)" in r.stderr


def test_exported_results_report_and_crossplay_like_the_pool(campaign, tmp_path):
    """eama.results copies what git should keep: the report and cross-play read the export as they read
    the study root, and the exported weights (weights=all) carry no optimiser state."""
    import torch

    from eama.crossplay import main as crossplay_main
    from eama.report import main as report_main
    from eama.studies.export import export

    out = export(campaign["root"], tmp_path / "results", weights="all")
    assert len(out["exported"]) == 4 and out["unfinished"] == []
    ck = torch.load(tmp_path / "results" / out["exported"][0] / "checkpoints" / "last.pt", weights_only=False)
    assert all("optimizer_state" not in e and "model_state" in e for e in ck["teams"].values())
    # Metrics go compact: metrics.csv.gz, wide (a column per metric), read alike; exported again, the same bytes.
    import gzip

    from eama.storage.metrics_log import HEADER, read_metrics

    for rel in out["exported"]:
        there, pool = tmp_path / "results" / rel, campaign["root"] / rel
        assert not (there / "metrics.csv").exists()
        header = gzip.decompress((there / "metrics.csv.gz").read_bytes()).decode().split("\n", 1)[0].split(",")
        assert header[:3] == HEADER[:3] and "collection/ants_win_rate" in header
        assert read_metrics(there) == read_metrics(pool)
    compact = (tmp_path / "results" / out["exported"][0] / "metrics.csv.gz").read_bytes()
    export(campaign["root"], tmp_path / "results", weights="all")
    assert (tmp_path / "results" / out["exported"][0] / "metrics.csv.gz").read_bytes() == compact
    # Exported again, the weights are byte-identical (git sees no change in committed results); torch names the
    # archive inside after the file it is saved to, which the committed exports have as "last/".
    import zipfile

    first = tmp_path / "results" / out["exported"][0] / "checkpoints" / "last.pt"
    before = first.read_bytes()
    export(campaign["root"], tmp_path / "results", weights="all")
    assert first.read_bytes() == before and zipfile.ZipFile(first).namelist()[0].startswith("last/")
    assert not list((tmp_path / "results").rglob("*.tmp"))
    a = report_main(["paths=" + str(campaign["root"]), "out=" + str(tmp_path / "rep_pool")])
    b = report_main(["paths=" + str(tmp_path / "results"), "out=" + str(tmp_path / "rep_export")])
    assert [(c["id"], c["value"]) for c in a["claims"]] == [(c["id"], c["value"]) for c in b["claims"]]
    res = crossplay_main(["paths=" + str(tmp_path / "results"), "episodes=2", "envs_per_pairing=2", "bootstrap=5",
                          "out=" + str(tmp_path / "xp")])
    assert len(res["records"]) == 16
    # The pool's policies are the export's (same weights): cross-play of the pool keeps every pairing.
    pool = crossplay_main(["paths=" + str(campaign["root"]), "episodes=2", "envs_per_pairing=2", "bootstrap=5",
                           "out=" + str(tmp_path / "xp")])
    assert (pool["played"], pool["kept"]) == (0, 16) and pool["records"] == res["records"]
    # Exported again: the same runs, nothing listed as replaced; an export whose run was trained again since
    # (here: its old summary differs) is replaced by the new one and listed.
    assert export(campaign["root"], tmp_path / "results", weights="all")["replaced"] == []
    old = tmp_path / "results" / out["exported"][1] / "summary.json"
    old.write_text(old.read_text().replace('"phases"', '"phases_of_an_older_training"', 1))
    again = export(campaign["root"], tmp_path / "results", weights="all")
    assert again["replaced"] == [out["exported"][1]] and again["exported"] == out["exported"]
    trained = json.loads((campaign["root"] / out["exported"][1] / "summary.json").read_text())
    assert json.loads(old.read_text())["counters"] == trained["counters"] and json.loads(old.read_text())["run_dir"] == "."
    with pytest.raises(SystemExit, match="holds no run pool"):
        export(tmp_path / "nothing", tmp_path / "x")


def test_crossplay_of_an_export_without_weights_keeps_its_pairings_by_policies_json(campaign, tmp_path):
    """weights=none: each exported run's policies.json holds the digests cross-play computes from the pool's
    weights, so cross-play of the export keeps the pool's pairings; a pairing to play (out= new, a run
    trained again) stops before anything is played, naming the runs and where their weights are."""
    from eama.analysis.crossplay import CrossplayError, load_policies, weights_digest
    from eama.crossplay import main as crossplay_main
    from eama.storage.checkpoint import load_checkpoint, team_model
    from eama.studies.export import export
    from eama.studies.policies import model_spec, read_policies

    out = export(campaign["root"], tmp_path / "results")  # weights=none, the default
    assert len(out["exported"]) == 4 and not list((tmp_path / "results").rglob("*.pt"))
    for rel in out["exported"]:  # the digest, computed here from the pool's checkpoint
        ck = load_checkpoint(campaign["root"] / rel / "checkpoints" / "last.pt")
        card = read_policies(tmp_path / "results" / rel)
        assert {t: card["teams"][t]["digest"] for t in ("ants", "bugs")} == {
            t: weights_digest(team_model(ck, t)[0], model_spec(ck["teams"][t])) for t in ("ants", "bugs")}
        assert card["matchup"] + f"-s{card['seed']}" == Path(rel).name and card["scenario"] == "2a1b"
    before = (tmp_path / "results" / out["exported"][0] / "policies.json").read_bytes()
    export(campaign["root"], tmp_path / "results")
    assert (tmp_path / "results" / out["exported"][0] / "policies.json").read_bytes() == before
    args = ["episodes=2", "envs_per_pairing=2", "bootstrap=5"]
    pool = crossplay_main(["paths=" + str(campaign["root"]), *args, "out=" + str(tmp_path / "xp")])
    assert pool["played"] == 16
    kept = crossplay_main(["paths=" + str(tmp_path / "results"), *args, "out=" + str(tmp_path / "xp")])
    assert (kept["played"], kept["kept"]) == (0, 16) and kept["records"] == pool["records"]
    ants, _, _, _ = load_policies([tmp_path / "results" / rel for rel in out["exported"]])
    assert all(p.model is None for p in ants)
    with pytest.raises(SystemExit, match=r"16 pairing\(s\) are to be played \(0 kept\) and 4 of their runs have no "
                                             r"checkpoints/last.pt .*restore_weights.sh"):
        crossplay_main(["paths=" + str(tmp_path / "results"), *args, "out=" + str(tmp_path / "new")])
    assert not (tmp_path / "new" / "crossplay.json").exists()
    card_file = tmp_path / "results" / out["exported"][0] / "policies.json"  # as if trained again
    card = json.loads(card_file.read_text())
    card["teams"]["ants"]["digest"] = "0" * 16
    card_file.write_text(json.dumps(card))
    with pytest.raises(SystemExit, match=r"4 pairing\(s\) are to be played \(12 kept\) and 4 of their runs"):
        crossplay_main(["paths=" + str(tmp_path / "results"), *args, "out=" + str(tmp_path / "xp")])
    shutil.copytree(campaign["root"] / out["exported"][0] / "checkpoints", card_file.parent / "checkpoints")
    with pytest.raises(CrossplayError, match=r"checkpoints/last.pt is not the policy its policies.json describes"):
        load_policies([card_file.parent])  # weights of another training than the card's: not played under its name
    shutil.rmtree(card_file.parent / "checkpoints")
    card_file.write_text(json.dumps({k: v for k, v in card.items() if k != "matchup"}))
    with pytest.raises(CrossplayError, match=r"policies.json': lacks matchup"):
        load_policies([card_file.parent])
    card_file.write_text("{")
    with pytest.raises(CrossplayError, match=r"policies.json': not readable JSON"):
        load_policies([card_file.parent])
    card_file.write_text(json.dumps({**card, "seed": "0", "arena": []}))
    with pytest.raises(CrossplayError, match=r"policies.json': arena is not a mapping, seed is not an integer"):
        load_policies([card_file.parent])


def test_a_campaign_in_progress_reports_what_has_run(campaign, tmp_path):
    """A root whose later study has no run yet (a campaign in progress) is reported without it; that
    study folder alone is an error naming it."""
    from eama.analysis.data import NoRunsYet
    from eama.analysis.report import report

    root = tmp_path / "root"
    shutil.copytree(campaign["root"], root, symlinks=True)
    later = root / "curriculum_ablation" / "2a1b"
    later.mkdir(parents=True)
    doc = json.loads((root / "arch_ablation" / "2a1b" / "study.json").read_text())
    doc.update(study="curriculum_ablation", conditions={"mlp-cur_vs_mlp-composite": "curriculum ants",
                                                       "mlp-composite_vs_mlp-composite": "non-curriculum ants"})
    (later / "study.json").write_text(json.dumps(doc))
    partial = root / "curriculum_robustness" / "2a1b"  # one condition has run, the other not yet
    partial.mkdir(parents=True)
    doc.update(study="curriculum_robustness", conditions={"mlp-cur_vs_mlp-cur": "curriculum ants",
                                                         "mlp-composite_vs_mlp-cur": "non-curriculum ants"})
    (partial / "study.json").write_text(json.dumps(doc))
    old_run = root / "runs" / "2a1b" / "mlp-cur_vs_mlp-cur-s0"  # as if from before time/cpu_s, of unknown cores
    (old_run / "provenance.json").unlink()
    lines = (old_run / "metrics.csv").read_text().splitlines()
    (old_run / "metrics.csv").write_text("\n".join(x for x in lines if ",time/cpu_s," not in x) + "\n")
    out = report([root], tmp_path / "rep")
    assert {s["name"] for s in out["studies"]} == {"arch_ablation", "arch_robustness", "curriculum_robustness"}
    md = (tmp_path / "rep" / "report.md").read_text()
    doc = json.loads((tmp_path / "rep" / "report.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert any(c["lo"] is None for c in doc["claims"])  # one seed or none: no interval, null (not NaN)
    # the condition without runs: nothing measured, no compute (not "0 CPU-s")
    assert "| 2a1b | curriculum_robustness | non-curriculum ants | mlp-composite_vs_mlp-cur | 0 | - | - | - | - | - |" in md
    assert "## Studies with no finished run yet (left out)\n\n- curriculum_ablation/2a1b" in md
    cpu_h = sum(sum(v for _, v in read_metrics(r)["time/cpu_s"]) for r in root.glob("runs/2a1b/*-s0")
                if r != old_run and (r / "summary.json").is_file())
    assert "4 finished runs" in md and f"{cpu_h:.0f} CPU-s measured (3 runs); 1 run(s) of unknown cores not counted." in md
    with pytest.raises(NoRunsYet, match="curriculum_ablation/2a1b' has no runs yet"):
        report([later], tmp_path / "rep2")
    # Its first run starts (logged to epoch 1, no summary.json): the study is still left out, not a failure
    # of the whole report, and its run is listed with how far it got.
    started = root / "runs" / "2a1b" / "mlp-composite_vs_mlp-composite-s0"
    started.mkdir()
    shutil.copy(old_run / "config.json", started / "config.json")
    rows = (old_run / "metrics.csv").read_text().splitlines()
    (started / "metrics.csv").write_text("\n".join([rows[0]] + [x for x in rows[1:] if x.split(",")[0] == "1"]) + "\n")
    again = report([root], tmp_path / "rep3")
    assert {s["name"] for s in again["studies"]} == {"arch_ablation", "arch_robustness", "curriculum_robustness"}
    md = (tmp_path / "rep3" / "report.md").read_text()
    assert "## Studies with no finished run yet (left out)\n\n- curriculum_ablation/2a1b" in md
    epochs = json.loads((old_run / "config.json").read_text())["train"]["epochs"]
    assert (f"- curriculum_ablation/2a1b, non-curriculum ants: mlp-composite_vs_mlp-composite-s0, logged to epoch 1 "
            f"of {epochs} (stopped)") in md
    assert [u["run"] for u in again["unfinished"]] == ["mlp-composite_vs_mlp-composite-s0"]
    with pytest.raises(NoRunsYet, match="curriculum_ablation/2a1b' has no finished run"):
        report([later], tmp_path / "rep4")


def test_a_moved_study_names_where_its_runs_are_now(campaign, tmp_path):
    """summary.json stores absolute paths; a copied pool (results/ into a new worktree) is skipped as
    finished and reports its own folder, not the one it was trained in."""
    from eama.schema.compose import compose_config
    from eama.studies.sweep import run_study_job

    moved = tmp_path / "moved"
    shutil.copytree(campaign["root"], moved, symlinks=True)
    run = moved / "runs" / "2a1b" / "mat-cur_vs_mat-cur-s0"
    stored = json.loads((run / "summary.json").read_text())
    assert stored["run_dir"] == str(campaign["root"] / "runs" / "2a1b" / "mat-cur_vs_mat-cur-s0")
    robust = [a if not a.startswith("study.root=") else f"study.root={moved}" for a in campaign["robust"]]
    s = run_study_job(compose_config([*robust, "+matchup=mat-cur_vs_mat-cur"]))
    assert s["skipped"] == "finished" and s["run_dir"] == str(run)
    assert s["checkpoint"] == str(run / "checkpoints" / "last.pt") and Path(s["checkpoint"]).is_file()
    assert [p["checkpoint"] for p in s["phases"]] == [str(run / "checkpoints" / f"{p['name']}.pt") for p in s["phases"]]
    assert json.loads((run / "summary.json").read_text()) == stored  # the file itself is left as it was


def test_relocate_summary_rebases_only_paths_under_the_old_folder():
    from eama.storage.run_folder import relocate_summary

    old = {"run_dir": "/a/runs/x", "checkpoint": "/a/runs/x/checkpoints/last.pt", "other": "/a/runs/xy/f",
           "video": {"strip": "/a/runs/x/s.png"}, "phases": [{"checkpoint": "/a/runs/x/c/p.pt"}], "n": 3}
    new = relocate_summary(old, Path("/b/y"))
    assert new == {"run_dir": "/b/y", "checkpoint": "/b/y/checkpoints/last.pt", "other": "/a/runs/xy/f",
                   "video": {"strip": "/b/y/s.png"}, "phases": [{"checkpoint": "/b/y/c/p.pt"}], "n": 3}
    assert relocate_summary(old, Path("/a/runs/x")) is old


def test_crossplay_needs_one_arena_but_not_one_thread_count(campaign, tmp_path):
    """Runs trained with another physics.nthread (another machine) play one game; another ring radius
    is another arena, refused with the key named."""
    import torch

    from eama.analysis.crossplay import CrossplayError, load_policies

    pool = campaign["root"] / "runs" / "2a1b"
    names = ("mat-cur_vs_mlp-cur-s0", "mlp-cur_vs_mlp-cur-s0")
    runs = [tmp_path / n for n in names]
    for n, r in zip(names, runs):
        shutil.copytree(pool / n, r)

    def set_env(run, env):
        path = run / "checkpoints" / "last.pt"
        ck = torch.load(path, weights_only=False)
        for section, fields in env.items():  # onto the run's own (the smoke size sets episode_steps)
            ck["config"].setdefault("env", {}).setdefault(section, {}).update(fields)
        torch.save(ck, path)

    set_env(runs[1], {"physics": {"nthread": 3}})
    ants, bugs, scen, _ = load_policies(runs)
    assert scen == "2a1b" and len(ants) == len(bugs) == 2
    set_env(runs[1], {"arena": {"radius": 4.0}})
    with pytest.raises(CrossplayError, match=r"different arenas.*arena__radius: .* vs 4\.0; cross-play needs one arena"):
        load_policies(runs)


def test_status_shows_each_run_finished_running_stopped_or_not_started(campaign, tmp_path, monkeypatch):
    """eama.status on a copy of the smoke campaign plus an unfinished run made from a finished one: its
    epoch from metrics.csv, 'running' only while another process holds its lock (and then the time left
    from the mean epoch time), 'stopped' once that process is gone; asking takes no lock."""
    import csv
    import time

    from eama.status import main
    from eama.studies.progress import campaign_status, format_status

    root = tmp_path / "studies"
    shutil.copytree(campaign["root"], root, symlinks=True)
    pool = root / "runs" / "2a1b"
    run = pool / "mat-cur_vs_mlp-cur-s7"
    shutil.copytree(pool / "mat-cur_vs_mlp-cur-s0", run)
    (run / "summary.json").unlink()
    with open(run / "metrics.csv", newline="") as f:
        rows = list(csv.reader(f))
    kept = [rows[0]] + [r for r in rows[1:] if int(r[0]) <= 2]  # killed after epoch 2
    with open(run / "metrics.csv", "w", newline="") as f:
        csv.writer(f).writerows(kept)
    epochs = json.loads((run / "config.json").read_text())["train"]["epochs"]
    per_epoch = sum(float(r[4]) for r in kept[1:] if r[3] in ("time/collect_s", "time/train_s")) / 2

    def row(entries, matchup):
        e = next(e for e in entries if e["study"] == "arch_ablation")
        return next(r for r in e["rows"] if r["matchup"] == matchup)["runs"]

    st = row(campaign_status([root], seeds=[0, 9]), "mat-cur_vs_mlp-cur")
    assert sorted(st) == [0, 7, 9] and st[0]["state"] == "finished" and st[9]["state"] == "missing"
    assert st[7] == {"state": "stopped", "epoch": 2, "epochs": epochs, "left_s": None}
    # another process works on it (holds eama.studies.sweep's lock): running, with the time left
    holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from pathlib import Path\n"
                               "from eama.studies.sweep import run_lock\n"
                               f"with run_lock(Path({str(run)!r})) as mine:\n"
                               "    print(mine, flush=True); time.sleep(60)"], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "True"
        import fcntl

        def no_locking(*a):
            raise AssertionError("eama.status took a lock")

        monkeypatch.setattr(fcntl, "lockf", no_locking)
        monkeypatch.setattr(fcntl, "flock", no_locking)
        st = row(campaign_status([root]), "mat-cur_vs_mlp-cur")[7]
        assert st["state"] == "running" and st["left_s"] == pytest.approx((epochs - 2) * per_epoch)
        assert "2/%d running" % epochs in format_status(campaign_status([root / "arch_ablation"]))
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.1)
    assert row(campaign_status([root]), "mat-cur_vs_mlp-cur")[7]["state"] == "stopped"
    # the report leaves it out and says how far it trained
    from eama.report import main as report_main

    doc = report_main(["paths=" + str(root / "arch_ablation"), "out=" + str(tmp_path / "rep")])
    (u,) = doc["unfinished"]
    assert Path(u.pop("folder")).resolve() == run.resolve()
    assert u == {"study": "arch_ablation", "scenario": "2a1b", "condition": "MAT ants", "run": run.name,
                 "state": "stopped", "epoch": 2, "epochs": epochs, "roles": ["arch_ablation/2a1b, MAT ants"]}
    assert f"MAT ants: {run.name}, logged to epoch 2 of {epochs} (stopped)" in (tmp_path / "rep" / "report.md").read_text()
    assert len(main(["paths=" + str(root / "arch_ablation" / "2a1b")])) == 1
    # it answers at once: reading the folders imports no torch (eama.studies.folders, eama.storage.metrics_log)
    probe = subprocess.run([sys.executable, "-c", "import sys\nfrom eama.status import main\n"
                            f"main([{'paths=' + str(root)!r}])\nprint('torch' in sys.modules)"],
                           cwd=ROOT, capture_output=True, text=True)
    assert probe.returncode == 0 and "2/%d stopped" % epochs in probe.stdout, probe.stderr
    assert probe.stdout.strip().splitlines()[-1] == "False"
    with pytest.raises(SystemExit, match="holds no study"):
        main(["paths=" + str(tmp_path)])
    with pytest.raises(SystemExit, match="seeds='1,x' is not a valid list of integers"):
        main(["paths=" + str(root), "seeds=1,x"])


def test_runs_in_flight_are_exported_whole_and_resume_from_the_export(campaign, tmp_path):
    """eama.results --unfinished: an unfinished run is copied with its optimiser states, never over a finished
    export; copied back into a pool on another machine, the sweep command resumes it, and exported again
    once finished it becomes results (weights only where weights= asks). The copy records its folder as "."
    (no machine's path), and resumes where it lies."""
    import torch

    from eama.results import main as results_main
    from eama.schema.compose import compose_config
    from eama.studies.export import export
    from eama.studies.sweep import prepare_run, run_prepared

    root = tmp_path / "studies"
    shutil.copytree(campaign["root"], root, symlinks=True)
    pool = root / "runs" / "2a1b"
    run = pool / "mat-cur_vs_mat-cur-s0"  # the fixture's robustness run, made unfinished again
    (run / "summary.json").unlink()
    results = tmp_path / "results"
    assert export(root, results)["in_flight"] == []  # by default unfinished runs are left out
    out = export(root, results, unfinished=True)
    rel = "runs/2a1b/mat-cur_vs_mat-cur-s0"
    assert out["in_flight"] == [rel] and rel in out["unfinished"] and rel not in out["exported"]
    ck = torch.load(results / rel / "checkpoints" / "last.pt", weights_only=False)
    assert all("optimizer_state" in e for e in ck["teams"].values())
    assert ck["run_dir"] == ck["config"]["run_dir"] == json.loads((results / rel / "config.json").read_text())["run_dir"] == "."
    assert not (results / rel / "summary.json").exists()
    # an export of the run further along (resumed elsewhere) is not overwritten from this stale pool
    ahead = torch.load(results / rel / "checkpoints" / "last.pt", weights_only=False)
    stale_epoch = ahead["counters"]["epoch"]
    ahead["counters"]["epoch"] = stale_epoch + 10
    torch.save(ahead, results / rel / "checkpoints" / "last.pt")
    (results / rel / "metrics.csv.gz").write_bytes(b"held")
    again = export(root, results, unfinished=True)
    assert again["behind"] == [rel] and again["in_flight"] == []
    assert torch.load(results / rel / "checkpoints" / "last.pt", weights_only=False)["counters"]["epoch"] == stale_epoch + 10
    assert (results / rel / "metrics.csv.gz").read_bytes() == b"held"
    ahead["counters"]["epoch"] = stale_epoch  # as it was: the same epoch is exported over
    torch.save(ahead, results / rel / "checkpoints" / "last.pt")
    assert export(root, results, unfinished=True)["in_flight"] == [rel]
    # its metrics compact, as a finished run's: the same values, each as logged
    assert not (results / rel / "metrics.csv").exists() and read_metrics(results / rel) == read_metrics(run)
    logged = read_metrics(run)
    # another machine: the export copied into a fresh pool; the same study command resumes the run
    elsewhere = tmp_path / "elsewhere"
    shutil.copytree(results / "runs", elsewhere / "runs")
    cfg = compose_config([o for o in campaign["robust"] if not o.startswith("study.root=")]
                         + ["+matchup=mat-cur_vs_mat-cur", f"study.root={elsewhere}"])
    plan = prepare_run(cfg)
    assert plan.action == "resume" and plan.run_dir == (elsewhere / rel).resolve()
    summary = run_prepared(plan, log=lambda m: None)
    assert (elsewhere / rel / "summary.json").is_file() and summary["counters"]["epoch"] == 4
    assert Path(summary["run_dir"]).resolve() == (elsewhere / rel).resolve()  # written where it lies, not at "."
    assert [e for e, _ in read_metrics(elsewhere / rel)["train/ants/loss_objective"]] == [1, 2, 3, 4]
    # the resume turned the compact file back into the metrics.csv it appended to, its rows kept
    assert (elsewhere / rel / "metrics.csv").is_file() and not (elsewhere / rel / "metrics.csv.gz").exists()
    resumed = read_metrics(elsewhere / rel)
    assert all(resumed[k][:len(v)] == v for k, v in logged.items() if not k.startswith("time/")), "rows lost"
    # exported once finished: results now (its resume state removed, and said), an unfinished run never overwrites it
    again = export(elsewhere, results, unfinished=True)
    assert rel in again["exported"] and again["in_flight"] == [] and again["weights_removed"] == [f"{rel}/checkpoints/last.pt"]
    assert not (results / rel / "checkpoints").exists()
    assert rel in export(elsewhere, results, weights="all")["exported"]
    ck = torch.load(results / rel / "checkpoints" / "last.pt", weights_only=False)
    assert all("optimizer_state" not in e for e in ck["teams"].values())
    (elsewhere / rel / "summary.json").unlink()
    assert export(elsewhere, results, unfinished=True)["in_flight"] == []
    assert (results / rel / "summary.json").is_file()
    results_main(["root=" + str(root), "dest=" + str(tmp_path / "r2"), "unfinished=true"])
    assert (tmp_path / "r2" / rel / "checkpoints" / "last.pt").is_file()
