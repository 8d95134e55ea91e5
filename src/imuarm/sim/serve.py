"""`imuarm sim`: serve the simulated cell, or the virtual handheld alone, on real endpoints until interrupted.

The command line (imuarm.cli) parses the options and calls `serve_cell` or `serve_device`; each prints where its
endpoints are (the first line once the pseudo-terminal exists, so that a script can wait for it) and serves in the
calling thread until Ctrl-C or `seconds` of wall time.
"""

from __future__ import annotations

from imuarm.protocol import controller as cp
from imuarm.sim.cell import SimCell, flange_mount
from imuarm.sim.faults import LinkFaults, load_fault_schedule, load_faults
from imuarm.sim.handheld import make_handheld
from imuarm.sim.pty_device import PtyDevice
from imuarm.sim.realtime import RealtimeLoop


MOUNTS = ("table", "flange")  # where `imuarm sim` puts the handheld


def _announce(text: str) -> None:
    print(text, flush=True)


def _serve(loop: RealtimeLoop, seconds: float | None) -> None:
    """Run `loop` here until Ctrl-C or `seconds`; its endpoints are closed on every way out."""
    try:
        loop.run(duration_s=seconds)
    except KeyboardInterrupt:
        pass
    finally:
        loop.stop()


def serve_device(
    model_path: str | None = None,
    seed: int = 0,
    faults_path: str | None = None,
    speed: float = 1.0,
    link: str | None = None,
    seconds: float | None = None,
) -> None:
    """The virtual handheld alone on a pseudo-terminal (`link`: also a symlink to it, a stable port name)."""
    faults = load_faults(faults_path, seed=seed) if faults_path else None
    device = make_handheld(model_path=model_path, seed=seed, faults=faults)
    pty = PtyDevice(device, speed=speed, link=link)
    _announce(f"virtual handheld on {pty.link or pty.path}" + (f" -> {pty.path}" if pty.link else ""))
    _announce("connect with: imuarm info --port " + str(pty.link or pty.path))
    _serve(pty, seconds)


def serve_cell(
    model_path: str | None = None,
    seed: int = 0,
    faults_path: str | None = None,
    speed: float = 1.0,
    link: str | None = None,
    seconds: float | None = None,
    host: str = "127.0.0.1",
    port: int = cp.COMMAND_PORT,
    monitor_port: int = cp.MONITOR_PORT,
    mount: str = "table",
) -> None:
    """The whole cell: the handheld on a pseudo-terminal, the controller on TCP host:port (monitor: monitor_port;
    0 picks free ports). faults_path: a schedule for the device and the controller links (docs/simulator.md).
    mount: "table" (the handheld lies still on the table, for teleoperation) or "flange" (fixed on the flange's
    calibration plate, `flange_mount()`, for `imuarm calibrate`)."""
    if mount not in MOUNTS:
        raise ValueError(f"mount: must be one of {', '.join(MOUNTS)}, got {mount!r}")
    schedule = load_fault_schedule(faults_path) if faults_path else {"device": [], "controller": []}
    cell = SimCell.create(seed=seed, model_path=model_path, faults=LinkFaults(schedule=schedule["device"], seed=seed))
    if mount == "flange":
        cell.world.mount_on_flange(flange_mount())
    rt = cell.serve(speed=speed, host=host, port=port, monitor_port=monitor_port, pty_link=link)
    rt.server.faults = schedule["controller"]
    _announce(f"virtual handheld on {rt.port_path}")
    _announce(f"virtual controller on {host}:{rt.server.port} (monitor {host}:{rt.server.monitor_port})")
    _announce(f"the handheld is {'on the flange' if mount == 'flange' else 'on the table'}")
    try:
        _serve(rt, seconds)
    finally:
        _announce(f"served {rt.deadlines.summary()}; watchdog stops in a late tick: {rt.watchdog_stops_late}")
