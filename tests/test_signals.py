"""eama/utils/signals.py: SIGTERM / SIGUSR1 ask a run to stop once; handlers others installed are left alone."""
import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from eama.utils import signals

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def default_handlers():
    saved = {s: signal.getsignal(s) for s in signals.STOP_SIGNALS}
    for s in signals.STOP_SIGNALS:
        signal.signal(s, signal.SIG_DFL)
    yield
    for s, h in saved.items():
        signal.signal(s, h)


@contextlib.contextmanager
def _sigint_as_from_a_terminal():
    """A run started inside gets SIGINT at its default, as from a terminal: a suite started as a shell's
    background job (`nohup make test &`) has SIGINT ignored, a child inherits an ignored signal, and eama
    then rightly leaves Ctrl-C ignored; a handled signal is reset to its default on exec."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _epochs_logged(run) -> int:
    """The last epoch a run folder's metrics.csv has (0 before the first, or while it cannot be read)."""
    from eama.storage.metrics_log import read_metrics

    try:
        return max((e for e, _ in read_metrics(run).get("time/collect_s", [])), default=0)
    except (OSError, ValueError, KeyError):
        return 0


def _wait_for(cond, timeout=5.0):
    end = time.time() + timeout
    while not cond() and time.time() < end:
        time.sleep(0.01)
    return cond()


def test_first_signal_asks_once_then_the_old_handlers_are_back(default_handlers):
    asked = []
    with signals.stop_on_signals(lambda reason, signum: asked.append((reason, signum))):
        assert all(signal.getsignal(s) not in (signal.SIG_DFL, None) for s in signals.STOP_SIGNALS)
        os.kill(os.getpid(), signal.SIGUSR1)
        assert _wait_for(lambda: asked)
        # a second signal would act as without eama: both handlers are the defaults again
        assert all(signal.getsignal(s) == signal.SIG_DFL for s in signals.STOP_SIGNALS)
    assert asked == [("SIGUSR1 received", signal.SIGUSR1)] and signals.received() == signal.SIGUSR1
    assert all(signal.getsignal(s) == signal.SIG_DFL for s in signals.STOP_SIGNALS)
    with signals.stop_on_signals(lambda *a: None):  # a new run starts with nothing received
        assert signals.received() is None
    assert signals.received() is None


def test_ctrl_c_asks_once_then_python_s_keyboard_interrupt_is_back(default_handlers):
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as Python starts
    asked = []
    with signals.stop_on_signals(lambda reason, signum: asked.append((reason, signum))):
        os.kill(os.getpid(), signal.SIGINT)  # no KeyboardInterrupt: the run is asked to stop
        assert _wait_for(lambda: asked)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # a second Ctrl-C interrupts
    assert asked == [("SIGINT received", signal.SIGINT)] and signals.received() == signal.SIGINT
    assert signals.exit_code(signal.SIGINT) == 130


def test_a_handler_someone_else_installed_is_left_to_it(default_handlers):
    theirs = []
    mine = lambda signum, frame: theirs.append(signum)  # noqa: E731
    signal.signal(signal.SIGUSR1, mine)
    asked = []
    with signals.stop_on_signals(lambda *a: asked.append(a)):
        assert signal.getsignal(signal.SIGUSR1) is mine
        assert signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None)  # still ours
        os.kill(os.getpid(), signal.SIGUSR1)
        assert _wait_for(lambda: theirs)
    assert theirs == [signal.SIGUSR1] and asked == [] and signals.received() is None
    assert signal.getsignal(signal.SIGUSR1) is mine and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL


def test_outside_the_main_thread_nothing_changes(default_handlers):
    seen = []

    def body():
        with signals.stop_on_signals(lambda *a: None):
            seen.append([signal.getsignal(s) for s in signals.STOP_SIGNALS])

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [[signal.SIG_DFL] * len(signals.STOP_SIGNALS)]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_whole_job_stops_a_run_with_collector_workers_cleanly(tmp_path, sig):
    """A scheduler signals every process of a job (SIGTERM), a terminal's Ctrl-C the whole foreground
    group (SIGINT): the collector workers ignore it, the run ends its epoch with last.pt written and
    exits 128 + the signal (without that, the workers die and the epoch is lost), with no traceback."""
    import torch


    run = tmp_path / "run"
    with _sigint_as_from_a_terminal():
        p = subprocess.Popen([sys.executable, "-m", "eama.train", "experiment=smoke", "scenario=2a1b", "arch=mlp",
                              "collector.num_workers=2", "train.epochs=40", "eval.episodes=0", f"run_dir={run}",
                              "teams.ants.mlp.hidden=[16]", "teams.bugs.mlp.hidden=[16]"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert _wait_for(lambda: _epochs_logged(run) >= 1 or p.poll() is not None, timeout=240), "no epoch logged"
        os.killpg(p.pid, sig)  # the run and its two workers
        _, err = p.communicate(timeout=240)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 128 + sig, err[-3000:]
    assert "Traceback" not in err and f"{signal.Signals(sig).name} received: stopping after this epoch" in err
    assert not (run / "summary.json").exists()
    epoch = _epochs_logged(run)
    assert 1 <= epoch < 40
    ck = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert ck["counters"]["epoch"] == epoch


def test_a_second_ctrl_c_stops_at_once_without_a_traceback(tmp_path):
    """The first Ctrl-C asks for a stop after the epoch; a second one ends the run at once: one line saying how
    to resume, exit 130, the last periodic checkpoint kept."""

    run = tmp_path / "run"
    with _sigint_as_from_a_terminal():
        p = subprocess.Popen([sys.executable, "-m", "eama.train", "experiment=smoke", "scenario=2a1b", "arch=mlp",
                              "train.epochs=400", "train.checkpoint_every=1", "eval.episodes=0", f"run_dir={run}",
                              "collector.num_envs=512",  # epochs of seconds: the second Ctrl-C lands inside one
                              "teams.ants.mlp.hidden=[16]", "teams.bugs.mlp.hidden=[16]"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_for(lambda: _epochs_logged(run) >= 2 or p.poll() is not None, timeout=240), "no epoch logged"
        # An epoch's metrics are logged before its end checks for a stop; a Ctrl-C there ends that epoch at once
        # (a loaded machine hit it). The next last.pt is written after the check: from then on an epoch runs.
        last = run / "checkpoints" / "last.pt"
        m0 = last.stat().st_mtime_ns if last.exists() else 0
        assert _wait_for(lambda: (last.exists() and last.stat().st_mtime_ns > m0) or p.poll() is not None, timeout=240)
        p.send_signal(signal.SIGINT)
        time.sleep(0.3)  # the first is handled (a stop is asked, Python's handler is back) before the second
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=240)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, err[-3000:]
    assert "Traceback" not in err, err[-3000:]
    assert "SIGINT received: stopping after this epoch" in err and f"interrupted at once; resume={run}" in err
    assert (run / "checkpoints" / "last.pt").is_file() and not (run / "summary.json").exists()
