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

from eama.schema.config import store_hydra_model_defaults, to_config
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

    from eama.studies.launch import RUN_ERRORS, SETUP_ERRORS, Job, objective, summary_lines
    from eama.utils import signals

    out = HydraConfig.get().runtime.output_dir
    try:
        job = Job.prepare(cfg, HydraConfig.get().overrides.task, out)
    except SETUP_ERRORS as err:
        _remove_empty_output(out)
        sys.exit(f"eama.train: {err}")
    except ValueError as err:  # a model or env setting the config checks could not see
        _remove_empty_output(out)
        sys.exit(f"eama.train: invalid setting: {err}")
    try:
        summary = job.run()
    except RUN_ERRORS as err:  # stopped cleanly; the last good checkpoint stays
        sys.exit(f"eama.train: {err}")
    except KeyboardInterrupt:  # a second Ctrl-C: at once, without the epoch; the last checkpoint stays
        print(f"eama.train: interrupted at once; resume={job.run_dir} continues from its last checkpoint", file=sys.stderr)
        sys.exit(128 + 2)
    if summary.get("stopped"):  # said before a signal's exit: where the run stopped
        print("\n".join(summary_lines(summary)))
    if signals.received() is not None:  # SIGTERM / SIGUSR1 / Ctrl-C: this command ends here, a sweep too
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # stopped already: a second Ctrl-C has nothing left to stop
        sys.exit(signals.exit_code(signals.received()))
    if not summary.get("stopped"):
        print("\n".join(summary_lines(summary)))
    return objective(summary)  # multirun sweepers (e.g. Optuna) can optimise it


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
