"""The per-sample calibration in C (core/calib.c via imuarm._core.Cal, Calibration.sample_converter) against the
numpy model (SensorCal.apply, MagCal.apply, Calibration.to_mount) and a plain-float twin of its operations.

Why two oracles: the C does the model's operations in the model's order, but numpy hands the 3×3 products to its
BLAS, which may fuse multiply-adds and reorder the sums (OpenBLAS on an FMA machine does both), so C and numpy agree
only to a few ulp there. Where the products are exact (diagonal matrices, an axis-permuting mount) they give the
same bits; and a twin in Python floats (IEEE double, each operation rounded, no fusing) that sums each row left to
right gives the C's bits everywhere.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import pickle
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from imuarm import _core
from imuarm.calibration import export
from imuarm.calibration.model import Calibration, MagCal, SensorCal, nominal_counts_to_si
from imuarm import chips

Z3, Z33 = np.zeros(3), np.zeros((3, 3))
RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # v_mount = (v0, -v2, v1)
# numpy's BLAS against the C: a few ulp of the terms (see the module's docstring); 1e-12 is the bound asked for.
REL_TOL = 1e-12


def _rotation(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def _random_calibration(rng, mag=True, mount=True) -> Calibration:
    """Every term of the model switched on, at sizes a real device might show (and scales away from nominal)."""

    def triad(bias_sd, gyro):
        return SensorCal(
            bias=rng.normal(0, bias_sd, 3),
            matrix=np.eye(3) + rng.normal(0, 0.03, (3, 3)),
            bias_std=Z3,
            matrix_std=Z33,
            tempco=rng.normal(0, 0.1 * bias_sd, 3),
            t_ref_c=rng.uniform(15.0, 35.0),
            g_sensitivity=rng.normal(0, 3e-4, (3, 3)) if gyro else Z33,
        )

    mag_cal = None
    if mag:
        mag_cal = MagCal(
            hard_iron_ut=rng.normal(0, 20, 3),
            matrix=np.eye(3) + rng.normal(0, 0.05, (3, 3)),
            rotation_to_acc=_rotation(rng),
            field_ut=50.0,
            dip_deg=60.0,
        )
    scales = nominal_counts_to_si("HMC5883L", int(rng.integers(0, 8)))
    scales["acc_m_s2_per_lsb"] *= rng.uniform(0.9, 1.1)
    scales["gyr_rad_s_per_lsb"] *= rng.uniform(0.9, 1.1)
    return Calibration(
        version=1,
        device_id=None,
        created_utc="2026-01-01T00:00:00Z",
        method="full",
        counts_to_si=scales,
        acc=triad(0.3, False),
        gyr=triad(0.05, True),
        mag=mag_cal,
        mounting_rotation=_rotation(rng) if mount else None,
    )


def _random_counts(rng, n):
    """n samples of raw counts over the chips' ranges, half of the gyro's near rest (where bias matters most)."""
    gyr = rng.integers(-32768, 32768, (n, 3))
    gyr[::2] = rng.integers(-60, 60, (len(gyr[::2]), 3))
    return (rng.integers(-4096, 4096, (n, 3)), gyr, rng.integers(-2048, 2048, (n, 3)), rng.integers(-20000, -6000, n))


def _tuples(a):
    return [tuple(int(v) for v in row) for row in a]  # what DeviceSample holds: tuples of Python ints


def _rows(m, x):
    """m x, each row summed left to right in Python floats: the C's operations."""
    return [m[r][0] * x[0] + m[r][1] * x[1] + m[r][2] * x[2] for r in range(3)]


def _twin(cal, acc_counts, gyr_counts, mag_counts, temp_counts, to_mount):
    """docs/calibration.md's model in the order of SensorCal.apply / _offset / MagCal.apply, in plain floats."""
    c = cal.counts_to_si
    temp_c = None if temp_counts is None else chips.temp_counts_to_c(float(temp_counts))

    def offset(sc):  # b + c (T − T_ref), or b
        b = sc.bias.tolist()
        return b if temp_c is None else [b[i] + (temp_c - sc.t_ref_c) * float(sc.tempco[i]) for i in range(3)]

    off = offset(cal.acc)
    f = _rows(cal.acc.correction.tolist(), [acc_counts[i] * c["acc_m_s2_per_lsb"] - off[i] for i in range(3)])
    gf, off = _rows(cal.gyr.g_sensitivity.tolist(), f), offset(cal.gyr)
    w = _rows(
        cal.gyr.correction.tolist(), [gyr_counts[i] * c["gyr_rad_s_per_lsb"] - (off[i] + gf[i]) for i in range(3)]
    )
    m = None
    if mag_counts is not None:
        h = cal.mag.hard_iron_ut.tolist()
        m = _rows(cal.mag.correction.tolist(), [mag_counts[i] * c["mag_ut_per_lsb"] - h[i] for i in range(3)])
    if to_mount and cal.mounting_rotation is not None:
        r = cal.mounting_rotation.tolist()
        f, w, m = _rows(r, f), _rows(r, w), None if m is None else _rows(r, m)
    return f, w, m


