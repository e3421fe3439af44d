"""The attribution outputs of a study root (<root>/attribution/<run>/<mode>/, from `python -m eama.attribute`)
copied into an export (eama/studies/export.py), as portable as its runs. An output of another checkpoint
than the run's final one (stage1.pt) lives beside it as <mode>@<checkpoint>/ (aggregate@stage1/): the
report's claims read the final policy's <mode>/ folders only (eama/analysis/attribution_claims.py).

`eama.attribute` records its output folder and the checkpoint it read (meta.json, and the same meta inside
the .npz). In the export the output folder is "." and the checkpoint is the path, relative to the output
folder, of the attributed run's exported weights of that checkpoint (the export copies them with the
run's final weights), or null when they were not exported (the run is the folder's name,
attribution/<run>/); figures go as palette PNGs (eama/utils/images.py). Float arrays
are stored as float32 (eama.attribute accumulates and writes float64): seven significant digits keep every
ranking the claims read (eama/analysis/attribution_claims.py) and every figure, at three quarters of the
bytes (the revision-1 campaign's four outputs: 4.9 -> 3.7 MB); meta says so ("stored_dtype").

`attribution="final"` exports the <mode>/ outputs only and "none" none (an export's `attribution` option):
a campaign's other checkpoints' outputs, 1.2 MB an aggregate at 3 vs 2, can go into git history once and
leave the tree (docs/results.md), as weights do.

`case_stage3=False` leaves a case output's Stage-3 arrays (CASE_STAGE3: features x every observation
index, per snapshot and ant pair: 2.48 of the 3-vs-2 case's 2.52 MB) in the study root: no report claim
reads them (Fig. 7's claim reads Stage 1) and the figures drawn from them are exported; meta names them
("arrays_left_out").
"""
from __future__ import annotations

import io
import json
import os
import shutil
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from eama.attribution.outputs import checkpoint_name
from eama.studies.portable import relative_to_folder
from eama.utils.images import small_png

ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # a fixed timestamp: an unchanged output exports to the same bytes
STORED = np.float32
CASE_STAGE3 = ("stage3_via_q", "stage3_via_k")
WHICH = ("all", "final", "none")  # the `attribution` option of an export: which outputs go


def portable_meta(meta: dict[str, Any], src: Path, target: Path, dest: Path,
                  left_out: tuple[str, ...] = ()) -> dict[str, Any]:
    """`meta` with its output folder "." and its checkpoint the exported run's weights (or null), naming
    the arrays `left_out` of the export."""
    cfg = dict(meta.get("config") or {})
    bases = [cfg.get("out"), str(src), str(src.resolve())]
    out = relative_to_folder(meta, [b for b in bases if isinstance(b, str)], target)
    out = with_checkpoint(out, exported_checkpoint(meta, src, target, dest))
    out["config"]["out"] = "."
    out["stored_dtype"] = np.dtype(STORED).name
    if left_out:
        out["arrays_left_out"] = {"arrays": list(left_out), "why": "exported with case_stage3=false: the study "
                                  "root's output holds them (eama/studies/attribution_export.py)"}
    return out


def with_checkpoint(meta: dict[str, Any], checkpoint: str | None) -> dict[str, Any]:
    """`meta` naming `checkpoint` where it records the checkpoint it read (checkpoint_path, config.checkpoint)."""
    return {**meta, "checkpoint_path": checkpoint, "config": {**(meta.get("config") or {}), "checkpoint": checkpoint}}


def _scenario(meta: dict[str, Any]) -> str:
    """The output's scenario, or "*" (any pool) where its meta records none."""
    return meta["scenario"] if isinstance(meta.get("scenario"), str) else "*"


def exported_checkpoint(meta: dict[str, Any], src: Path, target: Path, dest: Path) -> str | None:
    """The path, relative to `target`, of the exported weights of the checkpoint the output (read from
    `src`, of the run attribution/<run>/) read, in its scenario's pool of the export `dest`; None if not there."""
    weights = sorted(dest.glob(f"runs/{_scenario(meta)}/{src.parent.name}/checkpoints/{checkpoint_name(meta, src)}"))
    return os.path.relpath(weights[0], target) if len(weights) == 1 else None


def written_by_export(meta: dict[str, Any]) -> bool:
    """Whether an output's meta is an export's (portable_meta makes its folder "."), not eama.attribute's."""
    return (meta.get("config") or {}).get("out") == "."


def outputs(where: Path) -> list[tuple[Path, dict[str, Any]]]:
    """(folder, meta) of every attribution/<run>/<folder>/ under `where` whose meta.json is JSON (the others
    are named by export_output)."""
    found = []
    for meta in sorted(Path(where).glob("attribution/*/*/meta.json")):
        try:
            doc = json.loads(meta.read_text())
        except ValueError:
            continue
        if isinstance(doc, dict):
            found.append((meta.parent, doc))
    return found


def chosen(folder: Path, which: str) -> bool:
    """Whether an output folder is exported under `which` (WHICH): all, final (<mode>/ only), none."""
    return which == "all" or (which == "final" and "@" not in folder.name)


def check_which(which: str) -> None:
    if which not in WHICH:
        raise ValueError(f"attribution={which}: expected one of {', '.join(WHICH)}")


