"""End-to-end: smoke trainings write checkpoints; save/load, resume, evaluation, multirun, bad input."""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from eama.models.policy import TeamActor
from eama.storage.checkpoint import FORMAT, CheckpointError, load_checkpoint, team_model
from eama.storage.locks import RunDirError
from eama.storage.metrics_log import read_metrics
from eama.training.experiment import Experiment
from tests.conftest import SMALL_MODELS

ROOT = Path(__file__).resolve().parent.parent
SMALL = list(SMALL_MODELS)


def smoke(tmp_path, *overrides, name="run"):
    exp = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / name}", *SMALL, *overrides])
    return exp, exp.run()


@pytest.mark.parametrize("scenario", ["2a1b", "3a1b", "3a2b"])
@pytest.mark.parametrize("arch", ["mat", "mlp"])
def test_smoke_trains_and_writes_checkpoint(smoke_run, scenario, arch):
    summary = smoke_run(f"scenario={scenario}", f"arch={arch}")
    ck = load_checkpoint(summary["checkpoint"], scenario=scenario, teams=["ants", "bugs"])
    m, n = int(scenario[0]), int(scenario[2])
    assert ck["format"] == FORMAT and (ck["num_ants"], ck["num_bugs"]) == (m, n)
    assert ck["counters"]["epoch"] == 2 and ck["counters"]["frames"] == 2 * 32
    for team, size in (("ants", m), ("bugs", n)):
        entry = ck["teams"][team]
        assert entry["arch"] == arch and entry["model_kwargs"]["n_agents"] == size
        assert entry["model_kwargs"]["obs_dim"] == 5 + 27 * m + 35 * n
        # Training moved the weights away from the stored initialisation.
        assert any(not torch.equal(entry["model_state"][k], entry["init_model_state"][k])
                   for k in entry["model_state"])
        assert {"optimizer_state", "value_norm_state", "lr"} <= set(entry)
    assert set(ck["config"]) >= {"scenario", "teams", "algo", "curriculum"}
    run = Path(summary["run_dir"])
    assert (run / "checkpoints" / "stage1.pt").is_file() and (run / "config.json").is_file()
    metrics = read_metrics(run)
    assert "collection/ants/reward/center_progress_sq" in metrics  # stage-1 term (authors profile)
    assert "collection/bugs/reward/chase" in metrics  # stage-2 term
    assert {"collection/first_out_ants", "collection/first_out_bugs", "collection/first_out_none"} <= set(metrics)
    assert {e for e, _ in metrics["train/ants/loss_objective"]} == {1, 2}
    assert "eval/ants_win_rate" in metrics


def test_save_load_gives_identical_parameters_and_actions(tmp_path):
    exp, summary = smoke(tmp_path, "arch=mat", "teams.bugs.arch=mlp")
    ck = load_checkpoint(summary["checkpoint"])
    obs = {t: torch.randn(7, exp.team_sizes[t], 94) for t in ("ants", "bugs")}
    for team in ("ants", "bugs"):
        live = exp.policies[team].model
        loaded, arch = team_model(ck, team)
        assert arch == ("mat" if team == "ants" else "mlp")
        for (k, a), (k2, b) in zip(live.state_dict().items(), loaded.state_dict().items()):
            assert k == k2 and torch.equal(a, b)
        td = TensorDict({team: TensorDict({"observation": obs[team]}, [7, exp.team_sizes[team]])}, [7])
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            a1 = TeamActor(live, team)(td.clone())[team, "action"]
            a2 = TeamActor(loaded, team)(td.clone())[team, "action"]
        assert torch.equal(a1, a2)
        # init_model_state rebuilds the initial network.
        init, _ = team_model(ck, team, "init_model_state")
        assert any(not torch.equal(a, b) for a, b in zip(init.state_dict().values(), loaded.state_dict().values()))


