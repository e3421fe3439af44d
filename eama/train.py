"""`python -m eama.train [overrides]`: Hydra entry point (conf/config.yaml); see docs/training.md.

The one rule for outputs: a run's folder is Hydra's output directory (`hydra.run.dir`, or
`hydra.sweep.dir/hydra.sweep.subdir` for a multirun job), and both default to eama's run name
(`runs/<experiment>-<scenario>-<arch>-s<seed>-<time>`, a multirun's jobs under
`runs/multirun/<time>/`); `run_dir=` and `resume=` name it directly. Study runs live in their pool
(`<study.root>/runs/...`, eama/studies/sweep.py) and Hydra's folder keeps only the job's bookkeeping.

    python -m eama.train                                 # laptop two-stage curriculum, 2v1, MAT vs MAT
    python -m eama.train scenario=3a2b arch=mat          # another scenario
    python -m eama.train arch=mat teams.bugs.arch=mlp    # per-team architecture
    python -m eama.train -m scenario=2a1b,3a1b arch=mat,mlp seed=0,1   # multirun sweep
    python -m eama.train plugins=[my_pkg.my_arch] teams.ants.arch=my_arch   # outside code, registered first
"""
from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from eama.schema.config import ConfigError, store_hydra_model_defaults, to_config
from eama.storage.checkpoint import CheckpointError
from eama.utils.plugins import PluginError, load_plugins, plugins_from_argv

store_hydra_model_defaults()  # the node `team_models` of conf/config.yaml's defaults: every arch's options

_STARTED = time.time()  # before Hydra creates the output folder (see _remove_empty_output)
_STAMP = time.strftime("%Y%m%d-%H%M%S", time.localtime(_STARTED))  # one per process: resolved names never tick


def output_dir(kind: str, *, _root_) -> str:
    """The `${eama_output:run|job}` resolver of conf/config.yaml: the run folder a run will use, as
    Hydra's output directory ('run': hydra.run.dir; 'job': a multirun job's hydra.sweep.subdir,
    after the job number: `<num>-<experiment>-<scenario>-<arch>-s<seed>`)."""
    from eama.storage.run_folder import run_name

    plain = {k: v for k, v in OmegaConf.to_container(_root_, resolve=False).items() if k != "hydra"}
    try:
        cfg = to_config(OmegaConf.create(plain))
    except Exception:  # reported by main() with its one-line error; Hydra needs some folder meanwhile
        return "." if kind == "run" else "invalid"
    if cfg.study.name:  # the run lives in the study's pool; this folder is the job's bookkeeping
        from eama.studies.sweep import run_name as study_run_name

        return "." if kind == "run" else study_run_name(cfg)
    if cfg.resume:
        from eama.storage.checkpoint import resolve_checkpoint_path
        from eama.storage.run_folder import resume_run_dir

        if kind != "run":
            return "resume"
        try:
            return str(resume_run_dir(resolve_checkpoint_path(cfg.resume)))
        except CheckpointError:  # reported by main(); Hydra needs some folder meanwhile
            return "."
    if cfg.run_dir:
        return cfg.run_dir if kind == "run" else Path(cfg.run_dir).name
    return str(Path(cfg.runs_root) / run_name(cfg, _STAMP)) if kind == "run" else run_name(cfg, stamp=False)


OmegaConf.register_new_resolver("eama_output", output_dir, replace=True)


def _remove_empty_output(path: str) -> None:
    """A run stopped by bad input leaves nothing behind: remove the empty folders Hydra made for it."""
    p = Path(path).resolve()
    stop = Path.cwd().resolve()
    while p != stop and p.is_dir() and not any(p.iterdir()) and p.stat().st_ctime >= _STARTED - 1:
        p.rmdir()
        p = p.parent


@hydra.main(config_path="pkg://eama.conf", config_name="config", version_base="1.3")
def main(cfg: DictConfig) -> float:
    from hydra.core.hydra_config import HydraConfig

    from eama.storage.locks import RunDirError
    from eama.storage.run_folder import check_resume_overrides
    from eama.studies.sweep import StudyError, prepare_run, run_prepared
    from eama.training.experiment import Experiment, TrainingError

    errors = (ConfigError, CheckpointError, RunDirError, StudyError)
    out = HydraConfig.get().runtime.output_dir
    try:
        check_resume_overrides(list(HydraConfig.get().overrides.task))
        config = to_config(cfg)
        if not (config.study.name or config.resume or config.run_dir):
            config.run_dir = out  # Hydra's output directory is the run folder
        # +study=...: the run lives in the study's pool and is skipped, resumed or started (eama/studies/sweep.py)
        plan = prepare_run(config) if config.study.name else None
        exp = Experiment(config) if plan is None else None
    except errors as err:
        _remove_empty_output(out)
        sys.exit(f"eama.train: {err}")
    except ValueError as err:  # a model or env setting the config checks could not see
        _remove_empty_output(out)
        sys.exit(f"eama.train: invalid setting: {err}")
    try:
        summary = run_prepared(plan) if plan is not None else exp.run()
    except errors + (TrainingError,) as err:  # stopped cleanly; the last good checkpoint stays
        sys.exit(f"eama.train: {err}")
    except KeyboardInterrupt:  # a second Ctrl-C: at once, without the epoch; the last checkpoint stays
        where = plan.run_dir if plan is not None else exp.run_dir
        print(f"eama.train: interrupted at once; resume={where} continues from its last checkpoint", file=sys.stderr)
        sys.exit(128 + 2)
    from eama.utils import signals

    if summary.get("stopped"):
        print(f"\nrun folder : {summary['run_dir']} (stopped at epoch {summary['counters']['epoch']}: "
              f"{summary['stopped']}; last.pt written)")
    if signals.received() is not None:  # SIGTERM / SIGUSR1 / Ctrl-C: this command ends here, a sweep too
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # stopped already: a second Ctrl-C has nothing left to stop
        sys.exit(signals.exit_code(signals.received()))
    if summary.get("stopped"):
        return float("nan")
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
    try:  # before Hydra composes: the options blocks of their archs are in the tree the arguments override
        load_plugins(plugins_from_argv(sys.argv[1:]))
    except PluginError as err:
        sys.exit(f"eama.train: {err}")
    store_hydra_model_defaults()
    try:
        main()
    except KeyboardInterrupt:  # Ctrl-C before the run's own handler is in place (composing, building)
        print("eama.train: interrupted", file=sys.stderr)
        sys.exit(128 + 2)
