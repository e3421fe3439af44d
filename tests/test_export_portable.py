"""Exports carry no machine's paths and name only files they hold (eama/studies/export.py, portable.py):
checked on a hand-built study root, and on every results file this repository tracks."""
import gzip
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from eama.schema.config import Config
from eama.storage.metrics_log import read_metrics
from eama.studies.portable import absolute_paths, is_absolute_path

ROOT = Path(__file__).resolve().parent.parent
# A file name as a path entry names one (summary.json's checkpoint, metrics, curves, video; meta.json's checkpoint).
NAMES_A_FILE = re.compile(r"(^\.$|\.(pt|csv|gz|png|mp4|gif|npz)$)")
# An absolute path inside text (report.md, summary.txt, crossplay.csv, a metrics file): a POSIX root folder or a drive.
TEXT_ABSOLUTE = re.compile(r"(?:^|[\s\"'(=\[`,:;])(/(?:work|home|tmp|root|Users|mnt|scratch|data|opt|srv|var|media)/"
                           r"|[A-Za-z]:[\\/][\w.-])", re.M)


def absolute_in_file(path: Path) -> list[str]:
    """Where `path` (a results file of any kind this project writes) holds an absolute path."""
    suffix = path.suffix
    if suffix == ".png":
        return []
    if suffix == ".pt":
        from eama.storage.checkpoint import read_file

        return absolute_paths(read_file(path))
    if suffix == ".npz":
        with np.load(path, allow_pickle=False) as z:
            return absolute_paths(json.loads(str(z["meta"]))) if "meta" in z.files else []
    text = gzip.decompress(path.read_bytes()).decode() if suffix == ".gz" else path.read_text(errors="replace")
    if suffix == ".json":
        return absolute_paths(json.loads(text))
    return [m.group(0).strip() for m in TEXT_ABSOLUTE.finditer(text)]


def named_files(folder: Path) -> list[tuple[Path, str]]:
    """(JSON file, value) for every string in the JSON files under `folder` that names a file or folder."""
    out = []

    def walk(v, f):
        if isinstance(v, dict):
            [walk(x, f) for x in v.values()]
        elif isinstance(v, list):
            [walk(x, f) for x in v]
        elif isinstance(v, str) and NAMES_A_FILE.search(v):
            out.append((f, v))

    for f in sorted(folder.rglob("*.json")):
        walk(json.loads(f.read_text()), f)
    return out


# ------------------------------------------------------------------ a hand-built study root
def _figure(path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(3, 2), dpi=80)
    x = np.linspace(0, 6, 200)
    for k in range(4):
        ax.plot(x, np.sin(x + k), label=f"curve {k}")
    ax.legend(fontsize=6)
    fig.savefig(path)
    plt.close(fig)


def _checkpoint(run: Path, cfg: Config) -> None:
    team = {"arch": "mlp", "model_kwargs": {}, "model_state": {"w": torch.arange(3.0)},
            "init_model_state": {"w": torch.zeros(3)}, "optimizer_state": {"state": {}, "param_groups": [{"lr": 1e-3}]}}
    ck = {"format": "eama-checkpoint-v1", "scenario": "3a2b", "num_ants": 3, "num_bugs": 2, "config": cfg.to_dict(),
          "teams": {"ants": dict(team), "bugs": dict(team)}, "counters": {"epoch": 4, "frames": 256},
          "rng": {"torch": torch.zeros(4, dtype=torch.uint8)}, "run_dir": str(run),
          "carry": {"phase_index": 0, "env": {"physics": torch.zeros(2, 3)}}}  # episodes in flight (a resume's)
    torch.save(ck, run / "checkpoints" / "last.pt")


def make_run(root: Path, name: str, finished: bool = True) -> Path:
    """A run as a study trains it: every recorded path absolute, under the pool folder."""
    run = root / "runs" / "3a2b" / name
    (run / "checkpoints").mkdir(parents=True)
    cfg = Config()
    cfg.run_dir = str(run)
    cfg.study.root = str(root)  # as a sweep records study.root=/abs/path given on its command line
    (run / "config.json").write_text(json.dumps(cfg.to_dict(), indent=1))
    (run / "provenance.json").write_text(json.dumps({"sessions": [{"commit": "abc", "host": "vm", "cores": 2}]}))
    rows = ["epoch,frames,phase,name,value"] + [f"{e},{64 * e},stage1,collection/ants_win_rate,{e / 10}" for e in (1, 2)]
    (run / "metrics.csv").write_text("\r\n".join(rows) + "\r\n")
    _checkpoint(run, cfg)
    if finished:
        _figure(run / "curves.png")
        _figure(run / "episode_strip.png")
        ck = run / "checkpoints"
        (run / "summary.json").write_text(json.dumps({
            "run_dir": str(run), "phases": [{"name": p, "checkpoint": str(ck / f"{p}.pt"), "eval": {"eval/episodes": 2}}
                                            for p in ("stage1", "stage2")],
            "checkpoint": str(ck / "last.pt"), "metrics": str(run / "metrics.csv"), "counters": {"epoch": 4},
            "curves": str(run / "curves.png"),
            "video": {"strip": str(run / "episode_strip.png"), "video": str(run / "episode.mp4")},
            "code": {"commit": "abc", "dirty": True, "changes": ["?? chain.log"]}}, indent=1))
    return run


