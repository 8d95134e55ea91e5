"""`imuarm teleop --replay FILE --sim --out result.csv`: a handheld file through the whole host loop, lock-step.

The expectations are derived by hand from the seed law (docs/teleop.md §2: speed = angle/90° · 250 mm/s, roll →
+x) and from kinematics (the TCP's displacement is the integral of its velocity), not from the code under test.
"""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import scipy.io

from imuarm.cli import main
from imuarm.sim.arm import STATEMENT_START_S
from imuarm.sim.controller import T_SEG_S
from imuarm.demo.replay import COLUMNS, replay_teleop
from imuarm.device import DeviceLink
from imuarm.record import Recorder
from imuarm.sim.link import SimLink
from imuarm.sim.playback import load_hand_file, playback_handheld
from imuarm.teleop.config import TeleopConfig

G = 9.80665
FIELD_ENU_UT = np.array([0.0, 21.0, -43.0])
HEADER = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z"
# a streaming segment is sized k = (T_seg + statement start)/T_seg: its cruise speed, the peak, is k·|v|
PEAK_K = (T_SEG_S + STATEMENT_START_S) / T_SEG_S
REST_S, TILT_S, HOLD_S = 3.0, 0.1, 2.5
ROLL_DEG = 30.0
LAW_MM_S = ROLL_DEG / 90.0 * 250.0  # the seed law at 30° of roll: 83.33 mm/s along +x


def roll_readings(rate_hz: float, roll_deg_at=None):
    """Noise-free readings of a hand resting level, then rolled by 30° about its x axis at a constant rate, held.

    Rolled by φ about body x (its +y edge up), the body sees gravity's reaction as (0, g sin φ, g cos φ) and the
    field f_b = Rx(φ)ᵀ f_ENU; the gyro reads the roll rate on x (over each sample's step, so that its integral is φ)."""
    n = round((REST_S + TILT_S + HOLD_S) * rate_hz) + 1
    t = np.arange(n) / rate_hz
    rate = math.radians(ROLL_DEG) / TILT_S
    phi = np.clip(t - REST_S, 0.0, TILT_S) * rate if roll_deg_at is None else np.full(n, math.radians(roll_deg_at))
    gx = np.concatenate([[0.0], np.diff(phi) * rate_hz])  # each sample: the mean rate over the step that ends at it
    acc = np.column_stack([0 * t, G * np.sin(phi), G * np.cos(phi)])
    fy, fz = FIELD_ENU_UT[1], FIELD_ENU_UT[2]
    mag = np.column_stack(
        [0 * t + FIELD_ENU_UT[0], fy * np.cos(phi) + fz * np.sin(phi), -fy * np.sin(phi) + fz * np.cos(phi)]
    )
    gyr = np.column_stack([gx, 0 * t, 0 * t])
    return t, gyr, acc, mag, phi


def write_table(path, rate_hz=100.0, **kw):
    t, gyr, acc, mag, _ = roll_readings(rate_hz, **kw)
    np.savetxt(path, np.column_stack([t, gyr, acc, mag]), delimiter=",", header=HEADER, comments="", fmt="%.10g")
    return path


def read_result(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def table_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("replay")
    table = write_table(d / "roll.csv")
    out = d / "result.csv"
    assert main(["teleop", "--replay", str(table), "--sim", "--out", str(out)]) == 0
    return table, out


def test_a_30_degree_roll_moves_the_arm_along_plus_x_at_the_laws_speed(table_run):
    table, out = table_run
    header, rows = read_result(out)
    assert tuple(header) == COLUMNS
    n_file = len(table.read_text().splitlines()) - 1
    assert len(rows) == n_file  # one row per IMU sample: the file is at 100 Hz, the device plays it at 100 Hz
    a = np.array([[float(x) for x in r[:10]] for r in rows])
    state = [r[10] for r in rows]
    t, cmd, pos, vel = a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10]
    np.testing.assert_allclose(t, np.arange(n_file) / 100.0, atol=2e-6)
    # engaged while resting level (no keys), before the tilt, and never left it
    first = state.index("engaged")
    assert t[first] < REST_S and set(state[:first]) <= {"arming"} and set(state[first:]) == {"engaged"}
    hold = t >= REST_S + TILT_S + 0.5
    # the command is the law's (the filter's roll within 0.1° of 30°: 0.3 mm/s), along +x only
    np.testing.assert_allclose(cmd[hold, 0], LAW_MM_S, atol=0.3)
    assert np.all(cmd[hold, 1:] == 0.0)
    assert np.all(cmd[t < REST_S] == 0.0) and np.all(vel[t < REST_S] == 0.0)
    # the arm moves along +x at the law's speed on average: each segment is sized for the period it takes
    # (docs/controller-protocol.md §3), so it peaks at PEAK_K times the law's and never above; no motion across
    speed_x = vel[hold, 0]
    assert abs(speed_x.max() - PEAK_K * LAW_MM_S) < 0.01 * LAW_MM_S
    assert np.mean(speed_x) == pytest.approx(LAW_MM_S, rel=0.03) and np.all(np.abs(vel[:, 1:]) < 0.5)
    # the TCP's displacement is the integral of its velocity (trapezoid over 10 ms steps)
    disp = pos[-1] - pos[0]
    integral = np.sum((vel[1:] + vel[:-1]) / 2 * np.diff(t)[:, None], axis=0)
    np.testing.assert_allclose(disp, integral, atol=1.0)
    # and it went +x by most of what the law asks over the hold (the controller's segment junctions cost some)
    assert 0.7 * LAW_MM_S * HOLD_S < disp[0] <= LAW_MM_S * (HOLD_S + TILT_S)
    assert np.all(np.abs(disp[1:]) < 0.5)


