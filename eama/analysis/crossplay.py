"""Every final ants policy against every final bugs policy, for `python -m eama.crossplay` (eama/crossplay.py).

Policies are the final checkpoints (checkpoints/last.pt) of finished runs (summary.json); a run
shared by several study folders is played once. All runs must be of one scenario and one arena.

Incremental: a pairing already in `out`'s crossplay.json, played with the same settings (the game
as resolved, episodes, worlds per pairing, seed, actions, formation, CROSSPLAY_VERSION) by the same
two policies (run names and a digest of each team's model and weights), is kept and not played
again, so a growing campaign plays only its new pairings (`fresh=true` plays every pairing);
crossplay.json is rewritten after each batch, so a killed call keeps the batches it finished.

Batched by policy, not by pairing: the pairings are packed into a few large SumoEnv batches
(`envs_per_pairing` worlds per pairing, at most `max_worlds` worlds per batch), and at every step
each ants policy acts once on all the worlds where it plays (one forward per policy and step, not
per pairing); episodes are counted by `eama.evaluation.play.play_episodes`, so each pairing gets exactly
`episodes` episodes. What it writes: eama/crossplay.py
(the command).
"""
from __future__ import annotations

import hashlib
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eama.envs.settings import TEAMS


class CrossplayError(ValueError):
    """Bad input to cross-play: no runs, mixed scenarios or arenas, an unreadable checkpoint."""


@dataclass
class Policy:
    team: str
    run: Path
    run_name: str  # <matchup>-s<seed>
    config: str  # this team's arch-training, e.g. "mat-cur"
    matchup: str
    seed: int
    model: torch.nn.Module = field(repr=False)
    digest: str = ""  # of the team's weights: the same policy in a pool and in its export has one digest

    @property
    def label(self) -> str:
        return self.run_name


# ------------------------------------------------------------------ finding runs
def _is_run(p: Path) -> bool:
    return (p / "checkpoints").is_dir() and ((p / "config.json").is_file() or (p / "checkpoints" / "last.pt").is_file())


def collect_runs(paths: list[str | Path], log=None) -> list[Path]:
    """Run folders named by `paths` (run folders, study folders, or folders holding either), deduplicated
    by their real path, finished ones only (an unfinished run is reported and left out)."""
    from eama.studies.sweep import STUDY_FILE, find_study_folders, is_finished, study_runs

    log = log or (lambda msg: print(msg, file=sys.stderr))
    found: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise CrossplayError(f"{str(p)!r} does not exist")
        if _is_run(p):
            runs = [p]
        elif (p / STUDY_FILE).is_file() or any(p.glob(f"*/{STUDY_FILE}")) or any(p.glob(f"*/*/{STUDY_FILE}")):
            runs = [r for f in find_study_folders([p]) for rs in study_runs(f).values() for r in rs]
        else:
            runs = sorted(c for c in p.iterdir() if c.is_dir() and _is_run(c))
        if not runs:
            raise CrossplayError(f"{str(p)!r} holds no runs (no run folder with checkpoints/, no study.json)")
        for r in runs:
            if r.resolve() not in [f.resolve() for f in found]:
                found.append(r)
    finished = [r for r in found if is_finished(r)]
    for r in found:
        if r not in finished:
            log(f"eama.crossplay: {r} is not finished (no summary.json); left out")
    if not finished:
        raise CrossplayError(f"none of the runs under {[str(p) for p in paths]} is finished (summary.json)")
    return sorted(finished, key=lambda r: (r.name, str(r)))


def check_unique_names(runs: list[Path]) -> None:
    """Policies are keyed by run name in the matrix, the ratings and the tables: two different runs of the
    runs that play (one scenario: each scenario's pool names its runs alike) may not share one."""
    by_name: dict[str, Path] = {}
    for r in runs:
        if r.name in by_name:
            raise CrossplayError(f"two different runs are named {r.name!r}: {str(by_name[r.name])!r} and {str(r)!r}; "
                                 "give the runs of one pool (or the pool and its export, not both)")
        by_name[r.name] = r


