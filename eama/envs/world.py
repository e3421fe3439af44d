"""Compose one MuJoCo world for m ants and n bugs, and index its state per agent.

Agents are attached in global order (ants 0..m-1, then bugs 0..n-1) with prefixes
`ant{i}/` and `bug{j}/`, so each agent's qpos/qvel/ctrl block is contiguous.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from eama.envs.agents import ASSETS, AgentConfig
from eama.envs.config import EnvConfig
from eama.envs.settings import TEAMS, PhysicsConfig

_PREFIX = {"ants": "ant", "bugs": "bug"}


@dataclass(frozen=True)
class AgentIndex:
    """Where one agent lives in the compiled model (all indices are numpy int arrays)."""

    team: str
    index: int  # index within its team
    name: str  # e.g. "Ant0", "Bug1" (the paper's naming)
    qpos: np.ndarray  # [7 + nj] root pos(3), quat(4, w first), then joints
    qvel: np.ndarray  # [6 + nj] root lin vel (world), ang vel (body frame), then joints
    ctrl: np.ndarray  # [nj] actuator ids, same order as the joints
    joint_range: np.ndarray  # [nj, 2] radians
    action_range: np.ndarray  # [nj, 2] the servo targets that actions -1 and +1 give (radians), affine between
    ctrl_range: np.ndarray  # [nj, 2] the targets MuJoCo saturates them to (the actuators' ctrlrange)
    torso: int  # body id of the torso


@dataclass
class World:
    model: mujoco.MjModel
    agents: list[AgentIndex]  # global order: ants then bugs
    qpos_offset: int  # where qpos starts in the full-physics state vector
    qvel_offset: int
    nstate: int

    def team_agents(self, team: str) -> list[AgentIndex]:
        return [a for a in self.agents if a.team == team]


def agent_spec(cfg: AgentConfig) -> mujoco.MjSpec:
    """One agent's MJCF with the config's density, joint damping and servos applied."""
    spec = mujoco.MjSpec.from_file(str(ASSETS / cfg.xml))
    for geom in spec.geoms:
        geom.density = cfg.density
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            joint.damping = [cfg.joint_damping, 0.0, 0.0]  # (damping, and two polynomial terms left off)
    hinge_range = {j.name: list(j.range) for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE}
    for act in spec.actuators:
        act.gainprm[0] = cfg.kp
        act.biasprm[1] = -cfg.kp
        act.biasprm[2] = -cfg.kv
        if math.isinf(cfg.max_torque):
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        else:
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-cfg.max_torque, cfg.max_torque]
        # The servo's target range, where MuJoCo saturates the target: the joint's range, or [-1, 1]
        # rad taken as is ("radians": the joint's limits then stop the motion; a target past them
        # presses the joint on its limit).
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-1.0, 1.0] if cfg.target == "radians" else hinge_range[act.target]
    return spec


def action_range(target: str, joint_range: np.ndarray) -> np.ndarray:
    """[nj, 2] the targets actions -1 and +1 give: the joint's range, or -1 and +1 rad."""
    if target == "joint_range":
        return joint_range.copy()
    return np.tile([-1.0, 1.0], (len(joint_range), 1))


def apply_joint_limits(model: mujoco.MjModel, physics: PhysicsConfig) -> None:
    """Every hinge limit's solref as `physics.joint_limits` asks ("mujoco": as compiled, the free joints have none)."""
    if physics.joint_limits == "stiff":
        model.jnt_solref[model.jnt_type == mujoco.mjtJoint.mjJNT_HINGE] = (2.0 * physics.timestep, 1.0)


def build_world(cfg: EnvConfig) -> World:
    spec = mujoco.MjSpec()
    spec.modelname = f"sumo_{cfg.num_ants}a{cfg.num_bugs}b"
    spec.copy_during_attach = True  # the same child spec is attached several times
    opt = spec.option
    opt.timestep = cfg.physics.timestep
    integrators = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                   "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT, "rk4": mujoco.mjtIntegrator.mjINT_RK4}
    if cfg.physics.integrator not in integrators:
        raise ValueError(f"unknown integrator {cfg.physics.integrator!r}; expected one of {sorted(integrators)}")
    opt.integrator = integrators[cfg.physics.integrator]

    # Visual assets: a checker floor, a light and a tracking-free default camera.
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.25, 0.26, 0.28], rgb2=[0.32, 0.33, 0.35], width=512, height=512)
    spec.add_material(name="grid", texrepeat=[12, 12], reflectance=0.1).textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    world = spec.worldbody
    size = cfg.arena.radius * 4 + 60.0  # room for the parking spots of eliminated agents
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[size, size, 0.1], material="grid",
                   contype=1, conaffinity=1, condim=3, friction=[1, 0.5, 0.5])
    world.add_light(name="sun", pos=[0, 0, 12], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.8, 0.8, 0.8])

    for team in TEAMS:
        child = agent_spec(cfg.agent_config(team))
        for i in range(cfg.team_sizes[team]):
            frame = world.add_frame(pos=[0, 0, 0])
            spec.attach(child, prefix=f"{_PREFIX[team]}{i}/", frame=frame)

    model = spec.compile()
    apply_joint_limits(model, cfg.physics)
    agents = [_index_agent(model, team, i, cfg.agent_config(team).target)
              for team in TEAMS for i in range(cfg.team_sizes[team])]
    size_of = lambda bit: mujoco.mj_stateSize(model, bit)  # noqa: E731
    qpos_offset = size_of(mujoco.mjtState.mjSTATE_TIME)
    qvel_offset = qpos_offset + size_of(mujoco.mjtState.mjSTATE_QPOS)
    nstate = size_of(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return World(model=model, agents=agents, qpos_offset=qpos_offset, qvel_offset=qvel_offset, nstate=nstate)


def _index_agent(model: mujoco.MjModel, team: str, i: int, target: str) -> AgentIndex:
    prefix = f"{_PREFIX[team]}{i}/"
    root = model.joint(prefix + "root")
    joints = [j for j in range(model.njnt) if model.joint(j).name.startswith(prefix) and j != root.id]
    qpos = np.concatenate([np.arange(root.qposadr[0], root.qposadr[0] + 7), model.jnt_qposadr[joints]])
    qvel = np.concatenate([np.arange(root.dofadr[0], root.dofadr[0] + 6), model.jnt_dofadr[joints]])
    joint_names = [model.joint(j).name for j in joints]
    ctrl = np.array([model.actuator(name).id for name in joint_names])  # actuators are named like joints
    joint_range = model.jnt_range[joints].copy()
    return AgentIndex(team=team, index=i, name=f"{_PREFIX[team].capitalize()}{i}", qpos=qpos, qvel=qvel, ctrl=ctrl,
                      joint_range=joint_range, action_range=action_range(target, joint_range),
                      ctrl_range=model.actuator_ctrlrange[ctrl].copy(), torso=model.body(prefix + "torso").id)
