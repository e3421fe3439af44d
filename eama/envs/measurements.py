"""The Ant and the Bug measured one at a time (Figure 1 of the paper; `python -m eama.describe`).

Each metric is measured on a one-agent world built from the same config the arena uses
(`world.agent_spec`, so overrides of `AgentConfig` carry over): mass, footprint radius, total
torque, peak joint speed, push resistance (METRICS), and the top speed of the scripted gait
(eama.envs.gaits). What each one means: eama/envs/describe.py and docs/agents.md.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np

from eama.envs import gaits
from eama.envs.config import AgentConfig
from eama.envs.settings import PhysicsConfig

PUSH_DISPLACEMENT = 0.15  # [m] displacement that counts as "pushed"
PUSH_RATE = 10.0  # [N/s] force ramp: slow enough to be quasi-static (halving it moves the result < 5%)
GAIT_FREQS = (1.0, 1.5, 2.0, 3.0)  # [Hz] cycle frequencies tried for the top speed
GAIT_LIFTS = (0.3, 0.6)  # foot lift fractions tried for the top speed
METRICS = (  # key, label, unit
    ("mass", "mass", "kg"),
    ("footprint", "footprint radius", "m"),
    ("total_torque", "total torque", "N m"),
    ("joint_speed", "peak joint speed", "rad/s"),
    ("push", "push resistance", "N"),
)


def single_agent_model(agent: AgentConfig, physics: PhysicsConfig | None = None) -> mujoco.MjModel:
    """A floor plus one agent, built exactly like an arena agent (prefix "a/")."""
    from eama.envs.world import agent_spec, apply_joint_limits  # the arena's own per-agent construction

    physics = physics or PhysicsConfig()
    spec = mujoco.MjSpec()
    spec.option.timestep = physics.timestep
    spec.option.integrator = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
                              "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                              "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                              "rk4": mujoco.mjtIntegrator.mjINT_RK4}[physics.integrator]
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[50, 50, 0.1], contype=1,
                            conaffinity=1, condim=3, friction=[1, 0.5, 0.5])
    spec.attach(agent_spec(agent), prefix="a/", frame=spec.worldbody.add_frame())
    model = spec.compile()
    apply_joint_limits(model, physics)
    return model


class _Rig:
    """One agent on the floor, stepped at the arena's control rate."""

    def __init__(self, agent: AgentConfig, physics: PhysicsConfig | None = None) -> None:
        self.physics = physics or PhysicsConfig()
        self.agent = agent
        self.model = single_agent_model(agent, self.physics)
        self.data = mujoco.MjData(self.model)
        self.layout = gaits.leg_layout(self.model, "a/", self.model.jnt_range[1:], self.model.actuator_ctrlrange)
        self.torso = self.model.body("a/torso").id
        self.dt = self.physics.timestep * self.physics.substeps

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[2] = self.agent.spawn_height
        self.data.qpos[7:] = gaits.standing_pose(self.layout)
        mujoco.mj_forward(self.model, self.data)

    def step(self, ctrl: np.ndarray) -> None:
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=self.physics.substeps)

    def settle(self, seconds: float = 1.0) -> None:
        stand = gaits.standing_pose(self.layout)
        for _ in range(int(round(seconds / self.dt))):
            self.step(stand)


def footprint_radius(model: mujoco.MjModel, data: mujoco.MjData, torso: int) -> float:
    """Largest planar distance from the torso centre to a point of any geom (spheres, capsules)."""
    centre = data.xpos[torso, :2]
    best = 0.0
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:  # the floor
            continue
        radius = model.geom_size[g, 0]
        pos = data.geom_xpos[g]
        if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = data.geom_xmat[g].reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            ends = [pos + axis, pos - axis]
        else:
            ends = [pos]
        for p in ends:
            best = max(best, float(np.linalg.norm(p[:2] - centre)) + radius)
    return best


def measure_push(rig: _Rig, direction: float = 0.0, max_force: float = 200.0) -> float:
    """Force [N] at which a slowly ramped horizontal push has moved the standing torso 0.15 m."""
    rig.reset()
    rig.settle(1.0)
    d = rig.data
    start = d.xpos[rig.torso, :2].copy()
    unit = np.array([math.cos(direction), math.sin(direction), 0.0])
    stand = gaits.standing_pose(rig.layout)
    force = 0.0
    while force < max_force:
        force += PUSH_RATE * rig.dt
        d.xfrc_applied[rig.torso, :3] = force * unit
        rig.step(stand)
        if np.linalg.norm(d.xpos[rig.torso, :2] - start) >= PUSH_DISPLACEMENT:
            d.xfrc_applied[:] = 0
            return force
    d.xfrc_applied[:] = 0
    raise RuntimeError(f"push test: {max_force} N did not move the agent {PUSH_DISPLACEMENT} m")


