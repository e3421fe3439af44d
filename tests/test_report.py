"""eama/analysis/data.py on hand-built run folders: values checked against hand computations."""
import csv
import json
import math

import numpy as np
import pytest

from eama.analysis.data import load_run
from eama.schema.config import Config


def make_run(folder, epochs=10, sessions=({"cores": 2, "start_epoch": 0},), epoch_time=None, stage1=float,
             logged=lambda e: True):
    """A finished run folder with the files load_run reads: stage-1 reward r = stage1(epoch) (default the
    epoch), win rate = epoch / 100, and per-epoch training times `epoch_time(e)` (collect + train seconds);
    the stage-1 reward is logged in the epochs where logged(e)."""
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
            if logged(e):
                w.writerow([e, 0, phase, "collection/ants/probe/stage1_episode_reward", stage1(e)])
            w.writerow([e, 0, phase, "collection/ants_win_rate", e / 100])
            w.writerow([e, 0, phase, "time/collect_s", 0.75 * epoch_time(e)])
            w.writerow([e, 0, phase, "time/train_s", 0.25 * epoch_time(e)])
    wall = sum(epoch_time(e) for e in range(1, epochs + 1))
    (folder / "summary.json").write_text(json.dumps({"counters": {"epoch": epochs, "frames": 0, "wall_time_s": wall}}))
    (folder / "provenance.json").write_text(json.dumps({"sessions": [dict(s) for s in sessions]}))
    return folder


def _append_rows(run, rows):
    with open(run / "metrics.csv", "a", newline="") as f:
        csv.writer(f).writerows(rows)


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
    # A session that did not record its cores: unknown (the report says so), not priced at the other's 16.
    sessions = ({"start_epoch": 0}, {"cores": 16, "start_epoch": 4})
    r = load_run(make_run(tmp_path / "run-s2", epochs=10, sessions=sessions, epoch_time=lambda e: 360.0))
    assert r.cpu_hours is None


def test_epochs_trained_twice_are_priced_once_at_the_session_that_kept_them():
    from eama.analysis.data import session_cpu_seconds

    # Session 1 (2 cores) trained epochs 1-7 but its last checkpoint was epoch 5; session 2 (4 cores)
    # resumed there and trained 6-10 again, slower. metrics.csv then holds epochs 6 and 7 twice: the later
    # rows count. By hand: 5 x (1 + 1) s x 2 cores + 5 x (3 + 1) s x 4 cores = 20 + 80 = 100 CPU-s.
    first = [(e, 1.0) for e in range(1, 8)]
    metrics = {"time/collect_s": first + [(e, 3.0) for e in range(6, 11)],
               "time/train_s": first + [(e, 1.0) for e in range(6, 11)]}
    sessions = [{"cores": 2, "start_epoch": 0}, {"cores": 4, "start_epoch": 5}]
    assert session_cpu_seconds(sessions, metrics) == pytest.approx(100.0)
    assert session_cpu_seconds(sessions, {}) is None  # no epoch times
    assert session_cpu_seconds([{"cores": 2, "start_epoch": 0}, {"start_epoch": 5}], metrics) is None


def test_measured_cpu_time_replaces_wall_time_times_cores_only_when_every_epoch_has_it(tmp_path):
    # Two trainings sharing 2 cores: 10 epochs of 360 s wall, 300 CPU-s each -> 3000 CPU-s (not 7200).
    def with_cpu(run, epochs):
        _append_rows(run, [[e, 0, "stage1" if e <= 5 else "stage2", "time/cpu_s", 300.0] for e in epochs])
        return run

    r = load_run(with_cpu(make_run(tmp_path / "a-s0", epochs=10, epoch_time=lambda e: 360.0), range(1, 11)))
    assert r.cpu_measured and r.cpu_hours == pytest.approx(3000 / 3600)
    # measured in only some epochs (a run resumed under code that logs it): wall time x cores, 2 CPU-hours
    r = load_run(with_cpu(make_run(tmp_path / "b-s0", epochs=10, epoch_time=lambda e: 360.0), range(6, 11)))
    assert not r.cpu_measured and r.cpu_hours == pytest.approx(2.0)


