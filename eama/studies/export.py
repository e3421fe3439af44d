"""Copy what the report and cross-play need into a folder meant for git, for `python -m eama.results`
(eama/results.py): per finished run its config, metrics (wide and gzip'd, eama/storage/metrics_compact.py),
summary, provenance, curves and episode strip (as 256-colour PNGs, eama/utils/images.py), its final
policies' digests (policies.json, eama/studies/policies.py: cross-play of the export keeps their pairings
without the weights), and, for the runs `weights` names, its final team weights without the optimiser
states (and those of any other checkpoint of it an attribution output read, such as stage1.pt); per study
its study.json; the attribution outputs under <root>/attribution/. Unfinished runs are listed, not copied; a run exported
before is exported again over its old copy (a run's folder is its identity), and one whose summary.json
changed (it was trained again) is listed as replaced (git keeps the old one). Every path an exported
file names is relative to its folder, and names only what was exported (eama/studies/portable.py).

`weights`: "none" (the default: a 33-run campaign stays a few MB, docs/results.md), "all", or run names
(`mat-cur_vs_mat-cur-s0`, in every scenario's pool, or `runs/3a2b/mat-cur_vs_mat-cur-s0`): the runs
that docs or tests re-evaluate; with a run's final weights go those of each other checkpoint of it an
exported attribution output read (stage1.pt). An export that keeps no weights of a run removes the weights
an earlier export left there, and one that keeps them removes the other checkpoints no output reads any
more (listed as "weights_removed"; git keeps them; a file put there by hand stays).

`unfinished` also copies each unfinished run that has a checkpoint, whole (its checkpoint keeps the
optimiser states: it is resume state), so that a campaign on a machine that does not last (a session,
a preemptible node) goes on elsewhere: copy the exported runs back into a pool and re-run the sweep
command, which resumes them. Exported again once finished, the run's copy is replaced by its results.
An unfinished run never overwrites a finished export, nor an unfinished one at a later epoch (resumed
elsewhere and exported from there).
"""
from __future__ import annotations

import json
import shutil
import sys
import tempfile
from pathlib import Path

import torch

from eama.storage.checkpoint import CheckpointError, checkpoint_epoch, load_checkpoint, read_file
from eama.storage.metrics_log import COMPACT, read_metrics, write_compact
from eama.studies.folders import is_finished
from eama.studies.portable import portable_json, relative_to_folder, run_bases
from eama.utils.images import small_png

FIGURES = ("curves.png", "episode_strip.png")
JSON_FILES = ("config.json", "provenance.json", "summary.json")  # last: their paths name what was exported
DROPPED = ("optimizer_state",)  # resume state, not results; the rest of a team entry is kept
CHECKPOINT = Path("checkpoints") / "last.pt"


def _save(ck: dict, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    # Through a path named as the target, not atomic_file's handle: torch names the archive inside after the
    # file ("last/"), so an export of unchanged weights stays byte-identical to the committed one. A temp
    # folder of its own per export, so two exports never share (or remove) each other's temp file.
    tmp_dir = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        torch.save(ck, tmp_dir / dest.name)
        (tmp_dir / dest.name).replace(dest)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)


def portable_checkpoint(ck: dict, run: Path, target: Path) -> dict:
    """The checkpoint's recorded run folder (its run_dir and its config's) relative to the exported run
    folder `target`: "." (resuming takes the folder from where the file lies, never from these)."""
    bases = run_bases(run, [ck.get("run_dir"), (ck.get("config") or {}).get("run_dir")])
    out = dict(ck)
    out["config"] = relative_to_folder(ck.get("config") or {}, bases, target)
    if "run_dir" in ck:
        out["run_dir"] = relative_to_folder(ck["run_dir"], bases, target)
    return out


def export_weights(src: Path, dest: Path, run: Path | None = None) -> None:
    """The checkpoint without optimiser states and episodes in flight (it still loads for evaluate /
    cross-play / attribution), its paths relative to the exported run folder (dest's run folder)."""
    ck = read_file(src)
    ck.pop("carry", None)  # only a resume reads it (eama/training/carry.py)
    for entry in ck.get("teams", {}).values():
        for key in DROPPED:
            entry.pop(key, None)
    _save(portable_checkpoint(ck, run or src.parent.parent, dest.parent.parent), dest)