def load_policies(runs: list[Path], scenario: str | None = None) -> tuple[list[Policy], list[Policy], str, dict]:
    """(ants policies, bugs policies, scenario, arena overrides) from the runs' last checkpoints."""
    from eama.evaluation.play import arena_differences
    from eama.schema.config import from_dict
    from eama.storage.checkpoint import CheckpointError, env_overrides, load_checkpoint, team_model
    from eama.studies.sweep import matchup_name, team_training

    cks = {}
    for r in runs:
        try:
            cks[r] = load_checkpoint(r / "checkpoints" / "last.pt", teams=list(TEAMS))
        except CheckpointError as err:
            raise CrossplayError(f"run {str(r)!r}: {err}") from None
    if scenario is not None:
        cks = {r: ck for r, ck in cks.items() if ck["scenario"] == scenario}
        if not cks:
            raise CrossplayError(f"no run of scenario {scenario!r} among {[str(r) for r in runs]}")
    scenarios: dict[str, Path] = {}
    for r, ck in cks.items():
        scenarios.setdefault(ck["scenario"], r)
    if len(scenarios) > 1:
        shown = ", ".join(f"{s} (e.g. {r})" for s, r in scenarios.items())
        raise CrossplayError(f"runs of different scenarios cannot meet: {shown}; give the runs of one scenario, or "
                             "pick one with --scenario")
    scen = next(iter(scenarios))
    check_unique_names(list(cks))
    first = next(iter(cks))
    arena = env_overrides(cks[first])
    for r, ck in cks.items():  # one game: settings that only change speed (physics.nthread) may differ
        diff = arena_differences(scen, arena, env_overrides(ck))
        if diff:
            shown = ", ".join(f"{k}: {a!r} vs {b!r}" for k, (a, b) in diff.items())
            raise CrossplayError(f"runs trained in different arenas (scenario.env overrides): {str(first)!r} and "
                                 f"{str(r)!r} differ in {shown}; cross-play needs one arena")
    ants, bugs = [], []
    for r, ck in cks.items():
        cfg = from_dict(ck["config"])
        for team, bucket in (("ants", ants), ("bugs", bugs)):
            model, arch = team_model(ck, team)
            bucket.append(Policy(team=team, run=r, run_name=r.name, config=f"{arch}-{team_training(cfg, team)}",
                                 matchup=matchup_name(cfg), seed=cfg.seed, model=model.eval(),
                                 digest=weights_digest(model, _model_spec(ck["teams"][team]))))
    return ants, bugs, scen, arena


def _model_spec(entry: dict) -> str:
    """A checkpoint team entry's architecture and constructor settings (not the initialisation-only ones)."""
    from eama.storage.checkpoint import INIT_ONLY_KWARGS
    from eama.utils.cli import json_safe

    kwargs = {k: v for k, v in dict(entry.get("model_kwargs") or {}).items() if k not in INIT_ONLY_KWARGS}
    return f"{entry['arch']}|{json.dumps(json_safe(kwargs), sort_keys=True)}"


