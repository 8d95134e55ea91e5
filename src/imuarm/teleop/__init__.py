"""Teleoperation: control laws (attitude → TCP velocity) and the safety supervisor between them and the arm.

    law = ControlLaw(TeleopConfig.from_yaml("teleop.yaml"))     # or Teleop(config) for law + supervisor wired
    v_mm_s = velocity_commands(quats, rate_hz=100, mode="seed")  # offline, a whole recording

docs/teleop.md describes the laws and every setting, docs/safety.md the supervisor.
"""

from imuarm.teleop.config import AXES, MODES, TeleopConfig, parameter_table
from imuarm.teleop.laws import ControlLaw, LawOutput, law_angles, velocity_commands, within_deadbands, wrap_angle
from imuarm.teleop.supervisor import (
    Code,
    Command,
    CommandKind,
    Intervention,
    State,
    Supervisor,
    SupervisorInputs,
    SupervisorStatus,
    Teleop,
    braking_speed,
    send,
)

__all__ = [
    "AXES",
    "MODES",
    "TeleopConfig",
    "parameter_table",
    "ControlLaw",
    "LawOutput",
    "law_angles",
    "velocity_commands",
    "within_deadbands",
    "wrap_angle",
    "Code",
    "Command",
    "CommandKind",
    "Intervention",
    "State",
    "Supervisor",
    "SupervisorInputs",
    "SupervisorStatus",
    "Teleop",
    "braking_speed",
    "send",
]
