"""Noise from static data: Allan deviation and its N, K, B against simulated noise of known densities, full
covariances, the report's R, and the noise of a simulated device recording.

Tolerances are statistical (docs/calibration.md, "Noise and Allan deviation"): the overlapping Allan variance of
white noise at cluster size m over N samples has ≈ 3N/(2m) equivalent degrees of freedom, so σ(τ) scatters by
≈ 1/√(2·edf); the spread of N̂, K̂ and B̂ was measured over 20 seeds (1 h at 100 Hz, the parameters of these tests):
N̂/N 1.000 ± 0.001, K̂/K 0.97 ± 0.17, B̂/B_expected 0.98 ± 0.07. Each test allows 3.5–5 of those σ.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from imuarm.calibration.noise import (
    BIAS_INSTABILITY_FACTOR,
    allan_curve,
    allan_deviation,
    ekf6_r,
    load_noise,
    noise_from_arrays,
    noise_from_recording,
    save_noise,
    static_covariance,
)
from imuarm.device import DeviceLink
from imuarm.record import Recorder
from imuarm import chips
from imuarm.sim.handheld import make_handheld
from imuarm.sim.device_model import DeviceModel
from imuarm.sim.link import SimLink

FS = 100.0
N_GYR = 6.63e-4  # rad/s/√Hz: the ITG-3200's data-sheet density (the simulator's default)
K_GYR = 2.0e-5  # rad/s/√s: the simulator's default bias random walk


def _white_plus_walk(seed, n, density, walk):
    rng = np.random.default_rng(seed)
    white = density * math.sqrt(FS) * rng.standard_normal((n, 3))  # σ_d = N·√fs
    rw = np.cumsum(walk * math.sqrt(1.0 / FS) * rng.standard_normal((n, 3)), axis=0)  # σ grows as K·√t
    return white + rw


@pytest.fixture(scope="module")
def hour_of_gyro():
    return allan_curve(_white_plus_walk(11, int(3600 * FS), N_GYR, K_GYR), FS, "gyr", "rad/s")


def test_allan_deviation_of_white_noise_falls_as_one_over_root_tau():
    n = int(600 * FS)
    y = 0.01 * math.sqrt(FS) * np.random.default_rng(3).standard_normal((n, 3))
    taus, adev, clusters = allan_deviation(y, FS, m=np.array([10, 100, 1000]))
    for tau, row in zip(taus, adev):
        edf = 3.0 * (n - 1) / (2.0 * tau * FS)
        np.testing.assert_allclose(row * math.sqrt(tau), 0.01, rtol=5.0 / math.sqrt(2.0 * edf))
    assert list(clusters) == [n + 1 - 20, n + 1 - 200, n + 1 - 2000]


def test_allan_of_a_constant_is_zero_and_of_a_ramp_is_its_slope_times_tau_over_root_two():
    t = np.arange(10000) / FS
    _, adev, _ = allan_deviation(np.column_stack([np.full_like(t, 3.0), 0.5 * t, -0.5 * t]), FS, m=np.array([50]))
    np.testing.assert_allclose(adev[0], [0.0, 0.5 * 0.5 / math.sqrt(2), 0.5 * 0.5 / math.sqrt(2)], atol=1e-9)


def test_noise_density_is_read_at_one_second_on_the_minus_half_slope(hour_of_gyro):
    np.testing.assert_allclose(hour_of_gyro.noise_density, N_GYR, rtol=0.005)  # 5σ of 0.1 %


def test_rate_random_walk_is_read_at_three_seconds_on_the_plus_half_slope(hour_of_gyro):
    np.testing.assert_allclose(hour_of_gyro.random_walk, K_GYR, rtol=0.6)  # 3.5σ of 17 % per axis
    assert np.mean(hour_of_gyro.random_walk) == pytest.approx(K_GYR, rel=0.35)  # 3.5σ of 10 % for the mean


def test_bias_instability_is_the_curve_minimum_over_0_664(hour_of_gyro):
    # White noise plus a random walk: σ²(τ) = N²/τ + K²τ/3 has its minimum 2NK/√3 at τ = √3·N/K.
    expected = math.sqrt(2.0 * N_GYR * K_GYR / math.sqrt(3.0)) / BIAS_INSTABILITY_FACTOR
    np.testing.assert_allclose(hour_of_gyro.bias_instability, expected, rtol=0.25)
    assert BIAS_INSTABILITY_FACTOR == pytest.approx(0.664, abs=5e-4)


def test_a_short_recording_leaves_the_random_walk_unknown():
    curve = allan_curve(_white_plus_walk(5, int(120 * FS), N_GYR, K_GYR), FS, "gyr", "rad/s")
    assert np.all(np.isnan(curve.random_walk))  # crossover √3·N/K ≈ 57 s is not ≤ T/10 = 12 s
    np.testing.assert_allclose(curve.noise_density, N_GYR, rtol=0.05)


def test_static_covariance_recovers_cross_axis_terms():
    sigma = 0.02 * np.array([[1.0, 0.0, 0.0], [-0.4, 0.9, 0.0], [0.2, 0.1, 0.8]])
    cov = sigma @ sigma.T
    n = 100_000
    x = np.random.default_rng(8).standard_normal((n, 3)) @ sigma.T
    est = static_covariance(x, FS)
    tol = 5.0 * np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n)  # 5σ of a sample covariance
    assert np.all(np.abs(est - cov) < tol)
    assert est[1, 0] < 0  # the negative correlation of x and y is kept


def test_static_covariance_ignores_pose_changes_and_slow_drift():
    n = 60_000
    x = 0.01 * np.random.default_rng(9).standard_normal((n, 3))
    segs = [(0, 20_000), (20_000, 40_000), (40_000, 60_000)]
    shifted = x.copy()
    for i, (a, b) in enumerate(segs):
        shifted[a:b] += [9.8 * i, -3.0 * i, 1.0]  # a different pose per segment
    shifted += np.linspace(0, 0.002, n)[:, None]  # a drift of 2e-3 over 600 s: 3e-5 per 10 s window
    np.testing.assert_allclose(static_covariance(shifted, FS, segs), static_covariance(x, FS, segs), atol=2e-8)


def test_ekf6_r_matches_first_order_propagation_when_level():
    # Level: roll ≈ a_y/g, pitch ≈ −a_x/g, so var(roll) = σ_y²/g², var(pitch) = σ_x²/g² (to first order).
    n, g = 60_000, 9.80665
    sd = np.array([0.03, 0.02, 0.04])
    rng = np.random.default_rng(10)
    acc = np.array([0.0, 0.0, g]) + sd * rng.standard_normal((n, 3))
    gyr = np.array([1e-3, 2e-3, 3e-3]) * rng.standard_normal((n, 3))
    r = ekf6_r(acc, gyr, FS, yaw_var_rad2=0.5)
    tol = 5.0 * math.sqrt(2.0 / n)  # 5σ of a sample variance
    np.testing.assert_allclose(r[:2], [sd[1] ** 2 / g**2, sd[0] ** 2 / g**2], rtol=tol + 1e-3)
    assert r[2] == 0.5  # yaw is a setting
    np.testing.assert_allclose(r[3:], [1e-6, 4e-6, 9e-6], rtol=tol)


def test_ekf6_r_refuses_data_without_a_near_level_part():
    acc = np.tile([9.8, 0.0, 0.1], (5000, 1)) + 0.01 * np.random.default_rng(1).standard_normal((5000, 3))
    with pytest.raises(ValueError, match="pitch"):
        ekf6_r(acc, np.zeros((5000, 3)), FS)


def test_noise_model_round_trips_through_its_file(tmp_path):
    x = _white_plus_walk(2, int(200 * FS), 0.003, 1e-4)
    acc = x + [0.0, 0.0, 9.8]
    nm, _ = noise_from_arrays(acc, _white_plus_walk(3, int(200 * FS), N_GYR, K_GYR), FS)
    save_noise(nm, tmp_path / "noise.yaml", device_id=7)
    assert load_noise(tmp_path / "noise.yaml") == nm


def test_noise_of_a_simulated_device_recording_matches_its_data_sheet_densities(tmp_path):
    path = tmp_path / "still.mcap"
    link = DeviceLink(SimLink(make_handheld(seed=2, model=DeviceModel.default())))
    with Recorder(path, source="test") as rec:
        rec.attach(link)
        link.identify()
        link.start_stream()
        list(link.samples(duration_s=60.0))
        link.stop_stream()
    nm, curves = noise_from_recording(path)
    assert nm.rate_hz == pytest.approx(100.0, rel=1e-3)
    # The simulator adds its white noise after the gain, so in nominal units the density is the model's; rounding
    # to counts adds LSB²/12 per sample (0.3 % of the gyro's variance, 15 % of the accelerometer's).
    lsb_g, lsb_a = chips.gyr_counts_to_rad_s(1.0), chips.acc_counts_to_m_s2(1.0)
    gyr_expected = math.sqrt(N_GYR**2 + lsb_g**2 / (12 * FS))
    acc_nd = np.array(DeviceModel.default().accel.noise_density_m_s2_sqrt_hz)
    acc_expected = np.sqrt(acc_nd**2 + lsb_a**2 / (12 * FS))
    np.testing.assert_allclose(nm.gyr_noise_density, gyr_expected, rtol=0.05)
    np.testing.assert_allclose(nm.acc_noise_density, acc_expected, rtol=0.05)
    np.testing.assert_allclose(np.sqrt(np.diag(nm.mag_cov)), 0.2, rtol=0.1)  # σ_m of one HMC reading
    assert any("nominal" in w for w in curves.warnings)
