"""Paper-style text summary: per agent, the top Stage-1 logit, its top Stage-2 feature dims and
their top Stage-3 observation indices with semantic names.

e.g. "Ant0: w_11 (|mean IG| summed over action dims 0.21) | features 46, 12 of c_11 | feature 46 of w_11 -> obs^1 {0: Self.x, ...}"
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from eama.attribution.layout import ObsLabels


def top_logits(stage1: np.ndarray, agent: int, k: int = 1) -> list[tuple[int, int, int, float]]:
    """(head, i, j, score) of the k strongest logits for `agent`'s action; score: the magnitude of the
    sample-mean IG (signed, `stage1` holds means over samples), summed over the action dims. Attributions
    of opposite signs in different samples cancel in it: it ranks the logits by their net effect. Ties go
    to the first logit in (head, i, j) order (a stable sort), so one ranking holds everywhere it is read."""
    s = np.abs(stage1[agent]).sum(0)  # [h, n, n]
    flat = np.argsort(-s.reshape(-1), kind="stable")[:k]
    return [(*map(int, np.unravel_index(f, s.shape)), float(s.reshape(-1)[f])) for f in flat]


def stage3_map(via_q, via_k, head, i, j, side: str = "query") -> np.ndarray:
    """[d_k, obs] map of c_ij: 'query' side = obs of agent i (q-term, plus k-term if i == j), 'key' = obs of j."""
    if side not in ("query", "key"):
        raise ValueError(f"side must be 'query' or 'key', got {side!r}")
    if i == j:
        return via_q[head, i, j] + via_k[head, i, j]
    return via_q[head, i, j] if side == "query" else via_k[head, i, j]


def summarize(arrays: dict, agents: Sequence[str], labels_of_agent: Sequence[ObsLabels], n_logits: int = 1,
              n_dims: int = 3, n_obs: int = 5) -> str:
    st1, st2 = arrays["stage1"], arrays["stage2"]
    has3 = "stage3_via_q" in arrays and np.abs(arrays["stage3_via_q"]).sum() > 0
    lines = []
    counts = arrays.get("count_acting")
    for a, name in enumerate(agents):
        if counts is not None and np.ndim(counts) == 1 and counts[a] == 0:
            lines.append(f"{name}: no sample where it is alive (eliminated); nothing to attribute")
            continue
        for h, i, j, score in top_logits(st1, a, n_logits):
            w = f"w_{i + 1}{j + 1}" + (f" (head {h})" if st2.shape[0] > 1 else "")
            # the paper ranks dims by their (signed) mean contribution to w_ij; |.| ranking shown beside it
            dims = np.argsort(-st2[h, i, j])[:n_dims]
            dims_abs = np.argsort(-np.abs(st2[h, i, j]))[:n_dims]
            line = (f"{name}: Stage 1 top {w} (|mean IG| summed over action dims {score:.3g}); "
                    f"Stage 2 features {', '.join(str(int(d)) for d in dims)} of c_{i + 1}{j + 1} "
                    f"(largest mean c; by |mean c|: {', '.join(str(int(d)) for d in dims_abs)})")
            lines.append(line)
            c3 = arrays.get("count_stage3")
            if has3 and c3 is not None and np.ndim(c3) == 1 and c3[i] == 0:  # its maps are zeros, not a ranking
                lines.append(f"    Stage 3 of w_{i + 1}{j + 1}: no sample with agent {i + 1} alive away from its baseline")
            elif has3:
                for d in dims:
                    sides = ["query"] if i == j else ["query", "key"]
                    for side in sides:
                        owner = i if side == "query" else j
                        m = stage3_map(arrays["stage3_via_q"], arrays["stage3_via_k"], h, i, j, side)[d]
                        top = np.argsort(-np.abs(m))[:n_obs]
                        via = "" if i == j else (f" via q_{i + 1}" if side == "query" else f" via k_{j + 1}")
                        names = ", ".join(labels_of_agent[owner].describe(int(t)) for t in top)
                        lines.append(f"    feature {int(d)} of w_{i + 1}{j + 1} -> obs^{owner + 1}{via} "
                                     f"{{{', '.join(str(int(t)) for t in top)}}} ({names})")
    return "\n".join(lines)
