"""Agent types: the Ant (8 DOF, light, weak, agile) and the Bug (12 DOF, heavier, stronger).

Geometry lives in the MJCF files under assets/; mass, actuation and spawn settings here.
The defaults are chosen so that one bug beats one ant but cooperating ants can win; the
measured evidence is printed by `python -m eama.envs.describe` and kept in docs/agents.md.
Measured with these defaults (docs/agents.md): ant 0.91 kg, push resistance 9.5 N, peak hip
speed 23 rad/s; bug 1.78 kg, 17 N, 6 rad/s. In full arena episodes with scripted chasing agents
one bug beats one ant 16/16, while 3 ants beat one bug 16/16.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ASSETS = Path(__file__).parent / "assets"


@dataclass
class AgentConfig:
    """One agent type. Geometry comes from its MJCF; actuation and mass from here."""

    xml: str  # MJCF file under eama/envs/assets/
    kp: float  # position-servo stiffness [N m / rad]
    kv: float  # position-servo damping [N m s / rad]
    max_torque: float  # actuator force range +- [N m]: the agent's strength
    density: float  # body density [kg / m^3]: sets mass with the geometry
    spawn_height: float  # torso z at reset [m]
    termination_height: float  # torso z below which the observation flag is 1 [m]
    joint_noise: float = 0.1  # U(-x, x) [rad] added to the neutral pose at reset


def default_ant() -> AgentConfig:
    # Light (density 5 on the nv_ant geometry: 0.91 kg), stiff fast servos but a low torque cap.
    return AgentConfig(xml="ant.xml", kp=40.0, kv=1.0, max_torque=6.0, density=5.0,
                       spawn_height=0.75, termination_height=0.31)


def default_bug() -> AgentConfig:
    # Bulky (RoboSumo bug x1.15, density 6: 1.78 kg) with a high torque cap but soft, well-damped
    # servos: strong and slow. kp is the balance knob: at kp 40 one bug also beat three scripted
    # ants (0/16 ant wins); at kp 20 three ants win 16/16 and one ant still loses 16/16.
    return AgentConfig(xml="bug.xml", kp=20.0, kv=3.0, max_torque=15.0, density=6.0,
                       spawn_height=0.6, termination_height=0.31)
