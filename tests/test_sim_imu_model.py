"""Tests of the simulated Sensor Stick: hand-computed raw counts, noise statistics, truth, YAML and the device clock."""

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

from imuarm.sim import (
    FLAG_ACC_SATURATED,
    FLAG_GYR_SATURATED,
    FLAG_MAG_OVERFLOW,
    AccelModel,
    ConstantRateMotion,
    DeviceModel,
    ImuSimulator,
    MotionState,
    Rotate,
    ScriptedMotion,
    StaticMotion,
)
from imuarm.chips import acc_counts_to_m_s2, gyr_counts_to_rad_s, mag_counts_to_ut, temp_counts_to_c
from imuarm.quaternion import from_rotvec as quat_from_rotvec, to_matrix as quat_to_matrix
from imuarm.sim.device_model import parameter_table

REPO = Path(__file__).resolve().parents[1]
DEG = math.pi / 180.0
G = 9.80665
ACC_LSB = G / 256.0  # m/s² per count, ADXL345 full resolution
GYR_LSB = DEG / 14.375  # rad/s per count, ITG-3200
FLAT = (1.0, 0.0, 0.0, 0.0)
X_UP = (math.cos(-math.pi / 4), 0.0, math.sin(-math.pi / 4), 0.0)  # −90° about y: body x → earth z
YAW_90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # body x points north
NORTH_50UT = dict(field_ut=50.0, dip_deg=0.0, declination_deg=0.0)


def model_with(base=None, **sections):
    """`base` (default: the ideal model) with some fields of some sections replaced."""
    base = DeviceModel.ideal() if base is None else base
    return replace(base, **{name: replace(getattr(base, name), **fields) for name, fields in sections.items()})


def measure_static(model, q=FLAT, t_s=0.0, temp_c=None, pos=(0.0, 0.0, 0.0), acc=(0.0, 0.0, 0.0)):
    sim = ImuSimulator(model, seed=1)
    state = MotionState(np.array(q), np.zeros(3), np.array(acc, dtype=float), np.array(pos, dtype=float))
    return sim.measure(t_s, state, temp_c)


# --- hand-computed counts -------------------------------------------------------------------------------------------


def test_flat_device_reads_one_g_on_z():
    counts = measure_static(DeviceModel.ideal())
    assert counts.acc.tolist() == [0, 0, 256]
    assert counts.gyr.tolist() == [0, 0, 0]
    assert counts.acc.dtype == np.int16 and counts.flags == 0


def test_x_axis_up_reads_one_g_on_x():
    assert measure_static(DeviceModel.ideal(), q=X_UP).acc.tolist() == [256, 0, 0]


def test_bias_of_one_nominal_lsb_shifts_every_axis_by_exactly_one_count():
    model = model_with(accel=dict(bias_m_s2=(0.0383, 0.0383, 0.0383)))
    assert measure_static(model).acc.tolist() == [1, 1, 257]
    model = model_with(accel=dict(bias_m_s2=(-0.0383, -0.0383, -0.0383)))
    assert measure_static(model).acc.tolist() == [-1, -1, 255]


def test_gyro_turning_10_deg_s_about_z_reads_144_counts():
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    motion = ConstantRateMotion(FLAT, (0.0, 0.0, 10 * DEG))
    for k in range(5):
        # 10 °/s × 14.375 LSB/(°/s) = 143.75 → 144
        assert sim.measure(0.01 * k, motion.state(0.01 * k)).gyr.tolist() == [0, 0, 144]


def test_gyro_scale_error_is_applied_before_rounding():
    model = model_with(gyro=dict(scale_error=(0.0, 0.0, 0.01)))
    sim = ImuSimulator(model, seed=1)
    # 143.75 × 1.01 = 145.19 → 145
    assert sim.measure(0.0, ConstantRateMotion(FLAT, (0, 0, 10 * DEG)).state(0.0)).gyr.tolist() == [0, 0, 145]


def test_scripted_cruise_rate_reads_the_same_counts_once_the_dlpf_has_settled():
    script = ScriptedMotion([Rotate((0, 0, 1), math.pi / 2, 10 * DEG, ramp_s=1.0)])
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    times = np.arange(0.0, 5.0, 0.01)
    counts = [sim.measure(t, script.state(t)).gyr[2] for t in times]
    assert all(c == 144 for c, t in zip(counts, times) if 1.2 < t < 8.0)
    assert counts[0] == 0