def _numpy_model(cal, acc, gyr, mag, temp, to_mount):
    """The general numpy path (N×3 rows): Calibration.apply_counts, then Calibration.to_mount."""
    out = cal.apply_counts(acc, gyr, mag, temp)
    return tuple(None if v is None else (cal.to_mount(v) if to_mount else v) for v in out)


def _assert_near(got, want, what):
    """Each vector within REL_TOL of the numpy model, relative to its size (‖·‖∞)."""
    err = np.max(np.abs(got - want), axis=1)
    size = np.max(np.abs(want), axis=1)
    worst = int(np.argmax(err / size))
    assert np.all(err <= REL_TOL * size), (
        f"{what}: sample {worst} differs by {err[worst]:.3g} at size {size[worst]:.3g}: {got[worst]} vs {want[worst]}"
    )


_CASES = list(itertools.product((False, True), repeat=3))  # (temperature, magnetometer, mount)
_CASE_IDS = [f"temp={t}-mag={m}-mount={r}" for t, m, r in _CASES]


@pytest.mark.parametrize("with_temp, with_mag, with_mount", _CASES, ids=_CASE_IDS)
def test_the_c_conversion_is_the_models_operations_bit_for_bit(with_temp, with_mag, with_mount):
    rng = np.random.default_rng([1, with_temp, with_mag, with_mount])
    for _ in range(10):
        cal = _random_calibration(rng, mag=with_mag, mount=with_mount)
        conv = cal.sample_converter()
        acc, gyr, mag, temp = _random_counts(rng, 40)
        for i, (a, g, m) in enumerate(zip(_tuples(acc), _tuples(gyr), _tuples(mag))):
            m = m if with_mag else None
            t = int(temp[i]) if with_temp else None
            for to_mount, apply in ((True, conv.apply), (False, conv.apply_sensor)):
                got = apply(a, g, m, t)
                want = _twin(cal, a, g, m, t, to_mount)
                assert got[0].tolist() == want[0] and got[1].tolist() == want[1]
                assert (got[2] is None and want[2] is None) or got[2].tolist() == want[2]


@pytest.mark.parametrize("with_temp, with_mag, with_mount", _CASES, ids=_CASE_IDS)
def test_the_c_conversion_agrees_with_the_numpy_model_to_the_rounding_of_its_products(with_temp, with_mag, with_mount):
    rng = np.random.default_rng([2, with_temp, with_mag, with_mount])
    for _ in range(20):
        cal = _random_calibration(rng, mag=with_mag, mount=with_mount)
        conv = cal.sample_converter()
        acc, gyr, mag, temp = _random_counts(rng, 50)
        mag, temp = (mag if with_mag else None), (temp if with_temp else None)
        for to_mount, apply in ((True, conv.apply), (False, conv.apply_sensor)):
            want = _numpy_model(cal, acc, gyr, mag, temp, to_mount)
            got = [
                apply(
                    tuple(acc[i]),
                    tuple(gyr[i]),
                    None if mag is None else tuple(mag[i]),
                    None if temp is None else int(temp[i]),
                )
                for i in range(len(acc))
            ]
            for k, name in enumerate(("acc", "gyr", "mag")):
                if want[k] is None:
                    assert all(g[k] is None for g in got)
                else:
                    _assert_near(np.array([g[k] for g in got]), want[k], f"{name} (mount={to_mount})")


def test_where_every_product_is_exact_c_and_numpy_give_the_same_bits():
    # diagonal K⁻¹, R K_m⁻¹ and G, a mount that only permutes axes: every 3×3 product is one rounded term
    rng = np.random.default_rng(3)
    for _ in range(10):
        diag = lambda sd: np.diag(1.0 + rng.normal(0, sd, 3))  # noqa: E731
        acc = SensorCal(
            bias=rng.normal(0, 0.3, 3),
            matrix=diag(0.03),
            bias_std=Z3,
            matrix_std=Z33,
            tempco=rng.normal(0, 0.03, 3),
            t_ref_c=rng.uniform(15, 35),
        )
        gyr = SensorCal(
            bias=rng.normal(0, 0.05, 3),
            matrix=diag(0.03),
            bias_std=Z3,
            matrix_std=Z33,
            tempco=rng.normal(0, 0.005, 3),
            t_ref_c=rng.uniform(15, 35),
            g_sensitivity=np.diag(rng.normal(0, 3e-4, 3)),
        )
        mag = MagCal(
            hard_iron_ut=rng.normal(0, 20, 3), matrix=diag(0.05), rotation_to_acc=np.eye(3), field_ut=50.0, dip_deg=60.0
        )
        cal = Calibration.nominal().replace(acc=acc, gyr=gyr, mag=mag, mounting_rotation=RX90)
        a, g, m, t = _random_counts(rng, 50)
        for to_mount, apply in ((True, cal.sample_converter().apply), (False, cal.sample_converter().apply_sensor)):
            want = _numpy_model(cal, a, g, m, t, to_mount)
            got = [apply(tuple(a[i]), tuple(g[i]), tuple(m[i]), int(t[i])) for i in range(len(a))]
            for k in range(3):
                np.testing.assert_array_equal(np.array([v[k] for v in got]), want[k])