def make_attribution(root: Path, run: Path, checkpoint: str = "last.pt", folder: str = "aggregate") -> Path:
    out = root / "attribution" / run.name / folder
    out.mkdir(parents=True)
    meta = {"config": {"checkpoint": str(run / "checkpoints" / checkpoint), "mode": "aggregate", "out": str(out)},
            "checkpoint_path": str(run / "checkpoints" / checkpoint), "scenario": "3a2b", "num_ants": 3, "num_bugs": 2}
    (out / "meta.json").write_text(json.dumps(meta))
    np.savez_compressed(out / "attribution_aggregate.npz", stage1=np.arange(6.0).reshape(2, 3),
                        meta=np.array(json.dumps(meta)))
    (out / "summary.txt").write_text("Ant0: Stage 1 top w_11\n")
    _figure(out / "stage1.png")
    return out


@pytest.fixture
def root(tmp_path):
    root = tmp_path / "studies"
    done = make_run(root, "mat-cur_vs_mat-cur-s0")
    make_run(root, "mlp-cur_vs_mat-cur-s0")
    make_run(root, "mat-cur_vs_mat-cur-s1", finished=False)
    make_attribution(root, done)
    study = root / "arch_robustness" / "3a2b"
    study.mkdir(parents=True)
    (study / "study.json").write_text(json.dumps({
        "format": "eama-study-v1", "study": "arch_robustness", "title": "t", "opponent": "o", "scenario": "3a2b",
        "conditions": {"mat-cur_vs_mat-cur": "MAT ants", "mlp-cur_vs_mat-cur": "MLP ants"}, "experiment": "laptop",
        "pool": "../../runs/3a2b"}))
    return root


def test_an_export_names_only_files_it_holds_and_no_machines_folder(root, tmp_path):
    from eama.studies.export import export

    dest = tmp_path / "export"
    out = export(root, dest, unfinished=True, weights=["mat-cur_vs_mat-cur-s0"])
    assert out["exported"] == ["runs/3a2b/mat-cur_vs_mat-cur-s0", "runs/3a2b/mlp-cur_vs_mat-cur-s0"]
    assert out["in_flight"] == ["runs/3a2b/mat-cur_vs_mat-cur-s1"] and out["attribution"] == [
        "attribution/mat-cur_vs_mat-cur-s0/aggregate"]
    files = sorted(p for p in dest.rglob("*") if p.is_file())
    assert [str(p.relative_to(dest)) for p in files if absolute_in_file(p)] == []
    assert named_files(dest) and [(str(f.relative_to(dest)), v) for f, v in named_files(dest)
                                  if not (f.parent / v).exists()] == []
    kept, plain = dest / out["exported"][0], dest / out["exported"][1]
    s = json.loads((kept / "summary.json").read_text())
    # by hand: the folder itself ".", what was exported by its relative path, what was not (the stage
    # checkpoints, the video) null; the training's own record (its dirty tree's changes) as it was
    assert (s["run_dir"], s["checkpoint"], s["metrics"], s["curves"]) == (".", "checkpoints/last.pt", "metrics.csv.gz",
                                                                          "curves.png")
    assert s["video"] == {"strip": "episode_strip.png", "video": None} and [p["checkpoint"] for p in s["phases"]] == [None, None]
    assert s["code"]["changes"] == ["?? chain.log"] and s["phases"][0]["eval"] == {"eval/episodes": 2}
    assert json.loads((plain / "summary.json").read_text())["checkpoint"] is None and not (plain / "checkpoints").exists()
    cfg = json.loads((kept / "config.json").read_text())
    assert cfg["run_dir"] == "." and cfg["study"]["root"] == "../../.."  # the export's root, above runs/3a2b/<run>
    ck = torch.load(kept / "checkpoints" / "last.pt", weights_only=True)
    assert ck["config"]["study"]["root"] == "../../.."
    assert ck["run_dir"] == ck["config"]["run_dir"] == "." and all("optimizer_state" not in e for e in ck["teams"].values())
    assert "carry" not in ck  # the final weights carry no episodes in flight
    whole = torch.load(dest / out["in_flight"][0] / "checkpoints" / "last.pt", weights_only=True)
    assert whole["run_dir"] == "." and all("optimizer_state" in e for e in whole["teams"].values())  # resume state
    assert torch.equal(whole["carry"]["env"]["physics"], torch.zeros(2, 3))  # and its episodes in flight
    flight = dest / out["in_flight"][0]  # its metrics compact: the same values as logged
    assert not (flight / "metrics.csv").exists() and read_metrics(flight) == read_metrics(root / out["in_flight"][0])
    # the attribution: its folder ".", the checkpoint the exported weights, relative to it; the arrays' values
    # as they were, stored as float32 (and said)
    att = dest / out["attribution"][0]
    meta = json.loads((att / "meta.json").read_text())
    assert meta["config"]["out"] == "." and meta["checkpoint_path"] == meta["config"]["checkpoint"] == \
        "../../../runs/3a2b/mat-cur_vs_mat-cur-s0/checkpoints/last.pt"
    with np.load(att / "attribution_aggregate.npz") as z:
        assert np.array_equal(z["stage1"], np.arange(6.0).reshape(2, 3)) and json.loads(str(z["meta"])) == meta
        assert z["stage1"].dtype == np.float32 and meta["stored_dtype"] == "float32"
    from eama.analysis.attribution_claims import find_outputs

    assert find_outputs(dest) == {("3a2b", "mat-cur_vs_mat-cur-s0", "aggregate"): att}
    # status reads the export (its wide metrics, the study.json copied beside the runs) as it reads the root
    from eama.studies.progress import campaign_status

    def states(where):
        (entry,) = campaign_status([where])
        return {(r["matchup"], seed): st["state"] for r in entry["rows"] for seed, st in r["runs"].items()}

    assert states(dest) == states(root) == {("mat-cur_vs_mat-cur", 0): "finished", ("mat-cur_vs_mat-cur", 1): "stopped",
                                            ("mlp-cur_vs_mat-cur", 0): "finished", ("mlp-cur_vs_mat-cur", 1): "missing"}


