"""A calibration's matrices must scale like the sensor, and `imuarm attitude` refuses a calibration it cannot apply.

K is the sensitivity against the data sheet's nominal scale: singular values within model.SCALE_RANGE (acc, gyr) and
MAG_SCALE_RANGE (mag). Before, 1e-300·I passed the condition-number check (it is 1) and gave NaN quaternions with
exit 0; a .mat trial with --calibration ignored the calibration without a word.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from imuarm import cli
from imuarm.calibration import file as calfile
from imuarm.calibration.model import MAG_SCALE_RANGE, SCALE_RANGE, Calibration, CalibrationFileError
from imuarm.device import DeviceLink
from imuarm.record import Recorder
from imuarm.sim.handheld import make_handheld
from imuarm.sim.link import SimLink

_BROAD = Path(__file__).resolve().parents[2] / "shared/data/broad/02_undisturbed_slow_rotation_B.mat"


def _write_with_matrix(path, sensor: str, matrix) -> Path:
    data = calfile.to_dict(Calibration.nominal(device_id=7))
    data[sensor]["matrix"] = np.asarray(matrix, dtype=float).tolist()
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    "sensor, matrix",
    [
        ("acc", 1e-300 * np.eye(3)),  # condition number 1: only the scale check sees it
        ("gyr", np.degrees(1.0) * np.eye(3)),  # a gyro fitted in °/s against the rad/s nominal scale
        ("acc", np.diag([1.0, 1.0, 1 / 9.80665])),  # one axis in g
        ("mag", 10.0 * np.eye(3)),
        ("acc", np.diag([1.0, 1.0, 1e-7])),  # singular: the condition number check says so first
    ],
    ids=["tiny", "deg-per-s", "one-axis-in-g", "mag-10x", "singular"],
)
def test_a_matrix_of_implausible_scale_is_refused_naming_the_field(tmp_path, sensor, matrix):
    path = _write_with_matrix(tmp_path / "cal.yaml", sensor, matrix)
    with pytest.raises(CalibrationFileError, match=rf"^{path}: {sensor}\.matrix: singular"):
        calfile.load(path)


@pytest.mark.parametrize(
    "sensor, matrix",
    [
        ("acc", [[1.10, 0.01, -0.02], [0.0, 0.90, 0.01], [0.0, 0.0, 1.05]]),  # the ADXL345's data-sheet extremes
        ("gyr", 0.94 * np.eye(3)),
        ("mag", np.diag([MAG_SCALE_RANGE[1] * 0.99, 1.0, MAG_SCALE_RANGE[0] * 1.01])),  # strong soft iron
        ("acc", np.diag([SCALE_RANGE[0], 1.0, SCALE_RANGE[1]])),  # the range's own ends
    ],
    ids=["acc-extremes", "gyr-low", "mag-soft-iron", "range-ends"],
)
def test_a_matrix_of_plausible_scale_loads(tmp_path, sensor, matrix):
    cal = calfile.load(_write_with_matrix(tmp_path / "cal.yaml", sensor, matrix))
    np.testing.assert_array_equal(getattr(cal, sensor).matrix, np.asarray(matrix, dtype=float))


def test_imuarm_attitude_with_a_tiny_matrix_exits_with_the_field_named_and_no_output(tmp_path, capsys):
    rec, out = tmp_path / "r.mcap", tmp_path / "q.csv"
    link = DeviceLink(SimLink(make_handheld(seed=3)))
    with Recorder(rec, source="test") as r:
        r.attach(link)
        link.identify()
        link.start_stream()
        list(link.samples(duration_s=1.0))
        link.stop_stream()
    cal = _write_with_matrix(tmp_path / "cal.yaml", "acc", 1e-300 * np.eye(3))
    code = cli.main(["attitude", "--input", str(rec), "--calibration", str(cal), "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "acc.matrix: singular or implausible scale" in capsys.readouterr().err


@pytest.mark.skipif(not _BROAD.exists(), reason="BROAD data not available")
def test_imuarm_attitude_refuses_a_calibration_for_a_broad_trial(tmp_path, capsys):
    cal = tmp_path / "cal.yaml"
    calfile.save(Calibration.nominal(), cal)
    out = tmp_path / "q.csv"
    code = cli.main(["attitude", "--input", str(_BROAD), "--calibration", str(cal), "--out", str(out)])
    assert code == 2 and not out.exists()
    err = capsys.readouterr().err
    assert f"--calibration {cal}: a calibration converts the handheld's raw counts" in err
    assert "leave --calibration out" in err
