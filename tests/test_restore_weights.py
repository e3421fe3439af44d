"""experiments/scripts/restore_weights.sh on a hand-made git history: every checkpoint deleted under a
campaign folder comes back as it was last committed, and files in the tree are left alone."""
import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "experiments" / "scripts" / "restore_weights.sh"
pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=repo, check=True,
                   capture_output=True)


def test_deleted_checkpoints_come_back_as_last_committed_and_present_files_stay(tmp_path):
    repo = tmp_path / "repo"
    ck = repo / "experiments" / "c" / "runs" / "3a2b" / "r" / "checkpoints"
    ck.mkdir(parents=True)
    _git(repo, "init", "-q")
    (ck / "last.pt").write_bytes(b"first")
    (ck / "stage1.pt").write_bytes(b"stage 1")
    (repo / "experiments" / "c" / "notes.txt").write_text("kept")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-qm", "weights")
    (ck / "last.pt").write_bytes(b"second")  # committed twice: the later one comes back
    _git(repo, "commit", "-qam", "again")
    _git(repo, "rm", "-q", "experiments/c/runs/3a2b/r/checkpoints/last.pt", "experiments/c/runs/3a2b/r/checkpoints/stage1.pt")
    _git(repo, "commit", "-qm", "out of the tree")
    run = subprocess.run(["bash", str(SCRIPT), "c"], cwd=repo / "experiments", capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "restored 2 checkpoints under experiments/c"
    assert (ck / "last.pt").read_bytes() == b"second" and (ck / "stage1.pt").read_bytes() == b"stage 1"
    assert (repo / "experiments" / "c" / "notes.txt").read_text() == "kept"
    (ck / "last.pt").write_bytes(b"mine")
    again = subprocess.run(["bash", str(SCRIPT), "experiments/c"], cwd=repo, capture_output=True, text=True)
    assert again.stdout.strip() == "restored 0 checkpoints under experiments/c" and (ck / "last.pt").read_bytes() == b"mine"
    bad = subprocess.run(["bash", str(SCRIPT), "experiments/none"], cwd=repo, capture_output=True, text=True)
    assert bad.returncode == 2 and "experiments/none is not a folder" in bad.stderr
