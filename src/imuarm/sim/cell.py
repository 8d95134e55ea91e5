"""The whole simulated work cell: a World with the virtual C3 and its controller program, and the virtual handheld.

Two ways to run it (ARCHITECTURE §4): lock-step in process (`robot()` and `device()` give a RobotClient and a
DeviceLink whose waits move world time), or real time behind the real endpoints (`serve()`: a pseudo-terminal for
the handheld, TCP command and monitor ports for the controller), which `imuarm sim` runs.
"""

from __future__ import annotations

import gc
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from imuarm.device import DeviceLink
from imuarm.protocol import controller as cp
from imuarm.robot import RobotClient
from imuarm.sim.arm import READY_Q_RAD, ArmSim
from imuarm.sim.controller import TICK_S, ControllerProgram, ProgramLines, ProgramTiming
from imuarm.sim.controller_server import ControllerServer
from imuarm.sim.faults import LinkFaults
from imuarm.sim.handheld import VirtualHandheld, make_handheld
from imuarm.sim.pty_device import PtyDevice
from imuarm.sim.realtime import Deadlines, RealtimeLoop, WallClock
from imuarm.sim.world import World, base_to_earth_transform


@dataclass
class SimCell:
    """World + arm + controller program + handheld, wired together."""

    world: World
    arm: ArmSim
    program: ControllerProgram
    device: VirtualHandheld

    @classmethod
    def create(
        cls,
        seed: int = 0,
        model_path: str | None = None,
        faults: LinkFaults | None = None,
        base_tilt_rad: tuple[float, float] = (0.0, 0.0),
        q0_rad=READY_Q_RAD,
        model=None,
        device: VirtualHandheld | None = None,
        timing: ProgramTiming | None = None,
    ) -> "SimCell":
        """A cell with a device drawn from `seed` (or loaded from model_path, or the DeviceModel `model`, or the
        VirtualHandheld `device` itself, e.g. a file's playback), the arm at rest at q0_rad, the handheld lying still
        on the table, the robot base tilted by (pitch, roll) in ENU; `timing` the controller program's
        (ProgramTiming, e.g. another T_seg for a bench), its defaults if None."""
        arm = ArmSim(q0_rad=q0_rad)
        if device is None:
            device = make_handheld(model_path=model_path, seed=seed, faults=faults, model=model)
        world = World(
            arm, device, base_to_earth=base_to_earth_transform(pitch_rad=base_tilt_rad[0], roll_rad=base_tilt_rad[1])
        )
        program = ControllerProgram(arm, timing=timing)
        world.add_task(program.step, TICK_S)
        return cls(world, arm, program, device)

    def robot(self) -> RobotClient:
        """A lock-step RobotClient to the controller program (says HELLO)."""
        client = RobotClient(ProgramLines(self.program, self.world))
        client.hello()
        return client

    def device_link(self, **kwargs) -> DeviceLink:
        """A lock-step DeviceLink to the handheld."""
        return DeviceLink(self.world.device_link(), **kwargs)

    def serve(
        self,
        speed: float = 1.0,
        host: str = "127.0.0.1",
        port: int = cp.COMMAND_PORT,
        monitor_port: int = cp.MONITOR_PORT,
        pty_link: str | None = None,
    ) -> "RealtimeCell":
        """Serve the cell in real time (scaled by `speed`) on a pseudo-terminal and two TCP ports."""
        return RealtimeCell(
            self,
            speed,
            ControllerServer(self.program, host, port, monitor_port),
            PtyDevice(self.device, speed=speed, link=pty_link),
        )


class RealtimeCell(RealtimeLoop):
    """Runs a SimCell at wall-clock speed: one loop moves the world, the pseudo-terminal and the TCP ports.

    The loop works in ticks of the controller program's period (TICK_S of simulated time, on a fixed grid): it
    sleeps until a tick's deadline, then advances the world to it, sends the device's bytes, and reads and answers
    what the host sent (so a request is executed at the first tick after it arrived, as a controller task does).
    A tick that starts late is counted and reported (`deadlines`, a `Deadlines`); one later than half the
    controller's watchdog timeout is an error, and a watchdog stop in a late tick is reported as possibly the
    simulator's (`watchdog_stops_late`). `run()` serves in this thread, `start()` (or `with`) in a background one; `stop()` closes the
    endpoints. `wall` and `sleep` are the wall clock and the wait (a test passes its own).
    """

    def __init__(
        self,
        cell: SimCell,
        speed: float,
        server: ControllerServer,
        pty: PtyDevice,
        wall: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
        report: Callable[[str], None] | None = None,
    ) -> None:
        WallClock(speed)  # a bad speed is refused before the warm-up's work
        _warm_up()
        # the objects made so far (modules, the cell) are left out of the collector's scans until close(): a full
        # collection in the loop scanned them all, 55-90 ms measured, and made ticks that late (docs/simulator.md);
        # before the clock starts, so that the collection here does not make the first tick late
        gc.collect()
        gc.freeze()
        super().__init__(speed, t0_s=cell.world.now(), wall=wall)
        self.cell, self.server, self.pty = cell, server, pty
        self._sleep = sleep
        self.deadlines = Deadlines(TICK_S, self.clock, self._error_after_s(), report=report)
        self.watchdog_stops_late = 0  # controller watchdog stops in a tick that started as late as an error

    def _error_after_s(self) -> float:
        return self.cell.program.settings.watchdog_s / 2

    @property
    def port_path(self) -> str:
        return str(self.pty.link or self.pty.path)

    def step(self) -> None:
        d = self.deadlines
        now = self.sim_time()
        due, wait_s = d.due(now)
        if not due:
            self._sleep(wait_s)
            return
        d.error_s = max(self._error_after_s(), d.late_s * 1.5)  # the host may have changed the WATCHDOG
        t = max(d.tick(now), self.cell.world.now())
        before = self.cell.program.stop_reason
        self.cell.world.advance(t)
        if d.last_late_s >= d.late_s and before != "WATCHDOG" and self.cell.program.stop_reason == "WATCHDOG":
            self.watchdog_stops_late += 1
            d.report(
                f"{d.name}: error: the controller's watchdog stopped the arm at {t:.3f} s in a tick that started "
                f"{d.last_late_s * 1e3:.0f} ms late: the host's lines of that time were not read yet, so the stop "
                "may be the simulator's, not the host's"
            )
        self.pty.write(self.cell.world.take_output())
        self.pty.poll(t)
        self.server.poll(t)

    def close(self) -> None:
        self.server.close()
        self.pty.close()
        gc.unfreeze()


def _warm_up() -> None:
    """Plan and run one short line on a scratch arm, so that the first real one (first calls into numpy's linear
    algebra, caches) does not stall the real-time loop for tens of milliseconds."""
    arm = ArmSim()
    target = arm.state.tcp_pose.copy()
    target[0, 3] += 0.01
    arm.move_linear(target, cp=True)
    arm.advance(0.2)


def flange_mount(offset_m=(0.0, 0.0, 0.03)) -> np.ndarray:
    """The handheld's pose on the flange's calibration plate: body axes along the flange's, `offset_m` out."""
    t = np.eye(4)
    t[:3, 3] = offset_m
    return t
