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
