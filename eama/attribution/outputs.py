"""What a pipeline run writes besides its arrays: the paper-style summary text and the figures; and which
checkpoint a written output read (attribution/<run>/<mode>/ the final one, <mode>@<checkpoint>/ another)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch


def checkpoint_name(meta: dict, folder: Path) -> str:
    """The file name of the checkpoint the output in `folder` read (last.pt, stage1.pt): the recorded one,
    or, where an export recorded none (its weights were not exported), <checkpoint>.pt of a
    <mode>@<checkpoint>/ folder and last.pt of a <mode>/ one."""
    recorded = meta.get("checkpoint_path") or (meta.get("config") or {}).get("checkpoint")
    if isinstance(recorded, str) and recorded.endswith(".pt"):
        return Path(recorded).name
    return f"{folder.name.split('@', 1)[1]}.pt" if "@" in folder.name else "last.pt"


def snapshot_info(obs_agent0: torch.Tensor, num_ants: int, num_bugs: int, team: str, title: str = "") -> dict:
    """Positions of every agent and the arena radius read from one agent-0 observation (layout sources)."""
    from eama.envs import observation_layout
    pos: dict[str, list[float]] = {}
    radius = 1.0
    for e in observation_layout(num_ants, num_bugs, team, 0):
        if e.source[0] == "pos" and e.source[2] in (0, 1):
            pos.setdefault(e.agent, [0.0, 0.0])[e.source[2]] = float(obs_agent0[e.index])
        elif e.source[0] == "radius":
            radius = float(obs_agent0[e.index])
    palette = ["tab:blue", "tab:green", "tab:purple", "tab:cyan", "tab:olive"]
    colors = {name: (palette[int(name[3:]) % 5] if name.startswith("Ant") else ("tab:red", "tab:orange", "tab:brown")[
        int(name[3:]) % 3]) for name in pos}
    return {"positions": {k: tuple(v) for k, v in pos.items()}, "radius": radius, "colors": colors, "title": title}


def summary_text(arrays, meta, labels) -> str:
    """The paper-style summary (per snapshot in case mode) plus the deletion check."""
    from eama.attribution.summary import summarize
    agents = meta["agents"]
    if meta["config"]["mode"] != "case":
        text = summarize(arrays, agents, labels)
        dele = meta["diagnostics"].get("deletion", {})
    else:
        steps = meta["steps"]
        text = "\n\n".join(f"snapshot {s + 1} (t={steps[s]}):\n" + summarize(
            {k: v[s] for k, v in arrays.items() if k != "snapshot_obs"}, agents, labels) for s in range(len(steps)))
        dele = {}
    if dele:
        text += ("\ndeletion check: top-k and random-k logits both among those that can affect the agent's action "
                 "(decoding is causal: rows i <= a with one encoder block), random ones excluding the top-k; nan: fewer "
                 "than k such logits outside the top-k")
    for k, d in dele.items():
        text += (f"\ndeletion check k={k}: action change (L2) top-k logits -> baseline "
                 f"{np.round(d['top_k_change'], 4).tolist()} vs k random {np.round(d['random_k_change'], 4).tolist()} "
                 f"(fraction of draws top > random {np.round(d['frac_top_beats_random'], 3).tolist()}; "
                 f"eligible logits {d.get('eligible_logits', '?')})")
    return f"{meta['subsampling']}\n\n{text}\n"


def figure_files(meta) -> dict[str, str]:
    """The figures of a result, by role ("stage1", "stage3/Ant0", "case_stage2/Ant1", ...) -> file name: the one
    list of them, read by write_figures to name its files and by a rerun to clear an earlier result's."""
    agents, cfg = meta["agents"], meta["config"]
    if cfg["mode"] != "case":
        files = {"stage1": "stage1.png", "stage2": "stage2.png", "stage2_abs": "stage2_abs.png"}
        stages = ("stage3",) if cfg["stage3"] else ()
    else:
        files = {}
        stages = ("case_stage1", "case_stage2") + (("case_stage3",) if cfg["stage3"] else ())
    files.update({f"{s}/{a}": f"{s}_{a}.png" for a in agents for s in stages})
    return files


def result_files(meta) -> list[str]:
    """Every file a result writes into its folder (its figures whether or not it drew them)."""
    return [f"attribution_{meta['config']['mode']}.npz", "meta.json", "summary.txt", *figure_files(meta).values()]


def write_figures(arrays, meta, out: Path, labels, obs=None, frames=None):
    import matplotlib.pyplot as plt

    from eama.attribution import figures as F
    from eama.attribution.summary import stage3_map, top_logits
    agents, n = meta["agents"], len(meta["agents"])
    name = figure_files(meta)
    if meta["config"]["mode"] != "case":
        F.stage1_figure(arrays["stage1"], agents).savefig(out / name["stage1"], dpi=120)
        F.stage2_figure(arrays["stage2"]).savefig(out / name["stage2"], dpi=120)
        F.stage2_figure(arrays["stage2_abs"], absolute=True).savefig(out / name["stage2_abs"], dpi=120)
        if meta["config"]["stage3"]:
            for a in range(n):
                hd, i, j, _ = top_logits(arrays["stage1"], a, 1)[0]  # the top logit's head: its maps, not head 0's
                pairs = [(a, a)] + ([(i, j)] if (i, j) != (a, a) else [])
                F.stage3_figure(arrays["stage3_via_q"], arrays["stage3_via_k"], pairs, labels, agents, head=hd).savefig(
                    out / name[f"stage3/{agents[a]}"], dpi=160)
    else:
        steps = meta["steps"]
        try:
            snaps = [snapshot_info(obs[s, 0], meta["num_ants"], meta["num_bugs"], meta["config"]["team"],
                                   f"t={steps[s]}") for s in range(len(steps))]
        except ImportError:
            snaps = [{"positions": {}, "radius": 1.0, "colors": {}, "title": f"t={steps[s]}"} for s in range(len(steps))]
        A = arrays["stage1"].shape[2]
        h = arrays["stage2"].shape[1]
        for a in range(n):
            m1 = [arrays["stage1"][s, a].reshape(A, -1) for s in range(len(steps))]
            F.case_figure(snaps, m1, f"Stage 1, {agents[a]}: action dims x w_ij", xlabels=F.w_labels(n, h),
                          ylabels=[f"a{d}" for d in range(A)], images=frames).savefig(out / name[f"case_stage1/{agents[a]}"], dpi=110)
            m2 = [arrays["stage2"][s, :, a].reshape(-1, arrays["stage2"].shape[-1]) for s in range(len(steps))]
            F.case_figure(snaps, m2, f"Stage 2, {agents[a]}: w_{a + 1}j rows x feature dims",
                          ylabels=[f"w{a + 1}{j + 1}" for j in range(n)] * h, images=frames).savefig(
                out / name[f"case_stage2/{agents[a]}"], dpi=110)
            if meta["config"]["stage3"]:
                m3 = [stage3_map(arrays["stage3_via_q"][s], arrays["stage3_via_k"][s], 0, a, a) for s in range(len(steps))]
                head0 = " (head 0)" if h > 1 else ""
                F.case_figure(snaps, m3, f"Stage 3, {agents[a]}: c_{a + 1}{a + 1}{head0} dims x obs^{a + 1} (q- and k-terms)",
                              images=frames).savefig(out / name[f"case_stage3/{agents[a]}"], dpi=110)
    plt.close("all")
