#!/usr/bin/env bash
# What a campaign's runs feed once they are trained, in one command (docs/results.md): cross-play of
# every finished run, the attribution of the MAT-vs-MAT ants, the export, the report.
#     experiments/scripts/campaign_outputs.sh ROOT DEST [REPORT_OPTIONS ...]
# e.g. experiments/scripts/campaign_outputs.sh studies/laptop-r2 experiments/laptop-r2 baseline=experiments/laptop-r1
# ROOT: the study root the campaign trained in (its runs keep their weights there). From a fresh clone:
#       experiments/scripts/restore_weights.sh DEST, then a copy of the campaign folder as the study root,
#       e.g. cp -r experiments/laptop-r2 studies/laptop-r2 (ROOT and DEST must differ: an export never
#       writes into its own source). DEST: the campaign folder.
# 1. python -m eama.crossplay of ROOT's runs of $SCENARIO into DEST/crossplay_$SCENARIO (incremental: pairings
#    it holds are kept, only new ones are played);
# 2. python -m eama.attribute, mode=aggregate, of the ants of every finished mat-cur_vs_mat-cur-s* run, and
#    mode=case (rendered) of seed 0, into ROOT/attribution/<run>/<mode> (a run whose output exists is skipped);
# 3. python -m eama.results root=ROOT dest=DEST weights=$WEIGHTS case_stage3=$CASE_STAGE3 attribution=$ATTRIBUTION
#    (the final policies' attribution outputs go with it, not those of other checkpoints an eama.attribute by
#    hand left in ROOT; the case's Stage-3 arrays, 2.5 MB at 3 vs 2 and read by no claim, stay in ROOT);
# 4. python -m eama.report paths=DEST out=DEST/report REPORT_OPTIONS (baseline=..., trend=...).
# Environment: PYTHON (default .venv/bin/python), SCENARIO (3a2b), EPISODES (32 per pairing), MAX_WORLDS
# (256 worlds per cross-play batch: 32 pairings, a few minutes on 2 cores; a batch is what a stop loses),
# WEIGHTS (mat-cur_vs_mat-cur-s0: the run whose weights stay in the tree), CASE_STAGE3 (false), ATTRIBUTION (final:
# all | final | none, eama/studies/attribution_export.py), AGGREGATE and CASE (extra
# attribute options of each mode, e.g. AGGREGATE="episodes=4 keep_every=50" CASE="max_steps=100" for a
# quick look).
set -euo pipefail
ROOT=${1:?usage: experiments/scripts/campaign_outputs.sh ROOT DEST [REPORT_OPTIONS ...]}
DEST=${2:?usage: experiments/scripts/campaign_outputs.sh ROOT DEST [REPORT_OPTIONS ...]}
shift 2
PY=${PYTHON:-.venv/bin/python}
SCENARIO=${SCENARIO:-3a2b}
EPISODES=${EPISODES:-32}
MAX_WORLDS=${MAX_WORLDS:-256}
WEIGHTS=${WEIGHTS:-mat-cur_vs_mat-cur-s0}
CASE_STAGE3=${CASE_STAGE3:-false}
ATTRIBUTION=${ATTRIBUTION:-final}
read -r -a AGGREGATE_OPTIONS <<< "${AGGREGATE:-}"
read -r -a CASE_OPTIONS <<< "${CASE:-}"
export MUJOCO_GL=${MUJOCO_GL:-egl} OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}
"$PY" -m eama.crossplay paths="$ROOT" scenario="$SCENARIO" episodes="$EPISODES" max_worlds="$MAX_WORLDS" out="$DEST/crossplay_$SCENARIO"
for run in "$ROOT"/runs/"$SCENARIO"/mat-cur_vs_mat-cur-s*; do
  [ -f "$run/summary.json" ] || continue  # finished runs only
  name=$(basename "$run")
  modes=(aggregate)
  [ "$name" = "mat-cur_vs_mat-cur-s0" ] && modes+=(case)
  for mode in "${modes[@]}"; do
    out="$ROOT/attribution/$name/$mode"
    [ -f "$out/meta.json" ] && { echo "attribution $name/$mode: there already ($out)"; continue; }
    if [ "$mode" = case ]; then
      "$PY" -m eama.attribute checkpoint="$run" team=ants mode=case render=true out="$out" ${CASE_OPTIONS[@]+"${CASE_OPTIONS[@]}"}
    else
      "$PY" -m eama.attribute checkpoint="$run" team=ants mode=aggregate out="$out" ${AGGREGATE_OPTIONS[@]+"${AGGREGATE_OPTIONS[@]}"}
    fi
  done
done
"$PY" -m eama.results root="$ROOT" dest="$DEST" weights="$WEIGHTS" case_stage3="$CASE_STAGE3" attribution="$ATTRIBUTION"
"$PY" -m eama.report paths="$DEST" out="$DEST/report" "$@"
