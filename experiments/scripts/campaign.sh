#!/usr/bin/env bash
# The 3a2b campaign of docs/results.md, one chain per seed: the architecture studies first (the
# paper's main claims), then the rest of the paper sweep. Run it from a worktree pinned at a commit
# (git worktree add --detach ../eama-campaign <commit>; make install there), two chains at a time
# on 2 cores:
#     nohup experiments/scripts/campaign.sh 0 > campaign-s0.log 2>&1 &
#     nohup experiments/scripts/campaign.sh 1 > campaign-s1.log 2>&1 &
# Re-running continues: finished runs are skipped, an unfinished one resumes from its last.pt.
# Two chains may share a seed: a run being trained is locked (eama.studies.sweep.run_lock) and the other
# chain skips it and goes on to the next; `python -m eama.status paths=studies/laptop` shows where each stands.
# SCENARIO=2a1b experiments/scripts/campaign.sh K runs the same chain for another scenario (default 3a2b). Further
# arguments are Hydra overrides added to every study of the chain; a campaign on another arena needs
# its own study root (the sweep refuses to mix settings in one pool), e.g.
#     experiments/scripts/campaign.sh 0 env=gear_bound study.root=studies/laptop-gear_bound
# PYTHON=... picks the interpreter (default .venv/bin/python). The budget arm (4x the frames, the two
# matchups of arch_robustness) is
#     EXPERIMENT=laptop4x STUDIES=arch_robustness experiments/scripts/campaign.sh 0 study.root=studies/laptop-r2-4x +compat=campaign_r2
# (+compat=campaign_r2: the revision-2 1x runs' settings where today's defaults differ; experiments/laptop-r2-4x ran
# from a worktree at af4a056 with algo.truncation_bootstrap=after, the same settings there).
# When runs finish: python -m eama.results root=studies/laptop dest=experiments/laptop-r1 (in the main checkout); before
# the machine goes, stop the chains with `pkill -TERM -f "eama.train -m"` (each run ends its epoch with
# last.pt written, exits 143 and this script stops: set -e; chains started from a commit before the
# signal handling, eama/utils/signals.py, die at once instead and lose the epochs since their last
# checkpoint), then export with --unfinished to keep the runs in flight (they resume from the export).
set -euo pipefail
SEED=${1:?usage: experiments/scripts/campaign.sh SEED [HYDRA_OVERRIDE ...]}
shift
PY=${PYTHON:-.venv/bin/python}
SCENARIO=${SCENARIO:-3a2b}
EXPERIMENT=${EXPERIMENT:-laptop}
STUDIES=${STUDIES:-arch_robustness arch_ablation paper}
cd "$(dirname "$0")/../.."
export MUJOCO_GL=egl OMP_WAIT_POLICY=PASSIVE
for study in $STUDIES; do
  nice -n 10 "$PY" -m eama.train -m +study=$study scenario="$SCENARIO" experiment="$EXPERIMENT" seed="$SEED" logger=csv \
      train.update_threads=1 logger.progress_bar=false logger.print_every=25 "$@"
done
