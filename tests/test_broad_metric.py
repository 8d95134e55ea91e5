"""Tests of the BROAD loader and the benchmark's error metric (imuarm.attitude.broad) on hand-built quaternion pairs."""

import math

import numpy as np
import pytest

from imuarm import quaternion as quat
from imuarm.attitude.broad import default_data_dir, errors_deg, load_trial

BROAD_02 = default_data_dir() / "02_undisturbed_slow_rotation_B.mat"


def random_orientations(n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def earth_rotation(axis, angle_deg: float) -> np.ndarray:
    return quat.from_rotvec(math.radians(angle_deg) * np.asarray(axis, dtype=float))


def test_a_ten_degree_heading_error_is_ten_total_ten_heading_and_no_inclination():
    q_true = random_orientations(50, seed=1)
    q_est = quat.multiply(earth_rotation([0, 0, 1], 10.0), q_true)  # turned about the vertical (earth z)
    total, heading, inclination = errors_deg(q_est, q_true, np.ones(50, bool))
    assert total == pytest.approx(10.0, abs=1e-9)
    assert heading == pytest.approx(10.0, abs=1e-9)
    assert inclination == pytest.approx(0.0, abs=1e-6)


def test_a_ten_degree_tilt_error_about_x_is_ten_total_ten_inclination_and_no_heading():
    q_true = random_orientations(50, seed=2)
    q_est = quat.multiply(earth_rotation([1, 0, 0], 10.0), q_true)  # tilted about earth x (east)
    total, heading, inclination = errors_deg(q_est, q_true, np.ones(50, bool))
    assert total == pytest.approx(10.0, abs=1e-9)
    assert heading == pytest.approx(0.0, abs=1e-9)
    assert inclination == pytest.approx(10.0, abs=1e-9)


def test_the_errors_are_rmses_over_the_movement_samples_only():
    q_true = random_orientations(4, seed=3)
    errors = [3.0, 4.0, 50.0, 0.0]  # heading errors; the 50° one is outside the movement phase
    q_est = np.array([quat.multiply(earth_rotation([0, 0, 1], e), q) for e, q in zip(errors, q_true)])
    total, heading, _ = errors_deg(q_est, q_true, np.array([1, 1, 0, 1], dtype=np.uint8))
    assert heading == pytest.approx(math.sqrt((9 + 16 + 0) / 3), abs=1e-9)
    assert total == pytest.approx(heading, abs=1e-9)


def test_the_sign_of_either_quaternion_does_not_matter():
    q_true = random_orientations(10, seed=4)
    assert errors_deg(-q_true, q_true, np.ones(10, bool)) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def test_samples_without_a_tracked_truth_are_left_out_but_a_nan_estimate_is_not():
    q_true = random_orientations(3, seed=5)
    q_est = quat.multiply(earth_rotation([0, 0, 1], 10.0), q_true)
    q_true[1] = np.nan
    assert errors_deg(q_est, q_true, np.ones(3, bool))[0] == pytest.approx(10.0, abs=1e-9)
    q_est[0] = np.nan
    assert math.isnan(errors_deg(q_est, q_true, np.ones(3, bool))[0])


def test_errors_deg_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="expected q_est and q_true"):
        errors_deg(np.zeros((3, 4)), np.zeros((2, 4)), np.ones(3, bool))


@pytest.mark.skipif(not BROAD_02.is_file(), reason="BROAD data not available")
def test_a_broad_trial_loads_as_si_arrays_with_a_boolean_movement_mask():
    t = load_trial(BROAD_02)
    n = t.gyr.shape[0]
    assert t.name == "02_undisturbed_slow_rotation_B"
    assert t.gyr.shape == t.acc.shape == t.mag.shape == (n, 3) and t.quat.shape == (n, 4)
    assert t.movement.dtype == bool and t.movement.shape == (n,) and 0 < t.movement.sum() < n
    assert t.rate_hz == pytest.approx(285.714, abs=1e-3)
    # at rest (the start) the accelerometer reads +g up
    assert np.linalg.norm(np.mean(t.acc[:200], axis=0)) == pytest.approx(9.81, abs=0.1)


def test_load_trial_names_a_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no BROAD trial"):
        load_trial(tmp_path / "missing.mat")