def test_no_temperature_is_the_calibration_at_its_reference_temperature():
    rng = np.random.default_rng(4)
    cal = _random_calibration(rng)
    at_ref = chips.temp_counts_to_c(-13000.0)  # both triads' T_ref set to the temperature of TEMP_OUT -13000
    cal = cal.replace(
        acc=dataclasses.replace(cal.acc, t_ref_c=at_ref), gyr=dataclasses.replace(cal.gyr, t_ref_c=at_ref)
    )
    conv = cal.sample_converter()
    sample = ((100, -2000, 250), (5, -3, 12), (100, 200, -300))
    none, ref, warm = conv.apply(*sample, None), conv.apply(*sample, -13000), conv.apply(*sample, -10000)
    for k in range(3):
        np.testing.assert_array_equal(none[k], ref[k])
    assert not np.array_equal(none[0], warm[0]) and not np.array_equal(none[1], warm[1])
    np.testing.assert_array_equal(none[2], warm[2])  # the magnetometer has no temperature term


def test_without_a_mounting_rotation_the_mount_frame_is_the_sensor_frame():
    cal = _random_calibration(np.random.default_rng(5), mount=False)
    conv = cal.sample_converter()
    sample = ((100, -2000, 250), (5, -3, 12), (100, 200, -300), -12000)
    assert not conv.has_mount and conv.has_mag
    for a, b in zip(conv.apply(*sample), conv.apply_sensor(*sample)):
        np.testing.assert_array_equal(a, b)


# Built in the test, not at collection: a calibration kept by pytest's parameters would keep its converter (an
# extension object) alive until the interpreter's end, where nanobind reports it as leaked.
_NO_MAG = {
    "no mag part": lambda: Calibration.nominal(mag_part=None),
    # a magnetometer part but no scale for its counts: the general path refuses the counts too
    "no mag scale": lambda: Calibration.nominal().replace(counts_to_si=nominal_counts_to_si(None, None)),
}


@pytest.mark.parametrize("which", list(_NO_MAG))
def test_magnetometer_counts_without_a_magnetometer_part_are_refused_like_apply_counts(which):
    cal = _NO_MAG[which]()
    a, g, m = np.array([1.0, 2.0, 250.0]), np.array([1.0, 2.0, 3.0]), np.array([100.0, 0.0, 0.0])
    with pytest.raises(ValueError) as general:
        cal.apply_counts(a[None], g[None], m[None])
    with pytest.raises(ValueError) as one:
        cal.apply_counts(a, g, m)
    with pytest.raises(ValueError) as c:
        cal.sample_converter().apply((1, 2, 250), (1, 2, 3), (100, 0, 0), None)
    assert str(one.value) == str(c.value) == str(general.value)
    assert not cal.sample_converter().has_mag
    assert cal.sample_converter().apply((1, 2, 250), (1, 2, 3), None, None)[2] is None


def test_apply_counts_of_one_sample_is_the_c_conversion_with_the_same_interface():
    rng = np.random.default_rng(6)
    cal = _random_calibration(rng)
    a, g, m = np.array([12.0, -40.0, 251.0]), np.array([3.0, -7.0, 11.0]), np.array([210.0, -95.0, -380.0])
    for temp in (None, -13000, -12345.5):
        one = cal.apply_counts(a, g, m, temp)
        c = cal.sample_converter().apply_sensor(a, g, m, temp)
        rows = cal.apply_counts(a[None], g[None], m[None], None if temp is None else np.array([temp]))
        for k in range(3):
            assert one[k].shape == (3,) and one[k].dtype == np.float64 and one[k].flags.writeable
            np.testing.assert_array_equal(one[k], c[k])
            _assert_near(one[k][None], rows[k], f"output {k} at temp {temp}")
    assert cal.apply_counts(a, g)[2] is None


