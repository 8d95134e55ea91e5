"""The teleoperation host loop: samples → calibration → attitude filter → law → supervisor → VEL/VELJ/STOP.

One `tick()` reads what the device sent, runs the per-sample pipeline on each new sample, refreshes the robot's
state, and sends the supervisor's command. The same object runs against hardware (serial port, TCP) and in the
simulator (lock-step links), because it only talks to a DeviceLink and a RobotClient.

`tick()` is the lock-step loop: one thread, deterministic, every step after the samples it read. In real time
(`imuarm teleop`), `RealtimeRunner` runs the same stages in two threads instead, so that the commands keep their
own schedule: an input thread reads the device and runs the per-sample pipeline, and a control thread steps the
supervisor every CONTROL_PERIOD_S on the latest attitude and sends its command, whatever the samples do
(docs/teleop.md §6).
"""

from __future__ import annotations

import gc
import json
import math
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from imuarm.attitude import Ahrs
from imuarm.attitude.ahrs import AhrsStatus
from imuarm.calibration.model import Calibration
from imuarm.device import DeviceLink, DeviceSample
from imuarm.robot import ConnectionLost, RobotClient, RobotError, RobotStatus
from imuarm.teleop.config import TeleopConfig
from imuarm.teleop.grip import GripControl, TapHold
from imuarm.teleop.laws import lead_attitude
from imuarm.teleop.supervisor import CommandKind, State, SupervisorStatus, Teleop, send

# VEL at 100 Hz, the IMU's rate: a new law value waits at most 10 ms (docs/teleop.md §10.3: 25 ms gave the step
# response 20 ms more); the controller's comm task polls every 10 ms, so it reads one VEL per poll
COMMAND_PERIOD_S = 0.010
COMMAND_SLACK_S = 0.001  # a step a few µs short of the period still sends: a 5 ms step grid must not slip a step
STATUS_PERIOD_S = 0.05  # robot state refresh (the supervisor wants it younger than 0.25 s)
STALL_LIMIT_S = 0.05  # a tick polls the device at most this long, so the watchdogs keep running
# SPEED's acceleration for streaming: a 50 ms segment (imuarm.sim.controller.T_SEG_S) reaches 250 mm/s only if
# AccelS ≥ |v|/T_seg (docs/controller-protocol.md §3); Power High's cap
STREAM_ACCEL_M_S2 = 5.0
CONTROL_PERIOD_S = 0.005  # real time: the control thread steps the supervisor this often (docs/safety.md §1)
LATE_CONTROL_S = 0.02  # real time: a control step this late breaks the loop's contract (a step every 10–20 ms)
# The least uncertainty a calibrated gyro's offset is given: it drifts between the calibration and its use (turn-on
# repeatability, temperature beyond the fitted tempco).
GYRO_BIAS_PRIOR_FLOOR_RAD_S = math.radians(0.05)


def gyro_bias_prior_rad_s(calibration: Calibration) -> float | None:
    """The filter's prior σ of the gyro offset that the calibration leaves: its fitted σ, at least the floor; or
    None for an uncalibrated gyro (the data-sheet scale and no offset, as ``Calibration.nominal`` gives), whose
    offset of up to a few °/s the filter must first measure while the handheld rests (docs/safety.md §3)."""
    g = calibration.gyr
    if np.array_equal(g.matrix, np.eye(3)) and not np.any(g.bias):
        return None
    return max(float(np.max(g.bias_std)), GYRO_BIAS_PRIOR_FLOOR_RAD_S)


@dataclass
class SessionStats:
    """What the terminal view and the demo report."""

    samples: int = 0
    commands: int = 0
    stops: int = 0
    latency_us: list = field(default_factory=list)  # per sample: bytes in → command decided (host CPU time)
    interventions: dict = field(default_factory=dict)  # reason → count

    def latency_percentiles(self) -> tuple[float, float]:
        if not self.latency_us:
            return float("nan"), float("nan")
        a = np.asarray(self.latency_us)
        return float(np.percentile(a, 50)), float(np.percentile(a, 99))


