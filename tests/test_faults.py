"""Fault suite: SIGKILLs at chosen moments (eama.utils.faults' EAMA_FAULT hook) followed by resume=,
physics divergence injected in k of N worlds, non-finite weights, and bad options.

Kept fixed here: a resumed run ends with the files, rows and summary of an uninterrupted one;
nothing is lost, duplicated, left half-written or NaN; every bad option is a one-line error
naming it, with nothing written to the run folder.
"""
import csv
import json
import os
import re
import subprocess
import sys
from collections import Counter, defaultdict
from pathlib import Path

import pytest
import torch

from eama.models.registry import registered_models
from eama.schema.config import ConfigError
from eama.storage.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from eama.storage.metrics_log import read_metrics
from eama.training import collection, experiment
from eama.training.episode_stats import EpisodeStats
from eama.training.experiment import Experiment, TrainingError

ROOT = Path(__file__).resolve().parent.parent
SMALL = ["arch=mlp", "teams.ants.mlp.hidden=[32]", "teams.bugs.mlp.hidden=[32]"]
# 8 epochs (stage1: 1-4, stage2: 5-8), last.pt every 2 epochs, a 2-episode evaluation after each stage
RUN = ["experiment=smoke", "train.epochs=8", "train.checkpoint_every=2", *SMALL]


def _train(*args: str, fault: str | None = None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "EAMA_FAULT"}
    env["PYTHONPATH"] = str(ROOT)
    if fault:
        env["EAMA_FAULT"] = fault
    return subprocess.run([sys.executable, "-m", "eama.train", *args], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=300)


def _killed(r: subprocess.CompletedProcess) -> None:
    assert r.returncode == -9, (r.returncode, r.stderr[-1500:])  # SIGKILL, as a kill -9 would


def _rows(run: Path) -> list[tuple[int, str, str]]:
    with open(run / "metrics.csv", newline="") as f:
        return [(int(r["epoch"]), r["phase"], r["name"]) for r in csv.DictReader(f)]


def _files(run: Path) -> list[str]:
    return sorted(str(p.relative_to(run)) for p in run.rglob("*") if p.is_file())


def _temp_files(run: Path) -> list[str]:
    return sorted(p.name for p in run.rglob("*.tmp"))


