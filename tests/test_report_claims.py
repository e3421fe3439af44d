"""The report's claims table on hand-built study folders (eama/analysis/report.py, trend.py, markdown.py):
the verdict over the whole interval first, an earlier campaign's numbers beside them, each claim's budget
trend, CPU-hours labelled by kind, a campaign in flight; every number checked against a hand computation."""
import json
import math

import numpy as np
import pytest

from eama.analysis.data import t975
from eama.schema.config import Config

T2 = 4.302652729911275  # t(0.975, 2): Student's table


def make_run(pool, name, win, stage1, frames, cpu_s=None, wall=3600.0, epochs=10, finished=True):
    """A 3 vs 2 run whose ants' training win rate is `win` and stage-1 reward `stage1` in every epoch (so the
    claims' last-10%, rise and peak values are exactly those), `frames` frames; with `cpu_s`, the process
    CPU time logged per epoch (measured), else only wall time (priced at the session's 2 cores)."""
    run = pool / name
    run.mkdir(parents=True)
    cfg = Config()
    cfg.scenario.num_ants, cfg.scenario.num_bugs = 3, 2
    cfg.train.epochs = epochs
    cfg.seed = int(name.rsplit("-s", 1)[1])
    (run / "config.json").write_text(json.dumps(cfg.to_dict()))
    rows = ["epoch,frames,phase,name,value"]
    for e in range(1, epochs + 1):
        phase = "stage1" if e <= epochs // 2 else "stage2"
        rows += [f"{e},{e},{phase},collection/ants/probe/stage1_episode_reward,{stage1}",
                 f"{e},{e},{phase},collection/ants_win_rate,{win}",
                 f"{e},{e},{phase},time/collect_s,{0.75 * wall / epochs}", f"{e},{e},{phase},time/train_s,{0.25 * wall / epochs}"]
        if cpu_s is not None:
            rows.append(f"{e},{e},{phase},time/cpu_s,{cpu_s / epochs}")
    (run / "metrics.csv").write_text("\n".join(rows) + "\n")
    (run / "provenance.json").write_text(json.dumps({"sessions": [{"cores": 2, "start_epoch": 0, "commit": "abc"}]}))
    if finished:
        (run / "summary.json").write_text(json.dumps({"counters": {"epoch": epochs, "frames": frames, "wall_time_s": wall},
                                                      "code": {"commit": "abc1234567", "dirty": False}}))
    return run


def make_root(root, frames, mat, mlp, mat_s1, mlp_s1):
    """The architecture-robustness study at 3 vs 2: MAT ants (win rates `mat`, stage-1 rewards `mat_s1`, CPU
    measured) and MLP ants (`mlp`, `mlp_s1`, wall time x cores) against MAT bugs, one run per seed."""
    folder = root / "arch_robustness" / "3a2b"
    folder.mkdir(parents=True)
    (folder / "study.json").write_text(json.dumps({
        "format": "eama-study-v1", "study": "arch_robustness", "title": "Architecture robustness",
        "opponent": "curriculum MAT bugs", "conditions": {"mat-cur_vs_mat-cur": "MAT ants", "mlp-cur_vs_mat-cur": "MLP ants"},
        "scenario": "3a2b", "experiment": "laptop", "pool": "../../runs/3a2b"}))
    pool = root / "runs" / "3a2b"
    for s, (w, r) in enumerate(zip(mat, mat_s1)):
        make_run(pool, f"mat-cur_vs_mat-cur-s{s}", w, r, frames, cpu_s=1800.0)
    for s, (w, r) in enumerate(zip(mlp, mlp_s1)):
        make_run(pool, f"mlp-cur_vs_mat-cur-s{s}", w, r, frames)
    return root


@pytest.fixture
def campaigns(tmp_path):
    one = make_root(tmp_path / "r2", 1000, mat=[0.85, 0.90, 0.95], mlp=[0.40, 0.45, 0.50],
                    mat_s1=[-10.0, -12.0, -14.0], mlp_s1=[-30.0, -31.0, -32.0])
    four = make_root(tmp_path / "r2-4x", 4000, mat=[0.60, 0.65, 0.70], mlp=[0.55, 0.60, 0.65],
                     mat_s1=[-11.0, -12.0, -16.0], mlp_s1=[-20.0, -21.0, -22.0])
    old = tmp_path / "r1" / "report"
    old.mkdir(parents=True)
    (old / "report.json").write_text(json.dumps({"claims": [
        {"id": "6d", "scenario": "3a2b", "study": "arch_robustness", "subject": "MAT ants", "other": None,
         "value": 0.60, "lo": 0.48, "hi": 0.71, "seeds": 3, "ci_verdict": "straddles", "by_numbers": "agree"},
        {"id": "6f", "scenario": "3a2b", "study": "arch_robustness", "subject": "MLP ants", "other": None,
         "value": 0.46, "lo": None, "hi": None, "seeds": 1, "ci_verdict": "-", "by_numbers": "disagree"}]}))
    return one, four, tmp_path / "r1"