def test_resume_continues_a_killed_run(tmp_path, monkeypatch):
    over = ["train.epochs=4", "curriculum=none"]
    exp = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'r'}", *SMALL, *over])
    real_log = Experiment.log

    def dying_log(self, metrics, phase):
        if self.counters["epoch"] == 3 and "time/collect_s" in metrics:
            raise KeyboardInterrupt  # killed during epoch 3 (after last.pt of epoch 2)
        real_log(self, metrics, phase)

    monkeypatch.setattr(Experiment, "log", dying_log)
    with pytest.raises(KeyboardInterrupt):
        exp.run()
    monkeypatch.setattr(Experiment, "log", real_log)
    ck = load_checkpoint(tmp_path / "r")
    assert ck["counters"]["epoch"] == 2 and ck["counters"]["frames"] == 64
    resumed = Experiment.from_overrides([f"resume={tmp_path / 'r'}"])
    assert resumed.run_dir == (tmp_path / "r").resolve() and resumed.counters["epoch"] == 2
    for t in ("ants", "bugs"):  # weights, optimiser state, value statistics and learning rate restored
        entry = ck["teams"][t]
        for k, v in resumed.policies[t].model.state_dict().items():
            assert torch.equal(v, entry["model_state"][k])
        tr = resumed.trainers[t]
        saved = entry["optimizer_state"]["state"]
        assert saved and tr.optimizer.state_dict()["state"].keys() == saved.keys()
        # Adam's moments live per parameter: compare them against the checkpoint tensor by tensor.
        params = list(resumed.policies[t].model.parameters())
        for i, st_saved in saved.items():
            st = tr.optimizer.state[params[i]]
            for key in ("exp_avg", "exp_avg_sq", "step"):
                assert torch.equal(torch.as_tensor(st[key]), torch.as_tensor(st_saved[key])), (t, i, key)
        assert any(saved[i]["exp_avg"].abs().sum() > 0 for i in saved)  # two epochs of updates: not fresh
        vn = entry["value_norm_state"]
        assert float(vn["count"]) > 0  # two batches of targets absorbed
        for k, v in tr.value_norm.state_dict().items():
            assert torch.equal(v, vn[k]), (t, k)
        assert tr.lr == entry["lr"] and all(g["lr"] == entry["lr"] for g in tr.optimizer.param_groups)
    # The logged win/draw/loss window (last 200 episodes) continues instead of restarting.
    saved_window = ck["counters"]["recent_outcomes"]
    assert saved_window and set(saved_window) <= {1, 2, 3}  # 4 envs x 16-step episodes: >= 4 finished
    logged = dict(read_metrics(tmp_path / "r")["collection/ants_win_rate"])[2]
    assert logged == pytest.approx(sum(o == 1 for o in saved_window) / len(saved_window), abs=1e-5)
    assert list(resumed.stats.recent) == saved_window
    assert "recent_outcomes" not in resumed.counters
    summary = resumed.run()
    assert summary["counters"]["epoch"] == 4 and summary["counters"]["frames"] == 4 * 32
    epochs = {e for e, _ in read_metrics(tmp_path / "r")["train/ants/loss_objective"]}
    assert epochs == {1, 2, 3, 4}


def test_resume_after_a_late_kill_logs_every_epoch_once_in_the_folder_it_was_given(tmp_path, monkeypatch):
    import shutil

    from eama.schema.config import ConfigError

    over = ["train.epochs=5", "curriculum=none", "train.checkpoint_every=2"]
    exp = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'r'}", *SMALL, *over])
    real_log = Experiment.log

    def dying_log(self, metrics, phase):
        if self.counters["epoch"] == 4 and "time/collect_s" in metrics:
            raise KeyboardInterrupt  # epoch 3 is logged, but the last checkpoint is epoch 2's
        real_log(self, metrics, phase)

    monkeypatch.setattr(Experiment, "log", dying_log)
    with pytest.raises(KeyboardInterrupt):
        exp.run()
    monkeypatch.setattr(Experiment, "log", real_log)
    assert load_checkpoint(tmp_path / "r")["counters"]["epoch"] == 2
    assert [e for e, _ in read_metrics(tmp_path / "r")["train/ants/loss_objective"]] == [1, 2, 3]
    # Resume a moved copy: it continues in the copy, and the original stays as it was.
    shutil.copytree(tmp_path / "r", tmp_path / "copy")
    original = (tmp_path / "r" / "metrics.csv").read_text()
    with pytest.raises(ConfigError, match="these overrides would be ignored"):
        Experiment.from_overrides([f"resume={tmp_path / 'copy'}", "train.epochs=50"])
    resumed = Experiment.from_overrides([f"resume={tmp_path / 'copy'}"])
    assert resumed.run_dir == (tmp_path / "copy").resolve()
    resumed.run()
    assert [e for e, _ in read_metrics(tmp_path / "copy")["train/ants/loss_objective"]] == [1, 2, 3, 4, 5]
    assert (tmp_path / "r" / "metrics.csv").read_text() == original


