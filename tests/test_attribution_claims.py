"""Attribution claims (eama.analysis.attribution_claims) on hand-built attribution arrays whose answers are
known by construction, and as rows of the report."""
import json

import numpy as np
import pytest

from eama.analysis.attribution_claims import ATTRIBUTION_CLAIMS, check, claim_rows, top_logit, top_observations
from eama.attribution.summary import top_logits
from eama.envs import observation_layout

M, N, D, OBS = 3, 2, 4, 156
META = {"num_ants": M, "num_bugs": N, "scenario": "3a2b", "config": {"mode": "aggregate"}, "samples": 7}


def _arrays(top=((0, 0), (1, 1), (2, 2)), obs_top=None):
    """Stage 1: ant a's largest logit is top[a]; Stage 2: feature 1 of every c_ij largest, then 3, then 0;
    Stage 3: ant a's top logit attributes most to obs indices obs_top[a] (descending)."""
    st1 = np.full((M, 8, 1, M, M), 0.01)
    for a, (i, j) in enumerate(top):
        st1[a, :, 0, i, j] = -0.5  # |IG| counts, not its sign
    st2 = np.zeros((1, M, M, D))
    st2[..., 1], st2[..., 3], st2[..., 0], st2[..., 2] = 3.0, 2.0, 1.0, -9.0  # -9: largest |c|, smallest c
    via_q, via_k = np.zeros((1, M, M, D, OBS)), np.zeros((1, M, M, D, OBS))
    for a, idx in enumerate(obs_top or [(66, 0, 40, 93, 7)] * M):
        i, j = top[a]
        for rank, t in enumerate(idx):
            via_q[0, i, j, 1, t] = -(10.0 - rank)  # feature 1 is among the top 3 features
        via_q[0, i, j, 2, 155] = 100.0  # feature 2 (the smallest mean c) is not: obs 155 must not appear
    return {"stage1": st1, "stage2": st2, "stage3_via_q": via_q, "stage3_via_k": via_k}


def _claim(cid):
    return next(c for c in ATTRIBUTION_CLAIMS if c.id == cid)


def test_tied_logits_go_to_the_first_in_head_i_j_order():
    """w_02 and w_10 of head 0 tie for ant 0's top logit: both the claims and the printed summary give
    w_02 (flat index 2, before 3), the first in (head, i, j) order. numpy's default argsort puts w_10
    first on this very array (2 heads, 18 logits), so an unstable sort fails here."""
    st1 = np.zeros((M, 8, 2, M, M))
    st1[0, :, 0, 0, 2] = 0.25
    st1[0, :, 0, 1, 0] = -0.25  # |IG| counts, not its sign
    st1[0, :, 1, 2, 2] = 0.125  # third
    assert top_logit(st1, 0) == (0, 0, 2)
    assert [t[:3] for t in top_logits(st1, 0, 3)] == [(0, 0, 2), (0, 1, 0), (1, 2, 2)]


def test_top_logit_and_observations_by_construction():
    arr = _arrays(top=((0, 1), (1, 1), (2, 0)), obs_top=[(5, 6, 7, 8, 9), (29, 154, 8, 67, 9), (1, 2, 3, 4, 5)])
    assert [top_logit(arr["stage1"], a) for a in range(M)] == [(0, 0, 1), (0, 1, 1), (0, 2, 0)]
    assert top_observations(arr, 1) == [29, 154, 8, 67, 9]
    assert check(_claim("8a"), arr, META) == {"value": 1.0, "shown": "1 of 3 ants", "ok": False}
    got = check(_claim("10b"), arr, META)
    assert got["value"] == 5.0 and got["ok"] and "154: Bug1 distance to border" in got["shown"]
    got = check(_claim("10a"), arr, META)  # (5, 6, 7, 8, 9) vs the paper's {66, 0, 40, 93, 7}: only 7 shared
    assert got["value"] == 1.0 and not got["ok"]