def attributed_checkpoints(root: Path, dest: Path, which: str = "all") -> dict[tuple[str, str], tuple[str, ...]]:
    """{(scenario, run name): the file names of the checkpoints read by its attribution outputs that the
    export keeps: those of `root` it exports and those of `dest` it leaves in place (`which` chooses both)}."""
    out: dict[tuple[str, str], set[str]] = {}
    for where in (root, dest):
        for folder, meta in outputs(where):
            if chosen(folder, which):
                out.setdefault((_scenario(meta), folder.parent.name), set()).add(checkpoint_name(meta, folder))
    return {key: tuple(sorted(names)) for key, names in out.items()}


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """An .npz (compressed) of `arrays`, reproducible: entries in the given order, one fixed timestamp."""
    tmp = path.with_name(f".{path.name}.tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for key, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, buf.getvalue())
    tmp.replace(path)


def _npz_arrays(src: Path) -> set[str]:
    """The names of the arrays the .npz files in `src` hold; a file that is no .npz is named (ValueError)."""
    held: set[str] = set()
    for f in src.glob("*.npz"):
        try:
            with zipfile.ZipFile(f) as z:
                held |= {n.removesuffix(".npy") for n in z.namelist()}
        except zipfile.BadZipFile as err:  # named by export_attribution, the other outputs exported
            raise ValueError(f"{f}: not a valid .npz ({err})") from None
    return held


def export_output(src: Path, target: Path, dest: Path, case_stage3: bool = True) -> tuple[str, ...]:
    """One output folder `src` to `target` (under the export `dest`); the arrays it left out."""
    try:  # before the folder is made: a damaged output is named, and nothing of it written
        recorded = json.loads((src / "meta.json").read_text())
    except ValueError as err:
        raise ValueError(f"{src / 'meta.json'}: not valid JSON ({err})") from None
    held = _npz_arrays(src)
    target.mkdir(parents=True, exist_ok=True)
    case = (recorded.get("config") or {}).get("mode") == "case"
    left_out = () if case_stage3 or not case else tuple(n for n in CASE_STAGE3 if n in held)
    meta = portable_meta(recorded, src, target, dest, left_out)
    for f in sorted(p for p in src.iterdir() if p.is_file() and not p.name.startswith(".")):
        if f.suffix == ".png":
            small_png(f, target / f.name)
        elif f.suffix == ".npz":
            with np.load(f, allow_pickle=False) as z:
                arrays = {k: z[k].astype(STORED) if z[k].dtype.kind == "f" else z[k] for k in z.files
                          if k not in left_out}
            if "meta" in arrays:  # the copy eama.attribute keeps inside (eama/attribution/runner.py save_npz)
                arrays["meta"] = np.array(json.dumps(portable_meta(json.loads(str(arrays["meta"])), src, target, dest,
                                                                   left_out)))
            write_npz(target / f.name, arrays)
        elif f.name != "meta.json":
            shutil.copy2(f, target / f.name)
    (target / "meta.json").write_text(json.dumps(meta, indent=1))
    return left_out


def _repoint(folder: Path, meta: dict[str, Any], dest: Path) -> None:
    """An exported output left in `dest` (its root no longer has it) naming the weights the export holds now."""
    checkpoint = exported_checkpoint(meta, folder, folder, dest)
    if checkpoint == meta.get("checkpoint_path"):
        return
    for f in sorted(folder.glob("*.npz")):
        with np.load(f, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        if "meta" in arrays:
            arrays["meta"] = np.array(json.dumps(with_checkpoint(json.loads(str(arrays["meta"])), checkpoint)))
            write_npz(f, arrays)
    (folder / "meta.json").write_text(json.dumps(with_checkpoint(meta, checkpoint), indent=1))


def export_attribution(root: Path, dest: Path, case_stage3: bool = True,
                       which: str = "all") -> tuple[list[str], list[str], list[str]]:
    """Every <root>/attribution/<run>/<folder>/ holding a meta.json that `which` chooses (chosen), exported
    (a case's Stage-3 arrays only with `case_stage3`); the outputs an earlier export left in `dest` that it
    does not choose, removed (git keeps them; a folder eama.attribute wrote into `dest` is left alone), and
    those it keeps but `root` lacks made to name the weights `dest` holds now. Their paths relative to
    `root`: the exported, those exported without arrays, the removed."""
    check_which(which)
    out, partial, removed = [], [], []
    for folder, meta in outputs(dest):
        if not chosen(folder, which) and written_by_export(meta):
            shutil.rmtree(folder)
            removed.append(str(folder.relative_to(dest)))
            if not any(folder.parent.iterdir()):  # the run's last output: no empty folder left
                folder.parent.rmdir()
    for meta in sorted(Path(root).glob("attribution/*/*/meta.json")):
        rel = meta.parent.relative_to(root)
        if not chosen(meta.parent, which):
            continue
        try:
            if export_output(meta.parent, Path(dest) / rel, Path(dest), case_stage3):
                partial.append(str(rel))
        except ValueError as err:  # a damaged meta.json: said, left out, the others exported
            print(f"eama.results: not exported: {err}", file=sys.stderr)
            continue
        out.append(str(rel))
    for folder, meta in outputs(dest):
        if str(folder.relative_to(dest)) not in out and written_by_export(meta):
            _repoint(folder, meta, dest)
    return out, partial, removed


__all__ = ["CASE_STAGE3", "WHICH", "attributed_checkpoints", "check_which", "chosen",
           "export_attribution", "export_output", "exported_checkpoint", "outputs", "portable_meta", "write_npz",
           "with_checkpoint", "written_by_export"]