def test_the_claims_table_leads_with_the_verdict_over_the_interval_and_says_the_budget_once(campaigns, tmp_path):
    from eama.analysis.report import report

    one, _, _ = campaigns
    doc = report([one], tmp_path / "rep")
    c = {r["id"]: r for r in doc["claims"]}
    # 6d by hand: MAT ants 0.85, 0.90, 0.95: mean 0.90, sd 0.05, half 4.3027 x 0.05 / sqrt 3 = 0.1242 -> [0.776, 1.0]
    # (cut at 1); the paper's ~0.55 accepts [0.45, 0.65]: all of the interval above it, disagree
    assert c["6d"]["value"] == pytest.approx(0.90) and c["6d"]["lo"] == pytest.approx(0.90 - T2 * 0.05 / math.sqrt(3))
    assert c["6d"]["hi"] == 1.0 and c["6d"]["ci_verdict"] == "disagree" and c["6d"]["verdict"] == "not comparable"
    md = (tmp_path / "rep" / "report.md").read_text()
    table = [ln for ln in md.splitlines() if ln.startswith("| ")]
    assert table[0].startswith("| claim | paper | eama [95% CI] | verdict (whole CI) | seeds |")
    row = next(ln for ln in table if ln.startswith("| 6d:"))
    assert "| 0.90 [0.78, 1.00] | **disagree** | 3 |" in row and "not comparable" not in row
    # the budget, the same for every row: once, above the table, and in no row
    assert md.count("budget 0.0% of the paper's 131 M frames per run") == 1 and "**Every measured row: budget" in md
    # 5h: MLP ants' stage-1 peak -31 [-33.5, -28.5], below 0 over all of it: agree
    assert "| **agree** | 3 |" in next(ln for ln in table if ln.startswith("| 5h:"))


def test_cpu_hours_carry_their_kind_in_every_table(campaigns, tmp_path):
    from eama.analysis.data import cpu_text, load_run
    from eama.analysis.report import report

    one, _, _ = campaigns
    doc = report([one], tmp_path / "rep")
    c = {r["id"]: r for r in doc["claims"]}
    # MAT ants: 1800 CPU-s measured per run, 3 runs = 1.50 CPU-hours; MLP ants: 3600 s wall x 2 cores x 3 = <= 6.00
    assert c["6d"]["cpu_text"] == "1.50 measured" and c["6f"]["cpu_text"] == "<= 6.00 (wall x cores)"
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "1.50 CPU-hours measured (3 runs) + <= 6.00 CPU-hours (wall x cores, 3 runs from before the measurement" in md
    cond = next(ln for ln in md.splitlines() if ln.startswith("| 3a2b | arch_robustness | MLP ants |"))
    assert cond.endswith("| 3,000 | <= 6.00 (wall x cores) |")
    pool = one / "runs" / "3a2b"
    mixed = [load_run(pool / "mat-cur_vs_mat-cur-s0"), load_run(pool / "mlp-cur_vs_mat-cur-s0")]
    assert cpu_text(mixed) == "0.50 measured + <= 2.00 (wall x cores)" and cpu_text([]) == "-"


def test_the_old_campaigns_numbers_stand_beside_the_new_ones(campaigns, tmp_path):
    from eama.report import main

    one, _, old = campaigns
    doc = main([f"paths={one}", f"out={tmp_path / 'rep'}", f"baseline={old}"])
    c = {r["id"]: r for r in doc["claims"]}
    assert doc["baseline"]["label"] == "r1" and doc["baseline"]["matched"] == 2
    assert c["6d"]["baseline"]["change"] == pytest.approx(0.90 - 0.60) and c["5f"]["baseline"] is None
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| r1 [95% CI], verdict |" in md
    assert "| 0.60 [0.48, 0.71] straddles (3 seeds; change +0.30) |" in next(ln for ln in md.splitlines() if ln.startswith("| 6d:"))
    assert "| 0.46 - (1 seed; change -0.01) |" in next(ln for ln in md.splitlines() if ln.startswith("| 6f:"))
    with pytest.raises(SystemExit, match=r"baseline='.*nowhere' holds no report.json"):
        main([f"paths={one}", f"out={tmp_path / 'rep2'}", f"baseline={tmp_path / 'nowhere'}"])