def test_kills_at_every_moment_then_resume_lose_nothing(tmp_path):
    ref = tmp_path / "ref"
    ref_summary = Experiment.from_overrides([*RUN, f"run_dir={ref}"]).run()
    run = tmp_path / "run"

    # 1. during the PPO update of epoch 3: last.pt (epoch 2) is all that is saved
    _killed(_train(*RUN, f"run_dir={run}", fault="update:epoch=3"))
    assert load_checkpoint(run)["counters"]["epoch"] == 2

    # 2. during the write of stage1.pt at epoch 4 (the end of stage 1): its temp file stays behind
    _killed(_train(f"resume={run}", fault="ckpt_write:epoch=4"))
    (tmp,) = (run / "checkpoints").glob(".stage1.pt.*.tmp")
    assert not (run / "checkpoints" / "stage1.pt").exists() and load_checkpoint(run)["counters"]["epoch"] == 2
    with pytest.raises(CheckpointError, match="temp file of an interrupted checkpoint write"):
        load_checkpoint(tmp)

    # 3. during the evaluation after stage 1: stage1.pt / last.pt hold epoch 4, no eval row is logged
    _killed(_train(f"resume={run}", fault="stage_eval:epoch=4"))
    assert _temp_files(run) == []  # the resume removed the temp file of step 2
    ck = load_checkpoint(run)
    assert (ck["counters"]["epoch"], ck["counters"]["phase_index"], ck["phase_results"]) == (4, 1, [])
    assert not [r for r in _rows(run) if r[2].startswith("eval/")]

    # 4. during the write of last.pt at epoch 6; the resume redid and recorded stage 1's evaluation first
    _killed(_train(f"resume={run}", fault="ckpt_write:epoch=6"))
    ck = load_checkpoint(run)
    assert ck["counters"]["epoch"] == 4 and [p["name"] for p in ck["phase_results"]] == ["stage1"]
    assert len(list((run / "checkpoints").glob(".last.pt.*.tmp"))) == 1
    with open(run / "metrics.csv", "a") as f:
        f.write("4,128,stage1,eval/epi")  # a row torn by the kill (no value, no newline)

    # 5. after the last checkpoint and evaluation, before curves.png and summary.json
    _killed(_train(f"resume={run}", fault="summary:epoch=8"))
    assert not (run / "summary.json").exists() and load_checkpoint(run)["counters"]["epoch"] == 8

    # 6. resumed to the end; 7. resuming the finished run leaves everything as it is
    summary = Experiment.from_overrides([f"resume={run}"]).run()
    before = {name: (run / name).read_bytes() for name in ("summary.json", "metrics.csv")}
    assert Experiment.from_overrides([f"resume={run}"]).run() == summary
    assert {name: (run / name).read_bytes() for name in before} == before

    # The same files as the uninterrupted run, no temp file, every checkpoint loadable.
    assert _files(run) == _files(ref) and _temp_files(run) == []
    epochs = {"last": 8, "stage1": 4, "stage2": 8}
    for name, epoch in epochs.items():
        ck = load_checkpoint(run / "checkpoints" / f"{name}.pt")
        assert ck["counters"]["epoch"] == epoch, name
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == sorted(f"{n}.pt" for n in epochs)
    # Every row once; every epoch carries the names the uninterrupted run logs at every epoch, with
    # the same phase; the evaluation rows are exactly the uninterrupted run's.
    rows, ref_rows = _rows(run), _rows(ref)
    assert [r for r, n in Counter(rows).items() if n > 1] == []
    names_at, ref_names_at, phase_at = defaultdict(set), defaultdict(set), {}
    for e, ph, name in rows:
        names_at[e].add(name)
    for e, ph, name in ref_rows:
        ref_names_at[e].add(name)
        phase_at[e] = ph
    every_epoch = set.intersection(*ref_names_at.values())
    assert {"train/ants/loss_objective", "train/bugs/kl", "collection/physics_resets", "time/collect_s"} <= every_epoch
    assert sorted(names_at) == list(range(1, 9))
    for e in range(1, 9):
        assert every_epoch <= names_at[e], (e, every_epoch - names_at[e])
    assert {(e, ph) for e, ph, _ in rows} == set(phase_at.items())
    evals = sorted(r for r in rows if r[2].startswith("eval/"))
    assert evals == sorted(r for r in ref_rows if r[2].startswith("eval/")) and {e for e, _, _ in evals} == {4, 8}
    # A complete summary, as the uninterrupted run's.
    assert summary.keys() == ref_summary.keys() == json.loads((run / "summary.json").read_text()).keys()
    assert [(p["name"], p["stages"], Path(p["checkpoint"]).name, sorted(p["eval"])) for p in summary["phases"]] == \
           [(p["name"], p["stages"], Path(p["checkpoint"]).name, sorted(p["eval"])) for p in ref_summary["phases"]]
    for key in ("epoch", "frames", "phase_index", "phase_epoch"):
        assert summary["counters"][key] == ref_summary["counters"][key]


def _diverge_worlds(monkeypatch, k: int, n: int = 4) -> None:
    """Worlds 0..k-1 of the n training worlds get a huge joint velocity before every step, so
    each of their steps diverges; the evaluation env (another size) is left alone."""
    real = collection.make_env_fn

    def make_env_fn(cfg, stages, num_envs, seed):
        build = real(cfg, stages, num_envs, seed)

        def make():
            env = build()
            if num_envs == n:
                step, vo = env._step, env.world.qvel_offset

                def poisoned(td):
                    for a in env.world.agents:
                        env.sim.state_t[:k, vo + a.qvel] = 1e9
                    return step(td)

                env._step = poisoned
            return env

        return make

    monkeypatch.setattr(collection, "make_env_fn", make_env_fn)