def test_export_figures_are_palette_pngs_that_look_the_same(root, tmp_path):
    from PIL import Image

    from eama.studies.export import export

    export(root, tmp_path / "export")
    src = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0" / "curves.png"
    there = tmp_path / "export" / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0" / "curves.png"
    assert there.stat().st_size < src.stat().st_size
    with Image.open(src) as a, Image.open(there) as b:
        assert b.mode == "P" and a.size == b.size
        diff = np.abs(np.asarray(a.convert("RGB"), dtype=float) - np.asarray(b.convert("RGB"), dtype=float))
    assert diff.mean() < 2.0  # of 255: no visible change
    first = there.read_bytes()
    export(root, tmp_path / "export")
    assert there.read_bytes() == first  # the same source, the same bytes: git sees no change


def test_weights_go_only_where_asked_and_an_earlier_exports_weights_are_removed_and_listed(root, tmp_path):
    from eama.studies.export import export

    dest = tmp_path / "export"
    first = export(root, dest)
    assert first["weights_removed"] == []  # default: none
    # these hand-made checkpoints build no model (their weights fit none): no policies.json, each run listed
    assert first["policies_missing"] == ["runs/3a2b/mat-cur_vs_mat-cur-s0", "runs/3a2b/mlp-cur_vs_mat-cur-s0"]
    assert not list(dest.rglob("policies.json"))
    assert not list(dest.glob("runs/*/*/checkpoints/last.pt"))
    out = export(root, dest, weights="all")
    assert sorted(p.parts[-3] for p in dest.glob("runs/*/*/checkpoints/last.pt")) == [
        "mat-cur_vs_mat-cur-s0", "mlp-cur_vs_mat-cur-s0"] and out["weights_removed"] == []
    out = export(root, dest, weights=["runs/3a2b/mlp-cur_vs_mat-cur-s0"])
    assert out["weights_removed"] == ["runs/3a2b/mat-cur_vs_mat-cur-s0/checkpoints/last.pt"]
    assert json.loads((dest / "runs/3a2b/mat-cur_vs_mat-cur-s0/summary.json").read_text())["checkpoint"] is None
    with pytest.raises(ValueError, match=r"weights=mat-cur_vs_mlp-cur-s9: \['mat-cur_vs_mlp-cur-s9'\] name no run"):
        export(root, dest, weights=["mat-cur_vs_mlp-cur-s9"])