def test_resume_refuses_what_would_write_elsewhere_or_discard_results(tmp_path):
    import shutil

    from eama.storage.run_folder import check_resume_overrides

    _, summary = smoke(tmp_path, "arch=mlp", name="done")  # finished: stage1.pt at epoch 1, last.pt at 2
    ckdir = Path(summary["run_dir"]) / "checkpoints"
    with pytest.raises(CheckpointError, match="at epoch 1 but this run's last.pt is at epoch 2"):
        Experiment.from_overrides([f"resume={ckdir / 'stage1.pt'}"])
    loose = tmp_path / "loose" / "ck.pt"
    loose.parent.mkdir()
    shutil.copy(ckdir / "last.pt", loose)
    with pytest.raises(CheckpointError, match="not in a run folder's checkpoints/"):
        Experiment.from_overrides([f"resume={loose}"])
    # the run's checkpoints/ folder stands for its last.pt, as the run folder does
    assert load_checkpoint(ckdir)["_path"] == load_checkpoint(ckdir.parent)["_path"] == str(ckdir / "last.pt")
    with pytest.raises(CheckpointError, match="has no checkpoints/last.pt"):
        load_checkpoint(loose.parent)
    assert sorted(p.name for p in loose.parent.iterdir()) == ["ck.pt"]  # nothing written next to it
    # A checkpoint whose saved phases disagree with the ones derived now (e.g. an older version's).
    ck = torch.load(ckdir / "last.pt", weights_only=False)
    ck["phases"] = [{"name": "main", "epochs": 2, "stages": {"ants": "composite", "bugs": "composite"}}]
    torch.save(ck, ckdir / "last.pt")
    with pytest.raises(CheckpointError, match="curriculum phases"):
        Experiment.from_overrides([f"resume={ckdir.parent}"])
    del ck["phases"]  # a pre-"phases" checkpoint claiming to be in a phase this version does not have
    ck["counters"]["phase_index"] = 3
    torch.save(ck, ckdir / "last.pt")
    with pytest.raises(CheckpointError, match="in phase 3 of a curriculum this version runs in 2"):
        Experiment.from_overrides([f"resume={ckdir.parent}"])
    for entry in ck["teams"].values():  # a finished run's export (eama.results): no optimiser states
        entry.pop("optimizer_state")
    torch.save(ck, ckdir / "last.pt")
    with pytest.raises(CheckpointError, match="has no ants optimizer_state, bugs optimizer_state: it holds weights"):
        Experiment.from_overrides([f"resume={ckdir.parent}"])
    del ck["counters"], ck["rng"]  # weights only (as eama.storage.checkpoint.mat_checkpoint writes them)
    torch.save(ck, ckdir / "last.pt")
    with pytest.raises(CheckpointError, match="has no counters, rng, ants optimizer_state, bugs optimizer_state: it holds weights, not a"):
        Experiment.from_overrides([f"resume={ckdir.parent}"])
    # "no resume" spelled out is not a resume: other overrides are fine with it.
    for spelled in ("resume=null", "resume=", "~resume"):
        check_resume_overrides([spelled, "train.epochs=3"])


