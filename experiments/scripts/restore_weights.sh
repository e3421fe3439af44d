#!/usr/bin/env bash
# Bring back from git history the weights (final, and stage1.pt where attributed) a campaign's export once held and the tree no longer
# does (they leave the tree to keep it small; docs/results.md, "Where results live"):
#     experiments/scripts/restore_weights.sh experiments/laptop-r2
# Every checkpoints/*.pt (last.pt, and stage1.pt where an attribution read it) deleted under the folder
# is restored as it was in the commit before the one that deleted it (deleted more than once: the last version committed, which for a run exported
# in flight and never committed finished would be its resume checkpoint). Files that are in the tree
# are left alone. Run from anywhere in a full clone (not a shallow one); the folder as seen from there.
set -euo pipefail
FOLDER=${1:?usage: experiments/scripts/restore_weights.sh CAMPAIGN_FOLDER}
[ -d "$FOLDER" ] || { echo "restore_weights.sh: $FOLDER is not a folder (expected a campaign folder, e.g. experiments/laptop-r2)" >&2; exit 2; }
TOP=$(git rev-parse --show-toplevel)
FOLDER=$(realpath --relative-to="$TOP" "$FOLDER")  # as given, from where it is run; git paths from the top
cd "$TOP"
n=0
while read -r path; do
  [ -z "$path" ] || [ -e "$path" ] && continue
  commit=$(git log -1 --format=%H --diff-filter=D -- "$path")
  mkdir -p "$(dirname "$path")"
  git show "$commit~1:$path" > "$path"
  n=$((n + 1))
done < <(git log --diff-filter=D --name-only --format= -- "$FOLDER/**/checkpoints/*.pt" | sort -u)
echo "restored $n checkpoints under $FOLDER"
