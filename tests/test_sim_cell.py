"""The whole simulated cell: the handheld on the virtual C3's flange, driven through RobotClient and DeviceLink."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from imuarm import kinematics as kin
from imuarm.device import DeviceLink
from imuarm.robot import RobotClient
from imuarm import chips
from imuarm.sim.cell import SimCell, flange_mount
from imuarm.sim.device_model import DeviceModel


def _sweep_rates(link: DeviceLink, robot: RobotClient, joint: int, rate_deg_s: float, angle_deg: float):
    link.start_stream()
    t0, t1 = robot.sweep(joint, np.radians(rate_deg_s), np.radians(angle_deg))
    samples = list(link.samples(duration_s=abs(angle_deg / rate_deg_s) + 1.0)) + link.pending()
    link.stop_stream()
    robot.wait(10.0)
    return samples, t0, t1


def test_a_sweep_of_joint_6_reads_as_its_rate_on_the_device_gyro_in_lock_step():
    cell = SimCell.create(seed=2, model=DeviceModel.ideal())  # noise- and error-free chips, exact clock
    cell.world.mount_on_flange(flange_mount())
    robot, link = cell.robot(), cell.device_link()
    robot.motor(True)
    link.identify()
    samples, t0, t1 = _sweep_rates(link, robot, 6, 30.0, 60.0)
    # device time = world time here (ideal clock); keep the samples inside the constant-rate window
    inside = [s for s in samples if t0 + 0.05 < s.t_dev_s < t1 - 0.05]
    gyr = chips.gyr_counts_to_rad_s(np.array([s.gyr for s in inside], float))
    # expected: the flange's angular velocity from the kinematics' Jacobian (J6 column × rate), in flange axes,
    # which are the device's axes on this mount
    q = robot.status().q_rad
    omega_base = kin.jacobian(q)[3:, 5] * np.radians(30.0)
    expected = kin.fk(q)[:3, :3].T @ omega_base
    lsb = np.radians(1.0 / chips.ITG3200_LSB_PER_DEG_S)
    np.testing.assert_allclose(gyr, np.tile(expected, (len(gyr), 1)), atol=lsb)


def test_imuarm_sim_serves_the_handheld_and_the_controller_in_real_time(tmp_path):
    port = tmp_path / "dev"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "imuarm.cli",
            "sim",
            "--port",
            "0",
            "--monitor-port",
            "0",
            "--link",
            str(port),
            "--seed",
            "3",
            "--seconds",
            "60",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert "virtual handheld on" in proc.stdout.readline()
        address = proc.stdout.readline().split(" on ")[1].split(" ")[0]
        robot = RobotClient.connect(address)
        link = DeviceLink.open(str(port), timeout_s=1.0)
        info = link.identify()
        robot.motor(True)
        assert robot.status().state == "IDLE"
        link.start_stream()
        n = sum(1 for _ in link.samples(count=50, idle_timeout_s=5.0))
        link.close()
        robot.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert info.device_id == 0x1A2B0000 + 3 and n == 50
