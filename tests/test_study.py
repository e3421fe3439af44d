"""Study definitions, run placement and bookkeeping (eama/studies/sweep.py, conf/study, conf/matchup, eama/storage/provenance.py)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from eama.analysis.claims import CLAIMS
from eama.schema.compose import compose_config
from eama.schema.defaults import CONF_DIR
from eama.studies.sweep import (
    StudyError,
    config_differences,
    load_study_definition,
    matchup_name,
    matchup_yaml,
    parse_matchup,
    prepare_run,
    run_lock,
)

ROOT = Path(__file__).resolve().parent.parent
SINGLE = ["curriculum_ablation", "curriculum_robustness", "arch_ablation", "arch_robustness"]


def test_matchup_files_are_what_their_names_say():
    files = sorted((CONF_DIR / "matchup").glob("*.yaml"))
    assert len(files) == 16  # {mat, mlp} x {cur, composite} per team
    for f in files:
        assert f.read_text() == matchup_yaml(f.stem), f
        cfg = compose_config([f"+matchup={f.stem}"])
        assert matchup_name(cfg) == f.stem  # the name a run gets is the file that made it
    assert parse_matchup("mat-cur_vs_mlp-composite") == {
        "ants": {"arch": "mat", "curriculum": True, "reward": "composite"},
        "bugs": {"arch": "mlp", "curriculum": False, "reward": "composite"}}
    with pytest.raises(StudyError, match="is not '<arch>-<training>_vs_<arch>-<training>'"):
        parse_matchup("mat_vs_mlp")


def test_study_sweeps_are_their_conditions_and_name_every_claimed_condition():
    union = {}
    for name in SINGLE:
        d = load_study_definition(name)
        params = OmegaConf.load(CONF_DIR / "study" / f"{name}.yaml").hydra.sweeper.params["+matchup"]
        assert params.split(",") == list(d["conditions"]), name
        union.update(d["conditions"])
    # Section 5.2 uses MLP teams; the architecture studies put everyone on the curriculum.
    assert all(m.startswith("mlp-") and "_vs_mlp-" in m for n in SINGLE[:2] for m in load_study_definition(n)["conditions"])
    assert all(m.count("-cur") == 2 for n in SINGLE[2:] for m in load_study_definition(n)["conditions"])
    # The shared run: curriculum robustness's curriculum ants are architecture ablation's MLP ants.
    assert "mlp-cur_vs_mlp-cur" in load_study_definition("curriculum_robustness")["conditions"]
    assert "mlp-cur_vs_mlp-cur" in load_study_definition("arch_ablation")["conditions"]
    for combined, parts in (("paper", SINGLE), ("curriculum", SINGLE[:2]), ("arch", SINGLE[2:])):
        d = load_study_definition(combined)
        assert d["parts"] == parts
        params = OmegaConf.load(CONF_DIR / "study" / f"{combined}.yaml").hydra.sweeper.params["+matchup"].split(",")
        want = {m for p in parts for m in load_study_definition(p)["conditions"]}
        assert sorted(params) == sorted(want) and len(params) == len(set(params))
    assert len(load_study_definition("paper")["parts"]) == 4 and len(union) == 7  # 8 conditions, one shared
    for c in CLAIMS:
        labels = load_study_definition(c.study)["conditions"].values()
        assert c.subject in labels and (c.other is None or c.other in labels), c.id
    with pytest.raises(StudyError, match="study 'nope' does not exist.*known studies: arch, arch_ablation"):
        load_study_definition("nope")


def _cfg(tmp_path, *over):
    return compose_config(["+study=arch_ablation", "experiment=smoke", f"study.root={tmp_path}", *over])


def test_prepare_run_places_checks_and_refuses(tmp_path):
    plan = prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3"))
    assert plan.action == "start" and plan.run_dir == tmp_path / "runs" / "2a1b" / "mat-cur_vs_mlp-cur-s3"
    assert plan.cfg.run_dir == str(plan.run_dir)
    study = json.loads((tmp_path / "arch_ablation" / "2a1b" / "study.json").read_text())
    assert list(study["conditions"]) == ["mat-cur_vs_mlp-cur", "mlp-cur_vs_mlp-cur"] and study["pool"] == "../../runs/2a1b"
    with pytest.raises(StudyError, match="matchup 'mat-cur_vs_mat-cur', which is not a condition of study 'arch_ablation'"):
        prepare_run(_cfg(tmp_path))  # no +matchup: the default teams (MAT vs MAT) are not in this study
    with pytest.raises(StudyError, match="study runs are placed by the study"):
        prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", f"run_dir={tmp_path / 'x'}"))
    # A folder holding a run made with other settings is never reused.
    plan.run_dir.mkdir(parents=True)
    other = _cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3", "algo.lr=1e-4").to_dict()
    (plan.run_dir / "config.json").write_text(json.dumps(other))
    with pytest.raises(StudyError, match=r"other settings \(algo.lr: 0.0001 there, 0.0003 now\)"):
        prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3"))
    # ... while bookkeeping (logger, threads, the study's name or root) does not make another run.
    same = _cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3", "logger=csv", "train.torch_threads=2",
                "+env.physics.nthread=8").to_dict()  # the C threads stepping the worlds: speed only
    (plan.run_dir / "config.json").write_text(json.dumps(same))
    again = prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3"))
    assert again.action == "restart"  # a folder without a checkpoint: moved aside by run_prepared, then started
    (plan.run_dir / "summary.json").write_text('{"run_dir": "x", "pha')  # killed while writing it: not finished
    assert prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3")).action == "restart"
    (plan.run_dir / "summary.json").write_text("null")  # reads, but is no summary
    assert prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3")).action == "restart"
    (plan.run_dir / "summary.json").write_text("{}")
    assert prepare_run(_cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3")).action == "skip"
    assert config_differences(same, other) == {"algo.lr": (0.0003, 0.0001)}
    physics = _cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3", "+env.physics.substeps=2").to_dict()
    assert config_differences(same, physics) == {"env.physics.substeps": (None, 2)}  # the game's settings count


def test_a_broken_config_json_in_the_pool_is_named_in_one_line(tmp_path):
    """A config.json that is not JSON, or has a wrong-typed key, stops the sweep naming that file."""
    cfg = _cfg(tmp_path, "+matchup=mat-cur_vs_mlp-cur", "seed=3")
    run = tmp_path / "runs" / "2a1b" / "mat-cur_vs_mlp-cur-s3"
    run.mkdir(parents=True)
    path = run / "config.json"
    path.write_text('{"seed": 3, "teams": ')  # torn
    with pytest.raises(StudyError, match=rf"'{path}' is not JSON \(Expecting value: line 1") as err:
        prepare_run(cfg)
    assert "\n" not in str(err.value)
    wrong = cfg.to_dict()
    wrong["collector"]["num_envs"] = "many"
    path.write_text(json.dumps(wrong))
    with pytest.raises(StudyError, match=rf"'{path}' is not a configuration this version can read \(invalid "
                                         r"configuration: Value 'many' of type 'str' could not be converted to "
                                         r"Integer \(key collector.num_envs\)\)") as err:
        prepare_run(cfg)
    assert "\n" not in str(err.value)
    path.write_text("[1, 2]")
    with pytest.raises(StudyError, match=rf"'{path}' holds a list, not a configuration"):
        prepare_run(cfg)


def test_combined_study_fills_every_part_that_uses_the_run(tmp_path):
    cfg = compose_config(["+study=paper", "experiment=smoke", f"study.root={tmp_path}", "+matchup=mlp-cur_vs_mlp-cur"])
    plan = prepare_run(cfg)
    assert sorted(f.parent.name for f in plan.folders) == ["arch_ablation", "curriculum_robustness"]
    assert plan.run_dir == tmp_path / "runs" / "2a1b" / "mlp-cur_vs_mlp-cur-s0"


def test_run_lock_excludes_another_process(tmp_path):
    run = tmp_path / "runs" / "x-s0"
    (run.parent / ".locks").mkdir(parents=True)
    # Another process takes the same POSIX lock run_lock takes (fcntl.lockf on <pool>/.locks/<run>.lock).
    code = ("import fcntl, time; f = open(%r, 'a+'); fcntl.lockf(f, fcntl.LOCK_EX); print('held', flush=True); "
            "time.sleep(1.5)") % str(run.parent / ".locks" / "x-s0.lock")
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with run_lock(run) as mine:
            assert mine is False  # held by the other process
    finally:
        holder.wait(timeout=20)
    with run_lock(run) as mine:
        assert mine is True  # released when that process ended


def test_code_version_in_and_outside_a_checkout(tmp_path, monkeypatch):
    from eama.storage.provenance import code_version, read_provenance, record_session

    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    v = code_version()
    assert v["source"] == "git" and v["commit"] == head and isinstance(v["dirty"], bool)
    monkeypatch.delenv("EAMA_CODE_VERSION", raising=False)
    outside = code_version(tmp_path)
    assert outside["commit"] is None and outside["source"] == "unknown" and "not a git checkout" in outside["reason"]
    monkeypatch.setenv("EAMA_CODE_VERSION", "v1.2-cluster-copy")
    assert code_version(tmp_path)["commit"] == "v1.2-cluster-copy"
    monkeypatch.setenv("PATH", str(tmp_path))  # no git binary at all
    assert code_version()["reason"] == "git is not installed"
    monkeypatch.undo()
    # A dirty tree says what makes it so: an untracked log file is not an edited module.
    repo = tmp_path / "repo"
    repo.mkdir()
    git = ["git", "-c", "user.email=t@t", "-c", "user.name=t"]
    for args in (["init", "-q"], ["add", "."], ["commit", "-q", "--allow-empty", "-m", "x"]):
        subprocess.run([*git, *args], cwd=repo, check=True, capture_output=True)
    assert code_version(repo)["dirty"] is False and "changes" not in code_version(repo)
    (repo / "chain.log").write_text("training output")
    v = code_version(repo)
    assert v["dirty"] is True and v["changes"] == ["?? chain.log"]
    (repo / "model.py").write_text("w = 1\n")
    for args in (["add", "model.py"], ["commit", "-q", "-m", "y"]):
        subprocess.run([*git, *args], cwd=repo, check=True, capture_output=True)
    (repo / "model.py").write_text("w = 2\n")  # an unstaged edit of a tracked module: ' M', first in the list
    assert code_version(repo)["changes"] == [" M model.py", "?? chain.log"]
    record_session(tmp_path, {"epoch": 0})
    record_session(tmp_path, {"epoch": 25, "frames": 100})  # a resume appends
    s = read_provenance(tmp_path)["sessions"]
    assert [e["start_epoch"] for e in s] == [0, 25] and s[1]["start_frames"] == 100 and s[0]["cores"] >= 1
    # A record that does not read (cut short, or JSON of another shape) is kept aside, never dropped.
    for bad in ('{"sessions": [{"host": "a"', "[1, 2]"):
        (tmp_path / "provenance.json").write_text(bad)
        with pytest.raises(ValueError, match="provenance.json: not (valid JSON|a provenance record)"):
            read_provenance(tmp_path)
        record_session(tmp_path, {"epoch": 50})
        (kept,) = tmp_path.glob("provenance.unreadable-*.json")
        assert kept.read_text() == bad and read_provenance(tmp_path)["note"].endswith(kept.name)
        assert [e["start_epoch"] for e in read_provenance(tmp_path)["sessions"]] == [50]
        kept.unlink()


def test_launcher_plugins_compose_with_a_study(hydra_compose):
    for launcher, target in (("joblib", "JoblibLauncher"), ("submitit_slurm", "SlurmLauncher"),
                             ("submitit_local", "LocalLauncher")):
        cfg = hydra_compose("config", overrides=["+study=arch_ablation", f"hydra/launcher={launcher}"],
                            return_hydra_config=True)
        assert cfg.hydra.launcher._target_.endswith(target)
        assert cfg.hydra.sweeper.params["+matchup"] == "mat-cur_vs_mlp-cur,mlp-cur_vs_mlp-cur"


def test_unknown_study_fails_with_its_name():
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException, match=r"Could not find 'study/nope'(.|\n)*arch_ablation"):
        compose_config(["+study=nope", "experiment=smoke"])


def test_hydra_output_folder_of_a_resume_is_the_run_folder_it_continues(tmp_path, hydra_compose):
    # eama.train's ${eama_output:run} resolver and run_folder.planned_run_dir share resume_run_dir: Hydra's
    # bookkeeping lands in the run that resume= continues, whether it names the folder or a checkpoint in it.
    import eama.train  # noqa: F401  (registers the resolver)
    from eama.storage.run_folder import resume_run_dir

    run = tmp_path / "runs" / "r"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"")  # resolving the folder only needs the file to exist
    (tmp_path / "link").symlink_to(run)
    for resume in (run, run / "checkpoints" / "last.pt", tmp_path / "link"):
        cfg = hydra_compose("config", overrides=[f"resume={resume}"], return_hydra_config=True)
        assert cfg.hydra.run.dir == str(run.resolve()) == str(resume_run_dir(run / "checkpoints" / "last.pt"))
    cfg = hydra_compose("config", overrides=[f"resume={tmp_path / 'missing'}"], return_hydra_config=True)
    assert cfg.hydra.run.dir == "."  # main() then stops with the checkpoint error


def test_the_campaign_script_runs_each_study_with_the_overrides_given(tmp_path):
    """experiments/scripts/campaign.sh SEED [overrides]: one sweep per study, architecture studies first, every override
    passed on (a stand-in interpreter records its arguments instead of training)."""
    log = tmp_path / "calls.txt"
    fake = tmp_path / "python"
    fake.write_text(f"#!/bin/sh\necho \"$@\" >> {log}\n")
    fake.chmod(0o755)
    env = {"PATH": "/usr/bin:/bin", "PYTHON": str(fake), "SCENARIO": "2a1b"}
    r = subprocess.run(["bash", str(ROOT / "experiments" / "scripts" / "campaign.sh"), "3", "env=gear_bound", "study.root=/tmp/gb"],
                       env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    calls = log.read_text().splitlines()
    assert [c.split()[3] for c in calls] == ["+study=arch_robustness", "+study=arch_ablation", "+study=paper"]
    for c in calls:
        args = c.split()
        assert args[:3] == ["-m", "eama.train", "-m"] and "scenario=2a1b" in args and "seed=3" in args
        assert args[-2:] == ["env=gear_bound", "study.root=/tmp/gb"]  # last: they override the chain's own
        assert "experiment=laptop" in args
    # the budget arm: another experiment preset and only the studies named
    log.unlink()
    r = subprocess.run(["bash", str(ROOT / "experiments" / "scripts" / "campaign.sh"), "1"],
                       env={**env, "EXPERIMENT": "laptop4x", "STUDIES": "arch_robustness"}, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    (call,) = log.read_text().splitlines()
    assert "+study=arch_robustness" in call.split() and "experiment=laptop4x" in call.split()
    r = subprocess.run(["bash", str(ROOT / "experiments" / "scripts" / "campaign.sh")], env=env, capture_output=True, text=True)
    assert r.returncode != 0 and "usage: experiments/scripts/campaign.sh SEED [HYDRA_OVERRIDE ...]" in r.stderr