def _change_ci(a, b):
    """Welch interval of mean(a) - mean(b), computed here from its definition."""
    na, nb = len(a), len(b)
    ma, mb = sum(a) / na, sum(b) / nb
    va = sum((x - ma) ** 2 for x in a) / (na - 1)
    vb = sum((x - mb) ** 2 for x in b) / (nb - 1)
    qa, qb = va / na, vb / nb
    df = (qa + qb) ** 2 / (qa * qa / (na - 1) + qb * qb / (nb - 1))
    half = t975(df) * math.sqrt(qa + qb)
    return ma - mb, ma - mb - half, ma - mb + half


def test_the_budget_trend_says_whether_each_claim_moves_towards_the_papers_number(campaigns, tmp_path):
    from eama.analysis.report import report

    one, four, _ = campaigns
    doc = report([one], tmp_path / "rep", trend=[four])
    c = {r["id"]: r for r in doc["claims"]}
    t = c["6d"]["trend"]
    assert [p["frames_per_run"] for p in t["points"]] == [1000, 4000]
    # 6d: 0.90 at 1x, 0.65 at 4x; change -0.25, Welch df 4 (equal variances, 3 seeds each) -> [-0.363, -0.137]:
    # all of it towards the paper's values (at most 0.65, below 0.90)
    ch, lo, hi = _change_ci([0.60, 0.65, 0.70], [0.85, 0.90, 0.95])
    assert t["change"] == pytest.approx([ch, lo, hi]) and lo == pytest.approx(-0.25 - 2.7764 * math.sqrt(2 * 0.0025 / 3), abs=1e-3)
    assert t["move"] == "towards the paper's number"
    # 6f: MLP ants 0.45 -> 0.60, the paper's ~0.10 lies below: the whole change interval away from it
    assert c["6f"]["trend"]["move"] == "away from the paper's number" and _change_ci([.55, .60, .65], [.40, .45, .50])[1] > 0
    # 5f: MAT ants' stage-1 reward -12 -> -13; the change's interval holds 0
    assert c["5f"]["trend"]["change"][0] == pytest.approx(-1.0) and c["5f"]["trend"]["move"].startswith("no clear move")
    # 5h: MLP ants' stage-1 peak -31 -> -21, below 0 at both budgets
    assert c["5h"]["trend"]["move"] == "agrees at both"
    # 6h, the architecture gap (MAT ants minus MLP ants, the paper's 0.55 - 0.10 = 0.45): 0.90 - 0.45 = 0.45 at 1x,
    # agreeing; 0.65 - 0.60 = 0.05 at 4x, a change of -0.40 that leaves the paper's values
    assert (c["6h"]["value"], c["6h"]["trend"]["change"][0]) == (pytest.approx(0.45), pytest.approx(-0.40))
    assert c["6h"]["trend"]["move"] == "leaves the paper's values"
    row = next(ln for ln in (tmp_path / "rep" / "report.md").read_text().splitlines() if ln.startswith("| 6d:"))
    assert "1,000: 0.90 [0.78, 1.00]; 4,000: 0.65 [0.53, 0.77]; change -0.25 [-0.36, -0.14]: towards the paper's number" in row
    # the frames column sums the claim's runs: 3 MAT runs of 1,000 frames for 6d, and the 3 MLP runs too for the gap 6h
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| frames (its runs, summed) |" in md and row.split(" | ")[-2] == "3,000"
    assert next(ln for ln in md.splitlines() if ln.startswith("| 6h:")).split(" | ")[-2] == "6,000"
    assert "trend_3a2b" in doc["files"]
    # the same studies at both budgets among the paths: the smaller budget is the table, the larger the trend
    both = report([one, four], tmp_path / "rep2")
    assert [(r["id"], r["trend"]["move"]) for r in both["claims"] if r.get("trend")] == \
        [(r["id"], r["trend"]["move"]) for r in doc["claims"] if r.get("trend")]
    assert {r["id"]: r["value"] for r in both["claims"]} == {r["id"]: r["value"] for r in doc["claims"]}


