"""`python -m eama.train [overrides]`: Hydra entry point (eama/conf/config.yaml); see docs/training.md.

    python -m eama.train                                 # laptop two-stage curriculum, 2v1, MAT vs MAT
    python -m eama.train scenario=3a2b arch=mat          # another scenario
    python -m eama.train arch=mat teams.bugs.arch=mlp    # per-team architecture
    python -m eama.train -m scenario=2a1b,3a1b arch=mat,mlp seed=0,1   # multirun sweep
"""
from __future__ import annotations

import sys

import hydra
from omegaconf import DictConfig

from eama.checkpoint import CheckpointError
from eama.config import ConfigError, store_hydra_model_defaults, to_config

store_hydra_model_defaults()  # the node `team_models` of eama/conf/config.yaml's defaults: every arch's options


@hydra.main(config_path="conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    from hydra.core.hydra_config import HydraConfig

    from eama.experiment import Experiment, RunDirError, TrainingError, check_resume_overrides
    from eama.study import StudyError, prepare_run, run_prepared

    errors = (ConfigError, CheckpointError, RunDirError, StudyError)
    try:
        check_resume_overrides(list(HydraConfig.get().overrides.task))
        config = to_config(cfg)
        # +study=...: the run lives in the study's pool and is skipped, resumed or started (eama/study.py)
        plan = prepare_run(config) if config.study.name else None
        exp = Experiment(config) if plan is None else None
    except errors as err:
        sys.exit(f"eama.train: {err}")
    except ValueError as err:  # a model or env setting the config checks could not see
        sys.exit(f"eama.train: invalid setting: {err}")
    try:
        summary = run_prepared(plan) if plan is not None else exp.run()
    except errors + (TrainingError,) as err:  # stopped cleanly; the last good checkpoint stays
        sys.exit(f"eama.train: {err}")
    if summary.get("skipped"):
        print(f"\nrun folder : {summary['run_dir']} (skipped: {summary['skipped']})")
        last = summary["phases"][-1].get("eval", {}) if summary.get("phases") else {}
        return float(last.get("eval/ants_win_rate", float("nan")))
    print(f"\nrun folder : {summary['run_dir']}")
    print(f"curves     : {summary.get('curves')}")
    print(f"metrics    : {summary['metrics']}")
    print(f"checkpoint : {summary['checkpoint']}")
    video = summary.get("video") or {}
    print(f"video      : {video.get('video') or '(none: rendering unavailable or eval.video=false)'}")
    print(f"snapshots  : {video.get('strip') or '(none)'}")
    for ph in summary["phases"]:
        ev = ph.get("eval", {})
        if ev:
            def f(key):  # a rate is absent (ci95 null) when no episode was counted
                v = ev.get(key)
                return "n/a" if v is None else f"{v:.2f}"
            lo, hi = (f"{v:.2f}" if v is not None else "n/a" for v in (ev.get("eval/ants_win_ci95") or [None, None]))
            print(f"eval after {ph['name']}: ants win {f('eval/ants_win_rate')} (95% CI {lo}-{hi}), "
                  f"bugs win {f('eval/bugs_win_rate')}, draw {f('eval/draw_rate')} over {ev.get('eval/episodes')} episodes")
    # Multirun sweepers (e.g. Optuna) can optimise the returned value: the final ants win rate.
    last = summary["phases"][-1].get("eval", {}) if summary["phases"] else {}
    rate = last.get("eval/ants_win_rate")
    return float("nan") if rate is None else float(rate)


if __name__ == "__main__":
    main()
