"""What a resumed training needs to go on with the same episodes, not new ones: the worlds of the
collector's env (eama.envs.arena.SumoEnv.episode_state), the observations the collector's next step acts
on (its carrier), the running episodes' statistics and the random generators, all as they stood when the
checkpoint was written. A resume that puts them back trains the same batches as the run that was never
stopped (tests/test_exact_resume.py); one without them (a checkpoint from before, a new curriculum stage,
several collector processes) starts new episodes, as every resume did before.

The carrier is TorchRL's `Collector._carrier` (torchrl 0.15): the one private piece, checked on use.
"""
from __future__ import annotations

import warnings
from typing import Any

from tensordict import TensorDict

from eama.storage.checkpoint import rng_state, set_rng_state


def _parts(collector):
    """(env, carrier) of a one-process collector over an env that can give its worlds; None otherwise
    (several collector processes: their envs live in the workers)."""
    env, carrier = getattr(collector, "env", None), getattr(collector, "_carrier", None)
    if not hasattr(env, "episode_state"):
        return None
    if not isinstance(carrier, TensorDict):  # another torchrl than constraints.txt's: said, not silent
        warnings.warn("eama: this torchrl's Collector has no _carrier TensorDict; a resume starts new episodes "
                      "(eama/training/carry.py)", RuntimeWarning, stacklevel=2)
        return None
    return env, carrier


def capture(collector, stats, counters: dict[str, Any], phase_epochs: int) -> dict[str, Any] | None:
    """The episodes in flight after a batch (and its update), stamped with the counters they go with;
    None where they cannot be carried or after the phase's last epoch (the next phase starts new ones)."""
    parts = None if counters["phase_epoch"] >= phase_epochs else _parts(collector)
    if parts is None:
        return None
    env, carrier = parts
    kept = carrier.exclude("collector").detach().cpu().clone()  # trajectory ids restart with any collector
    return {"phase_index": int(counters["phase_index"]), "epoch": int(counters["epoch"]), "env": env.episode_state(),
            "carrier": kept.to_dict(), "stats": stats.running_state(), "rng": rng_state()}


def current(carry: dict[str, Any] | None, counters: dict[str, Any]) -> dict[str, Any] | None:
    """`carry` if it was taken at `counters`' epoch of the phase being trained; None otherwise (a stage's
    checkpoint, a finished run's, one saved at another point than after a batch)."""
    if carry is None or not counters["phase_epoch"]:
        return None
    same = (int(carry["phase_index"]), int(carry.get("epoch", -1))) == (int(counters["phase_index"]), int(counters["epoch"]))
    return carry if same else None


def restore(collector, stats, carry: dict[str, Any] | None, counters: dict[str, Any]) -> bool:
    """Put `carry` back into a new collector of the same phase and epoch (and its statistics); False, and
    nothing touched, where it does not apply (none, another phase or epoch, a collector that cannot take it)."""
    parts = _parts(collector)
    if current(carry, counters) is None or parts is None:
        return False
    env, carrier = parts
    env.load_episode_state(carry["env"])
    carrier.update(TensorDict(carry["carrier"], batch_size=carrier.batch_size).to(carrier.device))
    stats.load_running_state(carry["stats"])
    set_rng_state(carry["rng"])  # after the collector's construction, which may draw (a policy call for specs)
    return True


__all__ = ["capture", "current", "restore"]
