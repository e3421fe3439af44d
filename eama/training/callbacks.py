"""Callbacks: add behaviour to a training run without editing its loop (BenchMARL-style).

    class StopAtWinRate(Callback):
        def on_batch_end(self, exp, data, metrics):
            if metrics.get("collection/ants_win_rate", 0) > 0.9:
                exp.request_stop("ants win 90%")

    Experiment(cfg, callbacks=[StopAtWinRate()]).run()

Hooks, in the order a run calls them (`exp` is the Experiment; `metrics` dicts may be extended in
place and what a hook adds is logged with the rest):
    on_setup(exp)                          the run folder and loggers are ready, before the first phase
    on_phase_start(exp, phase)             a curriculum phase starts (or resumes) training
    on_batch_collected(exp, data, metrics) a batch [num_envs, horizon] was collected and its episode
                                           statistics computed, before the PPO update
    on_batch_end(exp, data, metrics)       after the update; metrics hold collection/, train/ and time/
    on_evaluation_end(exp, phase, metrics) a deterministic evaluation finished (periodic or phase end)
    on_phase_end(exp, record)              a phase is trained, evaluated and checkpointed
    on_run_end(exp, summary)               summary.json is written
    on_close(exp)                          always, last, also after an error or a requested stop
Callbacks run in list order. A callback that raises stops the run (the last checkpoint stays);
`exp.request_stop(reason)` ends it cleanly after the current epoch, with last.pt written and no
summary.json, so that `resume=` continues it later.
"""
from __future__ import annotations

import json
import sys
from typing import Any

from eama.utils.cli import json_safe


class Callback:
    """Base class: every hook does nothing."""

    def on_setup(self, exp) -> None: ...

    def on_phase_start(self, exp, phase: dict) -> None: ...

    def on_batch_collected(self, exp, data, metrics: dict[str, Any]) -> None: ...

    def on_batch_end(self, exp, data, metrics: dict[str, Any]) -> None: ...

    def on_evaluation_end(self, exp, phase: dict, metrics: dict[str, Any]) -> None: ...

    def on_phase_end(self, exp, record: dict) -> None: ...

    def on_run_end(self, exp, summary: dict) -> None: ...

    def on_close(self, exp) -> None: ...


class Callbacks:
    """A list of callbacks called as one."""

    HOOKS = ("on_setup", "on_phase_start", "on_batch_collected", "on_batch_end", "on_evaluation_end",
             "on_phase_end", "on_run_end", "on_close")

    def __init__(self, callbacks=()) -> None:
        self.items = list(callbacks)
        for cb in self.items:
            if not isinstance(cb, Callback):
                raise TypeError(f"callback {cb!r} is a {type(cb).__name__}, not an eama.training.callbacks.Callback")

    def __getattr__(self, hook: str):
        if hook not in Callbacks.HOOKS:
            raise AttributeError(hook)

        def call(*args, **kwargs) -> None:
            for cb in self.items:
                getattr(cb, hook)(*args, **kwargs)

        return call


class ProgressBar(Callback):
    """tqdm bar over all epochs of the run, with the phase, frame rate, team rewards and win rate."""

    def on_setup(self, exp) -> None:
        from tqdm import tqdm

        cfg = exp.cfg
        self.bar = tqdm(total=exp.total_epochs, initial=exp.counters["epoch"], unit="epoch", dynamic_ncols=True,
                        desc=f"{exp.scenario} {cfg.teams.ants.arch}/{cfg.teams.bugs.arch}", file=sys.stdout)

    def on_batch_end(self, exp, data, metrics) -> None:
        self.bar.update(1)
        self.bar.set_postfix_str(
            f"{exp.phase['name']} fps={metrics['time/frames_per_s']:.0f} "
            f"R_ants={metrics['collection/ants/reward']:.3f} R_bugs={metrics['collection/bugs/reward']:.3f} "
            f"win={metrics.get('collection/ants_win_rate', float('nan')):.2f}")

    def on_close(self, exp) -> None:
        if getattr(self, "bar", None) is not None:
            self.bar.close()
            self.bar = None


class PrintMetrics(Callback):
    """Every `every` epochs, one JSON line of the epoch's float metrics on stdout (logs of batch jobs)."""

    def __init__(self, every: int) -> None:
        self.every = int(every)

    def on_batch_end(self, exp, data, metrics) -> None:
        epoch = exp.counters["epoch"]
        if self.every and epoch % self.every == 0:
            row = {"epoch": epoch, **{k: round(v, 4) for k, v in metrics.items() if isinstance(v, float)}}
            print(json.dumps(json_safe(row), allow_nan=False))  # a rate over no episode is null, not NaN


__all__ = ["Callback", "Callbacks", "PrintMetrics", "ProgressBar"]
