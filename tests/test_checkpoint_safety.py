"""Checkpoint files: they cannot run code (every .pt eama reads goes through weights_only loading; a
planted payload is refused before it runs; old checkpoints, numpy RNG state arrays and all, still load),
and what goes wrong with one (a full disk, hand-edited model settings) is one line naming the file."""
import os
import random
import shlex
from pathlib import Path

import numpy as np
import pytest
import torch

from eama.storage.checkpoint import (
    FORMAT,
    CheckpointError,
    checkpoint_epoch,
    load_checkpoint,
    read_file,
    rng_state,
    save_checkpoint,
    set_rng_state,
)

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "experiments/laptop-2a1b/mat-authors-s0/checkpoints/last.pt"


class _Planted:
    """Pickles as a call of exec or of os.system: unpickling it would write the marker file. torch
    words the two refusals differently (os is a module it blocks outright)."""

    def __init__(self, marker: Path, call: str = "exec") -> None:
        self.marker, self.call = marker, call

    def __reduce__(self):
        if self.call == "system":
            return os.system, (f"echo ran > {shlex.quote(str(self.marker))}",)
        return exec, (f"open({str(self.marker)!r}, 'w').write('ran')",)


def _minimal(**extra) -> dict:
    return {"format": FORMAT, "scenario": "2a1b", "num_ants": 2, "num_bugs": 1, "config": {}, "teams": {}, **extra}


@pytest.mark.parametrize("call, named", [("exec", r"(builtins\.)?exec"), ("system", r"(posix|os)\.system")])
def test_a_planted_payload_is_refused_before_it_runs(tmp_path, call, named):
    marker = tmp_path / "ran.txt"
    path = tmp_path / "evil.pt"
    torch.save(_minimal(counters={"epoch": 3}, extra=_Planted(marker, call)), path)
    # The payload is real: an unrestricted load runs it.
    torch.load(path, weights_only=False)
    assert marker.read_text().strip() == "ran"
    marker.unlink()
    for load in (load_checkpoint, read_file, checkpoint_epoch):  # evaluate/attribute/cross-play/resume, and export
        with pytest.raises(CheckpointError, match=rf"holds code, not only data \(GLOBAL {named}\); refused") as err:
            load(path)
        assert "\n" not in str(err.value) and str(path) in str(err.value)
        assert not marker.exists()


def test_checkpoint_epoch_reads_the_counters_and_names_a_file_without_them(tmp_path):
    """The epoch without reading the weights (mmap): the same number a whole load gives, for the committed
    (older-format) checkpoint and a fresh one; a weights-only file is named, not a KeyError."""
    assert checkpoint_epoch(COMMITTED) == int(load_checkpoint(COMMITTED)["counters"]["epoch"])
    path = save_checkpoint(_minimal(counters={"epoch": 7}, w=torch.arange(6.0)), tmp_path / "run.pt")
    assert checkpoint_epoch(path) == 7
    legacy = tmp_path / "legacy.pt"  # torch's pre-1.6 format, which cannot be mapped: read whole
    torch.save(_minimal(counters={"epoch": 5}), legacy, _use_new_zipfile_serialization=False)
    assert checkpoint_epoch(legacy) == 5
    weights = save_checkpoint(_minimal(w=torch.ones(2)), tmp_path / "weights.pt")
    with pytest.raises(CheckpointError, match=r"weights.pt' has no counters.epoch: it holds weights") as err:
        checkpoint_epoch(weights)
    assert "\n" not in str(err.value)


def test_a_file_that_is_not_a_checkpoint_is_named(tmp_path):
    path = tmp_path / "notes.pt"
    path.write_text("not a torch file")
    with pytest.raises(CheckpointError, match=r"notes.pt' is corrupt or not a torch file") as err:
        load_checkpoint(path)
    assert "\n" not in str(err.value)


def test_new_rng_states_are_plain_data_and_restore_every_stream(tmp_path):
    np.random.seed(7)
    random.seed(7)
    torch.manual_seed(7)
    np.random.rand(5)  # move every stream off its seed
    random.random()
    state = rng_state()
    expect = (np.random.rand(4), [random.random() for _ in range(3)], torch.rand(2), np.random.randn())
    path = tmp_path / "last.pt"
    torch.save(_minimal(rng=state), path)
    loaded = torch.load(path, weights_only=True)  # no allowlist needed
    np.random.seed(0)
    random.seed(0)
    torch.manual_seed(0)
    set_rng_state(loaded["rng"])
    got = (np.random.rand(4), [random.random() for _ in range(3)], torch.rand(2), np.random.randn())
    assert np.array_equal(got[0], expect[0]) and got[1] == expect[1] and torch.equal(got[2], expect[2])
    assert got[3] == expect[3]