class TeleopSession:
    """Calibrated attitude from the handheld drives the arm through the supervisor (docs/teleop.md §6)."""

    def __init__(
        self,
        link: DeviceLink,
        robot: RobotClient,
        calibration: Calibration,
        config: TeleopConfig,
        mode: str = "seed",
        rate_hz: float = 100.0,
        model=None,
    ) -> None:
        self.link, self.robot, self.calibration = link, robot, calibration
        self.teleop = Teleop(config, mode, model)
        self.filter = Ahrs(rate_hz)
        prior = gyro_bias_prior_rad_s(calibration)
        if prior is not None:  # calibrated: the offset is removed already, known to about its σ
            self.filter.set_bias(np.zeros(3), prior)
        self._convert = calibration.sample_converter().apply  # counts → SI, body frame (Calibration.sample_converter)
        self._use_mag = calibration.mag is not None
        self.stats = SessionStats()
        self.q = None  # latest attitude, body → ENU
        self.q_law = None  # the law's input: q with the lead (TeleopConfig.lead_s)
        self.sample_t_s = None  # host time of the latest sample
        self.status: SupervisorStatus | None = None
        self.robot_status: RobotStatus | None = None
        self._robot_t_s: float | None = None
        self._last_t_dev: float | None = None
        self._first_t_dev: float | None = None
        self._next_cmd_s = 0.0
        self._next_status_s = 0.0
        self.link_ok = True
        self._rx_t: float | None = None
        self._rx_obs_s = 0.0
        self.log = None  # a TeleopRecorder (record_to): what the session computed and sent goes to the recording
        link.observers.insert(0, self._on_link_event)
        # the grabber (docs/teleop.md §9): double taps drive the gripper, a tap's spike is kept from the law
        self.grip = GripControl(config.grip_max_speed_m_s)
        self.tap_hold = TapHold(config.tap_hold_threshold_m_s2, config.tap_hold_s)
        link.taps.clear()  # taps from before the session are not the operator's at the arm

    def record_to(self, recorder) -> "TeleopSession":
        """Record the estimated attitude, the robot states, the supervisor's steps and every command into
        `recorder` (an imuarm.record.Recorder, usually attached to this session's link), and the teleop settings as
        its `imuarm.teleop` metadata; docs/recording.md."""
        self._teleop_log().recorder = recorder
        recorder.before_close.append(self.log.flush)
        settings = {k: json.dumps(v) for k, v in self.teleop.config.to_dict().items()}  # YAML keys, user units
        recorder.add_metadata("imuarm.teleop", {**settings, "mode": json.dumps(self.teleop.law.mode)})
        return self

    def view_to(self, view) -> "TeleopSession":
        """Feed the same messages to a live view (imuarm.view.live.LiveView), with the law's deadbands."""
        self._teleop_log().view = view
        self.grip.view = view  # the grabber's events in the view's log
        view.before_close.append(self.log.flush)
        c = self.teleop.config
        view.set_deadbands((c.deadband_roll_rad, c.deadband_pitch_rad, c.deadband_yaw_rad))
        return self

    def _teleop_log(self):
        from imuarm.teleop.recording import TeleopRecorder

        if self.log is None:
            self.log = TeleopRecorder()
        return self.log

    def _on_link_event(self, kind: str, t: float, data) -> None:
        if kind == "rx":
            # decode starts now: the latency clock of the samples in these bytes (observers' time excluded)
            self._rx_t, self._rx_obs_s = time.perf_counter(), self.link.observer_time_s

    def setup_robot(self, lo_m, hi_m) -> None:
        """Power High, teleoperation speed and watchdog, the controller's workspace box (docs/safety.md §4 "Power
        High for teleoperation").

        Power Low limits SpeedS and AccelS to the C3's defaults (50 mm/s, 200 mm/s² to verify; the controller
        refuses more, docs/controller-protocol.md §6), with which a 50 ms streaming segment reaches only
        √(AccelS·|v|·T_seg) ≈ 22 mm/s. So teleoperation asks for POWER,HIGH and sets SPEED to the supervisor's own
        cap (speed_limit_mm_s, at most 250), which the controller then keeps as VEL's cap, at the acceleration a
        segment needs to reach it (|v|/T_seg, STREAM_ACCEL_M_S2).
        """
        v = self.teleop.config.speed_limit_m_s
        self.robot.power(True)
        self.robot.speed(v, STREAM_ACCEL_M_S2, STREAM_ACCEL_M_S2)
        self.robot.watchdog(0.1)
        if self.teleop.law.mode == "joint":  # VELJ segments ramp at the SPEEDJ accelerations: the joints' maxima
            self.robot.speed_joints(10, 100, 100)
        self.robot.workspace(lo_m, hi_m)

    def tick(self, poll_s: float = 0.01) -> SupervisorStatus:
        """One pass of the loop; call it continuously (every ≤ 20 ms, also when no sample arrives)."""
        self._refresh_robot(self.link.transport.now())  # first: its round trip is not per-sample processing
        self._handle_taps()  # a grip takes the arm to rest and back: before this tick's samples, not after them
        new = self._read_samples(poll_s)
        now = self.link.transport.now()
        cmd, st = self._decide(now, self.q, self.sample_t_s, self.q_law)
        if new and self._rx_t is not None:
            observers_s = self.link.observer_time_s - self._rx_obs_s  # recording is not the pipeline's cost
            self.stats.latency_us.append((time.perf_counter() - self._rx_t - observers_s) * 1e6)
        self._act(now, cmd, st)
        if self.log is not None:  # the command is out: now the recording (not in the latency above)
            self.log.write()
        return st

    def _read_samples(self, poll_s: float) -> list[DeviceSample]:
        """Poll the device (at most STALL_LIMIT_S) and run the per-sample pipeline on what arrived."""
        self.link.poll(min(poll_s, STALL_LIMIT_S))
        new = self.link.pending()
        for s in new:
            self._process_sample(s)
        return new

    def _decide(self, now: float, q, sample_t_s: float | None, q_law=None):
        """The supervisor's step at host time `now` on the attitude q of the sample that arrived at sample_t_s (the
        law on q_law, q with the lead, when given)."""
        trust = {}
        if self.teleop.state is State.ARMING:  # the engage check's inputs (not needed, not paid for, once engaged)
            age = None if self._first_t_dev is None else self._last_t_dev - self._first_t_dev
            trust = {
                "gyro_bias_std_rad_s": self.filter.bias_sigma,
                "filter_age_s": age,
                "acc_rejected": bool(self.filter.status & AhrsStatus.ACC_REJECTED),
            }
        return self.teleop.step(
            now,
            q,
            sample_t_s,
            q_law_wxyz=q_law,
            link_ok=self.link_ok,
            robot=self.robot_status,
            robot_t_s=self._robot_t_s,
            **trust,
        )

    def _act(self, now: float, cmd, st: SupervisorStatus) -> None:
        """Send the step's STOP at once, its VEL every COMMAND_PERIOD_S."""
        due = now >= self._next_cmd_s - COMMAND_SLACK_S
        self._count(st)
        sent = None
        if cmd.kind is CommandKind.STOP or (cmd.kind in (CommandKind.VEL, CommandKind.VELJ) and due):
            sent = cmd if self._send(cmd) else None
            self._next_cmd_s = now + COMMAND_PERIOD_S
        self.status = st
        if self.log is not None:
            self.log.step(now, st, sent)

    def _process_sample(self, s: DeviceSample) -> None:
        # counts → SI in the device body frame (the law wants the handheld's attitude, not the sensor board's):
        # one call into the core (core/src/calib.c); the magnetometer only when it has a fresh sample and the
        # calibration a magnetometer part (otherwise the filter runs 6D: yaw from the gyro alone)
        mag = s.mag if self._use_mag and s.mag_fresh else None
        acc, gyr, mag = self._convert(s.acc, s.gyr, mag, s.temp)
        dt = None if self._last_t_dev is None else s.t_dev_s - self._last_t_dev
        self._last_t_dev = s.t_dev_s
        if self._first_t_dev is None:
            self._first_t_dev = s.t_dev_s
        self.filter.update(gyr, acc, mag, dt)
        # Ahrs.quaternion is a fresh array each call: no copy needed; during a tap's spike the law keeps the
        # attitude from before it (TapHold)
        self.q = self.tap_hold.filter(acc, s.t_dev_s, self.q, self.filter.quaternion)
        self.q_law = self._lead(self.q, gyr)
        self.sample_t_s = s.t_host_s
        self.stats.samples += 1
        if self.log is not None:
            self.log.attitude(s.t_host_s, self.q)

    def _lead(self, q, gyr):
        """The law's input: q carried on by the lead along the bias-corrected body rate (docs/teleop.md §10.4)."""
        c = self.teleop.config
        if c.lead_s <= 0.0 or self.tap_hold.holding or q is None:  # a tap's spike: the held attitude, not led
            return q
        return lead_attitude(q, gyr - self.filter.bias, c.lead_s, c.lead_max_rad)

    def _refresh_robot(self, now: float) -> None:
        if now < self._next_status_s or not self.link_ok:
            return
        self._next_status_s = now + STATUS_PERIOD_S
        try:
            self.robot_status, self._robot_t_s = self.robot.status(), self.robot.lines.now()
        except ConnectionLost:
            self.link_ok = False
            return
        if self.log is not None:
            self.log.robot(self._robot_t_s, self.robot_status)
        self.teleop.supervisor.prime(self.robot_status)  # the Jacobian work belongs to the state, not each sample

    def _handle_taps(self) -> None:
        """The device's TAP events since the last pass: a double tap while engaged toggles the gripper (GripControl);
        a grip brings the arm to rest and takes time, so the robot's state is read again afterwards."""
        drove = False
        while self.link.taps and self.link_ok:
            t_dev, t_host, tap = self.link.taps.popleft()
            if self.grip.view is not None:  # as the recording has it (/device/tap), so a replay draws the same
                self.grip.view.put("/device/tap", t_host, {"t_dev_s": t_dev, "taps": tap.taps, "axes": tap.axes})
            v_sent = self.status.v_out_m_s if self.status is not None else np.zeros(3)
            try:
                drove |= self.grip.on_tap(tap, t_host, self.engaged, self.robot, self.robot_status, v_sent)
            except ConnectionLost:
                self.link_ok = False
        if drove:
            self._next_status_s = 0.0
            self._refresh_robot(self.link.transport.now())

    def _send(self, cmd) -> bool:
        """Send the command; True if it went out (an ERR 24 answer too), False if the link was lost."""
        try:
            send(self.robot, cmd)
        except ConnectionLost:
            self.link_ok = False  # the next step latches LINK_LOST; the controller stops on its own (LINK)
            return False
        except RobotError as exc:
            if exc.code != 24:  # 24: still stopping after a VEL 0; the next VEL will do
                raise
        self.stats.commands += 1
        self.stats.stops += cmd.kind is CommandKind.STOP
        return True

    def _count(self, st: SupervisorStatus) -> None:
        for iv in st.interventions:
            key = iv.code.name
            self.stats.interventions[key] = self.stats.interventions.get(key, 0) + 1

    @property
    def engaged(self) -> bool:
        return self.teleop.state is State.ENGAGED


