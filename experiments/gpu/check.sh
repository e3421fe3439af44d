#!/usr/bin/env bash
# The GPU check of physics.backend=warp (docs/environment.md, "GPU backend") for a lent accelerator
# machine: Python 3.12 with torch 2.11 (CUDA 13) and numpy, no network, at most 64 MiB of working tree
# per call (tracked files included), so the wheels travel in parts over several calls.
#
#   here (registry reachable):   experiments/gpu/check.sh prepare
#       the wheels the check needs (versions from constraints.txt), for $PYVER (3.12), into .whl/ (ignored),
#       cut into .whl/part-1, part-2, ... of at most $CHUNK_MB each (default: what the tree leaves of 64 MiB)
#   there, one call per part:    experiments/gpu/check.sh receive          (the call carries .whl/part-N)
#       keeps the part that travelled in $EAMA_GPU_HOME (default ~/eama-gpu: there while the machine is warm)
#   there, last call:            experiments/gpu/check.sh run [key=value ...]
#       joins the parts, checks them against the manifest's sha256, unpacks the wheels into
#       $EAMA_GPU_HOME/site (beside the machine's own torch) and runs `python -m eama.bench gpu` with
#       MJWarp's kernel cache in $EAMA_GPU_HOME (a rerun on the warm machine compiles nothing);
#       the report lands in $OUT/gpu-check.json (key=value: eama.bench gpu's options, e.g. sizes=[1024]).
#
# A dry run on a CPU: PYVER=3.11 check.sh prepare; EAMA_GPU_HOME=/tmp/g check.sh receive;
# PYTHON=<a python with torch and numpy only> EAMA_GPU_HOME=/tmp/g OUT=/tmp check.sh run device=cpu sizes=[8] ...
set -euo pipefail
cd "$(dirname "$0")/../.."
WHL=.whl
HOME_DIR=${EAMA_GPU_HOME:-$HOME/eama-gpu}
PYTHON=${PYTHON:-python3}
# The wheels beyond torch and numpy that `python -m eama.bench gpu` imports; --no-deps on purpose: rendering
# (pyopengl, glfw, mujoco-studio), wandb and matplotlib stay behind. Four are not in constraints.txt
# (transitive there): pinned here at the versions the dev venv resolved.
PACKAGES=(mujoco mujoco-core mujoco-warp warp-lang absl-py etils zipp torchrl tensordict cloudpickle
          hydra-core omegaconf tqdm pyvers==0.2.3 hoptorch==0.1.4 packaging==26.4 PyYAML==6.0.5)
SOURCE_ONLY=(antlr4-python3-runtime)  # no wheel on the registry: pure Python, built into one here

prepare() {
  local pyver=${PYVER:-3.12} tree_mb chunk
  tree_mb=$(( $(git ls-files -z | du -cb --files0-from=- | tail -1 | cut -f1) / 1048576 + 1 ))
  chunk=${CHUNK_MB:-$(( 64 - tree_mb - 4 ))}
  if (( chunk < 8 )); then
    echo "check.sh: the tracked tree is ${tree_mb} MiB, which leaves ${chunk} MiB of the 64 per call: shrink it first" >&2
    exit 1
  fi
  rm -rf "$WHL" && mkdir -p "$WHL/all"
  "${PIP:-.venv/bin/pip}" download -q --no-deps --only-binary=:all: --python-version "$pyver" --implementation cp \
    --platform manylinux_2_28_x86_64 --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    -c constraints.txt -d "$WHL/all" "${PACKAGES[@]}"
  "${PIP:-.venv/bin/pip}" wheel -q --no-deps -c constraints.txt -w "$WHL/all" "${SOURCE_ONLY[@]}"
  (cd "$WHL/all" && sha256sum ./*.whl > ../manifest.txt)
  # a wheel larger than a part is cut into pieces, a part each; the others fill parts in size order
  local n=0 used=$chunk f p size
  for f in $(ls -S "$WHL"/all/*.whl); do
    size=$(( $(stat -c %s "$f") / 1048576 + 1 ))
    if (( size > chunk )); then
      split -b "${chunk}M" -d "$f" "$f.piece"
      for p in "$f".piece*; do n=$(( n + 1 )); mkdir -p "$WHL/part-$n"; mv "$p" "$WHL/part-$n/"; done
      continue
    fi
    if (( used + size > chunk )); then n=$(( n + 1 )); used=0; mkdir -p "$WHL/part-$n"; fi
    mv "$f" "$WHL/part-$n/"; used=$(( used + size ))
  done
  rm -rf "$WHL/all"
  for p in "$WHL"/part-*; do cp "$WHL/manifest.txt" "$p/"; done
  echo "check.sh: tree ${tree_mb} MiB; $(ls -d "$WHL"/part-* | wc -l) parts of <= ${chunk} MiB in $WHL:"
  du -sh "$WHL"/part-*
}

receive() {
  mkdir -p "$HOME_DIR/incoming"
  local got=0 d
  for d in "$WHL"/part-*; do
    [ -d "$d" ] || continue
    cp "$d"/* "$HOME_DIR/incoming/" && got=$(( got + 1 ))
  done
  echo "check.sh: $got part(s) received; $HOME_DIR/incoming holds $(ls "$HOME_DIR/incoming" | grep -vc manifest) file(s)"
}

install() {
  local in=$HOME_DIR/incoming wheels=$HOME_DIR/wheels
  mkdir -p "$wheels"
  local name
  while read -r _ name; do
    name=${name#./}
    if [ -f "$in/$name" ]; then cp "$in/$name" "$wheels/"
    elif compgen -G "$in/$name.piece*" > /dev/null; then cat "$in/$name".piece* > "$wheels/$name"
    else echo "check.sh: $name has not arrived yet (receive its part first)" >&2; exit 1
    fi
  done < "$in/manifest.txt"
  (cd "$wheels" && sha256sum --quiet -c "$in/manifest.txt")
  rm -rf "$HOME_DIR/site" && mkdir -p "$HOME_DIR/site"
  # a wheel is a zip laid out for site-packages: unpacking is the install (no pip, no network there)
  "$PYTHON" -c 'import sys, zipfile; [zipfile.ZipFile(w).extractall(sys.argv[1]) for w in sys.argv[2:]]' \
    "$HOME_DIR/site" "$wheels"/*.whl
}

run() {
  install
  command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv
  export PYTHONPATH=$HOME_DIR/site:$PWD MUJOCO_GL=disable WARP_CACHE_PATH=$HOME_DIR/warp-cache
  "$PYTHON" -c 'import torch, warp, mujoco, mujoco_warp, torchrl; print("torch", torch.__version__, "warp", warp.__version__, "mujoco", mujoco.__version__, "mujoco_warp", mujoco_warp.__version__, "torchrl", torchrl.__version__)'
  "$PYTHON" -m eama.bench gpu out="${OUT:-.}/gpu-check.json" "$@"
}

case "${1:-}" in
  prepare|receive) "$1" ;;
  run) shift; run "$@" ;;
  *) echo "usage: experiments/gpu/check.sh prepare | receive | run [key=value ...]" >&2; exit 2 ;;
esac
