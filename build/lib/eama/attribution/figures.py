"""Matplotlib figures of the three stages (Agg backend friendly; every function returns a Figure).

Conventions: w_ij labels are 1-based as in the paper (w_11 = agent 0 attending to itself);
c_ij feature dims and observation indices are 0-based.
"""
from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap, TwoSlopeNorm  # noqa: E402

from eama.attribution.layout import CATEGORY_COLORS, ObsLabels  # noqa: E402


def w_labels(n: int, heads: int = 1) -> list[str]:
    pre = (lambda h: f"h{h}:") if heads > 1 else (lambda h: "")
    return [f"{pre(h)}w{i + 1}{j + 1}" for h in range(heads) for i in range(n) for j in range(n)]


def _div_norm(a):
    v = float(np.abs(a).max()) or 1.0
    return TwoSlopeNorm(vcenter=0.0, vmin=-v, vmax=v)


def stage1_figure(stage1: np.ndarray, agents: Sequence[str], title: str = "Stage 1: IG of w_ij to actions"):
    """stage1 [n acting, act_dim, h, n, n] -> one heatmap per acting agent (action dims x w_ij)."""
    n, A, h = stage1.shape[0], stage1.shape[1], stage1.shape[2]
    fig, axes = plt.subplots(1, n, figsize=(1.2 + 0.45 * h * n * n * n, 0.35 * A + 1.6), squeeze=False)
    for a, ax in enumerate(axes[0]):
        m = stage1[a].reshape(A, -1)
        im = ax.imshow(m, cmap="RdBu_r", norm=_div_norm(m), aspect="auto", interpolation="nearest")
        ax.set_xticks(range(m.shape[1]), w_labels(n, h), rotation=90, fontsize=7)
        ax.set_yticks(range(A), [f"a{d}" for d in range(A)], fontsize=7)
        ax.set_title(agents[a], fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.05)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def stage2_figure(stage2: np.ndarray, title: str = "Stage 2: mean c_ij = q_i*k_j/sqrt(d_k) per dim", absolute=False):
    """stage2 [h, n, n, d_k] -> rows w_ij, columns feature dims (signed, or |.| if absolute)."""
    h, n, _, dk = stage2.shape
    m = stage2.reshape(h * n * n, dk)
    fig, ax = plt.subplots(figsize=(min(2 + 0.16 * dk, 14), 0.3 * h * n * n + 1.4))
    im = ax.imshow(m, cmap="magma" if absolute else "RdBu_r", norm=None if absolute else _div_norm(m), aspect="auto")
    ax.set_yticks(range(m.shape[0]), w_labels(n, h), fontsize=7)
    ax.set_xlabel("feature dim of c_ij")
    ax.set_title(title + (" (|.|)" if absolute else ""), fontsize=10)
    fig.colorbar(im, ax=ax, fraction=0.03)
    fig.tight_layout()
    return fig


def _category_strip(ax, labels: ObsLabels, names: bool = True):
    """Colour strip of the observation categories; every index named (tiny font, coloured by category)."""
    cats = list(CATEGORY_COLORS)
    cat_of = [c if c in cats else "unknown" for c in labels.categories]
    codes = np.array([[cats.index(c) for c in cat_of]])
    ax.imshow(codes, cmap=ListedColormap([CATEGORY_COLORS[c] for c in cats]), vmin=-0.5, vmax=len(cats) - 0.5,
              aspect="auto", interpolation="nearest")
    ax.set_yticks([])
    if names:
        ax.set_xticks(range(len(labels.names)), [f"{i} {nm}" for i, nm in enumerate(labels.names)], rotation=90,
                      fontsize=3.2)
        for tick, c in zip(ax.get_xticklabels(), cat_of):
            tick.set_color(CATEGORY_COLORS[c])
    else:  # the first index of every block where the category changes
        starts = [0] + [i for i in range(1, len(cat_of)) if cat_of[i] != cat_of[i - 1]]
        ax.set_xticks(starts, [f"{i}" for i in starts], fontsize=6)


