"""The numbers behind `python -m eama.report`: study runs loaded from their folders and the statistics over seeds.

`load_run` reads one finished run (config.json, metrics.csv, summary.json, provenance) into a `RunData`:
the ants' stage-1 reward over the stage-1 epochs (the probe of eama/evaluation/probes.py) and their training win
rate over the stage-2 epochs, the last deterministic evaluation and formation metrics, frames and
compute. `load_study` gathers a study folder's conditions (eama/studies/sweep.py); `mean_ci`, `diff_ci`,
`smooth` and `aggregate` give means over seeds with 95% Student-t intervals. Figures, claims and the
markdown report: eama/report.py.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

STAGE1 = "collection/ants/probe/stage1_episode_reward"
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


# ------------------------------------------------------------------ statistics
def t_cdf(x: float, df: float) -> float:
    """Student's t CDF at x >= 0 for real df > 0: 1/2 plus the density integrated over [0, x] (Simpson, 2000
    intervals; the density is smooth there, so this is accurate to ~1e-9 for the quantiles used here)."""
    k = np.arange(2001)
    t = x * k / 2000
    logc = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    f = np.exp(logc - (df + 1) / 2 * np.log1p(t * t / df))
    w = np.where((k == 0) | (k == 2000), 1.0, np.where(k % 2 == 1, 4.0, 2.0))
    return 0.5 + float((w * f).sum()) * (x / 2000) / 3


def t975(df: float) -> float:
    """The 0.975 quantile of Student's t for real df > 0 (Welch-Satterthwaite df are not integers): t_cdf
    inverted by bisection. NaN for df < 1 or NaN df (fewer than two seeds)."""
    if not df >= 1:
        return float("nan")
    df = min(df, 1e6)  # beyond, t is the normal's 1.95996 to 1e-6 (and lgamma would lose precision)
    lo, hi = 1.959, 12.71  # the quantile for df = inf and df = 1 bracket every df >= 1
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if t_cdf(mid, df) < 0.975 else (lo, mid)
    return 0.5 * (lo + hi)


def _finite(values) -> np.ndarray:
    return np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=np.float64)


def within(lo, hi, bounds: tuple[float, float] | None):
    """An interval (floats, or arrays of them pointwise) cut to the values its quantity can take (`bounds`,
    None: unbounded); NaN stays NaN."""
    if bounds is None:
        return lo, hi
    return np.clip(lo, *bounds), np.clip(hi, *bounds)


def mean_ci(values, bounds: tuple[float, float] | None = None) -> tuple[float, float, float, int]:
    """(mean, lo, hi, n): 95% Student-t interval over seeds, cut to `bounds`; NaN bounds for a single seed."""
    v = _finite(values)
    n = len(v)
    if n == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m = float(v.mean())
    if n == 1:
        return m, float("nan"), float("nan"), 1
    half = t975(n - 1) * float(v.std(ddof=1)) / math.sqrt(n)
    return (m, *within(m - half, m + half, bounds), n)


def welch_df(va: float, na: int, vb: float, nb: int) -> float:
    """Welch-Satterthwaite degrees of freedom of a difference of two means (sample variances va, vb)."""
    qa, qb = va / na, vb / nb
    if qa + qb == 0:
        return float("inf")
    return (qa + qb) ** 2 / (qa * qa / (na - 1) + qb * qb / (nb - 1))


def diff_ci(a, b, bounds: tuple[float, float] | None = None) -> tuple[float, float, float, int]:
    """Difference of two independent means, 95% Welch interval (Welch-Satterthwaite df) cut to `bounds`;
    n = min(n_a, n_b)."""
    a, b = _finite(a), _finite(b)
    na, nb = len(a), len(b)
    if na == 0 or nb == 0:
        return float("nan"), float("nan"), float("nan"), 0
    m = float(a.mean() - b.mean())
    if na < 2 or nb < 2:
        return m, float("nan"), float("nan"), min(na, nb)
    va, vb = float(a.var(ddof=1)), float(b.var(ddof=1))
    se = math.sqrt(va / na + vb / nb)
    half = 0.0 if se == 0 else t975(welch_df(va, na, vb, nb)) * se
    return (m, *within(m - half, m + half, bounds), min(na, nb))


def smooth(ys: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what exists so far)."""
    if window <= 1 or len(ys) == 0:
        return ys
    c = np.cumsum(np.insert(ys, 0, 0.0))
    idx = np.arange(1, len(ys) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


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
        if which == "stage1":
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


def load_run(run: Path) -> RunData:
    from eama.schema.config import from_dict
    from eama.storage.metrics_log import read_metrics
    from eama.storage.provenance import read_provenance

    run = Path(run)
    from eama.storage.metrics_log import metrics_path

    for f in ("config.json", metrics_path(run).name, "summary.json"):
        if not (run / f).is_file():
            raise ReportError(f"run {str(run)!r} has no {f}")
    try:  # a hand-edited or conflicted file, a config key this code does not know
        cfg_d = json.loads((run / "config.json").read_text())
        cfg = from_dict(cfg_d)
        m = read_metrics(run)
        sessions = read_provenance(run).get("sessions") or []
    except ValueError as err:
        raise ReportError(f"run {str(run)!r}: {err}") from None
    E = cfg.train.epochs
    n1 = max(1, int(round(E * cfg.curriculum.stage1_fraction)))
    s1 = _series(m, STAGE1, 1, n1)
    if not len(s1[0]):
        ants_on_stage1 = cfg.teams.ants.curriculum and cfg.curriculum.name == "two_stage"
        if ants_on_stage1:
            s1 = _series(read_metrics(run, "stage1"), STAGE1_FALLBACK, 1, n1)
        if not len(s1[0]):
            finished = [v for e, v in m.get("collection/episodes_finished", []) if e <= n1]
            why = ("no episode finished in any of them (collection/episodes_finished is 0 throughout): "
                   "give stage 1 more epochs or shorter episodes" if finished and not any(finished)
                   else "runs from before eama/evaluation/probes.py lack it: rerun them")
            raise ReportError(f"run {str(run)!r} has no {STAGE1} in epochs 1-{n1} of its metrics.csv"
                              + ("" if ants_on_stage1 else f" (nor, off the curriculum, a stage-1 {STAGE1_FALLBACK})")
                              + f"; {why}")
    e2, w2 = _series(m, WIN, n1 + 1, E) if E > n1 else _series(m, WIN, 1, E)
    if not len(e2):
        raise ReportError(f"run {str(run)!r} has no {WIN} in epochs {n1 + 1}-{E} of its metrics.csv")
    s2 = (e2 - n1 if E > n1 else e2, w2)
    summary = json.loads((run / "summary.json").read_text())
    counters = summary.get("counters") or {}
    data = RunData(path=run, name=run.name, seed=cfg.seed, config=cfg_d, stage1_epochs=n1, epochs=E, stage1=s1,
                   stage2=s2, frames=int(counters.get("frames", 0)), wall_s=float(counters.get("wall_time_s", 0.0)),
                   code=summary.get("code") or {})
    if sessions and all(s.get("cores") for s in sessions):  # one of unknown cores: CPU-hours unknown, not
        data.cores = int(sessions[-1]["cores"])               # its epochs priced at another session's cores
    cpu = dict(m.get("time/cpu_s", []))  # measured in every trained epoch (one collector process): used as is
    if cpu and set(cpu) == {e for e, _ in m.get("time/collect_s", [])}:
        data.cpu_s, data.cpu_measured = float(sum(cpu.values())), True
    elif len({s.get("cores") for s in sessions}) > 1:  # resumed on other hardware: price each session's epochs
        data.cpu_s = session_cpu_seconds(sessions, m)
    ev = m.get("eval/ants_win_rate", [])
    if ev:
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
    return data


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
