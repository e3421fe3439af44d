"""Batched MuJoCo stepping with MuJoCo Warp (physics.backend = "warp"): every world on one device.

The same interface as `eama.envs.simulator.BatchedSimulator` (state_t, ctrl_t, sensordata_t,
next_state_t as float64 torch tensors [B, ...], set_control / advance / commit / step / close), with
the tensors on `device` and shared with Warp without copies. One control step (unpack the state
into MJWarp's float32 data, `substeps` physics steps each recording its sensors, pack the state back)
is one captured graph, replayed by `advance`; the tensors it reads and writes keep their addresses
for the simulator's life, so a caller writes them in place (as the arena does).

MJWarp computes in float32 and never resets a world by itself: a contact or constraint buffer that
overflows, or a bad acceleration, only sets a bit in `d.overflow`; `overflow()` reports those worlds
so the arena treats them as physics resets. Sizes and their measurement: docs/environment.md.
"""
from __future__ import annotations

import warnings

import mujoco
import mujoco_warp as mjw
import torch
import warp as wp

from eama.envs.world import World

# Buffer sizes per world, per agent in it (docs/environment.md, "GPU backend"). `python -m eama.bench
# contacts` measured a 3a2b authors world in play at most at 30 broadphase pairs, 20 contacts (all
# standing) and 98 constraint rows (p99 under random or chasing play: 12 contacts, 61 rows); every
# agent pressed flat onto the floor makes 67 pairs and 116 rows. 16 and 40 per agent (80 and 200 at
# 3a2b) hold both. nconmax counts pairs and contacts pooled over the worlds (MJWarp checks the total:
# an overflow flags every world); njmax bounds each world's rows on its own.
CONTACTS_PER_AGENT = 16
ROWS_PER_AGENT = 40
# What counts as a failed physics step: every overflow bit but the solver's iteration limits,
# which C MuJoCo also reaches and steps on (with a warning).
FAILED = int(mjw.OverflowType.ALL & ~(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS))


@wp.kernel
def _unpack(state: wp.array2d(dtype=wp.float64), qo: int, vo: int, nq: int,
            time: wp.array(dtype=float), qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
            overflow: wp.array(dtype=int), warmstart: wp.array2d(dtype=float)):
    w, j = wp.tid()
    if j == 0:
        time[w] = wp.float32(state[w, 0])
        overflow[w] = 0  # MJWarp's flags are sticky: each control step starts clean
    elif j >= qo and j < qo + nq:
        qpos[w, j - qo] = wp.float32(state[w, j])
    elif j >= vo:
        qvel[w, j - vo] = wp.float32(state[w, j])
        # the solver starts each control step from zero, as C's rollout does: a respawned world's first step
        # does not depend on its last episode, and a NaN warmstart (kept by MJWarp when the cost is NaN) cannot stick
        warmstart[w, j - vo] = 0.0


@wp.kernel
def _pack(time: wp.array(dtype=float), qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
          qo: int, vo: int, nq: int, state: wp.array2d(dtype=wp.float64)):
    w, j = wp.tid()
    if j == 0:
        state[w, 0] = wp.float64(time[w])
    elif j >= qo and j < qo + nq:
        state[w, j] = wp.float64(qpos[w, j - qo])
    elif j >= vo:
        state[w, j] = wp.float64(qvel[w, j - vo])


@wp.kernel
def _set_ctrl(ctrl: wp.array3d(dtype=wp.float64), k: int, out: wp.array2d(dtype=float)):
    w, i = wp.tid()
    out[w, i] = wp.float32(ctrl[w, k, i])


@wp.kernel
def _record_sensors(sensordata: wp.array2d(dtype=float), k: int, out: wp.array3d(dtype=wp.float64)):
    w, i = wp.tid()
    out[w, k, i] = wp.float64(sensordata[w, i])


