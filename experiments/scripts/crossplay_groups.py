"""A cross-play of runs from two budgets (or any runs told apart by a name prefix), by group: the ants wins
of every pairing as a matrix, and each ants group's win rate against the bugs it never met, pooled over
its runs and split by the bugs' group, with a Wilson 95% interval over the pooled episodes (as
robustness.md counts them: the spread between seeds is not in it).

    python experiments/scripts/crossplay_groups.py experiments/laptop-r2-4x/crossplay_1x_4x
    python experiments/scripts/crossplay_groups.py <crossplay folder> --prefix 4x- --labels 1x,4x

A run whose name starts with the prefix is in the second group (4x), the others in the first (1x); the
ants group is that budget and the ants' configuration (mat-cur, mlp-cur). Reads crossplay.json only.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from eama.utils.stats import wilson_interval  # noqa: E402


def budget(run: str, prefix: str, labels: tuple[str, str]) -> str:
    return labels[1] if run.startswith(prefix) else labels[0]


def short(run: str, prefix: str, labels: tuple[str, str]) -> str:
    """'4x-mlp-cur_vs_mat-cur-s1' -> '4x mlp s1' (the ants' arch of the run, its seed)."""
    name = run[len(prefix):] if run.startswith(prefix) else run
    return f"{budget(run, prefix, labels)} {name.split('-', 1)[0]} {name.rsplit('-', 1)[1]}"


def groups(records: list[dict], prefix: str, labels: tuple[str, str]) -> dict[tuple[str, str, str], list[int]]:
    """{(ants budget, ants config, bugs budget): [wins, episodes]} over the pairings whose bugs the ants never
    met (not co-trained)."""
    out: dict[tuple[str, str, str], list[int]] = defaultdict(lambda: [0, 0])
    for r in records:
        if r["co_trained"]:
            continue
        for bugs in (budget(r["bugs_run"], prefix, labels), "all"):
            cell = out[budget(r["ants_run"], prefix, labels), r["ants_config"], bugs]
            cell[0] += r["wins"]
            cell[1] += r["episodes"]
    return dict(out)


def tables(doc: dict, prefix: str = "4x-", labels: tuple[str, str] = ("1x", "4x")) -> str:
    records = doc["pairings"]
    ants = sorted({r["ants_run"] for r in records}, key=lambda n: (budget(n, prefix, labels), n))
    bugs = sorted({r["bugs_run"] for r in records}, key=lambda n: (budget(n, prefix, labels), n))
    wins = {(r["ants_run"], r["bugs_run"]): r for r in records}
    episodes = sorted({r["episodes"] for r in records})
    lines = [f"Ants wins of {'/'.join(map(str, episodes))} (rows: the ants of a run, columns: the bugs of a run; "
             "each run named by its budget, its ants' arch and its seed; co-trained in bold):", "",
             "| ants \\ bugs | " + " | ".join(short(b, prefix, labels) for b in bugs) + " |",
             "|---|" + "---|" * len(bugs)]
    for a in ants:
        cells = []
        for b in bugs:
            r = wins.get((a, b))
            cells.append("-" if r is None else (f"**{r['wins']}**" if r["co_trained"] else str(r["wins"])))
        lines.append(f"| {short(a, prefix, labels)} | " + " | ".join(cells) + " |")
    lines += ["", "Against bugs they never met (Wilson 95% over the pooled episodes):", "",
              "| ants | vs " + " bugs | vs ".join(labels) + " bugs | vs all never-met bugs |", "|---|---|---|---|"]
    g = groups(records, prefix, labels)
    for key in sorted({(b, c) for b, c, _ in g}):
        cells = []
        for bugs in (*labels, "all"):
            won, n = g.get((*key, bugs), (0, 0))
            if not n:
                cells.append("-")
                continue
            lo, hi = wilson_interval(won, n)
            cells.append(f"{won / n:.2f} [{lo:.2f}, {hi:.2f}] ({n})")
        lines.append(f"| {key[0]} {key[1]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="a cross-play folder (its crossplay.json)")
    ap.add_argument("--prefix", default="4x-", help="the name prefix of the second group's runs")
    ap.add_argument("--labels", default="1x,4x", help="the two groups' labels, comma-separated")
    args = ap.parse_args(argv)
    labels = tuple(args.labels.split(","))
    if len(labels) != 2:
        ap.error(f"--labels {args.labels!r}: expected two labels, comma-separated")
    path = Path(args.folder) / "crossplay.json"
    try:
        doc = json.loads(path.read_text())
        if not isinstance(doc, dict) or not isinstance(doc.get("pairings"), list):
            raise ValueError("no pairings list")
    except (OSError, ValueError) as err:
        raise SystemExit(f"crossplay_groups: {path}: not readable ({err}); expected a folder eama.crossplay wrote") from None
    print(tables(doc, args.prefix, labels))  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