def test_counts_as_tuples_lists_or_arrays_give_the_same_bits():
    cal = _random_calibration(np.random.default_rng(7))
    conv = cal.sample_converter()
    want = conv.apply((12, -40, 251), (3, -7, 11), (210, -95, -380), -13000)
    as_floats = np.array([[12, -40, 251], [3, -7, 11], [210, -95, -380]], dtype=float)
    strided = np.zeros((3, 6))
    strided[:, ::2] = as_floats
    for args in [
        ([12, -40, 251], [3, -7, 11], [210, -95, -380], -13000.0),
        (as_floats[0], as_floats[1], as_floats[2], -13000),
        (as_floats[0].astype(np.int16), as_floats[1].astype(np.int32), (210.0, -95.0, -380.0), np.int16(-13000)),
        (strided[0, ::2], strided[1, ::2], strided[2, ::2], np.float64(-13000.0)),
    ]:
        for got, w in zip(conv.apply(*args), want):
            np.testing.assert_array_equal(got, w)


@pytest.mark.parametrize(
    "args, error, message",
    [
        (((1, 2), (1, 2, 3)), ValueError, "acc_counts: expected 3 numbers"),
        (((1, 2, 3), np.zeros((4, 3))), ValueError, r"gyr_counts: expected 3 numbers .*got shape \(4, 3\)"),
        (((1, 2, 3), (1, 2, 3), (1, 2, 3, 4)), ValueError, "mag_counts: expected 3 numbers"),
        (((1, 2, 3), (1, "x", 3)), TypeError, "gyr_counts: expected numbers"),
        (((1, 2, 3), (1, 2, 3), None, "hot"), TypeError, "temp_counts: expected numbers"),
    ],
)
def test_bad_counts_are_refused_with_the_argument_named(args, error, message):
    conv = _random_calibration(np.random.default_rng(8)).sample_converter()
    with pytest.raises(error, match=message):
        conv.apply(*args)


def test_the_converter_is_built_once_and_left_out_of_copies():
    cal = _random_calibration(np.random.default_rng(9))
    conv = cal.sample_converter()
    assert cal.sample_converter() is conv
    sample = ((100, -2000, 250), (5, -3, 12), (100, 200, -300), -12000)
    turned = cal.replace(mounting_rotation=RX90)  # a changed calibration has its own
    assert turned.sample_converter() is not conv
    assert not np.array_equal(turned.sample_converter().apply(*sample)[0], conv.apply(*sample)[0])
    for other in (copy.deepcopy(cal), pickle.loads(pickle.dumps(cal))):
        assert other == cal and "_sample_converter" not in other.__dict__
        for a, b in zip(other.sample_converter().apply(*sample), conv.apply(*sample)):
            np.testing.assert_array_equal(a, b)


def test_the_die_temperature_is_converted_as_the_data_sheet_says():
    for n in range(-32768, 32768, 97):
        assert _core.cal_temp_counts_to_c(n) == chips.temp_counts_to_c(float(n))
    assert _core.cal_temp_counts_to_c(-13200) == 35.0 and _core.cal_temp_counts_to_c(-12920) == 36.0


def test_a_converter_with_a_bad_number_or_half_a_magnetometer_is_refused():
    good = dict(
        acc_scale=0.04,
        acc_bias=Z3,
        acc_correction=np.eye(3),
        acc_tempco=Z3,
        acc_t_ref_c=25.0,
        gyr_scale=0.001,
        gyr_bias=Z3,
        gyr_correction=np.eye(3),
        gyr_tempco=Z3,
        gyr_t_ref_c=25.0,
        gyr_g_sensitivity=Z33,
    )
    assert _core.Cal(**good).apply((0, 0, 1), (0, 0, 0))[0].tolist() == [0.0, 0.0, 0.04]
    with pytest.raises(ValueError, match="finite"):
        _core.Cal(**{**good, "acc_bias": [0.0, np.nan, 0.0]})
    with pytest.raises(ValueError, match="finite"):
        _core.Cal(**{**good, "gyr_scale": 0.0})
    with pytest.raises(ValueError, match="together"):
        _core.Cal(**good, mag_scale=0.1, mag_hard_iron_ut=Z3)


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on PATH")
def test_the_core_header_and_an_exported_calibration_header_go_into_one_file(tmp_path):
    # imu_cal_ / ImuCal* must not collide with the names export.to_c_header writes (ImuCalData, ImuCalTriad, …)
    cal = _random_calibration(np.random.default_rng(10))
    (tmp_path / "cal.h").write_text(export.to_c_header(cal))
    (tmp_path / "both.c").write_text(
        '#include "imuarm/calib.h"\n#include "cal.h"\n'
        "double first_bias(void) { ImuCal c; c.acc.bias[0] = IMU_CAL_DATA.acc.bias[0]; "
        "return c.acc.bias[0]; }\n"
    )
    include = Path(__file__).resolve().parents[1] / "core" / "include"
    subprocess.run(
        [
            "cc",
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-I",
            str(include),
            "-c",
            "-o",
            str(tmp_path / "both.o"),
            str(tmp_path / "both.c"),
        ],
        check=True,
    )