def export_resume_state(src: Path, dest: Path, run: Path) -> None:
    """The whole checkpoint of an unfinished run (optimiser states, counters, RNG: what resuming needs),
    only its recorded paths made relative (portable_checkpoint)."""
    _save(portable_checkpoint(read_file(src), run, dest.parent.parent), dest)


def copy_run_files(run: Path, target: Path, compact: bool = False) -> None:
    """The run's files; with `compact` metrics.csv goes as metrics.csv.gz (a resume turns it back into the
    metrics.csv it appends to: eama.storage.metrics_log.restore_long) and figures as palette PNGs. The JSON
    files last, their paths made relative to `target` once what they name is there."""
    target.mkdir(parents=True, exist_ok=True)
    if (run / "metrics.csv").is_file():
        if compact:
            write_compact(run / "metrics.csv", target / COMPACT)
            (target / "metrics.csv").unlink(missing_ok=True)  # an earlier export's raw file: one format per run
        else:
            shutil.copy2(run / "metrics.csv", target / "metrics.csv")
    elif (run / COMPACT).is_file():  # an export (in flight, not resumed since) exported again: as it is
        shutil.copy2(run / COMPACT, target / COMPACT)
        (target / "metrics.csv").unlink(missing_ok=True)
    for name in FIGURES:
        if (run / name).is_file():
            small_png(run / name, target / name) if compact else shutil.copy2(run / name, target / name)
    recorded = _recorded(run)
    for name in JSON_FILES:
        if (run / name).is_file():
            portable_json(run / name, target / name, run, recorded)


