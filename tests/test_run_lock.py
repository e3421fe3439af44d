"""One writer per run folder: a second start or resume is refused in one line naming the holder, before
it writes or removes anything; the lock of a dead holder is taken over."""
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from eama.schema.config import Config
from eama.storage.locks import WRITER_LOCK, RunLockedError, WriterLock
from eama.storage.run_folder import make_run_dir

ROOT = Path(__file__).resolve().parents[1]
HOLD = ("import sys, time; from eama.storage.locks import WriterLock; lock = WriterLock(sys.argv[1]); "
        "print('held', flush=True); time.sleep(120)")


@pytest.fixture
def holder(tmp_path):
    """A separate process holding the writer lock of tmp_path/run (fcntl locks are per process)."""
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(run)], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert proc.stdout.readline().strip() == "held"
        yield run, proc
    finally:
        proc.kill()
        proc.wait()


def test_a_second_writer_is_refused_naming_the_holder(holder):
    run, proc = holder
    stale = run / "checkpoints" / ".last.pt.abc.tmp"  # the holder's checkpoint being written
    stale.write_bytes(b"in flight")
    cfg = Config()
    with pytest.raises(RunLockedError, match=rf"run folder '{run}' is being trained by another process "
                                             rf"\(host \S+ pid {proc.pid} since ") as err:
        make_run_dir(cfg, {"_path": str(run / "checkpoints" / "last.pt")})  # as a resume= of that run would
    assert "\n" not in str(err.value)
    assert stale.read_bytes() == b"in flight"  # nothing of the holder's was removed
    from eama.studies.progress import run_state

    assert run_state(run)["state"] == "running"  # status sees the writer (not only a sweep's lock)


def test_the_lock_of_a_dead_holder_is_taken_over(holder):
    run, proc = holder
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    lock = WriterLock(run)  # the kernel freed the dead process's lock; the file names the new holder
    assert f"pid {os.getpid()} " in (run / WRITER_LOCK).read_text()
    lock.release()
    WriterLock(run).release()  # released: taken again at once


def test_make_run_dir_holds_the_lock_until_released(tmp_path):
    cfg = Config()
    cfg.run_dir = str(tmp_path / "fresh")
    run, lock = make_run_dir(cfg, None)
    probe = subprocess.run([sys.executable, "-c", HOLD.replace("time.sleep(120)", "pass"), str(run)], cwd=ROOT,
                           capture_output=True, text=True)
    assert probe.returncode != 0 and "is being trained by another process" in probe.stderr
    lock.release()
    probe = subprocess.run([sys.executable, "-c", HOLD.replace("time.sleep(120)", "pass"), str(run)], cwd=ROOT,
                           capture_output=True, text=True)
    assert probe.returncode == 0 and probe.stdout.strip() == "held"


def test_a_corrupt_last_pt_does_not_block_resuming_an_intact_checkpoint_named_explicitly(smoke_run, tmp_path, capsys):
    import shutil

    from eama.storage.run_folder import load_resumable

    src = Path(smoke_run("scenario=2a1b", "arch=mlp")["run_dir"])
    run = tmp_path / "copy"
    shutil.copytree(src, run)
    (run / "checkpoints" / "last.pt").write_bytes(b"torn by a full disk")
    ck = load_resumable(str(run / "checkpoints" / "stage2.pt"))
    assert ck["_path"].endswith("stage2.pt") and ck["counters"]["epoch"] > 0
    err = capsys.readouterr().err
    assert "last.pt' is unreadable (checkpoint " in err and "resuming from" in err and "stage2.pt' as asked" in err