def measure_joint_speed(rig: _Rig, seconds: float = 0.5) -> float:
    """Mean over hips of the peak hip speed [rad/s] after a limit-to-limit step of every hip target."""
    rig.reset()
    lay = rig.layout
    start = gaits.standing_pose(lay)
    start[lay.hip] = lay.lo[lay.hip]
    for _ in range(int(round(1.0 / rig.dt))):  # settle with the hips at their lower limits
        rig.step(start)
    goal = start.copy()
    goal[lay.hip] = lay.hi[lay.hip]
    hip_dof = 6 + lay.hip  # free joint first, then the joints in order
    peak = np.zeros(len(lay.hip))
    for _ in range(int(round(seconds / rig.physics.timestep))):  # sample every physics step
        rig.data.ctrl[:] = goal
        mujoco.mj_step(rig.model, rig.data)
        peak = np.maximum(peak, np.abs(rig.data.qvel[hip_dof]))
    return float(peak.mean())


def measure_gait_speed(rig: _Rig, freq: float, lift: float, heading: float, seconds: float = 3.0) -> float:
    """Mean speed [m/s] along a world heading after 1 s, heading held by yaw feedback."""
    rig.reset()
    d = rig.data
    stand = gaits.standing_pose(rig.layout)
    xy = []
    n = int(round(seconds / rig.dt))
    for k in range(n):
        t = k * rig.dt
        if t < 0.5:
            ctrl = stand
        else:
            yaw = gaits.yaw_of(d.qpos[3:7])
            ctrl = gaits.gait_targets(rig.layout, np.array([t]), np.array([heading - yaw]), freq=freq, lift=lift)[0]
        rig.step(ctrl)
        xy.append(d.qpos[:2].copy())
    i1 = int(round(1.0 / rig.dt))
    v = (xy[-1] - xy[i1]) / ((n - 1 - i1) * rig.dt)
    return float(v @ np.array([math.cos(heading), math.sin(heading)]))


def top_speed(rig: _Rig) -> tuple[float, dict]:
    """Best (over GAIT_FREQS x GAIT_LIFTS) of the worse of two headings: a speed it holds in any direction."""
    best, arg = -np.inf, {}
    for freq in GAIT_FREQS:
        for lift in GAIT_LIFTS:
            v = min(measure_gait_speed(rig, freq, lift, h) for h in (0.0, 2.0))
            if v > best:
                best, arg = v, {"freq": freq, "lift": lift}
    return best, arg


def agent_metrics(agent: AgentConfig, physics: PhysicsConfig | None = None, gait: bool = True) -> dict:
    rig = _Rig(agent, physics)
    m = rig.model
    rig.reset()
    rig.settle(1.0)
    out = {
        "dof": int(m.nu),
        "mass": float(m.body_subtreemass[rig.torso]),
        "footprint": footprint_radius(m, rig.data, rig.torso),
        "height": float(rig.data.xpos[rig.torso, 2]),
        "total_torque": total_torque(m),
        "joint_speed": measure_joint_speed(rig),
        "push": float(np.mean([measure_push(rig, a) for a in (0.0, math.pi / 4)])),
    }
    if gait:
        out["gait_speed"], out["gait"] = top_speed(rig)
    return out


def total_torque(model: mujoco.MjModel) -> float:
    """Sum over actuators of the largest torque each can give: its force limit, or, unbounded,
    kp x the largest |target - joint angle| its target range and joint range allow."""
    total = 0.0
    for i in range(model.nu):
        if model.actuator_forcelimited[i]:
            total += float(np.abs(model.actuator_forcerange[i]).max())
        else:
            lo, hi = model.actuator_ctrlrange[i]
            jlo, jhi = model.jnt_range[model.actuator_trnid[i, 0]]
            total += float(model.actuator_gainprm[i, 0] * max(abs(hi - jlo), abs(jhi - lo)))
    return total