def test_the_trend_figure_draws_each_budget_and_the_papers_number(campaigns, tmp_path, drawn_figures):
    from eama.analysis.claims import PAPER_EPOCHS, PAPER_FRAMES_PER_EPOCH
    from eama.analysis.report import report

    one, four, _ = campaigns
    report([one], tmp_path / "rep", trend=[four])
    fig = next(f for f in drawn_figures if "each claim's number against frames" in " ".join(f._suptitle.get_text().split()))
    axes = [ax for ax in fig.axes if ax.get_visible()]
    ax = next(a for a in axes if a.get_title().startswith("6d "))
    assert ax.get_title().endswith("towards the paper's number") and ax.get_xscale() == "log"
    lines = [(list(ln.get_xdata()), list(ln.get_ydata())) for ln in ax.lines if ln.get_marker() in ("o", "*")]
    assert lines[0][0] == [1000, 4000] and lines[0][1] == pytest.approx([0.90, 0.65])
    assert lines[1] == ([PAPER_FRAMES_PER_EPOCH * PAPER_EPOCHS], [0.55])  # the paper's number at its budget
    assert len(axes) == 5  # 5f, 5h, 6d, 6f and the gap 6h: the claims measured at both budgets
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    for f in drawn_figures:  # every figure's title inside it: the panels (tight_layout), claims and trend
        box = f._suptitle.get_window_extent(FigureCanvasAgg(f).get_renderer())
        assert 0 <= box.x0 < box.x1 <= f.bbox.width and box.y1 <= f.bbox.height, f._suptitle.get_text()
    assert len(drawn_figures) == 4
    pngs = sorted((tmp_path / "rep").glob("*.png"))
    assert {p.stem for p in pngs} >= {"claims_3a2b", "trend_3a2b", "stage1_reward_3a2b", "stage2_win_rate_3a2b"}
    for p in pngs:  # written for git: palette PNGs
        with Image.open(p) as im:
            assert im.mode == "P", p.name


@pytest.mark.parametrize("claims", [["6d"], ["5f", "6d"], ["5e", "5f", "5g", "5h", "6d", "6f"]])
def test_the_trend_figures_title_fits_inside_it_whatever_the_panels(tmp_path, drawn_figures, claims):
    """One or two panels make a narrow figure; its title wraps instead of running off both edges."""
    from eama.analysis.figures import plot_trend

    pts = [{"frames_per_run": f, "value": v, "lo": v - 0.1, "hi": v + 0.1} for f, v in ((3e6, 0.5), (1.3e7, 0.3))]
    trends = [{"id": c, "scenario": "3a2b", "points": pts, "move": "leaves the paper's values", "change": -0.2}
              for c in claims]
    assert plot_trend(trends, "3a2b", tmp_path / "trend.png") == tmp_path / "trend.png"
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = drawn_figures[0]
    box = fig._suptitle.get_window_extent(FigureCanvasAgg(fig).get_renderer())  # closed: a canvas to measure on
    assert 0 <= box.x0 < box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height
    assert " ".join(fig._suptitle.get_text().split()).startswith("3a2b: each claim's number against frames")


def test_a_campaign_in_flight_lists_its_runs_and_no_claims(tmp_path):
    from eama.report import main

    root = make_root(tmp_path / "r2", 1000, mat=[], mlp=[], mat_s1=[], mlp_s1=[])
    make_run(root / "runs" / "3a2b", "mat-cur_vs_mat-cur-s0", 0.5, -1.0, 1000, finished=False)
    doc = main([f"paths={root}", f"out={tmp_path / 'rep'}"])
    assert doc["claims"] == [] and [u["run"] for u in doc["unfinished"]] == ["mat-cur_vs_mat-cur-s0"]
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Studies: none with a finished run yet" in md and "- arch_robustness/3a2b" in md
    assert "- arch_robustness/3a2b, MAT ants: mat-cur_vs_mat-cur-s0, logged to epoch 10 of 10 (stopped)" in md
    # report.json names where things are relative to itself
    saved = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert saved["unfinished"][0]["folder"] == "../r2/runs/3a2b/mat-cur_vs_mat-cur-s0"
    assert saved["files"] == {"report": "report.md", "json": "report.json"}