def test_a_resume_overtaken_while_it_started_is_refused_and_lets_go(smoke_run, tmp_path):
    """The run's previous writer, stopping after a SIGTERM, saves a later last.pt after this resume read
    its checkpoint and before it takes the lock: the resume stops (it would train those epochs again and
    drop their rows), changes nothing and frees the lock."""
    import shutil

    import torch

    from eama.storage.checkpoint import CheckpointError, read_file
    from eama.storage.run_folder import load_resumable

    src = Path(smoke_run("scenario=2a1b", "arch=mlp")["run_dir"])
    run = tmp_path / "copy"
    shutil.copytree(src, run)
    ck = load_resumable(str(run))
    later = read_file(run / "checkpoints" / "last.pt")  # what the stopping writer saves on its way out
    later["counters"]["epoch"] = ck["counters"]["epoch"] + 1
    torch.save(later, run / "checkpoints" / "last.pt")
    before = sorted((f.relative_to(run), f.stat().st_mtime_ns) for f in run.rglob("*") if f.is_file())
    cfg = Config()
    with pytest.raises(CheckpointError, match=rf"resume: '.*last.pt' reached epoch {ck['counters']['epoch'] + 1} while "
                                              rf"this process was starting from epoch {ck['counters']['epoch']} "):
        make_run_dir(cfg, ck)
    assert sorted((f.relative_to(run), f.stat().st_mtime_ns) for f in run.rglob("*") if f.is_file()
                  if f.name != WRITER_LOCK) == [b for b in before if b[0].name != WRITER_LOCK]
    probe = subprocess.run([sys.executable, "-c", HOLD.replace("time.sleep(120)", "pass"), str(run)], cwd=ROOT,
                           capture_output=True, text=True)
    assert probe.returncode == 0 and probe.stdout.strip() == "held"  # the lock was let go
    make_run_dir(cfg, load_resumable(str(run)))[1].release()  # read again, the resume goes on


def test_a_resume_finding_two_metrics_files_that_disagree_is_refused_and_lets_go(smoke_run, tmp_path):
    """An export copied over an older folder of the run leaves metrics.csv and metrics.csv.gz with other rows:
    the resume stops with one line naming both, touches neither and frees the lock; with one removed, it goes on
    (and a lone .gz becomes metrics.csv, each metric's rows kept)."""
    import shutil

    from eama.storage.locks import RunDirError
    from eama.storage.metrics_log import COMPACT, read_metrics, write_compact
    from eama.storage.run_folder import load_resumable

    src = Path(smoke_run("scenario=2a1b", "arch=mlp")["run_dir"])
    run = tmp_path / "copy"
    shutil.copytree(src, run)
    logged = read_metrics(run)
    write_compact(run / "metrics.csv", run / COMPACT)
    lines = (run / "metrics.csv").read_text().splitlines(keepends=True)
    (run / "metrics.csv").write_text("".join(ln for ln in lines if not ln.startswith("2,")))  # an older copy
    before = ((run / "metrics.csv").read_bytes(), (run / COMPACT).read_bytes())
    with pytest.raises(RunDirError, match=r"holds both metrics.csv \(to epoch 1\) and metrics.csv.gz \(to epoch 2\)"):
        make_run_dir(Config(), load_resumable(str(run)))
    assert ((run / "metrics.csv").read_bytes(), (run / COMPACT).read_bytes()) == before
    (run / "metrics.csv").unlink()
    make_run_dir(Config(), load_resumable(str(run)))[1].release()  # the lock was let go; the resume goes on
    assert (run / "metrics.csv").is_file() and not (run / COMPACT).exists() and read_metrics(run) == logged


def test_a_run_dir_that_is_a_file_and_an_export_onto_its_source_are_refused(tmp_path):
    from eama.storage.locks import RunDirError
    from eama.storage.run_folder import planned_run_dir
    from eama.studies.export import export

    f = tmp_path / "notes.txt"
    f.write_text("mine")
    cfg = Config()
    cfg.run_dir = str(f)
    with pytest.raises(RunDirError, match=rf"run_dir='{f}' is an existing file, not a folder"):
        planned_run_dir(cfg, None)
    assert f.read_text() == "mine"
    (tmp_path / "studies" / "runs").mkdir(parents=True)
    for dest in (tmp_path / "studies", tmp_path / "studies" / "export"):
        with pytest.raises(ValueError, match="would write into its own source"):
            export(tmp_path / "studies", dest)


def test_an_export_names_a_damaged_metrics_row_and_leaves_that_run_out(tmp_path, capsys):
    from eama.studies.export import export

    run = tmp_path / "studies" / "runs" / "2a1b" / "x-s0"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.pt").write_bytes(b"weights")
    (run / "summary.json").write_text("{}")
    (run / "config.json").write_text("{}")
    (run / "metrics.csv").write_text("epoch,frames,phase,name,value\r\n1,64,stage1,a,1.5\r\ngarbage\r\n1,64,stage1,b,2\r\n")
    out = export(tmp_path / "studies", tmp_path / "results")
    assert out["broken"] == ["runs/2a1b/x-s0"] and out["exported"] == []
    assert "metrics.csv, line 3: 'garbage' is not a row of epoch,frames" in capsys.readouterr().err
    assert not (tmp_path / "results" / "runs" / "2a1b" / "x-s0").exists()