@pytest.mark.parametrize("k", [1, 2])
def test_divergence_in_k_of_n_worlds_is_counted_and_survived(tmp_path, monkeypatch, k):
    _diverge_worlds(monkeypatch, k)
    batches, logged = [], []
    real_metrics = EpisodeStats.__call__

    def spy(self, data):
        m = real_metrics(self, data)
        batches.append(data["next"].select("done", "physics_reset", "episode_step", "outcome").clone())
        logged.append(m)
        return m

    monkeypatch.setattr(EpisodeStats, "__call__", spy)
    exp = Experiment.from_overrides([*RUN, "train.epochs=4", f"run_dir={tmp_path / 'r'}"])
    summary = exp.run()  # k of 4 worlds diverging (<= 50%): the run goes on
    assert [p["name"] for p in summary["phases"]] == ["stage1", "stage2"] and len(batches) == 4
    outcomes, stage2 = [], []  # train.epochs=4: stage 1 is epochs 1-2, stage 2 epochs 3-4
    for epoch, (nxt, m) in enumerate(zip(batches, logged), start=1):
        reset, done = nxt["physics_reset"].squeeze(-1), nxt["done"].squeeze(-1)
        assert reset[:k].all() and not reset[k:].any()  # exactly the poisoned worlds, every step
        assert m["collection/physics_resets"] == k * 8  # k worlds x horizon 8
        # Episode statistics from the healthy worlds only, checked against the env's own step counter.
        real = done & ~reset
        assert m["collection/episodes_finished"] == int(real.sum())
        if real.any():
            length = nxt["episode_step"].squeeze(-1)[real].double().mean()
            assert m["collection/episode_length"] == pytest.approx(float(length))
        if epoch <= 2:  # stage 1: the probe is the paid reward, on the same live steps and games (no reset)
            for key in ("reward", "episode_reward"):
                if f"collection/ants/{key}" in m:
                    probe = m[f"collection/ants/probe/stage1_{key}"]
                    assert probe == pytest.approx(m[f"collection/ants/{key}"], rel=1e-3, abs=1e-5), (epoch, key)
        ended = nxt["outcome"].squeeze(-1).T[real.T].tolist()  # in step order, as episodes end
        outcomes += ended
        stage2 += ended if epoch > 2 else []
    # No reset in the win-rate window, which holds stage 2's episodes only (stage 1's were emptied out).
    assert 0 not in outcomes and stage2 and list(exp.stats.recent) == stage2
    assert exp.counters["episodes"] == len(outcomes) > len(stage2)
    wins = dict(read_metrics(tmp_path / "r")["collection/ants_win_rate"])[4]
    assert wins == pytest.approx(sum(o == 1 for o in stage2) / len(stage2), abs=1e-5)


def test_divergence_in_most_worlds_stops_the_run_clearly(tmp_path, monkeypatch):
    with pytest.raises(TrainingError, match=r"epoch 1: physics diverged in 32 of 32 world-steps \(100%\), more than "
                                            r"train.max_physics_reset_fraction=0.5"):
        Experiment.from_overrides([*RUN, f"run_dir={tmp_path / 'a'}", "+scenario.env.physics__max_qvel=0.001"]).run()
    _diverge_worlds(monkeypatch, 3)
    with pytest.raises(TrainingError, match=r"diverged in 24 of 32 world-steps \(75%\)"):
        Experiment.from_overrides([*RUN, f"run_dir={tmp_path / 'b'}"]).run()
    for run in ("a", "b"):  # nothing trained on nor saved, no row logged
        assert list((tmp_path / run / "checkpoints").iterdir()) == [] and _rows(tmp_path / run) == []


