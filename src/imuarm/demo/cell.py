"""Parts 2 and 3 of `imuarm demo`: calibration on the virtual C3, then teleoperation with that calibration."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from imuarm.calibration.cli import run_calibration
from imuarm.calibration.model import Calibration, SensorCal
from imuarm.sim.cell import SimCell, flange_mount
from imuarm.demo.lag import StepResponse, step_response
from imuarm.demo.pick_place import PickPlaceResult, run_pick_place
from imuarm.demo.teleop import TeleopResult, run_teleop
from imuarm.teleop.config import TeleopConfig

# The targets for the full method (docs/calibration.md): what the summary checks the errors against.
TARGETS = {
    "acc_scale_ppm": 100.0,
    "acc_bias_mg": 1.0,
    "acc_misalignment_deg": 0.01,
    "gyr_scale_ppm": 200.0,
    "gyr_bias_deg_s": 0.01,
}
BASE_TILT_RAD = (0.0017, -0.0012)  # (pitch, roll): the arm's base is not quite level; the full method finds it


def _row_angles_deg(k: np.ndarray) -> np.ndarray:
    """Angles between the sensitive axes (rows of K): 90° for a perfect triad; independent of the frame K is in."""
    rows = k / np.linalg.norm(k, axis=1, keepdims=True)
    return np.degrees(np.arccos(np.clip([rows[0] @ rows[1], rows[0] @ rows[2], rows[1] @ rows[2]], -1, 1)))


def truth_calibration(cell: SimCell) -> Calibration:
    """The simulated device's own error model as a Calibration (K, b, tempco, g-sensitivity, the board→body mount;
    the magnetometer at its nominal scale): what a perfect calibration would find, bias random walk excluded."""
    model = cell.device.sensor.model
    at, gt = model.acc_truth(), model.gyr_truth()
    z3, z33, t_ref = np.zeros(3), np.zeros((3, 3)), model.temperature.reference_c
    acc = SensorCal(
        bias=at.bias_m_s2,
        matrix=at.K,
        bias_std=z3,
        matrix_std=z33,
        tempco=np.array(model.accel.bias_tempco_m_s2_per_c),
        t_ref_c=t_ref,
    )
    gyr = SensorCal(
        bias=gt.bias_rad_s,
        matrix=gt.K,
        bias_std=z3,
        matrix_std=z33,
        tempco=np.array(model.gyro.bias_tempco_rad_s_per_c),
        t_ref_c=t_ref,
        g_sensitivity=gt.g_sensitivity,
    )
    nominal = Calibration.nominal(mag_part=cell.device.mag_part.name)
    return nominal.replace(acc=acc, gyr=gyr, mounting_rotation=model.mounting_matrix())


def calibration_errors(cal: Calibration, cell: SimCell, walks: tuple[np.ndarray, np.ndarray]) -> dict:
    """The calibration against the simulator's truth, in frame-independent terms: the scale of each axis (row
    norm of K), the bias of each axis (measured frame), and the angles between the axes (misalignment).

    The simulated biases random-walk (the gyro's by ~0.03 °/s over a 9-minute session); the truth a calibration
    can see is the model's bias plus the walk's mean over the session (`walks`: acc, gyro), which is used here.
    """
    model = cell.device.sensor.model
    temp_c = cal.acc.t_ref_c
    out = {}
    acc_t, gyr_t = model.acc_truth(temp_c), model.gyr_truth(temp_c)
    for name, est, true_k, true_b, unit_scale in (
        ("acc", cal.acc, acc_t.K, acc_t.bias_m_s2 + walks[0], 1e3 / 9.80665),
        ("gyr", cal.gyr, gyr_t.K, gyr_t.bias_rad_s + walks[1], np.degrees(1.0)),
    ):
        scale_err = (np.linalg.norm(est.matrix, axis=1) / np.linalg.norm(true_k, axis=1) - 1.0) * 1e6
        out[f"{name}_scale_ppm"] = np.abs(scale_err).max()
        out[f"{name}_bias_{'mg' if name == 'acc' else 'deg_s'}"] = np.abs((est.bias - true_b) * unit_scale).max()
        out[f"{name}_misalignment_deg"] = np.abs(_row_angles_deg(est.matrix) - _row_angles_deg(true_k)).max()
    return out


def make_cell(seed: int) -> SimCell:
    """The demo's cell: the arm's base slightly tilted, the handheld on the flange plate."""
    cell = SimCell.create(seed=seed, base_tilt_rad=BASE_TILT_RAD)
    cell.world.mount_on_flange(flange_mount())
    return cell


def run_cell_parts(out_dir: Path, seed: int, realtime: bool, speed: float, view=None) -> dict:
    """Calibrate on the flange with the full plan, then teleoperate; print and return both summaries. `view`: a
    LiveView that shows both (`imuarm demo --view`)."""
    cell = make_cell(seed)
    if view is not None:
        view.set_model(cell.arm.model)
    t0 = time.perf_counter()
    if realtime:
        return _realtime(cell, out_dir, speed, view)
    walks = _WalkProbe(cell)
    cal = run_calibration(
        cell.robot(),
        cell.device_link(),
        "full",
        out_dir / "calibration.yaml",
        walks,
        out_dir / "calibration.mcap",
        report_dir=out_dir / "calibration_plots",
        view=view,
    )
    calib = _calibration_summary(cal, cell, time.perf_counter() - t0, out_dir, walks.means())
    t1 = time.perf_counter()
    tele = run_teleop(cell, cal, out_dir / "teleop.mcap", view=view)
    summary = {"calibration": calib, "teleop": _teleop_summary(tele, time.perf_counter() - t1, step_response())}
    t2 = time.perf_counter()
    pick = run_pick_place(cell, cal, out_dir / "pick_place.mcap")
    summary["pick_place"] = _pick_place_summary(pick, time.perf_counter() - t2)
    return summary


def _realtime(cell: SimCell, out_dir: Path, speed: float, view=None) -> dict:
    """The same two parts through `imuarm sim`'s endpoints: a pseudo-terminal and TCP ports."""
    from imuarm.device import DeviceLink
    from imuarm.robot import RobotClient

    with cell.serve(speed=speed, port=0, monitor_port=0) as rt:
        t0 = time.perf_counter()
        link = DeviceLink.open(rt.port_path, timeout_s=1.0)
        robot = RobotClient.connect(f"127.0.0.1:{rt.server.port}", timeout_s=5.0)
        walks = _WalkProbe(cell)
        cal = run_calibration(
            robot,
            link,
            "full",
            out_dir / "calibration.yaml",
            walks,
            out_dir / "calibration.mcap",
            report_dir=out_dir / "calibration_plots",
            view=view,
        )
        calib = _calibration_summary(cal, cell, time.perf_counter() - t0, out_dir, walks.means())
        t1 = time.perf_counter()
        tele = run_teleop(cell, cal, out_dir / "teleop.mcap", link=link, robot=robot, rerun_now=False, view=view)
        link.close()
        robot.close()
    tele.rerun()  # the host alone, now that the real-time cell's thread has stopped
    print("\nimuarm demo — 3b. the grabber: lock-step only; run `imuarm demo` without --realtime for it")
    return {"calibration": calib, "teleop": _teleop_summary(tele, time.perf_counter() - t1, step_response())}


class _WalkProbe:
    """A progress callback of the routine that samples the simulated bias random walks at each segment's end."""

    def __init__(self, cell: SimCell) -> None:
        self.sensor, self.acc, self.gyr = cell.device.sensor, [], []

    def __call__(self, p) -> None:
        if p.kind in ("static", "sweep"):
            self.acc.append(self.sensor.acc_bias_walk_m_s2)
            self.gyr.append(self.sensor.gyr_bias_walk_rad_s)

    def means(self) -> tuple[np.ndarray, np.ndarray]:
        return np.mean(self.acc, axis=0), np.mean(self.gyr, axis=0)


def _calibration_summary(cal: Calibration, cell: SimCell, wall_s: float, out_dir: Path, walks) -> dict:
    errors = calibration_errors(cal, cell, walks)
    within = all(errors[k] <= v for k, v in TARGETS.items())
    print("\nimuarm demo — 2. calibration on the virtual C3 (full plan)")
    for key, target in TARGETS.items():
        print(f"  {key:22s} {errors[key]:10.4f}   target ≤ {target:g}   {'ok' if errors[key] <= target else 'MISSED'}")
    if cal.base_tilt_rad is not None:
        print(
            f"  base tilt (roll, pitch) found {np.degrees(cal.base_tilt_rad).round(4).tolist()} °, "
            f"true {np.degrees(BASE_TILT_RAD[::-1]).round(4).tolist()} °"
        )
    print(f"  solved in the session, {wall_s:.1f} s of wall time; file {out_dir / 'calibration.yaml'}")
    plots = sorted(str(p) for p in (out_dir / "calibration_plots").glob("*.png"))
    print(f"  plots: {', '.join(Path(p).name for p in plots)}")
    return {
        "errors": errors,
        "targets": TARGETS,
        "within_targets": within,
        "wall_s": wall_s,
        "plots": plots,
        "warnings": list(cal.warnings),
    }


PLACE_TOLERANCE_M = 0.005  # the block must end within 5 mm of its target


def _pick_place_summary(r: PickPlaceResult, wall_s: float) -> dict:
    ok = r.error_m <= PLACE_TOLERANCE_M and r.held_during_move
    print("\nimuarm demo — 3b. the grabber: pick a block up at one corner, put it down at the next (double taps)")
    s, t, f = r.start_m * 1e3, r.target_m * 1e3, r.final_m * 1e3
    print(f"  block at {s[0]:+7.1f} {s[1]:+7.1f} {s[2]:+7.1f} mm, target {t[0]:+7.1f} {t[1]:+7.1f} {t[2]:+7.1f} mm")
    print(
        f"  put down at {f[0]:+7.1f} {f[1]:+7.1f} {f[2]:+7.1f} mm: {r.error_m * 1e3:.1f} mm from the target "
        f"({'within' if ok else 'NOT within'} {PLACE_TOLERANCE_M * 1e3:.0f} mm); corrections {r.nudges}; "
        + "; ".join(d for _k, d in r.grip_events)
    )
    return {
        "target_mm": (r.target_m * 1e3).tolist(),
        "final_mm": (r.final_m * 1e3).tolist(),
        "error_mm": r.error_m * 1e3,
        "within_tolerance": bool(ok),
        "nudges": r.nudges,
        "grip_events": r.grip_events,
        "wall_s": wall_s,
    }


def _teleop_summary(r: TeleopResult, wall_s: float, step: StepResponse) -> dict:
    print("\nimuarm demo — 3. teleoperation (seed law, improved filter, calibrated): a square, then a lift")
    for name, intended, drawn in r.legs:
        i, d = intended * 1e3, drawn * 1e3
        print(
            f"  {name:12s} intended {i[0]:+6.0f} {i[1]:+6.0f} {i[2]:+6.0f} mm   drawn {d[0]:+6.0f} {d[1]:+6.0f} "
            f"{d[2]:+6.0f} mm"
        )
    print(
        f"  path: RMS distance between the drawn and the intended path {r.path_rms_m * 1e3:.1f} mm, end point off by "
        f"{r.final_error_m * 1e3:.1f} mm"
    )
    print("  host per sample (decode → calibrate → filter → law → supervisor → command):")
    if r.host_latency_us is not None:
        print(
            f"    the host alone (the loop re-run on the session's inputs, same commands) "
            f"p50 {r.host_latency_us[0]:.0f} µs, p99 {r.host_latency_us[1]:.0f} µs   (target p99 ≤ 100 µs)"
        )
    print(
        f"    in the run itself, the simulator sharing the process  p50 {r.latency_us[0]:.0f} µs, "
        f"p99 {r.latency_us[1]:.0f} µs"
    )
    lead_ms = TeleopConfig().lead_s * 1e3  # the step response runs the default config
    print(
        "  lag as the operator feels it (the step response: level, a 30° roll in 50 ms, held; the whole host loop "
        "lock-step, nominal calibration; docs/teleop.md §10):"
    )
    print(
        f"    TCP speed at 50 % {step.t50_s * 1e3:.0f} ms and at 90 % {step.t90_s * 1e3:.0f} ms after the tilt "
        f"({step.t50_from_start_s * 1e3:.0f} ms from its start, the law led by {lead_ms:g} ms, §10.4); "
        f"settled {step.settled_mm_s:.1f} mm/s against the law's {step.law_mm_s:.1f} mm/s "
        f"({100 * step.settled_error:+.1f} %); on real motion (BROAD): .venv/bin/python bench/teleop_lag.py"
    )
    acts = {k: v for k, v in r.interventions.items() if k not in ("WAITING", "ENGAGE")}
    print(
        f"  engaged {r.engaged_at_s:.2f} s after taking the handheld in hand; supervisor interventions: "
        + (", ".join(f"{k} ×{v}" for k, v in sorted(acts.items())) or "none")
    )
    return {
        "legs": [(n, i.tolist(), d.tolist()) for n, i, d in r.legs],
        "path_rms_mm": r.path_rms_m * 1e3,
        "final_error_mm": r.final_error_m * 1e3,
        "latency_us_p50_p99": list(r.latency_us),
        "host_alone_latency_us_p50_p99": None if r.host_latency_us is None else list(r.host_latency_us),
        "interventions": r.interventions,
        "engaged_at_s": r.engaged_at_s,
        "wall_s": wall_s,
        "step_response": {
            "t50_ms": step.t50_s * 1e3,
            "t90_ms": step.t90_s * 1e3,
            "settled_mm_s": step.settled_mm_s,
            "law_mm_s": step.law_mm_s,
        },
    }