def test_existing_run_folder_is_never_overwritten(tmp_path):
    run = tmp_path / "taken"
    run.mkdir()
    (run / "precious.txt").write_text("keep")
    with pytest.raises(RunDirError, match="already exists and is not empty"):
        Experiment.from_overrides(["experiment=smoke", f"run_dir={run}"])
    assert sorted(p.name for p in run.iterdir()) == ["precious.txt"]
    # Auto-named folders never collide either.
    a = Experiment.from_overrides(["experiment=smoke", f"runs_root={tmp_path / 'auto'}"]).run_dir
    b = Experiment.from_overrides(["experiment=smoke", f"runs_root={tmp_path / 'auto'}"]).run_dir
    assert a != b


def test_bad_checkpoints_fail_before_any_work(tmp_path):
    exp, summary = smoke(tmp_path, "arch=mlp", name="src")  # a 2a1b checkpoint
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint at all")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": 1}, foreign)
    cases = [
        (["teams.bugs.init_from=/nonexistent/x.pt"], "does not exist"),
        ([f"teams.bugs.init_from={corrupt}"], "corrupt or not a torch file"),
        ([f"teams.bugs.init_from={foreign}"], "has format None; expected 'eama-checkpoint-v1'"),
        (["scenario=3a2b", "arch=mlp", f"teams.ants.init_from={summary['checkpoint']}"],
         "built for scenario '2a1b', this run is '3a2b'"),
        (["arch=mat", f"teams.ants.init_from={summary['checkpoint']}"], "holds a 'mlp' model"),
        # Same arch, other sizes: caught when the weights are loaded, still before the run folder exists.
        (["arch=mlp", "teams.ants.mlp.hidden=[16]", f"teams.ants.init_from={summary['checkpoint']}"],
         r"checkpoint model differs from this config's .*'hidden': \(\[32\], \[16\]\)"),
    ]
    for i, (over, match) in enumerate(cases):
        run = tmp_path / f"bad{i}"
        with pytest.raises(CheckpointError, match=match):
            Experiment.from_overrides(["experiment=smoke", f"run_dir={run}", *over])
        assert not run.exists()  # nothing was created
    with pytest.raises(CheckpointError, match="does not exist"):
        Experiment.from_overrides([f"resume={tmp_path / 'nothing'}"])
    # ... so the corrected command can reuse the same run_dir (no RunDirError).
    ok = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'bad5'}", *SMALL, "arch=mlp",
                                    f"teams.ants.init_from={summary['checkpoint']}"])
    assert ok.run_dir == tmp_path / "bad5" and (ok.run_dir / "checkpoints").is_dir()


def test_synthetic_mat_checkpoint_as_init_from(tmp_path):
    """Checkpoints written by mat_checkpoint() (synthetic / notebook ones) omit std_init: still loadable."""
    from eama.attribution.synthetic import synthetic_checkpoint

    path = tmp_path / "synthetic.pt"
    ck = synthetic_checkpoint(path, scenario="2a1b", d_model=16)  # d_ff defaults to d_model
    assert "std_init" not in ck["teams"]["ants"]["model_kwargs"]
    exp = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'run'}", *SMALL, "arch=mat",
                                     "teams.ants.mat.d_ff=16", "teams.ants.mat.std_init=0.3",
                                     "teams.ants.mat.obs_norm=true",  # the synthetic MAT's (the default profile's: false)
                                     f"teams.ants.init_from={path}"])
    entry = ck["teams"]["ants"]
    for k, v in exp.policies["ants"].model.state_dict().items():
        assert torch.equal(v, entry["model_state"][k]), k
        assert torch.equal(exp.init_states["ants"][k], entry["init_model_state"][k]), k
    # The loaded log_std wins over std_init=0.3 (synthetic_checkpoint perturbs the init's 1.0).
    assert not torch.allclose(exp.policies["ants"].model.log_std, torch.full((8,), 0.3))