def test_an_output_of_another_checkpoint_exports_that_checkpoints_weights_with_the_runs(root, tmp_path):
    """An attribution of stage1.pt (attribution/<run>/aggregate@stage1/): the run's weights bring stage1.pt's
    too (without optimiser states), each output names the file it read, the summary's stage 1 names it;
    weights=none takes both out again and the outputs name none."""
    from eama.storage.checkpoint import read_file
    from eama.studies.export import export

    run = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    shutil.copy2(run / "checkpoints" / "last.pt", run / "checkpoints" / "stage1.pt")
    make_attribution(root, run, checkpoint="stage1.pt", folder="aggregate@stage1")
    dest = tmp_path / "export"
    out = export(root, dest, weights="all")
    weights = dest / "runs" / "3a2b" / run.name / "checkpoints"
    assert sorted(p.name for p in weights.iterdir()) == ["last.pt", "stage1.pt"]  # the MLP run: no stage1.pt asked
    assert sorted(p.name for p in (dest / "runs/3a2b/mlp-cur_vs_mat-cur-s0/checkpoints").iterdir()) == ["last.pt"]
    assert "optimizer_state" not in read_file(weights / "stage1.pt")["teams"]["ants"]
    assert sorted(out["attribution"]) == [f"attribution/{run.name}/aggregate", f"attribution/{run.name}/aggregate@stage1"]
    for folder, name in (("aggregate", "last.pt"), ("aggregate@stage1", "stage1.pt")):
        target = dest / "attribution" / run.name / folder
        with np.load(target / "attribution_aggregate.npz") as z:
            inside = json.loads(str(z["meta"]))
        for meta in (json.loads((target / "meta.json").read_text()), inside):
            assert (target / meta["checkpoint_path"]).resolve() == (weights / name).resolve()
            assert meta["config"]["checkpoint"] == meta["checkpoint_path"]
    phases = json.loads((dest / "runs" / "3a2b" / run.name / "summary.json").read_text())["phases"]
    assert [p["checkpoint"] for p in phases] == ["checkpoints/stage1.pt", None]  # stage2.pt: not exported
    out = export(root, dest)
    assert sorted(out["weights_removed"]) == [f"runs/3a2b/mat-cur_vs_mat-cur-s0/checkpoints/{n}" for n in ("last.pt", "stage1.pt")
                                              ] + ["runs/3a2b/mlp-cur_vs_mat-cur-s0/checkpoints/last.pt"]
    assert not (dest / "runs" / "3a2b" / run.name / "checkpoints").exists()
    assert json.loads((dest / "attribution" / run.name / "aggregate@stage1" / "meta.json").read_text())["checkpoint_path"] is None


def test_the_attribution_option_exports_the_outputs_it_names_and_takes_the_others_out(root, tmp_path):
    """attribution=final: the <mode>/ outputs only (an earlier export's aggregate@stage1/ removed and listed,
    stage1.pt's weights not copied); none: no output; a bad value stops before anything is written."""
    from eama.studies.export import export

    run = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    shutil.copy2(run / "checkpoints" / "last.pt", run / "checkpoints" / "stage1.pt")
    make_attribution(root, run, checkpoint="stage1.pt", folder="aggregate@stage1")
    dest = tmp_path / "export"
    assert len(export(root, dest)["attribution"]) == 2
    out = export(root, dest, weights="all", attribution="final")
    assert out["attribution"] == [f"attribution/{run.name}/aggregate"]
    assert out["attribution_removed"] == [f"attribution/{run.name}/aggregate@stage1"]
    assert sorted(p.name for p in (dest / "attribution" / run.name).iterdir()) == ["aggregate"]
    assert sorted(p.name for p in (dest / "runs" / "3a2b" / run.name / "checkpoints").iterdir()) == ["last.pt"]
    out = export(root, dest, attribution="none")
    assert out["attribution"] == [] and out["attribution_removed"] == [f"attribution/{run.name}/aggregate"]
    assert not (dest / "attribution" / run.name).exists()  # no empty folder left
    for attributed in (True, False):  # a root without outputs checks the option too
        if not attributed:
            shutil.rmtree(root / "attribution")
        with pytest.raises(ValueError, match=r"attribution=latest: expected one of all, final, none"):
            export(root, tmp_path / "never", attribution="latest")
        assert not (tmp_path / "never").exists()


def test_the_export_removes_only_what_an_export_wrote(root, tmp_path):
    """An output eama.attribute wrote into the export itself, and a checkpoint put beside the exported weights
    by hand, survive the removals of attribution=final and of weights no longer asked for."""
    from eama.studies.export import export

    dest = tmp_path / "export"
    export(root, dest, weights="all")
    run = dest / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    mine = make_attribution(dest, run, checkpoint="stage2.pt", folder="aggregate@stage2")  # config.out: its own folder
    torch.save({"format": "eama-checkpoint-v1", "run_dir": "/elsewhere"}, run / "checkpoints" / "mine.pt")
    out = export(root, dest, weights="all", attribution="final")
    assert out["attribution_removed"] == [] and (mine / "meta.json").is_file()
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.pt", "mine.pt"]


