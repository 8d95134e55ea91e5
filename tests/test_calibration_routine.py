"""Calibration with the arm: the plans, the routine on the lock-step cell, segmentation and what it refuses, the
recording (docs/calibration.md "With the arm: the routine")."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from imuarm import kinematics as kin
from imuarm.calibration import plans
from imuarm.calibration.cli import solve_recording, solve_session
from imuarm.calibration.plans import DEG, Plan, Static, make_sweep, with_joint
from imuarm.calibration.routine import run_plan
from imuarm.calibration.segment import (
    CalibrationError,
    coarse_clock_offset,
    flange_rates,
    rotation_chain,
    segment_session,
)
from imuarm.calibration.session import read_session
from imuarm.record import Recorder
from imuarm.sim.cell import SimCell, flange_mount
from imuarm.sim.motion import Hold, Rotate, ScriptedMotion


def small_plan() -> Plan:
    """About 25 s: the seed plan (Table 2) with short dwells and sweeps."""
    return plans.seed_plan(dwell_s=2.0, rate_deg_s=30.0, angle_deg=90.0)


def run_session(plan, seed, tilt=(0.0, 0.0), model=None, path=None, progress=None):
    cell = SimCell.create(seed=seed, base_tilt_rad=tilt, model=model)
    cell.world.mount_on_flange(flange_mount())
    robot, link = cell.robot(), cell.device_link()
    if path is None:
        return cell, run_plan(robot, link, plan, progress=progress)
    with Recorder(path, source="test") as rec:
        rec.attach(link)
        session = run_plan(robot, link, plan, recorder=rec, progress=progress)
    return cell, session


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("calib") / "small.mcap"
    cell, session = run_session(small_plan(), seed=7, tilt=(0.002, -0.001), path=path)
    return cell, session, path


# ---- plans -----------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["seed", "full"])
def test_plans_stay_within_the_joint_limits_away_from_the_wrist_singularity_and_below_the_power_low_rates(name):
    plan = plans.get_plan(name)
    m = kin.C3Model()
    for _i, seg in plan.statics():
        assert np.min(kin.limit_margin(np.array(seg.q_rad), m)) >= 5 * DEG - 1e-9
        assert abs(math.sin(seg.q_rad[4])) >= math.sin(20 * DEG)
    for _i, sw in plan.sweeps():
        assert np.min(kin.limit_margin(np.array(sw.q_end_rad), m)) >= 5 * DEG - 1e-9
        assert sw.rate_rad_s <= plans.max_sweep_rate_rad_s(sw.joint) + 1e-12
        axis = plans.joint_axis_in_sensor(sw.q_start_rad, sw.joint)
        assert axis @ np.array(plans.AXES[sw.axis]) > math.cos(0.01 * DEG)  # the joint turns about that sensor axis


def test_seed_plan_is_table_2_z_x_y_up_each_followed_by_a_sweep_about_that_axis():
    segs = plans.seed_plan().segments
    assert [s.kind for s in segs] == ["static", "sweep"] * 3
    for pose, sweep, axis in zip(segs[::2], segs[1::2], "zxy"):
        up = kin.fk(np.array(pose.q_rad))[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # base z in the flange frame
        assert up @ np.array(plans.AXES["+" + axis]) > math.cos(0.01 * DEG)
        assert sweep.axis[1] == axis and sweep.q_start_rad == pose.q_rad


def test_full_plan_has_many_orientations_three_rates_both_senses_per_axis_and_fits_in_ten_minutes():
    plan = plans.full_plan()
    ups = {tuple(np.round(kin.fk(np.array(s.q_rad))[:3, 2], 3)) for _i, s in plan.statics()}  # gravity directions
    assert len(ups) >= 20
    assert {s.up for _i, s in plan.statics() if s.up} >= set(plans.AXES)
    for axis in "xyz":
        sw = [s for _i, s in plan.sweeps() if s.axis[1] == axis]
        assert len({round(s.rate_rad_s, 6) for s in sw}) >= 3
        assert {math.copysign(1, s.angle_rad) for s in sw} == {1.0, -1.0}
    assert plan.duration_estimate_s(plans.Q_Z_DOWN) < 600.0
    assert Plan.from_dict(plan.to_dict()) == plan


def test_a_sweep_past_a_joint_limit_is_refused_when_the_plan_is_built():
    with pytest.raises(plans.PlanError, match="limit"):
        make_sweep("too far", with_joint(plans.Q_Z_DOWN, 6, 300 * DEG), 6, 30 * DEG, 90 * DEG)


def test_the_rotation_chain_matches_forward_kinematics():
    q = np.random.default_rng(3).uniform(-2.5, 2.5, (20, 6))
    axes, r = rotation_chain(q)
    frames = kin.fk_all(q)
    np.testing.assert_allclose(r, frames[:, 6, :3, :3], atol=1e-12)
    np.testing.assert_allclose(axes, frames[:, :6, :3, 2] * kin.JOINT_SIGNS[None, :, None], atol=1e-12)
    np.testing.assert_allclose(flange_rates(q[:1], np.eye(6)[5:6]), [[0.0, 0.0, -1.0]], atol=1e-12)  # J6: −z


# ---- the routine and the recording -----------------------------------------------------------------------------


def test_the_routine_records_every_segment_the_motion_log_and_the_samples(recorded):
    _cell, session, _path = recorded
    plan = session.plan
    assert [r.index for r in session.segments] == list(range(len(plan.segments)))
    assert all((r.sweep_ctrl_s is not None) == (r.kind == "sweep") for r in session.segments)
    np.testing.assert_allclose(np.diff(session.log_t_s), 0.01, atol=1e-6)  # 100 Hz, nothing lost between fetches
    duration = session.log_t_s[-1] - session.log_t_s[0]
    assert abs(len(session.samples) - 100 * duration) < 150
    assert np.all(np.diff(session.samples.seq) == 1)


def test_solve_recording_gives_the_live_calibration(recorded):
    _cell, session, path = recorded
    live = solve_session(copy.deepcopy(session)).calibration
    again = solve_recording(path)
    assert again.replace(created_utc=live.created_utc) == live
    stored = read_session(path)
    assert np.array_equal(stored.samples.t_dev_s, session.samples.t_dev_s)
    assert np.array_equal(stored.log_q_rad, session.log_q_rad)


def test_a_truncated_calibration_recording_reads_up_to_the_damage_and_says_so(recorded, tmp_path):
    # issue 12 #7 for calibration recordings: a routine killed mid-session leaves a file without its end; reading
    # it again gives the samples up to the last intact chunk, with a warning, not a traceback
    from imuarm.record import RecordingWarning

    _cell, session, path = recorded
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    with pytest.warns(RecordingWarning, match="not finished|damaged"):
        stored = read_session(cut)
    n = len(stored.samples.t_dev_s)
    assert 0 < n < len(session.samples.t_dev_s)
    assert np.array_equal(stored.samples.t_dev_s, session.samples.t_dev_s[:n])  # the first part, unchanged


def test_the_device_clock_is_aligned_to_the_controller_clock_to_a_fraction_of_a_millisecond(recorded):
    cell, session, _path = recorded
    clock = segment_session(session).clock
    device_clock = cell.device.clock  # t_dev = offset + t·(1 + drift): the controller's clock is world time
    t_world = device_clock.true_s(clock.t_dev_ref_s * 1e6)
    assert abs(clock.offset_s - (t_world - clock.t_dev_ref_s)) < 0.5e-3
    assert abs(clock.drift_ppm - (-device_clock.drift_ppm)) < 4 * clock.drift_std_ppm  # 25 s: ±10 ppm or so


def test_the_coarse_clock_estimate_holds_when_the_clocks_run_at_another_rate_than_the_hosts(recorded):
    _cell, session, _path = recorded
    fast = copy.deepcopy(session)  # as under `imuarm sim --speed 3`: device and controller 3× the host's clock
    fast.samples.t_host_s = fast.samples.t_host_s / 3.0
    fast.time_pairs[:, [0, 2]] /= 3.0
    assert abs(coarse_clock_offset(fast) - coarse_clock_offset(session)) < 0.05
    assert abs(segment_session(fast).clock.offset_s - segment_session(session).clock.offset_s) < 1e-6


# ---- segmentation refuses sessions it cannot trust -------------------------------------------------------------


def _first_sweep_window(session):
    return segment_session(session).sweeps[0]


def test_segmentation_refuses_a_sweep_whose_rate_was_not_constant(recorded):
    _cell, session, _path = recorded
    bad = copy.deepcopy(session)
    w = _first_sweep_window(bad)
    k = (bad.log_t_s > w.t0_s + 0.5) & (bad.log_t_s < w.t0_s + 1.5)
    bad.log_q_rad[k, w.joint - 1] += 0.3 * DEG * np.sin(2 * math.pi * (bad.log_t_s[k] - w.t0_s - 0.5))  # ±1.9 °/s
    with pytest.raises(CalibrationError, match="rate was not constant"):
        segment_session(bad)


def test_segmentation_refuses_a_session_with_a_missing_segment(recorded):
    _cell, session, _path = recorded
    bad = copy.deepcopy(session)
    last = bad.segments.pop()
    bad.segments = bad.segments[:-1]
    keep = bad.log_t_s < bad.segments[-1].t_host_end_s
    bad.log_t_s, bad.log_q_rad = bad.log_t_s[keep], bad.log_q_rad[keep]
    with pytest.raises(CalibrationError, match="missing"):
        segment_session(bad)
    bad.segments = []  # without the routine's records, the log alone shows the gap
    with pytest.raises(CalibrationError, match="missing"):
        segment_session(bad)
    assert last.index == len(session.plan.segments) - 1


def test_segmentation_refuses_an_arm_that_moved_during_a_static_pose(recorded):
    _cell, session, _path = recorded
    bad = copy.deepcopy(session)
    seg = segment_session(bad)
    w = seg.statics[0]
    k = (bad.log_t_s > w.t0_s + 0.3) & (bad.log_t_s < w.t0_s + 0.6)
    bad.log_q_rad[k, 0] += 0.5 * DEG * np.sin(math.pi * (bad.log_t_s[k] - w.t0_s - 0.3) / 0.3)
    with pytest.raises(CalibrationError, match="moved during the static pose|no rest"):
        segment_session(bad)


def test_segmentation_refuses_a_device_that_moved_on_the_plate_during_a_static_pose():
    q0 = plans.Q_Z_DOWN
    sweep = make_sweep("turn", q0, 6, 45 * DEG, 90 * DEG)
    plan = Plan("wobble", "full", (Static("A", q0, 2.0), sweep, Static("B", sweep.q_end_rad, 2.0)))
    holder = {}

    def hand_takes_it(p):  # after the sweep someone picks the device up and tilts it by 5° and back
        if p.index == 1:
            world = holder["cell"].world
            world.take_in_hand(
                ScriptedMotion(
                    [Hold(0.5), Rotate((1, 0, 0), 5 * DEG, 20 * DEG, 0.1), Rotate((1, 0, 0), -5 * DEG, 20 * DEG, 0.1)],
                    t0_s=world.now(),
                )
            )

    cell = SimCell.create(seed=3)
    holder["cell"] = cell
    cell.world.mount_on_flange(flange_mount())
    session = run_plan(cell.robot(), cell.device_link(), plan, progress=hand_takes_it)
    with pytest.raises(CalibrationError, match="segment 2 \\(B\\): the device moved during the static pose"):
        segment_session(session)


# ---- fail fast: the routine stops at the first segment that cannot be right ------------------------------------


def test_the_routine_stops_after_the_first_two_poses_when_the_handheld_is_not_on_the_flange():
    cell = SimCell.create(seed=5)  # the handheld lies on the table: it does not move with the arm
    done = []
    with pytest.raises(
        CalibrationError,
        match=r"segment 1 \(-z up\).*turned the flange's vertical by 180\.0°.*"
        r"does not move with the arm\. Is it mounted on the flange",
    ):
        run_plan(cell.robot(), cell.device_link(), plans.full_plan(), progress=done.append)
    assert [p.name for p in done] == ["+z up", "-z up"]  # not the other 110 segments (ten minutes)
    assert cell.world.now() < 30.0


def test_the_routine_stops_at_a_sweep_the_gyro_does_not_see():
    cell = SimCell.create(seed=6)
    with pytest.raises(
        CalibrationError,
        match=r"segment 1 \(sweep about Z\): the gyro turned at 0\.\d\d °/s.*the arm "
        r"at 30\.00 °/s: the handheld does not turn with the arm",
    ):
        run_plan(cell.robot(), cell.device_link(), plans.seed_plan())


def test_a_stopped_calibration_keeps_its_recording_and_says_where(tmp_path):
    from imuarm.calibration.cli import run_calibration
    from imuarm.record import read_samples

    cell = SimCell.create(seed=5)
    out = tmp_path / "cal.yaml"
    with pytest.raises(CalibrationError, match="recording so far is kept in .*cal.mcap"):
        run_calibration(cell.robot(), cell.device_link(), "full", out, progress=None)
    assert not out.exists()
    assert len(read_samples(tmp_path / "cal.mcap")) > 1000  # the two poses' 15 s at 100 Hz


def test_a_mounted_handheld_passes_the_live_checks_of_every_segment(recorded):
    _cell, session, _path = recorded  # the small seed plan ran to its end on the flange
    assert len(session.segments) == len(session.plan.segments)
