"""One `python -m eama.train` job, from its composed Hydra config to the lines that report it.

A plain run trains an Experiment in Hydra's output folder (or `run_dir=` / `resume=`); a study run
(`+study=...`) lives in the study's pool, which decides whether it is skipped, resumed or started
(eama/studies/sweep.py). The command (eama/train.py) adds only Hydra, exit codes and printing."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from eama.schema.config import ConfigError, to_config
from eama.storage.checkpoint import CheckpointError
from eama.storage.locks import RunDirError
from eama.storage.run_folder import check_resume_overrides
from eama.studies.folders import StudyError
from eama.studies.sweep import StudyRun, prepare_run, run_prepared
from eama.training.experiment import Experiment, TrainingError

SETUP_ERRORS = (ConfigError, CheckpointError, RunDirError, StudyError)  # bad input: nothing has run
RUN_ERRORS = SETUP_ERRORS + (TrainingError,)  # a run stopped cleanly; its last good checkpoint stays


@dataclass
class Job:
    """A study run's plan, or a plain run's Experiment (exactly one of them)."""
    plan: StudyRun | None = None
    experiment: Experiment | None = None

    @classmethod
    def prepare(cls, cfg: Any, overrides: list[str], output_dir: str) -> Job:
        """The job of a composed config and the command line's `overrides`; Hydra's `output_dir` is
        the run folder unless the config names one. Raises one of SETUP_ERRORS, or ValueError for a
        model or env setting the config checks could not see."""
        check_resume_overrides(list(overrides))
        config = to_config(cfg)
        if not (config.study.name or config.resume or config.run_dir):
            config.run_dir = output_dir
        if config.study.name:
            return cls(plan=prepare_run(config))
        return cls(experiment=Experiment(config))

    @property
    def run_dir(self):
        return self.plan.run_dir if self.plan is not None else self.experiment.run_dir

    def run(self) -> dict[str, Any]:
        """Train (or skip, for a finished study run); the run's summary."""
        return run_prepared(self.plan) if self.plan is not None else self.experiment.run()


def _rate(ev: dict, key: str) -> str:  # a rate is absent (ci95 null) when no episode was counted
    v = ev.get(key)
    return "n/a" if v is None else f"{v:.2f}"


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """What the command prints after a run: the run folder and, for a completed run, its files and
    each phase's evaluation (a stopped or skipped run: the one line that says so)."""
    if summary.get("stopped"):
        return ["", f"run folder : {summary['run_dir']} (stopped at epoch {summary['counters']['epoch']}: "
                    f"{summary['stopped']}; last.pt written)"]
    if summary.get("skipped"):
        return ["", f"run folder : {summary['run_dir']} (skipped: {summary['skipped']})"]
    video = summary.get("video") or {}
    lines = ["", f"run folder : {summary['run_dir']}", f"curves     : {summary.get('curves')}",
             f"metrics    : {summary['metrics']}", f"checkpoint : {summary['checkpoint']}",
             f"video      : {video.get('video') or '(none: rendering unavailable or eval.video=false)'}",
             f"snapshots  : {video.get('strip') or '(none)'}"]
    for ph in summary["phases"]:
        ev = ph.get("eval", {})
        if ev:
            lo, hi = (f"{v:.2f}" if v is not None else "n/a" for v in (ev.get("eval/ants_win_ci95") or [None, None]))
            lines.append(f"eval after {ph['name']}: ants win {_rate(ev, 'eval/ants_win_rate')} (95% CI {lo}-{hi}), "
                         f"bugs win {_rate(ev, 'eval/bugs_win_rate')}, draw {_rate(ev, 'eval/draw_rate')} "
                         f"over {ev.get('eval/episodes')} episodes")
    return lines


def objective(summary: dict[str, Any]) -> float:
    """The value multirun sweepers (e.g. Optuna) optimise: the last phase's ants win rate (NaN for a
    stopped run, or when no episode was counted)."""
    if summary.get("stopped"):
        return float("nan")
    last = summary["phases"][-1].get("eval", {}) if summary.get("phases") else {}
    rate = last.get("eval/ants_win_rate")
    return float("nan") if rate is None else float(rate)
