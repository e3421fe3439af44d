"""The paper's attribution findings for 3 Ants vs 2 Bugs (Sections 5.4-5.5, Figures 7-10) as claims
checked on eama's attribution outputs, rows of the report's claims table (eama.report).

Outputs are read from `<results root>/attribution/<run>/<mode>/attribution_<mode>.npz` (written by
`python -m eama.attribute checkpoint=<root>/runs/<scenario>/<run>/checkpoints/last.pt team=ants
mode=<mode> out=...`; docs/results.md). What each test computes:

- self_logit (aggregate, Figure 8): for each ant a, the encoder logit w_ij with the largest Stage-1
  |sample-mean IG| summed over a's action dimensions; the paper: w_aa for every ant. eama's number: how many
  ants' top logit is their own w_aa.
- self_logit_snapshots (case, Section 5.4): the same per snapshot of the case episode; the paper:
  w_ii for all six snapshots and all three ants. eama's number: the fraction of (snapshot, live ant)
  pairs whose top logit is w_ii.
- top_obs (aggregate, Figure 10): ant a's top logit, its 3 features with the largest mean c
  (Stage 2), and the 5 observation indices with the largest summed |Stage-3| attribution over those
  features; compared with the paper's 5 indices (0-based, Appendix A.7). eama's number: the overlap
  (of 5); agree at 3 or more.
- cue_categories (aggregate, Section 5.5): the categories (self, teammate = cooperative, opponent =
  adversarial, rule) among all ants' top-5 indices; the paper: all four kinds of cues. eama's number:
  how many of the four appear.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eama.analysis.data import ReportError
from eama.attribution.outputs import checkpoint_name
from eama.attribution.summary import top_logits
from eama.envs import CATEGORIES, observation_layout


@dataclass(frozen=True)
class AttributionClaim:
    id: str
    figure: str
    scenario: str
    mode: str  # aggregate | case: which attribution output it is checked on
    test: str  # self_logit | self_logit_snapshots | top_obs | cue_categories
    paper: str  # the paper's finding, short
    text: str
    agent: int | None = None  # top_obs: which ant
    indices: tuple[int, ...] = field(default=())  # top_obs: the paper's observation indices


ATTRIBUTION_CLAIMS: tuple[AttributionClaim, ...] = (
    AttributionClaim("8a", "Fig. 8", "3a2b", "aggregate", "self_logit", "3 of 3 ants",
                     "in each Ant, w_ii dominates its eight-dimensional action"),
    AttributionClaim("7a", "Fig. 7", "3a2b", "case", "self_logit_snapshots", "1.00 (6 snapshots x 3 ants)",
                     "for all snapshots and all three Ants, w_ii receives the highest attribution"),
    AttributionClaim("10a", "Fig. 10", "3a2b", "aggregate", "top_obs", "{66, 0, 40, 93, 7}",
                     "Ant0: teammates' and opponents' relative positions and its own location", agent=0,
                     indices=(66, 0, 40, 93, 7)),
    AttributionClaim("10b", "Fig. 10", "3a2b", "aggregate", "top_obs", "{29, 154, 8, 67, 9}",
                     "Ant1: distances to the border and to Bugs, with posture", agent=1, indices=(29, 154, 8, 67, 9)),
    AttributionClaim("10c", "Fig. 10", "3a2b", "aggregate", "top_obs", "{0, 40, 93, 67, 9}",
                     "Ant2: own position, teammates and Bugs", agent=2, indices=(0, 40, 93, 67, 9)),
    AttributionClaim("5.5a", "Sec. 5.5", "3a2b", "aggregate", "cue_categories", "4 of 4",
                     "self, cooperative, adversarial and rule-specific cues all appear"),
)


class AttributionClaimError(ReportError):
    """An attribution output a claim needs is missing or is not what the claim reads (a report stops on it
    with one line)."""


def load_output(folder: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays, meta) of one `python -m eama.attribute` output folder."""
    folder = Path(folder)
    files = sorted(folder.glob("attribution_*.npz"))
    if not files or not (folder / "meta.json").is_file():
        raise AttributionClaimError(f"{str(folder)!r} holds no attribution output (attribution_<mode>.npz and "
                                    "meta.json from python -m eama.attribute)")
    with np.load(files[0], allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if not k.startswith("_")}
    return arrays, json.loads((folder / "meta.json").read_text())


