"""The simulated world: one clock for the virtual arm and the virtual handheld, on the flange or in a hand.

Lock-step and deterministic: nothing runs unless ``advance`` (or a read on ``device_link()``) moves the clock.
Frames: the robot base sits in ENU earth at ``base_to_earth`` (identity: base z up, base x east, base y north);
the handheld's true motion is always given in ENU earth (docs/simulator.md, "Virtual arm and world").
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from imuarm.kinematics import check_rigid as _check_transform
from imuarm.quaternion import conjugate as quat_conjugate, multiply as quat_multiply, to_matrix as quat_to_matrix
from imuarm.sim.arm import ArmSim
from imuarm.sim.handheld import VirtualHandheld
from imuarm.sim.link import SimLink
from imuarm.sim.motion import MotionSource, MotionState

__all__ = ["AnchoredMotion", "World", "WorldClock", "base_to_earth_transform"]


def base_to_earth_transform(
    yaw_rad: float = 0.0, pitch_rad: float = 0.0, roll_rad: float = 0.0, pos_m: ArrayLike = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """4×4 pose of the robot base in ENU earth: R = Rz(yaw)·Ry(pitch)·Rx(roll), origin at pos_m.

    Yaw turns base x away from east (towards north for yaw > 0); pitch and roll are the base's tilt, which
    calibration estimates (a level base has both 0).
    """
    cy, sy, cp, sp, cr, sr = (f(a) for a in (yaw_rad, pitch_rad, roll_rad) for f in (math.cos, math.sin))
    t = np.eye(4)
    t[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    t[:3, 3] = np.asarray(pos_m, dtype=float)
    return t


class AnchoredMotion:
    """A motion source moved rigidly so that at t0_s it coincides with a given state: B(t) = A·H(t), A = B(t0)·H(t0)⁻¹.

    Body rates and angular accelerations are the source's; positions, velocities and accelerations are turned by A.
    """

    def __init__(self, source: MotionSource, start: MotionState, t0_s: float) -> None:
        h0 = source.state(t0_s)
        self.source = source
        # q_A = q_B ⊗ q_H⁻¹,  p_A = p_B − R_A p_H
        self._q_a = quat_multiply(start.q_wxyz, quat_conjugate(h0.q_wxyz))
        self._r_a = quat_to_matrix(self._q_a)
        self._p_a = np.asarray(start.pos_earth_m, dtype=float) - self._r_a @ h0.pos_earth_m

    def state(self, t_s: float) -> MotionState:
        h = self.source.state(t_s)
        r = self._r_a
        return MotionState(
            quat_multiply(self._q_a, h.q_wxyz),
            h.omega_body_rad_s,
            r @ h.acc_earth_m_s2,
            r @ h.pos_earth_m + self._p_a,
            r @ h.vel_earth_m_s,
            h.alpha_body_rad_s2,
        )


class WorldClock:
    """ManualClock-compatible view of the World's time: calling it reads World.now(); setting ``t_s`` or calling
    ``advance`` moves the whole World (arm and handheld), so a SimLink on this clock drives the World."""

    def __init__(self, world: World) -> None:
        self._world = world

    def __call__(self) -> float:
        return self._world.now()

    @property
    def t_s(self) -> float:
        return self._world.now()

    @t_s.setter
    def t_s(self, value: float) -> None:
        self._world.advance(value)

    def advance(self, dt_s: float) -> None:
        self._world.advance(self._world.now() + dt_s)


class World:
    """Owns the clock, the arm and the handheld. The handheld keeps the motion it has until it is mounted on the
    flange (``mount_on_flange``) or taken in a hand (``take_in_hand``)."""

    def __init__(
        self, arm: ArmSim, device: VirtualHandheld, base_to_earth: ArrayLike | None = None, t0_s: float = 0.0
    ) -> None:
        self.arm = arm
        self.device = device
        self.base_to_earth = _check_transform(np.eye(4) if base_to_earth is None else base_to_earth, "base_to_earth")
        if arm.state.t_s > t0_s + 1e-12:
            raise ValueError(f"the arm's clock ({arm.state.t_s} s) is already past the World's start t0_s = {t0_s} s")
        self._t = float(t0_s)
        arm.advance(self._t)
        self._rx = bytearray()
        self._tasks: list = []
        self._tick_s = float("inf")
        self.clock = WorldClock(self)

    def now(self) -> float:
        return self._t

    def add_task(self, step, tick_s: float = 0.005) -> None:
        """Run step(t_s) at least every tick_s of world time, after the arm moved: the controller program's tasks
        (watchdog, next velocity segment, motion log) run between the arm's steps as on the controller."""
        if not tick_s > 0:
            raise ValueError(f"tick_s {tick_s}: expected a positive period")
        self._tasks.append(step)
        self._tick_s = min(self._tick_s, float(tick_s))

    def advance(self, t_s: float) -> None:
        """Move the World to t_s: the arm first, then the handheld, whose samples read the arm's history, then the
        tasks; in ticks of the tasks' period when there are tasks."""
        t_s = float(t_s)
        if t_s < self._t - 1e-12:
            raise ValueError(f"World.advance: t_s = {t_s} s is before now ({self._t} s); time only moves forward")
        while True:
            t_next = min(max(t_s, self._t), self._t + self._tick_s)
            self.arm.advance(t_next)
            self._rx += self.device.advance(t_next)  # also at t_s = now: frames sent now (ACKs) arrive now
            self._t = t_next
            for task in self._tasks:
                task(t_next)
            if t_next >= t_s:
                return

    def take_output(self) -> bytes:
        """The device's bytes that reached the host's end of the link so far (and not yet taken)."""
        data, self._rx = bytes(self._rx), bytearray()
        return data

    def mount_on_flange(self, mount: ArrayLike | None = None) -> None:
        """From now on the handheld is fixed to the flange; mount is its body pose in the flange frame (4×4)."""
        self.device.motion = self.arm.flange_motion(mount, self.base_to_earth)

    def take_in_hand(self, motion: MotionSource, anchor: bool = True) -> None:
        """From now on the handheld follows `motion`, moved rigidly so that it starts where the device is now
        (``anchor=False``: `motion` as given, in ENU earth)."""
        self.device.motion = AnchoredMotion(motion, self.device_state(), self._t) if anchor else motion

    def device_state(self, t_s: float | None = None) -> MotionState:
        """The handheld's true state (body frame → ENU earth) at t_s (default now)."""
        return self.device.motion.state(self._t if t_s is None else t_s)

    def device_link(self) -> SimLink:
        """A lock-step Transport to the handheld whose reads advance the whole World."""
        return SimLink(self.device, clock=self.clock, advance=self._advance_and_collect)

    def _advance_and_collect(self, t_s: float) -> bytes:
        self.advance(t_s)
        return self.take_output()
