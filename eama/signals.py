"""Stop a run cleanly on SIGTERM or SIGUSR1: what a scheduler sends before it kills a job (SLURM:
`scancel --signal=TERM`, `#SBATCH --signal=USR1@120`; a shell's `kill`). The run finishes the epoch
it is in, writes last.pt (no summary.json) and the command exits with 128 + the signal's number, so
a sweep stops there and the same command resumes it with nothing lost. A second signal acts as it
would have without eama (SIGTERM: the process ends at once)."""
from __future__ import annotations

import contextlib
import signal
import sys
import threading
from typing import Callable, Iterator

STOP_SIGNALS = (signal.SIGTERM, signal.SIGUSR1)
_received: int | None = None  # a signal is sent to the process: the command line asks here after its run


def received() -> int | None:
    """The stop signal this process received during a run, if any (the command then exits with
    `exit_code` instead of going on to a sweep's next job)."""
    return _received


@contextlib.contextmanager
def stop_on_signals(request_stop: Callable[[str, int], None]) -> Iterator[None]:
    """Within the block, SIGTERM / SIGUSR1 call `request_stop(reason, signum)` once. Signals whose
    handler someone else installed (a launcher, a test runner) are left to it; outside the main
    thread (where Python cannot install handlers) nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous: dict[int, object] = {}

    def handler(signum, frame):
        global _received
        _received = signum
        name = signal.Signals(signum).name
        signal.signal(signum, previous.get(signum, signal.SIG_DFL))  # a second one acts as before
        print(f"eama: {name} received: stopping after this epoch with last.pt written (send {name} again to "
              "stop at once)", file=sys.stderr, flush=True)
        request_stop(f"{name} received", signum)

    for s in STOP_SIGNALS:
        if signal.getsignal(s) == signal.SIG_DFL:
            previous[s] = signal.signal(s, handler)
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def exit_code(signum: int) -> int:
    """The shell's convention for a job ended by a signal."""
    return 128 + int(signum)


__all__ = ["STOP_SIGNALS", "exit_code", "received", "stop_on_signals"]
