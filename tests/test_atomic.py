"""eama.utils.atomic: every write goes through its own temp file and replaces the target whole."""
import os

import pytest

from eama.utils.atomic import atomic_file, write_atomic


def test_a_second_writer_inside_the_first_writes_its_own_temp_file(tmp_path):
    """Two writers of one file (two processes exporting into one folder): the inner one finishes first and
    the outer one, finishing last, wins; neither sees or removes the other's temp file."""
    path = tmp_path / "doc.json"
    path.write_text("old")
    with atomic_file(path) as outer:
        outer.write("outer " * 1000)
        temps = sorted(p.name for p in tmp_path.glob(".doc.json.*.tmp"))
        assert len(temps) == 1
        write_atomic(path, "inner")  # a whole write while the outer one is open
        assert path.read_text() == "inner"
        assert sorted(p.name for p in tmp_path.glob(".doc.json.*.tmp")) == temps  # the outer's is untouched
    assert path.read_text() == "outer " * 1000
    assert list(tmp_path.glob("*.tmp")) == [] and list(tmp_path.glob(".*.tmp")) == []


def test_a_failed_write_leaves_the_old_file_and_no_temp_file(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    path.write_text("kept")

    def failing_fsync(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", failing_fsync)
    with pytest.raises(OSError, match="No space left"):
        write_atomic(path, "new")
    assert path.read_text() == "kept" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]
    monkeypatch.undo()
    with pytest.raises(ZeroDivisionError):  # an exception in the caller's writing, the same
        with atomic_file(path, "wb") as f:
            f.write(b"half")
            1 / 0
    assert path.read_text() == "kept" and sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_only_write_modes_are_taken(tmp_path):
    with pytest.raises(ValueError, match="mode must be 'w' or 'wb', got 'a'"):
        with atomic_file(tmp_path / "x", "a"):
            pass


def test_a_written_file_gets_the_mode_open_would_give_it(tmp_path):
    """mkstemp's temp files are 0600; a summary or study.json on a shared cluster disk must stay readable."""
    import eama.utils.atomic

    write_atomic(tmp_path / "summary.json", "{}")
    with open(tmp_path / "plain.json", "w") as f:
        f.write("{}")
    mode = (tmp_path / "plain.json").stat().st_mode & 0o777
    assert mode == 0o666 & ~eama.utils.atomic.UMASK and mode & 0o044  # readable by others under a usual umask
    assert (tmp_path / "summary.json").stat().st_mode & 0o777 == mode
