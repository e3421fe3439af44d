#!/usr/bin/env bash
# Bring back from git history the final weights a campaign's export once held and the tree no longer
# does (they leave the tree to keep it small; docs/results.md, "Where results live"):
#     experiments/scripts/restore_weights.sh experiments/laptop-r2
# Every checkpoints/last.pt deleted under the folder is restored as it was in the commit before the
# one that deleted it (a run whose weights were deleted more than once: the latest). Files that are
# in the tree are left alone. Run from anywhere in a full clone (not a shallow one).
set -euo pipefail
FOLDER=${1:?usage: experiments/scripts/restore_weights.sh CAMPAIGN_FOLDER}
cd "$(git rev-parse --show-toplevel)"
FOLDER=${FOLDER%/}
n=0
while read -r path; do
  [ -z "$path" ] || [ -e "$path" ] && continue
  commit=$(git log -1 --format=%H --diff-filter=D -- "$path")
  mkdir -p "$(dirname "$path")"
  git show "$commit~1:$path" > "$path"
  n=$((n + 1))
done < <(git log --diff-filter=D --name-only --format= -- "$FOLDER/**/checkpoints/last.pt" | sort -u)
echo "restored $n checkpoints under $FOLDER"