def test_the_three_formats_play_the_same_readings(tmp_path, table_run):
    table, out = table_run
    _, rows_table = read_result(out)
    # MCAP: the table's playback recorded as a live session would be (DeviceLink + Recorder), then replayed
    rec_path = tmp_path / "roll.mcap"
    device = playback_handheld(load_hand_file(table))
    link = DeviceLink(SimLink(device))
    with Recorder(rec_path, source="test") as rec:
        rec.attach(link)
        link.identify()
        link.start_stream()
        n = len(list(link.samples(duration_s=REST_S + TILT_S + HOLD_S + 0.005)))
        link.stop_stream()
    assert n == len(rows_table)
    out_mcap = tmp_path / "mcap.csv"
    assert main(["teleop", "--replay", str(rec_path), "--sim", "--out", str(out_mcap)]) == 0
    _, rows_mcap = read_result(out_mcap)
    # the recorded counts are the table's readings in counts already: the replay is the same, row for row
    assert [r[1:] for r in rows_mcap] == [r[1:] for r in rows_table[: len(rows_mcap)]]
    assert len(rows_mcap) >= len(rows_table) - 1
    # BROAD .mat at the benchmark's 285.714 Hz: played at 200 Hz (the link's largest rate, docs/device-protocol.md)
    rate = 2000.0 / 7.0
    t, gyr, acc, mag, phi = roll_readings(rate)
    q = np.column_stack([np.cos(phi / 2), np.sin(phi / 2), 0 * phi, 0 * phi])
    mat = tmp_path / "roll.mat"
    scipy.io.savemat(
        mat,
        {
            "imu_gyr": gyr,
            "imu_acc": acc,
            "imu_mag": mag,
            "opt_quat": q,
            "opt_pos": np.zeros((len(t), 3)),
            "movement": np.ones((len(t), 1)),
            "sampling_rate": np.array([[rate]]),
        },
    )
    track = load_hand_file(mat)
    assert track.device_rate_hz() == 200 and track.truth_q is not None
    r = replay_teleop(track)
    assert len(r.t_s) == math.floor(track.duration_s * 200 + 1e-9) + 1
    hold = r.t_s >= REST_S + TILT_S + 0.5
    np.testing.assert_allclose(r.cmd_mm_s[hold, 0], LAW_MM_S, atol=0.3)
    assert abs(r.tcp_v_mm_s[hold, 0].max() - PEAK_K * LAW_MM_S) < 0.01 * LAW_MM_S


def test_a_hand_never_level_never_engages_and_the_replay_still_ends_with_exit_0(tmp_path):
    table = write_table(tmp_path / "tilted.csv", roll_deg_at=30.0)
    out = tmp_path / "result.csv"
    assert main(["teleop", "--replay", str(table), "--sim", "--out", str(out)]) == 0
    _, rows = read_result(out)
    assert {r[10] for r in rows} == {"arming"}
    assert all(float(x) == 0.0 for r in rows for x in r[1:4] + r[7:10])