def test_stage1_claims_are_read_again_in_the_public_accounting_where_every_run_logged_it(tmp_path):
    """Runs that log the public code's stage-1 sum get a second row for each stage-1 claim, judged by the same
    rule on the same window; a claim whose runs lack it (the MLP ants here) gets none."""
    from eama.report import main

    root = make_root(tmp_path / "r", 1000, mat=[0.6, 0.6, 0.6], mlp=[0.4, 0.4, 0.4],
                     mat_s1=[-10.0, -12.0, -14.0], mlp_s1=[-30.0, -31.0, -32.0])
    for s, v in enumerate([2.0, 3.0, 4.0]):  # MAT ants: a constant public sum per run, so its last 10% is v
        f = root / "runs" / "3a2b" / f"mat-cur_vs_mat-cur-s{s}" / "metrics.csv"
        rows = [f"{e},{e},stage1,collection/ants/probe/stage1_episode_reward_public,{v}" for e in range(1, 6)]
        f.write_text(f.read_text() + "\n".join(rows) + "\n")
    doc = main([f"paths={root}", f"out={tmp_path / 'rep'}"])
    c = {r["id"]: r for r in doc["claims"]}
    # 5f ("Transformer ants remain positive", > 0): mean 3, sd 1, so 3 -+ t(2) / sqrt(3), all of it above 0
    half = T2 / math.sqrt(3)
    p = c["5f"]["public"]
    assert (p["value"], p["seeds"], p["ci_verdict"]) == (pytest.approx(3.0), 3, "agree")
    assert (p["lo"], p["hi"]) == (pytest.approx(3.0 - half), pytest.approx(3.0 + half))
    assert c["5f"]["ci_verdict"] == "disagree" and c["5h"]["public"] is None and "public" not in c["6d"]
    md = (tmp_path / "rep" / "report.md").read_text()
    row = next(ln for ln in md.splitlines() if ln.startswith("| 5f:") and "| 3.00 [" in ln)
    assert f"| 3.00 [{3.0 - half:.2f}, {3.0 + half:.2f}] | **agree** | 3 | -12.00 [" in row
    assert not any(ln.startswith("| 5h:") for ln in md.split("public code's accounting (the sum")[1].splitlines())
    # a run that logged it over part of stage 1 only (resumed across the commit that added it): no public number
    f = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0" / "metrics.csv"
    f.write_text("\n".join(ln for ln in f.read_text().splitlines() if not ln.startswith(("1,", "2,")) or "public" not in ln) + "\n")
    doc = main([f"paths={root}", f"out={tmp_path / 'rep2'}"])
    assert {r["id"]: r for r in doc["claims"]}["5f"]["public"] is None


def test_a_budget_arm_in_flight_gives_no_trend_and_says_so(campaigns, tmp_path, capsys):
    from eama.report import main

    one, _, _ = campaigns
    arm = make_root(tmp_path / "in-flight", 4000, mat=[], mlp=[], mat_s1=[], mlp_s1=[])
    make_run(arm / "runs" / "3a2b", "mat-cur_vs_mat-cur-s0", 0.5, -1.0, 4000, finished=False)
    doc = main([f"paths={one}", f"out={tmp_path / 'rep'}", f"trend={arm}"])
    assert doc["trend"] == [] and "trend_3a2b" not in doc["files"]
    assert f"eama.report: trend {arm / 'arch_robustness' / '3a2b'} has no finished run yet (1 started); no trend from it" \
        in capsys.readouterr().err


def test_a_baseline_cell_without_a_new_number_says_so():
    """A claim the new campaign has no runs for yet shows the old number, not a change of nan."""
    from eama.analysis.markdown import _baseline_cell

    base = {"value": 0.46, "lo": 0.36, "hi": 0.55, "ci_verdict": "disagree"}
    assert _baseline_cell({"baseline": {**base, "change": float("nan")}}).endswith("disagree (no new number yet)")
    assert _baseline_cell({"baseline": {**base, "change": -0.05}}).endswith("disagree (change -0.05)")
    assert _baseline_cell({}) == "-"


def _point(values, other=()):
    return {"values": list(values), "value": sum(values) / len(values), "other_values": list(other)}