class RealtimeRunner:
    """A TeleopSession in real time: the device's samples and the arm's commands on two threads, so that neither
    waits for the other (docs/teleop.md §6).

    - the input thread polls the device (`poll_s` at a time), runs the per-sample pipeline on what arrived, and
      publishes the latest attitude and its arrival time;
    - the control thread wakes every `period_s` on its own deadlines: it refreshes the robot's state (every
      STATUS_PERIOD_S), steps the supervisor on the latest published attitude, and sends its STOP at once and its
      VEL every COMMAND_PERIOD_S. A burst of samples, a slow decode or a stalled device read delays neither the
      commands nor the stale-stream watchdog, which sees the sample's arrival time, not when it was processed.

    The supervisor is only ever stepped by the control thread, under `lock`; an operator's request (engage,
    disengage, estop, reset) is made under the same lock (`with runner.lock:`). A control step that starts
    LATE_CONTROL_S or more after its deadline counts in `late_steps` (`worst_late_s`). An exception in either
    thread stops both; `check()` raises it. `clock` and `sleep` are the host clock (that of the samples' arrival
    times, `link.transport.now`) and the wait: a test passes its own.
    """

    def __init__(
        self,
        session: TeleopSession,
        poll_s: float = 0.005,
        period_s: float = CONTROL_PERIOD_S,
        clock=None,
        sleep=time.sleep,
    ) -> None:
        self.session, self.poll_s, self.period_s = session, poll_s, period_s
        self.clock = clock if clock is not None else session.link.transport.now
        self._sleep = sleep
        self.lock = threading.Lock()  # the supervisor and the robot link: the control thread and the operator
        # (attitude, its sample's arrival time, the law's attitude with the lead): one reference, replaced whole
        self._latest = (session.q, session.sample_t_s, session.q_law)
        self._stopping = threading.Event()
        self._threads: list[threading.Thread] = []
        self.failures: list[BaseException] = []
        self._next_s: float | None = None  # the next control step's deadline (host clock)
        self.control_steps = 0
        self.late_steps = 0
        self.worst_late_s = 0.0

    def start(self) -> "RealtimeRunner":
        """Start both threads (once); returns self."""
        if self._threads:
            raise RuntimeError("RealtimeRunner is already running: start() it once")
        # what exists now (modules, the session) is left out of the collector's scans until stop(): a full
        # collection over it stalled both threads for tens of ms (as in the simulator, docs/simulator.md)
        gc.collect()
        gc.freeze()
        for name, body in (("imuarm-teleop-input", self.input_step), ("imuarm-teleop-control", self._control_loop)):
            t = threading.Thread(target=self._guard, args=(body,), name=name, daemon=True)
            self._threads.append(t)
            t.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """End both threads and wait for them (a control step in a robot round trip finishes it first)."""
        self._stopping.set()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=timeout_s)
        gc.unfreeze()

    def check(self) -> None:
        """Raise the first exception either thread ended on (it stopped both)."""
        if self.failures:
            raise self.failures[0]

    @property
    def running(self) -> bool:
        return not self._stopping.is_set()

    def _guard(self, body) -> None:
        try:
            while not self._stopping.is_set():
                body()
        except BaseException as exc:  # noqa: BLE001  (kept for check(); the other thread stops too)
            self.failures.append(exc)
            self._stopping.set()

    def input_step(self) -> None:
        """One pass of the input thread: read the device, process its samples, publish the latest attitude."""
        s = self.session
        if s._read_samples(self.poll_s):
            self._latest = (s.q, s.sample_t_s, s.q_law)
        if s.log is not None:  # after publishing: the control thread already has the attitude
            s.log.write()

    def _control_loop(self) -> None:
        while not self._stopping.is_set():
            wait_s = 0.0 if self._next_s is None else self._next_s - self.clock()
            if wait_s > 0:
                self._sleep(wait_s)
                continue
            self.control_step()

    def control_step(self) -> SupervisorStatus:
        """One step of the control thread, due now: robot state, supervisor, command; the next deadline."""
        now = self.clock()
        deadline = now if self._next_s is None else self._next_s
        if now - deadline >= LATE_CONTROL_S:
            self.late_steps += 1
            self.worst_late_s = max(self.worst_late_s, now - deadline)
        nxt = deadline + self.period_s
        self._next_s = nxt if nxt > now else now + self.period_s  # the grid, unless late: then no burst of steps
        self.control_steps += 1
        s = self.session
        with self.lock:
            s._refresh_robot(now)
            s._handle_taps()
            q, sample_t_s, q_law = self._latest
            now = self.clock()  # after the round trip, as tick() steps after its reads
            cmd, st = s._decide(now, q, sample_t_s, q_law)
            s._act(now, cmd, st)
        if s.log is not None:  # the command is out, the lock free for the operator
            s.log.write()
        return st