def stage3_panel(fig, gs_cell, m: np.ndarray, labels: ObsLabels, title: str, top_obs: int = 5):
    """One d_k x obs heatmap with a category strip underneath and the top-|.| obs indices named."""
    # third row: room for the rotated observation names under the strip
    sub = gs_cell.subgridspec(3, 2, height_ratios=[12, 1, 4.5], width_ratios=[60, 1], hspace=0.06, wspace=0.02)
    ax = fig.add_subplot(sub[0, 0])
    im = ax.imshow(m, cmap="RdBu_r", norm=_div_norm(m), aspect="auto", interpolation="nearest")
    ax.set_ylabel("feature dim")
    ax.set_xticks([])
    top = np.argsort(-np.abs(m).sum(0))[:top_obs]
    ax.set_title(title + "\ntop obs (sum |.| over dims): " + "; ".join(labels.describe(int(i)) for i in top)
                 + "\nobservation axis colour: " + ", ".join(
                     f"{c}={CATEGORY_COLORS[c].split(':')[1]}" for c in ("self", "teammate", "opponent", "rule")),
                 fontsize=8)
    fig.colorbar(im, cax=fig.add_subplot(sub[0, 1]))
    strip = fig.add_subplot(sub[1, 0])
    _category_strip(strip, labels)
    strip.set_ylabel("category", fontsize=6, rotation=0, ha="right", va="center")
    return ax


def stage3_figure(via_q: np.ndarray, via_k: np.ndarray, pairs: Sequence[tuple[int, int]],
                  labels_of_agent: Sequence[ObsLabels], agents: Sequence[str], head: int = 0):
    """Stage 3 heatmaps for the (i, j) pairs (0-based). For i == j the map is via_q + via_k, all on
    agent i's observation; for i != j two maps: the q-term (agent i's obs) and k-term (agent j's)."""
    from eama.attribution.summary import stage3_map

    panels = []
    for i, j in pairs:
        if i == j:
            panels.append((stage3_map(via_q, via_k, head, i, i), labels_of_agent[i],
                           f"c_{i + 1}{j + 1} <- obs^{i + 1} ({agents[i]}'s observation; q- and k-terms)"))
        else:
            panels.append((stage3_map(via_q, via_k, head, i, j, "query"), labels_of_agent[i],
                           f"c_{i + 1}{j + 1} <- obs^{i + 1} via q_{i + 1} ({agents[i]}'s observation)"))
            panels.append((stage3_map(via_q, via_k, head, i, j, "key"), labels_of_agent[j],
                           f"c_{i + 1}{j + 1} <- obs^{j + 1} via k_{j + 1} ({agents[j]}'s observation)"))
    height = 5.0 * len(panels)
    fig = plt.figure(figsize=(16, height))
    # keep ~0.8 inch above the first panel for its three-line title
    gs = fig.add_gridspec(len(panels), 1, hspace=0.25, left=0.05, right=0.93, top=1 - 0.8 / height, bottom=0.01)
    for r, (m, lab, title) in enumerate(panels):
        stage3_panel(fig, gs[r], m, lab, "Stage 3: " + title)
    return fig


def snapshot_axes(ax, positions: dict[str, tuple[float, float]], radius: float, colors: dict[str, str], title=""):
    """Top-down schematic of one timestep: arena circle and agent positions."""
    ax.add_patch(plt.Circle((0, 0), radius, fill=False, color="k", lw=1))
    for name, (x, y) in positions.items():
        ax.scatter([x], [y], s=40, color=colors.get(name, "gray"), zorder=3)
        ax.annotate(name, (x, y), fontsize=6, xytext=(2, 2), textcoords="offset points")
    r = max(radius, 1e-3) * 1.15
    ax.set_xlim(-r, r)
    ax.set_ylim(-r, r)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


def case_figure(snapshots: Sequence[dict], maps: Sequence[np.ndarray], map_title: str, xlabels=None, ylabels=None,
                images: Sequence[np.ndarray] | None = None):
    """Six (or any number of) snapshots above one heatmap each.

    snapshots: dicts with "positions" {name: (x, y)}, "radius", "colors", "title"; `images` (rendered
    frames, optional) replace the schematics when given.
    """
    k = len(maps)
    fig, axes = plt.subplots(2, k, figsize=(2.6 * k, 5.4), squeeze=False,
                             gridspec_kw={"height_ratios": [1, 1.2]})
    for c in range(k):
        if images is not None:
            axes[0, c].imshow(images[c])
            axes[0, c].axis("off")
            axes[0, c].set_title(snapshots[c].get("title", ""), fontsize=8)
        else:
            s = snapshots[c]
            snapshot_axes(axes[0, c], s["positions"], s["radius"], s["colors"], s.get("title", ""))
        m = maps[c]
        axes[1, c].imshow(m, cmap="RdBu_r", norm=_div_norm(m), aspect="auto", interpolation="nearest")
        if xlabels is not None:
            axes[1, c].set_xticks(range(len(xlabels)), xlabels, rotation=90, fontsize=5)
        if ylabels is not None:
            axes[1, c].set_yticks(range(len(ylabels)), ylabels, fontsize=5)
    fig.suptitle(map_title, fontsize=10)
    fig.tight_layout()
    return fig