def top_logit(stage1: np.ndarray, agent: int) -> tuple[int, int, int]:
    """(head, i, j) of `agent`'s strongest logit (eama.attribution.summary.top_logits, the ranking the
    attribution summaries print); stage1 is [agents, act, h, n, n]."""
    if np.ndim(stage1) != 5:  # the whole [agents, act, h, n, n] array, not one agent's slice
        raise AttributionClaimError(f"top_logit takes stage1 as [agents, act, h, n, n], got shape {np.shape(stage1)}")
    h, i, j, _ = top_logits(stage1, agent, 1)[0]
    return h, i, j


def top_observations(arrays: dict, agent: int, n_dims: int = 3, n_obs: int = 5) -> list[int]:
    """The agent's top logit, its n_dims features with the largest mean c, and the n_obs observation
    indices of the query agent with the largest summed |Stage-3| attribution over those features."""
    h, i, j = top_logit(arrays["stage1"], agent)
    dims = np.argsort(-arrays["stage2"][h, i, j])[:n_dims]
    m = arrays["stage3_via_q"][h, i, j] + (arrays["stage3_via_k"][h, i, j] if i == j else 0)
    score = np.abs(m[dims]).sum(0)
    return [int(t) for t in np.argsort(-score)[:n_obs]]


def check(claim: AttributionClaim, arrays: dict, meta: dict) -> dict[str, Any]:
    """{value, shown, ok}: eama's number, a short text of what it found, and whether it agrees."""
    m, n = int(meta["num_ants"]), int(meta["num_bugs"])
    if claim.test == "self_logit":
        own = [top_logit(arrays["stage1"], a)[1:] == (a, a) for a in range(m)]
        return {"value": float(sum(own)), "shown": f"{sum(own)} of {m} ants", "ok": all(own)}
    if claim.test == "self_logit_snapshots":
        st1 = arrays["stage1"]  # [snapshots, agents, act, h, n, n]
        counts = arrays.get("count_acting")
        pairs = [(s, a) for s in range(st1.shape[0]) for a in range(m)
                 if counts is None or np.ndim(counts) < 2 or counts[s][a] > 0]
        own = [top_logit(st1[s], a)[1:] == (a, a) for s, a in pairs]
        frac = sum(own) / len(own) if own else float("nan")
        return {"value": frac, "shown": f"{frac:.2f} ({sum(own)} of {len(own)} snapshot-ants)", "ok": frac == 1.0}
    layout = {a: observation_layout(m, n, "ants", a) for a in range(m)}
    if claim.test == "top_obs":
        mine = top_observations(arrays, claim.agent)
        overlap = len(set(mine) & set(claim.indices))
        names = ", ".join(f"{t}: {layout[claim.agent][t].name}" for t in mine)
        return {"value": float(overlap), "shown": f"{{{names}}}; {overlap} of 5 shared", "ok": overlap >= 3}
    if claim.test == "cue_categories":
        found = {layout[a][t].category for a in range(m) for t in top_observations(arrays, a)}
        return {"value": float(len(found)), "shown": ", ".join(c for c in CATEGORIES if c in found),
                "ok": len(found) == len(CATEGORIES)}
    raise AttributionClaimError(f"unknown attribution claim test {claim.test!r}")