def test_init_from_and_frozen_team(tmp_path):
    _, src = smoke(tmp_path, "arch=mlp", name="src")
    ck = load_checkpoint(src["checkpoint"])
    exp, summary = smoke(tmp_path, "arch=mlp", f"teams.bugs.init_from={src['checkpoint']}", "teams.bugs.frozen=true",
                         name="dst")
    out = load_checkpoint(summary["checkpoint"])
    for k, v in ck["teams"]["bugs"]["model_state"].items():  # frozen bugs kept the loaded weights exactly
        assert torch.equal(out["teams"]["bugs"]["model_state"][k], v)
        assert torch.equal(out["teams"]["bugs"]["init_model_state"][k], ck["teams"]["bugs"]["init_model_state"][k])
    assert "train/bugs/loss_objective" not in read_metrics(summary["run_dir"])


def test_stage_switch_resets_only_the_teams_whose_reward_changes(tmp_path):
    # smoke: 32 frames per epoch, minibatch 16, 2 mini-epochs -> 4 Adam steps per epoch; 1 + 1 epochs.
    _, summary = smoke(tmp_path, "arch=mlp", "teams.bugs.curriculum=false", "teams.bugs.reward=composite")
    ck = load_checkpoint(summary["checkpoint"])

    def adam_steps(team):
        return {int(s["step"]) for s in ck["teams"][team]["optimizer_state"]["state"].values()}

    assert adam_steps("ants") == {4}  # stage1 -> stage2: fresh Adam at the switch
    assert adam_steps("bugs") == {8}  # composite throughout: carried on
    assert ck["teams"]["bugs"]["value_norm_state"]["count"] > ck["teams"]["ants"]["value_norm_state"]["count"]


def test_evaluate_any_pair_of_checkpoints(smoke_run):
    from eama.evaluation.play import evaluate_checkpoints
    from eama.utils.stats import wilson_interval

    a = smoke_run("scenario=2a1b", "arch=mat")  # the runs test_smoke_trains_and_writes_checkpoint checked
    b = smoke_run("scenario=2a1b", "arch=mlp")
    s = evaluate_checkpoints(a["checkpoint"], b["checkpoint"], episodes=5, num_envs=3, video=False,
                             env_overrides={"arena__episode_steps": 12})
    assert s["episodes"] == 5 and (s["ants_arch"], s["bugs_arch"]) == ("mat", "mlp")
    assert sum(s[f"{k}_rate"] for k in ("ants_win", "bugs_win", "draw")) == pytest.approx(1.0)
    assert all(r["length"] <= 12 for r in s["results"])
    from eama.evaluation.play import format_summary  # the returns say which reward they sum
    assert s["reward"] == "composite" and "return" in format_summary(s) and "(reward=composite:" in format_summary(s)
    lo, hi = wilson_interval(3, 10)  # textbook value: 0.108-0.603
    assert (round(lo, 3), round(hi, 3)) == (0.108, 0.603)
    c = smoke_run("scenario=3a1b", "arch=mlp")
    with pytest.raises(CheckpointError, match="same scenario"):
        evaluate_checkpoints(a["checkpoint"], c["checkpoint"], episodes=1, video=False)


def test_multiprocess_collector_is_reproducible(tmp_path):
    runs = [smoke(tmp_path, "arch=mlp", "collector.num_workers=2", "train.epochs=2", name=f"w{i}")[1] for i in range(2)]
    assert runs[0]["counters"]["frames"] == 64
    values = []
    for summary in runs:
        m = read_metrics(summary["run_dir"])
        assert {e for e, _ in m["train/bugs/loss_objective"]} == {1, 2}
        values.append({k: v for k, v in m.items() if not k.startswith("time/")})
    # Same seed, same numbers: the workers' own RNGs (they sample the actions) are seeded too.
    assert len(values[0]) > 40 and values[0] == values[1]