def weights_digest(model: torch.nn.Module, spec: str = "") -> str:
    """sha256 (16 hex digits) of a model's `spec` (its architecture and constructor settings: a head
    count changes no shape) and its state_dict: names, dtypes, shapes and bytes."""
    h = hashlib.sha256(spec.encode())
    for name, t in sorted(model.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


# ------------------------------------------------------------------ playing
class Router:
    """The joint policy of a batch of pairings: world w plays ants `ants_of[w]` against bugs `bugs_of[w]`;
    each policy acts once per step on all its worlds."""

    def __init__(self, ants: list[Policy], bugs: list[Policy], ants_of: np.ndarray, bugs_of: np.ndarray,
                 deterministic: bool = True) -> None:
        self.groups = {"ants": [(p.model, torch.as_tensor(np.flatnonzero(ants_of == i))) for i, p in enumerate(ants)],
                       "bugs": [(p.model, torch.as_tensor(np.flatnonzero(bugs_of == j))) for j, p in enumerate(bugs)]}
        self.groups = {t: [(m, w) for m, w in g if len(w)] for t, g in self.groups.items()}
        self.deterministic = deterministic

    @torch.no_grad()
    def __call__(self, td):
        for team, groups in self.groups.items():
            obs = td[team, "observation"]
            action = None
            for model, worlds in groups:
                a = model.act(obs[worlds], deterministic=self.deterministic)[0]
                if action is None:
                    action = torch.zeros(*obs.shape[:-1], a.shape[-1], dtype=a.dtype)
                action[worlds] = a
            td[team, "action"] = action
        return td


def envs_per_pairing_for(episodes: int, wanted: int) -> int:
    """The largest divisor of `episodes` not above `wanted`: every world then plays the same number of
    episodes, and each pairing exactly `episodes`."""
    return max(d for d in range(1, max(1, min(wanted, episodes)) + 1) if episodes % d == 0)


def _batch_seed(seed: int, keys: list[tuple[str, ...]]) -> int:
    h = hashlib.sha256(f"{seed}|{keys!r}".encode()).hexdigest()
    return int(h[:8], 16)


def _pairing_key(ants_run: str, ants_digest: str, bugs_run: str, bugs_digest: str) -> tuple[str, str, str, str]:
    return ants_run, ants_digest, bugs_run, bugs_digest


def play_pairings(ants: list[Policy], bugs: list[Policy], scenario: str, arena: dict, episodes: int = 32,
                  envs_per_pairing: int = 8, max_worlds: int = 2048, seed: int = 0, deterministic: bool = True,
                  formation: bool = False, progress: bool = True,
                  pairings: list[tuple[int, int]] | None = None, on_batch=None) -> list[dict[str, Any]]:
    """Every ants policy against every bugs policy (or the given (ants index, bugs index) pairings); one
    record per pairing, in the order of the pairings. `on_batch(pairings, records)` after each batch.
    A batch's seeds come from its pairings (policies and digests), so pairings played in separate
    calls never share spawn states or action noise."""
    from eama.envs import make_env
    from eama.evaluation.play import play_episodes
    from eama.utils.stats import wilson_interval

    if episodes < 1 or envs_per_pairing < 1 or max_worlds < 1:
        raise CrossplayError(f"episodes, envs_per_pairing and max_worlds must be >= 1, got {episodes}, "
                             f"{envs_per_pairing}, {max_worlds}")
    E = envs_per_pairing_for(episodes, envs_per_pairing)
    if pairings is None:
        pairings = [(i, j) for i in range(len(ants)) for j in range(len(bugs))]
    if not pairings:
        return []
    per_batch = max(1, max_worlds // E)
    chunks = [pairings[k:k + per_batch] for k in range(0, len(pairings), per_batch)]
    records: list[dict[str, Any]] = []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(pairings), desc="cross-play pairings", unit="pairing", file=sys.stderr)
    for c, chunk in enumerate(chunks):
        ants_of = np.repeat([i for i, _ in chunk], E)
        bugs_of = np.repeat([j for _, j in chunk], E)
        batch_seed = _batch_seed(seed, [(ants[i].run_name, ants[i].digest, bugs[j].run_name, bugs[j].digest)
                                        for i, j in chunk])
        torch.manual_seed(batch_seed)  # the sampled actions' noise
        env = make_env(scenario, num_envs=len(chunk) * E, seed=batch_seed, **arena)
        recorder = None
        if formation:
            from eama.evaluation.formation import FormationRecorder

            recorder = FormationRecorder(env)
        try:
            s = play_episodes(recorder or env, Router(ants, bugs, ants_of, bugs_of, deterministic),
                              len(chunk) * episodes, progress=f"batch {c + 1}/{len(chunks)}" if progress else None)
        finally:
            env.close()
        per = [[] for _ in chunk]
        form = recorder.counted(s["results"]) if recorder is not None else [None] * len(s["results"])
        for r, f in zip(s["results"], form):
            per[r["env"] // E].append((r, f))
        for (i, j), rs in zip(chunk, per):
            n = len(rs)
            w = sum(r["outcome"] == 1 for r, _ in rs)
            d = sum(r["outcome"] == 3 for r, _ in rs)
            lo, hi = wilson_interval(w, n)
            rec = {"ants_run": ants[i].run_name, "bugs_run": bugs[j].run_name, "ants_digest": ants[i].digest,
                   "bugs_digest": bugs[j].digest, "ants_config": ants[i].config,
                   "bugs_config": bugs[j].config, "co_trained": ants[i].run == bugs[j].run, "episodes": n, "wins": w,
                   "draws": d, "losses": n - w - d, "ants_win_rate": w / n if n else float("nan"),
                   "ants_win_ci95": [lo, hi], "mean_length": sum(r["length"] for r, _ in rs) / max(n, 1)}
            if formation:
                from eama.evaluation.formation import METRICS

                for k in (*METRICS, "joint_pushes"):
                    vals = [f[k] for _, f in rs if f is not None and not math.isnan(f[k])]
                    rec[f"formation/{k}"] = sum(vals) / len(vals) if vals else float("nan")
            records.append(rec)
        if on_batch is not None:
            on_batch(chunk, records[-len(chunk):])
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    return records


# ------------------------------------------------------------------ outputs
def _matrix(records, ants, bugs, key="ants_win_rate"):
    M = np.full((len(ants), len(bugs)), np.nan)
    ai = {p.run_name: i for i, p in enumerate(ants)}
    bj = {p.run_name: j for j, p in enumerate(bugs)}
    for r in records:
        M[ai[r["ants_run"]], bj[r["bugs_run"]]] = r[key]
    return M


def plot_matrix(records, ants, bugs, path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    M = _matrix(records, ants, bugs)
    A, B = M.shape
    fig, ax = plt.subplots(figsize=(max(6.0, 3.5 + 0.55 * B), max(3.5, 2.6 + 0.4 * A)))
    im = ax.imshow(M, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
    ax.set_xticks(range(B), [f"{p.config} bugs\n({p.run_name})" for p in bugs], rotation=60, ha="right", fontsize=6)
    ax.set_yticks(range(A), [f"{p.config} ants ({p.run_name})" for p in ants], fontsize=6)
    if A * B <= 400:
        for i in range(A):
            for j in range(B):
                co = ants[i].run == bugs[j].run
                ax.text(j, i, f"{M[i, j]:.2f}", ha="center", va="center", fontsize=5,
                        fontweight="bold" if co else "normal")
    ax.set_title(title + "\nants win rate (bold: co-trained pair)", fontsize=8)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    fig.savefig(path, dpi=130, bbox_inches="tight")  # long run labels must not be cut off
    plt.close(fig)
    return path


def rate(records, ants, bugs, n_boot: int = 200, seed: int = 0):
    from eama.analysis.ratings import bootstrap_ratings

    W, D, N = (_matrix(records, ants, bugs, k) for k in ("wins", "draws", "episodes"))
    return bootstrap_ratings(np.nan_to_num(W), np.nan_to_num(D), np.nan_to_num(N), n_boot=n_boot, seed=seed)


def ratings_table(r, ants, bugs) -> str:
    from eama.analysis.ratings import ELO_PER_LOGIT, elo

    rows = [(p, "ants", r.ants[i], None if r.ants_ci is None else r.ants_ci[i]) for i, p in enumerate(ants)]
    rows += [(p, "bugs", r.bugs[j], None if r.bugs_ci is None else r.bugs_ci[j]) for j, p in enumerate(bugs)]
    rows.sort(key=lambda x: (x[1], -x[2]))
    side = f"{r.side:+.2f}" + (f" ({r.side_ci[0]:+.2f} to {r.side_ci[1]:+.2f})" if r.side_ci else "")
    out = ["# Ratings (Bradley-Terry with a side term, eama/analysis/ratings.py)", "",
           "P(ants i beat bugs j) = sigmoid(a_i - b_j + h); draws count half; each team's ratings centred at 0.",
           f"Side term h (the ants' advantage) = {side} logits = {ELO_PER_LOGIT * r.side:+.0f} Elo points.", "",
           "| team | config | run | rating (logit) | 95% bootstrap | Elo |", "|---|---|---|---|---|---|"]
    for p, team, v, ci in rows:
        ci_s = f"{ci[0]:+.2f} to {ci[1]:+.2f}" if ci is not None else "-"
        out.append(f"| {team} | {p.config} | {p.run_name} | {v:+.2f} | {ci_s} | {float(elo(v)):.0f} |")
    return "\n".join(out) + "\n"


def plot_ratings(r, ants, bugs, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [(f"ants {p.config} ({p.run_name})", r.ants[i], None if r.ants_ci is None else r.ants_ci[i], "tab:red")
            for i, p in enumerate(ants)]
    rows += [(f"bugs {p.config} ({p.run_name})", r.bugs[j], None if r.bugs_ci is None else r.bugs_ci[j], "tab:blue")
             for j, p in enumerate(bugs)]
    rows.sort(key=lambda x: x[1])
    fig, ax = plt.subplots(figsize=(6.5, 0.8 + 0.22 * len(rows)))
    for k, (label, v, ci, color) in enumerate(rows):
        # a percentile interval need not contain the point estimate (few resamples, a skewed fit)
        err = None if ci is None else [[max(0.0, v - ci[0])], [max(0.0, ci[1] - v)]]
        ax.errorbar(v, k, xerr=err, fmt="o", color=color, ms=4, capsize=2)
    ax.set_yticks(range(len(rows)), [x[0] for x in rows], fontsize=6)
    ax.axvline(0, color="0.7", lw=0.8)
    ax.set_xlabel(f"rating (logit; each team centred at 0); side term h = {r.side:+.2f}", fontsize=8)
    ax.set_title("Bradley-Terry ratings, 95% bootstrap intervals (red: ants, blue: bugs)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130, bbox_inches="tight")  # long run labels must not be cut off
    plt.close(fig)
    return path


def robustness(records) -> str:
    """Co-trained vs never-met opponents, pooled over seeds, by ants config x bugs config."""
    from eama.utils.stats import wilson_interval

    cells: dict[tuple[str, str, str], list[int]] = {}
    for r in records:
        kind = "co-trained" if r["co_trained"] else "never met"
        c = cells.setdefault((r["ants_config"], r["bugs_config"], kind), [0, 0])
        c[0] += r["wins"]
        c[1] += r["episodes"]
    lines = ["# Robustness: do ants beat bugs they never trained with?", "",
             "Ants win rate pooled over the pairings of each kind (episodes in brackets), Wilson 95% interval. "
             "'never met': the bugs of another run (another configuration or another seed).", "",
             "| ants | bugs | opponents | ants win rate | 95% CI | episodes |", "|---|---|---|---|---|---|"]
    for (a, b, kind), (w, n) in sorted(cells.items()):
        lo, hi = wilson_interval(w, n)
        lines.append(f"| {a} | {b} | {kind} | {w / n:.2f} | {lo:.2f}-{hi:.2f} | {n} |")
    unseen: dict[str, list[int]] = {}
    for r in records:
        if not r["co_trained"]:
            c = unseen.setdefault(r["ants_config"], [0, 0])
            c[0] += r["wins"]
            c[1] += r["episodes"]
    if unseen:
        lines += ["", "Against every bug they never met:", ""]
        for a, (w, n) in sorted(unseen.items()):
            lo, hi = wilson_interval(w, n)
            lines.append(f"- {a} ants: {w / n:.2f} ({lo:.2f}-{hi:.2f}, {n} episodes)")
    return "\n".join(lines) + "\n"


def action_mode(deterministic: bool) -> str:
    return "deterministic (means)" if deterministic else "sampled actions"


def write_document(out: Path, scenario: str, deterministic: bool, settings: dict[str, Any] | None,
                   records: list[dict[str, Any]], complete: bool) -> Path:
    """<out>/crossplay.json, the one record of what was played (atomically: a kill keeps the last batch's)."""
    from eama.utils.atomic import write_atomic
    from eama.utils.cli import json_safe

    out.mkdir(parents=True, exist_ok=True)
    path = out / "crossplay.json"
    write_atomic(path, json.dumps(json_safe({"scenario": scenario, "actions": action_mode(deterministic),
                                             "settings": settings, "complete": complete, "pairings": records}),
                                  indent=1, allow_nan=False))  # strict JSON: an undefined mean is null
    return path


def write_outputs(records, ants, bugs, scenario: str, out: Path, deterministic: bool, n_boot: int = 200,
                  seed: int = 0, settings: dict[str, Any] | None = None) -> dict[str, Path]:
    import csv

    mode = action_mode(deterministic)
    paths = {"json": write_document(out, scenario, deterministic, settings, records, complete=True),
             "csv": out / "crossplay.csv"}
    with open(paths["csv"], "w", newline="") as f:
        keys = [k for k in records[0] if k != "ants_win_ci95"] + ["ci_lo", "ci_hi"]
        wr = csv.DictWriter(f, fieldnames=keys)
        wr.writeheader()
        for r in records:
            wr.writerow({**{k: v for k, v in r.items() if k != "ants_win_ci95"}, "ci_lo": r["ants_win_ci95"][0],
                         "ci_hi": r["ants_win_ci95"][1]})
    n = records[0]["episodes"]
    paths["matrix"] = plot_matrix(records, ants, bugs, out / "crossplay_matrix.png",
                                  f"{scenario} cross-play, {n} {mode} episodes per pairing")
    r = rate(records, ants, bugs, n_boot=n_boot, seed=seed)
    paths["ratings_md"] = out / "ratings.md"
    paths["ratings_md"].write_text(ratings_table(r, ants, bugs))
    paths["ratings_png"] = plot_ratings(r, ants, bugs, out / "ratings.png")
    paths["robustness"] = out / "robustness.md"
    paths["robustness"].write_text(robustness(records))
    return paths


# ------------------------------------------------------------------ incremental
CROSSPLAY_VERSION = 2  # of how a pairing is played and recorded: records of another version are played again


def play_settings(scenario: str, arena: dict, episodes: int, envs_per_pairing: int, seed: int,
                  deterministic: bool, formation: bool) -> dict[str, Any]:
    """What decides a pairing's episodes: the game as this code resolves it (the whole EnvConfig, not
    only the overrides, so a changed default is another game; physics.nthread only changes speed)
    and how it is played (not max_worlds: it only packs pairings into batches)."""
    from eama.evaluation.play import resolved_game
    from eama.utils.cli import json_safe

    return json.loads(json.dumps(json_safe({
        "version": CROSSPLAY_VERSION, "scenario": scenario, "game": resolved_game(scenario, arena), "episodes": episodes,
        "envs_per_pairing": envs_per_pairing_for(episodes, envs_per_pairing), "seed": seed,
        "actions": "deterministic" if deterministic else "sampled", "formation": formation})))


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [d for k in sorted(set(a) | set(b)) for d in _differences(a.get(k), b.get(k), f"{prefix}{k}.")]
    return [] if a == b else [prefix.rstrip(".")]


def kept_pairings(out: Path, settings: dict[str, Any], log=None) -> dict[tuple[str, str, str, str], dict[str, Any]]:
    """The records of `out`/crossplay.json played with `settings`, by (ants run, digest, bugs run, digest);
    none when the file is missing, unreadable or played otherwise (said, with the settings that differ)."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    path = Path(out) / "crossplay.json"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as err:
        log(f"eama.crossplay: {path} is unreadable ({err}); every pairing is played")
        return {}
    if not isinstance(doc, dict) or doc.get("settings") != settings:
        old = doc.get("settings") if isinstance(doc, dict) else None
        shown = ", ".join(_differences(old, settings)[:6]) if isinstance(old, dict) else "none recorded"
        log(f"eama.crossplay: {path} was played with other settings ({shown}); every pairing is played")
        return {}
    kept = {}
    for r in doc.get("pairings", []):
        if isinstance(r, dict) and r.get("ants_digest") and r.get("bugs_digest"):
            kept[_pairing_key(r["ants_run"], r["ants_digest"], r["bugs_run"], r["bugs_digest"])] = r
    return kept


def crossplay(paths: list[str | Path], out: str | Path = "reports/crossplay", episodes: int = 32,
              envs_per_pairing: int = 8, max_worlds: int = 2048, seed: int = 0, sampled: bool = False,
              scenario: str | None = None, formation: bool = False, n_boot: int = 200, progress: bool = True,
              fresh: bool = False, log=None) -> dict[str, Any]:
    """Cross-play of the runs under `paths` into `out`, playing only the pairings `out` does not hold
    yet (unless `fresh`); crossplay.json is rewritten after every batch, so a killed call loses only
    the batch it was in. `out` then describes exactly the runs given: pairings of other runs it held
    are dropped."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    runs = collect_runs(paths, log)
    ants, bugs, scen, arena = load_policies(runs, scenario)
    settings = play_settings(scen, arena, episodes, envs_per_pairing, seed, not sampled, formation)
    kept = {} if fresh else kept_pairings(Path(out), settings, log)
    everything = [(i, j) for i in range(len(ants)) for j in range(len(bugs))]
    done: dict[tuple[int, int], dict[str, Any]] = {}
    for i, j in everything:
        r = kept.get(_pairing_key(ants[i].run_name, ants[i].digest, bugs[j].run_name, bugs[j].digest))
        if r is not None:  # its labels as this code gives them
            done[i, j] = {**r, "ants_config": ants[i].config, "bugs_config": bugs[j].config,
                          "co_trained": ants[i].run == bugs[j].run}
    todo = [ij for ij in everything if ij not in done]
    if len(kept) > len(done):
        log(f"eama.crossplay: {len(kept) - len(done)} pairing(s) in {Path(out) / 'crossplay.json'} are of policies not "
            "given now (other runs, or runs trained again): dropped, as --out describes exactly the runs given")
    if done:
        log(f"eama.crossplay: {len(done)} of {len(everything)} pairings kept from {Path(out) / 'crossplay.json'} "
            "(same policies and settings; --fresh plays them again)")

    def save(chunk: list[tuple[int, int]], records: list[dict[str, Any]]) -> None:
        done.update(zip(chunk, records))
        write_document(Path(out), scen, not sampled, settings, [done[ij] for ij in everything if ij in done],
                       complete=False)

    play_pairings(ants, bugs, scen, arena, episodes, envs_per_pairing, max_worlds, seed, deterministic=not sampled,
                  formation=formation, progress=progress, pairings=todo, on_batch=save)
    records = [done[ij] for ij in everything]
    files = write_outputs(records, ants, bugs, scen, Path(out), deterministic=not sampled, n_boot=n_boot, seed=seed,
                          settings=settings)
    return {"scenario": scen, "records": records, "files": {k: str(v) for k, v in files.items()},
            "ants": [p.run_name for p in ants], "bugs": [p.run_name for p in bugs], "played": len(todo),
            "kept": len(everything) - len(todo)}