def test_an_export_names_a_json_file_that_is_not_json_and_goes_on_with_the_others(tmp_path, capsys):
    """A truncated provenance.json in one run: that run is left out whole (nothing of it half-written),
    the message names the file, and the next run is exported."""
    from eama.studies.export import export

    for name, provenance in (("x-s0", '{"sessions": [\n'), ("x-s1", '{"sessions": []}')):
        run = tmp_path / "studies" / "runs" / "2a1b" / name
        (run / "checkpoints").mkdir(parents=True)
        (run / "checkpoints" / "last.pt").write_bytes(b"weights")
        (run / "summary.json").write_text("{}")
        (run / "config.json").write_text("{}")
        (run / "provenance.json").write_text(provenance)
        (run / "metrics.csv").write_text("epoch,frames,phase,name,value\r\n1,64,stage1,a,1.5\r\n")
    out = export(tmp_path / "studies", tmp_path / "results", weights="none")
    assert out["broken"] == ["runs/2a1b/x-s0"] and out["exported"] == ["runs/2a1b/x-s1"]
    err = capsys.readouterr().err
    assert f"{tmp_path / 'studies' / 'runs' / '2a1b' / 'x-s0' / 'provenance.json'}: not valid JSON (Expecting" in err
    assert not (tmp_path / "results" / "runs" / "2a1b" / "x-s0").exists()
    assert (tmp_path / "results" / "runs" / "2a1b" / "x-s1" / "provenance.json").is_file()


def test_a_resume_removes_the_temp_folder_a_killed_export_left(tmp_path, capsys):
    """An export killed mid-save leaves checkpoints/.last.pt.<random>.tmp/ (a folder: torch names the
    archive after its file); a resume of that exported run removes it with the other temp files."""
    from eama.storage.run_folder import remove_temp_files

    run = tmp_path / "run"
    left = run / "checkpoints" / ".last.pt.k3j2.tmp"
    left.mkdir(parents=True)
    (left / "last.pt").write_bytes(b"half an archive")
    (run / "checkpoints" / ".stage1.pt.ab12.tmp").write_bytes(b"half a checkpoint")
    (run / "checkpoints" / "last.pt").write_bytes(b"kept")
    remove_temp_files(run)
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["last.pt"]
    assert "removed 2 temp file(s)" in capsys.readouterr().err


def test_a_second_lock_in_the_same_process_is_refused_and_probing_keeps_the_first(tmp_path):
    """fcntl locks belong to the process: without a record of its own, a second WriterLock in one
    process (two Experiments of a run in a notebook) would be granted, and releasing it, or a status
    probe closing its descriptor, would free the first. Both are checked from another process."""
    from eama.studies.progress import lock_held

    run = tmp_path / "run"
    run.mkdir()
    first = WriterLock(run)
    try:
        with pytest.raises(RunLockedError, match=rf"run folder '{run}' is being trained by this process already \(pid "):
            WriterLock(run)
        assert lock_held(run)  # answered without opening (and closing) the lock file
        probe = subprocess.run([sys.executable, "-c", HOLD.replace("time.sleep(120)", "pass"), str(run)], cwd=ROOT,
                               capture_output=True, text=True)
        assert probe.returncode != 0 and "is being trained by another process" in probe.stderr  # still held
    finally:
        first.release()
    WriterLock(run).release()  # released: this process may take it again


def test_a_lock_dropped_without_release_frees_the_run_for_this_process_too(tmp_path):
    """An Experiment built and dropped unclosed: collecting its lock closes the file (the kernel frees the fcntl
    lock) and the process's record of it goes too, so the run can be taken again."""
    import gc

    run = tmp_path / "run"
    run.mkdir()
    lock = WriterLock(run)
    del lock
    gc.collect()
    WriterLock(run).release()


def test_collecting_a_released_lock_leaves_the_next_holders_record():
    import gc
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        first = WriterLock(Path(d))
        first.release()
        second = WriterLock(Path(d))  # this process holds it again
        del first
        gc.collect()
        with pytest.raises(RunLockedError, match="by this process already"):
            WriterLock(Path(d))
        second.release()
