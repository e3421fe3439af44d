"""The paper's quantitative claims about the studies (Figures 5, 6, 12-15 captions), as data.

Each claim names the scenario, the study panel, the condition by its label in conf/study/*.yaml
("curriculum ants", "non-curriculum ants", "MAT ants", "MLP ants"), the quantity, and what the paper
says about it. Quantities (eama/report.py computes them per seed, then mean and 95% interval):

- stage1_reward: the ants' stage-1 reward per agent and episode at the end of stage 1 (mean of the
  last 10% of the stage-1 epochs; collection/ants/probe/stage1_episode_reward, eama/evaluation/probes.py);
- stage1_rise: that value minus the mean of the first 10% of stage-1 epochs;
- stage1_peak: the highest mean over any 10% of consecutive stage-1 epochs (for "stays below ... throughout");
- stage2_win_rate: the ants' training win rate (last 200 episodes) at the end of training (mean of
  the last 10% of the stage-2 epochs).

Kinds: approx (within `tol` of `value`), below / above (`value`), range (`lo`..`hi`, widened by `tol`),
and diff_* (the same, of condition minus `other`). Tolerances: 0.1 for win rates; for rewards 20% of
the paper's number, at least 1 point (read off a figure, "near 9" is no finer than that).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Claim:
    id: str
    figure: str
    scenario: str
    study: str
    metric: str  # stage1_reward | stage1_rise | stage1_peak | stage2_win_rate
    kind: str  # approx | below | above | range | diff_approx | diff_range
    subject: str  # condition label
    value: float | None = None
    lo: float | None = None
    hi: float | None = None
    other: str | None = None  # the condition subtracted for diff_*
    tol: float | None = None
    text: str = ""

    def tolerance(self) -> float:
        if self.tol is not None:
            return self.tol
        if self.metric == "stage2_win_rate":
            return 0.1
        ref = self.value if self.value is not None else max(abs(self.lo or 0), abs(self.hi or 0))
        return max(1.0, 0.2 * abs(ref))


CUR, NON, MAT, MLP = "curriculum ants", "non-curriculum ants", "MAT ants", "MLP ants"
CA, CR, AA, AR = "curriculum_ablation", "curriculum_robustness", "arch_ablation", "arch_robustness"


def _c(*args, **kw) -> Claim:
    return Claim(*args, **kw)


CLAIMS: tuple[Claim, ...] = (
    # ---- 3 Ants vs 2 Bugs (main text) ---------------------------------------------------------
    _c("5a", "Fig. 5", "3a2b", CA, "stage1_rise", "above", CUR, value=0.0, text="curriculum ants' reward rises steadily"),
    _c("5b", "Fig. 5", "3a2b", CR, "stage1_rise", "above", CUR, value=0.0, text="curriculum ants' reward rises steadily"),
    _c("5c", "Fig. 5", "3a2b", CA, "stage1_peak", "below", NON, value=1.0, text="non-curriculum ants stay near zero or below 1.0"),
    _c("5d", "Fig. 5", "3a2b", CR, "stage1_peak", "below", NON, value=1.0, text="non-curriculum ants stay near zero or below 1.0"),
    _c("5e", "Fig. 5", "3a2b", AA, "stage1_reward", "approx", MAT, value=9.0, text="Transformer ants reach rewards near 9"),
    _c("5f", "Fig. 5", "3a2b", AR, "stage1_reward", "above", MAT, value=0.0, text="Transformer ants remain positive"),
    _c("5g", "Fig. 5", "3a2b", AA, "stage1_peak", "below", MLP, value=0.0, text="MLP ants stay below zero throughout"),
    _c("5h", "Fig. 5", "3a2b", AR, "stage1_peak", "below", MLP, value=0.0, text="MLP ants stay below zero throughout"),
    _c("6a", "Fig. 6", "3a2b", CA, "stage2_win_rate", "diff_range", CUR, other=NON, lo=0.2, hi=0.3, tol=0.05,
       text="curriculum ants outscore non-curriculum ants by 0.2-0.3"),
    _c("6b", "Fig. 6", "3a2b", CR, "stage2_win_rate", "diff_range", CUR, other=NON, lo=0.2, hi=0.3, tol=0.05,
       text="curriculum ants outscore non-curriculum ants by 0.2-0.3"),
    _c("6c", "Fig. 6", "3a2b", AA, "stage2_win_rate", "approx", MAT, value=0.9, text="Transformer ants reach 0.9 vs MLP bugs"),
    _c("6d", "Fig. 6", "3a2b", AR, "stage2_win_rate", "approx", MAT, value=0.55, text="and 0.55 vs Transformer bugs"),
    _c("6e", "Fig. 6", "3a2b", AA, "stage2_win_rate", "approx", MLP, value=0.35, text="MLP ants stall near 0.35"),
    _c("6f", "Fig. 6", "3a2b", AR, "stage2_win_rate", "approx", MLP, value=0.10, text="and 0.10"),
    # The architecture gap, the paper's point, as the difference of the two claims above it (each read off
    # the figure): what the budget arm asks of the trend (does the gap grow towards the paper's?). Its
    # tolerance is the two readings' together, 0.2: numbers that agree with both claims agree with their gap.
    _c("6g", "Fig. 6", "3a2b", AA, "stage2_win_rate", "diff_approx", MAT, other=MLP, value=0.55, tol=0.2,
       text="the architecture gap vs MLP bugs (0.9 against 0.35)"),
    _c("6h", "Fig. 6", "3a2b", AR, "stage2_win_rate", "diff_approx", MAT, other=MLP, value=0.45, tol=0.2,
       text="the architecture gap vs Transformer bugs (0.55 against 0.10)"),
    # ---- 2 Ants vs 1 Bug (appendix) -----------------------------------------------------------
    _c("12a", "Fig. 12", "2a1b", CA, "stage1_reward", "above", CUR, value=30.0, text="curriculum ants accrue over 30 points by epoch 1000"),
    _c("12b", "Fig. 12", "2a1b", CA, "stage1_reward", "diff_approx", CUR, other=NON, value=30.0,
       text="nearly 30 points more than non-curriculum peers"),
    _c("12c", "Fig. 12", "2a1b", CR, "stage1_reward", "above", CUR, value=0.0, text="preserve positive returns under shifted bugs"),
    _c("12d", "Fig. 12", "2a1b", CR, "stage1_reward", "below", NON, value=0.0, text="non-curriculum rewards slip into negative territory"),
    _c("12e", "Fig. 12", "2a1b", AA, "stage1_reward", "approx", MAT, value=20.0, text="Transformer ants converge around 20 in ablation"),
    _c("12f", "Fig. 12", "2a1b", AA, "stage1_reward", "approx", MLP, value=15.0, text="versus roughly 15 for MLPs"),
    _c("12g", "Fig. 12", "2a1b", AR, "stage1_reward", "approx", MAT, value=40.0, text="toward 40 in robustness trials"),
    _c("12h", "Fig. 12", "2a1b", AR, "stage1_reward", "range", MLP, lo=30.0, hi=34.0, text="MLP counterparts stalled in the low-30s"),
    # 12g and 12h accept overlapping values (a 35 agrees with both); "outpacing" is the comparison itself:
    # toward 40 against the low 30s (30-34) is a difference of 6-10
    _c("12i", "Fig. 12", "2a1b", AR, "stage1_reward", "diff_range", MAT, other=MLP, lo=6.0, hi=10.0,
       text="Transformer ants outpace their MLP counterparts in robustness trials (toward 40 vs the low-30s)"),
    _c("13a", "Fig. 13", "2a1b", CA, "stage2_win_rate", "diff_range", CUR, other=NON, lo=0.2, hi=0.3, tol=0.05,
       text="curriculum ants keep a steady 0.2-0.3 edge"),
    _c("13b", "Fig. 13", "2a1b", CR, "stage2_win_rate", "diff_range", CUR, other=NON, lo=0.2, hi=0.3, tol=0.05,
       text="curriculum ants keep a steady 0.2-0.3 edge"),
    _c("13c", "Fig. 13", "2a1b", CR, "stage2_win_rate", "above", CUR, value=0.6, text="above 0.6 even when bug behaviour shifts"),
    _c("13d", "Fig. 13", "2a1b", AA, "stage2_win_rate", "approx", MAT, value=0.9, text="Transformer ants toward 0.9 vs MLP bugs"),
    _c("13e", "Fig. 13", "2a1b", AR, "stage2_win_rate", "approx", MAT, value=0.55, text="about 0.55 vs Transformer bugs"),
    _c("13f", "Fig. 13", "2a1b", AA, "stage2_win_rate", "approx", MLP, value=0.35, text="MLP agents plateau near 0.35"),
    _c("13g", "Fig. 13", "2a1b", AR, "stage2_win_rate", "approx", MLP, value=0.10, text="and 0.10"),
    _c("13h", "Fig. 13", "2a1b", AA, "stage2_win_rate", "diff_approx", MAT, other=MLP, value=0.55, tol=0.2,
       text="the architecture gap vs MLP bugs (0.9 against 0.35)"),
    _c("13i", "Fig. 13", "2a1b", AR, "stage2_win_rate", "diff_approx", MAT, other=MLP, value=0.45, tol=0.2,
       text="the architecture gap vs Transformer bugs (0.55 against 0.10)"),
    # ---- 3 Ants vs 1 Bug (appendix) -----------------------------------------------------------
    _c("14a", "Fig. 14", "3a1b", CA, "stage1_reward", "approx", CUR, value=25.0, text="curriculum ants climb to about 25 by epoch 1000"),
    _c("14b", "Fig. 14", "3a1b", CA, "stage1_reward", "approx", NON, value=0.0, tol=1.0, text="without curriculum ants barely progress"),
    _c("14c", "Fig. 14", "3a1b", CR, "stage1_reward", "approx", CUR, value=13.0, text="retain roughly 13 under shifted bug behaviour"),
    _c("14d", "Fig. 14", "3a1b", CR, "stage1_reward", "below", NON, value=0.0, text="(non-curriculum) sliding below zero"),
    _c("14e", "Fig. 14", "3a1b", AA, "stage1_reward", "approx", MAT, value=18.0, text="Transformer ants near 18 vs MLP bugs"),
    _c("14f", "Fig. 14", "3a1b", AA, "stage1_reward", "approx", MLP, value=13.0, text="versus 13 for MLPs"),
    _c("14g", "Fig. 14", "3a1b", AR, "stage1_reward", "approx", MAT, value=9.0, text="around 9 vs Transformer bugs"),
    _c("14h", "Fig. 14", "3a1b", AR, "stage1_reward", "approx", MLP, value=7.0, text="compared to 7 for MLP agents"),
    _c("15a", "Fig. 15", "3a1b", CA, "stage2_win_rate", "approx", CUR, value=0.75, text="curriculum ants peak near 0.75"),
    _c("15b", "Fig. 15", "3a1b", CA, "stage2_win_rate", "approx", NON, value=0.45, text="versus 0.45 without curriculum"),
    _c("15c", "Fig. 15", "3a1b", CR, "stage2_win_rate", "approx", CUR, value=0.5, text="around 0.5 under bug behaviour shifts"),
    _c("15d", "Fig. 15", "3a1b", CR, "stage2_win_rate", "approx", NON, value=0.3, text="instead of 0.3"),
    _c("15e", "Fig. 15", "3a1b", CA, "stage2_win_rate", "diff_approx", CUR, other=NON, value=0.3, text="roughly a 0.3 advantage"),
    _c("15f", "Fig. 15", "3a1b", AA, "stage2_win_rate", "approx", MAT, value=0.85, text="Transformer ants near 0.85 vs MLP bugs"),
    _c("15g", "Fig. 15", "3a1b", AA, "stage2_win_rate", "approx", MLP, value=0.55, text="(MLP ants ~0.55)"),
    _c("15h", "Fig. 15", "3a1b", AR, "stage2_win_rate", "approx", MAT, value=0.9, text="about 0.9 vs Transformer bugs"),
    _c("15i", "Fig. 15", "3a1b", AR, "stage2_win_rate", "approx", MLP, value=0.65, text="(MLP ants ~0.65)"),
    _c("15j", "Fig. 15", "3a1b", AA, "stage2_win_rate", "diff_approx", MAT, other=MLP, value=0.30, tol=0.2,
       text="the architecture gap vs MLP bugs (0.85 against 0.55)"),
    _c("15k", "Fig. 15", "3a1b", AR, "stage2_win_rate", "diff_approx", MAT, other=MLP, value=0.25, tol=0.2,
       text="the architecture gap vs Transformer bugs (0.9 against 0.65)"),
)

# The paper's budget (Section 5.1, Table 1): 1024 envs x 64 steps per epoch, 1000 + 1000 epochs.
PAPER_FRAMES_PER_EPOCH = 1024 * 64
PAPER_EPOCHS = 2000
FIGURES = {"3a2b": ("Figure 5", "Figure 6"), "2a1b": ("Figure 12", "Figure 13"), "3a1b": ("Figure 14", "Figure 15")}

__all__ = ["Claim", "CLAIMS", "PAPER_FRAMES_PER_EPOCH", "PAPER_EPOCHS", "FIGURES"]


# The verdict rules: how a measured value or interval is judged against a claim.
def budget_note(budgets: list[tuple[int, int]]) -> str | None:
    """None when every run, given as (frames, epochs), has the paper's budget, else why the numbers
    are not comparable."""
    paper = PAPER_FRAMES_PER_EPOCH * PAPER_EPOCHS
    off = [frames for frames, epochs in budgets if frames != paper or epochs != PAPER_EPOCHS]
    if not off:
        return None
    share = sum(off) / (len(off) * paper)
    return f"budget {share:.1%} of the paper's {paper / 1e6:.0f} M frames per run"


def accepted(claim: Claim) -> tuple[float, float, bool]:
    """(a, b, open): the values the claim accepts, [a, b], or (a, b) when open (below / above). Closed
    bounds are rounded to 12 decimals: 0.55 - 0.1 is 0.45, not 0.45000000000000007, so a mean of exactly
    0.45 agrees as the claim says."""
    tol = claim.tolerance()
    if claim.kind in ("approx", "diff_approx"):
        return round(claim.value - tol, 12), round(claim.value + tol, 12), False
    if claim.kind == "below":
        return -math.inf, claim.value, True
    if claim.kind == "above":
        return claim.value, math.inf, True
    if claim.kind in ("range", "diff_range"):
        return round(claim.lo - tol, 12), round(claim.hi + tol, 12), False
    raise ValueError(f"unknown claim kind {claim.kind!r}")


def judge(claim: Claim, value: float) -> str:
    if math.isnan(value):
        return "not comparable"
    a, b, open_ = accepted(claim)
    ok = a < value < b if open_ else a <= value <= b
    return "agree" if ok else "disagree"


def judge_interval(claim: Claim, lo: float, hi: float) -> str:
    """The verdict over the whole 95% interval: 'agree' / 'disagree' when all of it does, 'straddles' when
    it crosses the claim's boundary, '-' without an interval (one seed)."""
    if math.isnan(lo) or math.isnan(hi):
        return "-"
    if judge(claim, lo) == judge(claim, hi) == "agree":
        return "agree"  # the accepted set is an interval: both ends inside means all of it is
    a, b, open_ = accepted(claim)
    if (hi <= a or lo >= b) if open_ else (hi < a or lo > b):  # no value of the interval is accepted
        return "disagree"
    return "straddles"


def paper_text(claim: Claim) -> str:
    d = "diff " if claim.kind.startswith("diff") else ""
    if claim.kind.endswith("approx"):
        return f"{d}~{claim.value:g} (+-{claim.tolerance():g})"
    if claim.kind == "below":
        return f"< {claim.value:g}"
    if claim.kind == "above":
        return f"> {claim.value:g}"
    return f"{d}{claim.lo:g}-{claim.hi:g}"
