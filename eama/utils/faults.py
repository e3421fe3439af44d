"""Test hook of the fault suite (tests/test_faults.py): kill the process at a named point.

    EAMA_FAULT=<point>:epoch=<n> python -m eama.train ...

makes the trainer SIGKILL itself (exactly what `kill -9` does: no cleanup, no flush) when it
reaches <point> in epoch <n>, so that a kill can land at a chosen moment every time instead of
after a guessed delay. Points:

- update      between the two teams' PPO updates of epoch n (nothing of epoch n is saved yet)
- ckpt_write  a checkpoint of epoch n written to its temp file, before it replaces the target
- stage_eval  during the phase-end evaluation at epoch n (the phase checkpoint is written, the
              evaluation's rows are not)
- summary     after the run's last checkpoint and evaluation, before curves.png / summary.json

Unset (the normal case), every point is one environment lookup and does nothing.
"""
from __future__ import annotations

import os
import signal

POINTS = ("update", "ckpt_write", "stage_eval", "summary")
_epoch: int | None = None  # the epoch the trainer is running (set_epoch), for points that do not know it


def set_epoch(epoch: int) -> None:
    global _epoch
    _epoch = epoch


def parse(spec: str) -> tuple[str, int]:
    """'<point>:epoch=<n>' -> (point, n); ValueError naming what is wrong otherwise."""
    point, _, arg = spec.partition(":")
    key, _, value = arg.partition("=")
    if point not in POINTS or key != "epoch" or not value.strip().isdigit():
        raise ValueError(f"EAMA_FAULT={spec!r}: expected <point>:epoch=<n> with <point> one of {list(POINTS)}")
    return point, int(value)


def point(name: str, epoch: int | None = None) -> None:
    """SIGKILL this process if EAMA_FAULT names this point and epoch (default: the current epoch)."""
    spec = os.environ.get("EAMA_FAULT")
    if not spec:
        return
    target, at = parse(spec)
    if target == name and at == (_epoch if epoch is None else epoch):
        os.kill(os.getpid(), signal.SIGKILL)