def test_north_field_of_50_ut_reads_545_counts_on_y_at_hmc5883l_gain_1():
    model = model_with(environment=NORTH_50UT)
    # 50 µT = 0.5 Ga × 1090 LSB/Ga = 545
    assert measure_static(model).mag.tolist() == [0, 545, 0]


def test_hmc5843_uses_its_own_gain_table():
    model = model_with(environment=NORTH_50UT, mag=dict(part="HMC5843"))
    assert measure_static(model).mag.tolist() == [0, 650, 0]  # 0.5 Ga × 1300 LSB/Ga


def test_device_turned_to_yaw_90_sees_north_on_its_x_axis():
    model = model_with(environment=NORTH_50UT)
    assert measure_static(model, q=YAW_90).mag.tolist() == [545, 0, 0]


def test_positive_dip_points_the_field_down():
    model = model_with(environment=dict(field_ut=40.0, dip_deg=30.0, declination_deg=0.0))
    # horizontal 40·cos30° = 34.64 µT → 377.6; vertical −40·sin30° = −20 µT → −218
    assert measure_static(model).mag.tolist() == [0, 378, -218]


def test_declination_turns_magnetic_north_toward_east():
    model = model_with(environment=dict(field_ut=50.0, dip_deg=0.0, declination_deg=90.0))
    assert measure_static(model).mag.tolist() == [545, 0, 0]


def test_overflowing_mag_axis_reads_minus_4096_and_sets_the_flag():
    model = model_with(environment=NORTH_50UT, mag=dict(gain_code=0, hard_iron_ut=(160.0, 0.0, 0.0)))
    counts = measure_static(model)
    # x: 1.6 Ga × 1370 = 2192 > 2047; y: 0.5 Ga × 1370 = 685
    assert counts.mag.tolist() == [-4096, 685, 0]
    assert counts.flags & FLAG_MAG_OVERFLOW


def test_mag_reading_just_inside_the_range_is_not_an_overflow():
    model = model_with(environment=NORTH_50UT, mag=dict(gain_code=0, hard_iron_ut=(149.3, 0.0, -149.5)))
    counts = measure_static(model)
    assert counts.mag.tolist() == [2045, 685, -2048]
    assert counts.flags == 0


@pytest.mark.parametrize("range_g, lo, hi", [(2, -512, 511), (4, -1024, 1023), (8, -2048, 2047), (16, -4096, 4095)])
def test_acc_clips_at_the_full_resolution_limits_of_its_range(range_g, lo, hi):
    model = model_with(accel=dict(range_g=range_g))
    up = measure_static(model, acc=(0.0, 0.0, 40 * G))
    down = measure_static(model, acc=(0.0, 0.0, -41 * G))
    assert up.acc[2] == hi and up.flags & FLAG_ACC_SATURATED
    assert down.acc[2] == lo and down.flags & FLAG_ACC_SATURATED


def test_acc_inside_its_range_is_not_flagged():
    counts = measure_static(model_with(accel=dict(range_g=2)), acc=(0.0, 0.0, 0.9 * G))
    assert counts.acc.tolist() == [0, 0, 486] and counts.flags == 0  # 1.9 g × 256 = 486.4


def test_configure_changes_the_acc_range_at_run_time():
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    three_g = MotionState(np.array(FLAT), np.zeros(3), np.array([0.0, 0.0, 2 * G]), np.zeros(3))
    sim.configure(acc_range_g=2, gyr_dlpf=3, mag_gain=1, mag_rate=6)
    first = sim.measure(0.0, three_g)
    sim.configure(acc_range_g=4, gyr_dlpf=3, mag_gain=1, mag_rate=6)
    second = sim.measure(0.01, three_g)
    assert first.acc[2] == 511 and first.flags & FLAG_ACC_SATURATED
    assert second.acc[2] == 768 and second.flags == 0