class WarpSimulator:
    def __init__(self, world: World, num_envs: int, substeps: int, device: str | torch.device = "cpu",
                 nconmax: int | None = None, njmax: int | None = None, graph: bool = True) -> None:
        model = world.model
        if world.nstate != 1 + model.nq + model.nv:  # time, qpos, qvel: all the state this backend carries
            raise ValueError(f"physics.backend=warp steps worlds whose full-physics state is time, qpos and qvel "
                             f"(size {1 + model.nq + model.nv}); this model's has size {world.nstate}")
        self.model = model
        self.num_envs = num_envs
        self.substeps = substeps
        wp.init()  # idempotent; device_from_torch needs the runtime
        self.device = torch.device(device)
        if self.device.type == "cuda" and self.device.index is None:
            self.device = torch.device("cuda", torch.cuda.current_device())
        self._wdev = wp.device_from_torch(self.device)
        self._qo, self._vo = world.qpos_offset, world.qvel_offset
        B, dev = num_envs, self.device
        with wp.ScopedDevice(self._wdev):
            self._m = mjw.put_model(model)
            self._m.opt.warn_overflow = 0  # overflows are counted as physics resets, not printed by every kernel
            agents = len(world.agents)
            self._d = mjw.put_data(model, mujoco.MjData(model), nworld=B, nconmax=nconmax or CONTACTS_PER_AGENT * agents,
                                   njmax=njmax or ROWS_PER_AGENT * agents)
        # float64 torch tensors, the C backend's layout; Warp reads and writes them in place.
        self.state_t = torch.zeros(B, world.nstate, dtype=torch.float64, device=dev)
        self.next_state_t = torch.zeros_like(self.state_t)
        self.ctrl_t = torch.zeros(B, substeps, model.nu, dtype=torch.float64, device=dev)
        self.sensordata_t = torch.zeros(B, substeps, model.nsensordata, dtype=torch.float64, device=dev)
        self._overflow_t = wp.to_torch(self._d.overflow)  # [B] int32, aliases d.overflow
        self._wp = {name: wp.from_torch(getattr(self, name)) for name in ("state_t", "next_state_t", "ctrl_t",
                                                                          "sensordata_t")}
        self.state_t[:, 0] = 0.0
        self.state_t[:, self._qo:self._qo + model.nq] = torch.as_tensor(model.qpos0, device=dev)
        self._graph = None
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)  # torch's writes above land before Warp's stream reads them
        self._control_step()  # compiles (or loads) every kernel before a capture, from a valid state
        wp.synchronize_device(self._wdev)
        if graph:
            try:
                with wp.ScopedCapture(device=self._wdev) as capture:
                    self._control_step()
                self._graph = capture.graph
            except RuntimeError as err:  # a device or driver that cannot capture: the same kernels, launched one by one
                warnings.warn(f"eama.envs.warp_sim: no graph capture on {self._wdev} ({err}); stepping eagerly")

    def _control_step(self) -> None:
        d, w, B, nstate = self._d, self._wp, self.num_envs, self.state_t.shape[1]
        nq, nu, ns = self.model.nq, self.model.nu, self.model.nsensordata
        with wp.ScopedDevice(self._wdev):
            wp.launch(_unpack, dim=(B, nstate), inputs=[w["state_t"], self._qo, self._vo, nq],
                      outputs=[d.time, d.qpos, d.qvel, d.overflow, d.qacc_warmstart])
            for k in range(self.substeps):
                wp.launch(_set_ctrl, dim=(B, nu), inputs=[w["ctrl_t"], k], outputs=[d.ctrl])
                mjw.step(self._m, d)
                if ns:
                    wp.launch(_record_sensors, dim=(B, ns), inputs=[d.sensordata, k], outputs=[w["sensordata_t"]])
            wp.launch(_pack, dim=(B, nstate), inputs=[d.time, d.qpos, d.qvel, self._qo, self._vo, nq],
                      outputs=[w["next_state_t"]])

    def set_control(self, ctrl: torch.Tensor) -> None:
        """ctrl [B, nu] position targets, held for every substep."""
        self.ctrl_t.copy_(ctrl.to(self.device, torch.float64).unsqueeze(1).expand_as(self.ctrl_t))

    def advance(self) -> None:
        """Run `substeps` physics steps for every world (one graph replay where captured).

        The result lands in `next_state_t`; `state_t` is unchanged until `commit`."""
        torch_stream = self._torch_stream() if self._wdev.is_cuda else None
        if torch_stream is not None:  # Warp runs on its own stream: order it after torch's writes, and back
            self._wdev.stream.wait_stream(torch_stream)
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._control_step()
        if torch_stream is not None:
            torch_stream.wait_stream(self._wdev.stream)
        elif self._wdev.is_cpu:
            wp.synchronize_device(self._wdev)

    def _torch_stream(self) -> wp.Stream:
        """torch's current stream on the device, as a Warp stream (wrapped once per stream)."""
        current = torch.cuda.current_stream(self.device)
        if getattr(self, "_wrapped", (None,))[0] != current.cuda_stream:
            self._wrapped = (current.cuda_stream, wp.stream_from_torch(current))
        return self._wrapped[1]

    def overflow(self) -> torch.Tensor:
        """[B] bool: worlds whose last `advance` overflowed a buffer or hit a bad acceleration."""
        return (self._overflow_t & FAILED) != 0

    def commit(self, keep: torch.Tensor | None = None) -> None:
        """Adopt the advanced state, for all worlds or only those in `keep` [B] bool."""
        if keep is None:
            self.state_t.copy_(self.next_state_t)
        else:
            self.state_t.copy_(torch.where(keep.to(self.device)[:, None], self.next_state_t, self.state_t))

    def step(self) -> None:
        self.advance()
        self.commit()

    def close(self) -> None:
        self._graph = None