def test_multiprocess_workers_act_with_the_updated_weights(tmp_path):
    import copy

    from eama.algo.registry import learner_step

    exp = Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'w'}", *SMALL, "arch=mlp",
                                     "collector.num_workers=2"])
    col = exp.make_collector(exp.phases[0]["stages"])
    try:
        it = iter(col)
        learner_step(exp.trainers, next(it).reshape(4, -1))
        before = {t: copy.deepcopy(exp.policies[t].model) for t in ("ants", "bugs")}
        learner_step(exp.trainers, next(it).reshape(4, -1))  # the weights move again ...
        col.update_policy_weights_()  # ... and reach the workers
        data = next(it)
    finally:
        col.shutdown()
    for t in ("ants", "bugs"):
        obs, act, stored = data[t, "observation"], data[t, "action"], data[t, "action_log_prob"]
        with torch.no_grad():
            now = exp.policies[t].model.dist(obs, act)[0].log_prob(act)
            old = before[t].dist(obs, act)[0].log_prob(act)
        torch.testing.assert_close(stored, now, rtol=1e-4, atol=1e-4)
        assert (stored - old).abs().max() > 1e-3  # the previous weights would not explain the batch


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=240)


def test_cli_train_multirun_and_bad_input(tmp_path):
    r = _cli("-m", "eama.train", "-m", "experiment=smoke", "arch=mat,mlp", f"runs_root={tmp_path}",
             "hydra.sweep.dir=" + str(tmp_path / "multirun"), *SMALL)
    assert r.returncode == 0, r.stderr[-2000:]
    # a multirun job's run folder is Hydra's: <hydra.sweep.dir>/<job num>-<run name>
    runs = sorted(p.name for p in (tmp_path / "multirun").iterdir() if p.is_dir())  # and Hydra's multirun.yaml
    assert runs == ["0-smoke-2a1b-mat-mat-s0", "1-smoke-2a1b-mlp-mlp-s0"]
    assert all((tmp_path / "multirun" / p / "summary.json").is_file() for p in runs)
    assert r.stdout.count("checkpoint :") == 2
    r = _cli("-m", "eama.train", "experiment=smoke", "hydra.run.dir=" + str(tmp_path / "single"), *SMALL)
    assert r.returncode == 0 and (tmp_path / "single" / "summary.json").is_file()  # hydra.run.dir is the run folder
    r = _cli("-m", "eama.train", "experiment=smoke", "collector.num_envs=0", "algo.lr=inf", f"runs_root={tmp_path / 'x'}")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip() == ("eama.train: invalid configuration: collector.num_envs must be >= 1, got 0; "
                                "algo.lr must be a finite number in (0, 1], got inf")  # one line, both named
    assert not (tmp_path / "x").exists()
    r = _cli("-m", "eama.evaluate", "ants=/nonexistent.pt", "bugs=/nonexistent.pt")
    assert r.returncode != 0 and "does not exist" in r.stderr