def test_an_exported_output_names_its_checkpoint_when_exported_again_or_left_behind(root, tmp_path):
    """An aggregate@stage1 exported without weights (its checkpoint recorded as null) and exported again from
    that export with them still names stage1.pt; an output its root no longer has, left in the export, names
    the weights the export holds now (stage1.pt kept for it, null once weights=none takes them)."""
    from eama.studies.export import export

    run = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    shutil.copy2(run / "checkpoints" / "last.pt", run / "checkpoints" / "stage1.pt")
    make_attribution(root, run, checkpoint="stage1.pt", folder="aggregate@stage1")
    first = tmp_path / "first"
    export(root, first)  # no weights: every checkpoint recorded as null
    out = first / "attribution" / run.name / "aggregate@stage1"
    assert json.loads((out / "meta.json").read_text())["checkpoint_path"] is None
    (first / "runs" / "3a2b" / run.name / "checkpoints").mkdir()
    for name in ("last.pt", "stage1.pt"):  # the weights back, as restore_weights.sh brings them
        shutil.copy2(run / "checkpoints" / name, first / "runs" / "3a2b" / run.name / "checkpoints" / name)
    again = tmp_path / "again"
    export(first, again, weights="all")
    meta = json.loads((again / "attribution" / run.name / "aggregate@stage1" / "meta.json").read_text())
    assert meta["checkpoint_path"] == f"../../../runs/3a2b/{run.name}/checkpoints/stage1.pt"
    assert (again / "runs" / "3a2b" / run.name / "checkpoints" / "stage1.pt").is_file()
    dest = tmp_path / "dest"
    export(root, dest, weights="all")
    shutil.rmtree(root / "attribution" / run.name / "aggregate@stage1")  # the root lost it; the export keeps it
    export(root, dest, weights="all")
    kept = dest / "attribution" / run.name / "aggregate@stage1"
    assert (dest / "runs" / "3a2b" / run.name / "checkpoints" / "stage1.pt").is_file()
    assert json.loads((kept / "meta.json").read_text())["checkpoint_path"] == f"../../../runs/3a2b/{run.name}/checkpoints/stage1.pt"
    export(root, dest)
    with np.load(kept / "attribution_aggregate.npz") as z:
        inside = json.loads(str(z["meta"]))
    for meta in (json.loads((kept / "meta.json").read_text()), inside):
        assert meta["checkpoint_path"] is None and meta["config"]["checkpoint"] is None


def test_a_run_name_in_two_scenarios_gets_the_weights_its_own_scenarios_output_read(root, tmp_path):
    from eama.studies.export import export

    run = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    twin = root / "runs" / "2a1b" / run.name
    shutil.copytree(run, twin)
    for r in (run, twin):
        shutil.copy2(r / "checkpoints" / "last.pt", r / "checkpoints" / "stage1.pt")
    make_attribution(root, run, checkpoint="stage1.pt", folder="aggregate@stage1")  # its meta: scenario 3a2b
    dest = tmp_path / "export"
    export(root, dest, weights="all")
    assert (dest / "runs" / "3a2b" / run.name / "checkpoints" / "stage1.pt").is_file()
    assert not (dest / "runs" / "2a1b" / run.name / "checkpoints" / "stage1.pt").exists()
    meta = json.loads((dest / "attribution" / run.name / "aggregate" / "meta.json").read_text())
    assert meta["checkpoint_path"] == f"../../../runs/3a2b/{run.name}/checkpoints/last.pt"  # not null for two


def test_an_export_copied_back_reads_its_paths_from_where_it_lies(root, tmp_path):
    """A finished export copied into a study root (to continue a campaign): the summary it hands on names
    the files where they lie now."""
    from eama.storage.run_folder import relocate_summary
    from eama.studies.export import export

    export(root, tmp_path / "export", weights="all")
    run = tmp_path / "export" / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    s = relocate_summary(json.loads((run / "summary.json").read_text()), run)
    assert s["run_dir"] == str(run) and s["checkpoint"] == str(run / "checkpoints" / "last.pt")
    assert s["video"] == {"strip": str(run / "episode_strip.png"), "video": None}


