"""eama/report_data.py on hand-built run folders: values checked against hand computations."""
import csv
import json

import pytest

from eama.config import Config
from eama.report_data import load_run


def make_run(folder, epochs=10, sessions=({"cores": 2, "start_epoch": 0},), epoch_time=None):
    """A finished run folder with the files load_run reads: stage-1 reward r = epoch, win rate = epoch / 100,
    and per-epoch training times `epoch_time(e)` (collect + train seconds)."""
    folder.mkdir(parents=True)
    cfg = Config()
    cfg.train.epochs = epochs
    (folder / "config.json").write_text(json.dumps(cfg.to_dict()))
    epoch_time = epoch_time or (lambda e: 1.0)
    n1 = epochs // 2
    with open(folder / "metrics.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["epoch", "frames", "phase", "name", "value"])
        for e in range(1, epochs + 1):
            phase = "stage1" if e <= n1 else "stage2"
            w.writerow([e, 0, phase, "collection/ants/probe/stage1_episode_reward", float(e)])
            w.writerow([e, 0, phase, "collection/ants_win_rate", e / 100])
            w.writerow([e, 0, phase, "time/collect_s", 0.75 * epoch_time(e)])
            w.writerow([e, 0, phase, "time/train_s", 0.25 * epoch_time(e)])
    wall = sum(epoch_time(e) for e in range(1, epochs + 1))
    (folder / "summary.json").write_text(json.dumps({"counters": {"epoch": epochs, "frames": 0, "wall_time_s": wall}}))
    (folder / "provenance.json").write_text(json.dumps({"sessions": [dict(s) for s in sessions]}))
    return folder


def test_cpu_hours_of_one_session_are_wall_time_times_cores(tmp_path):
    r = load_run(make_run(tmp_path / "run-s0", epochs=10, epoch_time=lambda e: 360.0))
    assert r.cpu_hours == pytest.approx(10 * 360.0 * 2 / 3600)  # 2 CPU-hours


def test_cpu_hours_of_a_resumed_run_count_each_session_at_its_own_cores(tmp_path):
    # 4 epochs on a 2-core laptop, then resumed at epoch 4 on a 16-core node for the other 6 (360 s each):
    # 4 x 360 x 2 + 6 x 360 x 16 = 37,440 CPU-s = 10.4 CPU-hours (not 10 x 360 x 16 / 3600 = 16).
    sessions = ({"cores": 2, "start_epoch": 0}, {"cores": 16, "start_epoch": 4})
    r = load_run(make_run(tmp_path / "run-s0", epochs=10, sessions=sessions, epoch_time=lambda e: 360.0))
    assert r.cpu_hours == pytest.approx(10.4)
    # A last session that only redid the final evaluation (resumed at the last epoch, no training) on
    # another machine does not re-price the training: 10 x 360 x 2 / 3600 = 2 CPU-hours.
    sessions = ({"cores": 2, "start_epoch": 0}, {"cores": 16, "start_epoch": 10})
    r = load_run(make_run(tmp_path / "run-s1", epochs=10, sessions=sessions, epoch_time=lambda e: 360.0))
    assert r.cpu_hours == pytest.approx(2.0)


def test_measured_cpu_time_replaces_wall_time_times_cores_only_when_every_epoch_has_it(tmp_path):
    # Two trainings sharing 2 cores: 10 epochs of 360 s wall, 300 CPU-s each -> 3000 CPU-s (not 7200).
    def with_cpu(run, epochs):
        with open(run / "metrics.csv", "a", newline="") as f:
            for e in epochs:
                csv.writer(f).writerow([e, 0, "stage1" if e <= 5 else "stage2", "time/cpu_s", 300.0])
        return run

    r = load_run(with_cpu(make_run(tmp_path / "a-s0", epochs=10, epoch_time=lambda e: 360.0), range(1, 11)))
    assert r.cpu_measured and r.cpu_hours == pytest.approx(3000 / 3600)
    # measured in only some epochs (a run resumed under code that logs it): wall time x cores, 2 CPU-hours
    r = load_run(with_cpu(make_run(tmp_path / "b-s0", epochs=10, epoch_time=lambda e: 360.0), range(6, 11)))
    assert not r.cpu_measured and r.cpu_hours == pytest.approx(2.0)


def test_crossplay_refuses_two_different_runs_of_one_name(tmp_path):
    # The matrix, the ratings and the tables key policies by run name: two runs named alike (a pool and
    # another root, say) would overwrite each other's pairings silently.
    from eama.crossplay import CrossplayError, collect_runs

    for root in ("laptop", "smoke"):
        run = tmp_path / root / "mat-cur_vs_mat-cur-s0"
        (run / "checkpoints").mkdir(parents=True)
        (run / "config.json").write_text("{}")
        (run / "summary.json").write_text("{}")
    with pytest.raises(CrossplayError, match="mat-cur_vs_mat-cur-s0"):
        collect_runs([tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0", tmp_path / "smoke" / "mat-cur_vs_mat-cur-s0"],
                     log=lambda msg: None)
    # the same run named twice (and a link to it) is one policy
    (tmp_path / "link").symlink_to(tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0")
    assert len(collect_runs([tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0", tmp_path / "link"], log=lambda m: None)) == 1


def test_a_training_logs_its_process_cpu_time_within_wall_time_times_cores(smoke_run):
    # Bounds from the definition: CPU time is positive and at most the epoch's wall time on every core.
    from pathlib import Path

    from eama.metrics_log import read_metrics
    from eama.provenance import available_cores

    run = Path(smoke_run()["run_dir"])
    m = read_metrics(run)
    cpu, collect, train = (dict(m[k]) for k in ("time/cpu_s", "time/collect_s", "time/train_s"))
    assert set(cpu) == set(collect) == set(range(1, len(collect) + 1))
    for e, c in cpu.items():
        assert 0 < c <= (collect[e] + train[e]) * available_cores() * 1.05 + 0.05, e
    r = load_run(run)
    assert r.cpu_measured and r.cpu_hours == pytest.approx(sum(cpu.values()) / 3600)