def test_old_rng_states_still_load_and_restore(tmp_path):
    """Checkpoints written before plain RNG states stored numpy's and python's own tuples."""
    np.random.seed(3)
    random.seed(3)
    old = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    expect = (np.random.rand(3), random.random())
    path = tmp_path / "old.pt"
    torch.save(_minimal(rng=old), path)
    ck = load_checkpoint(path)
    set_rng_state(ck["rng"])
    assert np.array_equal(np.random.rand(3), expect[0]) and random.random() == expect[1]


@pytest.mark.skipif(not COMMITTED.is_file(), reason="the committed checkpoint is not in this tree")
def test_committed_checkpoints_load_safely():
    ck = load_checkpoint(COMMITTED)
    assert ck["scenario"] == "2a1b" and set(ck["teams"]) == {"ants", "bugs"}
    assert isinstance(ck["rng"]["numpy"], tuple)  # the old format, through the numpy allowlist
    every = sorted(ROOT.glob("experiments/**/*.pt"))
    for path in every:  # numpy number scalars in older phase results load too
        assert read_file(path)["format"] == FORMAT, path


def test_saved_checkpoints_hold_plain_data_only(tmp_path):
    """numpy numbers and arrays in a payload (formation metrics) are stored as Python numbers and
    tensors: the file loads with weights_only and no allowlist; an object array is refused."""
    path = tmp_path / "last.pt"
    payload = _minimal(phase_results=[{"eval": {"eval/formation/spacing": np.float64(1.5), "n": np.int64(3)}}],
                       grid=np.arange(4, dtype=np.float32), rng=rng_state())
    save_checkpoint(payload, path)
    ck = torch.load(path, weights_only=True)
    ev = ck["phase_results"][0]["eval"]
    assert type(ev["eval/formation/spacing"]) is float and ev["eval/formation/spacing"] == 1.5 and ev["n"] == 3
    assert torch.equal(ck["grid"], torch.arange(4, dtype=torch.float32))
    objects = tmp_path / "objects.pt"
    torch.save(_minimal(extra=np.array([{"a": 1}], dtype=object)), objects)
    with pytest.raises(CheckpointError, match="holds code, not only data"):
        read_file(objects)


def test_a_full_disk_is_one_line_naming_the_file_and_the_last_good_checkpoint(tmp_path, monkeypatch):
    import eama.storage.checkpoint as ckmod

    path = tmp_path / "checkpoints" / "last.pt"
    save_checkpoint(_minimal(counters={"epoch": 1}), path)
    good = path.read_bytes()

    def full(obj, f, *a, **k):
        f.write(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ckmod.torch, "save", full)
    with pytest.raises(CheckpointError) as err:
        save_checkpoint(_minimal(counters={"epoch": 2}), path)
    msg = str(err.value)
    assert msg == (f"could not write checkpoint {str(path)!r} (No space left on device); the last good checkpoint "
                   f"{str(path)!r} is left as it was")
    assert err.value.__cause__ is None and err.value.__suppress_context__  # one error, not a chain of three
    assert path.read_bytes() == good and sorted(p.name for p in path.parent.iterdir()) == ["last.pt"]


@pytest.mark.skipif(not COMMITTED.is_file(), reason="the committed checkpoint is not in this tree")
def test_model_kwargs_that_do_not_fit_the_weights_name_the_file_and_team():
    from eama.evaluation.play import load_team_actor
    from eama.storage.checkpoint import team_model

    ck = load_checkpoint(COMMITTED)
    entry = dict(ck["teams"]["bugs"])
    entry["model_kwargs"] = {**entry["model_kwargs"], "d_model": 32}  # hand-edited: the weights are d_model 64
    ck["teams"] = {**ck["teams"], "bugs": entry}
    for load in (team_model, load_team_actor):  # cross-play and attribution build teams through team_model too
        with pytest.raises(CheckpointError, match=rf"checkpoint '{COMMITTED}' team 'bugs': its model_state does not fit "
                                                  r"the 'mat' model its model_kwargs build \(") as err:
            load(ck, "bugs")
        assert "\n" not in str(err.value) and "size mismatch" in str(err.value)