def _recorded(run: Path) -> list[str]:
    """Every folder the run recorded as its own (summary.json's run_dir and config.json's: they differ
    when a run moved to another folder between its first session and its last)."""
    out = []
    for name in ("summary.json", "config.json"):
        try:
            doc = json.loads((run / name).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(doc, dict) and isinstance(doc.get("run_dir"), str):
            out.append(doc["run_dir"])
    return out


def weights_wanted(weights: list[str] | str, runs: list[str]) -> set[str]:
    """The runs (paths relative to the root, runs/<scenario>/<name>) whose weights are exported; ValueError
    naming a given name that is no run."""
    items = [weights] if isinstance(weights, str) else list(weights)
    if items in ([], ["none"]):
        return set()
    if items == ["all"]:
        return set(runs)
    keep = {r for r in runs if any(w in (r, Path(r).name, str(Path(*Path(r).parts[1:]))) for w in items)}
    unknown = [w for w in items if not any(w in (r, Path(r).name, str(Path(*Path(r).parts[1:]))) for r in runs)]
    if unknown:
        raise ValueError(f"weights={','.join(items)}: {unknown} name no run of this root; give none, all, or run names "
                         f"(e.g. {Path(runs[0]).name if runs else 'mat-cur_vs_mat-cur-s0'})")
    return keep


def _identity(summary_file: Path) -> object:
    """What a finished training produced, paths aside (they differ between a run and its export): a run
    trained again has other counters (wall time) or evaluations."""
    try:
        doc = json.loads(summary_file.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict):
        return doc
    phases = doc.get("phases")
    if isinstance(phases, list):
        phases = [(p.get("name"), p.get("eval")) if isinstance(p, dict) else p for p in phases]
    return doc.get("counters"), doc.get("code"), phases


def _exported(checkpoint: Path) -> bool:
    """Whether a checkpoint in an exported run folder is an export's (its run folder recorded as "."): last.pt
    always is (an in-flight copy's too), another file only if so; a file put there by hand is left alone."""
    if checkpoint.name == CHECKPOINT.name:
        return True
    try:
        ck = read_file(checkpoint)
    except (CheckpointError, OSError):  # not a checkpoint an export wrote, whatever it is
        return False
    return isinstance(ck, dict) and ck.get("run_dir") == "."


def _set_weights(run: Path, target: Path, rel: str, keep: bool, out: dict[str, list[str]],
                 attributed: tuple[str, ...] = ()) -> None:
    """The exported weights of a finished run: when `keep`, its final ones and those of the other checkpoints
    (`attributed`: file names such as stage1.pt) an exported attribution output read; the weights an
    earlier export (or an in-flight copy) left that these are not, removed."""
    names = [CHECKPOINT.name, *(n for n in attributed if n != CHECKPOINT.name)] if keep else []
    for name in names:
        if (run / CHECKPOINT.parent / name).is_file():
            export_weights(run / CHECKPOINT.parent / name, target / CHECKPOINT.parent / name, run)
    folder = target / CHECKPOINT.parent
    stale = [p for p in folder.glob("*.pt") if p.name not in names and _exported(p)] if folder.is_dir() else []
    for p in stale:
        p.unlink()
    out["weights_removed"] += [f"{rel}/{CHECKPOINT.parent.as_posix()}/{p.name}" for p in sorted(stale)]
    if folder.is_dir() and not any(folder.iterdir()):
        folder.rmdir()


def _set_policies(run: Path, target: Path, rel: str, out: dict[str, list[str]]) -> None:
    """policies.json of the run's final checkpoint (what cross-play needs of a run exported without weights,
    eama/studies/policies.py); a checkpoint that builds no model gets none, said and listed
    ("policies_missing"), and an earlier one goes."""
    from eama.envs.settings import TEAMS
    from eama.schema.config import ConfigError
    from eama.studies.policies import POLICIES_FILE, write_policies

    try:
        write_policies(load_checkpoint(run / CHECKPOINT, teams=list(TEAMS)), target)
    except (CheckpointError, ConfigError) as err:
        (target / POLICIES_FILE).unlink(missing_ok=True)
        out["policies_missing"].append(rel)
        print(f"eama.results: {rel}: no {POLICIES_FILE} (cross-play of the export needs its weights): {err}",
              file=sys.stderr)


def _damaged(run: Path) -> str | None:
    """What makes `run` unfit to export, named with its file (a damaged metrics row, a JSON file that is
    not JSON), or None: checked before anything is written, so no export stops halfway."""
    try:  # a damaged row is named here as status and resume name it
        read_metrics(run)
    except (OSError, ValueError) as err:
        return str(err)
    for name in JSON_FILES:
        if (run / name).is_file():
            try:
                json.loads((run / name).read_text())
            except (OSError, ValueError) as err:
                return f"{run / name}: not valid JSON ({err})"
    return None


def _export_finished(run: Path, target: Path, rel: str, keep: bool, out: dict[str, list[str]],
                     attributed: tuple[str, ...] = ()) -> None:
    damage = _damaged(run)
    if damage:  # the run is left out, said, and the export goes on with the others
        print(f"eama.results: not exported: {damage}", file=sys.stderr)
        out["broken"].append(rel)
        return
    if (target / "summary.json").is_file() and _identity(target / "summary.json") != _identity(run / "summary.json"):
        out["replaced"].append(rel)
    target.mkdir(parents=True, exist_ok=True)
    _set_weights(run, target, rel, keep, out, attributed)  # before summary.json, which names them if there
    _set_policies(run, target, rel, out)
    copy_run_files(run, target, compact=True)
    out["exported"].append(rel)


def _export_unfinished(run: Path, target: Path, rel: str, out: dict[str, list[str]]) -> None:
    """An unfinished run with a checkpoint, whole (its metrics compact), unless `target` holds its results or a
    later checkpoint."""
    ckpt = run / CHECKPOINT
    if not ckpt.is_file() or (target / "summary.json").is_file():
        return
    there = target / CHECKPOINT
    if there.is_file() and checkpoint_epoch(there) > checkpoint_epoch(ckpt):
        out["behind"].append(rel)  # resumed elsewhere and exported from there: keep that
        return
    damage = _damaged(run)
    if damage:
        print(f"eama.results: not exported: {damage}", file=sys.stderr)
        out["broken"].append(rel)
        return
    ck = portable_checkpoint(read_file(ckpt), run, target)  # read first: the metrics copied after it
    # cannot end short of its epoch (the resume drops rows past the checkpoint, it cannot restore missing ones)
    copy_run_files(run, target, compact=True)
    _save(ck, there)
    out["in_flight"].append(rel)


def pool_runs(root: Path) -> list[Path]:
    """The run folders of every scenario pool under `root` (root/runs/<scenario>/<run>)."""
    pools = sorted(p for p in (root / "runs").glob("*") if p.is_dir()) if (root / "runs").is_dir() else []
    if not pools:
        raise SystemExit(f"eama.results: {str(root)!r} holds no run pool (expected {root}/runs/<scenario>/<run>/)")
    return [run for pool in pools for run in sorted(p for p in pool.iterdir() if p.is_dir() and not p.name.startswith("."))]


def export(root: str | Path, dest: str | Path, unfinished: bool = False,
           weights: list[str] | str = "none", case_stage3: bool = True, attribution: str = "all") -> dict[str, list[str]]:
    """Copy the finished runs of every scenario pool under `root` (root/runs/<scenario>/<run>), every
    study's study.json and the attribution outputs to `dest`, keeping the layout; `weights` of the runs
    it names (module doc); with `unfinished`, also each unfinished run that has a checkpoint, whole.
    Returns lists of paths relative to `root`: "exported", "unfinished", "without_weights" (finished runs
    without checkpoints/last.pt, as in a study root rebuilt from an export to resume a campaign: left as
    `dest` has them, since their policies.json and weights cannot be made again), "replaced", "in_flight" (the
    unfinished runs copied), "behind" (unfinished runs not copied because `dest` holds a later checkpoint
    of them, e.g. exported from the machine that resumed them), "broken" (runs not exported because their
    metrics.csv holds a damaged row or a JSON file is not JSON, named on stderr), "weights_removed" (the
    checkpoint files an earlier export left, runs/<scenario>/<run>/checkpoints/<file>, removed as `weights`
    names them no more), "attribution" (the output folders) and "arrays_left_out" (those exported without
    arrays: without `case_stage3` a case output's Stage-3 arrays stay in `root`) and "attribution_removed"
    (outputs an earlier export left that `attribution`, all | final | none, no longer chooses;
    eama/studies/attribution_export.py) and "policies_missing" (finished runs whose checkpoint built no
    policies.json, named on stderr)."""
    root, dest = Path(root), Path(dest)
    if dest.resolve() == root.resolve() or root.resolve() in dest.resolve().parents:
        raise ValueError(f"exporting {str(root)!r} into {str(dest)!r} would write into its own source; pick a "
                         "destination outside it (e.g. experiments/<campaign>)")
    runs = pool_runs(root)
    keep = weights_wanted(weights, [str(r.relative_to(root)) for r in runs])
    out: dict[str, list[str]] = {k: [] for k in ("exported", "unfinished", "without_weights", "replaced", "in_flight",
                                                 "behind", "broken",
                                                 "weights_removed", "attribution", "arrays_left_out",
                                                 "attribution_removed", "policies_missing")}
    from eama.studies.attribution_export import attributed_checkpoints, check_which, export_attribution

    check_which(attribution)  # before anything is written
    attributed = attributed_checkpoints(root, dest, attribution)
    for run in runs:
        rel = str(run.relative_to(root))
        if is_finished(run):
            if not (run / CHECKPOINT).is_file():
                out["without_weights"].append(rel)
                continue
            read = (*attributed.get((run.parent.name, run.name), ()), *attributed.get(("*", run.name), ()))
            _export_finished(run, dest / rel, rel, rel in keep, out, read)
            continue
        out["unfinished"].append(rel)
        if unfinished:
            _export_unfinished(run, dest / rel, rel, out)
    for study in sorted(root.glob("*/*/study.json")):
        rel = study.relative_to(root)
        if rel.parts[0] in ("runs", ".hydra", "attribution"):
            continue
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(study, dest / rel)
    out["attribution"], out["arrays_left_out"], out["attribution_removed"] = export_attribution(
        root, dest, case_stage3, attribution)
    return out