def test_a_run_moved_between_sessions_exports_without_either_folder(root, tmp_path):
    """A run begun in one folder and finished in another (a campaign moved to a new worktree): config.json
    keeps the first folder, summary.json and the checkpoint name the second; the export holds neither."""
    from eama.studies.export import export

    run = root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    first = "/elsewhere/wt-old/studies/runs/3a2b/mat-cur_vs_mat-cur-s0"
    cfg = json.loads((run / "config.json").read_text())
    cfg.update(run_dir=first, resume=str(run))  # as a resume in the new folder writes it: config from the checkpoint
    cfg["study"]["root"] = first.rsplit("/runs/", 1)[0]  # and the study root it was launched with
    (run / "config.json").write_text(json.dumps(cfg, indent=1))
    ck = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    ck["config"]["run_dir"] = first
    torch.save(ck, run / "checkpoints" / "last.pt")
    export(root, tmp_path / "export", weights="all")
    out = tmp_path / "export" / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    got = json.loads((out / "config.json").read_text())
    assert (got["run_dir"], got["resume"], got["study"]["root"]) == (".", ".", "../../..")
    assert absolute_in_file(out / "summary.json") == [] and absolute_in_file(out / "checkpoints" / "last.pt") == []
    assert json.loads((out / "summary.json").read_text())["run_dir"] == "."


def test_is_absolute_path_knows_posix_roots_drives_and_shares():
    assert all(is_absolute_path(s) for s in ("/work/x", "/tmp", "C:\\runs\\x", "d:/x", "\\\\host\\share"))
    assert not any(is_absolute_path(s) for s in (".", "runs/x", "checkpoints/last.pt", "collection/ants/reward", "/ ", ""))


# ------------------------------------------------------------------ what this repository tracks
def _tracked(prefixes: tuple[str, ...]) -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "-z", *prefixes], cwd=ROOT, capture_output=True, check=True).stdout
        return [ROOT / p for p in out.decode().split("\0") if p]
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: every file under them
        return sorted(p for pre in prefixes for p in (ROOT / pre).rglob("*") if p.is_file())


def test_no_committed_result_holds_an_absolute_path():
    # results, not the code that makes them (a script may default to /tmp): a campaign's files
    files = [p for p in _tracked(("experiments", "docs/results", "docs/results.md")) if p.is_file()
             and p.suffix not in (".py", ".sh")]
    assert files
    bad = {str(p.relative_to(ROOT)): hits[:2] for p in files if (hits := absolute_in_file(p))}
    shown = dict(list(bad.items())[:5])
    assert bad == {}, f"{len(bad)} committed file(s) hold absolute paths (export them with eama.results), e.g. {shown}"


def test_small_png_in_place_shrinks_a_png_and_leaves_other_files_alone(tmp_path):
    """Reports call small_png(path, path) after savefig: a PNG becomes its palette copy (once: again, the same
    bytes); a figure saved as PDF is left as it is, not copied onto itself."""
    from PIL import Image

    from eama.utils.images import small_png

    png, pdf = tmp_path / "f.png", tmp_path / "f.pdf"
    _figure(png)
    _figure(pdf)
    before, pdf_bytes = png.stat().st_size, pdf.read_bytes()
    assert small_png(png, png) == png and png.stat().st_size < before
    with Image.open(png) as im:
        assert im.mode == "P"
    once = png.read_bytes()
    small_png(png, png)
    assert png.read_bytes() == once
    assert small_png(pdf, pdf) == pdf and pdf.read_bytes() == pdf_bytes


def test_save_figure_writes_what_savefig_then_small_png_would(tmp_path):
    """The report's and cross-play's save: a PNG, byte for byte the palette copy of matplotlib's own file
    (written once, from memory); a PDF as matplotlib writes it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eama.utils.images import save_figure, small_png

    fig, ax = plt.subplots(figsize=(3, 2), dpi=80)
    ax.plot(np.sin(np.linspace(0, 6, 200)))
    fig.savefig(tmp_path / "raw.png", dpi=100)
    small_png(tmp_path / "raw.png", tmp_path / "two_steps.png")
    assert save_figure(fig, tmp_path / "one.png", dpi=100) == tmp_path / "one.png"
    assert (tmp_path / "one.png").read_bytes() == (tmp_path / "two_steps.png").read_bytes()
    save_figure(fig, tmp_path / "f.pdf")
    assert (tmp_path / "f.pdf").read_bytes()[:5] == b"%PDF-"
    plt.close(fig)
    assert not list(tmp_path.glob(".*.tmp"))


def test_every_committed_figure_of_a_campaign_is_a_palette_png():
    """Exports, reports and cross-play write palette PNGs (eama.utils.images.small_png): a third of the bytes
    of matplotlib's RGBA in every clone."""
    from PIL import Image

    pngs = [p for p in _tracked(("experiments",)) if p.suffix == ".png" and p.is_file()]
    assert pngs
    rgba = []
    for p in pngs:
        with Image.open(p) as im:
            if im.mode != "P":
                rgba.append(str(p.relative_to(ROOT)))
    assert rgba == [], f"{len(rgba)} committed figure(s) are not palette PNGs, e.g. {rgba[:3]}"


