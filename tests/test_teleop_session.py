"""TeleopSession on the lock-step cell: the host loop from device counts to VEL commands, end to end."""

from __future__ import annotations

import math

import numpy as np
import pytest

from imuarm.calibration.model import Calibration
from imuarm.demo_cell import truth_calibration
from imuarm.sim.cell import SimCell
from imuarm.sim.motion import Hold, Rotate, ScriptedMotion, StaticMotion
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.demo_run import START_Q_RAD
from imuarm.teleop.session import TeleopSession
from imuarm.teleop.supervisor import State


def _session(calibration: Calibration, q_wxyz, cell: SimCell | None = None) -> tuple[SimCell, TeleopSession]:
    cell = cell if cell is not None else SimCell.create(seed=2)
    robot, link = cell.robot(), cell.device_link()
    robot.motor(True)
    robot.go_joints(START_Q_RAD)
    robot.wait(30.0)
    p0 = cell.arm.state.tcp_pose[:3, 3]
    cell.world.take_in_hand(StaticMotion(q_wxyz))
    link.identify()
    link.start_stream()
    cfg = TeleopConfig(workspace_min_m=tuple(p0 - 0.2), workspace_max_m=tuple(p0 + 0.2))
    session = TeleopSession(link, robot, calibration, cfg, "seed", model=cell.arm.model)
    session.setup_robot(p0 - 0.22, p0 + 0.22)
    session.teleop.engage()
    return cell, session


def _run(cell: SimCell, session: TeleopSession, seconds: float) -> None:
    t_end = cell.world.now() + seconds
    while cell.world.now() < t_end:
        session.tick(0.005)


@pytest.mark.parametrize("with_mag", [True, False])
def test_a_level_handheld_engages_and_holds_the_arm_still_with_or_without_a_magnetometer_part(with_mag):
    # a calibration file from a 6D routine has mag: null; the session then runs the filter without the
    # magnetometer (yaw from the gyro) instead of failing on the first sample
    cal = Calibration.nominal()
    cal = cal if with_mag else cal.replace(mag=None)
    cell, session = _session(cal, [1.0, 0.0, 0.0, 0.0])
    _run(cell, session, 1.5)
    assert session.engaged
    assert session.stats.samples >= 140  # 100 Hz for 1.5 s, less the link's first frames
    # level within the deadbands: the law commands nothing and the arm does not move
    assert np.all(session.status.v_out_m_s == 0.0)
    assert np.linalg.norm(cell.arm.state.tcp_vel_m_s) < 1e-9


def test_a_handheld_rolled_by_30_degrees_drives_x_at_a_third_of_the_maximum_speed():
    # held level (engages after 0.5 s), then the operator rolls the handheld by 30° at 60°/s and holds it: the
    # report's law gives 30/90 of 250 mm/s along +x, nothing on y and z
    cell = SimCell.create(seed=2)
    cell, session = _session(truth_calibration(cell), [1.0, 0.0, 0.0, 0.0], cell)
    t0 = cell.world.now()
    roll = ScriptedMotion([Hold(1.0), Rotate((1, 0, 0), math.radians(30.0), math.radians(60.0), ramp_s=0.2),
                           Hold(5.0)], t0_s=t0)
    cell.world.take_in_hand(roll)
    _run(cell, session, 2.5)
    assert session.engaged
    v = session.status.v_out_m_s
    # the attitude is the filter's on the device's true calibration: within a degree of 30°
    assert v[0] == pytest.approx(0.25 * 30.0 / 90.0, abs=0.25 / 90.0) and v[1] == 0.0 and v[2] == 0.0
    assert session.status.law.axis == "roll"