def find_outputs(root: Path) -> dict[tuple[str, str, str], Path]:
    """{(scenario, run, mode): folder} under <root>/attribution/<run>/<mode>/ (the run named as in the pool);
    a folder without its arrays (figures and summary kept, the .npz left in git history) is not an output,
    nor is one of another checkpoint (<mode>@<checkpoint>/, eama.attribution.outputs.checkpoint_name): the claims
    are the final policy's. Two outputs of one run and mode, or a <mode>/ folder holding another checkpoint's
    output, are an AttributionClaimError naming the folders."""
    out: dict[tuple[str, str, str], Path] = {}
    for meta in sorted(Path(root).glob("attribution/*/*/meta.json")):
        if "@" in meta.parent.name or not any(meta.parent.glob("attribution_*.npz")):
            continue
        info = json.loads(meta.read_text())
        read = checkpoint_name(info, meta.parent)
        if read != "last.pt":
            raise AttributionClaimError(f"{str(meta.parent)!r} holds the output of {read}, not of the final "
                                        f"policy; move it to {meta.parent.name}@{Path(read).stem}/")
        key = (info["scenario"], meta.parent.parent.name, info["config"]["mode"])
        if key in out:
            raise AttributionClaimError(f"{str(out[key])!r} and {str(meta.parent)!r} are both the {key[2]} output of "
                                        f"{key[1]}; keep one as attribution/<run>/{key[2]}/ (another checkpoint's: "
                                        f"{key[2]}@<checkpoint>/)")
        out[key] = meta.parent
    return out


def _attributed_run(run: Path) -> tuple[str | None, dict[str, Any]]:
    """(budget note as eama.analysis.claims words it, training compute) of the attributed run folder."""
    from eama.analysis.claims import budget_note
    from eama.analysis.data import cpu_parts, cpu_text, load_run

    try:
        c = json.loads((run / "summary.json").read_text())["counters"]
    except (OSError, ValueError, KeyError):
        return "budget unknown (no summary.json of the attributed run)", {}
    note = budget_note([(c["frames"], c["epoch"])])
    try:
        r = load_run(run)
    except (ReportError, OSError, ValueError, KeyError):  # no metrics to count CPU-hours from
        return note, {}
    return note, {"frames": r.frames, "frames_per_run": r.frames, "cpu": cpu_parts([r]),
                  "cpu_text": cpu_text([r]), "runs": [r.name]}


def claim_rows(roots: list[Path], judge_any_budget: bool = False) -> list[dict[str, Any]]:
    """Rows of the report's claims table for every attribution claim whose output exists under a
    root (one row per claim and attributed run); the verdict follows eama.report's budget rule."""
    rows = []
    for root in roots:
        outputs = find_outputs(root)
        loaded: dict[Path, tuple] = {}  # each output and its run read once, however many claims use them
        for claim in ATTRIBUTION_CLAIMS:
            for (scen, run, mode), folder in outputs.items():
                if scen != claim.scenario or mode != claim.mode:
                    continue
                if folder not in loaded:
                    loaded[folder] = (*load_output(folder), *_attributed_run(Path(root) / "runs" / scen / run))
                arrays, meta, note, compute = loaded[folder]
                got = check(claim, arrays, meta)
                by_numbers = "agree" if got["ok"] else "disagree"
                rows.append({"id": claim.id, "figure": claim.figure, "scenario": scen, "study": f"attribution ({mode})",
                             "subject": run, "other": None, "metric": claim.test, "paper": claim.paper,
                             "text": claim.text, "value": got["value"], "lo": float("nan"), "hi": float("nan"),
                             "seeds": 1, "verdict": by_numbers if (note is None or judge_any_budget) else "not comparable",
                             "note": "; ".join(x for x in (got["shown"], note and f"{note}; by the numbers: {by_numbers}")
                                               if x),
                             "shown": got["shown"], "budget_note": note, "by_numbers": by_numbers, "ci_verdict": "-",
                             "samples": int(meta.get("samples", 0)), "output": str(folder), **compute})
    return rows


__all__ = ["ATTRIBUTION_CLAIMS", "claim_rows", "AttributionClaim", "AttributionClaimError", "check", "find_outputs", "load_output",
           "top_logit", "top_observations"]