def test_a_batch_too_big_for_the_machine_is_refused_before_anything_is_built(tmp_path):
    from eama.schema.compose import compose_config
    from eama.training.guards import check_batch_memory

    # By hand: 100000 worlds x 64 steps x 5 agents x 156 observation floats x 12 bytes = 55.8 GiB.
    big = compose_config(["scenario=3a2b", "collector.num_envs=100000", f"run_dir={tmp_path / 'big'}"])
    with pytest.raises(ConfigError, match=r"collector.num_envs=100000 x algo.horizon=64 at 3a2b: one batch needs at "
                                          r"least 55.8 GiB, and this machine has 24.0 GiB; lower") as err:
        check_batch_memory(big, memory=24 * 2**30)
    assert "\n" not in str(err.value)
    check_batch_memory(compose_config(["scenario=3a2b"]), memory=24 * 2**30)  # the laptop job: 38 MB
    check_batch_memory(big, memory=80 * 2**30)  # where the memory is
    big.collector.check_memory = False
    check_batch_memory(big, memory=24 * 2**30)  # asked for: no check
    huge = compose_config(["scenario=3a2b", "collector.num_envs=10000000", f"run_dir={tmp_path / 'huge'}"])
    with pytest.raises(ConfigError, match="one batch needs at least 5579.0 GiB"):
        Experiment(huge)  # this machine's own memory, before any env or model is built
    assert not (tmp_path / "huge").exists()


def test_nonfinite_weights_are_never_saved(tmp_path, monkeypatch):
    real = experiment.learner_step

    def poisoning_step(trainers, data):
        out = real(trainers, data)
        if len(calls) == 1:  # the second epoch's update
            with torch.no_grad():
                trainers["bugs"].policy.model.log_std.fill_(float("nan"))
        calls.append(1)
        return out

    calls = []
    monkeypatch.setattr(experiment, "learner_step", poisoning_step)
    run = tmp_path / "r"
    with pytest.raises(TrainingError, match=r"epoch 2: the bugs team's weights hold NaN/inf after the update \(log_std\)"
                                            r".*last checkpoint: epoch 1"):
        Experiment.from_overrides([*RUN, "curriculum=none", "train.checkpoint_every=1", f"run_dir={run}"]).run()
    ck = load_checkpoint(run)
    assert ck["counters"]["epoch"] == 1 and all(torch.isfinite(v).all() for v in ck["teams"]["bugs"]["model_state"].values())
    state = ck["teams"]["ants"]["model_state"]
    state["log_std"] = torch.full_like(state["log_std"], float("inf"))
    with pytest.raises(CheckpointError, match=r"model weights hold NaN/inf \(ants/log_std\)"):
        save_checkpoint(ck, run / "checkpoints" / "last.pt")
    assert load_checkpoint(run)["counters"]["epoch"] == 1 and _temp_files(run) == []


BAD_TRAIN = [
    ("algo.lr=inf", r"algo.lr must be a finite number in \(0, 1\], got inf"),
    ("algo.lr=1e6", r"algo.lr must be a finite number in \(0, 1\], got 1000000.0"),
    ("algo.lr=nan", r"algo.lr must be a finite number in \(0, 1\], got nan"),
    ("algo.lr=0", r"algo.lr must be a finite number in \(0, 1\], got 0"),
    ("algo.lr_max=inf", r"algo.lr_max must be a finite number"),
    ("teams.ants.lr=inf", r"teams.ants.lr must be a finite number in \(0, 1\], got inf"),
    ("teams.bugs.lr=1e6", r"teams.bugs.lr must be a finite number in \(0, 1\], got 1000000.0"),
    ("algo.critic_coeff=inf", r"algo.critic_coeff must be >= 0 and finite, got inf"),
    ("train.max_physics_reset_fraction=1.5", r"train.max_physics_reset_fraction must be in \[0, 1\]"),
]