def test_every_committed_export_names_only_files_it_holds():
    tracked = set(_tracked(("experiments",)))
    named = [(f, v) for f, v in named_files(ROOT / "experiments") if f in tracked]
    assert named  # summaries name their metrics and figures
    missing = [(str(f.relative_to(ROOT)), v) for f, v in named if not (f.parent / v).exists()]
    assert missing == [], f"{len(missing)} path(s) name files that are not there, e.g. {missing[:5]}"


def test_only_an_absolute_folder_above_a_run_becomes_relative():
    """A study root recorded as /abs/root above /abs/root/runs/3a2b/x is the export's root ("../../.."); a
    relative setting that happens to spell an ancestor ("runs", the runs_root of a launch directory) is no
    path in the export and stays; a folder further up than the export holds is left alone."""
    from eama.studies.portable import _under

    run = "/w/root/runs/3a2b/x"
    assert _under("/w/root", run) == "../../.." and _under("/w/root/runs", run) == "../.."
    assert _under("/w", run) is None and _under("runs", "runs/3a2b/x") is None and _under("runs/3a2b", "runs/3a2b/x") is None
    assert _under("/w/root/runs/3a2b/x/checkpoints/last.pt", run) == "checkpoints/last.pt"


@pytest.mark.parametrize("compact", [True, False])
def test_a_run_holding_only_compact_metrics_is_exported_with_them(tmp_path, compact):
    """An export of a run in flight, copied into a pool and exported again before any resume, holds only
    metrics.csv.gz: it goes as it is (and an older raw file in the target goes), so the resume finds its rows."""
    from eama.storage.metrics_log import COMPACT, write_compact
    from eama.studies.export import copy_run_files

    src, run, target = tmp_path / "src", tmp_path / "run", tmp_path / "target"
    for d in (src, run, target):
        d.mkdir()
    (src / "metrics.csv").write_text("epoch,frames,phase,name,value\n1,64,stage1,a,1.5\n2,128,stage1,a,2.5\n")
    write_compact(src / "metrics.csv", run / COMPACT)
    (target / "metrics.csv").write_text("epoch,frames,phase,name,value\n1,64,stage1,a,9\n")  # a stale raw copy
    copy_run_files(run, target, compact=compact)
    assert (target / COMPACT).read_bytes() == (run / COMPACT).read_bytes() and not (target / "metrics.csv").exists()
    assert read_metrics(target) == {"a": [(1, 1.5), (2, 2.5)]}


def make_case(root: Path, run: Path, rng) -> tuple[Path, dict]:
    """A case output of 2 snapshots, 3 ants (Stage 1 [s, agents, act, h, n, n], Stage 3 [s, h, n, n, d, obs])."""
    out = root / "attribution" / run.name / "case"
    out.mkdir(parents=True)
    meta = {"config": {"checkpoint": str(run / "checkpoints" / "last.pt"), "mode": "case", "out": str(out), "stage3": True},
            "checkpoint_path": str(run / "checkpoints" / "last.pt"), "scenario": "3a2b", "num_ants": 3, "num_bugs": 2}
    arrays = {"stage1": rng.random((2, 3, 8, 1, 3, 3)), "count_acting": np.ones((2, 3)),
              "stage3_via_q": rng.random((2, 1, 3, 3, 4, 156)), "stage3_via_k": rng.random((2, 1, 3, 3, 4, 156)),
              "stage3_gap": rng.random((2, 1, 3, 3, 4))}
    (out / "meta.json").write_text(json.dumps(meta))
    np.savez_compressed(out / "attribution_case.npz", **arrays, meta=np.array(json.dumps(meta)))
    return out, arrays