def test_the_trend_words_at_the_edges():
    """Edge cases of eama/analysis/trend.py movement, each worked by hand against the claim's accepted values."""
    from eama.analysis.claims import CLAIMS
    from eama.analysis.trend import movement

    claim = {c.id: c for c in CLAIMS}
    # 6d accepts [0.45, 0.65]: 0.20 -> 0.95 moves up, but past all of them (0.30 beyond, 0.25 before)
    words, change = movement(claim["6d"], _point([0.19, 0.21, 0.20]), _point([0.94, 0.95, 0.96]))
    assert words == "overshoots the paper's values" and change[0] == pytest.approx(0.75)
    # ... and 0.20 -> 0.55 moves up into them
    assert movement(claim["6d"], _point([0.19, 0.21, 0.20]), _point([0.54, 0.55, 0.56]))[0] == "towards the paper's number"
    # 5f (> 0): a first mean of exactly 0 is not accepted, and the accepted values lie above it
    words, change = movement(claim["5f"], _point([-1.0, 1.0, 0.0]), _point([4.0, 5.0, 6.0]))
    assert words == "towards the paper's number" and change[0] == pytest.approx(5.0)
    # one seed at each budget, no change: no move, by the means
    words, change = movement(claim["6d"], _point([0.2]), _point([0.2]))
    assert words == "no clear move (means only)" and change[0] == 0.0 and math.isnan(change[1])
    assert movement(claim["6d"], _point([0.2]), _point([0.3]))[0] == "towards the paper's number (means only)"
    # agreeing at the first budget: a later mean outside the values leaves them only when the change's interval
    # is clear of 0; two seeds 0.31 and 0.55 (the arm's 6d at 4x) against 0.51-0.56 hold 0 (t(1) = 12.7)
    agree = _point([0.51, 0.55, 0.56])
    assert movement(claim["6d"], agree, _point([0.31, 0.55]))[0] == "no clear move (the change's interval holds 0)"
    assert movement(claim["6d"], agree, _point([0.30, 0.31, 0.32]))[0] == "leaves the paper's values"
    assert movement(claim["6d"], _point([0.55]), _point([0.3]))[0] == "leaves the paper's values (means only)"


def test_a_mean_on_a_closed_bound_agrees():
    """6d is ~0.55 (+-0.1) and 6e ~0.35 (+-0.1): 0.45 is on both closed bounds, where float sums miss by 1e-17."""
    from eama.analysis.claims import CLAIMS, accepted, judge, judge_interval

    claim = {c.id: c for c in CLAIMS}
    assert accepted(claim["6d"])[:2] == (0.45, 0.65) and accepted(claim["6e"])[:2] == (0.25, 0.45)
    assert judge(claim["6d"], 0.45) == judge(claim["6e"], 0.45) == "agree"
    assert judge(claim["6d"], 0.4499) == "disagree" and judge_interval(claim["6d"], 0.45, 0.65) == "agree"


def test_one_study_in_two_folders_at_one_budget_is_an_error(campaigns, tmp_path):
    """Which would the table show? Said in one line, naming both; the same folder twice counts once."""
    import shutil

    from eama.analysis.data import ReportError
    from eama.analysis.report import report

    one, _, _ = campaigns
    twin = tmp_path / "twin"
    shutil.copytree(one, twin)
    with pytest.raises(ReportError, match=r"study arch_robustness/3a2b is given twice at one budget \(1,000 frames per run\)"):
        report([one, twin], tmp_path / "rep")
    doc = report([one, one], tmp_path / "rep1")
    assert sum(r["id"] == "6d" and r.get("seeds") == 3 for r in doc["claims"]) == 1


@pytest.mark.parametrize("gap, mat, mlp", [("6g", "6c", "6e"), ("6h", "6d", "6f"), ("13h", "13d", "13f"),
                                           ("13i", "13e", "13g"), ("15j", "15f", "15g"), ("15k", "15h", "15i")])
def test_an_architecture_gap_is_the_papers_two_numbers_apart_and_agrees_wherever_both_do(gap, mat, mlp):
    """The gap claims are the difference of the paper's two win rates; numbers that agree with both (each within
    0.1 of its reading) agree with the gap (within 0.2), and one 0.25 too far does not."""
    from eama.analysis.claims import CLAIMS, judge

    c = {x.id: x for x in CLAIMS}
    g, a, b = c[gap], c[mat], c[mlp]
    assert (g.study, g.subject, g.other, g.kind) == (a.study, "MAT ants", "MLP ants", "diff_approx") and b.study == a.study
    assert g.value == pytest.approx(a.value - b.value)
    grid = np.linspace(-0.099, 0.099, 9)  # up to the boundaries, not onto them (0.95 - 0.45 is not 0.5 in floats)
    assert all(judge(g, (a.value + x) - (b.value + y)) == "agree" for x in grid for y in grid)
    assert judge(g, g.value + 0.25) == judge(g, g.value - 0.25) == "disagree"