def test_bad_options_fail_in_one_line_naming_them_and_write_nothing(tmp_path, monkeypatch):
    for i, (over, match) in enumerate(BAD_TRAIN):
        run = tmp_path / f"bad{i}"
        with pytest.raises(ConfigError, match=match) as err:
            Experiment.from_overrides(["experiment=smoke", f"run_dir={run}", over])
        assert "\n" not in str(err.value) and not run.exists(), over
    monkeypatch.setenv("EAMA_FAULT", "kill_me")
    with pytest.raises(ValueError, match=r"EAMA_FAULT='kill_me': expected <point>:epoch=<n>"):
        Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'fault'}"])
    assert not (tmp_path / "fault").exists()
    monkeypatch.delenv("EAMA_FAULT")

    from eama.bench.__main__ import main as bench

    for argv, match in [
        (["env", "scenario=9z9b"], "eama.bench env: unknown scenario '9z9b'"),
        (["env", "num_envs=0"], "eama.bench env: num_envs=0 must be >= 1"),
        (["env", "steps=2"], "eama.bench env: steps=2 must be >= 5"),
        (["train", "arch=gru"], rf"eama.bench train: arch='gru' unknown; expected one of {re.escape(str(list(registered_models())))}"),
        (["train", "warmup=0"], "eama.bench train: warmup=0 must be >= 1"),
        (["train", "num_envs=6", "num_workers=4", "minibatch_size=16"],
         "eama.bench train: invalid configuration: collector.num_envs=6 must divide into num_workers=4"),
        (["train", "epochs=x"], "eama.bench train: epochs='x' is not a valid int"),
        (["attribution", "rule=simpson"], "eama.bench attribution: rule='simpson' unknown"),
        (["attribution", "stages=[1,4]"], r"eama.bench attribution: stages=\[1, 4\] unknown; expected some of"),
        (["attribution", "steps=0"], "eama.bench attribution: steps=0 must be >= 1"),
    ]:
        with pytest.raises(SystemExit) as err:
            bench(argv)
        msg = str(err.value.code)
        assert "\n" not in msg and re.search(match, msg), (argv, msg)
    # a scaling case that fails in its child process: one line naming the case and the child's last words
    import subprocess

    import eama.bench.env
    monkeypatch.setattr(eama.bench.env.subprocess, "run", lambda cmd, **k: subprocess.CompletedProcess(
        cmd, 1, "", "Traceback (most recent call last):\nMemoryError: out of memory"))
    with pytest.raises(SystemExit, match=r"^eama.bench env: the scaling case 2a1b x 64 failed \(exit 1\): MemoryError"):
        bench(["env", "scenario=2a1b", "num_envs=2", "steps=5", "scaling=true"])


