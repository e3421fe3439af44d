"""Agent types: the Ant (8 DOF, light, agile) and the Bug (12 DOF, bulkier, reaches further).

Geometry lives in the MJCF files under assets/; actuation, mass and reset settings here, as data.
Each arena profile (`eama.envs.profiles`) picks its own `AgentConfig` for both types; the
measured evidence (mass, footprint, torque, joint speed, push resistance) is printed by
`python -m eama.describe` and kept in docs/agents.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

ASSETS = Path(__file__).parent / "assets"

TARGETS = ("joint_range", "radians", "radians_saturated")  # how an action in [-1, 1] becomes a joint position target
NEUTRAL_POSES = ("mid", "zero")  # the reset pose before noise


@dataclass
class AgentConfig:
    """One agent type. Geometry comes from its MJCF; actuation, mass and reset from here."""

    xml: str  # MJCF file under eama/envs/assets/
    kp: float  # position-servo stiffness [N m / rad]
    kv: float  # position-servo damping [N m s / rad]
    max_torque: float  # actuator force range +- [N m]; inf: unbounded servo force
    density: float  # body density [kg / m^3]: sets mass with the geometry
    spawn_height: float  # torso z at reset [m]
    termination_height: float  # torso z below which the observation flag is 1 [m]
    joint_noise: float = 0.1  # U(-x, x) [rad] added to the neutral pose at reset
    # "joint_range": target = lo + (a + 1) / 2 (hi - lo), every action reaches a joint angle;
    # "radians": target = a itself in radians (the joints' limits then stop the motion);
    # "radians_saturated": a in radians saturated at the joint's range (what a hard limit does to
    # a target past it, statically: the joint rests on its limit; docs/environment.md, the limits row).
    target: str = "joint_range"
    neutral: str = "mid"  # reset pose: "mid" of each joint range, or "zero" clamped to the range
    joint_vel_noise: float = 0.0  # U(-x, x) [rad/s] joint velocities at reset
    joint_damping: float = 0.1  # passive joint damping [N m s / rad] (on top of the servo's kv)

    def validate(self, name: str = "agent") -> "AgentConfig":
        """ValueError naming the first setting out of range (checked by EnvConfig)."""
        if not isinstance(self.xml, str) or not (ASSETS / self.xml).is_file():
            raise ValueError(f"{name}.xml must name a file in {ASSETS}, got {self.xml!r}")
        positive = {"kp": self.kp, "density": self.density, "spawn_height": self.spawn_height}
        non_negative = {"kv": self.kv, "termination_height": self.termination_height, "joint_noise": self.joint_noise,
                        "joint_vel_noise": self.joint_vel_noise, "joint_damping": self.joint_damping}
        for key, value in positive.items():
            if not _is_number(value) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name}.{key} must be a finite number > 0, got {value!r}")
        for key, value in non_negative.items():
            if not _is_number(value) or not math.isfinite(value) or value < 0:
                raise ValueError(f"{name}.{key} must be a finite number >= 0, got {value!r}")
        if not _is_number(self.max_torque) or math.isnan(self.max_torque) or self.max_torque <= 0:
            raise ValueError(f"{name}.max_torque must be a number > 0 (inf: unbounded), got {self.max_torque!r}")
        if self.joint_noise > 1.0:  # a radian of noise already spans most joint ranges
            raise ValueError(f"{name}.joint_noise must be <= 1 rad, got {self.joint_noise!r}")
        if self.joint_vel_noise > 10.0:
            raise ValueError(f"{name}.joint_vel_noise must be <= 10 rad/s, got {self.joint_vel_noise!r}")
        if self.termination_height >= self.spawn_height:
            raise ValueError(f"{name}.termination_height ({self.termination_height!r}) must be below "
                             f"{name}.spawn_height ({self.spawn_height!r})")
        if self.target not in TARGETS:
            raise ValueError(f"{name}.target must be one of {TARGETS}, got {self.target!r}")
        if self.neutral not in NEUTRAL_POSES:
            raise ValueError(f"{name}.neutral must be one of {NEUTRAL_POSES}, got {self.neutral!r}")
        return self


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