def test_configure_changes_the_mag_gain_and_rate():
    sim = ImuSimulator(model_with(environment=NORTH_50UT), seed=1)
    sim.configure(acc_range_g=16, gyr_dlpf=3, mag_gain=5, mag_rate=4)
    assert sim.measure(0.0, StaticMotion(FLAT).state(0.0)).mag.tolist() == [0, 195, 0]  # 0.5 Ga × 390
    assert sim.mag_rate_hz == 15.0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(acc_range_g=3), "acc_range_g"),
        (dict(gyr_dlpf=7), "gyr_dlpf"),
        (dict(mag_gain=8), "mag_gain"),
        (dict(mag_rate=7), "mag_rate"),
        (dict(mag_gain=1.0), "mag_gain"),
        (dict(acc_range_g=16.0), "acc_range_g"),
    ],
)
def test_configure_rejects_settings_the_chips_do_not_have(kwargs, field):
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    settings = dict(acc_range_g=16, gyr_dlpf=3, mag_gain=1, mag_rate=6) | kwargs
    with pytest.raises(ValueError, match=field):
        sim.configure(**settings)


def test_configure_takes_the_numpy_integers_a_decoded_command_may_carry():
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    sim.configure(np.uint8(4), np.uint8(6), np.uint8(7), np.uint8(0))
    assert (sim.acc_range_g, sim.gyr_dlpf, sim.mag_gain, sim.mag_rate, sim.mag_rate_hz) == (4, 6, 7, 0, 0.75)


def test_mag_rate_follows_the_part_and_the_code():
    assert ImuSimulator(DeviceModel.ideal(), seed=1).mag_rate_hz == 75.0
    assert ImuSimulator(model_with(mag=dict(part="HMC5843")), seed=1).mag_rate_hz == 50.0


def test_gyro_saturates_at_the_int16_rails():
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    fast = sim.measure(0.0, ConstantRateMotion(FLAT, (2500 * DEG, 0.0, 0.0)).state(0.0))
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    slow = sim.measure(0.0, ConstantRateMotion(FLAT, (-2500 * DEG, 0.0, 0.0)).state(0.0))
    assert fast.gyr[0] == 32767 and fast.flags & FLAG_GYR_SATURATED
    assert slow.gyr[0] == -32768 and slow.flags & FLAG_GYR_SATURATED


def test_temperature_counts_follow_the_itg3200_formula():
    assert measure_static(DeviceModel.ideal(), temp_c=35.0).temp == -13200
    assert measure_static(DeviceModel.ideal(), temp_c=25.0).temp == -16000  # −13200 − 10 × 280


def test_model_temperature_warms_up_from_start_to_start_plus_rise():
    model = model_with(temperature=dict(start_c=25.0, warmup_rise_c=3.0, warmup_time_constant_s=300.0))
    assert measure_static(model, t_s=0.0).temp == -16000
    assert measure_static(model, t_s=300.0).temp == round(-16000 + 280 * 3.0 * (1 - math.exp(-1)))
    assert measure_static(model, t_s=1e6).temp == -16000 + 840


def test_bias_temperature_coefficient_shifts_the_bias_away_from_the_reference():
    model = model_with(accel=dict(bias_tempco_m_s2_per_c=(ACC_LSB, 0.0, ACC_LSB)))
    assert measure_static(model, temp_c=27.0).acc.tolist() == [2, 0, 258]


def test_mounting_rotated_90_deg_about_z_swaps_the_axes():
    model = model_with(mounting=dict(rotation_zyx_deg=(90.0, 0.0, 0.0)))
    # board x lies along body y, board y along body −x
    assert measure_static(model, q=X_UP).acc.tolist() == [0, -256, 0]
    sim = ImuSimulator(model, seed=1)
    counts = sim.measure(0.0, ConstantRateMotion(FLAT, (10 * DEG, 0.0, 0.0)).state(0.0))
    assert counts.gyr.tolist() == [0, -144, 0]


def test_mounting_offset_adds_the_centripetal_acceleration():
    model = model_with(mounting=dict(offset_m=(0.1, 0.0, 0.0)))
    sim = ImuSimulator(model, seed=1)
    counts = sim.measure(0.0, ConstantRateMotion(FLAT, (0.0, 0.0, 2.0)).state(0.0))
    assert counts.acc.tolist() == [-10, 0, 256]  # −ω² r = −0.4 m/s² = −10.44 counts


def test_mounting_offset_adds_the_tangential_acceleration():
    model = model_with(mounting=dict(offset_m=(0.1, 0.0, 0.0)))
    state = MotionState(np.array(FLAT), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.array([0, 0, 4.0]))
    assert ImuSimulator(model, seed=1).measure(0.0, state).acc.tolist() == [0, 10, 256]  # α × r = 0.4 m/s² on y


