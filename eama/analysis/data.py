"""The numbers behind `python -m eama.report`: study runs loaded from their folders and the statistics over seeds.

`load_run` reads one finished run (config.json, metrics.csv, summary.json, provenance) into a `RunData`:
the ants' stage-1 reward over the stage-1 epochs (the probe of eama/evaluation/probes.py) and their training win
rate over the stage-2 epochs, the last deterministic evaluation and formation metrics, frames and
compute. `load_study` gathers a study folder's conditions (eama/studies/sweep.py); `aggregate` gives the
curves' means over seeds with 95% Student-t intervals (the statistics: eama/analysis/stats.py). CPU-hours
come in two kinds, never added without saying so (`cpu_text`): measured (the process CPU time every epoch
logs, time/cpu_s) and an upper bound (training wall time x the cores the job had, for runs from before
the measurement). Figures, claims and the markdown report: eama/analysis/report.py.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eama.analysis.stats import diff_ci, mean_ci, smooth, t975, t_cdf, welch_df, within  # noqa: F401 (re-exported)

STAGE1 = "collection/ants/probe/stage1_episode_reward"
# the same episodes in the public code's accounting (docs/environment.md row 28), logged by later runs
STAGE1_PUBLIC = "collection/ants/probe/stage1_episode_reward_public"
STAGE1_FALLBACK = "collection/ants/episode_reward"  # equal to the probe while the ants are paid the stage-1 reward
WIN = "collection/ants_win_rate"
WINDOW = 0.1  # share of a window's epochs averaged for "first" / "final" values
RATE_RANGE = (0.0, 1.0)  # what a rate can take: its interval is cut to it (a t-interval over 2 seeds can pass 1)
RATE_DIFF_RANGE = (-1.0, 1.0)  # what a difference of two rates can take


class ReportError(ValueError):
    """A study folder or run cannot be reported (no runs, missing metrics, ...)."""


class NoRunsYet(ReportError):
    """A study folder none of whose runs has finished (a campaign in progress). `in_flight`: its started runs as
    (study, scenario, condition label, run folder)."""

    def __init__(self, message: str, in_flight: list[tuple[str, str, str, Path]] | None = None):
        super().__init__(message)
        self.in_flight = list(in_flight or [])


# ------------------------------------------------------------------ one run
@dataclass
class RunData:
    path: Path
    name: str
    seed: int
    config: dict
    stage1_epochs: int
    epochs: int
    stage1: tuple[np.ndarray, np.ndarray]  # (epoch, ants stage-1 reward per agent and episode)
    stage2: tuple[np.ndarray, np.ndarray]  # (epoch - stage1_epochs, ants training win rate)
    # (epoch, the same stage-1 episodes in the public code's accounting): empty for runs that did not log it
    stage1_public: tuple[np.ndarray, np.ndarray] = (np.zeros(0, dtype=np.int64), np.zeros(0))
    eval_wins: int | None = None
    eval_episodes: int | None = None
    formation: dict[str, float] = field(default_factory=dict)
    frames: int = 0
    wall_s: float = 0.0
    cores: int | None = None
    cpu_s: float | None = None  # CPU-seconds: measured (time/cpu_s), else each session's epochs at its cores
    cpu_measured: bool = False  # cpu_s is the process CPU time logged per epoch, not wall time x cores
    code: dict = field(default_factory=dict)

    def span(self, which: str) -> int:
        """Epochs in the window: stage1 covers epochs 1..stage1_epochs, stage2 the rest (numbered from 1)."""
        if which in ("stage1", "stage1_public"):
            return self.stage1_epochs
        return self.epochs - self.stage1_epochs if self.epochs > self.stage1_epochs else self.epochs

    def _window(self, which: str, at_end: bool) -> float:
        """Mean over the first / last WINDOW of the window's epochs (by epoch number, so that sparse or
        uneven logging weighs the same epochs); the nearest logged point if none lies in it."""
        xs, ys = getattr(self, which)
        if not len(ys):
            return float("nan")
        n = self.span(which)
        w = max(1, int(round(WINDOW * n)))
        sel = xs > n - w if at_end else xs <= w
        return float(np.mean(ys[sel])) if sel.any() else float(ys[-1] if at_end else ys[0])

    def first(self, which: str) -> float:
        return self._window(which, at_end=False)

    def final(self, which: str) -> float:
        return self._window(which, at_end=True)

    def peak(self, which: str) -> float:
        """Highest mean over any WINDOW of consecutive epochs of the window: "stays below x throughout"
        asks that this be below x (a single noisy epoch does not count as the curve rising). A window
        holding fewer than half its epochs' worth of logged points (sparse logging) is extended back
        to that many points, so that it never rests on one point."""
        xs, ys = getattr(self, which)
        if not len(ys):
            return float("nan")
        w = max(1, int(round(WINDOW * self.span(which))))
        need = min(len(ys), (w + 1) // 2)
        means = []
        for i, e in enumerate(xs.tolist()):
            if e < w or i + 1 < need:
                continue
            lo = min(int(np.searchsorted(xs, e - w, side="right")), i + 1 - need)
            means.append(float(ys[lo:i + 1].mean()))
        return max(means) if means else float(ys.mean())

    @property
    def cpu_hours(self) -> float | None:
        if self.cpu_s is not None:
            return self.cpu_s / 3600.0
        return None if self.cores is None else self.wall_s * self.cores / 3600.0


def session_cpu_seconds(sessions: list[dict], metrics: dict) -> float | None:
    """Training CPU-seconds of a run trained over several (re)starts: each epoch's time/collect_s +
    time/train_s (they sum to counters.wall_time_s) times the cores of the session that trained it
    (epochs start_epoch + 1 .. the next session's start_epoch). None without cores or epoch times."""
    cores = [int(s.get("cores") or 0) for s in sessions]
    if not sessions or not all(cores):
        return None
    times: dict[int, float] = {}
    for name in ("time/collect_s", "time/train_s"):
        last = dict(metrics.get(name, []))  # one value per epoch (a repeated epoch: its latest row)
        for e, v in last.items():
            times[e] = times.get(e, 0.0) + v
    if not times:
        return None
    starts = [int(s.get("start_epoch") or 0) for s in sessions]
    total = 0.0
    for e, t in times.items():
        k = max((i for i, s0 in enumerate(starts) if s0 < e), default=0)
        total += t * cores[k]
    return total


def _series(metrics: dict, name: str, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
    pts = sorted((e, v) for e, v in metrics.get(name, []) if lo <= e <= hi and not math.isnan(v))
    return (np.array([e for e, _ in pts], dtype=np.int64), np.array([v for _, v in pts], dtype=np.float64))


def _read_run(run: Path) -> tuple[dict, object, dict, list[dict]]:
    """(config dict, Config, metrics, provenance sessions) of a finished run folder; ReportError naming
    the file that is missing or unreadable."""
    from eama.schema.config import from_dict
    from eama.storage.metrics_log import metrics_path, read_metrics
    from eama.storage.provenance import read_provenance

    for f in ("config.json", metrics_path(run).name, "summary.json"):
        if not (run / f).is_file():
            hint = (" (a campaign folder whose metrics left the tree: its README.md says how git history brings "
                    "them back)") if f.startswith("metrics") else ""
            raise ReportError(f"run {str(run)!r} has no {f}{hint}")
    try:  # a hand-edited or conflicted file, a config key this code does not know
        cfg_d = json.loads((run / "config.json").read_text())
        return cfg_d, from_dict(cfg_d, "its config.json"), read_metrics(run), read_provenance(run).get("sessions") or []
    except ValueError as err:
        raise ReportError(f"run {str(run)!r}: {err}") from None


def _stage1_series(run: Path, cfg, m: dict, n1: int) -> tuple[np.ndarray, np.ndarray]:
    """The ants' stage-1 reward over epochs 1..n1: the probe, else (curriculum ants, from before the probe)
    their stage-1 episode reward; ReportError saying why neither is there."""
    from eama.storage.metrics_log import read_metrics

    s1 = _series(m, STAGE1, 1, n1)
    if len(s1[0]):
        return s1
    ants_on_stage1 = cfg.teams.ants.curriculum and cfg.curriculum.name == "two_stage"
    if ants_on_stage1:
        s1 = _series(read_metrics(run, "stage1"), STAGE1_FALLBACK, 1, n1)
        if len(s1[0]):
            return s1
    finished = [v for e, v in m.get("collection/episodes_finished", []) if e <= n1]
    why = ("no episode finished in any of them (collection/episodes_finished is 0 throughout): "
           "give stage 1 more epochs or shorter episodes" if finished and not any(finished)
           else "runs from before eama/evaluation/probes.py lack it: rerun them")
    raise ReportError(f"run {str(run)!r} has no {STAGE1} in epochs 1-{n1} of its metrics.csv"
                      + ("" if ants_on_stage1 else f" (nor, off the curriculum, a stage-1 {STAGE1_FALLBACK})")
                      + f"; {why}")


def _set_compute(data: RunData, m: dict, sessions: list[dict]) -> None:
    """Cores and CPU-seconds: measured where every trained epoch logged time/cpu_s, else each session's
    epochs at its cores when they differ, else (the cpu_hours property) wall time x the last cores."""
    if sessions and all(s.get("cores") for s in sessions):  # one of unknown cores: CPU-hours unknown, not
        data.cores = int(sessions[-1]["cores"])               # its epochs priced at another session's cores
    cpu = dict(m.get("time/cpu_s", []))  # measured in every trained epoch (one collector process): used as is
    if cpu and set(cpu) == {e for e, _ in m.get("time/collect_s", [])}:
        data.cpu_s, data.cpu_measured = float(sum(cpu.values())), True
    elif len({s.get("cores") for s in sessions}) > 1:  # resumed on other hardware: price each session's epochs
        data.cpu_s = session_cpu_seconds(sessions, m)


def _set_evaluation(data: RunData, m: dict) -> None:
    """The last deterministic evaluation's wins and episodes, and its formation metrics."""
    ev = m.get("eval/ants_win_rate", [])
    if not ev:
        return
    last = max(e for e, _ in ev)
    rate = [v for e, v in ev if e == last][-1]
    n_ep = [v for e, v in m.get("eval/episodes", []) if e == last]
    if n_ep:
        data.eval_episodes = int(n_ep[-1])
        data.eval_wins = int(round(rate * data.eval_episodes))
    for name, pts in m.items():
        if name.startswith("eval/formation/"):
            vals = [v for e, v in pts if e == last]
            if vals:
                data.formation[name.split("/", 2)[2]] = vals[-1]


def load_run(run: Path) -> RunData:
    run = Path(run)
    cfg_d, cfg, m, sessions = _read_run(run)
    E = cfg.train.epochs
    n1 = max(1, int(round(E * cfg.curriculum.stage1_fraction)))
    s1 = _stage1_series(run, cfg, m, n1)
    e2, w2 = _series(m, WIN, n1 + 1, E) if E > n1 else _series(m, WIN, 1, E)
    if not len(e2):
        raise ReportError(f"run {str(run)!r} has no {WIN} in epochs {n1 + 1}-{E} of its metrics.csv")
    summary = json.loads((run / "summary.json").read_text())
    counters = summary.get("counters") or {}
    data = RunData(path=run, name=run.name, seed=cfg.seed, config=cfg_d, stage1_epochs=n1, epochs=E, stage1=s1,
                   stage2=(e2 - n1 if E > n1 else e2, w2), stage1_public=_series(m, STAGE1_PUBLIC, 1, n1),
                   frames=int(counters.get("frames", 0)),
                   wall_s=float(counters.get("wall_time_s", 0.0)), code=summary.get("code") or {})
    _set_compute(data, m, sessions)
    _set_evaluation(data, m)
    return data


def cpu_parts(runs: list[RunData]) -> dict[str, float | int]:
    """CPU-hours of `runs` by kind: "measured" (process CPU time), "bound" (wall time x cores: an upper
    bound), and "unknown" (how many runs of unknown cores, counted in neither)."""
    measured = [r.cpu_hours for r in runs if r.cpu_measured]
    bound = [r.cpu_hours for r in runs if not r.cpu_measured and r.cpu_hours is not None]
    return {"measured": sum(measured), "bound": sum(bound), "n_measured": len(measured), "n_bound": len(bound),
            "unknown": sum(r.cpu_hours is None for r in runs)}


def _hours(h: float) -> str:
    return f"{h:.2f}" if h >= 0.01 else f"{h * 3600:.0f} CPU-s"


def cpu_text(runs: list[RunData]) -> str:
    """CPU-hours of `runs` labelled by kind, the one wording of every table: "1.23 measured", "<= 2.34
    (wall x cores)", both joined by " + " when the runs mix them, "?" with a run of unknown cores."""
    if not runs:
        return "-"
    p = cpu_parts(runs)
    if p["unknown"]:
        return "?"
    parts = ([f"{_hours(p['measured'])} measured"] if p["n_measured"] else []) + (
        [f"<= {_hours(p['bound'])} (wall x cores)"] if p["n_bound"] else [])
    return " + ".join(parts)


# ------------------------------------------------------------------ studies
@dataclass
class Condition:
    matchup: str
    label: str
    runs: list[RunData]
    unfinished: list[Path]


@dataclass
class Study:
    name: str
    title: str
    opponent: str
    scenario: str
    experiment: str
    folder: Path
    conditions: list[Condition]

    def by_label(self, label: str) -> Condition | None:
        return next((c for c in self.conditions if c.label == label), None)


def load_study(folder: Path) -> Study:
    from eama.studies.sweep import is_finished, read_study, study_runs

    doc = read_study(folder)
    runs = study_runs(folder)
    if not any(runs.values()):
        raise NoRunsYet(f"study folder {str(folder)!r} has no runs yet (none of {sorted(doc['conditions'])} in its "
                          f"pool {doc['pool']})")
    if not any(is_finished(r) for rs in runs.values() for r in rs):  # all started, none done: in flight
        raise NoRunsYet(f"study folder {str(folder)!r} has no finished run (summary.json) yet",
                        in_flight=[(doc["study"], doc["scenario"], label, r)
                                   for matchup, label in doc["conditions"].items() for r in runs[matchup]])
    conds = []
    for matchup, label in doc["conditions"].items():
        done = [r for r in runs[matchup] if is_finished(r)]
        conds.append(Condition(matchup, label, [load_run(r) for r in done],
                               [r for r in runs[matchup] if not is_finished(r)]))
    return Study(doc["study"], doc.get("title") or doc["study"], doc.get("opponent", ""), doc["scenario"],
                 doc.get("experiment", "?"), Path(folder), conds)


def aggregate(runs: list[RunData], which: str, window: int,
              bounds: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, lo, hi) over seeds on the epochs every seed logged (each seed smoothed first); the band is
    cut to `bounds`."""
    if not runs:
        return (np.array([]),) * 4
    common = set(getattr(runs[0], which)[0].tolist())
    for r in runs[1:]:
        common &= set(getattr(r, which)[0].tolist())
    x = np.array(sorted(common))
    ys = []
    for r in runs:
        xs, vs = getattr(r, which)
        sm = smooth(vs, window)
        pos = {e: k for k, e in enumerate(xs.tolist())}
        ys.append([sm[pos[e]] for e in x])
    Y = np.asarray(ys)
    mean = Y.mean(0) if len(x) else np.array([])
    if len(runs) > 1 and len(x):
        half = t975(len(runs) - 1) * Y.std(0, ddof=1) / math.sqrt(len(runs))
        return (x, mean, *within(mean - half, mean + half, bounds))
    return x, mean, np.full_like(mean, np.nan), np.full_like(mean, np.nan)