def test_crossplay_refuses_two_different_runs_of_one_name(tmp_path):
    # The matrix, the ratings and the tables key policies by run name: two runs named alike (a pool and
    # another root, say) would overwrite each other's pairings silently.
    from eama.analysis.crossplay import CrossplayError, check_unique_names, collect_runs

    for root in ("laptop", "smoke"):
        run = tmp_path / root / "mat-cur_vs_mat-cur-s0"
        (run / "checkpoints").mkdir(parents=True)
        (run / "config.json").write_text("{}")
        (run / "summary.json").write_text("{}")
    runs = collect_runs([tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0", tmp_path / "smoke" / "mat-cur_vs_mat-cur-s0"],
                        log=lambda msg: None)
    assert len(runs) == 2  # found; refused once they are to play together (load_policies, after --scenario)
    with pytest.raises(CrossplayError, match="two different runs are named 'mat-cur_vs_mat-cur-s0'"):
        check_unique_names(runs)
    # the same run named twice (and a link to it) is one policy
    (tmp_path / "link").symlink_to(tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0")
    assert len(collect_runs([tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0", tmp_path / "link"], log=lambda m: None)) == 1
    # the way out the error names: the other campaign's run linked under a name of its own plays beside it
    (tmp_path / "4x-mat-cur_vs_mat-cur-s0").symlink_to(tmp_path / "smoke" / "mat-cur_vs_mat-cur-s0")
    both = collect_runs([tmp_path / "laptop" / "mat-cur_vs_mat-cur-s0", tmp_path / "4x-mat-cur_vs_mat-cur-s0"], log=lambda m: None)
    check_unique_names(both)
    assert sorted(r.name for r in both) == ["4x-mat-cur_vs_mat-cur-s0", "mat-cur_vs_mat-cur-s0"]


def test_a_training_logs_its_process_cpu_time_within_wall_time_times_cores(smoke_run):
    # Bounds from the definition: CPU time is positive and at most the epoch's wall time on every core.
    from pathlib import Path

    from eama.storage.metrics_log import read_metrics
    from eama.storage.provenance import available_cores

    run = Path(smoke_run()["run_dir"])
    m = read_metrics(run)
    cpu, collect, train = (dict(m[k]) for k in ("time/cpu_s", "time/collect_s", "time/train_s"))
    assert set(cpu) == set(collect) == set(range(1, len(collect) + 1))
    for e, c in cpu.items():
        assert 0 < c <= (collect[e] + train[e]) * available_cores() * 1.05 + 0.05, e
    r = load_run(run)
    assert r.cpu_measured and r.cpu_hours == pytest.approx(sum(cpu.values()) / 3600)


def test_t_quantile_matches_the_printed_table_and_closed_forms():
    from eama.analysis.data import t975

    # Student's t 0.975 quantiles as printed in statistics tables (e.g. NIST/SEMATECH e-Handbook, Table 1.3.6.7.2)
    for df, q in {1: 12.706, 2: 4.303, 3: 3.182, 5: 2.571, 10: 2.228, 30: 2.042, 100: 1.984}.items():
        assert t975(df) == pytest.approx(q, abs=1e-3), df
    # closed forms: df=1 is Cauchy, tan(0.475 pi); df=2 solves 1/2 + t / (2 sqrt(2 + t^2)) = 0.975
    assert t975(1) == pytest.approx(math.tan(0.475 * math.pi), abs=1e-6)
    assert t975(2) == pytest.approx(0.95 * math.sqrt(2 / (1 - 0.95 ** 2)), abs=1e-6)
    # real df (Welch) lie between their integer neighbours; fewer than 1 df has no interval
    assert t975(3) < t975(2.5) < t975(2)
    assert math.isnan(t975(0)) and math.isnan(t975(float("nan")))
    assert t975(float("inf")) == pytest.approx(1.959964, abs=1e-5)  # the normal's quantile


def test_welch_interval_uses_welch_satterthwaite_df_and_ignores_missing_values():
    from eama.analysis.data import diff_ci, t975, welch_df

    # equal sizes and variances: df = 2(n - 1) = 4; se = sqrt(1/3 + 1/3)
    m, lo, hi, n = diff_ci([0.0, 1.0, 2.0], [1.0, 2.0, 3.0])
    half = 2.776 * math.sqrt(2 / 3)
    assert (m, n) == (-1.0, 3) and lo == pytest.approx(-1 - half, abs=2e-3) and hi == pytest.approx(-1 + half, abs=2e-3)
    # unequal variances (1 and 4, n = 3 each): df = (1/3 + 4/3)^2 / ((1/3)^2 / 2 + (4/3)^2 / 2) = 50/17
    assert welch_df(1.0, 3, 4.0, 3) == pytest.approx(50 / 17)
    m, lo, hi, _ = diff_ci([0.0, 1.0, 2.0], [0.0, 2.0, 4.0])
    assert hi - m == pytest.approx(t975(50 / 17) * math.sqrt(5 / 3))
    # a seed whose value is missing (NaN) is left out, not turned into a NaN interval
    assert diff_ci([0.0, float("nan"), 1.0, 2.0], [1.0, 2.0, None, 3.0]) == diff_ci([0.0, 1.0, 2.0], [1.0, 2.0, 3.0])


def test_first_and_final_windows_count_epochs_not_logged_points(tmp_path):
    # 100 epochs, stage 1 = epochs 1-50, so a 10% window is 5 epochs. The reward r = epoch is logged every
    # epoch up to 25, then every 5th: 30 points. By epochs: first = mean(1..5) = 3, final = the one point in
    # epochs 46-50, 50 (by points the last 3 would be 40, 45, 50 -> 45).
    r = load_run(make_run(tmp_path / "a-s0", epochs=100, logged=lambda e: e <= 25 or e % 5 == 0))
    assert len(r.stage1[0]) == 30
    assert r.first("stage1") == pytest.approx(3.0) and r.final("stage1") == pytest.approx(50.0)


def test_peak_is_the_best_window_of_consecutive_epochs(tmp_path):
    # a hump r = 10 - |e - 20| over stage-1 epochs 1-50: the best 5 consecutive epochs are 18-22,
    # mean (8 + 9 + 10 + 9 + 8) / 5 = 8.8, while the final value is 10 - mean(26..30) = -18
    from eama.analysis.claims import CLAIMS, judge
    from eama.analysis.report import _run_value

    r = load_run(make_run(tmp_path / "a-s0", epochs=100, stage1=lambda e: 10.0 - abs(e - 20)))
    assert r.peak("stage1") == pytest.approx(8.8) and r.final("stage1") == pytest.approx(-18.0)
    stays_below_zero = next(c for c in CLAIMS if c.id == "5g")
    assert judge(stays_below_zero, _run_value(r, stays_below_zero.metric)) == "disagree"  # it rose above zero
    # a one-epoch spike of 100 on -5 is averaged over its window: (100 - 4 * 5) / 5 = 16
    r = load_run(make_run(tmp_path / "b-s0", epochs=100, stage1=lambda e: 100.0 if e == 30 else -5.0))
    assert r.peak("stage1") == pytest.approx(16.0)
    # logged only every 10th epoch (-5, -5, 3, -5, -5): a 5-epoch window holds one point, so each window
    # is extended back to 3 points (half of 5, rounded up); the best, (-5 - 5 + 3) / 3, not the lone 3
    r = load_run(make_run(tmp_path / "c-s0", epochs=100, stage1=lambda e: 3.0 if e == 30 else -5.0,
                          logged=lambda e: e % 10 == 0))
    assert r.peak("stage1") == pytest.approx(-7 / 3)


def test_the_interval_verdict_judges_every_value_of_the_interval():
    from eama.analysis.claims import Claim, judge_interval

    near = Claim("x", "f", "3a2b", "s", "stage2_win_rate", "approx", "MAT ants", value=0.9)  # accepts [0.8, 1.0]
    assert judge_interval(near, 0.82, 0.95) == "agree"
    assert judge_interval(near, 0.5, 0.7) == "disagree"
    assert judge_interval(near, 0.7, 0.85) == "straddles"
    assert judge_interval(near, float("nan"), float("nan")) == "-"
    below = Claim("y", "f", "3a2b", "s", "stage1_peak", "below", "MLP ants", value=0.0)  # accepts (-inf, 0)
    assert judge_interval(below, -2.0, -1.0) == "agree"
    assert judge_interval(below, 0.0, 1.0) == "disagree"  # 0 itself is not below 0
    assert judge_interval(below, -1.0, 1.0) == "straddles"


def test_claims_figure_draws_a_scenarios_measured_claims_only(tmp_path, drawn_figures):
    from eama.analysis.claims import CLAIMS
    from eama.analysis.report import plot_claims

    def row(cid, value, values=(), seeds=None):
        c = next(c for c in CLAIMS if c.id == cid)
        return {"id": c.id, "scenario": c.scenario, "study": c.study, "subject": c.subject, "other": c.other,
                "metric": c.metric, "value": value, "lo": value - 0.1, "hi": value + 0.1, "values": list(values),
                "seeds": len(values) if seeds is None else seeds, "by_numbers": "agree"}

    nan = float("nan")
    unmeasured = [row("6c", nan, seeds=0), row("5e", nan, seeds=0)]
    assert plot_claims(unmeasured, "3a2b", tmp_path / "none.png") is None and not (tmp_path / "none.png").exists()
    measured = unmeasured + [row("6d", 0.57, [0.55, 0.59]), row("5g", -38.0, [-39.0, -37.0])]
    assert plot_claims(measured, "2a1b", tmp_path / "other.png") is None  # no 2v1 claim among them
    measured[-1]["by_numbers"] = "disagree"
    out = plot_claims(measured, "3a2b", tmp_path / "claims.png")
    assert out == tmp_path / "claims.png" and out.stat().st_size > 10_000
    wins, rewards = drawn_figures[0].axes  # win-rate claims left, stage-1 reward claims right
    # Rows bottom-up in reverse order of the table: 6d at y=0, 6c (no runs) at y=1.
    assert [t.get_text().split()[0] for t in wins.get_yticklabels()] == ["6d", "6c"]
    assert [t.get_text().split()[0] for t in rewards.get_yticklabels()] == ["5g", "5e"]
    assert [t.get_text() for t in wins.texts] == ["no runs yet"] and wins.texts[0].get_position()[1] == 1

    def marks(ax, marker):
        return [(list(ln.get_xdata()), list(ln.get_ydata()), ln.get_color()) for ln in ax.lines if ln.get_marker() == marker]

    assert marks(wins, "D") == [([0.57], [0], "tab:green")]  # the mean, coloured by the verdict
    assert marks(rewards, "D") == [([-38.0], [0], "tab:red")]
    assert marks(wins, "o")[0][:2] == ([0.55, 0.59], [0, 0])  # each seed
    interval = [ln for ln in wins.lines if ln.get_marker() in ("None", "", None)]
    assert [list(ln.get_xdata()) for ln in interval] == [[pytest.approx(0.47), pytest.approx(0.67)]]


def test_intervals_are_cut_to_what_their_quantity_can_take():
    from eama.analysis.data import RATE_DIFF_RANGE, RATE_RANGE, aggregate, diff_ci, mean_ci
    from eama.evaluation.formation import METRICS, RANGES

    # two seeds, 0.9 and 1.0: mean 0.95, sd 0.1 / sqrt 2, half = 12.706 * 0.05 = 0.635 -> [0.315, 1.585]
    m, lo, hi, n = mean_ci([0.9, 1.0])
    assert (m, n) == (pytest.approx(0.95), 2) and lo == pytest.approx(0.3147, abs=1e-3) and hi == pytest.approx(1.5853, abs=1e-3)
    m, lo, hi, n = mean_ci([0.9, 1.0], RATE_RANGE)  # a win rate cannot pass 1: the upper end is cut, the rest kept
    assert (m, n) == (pytest.approx(0.95), 2) and lo == pytest.approx(0.3147, abs=1e-3) and hi == 1.0
    # a difference of rates: [0.9, 1.0] - [0.0, 0.1] = 0.9, se = sqrt(0.005), Welch df 2, t 4.303 -> [0.596, 1.204]
    m, lo, hi, _ = diff_ci([0.9, 1.0], [0.0, 0.1], RATE_DIFF_RANGE)
    assert m == pytest.approx(0.9) and lo == pytest.approx(0.9 - 4.3027 * math.sqrt(0.005), abs=1e-3) and hi == 1.0
    # one seed keeps its NaN bounds; an interval inside the range is untouched
    assert math.isnan(mean_ci([0.5], RATE_RANGE)[1]) and mean_ci([0.48, 0.5, 0.52], RATE_RANGE) == mean_ci([0.48, 0.5, 0.52])
    # every formation metric (and the push count) has a range; fractions are cut at 0 below
    assert set(RANGES) == {*METRICS, "joint_pushes"}
    assert mean_ci([0.0, 0.02], RANGES["joint_push"])[1] == 0.0 and mean_ci([0.0, 0.02])[1] < 0
    # the figure's band: the same cut, pointwise
    class R:
        stage2 = (np.array([1, 2]), np.array([0.9, 0.0]))

    class S:
        stage2 = (np.array([1, 2]), np.array([1.0, 0.1]))

    _, mean, lo, hi = aggregate([R(), S()], "stage2", 1, RATE_RANGE)
    assert mean == pytest.approx([0.95, 0.05]) and hi[0] == 1.0 and lo[1] == 0.0
    assert lo[0] == pytest.approx(0.3147, abs=1e-3) and hi[1] == pytest.approx(0.6853, abs=1e-3)


def test_the_report_says_what_made_a_runs_tree_dirty():
    from eama.analysis.report import _dirty

    assert _dirty(False, ()) == "" and _dirty(None, ()) == ""
    assert _dirty(True, ()) == " (dirty)"  # a run from before provenance recorded the changes
    assert _dirty(True, ("?? chainA.log", "?? chainB.log")) == " (dirty: ?? chainA.log; ?? chainB.log)"
    many = tuple(f" M eama/m{i}.py" for i in range(5))
    assert _dirty(True, many) == " (dirty:  M eama/m0.py;  M eama/m1.py;  M eama/m2.py; ...)"


def test_a_run_shared_by_two_studies_is_listed_once_with_both_roles():
    from eama.analysis.report import merge_shared

    def entry(study, condition, folder):
        return {"study": study, "scenario": "3a2b", "condition": condition, "run": folder.rsplit("/", 1)[-1],
                "folder": folder, "state": "stopped", "epoch": 5, "epochs": 800}

    shared = "runs/3a2b/mlp-cur_vs_mlp-cur-s2"
    out = merge_shared([entry("arch_ablation", "MLP ants", shared), entry("arch_ablation", "MAT ants", "runs/3a2b/x-s2"),
                        entry("curriculum_robustness", "curriculum ants", shared),
                        entry("arch_ablation", "MLP ants", shared)])  # the same role twice: once
    assert [u["folder"] for u in out] == [shared, "runs/3a2b/x-s2"]
    assert out[0]["roles"] == ["arch_ablation/3a2b, MLP ants", "curriculum_robustness/3a2b, curriculum ants"]
    assert out[0]["study"] == "arch_ablation" and out[1]["roles"] == ["arch_ablation/3a2b, MAT ants"]


def test_the_2a1b_robustness_comparison_separates_what_12g_and_12h_both_accept():
    """12g (MAT ants toward 40, +-8) and 12h (MLP ants 30-34, +-6.8) both accept 35; the paper's "outpacing"
    is 12i, MAT minus MLP 6-10 (+-2): equal ants disagree, a lead of 8 agrees."""
    from eama.analysis.claims import CLAIMS, judge, paper_text

    c = {x.id: x for x in CLAIMS}
    assert judge(c["12g"], 35.0) == judge(c["12h"], 35.0) == "agree"
    assert judge(c["12i"], 35.0 - 35.0) == "disagree" and judge(c["12i"], 40.0 - 32.0) == "agree"
    assert judge(c["12i"], 3.9) == "disagree" and judge(c["12i"], 12.0) == "agree"  # accepted: [4, 12]
    assert (c["12i"].subject, c["12i"].other, paper_text(c["12i"])) == ("MAT ants", "MLP ants", "diff 6-10")


@pytest.mark.parametrize("kind, fields, inside, outside", [
    # win rates: tolerance 0.1 -> approx 0.55 accepts [0.45, 0.65] (boundaries included: 0.5 +- 0.25 are exact)
    ("approx", {"value": 0.55}, [0.46, 0.55, 0.64], [0.44, 0.66]),
    ("approx", {"value": 0.5, "tol": 0.25}, [0.25, 0.75], [0.2499, 0.7501]),
    ("diff_approx", {"value": 0.2}, [0.11, 0.29], [0.09, 0.31]),
    # a range widened by the tolerance: 0.2-0.3 accepts [0.1, 0.4]
    ("diff_range", {"lo": 0.2, "hi": 0.3}, [0.11, 0.25, 0.39], [0.09, 0.41]),
    # one-sided claims are strict: "> 0.6" does not accept 0.6 itself
    ("above", {"value": 0.6}, [0.61, 1.0], [0.6, 0.5]),
    ("below", {"value": 0.0}, [-0.01], [0.0, 0.2]),
])
def test_judge_every_claim_kind_at_its_boundaries(kind, fields, inside, outside):
    from eama.analysis.claims import Claim, judge, judge_interval

    c = Claim("x", "Fig. 0", "3a2b", "arch_ablation", "stage2_win_rate", kind, "MAT ants", **fields)
    assert [judge(c, v) for v in inside] == ["agree"] * len(inside)
    assert [judge(c, v) for v in outside] == ["disagree"] * len(outside)
    assert judge(c, float("nan")) == "not comparable"
    assert judge_interval(c, min(inside), max(inside)) == "agree"  # every value between accepted ends is accepted
    o, i = outside[0], inside[0]
    assert judge_interval(c, min(o, i), max(o, i)) == "straddles"
    assert judge_interval(c, float("nan"), 0.5) == "-"


def test_judge_interval_disagrees_only_when_no_value_is_accepted():
    from eama.analysis.claims import Claim, judge_interval

    c = Claim("x", "Fig. 0", "3a2b", "arch_ablation", "stage2_win_rate", "approx", "MAT ants", value=0.9)
    assert judge_interval(c, 0.5, 0.79) == "disagree" and judge_interval(c, 0.5, 0.8) == "straddles"
    above = Claim("y", "Fig. 0", "3a2b", "arch_ablation", "stage2_win_rate", "above", "MAT ants", value=0.6)
    assert judge_interval(above, 0.3, 0.6) == "disagree"  # open: 0.6 itself is not above 0.6
    assert judge_interval(above, 0.3, 0.61) == "straddles"


def test_smooth_is_a_trailing_mean_of_what_exists_so_far():
    from eama.analysis.data import smooth

    ys = np.array([1.0, 2.0, 3.0, 4.0, 10.0])
    np.testing.assert_allclose(smooth(ys, 2), [1.0, 1.5, 2.5, 3.5, 7.0])
    np.testing.assert_allclose(smooth(ys, 3), [1.0, 1.5, 2.0, 3.0, 17 / 3])
    np.testing.assert_allclose(smooth(ys, 99), np.cumsum(ys) / np.arange(1, 6))  # a window past the data
    assert smooth(ys, 1) is ys and len(smooth(np.array([]), 5)) == 0


def test_peak_of_a_curve_shorter_than_its_window_is_its_mean(tmp_path):
    # 100 epochs, stage 1 = 1-50, window 5 epochs; the reward r = epoch is logged in epochs 1-4 only, so no
    # window of 5 consecutive epochs ends on a logged point: the peak falls back to mean(1..4) = 2.5
    r = load_run(make_run(tmp_path / "a-s0", epochs=100, logged=lambda e: e <= 4))
    assert r.peak("stage1") == pytest.approx(2.5)


def test_stage1_reward_falls_back_to_the_episode_reward_of_curriculum_ants(tmp_path):
    # runs from before the stage-1 probe: curriculum ants are paid the stage-1 reward in stage 1, so their
    # episode reward is it. r = 2 * epoch there, and stage 2's episode reward (epochs 6-10) is left out.
    run = make_run(tmp_path / "a-s0", epochs=10, logged=lambda e: False)
    _append_rows(run, [[e, 0, "stage1" if e <= 5 else "stage2", "collection/ants/episode_reward", 2.0 * e]
                       for e in range(1, 11)])
    r = load_run(run)
    assert r.stage1[0].tolist() == [1, 2, 3, 4, 5] and r.stage1[1].tolist() == [2.0, 4.0, 6.0, 8.0, 10.0]


def test_non_curriculum_ants_without_the_probe_are_an_error_not_their_episode_reward(tmp_path):
    # off the curriculum the ants' episode reward is the composite one, not the stage-1 reward
    from eama.analysis.data import ReportError

    run = make_run(tmp_path / "a-s0", epochs=10, logged=lambda e: False)
    cfg = json.loads((run / "config.json").read_text())
    cfg["teams"]["ants"]["curriculum"] = False
    (run / "config.json").write_text(json.dumps(cfg))
    _append_rows(run, [[e, 0, "stage1", "collection/ants/episode_reward", 1.0] for e in range(1, 6)])
    with pytest.raises(ReportError, match="nor, off the curriculum"):
        load_run(run)
    # and one whose episodes never finished says so
    run = make_run(tmp_path / "b-s0", epochs=10, logged=lambda e: False)
    _append_rows(run, [[e, 0, "stage1", "collection/episodes_finished", 0] for e in range(1, 6)])
    with pytest.raises(ReportError, match="no episode finished"):
        load_run(run)


def test_a_run_whose_metrics_left_the_tree_is_named_with_where_they_are():
    """experiments/laptop-r1 keeps its runs' summaries, not their metrics: the report names the missing file
    and points at the campaign's README, which says how git history brings them back."""
    from pathlib import Path

    from eama.analysis.data import ReportError, load_run

    run = Path(__file__).resolve().parents[1] / "experiments/laptop-r1/runs/3a2b/mat-cur_vs_mat-cur-s0"
    assert (run / "summary.json").is_file() and not list(run.glob("metrics.csv*"))
    assert "git restore" in (run.parents[2] / "README.md").read_text()
    with pytest.raises(ReportError, match=r"has no metrics.csv \(a campaign folder whose metrics left the tree: its "
                                          r"README.md says"):
        load_run(run)
