"""Batched MuJoCo stepping from C: one `mujoco.rollout.Rollout` for the whole batch.

All worlds share one model; each control step is a single C call that advances every world by
`substeps` physics steps on `nthread` threads (the GIL is released), writing into preallocated
arrays. The full-physics state lives in one numpy array [B, nstate] that torch views without copy.
`make_simulator` picks this one or MuJoCo Warp's (physics.backend, eama.envs.warp_sim), which has
the same interface on a device.
"""
from __future__ import annotations

import mujoco
import numpy as np
import torch
from mujoco import rollout

from eama.envs.settings import PhysicsConfig
from eama.envs.world import World


def make_simulator(world: World, num_envs: int, physics: PhysicsConfig, device: str | torch.device = "cpu"):
    """The backend `physics.backend` asks for: "c" on the CPU (whatever `device`: the arena then hands
    its tensors to `device`), "warp" on `device`."""
    if physics.backend == "warp":
        try:
            from eama.envs.warp_sim import WarpSimulator
        except ImportError as err:
            raise ImportError(f"physics.backend=warp needs the gpu extra (pip install -c constraints.txt "
                              f"-e '.[gpu]'): {err}") from None
        return WarpSimulator(world, num_envs, physics.substeps, device)
    return BatchedSimulator(world, num_envs, physics.substeps, physics.nthread)


class BatchedSimulator:
    device = torch.device("cpu")

    def __init__(self, world: World, num_envs: int, substeps: int, nthread: int) -> None:
        model = world.model
        self.model = model
        self.num_envs = num_envs
        self.substeps = substeps
        self.nthread = max(1, int(nthread))
        self._models = [model] * num_envs  # the C side takes one model per rollout
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._rollout = rollout.Rollout(nthread=self.nthread)
        self.state = np.zeros((num_envs, world.nstate))  # current full-physics state
        self.ctrl = np.zeros((num_envs, substeps, model.nu))  # held constant over the substeps
        self._out_state = np.zeros((num_envs, substeps, world.nstate))
        self.sensordata = np.zeros((num_envs, substeps, model.nsensordata))
        self._spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
        # Torch views share memory with the numpy arrays above.
        self.state_t = torch.from_numpy(self.state)
        self.ctrl_t = torch.from_numpy(self.ctrl)
        self.sensordata_t = torch.from_numpy(self.sensordata)
        self.next_state_t = torch.from_numpy(self._out_state[:, -1])  # end of the last step (a view)

    def set_control(self, ctrl: torch.Tensor) -> None:
        """ctrl [B, nu] position targets, held for every substep."""
        self.ctrl_t.copy_(ctrl.to(torch.float64).unsqueeze(1).expand_as(self.ctrl_t))

    def advance(self) -> None:
        """Run `substeps` physics steps for every world (one C call; threads release the GIL).

        The result lands in `next_state_t`; `state` is unchanged until `commit`."""
        self._rollout.rollout(self._models, self._datas, self.state, self.ctrl, control_spec=mujoco.mjtState.mjSTATE_CTRL.value,
                              skip_checks=True, nstep=self.substeps, state=self._out_state, sensordata=self.sensordata)

    def overflow(self) -> torch.Tensor:
        """[B] bool: worlds whose last `advance` failed without saying so in their state (never here:
        C MuJoCo resets a diverging world itself, which the arena reads from its time)."""
        return torch.zeros(self.num_envs, dtype=torch.bool)

    def commit(self, keep: torch.Tensor | None = None) -> None:
        """Adopt the advanced state, for all worlds or only those in `keep` [B] bool."""
        if keep is None:
            np.copyto(self.state, self._out_state[:, -1])
        else:
            np.copyto(self.state, self._out_state[:, -1], where=keep.cpu().numpy()[:, None])

    def step(self) -> None:
        self.advance()
        self.commit()

    def close(self) -> None:
        self._rollout.close()
