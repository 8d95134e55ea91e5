"""Joint mode's smoothness on the virtual C3: VELJ streaming (joint segments blended with Go … CP) against the
report's first method, discrete JTran steps that each start and end at rest (docs/teleop.md §8).

Both drive J1 at the same mean rate for 2 s on the twin (lock-step, imuarm.sim.controller over the protocol's lines).
Then a whole joint-mode session (lock-step, from the handheld's counts: imuarm.teleop.session on imuarm.sim.cell): the
handheld held level, engaged, yawed by 45° and held (J1 at 30·45/90 = 15 °/s); the same figures over the hold.
Printed per method: the mean rate over the steady part, the speed dips (the least rate there, how much of the time the
rate is below half the commanded one, and how often per second it falls to rest, below 5 %), the RMS acceleration,
and the RMS and peak jerk of J1 (d³q/dt³ of the arm's 1 ms joint history,
differentiated once more from its q̈). Run: .venv/bin/python bench/teleop_joint.py [--rate DEG_S] [--accel PCT] [--step DEG]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from imuarm.sim.arm import ArmSim
from imuarm.sim.controller import TICK_S, ControllerProgram

DURATION_S = 2.0
STEADY_FROM_S = 0.5  # the steady part: after the start-up ramps, before the end
from imuarm.teleop.session import COMMAND_PERIOD_S  # the host's VELJ period


class Twin:
    """The controller program and its arm, stepped every TICK_S as the World runs them."""

    def __init__(self, accel_pct: float) -> None:
        self.arm = ArmSim()
        self.prog = ControllerProgram(self.arm)
        self.t = 0.0
        # teleoperation runs in Power High (setup_robot): Power Low caps SPEEDJ at 5 %
        for i, line in enumerate(("HELLO,1", "MOTOR,ON", "POWER,HIGH", f"SPEEDJ,10,{accel_pct:g},{accel_pct:g}")):
            self.request(f"{i + 1},{line}")

    def request(self, line: str) -> str:
        self.prog.handle_line(line, self.t)
        out = self.prog.outbox.pop(0)
        if ",ERR," in out:
            raise RuntimeError(f"{line} refused: {out.strip()}")
        return out

    def tick(self) -> None:
        self.t += TICK_S
        self.arm.advance(self.t)
        self.prog.step(self.t)


def run_velj(rate_deg_s: float, accel_pct: float) -> Twin:
    twin, seq, next_cmd = Twin(accel_pct), 10, 0.0
    while twin.t < DURATION_S:
        if twin.t >= next_cmd - 1e-9:
            seq += 1
            twin.request(f"{seq},VELJ,{rate_deg_s:g},0,0,0,0,0")
            next_cmd += COMMAND_PERIOD_S
        twin.tick()
    twin.request(f"{seq + 1},STOP")
    return twin


def run_jtran(rate_deg_s: float, accel_pct: float, step_deg: float) -> Twin:
    """JTran 1, step_deg, again and again: each a PTP motion of its own (no CP: it starts and ends at rest), at the
    Speed that moves J1 at the commanded rate between its ramps, the next one sent as soon as the queue is free."""
    twin, seq = Twin(accel_pct), 10
    vmax = math.degrees(twin.arm.model.joint_speed_max_rad_s[0])
    twin.request(f"{seq},SPEEDJ,{min(10.0, 100 * rate_deg_s / vmax):g},{accel_pct:g},{accel_pct:g}")
    while twin.t < DURATION_S:
        if twin.arm.queue_free():
            seq += 1
            q = np.degrees(twin.arm.commanded_joints())
            q[0] += step_deg
            twin.request(f"{seq},GOJ," + ",".join(f"{x:.6f}" for x in q))
        twin.tick()
    return twin


def run_session() -> tuple[object, np.ndarray, float]:
    """A joint-mode TeleopSession on the lock-step cell: level, engage, yaw 45° and hold. Returns the arm, the
    J1 rates the supervisor sent ((t, deg/s) rows) and the end (world time)."""
    from imuarm.demo.cell import truth_calibration
    from imuarm.demo.teleop import START_Q_RAD
    from imuarm.sim.cell import SimCell
    from imuarm.sim.motion import Hold, Rotate, ScriptedMotion, StaticMotion
    from imuarm.teleop.config import TeleopConfig
    from imuarm.teleop.session import TeleopSession

    cell = SimCell.create(seed=2)
    robot, link = cell.robot(), cell.device_link()
    robot.motor(True)
    robot.go_joints(START_Q_RAD)
    robot.wait(30.0)
    cell.world.take_in_hand(StaticMotion((1.0, 0.0, 0.0, 0.0)))
    link.identify()
    link.start_stream()
    session = TeleopSession(link, robot, truth_calibration(cell), TeleopConfig(), "joint", model=cell.arm.model)
    session.setup_robot(np.array([-0.68, -0.68, -0.18]), np.array([0.68, 0.68, 0.78]))
    session.teleop.engage()
    t0 = cell.world.now()
    yaw = Rotate((0, 0, 1), math.radians(45.0), math.radians(60.0), ramp_s=0.2, frame="earth")
    cell.world.take_in_hand(ScriptedMotion([Hold(2.0), yaw, Hold(4.0)], t0_s=t0))
    sent = []
    while cell.world.now() < t0 + 6.0:
        st = session.tick(0.005)
        if st.qdot_out_rad_s is not None:
            sent.append((cell.world.now(), math.degrees(float(st.qdot_out_rad_s[0]))))
    return cell.arm, np.array(sent), cell.world.now()


def smoothness(twin, rate_deg_s: float, t0_s: float = STEADY_FROM_S, t1_s: float = DURATION_S - 0.05) -> dict:
    arm = twin.arm if isinstance(twin, Twin) else twin
    t, q, qd, qdd = arm.history()
    grid = np.arange(max(t0_s, float(t[0])), t1_s, 0.001)
    rate = np.degrees(np.interp(grid, t, qd[:, 0]))
    acc = np.degrees(np.interp(grid, t, qdd[:, 0]))
    jerk = np.gradient(acc, grid)
    return {
        "mean": float(np.mean(rate)),
        "min": float(np.min(rate)),
        "below_half": float(np.mean(rate < 0.5 * rate_deg_s)),
        "acc_rms": float(np.sqrt(np.mean(acc**2))),
        "stops_per_s": float(np.sum(np.diff((rate < 0.05 * rate_deg_s).astype(int)) == 1) / (grid[-1] - grid[0])),
        "jerk_rms": float(np.sqrt(np.mean(jerk**2))),
        "jerk_peak": float(np.max(np.abs(jerk))),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=27.0, help="J1 rate, deg/s (default 27: 6 %% of 450 deg/s)")
    ap.add_argument(
        "--accel",
        type=float,
        default=20.0,
        help="SPEEDJ acceleration of the JTran steps, %% (default 20; VELJ sets its own)",
    )
    ap.add_argument("--step", type=float, default=3.0, help="JTran step, deg (default 3)")
    a = ap.parse_args()
    print(
        f"J1 at {a.rate:g} deg/s (JTran: SPEEDJ accel {a.accel:g} %), steady part {STEADY_FROM_S}..{DURATION_S - 0.05} s"
    )
    print(
        f"{'method':<28} {'mean °/s':>9} {'min °/s':>8} {'<50 % time':>10} {'stops/s':>8} {'acc rms °/s²':>13} "
        f"{'jerk rms °/s³':>14} {'peak':>9}"
    )
    for name, twin in (
        ("VELJ (Go … CP segments)", run_velj(a.rate, a.accel)),
        (f"JTran steps of {a.step:g}°", run_jtran(a.rate, a.accel, a.step)),
    ):
        m = smoothness(twin, a.rate)
        print(
            f"{name:<28} {m['mean']:9.2f} {m['min']:8.2f} {m['below_half'] * 100:9.1f}% {m['stops_per_s']:8.1f} "
            f"{m['acc_rms']:13.0f} {m['jerk_rms']:14.0f} {m['jerk_peak']:9.0f}"
        )
    arm, sent, t_end = run_session()
    t0, t1 = t_end - 1.9, t_end - 0.05  # the hold's last 1.85 s (the arm keeps 2 s of history)
    window = sent[(sent[:, 0] >= t0) & (sent[:, 0] <= t1), 1]
    m = smoothness(arm, float(np.mean(window)), t0, t1)
    print(
        f"\njoint-mode session, yaw 45° held (the law: 15 deg/s at exactly 45°): J1 sent {window.min():.2f}.."
        f"{window.max():.2f} deg/s, mean {np.mean(window):.2f} (the filter's yaw creeps: the magnetometer is uncalibrated); the arm over the same 1.85 s:"
    )
    print(
        f"{'VELJ (whole host loop)':<28} {m['mean']:9.2f} {m['min']:8.2f} {m['below_half'] * 100:9.1f}% "
        f"{m['stops_per_s']:8.1f} {m['acc_rms']:13.0f} {m['jerk_rms']:14.0f} {m['jerk_peak']:9.0f}"
    )


if __name__ == "__main__":
    main()