def test_bench_train_prints_final_json(capsys):
    from eama.bench.train import main

    main(["scenario=2a1b", "arch=mat", "bugs_arch=mlp", "num_envs=4", "horizon=8", "minibatch_size=16",
          "mini_epochs=1", "epochs=1"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    res = json.loads(last)
    # "ratio" is rounded to 3 decimals (and the rates to 0.1): a slow single epoch gives ratios ~0.003
    assert res["ratio"] == pytest.approx(res["train_frames_per_s"] / res["env_frames_per_s"], rel=1e-2, abs=1e-3)
    assert res["env_frames_per_s"] > 0 and res["peak_rss_mb"] > 0
    assert res["decode"]["ants"]["arch"] == "mat" and res["decode"]["ants"]["act_ms"] > 0
    assert "autoregressive_over_teacher_forced" in res["decode"]["ants"]
    assert res["decode"]["bugs"]["arch"] == "mlp"
    for team in ("ants", "bugs"):  # both clamps timed on the same minibatch, and the ratio of the two
        c = res["clamp"][team]
        assert c["hard_ms"] > 0 and c["smooth_over_hard"] == pytest.approx(c["smooth_ms"] / c["hard_ms"])
    # The per-epoch breakdown agrees with the rates it came from (4 envs x 8 steps = 32 frames per epoch),
    # and the bound is the simulation's share of simulation + learning (no timing relation is asserted:
    # whether it exceeds the ratio depends on the host's load).
    parts = res["epoch_s"]  # the rates are rounded to 0.1 frames/s: a slow epoch (a loaded host) is off by 0.05 / rate
    train, env = res["train_frames_per_s"], res["env_frames_per_s"]
    assert parts["total"] == pytest.approx(32 / train, rel=1e-2 + 0.05 / train)
    assert parts["simulate"] == pytest.approx(32 / env, rel=1e-2 + 0.05 / env)
    assert parts["update_ants"] > 0 and parts["update_bugs"] > 0 and parts["advantages"] > 0
    learn = parts["simulate"] + parts["update_ants"] + parts["update_bugs"] + parts["advantages"]
    assert res["ratio_bound_free_rollout"] == pytest.approx(parts["simulate"] / learn, rel=1e-2, abs=1e-3)


def test_checkpoints_record_their_profile_and_refuse_another(tmp_path):
    _, src = smoke(tmp_path, "arch=mlp", "profile=paper", name="paper")
    ck = load_checkpoint(src["checkpoint"])
    from eama.evaluation.play import evaluate_checkpoints
    from eama.storage.checkpoint import env_overrides

    assert ck["config"]["profile"] == "paper" and env_overrides(ck)["profile"] == "paper"
    # Evaluation rebuilds the checkpoint's arena ...
    s = evaluate_checkpoints(src["checkpoint"], src["checkpoint"], episodes=2, num_envs=2, video=False,
                             env_overrides={**env_overrides(ck), "arena__episode_steps": 5})
    assert s["episodes"] == 2 and max(r["length"] for r in s["results"]) <= 5  # paper: time runs out at T
    # ... and refuses another profile, naming both.
    with pytest.raises(CheckpointError, match=r"trained in the 'paper' arena profile, but profile='authors'"):
        evaluate_checkpoints(src["checkpoint"], src["checkpoint"], episodes=2, num_envs=2, video=False,
                             profile="authors")
    with pytest.raises(CheckpointError, match=r"'paper' arena profile, but profile='authors' was asked for"):
        Experiment.from_overrides(["experiment=smoke", f"run_dir={tmp_path / 'x'}", *SMALL, "arch=mlp",
                                   f"teams.bugs.init_from={src['checkpoint']}"])
    assert not (tmp_path / "x").exists()
    # A checkpoint from before profiles (no config.profile) is the paper arena's.
    legacy = {k: v for k, v in ck.items() if k != "_path"}
    legacy["config"] = {k: v for k, v in ck["config"].items() if k != "profile"}
    from eama.storage.checkpoint import checkpoint_profile

    assert checkpoint_profile(legacy) == "paper"


def test_parallel_runs_of_one_name_never_share_a_folder(tmp_path, monkeypatch):
    """Jobs of the same settings started in the same second (a parallel launcher) each get a folder of
    their own: the folder is claimed by the mkdir that succeeds, not chosen after an exists() check."""
    import threading

    import eama.storage.run_folder as rf
    from eama.schema.config import Config

    cfg = Config()
    cfg.runs_root = str(tmp_path / "runs")
    monkeypatch.setattr(rf, "run_name", lambda cfg, stamp=None: "same-second")
    barrier, made = threading.Barrier(8), []

    def job():
        barrier.wait()
        made.append(rf.make_run_dir(cfg, None)[0])

    threads = [threading.Thread(target=job) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(p.name for p in made) == ["same-second"] + [f"same-second-{i}" for i in range(1, 8)]


def test_stage_end_evaluations_show_progress_with_the_bar(tmp_path, capsys):
    """The evaluation after each phase plays its episodes under a bar of its own (a laptop run's takes
    minutes); with the bar off (smoke), nothing is drawn."""
    smoke(tmp_path, "logger.progress_bar=true", "arch=mlp", name="bar")
    err = capsys.readouterr().err
    assert "evaluation (stage1)" in err and "evaluation (" in err.split("evaluation (stage1)", 1)[1]
    smoke(tmp_path, "arch=mlp", name="quiet")
    assert "evaluation (" not in capsys.readouterr().err