def test_misalignment_tilts_a_sensitive_axis_toward_another_axis():
    angles = ((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    model = model_with(accel=dict(misalignment_deg=angles))
    assert measure_static(model).acc.tolist() == [44, 0, 256]  # 256 · sin 10° = 44.45


def test_g_sensitivity_adds_a_rate_per_specific_force():
    g_sens = ((0.0, 0.0, 2e-3), (0.0, 0.0, 0.0), (0.0, 0.0, 1e-3))
    model = model_with(gyro=dict(g_sensitivity_rad_s_per_m_s2=g_sens))
    # 2e-3 · 9.80665 rad/s = 1.1238 °/s → 16.15; 1e-3 · 9.80665 rad/s → 8.08
    assert measure_static(model).gyr.tolist() == [16, 0, 8]


def test_soft_and_hard_iron_distort_the_field():
    soft = ((1.0, 0.1, 0.0), (0.0, 1.2, 0.0), (0.0, 0.0, 1.0))
    model = model_with(environment=NORTH_50UT, mag=dict(soft_iron=soft, hard_iron_ut=(10.2, 0.0, -5.5)))
    # S·(0, 50, 0) + h = (15.2, 60, −5.5) µT → (165.68, 654, −59.95) counts at 1090 LSB/Ga
    assert measure_static(model).mag.tolist() == [166, 654, -60]


# --- device clock -----------------------------------------------------------------------------------------------------


def test_device_clock_drift_of_100_ppm_adds_100_us_per_second():
    sim = ImuSimulator(model_with(clock=dict(offset_s=0.0, drift_ppm=100.0)), seed=1)
    assert sim.device_time_us(0.0) == 0
    assert sim.device_time_us(1.0) == 1_000_100
    assert sim.device_time_us(10.0) == 10_001_000


def test_device_clock_counts_from_its_offset_at_power_on():
    sim = ImuSimulator(model_with(clock=dict(offset_s=2.5, drift_ppm=0.0)), seed=1, start_t_s=100.0)
    assert sim.device_time_us(100.0) == 2_500_000
    assert sim.device_time_us(100.25) == 2_750_000
    with pytest.raises(ValueError, match="before the device was powered on"):
        sim.device_time_us(99.0)


def test_device_clock_wraps_at_2_to_the_32():
    sim = ImuSimulator(model_with(clock=dict(offset_s=4294.967, drift_ppm=0.0)), seed=1)
    assert sim.device_time_us(0.0) == 4_294_967_000
    assert sim.device_time_us(0.001) == 4_294_968_000 - 2**32


# --- time, seeds, validation of calls ---------------------------------------------------------------------------------


def test_measure_refuses_time_going_backwards():
    sim = ImuSimulator(DeviceModel.ideal(), seed=1)
    sim.measure(1.0, StaticMotion(FLAT).state(1.0))
    with pytest.raises(ValueError, match="backwards"):
        sim.measure(0.5, StaticMotion(FLAT).state(0.5))


def run(model, seed, n=50):
    sim = ImuSimulator(model, seed=seed)
    motion = ConstantRateMotion((0.9, 0.1, -0.3, 0.2), (0.3, -0.2, 0.5))
    return np.array(
        [
            np.concatenate([c.acc, c.gyr, c.mag])
            for c in (sim.measure(0.01 * k, motion.state(0.01 * k)) for k in range(n))
        ]
    )


def test_the_same_seed_gives_the_same_counts_and_another_seed_other_counts():
    model = DeviceModel.default()
    assert np.array_equal(run(model, 7), run(model, 7))
    assert not np.array_equal(run(model, 7), run(model, 8))


# --- statistics -------------------------------------------------------------------------------------------------------


def test_white_noise_std_is_density_times_root_rate():
    rate_hz = 200.0
    sigma_counts = 6.0
    model = model_with(
        accel=dict(noise_density_m_s2_sqrt_hz=(sigma_counts * ACC_LSB / math.sqrt(rate_hz),) * 3),
        gyro=dict(noise_density_rad_s_sqrt_hz=(sigma_counts * GYR_LSB / math.sqrt(rate_hz),) * 3),
        mag=dict(noise_ut=(sigma_counts * 100.0 / 1090.0,) * 3),
    )
    sim = ImuSimulator(model, seed=42, rate_hz=rate_hz)
    state = StaticMotion(FLAT).state(0.0)
    samples = np.array(
        [np.concatenate([c.acc, c.gyr, c.mag]) for c in (sim.measure(k / rate_hz, state) for k in range(20000))],
        dtype=float,
    )
    # Rounding adds a uniform error of variance 1/12 count².
    expected = math.sqrt(sigma_counts**2 + 1.0 / 12.0)
    assert np.allclose(samples.std(axis=0), expected, rtol=0.03)


def test_white_noise_follows_the_configured_rate_not_the_call_spacing():
    density = 10 * GYR_LSB / math.sqrt(100.0)  # 10 counts at 100 Hz
    model = model_with(gyro=dict(noise_density_rad_s_sqrt_hz=(density,) * 3))
    sim = ImuSimulator(model, seed=3, rate_hz=100.0)
    sim.set_rate(25.0)
    state = StaticMotion(FLAT).state(0.0)
    gyr = np.array([sim.measure(0.001 * k, state).gyr for k in range(20000)], dtype=float)
    assert np.allclose(gyr.std(axis=0), math.sqrt(25.0 + 1 / 12), rtol=0.03)  # 10·√(25/100) = 5 counts


def test_bias_random_walk_variance_grows_linearly_with_time():
    sigma = 1e-3
    model = model_with(
        gyro=dict(bias_random_walk_rad_s_per_sqrt_s=(sigma,) * 3),
        accel=dict(bias_random_walk_m_s2_per_sqrt_s=(sigma,) * 3),
    )
    state = StaticMotion(FLAT).state(0.0)
    walks = {1.0: [], 4.0: []}
    for seed in range(2000):
        sim = ImuSimulator(model, seed=seed)
        for t in (0.5, 1.0, 4.0):
            sim.measure(t, state)
            if t in walks:
                walks[t].append(np.concatenate([sim.gyr_bias_walk_rad_s, sim.acc_bias_walk_m_s2]))
    for t, values in walks.items():
        assert np.var(np.array(values)) == pytest.approx(sigma**2 * t, rel=0.06)


def test_bias_random_walk_appears_in_the_counts():
    model = model_with(gyro=dict(bias_random_walk_rad_s_per_sqrt_s=(1e-3,) * 3))
    sim = ImuSimulator(model, seed=5)
    counts = sim.measure(100.0, StaticMotion(FLAT).state(100.0))
    assert counts.gyr.tolist() == np.rint(sim.gyr_bias_walk_rad_s / GYR_LSB).astype(int).tolist()
    assert np.any(counts.gyr != 0)


# --- truth ------------------------------------------------------------------------------------------------------------


def noise_free(model):
    return model_with(
        model,
        accel=dict(noise_density_m_s2_sqrt_hz=(0.0,) * 3, bias_random_walk_m_s2_per_sqrt_s=(0.0,) * 3),
        gyro=dict(
            noise_density_rad_s_sqrt_hz=(0.0,) * 3, bias_random_walk_rad_s_per_sqrt_s=(0.0,) * 3, simulate_dlpf=False
        ),
        mag=dict(noise_ut=(0.0,) * 3),
    )


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_truth_equation_predicts_the_noise_free_counts_in_the_body_frame(seed):
    model = noise_free(DeviceModel.random(seed))
    model = model_with(model, mounting=dict(rotation_zyx_deg=(30.0, -10.0, 5.0)))
    rng = np.random.default_rng(seed)
    acc_t, gyr_t, mag_t = model.acc_truth(27.0, "body"), model.gyr_truth(27.0, "body"), model.mag_truth("body")
    for _ in range(20):
        q = quat_from_rotvec(rng.uniform(-3, 3, 3))
        omega = rng.uniform(-2, 2, 3)
        counts = ImuSimulator(model, seed=0).measure(0.0, ConstantRateMotion(q, omega).state(0.0), temp_c=27.0)
        r = quat_to_matrix(q)
        f_body = r.T @ np.array([0.0, 0.0, G])
        m_body = r.T @ model.field_earth_ut()
        # measured = K·f + b, rounded to counts: the nominal conversion lands within half a count
        acc_expected = acc_t.K @ f_body + acc_t.bias_m_s2
        assert np.all(np.abs(acc_counts_to_m_s2(counts.acc) - acc_expected) <= 0.5 * ACC_LSB + 1e-12)
        gyr_expected = gyr_t.K @ omega + gyr_t.g_sensitivity @ f_body + gyr_t.bias_rad_s
        assert np.all(np.abs(gyr_counts_to_rad_s(counts.gyr) - gyr_expected) <= 0.5 * GYR_LSB + 1e-12)
        mag_expected = mag_t.K @ m_body + mag_t.hard_iron_ut
        assert np.all(np.abs(mag_counts_to_ut(counts.mag, "HMC5883L", 1) - mag_expected) <= 50 / 1090 + 1e-9)


def test_truth_of_an_ideal_device_is_identity_and_zero():
    model = DeviceModel.ideal()
    for truth in (model.acc_truth(), model.gyr_truth(), model.mag_truth()):
        assert np.allclose(truth[0], 0.0) and np.allclose(truth.K, np.eye(3))


def test_truth_combines_scale_and_misalignment_as_documented():
    angles = ((0.0, 2.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    model = model_with(gyro=dict(scale_error=(0.1, 0.0, 0.0), misalignment_deg=angles))
    row = np.array([1.0, math.tan(2 * DEG), 0.0])
    assert np.allclose(model.gyr_truth().K[0], 1.1 * row / np.linalg.norm(row))


def test_truth_bias_includes_the_temperature_coefficient():
    model = model_with(accel=dict(bias_m_s2=(0.1, 0.2, 0.3), bias_tempco_m_s2_per_c=(0.01, 0.0, -0.01)))
    assert np.allclose(model.acc_truth().bias_m_s2, [0.1, 0.2, 0.3])
    assert np.allclose(model.acc_truth(temp_c=35.0).bias_m_s2, [0.2, 0.2, 0.2])


# --- nominal scales ---------------------------------------------------------------------------------------------------


def test_nominal_conversions_use_the_datasheet_scales():
    assert acc_counts_to_m_s2(256) == pytest.approx(9.80665)
    assert gyr_counts_to_rad_s(14.375) == pytest.approx(DEG)
    assert mag_counts_to_ut(1090, "HMC5883L", 1) == pytest.approx(100.0)
    assert mag_counts_to_ut(1300, "HMC5843", 1) == pytest.approx(100.0)
    assert mag_counts_to_ut(230, "HMC5883L", 7) == pytest.approx(100.0)
    assert temp_counts_to_c(-13200) == pytest.approx(35.0)
    assert np.allclose(acc_counts_to_m_s2(np.array([0, 256, -512])), [0.0, G, -2 * G])


def test_nominal_mag_conversion_rejects_unknown_parts_and_gains():
    with pytest.raises(ValueError, match="part"):
        mag_counts_to_ut(100, "HMC5983", 1)
    with pytest.raises(ValueError, match="gain"):
        mag_counts_to_ut(100, "HMC5883L", 8)


# --- YAML -------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "model", [DeviceModel.default(), DeviceModel.ideal(), DeviceModel.random(3)], ids=["default", "ideal", "random"]
)
def test_yaml_round_trip_gives_an_equal_model(model, tmp_path):
    path = tmp_path / "device.yaml"
    model.to_yaml(path)
    assert DeviceModel.from_yaml(path) == model
    assert DeviceModel.from_dict(model.to_dict()) == model


def test_the_shipped_default_yaml_is_the_default_model():
    path = REPO / "src" / "imuarm" / "sim" / "device_model_default.yaml"
    assert DeviceModel.from_yaml(path) == DeviceModel.default()


def test_random_models_are_seeded_and_differ_between_seeds():
    assert DeviceModel.random(11) == DeviceModel.random(11)
    assert DeviceModel.random(11) != DeviceModel.random(12)


def set_field(path, value):
    def mutate(d):
        section, key = path.split(".")
        d[section][key] = value

    return mutate


def delete(path):
    def mutate(d):
        section, key = path.split(".")
        del d[section][key]

    return mutate


BAD_FILES = [
    (set_field("gyro.bias_rad_s", [0.0, 0.0]), "gyro.bias_rad_s: expected 3 numbers, got 2"),
    (set_field("gyro.bias_rad_s", "fast"), "gyro.bias_rad_s: expected 3 numbers, got str 'fast'"),
    (set_field("gyro.bias_deg_s", [1.0, 2.0, 3.0]), "gyro.bias_deg_s: unknown key"),
    (lambda d: d.update(magnetometer={}), "magnetometer: unknown key"),
    (
        set_field("accel.noise_density_m_s2_sqrt_hz", [0.003, -0.003, 0.004]),
        "accel.noise_density_m_s2_sqrt_hz[1]: must be >= 0",
    ),
    (set_field("mag.part", "HMC5983"), "mag.part: must be one of 'HMC5843', 'HMC5883L', got 'HMC5983'"),
    (set_field("gyro.dlpf_code", "3"), "gyro.dlpf_code: expected an integer, got str"),
    (set_field("mag.gain_code", 9), "mag.gain_code: must be an integer 0..7, got 9"),
    (delete("mag.gain_code"), "mag.gain_code: missing key"),
    (set_field("accel.misalignment_deg", [[0.5, 0, 0], [0, 0, 0], [0, 0, 0]]), "accel.misalignment_deg: the diagonal"),
    (set_field("mag.soft_iron", [[1, 0, 0], [0, 1, 0]]), "mag.soft_iron: expected 3×3 numbers"),
    (set_field("mag.soft_iron", [[1, 0, 0], [0, 1, 0], [0, 0, 0.1]]), "mag.soft_iron: singular values"),
    (set_field("accel.range_g", 3), "accel.range_g: must be one of 2, 4, 8, 16, got 3"),
    (set_field("environment.field_ut", True), "environment.field_ut: expected a number, got bool"),
    (set_field("environment.dip_deg", 95.0), "environment.dip_deg: must be <= 90"),
    (set_field("gyro.bias_rad_s", [2.0, 0.0, 0.0]), "gyro.bias_rad_s[0]: must be <= 1 rad/s"),
    (lambda d: d.update(clock=5), "clock: expected a mapping, got int"),
    (lambda d: d.update(version=2), "version: expected 1, got 2"),
    (lambda d: d.pop("version"), "version: expected 1, got None"),
]


@pytest.mark.parametrize("mutate, message", BAD_FILES, ids=[m for _, m in BAD_FILES])
def test_a_bad_yaml_file_raises_an_error_naming_the_file_and_the_field(mutate, message, tmp_path):
    data = DeviceModel.default().to_dict()
    mutate(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    with pytest.raises(ValueError) as err:
        DeviceModel.from_yaml(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)


def test_a_yaml_syntax_error_names_the_file(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("version: 1\naccel: [\n", encoding="utf-8")
    with pytest.raises(ValueError, match="broken.yaml: not valid YAML"):
        DeviceModel.from_yaml(path)


def test_yaml_reads_exponent_floats_without_a_dot(tmp_path):
    text = (
        DeviceModel.ideal()
        .to_yaml_text()
        .replace(
            "bias_random_walk_rad_s_per_sqrt_s: [0.0, 0.0, 0.0]",
            "bias_random_walk_rad_s_per_sqrt_s: [1e-5, 2E-5, 3e-05]",
        )
    )
    path = tmp_path / "exp.yaml"
    path.write_text(text, encoding="utf-8")
    assert DeviceModel.from_yaml(path).gyro.bias_random_walk_rad_s_per_sqrt_s == (1e-5, 2e-5, 3e-5)


def test_a_partial_dict_overrides_an_explicit_base_model():
    base = DeviceModel.default()
    model = DeviceModel.from_dict({"version": 1, "gyro": {"bias_rad_s": [0.0, 0.0, 0.01]}}, base=base)
    assert model == model_with(base, gyro=dict(bias_rad_s=(0.0, 0.0, 0.01)))
    with pytest.raises(ValueError, match="accel: expected a mapping"):
        DeviceModel.from_dict({"version": 1, "gyro": {"bias_rad_s": [0.0, 0.0, 0.01]}})


def test_building_a_section_in_code_is_validated_too():
    with pytest.raises(ValueError, match="accel.bias_m_s2: expected 3 numbers, got 2"):
        AccelModel(bias_m_s2=(1.0, 2.0))


def test_the_docs_table_lists_every_field_with_its_default():
    text = (REPO / "docs" / "simulator.md").read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    for path, unit, default, _doc in parameter_table():
        matching = [row for row in rows if row.startswith(f"| `{path}` |")]
        assert matching, f"docs/simulator.md has no table row for {path}"
        assert f"`{default}`" in matching[0], f"docs/simulator.md shows another default for {path}"