def test_self_logits_and_cue_categories():
    arr = _arrays()
    assert check(_claim("8a"), arr, META)["ok"]
    # the paper's Ant0 indices hold self (0, 7), teammate (66, 40) and opponent (93) cues, no rule cue
    cats = {e.category for e in observation_layout(M, N, "ants", 0) if e.index in (66, 0, 40, 93, 7)}
    got = check(_claim("5.5a"), arr, META)
    assert got["value"] == len(cats) == 3 and not got["ok"]
    arr = _arrays(obs_top=[(66, 0, 40, 93, 29)] * M)  # 29: Self distance to border (rule)
    assert check(_claim("5.5a"), arr, META) == {"value": 4.0, "shown": "self, teammate, opponent, rule", "ok": True}


def test_case_snapshots_skip_eliminated_ants():
    arr = _arrays()
    st1 = np.stack([arr["stage1"]] * 6)  # 6 snapshots
    st1[5, 2, :, 0, 2, 2] = 0.0  # snapshot 6: Ant2's top logit is no longer w_33 ...
    st1[5, 2, :, 0, 2, 0] = 1.0
    counts = np.ones((6, M))
    got = check(_claim("7a"), {"stage1": st1, "count_acting": counts}, META)
    assert got["value"] == pytest.approx(17 / 18) and not got["ok"]
    counts[5, 2] = 0  # ... but Ant2 is eliminated there: that pair is not counted
    assert check(_claim("7a"), {"stage1": st1, "count_acting": counts}, META)["value"] == 1.0


def test_claim_rows_read_outputs_and_apply_the_budget_rule(tmp_path):
    out = tmp_path / "attribution" / "mat-cur_vs_mat-cur-s0" / "aggregate"
    out.mkdir(parents=True)
    np.savez(out / "attribution_aggregate.npz", **_arrays())
    (out / "meta.json").write_text(json.dumps(META))
    run = tmp_path / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    run.mkdir(parents=True)
    (run / "summary.json").write_text(json.dumps({"counters": {"frames": 3276800, "epoch": 800}}))
    rows = claim_rows([tmp_path])
    assert [r["id"] for r in rows] == ["8a", "10a", "10b", "10c", "5.5a"]  # no case output: no 7a row
    by_id = {r["id"]: r for r in rows}
    assert all(r["verdict"] == "not comparable" for r in rows)  # 3.3 M of the paper's 131 M frames
    assert "by the numbers: agree" in by_id["8a"]["note"] and "2.5% of the paper's" in by_id["8a"]["note"]
    assert "by the numbers: disagree" in by_id["5.5a"]["note"]
    assert {r["id"]: r["verdict"] for r in claim_rows([tmp_path], judge_any_budget=True)}["10a"] == "agree"


def test_another_checkpoints_output_is_no_claim_row_and_two_finals_of_one_run_are_named(tmp_path):
    """aggregate@stage1/ (stage1.pt's output) beside aggregate/: the rows are the final policy's (its ants all
    on w_ii: 8a's value 3), not stage 1's (no ant on w_ii); a second final output of the run stops the report."""
    from eama.analysis.attribution_claims import AttributionClaimError, find_outputs

    run_folder = tmp_path / "attribution" / "mat-cur_vs_mat-cur-s0"
    for name, top in (("aggregate", ((0, 0), (1, 1), (2, 2))), ("aggregate@stage1", ((0, 1), (1, 2), (2, 0)))):
        (run_folder / name).mkdir(parents=True)
        np.savez(run_folder / name / "attribution_aggregate.npz", **_arrays(top))
        (run_folder / name / "meta.json").write_text(json.dumps(META))
    assert list(find_outputs(tmp_path).values()) == [run_folder / "aggregate"]
    assert {r["id"]: r["value"] for r in claim_rows([tmp_path])}["8a"] == 3.0
    (run_folder / "again").mkdir()
    for f in ("attribution_aggregate.npz", "meta.json"):
        (run_folder / "again" / f).write_bytes((run_folder / "aggregate" / f).read_bytes())
    with pytest.raises(AttributionClaimError, match=r"are both the aggregate output of mat-cur_vs_mat-cur-s0; keep one"):
        find_outputs(tmp_path)
    (run_folder / "again" / "meta.json").write_text(json.dumps({**META, "checkpoint_path": "run/checkpoints/stage1.pt"}))
    with pytest.raises(AttributionClaimError, match=r"holds the output of stage1.pt, not of the final policy; move it "
                                                    r"to again@stage1/"):
        find_outputs(tmp_path)
