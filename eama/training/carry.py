"""What a resumed training needs to go on with the same episodes, not new ones: the worlds of the
collector's env (eama.envs.arena.SumoEnv.episode_state), the observations the collector's next step acts
on (its carrier), the running episodes' statistics and the random generators, all as they stood when the
checkpoint was written. A resume that puts them back trains the same batches as the run that was never
stopped (tests/test_exact_resume.py); one without them (a checkpoint from before, a new curriculum stage,
several collector processes) starts new episodes, as every resume did before.

The carrier is TorchRL's `Collector._carrier` (torchrl 0.15): the one private piece, checked on use.
"""
from __future__ import annotations

from typing import Any

from tensordict import TensorDict

from eama.storage.checkpoint import rng_state, set_rng_state


def _parts(collector):
    """(env, carrier) of a one-process collector over an env that can give its worlds; None otherwise."""
    env, carrier = getattr(collector, "env", None), getattr(collector, "_carrier", None)
    if not hasattr(env, "episode_state") or not isinstance(carrier, TensorDict):
        return None
    return env, carrier


def capture(collector, stats, phase_index: int) -> dict[str, Any] | None:
    """The episodes in flight after a batch (and its update): None where they cannot be carried."""
    parts = _parts(collector)
    if parts is None:
        return None
    env, carrier = parts
    kept = carrier.exclude("collector").detach().cpu().clone()  # trajectory ids restart with any collector
    return {"phase_index": int(phase_index), "env": env.episode_state(), "carrier": kept.to_dict(),
            "stats": stats.running_state(), "rng": rng_state()}


def current(carry: dict[str, Any] | None, counters: dict[str, Any]) -> dict[str, Any] | None:
    """`carry` while its phase is still being trained; None once that phase has ended (a stage checkpoint,
    the last one of a finished run: the next phase starts new episodes anyway)."""
    if carry is None or int(carry["phase_index"]) != int(counters["phase_index"]) or not counters["phase_epoch"]:
        return None
    return carry


def restore(collector, stats, carry: dict[str, Any] | None, phase_index: int) -> bool:
    """Put `carry` back into a new collector of the same phase (and its statistics); False, and nothing
    touched, where it does not apply (none, another phase, a collector that cannot take it)."""
    parts = _parts(collector)
    if carry is None or parts is None or int(carry["phase_index"]) != int(phase_index):
        return False
    env, carrier = parts
    env.load_episode_state(carry["env"])
    carrier.update(TensorDict(carry["carrier"], batch_size=carrier.batch_size).to(carrier.device))
    stats.load_running_state(carry["stats"])
    set_rng_state(carry["rng"])  # after the collector's construction, which may draw (a policy call for specs)
    return True


__all__ = ["capture", "current", "restore"]