def test_evaluate_refuses_mixed_arenas_unless_asked(tmp_path, capsys):
    from eama.evaluate import main
    from eama.evaluation.play import evaluate_checkpoints

    ants = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'a'}", *SMALL]).run()["checkpoint"]
    ck = torch.load(ants, weights_only=False)

    def other_arena(name, **env):  # the same team checkpoint, recorded as trained in another arena
        ck["config"]["scenario"]["env"] = {"arena__episode_steps": 16, **env}
        torch.save(ck, tmp_path / name)
        return str(tmp_path / name)

    wide = other_arena("wide.pt", arena__radius=5.0)
    with pytest.raises(SystemExit, match=r"eama.evaluate: the ants and bugs checkpoints were trained in different "
                                         r"arenas \(arena__radius: ants default vs bugs 5.0\); pass arena=ants or arena=bugs"):
        main([f"ants={ants}", f"bugs={wide}", "episodes=2", "num_envs=2", "video=false"])
    # Any recorded env key counts, one this version does not know too (e.g. a body profile).
    with pytest.raises(CheckpointError, match=r"profile: ants 'authors' vs bugs 'paper'"):
        evaluate_checkpoints(ants, other_arena("profile.pt", profile="paper"), episodes=2, num_envs=2, video=False)
    same = other_arena("same.pt", arena__radius=4.5, physics__nthread=1)  # the default spelled out; speed only
    assert evaluate_checkpoints(ants, same, episodes=2, num_envs=2, video=False)["arena"]["from"] == "both"
    s = evaluate_checkpoints(ants, wide, episodes=2, num_envs=2, video=False, arena="bugs")
    assert s["arena"] == {"from": "bugs", "env_overrides": {"profile": "authors", "revision": 2,
                                                            "arena__episode_steps": 16, "arena__radius": 5.0}}
    with pytest.raises(SystemExit, match="eama.evaluate: arena='both' unknown; expected 'ants' or 'bugs'"):
        main([f"ants={ants}", f"bugs={wide}", "arena=both", "video=false"])
    # No counted episode (every one cut short by a physics reset): null in strict JSON, never NaN.
    out = tmp_path / "made" / "eval.json"  # its folder is made, before the episodes are played
    with pytest.raises(SystemExit, match="json=.* is a folder; expected a file path"):
        main([f"checkpoint={ants}", f"json={tmp_path}"])
    main([f"checkpoint={other_arena('unstable.pt', physics__max_qvel=1e-3)}", "episodes=2", "num_envs=2",
          "video=false", f"json={out}"])
    assert "no episode counted" in capsys.readouterr().out
    strict = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert strict["episodes"] == 0 and strict["ants_win_rate"] is None and strict["physics_resets_skipped"] > 0


def test_evaluate_writes_its_video_per_pairing_and_seed_not_into_a_run(tmp_path, monkeypatch):
    import eama.evaluation.play
    from eama.storage.checkpoint import run_label

    assert run_label("results/runs/3a2b/x-s0/checkpoints/last.pt") == "x-s0-last"
    assert run_label("results/runs/3a2b/x-s0") == run_label("loose/x-s0.pt") == "x-s0"
    ants = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'a'}", *SMALL]).run()["checkpoint"]
    seen = []
    monkeypatch.setattr(eama.evaluation.play, "render_episode", lambda scenario, policy, out, *a: seen.append(out))
    eama.evaluation.play.evaluate_checkpoints(ants, ants, episodes=1, num_envs=1, seed=3)
    assert seen == ["outputs/evaluate/a-last_vs_a-last-s3"]


def test_resume_of_a_run_without_phase_records_rebuilds_its_summary(tmp_path):
    # eval.every=1 in a 1 + 1 epoch run: every epoch is a stage end, evaluated once, not twice
    run = tmp_path / "old"
    done = Experiment.from_overrides(["experiment=smoke", "eval.every=1", f"run_dir={run}", *SMALL]).run()
    rows = _rows(run)
    assert len(rows) == len(set(rows)) and sum(r[2] == "eval/episodes" for r in rows) == 2
    # A checkpoint written before phase records existed, and the summary.json an old resume left.
    for name in ("last", "stage2"):
        ck = torch.load(run / "checkpoints" / f"{name}.pt", weights_only=False)
        del ck["phase_results"]
        torch.save(ck, run / "checkpoints" / f"{name}.pt")
    (run / "summary.json").write_text(json.dumps({**done, "phases": []}))
    rebuilt = Experiment.from_overrides([f"resume={run}"]).run()
    assert [p["name"] for p in rebuilt["phases"]] == ["stage1", "stage2"]
    for new, old in zip(rebuilt["phases"], done["phases"]):
        # metrics.csv holds no NaN rows, so a metric that was null (e.g. the collinearity of 2 ants) is absent
        logged = {k: v for k, v in old["eval"].items() if v is not None}
        assert new["eval"].keys() == logged.keys()
        for key, value in logged.items():  # from metrics.csv's 6 significant digits
            assert new["eval"][key] == pytest.approx(value, rel=1e-5, abs=1e-6), key
    assert _rows(run) == rows  # nothing evaluated or logged again