def test_case_stage3_false_leaves_only_the_cases_stage3_arrays_out_and_says_so(root, tmp_path):
    from eama.analysis.attribution_claims import ATTRIBUTION_CLAIMS, check, load_output
    from eama.studies.export import export

    src, arrays = make_case(root, root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0", np.random.default_rng(0))
    whole, slim = export(root, tmp_path / "whole"), export(root, tmp_path / "slim", case_stage3=False)
    case = "attribution/mat-cur_vs_mat-cur-s0/case"
    assert whole["arrays_left_out"] == [] and slim["arrays_left_out"] == [case]
    assert whole["attribution"] == slim["attribution"] == ["attribution/mat-cur_vs_mat-cur-s0/aggregate", case]
    with np.load(tmp_path / "whole" / case / "attribution_case.npz") as z:
        assert sorted(z.files) == sorted([*arrays, "meta"])
    with np.load(tmp_path / "slim" / case / "attribution_case.npz") as z:  # everything else, values as they were
        assert sorted(z.files) == sorted([k for k in arrays if k not in ("stage3_via_q", "stage3_via_k")] + ["meta"])
        assert all(np.allclose(z[k], arrays[k]) for k in z.files if k != "meta")
        inside = json.loads(str(z["meta"]))
    meta = json.loads((tmp_path / "slim" / case / "meta.json").read_text())
    assert meta == inside and meta["arrays_left_out"]["arrays"] == ["stage3_via_q", "stage3_via_k"]
    assert "arrays_left_out" not in json.loads((tmp_path / "whole" / case / "meta.json").read_text())
    with np.load(tmp_path / "slim" / "attribution/mat-cur_vs_mat-cur-s0/aggregate/attribution_aggregate.npz") as z:
        assert "stage1" in z.files  # an aggregate output is exported whole either way
    # the report's case claim (Fig. 7) reads the slim export as it reads the study root's output
    (claim,) = [c for c in ATTRIBUTION_CLAIMS if c.mode == "case"]
    assert check(claim, *load_output(tmp_path / "slim" / case)) == check(claim, *load_output(src))


def test_a_case_without_stage3_arrays_names_none_left_out(root, tmp_path):
    from eama.studies.export import export

    src, arrays = make_case(root, root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0", np.random.default_rng(1))
    meta = json.loads((src / "meta.json").read_text())
    np.savez_compressed(src / "attribution_case.npz", stage1=arrays["stage1"], meta=np.array(json.dumps(meta)))
    out = export(root, tmp_path / "slim", case_stage3=False)
    case = "attribution/mat-cur_vs_mat-cur-s0/case"
    assert out["arrays_left_out"] == [] and case in out["attribution"]
    assert "arrays_left_out" not in json.loads((tmp_path / "slim" / case / "meta.json").read_text())


def test_a_damaged_case_npz_is_named_and_the_other_outputs_exported(root, tmp_path, capsys):
    from eama.studies.export import export

    src, _ = make_case(root, root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0", np.random.default_rng(2))
    (src / "attribution_case.npz").write_bytes(b"not a zip")
    for case_stage3 in (False, True):
        out = export(root, tmp_path / f"export-{case_stage3}", case_stage3=case_stage3)
        assert out["attribution"] == ["attribution/mat-cur_vs_mat-cur-s0/aggregate"]
        assert f"{src / 'attribution_case.npz'}: not a valid .npz" in capsys.readouterr().err
        assert not (tmp_path / f"export-{case_stage3}" / "attribution/mat-cur_vs_mat-cur-s0/case").exists()  # nothing of it


def test_the_results_command_names_a_bad_attribution_option_in_one_line(root, tmp_path):
    from eama.results import main

    with pytest.raises(SystemExit, match=r"^eama.results: attribution=some: expected one of all, final, none$"):
        main([f"root={root}", f"dest={tmp_path / 'export'}", "attribution=some"])


def test_a_finished_run_without_its_weights_is_left_as_the_export_has_it_and_not_called_unfinished(root, tmp_path,
                                                                                                   capsys):
    """A study root rebuilt from an export to resume a campaign holds its finished runs without last.pt:
    exporting it again leaves their exported copies as they are (their policies.json could not be made
    again), lists them apart from the unfinished runs and says so; one the destination lacks is named."""
    from eama.results import main

    dest = tmp_path / "export"
    main([f"root={root}", f"dest={dest}"])
    copy = dest / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0"
    before = {p.name: p.read_bytes() for p in copy.iterdir() if p.is_file()}
    (root / "runs" / "3a2b" / "mat-cur_vs_mat-cur-s0" / "checkpoints" / "last.pt").unlink()
    (root / "runs" / "3a2b" / "mlp-cur_vs_mat-cur-s0" / "checkpoints" / "last.pt").unlink()
    shutil.rmtree(dest / "runs" / "3a2b" / "mlp-cur_vs_mat-cur-s0")
    capsys.readouterr()
    out = main([f"root={root}", f"dest={dest}"])
    assert out["without_weights"] == ["runs/3a2b/mat-cur_vs_mat-cur-s0", "runs/3a2b/mlp-cur_vs_mat-cur-s0"]
    assert out["unfinished"] == ["runs/3a2b/mat-cur_vs_mat-cur-s1"] and out["exported"] == []
    assert {p.name: p.read_bytes() for p in copy.iterdir() if p.is_file()} == before
    assert not (dest / "runs" / "3a2b" / "mlp-cur_vs_mat-cur-s0").exists()
    err = capsys.readouterr().err
    assert "1 unfinished left out: ['runs/3a2b/mat-cur_vs_mat-cur-s1']" in err
    assert (f"holds no copy of ['runs/3a2b/mlp-cur_vs_mat-cur-s0']: give each its checkpoints/last.pt in {root}"
            in err)
