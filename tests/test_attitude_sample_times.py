"""estimate() with the samples' own times (a recording's device clock), and `imuarm attitude` on a recording."""

from __future__ import annotations

import numpy as np
import pytest

from imuarm import chips, cli
from imuarm.attitude import Ekf6
from imuarm.attitude.batch import INTERVAL_METHODS, METHODS, check_method, estimate
from imuarm.device import DeviceLink
from imuarm.record import Recorder, read_samples
from imuarm.sim.faults import Fault, LinkFaults
from imuarm.sim.handheld import make_handheld
from imuarm.sim.link import SimLink

RATE_HZ = 100.0


def _turning(n: int = 400, seed: int = 3):
    """A slow turn about z with a little noise, level: gyr, acc (m/s², +g up), mag (µT)."""
    rng = np.random.default_rng(seed)
    gyr = np.tile([0.0, 0.0, 0.3], (n, 1)) + 0.01 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    mag = np.tile([20.0, 0.0, -40.0], (n, 1)) + 0.2 * rng.standard_normal((n, 3))
    return gyr, acc, mag


def test_ekf6_with_sample_times_steps_by_each_interval():
    gyr, acc, mag = _turning()
    t = np.arange(len(gyr)) / RATE_HZ
    t[200:] += 0.05  # five frames lost: one step five intervals long
    dt = np.diff(t, prepend=t[0] - 1.0 / RATE_HZ)
    expected, _ = Ekf6().run(gyr, acc, mag, dt)
    q = estimate(gyr, acc, mag, RATE_HZ, "ekf6", t_s=t)
    assert np.array_equal(q, expected)
    # and the gap matters: in 6D (yaw from the gyro alone) the steady rate misses 0.05 s of the 0.3 rad/s turn
    q6 = estimate(gyr, acc, None, RATE_HZ, "ekf6", t_s=t)[-1]
    q6_steady = estimate(gyr, acc, None, RATE_HZ, "ekf6")[-1]
    angle = 2 * np.arccos(min(1.0, abs(float(np.dot(q6, q6_steady)))))
    assert angle == pytest.approx(0.3 * 0.05, rel=0.2)


def test_steady_sample_times_give_ekf6_the_steady_rate_result():
    gyr, acc, mag = _turning()
    t = 5.0 + np.arange(len(gyr)) / RATE_HZ
    np.testing.assert_allclose(
        estimate(gyr, acc, mag, RATE_HZ, "ekf6", t_s=t), estimate(gyr, acc, mag, RATE_HZ, "ekf6"), rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("method", sorted(set(METHODS) - set(INTERVAL_METHODS)))
def test_fixed_rate_methods_step_at_rate_hz_whatever_the_sample_times(method):
    gyr, acc, mag = _turning()
    t = np.arange(len(gyr)) / RATE_HZ
    t[200:] += 0.05
    assert np.array_equal(estimate(gyr, acc, mag, RATE_HZ, method, t_s=t), estimate(gyr, acc, mag, RATE_HZ, method))


def test_sample_times_that_go_backwards_are_refused_with_the_sample_named():
    gyr, acc, _ = _turning(10)
    t = np.arange(10) / RATE_HZ
    t[6] = t[4]
    with pytest.raises(ValueError, match=r"go backwards at sample 6 \(0.05 s, then 0.04 s\)"):
        estimate(gyr, acc, None, RATE_HZ, "ekf6", t_s=t)


def test_sample_times_of_another_length_or_not_finite_are_refused():
    gyr, acc, _ = _turning(10)
    with pytest.raises(ValueError, match="expected 10 sample times"):
        estimate(gyr, acc, None, RATE_HZ, "ekf6", t_s=np.arange(9) / RATE_HZ)
    t = np.arange(10) / RATE_HZ
    t[3] = np.nan
    with pytest.raises(ValueError, match="sample time 3 is not a finite number"):
        estimate(gyr, acc, None, RATE_HZ, "ahrs", t_s=t)


def test_check_method_names_the_known_methods():
    check_method("ahrs")
    with pytest.raises(ValueError, match="unknown attitude method 'madgwick'; known: ahrs, ahrs_offline, ekf6"):
        check_method("madgwick")


def test_attitude_on_a_lossy_recording_runs_ekf6_on_the_device_intervals(tmp_path, capsys):
    path, out = tmp_path / "lossy.mcap", tmp_path / "q.csv"
    link = DeviceLink(
        SimLink(make_handheld(seed=2, faults=LinkFaults(seed=4, schedule=[Fault("drop", probability=0.1)])))
    )
    with Recorder(path, source="test") as rec:
        rec.attach(link)
        link.identify()
        link.start_stream()
        list(link.samples(duration_s=2.0))
        link.stop_stream()
    assert link.stats.frames_lost > 0
    assert cli.main(["attitude", "--input", str(path), "--method", "ekf6", "--no-mag", "--out", str(out)]) == 0
    # independently: the data sheets' scales and the device's own intervals, straight into the filter
    samples = read_samples(path)
    t = np.array([s.t_dev_s for s in samples])
    gyr = chips.gyr_counts_to_rad_s(np.array([s.gyr for s in samples], float))
    acc = chips.acc_counts_to_m_s2(np.array([s.acc for s in samples], float))
    rate = 1.0 / float(np.median(np.diff(t)))
    expected, _ = Ekf6().run(gyr, acc, None, np.diff(t, prepend=t[0] - 1.0 / rate))
    written = np.loadtxt(out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(written[:, 0], t, rtol=1e-8)
    np.testing.assert_allclose(written[:, 1:], expected, rtol=0, atol=1e-8)