@pytest.mark.parametrize(
    "text, expected",
    [
        ("t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y\n0,0,0,0,0,0,9.8,0,20\n", "column mag_z is missing"),
        (HEADER + ",gyro_q\n", "column 'gyro_q': unknown"),
        (HEADER + "\n0,0,0,0,0,0,9.8,0,20,-40\n0.01,0,x,0,0,0,9.8,0,20,-40\n", "line 3, column gyr_y"),
        (HEADER + "\n0,0,0,0,0,0,9.8,0,20,-40\n0,0,0,0,0,0,9.8,0,20,-40\n", "line 3, column t_s"),
        (HEADER + "\n0,0,0,0,0,0,9.8,0,20,-40\n0.01,0,0,0,0,0,9.8,0,20\n", "line 3: 9 fields"),
    ],
)
def test_a_bad_table_names_what_is_wrong(tmp_path, capsys, text, expected):
    table = tmp_path / "bad.csv"
    table.write_text(text)
    assert main(["teleop", "--replay", str(table), "--sim", "--out", str(tmp_path / "o.csv")]) == 2
    assert expected in capsys.readouterr().err


def test_a_bad_broad_trial_or_recording_names_what_is_wrong(tmp_path, capsys):
    mat = tmp_path / "bad.mat"
    scipy.io.savemat(mat, {"imu_gyr": np.zeros((5, 3)), "imu_acc": np.zeros((5, 3))})
    assert main(["teleop", "--replay", str(mat), "--sim", "--out", str(tmp_path / "o.csv")]) == 2
    assert "missing imu_mag" in capsys.readouterr().err
    empty = tmp_path / "empty.mcap"
    Recorder(empty).close()
    assert main(["teleop", "--replay", str(empty), "--sim", "--out", str(tmp_path / "o.csv")]) == 2
    assert "0 samples on /device/sample" in capsys.readouterr().err


def test_replay_options_are_checked(tmp_path, capsys):
    table = write_table(tmp_path / "roll.csv")
    assert main(["teleop", "--replay", str(table), "--out", str(tmp_path / "o.csv")]) == 2
    assert "--replay FILE needs --sim" in capsys.readouterr().err
    assert main(["teleop", "--replay", str(table), "--sim"]) == 2
    assert "needs --out" in capsys.readouterr().err
    assert main(["teleop", "--robot", "127.0.0.1:2001", "--nominal"]) == 2
    assert "--port is required" in capsys.readouterr().err


def test_the_step_response_measures_against_the_laws_own_settled_speed():
    from imuarm.demo.lag import step_response

    r = step_response("seed")
    assert r.law_mm_s == pytest.approx(LAW_MM_S, abs=1e-9)  # 30/90 · 250 mm/s: speed ∝ the angle itself
    # without the lead (docs/teleop.md §10.4) the arm answers only after the tilt; with it, as early or earlier
    r0 = step_response("seed", TeleopConfig(lead_s=0.0))
    assert 0.0 < r0.t50_s <= r0.t90_s < 1.0 and r0.t50_from_start_s == pytest.approx(r0.t50_s + r0.tilt_s)
    assert 0.0 <= r.t50_s <= r0.t50_s and r.t90_s <= r0.t90_s and r0.settled_mm_s == pytest.approx(r.settled_mm_s)
    assert r.settled_max_mm_s == pytest.approx(PEAK_K * LAW_MM_S, rel=0.01) and r.settled_mm_s <= r.settled_max_mm_s
    assert r.settled_mm_s == pytest.approx(LAW_MM_S, rel=0.05)  # the mean is the law's (issue 15's target)
    c = step_response("continuous")  # u = (30 − 5)/(90 − 5), the rate limiter's steady state
    assert c.law_mm_s == pytest.approx(25.0 / 85.0 * 250.0, rel=1e-9)


def test_the_lag_is_the_shift_that_lines_a_delayed_velocity_up_with_its_reference():
    from imuarm.demo.lag import lag_and_rms

    dt, n, k = 0.005, 2000, 24  # a 120 ms delay
    t = np.arange(n) * dt
    ref = np.column_stack([80 * np.sign(np.sin(2 * np.pi * 0.7 * t)), 50 * np.sin(2 * np.pi * 0.3 * t), 0 * t])
    v = np.vstack([np.zeros((k, 3)), ref[:-k]])  # the reference, k samples late
    lag, rms, rms_at_lag = lag_and_rms(v, ref, np.ones(n, bool), dt)
    assert lag == pytest.approx(k * dt)
    assert rms_at_lag == pytest.approx(0.0, abs=1e-12)
    assert rms == pytest.approx(float(np.sqrt(np.mean(np.sum((v - ref) ** 2, axis=1)))))
    early = np.vstack([ref[10:], np.zeros((10, 3))])  # 50 ms ahead of the reference (a lead that overshoots)
    lag, _, rms_at_lag = lag_and_rms(early, ref, np.ones(n, bool), dt)
    assert lag == pytest.approx(-10 * dt) and rms_at_lag == pytest.approx(0.0, abs=1e-12)
